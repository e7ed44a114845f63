/* btf_material_compress (btf_compress.h has the method): appearance
 * features, tree-structured splitting and Lloyd passes per index map, then per
 * view the fit of every codebook entry over its members and the refit of the
 * polynomial remap. */
#include "btf/btf_compress.h"
#include "compress/compress_internal.h"
#include "core/internal.h"
#include "core/parallel.h"
#include "fit/remap_internal.h"
#include "reference/colour_internal.h"

#include <float.h>
#include <math.h>
#include <stdatomic.h>
#include <string.h>
#include <time.h>

#define LLOYD_PASSES     3
#define LLOYD_CANDIDATES 8
#define LLOYD_MAX_K      2048
#define SPLIT_ITERATIONS 8
#define PCA_SAMPLES      4096

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- the work of one compression ---- */

typedef struct cz {
    const btf_material *in;
    btf_material *out;
    const btf_compress_info *info;
    btf_allocator a;
    int threads;
    int K;  /* asked for */
    int iv; /* index views */
    size_t N;
    int maps;
    int *map_k;   /* clusters per map */
    int **medoid; /* [map][entry]: texel nearest the entry's centroid */
    double progress_lo, progress_span;
    int steps_done, steps;
} cz;

static void report(cz *z) {
    if (z->info->progress)
        z->info->progress(z->info->progress_user,
                          z->progress_lo + z->progress_span * (double)z->steps_done /
                                               (double)(z->steps > 0 ? z->steps : 1));
}

/* ---- features of every texel of one map, projected ---- */

typedef struct texel_ctx {
    const btf_material *m;
    size_t t;
} texel_ctx;

static const float *texel_params_fn(const void *ctx, int view, int channel) {
    const texel_ctx *c = ctx;
    return btf_material_texel_params(c->m, view, c->t, channel);
}

typedef struct project_job {
    const btf_material *m;
    const btf__cz_features *f;
    const double *mean;
    const double *basis_t; /* count x dims: the components, transposed */
    int dims;
    size_t N;
    float *z; /* N x dims */
    int bad;  /* a non-finite feature */
} project_job;

static int project_worker(void *ctx, int w, int n) {
    project_job *j = ctx;
    size_t b, e;
    btf__parallel_range(j->N, w, n, &b, &e);
    float feat[BTF__CZ_MAX_FEATURES];
    for (size_t t = b; t < e; t++) {
        texel_ctx tc = {j->m, t};
        btf__cz_features_eval(j->m, j->f, texel_params_fn, &tc, feat);
        for (int k = 0; k < j->f->count; k++)
            if (!isfinite(feat[k]))
                return 1;
        /* the components' sums side by side, each over k in order */
        double s[BTF__CZ_DIMS] = {0};
        for (int k = 0; k < j->f->count; k++) {
            double x = feat[k] - j->mean[k];
            for (int d = 0; d < j->dims; d++)
                s[d] += j->basis_t[(size_t)k * BTF__CZ_DIMS + d] * x;
        }
        for (int d = 0; d < j->dims; d++)
            j->z[t * (size_t)j->dims + d] = (float)s[d];
    }
    return 0;
}

/* ---- tree-structured splitting ---- */

typedef struct cluster {
    size_t start, count; /* range of perm */
    double sse;          /* < 0: cannot be split */
} cluster;

typedef struct heap {
    int *item;
    int n;
    const cluster *cl;
} heap;

static bool heap_less(const heap *h, int a, int b) { /* a before b */
    double sa = h->cl[a].sse, sb = h->cl[b].sse;
    return sa > sb || (sa == sb && a < b);
}

static void heap_push(heap *h, int c) {
    int i = h->n++;
    h->item[i] = c;
    while (i > 0) {
        int p = (i - 1) / 2;
        if (!heap_less(h, h->item[i], h->item[p]))
            break;
        int t = h->item[i];
        h->item[i] = h->item[p];
        h->item[p] = t;
        i = p;
    }
}

static int heap_pop(heap *h) {
    int top = h->item[0];
    h->item[0] = h->item[--h->n];
    int i = 0;
    for (;;) {
        int l = 2 * i + 1, r = l + 1, best = i;
        if (l < h->n && heap_less(h, h->item[l], h->item[best]))
            best = l;
        if (r < h->n && heap_less(h, h->item[r], h->item[best]))
            best = r;
        if (best == i)
            break;
        int t = h->item[i];
        h->item[i] = h->item[best];
        h->item[best] = t;
        i = best;
    }
    return top;
}

static double dist2(const float *a, const float *b, int d) {
    double s = 0.0;
    for (int k = 0; k < d; k++) {
        double x = (double)a[k] - (double)b[k];
        s += x * x;
    }
    return s;
}

static double dist2d(const float *a, const double *b, int d) {
    double s = 0.0;
    for (int k = 0; k < d; k++) {
        double x = (double)a[k] - b[k];
        s += x * x;
    }
    return s;
}

/* The members of a cluster: their texels and, in the same order, their
 * projected features (row i at x + i * d), kept side by side so that the
 * passes over a cluster read memory in order. */
typedef struct cluster_rows {
    int *perm;
    float *x;
} cluster_rows;

/* dist2d of rows i0, i0 + 1, ... (at most four, below count; row i at
 * x + i * d) to c, into out; returns how many. Four rows are four
 * independent sums, each in dist2d's order (the same bits). */
static size_t dist2d_rows(const float *x, int d, size_t count, size_t i0, const double *c,
                          double out[4]) {
    if (count - i0 < 4) {
        for (size_t i = i0; i < count; i++)
            out[i - i0] = dist2d(x + i * d, c, d);
        return count - i0;
    }
    const float *x0 = x + i0 * d, *x1 = x0 + d, *x2 = x1 + d, *x3 = x2 + d;
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    for (int k = 0; k < d; k++) {
        double ck = c[k];
        double e0 = (double)x0[k] - ck, e1 = (double)x1[k] - ck;
        double e2 = (double)x2[k] - ck, e3 = (double)x3[k] - ck;
        s0 += e0 * e0;
        s1 += e1 * e1;
        s2 += e2 * e2;
        s3 += e3 * e3;
    }
    out[0] = s0;
    out[1] = s1;
    out[2] = s2;
    out[3] = s3;
    return 4;
}

/* mean and squared error of the count members */
static double range_stats(const float *x, int d, size_t count, double *mean) {
    for (int k = 0; k < d; k++)
        mean[k] = 0.0;
    for (size_t i = 0; i < count; i++)
        for (int k = 0; k < d; k++)
            mean[k] += x[i * d + k];
    for (int k = 0; k < d; k++)
        mean[k] /= (double)count;
    double sse = 0.0, e[4];
    for (size_t i = 0; i < count;) {
        size_t nb = dist2d_rows(x, d, count, i, mean, e);
        for (size_t q = 0; q < nb; q++)
            sse += e[q];
        i += nb;
    }
    return sse;
}

/* The member farthest from p (the first of equals; `at` where none is
 * farther than -1); dist2 is dist2d against p in double. */
static size_t farthest(const float *x, int d, size_t count, const float *p, size_t at,
                       double *best) {
    double pd[BTF__CZ_DIMS], e[4];
    for (int k = 0; k < d; k++)
        pd[k] = (double)p[k];
    *best = -1.0;
    for (size_t i = 0; i < count;) {
        size_t nb = dist2d_rows(x, d, count, i, pd, e);
        for (size_t q = 0; q < nb; q++, i++)
            if (e[q] > *best) {
                *best = e[q];
                at = i;
            }
    }
    return at;
}

/* Splits the count members m in place into two non-empty halves by 2-means
 * (tmp: room for as many); returns the size of the first, or 0 when the
 * members cannot be told apart. */
static size_t split_range(cluster_rows m, cluster_rows tmp, int d, unsigned char *side,
                          size_t count, uint64_t seed) {
    const float *x = m.x;
    uint64_t s = btf__cz_mix(seed);
    size_t r = (size_t)(s % count);
    double best;
    size_t ia = farthest(x, d, count, x + r * d, r, &best);
    size_t ib = farthest(x, d, count, x + ia * d, ia, &best);
    if (!(best > 0.0))
        return 0;
    double ca[BTF__CZ_DIMS], cb[BTF__CZ_DIMS];
    for (int k = 0; k < d; k++) {
        ca[k] = x[ia * d + k];
        cb[k] = x[ib * d + k];
    }
    size_t na = 0;
    for (int it = 0; it < SPLIT_ITERATIONS; it++) {
        double sa[BTF__CZ_DIMS] = {0}, sb[BTF__CZ_DIMS] = {0};
        size_t nna = 0, changed = 0;
        for (size_t i = 0; i < count;) {
            double ea[4], eb[4];
            size_t nb = dist2d_rows(x, d, count, i, ca, ea);
            dist2d_rows(x, d, count, i, cb, eb);
            for (size_t q = 0; q < nb; q++, i++) {
                const float *p = x + i * d;
                unsigned char to = ea[q] <= eb[q] ? 0 : 1;
                if (it == 0 || to != side[i])
                    changed++;
                side[i] = to;
                double *acc = to ? sb : sa;
                for (int k = 0; k < d; k++)
                    acc[k] += p[k];
                nna += !to;
            }
        }
        na = nna;
        if (na == 0 || na == count)
            return 0;
        for (int k = 0; k < d; k++) {
            ca[k] = sa[k] / (double)na;
            cb[k] = sb[k] / (double)(count - na);
        }
        if (!changed)
            break;
    }
    /* stable partition by side */
    size_t ja = 0, jb = na;
    for (size_t i = 0; i < count; i++) {
        size_t to = side[i] ? jb++ : ja++;
        tmp.perm[to] = m.perm[i];
        memcpy(tmp.x + to * d, x + i * d, (size_t)d * sizeof *x);
    }
    memcpy(m.perm, tmp.perm, count * sizeof *m.perm);
    memcpy(m.x, tmp.x, count * (size_t)d * sizeof *m.x);
    return na;
}

