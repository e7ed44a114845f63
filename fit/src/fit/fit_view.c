/* btf_fit_view: one view of a dataset into a material. Texels are fitted in
 * fixed chunks handed out to pthreads; every per-texel result and every
 * per-chunk error sum lands in a slot owned by its chunk and is reduced in
 * chunk order, so the material and the statistics do not depend on the
 * thread count. The remap of LAFORTUNE_POLY is then fitted per (light,
 * channel) image on the float reconstruction the renderer will compute.
 *
 * One-lobe models go through the batched SIMD fitter (lm_batch.c), whose
 * result per texel does not depend on the lanes or chunks it ran in. The
 * reconstruction and a copy of the samples are written image-major (one
 * contiguous run of texels per light and channel) while the chunk is still
 * in cache, so the remap and its error pass read memory in order instead of
 * striding 3 * n_lights floats per texel. */
/* madvise(MADV_HUGEPAGE) is a Linux extension */
#define _DEFAULT_SOURCE
#include "core/internal.h"
#include "core/parallel.h"
#include "fit/lm_batch.h"
#include "model/model_internal.h"
#include "fit/remap_internal.h"

#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#if defined(__linux__)
#include <sys/mman.h>
#endif
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#define CHUNK_TEXELS 64
/* iteration counts are stored saturated to this */
#define MAX_ITER_COUNT 65535
/* Share of the progress bar given to the per-texel phase when a remap follows. */
#define FIT_SHARE 0.9

typedef struct job {
    const btf_view_data *data;
    btf_material *mat;
    int view;
    btf_model_kind model;
    int lobes, n_params, n_lights, degree;
    btf_mapping_kind mapping;
    btf_lm_settings lm;
    size_t texels, n_chunks, n_units; /* units: chunks in phase 1, images in 2 */
    float *params;
    float *recon;    /* LAFORTUNE_POLY: float Lafortune values, [image][texel] */
    float *meas;     /* LAFORTUNE_POLY: the samples, [image][texel] */
    double *img_err; /* LAFORTUNE_POLY: per image |e| and e^2 of the remapped model */
    /* LAFORTUNE_POLY: per worker and image, min / max of recon and of meas
     * (min and max do not depend on the order, so any split reduces to the
     * same ranges), and whether a copied value was NaN */
    float *wrange;
    unsigned char *wnan;
    int threads;
    int batch;           /* one lobe: the batched fitter */
    int shared;          /* the shared lobe shape: one joint fit per texel */
    double diffuse;      /* > 0: one lobe + the diffuse term of that exponent (2 lobes) */
    unsigned short *its; /* per fit */
    unsigned char *stops;
    double *err_sums; /* per chunk: |e| and e^2 per channel (6 doubles) */
    const btf_linear_fitter *lin;
    float *scratch; /* per worker CHUNK_TEXELS * 3 * n_lights floats */
    int phase;
    atomic_size_t next, done;
    double progress_lo, progress_hi;
    btf_progress_fn progress;
    void *progress_user;
    /* first failure, by unit index so that it does not depend on timing */
    pthread_mutex_t lock;
    size_t fail_unit;
    btf_result fail;
    btf_error fail_err;
    atomic_size_t identity;
    int *neigh; /* LAFORTUNE_POLY: n_lights x n_neigh light indices */
    int n_neigh;
    double *shrink; /* LAFORTUNE_POLY: per image, the sums of shrink_sums */
    double lambda;  /* LAFORTUNE_POLY: the view's remap shrinkage */
} job;

/* Every buffer of a call, in slots that keep their memory between calls.
 * Only their sizes vary with the view; nothing in them is read before the
 * call writes it, so reuse cannot change a result. */
enum {
    WS_RECON,
    WS_MEAS,
    WS_IMG_ERR,
    WS_WRANGE,
    WS_WNAN,
    WS_ITS,
    WS_STOPS,
    WS_ERR_SUMS,
    WS_SCRATCH, /* per worker: one chunk's model values */
    WS_HIST,
    WS_NEIGH,  /* LAFORTUNE_POLY: per light, its nearest other lights */
    WS_SHRINK, /* LAFORTUNE_POLY: per image, the shrinkage sums */
    WS_SLOTS
};

struct btf_fit_workspace {
    btf_allocator allocator; /* copy of the caller's (zero: malloc) */
    void *buf[WS_SLOTS];
    size_t cap[WS_SLOTS]; /* bytes */
};

/* The image-major copies are written once per view: in fresh memory with
 * 4 KiB pages a 256 x 256 x 81-light view takes 32k page faults, which cost
 * more than the fits in a virtual machine. Ask for huge pages (advice only);
 * a workspace then keeps the memory so that the next view faults nothing. */
static void advise_huge(void *p, size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    const uintptr_t huge = (uintptr_t)2 << 20;
    uintptr_t a = ((uintptr_t)p + huge - 1) & ~(huge - 1), b = ((uintptr_t)p + bytes) & ~(huge - 1);
    if (p && b > a)
        (void)madvise((void *)a, b - a, MADV_HUGEPAGE);
#else
    (void)p;
    (void)bytes;
#endif
}

/* A buffer of at least `bytes` in slot `slot`, NULL when the allocator fails.
 * A smaller one is freed rather than reallocated: its contents are not
 * needed, and realloc would copy them. */
static void *ws_take(btf_fit_workspace *ws, int slot, size_t bytes, int huge) {
    if (bytes == 0)
        bytes = 1;
    if (ws->cap[slot] >= bytes)
        return ws->buf[slot];
    btf__free(&ws->allocator, ws->buf[slot]);
    ws->cap[slot] = 0;
    ws->buf[slot] = btf__alloc(&ws->allocator, bytes);
    if (!ws->buf[slot])
        return NULL;
    ws->cap[slot] = bytes;
    if (huge)
        advise_huge(ws->buf[slot], bytes);
    return ws->buf[slot];
}

static void ws_release(btf_fit_workspace *ws) {
    for (int k = 0; k < WS_SLOTS; k++) {
        btf__free(&ws->allocator, ws->buf[k]);
        ws->buf[k] = NULL;
        ws->cap[k] = 0;
    }
}

btf_result btf_fit_workspace_create(const btf_allocator *allocator, btf_fit_workspace **out,
                                    btf_error *err) {
    if (!out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "fit workspace: out is NULL");
    *out = NULL;
    btf_fit_workspace *ws = btf__calloc(allocator, 1, sizeof *ws);
    if (!ws)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "fit workspace: out of memory");
    ws->allocator = btf__allocator_copy(allocator);
    *out = ws;
    return BTF_OK;
}

