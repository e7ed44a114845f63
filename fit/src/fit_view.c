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
#include "internal.h"
#include "lm_batch.h"
#include "model_internal.h"
#include "remap_internal.h"

#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#if defined(__linux__)
#include <sys/mman.h>
#endif

#define CHUNK_TEXELS 64
#define MAX_THREADS  256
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
    unsigned short *its; /* per fit */
    unsigned char *stops;
    double *err_sums; /* per chunk: |e| and e^2 per channel (6 doubles) */
    const btf_linear_fitter *lin;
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
} job;

typedef struct worker {
    job *j;
    int index;
    pthread_t thread;
} worker;

/* The image-major copies are written once per view into fresh memory: with
 * 4 KiB pages a 256 x 256 x 81-light view takes 32k page faults, which cost
 * more than the fits in a virtual machine. Ask for huge pages (advice only). */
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
            const float *p = j->params + (t * 3 + (size_t)c) * (size_t)j->n_params;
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
                        size_t i = ((size_t)j->view * (size_t)nl + (size_t)l) * 3 + (size_t)c;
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
    float *wr = j->wrange + (size_t)wi * nl * 3 * 4;
    int nan = 0;
    for (size_t l = 0; l < nl; l++)
        for (size_t c = 0; c < 3; c++) {
            float *yr = j->recon + (l * 3 + c) * j->texels + t0;
            float *xr = j->meas + (l * 3 + c) * j->texels + t0;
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
        btf_result r =
            btf__lm_batch_fit(bf, j->data->samples + t0 * 3 * (size_t)nl, (size_t)nl, nf, fits, &e);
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
        if (!bf) {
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
        j->its[fit_index] = (unsigned short)(fit->iterations > 65535 ? 65535 : fit->iterations);
        j->stops[fit_index] = (unsigned char)fit->stop;
        float *vk = v + k * (size_t)nl;
        if (bf) {
            btf__lm_batch_eval(bf, p, 0, 1, vk, 0);
        } else {
            for (int l = 0; l < nl; l++) {
                const btf_direction *u = &j->data->light_dirs[l];
                vk[l] = btf_lafortune_eval(p, j->lobes, u->x, u->y, u->z);
            }
        }
    }
    store_chunk(j, wi, t0, t1, v, acc);
}

