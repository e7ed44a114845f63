/* `btf bench`: run time against error of the Lafortune fit and the remap,
 * side by side with cminpack's lmder fitting the same model from the same
 * start on the same texels, in the same process. A benchmark, not a test: it
 * measures and reports, it never decides. cminpack is linked into the `btf`
 * tool only, never into libbtf_fit. */
#include "cli.h"
#include "btf/btf_util.h"

#include "btf/btf_dataset.h"
#include "btf/btf_material.h"
#include "btf/btf_model.h"
#include "btf/btf_synth.h"

#include <cminpack.h>
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static const char *const usage =
    "usage: btf bench [DATASET] [options]\n"
    "\n"
    "Measures fits per second per core against fit error for the settings that\n"
    "trade one for the other, with cminpack's lmder (same model, same start, same\n"
    "texels) as the baseline. Without DATASET it synthesises its own texels: the\n"
    "wool material (one view of btf synth) and grazing lobes (peak 65-75 deg,\n"
    "n 30-50, 1% noise).\n"
    "\n"
    "options:\n"
    "  --texels N      texels per case (default 10000, --quick 500); 3 fits each\n"
    "  --view V        DATASET: the view to take texels from (default: the middle one)\n"
    "  --quick         a small sweep (the test suite's smoke run)\n"
    "  -q, --quiet     only the summary, not the per-setting table\n"
    "  --json          print the report as JSON on stdout\n"
    "  --csv FILE      write one row per setting as CSV\n"
    "  --plot FILE.png error against run time (Pareto front), drawn by gnuplot\n"
    "\n"
    "codebook sweep (issue 15): btf bench DATASET --material MATERIAL --codebooks K1,K2,...\n"
    "  compresses MATERIAL (fitted from DATASET) at each K and prints bytes on disk and on\n"
    "  the GPU, the ratios against the raw 8-bit images and the RGBA8 texture array with\n"
    "  its mips, MAE / PSNR / colour score against DATASET's images and the time\n"
    "  --index-views N views sharing an index map (default 1)\n"
    "  --out-dir DIR   keep the compressed materials there (default: removed)\n"
    "  --threads N     compression threads (default: one per CPU)\n"
    "  --plot FILE.png bytes against MAE, the uncompressed material and 1:15 marked\n"
    "\n"
    "Times are thread CPU seconds (CLOCK_THREAD_CPUTIME_ID) per fit and wall time;\n"
    "on a shared machine the CPU time is the steadier of the two.\n"
    "\n"
    "examples:\n"
    "  btf bench --plot bench.png\n"
    "  btf bench wool64 --view 40 --json > bench.json\n";

/* METHOD_SHARED: the batched fitter of the shared lobe shape, one joint fit
 * per texel over its three channels (fits t * 3 + c, c < 3); METHOD_DIFFUSE
 * the same with the diffuse term of `btf fit --diffuse` (10 parameters a
 * fit: the lobe and the term as a second lobe) */
enum {
    METHOD_BATCH,
    METHOD_SCALAR,
    METHOD_CMINPACK,
    METHOD_PIPELINE,
    METHOD_SHARED,
    METHOD_DIFFUSE
};
static const char *const method_names[] = {"batch",    "scalar", "cminpack",
                                           "fit_view", "shared", "diffuse"};

/* Parameters a fit in a row's buffer. */
static int method_params(int method) {
    return method == METHOD_DIFFUSE ? 2 * BTF_LAFORTUNE_PARAMS : BTF_LAFORTUNE_PARAMS;
}

typedef struct bench_case {
    char name[32];
    int n_dirs;
    btf_direction *dirs;
    btf_direction view_dir;
    int width, height; /* the fits form a width x height x RGB image */
    size_t fits;
    float *y;        /* fits x n_dirs */
    float *start;    /* fits x 5: the shared data-driven start */
    double *chi2_cm; /* per fit: cminpack's residual at the default settings */
    double cm_fits_per_s, cm_median_rms;
    double def_fits, def_cpu, def_median_ratio, def_worse;
    double shared_texels_per_s;  /* the shared-shape batched fitter, 1 thread */
    double diffuse_texels_per_s; /* the same with the diffuse term (--diffuse) */
} bench_case;

typedef struct bench_row {
    char case_name[32], method[16], isa[8], precision[8], mapping[12], params[8];
    int max_iter, threads, degree;
    double ftol, xtol;
    double fits_per_s_core, wall_s, cpu_s, it_mean;
    int it_median, it_p99;
    double mae, psnr, worse_share, median_ratio;
} bench_row;

typedef struct bench_opts {
    const char *dataset, *csv, *plot;
    int texels, view;
    bool quick, json, quiet;
    btf_bench_codebook_opts z; /* --codebooks */
} bench_opts;

static double thread_cpu_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- residuals, evaluated alike for every method: in double from the
 * float parameters as stored ---- */

/* One lobe (rho, dx, dy, dz, n) at direction u. */
static double lobe_value(const float *p, const btf_direction *u) {
    double c = (double)p[1] * u->x + (double)p[2] * u->y + (double)p[3] * u->z;
    return c > 0.0 && p[0] != 0.0f ? p[0] * exp(p[4] * log(c)) : 0.0;
}

/* lobes: 1, or 2 (the diffuse row's lobe and term) */
static double fit_chi2(const float *p, int lobes, const float *y, const btf_direction *dirs, int n,
                       double *abs_sum) {
    double chi2 = 0.0, ae = 0.0;
    for (int i = 0; i < n; i++) {
        double m = lobe_value(p, &dirs[i]);
        if (lobes == 2)
            m += lobe_value(p + BTF_LAFORTUNE_PARAMS, &dirs[i]);
        double r = y[i] - m;
        chi2 += r * r;
        ae += fabs(r);
    }
    if (abs_sum)
        *abs_sum += ae;
    return chi2;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static double median_of(double *v, size_t n) {
    if (n == 0)
        return 0.0;
    qsort(v, n, sizeof *v, cmp_double);
    return v[n / 2];
}

static int cmp_int(const void *a, const void *b) {
    int x = *(const int *)a, y = *(const int *)b;
    return x < y ? -1 : x > y;
}

static int percentile_int(const int *v, size_t n, double q) {
    if (n == 0)
        return 0;
    int *c = malloc(n * sizeof *c);
    if (!c)
        return 0;
    memcpy(c, v, n * sizeof *c);
    qsort(c, n, sizeof *c, cmp_int);
    size_t at = (size_t)ceil(q * (double)n);
    at = at < 1 ? 0 : at - 1;
    int r = c[at < n ? at : n - 1];
    free(c);
    return r;
}

/* MAE, PSNR (peak 1), share of fits more than 1% above cminpack's residual,
 * ratio of the median RMS residuals. */
typedef struct score_acc {
    double ae, se;
    size_t worse;
    double *rms; /* per-fit RMS residual; NULL when out of memory (no median then) */
} score_acc;

static void score_begin(score_acc *a, const bench_case *bc) {
    *a = (score_acc){.rms = malloc(bc->fits * sizeof *a->rms)};
}

/* Adds fit f's squared residual sum (its absolute errors are already in a->ae). */
static void score_add(score_acc *a, const bench_case *bc, size_t f, double chi2) {
    a->se += chi2;
    if (bc->chi2_cm && chi2 > 1.01 * bc->chi2_cm[f] + 1e-12)
        a->worse++;
    if (a->rms)
        a->rms[f] = sqrt(chi2 / bc->n_dirs);
}

static void score_end(score_acc *a, const bench_case *bc, bench_row *row) {
    double count = (double)bc->fits * bc->n_dirs;
    row->mae = a->ae / count;
    row->psnr = a->se > 0.0 ? 10.0 * log10(count / a->se) : 999.0;
    row->worse_share = bc->chi2_cm ? (double)a->worse / (double)bc->fits : 0.0;
    double med = a->rms ? median_of(a->rms, bc->fits) : 0.0;
    row->median_ratio = bc->cm_median_rms > 0.0 ? med / bc->cm_median_rms : 1.0;
    free(a->rms);
}

static void score(const bench_case *bc, const float *params, int ps, bench_row *row) {
    const int n = bc->n_dirs;
    score_acc a;
    score_begin(&a, bc);
    for (size_t f = 0; f < bc->fits; f++)
        score_add(&a, bc, f,
                  fit_chi2(params + f * (size_t)ps, ps / BTF_LAFORTUNE_PARAMS,
                           bc->y + f * (size_t)n, bc->dirs, n, &a.ae));
    score_end(&a, bc, row);
}

/* ---- cminpack lmder on the same model: x = (rho, a, b, ln n) with the lobe
 * direction normalize(d0 + a e1 + b e2) around the start direction d0 ---- */

typedef struct cm_ctx {
    const float *y;
    const btf_direction *dirs;
    double d0[3], e1[3], e2[3], m_lo, m_hi;
} cm_ctx;

static void cm_basis(const double d[3], double e1[3], double e2[3]) {
    double t[3] = {0, 0, 0};
    double ax = fabs(d[0]), ay = fabs(d[1]), az = fabs(d[2]);
    t[ax <= ay && ax <= az ? 0 : (ay <= az ? 1 : 2)] = 1.0;
    e1[0] = t[1] * d[2] - t[2] * d[1];
    e1[1] = t[2] * d[0] - t[0] * d[2];
    e1[2] = t[0] * d[1] - t[1] * d[0];
    double len = sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]);
    for (int k = 0; k < 3; k++)
        e1[k] /= len;
    e2[0] = d[1] * e1[2] - d[2] * e1[1];
    e2[1] = d[2] * e1[0] - d[0] * e1[2];
    e2[2] = d[0] * e1[1] - d[1] * e1[0];
}

