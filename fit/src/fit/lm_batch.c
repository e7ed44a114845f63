/* The batched one-lobe Lafortune fitter: the start and Levenberg-Marquardt of
 * lafortune.c / lm.c (docs/model.md), with the per-sample work of 8 texels
 * done at once in float SIMD lanes (lm_batch_kernel.h) and the small per-fit
 * decisions (3x3 solves, acceptance, stopping) in double per lane.
 *
 * What makes it fast, besides the lanes:
 *  - one pass over the samples per LM trial: it evaluates the trial point and,
 *    in the same loop, every sum the next normal matrix needs, so an accepted
 *    trial needs no second pass (a rejected one simply drops them);
 *  - rho is eliminated as in lm.c, and with one lobe the variable-projection
 *    algebra reduces to sums: with r0 = y - rho0 g taken against the previous
 *    albedo rho0, rho = rho0 + B/G and chi2 = A - B^2/G, which is free of
 *    the cancellation of yy - H^2/G when the fit is good;
 *  - lanes refill: a lane whose fit stops takes the next texel at once, so
 *    fits that need 3 trials do not wait for those that need 30;
 *  - the light directions are shared by all lanes (broadcast).
 * Texels with odd sums (non-finite start) go to the scalar fitter. */
#include "fit/lm_batch.h"

#include "core/internal.h"
#include "model/lm_tuning.h"
#include "model/model_internal.h"

#include <float.h>
#include <math.h>
#include <string.h>

#define BTF__LMB_KERNELS btf__lmb_kernels_generic
#define BTF__LMB_VW      8
#include "fit/lm_batch_kernel.h"

#define W           BTF__LMB_W
#define BLOCK       1024 /* fits whose starts are computed before their LMs run */
#define PRED_LAMBDA 1.0

typedef struct fit_state {
    double d[3], e1[3], e2[3];
    double m, rho, chi2;
    double alpha[9], beta[3];
    double lambda, yy, exact, chi2_start;
    double td[3], te1[3], te2[3], tm, t_turn, t_dm; /* the pending trial */
    int it, small;
    int fallback; /* 1: the scalar fitter takes this texel */
    size_t index; /* fit index within the call */
} fit_state;

struct btf_lafortune_batch {
    int n, n_pad;
    btf_lm_settings s;
    double m_lo, m_hi, tan_xtol;
    btf__lmb_isa isa;
    const btf__lmb_kernels *k;
    btf_allocator allocator; /* copy of the caller's (zero: malloc) */
    float *ux, *uy, *uz;     /* n_pad, zero past n */
    double *dux, *duy, *duz; /* n */
    float *ys;               /* n rows of W lanes: the start pass */
    float *yl;               /* n rows of W lanes: the LM lanes */
    float *lc;               /* 2 x n rows of W lanes: ln c of the start's candidates */
    float *scratch;          /* n_pad */
    fit_state *st;           /* BLOCK */
    btf_lafortune_fitter *scalar;
    void *block;
};

const char *btf__lmb_isa_name(btf__lmb_isa isa) {
    switch (isa) {
    case BTF__LMB_ISA_AVX512:
        return "avx512";
    case BTF__LMB_ISA_AVX2:
        return "avx2";
    default:
        return "generic";
    }
}

/* Whether this CPU runs the kernels of isa (AUTO: always). */
static int isa_supported(btf__lmb_isa isa) {
#if defined(BTF__LMB_HAVE_AVX2)
    __builtin_cpu_init();
    const int fma = __builtin_cpu_supports("fma");
    if (isa == BTF__LMB_ISA_AVX512)
        return fma && __builtin_cpu_supports("avx512f");
    if (isa == BTF__LMB_ISA_AVX2)
        return fma && __builtin_cpu_supports("avx2");
#endif
    return isa == BTF__LMB_ISA_GENERIC || isa == BTF__LMB_ISA_AUTO;
}

btf__lmb_isa btf__lmb_isa_best(void) {
    if (isa_supported(BTF__LMB_ISA_AVX512))
        return BTF__LMB_ISA_AVX512;
    if (isa_supported(BTF__LMB_ISA_AVX2))
        return BTF__LMB_ISA_AVX2;
    return BTF__LMB_ISA_GENERIC;
}

btf__lmb_isa btf__lm_batch_isa(const btf__lm_batch *b) {
    return b->isa;
}

