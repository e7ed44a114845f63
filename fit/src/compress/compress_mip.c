/* btf_material_index_mip (btf_material.h): a mip level of an index map is
 * the codebook entry nearest, in the compressor's appearance space, to the
 * average appearance of the texels a level texel covers. The appearance of a
 * texel is its entry's, so the average is the count-weighted mean of the
 * entries' projected appearances (the projection is linear). */
#include "btf/btf_material.h"
#include "compress/compress_internal.h"
#include "core/internal.h"

#include <float.h>
#include <string.h>

typedef struct entry_ctx {
    const btf_material *m;
    size_t entry;
} entry_ctx;

static const float *entry_params(const void *ctx, int view, int channel) {
    const entry_ctx *c = ctx;
    return c->m->codebook[view] + btf_material_param_index(c->m, c->entry, channel);
}

btf_result btf_material_index_mip(const btf_material *m, int map, int level, uint16_t *out,
                                  btf_error *err) {
    if (!m || !out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_material_index_mip: NULL argument");
    if (!btf_material_is_compressed(m))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_material_index_mip: the material is not compressed");
    int maps = btf_material_index_map_count(m);
    if (map < 0 || map >= maps)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_material_index_mip: index map %d out of range (0 to %d)", map,
                         maps - 1);
    if (level < 1 || level > 30)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_material_index_mip: level %d, expected 1 to 30", level);
    int v0 = map * m->index_views;
    int nv = m->n_views - v0 < m->index_views ? m->n_views - v0 : m->index_views;
    if (!m->indices || !m->indices[map] || !m->codebook)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_material_index_mip: index map %d is not loaded", map);
    for (int v = v0; v < v0 + nv; v++)
        if (!m->codebook[v])
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "btf_material_index_mip: the codebook of view %d is not loaded", v);
    const btf_allocator *a = &m->allocator;
    size_t K = (size_t)m->codebook_size, W = (size_t)m->width, H = (size_t)m->height;
    const uint16_t *idx = m->indices[map];
    btf__cz_features f;
    btf__cz_features_choose(m, v0, nv, &f);
    int dims = f.count < BTF__CZ_DIMS ? f.count : BTF__CZ_DIMS;
    float *feat = btf__calloc(a, K * (size_t)f.count, sizeof(float));
    double *weight = btf__calloc(a, K, sizeof(double));
    float *ze = btf__calloc(a, K * (size_t)dims, sizeof(float));
    if (!feat || !weight || !ze) {
        btf__free(a, feat);
        btf__free(a, weight);
        btf__free(a, ze);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                         "btf_material_index_mip: out of memory for %zu entries", K);
    }
    for (size_t t = 0; t < W * H; t++) {
        if (idx[t] >= K) {
            btf__free(a, feat);
            btf__free(a, weight);
            btf__free(a, ze);
            return btf__fail(err, BTF_ERROR_BAD_VALUE,
                             "btf_material_index_mip: texel %zu of map %d holds entry %u of %zu", t,
                             map, (unsigned)idx[t], K);
        }
        weight[idx[t]] += 1.0;
    }
    for (size_t e = 0; e < K; e++) {
        entry_ctx ec = {m, e};
        btf__cz_features_eval(m, &f, entry_params, &ec, feat + e * (size_t)f.count);
    }
    double mean[BTF__CZ_MAX_FEATURES], basis[BTF__CZ_DIMS * BTF__CZ_MAX_FEATURES];
    btf__cz_pca(feat, weight, K, f.count, dims, (uint64_t)map, mean, basis);
    for (size_t e = 0; e < K; e++)
        for (int d = 0; d < dims; d++) {
            double s = 0.0;
            const double *q = basis + (size_t)d * f.count;
            const float *x = feat + e * (size_t)f.count;
            for (int k = 0; k < f.count; k++)
                s += q[k] * ((double)x[k] - mean[k]);
            ze[e * (size_t)dims + d] = (float)s;
        }
    size_t lw = W >> level, lh = H >> level;
    if (lw < 1)
        lw = 1;
    if (lh < 1)
        lh = 1;
    size_t side = (size_t)1 << level;
    for (size_t Y = 0; Y < lh; Y++)
        for (size_t X = 0; X < lw; X++) {
            /* the texels covered (the last row and column take the rest of an
             * odd size) */
            size_t x0 = X * side, y0 = Y * side;
            size_t x1 = X + 1 == lw ? W : x0 + side, y1 = Y + 1 == lh ? H : y0 + side;
            double avg[BTF__CZ_DIMS] = {0};
            size_t n = 0;
            for (size_t y = y0; y < y1; y++)
                for (size_t x = x0; x < x1; x++) {
                    const float *p = ze + (size_t)idx[y * W + x] * dims;
                    for (int d = 0; d < dims; d++)
                        avg[d] += p[d];
                    n++;
                }
            for (int d = 0; d < dims; d++)
                avg[d] /= (double)n;
            /* the first entry of the block wins ties, then the lowest index */
            size_t best = idx[y0 * W + x0];
            double bd = DBL_MAX;
            for (size_t e = 0; e < K; e++) {
                if (weight[e] <= 0.0)
                    continue;
                const float *p = ze + e * (size_t)dims;
                double s = 0.0;
                for (int d = 0; d < dims && s < bd; d++) {
                    double q = (double)p[d] - avg[d];
                    s += q * q;
                }
                if (s < bd) {
                    bd = s;
                    best = e;
                }
            }
            out[Y * lw + X] = (uint16_t)best;
        }
    btf__free(a, feat);
    btf__free(a, weight);
    btf__free(a, ze);
    return BTF_OK;
}