typedef struct assign_job {
    const float *z;
    int d;
    size_t N;
    const float *cent; /* K x d */
    const int *cand;   /* K x LLOYD_CANDIDATES */
    int ncand;
    int *assign;
} assign_job;

static int assign_worker(void *ctx, int w, int n) {
    assign_job *j = ctx;
    size_t b, e;
    btf__parallel_range(j->N, w, n, &b, &e);
    for (size_t t = b; t < e; t++) {
        const float *p = j->z + t * (size_t)j->d;
        int cur = j->assign[t];
        int best = cur;
        double bd = dist2(p, j->cent + (size_t)cur * j->d, j->d);
        for (int i = 0; i < j->ncand; i++) {
            int c = j->cand[(size_t)cur * j->ncand + i];
            if (c == cur)
                continue;
            double e2 = dist2(p, j->cent + (size_t)c * j->d, j->d);
            if (e2 < bd || (e2 == bd && c < best)) {
                bd = e2;
                best = c;
            }
        }
        j->assign[t] = best;
    }
    return 0;
}

/* The buffers of one map's clustering (K clusters at most, N texels). */
typedef struct map_work {
    int g, K, dims;
    int threads; /* of its parallel passes */
    btf__cz_features f;
    float *zz;           /* N x dims: projected features */
    float *zp, *ztmp;    /* N x dims: zz in the order of perm, and room for a partition */
    int *perm;           /* N: texels, grouped by cluster */
    int *tmp;            /* N */
    int *assign;         /* N: cluster of each texel */
    unsigned char *side; /* N */
    cluster *cl;         /* K */
    int *hitem;          /* K + 1 */
    float *cent;         /* K x dims */
    double *sums;        /* K x dims */
    size_t *counts;      /* K */
    int *remap_id;       /* K */
    int *medoid;         /* K */
    double *mbest;       /* K */
    int *cand;           /* nc x LLOYD_CANDIDATES, made by the first Lloyd pass */
    float *sample;       /* the texels of the PCA x BTF__CZ_MAX_FEATURES */
    bool no_sample;      /* btf__cz_cluster: no PCA sample */
} map_work;

/* The buffers of one map's clustering, for any map (dims at most
 * BTF__CZ_DIMS): a worker keeps them from map to map, cluster_map resets what
 * a map reads before it writes. */
static bool map_work_alloc(cz *z, map_work *w) {
    size_t N = z->N, K = (size_t)w->K, dims = BTF__CZ_DIMS;
    w->zz = btf__calloc(&z->a, N * dims, sizeof(float));
    w->zp = btf__calloc(&z->a, N * dims, sizeof(float));
    w->ztmp = btf__calloc(&z->a, N * dims, sizeof(float));
    w->perm = btf__calloc(&z->a, N, sizeof(int));
    w->tmp = btf__calloc(&z->a, N, sizeof(int));
    w->assign = btf__calloc(&z->a, N, sizeof(int));
    w->side = btf__calloc(&z->a, N, 1);
    w->cl = btf__calloc(&z->a, K, sizeof *w->cl);
    w->hitem = btf__calloc(&z->a, K + 1, sizeof(int));
    w->cent = btf__calloc(&z->a, K * dims, sizeof(float));
    w->sums = btf__calloc(&z->a, K * dims, sizeof(double));
    w->counts = btf__calloc(&z->a, K, sizeof(size_t));
    w->remap_id = btf__calloc(&z->a, K, sizeof(int));
    w->mbest = btf__calloc(&z->a, K, sizeof(double));
    size_t stride = N > PCA_SAMPLES ? N / PCA_SAMPLES : 1, ns = (N + stride - 1) / stride;
    /* the PCA sample: not for btf__cz_cluster, whose points come projected */
    if (!w->no_sample)
        w->sample = btf__calloc(&z->a, ns * BTF__CZ_MAX_FEATURES, sizeof(float));
    return w->zz && w->zp && w->ztmp && w->perm && w->tmp && w->assign && w->side && w->cl &&
           w->hitem && w->cent && w->sums && w->counts && w->remap_id && w->mbest &&
           (w->sample || w->no_sample);
}

/* The small per-entry buffers as a fresh allocation leaves them, a fresh
 * medoid table (handed to z->medoid by keep_clusters), no candidates; the
 * per-texel buffers are written before they are read. */
static bool map_work_reset(cz *z, map_work *w) {
    size_t K = (size_t)w->K, dims = BTF__CZ_DIMS;
    memset(w->cl, 0, K * sizeof *w->cl);
    memset(w->hitem, 0, (K + 1) * sizeof *w->hitem);
    memset(w->cent, 0, K * dims * sizeof *w->cent);
    memset(w->sums, 0, K * dims * sizeof *w->sums);
    memset(w->counts, 0, K * sizeof *w->counts);
    memset(w->remap_id, 0, K * sizeof *w->remap_id);
    memset(w->mbest, 0, K * sizeof *w->mbest);
    btf__free(&z->a, w->cand);
    w->cand = NULL;
    btf__free(&z->a, w->medoid);
    w->medoid = btf__calloc(&z->a, K, sizeof(int));
    return w->medoid != NULL;
}

static void map_work_free(cz *z, map_work *w) {
    btf__free(&z->a, w->zz);
    btf__free(&z->a, w->zp);
    btf__free(&z->a, w->ztmp);
    btf__free(&z->a, w->perm);
    btf__free(&z->a, w->tmp);
    btf__free(&z->a, w->assign);
    btf__free(&z->a, w->side);
    btf__free(&z->a, w->cl);
    btf__free(&z->a, w->hitem);
    btf__free(&z->a, w->cent);
    btf__free(&z->a, w->sums);
    btf__free(&z->a, w->counts);
    btf__free(&z->a, w->remap_id);
    btf__free(&z->a, w->medoid);
    btf__free(&z->a, w->mbest);
    btf__free(&z->a, w->cand);
    btf__free(&z->a, w->sample);
}

/* PCA of a sample of the texels' features, then every texel projected into w->zz. */
static btf_result project_map(cz *z, map_work *w, float *sample, size_t stride, size_t ns, int v0,
                              int nv, btf_error *err) {
    const btf_material *m = z->in;
    double mean[BTF__CZ_MAX_FEATURES], basis[BTF__CZ_DIMS * BTF__CZ_MAX_FEATURES];
    for (size_t i = 0; i < ns; i++) {
        texel_ctx tc = {m, i * stride};
        btf__cz_features_eval(m, &w->f, texel_params_fn, &tc, sample + i * (size_t)w->f.count);
    }
    btf__cz_pca(sample, NULL, ns, w->f.count, w->dims, z->info->seed + (uint64_t)w->g, mean, basis);
    double basis_t[BTF__CZ_MAX_FEATURES * BTF__CZ_DIMS];
    for (int d = 0; d < w->dims; d++)
        for (int k = 0; k < w->f.count; k++)
            basis_t[(size_t)k * BTF__CZ_DIMS + d] = basis[(size_t)d * w->f.count + k];
    project_job pj = {m, &w->f, mean, basis_t, w->dims, z->N, w->zz, 0};
    if (btf__parallel_for(w->threads, project_worker, &pj) != 0)
        return btf__fail(err, BTF_ERROR_BAD_VALUE,
                         "compress: a parameter of views %d to %d is not finite", v0, v0 + nv - 1);
    return BTF_OK;
}

/* Marks cluster c unsplittable where it is too small or has no spread, else queues it. */
static void queue_cluster(heap *h, cluster *cl, int c) {
    if (cl[c].count < 2 || !(cl[c].sse > 0.0))
        cl[c].sse = -1.0;
    else
        heap_push(h, c);
}

/* The members perm[start ..] of cluster c, with their features. */
static cluster_rows cluster_members(const map_work *w, size_t start) {
    return (cluster_rows){w->perm + start, w->zp + start * (size_t)w->dims};
}

/* Splits the cluster of largest SSE until K clusters; fills w->assign, returns their count. */
static int tree_split(cz *z, map_work *w) {
    size_t N = z->N;
    int dims = w->dims;
    cluster *cl = w->cl;
    for (size_t t = 0; t < N; t++)
        w->perm[t] = (int)t;
    memcpy(w->zp, w->zz, N * (size_t)dims * sizeof *w->zp);
    cluster_rows tmp = {w->tmp, w->ztmp};
    double cm[BTF__CZ_DIMS];
    int nc = 1;
    cl[0].start = 0;
    cl[0].count = N;
    cl[0].sse = range_stats(w->zp, dims, N, cm);
    if (!(cl[0].sse > 0.0) || N < 2)
        cl[0].sse = -1.0;
    heap h = {w->hitem, 0, cl};
    if (cl[0].sse >= 0.0)
        heap_push(&h, 0);
    while (nc < w->K && h.n > 0) {
        int c = heap_pop(&h);
        size_t na =
            split_range(cluster_members(w, cl[c].start), tmp, dims, w->side, cl[c].count,
                        z->info->seed * 0x100000001b3ull + (uint64_t)w->g * 65537u + (uint64_t)c);
        if (na == 0) {
            cl[c].sse = -1.0;
            continue;
        }
        int c2 = nc++;
        cl[c2].start = cl[c].start + na;
        cl[c2].count = cl[c].count - na;
        cl[c].count = na;
        cl[c].sse = range_stats(cluster_members(w, cl[c].start).x, dims, cl[c].count, cm);
        cl[c2].sse = range_stats(cluster_members(w, cl[c2].start).x, dims, cl[c2].count, cm);
        queue_cluster(&h, cl, c);
        queue_cluster(&h, cl, c2);
    }
    for (int c = 0; c < nc; c++)
        for (size_t i = 0; i < cl[c].count; i++)
            w->assign[w->perm[cl[c].start + i]] = c;
    return nc;
}