static void cm_direction(const cm_ctx *c, const double *x, double d[3], double *len) {
    double l2 = 0.0;
    for (int k = 0; k < 3; k++) {
        d[k] = c->d0[k] + x[1] * c->e1[k] + x[2] * c->e2[k];
        l2 += d[k] * d[k];
    }
    *len = sqrt(l2);
    for (int k = 0; k < 3; k++)
        d[k] /= *len;
}

static int cm_fcn(void *p, int m, int n, const double *x, double *fvec, double *fjac, int ldfjac,
                  int iflag) {
    (void)n;
    const cm_ctx *c = p;
    double d[3], len;
    cm_direction(c, x, d, &len);
    double lm = x[3] < c->m_lo ? c->m_lo : (x[3] > c->m_hi ? c->m_hi : x[3]);
    double ne = exp(lm);
    int free_n = x[3] >= c->m_lo && x[3] <= c->m_hi;
    double de1 = d[0] * c->e1[0] + d[1] * c->e1[1] + d[2] * c->e1[2];
    double de2 = d[0] * c->e2[0] + d[1] * c->e2[1] + d[2] * c->e2[2];
    for (int i = 0; i < m; i++) {
        const btf_direction *u = &c->dirs[i];
        double cu = d[0] * u->x + d[1] * u->y + d[2] * u->z;
        double g = 0.0, lc = 0.0;
        if (cu > 0.0) {
            lc = log(cu);
            g = exp(ne * lc);
        }
        if (iflag == 1) {
            fvec[i] = x[0] * g - c->y[i];
            continue;
        }
        double cb = cu > 1e-6 ? cu : 1e-6;
        double vn = cu > 0.0 ? x[0] * ne * g / cb : 0.0;
        double u1 = c->e1[0] * u->x + c->e1[1] * u->y + c->e1[2] * u->z;
        double u2 = c->e2[0] * u->x + c->e2[1] * u->y + c->e2[2] * u->z;
        fjac[i] = g;
        fjac[ldfjac + i] = vn * (u1 - cu * de1) / len;
        fjac[2 * ldfjac + i] = vn * (u2 - cu * de2) / len;
        fjac[3 * ldfjac + i] = free_n ? x[0] * g * lc * ne : 0.0;
    }
    return 0;
}

typedef struct cm_work {
    double *fvec, *fjac, *wa4;
} cm_work;

static int cm_fit(const cm_ctx *proto, const float *y, const float *start,
                  const btf_direction *dirs, int n, const btf_lm_settings *s, cm_work *w,
                  float *out) {
    cm_ctx c = *proto;
    c.y = y;
    c.dirs = dirs;
    for (int k = 0; k < 3; k++)
        c.d0[k] = start[1 + k];
    double l = sqrt(c.d0[0] * c.d0[0] + c.d0[1] * c.d0[1] + c.d0[2] * c.d0[2]);
    if (!(l > 0.0)) {
        c.d0[0] = c.d0[1] = 0.0;
        c.d0[2] = l = 1.0;
    }
    for (int k = 0; k < 3; k++)
        c.d0[k] /= l;
    cm_basis(c.d0, c.e1, c.e2);
    double x[4] = {start[0], 0.0, 0.0, log(start[4] > 0.0f ? start[4] : 1.0f)};
    if (!(x[0] > 0.0)) { /* a trivial texel: the zero lobe */
        memcpy(out, start, 5 * sizeof(float));
        return 0;
    }
    double diag[4], qtf[4], wa1[4], wa2[4], wa3[4];
    int ipvt[4], nfev = 0, njev = 0;
    lmder(cm_fcn, &c, n, 4, x, w->fvec, w->fjac, n, s->ftol, s->xtol, 0.0, 2 * s->max_iterations,
          diag, 1, 100.0, 0, &nfev, &njev, ipvt, qtf, wa1, wa2, wa3, w->wa4);
    double d[3], len;
    cm_direction(&c, x, d, &len);
    double lm = x[3] < c.m_lo ? c.m_lo : (x[3] > c.m_hi ? c.m_hi : x[3]);
    out[0] = x[0] > 0.0 && isfinite(x[0]) ? (float)x[0] : 0.0f;
    out[1] = (float)d[0];
    out[2] = (float)d[1];
    out[3] = (float)d[2];
    out[4] = (float)exp(lm);
    if (!(isfinite(out[1]) && isfinite(out[2]) && isfinite(out[3]))) {
        memcpy(out, start, 5 * sizeof(float));
    }
    return njev;
}

/* ---- one LM setting over a case, split over threads ---- */

typedef struct lm_task {
    const bench_case *bc;
    int method;
    btf_lafortune_isa isa;
    btf_lm_settings s;
    size_t f0, f1;
    float *params;
    int *its;
    double cpu;
    btf_result r;
    btf_error err;
} lm_task;