btf_result btf__lm_batch_create(const btf_direction *dirs, int n_dirs,
                                const btf_lm_settings *settings, btf__lmb_isa isa,
                                const btf_allocator *allocator, btf__lm_batch **out,
                                btf_error *err) {
    if (!out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "batch fitter: NULL argument");
    *out = NULL;
    if (!dirs || n_dirs < 4)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "batch fitter: %d light directions for one lobe: at least 4 needed",
                         dirs ? n_dirs : 0);
    if (isa == BTF__LMB_ISA_AUTO)
        isa = btf__lmb_isa_best();
    if (!isa_supported(isa))
        return btf__fail(err, BTF_ERROR_UNSUPPORTED, "batch fitter: this CPU lacks %s",
                         isa == BTF__LMB_ISA_AVX512 ? "AVX-512F and FMA" : "AVX2 and FMA");
    btf__lm_batch *b = btf__calloc(allocator, 1, sizeof *b);
    if (!b)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "batch fitter: out of memory");
    b->allocator = btf__allocator_copy(allocator);
    b->isa = isa;
#if defined(BTF__LMB_HAVE_AVX2)
    b->k = isa == BTF__LMB_ISA_AVX512 ? &btf__lmb_kernels_avx512
           : isa == BTF__LMB_ISA_AVX2 ? &btf__lmb_kernels_avx2
                                      : &btf__lmb_kernels_generic;
#else
    b->k = &btf__lmb_kernels_generic;
#endif
    b->n = n_dirs;
    b->n_pad = (n_dirs + W - 1) / W * W;
    b->s = btf_lm_settings_resolve(settings);
    b->m_lo = log(b->s.n_min);
    b->m_hi = log(b->s.n_max);
    b->tan_xtol = b->s.xtol < atan(MAX_TURN) ? tan(b->s.xtol) : HUGE_VAL;
    size_t n = (size_t)n_dirs, np = (size_t)b->n_pad;
    size_t bytes = 3 * np * sizeof(float) + 3 * n * sizeof(double) + 4 * n * W * sizeof(float) +
                   np * sizeof(float) + BLOCK * sizeof(fit_state);
    unsigned char *p = btf__calloc(allocator, 1, bytes);
    btf_lafortune_fitter_info fi = {
        .dirs = dirs, .n_dirs = n_dirs, .lobes = 1, .settings = settings, .allocator = allocator};
    btf_result r = p ? btf_lafortune_fitter_create(&fi, &b->scalar, err)
                     : btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "batch fitter: out of memory");
    if (r != BTF_OK) {
        btf__free(allocator, p);
        btf__free(allocator, b);
        return r;
    }
    b->block = p;
    /* the fit states first: they hold doubles */
    b->st = (fit_state *)(void *)p;
    p += BLOCK * sizeof(fit_state);
    b->dux = (double *)(void *)p;
    b->duy = b->dux + n;
    b->duz = b->duy + n;
    p += 3 * n * sizeof(double);
    b->ux = (float *)(void *)p;
    b->uy = b->ux + np;
    b->uz = b->uy + np;
    b->ys = b->uz + np;
    b->yl = b->ys + n * W;
    b->lc = b->yl + n * W;
    b->scratch = b->lc + 2 * n * W;
    for (int i = 0; i < n_dirs; i++) {
        b->dux[i] = dirs[i].x;
        b->duy[i] = dirs[i].y;
        b->duz[i] = dirs[i].z;
        b->ux[i] = dirs[i].x;
        b->uy[i] = dirs[i].y;
        b->uz[i] = dirs[i].z;
    }
    *out = b;
    return BTF_OK;
}

void btf__lm_batch_destroy(btf__lm_batch *b) {
    if (!b)
        return;
    btf_lafortune_fitter_destroy(b->scalar);
    btf_allocator a = b->allocator; /* outlives b */
    btf__free(&a, b->block);
    btf__free(&a, b);
}

static void put_lane(btf__lmb_lanes *in, int l, const double d[3], const double e1[3],
                     const double e2[3], double m, double rho0) {
    in->dx[l] = (float)d[0];
    in->dy[l] = (float)d[1];
    in->dz[l] = (float)d[2];
    in->e1x[l] = (float)e1[0];
    in->e1y[l] = (float)e1[1];
    in->e1z[l] = (float)e1[2];
    in->e2x[l] = (float)e2[0];
    in->e2y[l] = (float)e2[1];
    in->e2z[l] = (float)e2[2];
    in->m[l] = (float)m;
    in->rho0[l] = (float)rho0;
}