/* w->cent and w->counts from w->assign. */
static void update_centroids(const cz *z, map_work *w, int nc) {
    int dims = w->dims;
    memset(w->sums, 0, (size_t)nc * (size_t)dims * sizeof *w->sums);
    memset(w->counts, 0, (size_t)nc * sizeof *w->counts);
    for (size_t t = 0; t < z->N; t++) {
        int c = w->assign[t];
        w->counts[c]++;
        for (int k = 0; k < dims; k++)
            w->sums[(size_t)c * dims + k] += w->zz[t * (size_t)dims + k];
    }
    for (int c = 0; c < nc; c++)
        if (w->counts[c])
            for (int k = 0; k < dims; k++)
                w->cent[(size_t)c * dims + k] =
                    (float)(w->sums[(size_t)c * dims + k] / (double)w->counts[c]);
}

/* each centroid's ncand nearest (itself first), by insertion */
static void nearest_centroids(const map_work *w, int nc, int ncand) {
    int dims = w->dims;
    for (int c = 0; c < nc; c++) {
        double bd[LLOYD_CANDIDATES];
        int bi[LLOYD_CANDIDATES], have = 0;
        for (int o = 0; o < nc; o++) {
            double e2 = dist2(w->cent + (size_t)c * dims, w->cent + (size_t)o * dims, dims);
            if (o == c)
                e2 = -1.0;
            if (have == ncand && e2 >= bd[have - 1])
                continue;
            int p = have < ncand ? have++ : ncand - 1;
            while (p > 0 && bd[p - 1] > e2) {
                bd[p] = bd[p - 1];
                bi[p] = bi[p - 1];
                p--;
            }
            bd[p] = e2;
            bi[p] = o;
        }
        memcpy(w->cand + (size_t)c * ncand, bi, (size_t)ncand * sizeof(int));
    }
}

/* centroids, then Lloyd passes among each centroid's nearest */
static btf_result lloyd(cz *z, map_work *w, int nc, btf_error *err) {
    for (int pass = 0;; pass++) {
        update_centroids(z, w, nc);
        if (pass == LLOYD_PASSES || nc < 2 || nc > LLOYD_MAX_K)
            return BTF_OK;
        int ncand = nc < LLOYD_CANDIDATES ? nc : LLOYD_CANDIDATES;
        if (!w->cand) {
            w->cand = btf__calloc(&z->a, (size_t)nc * (size_t)ncand, sizeof(int));
            if (!w->cand)
                return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "compress: out of memory");
        }
        nearest_centroids(w, nc, ncand);
        assign_job aj = {w->zz, w->dims, z->N, w->cent, w->cand, ncand, w->assign};
        btf__parallel_for(w->threads, assign_worker, &aj);
    }
}

/* drop empty clusters (numbering kept in order) and find medoids; writes map g's indices */
static void keep_clusters(cz *z, map_work *w, int nc) {
    int g = w->g, dims = w->dims, kept = 0;
    for (int c = 0; c < nc; c++)
        w->remap_id[c] = w->counts[c] ? kept++ : -1;
    for (int c = 0; c < kept; c++)
        w->mbest[c] = DBL_MAX;
    for (size_t t = 0; t < z->N; t++) {
        int c = w->assign[t], e = w->remap_id[c];
        double e2 = dist2(w->zz + t * (size_t)dims, w->cent + (size_t)c * dims, dims);
        if (e2 < w->mbest[e]) {
            w->mbest[e] = e2;
            w->medoid[e] = (int)t;
        }
        z->out->indices[g][t] = (uint16_t)e;
    }
    z->map_k[g] = kept;
    z->medoid[g] = w->medoid;
    w->medoid = NULL;
}

/* Clusters map g's texels in w (map_work_alloc's buffers; its K and
 * thread count set): out->indices[g] and z->medoid[g], z->map_k[g]. */
static btf_result cluster_map(cz *z, map_work *w, int g, btf_error *err) {
    const btf_material *m = z->in;
    size_t N = z->N;
    int v0 = g * z->iv, nv = m->n_views - v0 < z->iv ? m->n_views - v0 : z->iv;
    w->g = g;
    btf__cz_features_choose(m, v0, nv, &w->f);
    w->dims = w->f.count < BTF__CZ_DIMS ? w->f.count : BTF__CZ_DIMS;
    size_t stride = N > PCA_SAMPLES ? N / PCA_SAMPLES : 1;
    size_t ns = (N + stride - 1) / stride;
    if (!map_work_reset(z, w))
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "compress: out of memory clustering map %d",
                         g);
    btf_result r = project_map(z, w, w->sample, stride, ns, v0, nv, err);
    int nc = r == BTF_OK ? tree_split(z, w) : 0;
    if (r == BTF_OK)
        r = lloyd(z, w, nc, err);
    if (r == BTF_OK)
        keep_clusters(z, w, nc);
    return r;
}

/* btf__cz_cluster (compress_internal.h): the same splitting and Lloyd passes
 * on points of the caller's, as one map of seed `seed` and index 0. */
btf_result btf__cz_cluster(const float *x, size_t n, int dims, int k, uint64_t seed, int threads,
                           const btf_allocator *a, int *assign, int *count, btf_error *err) {
    btf_compress_info info = {.seed = seed};
    cz z = {.info = &info, .a = btf__allocator_copy(a), .N = n};
    map_work w = {.K = k, .threads = threads > 0 ? threads : 1, .dims = dims, .no_sample = true};
    btf_result r = BTF_OK;
    if (!map_work_alloc(&z, &w) || !map_work_reset(&z, &w))
        r = btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "clustering %zu points: out of memory", n);
    int nc = 0;
    if (r == BTF_OK) {
        memcpy(w.zz, x, n * (size_t)dims * sizeof *x);
        nc = tree_split(&z, &w);
        r = lloyd(&z, &w, nc, err);
    }
    if (r == BTF_OK) { /* empty clusters dropped, numbering kept in order */
        int kept = 0;
        for (int c = 0; c < nc; c++)
            w.remap_id[c] = w.counts[c] ? kept++ : -1;
        for (size_t t = 0; t < n; t++)
            assign[t] = w.remap_id[w.assign[t]];
        *count = kept;
    }
    map_work_free(&z, &w);
    return r;
}

/* ---- per view: fit every entry, refit the remap ----
 * Everything per view is image-major (image i = l * 3 + c, N texels each):
 * the passes over the texels of one image then read memory in order. */

typedef struct view_job {
    cz *z;
    int view, map, K;
    int first; /* entries [first, K) are fitted */
    const uint16_t *idx;
    const size_t *count;          /* K: members of each entry */
    const float *samples;         /* dataset view (texel-major), NULL: the material's own values */
    float *ximg;                  /* images x N: the dataset's samples (NULL without) */
    float *yimg;                  /* images x N: the uncompressed material's base values,
                                     remapped by image_worker */
    double *sums;                 /* K x images: sums of the targets over each entry's members */
    float *codebook;              /* K x 3 x n_params */
    float *table;                 /* images x K: base values of the entries */
    float *rtable;                /* images x K: ... remapped (image_worker) */
    double *img_abs;              /* per image: sum |X - M(Y)| kept */
    double *img_before;           /* ... with the old remap */
    double *img_orig;             /* ... of the uncompressed material (dataset only) */
    double *img_sq, *img_orig_sq; /* the squared errors of img_abs and img_orig */
    int *img_refit;               /* 1 where the refitted remap was kept */
    btf_colour_score colour[2][BTF__MAX_THREADS]; /* result, uncompressed */
    btf_lafortune_fitter *fitters[BTF__MAX_THREADS];
    btf_linear_fitter *linear;
    btf_error errs[BTF__MAX_THREADS];
    float *scratch[BTF__MAX_THREADS]; /* each worker's: max(3 N, images x TEXEL_BLOCK) floats */
} view_job;

static bool is_laf(const btf_material *m) {
    return m->model == BTF_MODEL_LAFORTUNE || m->model == BTF_MODEL_LAFORTUNE_POLY;
}

#define TEXEL_BLOCK 64

/* yimg (and ximg) of the view, blocks of texels at a time */
static int images_worker(void *ctx, int w, int n) {
    view_job *j = ctx;
    const btf_material *m = j->z->in;
    const int L = m->n_lights, I = 3 * L;
    const size_t N = j->z->N;
    size_t nb = (N + TEXEL_BLOCK - 1) / TEXEL_BLOCK, b, e;
    btf__parallel_range(nb, w, n, &b, &e);
    float *vals = j->scratch[w];
    for (size_t blk = b; blk < e; blk++) {
        size_t t0 = blk * TEXEL_BLOCK, t1 = t0 + TEXEL_BLOCK < N ? t0 + TEXEL_BLOCK : N;
        for (size_t t = t0; t < t1; t++)
            btf__cz_texel_values(m, btf_material_texel_params(m, j->view, t, 0), NULL, L,
                                 vals + (t - t0) * (size_t)I);
        for (int l = 0; l < L; l++)
            for (int c = 0; c < 3; c++) {
                float *o = j->yimg + ((size_t)l * 3 + (size_t)c) * N;
                for (size_t t = t0; t < t1; t++)
                    o[t] = vals[(t - t0) * (size_t)I + (size_t)c * L + (size_t)l];
            }
        if (j->samples)
            for (int l = 0; l < L; l++)
                for (int c = 0; c < 3; c++) {
                    float *o = j->ximg + ((size_t)l * 3 + (size_t)c) * N;
                    for (size_t t = t0; t < t1; t++)
                        o[t] = j->samples[(t * 3 + (size_t)c) * (size_t)L + (size_t)l];
                }
    }
    return 0;
}