/* Error of the remapped model on one image, from the image-major copies. */
static void image_errors(job *j, size_t image) {
    const int nl = j->n_lights;
    const int l = (int)(image / 3), c = (int)(image % 3);
    const size_t i = ((size_t)j->view * (size_t)nl + (size_t)l) * 3 + (size_t)c;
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
    const size_t i = ((size_t)j->view * (size_t)nl + (size_t)l) * 3 + (size_t)c;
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

static void *work(void *arg) {
    worker *w = arg;
    job *j = w->j;
    btf_lafortune_fitter *f = NULL;
    btf__lm_batch *bf = NULL;
    float *v = NULL;
    if (j->phase == 1 && !j->lin) {
        v = btf__alloc(j->mat->allocator, sizeof(float) * CHUNK_TEXELS * 3 * (size_t)j->n_lights);
        if (!v) {
            btf_error e = {0};
            btf__fail(&e, BTF_ERROR_OUT_OF_MEMORY, "fit view %d: out of memory", j->view);
            record_failure(j, 0, BTF_ERROR_OUT_OF_MEMORY, &e);
            return NULL;
        }
    }
    if (j->phase == 1 && j->batch) {
        btf_error e = {0};
        btf_result r = btf__lm_batch_create(j->data->light_dirs, j->n_lights, &j->lm,
                                            BTF__LMB_ISA_AUTO, j->mat->allocator, &bf, &e);
        if (r != BTF_OK) {
            record_failure(j, 0, r, &e);
            btf__free(j->mat->allocator, v);
            return NULL;
        }
    } else if (j->phase == 1 && !j->lin) {
        btf_lafortune_fitter_info fi = {.dirs = j->data->light_dirs,
                                        .n_dirs = j->n_lights,
                                        .lobes = j->lobes,
                                        .settings = &j->lm,
                                        .allocator = j->mat->allocator};
        btf_error e = {0};
        btf_result r = btf_lafortune_fitter_create(&fi, &f, &e);
        if (r != BTF_OK) {
            record_failure(j, 0, r, &e);
            btf__free(j->mat->allocator, v);
            return NULL;
        }
    }
    for (;;) {
        size_t u = atomic_fetch_add(&j->next, 1);
        if (u >= j->n_units)
            break;
        if (j->phase == 1)
            fit_chunk(j, w->index, f, bf, v, u);
        else
            remap_image(j, u);
        atomic_fetch_add(&j->done, 1);
        report_progress(j, w->index);
    }
    btf_lafortune_fitter_destroy(f);
    btf__lm_batch_destroy(bf);
    btf__free(j->mat->allocator, v);
    return NULL;
}

static btf_result run_phase(job *j, int phase, size_t units, int threads, double plo, double phi,
                            btf_error *err) {
    j->phase = phase;
    j->n_units = units;
    atomic_store(&j->next, 0);
    atomic_store(&j->done, 0);
    j->progress_lo = plo;
    j->progress_hi = phi;
    worker ws[MAX_THREADS];
    int started = 1;
    for (int i = 0; i < threads; i++) {
        ws[i].j = j;
        ws[i].index = i;
    }
    for (int i = 1; i < threads; i++) {
        if (pthread_create(&ws[i].thread, NULL, work, &ws[i]) != 0)
            break; /* fewer threads only cost time: the chunks still all get done */
        started++;
    }
    work(&ws[0]);
    for (int i = 1; i < started; i++)
        pthread_join(ws[i].thread, NULL);
    if (j->fail != BTF_OK) {
        if (err)
            *err = j->fail_err;
        return j->fail;
    }
    return BTF_OK;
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
        if (m->lobes < 1 || m->lobes > BTF_MAX_LOBES)
            return btf__fail(err, BTF_ERROR_UNSUPPORTED,
                             "fit view %d: %d lobes, the fitter supports 1 to %d", info->view,
                             m->lobes, BTF_MAX_LOBES);
        j->lobes = m->lobes;
        needed = 4 * m->lobes;
        if (m->model == BTF_MODEL_LAFORTUNE_POLY) {
            if (info->poly_degree != m->poly_degree || info->mapping != m->mapping)
                return btf__fail(err, BTF_ERROR_MISMATCH,
                                 "fit view %d: remap of degree %d (%s) requested, the material "
                                 "holds degree %d (%s)",
                                 info->view, info->poly_degree, btf_mapping_name(info->mapping),
                                 m->poly_degree, btf_mapping_name(m->mapping));
            if (m->poly_degree > BTF_REMAP_MAX_DEGREE)
                return btf__fail(err, BTF_ERROR_UNSUPPORTED,
                                 "fit view %d: polynomial degree %d, the fitter supports 0 to %d",
                                 info->view, m->poly_degree, BTF_REMAP_MAX_DEGREE);
            if (m->poly_degree > 0 && (!m->poly || !m->poly_range))
                return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                                 "fit view %d: the material has no polynomial tables", info->view);
            j->degree = m->poly_degree;
        }
    } else if (m->model == BTF_MODEL_PTM || m->model == BTF_MODEL_HSH) {
        needed = m->model == BTF_MODEL_PTM ? BTF_PTM_COEFFS : BTF_HSH_COEFFS;
    } else {
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "fit view %d: unknown model %d",
                         info->view, (int)m->model);
    }
    if (m->n_params != btf_model_param_count(m->model, m->lobes))
        return btf__fail(err, BTF_ERROR_MISMATCH,
                         "fit view %d: the material has %d parameters per channel, model %s "
                         "needs %d",
                         info->view, m->n_params, btf_model_name(m->model),
                         btf_model_param_count(m->model, m->lobes));
    if (d->n_lights < needed)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "fit view %d: %d lights for %d free parameters of model %s: too few "
                         "samples to fit",
                         info->view, d->n_lights, needed, btf_model_name(m->model));
    const size_t texels = (size_t)d->width * (size_t)d->height;
    const size_t nl = (size_t)d->n_lights;
    for (size_t t = 0; t < texels; t++)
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