static void *lm_thread(void *arg) {
    lm_task *t = arg;
    const bench_case *bc = t->bc;
    const int n = bc->n_dirs;
    const size_t count = t->f1 - t->f0;
    t->r = BTF_OK;
    btf_lafortune_fit *fits = NULL;
    if (t->method != METHOD_CMINPACK) {
        fits = malloc((count ? count : 1) * sizeof *fits);
        if (!fits) {
            t->r = btf_cli_fail(&t->err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
            return NULL;
        }
    }
    if (t->method == METHOD_SHARED || t->method == METHOD_DIFFUSE) {
        btf_lafortune_batch *b = NULL;
        btf_lafortune_batch_info bi = {
            .dirs = bc->dirs,
            .n_dirs = n,
            .settings = &t->s,
            .isa = t->isa,
            .shape = BTF_LOBE_SHAPE_SHARED,
            .diffuse = t->method == METHOD_DIFFUSE ? BTF_DIFFUSE_DEFAULT_EXPONENT : 0.0};
        t->r = btf_lafortune_batch_create(&bi, &b, &t->err);
        if (t->r == BTF_OK) {
            double c0 = thread_cpu_s();
            t->r = btf_lafortune_batch_fit(b, bc->y + t->f0 * (size_t)n, 3 * (size_t)n, count / 3,
                                           fits, &t->err);
            t->cpu = thread_cpu_s() - c0;
        }
        btf_lafortune_batch_destroy(b);
    } else if (t->method == METHOD_BATCH) {
        btf_lafortune_batch *b = NULL;
        btf_lafortune_batch_info bi = {
            .dirs = bc->dirs, .n_dirs = n, .settings = &t->s, .isa = t->isa};
        t->r = btf_lafortune_batch_create(&bi, &b, &t->err);
        if (t->r == BTF_OK) {
            double c0 = thread_cpu_s();
            t->r = btf_lafortune_batch_fit(b, bc->y + t->f0 * (size_t)n, (size_t)n, count, fits,
                                           &t->err);
            t->cpu = thread_cpu_s() - c0;
        }
        btf_lafortune_batch_destroy(b);
    } else if (t->method == METHOD_SCALAR) {
        btf_lafortune_fitter *f = NULL;
        btf_lafortune_fitter_info fi = {
            .dirs = bc->dirs, .n_dirs = n, .lobes = 1, .settings = &t->s};
        t->r = btf_lafortune_fitter_create(&fi, &f, &t->err);
        double c0 = thread_cpu_s();
        for (size_t i = 0; t->r == BTF_OK && i < count; i++)
            t->r = btf_lafortune_fitter_fit(f, bc->y + (t->f0 + i) * (size_t)n, &fits[i], &t->err);
        t->cpu = thread_cpu_s() - c0;
        btf_lafortune_fitter_destroy(f);
    } else {
        cm_work w = {malloc(sizeof(double) * (size_t)n), malloc(sizeof(double) * (size_t)n * 4),
                     malloc(sizeof(double) * (size_t)n)};
        btf_lm_settings rs = btf_lm_settings_resolve(&t->s);
        cm_ctx proto = {.m_lo = log(rs.n_min), .m_hi = log(rs.n_max)};
        if (!w.fvec || !w.fjac || !w.wa4) {
            t->r = btf_cli_fail(&t->err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
        } else {
            double c0 = thread_cpu_s();
            for (size_t i = 0; i < count; i++) {
                size_t f = t->f0 + i;
                t->its[f] = cm_fit(&proto, bc->y + f * (size_t)n, bc->start + f * 5, bc->dirs, n,
                                   &rs, &w, t->params + f * 5);
            }
            t->cpu = thread_cpu_s() - c0;
        }
        free(w.fvec);
        free(w.fjac);
        free(w.wa4);
    }
    const int ps = method_params(t->method);
    if (fits && t->r == BTF_OK)
        for (size_t i = 0; i < count; i++) {
            memcpy(t->params + (t->f0 + i) * (size_t)ps, fits[i].params,
                   (size_t)ps * sizeof(float));
            t->its[t->f0 + i] = fits[i].iterations;
        }
    free(fits);
    return NULL;
}

/* Where thread k of `threads` starts; a shared fit takes whole texels. */
static size_t split_at(size_t fits, int k, int threads, int method) {
    if (method != METHOD_SHARED && method != METHOD_DIFFUSE)
        return fits * (size_t)k / (size_t)threads;
    return fits / 3 * (size_t)k / (size_t)threads * 3;
}

static btf_result run_lm(bench_case *bc, int method, btf_lafortune_isa isa,
                         const btf_lm_settings *s, int threads, bench_row *row, btf_error *err) {
    float *params = malloc(bc->fits * (size_t)method_params(method) * sizeof(float));
    int *its = calloc(bc->fits, sizeof(int));
    lm_task tasks[2];
    if (!params || !its || threads > 2) {
        free(params);
        free(its);
        return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
    }
    pthread_t th[2];
    int started[2] = {0, 0};
    double w0 = btf_cli_now_s();
    for (int k = 0; k < threads; k++) {
        tasks[k] = (lm_task){.bc = bc,
                             .method = method,
                             .isa = isa,
                             .s = *s,
                             .f0 = split_at(bc->fits, k, threads, method),
                             .f1 = split_at(bc->fits, k + 1, threads, method),
                             .params = params,
                             .its = its};
        if (k > 0)
            started[k] = pthread_create(&th[k], NULL, lm_thread, &tasks[k]) == 0;
    }
    lm_thread(&tasks[0]);
    for (int k = 1; k < threads; k++) {
        if (started[k])
            pthread_join(th[k], NULL);
        else
            lm_thread(&tasks[k]);
    }
    double wall = btf_cli_now_s() - w0;
    btf_result r = BTF_OK;
    double cpu = 0.0;
    for (int k = 0; k < threads; k++) {
        cpu += tasks[k].cpu;
        if (tasks[k].r != BTF_OK && r == BTF_OK) {
            r = tasks[k].r;
            if (err)
                *err = tasks[k].err;
        }
    }
    if (r == BTF_OK) {
        btf_lm_settings rs = btf_lm_settings_resolve(s);
        memcpy(row->case_name, bc->name, sizeof row->case_name);
        snprintf(row->method, sizeof row->method, "%s", method_names[method]);
        snprintf(row->isa, sizeof row->isa, "%s",
                 method == METHOD_BATCH || method == METHOD_SHARED || method == METHOD_DIFFUSE
                     ? btf_lafortune_isa_name(isa)
                     : "scalar");
        snprintf(row->precision, sizeof row->precision, "%s",
                 method == METHOD_BATCH || method == METHOD_SHARED || method == METHOD_DIFFUSE
                     ? "float"
                     : "double");
        snprintf(row->mapping, sizeof row->mapping, "-");
        snprintf(row->params, sizeof row->params, "float");
        row->max_iter = rs.max_iterations;
        row->ftol = rs.ftol;
        row->xtol = rs.xtol;
        row->threads = threads;
        row->degree = -1;
        row->wall_s = wall;
        row->cpu_s = cpu;
        row->fits_per_s_core = cpu > 0.0 ? (double)bc->fits / cpu : 0.0;
        double it_sum = 0.0;
        for (size_t f = 0; f < bc->fits; f++)
            it_sum += its[f];
        row->it_mean = it_sum / (double)bc->fits;
        row->it_median = percentile_int(its, bc->fits, 0.5);
        row->it_p99 = percentile_int(its, bc->fits, 0.99);
        if (method == METHOD_CMINPACK && !bc->chi2_cm && rs.ftol == BTF_LM_DEFAULT_FTOL &&
            rs.max_iterations == BTF_LM_DEFAULT_MAX_ITERATIONS && threads == 1) {
            /* the baseline: every other row is compared with these residuals */
            bc->chi2_cm = malloc(bc->fits * sizeof(double));
            double *rms = malloc(bc->fits * sizeof(double));
            if (bc->chi2_cm && rms) {
                for (size_t f = 0; f < bc->fits; f++) {
                    bc->chi2_cm[f] = fit_chi2(params + f * 5, 1, bc->y + f * (size_t)bc->n_dirs,
                                              bc->dirs, bc->n_dirs, NULL);
                    rms[f] = sqrt(bc->chi2_cm[f] / bc->n_dirs);
                }
                bc->cm_median_rms = median_of(rms, bc->fits);
                bc->cm_fits_per_s = row->fits_per_s_core;
            }
            free(rms);
        }
        score(bc, params, method_params(method), row);
    }
    free(params);
    free(its);
    return r;
}

/* ---- the whole pipeline on the case's image: btf_fit_view with a remap
 * of degree D, then the stored parameters at float or half precision ---- */

static btf_result run_pipeline(const bench_case *bc, int degree, btf_mapping_kind mapping,
                               bench_row rows[2], btf_error *err) {
    btf_sampling views = {
        .kind = BTF_SAMPLING_CUSTOM, .count = 1, .dirs = (btf_direction *)&bc->view_dir};
    btf_sampling lights = {.kind = BTF_SAMPLING_CUSTOM, .count = bc->n_dirs, .dirs = bc->dirs};
    btf_material_create_info mi = {.model = BTF_MODEL_LAFORTUNE_POLY,
                                   .lobes = 1,
                                   .width = bc->width,
                                   .height = bc->height,
                                   .poly_degree = degree,
                                   .mapping = mapping,
                                   .views = &views,
                                   .lights = &lights};
    btf_material m;
    btf_result r = btf_material_create(&mi, &m, err);
    if (r != BTF_OK)
        return r;
    btf_view_data data = {.view = 0,
                          .width = bc->width,
                          .height = bc->height,
                          .n_lights = bc->n_dirs,
                          .view_dir = bc->view_dir,
                          .light_dirs = bc->dirs,
                          .samples = bc->y};
    btf_fit_view_info fi = {.data = &data,
                            .material = &m,
                            .view = 0,
                            .model = BTF_MODEL_LAFORTUNE_POLY,
                            .lobes = 1,
                            .poly_degree = degree,
                            .mapping = mapping,
                            .threads = 1};
    btf_fit_view_stats st;
    double w0 = btf_cli_now_s(), c0 = thread_cpu_s();
    r = btf_fit_view(&fi, &st, err);
    double cpu = thread_cpu_s() - c0, wall = btf_cli_now_s() - w0;
    float *half = r == BTF_OK ? malloc(bc->fits * 5 * sizeof(float)) : NULL;
    if (r == BTF_OK && !half)
        r = btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
    for (int pr = 0; r == BTF_OK && pr < 2; pr++) {
        const float *p = m.params[0];
        if (pr == 1) {
            for (size_t k = 0; k < bc->fits * 5; k++)
                half[k] = btf_half_to_float(btf_float_to_half(p[k]));
            p = half;
        }
        bench_row *row = &rows[pr];
        memset(row, 0, sizeof *row);
        memcpy(row->case_name, bc->name, sizeof row->case_name);
        snprintf(row->method, sizeof row->method, "%s", method_names[METHOD_PIPELINE]);
        snprintf(row->isa, sizeof row->isa, "%s", btf_lafortune_isa_name(btf_lafortune_isa_best()));
        snprintf(row->precision, sizeof row->precision, "float");
        snprintf(row->mapping, sizeof row->mapping, "%s",
                 degree > 0 ? btf_mapping_name(mapping) : "-");
        snprintf(row->params, sizeof row->params, "%s", pr ? "half" : "float");
        row->max_iter = BTF_LM_DEFAULT_MAX_ITERATIONS;
        row->ftol = BTF_LM_DEFAULT_FTOL;
        row->xtol = BTF_LM_DEFAULT_XTOL;
        row->threads = 1;
        row->degree = degree;
        row->wall_s = wall;
        row->cpu_s = cpu;
        row->fits_per_s_core = cpu > 0.0 ? (double)bc->fits / cpu : 0.0;
        row->it_mean = st.iterations_mean;
        row->it_median = st.iterations_median;
        row->it_p99 = st.iterations_p99;
        /* the stored model, remap included, against the data */
        const int n = bc->n_dirs;
        score_acc a;
        score_begin(&a, bc);
        for (size_t f = 0; f < bc->fits; f++) {
            int c = (int)(f % 3);
            double chi2 = 0.0;
            for (int l = 0; l < n; l++) {
                const btf_direction *u = &bc->dirs[l];
                float v = btf_lafortune_eval(p + f * 5, 1, u->x, u->y, u->z);
                if (degree > 0) {
                    size_t i = (size_t)l * 3 + (size_t)c;
                    v = btf_remap_eval(m.poly + i * (size_t)(degree + 1), degree,
                                       m.poly_range[2 * i], m.poly_range[2 * i + 1], v);
                }
                double e = (double)v - bc->y[f * (size_t)n + (size_t)l];
                a.ae += fabs(e);
                chi2 += e * e;
            }
            score_add(&a, bc, f, chi2);
        }
        score_end(&a, bc, row);
    }
    free(half);
    btf_material_free(&m);
    return r;
}

/* ---- the cases ---- */

static uint64_t mix64(uint64_t x) {
    x ^= x >> 30;
    x *= 0xbf58476d1ce4e5b9ull;
    x ^= x >> 27;
    x *= 0x94d049bb133111ebull;
    return x ^ (x >> 31);
}

static double unit_rand(uint64_t *s) {
    *s += 0x9e3779b97f4a7c15ull;
    return (double)(mix64(*s) >> 11) * (1.0 / 9007199254740992.0);
}

static btf_result case_alloc(bench_case *bc, const char *name, int n_dirs, size_t texels,
                             btf_error *err) {
    memset(bc, 0, sizeof *bc);
    snprintf(bc->name, sizeof bc->name, "%s", name);
    bc->n_dirs = n_dirs;
    bc->fits = texels * 3;
    bc->dirs = calloc((size_t)n_dirs, sizeof *bc->dirs);
    bc->y = malloc(bc->fits * (size_t)n_dirs * sizeof(float));
    bc->start = malloc(bc->fits * 5 * sizeof(float));
    if (!bc->dirs || !bc->y || !bc->start)
        return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory for %zu texels",
                            texels);
    return BTF_OK;
}

static void case_free(bench_case *bc) {
    free(bc->dirs);
    free(bc->y);
    free(bc->start);
    free(bc->chi2_cm);
}

/* Grazing lobes over the UBO2003 lights: peak 65-75 deg, n 30-50, RGB
 * albedos 0.2-1, Gaussian noise of 1% of the peak. */
static btf_result make_grazing(bench_case *bc, int texels, btf_error *err) {
    btf_sampling s;
    btf_result r = btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, err);
    if (r != BTF_OK)
        return r;
    int side = (int)ceil(sqrt((double)texels));
    r = case_alloc(bc, "grazing", s.count, (size_t)side * (size_t)side, err);
    if (r == BTF_OK) {
        memcpy(bc->dirs, s.dirs, sizeof(btf_direction) * (size_t)s.count);
        bc->width = bc->height = side;
        bc->view_dir = s.dirs[0];
        uint64_t seed = 12345;
        for (size_t t = 0; t < bc->fits / 3; t++) {
            double th = (65.0 + 10.0 * unit_rand(&seed)) * 3.14159265358979 / 180.0;
            double ph = 2.0 * 3.14159265358979 * unit_rand(&seed);
            double ne = 30.0 + 20.0 * unit_rand(&seed);
            double d[3] = {sin(th) * cos(ph), sin(th) * sin(ph), cos(th)};
            for (int c = 0; c < 3; c++) {
                double rho = 0.2 + 0.8 * unit_rand(&seed);
                float *y = bc->y + (t * 3 + (size_t)c) * (size_t)s.count;
                for (int i = 0; i < s.count; i++) {
                    double cu = d[0] * s.dirs[i].x + d[1] * s.dirs[i].y + d[2] * s.dirs[i].z;
                    double v = cu > 0.0 ? rho * pow(cu, ne) : 0.0;
                    double u1 = unit_rand(&seed) + 1e-300, u2 = unit_rand(&seed);
                    double g = sqrt(-2.0 * log(u1)) * cos(2.0 * 3.14159265358979 * u2);
                    y[i] = (float)(v + 0.01 * rho * g);
                }
            }
        }
    }
    btf_sampling_free(&s);
    return r;
}

