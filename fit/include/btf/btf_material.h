/* btfkit: a fitted BTF material in memory, and its file (one multi-part
 * OpenEXR file, see docs/material-format.md).
 *
 * Parameter layout, shared by the fitter, the CPU reference evaluator and
 * libbtf_vk. For view v, texel t = y*width + x, colour channel c (0=R,1=G,2=B)
 * and parameter k (btf_material_param_index below):
 *     material->params[v][((size_t)t * 3 + c) * n_params + k]
 *
 * Per model, the n_params of one channel are:
 *   BTF_MODEL_LAFORTUNE, BTF_MODEL_LAFORTUNE_POLY: per lobe j (5 each)
 *       rho_j, dx_j, dy_j, dz_j, n_j   value = sum_j rho_j * max(d_j . u, 0)^n_j
 *       with d_j a unit vector in the surface frame (rho >= 0, n >= 0): storing
 *       the lobe as unit direction + albedo + exponent is what removes the
 *       rho/|C| degeneracy of rho*(C.u)^n.
 *   BTF_MODEL_PTM: a0..a5, value = a0 lu^2 + a1 lv^2 + a2 lu lv + a3 lu + a4 lv + a5
 *   BTF_MODEL_HSH: h0..h8, hemispherical harmonics up to order 2 (docs/model.md)
 *
 * Polynomial remap (BTF_MODEL_LAFORTUNE_POLY), per view v, light l, channel c,
 * with D = poly_degree and i = (v * n_lights + l) * 3 + c (btf_material_image_index):
 *     lo = poly_range[2*i], hi = poly_range[2*i+1]   (range of the Lafortune
 *                                                    value the remap was fitted on)
 *     s  = clamp((Y - lo) / (hi - lo), 0, 1)        (0 where hi <= lo)
 *     M(Y) = sum_{j=0..D} poly[i*(D+1) + j] * s^j
 * Evaluating on the clamped, scaled variable is both the scaled basis that keeps
 * the normal equations conditioned and the rule that stops the polynomial
 * exploding outside the range it was fitted on. CPU and shader apply it alike.
 *
 * Compressed materials (codebook_size K > 0, docs/material-format.md): per
 * view v, the parameters are a codebook of K entries, each laid out like one
 * texel of params (3 * n_params floats, btf_material_param_index with the
 * entry in place of the texel), and every texel holds the index of its entry
 * in an index map shared by index_views consecutive views:
 *     e = material->indices[v / index_views][t]
 *     material->codebook[v][((size_t)e * 3 + c) * n_params + k]
 * params[v] is then NULL; btf_material_texel_params below reads either form.
 * The remap tables are per view and image as for uncompressed materials. */
#ifndef BTF_MATERIAL_H
#define BTF_MATERIAL_H

#include "btf_common.h"
#include "btf_limits.h"
#include "btf_sampling.h"

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* 2: the lobe shape (btfkit.lobeShape); a shared shape stores its direction
 * and exponent once per lobe. Version 1 files still read (per-channel).
 * 3: compressed materials (codebook parts and index map parts, see
 * docs/material-format.md). Versions 1 and 2 still read.
 * 4: the diffuse term (btf_material.diffuse, btfkit.diffuse): its lobe is
 * stored as three albedo channels diffuse.R, .G, .B, its direction (0, 0, 1)
 * and exponent are not stored per texel. Versions 1 to 3 still read.
 * The writer stamps the oldest version that holds the material: 4 for a
 * diffuse one (compressed or not), 3 for another compressed one, 2
 * otherwise, so that builds which read version 2 keep reading uncompressed
 * materials written by this one. */
#define BTF_MATERIAL_FORMAT_VERSION              4
#define BTF_MATERIAL_FORMAT_VERSION_DIFFUSE      4
#define BTF_MATERIAL_FORMAT_VERSION_COMPRESSED   3
#define BTF_MATERIAL_FORMAT_VERSION_UNCOMPRESSED 2
/* The largest exponent of a diffuse term (btf_material.diffuse). */
#define BTF_MATERIAL_DIFFUSE_MAX 500.0