static void set_lane(btf__lmb_lanes *in, int l, const double d[3], double m, double rho0) {
    double e1[3], e2[3];
    btf__tangent_basis(d, e1, e2);
    put_lane(in, l, d, e1, e2, m, rho0);
}

static void clear_lane(btf__lmb_lanes *in, int l) {
    static const double z[3] = {0, 0, 1};
    set_lane(in, l, z, 0.0, 0.0);
}

/* rho and chi2 of lane l of a pass taken against rho0, and (when alpha is not
 * NULL) the variable-projection normal matrix and gradient of lm.c's mrqcof:
 * alpha = rho^2 (S - P P^T / G) + T T^T / G, beta = rho T. */
static void lane_outcome(const float sums[BTF__LMB_NSUMS][W], int l, double rho0, double yy,
                         double *rho_out, double *chi2_out, double *alpha, double *beta) {
    double A = sums[BTF__LMB_A][l], B = sums[BTF__LMB_B][l], G = sums[BTF__LMB_G][l];
    double rho = G > DBL_MIN ? rho0 + B / G : 0.0;
    double chi2;
    if (!(rho > 0.0) || !isfinite(rho)) {
        rho = 0.0;
        chi2 = yy;
    } else {
        chi2 = A - B * B / G;
        if (chi2 < 0.0)
            chi2 = 0.0;
    }
    if (!isfinite(chi2))
        chi2 = HUGE_VAL;
    *rho_out = rho;
    *chi2_out = chi2;
    if (!alpha)
        return;
    if (rho == 0.0) {
        memset(alpha, 0, 9 * sizeof(double));
        memset(beta, 0, 3 * sizeof(double));
        return;
    }
    static const int sidx[3][3] = {{0, 1, 2}, {1, 3, 4}, {2, 4, 5}};
    double P[3], T[3];
    const double delta = rho - rho0, inv_g = 1.0 / G, rr = rho * rho;
    for (int k = 0; k < 3; k++) {
        P[k] = sums[BTF__LMB_P + k][l];
        T[k] = sums[BTF__LMB_T + k][l] - delta * P[k];
        beta[k] = rho * T[k];
    }
    /* symmetric: the upper triangle, mirrored */
    for (int k = 0; k < 3; k++)
        for (int q = k; q < 3; q++) {
            double v =
                rr * (sums[BTF__LMB_S + sidx[k][q]][l] - P[k] * P[q] * inv_g) + T[k] * T[q] * inv_g;
            alpha[k * 3 + q] = v;
            alpha[q * 3 + k] = v;
        }
}

/* (alpha + lambda diag(alpha)) delta = beta by a 3x3 LDL^T factorisation, the
 * frozen parameters held at zero step (lm.c's damped_solve, unrolled). LDL^T
 * fails exactly where Cholesky does (a pivot that is not positive) and needs
 * three divisions and no square root: this runs once or twice per trial of
 * every lane. */
static int damped_solve(const double *alpha, const double *beta, double lambda, const int *frozen,
                        double *delta) {
    double A[9], x[3];
    for (int k = 0; k < 3; k++) {
        x[k] = frozen[k] ? 0.0 : beta[k];
        for (int q = 0; q < 3; q++)
            A[k * 3 + q] = (frozen[k] || frozen[q]) ? 0.0 : alpha[k * 3 + q];
        A[k * 3 + k] = frozen[k] ? 1.0 : alpha[k * 3 + k] * (1.0 + lambda);
    }
    const double d0 = A[0];
    if (!(d0 > 0.0))
        return 0;
    const double i0 = 1.0 / d0;
    const double l10 = A[3] * i0, l20 = A[6] * i0;
    const double d1 = A[4] - l10 * A[3];
    if (!(d1 > 0.0))
        return 0;
    const double i1 = 1.0 / d1;
    const double l21 = (A[7] - l20 * A[3]) * i1;
    const double d2 = A[8] - l20 * A[6] - l21 * l21 * d1;
    if (!(d2 > 0.0))
        return 0;
    const double i2 = 1.0 / d2;
    const double z1 = x[1] - l10 * x[0];
    const double z2 = x[2] - l20 * x[0] - l21 * z1;
    delta[2] = z2 * i2;
    delta[1] = z1 * i1 - l21 * delta[2];
    delta[0] = x[0] * i0 - l10 * delta[1] - l20 * delta[2];
    return isfinite(delta[0]) && isfinite(delta[1]) && isfinite(delta[2]);
}