/* One view (theta 30, phi 0) of the synthetic wool, all 81 lights. */
static btf_result make_wool(bench_case *bc, int texels, btf_error *err) {
    btf_sampling s;
    btf_result r = btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, err);
    if (r != BTF_OK)
        return r;
    int side = (int)ceil(sqrt((double)texels));
    if (side < 4)
        side = 4;
    btf_synth_create_info si = {.material = BTF_SYNTH_WOOL, .size = side, .seed = 1, .threads = 2};
    btf_synth *syn = NULL;
    float *rgb = malloc((size_t)side * (size_t)side * 3 * sizeof(float));
    r = rgb ? btf_synth_create(&si, &syn, err)
            : btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
    if (r == BTF_OK)
        r = case_alloc(bc, "wool", s.count, (size_t)side * (size_t)side, err);
    if (r == BTF_OK) {
        memcpy(bc->dirs, s.dirs, sizeof(btf_direction) * (size_t)s.count);
        bc->width = bc->height = side;
        int view = 7; /* theta 30, phi 0 */
        for (int v = 0; v < s.count; v++)
            if (fabsf(s.dirs[v].theta_deg - 30.0f) < 0.5f && fabsf(s.dirs[v].phi_deg) < 0.5f)
                view = v;
        bc->view_dir = s.dirs[view];
        for (int l = 0; r == BTF_OK && l < s.count; l++) {
            r = btf_synth_render(syn, &s.dirs[view], &s.dirs[l], 0, rgb, err);
            for (size_t t = 0; r == BTF_OK && t < (size_t)side * (size_t)side; t++)
                for (int c = 0; c < 3; c++)
                    bc->y[(t * 3 + (size_t)c) * (size_t)s.count + (size_t)l] =
                        rgb[t * 3 + (size_t)c];
        }
    }
    btf_synth_destroy(syn);
    free(rgb);
    btf_sampling_free(&s);
    return r;
}