typedef enum btf_model_kind {
    BTF_MODEL_LAFORTUNE = 0,  /* K lobes, no remap */
    BTF_MODEL_LAFORTUNE_POLY, /* K lobes + per-image polynomial remap (the paper's model) */
    BTF_MODEL_PTM,            /* polynomial texture map, 6 coefficients */
    BTF_MODEL_HSH,            /* hemispherical harmonics, 9 coefficients */
} btf_model_kind;

typedef enum btf_mapping_kind {
    BTF_MAPPING_HISTOGRAM = 0, /* CDF-to-CDF histogram matching */
    BTF_MAPPING_MEAN,          /* conditional mean of the measured value per level */
} btf_mapping_kind;

/* How the lobes of the three colour channels of a texel relate. */
typedef enum btf_lobe_shape {
    BTF_LOBE_SHAPE_PER_CHANNEL = 0, /* each channel its own lobes (the paper's reading) */
    BTF_LOBE_SHAPE_SHARED,          /* one direction and exponent per lobe for all three
                                       channels, a reflectance rho per channel */
} btf_lobe_shape;

typedef enum btf_precision {
    BTF_PRECISION_FLOAT = 0,
    BTF_PRECISION_HALF,
} btf_precision;

const char *btf_model_name(btf_model_kind model); /* "laf", "laf-poly", "ptm", "hsh" */
int btf_model_parse(const char *name, btf_model_kind *out);
const char *btf_mapping_name(btf_mapping_kind mapping); /* "histogram", "mean" */
int btf_mapping_parse(const char *name, btf_mapping_kind *out);
const char *btf_lobe_shape_name(btf_lobe_shape shape); /* "per-channel", "shared" */
int btf_lobe_shape_parse(const char *name, btf_lobe_shape *out);
/* Parameters per texel and channel: 5*lobes, 6 or 9. */
int btf_model_param_count(btf_model_kind model, int lobes);

typedef struct btf_material {
    btf_model_kind model;
    int lobes;    /* Lafortune lobes (0 for PTM and HSH) */
    int n_params; /* per texel and channel, btf_model_param_count() */
    int width, height;
    int n_views, n_lights;
    btf_sampling_kind sampling;
    btf_direction *view_dirs;  /* n_views */
    btf_direction *light_dirs; /* n_lights, shared by every view */
    int poly_degree;           /* 0 without remap; the remap then is the identity */
    btf_mapping_kind mapping;
    btf_lobe_shape lobe_shape; /* Lafortune models; PER_CHANNEL for PTM and HSH */
    /* > 0: the last lobe is the diffuse term k_c max(u_z, 0)^diffuse (`btf fit
     * --diffuse`): in params it is a lobe like the others, at direction
     * (0, 0, 1) with exponent n = (float)diffuse in every texel (or codebook
     * entry) and channel, its rho the albedo k_c; the file stores only the
     * albedos (format version 4). Lafortune models of the shared shape with
     * at least 2 lobes; at most BTF_MATERIAL_DIFFUSE_MAX. 0: none. */
    double diffuse;
    btf_precision precision; /* precision of the parameters in the file */
    float **params;          /* [n_views]: width*height*3*n_params floats, NULL when not loaded
                                (always NULL per view when compressed) */
    float *poly;             /* n_views*n_lights*3*(poly_degree+1), NULL without remap */
    float *poly_range;       /* n_views*n_lights*3*2, NULL without remap */
    char settings[512];      /* fit settings as "key=value key=value", stored in the file */
    /* btf_dataset_identity of what it was fitted from ("" when unknown),
     * stored as the optional btfkit.dataset attribute */
    char dataset[256];
    /* Compression (top of this file); all zero / NULL for an uncompressed material. */
    int codebook_size;       /* K entries per view; 0: not compressed */
    int index_bits;          /* 8 (K <= 256) or 16 (K <= 65536): width of an index in the file and
                                on the GPU */
    int index_views;         /* consecutive views sharing one index map: 1 (a map per view) up to
                                n_views (one map for all); btf_material_index_map_count maps */
    float **codebook;        /* [n_views]: K*3*n_params floats, NULL when not loaded */
    uint16_t **indices;      /* [index map count]: width*height entry indices (< K) */
    int format_version;      /* of the file btf_material_read read it from; 0 otherwise */
    btf_allocator allocator; /* copy of the create or read info's (zero: malloc), used by
                                btf_material_alloc_view and btf_material_free */
} btf_material;