/* sums[e][i] over the images each worker owns, texels in order */
static int sums_worker(void *ctx, int w, int n) {
    view_job *j = ctx;
    const int I = 3 * j->z->in->n_lights;
    const size_t N = j->z->N;
    size_t b, e;
    btf__parallel_range((size_t)I, w, n, &b, &e);
    const float *src = j->samples ? j->ximg : j->yimg;
    for (size_t i = b; i < e; i++) {
        const float *x = src + i * N;
        for (int en = 0; en < j->K; en++)
            j->sums[(size_t)en * I + i] = 0.0;
        for (size_t t = 0; t < N; t++)
            j->sums[(size_t)j->idx[t] * I + i] += x[t];
    }
    return 0;
}

static double entry_sse(const btf_material *m, const float *p, const double *mean, float *vals) {
    int L = m->n_lights;
    btf__cz_texel_values(m, p, NULL, L, vals);
    double s = 0.0;
    for (int c = 0; c < 3; c++)
        for (int l = 0; l < L; l++) {
            double x = vals[(size_t)c * L + l] - mean[(size_t)l * 3 + c];
            s += x * x;
        }
    return s;
}

/* The entry of a diffuse material (btf_material.diffuse): the medoid's lobe
 * directions and exponents, the diffuse term's (0, 0, 1, E) among them, kept
 * exactly, and the albedos of every lobe and channel refitted to the
 * members' mean (pre-remap values, light l channel c at mean[l * 3 + c]) by
 * non-negative least squares (coordinate descent on the normal equations,
 * from the medoid's albedos). */
static void refit_albedos(const btf_material *m, const float *medp, const double *mean,
                          float *out) {
    const int J = m->lobes, L = m->n_lights, P = m->n_params;
    memcpy(out, medp, 3 * (size_t)P * sizeof(float));
    double G[BTF_MAX_LOBES][BTF_MAX_LOBES] = {{0}}, b[3][BTF_MAX_LOBES] = {{0}};
    for (int l = 0; l < L; l++) {
        const btf_direction *u = &m->light_dirs[l];
        const float ux = (float)u->x, uy = (float)u->y, uz = (float)u->z;
        double B[BTF_MAX_LOBES];
        for (int k = 0; k < J; k++) { /* btf__cz_texel_values' arithmetic */
            const float *q = medp + BTF_LAFORTUNE_PARAMS * k;
            const float c = q[1] * ux + q[2] * uy + q[3] * uz;
            B[k] = c > 0.0f ? (double)powf(c, q[4]) : 0.0;
        }
        for (int k = 0; k < J; k++) {
            for (int i = 0; i < J; i++)
                G[k][i] += B[k] * B[i];
            for (int c = 0; c < 3; c++)
                b[c][k] += B[k] * mean[(size_t)l * 3 + (size_t)c];
        }
    }
    const double rho_max = m->precision == BTF_PRECISION_HALF ? 65504.0 : 3.0e38;
    for (int c = 0; c < 3; c++) {
        double rho[BTF_MAX_LOBES];
        for (int k = 0; k < J; k++)
            rho[k] = medp[(size_t)c * P + BTF_LAFORTUNE_PARAMS * k];
        for (int sweep = 0; sweep < 64; sweep++)
            for (int k = 0; k < J; k++) {
                if (!(G[k][k] > 0.0))
                    continue;
                double r = b[c][k];
                for (int i = 0; i < J; i++)
                    if (i != k)
                        r -= G[k][i] * rho[i];
                r /= G[k][k];
                rho[k] = r > 0.0 ? (r < rho_max ? r : rho_max) : 0.0;
            }
        for (int k = 0; k < J; k++)
            out[(size_t)c * P + BTF_LAFORTUNE_PARAMS * k] = (float)rho[k];
    }
}

/* The entry of a diffuse material, from its medoid: the albedos refitted
 * (refit_albedos), then, while that lowers the error, the other lobes fitted
 * by the thread's Lafortune fitter (of lobes - 1 lobes, NULL with too few
 * lights) to the members' mean less the diffuse term, and the albedos again.
 * y, vals: 3 * n_lights floats of scratch. Nonzero on a failed fit. */
static int refit_diffuse_entry(view_job *j, int w, const float *medp, const double *mean, float *y,
                               float *vals, float *out) {
    const btf_material *m = j->z->in;
    const int L = m->n_lights, P = m->n_params, dl = BTF_LAFORTUNE_PARAMS * (m->lobes - 1);
    refit_albedos(m, medp, mean, out);
    if (!j->fitters[w])
        return 0;
    float cand[3 * BTF_MAX_LOBES * BTF_LAFORTUNE_PARAMS];
    double best = entry_sse(m, out, mean, vals);
    for (int round = 0; round < 2; round++) {
        for (int l = 0; l < L; l++) {
            const float uz = (float)m->light_dirs[l].z;
            const float g = uz > 0.0f ? powf(uz, (float)m->diffuse) : 0.0f;
            for (int c = 0; c < 3; c++)
                y[(size_t)c * L + l] =
                    (float)(mean[(size_t)l * 3 + c] - (double)(out[(size_t)c * P + dl] * g));
        }
        btf_lafortune_fit fit[3];
        if (btf_lafortune_fitter_fit_rgb(j->fitters[w], y, fit, &j->errs[w]) != BTF_OK)
            return 1;
        memcpy(cand, out, 3 * (size_t)P * sizeof(float));
        for (int c = 0; c < 3; c++)
            memcpy(cand + (size_t)c * P, fit[c].params, (size_t)dl * sizeof(float));
        bool finite = true;
        for (int k = 0; k < 3 * P; k++)
            finite = finite && isfinite(cand[k]);
        if (!finite)
            break;
        float next[3 * BTF_MAX_LOBES * BTF_LAFORTUNE_PARAMS];
        refit_albedos(m, cand, mean, next);
        const double e = entry_sse(m, next, mean, vals);
        if (!(e < best))
            break;
        best = e;
        memcpy(out, next, 3 * (size_t)P * sizeof(float));
    }
    return 0;
}

static int entry_worker(void *ctx, int w, int n) {
    view_job *j = ctx;
    const btf_material *m = j->z->in;
    int L = m->n_lights, P = m->n_params, I = 3 * L;
    size_t b, e;
    btf__parallel_range((size_t)(j->K - j->first), w, n, &b, &e);
    b += (size_t)j->first;
    e += (size_t)j->first;
    double *mean = btf__calloc(&j->z->a, (size_t)I, sizeof(double));
    float *y = btf__calloc(&j->z->a, (size_t)I, sizeof(float));
    float *vals = btf__calloc(&j->z->a, (size_t)I, sizeof(float));
    float cand[3 * BTF_MAX_LOBES * BTF_LAFORTUNE_PARAMS > 3 * BTF_HSH_COEFFS
                   ? 3 * BTF_MAX_LOBES * BTF_LAFORTUNE_PARAMS
                   : 3 * BTF_HSH_COEFFS];
    int rc = 0;
    if (!mean || !y || !vals) {
        btf__fail(&j->errs[w], BTF_ERROR_OUT_OF_MEMORY, "compress: out of memory");
        rc = 1;
    }
    for (size_t en = b; en < e && !rc; en++) {
        float *out = j->codebook + en * 3 * (size_t)P;
        size_t members = j->count[en];
        if (members == 0) { /* an entry of a map with fewer clusters: unused */
            memcpy(out, j->codebook, 3 * (size_t)P * sizeof(float));
            continue;
        }
        size_t med = (size_t)j->z->medoid[j->map][en];
        float *medp = cand;
        memcpy(medp, btf_material_texel_params(m, j->view, med, 0), 3 * (size_t)P * sizeof(float));
        if (members == 1 && !j->samples) { /* one member: exact */
            memcpy(out, medp, 3 * (size_t)P * sizeof(float));
            continue;
        }
        double inv = 1.0 / (double)members;
        for (int i = 0; i < I; i++)
            mean[i] = j->sums[en * (size_t)I + (size_t)i] * inv;
        /* the fitters take channel c's samples at y + c * L */
        for (int l = 0; l < L; l++)
            for (int c = 0; c < 3; c++)
                y[(size_t)c * L + l] = (float)mean[(size_t)l * 3 + c];
        if (!is_laf(m)) {
            for (int c = 0; c < 3; c++)
                btf_linear_fitter_fit(j->linear, y + (size_t)c * L, out + (size_t)c * P);
            continue;
        }
        if (m->diffuse > 0.0) {
            /* the diffuse term must stay (0, 0, 1, E), which the free fit would move */
            if (refit_diffuse_entry(j, w, medp, mean, y, vals, out)) {
                rc = 1;
                break;
            }
        } else {
            btf_lafortune_fit fit[3];
            btf_result r = BTF_OK;
            if (m->lobe_shape == BTF_LOBE_SHAPE_SHARED)
                r = btf_lafortune_fitter_fit_rgb(j->fitters[w], y, fit, &j->errs[w]);
            else
                for (int c = 0; c < 3 && r == BTF_OK; c++)
                    r = btf_lafortune_fitter_fit(j->fitters[w], y + (size_t)c * L, &fit[c],
                                                 &j->errs[w]);
            if (r != BTF_OK) {
                rc = 1;
                break;
            }
            for (int c = 0; c < 3; c++)
                memcpy(out + (size_t)c * P, fit[c].params, (size_t)P * sizeof(float));
        }
        /* keep the medoid where it is the closer of the two */
        bool finite = true;
        for (int k = 0; k < 3 * P; k++)
            finite = finite && isfinite(out[k]);
        if (!finite || entry_sse(m, medp, mean, vals) < entry_sse(m, out, mean, vals))
            memcpy(out, medp, 3 * (size_t)P * sizeof(float));
    }
    btf__free(&j->z->a, mean);
    btf__free(&j->z->a, y);
    btf__free(&j->z->a, vals);
    return rc;
}