btf_result btf_fit_view(const btf_fit_view_info *info, btf_fit_view_stats *stats, btf_error *err) {
    const double t_start = now_s();
    job *j = NULL;
    btf_result r;
    if (stats)
        memset(stats, 0, sizeof *stats);
    if (!info || !info->data || !info->material)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "fit view: data and material required");
    const btf_allocator *a = info->material->allocator;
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
    int threads =
        info->threads < 1 ? 1 : (info->threads > MAX_THREADS ? MAX_THREADS : info->threads);
    const int laf = j->model == BTF_MODEL_LAFORTUNE || j->model == BTF_MODEL_LAFORTUNE_POLY;
    const int remap = j->model == BTF_MODEL_LAFORTUNE_POLY && j->degree > 0;
    const size_t fits = j->texels * 3;
    j->threads = threads;
    btf_linear_fitter *lin = NULL;
    size_t samples;

    r = btf_material_alloc_view(j->mat, j->view, err);
    if (r != BTF_OK)
        goto done;
    j->params = j->mat->params[j->view];
    j->n_chunks = (j->texels + CHUNK_TEXELS - 1) / CHUNK_TEXELS;
    j->err_sums = btf__calloc(a, j->n_chunks * 6, sizeof(double));
    if (laf) {
        j->its = btf__calloc(a, fits, sizeof *j->its);
        j->stops = btf__calloc(a, fits, sizeof *j->stops);
    }
    if (remap && btf__mul_size(fits, (size_t)j->n_lights, &samples)) {
        j->recon = btf__alloc(a, samples * sizeof(float));
        j->meas = btf__alloc(a, samples * sizeof(float));
        j->img_err = btf__calloc(a, (size_t)j->n_lights * 3 * 2, sizeof(double));
        j->wrange = btf__alloc(a, (size_t)threads * (size_t)j->n_lights * 3 * 4 * sizeof(float));
        j->wnan = btf__calloc(a, (size_t)threads, 1);
        for (size_t k = 0; j->wrange && k < (size_t)threads * (size_t)j->n_lights * 3; k++) {
            j->wrange[4 * k] = j->wrange[4 * k + 2] = INFINITY;
            j->wrange[4 * k + 1] = j->wrange[4 * k + 3] = -INFINITY;
        }
        advise_huge(j->recon, samples * sizeof(float));
        advise_huge(j->meas, samples * sizeof(float));
    }
    j->batch = laf && j->lobes == 1;
    if (!j->err_sums || (laf && (!j->its || !j->stops)) ||
        (remap && (!j->recon || !j->meas || !j->img_err || !j->wrange || !j->wnan))) {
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
    }
    double t2 = remap ? now_s() : t1;
    if (j->progress)
        j->progress(j->progress_user, 1.0);

    if (stats) {
        stats->texels = j->texels;
        stats->seconds_fit = t1 - t0;
        stats->seconds_poly = t2 - t1;
        stats->remap_identity = atomic_load(&j->identity);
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
        if (laf) {
            stats->fits = fits;
            int max_it = 65535;
            size_t *hist = btf__calloc(a, (size_t)max_it + 1, sizeof *hist);
            double it_sum = 0.0;
            for (size_t i = 0; i < fits; i++) {
                it_sum += j->its[i];
                if (j->stops[i] < BTF_LM_STOP_COUNT)
                    stats->stop_counts[j->stops[i]]++;
                if (hist)
                    hist[j->its[i]]++;
            }
            stats->iterations_mean = it_sum / (double)fits;
            if (hist) {
                stats->iterations_median = percentile(hist, max_it, fits, 0.5);
                stats->iterations_p99 = percentile(hist, max_it, fits, 0.99);
                btf__free(a, hist);
            }
        }
        stats->seconds_total = now_s() - t_start;
    }

done:
    btf_linear_fitter_destroy(lin);
    btf__free(a, j->recon);
    btf__free(a, j->meas);
    btf__free(a, j->img_err);
    btf__free(a, j->wrange);
    btf__free(a, j->wnan);
    btf__free(a, j->its);
    btf__free(a, j->stops);
    btf__free(a, j->err_sums);
    pthread_mutex_destroy(&j->lock);
    btf__free(a, j);
    return r;
}