typedef struct btf_material_create_info {
    btf_model_kind model;
    int lobes;
    int width, height;
    int poly_degree;
    btf_mapping_kind mapping;
    btf_lobe_shape lobe_shape;
    double diffuse; /* btf_material.diffuse; 0: none */
    btf_precision precision;
    const btf_sampling *views;  /* copied */
    const btf_sampling *lights; /* copied */
    const btf_allocator *allocator;
} btf_material_create_info;

/* What btf_material_validate looks at. */
typedef enum btf_material_scope {
    /* The header fields alone (a material being created or read): model;
     * lobes 1..BTF_MAX_LOBES for the Lafortune models, 0 otherwise; n_params
     * = btf_model_param_count; width and height 1..BTF_MAX_SIDE; views and
     * lights 1..BTF_MAX_DIRECTIONS; a known sampling, mapping and precision;
     * poly_degree 0..BTF_REMAP_MAX_DEGREE, above 0 only for
     * BTF_MODEL_LAFORTUNE_POLY; diffuse 0, or in (0, BTF_MATERIAL_DIFFUSE_MAX]
     * for a Lafortune model of the shared shape with at least 2 lobes; a
     * NUL-terminated settings string. */
    BTF_MATERIAL_SHAPE = 0,
    /* The shape, and the tables of a created material: view_dirs and
     * light_dirs (finite), the params array (views in it may be NULL), poly
     * and poly_range where poly_degree > 0. Parameter values are not read. */
    BTF_MATERIAL_TABLES,
} btf_material_scope;

/* The one check of a material's shape against btf_limits.h, called by
 * btf_material_create, the writer, the reader, the fitter (btf_fit_view) and
 * libbtf_vk: a material one of them accepts, the others can use. `what` names
 * the material in the message (a path; NULL: "material"). */
btf_result btf_material_validate(const btf_material *material, btf_material_scope scope,
                                 const char *what, btf_error *err);

/* Allocates the tables; parameter maps are allocated per view by
 * btf_material_alloc_view (all zero; a view already allocated is kept). */
btf_result btf_material_create(const btf_material_create_info *info, btf_material *out,
                               btf_error *err);
btf_result btf_material_alloc_view(btf_material *material, int view, btf_error *err);
void btf_material_free(btf_material *material);

/* Writes atomically. Views whose params are NULL are not written (a shard). */
btf_result btf_material_write(const char *path, const btf_material *material, btf_error *err);

typedef struct btf_material_read_info {
    const char *path;
    const int *views; /* indices of the views to load, NULL: all present in the file */
    int n_views;
    const btf_allocator *allocator;
} btf_material_read_info;

/* Reads the header, tables and the requested views' parameters, verifying the
 * format version and each part's checksum. A truncated, corrupted or
 * wrong-version file is refused with an error that says which.
 * views != NULL with n_views == 0 loads the tables only (every params[v]
 * NULL); poly and poly_range are filled for every view present either way. */
btf_result btf_material_read(const btf_material_read_info *info, btf_material *out, btf_error *err);

/* The views a material file holds, ascending, checked like btf_material_read
 * checks headers but without decoding parameters. *views is allocated with
 * `allocator` (NULL: malloc) and holds *count indices. */
btf_result btf_material_file_views(const char *path, const btf_allocator *allocator, int **views,
                                   int *count, btf_error *err);

/* ---- indices of the flattened layouts (top of this file) ---- */

/* Offset in params[view] of the n_params parameters of texel t (y*width + x)
 * and channel c: ((t * 3 + c) * n_params). */
static inline size_t btf_material_param_index(const btf_material *material, size_t texel,
                                              int channel) {
    return (texel * 3 + (size_t)channel) * (size_t)material->n_params;
}

/* Image i = (view * n_lights + light) * 3 + channel of the remap tables: its
 * coefficients are poly[i * (poly_degree + 1) + j], its range poly_range[2 i]
 * (lo) and poly_range[2 i + 1] (hi). */
static inline size_t btf_material_image_index(const btf_material *material, int view, int light,
                                              int channel) {
    return ((size_t)view * (size_t)material->n_lights + (size_t)light) * 3 + (size_t)channel;
}