/* The first half of preparing a fit's next trial (lm.c's loop up to the
 * evaluation): the damped step. Returns 1 with the step in delta, 0 when the
 * fit stopped (*stop set). lm_block runs this for every lane that needs a
 * trial before it runs make_trial for them: short independent pieces of
 * work per lane, which the CPU overlaps across lanes, instead of one long
 * chain of divisions and square roots per lane. */
static int solve_trial(const btf__lm_batch *b, fit_state *f, double delta[3], btf_lm_stop *stop) {
    for (;;) {
        if (f->it >= b->s.max_iterations) {
            *stop = BTF_LM_STOP_MAX_ITER;
            return 0;
        }
        f->it++;
        double maxdiag = 0.0;
        for (int k = 0; k < 3; k++)
            if (f->alpha[k * 3 + k] > maxdiag)
                maxdiag = f->alpha[k * 3 + k];
        if (!(maxdiag > 0.0) || !isfinite(maxdiag)) {
            *stop = BTF_LM_STOP_CONVERGED;
            return 0;
        }
        int frozen[3];
        for (int k = 0; k < 3; k++)
            frozen[k] = f->alpha[k * 3 + k] <= 1e-13 * maxdiag;
        int solved = damped_solve(f->alpha, f->beta, f->lambda, frozen, delta);
        if (solved && !frozen[2] &&
            ((f->m <= b->m_lo && delta[2] < 0.0) || (f->m >= b->m_hi && delta[2] > 0.0))) {
            frozen[2] = 1;
            solved = damped_solve(f->alpha, f->beta, f->lambda, frozen, delta);
        }
        if (!solved) {
            /* an impossible trial counts as a rejected one */
            f->lambda *= 10.0;
            if (f->lambda > b->s.lambda_max) {
                *stop = BTF_LM_STOP_LAMBDA;
                return 0;
            }
            continue;
        }
        /* The float chi-square cannot resolve gains much below 1e-6 of
         * itself, so near the minimum the ftol/xtol rules of lm.c would wait
         * for the damping to shrink the steps. The quadratic model can: when
         * a nearly undamped step predicts a gain below ftol, stop. */
        if (f->lambda <= PRED_LAMBDA) {
            double pred = 0.0;
            for (int k = 0; k < 3; k++) {
                double ad = 0.0;
                for (int q = 0; q < 3; q++)
                    ad += f->alpha[k * 3 + q] * delta[q];
                pred += delta[k] * (2.0 * f->beta[k] - ad);
            }
            if (pred <= b->s.ftol * f->chi2) {
                *stop = BTF_LM_STOP_CONVERGED;
                return 0;
            }
        }
        return 1;
    }
}

/* The second half: the trial point of the step delta and its tangent basis. */
static void make_trial(const btf__lm_batch *b, fit_state *f, const double delta[3]) {
    double a = delta[0], bb = delta[1];
    double t = sqrt(a * a + bb * bb);
    if (t > MAX_TURN) {
        a *= MAX_TURN / t;
        bb *= MAX_TURN / t;
        t = MAX_TURN;
    }
    double d[3], len2 = 0.0;
    for (int k = 0; k < 3; k++) {
        d[k] = f->d[k] + a * f->e1[k] + bb * f->e2[k];
        len2 += d[k] * d[k];
    }
    double inv_len = 1.0 / sqrt(len2);
    for (int k = 0; k < 3; k++)
        f->td[k] = d[k] * inv_len;
    double m = f->m + delta[2];
    if (m < b->m_lo)
        m = b->m_lo;
    if (m > b->m_hi)
        m = b->m_hi;
    if (!isfinite(m))
        m = f->m;
    f->tm = m;
    btf__tangent_basis(f->td, f->te1, f->te2);
    f->t_turn = t;
    f->t_dm = fabs(m - f->m);
}

static int step_small(const btf__lm_batch *b, const fit_state *f) {
    /* atan(turn) < xtol, without the atan */
    return f->t_turn < b->tan_xtol && f->t_dm < b->s.xtol;
}

/* lm.c's acceptance and stopping on the evaluated trial. Returns 1 while the
 * fit goes on, 0 when it stopped. */
