/* The mip levels of a compressed material's index maps (btf_material.h).
 *
 * btf_material_index_mip: a mip level of an index map is
 * the codebook entry nearest, in the compressor's appearance space, to the
 * average appearance of the texels a level texel covers. The appearance of a
 * texel is its entry's, so the average is the count-weighted mean of the
 * entries' projected appearances (the projection is linear). */
#include "btf/btf_material.h"
#include "compress/compress_internal.h"
#include "core/internal.h"
#include "core/parallel.h"

#include <float.h>
#include <math.h>
#include <stdbool.h>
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

/* ---- btf_material_mip_entries: entries of their own per mip level ---- */

/* Cheaper than the compressor's (4096 samples, 96 features): a level is
 * clustered at every upload. */
#define MIP_PCA_SAMPLES 1024
#define MIP_FEATURES    48
#ifndef MIP_DIMS
#define MIP_DIMS 8
#endif

/* The compressor's (view, light) pairs with at most MIP_FEATURES features:
 * its views, the lights spread as it spreads them. */
static void mip_features(const btf_material *m, int v0, int nv, btf__cz_features *f) {
    btf__cz_features_choose(m, v0, nv, f);
    int lu = MIP_FEATURES / 3 / f->n_views;
    if (lu < 3)
        lu = 3;
    if (lu >= f->n_lights)
        return;
    for (int j = 0; j < lu; j++)
        f->lights[j] = (int)(((2 * (long)j + 1) * m->n_lights) / (2 * (long)lu));
    f->n_lights = lu;
    f->count = f->n_views * lu * 3;
}

typedef struct mip_src {
    const btf_material *m;
    const uint16_t *idx;
    size_t W, H, nf;
} mip_src;

static size_t level_dim(size_t d, int l) {
    size_t v = d >> l;
    return v > 0 ? v : 1;
}

/* Texel (X, Y) of level l of view v's decoded parameters (nf floats into
 * out): the 2 x 2 box chain of libbtf_vk's parameter mipmaps, the same float
 * operations in the same order. stack: 4 nf floats per level below l. */
static void box_texel(const mip_src *s, int v, int l, size_t X, size_t Y, float *out,
                      float *stack) {
    size_t nf = s->nf;
    if (l == 0) {
        memcpy(out, s->m->codebook[v] + (size_t)s->idx[Y * s->W + X] * nf, nf * sizeof *out);
        return;
    }
    size_t pw = level_dim(s->W, l - 1), ph = level_dim(s->H, l - 1);
    size_t x0 = 2 * X < pw ? 2 * X : pw - 1, x1 = 2 * X + 1 < pw ? 2 * X + 1 : x0;
    size_t y0 = 2 * Y < ph ? 2 * Y : ph - 1, y1 = 2 * Y + 1 < ph ? 2 * Y + 1 : y0;
    float *a = stack, *b = a + nf, *c = b + nf, *d = c + nf, *next = d + nf;
    box_texel(s, v, l - 1, x0, y0, a, next);
    box_texel(s, v, l - 1, x1, y0, b, next);
    box_texel(s, v, l - 1, x0, y1, c, next);
    box_texel(s, v, l - 1, x1, y1, d, next);
    for (size_t f = 0; f < nf; f++)
        out[f] = 0.25f * (a[f] + b[f] + c[f] + d[f]);
}

/* The averaged parameters of the feature views of one level texel. */
typedef struct avg_ctx {
    const btf__cz_features *f;
    const float *p; /* n_views x nf */
    size_t nf;
} avg_ctx;

static const float *avg_params(const void *ctx, int view, int channel) {
    const avg_ctx *c = ctx;
    int i = 0;
    while (i + 1 < c->f->n_views && c->f->views[i] != view)
        i++;
    return c->p + (size_t)i * c->nf + (size_t)channel * (c->nf / 3);
}

typedef struct mip_job {
    mip_src s;
    int level;
    size_t lw, n; /* the level's width and texels */
    const btf__cz_features *f;
    /* the features: a PCA sample of ns texels (every stride-th), then every
     * texel projected on the components (bt: count x BTF__CZ_DIMS, mf the
     * mean) into z (n x dims) */
    int pass, dims;
    size_t ns, stride;
    float *sample, *z;
    float bt[BTF__CZ_MAX_FEATURES * BTF__CZ_DIMS], mf[BTF__CZ_MAX_FEATURES];
    float *scratch; /* per worker: (n_views + 4 (level + 1)) nf floats */
    size_t scratch_floats;
    /* the per-view pass */
    int v0, nv, entries, nc;
    const int *assign;
    float *params;
    double *sums;   /* per worker: entries x nf */
    size_t *counts; /* entries */
    int bad;
} mip_job;