static int table_worker(void *ctx, int w, int n) {
    view_job *j = ctx;
    const btf_material *m = j->z->in;
    int L = m->n_lights, P = m->n_params;
    size_t b, e;
    btf__parallel_range((size_t)j->K, w, n, &b, &e);
    float *vals = btf__calloc(&j->z->a, (size_t)3 * L, sizeof(float));
    if (!vals) {
        btf__fail(&j->errs[w], BTF_ERROR_OUT_OF_MEMORY, "compress: out of memory");
        return 1;
    }
    for (size_t en = b; en < e; en++) {
        btf__cz_texel_values(m, j->codebook + en * 3 * (size_t)P, NULL, L, vals);
        for (int l = 0; l < L; l++)
            for (int c = 0; c < 3; c++)
                j->table[((size_t)l * 3 + (size_t)c) * (size_t)j->K + en] = vals[(size_t)c * L + l];
    }
    btf__free(&j->z->a, vals);
    return 0;
}

typedef float cz_v4f __attribute__((vector_size(16)));
typedef int cz_v4i __attribute__((vector_size(16)));

/* btf_remap_eval on four values: its float operations in its order (the
 * same bits), SSE2 on x86-64. */
static inline cz_v4f remap_eval4(const float *coeffs, int degree, float lo, float span, cz_v4f y) {
    const cz_v4f zero = {0.0f, 0.0f, 0.0f, 0.0f}, one = {1.0f, 1.0f, 1.0f, 1.0f};
    const cz_v4f vlo = {lo, lo, lo, lo}, vspan = {span, span, span, span};
    cz_v4f s = (y - vlo) / vspan;
    s = (cz_v4f)((cz_v4i)s & (s > zero)); /* NaN and s <= 0: 0 */
    cz_v4i big = s > one;
    s = (cz_v4f)(((cz_v4i)s & ~big) | ((cz_v4i)one & big));
    const float top = coeffs[degree];
    cz_v4f v = {top, top, top, top};
    for (int j = degree - 1; j >= 0; j--) {
        const float cj = coeffs[j];
        v = v * s + (cz_v4f){cj, cj, cj, cj};
    }
    return v;
}

/* out[t] = btf__cz_remap(m, view, l, c, in[t]) for t < n (in == out allowed),
 * the image's coefficients looked up once. */
static void remap_values(const btf_material *m, int view, int l, int c, const float *in, float *out,
                         size_t n) {
    if (m->model != BTF_MODEL_LAFORTUNE_POLY || m->poly_degree <= 0 || !m->poly || !m->poly_range) {
        if (in != out)
            memcpy(out, in, n * sizeof *out);
        return;
    }
    size_t i = btf_material_image_index(m, view, l, c), t = 0;
    const int D = m->poly_degree;
    const float *coeffs = m->poly + i * (size_t)(D + 1);
    float lo = m->poly_range[2 * i], hi = m->poly_range[2 * i + 1];
    if (hi > lo)
        for (; t + 4 <= n; t += 4) {
            cz_v4f y;
            memcpy(&y, in + t, sizeof y);
            y = remap_eval4(coeffs, D, lo, hi - lo, y);
            memcpy(out + t, &y, sizeof y);
        }
    for (; t < n; t++)
        out[t] = btf_remap_eval(coeffs, D, lo, hi, in[t]);
}

/* [lo, hi] widened to v (NaN leaves it as it is) */
static inline void widen(float *lo, float *hi, float v) {
    *lo = v < *lo ? v : *lo;
    *hi = v > *hi ? v : *hi;
}

/* Image im's quantised values Y and target X, the uncompressed material's
 * error against the images (dataset only), and the ranges of Y and X. The
 * uncompressed values yimg are remapped in place (the colour score reads
 * them so). */
static void image_values(view_job *j, size_t im, float *Y, float *X, float range[4]) {
    const btf_material *m = j->z->in;
    const size_t N = j->z->N;
    const float *tab = j->table + im * (size_t)j->K;
    float *mo = j->yimg + im * N;
    remap_values(m, j->view, (int)(im / 3), (int)(im % 3), mo, mo, N);
    const float *xs = j->samples ? j->ximg + im * N : mo;
    double orig = 0.0, orig_sq = 0.0;
    float ylo = FLT_MAX, yhi = -FLT_MAX, xlo = FLT_MAX, xhi = -FLT_MAX;
    for (size_t t = 0; t < N; t++) {
        float y = tab[j->idx[t]];
        float x = xs[t];
        if (j->samples) {
            double d = (double)x - (double)mo[t];
            orig += fabs(d);
            orig_sq += d * d;
        }
        Y[t] = y;
        X[t] = x;
        widen(&ylo, &yhi, y);
        widen(&xlo, &xhi, x);
    }
    j->img_orig[im] = orig;
    j->img_orig_sq[im] = orig_sq;
    range[0] = ylo;
    range[1] = yhi;
    range[2] = xlo;
    range[3] = xhi;
}

/* The error of the old remap (out->poly holds the input's) on image im's
 * quantised values: the entries' remapped values rtable, looked up. */
static void image_before(view_job *j, size_t im, const float *X) {
    const size_t N = j->z->N, K = (size_t)j->K;
    float *rt = j->rtable + im * K;
    remap_values(j->z->out, j->view, (int)(im / 3), (int)(im % 3), j->table + im * K, rt, K);
    double before = 0.0, before_sq = 0.0;
    for (size_t t = 0; t < N; t++) {
        double d = (double)X[t] - (double)rt[j->idx[t]];
        before += fabs(d);
        before_sq += d * d;
    }
    j->img_before[im] = before;
    j->img_abs[im] = before;
    j->img_sq[im] = before_sq;
    j->img_refit[im] = 0;
}

/* The remap of image im fitted again on (Y, X); kept where it is closer. */
static void image_refit(view_job *j, size_t im, const float *Y, const float *X,
                        const float range[4]) {
    const btf_material *m = j->z->in;
    btf_material *out = j->z->out;
    int D = m->poly_degree, l = (int)(im / 3), c = (int)(im % 3);
    float coeffs[BTF_REMAP_MAX_DEGREE + 1], r[2];
    btf_remap_report rep;
    double abs_sq[2];
    btf__remap_fit_ranged(Y, X, j->z->N, D, m->mapping, range[0], range[1], range[2], range[3],
                          coeffs, r, &rep, abs_sq);
    bool finite = isfinite(r[0]) && isfinite(r[1]);
    for (int k = 0; k <= D; k++)
        finite = finite && isfinite(coeffs[k]);
    if (!(finite && abs_sq[0] < j->img_before[im]))
        return;
    size_t i = btf_material_image_index(out, j->view, l, c);
    memcpy(out->poly + i * (size_t)(D + 1), coeffs, (size_t)(D + 1) * sizeof(float));
    out->poly_range[2 * i] = r[0];
    out->poly_range[2 * i + 1] = r[1];
    j->img_abs[im] = abs_sq[0];
    j->img_sq[im] = abs_sq[1];
    j->img_refit[im] = 1;
    const size_t K = (size_t)j->K;
    remap_values(out, j->view, l, c, j->table + im * K, j->rtable + im * K, K);
}

/* Per image (l, c): the quantised values Y, the target X, the remap. */
static int image_worker(void *ctx, int w, int n) {
    view_job *j = ctx;
    cz *z = j->z;
    const btf_material *m = z->in;
    size_t N = z->N, images = (size_t)m->n_lights * 3, b, e;
    btf__parallel_range(images, w, n, &b, &e);
    float *Y = j->scratch[w], *X = Y + N;
    bool poly = m->model == BTF_MODEL_LAFORTUNE_POLY && m->poly_degree > 0;
    for (size_t im = b; im < e; im++) {
        float range[4];
        image_values(j, im, Y, X, range);
        image_before(j, im, X);
        if (poly && isfinite(range[0]) && isfinite(range[1]) && isfinite(range[2]) &&
            isfinite(range[3]))
            image_refit(j, im, Y, X, range);
    }
    return 0;
}

/* The colour scores of the result and of the uncompressed material against
 * the dataset's images, lights split among the workers (counts and maxima:
 * the merge does not depend on the split). Both read what image_worker left:
 * the entries' remapped values (rtable) and the remapped uncompressed values
 * (yimg). */
static int colour_worker(void *ctx, int w, int n) {
    view_job *j = ctx;
    const size_t N = j->z->N, K = (size_t)j->K;
    size_t b, e;
    btf__parallel_range((size_t)j->z->in->n_lights, w, n, &b, &e);
    float *zq = j->scratch[w];
    btf__colour_cut cut;
    btf__colour_cut_init(&cut, &j->colour[0][w]);
    for (size_t l = b; l < e; l++) {
        const float *x = j->ximg + l * 3 * N, *mo = j->yimg + l * 3 * N;
        for (size_t c = 0; c < 3; c++) {
            const float *rt = j->rtable + (l * 3 + c) * K;
            for (size_t t = 0; t < N; t++)
                zq[c * N + t] = rt[j->idx[t]];
        }
        const float *const meas[3] = {x, x + N, x + 2 * N};
        const float *const quant[3] = {zq, zq + N, zq + 2 * N};
        const float *const orig[3] = {mo, mo + N, mo + 2 * N};
        btf__colour_score_add_planes(&j->colour[0][w], &cut, meas, quant, N);
        btf__colour_score_add_planes(&j->colour[1][w], &cut, meas, orig, N);
    }
    return 0;
}

static int first_error(const view_job *j, btf_error *err) {
    for (int w = 0; w < j->z->threads; w++)
        if (j->errs[w].message[0]) {
            if (err)
                *err = j->errs[w];
            return 1;
        }
    return 0;
}

typedef struct totals {
    double abs, before, orig, sq, orig_sq;
    int refit;
    btf_colour_score colour, colour_orig;
} totals;