static int judge_trial(const btf__lm_batch *b, fit_state *f, const float sums[BTF__LMB_NSUMS][W],
                       int l, btf_lm_stop *stop) {
    double rho, chi2, alpha[9], beta[3];
    lane_outcome(sums, l, f->rho, f->yy, &rho, &chi2, alpha, beta);
    if (chi2 < f->chi2) {
        double rel = (f->chi2 - chi2) / f->chi2;
        memcpy(f->d, f->td, sizeof f->d);
        memcpy(f->e1, f->te1, sizeof f->e1);
        memcpy(f->e2, f->te2, sizeof f->e2);
        f->m = f->tm;
        f->rho = rho;
        f->chi2 = chi2;
        memcpy(f->alpha, alpha, sizeof alpha);
        memcpy(f->beta, beta, sizeof beta);
        f->lambda *= 0.1;
        if (f->lambda < LAMBDA_MIN)
            f->lambda = LAMBDA_MIN;
        if (f->chi2 <= f->exact) {
            *stop = BTF_LM_STOP_EXACT;
            return 0;
        }
        f->small = rel < b->s.ftol ? f->small + 1 : 0;
        if ((rel < b->s.ftol && step_small(b, f)) || f->small >= SMALL_GAINS) {
            *stop = BTF_LM_STOP_CONVERGED;
            return 0;
        }
    } else {
        if (isfinite(chi2) && (chi2 - f->chi2) <= b->s.ftol * f->chi2 && step_small(b, f)) {
            *stop = BTF_LM_STOP_CONVERGED;
            return 0;
        }
        f->lambda *= 10.0;
        if (f->lambda > b->s.lambda_max) {
            *stop = BTF_LM_STOP_LAMBDA;
            return 0;
        }
    }
    return 1;
}

static void finish(const fit_state *f, btf_lm_stop stop, btf_lafortune_fit *o) {
    memset(o, 0, sizeof *o);
    o->lobes = 1;
    float *p = o->params;
    if (f->rho > 0.0) {
        p[0] = (float)f->rho;
        p[1] = (float)f->d[0];
        p[2] = (float)f->d[1];
        p[3] = (float)f->d[2];
    } else {
        p[0] = p[1] = p[2] = 0.0f;
        p[3] = 1.0f;
    }
    p[4] = (float)exp(f->m);
    if (!isfinite(p[0]) || p[0] > FLT_MAX)
        p[0] = 0.0f;
    o->iterations = f->it;
    o->chi2_start = f->chi2_start;
    o->chi2_end = f->chi2 <= f->chi2_start ? f->chi2 : f->chi2_start;
    o->stop = stop;
}

/* Weighted least squares of ln y = ln rho + n ln c from the start sums:
 * lafortune.c's start_exponent, plus the intercept as the albedo estimate
 * against which the first pass takes its residuals. */
static void start_solve(const btf__lm_batch *b, const float sums[BTF__LMR_NSUMS][W], int l,
                        double ymax, double *m, double *rho0) {
    double sw = sums[BTF__LMR_SW][l], sx = sums[BTF__LMR_SX][l], sxx = sums[BTF__LMR_SXX][l];
    double sy = sums[BTF__LMR_SY][l], sxy = sums[BTF__LMR_SXY][l], cnt = sums[BTF__LMR_CNT][l];
    double nexp = 1.0;
    double det = sw * sxx - sx * sx;
    /* the sums are float: a determinant within their rounding is zero */
    int ok = cnt >= 2.0 && det > 1e-5 * sw * sxx && det > 0.0;
    if (ok) {
        double slope = (sw * sxy - sx * sy) / det;
        if (isfinite(slope))
            nexp = slope;
        else
            ok = 0;
    }
    if (!(nexp >= b->s.n_min))
        nexp = b->s.n_min;
    if (nexp > b->s.n_max)
        nexp = b->s.n_max;
    /* a start only: float precision is plenty, clamped again after rounding */
    double lm = logf((float)nexp);
    *m = lm < b->m_lo ? b->m_lo : lm > b->m_hi ? b->m_hi : lm;
    double r = ymax;
    if (ok) {
        double lr = (sy - nexp * sx) / sw;
        if (isfinite(lr) && lr < 80.0)
            r = expf((float)lr);
    }
    *rho0 = r;
}

/* The data-driven start of the fits [i0, i1) of a block into b->st (lafortune.c's
 * start_lobe), W texels at a time: the brightest sample's direction and the
 * value-weighted mean of the three brightest, an exponent for each by the
 * log-linear fit, the one with the lower chi-square wins; then the pass that
 * gives the LM its first normal matrix. Returns BTF_OK or BTF_ERROR_BAD_VALUE
 * for a non-finite sample. */