void btf_fit_workspace_destroy(btf_fit_workspace *workspace) {
    if (!workspace)
        return;
    ws_release(workspace);
    btf_allocator a = workspace->allocator; /* outlives workspace */
    btf__free(&a, workspace);
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void record_failure(job *j, size_t unit, btf_result r, const btf_error *e) {
    pthread_mutex_lock(&j->lock);
    if (j->fail == BTF_OK || unit < j->fail_unit) {
        j->fail = r;
        j->fail_unit = unit;
        j->fail_err = *e;
    }
    pthread_mutex_unlock(&j->lock);
}

static void report_progress(job *j, int index) {
    if (index != 0 || !j->progress)
        return;
    double frac = (double)atomic_load(&j->done) / (double)(j->n_units ? j->n_units : 1);
    j->progress(j->progress_user, j->progress_lo + (j->progress_hi - j->progress_lo) * frac);
}

static void chunk_errors(job *j, size_t chunk, size_t t0, size_t t1) {
    const int nl = j->n_lights;
    double *acc = j->err_sums + chunk * 6;
    memset(acc, 0, 6 * sizeof(double));
    for (size_t t = t0; t < t1; t++) {
        for (int c = 0; c < 3; c++) {
            const float *p = j->params + btf_material_param_index(j->mat, t, c);
            const float *x = j->data->samples + (t * 3 + (size_t)c) * (size_t)nl;
            for (int l = 0; l < nl; l++) {
                const btf_direction *u = &j->data->light_dirs[l];
                float v;
                switch (j->model) {
                case BTF_MODEL_PTM:
                    v = btf_ptm_eval(p, u->x, u->y, u->z);
                    break;
                case BTF_MODEL_HSH:
                    v = btf_hsh_eval(p, u->x, u->y, u->z);
                    break;
                default:
                    v = btf_lafortune_eval(p, j->lobes, u->x, u->y, u->z);
                    if (j->model == BTF_MODEL_LAFORTUNE_POLY && j->degree > 0) {
                        size_t i = btf_material_image_index(j->mat, j->view, l, c);
                        v = btf_remap_eval(j->mat->poly + i * (size_t)(j->degree + 1), j->degree,
                                           j->mat->poly_range[2 * i], j->mat->poly_range[2 * i + 1],
                                           v);
                    }
                    break;
                }
                double e = (double)v - (double)x[l];
                acc[c] += fabs(e);
                acc[3 + c] += e * e;
            }
        }
    }
}

typedef float v4f __attribute__((vector_size(16)));
typedef int v4i __attribute__((vector_size(16)));

static inline v4f ld4(const float *p) {
    v4f v;
    memcpy(&v, p, sizeof v);
    return v;
}

static inline void st4(float *p, v4f v) {
    memcpy(p, &v, sizeof v);
}

static inline v4f splat4(float a) {
    return (v4f){a, a, a, a};
}

/* a < m ? a : m and a > m ? a : m, lane by lane: what minps / maxps compute
 * (m where either is NaN), so NaN stays out of a running minimum. */
static inline v4f min4(v4f a, v4f m) {
#if defined(__SSE2__)
    return (v4f)_mm_min_ps((__m128)a, (__m128)m);
#else
    const v4i lt = a < m;
    return (v4f)((lt & (v4i)a) | (~lt & (v4i)m));
#endif
}

static inline v4f max4(v4f a, v4f m) {
#if defined(__SSE2__)
    return (v4f)_mm_max_ps((__m128)a, (__m128)m);
#else
    const v4i gt = a > m;
    return (v4f)((gt & (v4i)a) | (~gt & (v4i)m));
#endif
}

#if defined(__has_builtin)
#if __has_builtin(__builtin_shufflevector)
#define BTF_HAVE_SHUFFLEVECTOR 1
#endif
#endif

/* o[q] = {r0[q], r1[q], r2[q], r3[q]} */
static inline void transpose_4x4(v4f r0, v4f r1, v4f r2, v4f r3, v4f o[4]) {
#if defined(BTF_HAVE_SHUFFLEVECTOR)
    const v4f t0 = __builtin_shufflevector(r0, r1, 0, 4, 1, 5);
    const v4f t1 = __builtin_shufflevector(r2, r3, 0, 4, 1, 5);
    const v4f t2 = __builtin_shufflevector(r0, r1, 2, 6, 3, 7);
    const v4f t3 = __builtin_shufflevector(r2, r3, 2, 6, 3, 7);
    o[0] = __builtin_shufflevector(t0, t1, 0, 1, 4, 5);
    o[1] = __builtin_shufflevector(t0, t1, 2, 3, 6, 7);
    o[2] = __builtin_shufflevector(t2, t3, 0, 1, 4, 5);
    o[3] = __builtin_shufflevector(t2, t3, 2, 3, 6, 7);
#else
    for (int q = 0; q < 4; q++)
        o[q] = (v4f){r0[q], r1[q], r2[q], r3[q]};
#endif
}

/* The image-major copies are read back only after the whole view is
 * fitted, long after they would have left the cache: where the run is
 * aligned, stores that bypass the cache save reading each line in before it
 * is overwritten. */
static inline void store_run(float *p, v4f v, int stream) {
#if defined(__SSE2__)
    if (stream) {
        _mm_stream_ps(p, (__m128)v);
        return;
    }
#else
    (void)stream;
#endif
    st4(p, v);
}

/* Channel c of lights l0 .. l0 + 3 of a chunk's texel-major rows
 * src[(k * 3 + c) * nl + l], k < nt, into the image-major runs
 * dst + ((l0 + q) * 3 + c) * texels, q < 4, in 4 x 4 blocks transposed in
 * registers (GCC / Clang vector extensions: SSE2 on x86-64), and the runs'
 * minimum and maximum into lo[q] / hi[q]. The comparisons are those of the
 * scalar v < lo ? v : lo, so a NaN is left out of the ranges (and reported by
 * the return value instead); min and max do not depend on the order. This
 * replaces a loop of single strided loads whose four min / max chains ran
 * one dependent step per texel. */
static int transpose4(const float *src, size_t nl, size_t c, size_t l0, size_t nt, float *dst,
                      size_t texels, float lo[4], float hi[4]) {
    v4f vlo[4], vhi[4];
    v4i nan = {0, 0, 0, 0};
    for (int q = 0; q < 4; q++) {
        vlo[q] = splat4(INFINITY);
        vhi[q] = splat4(-INFINITY);
    }
    const float *row = src + c * nl + l0;
    float *out = dst + (l0 * 3 + c) * texels;
    const size_t rs = 3 * nl, os = 3 * texels;
    const int stream = (((uintptr_t)out | (os * sizeof(float))) & 15) == 0;
    size_t k = 0;
    for (; k + 4 <= nt; k += 4) {
        const v4f r0 = ld4(row + k * rs), r1 = ld4(row + (k + 1) * rs);
        const v4f r2 = ld4(row + (k + 2) * rs), r3 = ld4(row + (k + 3) * rs);
        v4f o[4];
        transpose_4x4(r0, r1, r2, r3, o);
        for (int q = 0; q < 4; q++) {
            store_run(out + (size_t)q * os + k, o[q], stream);
            vlo[q] = min4(o[q], vlo[q]);
            vhi[q] = max4(o[q], vhi[q]);
            nan |= o[q] != o[q];
        }
    }
    int any_nan = (nan[0] | nan[1] | nan[2] | nan[3]) != 0;
    for (int q = 0; q < 4; q++) {
        float a = lo[q], b = hi[q];
        for (int e = 0; e < 4; e++) {
            a = vlo[q][e] < a ? vlo[q][e] : a;
            b = vhi[q][e] > b ? vhi[q][e] : b;
        }
        for (size_t kk = k; kk < nt; kk++) {
            const float v = row[kk * rs + (size_t)q];
            out[(size_t)q * os + kk] = v;
            a = v < a ? v : a;
            b = v > b ? v : b;
            any_nan |= v != v;
        }
        lo[q] = a;
        hi[q] = b;
    }
    return any_nan;
}

/* The chunk's model values v[(k * 3 + c) * n_lights + l] (k: texel within the
 * chunk) into the error sums, or, with a remap, transposed with the samples
 * into the image-major copies: one run of up to CHUNK_TEXELS floats per image
 * instead of a write per sample 4 * texels bytes from the last. */
static void store_chunk(job *j, int wi, size_t t0, size_t t1, const float *v, double *acc) {
    const size_t nl = (size_t)j->n_lights, nt = t1 - t0;
    const float *x = j->data->samples + t0 * 3 * nl;
    if (!j->recon) {
        for (size_t k = 0; k < nt; k++)
            for (int c = 0; c < 3; c++) {
                const size_t f = k * 3 + (size_t)c;
                double ae = 0.0, se = 0.0;
                for (size_t l = 0; l < nl; l++) {
                    double e = (double)v[f * nl + l] - (double)x[f * nl + l];
                    ae += fabs(e);
                    se += e * e;
                }
                acc[c] += ae;
                acc[3 + c] += se;
            }
        return;
    }
    /* wr: per image ylo, yhi, xlo, xhi of this worker's chunks so far */
    float *wr = j->wrange + (size_t)wi * nl * 3 * 4;
    const size_t texels = j->texels;
    int nan = 0;
    for (size_t c = 0; c < 3; c++) {
        size_t l0 = 0;
        for (; l0 + 4 <= nl; l0 += 4) {
            float ylo[4], yhi[4], xlo[4], xhi[4];
            for (int q = 0; q < 4; q++) {
                const float *r = wr + ((l0 + (size_t)q) * 3 + c) * 4;
                ylo[q] = r[0];
                yhi[q] = r[1];
                xlo[q] = r[2];
                xhi[q] = r[3];
            }
            nan |= transpose4(v, nl, c, l0, nt, j->recon + t0, texels, ylo, yhi);
            (void)transpose4(x, nl, c, l0, nt, j->meas + t0, texels, xlo, xhi);
            for (int q = 0; q < 4; q++) {
                float *r = wr + ((l0 + (size_t)q) * 3 + c) * 4;
                r[0] = ylo[q];
                r[1] = yhi[q];
                r[2] = xlo[q];
                r[3] = xhi[q];
            }
        }
        /* the lights left over from the blocks of four */
        for (size_t l = l0; l < nl; l++) {
            float *yr = j->recon + (l * 3 + c) * texels + t0;
            float *xr = j->meas + (l * 3 + c) * texels + t0;
            float *r = wr + (l * 3 + c) * 4;
            float ylo = r[0], yhi = r[1], xlo = r[2], xhi = r[3];
            for (size_t k = 0; k < nt; k++) {
                const float yv = v[(k * 3 + c) * nl + l], xv = x[(k * 3 + c) * nl + l];
                yr[k] = yv;
                xr[k] = xv;
                /* NaN fails every comparison and is flagged instead */
                ylo = yv < ylo ? yv : ylo;
                yhi = yv > yhi ? yv : yhi;
                xlo = xv < xlo ? xv : xlo;
                xhi = xv > xhi ? xv : xhi;
                nan |= yv != yv;
            }
            r[0] = ylo;
            r[1] = yhi;
            r[2] = xlo;
            r[3] = xhi;
        }
    }
#if defined(__SSE2__)
    _mm_sfence(); /* the streamed stores, before the copies are read */
#endif
    if (nan)
        j->wnan[wi] = 1;
}

/* v: CHUNK_TEXELS * 3 * n_lights floats of scratch. */
static void fit_chunk(job *j, int wi, btf_lafortune_fitter *f, btf__lm_batch *bf, float *v,
                      size_t chunk) {
    const size_t t0 = chunk * CHUNK_TEXELS;
    const size_t t1 = t0 + CHUNK_TEXELS < j->texels ? t0 + CHUNK_TEXELS : j->texels;
    const int nl = j->n_lights;
    if (j->lin) {
        for (size_t t = t0; t < t1; t++)
            for (int c = 0; c < 3; c++) {
                const size_t fit_index = t * 3 + (size_t)c;
                btf_linear_fitter_fit(j->lin, j->data->samples + fit_index * (size_t)nl,
                                      j->params + fit_index * (size_t)j->n_params);
            }
        chunk_errors(j, chunk, t0, t1);
        return;
    }
    double *acc = j->err_sums + chunk * 6;
    memset(acc, 0, 6 * sizeof(double));
    btf_lafortune_fit fits[CHUNK_TEXELS * 3];
    const size_t nf = (t1 - t0) * 3;
    if (bf) {
        btf_error e = {0};
        /* shared: t1 - t0 joint fits, texel k's three channels into fits[3k + c] */
        btf_result r = btf__lm_batch_fit(bf, j->data->samples + t0 * 3 * (size_t)nl,
                                         j->shared ? 3 * (size_t)nl : (size_t)nl,
                                         j->shared ? t1 - t0 : nf, fits, &e);
        if (r != BTF_OK) {
            btf_error named = {0};
            btf__fail(&named, r, "view %d texels %zu-%zu: %s", j->view, t0, t1 - 1, e.message);
            record_failure(j, chunk, r, &named);
            return;
        }
    }
    for (size_t k = 0; k < nf; k++) {
        const size_t t = t0 + k / 3;
        const int c = (int)(k % 3);
        const size_t fit_index = t * 3 + (size_t)c;
        float *p = j->params + fit_index * (size_t)j->n_params;
        btf_lafortune_fit *fit = &fits[k];
        if (!bf && j->shared && c == 0) {
            btf_error e = {0};
            btf_result r =
                btf_lafortune_fitter_fit_rgb(f, j->data->samples + fit_index * (size_t)nl, fit, &e);
            if (r != BTF_OK) {
                btf_error named = {0};
                btf__fail(&named, r, "view %d texel %zu: %s", j->view, t, e.message);
                record_failure(j, chunk, r, &named);
                return;
            }
        } else if (!bf && !j->shared) {
            btf_error e = {0};
            btf_result r =
                btf_lafortune_fitter_fit(f, j->data->samples + fit_index * (size_t)nl, fit, &e);
            if (r != BTF_OK) {
                btf_error named = {0};
                btf__fail(&named, r, "view %d texel %zu channel %d: %s", j->view, t, c, e.message);
                record_failure(j, chunk, r, &named);
                return;
            }
        }
        memcpy(p, fit->params, sizeof(float) * (size_t)j->n_params);
        j->its[fit_index] =
            (unsigned short)(fit->iterations > MAX_ITER_COUNT ? MAX_ITER_COUNT : fit->iterations);
        j->stops[fit_index] = (unsigned char)fit->stop;
        if (!bf) {
            float *vk = v + k * (size_t)nl;
            for (int l = 0; l < nl; l++) {
                const btf_direction *u = &j->data->light_dirs[l];
                vk[l] = btf_lafortune_eval(p, j->lobes, u->x, u->y, u->z);
            }
        }
    }
    /* the chunk's parameters are contiguous (fit t * 3 + c): one call */
    if (bf)
        btf__lm_batch_eval(bf, j->params + t0 * 3 * (size_t)j->n_params, (size_t)j->n_params, nf, v,
                           (size_t)nl);
    store_chunk(j, wi, t0, t1, v, acc);
}

/* Error of the remapped model on one image, from the image-major copies. */
static void image_errors(job *j, size_t image) {
    const int l = (int)(image / 3), c = (int)(image % 3);
    const size_t i = btf_material_image_index(j->mat, j->view, l, c);
    const float *coeffs = j->mat->poly + i * (size_t)(j->degree + 1);
    const float lo = j->mat->poly_range[2 * i], hi = j->mat->poly_range[2 * i + 1];
    const float *y = j->recon + image * j->texels, *x = j->meas + image * j->texels;
    double ae = 0.0, se = 0.0;
    for (size_t t = 0; t < j->texels; t++) {
        double e = (double)btf_remap_eval(coeffs, j->degree, lo, hi, y[t]) - (double)x[t];
        ae += fabs(e);
        se += e * e;
    }
    j->img_err[2 * image] = ae;
    j->img_err[2 * image + 1] = se;
}

/* The remap of one image and the error of the remapped model on it. The
 * ranges come from phase 1; only when they are not finite (a NaN or an
 * infinite reconstruction) does the checking btf_remap_fit run, to refuse
 * the image with its message. */
static void remap_image(job *j, size_t image) {
    const int nl = j->n_lights;
    const int l = (int)(image / 3), c = (int)(image % 3);
    const size_t i = btf_material_image_index(j->mat, j->view, l, c);
    btf_remap_report rep;
    float rg[4] = {INFINITY, -INFINITY, INFINITY, -INFINITY};
    int nan = 0;
    for (int w = 0; w < j->threads; w++) {
        const float *r = j->wrange + ((size_t)w * (size_t)nl * 3 + image) * 4;
        rg[0] = r[0] < rg[0] ? r[0] : rg[0];
        rg[1] = r[1] > rg[1] ? r[1] : rg[1];
        rg[2] = r[2] < rg[2] ? r[2] : rg[2];
        rg[3] = r[3] > rg[3] ? r[3] : rg[3];
        nan |= j->wnan[w];
    }
    if (!nan && isfinite(rg[0]) && isfinite(rg[1]) && isfinite(rg[2]) && isfinite(rg[3])) {
        btf__remap_fit_ranged(j->recon + image * j->texels, j->meas + image * j->texels, j->texels,
                              j->degree, j->mapping, rg[0], rg[1], rg[2], rg[3],
                              j->mat->poly + i * (size_t)(j->degree + 1),
                              j->mat->poly_range + 2 * i, &rep, j->img_err + 2 * image);
        if (rep.identity)
            atomic_fetch_add(&j->identity, 1);
        return;
    }
    btf_error e = {0};
    btf_result r =
        btf_remap_fit(j->recon + image * j->texels, 1, j->meas + image * j->texels, 1, j->texels,
                      j->degree, j->mapping, j->mat->poly + i * (size_t)(j->degree + 1),
                      j->mat->poly_range + 2 * i, &rep, &e);
    if (r != BTF_OK) {
        btf_error named = {0};
        btf__fail(&named, r, "view %d light %d channel %d: %s", j->view, l, c, e.message);
        record_failure(j, image, r, &named);
        return;
    }
    if (rep.identity)
        atomic_fetch_add(&j->identity, 1);
    image_errors(j, image);
}

/* The remap shrinkage (phases 3 and 4). A per-image remap corrects what
 * the lobes miss at its light; the part of that correction which is the
 * light's own (a flash brighter than the others, shadows of that azimuth)
 * does not carry over to the directions between lights, where the renderer
 * blends the remaps of the surrounding lights, and there it adds error
 * instead of removing it. Every remap of the view is therefore shrunk
 * towards the identity, I + lambda (M - I), by one factor lambda in [0, 1]
 * for the whole view (one for the three channels: a factor per channel
 * would tint the colour): the lambda that minimises the squared error of
 * the fitted lights each predicted, as if left out, from the blend of its
 * SHRINK_NEIGHBOURS nearest other lights' remaps (weights inverse to the
 * angle, as a barycentric blend weighs the nearer corner more), plus
 * SHRINK_OWN_WEIGHT times the squared error at the lights themselves. Both
 * errors are quadratic in lambda (btf__remap_blend_sums), so lambda is the
 * ratio of their summed cross and square terms. */
#define SHRINK_NEIGHBOURS 3
#define SHRINK_OWN_WEIGHT 1.0
/* remap evaluations per view for the sums: every step-th texel of each
 * image, the step chosen to stay near this (the factor is one ratio of sums
 * over the whole view, which a million samples settle) */
#define SHRINK_EVALS ((size_t)1 << 20)

/* For every light its n_neigh nearest other lights by angle (ties: the
 * lower index), into j->neigh. */
static void nearest_lights(job *j) {
    const btf_direction *d = j->data->light_dirs;
    const int n = j->n_lights, K = j->n_neigh;
    for (int l = 0; l < n; l++) {
        int *out = j->neigh + (size_t)l * (size_t)K;
        double best[SHRINK_NEIGHBOURS];
        int cnt = 0;
        for (int m = 0; m < n; m++) {
            if (m == l)
                continue;
            const double dot =
                (double)d[l].x * d[m].x + (double)d[l].y * d[m].y + (double)d[l].z * d[m].z;
            if (cnt == K && !(dot > best[K - 1]))
                continue;
            int p = cnt < K ? cnt++ : K - 1;
            while (p > 0 && dot > best[p - 1]) {
                best[p] = best[p - 1];
                out[p] = out[p - 1];
                p--;
            }
            best[p] = dot;
            out[p] = m;
        }
    }
}

/* Phase 3: the sums of one image, into j->shrink[4 image ...]: light l
 * predicted from its neighbours' remaps (0, 1), and its own remap on it
 * (2, 3); cross term, then square term. */
static void shrink_sums(job *j, size_t image) {
    const int l = (int)(image / 3), c = (int)(image % 3);
    const size_t evals = j->texels * (size_t)j->n_lights * 3 * (size_t)(j->n_neigh + 1);
    const size_t step = evals > SHRINK_EVALS ? (evals + SHRINK_EVALS - 1) / SHRINK_EVALS : 1;
    const float *y = j->recon + image * j->texels, *x = j->meas + image * j->texels;
    const float *cf[SHRINK_NEIGHBOURS + 1];
    float lo[SHRINK_NEIGHBOURS + 1], hi[SHRINK_NEIGHBOURS + 1], w[SHRINK_NEIGHBOURS + 1];
    const btf_direction *d = j->data->light_dirs;
    double wsum = 0.0;
    for (int k = 0; k <= j->n_neigh; k++) {
        const int m = k < j->n_neigh ? j->neigh[(size_t)l * (size_t)j->n_neigh + (size_t)k] : l;
        const size_t i = btf_material_image_index(j->mat, j->view, m, c);
        cf[k] = j->mat->poly + i * (size_t)(j->degree + 1);
        lo[k] = j->mat->poly_range[2 * i];
        hi[k] = j->mat->poly_range[2 * i + 1];
        double dot = (double)d[l].x * d[m].x + (double)d[l].y * d[m].y + (double)d[l].z * d[m].z;
        dot = dot < -1.0 ? -1.0 : dot > 1.0 ? 1.0 : dot;
        w[k] = (float)(1.0 / (acos(dot) + 1e-3));
        if (k < j->n_neigh)
            wsum += w[k];
    }
    for (int k = 0; k < j->n_neigh; k++)
        w[k] = (float)(w[k] / wsum);
    w[j->n_neigh] = 1.0f;
    double nb[3] = {0}, own[3] = {0};
    btf__remap_blend_sums(j->n_neigh, cf, lo, hi, w, j->degree, y, x, j->texels, step, nb);
    btf__remap_blend_sums(1, cf + j->n_neigh, lo + j->n_neigh, hi + j->n_neigh, w + j->n_neigh,
                          j->degree, y, x, j->texels, step, own);
    double *o = j->shrink + 4 * image;
    o[0] = nb[1];
    o[1] = nb[2];
    o[2] = own[1];
    o[3] = own[2];
}

/* The view's factor from the sums, added in image order (the same for any
 * thread count). */
static double shrink_factor(const job *j) {
    double num = 0.0, den = 0.0;
    for (size_t im = 0; im < (size_t)j->n_lights * 3; im++) {
        const double *o = j->shrink + 4 * im;
        num += o[0] + SHRINK_OWN_WEIGHT * o[2];
        den += o[1] + SHRINK_OWN_WEIGHT * o[3];
    }
    if (!(den > 0.0))
        return 1.0; /* every remap is the identity */
    const double lambda = num / den;
    return lambda > 1.0 ? 1.0 : lambda > 0.0 ? lambda : 0.0;
}

/* Phase 4: the remap of one image shrunk by j->lambda, and its error. */
static void shrink_image(job *j, size_t image) {
    const int l = (int)(image / 3), c = (int)(image % 3);
    const size_t i = btf_material_image_index(j->mat, j->view, l, c);
    float *coeffs = j->mat->poly + i * (size_t)(j->degree + 1);
    const float lo = j->mat->poly_range[2 * i], hi = j->mat->poly_range[2 * i + 1];
    const double lambda = j->lambda;
    for (int m = 0; m <= j->degree; m++) {
        const double id = m == 0 ? (double)lo : m == 1 ? (double)hi - (double)lo : 0.0;
        coeffs[m] = (float)(lambda * coeffs[m] + (1.0 - lambda) * id);
    }
    if (lambda == 0.0)
        atomic_fetch_add(&j->identity, 1);
    btf__remap_errors(j->recon + image * j->texels, j->meas + image * j->texels, j->texels, coeffs,
                      j->degree, lo, hi, j->img_err + 2 * image);
}

/* Worker `index` of a phase: takes the next unit left until none is. */
static int work(void *arg, int index, int workers) {
    (void)workers;
    job *j = arg;
    btf_lafortune_fitter *f = NULL;
    btf__lm_batch *bf = NULL;
    float *v =
        j->scratch ? j->scratch + (size_t)index * CHUNK_TEXELS * 3 * (size_t)j->n_lights : NULL;
    if (j->phase == 1 && j->batch) {
        btf_error e = {0};
        btf_result r = btf__lm_batch_create_shape(j->data->light_dirs, j->n_lights, &j->lm,
                                                  j->shared ? BTF_LOBE_SHAPE_SHARED
                                                            : BTF_LOBE_SHAPE_PER_CHANNEL,
                                                  BTF__LMB_ISA_AUTO, &j->mat->allocator, &bf, &e);
        if (r == BTF_OK && j->diffuse > 0.0)
            r = btf__lm_batch_set_diffuse(bf, j->diffuse, &e);
        if (r != BTF_OK) {
            record_failure(j, 0, r, &e);
            return 1;
        }
    } else if (j->phase == 1 && !j->lin) {
        btf_lafortune_fitter_info fi = {.dirs = j->data->light_dirs,
                                        .n_dirs = j->n_lights,
                                        .lobes = j->lobes,
                                        .settings = &j->lm,
                                        .allocator = &j->mat->allocator,
                                        .shape = j->shared ? BTF_LOBE_SHAPE_SHARED
                                                           : BTF_LOBE_SHAPE_PER_CHANNEL};
        btf_error e = {0};
        btf_result r = btf_lafortune_fitter_create(&fi, &f, &e);
        if (r != BTF_OK) {
            record_failure(j, 0, r, &e);
            return 1;
        }
    }
    for (;;) {
        size_t u = atomic_fetch_add(&j->next, 1);
        if (u >= j->n_units)
            break;
        if (j->phase == 1)
            fit_chunk(j, index, f, bf, v, u);
        else if (j->phase == 2)
            remap_image(j, u);
        else if (j->phase == 3)
            shrink_sums(j, u);
        else
            shrink_image(j, u);
        atomic_fetch_add(&j->done, 1);
        report_progress(j, index);
    }
    btf_lafortune_fitter_destroy(f);
    btf__lm_batch_destroy(bf);
    return 0;
}

static btf_result run_phase(job *j, int phase, size_t units, int threads, double plo, double phi,
                            btf_error *err) {
    j->phase = phase;
    j->n_units = units;
    atomic_store(&j->next, 0);
    atomic_store(&j->done, 0);
    j->progress_lo = plo;
    j->progress_hi = phi;
    btf__parallel_for(threads, work, j);
    if (j->fail != BTF_OK) {
        if (err)
            *err = j->fail_err;
        return j->fail;
    }
    return BTF_OK;
}

/* Whether all n floats are finite, four at a time on their exponent bits
 * (all ones: infinite or NaN): the per-sample isfinite test with an exit
 * cannot be vectorised, and ran serially before the threads start, a pass
 * over 64 MB per 256 x 256 x 81 view. */
static int all_finite(const float *p, size_t n) {
    const v4i expo = {0x7f800000, 0x7f800000, 0x7f800000, 0x7f800000};
    v4i bad = {0, 0, 0, 0};
    size_t i = 0;
    for (; i + 4 <= n; i += 4)
        bad |= ((v4i)ld4(p + i) & expo) == expo;
    int any = (bad[0] | bad[1] | bad[2] | bad[3]) != 0;
    for (; i < n; i++)
        any |= !isfinite(p[i]);
    return !any;
}

static int lights_match(const btf_material *m, const btf_view_data *d, int *bad) {
    for (int l = 0; l < d->n_lights; l++) {
        const btf_direction *a = &m->light_dirs[l], *b = &d->light_dirs[l];
        if (!(fabsf(a->x - b->x) <= 1e-3f && fabsf(a->y - b->y) <= 1e-3f &&
              fabsf(a->z - b->z) <= 1e-3f)) {
            *bad = l;
            return 0;
        }
    }
    return 1;
}

static btf_result check_info(const btf_fit_view_info *info, job *j, btf_error *err) {
    if (!info || !info->data || !info->material)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "fit view: data and material required");
    const btf_view_data *d = info->data;
    btf_material *m = info->material;
    if (!d->samples || !d->light_dirs || d->width < 1 || d->height < 1 || d->n_lights < 1)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "fit view %d: the view data is empty",
                         info->view);
    if (!m->params || info->view < 0 || info->view >= m->n_views)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "fit view %d: not a view of the material (%d views)", info->view,
                         m->n_views);
    /* The material's shape and tables against the limits every part shares
     * (lobes, remap degree, parameter count, remap tables). */
    char what[48];
    snprintf(what, sizeof what, "fit view %d: material", info->view);
    btf_result r = btf_material_validate(m, BTF_MATERIAL_TABLES, what, err);
    if (r != BTF_OK)
        return r;
    if (info->model != m->model)
        return btf__fail(err, BTF_ERROR_MISMATCH,
                         "fit view %d: model %s requested, the material holds %s", info->view,
                         btf_model_name(info->model), btf_model_name(m->model));
    if (d->width != m->width || d->height != m->height)
        return btf__fail(err, BTF_ERROR_MISMATCH,
                         "fit view %d: data is %d x %d texels, the material %d x %d", info->view,
                         d->width, d->height, m->width, m->height);
    if (d->n_lights != m->n_lights)
        return btf__fail(err, BTF_ERROR_MISMATCH,
                         "fit view %d: data has %d lights, the material %d", info->view,
                         d->n_lights, m->n_lights);
    int bad = -1;
    if (!lights_match(m, d, &bad))
        return btf__fail(err, BTF_ERROR_MISMATCH,
                         "fit view %d: light %d of the data (%.4f %.4f %.4f) is not the "
                         "material's (%.4f %.4f %.4f)",
                         info->view, bad, d->light_dirs[bad].x, d->light_dirs[bad].y,
                         d->light_dirs[bad].z, m->light_dirs[bad].x, m->light_dirs[bad].y,
                         m->light_dirs[bad].z);
    j->model = m->model;
    j->lobes = 0;
    j->degree = 0;
    int needed;
    if (m->model == BTF_MODEL_LAFORTUNE || m->model == BTF_MODEL_LAFORTUNE_POLY) {
        if (info->lobes != 0 && info->lobes != m->lobes)
            return btf__fail(err, BTF_ERROR_MISMATCH,
                             "fit view %d: %d lobes requested, the material holds %d", info->view,
                             info->lobes, m->lobes);
        j->lobes = m->lobes;
        needed = 4 * m->lobes;
        if (!(info->diffuse >= 0.0 && info->diffuse <= 500.0))
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "fit view %d: diffuse exponent %g outside [0, 500] (0: none)",
                             info->view, info->diffuse);
        if (info->diffuse > 0.0 && (m->lobes != 2 || m->lobe_shape != BTF_LOBE_SHAPE_SHARED))
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "fit view %d: the diffuse term needs a material of 2 lobes of the "
                             "shared shape (it holds %d, %s)",
                             info->view, m->lobes, btf_lobe_shape_name(m->lobe_shape));
        if (info->diffuse > 0.0)
            needed = 5; /* one lobe's 3 + 2 albedos per channel */
        if (m->model == BTF_MODEL_LAFORTUNE_POLY) {
            if (info->poly_degree != m->poly_degree || info->mapping != m->mapping)
                return btf__fail(err, BTF_ERROR_MISMATCH,
                                 "fit view %d: remap of degree %d (%s) requested, the material "
                                 "holds degree %d (%s)",
                                 info->view, info->poly_degree, btf_mapping_name(info->mapping),
                                 m->poly_degree, btf_mapping_name(m->mapping));
            j->degree = m->poly_degree;
        }
    } else { /* PTM or HSH: btf_material_validate knows no other model */
        if (info->diffuse != 0.0)
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "fit view %d: the diffuse term is a Lafortune option, not %s",
                             info->view, btf_model_name(m->model));
        needed = m->model == BTF_MODEL_PTM ? BTF_PTM_COEFFS : BTF_HSH_COEFFS;
    }
    if (d->n_lights < needed)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "fit view %d: %d lights for %d free parameters of model %s: too few "
                         "samples to fit",
                         info->view, d->n_lights, needed, btf_model_name(m->model));
    const size_t texels = (size_t)d->width * (size_t)d->height;
    const size_t nl = (size_t)d->n_lights;
    /* the slow scan below only runs to name the first bad sample */
    const size_t scan = all_finite(d->samples, texels * 3 * nl) ? 0 : texels;
    for (size_t t = 0; t < scan; t++)
        for (size_t c = 0; c < 3; c++)
            for (size_t l = 0; l < nl; l++) {
                float v = d->samples[(t * 3 + c) * nl + l];
                if (!isfinite(v))
                    return btf__fail(err, BTF_ERROR_BAD_VALUE,
                                     "fit view %d: texel %zu (x %zu, y %zu) channel %c light %zu: "
                                     "sample is %s",
                                     info->view, t, t % (size_t)d->width, t / (size_t)d->width,
                                     "RGB"[c], l, isnan(v) ? "NaN" : "infinite");
            }
    j->data = d;
    j->mat = m;
    j->view = info->view;
    j->n_params = m->n_params;
    j->n_lights = d->n_lights;
    j->mapping = m->mapping;
    j->texels = texels;
    j->lm = btf_lm_settings_resolve(&info->lm);
    /* a material stored at half precision: no lobe's rho may exceed the
     * largest half (docs/model.md, "Bounded lobes"), decided here at fit
     * time rather than refused by the writer after the work is done */
    if (m->precision == BTF_PRECISION_HALF && j->lm.rho_max > 65504.0)
        j->lm.rho_max = 65504.0;
    return BTF_OK;
}