static btf_result check_view_data(const btf_material *m, const btf_view_data *d, int v,
                                  btf_error *err) {
    double vx = d->view_dir.x - m->view_dirs[v].x, vy = d->view_dir.y - m->view_dirs[v].y,
           vz = d->view_dir.z - m->view_dirs[v].z;
    if (!(vx * vx + vy * vy + vz * vz < 1e-6))
        return btf__fail(err, BTF_ERROR_MISMATCH,
                         "compress: view %d of the dataset is not the material's view %d", v, v);
    if (d->width != m->width || d->height != m->height || d->n_lights != m->n_lights)
        return btf__fail(err, BTF_ERROR_MISMATCH,
                         "compress: dataset view %d is %d x %d with %d lights, the material "
                         "%d x %d with %d",
                         v, d->width, d->height, d->n_lights, m->width, m->height, m->n_lights);
    for (int l = 0; l < m->n_lights; l++) {
        double dx = d->light_dirs[l].x - m->light_dirs[l].x,
               dy = d->light_dirs[l].y - m->light_dirs[l].y,
               dz = d->light_dirs[l].z - m->light_dirs[l].z;
        if (!(dx * dx + dy * dy + dz * dz < 1e-6))
            return btf__fail(err, BTF_ERROR_MISMATCH,
                             "compress: light %d of dataset view %d is not the material's", l, v);
    }
    return BTF_OK;
}

/* View v: its entries fitted, its remap refitted, its errors added to tot;
 * data: its images (NULL without a dataset). */
static btf_result refine_view(cz *z, int v, const btf_view_data *data, size_t *count, view_job *j,
                              totals *tot, btf_error *err) {
    const btf_material *m = z->in;
    int g = v / z->iv, K = z->out->codebook_size;
    size_t N = z->N;
    btf_result r;
    const float *samples = NULL;
    if (data) {
        if ((r = check_view_data(m, data, v, err)) != BTF_OK)
            return r;
        samples = data->samples;
    }
    const uint16_t *idx = z->out->indices[g];
    memset(count, 0, (size_t)K * sizeof *count);
    for (size_t t = 0; t < N; t++)
        count[idx[t]]++;
    j->view = v;
    j->map = g;
    j->K = K;
    j->idx = idx;
    j->count = count;
    j->samples = samples;
    j->codebook = z->out->codebook[v];
    memset(j->errs, 0, sizeof j->errs);
    if (btf__parallel_for(z->threads, images_worker, j) != 0) {
        first_error(j, err);
        return BTF_ERROR_OUT_OF_MEMORY;
    }
    btf__parallel_for(z->threads, sums_worker, j);
    /* entry 0 (never empty) first: the unused entries of a map with fewer
     * clusters copy it */
    j->first = 0;
    j->K = 1;
    int rc = btf__parallel_for(1, entry_worker, j);
    j->first = 1;
    j->K = K;
    if (rc == 0)
        rc = btf__parallel_for(z->threads, entry_worker, j);
    if (rc != 0) {
        btf_error e = {0};
        first_error(j, &e);
        return btf__fail(err, BTF_ERROR_NUMERIC, "compress: view %d: %s", v,
                         e.message[0] ? e.message : "an entry's fit failed");
    }
    if (btf__parallel_for(z->threads, table_worker, j) != 0 ||
        btf__parallel_for(z->threads, image_worker, j) != 0) {
        first_error(j, err);
        return BTF_ERROR_OUT_OF_MEMORY;
    }
    if (samples) {
        for (int w = 0; w < z->threads; w++) {
            btf_colour_score_init(&j->colour[0][w], 0, 0, 0);
            btf_colour_score_init(&j->colour[1][w], 0, 0, 0);
        }
        if (btf__parallel_for(z->threads, colour_worker, j) != 0) {
            first_error(j, err);
            return BTF_ERROR_OUT_OF_MEMORY;
        }
        for (int w = 0; w < z->threads; w++) {
            btf_colour_score_merge(&tot->colour, &j->colour[0][w]);
            btf_colour_score_merge(&tot->colour_orig, &j->colour[1][w]);
        }
    }
    for (int im = 0; im < m->n_lights * 3; im++) {
        tot->sq += j->img_sq[im];
        tot->orig_sq += j->img_orig_sq[im];
        tot->abs += j->img_abs[im];
        tot->before += j->img_before[im];
        tot->orig += j->img_orig[im];
        tot->refit += j->img_refit[im];
    }
    return BTF_OK;
}

/* View v refined (worker 0) beside the read of view v + 1's images
 * (worker 1), which the refinement does not touch. */
typedef struct ahead_job {
    cz *z;
    view_job *j;
    size_t *counts;
    totals *tot;
    int v;
    const btf_view_data *cur; /* view v's images, NULL without a dataset */
    btf_view_data *next;      /* for view v + 1's */
    btf_result r[2];
    btf_error err[2];
} ahead_job;

static int ahead_worker(void *ctx, int w, int n) {
    ahead_job *a = ctx;
    (void)n;
    if (w == 0)
        a->r[0] = refine_view(a->z, a->v, a->cur, a->counts, a->j, a->tot, &a->err[0]);
    else
        a->r[1] = btf_dataset_reload_view(a->z->info->dataset, a->v + 1, a->next, &a->err[1]);
    return a->r[w] != BTF_OK;
}

/* Every view refined in order, the next view's images read while the
 * current one is refined (with one thread: in turn). bufs: two views'. */
static btf_result refine_views(cz *z, view_job *j, size_t *counts, totals *tot,
                               btf_view_data bufs[2], btf_error *err) {
    const btf_dataset *ds = z->info->dataset;
    btf_result r;
    if (ds && (r = btf_dataset_reload_view(ds, 0, &bufs[0], err)) != BTF_OK)
        return r;
    for (int v = 0; v < z->in->n_views; v++) {
        ahead_job a = {.z = z,
                       .j = j,
                       .counts = counts,
                       .tot = tot,
                       .v = v,
                       .cur = ds ? &bufs[v & 1] : NULL,
                       .next = &bufs[(v + 1) & 1],
                       .r = {BTF_OK, BTF_OK}};
        bool read = ds && v + 1 < z->in->n_views;
        if (read && z->threads > 1) {
            btf__parallel_for(2, ahead_worker, &a);
        } else {
            ahead_worker(&a, 0, 1);
            if (read && a.r[0] == BTF_OK)
                ahead_worker(&a, 1, 2);
        }
        /* the refinement's failure first: it is view v's */
        for (int k = 0; k < 2; k++)
            if (a.r[k] != BTF_OK) {
                if (err)
                    *err = a.err[k];
                return a.r[k];
            }
        z->steps_done++;
        report(z);
    }
    return BTF_OK;
}

/* ---- the whole ---- */

static btf_result make_output(const btf_material *in, int K, int iv, const btf_allocator *a,
                              btf_material *out, btf_error *err) {
    btf_sampling views = {.kind = in->sampling, .count = in->n_views, .dirs = in->view_dirs};
    btf_sampling lights = {.kind = in->sampling, .count = in->n_lights, .dirs = in->light_dirs};
    btf_material_create_info ci = {
        .model = in->model,
        .lobes = in->lobes,
        .width = in->width,
        .height = in->height,
        .poly_degree = in->poly_degree,
        .mapping = in->mapping,
        .lobe_shape = in->lobe_shape,
        .diffuse = in->diffuse,
        .precision = in->precision,
        .views = &views,
        .lights = &lights,
        .allocator = a,
    };
    btf_result r = btf_material_create(&ci, out, err);
    if (r != BTF_OK)
        return r;
    out->sampling = in->sampling;
    memcpy(out->settings, in->settings, sizeof out->settings);
    memcpy(out->dataset, in->dataset, sizeof out->dataset);
    if (in->poly_degree > 0) {
        size_t images = (size_t)in->n_views * (size_t)in->n_lights * 3;
        memcpy(out->poly, in->poly, images * (size_t)(in->poly_degree + 1) * sizeof(float));
        memcpy(out->poly_range, in->poly_range, images * 2 * sizeof(float));
    }
    out->codebook_size = K;
    out->index_bits = K <= 256 ? 8 : 16;
    out->index_views = iv;
    int maps = btf_material_index_map_count(out);
    size_t N = (size_t)in->width * (size_t)in->height;
    out->codebook = btf__calloc(&out->allocator, (size_t)in->n_views, sizeof(float *));
    out->indices = btf__calloc(&out->allocator, (size_t)maps, sizeof(uint16_t *));
    bool ok = out->codebook && out->indices;
    for (int g = 0; ok && g < maps; g++)
        ok = (out->indices[g] = btf__calloc(&out->allocator, N, sizeof(uint16_t))) != NULL;
    if (!ok) {
        btf_material_free(out);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "compress: out of memory");
    }
    return BTF_OK;
}

static btf_result alloc_codebooks(btf_material *out, btf_error *err) {
    size_t count = (size_t)out->codebook_size * 3 * (size_t)out->n_params;
    for (int v = 0; v < out->n_views; v++)
        if (!(out->codebook[v] = btf__calloc(&out->allocator, count, sizeof(float))))
            return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "compress: out of memory");
    return BTF_OK;
}

/* Every texel its own entry, parameters copied. */
static btf_result compress_lossless(const btf_material *in, int iv, const btf_allocator *a,
                                    btf_material *out, btf_error *err) {
    size_t N = (size_t)in->width * (size_t)in->height;
    btf_result r = make_output(in, (int)N, iv, a, out, err);
    if (r != BTF_OK)
        return r;
    if ((r = alloc_codebooks(out, err)) != BTF_OK) {
        btf_material_free(out);
        return r;
    }
    for (int g = 0; g < btf_material_index_map_count(out); g++)
        for (size_t t = 0; t < N; t++)
            out->indices[g][t] = (uint16_t)t;
    for (int v = 0; v < in->n_views; v++)
        memcpy(out->codebook[v], in->params[v], N * 3 * (size_t)in->n_params * sizeof(float));
    return BTF_OK;
}