static btf_result start_block(btf__lm_batch *b, const float *y, size_t stride, size_t i0, size_t i1,
                              btf_lafortune_fit *out, size_t out_off, size_t *n_live,
                              btf_error *err) {
    const int n = b->n;
    size_t live = 0;
    for (size_t g0 = i0; g0 < i1; g0 += W) {
        const int lanes = (int)(i1 - g0 < W ? i1 - g0 : W);
        for (int l = 0; l < W; l++) {
            float *col = b->ys + l;
            if (l < lanes) {
                const float *yi = y + (g0 + (size_t)l) * stride;
                for (int s = 0; s < n; s++)
                    col[(size_t)s * W] = yi[s];
            } else {
                for (int s = 0; s < n; s++)
                    col[(size_t)s * W] = 0.0f;
            }
        }
        float yy[W], top_v[3][W];
        int top_i[3][W], finite[W];
        b->k->scan(n, b->ys, yy, top_i, top_v, finite);
        float d[2][3][W], floor[W];
        int idx[W], has1[W];
        double ymax[W];
        for (int l = 0; l < W; l++) {
            idx[l] = -1;
            has1[l] = 0;
            floor[l] = 0.0f;
            ymax[l] = 0.0;
            for (int q = 0; q < 2; q++) {
                d[q][0][l] = d[q][1][l] = 0.0f;
                d[q][2][l] = 1.0f;
            }
            if (l >= lanes)
                continue;
            const size_t i = g0 + (size_t)l;
            if (!finite[l]) {
                const float *yi = y + i * stride;
                for (int s = 0; s < n; s++)
                    if (!isfinite(yi[s]))
                        return btf__fail(err, BTF_ERROR_BAD_VALUE, "lafortune fit: sample %d is %s",
                                         s, isnan(yi[s]) ? "NaN" : "infinite");
            }
            fit_state *f = &b->st[live];
            memset(f, 0, sizeof *f);
            f->index = i;
            f->yy = yy[l];
            f->exact = 1e-14 * f->yy;
            if (top_i[0][l] < 0) {
                /* no positive sample: the zero lobe is the least-squares optimum */
                btf_lafortune_fit *o = &out[i - out_off];
                memset(o, 0, sizeof *o);
                o->lobes = 1;
                o->params[3] = 1.0f;
                o->params[4] = 1.0f;
                o->chi2_start = o->chi2_end = f->yy;
                o->stop = BTF_LM_STOP_TRIVIAL;
                for (int s = 0; s < n; s++)
                    b->ys[(size_t)s * W + l] = 0.0f;
                continue;
            }
            const int t0 = top_i[0][l];
            double c0[3] = {b->dux[t0], b->duy[t0], b->duz[t0]};
            double c1[3] = {0, 0, 0};
            if (top_i[1][l] >= 0) {
                for (int k = 0; k < 3 && top_i[k][l] >= 0; k++) {
                    double w = top_v[k][l];
                    int t = top_i[k][l];
                    c1[0] += w * b->dux[t];
                    c1[1] += w * b->duy[t];
                    c1[2] += w * b->duz[t];
                }
                double len = sqrt(c1[0] * c1[0] + c1[1] * c1[1] + c1[2] * c1[2]);
                if (len > 1e-12 && isfinite(len)) {
                    for (int k = 0; k < 3; k++)
                        c1[k] /= len;
                    has1[l] = 1;
                }
            }
            double len0 = sqrt(c0[0] * c0[0] + c0[1] * c0[1] + c0[2] * c0[2]);
            live++;
            if (!(len0 > 1e-12) || !isfinite(len0)) {
                f->fallback = 1;
                for (int s = 0; s < n; s++)
                    b->ys[(size_t)s * W + l] = 0.0f;
                continue;
            }
            for (int k = 0; k < 3; k++) {
                c0[k] /= len0;
                d[0][k][l] = (float)c0[k];
                d[1][k][l] = (float)(has1[l] ? c1[k] : c0[k]);
            }
            memcpy(f->d, c0, sizeof c0);
            memcpy(f->td, has1[l] ? c1 : c0, sizeof c1);
            ymax[l] = top_v[0][l];
            floor[l] = (float)(START_REL_FLOOR * ymax[l]);
            idx[l] = (int)(f - b->st);
        }
        float rsums[2][BTF__LMR_NSUMS][W];
        b->k->start(n, b->ux, b->uy, b->uz, b->ys, (const float(*)[3][W])d, floor, rsums, b->lc);
        double m[2][W], rho0[2][W];
        float ne[2][W], r0f[2][W];
        for (int q = 0; q < 2; q++)
            for (int l = 0; l < W; l++) {
                m[q][l] = 0.0;
                rho0[q][l] = 0.0;
                if (idx[l] >= 0)
                    start_solve(b, (const float(*)[W])rsums[q], l, ymax[l], &m[q][l], &rho0[q][l]);
                ne[q][l] = expf((float)m[q][l]);
                r0f[q][l] = (float)rho0[q][l];
            }
        float csums[2][3][W];
        b->k->chi2x2(n, b->ys, b->lc, (const float(*)[W])ne, (const float(*)[W])r0f, csums);
        btf__lmb_lanes in;
        int pick[W];
        for (int l = 0; l < W; l++) {
            pick[l] = 0; /* an empty lane's direction is candidate 0's, (0, 0, 1) */
            if (idx[l] < 0) {
                clear_lane(&in, l);
                continue;
            }
            fit_state *f = &b->st[idx[l]];
            double rho[2], chi2[2];
            for (int q = 0; q < 2; q++) {
                float abg[BTF__LMB_NSUMS][W];
                abg[BTF__LMB_A][l] = csums[q][0][l];
                abg[BTF__LMB_B][l] = csums[q][1][l];
                abg[BTF__LMB_G][l] = csums[q][2][l];
                lane_outcome((const float(*)[W])abg, l, rho0[q][l], f->yy, &rho[q], &chi2[q], NULL,
                             NULL);
            }
            int q = has1[l] && chi2[1] < chi2[0];
            pick[l] = q ? -1 : 0;
            if (q)
                memcpy(f->d, f->td, sizeof f->d);
            f->m = m[q][l];
            f->rho = rho[q];
            set_lane(&in, l, f->d, f->m, f->rho);
        }
        float sums[BTF__LMB_NSUMS][W];
        b->k->eval(n, b->ux, b->uy, b->uz, b->ys, &in, b->lc, pick, sums);
        for (int l = 0; l < W; l++) {
            if (idx[l] < 0)
                continue;
            fit_state *f = &b->st[idx[l]];
            double rho, chi2;
            lane_outcome((const float(*)[W])sums, l, f->rho, f->yy, &rho, &chi2, f->alpha, f->beta);
            f->rho = rho;
            f->chi2 = chi2;
            if (!(chi2 < HUGE_VAL)) {
                f->fallback = 1;
                continue;
            }
            btf__tangent_basis(f->d, f->e1, f->e2);
            f->chi2_start = f->chi2;
            f->lambda = b->s.lambda_start;
        }
    }
    *n_live = live;
    return BTF_OK;
}