/* A crop of about `texels` texels of one view of a dataset. */
static btf_result make_dataset(bench_case *bc, const char *path, int view, int texels,
                               btf_error *err) {
    btf_dataset *ds = NULL;
    btf_dataset_open_info oi = {.path = path};
    btf_result r = btf_dataset_open(&oi, &ds, err);
    if (r != BTF_OK)
        return r;
    btf_dataset_desc desc;
    btf_dataset_get_desc(ds, &desc);
    if (view < 0)
        view = desc.n_views / 2;
    if (view >= desc.n_views) {
        btf_dataset_close(ds);
        return btf_cli_fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: view %d, the dataset has %d",
                            path, view, desc.n_views);
    }
    btf_view_data data;
    r = btf_dataset_load_view(ds, view, &data, err);
    if (r == BTF_OK) {
        int w = (int)ceil(sqrt((double)texels));
        w = w > data.width ? data.width : w;
        int h = (texels + w - 1) / w;
        h = h > data.height ? data.height : h;
        char name[32];
        snprintf(name, sizeof name, "view%d", view);
        r = case_alloc(bc, name, data.n_lights, (size_t)w * (size_t)h, err);
        if (r == BTF_OK) {
            memcpy(bc->dirs, data.light_dirs, sizeof(btf_direction) * (size_t)data.n_lights);
            bc->width = w;
            bc->height = h;
            bc->view_dir = data.view_dir;
            const size_t nl = (size_t)data.n_lights;
            for (int yy = 0; yy < h; yy++)
                for (int x = 0; x < w; x++) {
                    size_t src = (size_t)yy * (size_t)data.width + (size_t)x;
                    size_t dst = (size_t)yy * (size_t)w + (size_t)x;
                    memcpy(bc->y + dst * 3 * nl, data.samples + src * 3 * nl,
                           3 * nl * sizeof(float));
                }
        }
        btf_view_data_free(&data);
    }
    btf_dataset_close(ds);
    return r;
}

static btf_result case_start(bench_case *bc, btf_error *err) {
    btf_lafortune_batch *b = NULL;
    btf_lafortune_batch_info bi = {.dirs = bc->dirs, .n_dirs = bc->n_dirs};
    btf_result r = btf_lafortune_batch_create(&bi, &b, err);
    if (r == BTF_OK)
        r = btf_lafortune_batch_start(b, bc->y, (size_t)bc->n_dirs, bc->fits, bc->start, err);
    btf_lafortune_batch_destroy(b);
    return r;
}

/* ---- reporting ---- */

static void cpu_info(char *model, size_t mcap, char *flags, size_t fcap) {
    snprintf(model, mcap, "unknown");
    flags[0] = '\0';
    FILE *f = fopen("/proc/cpuinfo", "r");
    if (!f)
        return;
    char line[8192];
    bool have_model = false, have_flags = false;
    while (fgets(line, sizeof line, f) && !(have_model && have_flags)) {
        char *colon = strchr(line, ':');
        if (!colon)
            continue;
        char *v = colon + 1;
        while (*v == ' ')
            v++;
        v[strcspn(v, "\n")] = '\0';
        if (!have_model && !strncmp(line, "model name", 10)) {
            snprintf(model, mcap, "%s", v);
            have_model = true;
        } else if (!have_flags && !strncmp(line, "flags", 5)) {
            snprintf(flags, fcap, "%s", v);
            have_flags = true;
        }
    }
    fclose(f);
}

static bool has_flag(const char *flags, const char *flag) {
    size_t n = strlen(flag);
    for (const char *p = flags; (p = strstr(p, flag)) != NULL; p += n)
        if ((p == flags || p[-1] == ' ') && (p[n] == ' ' || p[n] == '\0'))
            return true;
    return false;
}

static void json_string(FILE *o, const char *s) {
    fputc('"', o);
    for (; *s; s++) {
        if (*s == '"' || *s == '\\')
            fprintf(o, "\\%c", *s);
        else if ((unsigned char)*s < 0x20)
            fprintf(o, "\\u%04x", *s);
        else
            fputc(*s, o);
    }
    fputc('"', o);
}

static double finite_or(double v, double alt) {
    return isfinite(v) ? v : alt;
}

static const char *csv_header =
    "case,method,isa,precision,max_iter,ftol,xtol,threads,degree,mapping,params,"
    "fits_per_s_per_core,wall_s,cpu_s,us_per_fit,iterations_mean,iterations_median,"
    "iterations_p99,mae,psnr,worse_than_cminpack_share,median_residual_ratio_vs_cminpack\n";

static void csv_row(FILE *o, const bench_row *r) {
    fprintf(o,
            "%s,%s,%s,%s,%d,%g,%g,%d,%d,%s,%s,%.1f,%.4f,%.4f,%.4f,%.3f,%d,%d,%.6g,%.3f,%.6g,%.6g\n",
            r->case_name, r->method, r->isa, r->precision, r->max_iter, r->ftol, r->xtol,
            r->threads, r->degree, r->mapping, r->params, r->fits_per_s_core, r->wall_s, r->cpu_s,
            r->fits_per_s_core > 0 ? 1e6 / r->fits_per_s_core : 0.0, r->it_mean, r->it_median,
            r->it_p99, r->mae, r->psnr, r->worse_share, r->median_ratio);
}

static btf_result write_csv(const char *path, const bench_row *rows, int n, btf_error *err) {
    char tmp[4200];
    btf_result r = btf_temp_file_create(path, tmp, sizeof tmp, err);
    if (r != BTF_OK)
        return r;
    FILE *o = fopen(tmp, "w");
    if (!o) {
        btf_temp_file_discard(tmp);
        return btf_cli_fail(err, BTF_ERROR_IO, "%s: cannot write", path);
    }
    fputs(csv_header, o);
    for (int i = 0; i < n; i++)
        csv_row(o, &rows[i]);
    if (fclose(o) != 0) {
        btf_temp_file_discard(tmp);
        return btf_cli_fail(err, BTF_ERROR_IO, "%s: write failed", path);
    }
    return btf_temp_file_commit(tmp, path, err);
}

/* The Pareto front of (time, error) points: indices sorted by time whose
 * error is below every faster point's. */
static int pareto(const double *t, const double *e, int n, int *out) {
    int *idx = malloc(sizeof(int) * (size_t)(n > 0 ? n : 1));
    if (!idx)
        return 0;
    for (int i = 0; i < n; i++)
        idx[i] = i;
    for (int i = 1; i < n; i++) {
        int x = idx[i], k = i;
        while (k > 0 && (t[idx[k - 1]] > t[x] || (t[idx[k - 1]] == t[x] && e[idx[k - 1]] > e[x]))) {
            idx[k] = idx[k - 1];
            k--;
        }
        idx[k] = x;
    }
    int m = 0;
    double best = HUGE_VAL;
    /* a point joins only if it is measurably better: 1e-4 of the MAE is the
     * last digits of the convergence, not a better model */
    for (int i = 0; i < n; i++)
        if (e[idx[i]] < best * (1.0 - 1e-4)) {
            best = e[idx[i]];
            out[m++] = idx[i];
        }
    free(idx);
    return m;
}