/* K >= N: every texel its own entry; the stats say so. */
static btf_result compress_once_lossless(const btf_material *in, const btf_compress_info *info,
                                         int iv, double t0, btf_material *out,
                                         btf_compress_stats *st, btf_error *err) {
    btf_result r = compress_lossless(in, iv, info->allocator, out, err);
    if (r == BTF_OK) {
        st->codebook_size = out->codebook_size;
        st->index_bits = out->index_bits;
        st->index_views = iv;
        st->seconds_total = now_s() - t0;
    }
    return r;
}

/* The index maps clustered side by side, one a worker at a time, each on one
 * thread (a map's clustering does not depend on its thread count). */
typedef struct maps_job {
    cz *z;
    int K;
    atomic_int next, done, failed; /* failed: the lowest map that failed + 1, or 0 */
    btf_result r[BTF__MAX_THREADS];
    btf_error errs[BTF__MAX_THREADS];
    int failed_map[BTF__MAX_THREADS]; /* -1: none */
} maps_job;

static int maps_worker(void *ctx, int w, int n) {
    maps_job *mj = ctx;
    cz *z = mj->z;
    (void)n;
    mj->failed_map[w] = -1;
    map_work mw = {.K = mj->K, .threads = 1};
    bool have = false;
    /* maps are taken in order and none after a failure: every map below
     * the first failure is clustered, so which failure is reported does not
     * depend on the timing */
    while (!atomic_load(&mj->failed)) {
        int g = atomic_fetch_add(&mj->next, 1);
        if (g >= z->maps)
            break;
        btf_result r = BTF_OK;
        if (!have && !(have = map_work_alloc(z, &mw)))
            r = btf__fail(&mj->errs[w], BTF_ERROR_OUT_OF_MEMORY,
                          "compress: out of memory clustering map %d", g);
        if (r == BTF_OK)
            r = cluster_map(z, &mw, g, &mj->errs[w]);
        if (r != BTF_OK) {
            mj->r[w] = r;
            mj->failed_map[w] = g;
            atomic_store(&mj->failed, 1);
            break;
        }
        atomic_fetch_add(&mj->done, 1);
        if (w == 0) { /* progress from the calling thread only */
            z->steps_done = atomic_load(&mj->done);
            report(z);
        }
    }
    map_work_free(z, &mw);
    return mj->failed_map[w] >= 0;
}

static btf_result cluster_all_maps(cz *z, int K, btf_error *err) {
    btf_result r;
    if (z->maps < 2 || z->threads < 2) { /* one map: its passes take the threads */
        map_work w = {.K = K, .threads = z->threads};
        r = map_work_alloc(z, &w) ? BTF_OK
                                  : btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                                              "compress: out of memory clustering map 0");
        for (int g = 0; g < z->maps && r == BTF_OK; g++) {
            if ((r = cluster_map(z, &w, g, err)) != BTF_OK)
                break;
            z->steps_done++;
            report(z);
        }
        map_work_free(z, &w);
        return r;
    }
    maps_job *mj = btf__calloc(&z->a, 1, sizeof *mj);
    if (!mj)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "compress: out of memory");
    mj->z = z;
    mj->K = K;
    atomic_init(&mj->next, 0);
    atomic_init(&mj->done, 0);
    atomic_init(&mj->failed, 0);
    int workers = z->threads < z->maps ? z->threads : z->maps;
    r = BTF_OK;
    if (btf__parallel_for(workers, maps_worker, mj) != 0) {
        int first = -1;
        for (int w = 0; w < workers; w++)
            if (mj->failed_map[w] >= 0 && (first < 0 || mj->failed_map[w] < mj->failed_map[first]))
                first = w;
        r = mj->r[first];
        if (err)
            *err = mj->errs[first];
    }
    z->steps_done = z->maps;
    report(z);
    btf__free(&z->a, mj);
    return r;
}

/* Clusters every index map, then sizes the codebooks to the largest map's entry count. */
static btf_result cluster_maps(cz *z, int K, int *kmax, btf_error *err) {
    btf_result r = cluster_all_maps(z, K, err);
    if (r != BTF_OK)
        return r;
    *kmax = 1;
    for (int g = 0; g < z->maps; g++)
        *kmax = z->map_k[g] > *kmax ? z->map_k[g] : *kmax;
    z->out->codebook_size = *kmax;
    z->out->index_bits = *kmax <= 256 ? 8 : 16;
    return alloc_codebooks(z->out, err);
}

/* The per-view buffers of j for kmax entries and L lights. */
static bool view_job_alloc(view_job *j, btf_allocator *a, int L, size_t N, int kmax, bool dataset,
                           int threads) {
    size_t images = (size_t)L * 3;
    size_t scratch = 3 * N > images * TEXEL_BLOCK ? 3 * N : images * TEXEL_BLOCK;
    for (int w = 0; w < threads; w++)
        if (!(j->scratch[w] = btf__calloc(a, scratch, sizeof(float))))
            return false;
    j->yimg = btf__calloc(a, images * N, sizeof(float));
    j->ximg = dataset ? btf__calloc(a, images * N, sizeof(float)) : NULL;
    j->sums = btf__calloc(a, images * (size_t)kmax, sizeof(double));
    j->table = btf__calloc(a, (size_t)kmax * images, sizeof(float));
    j->rtable = btf__calloc(a, (size_t)kmax * images, sizeof(float));
    j->img_abs = btf__calloc(a, (size_t)L * 3, sizeof(double));
    j->img_before = btf__calloc(a, (size_t)L * 3, sizeof(double));
    j->img_orig = btf__calloc(a, (size_t)L * 3, sizeof(double));
    j->img_refit = btf__calloc(a, (size_t)L * 3, sizeof(int));
    j->img_sq = btf__calloc(a, (size_t)L * 3, sizeof(double));
    j->img_orig_sq = btf__calloc(a, (size_t)L * 3, sizeof(double));
    return j->yimg && (!dataset || j->ximg) && j->sums && j->table && j->rtable && j->img_abs &&
           j->img_before && j->img_orig && j->img_refit && j->img_sq && j->img_orig_sq;
}

static void view_job_free(view_job *j, btf_allocator *a) {
    if (!j)
        return;
    for (int w = 0; w < BTF__MAX_THREADS; w++)
        btf_lafortune_fitter_destroy(j->fitters[w]);
    if (j->linear)
        btf_linear_fitter_destroy(j->linear);
    for (int w = 0; w < BTF__MAX_THREADS; w++)
        btf__free(a, j->scratch[w]);
    btf__free(a, j->table);
    btf__free(a, j->rtable);
    btf__free(a, j->yimg);
    btf__free(a, j->ximg);
    btf__free(a, j->sums);
    btf__free(a, j->img_abs);
    btf__free(a, j->img_before);
    btf__free(a, j->img_orig);
    btf__free(a, j->img_refit);
    btf__free(a, j->img_sq);
    btf__free(a, j->img_orig_sq);
    btf__free(a, j);
}

/* One Lafortune fitter per thread, or the linear model's fitter. */
static btf_result create_fitters(const btf_material *in, const btf_compress_info *info, int threads,
                                 view_job *j, btf_error *err) {
    btf_lm_settings lm = {0};
    if (in->precision == BTF_PRECISION_HALF)
        lm.rho_max = 65504.0;
    if (!is_laf(in))
        return btf_linear_fitter_create(in->model, in->light_dirs, in->n_lights, info->allocator,
                                        &j->linear, err);
    const bool diffuse = in->diffuse > 0.0;
    btf_lafortune_fitter_info fi = {.dirs = in->light_dirs,
                                    .n_dirs = in->n_lights,
                                    /* a diffuse term's entries fit the other lobes */
                                    .lobes = diffuse ? in->lobes - 1 : in->lobes,
                                    .settings = &lm,
                                    .allocator = info->allocator,
                                    .shape = in->lobe_shape};
    btf_result r;
    for (int w = 0; w < threads; w++) {
        btf_error e = {0};
        if ((r = btf_lafortune_fitter_create(&fi, &j->fitters[w], &e)) == BTF_OK)
            continue;
        if (!diffuse || r == BTF_ERROR_OUT_OF_MEMORY) {
            if (err)
                *err = e;
            return r;
        }
        /* too few lights for the other lobes: the entries refit their albedos alone */
        for (int k = 0; k < w; k++) {
            btf_lafortune_fitter_destroy(j->fitters[k]);
            j->fitters[k] = NULL;
        }
        j->fitters[w] = NULL;
        return BTF_OK;
    }
    return BTF_OK;
}

/* The error measures of the result, per value of the material. */
static void fill_stats(const btf_material *in, const btf_material *out, size_t N, bool dataset,
                       const totals *tot, btf_compress_stats *st) {
    double values = (double)N * (double)in->n_views * (double)in->n_lights * 3.0;
    st->codebook_size = out->codebook_size;
    st->index_bits = out->index_bits;
    st->index_views = out->index_views;
    st->mae = tot->abs / values;
    st->mae_before_remap = tot->before / values;
    st->mae_uncompressed = dataset ? tot->orig / values : 0.0;
    st->mse = tot->sq / values;
    st->mse_uncompressed = dataset ? tot->orig_sq / values : 0.0;
    st->colour = tot->colour;
    st->colour_uncompressed = tot->colour_orig;
    st->remap_refit = tot->refit;
}

static void free_medoids(cz *z) {
    if (z->medoid)
        for (int g = 0; g < z->maps; g++)
            btf__free(&z->a, z->medoid[g]);
    btf__free(&z->a, z->medoid);
    btf__free(&z->a, z->map_k);
}