static void load_lane(btf__lm_batch *b, int l, const float *yi) {
    for (int s = 0; s < b->n; s++)
        b->yl[(size_t)s * W + l] = yi[s];
}

static btf_result lm_block(btf__lm_batch *b, const float *y, size_t stride, size_t live,
                           btf_lafortune_fit *out, btf_error *err) {
    int lane_fit[W], idle[W], need[W], ok[W];
    double delta[W][3];
    btf_lm_stop stop[W];
    size_t next = 0;
    btf__lmb_lanes in;
    for (int l = 0; l < W; l++) {
        lane_fit[l] = -1;
        idle[l] = 0;
        need[l] = 0;
        clear_lane(&in, l);
    }
    for (;;) {
        /* give every lane a trial: refill the free ones, then the two halves
         * of the preparation for all that need one; a fit that stops while
         * being prepared frees its lane for the next */
        for (;;) {
            for (int l = 0; l < W; l++)
                while (lane_fit[l] < 0 && next < live) {
                    fit_state *f = &b->st[next++];
                    if (f->fallback) {
                        btf_lafortune_fit *o = &out[f->index];
                        btf_result r =
                            btf_lafortune_fitter_fit(b->scalar, y + f->index * stride, o, err);
                        if (r != BTF_OK)
                            return r;
                        continue;
                    }
                    if (f->chi2 <= f->exact) {
                        finish(f, BTF_LM_STOP_EXACT, &out[f->index]);
                        continue;
                    }
                    lane_fit[l] = (int)(f - b->st);
                    need[l] = 1;
                    idle[l] = 0;
                    load_lane(b, l, y + f->index * stride);
                }
            for (int l = 0; l < W; l++)
                if (need[l])
                    ok[l] = solve_trial(b, &b->st[lane_fit[l]], delta[l], &stop[l]);
            int freed = 0;
            for (int l = 0; l < W; l++) {
                if (!need[l])
                    continue;
                need[l] = 0;
                fit_state *f = &b->st[lane_fit[l]];
                if (ok[l]) {
                    make_trial(b, f, delta[l]);
                } else {
                    finish(f, stop[l], &out[f->index]);
                    lane_fit[l] = -1;
                    freed = 1;
                }
            }
            if (!freed || next >= live)
                break;
        }
        int active = 0;
        for (int l = 0; l < W; l++) {
            if (lane_fit[l] >= 0) {
                fit_state *f = &b->st[lane_fit[l]];
                put_lane(&in, l, f->td, f->te1, f->te2, f->tm, f->rho);
                active++;
            } else if (!idle[l]) {
                /* once: an idle lane's inputs stay as they are */
                idle[l] = 1;
                clear_lane(&in, l);
                for (int s = 0; s < b->n; s++)
                    b->yl[(size_t)s * W + l] = 0.0f;
            }
        }
        if (!active)
            break;
        float sums[BTF__LMB_NSUMS][W];
        b->k->eval(b->n, b->ux, b->uy, b->uz, b->yl, &in, NULL, NULL, sums);
        for (int l = 0; l < W; l++) {
            if (lane_fit[l] < 0)
                continue;
            fit_state *f = &b->st[lane_fit[l]];
            btf_lm_stop st = BTF_LM_STOP_MAX_ITER;
            if (judge_trial(b, f, (const float(*)[W])sums, l, &st)) {
                need[l] = 1;
                continue;
            }
            finish(f, st, &out[f->index]);
            lane_fit[l] = -1;
        }
    }
    return BTF_OK;
}

