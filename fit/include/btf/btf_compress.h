/* btfkit: compression of a fitted material by codebooks (issue 15).
 *
 * btf_material_compress replaces the per-texel parameters of every view by a
 * codebook of K entries and an index map per index_views consecutive views
 * (the compressed form of btf_material.h). The steps:
 *
 *  1. Appearance. Every texel of an index map's views is described by what
 *     it looks like: its remapped model values (the material's own
 *     btf_reference_eval_measured) at up to 64 / (views used) lights of up to 8
 *     of the map's views, three channels, projected onto the 16 principal
 *     components of those values (covariance of a strided subsample, subspace
 *     iteration from a seeded start). Distances in that space are distances
 *     between looks, in the units of the images, whatever the model.
 *  2. Clustering. Tree-structured splitting: the cluster of largest squared
 *     error is split in two (2-means from a seeded member and the member
 *     farthest from it) until there are K clusters or none can be split;
 *     then a few Lloyd passes, each texel choosing among the 8 centroids
 *     nearest its own (K <= 2048).
 *  3. Refinement, per view and entry: the entry is fitted to the mean of its
 *     members' samples (the measured images of info->dataset when given,
 *     else the material's own base-model values at the view's lights): the
 *     Levenberg-Marquardt of btf_lafortune_fitter for the Lafortune models
 *     (in the material's lobe shape), the mean of the coefficients for PTM
 *     and HSH (exact: they are linear). Of the fit and the member nearest the
 *     centroid, the entry keeps the one closer to the members' mean.
 *  4. Remap. For BTF_MODEL_LAFORTUNE_POLY the per-image polynomial remap is
 *     fitted again on the quantised base values against the measured images
 *     (dataset) or the uncompressed material's remapped values; an image keeps
 *     its old remap where that is closer.
 *
 * The result depends on the material, the info and the seed only, not on
 * the thread count (static splits, reductions in a fixed order). With
 * K >= width * height every texel is its own entry (lossless). */
#ifndef BTF_COMPRESS_H
#define BTF_COMPRESS_H

#include "btf_common.h"
#include "btf_dataset.h"
#include "btf_material.h"
#include "btf_model.h"
#include "btf_reference.h"

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The largest codebook: 16-bit indices. */
#define BTF_COMPRESS_MAX_CODEBOOK 65536

/* What one compression measured (all optional reading). */
typedef struct btf_compress_stats {
    int codebook_size; /* K of the result */
    int index_bits;    /* 8 or 16 */
    int index_views;
    /* Mean absolute error of the result (all views, lights, texels and
     * channels, at the measured directions) against the dataset's images when
     * one was given, else against the uncompressed material's values; and the
     * same for the uncompressed material (0 without a dataset). */
    double mae, mae_uncompressed;
    double mse, mse_uncompressed; /* the same for the squared error */
    double mae_before_remap;      /* of the result before its remap was fitted again */
    /* With a dataset: the colour score (btf_reference.h) of the result and of
     * the uncompressed material against the images, every texel and light. */
    btf_colour_score colour, colour_uncompressed;
    int remap_refit; /* images whose refitted remap was kept */
    int trials;      /* compressions run (more than one for max_mae) */
    double seconds_cluster, seconds_refine, seconds_total;
} btf_compress_stats;

typedef struct btf_compress_info {
    /* K, 1..BTF_COMPRESS_MAX_CODEBOOK; 0: the smallest K (searched over
     * powers of two, then bisected) whose stats.mae is at most max_mae above
     * stats.mae_uncompressed (with a dataset) or at most max_mae (without). */
    int codebook_size;
    double max_mae;
    int index_views;          /* consecutive views sharing one index map; 0: 1 */
    uint64_t seed;            /* of the clustering's starts */
    int threads;              /* 0 or 1: the calling thread only */
    btf_progress_fn progress; /* optional, fraction in [0, 1] on the calling thread */
    void *progress_user;
    /* Optional: the measured images the material was fitted from (same
     * size, views and lights), for the refinement and the remap. */
    const btf_dataset *dataset;
    btf_compress_stats *stats;      /* optional */
    const btf_allocator *allocator; /* the result's and the work's buffers */
} btf_compress_info;

/* Compresses `in` (uncompressed, every view loaded, finite parameters) into
 * *out, a new material with the same header, directions and settings. Fails
 * with BTF_ERROR_INVALID_ARGUMENT on a bad K, index_views or budget, an input
 * already compressed or with a view not loaded; BTF_ERROR_MISMATCH when the
 * dataset's size, views or lights differ from the material's;
 * BTF_ERROR_BAD_VALUE on a non-finite parameter; and with the dataset's
 * error when a view cannot be read. *out is zeroed on failure. */
btf_result btf_material_compress(const btf_material *in, const btf_compress_info *info,
                                 btf_material *out, btf_error *err);

/* Bytes of a compressed material's payload as stored (indices at index_bits,
 * codebooks at the material's precision, remap tables in float), and those
 * of the raw 8-bit RGB images it stands for (width * height * views * lights
 * * 3). */
double btf_material_payload_bytes(const btf_material *material);
double btf_material_raw_bytes(const btf_material *material);

#ifdef __cplusplus
}
#endif

#endif /* BTF_COMPRESS_H */