static btf_result write_plot(const char *path, const bench_row *rows, int n, const char *cpu,
                             btf_error *err) {
    btf_cli_plot plot;
    btf_result r = btf_cli_plot_begin(&plot, path, "bench", err);
    if (r != BTF_OK)
        return r;
    FILE *d = plot.out;
    /* blocks: 0 wool points, 1 wool front, 2 grazing points, 3 grazing front, 4 cminpack */
    const char *cases[2] = {"wool", "grazing"};
    double *t = malloc(sizeof(double) * (size_t)n), *e = malloc(sizeof(double) * (size_t)n);
    int *map = malloc(sizeof(int) * (size_t)n), *front = malloc(sizeof(int) * (size_t)n);
    if (!t || !e || !map || !front) {
        btf_cli_plot_abort(&plot);
        free(t);
        free(e);
        free(map);
        free(front);
        return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
    }
    for (int c = 0; c < 2; c++) {
        int m = 0;
        for (int i = 0; i < n; i++) {
            bool same = !strcmp(rows[i].case_name, cases[c]) ||
                        (c == 0 && strcmp(rows[i].case_name, "grazing") != 0);
            if (!same || rows[i].threads != 1 || rows[i].fits_per_s_core <= 0.0)
                continue;
            if (!strcmp(rows[i].method, "fit_view") && strcmp(rows[i].params, "float") != 0)
                continue;
            t[m] = 1e6 / rows[i].fits_per_s_core;
            e[m] = rows[i].mae;
            map[m] = i;
            m++;
        }
        for (int k = 0; k < m; k++)
            fprintf(d, "%g %g\n", t[k], e[k]);
        fprintf(d, "\n\n");
        int nf = pareto(t, e, m, front);
        for (int k = 0; k < nf; k++)
            fprintf(d, "%g %g\n", t[front[k]], e[front[k]]);
        fprintf(d, "\n\n");
    }
    for (int i = 0; i < n; i++)
        if (!strcmp(rows[i].method, "cminpack") && rows[i].threads == 1 &&
            rows[i].ftol == BTF_LM_DEFAULT_FTOL && rows[i].fits_per_s_core > 0.0)
            fprintf(d, "%g %g %d\n", 1e6 / rows[i].fits_per_s_core, rows[i].mae,
                    strcmp(rows[i].case_name, "grazing") == 0);
    fprintf(d, "\n\n");
    free(t);
    free(e);
    free(map);
    free(front);
    return btf_cli_plot_finish(
        &plot, "pngcairo size 1200,560 font ',10'", err,
        "set multiplot layout 1,2 title \"btf bench: fit error against CPU time per "
        "one-lobe fit, 81 lights (%s)\"\n"
        "set xlabel 'CPU time per fit [us] (log)'\n"
        "set ylabel 'MAE against the data'\n"
        "set logscale x\n"
        "set grid\n"
        "set format y '%%.5g'\n"
        "set key below horizontal\n"
        "set title 'wool, one view (fit_view rows add the remap)' noenhanced\n"
        "plot data index 0 with points pt 7 ps 0.8 lc rgb '#4477aa' title 'settings', \\\n"
        "     data index 1 with linespoints lw 2 pt 7 lc rgb '#4477aa' title 'Pareto front', \\\n"
        "     data index 4 using 1:($3==0?$2:1/0) with points pt 3 ps 3 lw 2 lc rgb 'black' "
        "title 'cminpack lmder'\n"
        "set title 'grazing lobes (peak 65-75 deg, n 30-50)'\n"
        "plot data index 2 with points pt 5 ps 0.8 lc rgb '#ee6677' title 'settings', \\\n"
        "     data index 3 with linespoints lw 2 pt 5 lc rgb '#ee6677' title 'Pareto front', \\\n"
        "     data index 4 using 1:($3==1?$2:1/0) with points pt 3 ps 3 lw 2 lc rgb 'black' "
        "title 'cminpack lmder'\n"
        "unset multiplot\n",
        cpu);
}

/* ---- the sweep ---- */

typedef struct row_list {
    bench_row *rows;
    int n, cap;
} row_list;

static bench_row *row_add(row_list *l) {
    if (l->n == l->cap) {
        int cap = l->cap ? 2 * l->cap : 64;
        bench_row *r = realloc(l->rows, sizeof *r * (size_t)cap);
        if (!r)
            return NULL;
        l->rows = r;
        l->cap = cap;
    }
    bench_row *r = &l->rows[l->n++];
    memset(r, 0, sizeof *r);
    return r;
}

/* The shortest of reps runs (CPU and wall separately): on a shared machine
 * the extra time of a run is other people's work, never the fitter's. */
static btf_result run_lm_best(bench_case *bc, int method, btf_lafortune_isa isa,
                              const btf_lm_settings *s, int threads, int reps, bench_row *row,
                              btf_error *err) {
    btf_result r = run_lm(bc, method, isa, s, threads, row, err);
    for (int k = 1; r == BTF_OK && k < reps; k++) {
        bench_row again;
        r = run_lm(bc, method, isa, s, threads, &again, err);
        if (r == BTF_OK && again.cpu_s < row->cpu_s) {
            row->cpu_s = again.cpu_s;
            row->fits_per_s_core = again.fits_per_s_core;
        }
        if (r == BTF_OK && again.wall_s < row->wall_s)
            row->wall_s = again.wall_s;
    }
    if (r == BTF_OK && method == METHOD_CMINPACK && bc->cm_fits_per_s > 0.0)
        bc->cm_fits_per_s = row->fits_per_s_core;
    return r;
}