btf_result btf__lm_batch_fit(btf__lm_batch *b, const float *y, size_t stride, size_t count,
                             btf_lafortune_fit *out, btf_error *err) {
    if (!b || (!y && count) || (!out && count))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "batch fit: NULL argument");
    for (size_t i0 = 0; i0 < count; i0 += BLOCK) {
        size_t i1 = i0 + BLOCK < count ? i0 + BLOCK : count, live = 0;
        btf_result r = start_block(b, y, stride, i0, i1, out, 0, &live, err);
        if (r == BTF_OK)
            r = lm_block(b, y, stride, live, out, err);
        if (r != BTF_OK)
            return r;
    }
    return BTF_OK;
}

void btf__lm_batch_eval(btf__lm_batch *b, const float *params, size_t param_stride, size_t count,
                        float *out, size_t out_stride) {
    const size_t n = (size_t)b->n;
    for (size_t i = 0; i < count; i++) {
        b->k->model(b->n_pad, b->ux, b->uy, b->uz, params + i * param_stride, b->scratch);
        memcpy(out + i * out_stride, b->scratch, sizeof(float) * n);
    }
}

btf_result btf__lm_batch_start(btf__lm_batch *b, const float *y, size_t stride, size_t count,
                               float *params, btf_error *err) {
    if (!b || (!y && count) || (!params && count))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "batch start: NULL argument");
    btf_lafortune_fit trivial[BLOCK];
    for (size_t i0 = 0; i0 < count; i0 += BLOCK) {
        size_t i1 = i0 + BLOCK < count ? i0 + BLOCK : count, live = 0;
        for (size_t i = i0; i < i1; i++) {
            float *p = params + i * BTF_LAFORTUNE_PARAMS;
            p[0] = p[1] = p[2] = 0.0f;
            p[3] = p[4] = 1.0f;
        }
        btf_result r = start_block(b, y, stride, i0, i1, trivial, i0, &live, err);
        if (r != BTF_OK)
            return r;
        for (size_t k = 0; k < live; k++) {
            const fit_state *f = &b->st[k];
            if (f->fallback)
                continue;
            btf_lafortune_fit o;
            finish(f, BTF_LM_STOP_NONE, &o);
            memcpy(params + f->index * BTF_LAFORTUNE_PARAMS, o.params,
                   sizeof(float) * BTF_LAFORTUNE_PARAMS);
        }
    }
    return BTF_OK;
}