static int percentile(const size_t *hist, int max, size_t total, double q) {
    if (total == 0)
        return 0;
    size_t want = (size_t)ceil(q * (double)total);
    if (want < 1)
        want = 1;
    size_t acc = 0;
    for (int i = 0; i <= max; i++) {
        acc += hist[i];
        if (acc >= want)
            return i;
    }
    return max;
}

/* Takes the view's working buffers from ws; false when one is missing.
 * *hist: room for the iteration histogram, wanted only with stats. */
static bool take_buffers(job *j, btf_fit_workspace *ws, int laf, int remap, bool want_hist,
                         size_t **hist) {
    const int threads = j->threads;
    const size_t fits = j->texels * 3;
    const size_t nl = (size_t)j->n_lights, n_ranges = (size_t)threads * nl * 3;
    size_t samples;
    /* the products are checked once: every other size below is smaller */
    int ok = btf__mul_size(fits, nl, &samples) && btf__mul_size(samples, sizeof(float), &samples);
    if (ok) {
        j->err_sums = ws_take(ws, WS_ERR_SUMS, j->n_chunks * 6 * sizeof(double), 0);
        ok = j->err_sums != NULL;
    }
    if (ok && laf) {
        j->its = ws_take(ws, WS_ITS, fits * sizeof *j->its, 0);
        j->stops = ws_take(ws, WS_STOPS, fits * sizeof *j->stops, 0);
        j->scratch =
            ws_take(ws, WS_SCRATCH, (size_t)threads * CHUNK_TEXELS * 3 * nl * sizeof(float), 0);
        /* room for every iteration count; only the part up to the largest
         * count seen is cleared and touched */
        *hist = want_hist ? ws_take(ws, WS_HIST, (MAX_ITER_COUNT + 1) * sizeof **hist, 0) : NULL;
        ok = j->its && j->stops && j->scratch && (*hist || !want_hist);
    }
    if (ok && remap) {
        j->recon = ws_take(ws, WS_RECON, samples, 1);
        j->meas = ws_take(ws, WS_MEAS, samples, 1);
        j->img_err = ws_take(ws, WS_IMG_ERR, nl * 3 * 2 * sizeof(double), 0);
        j->wrange = ws_take(ws, WS_WRANGE, n_ranges * 4 * sizeof(float), 0);
        j->wnan = ws_take(ws, WS_WNAN, (size_t)threads, 0);
        j->n_neigh = j->n_lights - 1 < SHRINK_NEIGHBOURS ? j->n_lights - 1 : SHRINK_NEIGHBOURS;
        j->neigh = ws_take(ws, WS_NEIGH, nl * SHRINK_NEIGHBOURS * sizeof(int), 0);
        j->shrink = ws_take(ws, WS_SHRINK, nl * 3 * 4 * sizeof(double), 0);
        ok = j->recon && j->meas && j->img_err && j->wrange && j->wnan && j->neigh && j->shrink;
        for (size_t k = 0; ok && k < n_ranges; k++) {
            j->wrange[4 * k] = j->wrange[4 * k + 2] = INFINITY;
            j->wrange[4 * k + 1] = j->wrange[4 * k + 3] = -INFINITY;
        }
        if (ok)
            memset(j->wnan, 0, (size_t)threads);
    }
    return ok;
}