static btf_result sweep_case(bench_case *bc, const bench_opts *o, row_list *rows, bool pipeline,
                             double *thread_scaling, btf_error *err) {
    btf_result r = case_start(bc, err);
    if (r != BTF_OK)
        return r;
    const btf_lafortune_isa best = btf_lafortune_isa_best();
    bench_row *row;
    btf_lm_settings def = {0};
    /* the baseline first: every later row is scored against it */
    if (!(row = row_add(rows)))
        return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
    const int reps = o->quick ? 1 : 3;
    r = run_lm_best(bc, METHOD_CMINPACK, best, &def, 1, reps, row, err);
    if (r != BTF_OK)
        return r;
    /* the default batched fit */
    if (!(row = row_add(rows)))
        return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
    r = run_lm_best(bc, METHOD_BATCH, best, &def, 1, reps, row, err);
    if (r != BTF_OK)
        return r;
    bc->def_fits = (double)bc->fits;
    bc->def_cpu = row->cpu_s;
    bc->def_median_ratio = row->median_ratio;
    bc->def_worse = row->worse_share;
    double wall1 = row->wall_s;
    if (!(row = row_add(rows)))
        return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
    r = run_lm_best(bc, METHOD_BATCH, best, &def, 2, reps, row, err);
    if (r != BTF_OK)
        return r;
    *thread_scaling = row->wall_s > 0.0 ? wall1 / row->wall_s : 0.0;
    /* the shared lobe shape: its row's fits/s are channel fits (3 a texel),
     * and its residuals are those of one shape for three channels */
    if (!(row = row_add(rows)))
        return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
    r = run_lm_best(bc, METHOD_SHARED, best, &def, 1, reps, row, err);
    if (r != BTF_OK)
        return r;
    bc->shared_texels_per_s = row->fits_per_s_core / 3.0;
    /* the same with the diffuse term, the fit of `btf fit --diffuse` */
    if (!(row = row_add(rows)))
        return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
    r = run_lm_best(bc, METHOD_DIFFUSE, best, &def, 1, reps, row, err);
    if (r != BTF_OK)
        return r;
    bc->diffuse_texels_per_s = row->fits_per_s_core / 3.0;

    static const int iters_full[] = {100, 20, 10, 5}, iters_quick[] = {100, 5};
    static const double tols_full[][2] = {{1e-6, 1e-5}, {1e-4, 1e-3}, {1e-2, 1e-1}};
    static const double tols_quick[][2] = {{1e-6, 1e-5}, {1e-2, 1e-1}};
    const int *iters = o->quick ? iters_quick : iters_full;
    const int n_iters = o->quick ? 2 : 4;
    const double(*tols)[2] = o->quick ? tols_quick : tols_full;
    const int n_tols = o->quick ? 2 : 3;
    for (int a = 0; a < n_iters; a++)
        for (int b = 0; b < n_tols; b++) {
            if (a == 0 && b == 0)
                continue; /* the default, measured above */
            btf_lm_settings s = {
                .max_iterations = iters[a], .ftol = tols[b][0], .xtol = tols[b][1]};
            if (!(row = row_add(rows)))
                return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
            r = run_lm(bc, METHOD_BATCH, best, &s, 1, row, err);
            if (r != BTF_OK)
                return r;
        }
    /* the narrower kernels this CPU also runs, for the machines that have only those */
    static const btf_lafortune_isa narrower[] = {BTF_LAFORTUNE_ISA_AVX2, BTF_LAFORTUNE_ISA_GENERIC};
    for (size_t k = 0; k < sizeof narrower / sizeof narrower[0]; k++) {
        if (narrower[k] >= best) /* the enum runs from narrow to wide */
            continue;
        if (!(row = row_add(rows)))
            return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
        r = run_lm(bc, METHOD_BATCH, narrower[k], &def, 1, row, err);
        if (r != BTF_OK)
            return r;
    }
    for (int b = 0; b < n_tols; b += n_tols - 1) {
        btf_lm_settings s = {.ftol = tols[b][0], .xtol = tols[b][1]};
        if (!(row = row_add(rows)))
            return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
        r = run_lm(bc, METHOD_SCALAR, best, &s, 1, row, err);
        if (r != BTF_OK)
            return r;
        if (b == 0)
            continue;
        if (!(row = row_add(rows)))
            return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
        r = run_lm(bc, METHOD_CMINPACK, best, &s, 1, row, err);
        if (r != BTF_OK)
            return r;
    }
    if (!pipeline)
        return BTF_OK;
    static const int degrees_quick[] = {0, 4};
    const int n_deg = o->quick ? 2 : 7;
    for (int k = 0; k < n_deg; k++) {
        int deg = o->quick ? degrees_quick[k] : k;
        for (int mp = 0; mp < (deg > 0 ? 2 : 1); mp++) {
            bench_row pr[2];
            r = run_pipeline(bc, deg, mp ? BTF_MAPPING_MEAN : BTF_MAPPING_HISTOGRAM, pr, err);
            if (r != BTF_OK)
                return r;
            for (int q = 0; q < 2; q++) {
                if (!(row = row_add(rows)))
                    return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "bench: out of memory");
                *row = pr[q];
            }
        }
    }
    return BTF_OK;
}

static int parse_args(int argc, char **argv, bench_opts *o) {
    *o = (bench_opts){.texels = 0, .view = -1, .z = {.threads = btf_cli_default_threads()}};
    const char *cmd = argv[0];
    int rc = BTF_EXIT_OK;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        int flag = btf_cli_common_flag(a, usage, &o->quiet, &o->json);
        if (flag != 0) {
            if (flag < 0)
                return -1;
        } else if (!strcmp(a, "--quick")) {
            o->quick = true;
        } else if (btf_cli_int_option(argc, argv, &i, "--texels", 16, 4000000, &o->texels, &rc) ||
                   btf_cli_int_option(argc, argv, &i, "--view", 0, 1000000, &o->view, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--csv", &o->csv, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--plot", &o->plot, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--codebooks", &o->z.list, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--material", &o->z.material, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--out-dir", &o->z.out_dir, &rc) ||
                   btf_cli_int_option(argc, argv, &i, "--index-views", 1, 100000, &o->z.index_views,
                                      &rc) ||
                   btf_cli_int_option(argc, argv, &i, "--threads", 1, 256, &o->z.threads, &rc)) {
            if (rc != BTF_EXIT_OK)
                return rc;
        } else {
            const char **slots[] = {&o->dataset};
            rc = btf_cli_positional(cmd, a, slots, 1);
            if (rc != BTF_EXIT_OK)
                return rc;
        }
    }
    if (o->texels == 0)
        o->texels = o->quick ? 500 : 10000;
    if ((o->z.list || o->z.material) && (!o->z.list || !o->z.material || !o->dataset))
        return btf_cli_usage_error(cmd, "--codebooks K1,K2,... needs --material MATERIAL and "
                                        "DATASET");
    return BTF_EXIT_OK;
}

static void print_cpu(const char *model, const char *flags, btf_lafortune_isa best) {
    printf("CPU: %s\nSIMD flags:", model);
    static const char *const simd[] = {"sse2", "sse4_2", "avx", "avx2", "fma", "avx512f"};
    for (size_t k = 0; k < sizeof simd / sizeof simd[0]; k++)
        if (has_flag(flags, simd[k]))
            printf(" %s", simd[k]);
    printf("\nbatched fitter kernels: %s; %ld online CPUs\n", btf_lafortune_isa_name(best),
           sysconf(_SC_NPROCESSORS_ONLN));
    fflush(stdout);
}

/* The default settings' totals over the cases. */
typedef struct bench_summary {
    double fps, cm_fps, speedup, ratio, worse, scale;
} bench_summary;

static bench_summary summarize(const bench_case *cases, int n_cases, const double *scaling) {
    double fits = 0, cpu = 0, cm_time = 0, ratio = 0, worse = 0;
    for (int c = 0; c < n_cases; c++) {
        fits += cases[c].def_fits;
        cpu += cases[c].def_cpu;
        cm_time += cases[c].cm_fits_per_s > 0 ? cases[c].def_fits / cases[c].cm_fits_per_s : 0;
        if (cases[c].def_median_ratio > ratio)
            ratio = cases[c].def_median_ratio;
        if (cases[c].def_worse > worse)
            worse = cases[c].def_worse;
    }
    bench_summary sm = {.ratio = ratio, .worse = worse};
    sm.fps = cpu > 0 ? fits / cpu : 0;
    sm.cm_fps = cm_time > 0 ? fits / cm_time : 0;
    sm.speedup = sm.cm_fps > 0 ? sm.fps / sm.cm_fps : 0;
    sm.scale = n_cases > 1 ? 0.5 * (scaling[0] + scaling[1]) : scaling[0];
    return sm;
}