/* The features of level texel t into out; false where one is not finite. */
static bool texel_features(const mip_job *j, size_t t, float *avg, float *stack, float *out) {
    avg_ctx ac = {j->f, avg, j->s.nf};
    for (int i = 0; i < j->f->n_views; i++)
        box_texel(&j->s, j->f->views[i], j->level, t % j->lw, t / j->lw, avg + i * j->s.nf, stack);
    btf__cz_features_eval(j->s.m, j->f, avg_params, &ac, out);
    for (int k = 0; k < j->f->count; k++)
        if (!isfinite(out[k]))
            return false;
    return true;
}

/* PCA sample rows (j->pass 0: texels i * stride into j->sample) or every
 * texel's projected features (pass 1: into j->z). */
static int feature_worker(void *ctx, int w, int n) {
    mip_job *j = ctx;
    size_t b, e, count = (size_t)j->f->count;
    btf__parallel_range(j->pass == 0 ? j->ns : j->n, w, n, &b, &e);
    float *avg = j->scratch + (size_t)w * j->scratch_floats;
    float *stack = avg + (size_t)j->f->n_views * j->s.nf;
    float feat[BTF__CZ_MAX_FEATURES];
    for (size_t i = b; i < e; i++) {
        if (j->pass == 0) {
            if (!texel_features(j, i * j->stride, avg, stack, j->sample + i * count))
                return 1;
            continue;
        }
        if (!texel_features(j, i, avg, stack, feat))
            return 1;
        float s[BTF__CZ_DIMS] = {0};
        for (size_t k = 0; k < count; k++) {
            float xk = feat[k] - j->mf[k];
            for (int d = 0; d < BTF__CZ_DIMS; d++)
                s[d] += j->bt[k * BTF__CZ_DIMS + d] * xk;
        }
        memcpy(j->z + i * (size_t)j->dims, s, (size_t)j->dims * sizeof *s);
    }
    return 0;
}

/* Views [b, e) of the map: each entry's mean of its members' averaged parameters. */
static int entry_worker(void *ctx, int w, int n) {
    mip_job *j = ctx;
    size_t b, e, nf = j->s.nf, K = (size_t)j->entries;
    btf__parallel_range((size_t)j->nv, w, n, &b, &e);
    float *avg = j->scratch + (size_t)w * j->scratch_floats;
    float *stack = avg + nf;
    double *sums = j->sums + (size_t)w * K * nf;
    for (size_t vi = b; vi < e; vi++) {
        int v = j->v0 + (int)vi;
        memset(sums, 0, K * nf * sizeof *sums);
        for (size_t t = 0; t < j->n; t++) {
            box_texel(&j->s, v, j->level, t % j->lw, t / j->lw, avg, stack);
            double *acc = sums + (size_t)j->assign[t] * nf;
            for (size_t f = 0; f < nf; f++)
                acc[f] += avg[f];
        }
        float *out = j->params + vi * K * nf;
        for (size_t c = 0; c < K; c++) {
            size_t src = c < (size_t)j->nc ? c : c % (size_t)j->nc;
            for (size_t f = 0; f < nf; f++)
                out[c * nf + f] = (float)(sums[src * nf + f] / (double)j->counts[src]);
        }
    }
    return 0;
}

static btf_result mip_check(const btf_material *m, const btf_mip_entries_info *info,
                            const uint16_t *indices, const float *params, btf_error *err) {
    const char *fn = "btf_material_mip_entries";
    if (!m || !info || !indices || !params)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    if (!btf_material_is_compressed(m))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: the material is not compressed", fn);
    int maps = btf_material_index_map_count(m);
    if (info->map < 0 || info->map >= maps)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: index map %d out of range (0 to %d)",
                         fn, info->map, maps - 1);
    int top = 0;
    while ((m->width >> (top + 1)) > 0 || (m->height >> (top + 1)) > 0)
        top++;
    if (info->level < 1 || info->level > top)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: level %d outside the chain of a %d x %d index map (1 to %d)", fn,
                         info->level, m->width, m->height, top);
    if (info->entries < 1 || info->entries > 65536)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: %d entries, expected 1 to 65536", fn,
                         info->entries);
    int v0 = info->map * m->index_views;
    int nv = m->n_views - v0 < m->index_views ? m->n_views - v0 : m->index_views;
    if (!m->indices || !m->indices[info->map] || !m->codebook)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: index map %d is not loaded", fn,
                         info->map);
    for (int v = v0; v < v0 + nv; v++)
        if (!m->codebook[v])
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "%s: the codebook of view %d is not loaded", fn, v);
    const uint16_t *idx = m->indices[info->map];
    for (size_t t = 0; t < (size_t)m->width * (size_t)m->height; t++)
        if (idx[t] >= (unsigned)m->codebook_size)
            return btf__fail(err, BTF_ERROR_BAD_VALUE,
                             "%s: texel %zu of map %d holds entry %u of %d", fn, t, info->map,
                             (unsigned)idx[t], m->codebook_size);
    return BTF_OK;
}