/* Mean absolute and root mean square errors, overall and per channel. */
static void fill_error_stats(const job *j, int remap, btf_fit_view_stats *stats) {
    double sum[6] = {0};
    if (remap) {
        for (size_t im = 0; im < (size_t)j->n_lights * 3; im++) {
            sum[im % 3] += j->img_err[2 * im];
            sum[3 + im % 3] += j->img_err[2 * im + 1];
        }
    } else {
        for (size_t c = 0; c < j->n_chunks; c++)
            for (int k = 0; k < 6; k++)
                sum[k] += j->err_sums[c * 6 + k];
    }
    double per_channel = (double)j->texels * (double)j->n_lights;
    for (int c = 0; c < 3; c++) {
        stats->mae_channel[c] = sum[c] / per_channel;
        stats->rmse_channel[c] = sqrt(sum[3 + c] / per_channel);
    }
    stats->mae = (sum[0] + sum[1] + sum[2]) / (3.0 * per_channel);
    stats->rmse = sqrt((sum[3] + sum[4] + sum[5]) / (3.0 * per_channel));
}

/* Fit count, stop reasons and iteration count statistics of a Lafortune fit. */
static void fill_iteration_stats(const job *j, size_t *hist, btf_fit_view_stats *stats) {
    const size_t fits = j->texels * 3;
    /* a shared fit is one per texel: its count is channel 0's */
    const size_t step = j->shared ? 3 : 1, n_fits = fits / step;
    stats->fits = n_fits;
    int max_it = 0;
    for (size_t i = 0; i < fits; i += step)
        max_it = j->its[i] > max_it ? j->its[i] : max_it;
    memset(hist, 0, ((size_t)max_it + 1) * sizeof *hist);
    double it_sum = 0.0;
    for (size_t i = 0; i < fits; i += step) {
        it_sum += j->its[i];
        if (j->stops[i] < BTF_LM_STOP_COUNT)
            stats->stop_counts[j->stops[i]]++;
        hist[j->its[i]]++;
    }
    stats->iterations_mean = it_sum / (double)n_fits;
    stats->iterations_median = percentile(hist, max_it, n_fits, 0.5);
    stats->iterations_p99 = percentile(hist, max_it, n_fits, 0.99);
}