/* ---- compressed materials ---- */

static inline int btf_material_is_compressed(const btf_material *material) {
    return material->codebook_size > 0;
}

/* Index maps of a compressed material: ceil(n_views / index_views); 0 when
 * not compressed. */
static inline int btf_material_index_map_count(const btf_material *material) {
    if (material->codebook_size <= 0 || material->index_views <= 0)
        return 0;
    return (material->n_views + material->index_views - 1) / material->index_views;
}

/* Whether view v's parameters are in memory (params[v] or codebook[v] with
 * its index map). */
static inline int btf_material_view_loaded(const btf_material *material, int view) {
    if (btf_material_is_compressed(material))
        return material->codebook && material->codebook[view] && material->indices &&
               material->indices[view / material->index_views];
    return material->params && material->params[view];
}

/* The n_params parameters of texel t and channel c of view v, compressed or
 * not; the view must be loaded (btf_material_view_loaded). The one accessor
 * the fitter's tools and the CPU reference read parameters through. */
static inline const float *btf_material_texel_params(const btf_material *material, int view,
                                                     size_t texel, int channel) {
    if (btf_material_is_compressed(material)) {
        size_t entry = material->indices[view / material->index_views][texel];
        return material->codebook[view] + btf_material_param_index(material, entry, channel);
    }
    return material->params[view] + btf_material_param_index(material, texel, channel);
}

/* Index map of mip level `level` (>= 1; the level's size is max(width >> level, 1) x
 * max(height >> level, 1)) of index map `map` of a compressed material: each
 * texel of the level holds the codebook entry nearest, in the clustering metric
 * (what the texel looks like under the views' lights, not its raw parameters),
 * to the average appearance of the 2^level x 2^level texels it covers, so that
 * a minified compressed material decodes to what its averaged texels look like
 * (mip levels of indices cannot be averaged). `out` holds the level's texels.
 * libbtf_vk uses btf_material_mip_entries below instead: entries of each
 * level's own, closer to the averaged texels than any base entry. */
btf_result btf_material_index_mip(const btf_material *material, int map, int level, uint16_t *out,
                                  btf_error *err);

/* Mip-level codebook entries of index map `map` of a compressed material
 * (issue 15): what libbtf_vk uploads as the level's index map and the
 * entries it indexes, so that a minified compressed material decodes to
 * what the decoded material's averaged-parameter mipmaps hold. A texel of
 * level `level` (>= 1, at most the chain's top level: the level's size is
 * max(width >> level, 1) x max(height >> level, 1)) stands for the 2 x 2 box
 * chain of the decoded parameters of the texels it covers, per view of the
 * map (level l = 0.25 (a + b + c + d) of level l - 1's four texels, an odd
 * size's last row or column left out, a size of 1 repeated: what
 * libbtf_vk's mipmaps of parameter maps hold); these averaged texels are clustered in the
 * compressor's appearance space into `entries` entries (all texels their own entry when entries >=
 * the level's texels), each entry's parameters per view the mean of its
 * members'. Deterministic (seeds from map and level), the same for any
 * thread count. */
typedef struct btf_mip_entries_info {
    int map;                        /* index map, 0 .. btf_material_index_map_count - 1 */
    int level;                      /* mip level, 1 .. the chain's top */
    int entries;                    /* K_l: entries to make, 1 .. 65536 */
    int threads;                    /* 0: one per online CPU */
    const btf_allocator *allocator; /* scratch; NULL: the material's */
} btf_mip_entries_info;

/* indices: the level's texels (row-major), each an entry 0 .. entries - 1;
 * params: entries x 3 x n_params floats per view of the map (views v0 ..
 * v0 + nv - 1, v0 = map * index_views), entry e of the map's j-th view at
 * params + ((size_t)j * entries + e) * 3 * n_params, laid out as a codebook
 * entry. Entries beyond the clusters found repeat the first ones. */
btf_result btf_material_mip_entries(const btf_material *material, const btf_mip_entries_info *info,
                                    uint16_t *indices, float *params, btf_error *err);

#ifdef __cplusplus
}
#endif

#endif /* BTF_MATERIAL_H */