static void print_json(const bench_opts *o, const char *model, const char *flags,
                       const bench_case *cases, int n_cases, const double *scaling,
                       const row_list *rows, const bench_summary *sm) {
    const btf_lafortune_isa best = btf_lafortune_isa_best();
    FILE *out = stdout;
    fprintf(out, "{\"cpu_model\":");
    json_string(out, model);
    fprintf(out, ",\"cpu_flags\":");
    json_string(out, flags);
    fprintf(out,
            ",\"isa\":\"%s\",\"texels\":%d,\"fits_per_s_per_core\":%.1f,"
            "\"cminpack_fits_per_s_per_core\":%.1f,\"speedup_vs_cminpack\":%.3f,"
            "\"median_residual_ratio_vs_cminpack\":%.6f,\"worse_than_cminpack_share\":%.6g,"
            "\"thread_scaling_2_vs_1\":%.3f,\"cases\":{",
            btf_lafortune_isa_name(best), o->texels, finite_or(sm->fps, 0),
            finite_or(sm->cm_fps, 0), finite_or(sm->speedup, 0), finite_or(sm->ratio, 0),
            finite_or(sm->worse, 0), finite_or(sm->scale, 0));
    for (int c = 0; c < n_cases; c++) {
        const bench_case *bc = &cases[c];
        double f = bc->def_cpu > 0 ? bc->def_fits / bc->def_cpu : 0;
        fprintf(out,
                "%s\"%s\":{\"fits\":%zu,\"fits_per_s_per_core\":%.1f,"
                "\"cminpack_fits_per_s_per_core\":%.1f,\"speedup_vs_cminpack\":%.3f,"
                "\"median_residual_ratio_vs_cminpack\":%.6f,"
                "\"worse_than_cminpack_share\":%.6g,\"thread_scaling_2_vs_1\":%.3f,"
                "\"shared_texels_per_s_per_core\":%.1f,"
                "\"diffuse_texels_per_s_per_core\":%.1f}",
                c ? "," : "", bc->name, bc->fits, f, bc->cm_fits_per_s,
                bc->cm_fits_per_s > 0 ? f / bc->cm_fits_per_s : 0, bc->def_median_ratio,
                bc->def_worse, scaling[c], finite_or(bc->shared_texels_per_s, 0),
                finite_or(bc->diffuse_texels_per_s, 0));
    }
    fprintf(out, "},\"settings\":[");
    for (int i = 0; i < rows->n; i++) {
        const bench_row *w = &rows->rows[i];
        fprintf(out,
                "%s{\"case\":\"%s\",\"method\":\"%s\",\"isa\":\"%s\",\"precision\":\"%s\","
                "\"max_iter\":%d,\"ftol\":%g,\"xtol\":%g,\"threads\":%d,\"degree\":%d,"
                "\"mapping\":\"%s\",\"params\":\"%s\",\"fits_per_s_per_core\":%.1f,"
                "\"wall_s\":%.5f,\"cpu_s\":%.5f,\"iterations_mean\":%.3f,"
                "\"iterations_median\":%d,\"iterations_p99\":%d,\"mae\":%.6g,\"psnr\":%.4f,"
                "\"worse_than_cminpack_share\":%.6g,"
                "\"median_residual_ratio_vs_cminpack\":%.6g}",
                i ? "," : "", w->case_name, w->method, w->isa, w->precision, w->max_iter, w->ftol,
                w->xtol, w->threads, w->degree, w->mapping, w->params,
                finite_or(w->fits_per_s_core, 0), w->wall_s, w->cpu_s, w->it_mean, w->it_median,
                w->it_p99, finite_or(w->mae, 0), finite_or(w->psnr, 0),
                finite_or(w->worse_share, 0), finite_or(w->median_ratio, 0));
    }
    fprintf(out, "]}\n");
}

static void print_table(const bench_opts *o, const bench_case *cases, int n_cases,
                        const double *scaling, const row_list *rows, const bench_summary *sm) {
    if (!o->quiet) { /* the per-setting table; --quiet keeps the summary */
        printf("\n%-8s %-8s %-7s %-6s %5s %7s %7s %3s %3s %-9s %-5s %10s %7s %6s %5s %4s %9s "
               "%6s %8s %7s\n",
               "case", "method", "isa", "prec", "iters", "ftol", "xtol", "thr", "deg", "mapping",
               "param", "fits/s/cpu", "us/fit", "wall", "itmed", "p99", "MAE", "PSNR", ">1%cm",
               "med/cm");
        for (int i = 0; i < rows->n; i++) {
            const bench_row *w = &rows->rows[i];
            char deg[8];
            snprintf(deg, sizeof deg, "%d", w->degree);
            printf("%-8s %-8s %-7s %-6s %5d %7.0e %7.0e %3d %3s %-9s %-5s %10.0f %7.2f %6.3f "
                   "%5d %4d %9.6f %6.2f %8.5f %7.4f\n",
                   w->case_name, w->method, w->isa, w->precision, w->max_iter, w->ftol, w->xtol,
                   w->threads, w->degree < 0 ? "-" : deg, w->mapping, w->params, w->fits_per_s_core,
                   w->fits_per_s_core > 0 ? 1e6 / w->fits_per_s_core : 0.0, w->wall_s, w->it_median,
                   w->it_p99, w->mae, w->psnr, w->worse_share, w->median_ratio);
        }
    }
    printf("\nsummary (default settings, 1 thread, %d texels per case):\n", o->texels);
    for (int c = 0; c < n_cases; c++) {
        const bench_case *bc = &cases[c];
        double f = bc->def_cpu > 0 ? bc->def_fits / bc->def_cpu : 0;
        printf("  %-8s batched %.0f fits/s/core, cminpack %.0f: %.1fx; median residual "
               "%.5fx cminpack's; %.3f%% of fits >1%% above it; 2 threads %.2fx 1 thread "
               "(wall)\n",
               bc->name, f, bc->cm_fits_per_s, bc->cm_fits_per_s > 0 ? f / bc->cm_fits_per_s : 0,
               bc->def_median_ratio, 100.0 * bc->def_worse, scaling[c]);
        printf("  %-8s shared lobe shape %.0f texels/s/core (one joint fit of 3 channels): "
               "%.2fx the per-channel fits/s / 3\n",
               bc->name, bc->shared_texels_per_s, f > 0 ? bc->shared_texels_per_s / (f / 3) : 0);
        printf("  %-8s lobe + diffuse term %.0f texels/s/core (btf fit --diffuse): "
               "%.2fx the per-channel fits/s / 3\n",
               bc->name, bc->diffuse_texels_per_s, f > 0 ? bc->diffuse_texels_per_s / (f / 3) : 0);
    }
    printf("  overall  %.0f fits/s/core, %.1fx cminpack\n", sm->fps, sm->speedup);
    if (o->csv)
        printf("wrote %s\n", o->csv);
    if (o->plot)
        printf("wrote %s\n", o->plot);
}

int btf_cmd_bench(int argc, char **argv) {
    const char *cmd = argv[0];
    bench_opts o;
    int rc = parse_args(argc, argv, &o);
    if (rc != BTF_EXIT_OK)
        return rc < 0 ? BTF_EXIT_OK : rc;
    if (o.z.list) {
        o.z.dataset = o.dataset;
        o.z.plot = o.plot;
        o.z.json = o.json;
        o.z.quiet = o.quiet;
        return btf_bench_codebooks(&o.z);
    }
    char model[256], flags[8192];
    cpu_info(model, sizeof model, flags, sizeof flags);
    if (!o.json)
        print_cpu(model, flags, btf_lafortune_isa_best());
    btf_error err = {0};
    btf_result r = BTF_OK;
    bench_case cases[2];
    int n_cases = 0;
    memset(cases, 0, sizeof cases);
    row_list rows = {0};
    double scaling[2] = {0, 0};
    if (o.dataset) {
        r = make_dataset(&cases[0], o.dataset, o.view, o.texels, &err);
        n_cases = 1;
    } else {
        r = make_wool(&cases[0], o.texels, &err);
        if (r == BTF_OK)
            r = make_grazing(&cases[1], o.texels, &err);
        n_cases = 2;
    }
    for (int c = 0; r == BTF_OK && c < n_cases; c++)
        r = sweep_case(&cases[c], &o, &rows, c == 0, &scaling[c], &err);
    if (r == BTF_OK && o.csv)
        r = write_csv(o.csv, rows.rows, rows.n, &err);
    if (r == BTF_OK && o.plot)
        r = write_plot(o.plot, rows.rows, rows.n, model, &err);
    if (r != BTF_OK) {
        rc = btf_cli_runtime_error(cmd, r, &err);
        goto done;
    }
    bench_summary sm = summarize(cases, n_cases, scaling);
    if (o.json)
        print_json(&o, model, flags, cases, n_cases, scaling, &rows, &sm);
    else
        print_table(&o, cases, n_cases, scaling, &rows, &sm);
    rc = BTF_EXIT_OK;
done:
    for (int c = 0; c < 2; c++)
        case_free(&cases[c]);
    free(rows.rows);
    return rc;
}