btf_result btf_fit_view(const btf_fit_view_info *info, btf_fit_view_stats *stats, btf_error *err) {
    const double t_start = now_s();
    job *j = NULL;
    btf_result r;
    if (stats)
        memset(stats, 0, sizeof *stats);
    if (!info || !info->data || !info->material)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "fit view: data and material required");
    const btf_allocator *a = &info->material->allocator;
    /* without a workspace, one that lives for this call only */
    btf_fit_workspace own = {.allocator = *a};
    btf_fit_workspace *ws = info->workspace ? info->workspace : &own;
    j = btf__calloc(a, 1, sizeof *j);
    if (!j)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "fit view %d: out of memory", info->view);
    r = check_info(info, j, err);
    if (r != BTF_OK) {
        btf__free(a, j);
        return r;
    }
    pthread_mutex_init(&j->lock, NULL);
    atomic_init(&j->next, 0);
    atomic_init(&j->done, 0);
    atomic_init(&j->identity, 0);
    j->progress = info->progress;
    j->progress_user = info->progress_user;
    /* 0: the calling thread alone, as 1 */
    int threads = btf__thread_count(info->threads < 1 ? 1 : info->threads, BTF__MAX_THREADS);
    const int laf = j->model == BTF_MODEL_LAFORTUNE || j->model == BTF_MODEL_LAFORTUNE_POLY;
    const int remap = j->model == BTF_MODEL_LAFORTUNE_POLY && j->degree > 0;
    j->threads = threads;
    btf_linear_fitter *lin = NULL;
    size_t *hist = NULL;

    r = btf_material_alloc_view(j->mat, j->view, err);
    if (r != BTF_OK)
        goto done;
    j->params = j->mat->params[j->view];
    j->n_chunks = (j->texels + CHUNK_TEXELS - 1) / CHUNK_TEXELS;
    bool ok = take_buffers(j, ws, laf, remap, stats != NULL, &hist);
    j->shared = laf && j->mat->lobe_shape == BTF_LOBE_SHAPE_SHARED;
    j->diffuse = laf && info->diffuse > 0.0 ? info->diffuse : 0.0;
    j->batch = laf && (j->lobes == 1 || j->diffuse > 0.0);
    if (!ok) {
        r = btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "fit view %d: out of memory for %zu texels",
                      j->view, j->texels);
        goto done;
    }
    if (!laf) {
        r = btf_linear_fitter_create(j->model, j->data->light_dirs, j->n_lights, a, &lin, err);
        if (r != BTF_OK)
            goto done;
        j->lin = lin;
    }

    double t0 = now_s();
    r = run_phase(j, 1, j->n_chunks, threads, 0.0, remap ? FIT_SHARE : 1.0, err);
    if (r != BTF_OK)
        goto done;
    double t1 = now_s();
    if (remap) {
        r = run_phase(j, 2, (size_t)j->n_lights * 3, threads, FIT_SHARE, 1.0, err);
        if (r != BTF_OK)
            goto done;
        if (j->n_neigh > 0) {
            nearest_lights(j);
            r = run_phase(j, 3, (size_t)j->n_lights * 3, threads, 1.0, 1.0, err);
            if (r != BTF_OK)
                goto done;
            j->lambda = shrink_factor(j);
            if (j->lambda < 1.0) {
                r = run_phase(j, 4, (size_t)j->n_lights * 3, threads, 1.0, 1.0, err);
                if (r != BTF_OK)
                    goto done;
            }
        }
    }
    double t2 = remap ? now_s() : t1;
    if (j->progress)
        j->progress(j->progress_user, 1.0);

    if (stats) {
        stats->texels = j->texels;
        stats->seconds_fit = t1 - t0;
        stats->seconds_poly = t2 - t1;
        stats->remap_identity = atomic_load(&j->identity);
        fill_error_stats(j, remap, stats);
        if (laf)
            fill_iteration_stats(j, hist, stats);
        stats->seconds_total = now_s() - t_start;
    }

done:
    btf_linear_fitter_destroy(lin);
    if (ws == &own)
        ws_release(&own);
    pthread_mutex_destroy(&j->lock);
    btf__free(a, j);
    return r;
}
