/* Pieces of the compressor shared by compress.c (btf_material_compress) and
 * compress_mip.c (btf_material_index_mip): the appearance features both
 * measure texels in. Not installed. */
#ifndef BTF_COMPRESS_INTERNAL_H
#define BTF_COMPRESS_INTERNAL_H

#include "btf/btf_compress.h"

#include <stddef.h>
#include <stdint.h>

/* Components of the reduced appearance space. */
#define BTF__CZ_DIMS 16
/* Views and features (views x lights x 3) one index map's appearance uses. */
#define BTF__CZ_MAX_VIEWS    8
#define BTF__CZ_MAX_FEATURES 96

/* Which (view, light) pairs describe a texel of the index map whose views
 * are [v0, v0 + nv). */
typedef struct btf__cz_features {
    int n_views, n_lights; /* used of each: n_views * n_lights * 3 features */
    int views[BTF__CZ_MAX_VIEWS];
    int lights[BTF__CZ_MAX_FEATURES / 3];
    int count; /* n_views * n_lights * 3 */
} btf__cz_features;

void btf__cz_features_choose(const btf_material *m, int v0, int nv, btf__cz_features *f);

/* The remapped model values of one texel at the chosen pairs: params(v, c)
 * gives the parameters of channel c in view v (the caller's texel or entry). */
typedef const float *(*btf__cz_params_fn)(const void *ctx, int view, int channel);
void btf__cz_features_eval(const btf_material *m, const btf__cz_features *f,
                           btf__cz_params_fn params, const void *ctx, float *out);

/* Base model value of a parameter set at a unit direction, and the remap of
 * image (view, light, channel) (the identity without one). */
float btf__cz_base_eval(const btf_material *m, const float *p, const btf_direction *u);
float btf__cz_remap(const btf_material *m, int view, int light, int channel, float y);

/* The base values of one texel or entry (p: its 3 * n_params parameters,
 * channel c at p + c * n_params) at lights[0 .. nl) (all lights when lights is
 * NULL), into out[c * nl + j]: a shared lobe shape takes each lobe's power
 * once for the three channels. */
void btf__cz_texel_values(const btf_material *m, const float *p, const int *lights, int nl,
                          float *out);

/* Principal components of `count` feature rows (dim floats each, row i at
 * x + i * dim, weight w[i] or 1 when w is NULL): the mean and the first
 * `dims` components (dims x dim, orthonormal rows) by subspace iteration from
 * a start drawn from seed. */
void btf__cz_pca(const float *x, const double *w, size_t count, int dim, int dims, uint64_t seed,
                 double *mean, double *basis);

/* Clusters n points (row t at x + t * dims, dims <= BTF__CZ_DIMS) into at
 * most k clusters as btf_material_compress clusters one index map's texels
 * (tree-structured 2-means splits of the largest squared error, then Lloyd
 * passes), from seed: assign[t] the cluster of point t, *count the clusters
 * (none empty, numbered in order). The same result for any thread count. */
btf_result btf__cz_cluster(const float *x, size_t n, int dims, int k, uint64_t seed, int threads,
                           const btf_allocator *a, int *assign, int *count, btf_error *err);

/* splitmix64 */
static inline uint64_t btf__cz_mix(uint64_t x) {
    x += 0x9e3779b97f4a7c15ull;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
    return x ^ (x >> 31);
}

#endif