static btf_result compress_once(const btf_material *in, const btf_compress_info *info, int K,
                                double plo, double pspan, btf_material *out, btf_compress_stats *st,
                                btf_error *err) {
    double t0 = now_s();
    int iv = info->index_views > 0 ? info->index_views : 1;
    size_t N = (size_t)in->width * (size_t)in->height;
    btf_allocator a = btf__allocator_copy(info->allocator);
    memset(st, 0, sizeof *st);
    if ((size_t)K >= N)
        return compress_once_lossless(in, info, iv, t0, out, st, err);
    cz z = {.in = in, .info = info, .a = a, .K = K, .iv = iv, .N = N};
    z.threads = btf__thread_count(info->threads > 0 ? info->threads : 1, BTF__MAX_THREADS);
    btf_material tmp;
    btf_result r = make_output(in, K, iv, info->allocator, &tmp, err);
    if (r != BTF_OK)
        return r;
    z.out = &tmp;
    z.maps = btf_material_index_map_count(&tmp);
    z.map_k = btf__calloc(&a, (size_t)z.maps, sizeof(int));
    z.medoid = btf__calloc(&a, (size_t)z.maps, sizeof(int *));
    z.progress_lo = plo;
    z.progress_span = pspan;
    z.steps = z.maps + in->n_views;
    view_job *j = btf__calloc(&a, 1, sizeof *j);
    size_t *counts = NULL;
    btf_view_data data[2] = {{0}, {0}};
    int kmax = 1;
    if (!z.map_k || !z.medoid || !j) {
        r = btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "compress: out of memory");
        goto fail;
    }
    if ((r = cluster_maps(&z, K, &kmax, err)) != BTF_OK)
        goto fail;
    double t1 = now_s();
    st->seconds_cluster = t1 - t0;

    counts = btf__calloc(&a, (size_t)kmax, sizeof *counts);
    j->z = &z;
    if (!view_job_alloc(j, &a, in->n_lights, N, kmax, info->dataset != NULL, z.threads) ||
        !counts) {
        r = btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "compress: out of memory");
        goto fail;
    }
    if ((r = create_fitters(in, info, z.threads, j, err)) != BTF_OK)
        goto fail;
    totals tot = {0};
    btf_colour_score_init(&tot.colour, 0, 0, 0);
    btf_colour_score_init(&tot.colour_orig, 0, 0, 0);
    if ((r = refine_views(&z, j, counts, &tot, data, err)) != BTF_OK)
        goto fail;
    fill_stats(in, &tmp, N, info->dataset != NULL, &tot, st);
    st->seconds_refine = now_s() - t1;
    st->seconds_total = now_s() - t0;
    *out = tmp;
    memset(&tmp, 0, sizeof tmp);
fail:
    if (r != BTF_OK)
        btf_material_free(&tmp);
    view_job_free(j, &a);
    free_medoids(&z);
    btf__free(&a, counts);
    btf_view_data_free(&data[0]);
    btf_view_data_free(&data[1]);
    return r;
}

static btf_result check_input(const btf_material *in, const btf_compress_info *info,
                              btf_error *err) {
    if (!in || !info)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_material_compress: NULL argument");
    btf_result r = btf_material_validate(in, BTF_MATERIAL_TABLES, "compress", err);
    if (r != BTF_OK)
        return r;
    if (btf_material_is_compressed(in))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "compress: the material is compressed already");
    size_t per_view = (size_t)in->width * (size_t)in->height * 3 * (size_t)in->n_params;
    for (int v = 0; v < in->n_views; v++) {
        if (!in->params[v])
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "compress: view %d of the material is not loaded", v);
        for (size_t i = 0; i < per_view; i++)
            if (!isfinite(in->params[v][i]))
                return btf__fail(err, BTF_ERROR_BAD_VALUE,
                                 "compress: parameter %zu of texel %zu of view %d is not finite",
                                 i % (size_t)in->n_params, i / (3 * (size_t)in->n_params), v);
    }
    if (info->codebook_size < 0 || info->codebook_size > BTF_COMPRESS_MAX_CODEBOOK)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "compress: codebook size %d, expected 1 to %d", info->codebook_size,
                         BTF_COMPRESS_MAX_CODEBOOK);
    if (info->codebook_size == 0 && !(info->max_mae > 0.0 && isfinite(info->max_mae)))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "compress: neither a codebook size (1 to %d) nor a positive error "
                         "budget (max_mae) given",
                         BTF_COMPRESS_MAX_CODEBOOK);
    if (info->index_views < 0 || info->index_views > in->n_views)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "compress: %d index views, expected 1 to %d (the material's views)",
                         info->index_views, in->n_views);
    if (info->dataset) {
        btf_dataset_desc d;
        btf_dataset_get_desc(info->dataset, &d);
        if (d.width != in->width || d.height != in->height || d.n_views != in->n_views ||
            d.n_lights != in->n_lights)
            return btf__fail(err, BTF_ERROR_MISMATCH,
                             "compress: the dataset is %d x %d with %d views and %d lights, the "
                             "material %d x %d with %d views and %d lights",
                             d.width, d.height, d.n_views, d.n_lights, in->width, in->height,
                             in->n_views, in->n_lights);
    }
    return BTF_OK;
}

/* The search for the smallest K within the error budget (info->max_mae). */
typedef struct k_search {
    const btf_material *in;
    const btf_compress_info *info;
    int trials;
    btf_material best;
    btf_compress_stats best_st;
} k_search;

/* One trial with k entries; *fits: it meets the budget. The result becomes
 * the best where it fits or where keep is set, else it is dropped. */
static btf_result try_k(k_search *s, int k, bool keep, bool *fits, btf_error *err) {
    btf_material cand;
    btf_compress_stats cs;
    double frac = 1.0 - pow(0.5, s->trials);
    btf_result r = compress_once(s->in, s->info, k, frac, 0.5 * (1.0 - frac), &cand, &cs, err);
    s->trials++;
    if (r != BTF_OK)
        return r;
    *fits = cs.mae - cs.mae_uncompressed <= s->info->max_mae;
    if (*fits || keep) {
        btf_material_free(&s->best);
        s->best = cand;
        s->best_st = cs;
    } else {
        btf_material_free(&cand);
    }
    return BTF_OK;
}

/* Powers of two up to the first K that meets the budget (or the largest K),
 * then three steps of bisection. */
static btf_result search_k(const btf_material *in, const btf_compress_info *info, btf_material *out,
                           btf_compress_stats *st, btf_error *err) {
    size_t N = (size_t)in->width * (size_t)in->height;
    int kmax = N < BTF_COMPRESS_MAX_CODEBOOK ? (int)N : BTF_COMPRESS_MAX_CODEBOOK;
    int lo = 0, hi = 0;
    k_search s = {.in = in, .info = info};
    bool fits = false;
    btf_result r;
    for (int k = 8;; k = k * 2 > kmax ? kmax : k * 2) {
        if ((r = try_k(&s, k, k == kmax, &fits, err)) != BTF_OK)
            break;
        if (fits || k == kmax) {
            hi = k;
            break;
        }
        lo = k;
    }
    for (int step = 0; r == BTF_OK && step < 3 && hi - lo > 1; step++) {
        int k = (int)lround(sqrt((double)lo * (double)hi));
        if (k <= lo || k >= hi)
            k = (lo + hi) / 2;
        if ((r = try_k(&s, k, false, &fits, err)) != BTF_OK)
            break;
        if (fits)
            hi = k;
        else
            lo = k;
    }
    if (r != BTF_OK) {
        btf_material_free(&s.best);
        return r;
    }
    *out = s.best;
    *st = s.best_st;
    st->trials = s.trials;
    return BTF_OK;
}

btf_result btf_material_compress(const btf_material *in, const btf_compress_info *info,
                                 btf_material *out, btf_error *err) {
    if (!out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_material_compress: out is NULL");
    memset(out, 0, sizeof *out);
    btf_result r = check_input(in, info, err);
    if (r != BTF_OK)
        return r;
    double t0 = now_s();
    btf_compress_stats st;
    if (info->codebook_size > 0) {
        r = compress_once(in, info, info->codebook_size, 0.0, 1.0, out, &st, err);
        st.trials = 1;
    } else {
        r = search_k(in, info, out, &st, err);
    }
    if (r != BTF_OK) {
        memset(out, 0, sizeof *out);
        return r;
    }
    st.seconds_total = now_s() - t0;
    if (info->progress)
        info->progress(info->progress_user, 1.0);
    if (info->stats)
        *info->stats = st;
    return BTF_OK;
}

double btf_material_raw_bytes(const btf_material *m) {
    return (double)m->width * (double)m->height * (double)m->n_views * (double)m->n_lights * 3.0;
}

double btf_material_payload_bytes(const btf_material *m) {
    double prec = m->precision == BTF_PRECISION_HALF ? 2.0 : 4.0;
    bool laf = is_laf(m);
    /* stored floats per texel or entry: a shared shape keeps one direction
     * and exponent per lobe, the diffuse term (version 4) its three albedos */
    double per = !laf || m->lobe_shape != BTF_LOBE_SHAPE_SHARED ? 3.0 * (double)m->n_params
                 : m->diffuse > 0.0                             ? (double)(m->lobes - 1) * 7.0 + 3.0
                                                                : (double)m->lobes * 7.0;
    double texels = (double)m->width * (double)m->height;
    double remap = m->poly_degree > 0 ? (double)m->n_views * (double)m->n_lights * 3.0 *
                                            (double)(m->poly_degree + 3) * 4.0
                                      : 0.0;
    if (!btf_material_is_compressed(m))
        return texels * (double)m->n_views * per * prec + remap;
    return (double)btf_material_index_map_count(m) * texels * (m->index_bits / 8.0) +
           (double)m->n_views * (double)m->codebook_size * per * prec + remap;
}