/* The level's texels in the reduced appearance space (j->z); false where a
 * feature is not finite. */
static bool mip_project(mip_job *j, int threads, uint64_t seed) {
    int count = j->f->count;
    j->pass = 0;
    if (btf__parallel_for(threads, feature_worker, j) != 0)
        return false;
    double mean[BTF__CZ_MAX_FEATURES], basis[BTF__CZ_DIMS * BTF__CZ_MAX_FEATURES];
    btf__cz_pca(j->sample, NULL, j->ns, count, j->dims, seed, mean, basis);
    for (int k = 0; k < count; k++) {
        j->mf[k] = (float)mean[k];
        for (int d = 0; d < BTF__CZ_DIMS; d++)
            j->bt[k * BTF__CZ_DIMS + d] = d < j->dims ? (float)basis[(size_t)d * count + k] : 0.0f;
    }
    j->pass = 1;
    return btf__parallel_for(threads, feature_worker, j) == 0;
}

btf_result btf_material_mip_entries(const btf_material *m, const btf_mip_entries_info *info,
                                    uint16_t *indices, float *params, btf_error *err) {
    btf_result r = mip_check(m, info, indices, params, err);
    if (r != BTF_OK)
        return r;
    btf_allocator a = btf__allocator_copy(info->allocator ? info->allocator : &m->allocator);
    int map = info->map, level = info->level;
    mip_job j = {
        .s = {m, m->indices[map], (size_t)m->width, (size_t)m->height, 3 * (size_t)m->n_params},
        .level = level,
        .entries = info->entries,
        .params = params};
    j.lw = level_dim(j.s.W, level);
    j.n = j.lw * level_dim(j.s.H, level);
    j.v0 = map * m->index_views;
    j.nv = m->n_views - j.v0 < m->index_views ? m->n_views - j.v0 : m->index_views;
    btf__cz_features f;
    mip_features(m, j.v0, j.nv, &f);
    j.f = &f;
    int threads = btf__thread_count(info->threads, BTF__MAX_THREADS);
    bool exact = (size_t)info->entries >= j.n;
    size_t n = j.n, K = (size_t)info->entries, nf = j.s.nf;
    j.dims = f.count < MIP_DIMS ? f.count : MIP_DIMS;
    j.stride = n > MIP_PCA_SAMPLES ? n / MIP_PCA_SAMPLES : 1;
    j.ns = (n + j.stride - 1) / j.stride;
    j.scratch_floats = ((size_t)f.n_views + 4 * ((size_t)level + 1)) * nf;
    int *assign = btf__calloc(&a, n, sizeof *assign);
    j.scratch = btf__calloc(&a, (size_t)threads * j.scratch_floats, sizeof(float));
    j.counts = btf__calloc(&a, K, sizeof *j.counts);
    int workers = threads < j.nv ? threads : j.nv; /* of the per-view pass */
    j.sums = btf__calloc(&a, (size_t)workers * K * nf, sizeof *j.sums);
    if (!exact) {
        j.z = btf__calloc(&a, n * (size_t)j.dims, sizeof(float));
        j.sample = btf__calloc(&a, j.ns * (size_t)f.count, sizeof(float));
    }
    if (!assign || !j.scratch || !j.counts || !j.sums || (!exact && (!j.z || !j.sample))) {
        r = btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                      "btf_material_mip_entries: out of memory for level %d of map %d", level, map);
        goto done;
    }
    uint64_t seed = btf__cz_mix(((uint64_t)map << 8) ^ (uint64_t)level);
    if (exact) {
        for (size_t t = 0; t < n; t++)
            assign[t] = (int)t;
        j.nc = (int)n;
    } else {
        if (!mip_project(&j, threads, seed)) {
            r = btf__fail(err, BTF_ERROR_BAD_VALUE,
                          "btf_material_mip_entries: a parameter of views %d to %d is not finite",
                          j.v0, j.v0 + j.nv - 1);
            goto done;
        }
        r = btf__cz_cluster(j.z, n, j.dims, info->entries, seed, threads, &a, assign, &j.nc, err);
        if (r != BTF_OK)
            goto done;
    }
    for (size_t t = 0; t < n; t++) {
        j.counts[assign[t]]++;
        indices[t] = (uint16_t)assign[t];
    }
    j.assign = assign;
    btf__parallel_for(workers, entry_worker, &j);
done:
    btf__free(&a, assign);
    btf__free(&a, j.scratch);
    btf__free(&a, j.counts);
    btf__free(&a, j.sums);
    btf__free(&a, j.z);
    btf__free(&a, j.sample);
    return r;
}
