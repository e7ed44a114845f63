/* The batched one-lobe Lafortune fitter: the start and Levenberg-Marquardt of
 * model/lafortune_fit.c / lafortune_lm.c (docs/model.md), with the per-sample work of 8 texels
 * done at once in float SIMD lanes (lm_batch_kernel.h) and the small per-fit
 * decisions (3x3 solves, acceptance, stopping) in double per lane.
 *
 * What makes it fast, besides the lanes:
 *  - one pass over the samples per LM trial: it evaluates the trial point and,
 *    in the same loop, every sum the next normal matrix needs, so an accepted
 *    trial needs no second pass (a rejected one simply drops them);
 *  - rho is eliminated as in lafortune_lm.c, and with one lobe the variable-projection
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
/* With the diffuse term (btf__lm_batch_set_diffuse) the LM runs with ftol and
 * lambda_start this many times the settings'. The term and a broad lobe near
 * the normal trade off along a flat valley that the LM descends linearly,
 * not quadratically, so a fit spent its last trials on gains of 1e-5 and
 * below; and a Gauss-Newton first step drove the term's albedo below 0 (the
 * box holds it there, the trial is rejected) in 42% of the wool fits.
 * Measured over one view each (1 thread, btf bench-like loop): trials -25%
 * on wool 64 x 64, -26% on icon-san-michele, -36% on painted-door, for a
 * chi-square 0.01-0.12% higher (docs/model.md). */
#define DIFFUSE_FTOL_SCALE   100.0
#define DIFFUSE_LAMBDA_SCALE 100.0

typedef struct fit_state {
    double d[3], e1[3], e2[3];
    double m, chi2; /* chi2 summed over the channels */
    /* per channel (one, or three for the shared shape): the albedo, its
     * bound, sum y^2, the chi-square and that of the start */
    double rho[3], rmax[3], yyc[3], chi2c[3], chi2c_start[3];
    double kd[3]; /* the diffuse albedos (btf__lm_batch_set_diffuse; else 0) */
    double alpha[9], beta[3];
    double lambda, yy, exact, chi2_start;
    double td[3], te1[3], te2[3], tm, t_turn, t_dm; /* the pending trial */
    int it, small;
    int fallback; /* 1: the scalar fitter takes this texel */
    size_t index; /* fit index within the call */
} fit_state;

struct btf_lafortune_batch {
    int n, n_pad;
    int nc; /* channels per fit: 1, or 3 for the shared shape */
    btf_lm_settings s;
    double m_lo, m_hi, tan_xtol;
    btf__lmb_isa isa;
    const btf__lmb_kernels *k;
    btf_allocator allocator; /* copy of the caller's (zero: malloc) */
    float *ux, *uy, *uz;     /* n_pad, zero past n */
    double *dux, *duy, *duz; /* n */
    float *ys;               /* n rows of W lanes: the start pass (shared: the channels' sum) */
    float *ys3;              /* shared: 3 x n rows of W lanes, the start's channels */
    float *yl;               /* nc x n rows of W lanes: the LM lanes */
    float *lc;               /* 2 x n rows of W lanes: ln c of the start's candidates */
    float *scratch;          /* n_pad */
    fit_state *st;           /* BLOCK */
    btf_lafortune_fitter *scalar;
    void *block;
    /* btf__lm_batch_set_diffuse: the diffuse term's exponent and basis (n_pad
     * floats, zero past n), sum z^2 */
    int diffuse;
    double dexp, zz;
    float *zb;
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
    return btf__lm_batch_create_shape(dirs, n_dirs, settings, BTF_LOBE_SHAPE_PER_CHANNEL, isa,
                                      allocator, out, err);
}

btf_result btf__lm_batch_create_shape(const btf_direction *dirs, int n_dirs,
                                      const btf_lm_settings *settings, btf_lobe_shape shape,
                                      btf__lmb_isa isa, const btf_allocator *allocator,
                                      btf__lm_batch **out, btf_error *err) {
    if (!out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "batch fitter: NULL argument");
    *out = NULL;
    if ((int)shape < 0 || shape > BTF_LOBE_SHAPE_SHARED)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "batch fitter: unknown lobe shape %d",
                         (int)shape);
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
    b->nc = shape == BTF_LOBE_SHAPE_SHARED ? 3 : 1;
    b->n_pad = (n_dirs + W - 1) / W * W;
    b->s = btf_lm_settings_resolve(settings);
    b->m_lo = log(b->s.n_min);
    b->m_hi = log(b->s.n_max);
    b->tan_xtol = b->s.xtol < atan(MAX_TURN) ? tan(b->s.xtol) : HUGE_VAL;
    size_t n = (size_t)n_dirs, np = (size_t)b->n_pad;
    /* ys, ys3 (3), yl (3) and lc (2): 9 blocks of n rows of W lanes */
    size_t bytes = 3 * np * sizeof(float) + 3 * n * sizeof(double) + 9 * n * W * sizeof(float) +
                   np * sizeof(float) + BLOCK * sizeof(fit_state);
    unsigned char *p = btf__calloc(allocator, 1, bytes);
    btf_lafortune_fitter_info fi = {.dirs = dirs,
                                    .n_dirs = n_dirs,
                                    .lobes = 1,
                                    .settings = settings,
                                    .allocator = allocator,
                                    .shape = shape};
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
    b->ys3 = b->ys + n * W;
    b->yl = b->ys3 + 3 * n * W;
    b->lc = b->yl + 3 * n * W;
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
    btf__free(&a, b->zb);
    btf__free(&a, b->block);
    btf__free(&a, b);
}

btf_result btf__lm_batch_set_diffuse(btf__lm_batch *b, double exponent, btf_error *err) {
    if (!b)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "batch fitter: NULL argument");
    if (b->nc != 3)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "batch fitter: the diffuse term needs the shared lobe shape");
    if (!(exponent >= 0.0) || !(exponent <= 500.0))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "batch fitter: diffuse exponent %g outside [0, 500]", exponent);
    if (!b->zb) {
        b->zb = btf__calloc(&b->allocator, (size_t)b->n_pad, sizeof(float));
        if (!b->zb)
            return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "batch fitter: out of memory");
    }
    if (!b->diffuse) {
        b->s.ftol *= DIFFUSE_FTOL_SCALE;
        b->s.lambda_start *= DIFFUSE_LAMBDA_SCALE;
    }
    b->diffuse = 1;
    b->dexp = exponent;
    b->zz = 0.0;
    for (int i = 0; i < b->n; i++) {
        /* exactly what btf_lafortune_eval gives the stored second lobe */
        const float uz = (float)b->duz[i];
        b->zb[i] = uz > 0.0f ? powf(uz, (float)exponent) : 0.0f;
        b->zz += (double)b->zb[i] * b->zb[i];
    }
    return BTF_OK;
}

static void put_kd(btf__lmb_lanes *in, int l, const double kd[3]) {
    for (int c = 0; c < 3; c++)
        in->kd0[c][l] = (float)kd[c];
}

static void put_lane(btf__lmb_lanes *in, int l, const double d[3], const double e1[3],
                     const double e2[3], double m, const double rho0[3]) {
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
    in->rho0[l] = (float)rho0[0];
    in->rho0x[0][l] = (float)rho0[1];
    in->rho0x[1][l] = (float)rho0[2];
}

static void set_lane(btf__lmb_lanes *in, int l, const double d[3], double m, const double rho0[3]) {
    double e1[3], e2[3];
    btf__tangent_basis(d, e1, e2);
    put_lane(in, l, d, e1, e2, m, rho0);
}

static void clear_lane(btf__lmb_lanes *in, int l) {
    static const double z[3] = {0, 0, 1}, zero[3] = {0, 0, 0};
    set_lane(in, l, z, 0.0, zero);
    put_kd(in, l, zero);
}

/* One channel's albedo within [0, rmax] and chi-square from the sums A, B, G
 * of a pass taken against rho0 (r0 = y - rho0 g): rho = rho0 + B/G and
 * chi2 = A - B^2/G where that rho is inside the bound; at the bound rho is
 * fixed there and chi2 = A - 2 (rho - rho0) B + (rho - rho0)^2 G. *at_bound
 * says which. */
static double abg_outcome(double A, double B, double G, double rho0, double rmax, double yyc,
                          double *rho_out, int *at_bound) {
    double rho = G > DBL_MIN ? rho0 + B / G : 0.0;
    double chi2;
    *at_bound = 0;
    if (!(rho > 0.0) || !isfinite(rho) || !(rmax > 0.0)) {
        rho = 0.0;
        chi2 = yyc;
    } else if (rho >= rmax) {
        rho = rmax;
        *at_bound = 1;
        const double dl = rho - rho0;
        chi2 = A - 2.0 * dl * B + dl * dl * G;
    } else {
        chi2 = A - B * B / G;
    }
    if (chi2 < 0.0)
        chi2 = 0.0;
    if (!isfinite(chi2))
        chi2 = HUGE_VAL;
    *rho_out = rho;
    return chi2;
}

/* rho (per channel) and chi2 (summed, and per channel into chi2c) of lane l
 * of a pass taken against rho0, and (when alpha is not NULL) the
 * variable-projection normal matrix and gradient of lafortune_lm.c's mrqcof,
 * summed over the channels: a free rho adds
 * rho^2 (S - P P^T / G) + T T^T / G, one at its bound rho^2 S; beta = rho T. */
static double lane_outcome(const btf__lm_batch *b, const float (*sums)[W], int l,
                           const double *rho0, const double *rmax, const double *yyc,
                           double *rho_out, double *chi2c, double *alpha, double *beta) {
    const int shared = b->nc == 3;
    const int iG = shared ? BTF__LMB3_G : BTF__LMB_G, iS = shared ? BTF__LMB3_S : BTF__LMB_S,
              iP = shared ? BTF__LMB3_P : BTF__LMB_P;
    const double G = sums[iG][l];
    double total = 0.0;
    if (alpha) {
        memset(alpha, 0, 9 * sizeof(double));
        memset(beta, 0, 3 * sizeof(double));
    }
    static const int sidx[3][3] = {{0, 1, 2}, {1, 3, 4}, {2, 4, 5}};
    for (int c = 0; c < b->nc; c++) {
        const int iA = shared ? BTF__LMB3_CH(c) : BTF__LMB_A;
        const int iB = shared ? BTF__LMB3_CH(c) + 1 : BTF__LMB_B;
        const int iT = shared ? BTF__LMB3_CH(c) + 2 : BTF__LMB_T;
        int at_bound;
        double rho;
        double chi2 =
            abg_outcome(sums[iA][l], sums[iB][l], G, rho0[c], rmax[c], yyc[c], &rho, &at_bound);
        rho_out[c] = rho;
        if (chi2c)
            chi2c[c] = chi2;
        total += chi2;
        if (!alpha || rho == 0.0)
            continue;
        double P[3], T[3];
        const double delta = rho - rho0[c], inv_g = 1.0 / G, rr = rho * rho;
        for (int k = 0; k < 3; k++) {
            P[k] = sums[iP + k][l];
            T[k] = sums[iT + k][l] - delta * P[k];
            beta[k] += rho * T[k];
        }
        for (int k = 0; k < 3; k++)
            for (int q = k; q < 3; q++) {
                double v = rr * sums[iS + sidx[k][q]][l];
                if (!at_bound)
                    v += -rr * P[k] * P[q] * inv_g + T[k] * T[q] * inv_g;
                alpha[k * 3 + q] += v;
                if (q != k)
                    alpha[q * 3 + k] += v;
            }
    }
    return isfinite(total) ? total : HUGE_VAL;
}

/* The value of the quadratic chi2(rho, k) of one channel (sums taken against
 * rho0, k0: r0 = y - rho0 g - k0 z). */
static double quad2(double A, double B, double C, double G, double H, double Z, double dr,
                    double dk) {
    return A - 2.0 * dr * B - 2.0 * dk * C + dr * dr * G + 2.0 * dr * dk * H + dk * dk * Z;
}

/* One channel's lobe albedo rho in [0, rmax] and diffuse albedo k in
 * [0, rmax] minimising ||r0 - (rho - rho0) g - (k - k0) z||^2: the box QP
 * solved exactly as the best of its KKT candidates (the free optimum where
 * it is inside and the two variables are not collinear, else the minimum on
 * each of the four edges, the free variable clamped). Returns chi2; *rs and
 * *ks: 0 at zero, 1 free, 2 at the bound. */
static double box2_outcome(const double *q, double G, double H, double Z, double rho0, double k0,
                           double rmax, double yyc, double *rho_out, double *k_out, int *rs,
                           int *ks) {
    const double A = q[0], B = q[1], C = q[2];
    double best = HUGE_VAL, br = 0.0, bk = 0.0;
    if (!(rmax > 0.0) || !isfinite(A + B + C + G + H)) {
        *rho_out = *k_out = 0.0;
        *rs = *ks = 0;
        return yyc;
    }
    const double det = G * Z - H * H;
    if (G > DBL_MIN && det > 1e-9 * G * Z) {
        const double dr = (B * Z - C * H) / det, dk = (C * G - B * H) / det;
        const double r = rho0 + dr, k = k0 + dk;
        if (r > 0.0 && r < rmax && k > 0.0 && k < rmax) {
            best = quad2(A, B, C, G, H, Z, dr, dk);
            br = r;
            bk = k;
        }
    }
    if (best == HUGE_VAL) {
        for (int e = 0; e < 4; e++) {
            double r, k;
            if (e < 2) { /* rho fixed at 0 or rmax, k free */
                r = e == 0 ? 0.0 : rmax;
                k = Z > 0.0 ? k0 + (C - (r - rho0) * H) / Z : 0.0;
                k = k > 0.0 ? (k < rmax ? k : rmax) : 0.0;
            } else { /* k fixed at 0 or rmax, rho free */
                k = e == 2 ? 0.0 : rmax;
                r = G > DBL_MIN ? rho0 + (B - (k - k0) * H) / G : 0.0;
                r = r > 0.0 ? (r < rmax ? r : rmax) : 0.0;
            }
            if (!isfinite(r) || !isfinite(k))
                continue;
            const double v = quad2(A, B, C, G, H, Z, r - rho0, k - k0);
            if (v < best) {
                best = v;
                br = r;
                bk = k;
            }
        }
    }
    if (best == HUGE_VAL) {
        br = bk = 0.0;
        best = yyc;
    }
    if (best < 0.0)
        best = 0.0;
    *rho_out = br;
    *k_out = bk;
    *rs = br <= 0.0 ? 0 : br >= rmax ? 2 : 1;
    *ks = bk <= 0.0 ? 0 : bk >= rmax ? 2 : 1;
    return best;
}

/* lane_outcome for a batch with the diffuse term: the albedos rho and k per
 * channel by box2_outcome, the normal matrix of the variable projection with
 * the free ones of (g, z) projected out: rho^2 (S - [P Q] M [P Q]^T) + M_gg T T^T
 * with M the inverse Gram matrix of the free columns (z carries no
 * non-linear parameter, so only g's Golub-Pereyra term appears); beta = rho T. */
static double lane_outcome_diffuse(const btf__lm_batch *b, const float (*sums)[W], int l,
                                   const double *rho0, const double *k0, const double *rmax,
                                   const double *yyc, double limit, double *rho_out, double *k_out,
                                   double *chi2c, double *alpha, double *beta) {
    const double G = sums[BTF__LMBD_G][l], H = sums[BTF__LMBD_H][l], Z = b->zz;
    double P[3], Q[3], S[9];
    static const int sidx[3][3] = {{0, 1, 2}, {1, 3, 4}, {2, 4, 5}};
    for (int k = 0; k < 3; k++) {
        P[k] = sums[BTF__LMBD_P + k][l];
        Q[k] = sums[BTF__LMBD_Q + k][l];
        for (int q = 0; q < 3; q++)
            S[k * 3 + q] = sums[BTF__LMBD_S + sidx[k][q]][l];
    }
    if (alpha) {
        memset(alpha, 0, 9 * sizeof(double));
        memset(beta, 0, 3 * sizeof(double));
    }
    double total = 0.0;
    int rsc[3], ksc[3];
    for (int c = 0; c < 3; c++) {
        const int o = BTF__LMBD_CH(c);
        const double q[3] = {sums[o][l], sums[o + 1][l], sums[o + 2][l]};
        double chi2 = box2_outcome(q, G, H, Z, rho0[c], k0[c], rmax[c], yyc[c], &rho_out[c],
                                   &k_out[c], &rsc[c], &ksc[c]);
        if (chi2c)
            chi2c[c] = chi2;
        total += chi2;
    }
    total = isfinite(total) ? total : HUGE_VAL;
    /* the normal matrix only for a pass whose chi2 is below limit: that of a
     * trial the LM rejects would be dropped */
    if (!alpha || !(total < limit))
        return total;
    for (int c = 0; c < 3; c++) {
        const int o = BTF__LMBD_CH(c);
        const double rho = rho_out[c], kd = k_out[c];
        const int rs = rsc[c], ks = ksc[c];
        if (rho == 0.0)
            continue;
        double T[3];
        const double dr = rho - rho0[c], dk = kd - k0[c], rr = rho * rho;
        for (int k = 0; k < 3; k++) {
            T[k] = sums[o + 3 + k][l] - dr * P[k] - dk * Q[k];
            beta[k] += rho * T[k];
        }
        /* the inverse Gram matrix of the free columns: (g, z), g or z alone */
        double Mgg = 0.0, Mgz = 0.0, Mzz = 0.0;
        if (rs == 1 && ks == 1) {
            const double det = G * Z - H * H;
            Mgg = Z / det;
            Mgz = -H / det;
            Mzz = G / det;
        } else if (rs == 1) {
            Mgg = 1.0 / G;
        } else if (ks == 1 && Z > 0.0) {
            Mzz = 1.0 / Z;
        }
        for (int k = 0; k < 3; k++)
            for (int qq = k; qq < 3; qq++) {
                const double proj =
                    P[k] * Mgg * P[qq] + (P[k] * Q[qq] + Q[k] * P[qq]) * Mgz + Q[k] * Mzz * Q[qq];
                const double v = rr * (S[k * 3 + qq] - proj) + Mgg * T[k] * T[qq];
                alpha[k * 3 + qq] += v;
                if (qq != k)
                    alpha[qq * 3 + k] += v;
            }
    }
    return total;
}

/* (alpha + lambda diag(alpha)) delta = beta by a 3x3 LDL^T factorisation, the
 * frozen parameters held at zero step (lafortune_lm.c's damped_solve, unrolled). LDL^T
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

/* The first half of preparing a fit's next trial (lafortune_lm.c's loop up to the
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
        /* an exponent at its bound, or a lobe on the horizon, that the step
         * pushes further out is held there (lafortune_lm.c) */
        for (int pass = 0; solved && pass < 2; pass++) {
            int changed = 0;
            if (!frozen[2] &&
                ((f->m <= b->m_lo && delta[2] < 0.0) || (f->m >= b->m_hi && delta[2] > 0.0))) {
                frozen[2] = 1;
                changed = 1;
            }
            if (f->d[2] <= 0.0) {
                int q = fabs(f->e1[2]) >= fabs(f->e2[2]) ? 0 : 1;
                double ez = q == 0 ? f->e1[2] : f->e2[2];
                if (!frozen[q] && delta[q] * ez < 0.0) {
                    frozen[q] = 1;
                    changed = 1;
                }
            }
            if (!changed)
                break;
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
         * itself, so near the minimum the ftol/xtol rules of lafortune_lm.c would wait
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
        d[k] *= inv_len;
    /* the lobe stays in the upper hemisphere */
    if (btf__laf_upper(d))
        memcpy(f->td, d, sizeof d);
    else
        memcpy(f->td, f->d, sizeof d);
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

/* lafortune_lm.c's acceptance and stopping on the evaluated trial. Returns 1 while the
 * fit goes on, 0 when it stopped. */
static int judge_trial(const btf__lm_batch *b, fit_state *f, const float (*sums)[W], int l,
                       btf_lm_stop *stop) {
    double rho[3], kd[3] = {0, 0, 0}, chi2c[3], alpha[9], beta[3];
    double chi2 = b->diffuse
                      ? lane_outcome_diffuse(b, sums, l, f->rho, f->kd, f->rmax, f->yyc, f->chi2,
                                             rho, kd, chi2c, alpha, beta)
                      : lane_outcome(b, sums, l, f->rho, f->rmax, f->yyc, rho, chi2c, alpha, beta);
    if (chi2 < f->chi2) {
        memcpy(f->kd, kd, sizeof kd);
        double rel = (f->chi2 - chi2) / f->chi2;
        memcpy(f->d, f->td, sizeof f->d);
        memcpy(f->e1, f->te1, sizeof f->e1);
        memcpy(f->e2, f->te2, sizeof f->e2);
        f->m = f->tm;
        memcpy(f->rho, rho, sizeof rho);
        memcpy(f->chi2c, chi2c, sizeof chi2c);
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

/* The fit's parameters into out (the batch's out array): out[index], or the
 * three channels out[3 * index + c] of a shared fit, which all carry the
 * shared direction and exponent while any channel's rho is positive. */
static void finish(const btf__lm_batch *b, const fit_state *f, btf_lm_stop stop,
                   btf_lafortune_fit *out) {
    int any = 0;
    for (int c = 0; c < b->nc; c++)
        any |= f->rho[c] > 0.0;
    for (int c = 0; c < b->nc; c++) {
        btf_lafortune_fit *o = b->nc == 1 ? &out[f->index] : &out[3 * f->index + (size_t)c];
        memset(o, 0, sizeof *o);
        o->lobes = 1;
        float *p = o->params;
        if (b->diffuse) {
            o->lobes = 2;
            p[5] = (float)f->kd[c];
            if (!isfinite(p[5]) || p[5] > FLT_MAX)
                p[5] = 0.0f;
            p[8] = 1.0f;
            p[9] = (float)b->dexp;
        }
        p[0] = (float)f->rho[c];
        if (any) {
            p[1] = (float)f->d[0];
            p[2] = (float)f->d[1];
            p[3] = (float)f->d[2];
        } else {
            p[1] = p[2] = 0.0f;
            p[3] = 1.0f;
        }
        p[4] = (float)exp(f->m);
        if (!isfinite(p[0]) || p[0] > FLT_MAX)
            p[0] = 0.0f;
        o->iterations = f->it;
        if (b->nc == 1) {
            o->chi2_start = f->chi2_start;
            o->chi2_end = f->chi2 <= f->chi2_start ? f->chi2 : f->chi2_start;
        } else {
            o->chi2_start = f->chi2c_start[c];
            o->chi2_end = f->chi2c[c];
        }
        o->stop = stop;
    }
}

/* A fit without a positive sample: the zero lobe is the least-squares optimum. */
static void finish_trivial(const btf__lm_batch *b, size_t index, const double *yyc,
                           btf_lafortune_fit *out) {
    for (int c = 0; c < b->nc; c++) {
        btf_lafortune_fit *o = b->nc == 1 ? &out[index] : &out[3 * index + (size_t)c];
        memset(o, 0, sizeof *o);
        o->lobes = 1;
        o->params[3] = 1.0f;
        o->params[4] = 1.0f;
        if (b->diffuse) {
            o->lobes = 2;
            o->params[8] = 1.0f;
            o->params[9] = (float)b->dexp;
        }
        o->chi2_start = o->chi2_end = yyc[c];
        o->stop = BTF_LM_STOP_TRIVIAL;
    }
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

/* One group of W lanes being started by start_block. */
typedef struct start_group {
    size_t g0;
    int lanes;
    float yy[W], top_v[3][W];
    int top_i[3][W], finite[W];
    /* per channel: sum y^2, the brightest sample, finiteness */
    float cyy[3][W], cmax[3][W];
    int cfin[3][W];
    /* the two candidate directions, the log-linear fit's floor */
    float d[2][3][W], floor[W];
    int idx[W], has1[W]; /* idx: the lane's fit in b->st, -1 when not fitted here */
    double ymax[W];
    double m[2][W], rho0[2][W];
    float ne[2][W];
    double cand_chi2[2][W], cand_rho[2][3][W];
} start_group;

/* Copies the samples of the group's texels into the lanes' columns, and for a
 * shared fit their sum into b->ys. */
static inline void gather_lanes(btf__lm_batch *b, float *ych, const float *y, size_t stride,
                                const start_group *g) {
    const int n = b->n, nc = b->nc;
    const size_t cs = (size_t)n * W;
    for (int l = 0; l < W; l++) {
        const float *yi = l < g->lanes ? y + (g->g0 + (size_t)l) * stride : NULL;
        for (int c = 0; c < nc; c++) {
            float *col = ych + (size_t)c * cs + l;
            for (int s = 0; s < n; s++)
                col[(size_t)s * W] = yi ? yi[(size_t)c * n + s] : 0.0f;
        }
        if (nc == 3)
            for (int s = 0; s < n; s++) {
                const size_t o = (size_t)s * W + l;
                b->ys[o] = ych[o] + ych[cs + o] + ych[2 * cs + o];
            }
    }
}

static inline void scan_lanes(btf__lm_batch *b, const float *ych, start_group *g) {
    const int n = b->n, nc = b->nc;
    const size_t cs = (size_t)n * W;
    b->k->scan(n, b->ys, g->yy, g->top_i, g->top_v, g->finite);
    if (nc == 1) {
        memcpy(g->cyy[0], g->yy, sizeof g->yy);
        memcpy(g->cmax[0], g->top_v[0], sizeof g->cmax[0]);
        memcpy(g->cfin[0], g->finite, sizeof g->finite);
    } else {
        for (int c = 0; c < nc; c++) {
            float tv[3][W];
            int ti[3][W];
            b->k->scan(n, ych + (size_t)c * cs, g->cyy[c], ti, tv, g->cfin[c]);
            memcpy(g->cmax[c], tv[0], sizeof g->cmax[c]);
        }
    }
}

/* Lane l reads zeros (its columns may hold a texel's samples). */
static inline void zero_lane(btf__lm_batch *b, float *ych, int l) {
    const int n = b->n, nc = b->nc;
    const size_t cs = (size_t)n * W;
    for (int c = 0; c < nc; c++)
        for (int s = 0; s < n; s++)
            ych[(size_t)c * cs + (size_t)s * W + l] = 0.0f;
    if (nc == 3)
        for (int s = 0; s < n; s++)
            b->ys[(size_t)s * W + l] = 0.0f;
}

/* The error for texel yi's first non-finite sample. */
static btf_result non_finite_sample(const btf__lm_batch *b, const float *yi, btf_error *err) {
    const int n = b->n, nc = b->nc;
    for (int c = 0; c < nc; c++)
        for (int s = 0; s < n; s++) {
            const float v = yi[(size_t)c * n + s];
            if (isfinite(v))
                continue;
            if (nc == 1)
                return btf__fail(err, BTF_ERROR_BAD_VALUE, "lafortune fit: sample %d is %s", s,
                                 isnan(v) ? "NaN" : "infinite");
            return btf__fail(err, BTF_ERROR_BAD_VALUE, "lafortune fit: channel %c sample %d is %s",
                             "RGB"[c], s, isnan(v) ? "NaN" : "infinite");
        }
    return BTF_OK;
}

/* The two candidate directions of lane l's fit f: the brightest sample's and
 * the value-weighted mean of the three brightest; f->fallback when there is
 * no usable one. */
static inline void candidate_directions(btf__lm_batch *b, start_group *g, int l, fit_state *f) {
    const int t0 = g->top_i[0][l];
    if (t0 < 0) {
        /* channels with positive samples whose sum never is: rare, scalar */
        f->fallback = 1;
        return;
    }
    double c0[3] = {b->dux[t0], b->duy[t0], b->duz[t0]};
    double c1[3] = {0, 0, 0};
    if (g->top_i[1][l] >= 0) {
        for (int k = 0; k < 3 && g->top_i[k][l] >= 0; k++) {
            double w = g->top_v[k][l];
            int t = g->top_i[k][l];
            c1[0] += w * b->dux[t];
            c1[1] += w * b->duy[t];
            c1[2] += w * b->duz[t];
        }
        double len = sqrt(c1[0] * c1[0] + c1[1] * c1[1] + c1[2] * c1[2]);
        if (len > 1e-12 && isfinite(len)) {
            for (int k = 0; k < 3; k++)
                c1[k] /= len;
            g->has1[l] = btf__laf_upper(c1);
        }
    }
    double len0 = sqrt(c0[0] * c0[0] + c0[1] * c0[1] + c0[2] * c0[2]);
    if (!(len0 > 1e-12) || !isfinite(len0)) {
        f->fallback = 1;
        return;
    }
    for (int k = 0; k < 3; k++)
        c0[k] /= len0;
    if (!btf__laf_upper(c0)) {
        f->fallback = 1;
        return;
    }
    for (int k = 0; k < 3; k++) {
        g->d[0][k][l] = (float)c0[k];
        g->d[1][k][l] = (float)(g->has1[l] ? c1[k] : c0[k]);
    }
    memcpy(f->d, c0, sizeof c0);
    memcpy(f->td, g->has1[l] ? c1 : c0, sizeof c1);
    g->ymax[l] = g->top_v[0][l];
    g->floor[l] = (float)(START_REL_FLOOR * g->ymax[l]);
    g->idx[l] = (int)(f - b->st);
}

/* Sets up lane l: a fit state in b->st[*live] (counted when it has a positive
 * sample; one without is finished here), its candidate directions. */
static inline btf_result start_lane(btf__lm_batch *b, const float *y, size_t stride, float *ych,
                                    start_group *g, int l, btf_lafortune_fit *out, size_t out_off,
                                    size_t *live, btf_error *err) {
    const int nc = b->nc;
    g->idx[l] = -1;
    g->has1[l] = 0;
    g->floor[l] = 0.0f;
    g->ymax[l] = 0.0;
    for (int q = 0; q < 2; q++) {
        g->d[q][0][l] = g->d[q][1][l] = 0.0f;
        g->d[q][2][l] = 1.0f;
    }
    if (l >= g->lanes)
        return BTF_OK;
    const size_t i = g->g0 + (size_t)l;
    int ok = 1;
    for (int c = 0; c < nc; c++)
        ok &= g->cfin[c][l] != 0;
    if (!ok) {
        btf_result r = non_finite_sample(b, y + i * stride, err);
        if (r != BTF_OK)
            return r;
    }
    fit_state *f = &b->st[*live];
    memset(f, 0, sizeof *f);
    f->index = i;
    f->yy = 0.0;
    int positive = 0;
    for (int c = 0; c < nc; c++) {
        f->yyc[c] = g->cyy[c][l];
        f->yy += f->yyc[c];
        f->rmax[c] = b->s.rho_bound * (double)g->cmax[c][l];
        if (f->rmax[c] > b->s.rho_max)
            f->rmax[c] = b->s.rho_max;
        positive |= g->cmax[c][l] > 0.0f;
    }
    f->exact = 1e-14 * f->yy;
    if (!positive) {
        finish_trivial(b, i - out_off, f->yyc, out);
        zero_lane(b, ych, l);
        return BTF_OK;
    }
    (*live)++;
    candidate_directions(b, g, l, f);
    return BTF_OK;
}

/* Each candidate's exponent and albedo by the log-linear fit. */
static inline void solve_candidates(btf__lm_batch *b, start_group *g) {
    float rsums[2][BTF__LMR_NSUMS][W];
    b->k->start(b->n, b->ux, b->uy, b->uz, b->ys, (const float(*)[3][W])g->d, g->floor, rsums,
                b->lc);
    for (int q = 0; q < 2; q++)
        for (int l = 0; l < W; l++) {
            g->m[q][l] = 0.0;
            g->rho0[q][l] = 0.0;
            if (g->idx[l] >= 0)
                start_solve(b, (const float(*)[W])rsums[q], l, g->ymax[l], &g->m[q][l],
                            &g->rho0[q][l]);
            g->ne[q][l] = expf((float)g->m[q][l]);
        }
}

/* Each candidate's chi-square, summed over the channels, and its albedos. */
static inline void score_candidates(btf__lm_batch *b, const float *ych, start_group *g) {
    const int n = b->n, nc = b->nc;
    const size_t cs = (size_t)n * W;
    /* each channel's share of the sum's albedo, to take its residuals against */
    double share[3][W];
    for (int l = 0; l < W; l++)
        for (int c = 0; c < nc; c++)
            share[c][l] =
                nc == 1 ? 1.0 : (g->yy[l] > 0.0f ? sqrt((double)g->cyy[c][l] / g->yy[l]) : 0.0);
    memset(g->cand_chi2, 0, sizeof g->cand_chi2);
    /* the shared shape: the three channels' sums in one pass */
    float r0f3[3][2][W], csums3[3][2][3][W];
    if (nc == 3) {
        for (int c = 0; c < nc; c++)
            for (int q = 0; q < 2; q++)
                for (int l = 0; l < W; l++)
                    r0f3[c][q][l] = (float)(g->rho0[q][l] * share[c][l]);
        b->k->chi2x2x3(n, ych, b->lc, (const float(*)[W])g->ne, (const float(*)[2][W])r0f3, csums3);
    }
    for (int c = 0; c < nc; c++) {
        float r0f_1[2][W], csums_1[2][3][W];
        float(*r0f)[W] = nc == 3 ? r0f3[c] : r0f_1;
        float(*csums)[3][W] = nc == 3 ? csums3[c] : csums_1;
        if (nc == 1) {
            for (int q = 0; q < 2; q++)
                for (int l = 0; l < W; l++)
                    r0f[q][l] = (float)(g->rho0[q][l] * share[c][l]);
            b->k->chi2x2(n, ych + (size_t)c * cs, b->lc, (const float(*)[W])g->ne,
                         (const float(*)[W])r0f, csums);
        }
        for (int l = 0; l < W; l++) {
            if (g->idx[l] < 0)
                continue;
            const fit_state *f = &b->st[g->idx[l]];
            for (int q = 0; q < 2; q++) {
                int at_bound;
                double rho;
                g->cand_chi2[q][l] +=
                    abg_outcome(csums[q][0][l], csums[q][1][l], csums[q][2][l], (double)r0f[q][l],
                                f->rmax[c], f->yyc[c], &rho, &at_bound);
                g->cand_rho[q][c][l] = rho;
            }
        }
    }
}

/* Takes the better candidate of each lane and runs the pass that gives the
 * LM its first normal matrix. */
static inline void first_normal_matrix(btf__lm_batch *b, float *ych, start_group *g) {
    const int n = b->n, nc = b->nc;
    btf__lmb_lanes in;
    int pick[W];
    for (int l = 0; l < W; l++) {
        pick[l] = 0; /* an empty lane's direction is candidate 0's, (0, 0, 1) */
        if (g->idx[l] < 0) {
            clear_lane(&in, l);
            continue;
        }
        fit_state *f = &b->st[g->idx[l]];
        int q = g->has1[l] && g->cand_chi2[1][l] < g->cand_chi2[0][l];
        pick[l] = q ? -1 : 0;
        if (q)
            memcpy(f->d, f->td, sizeof f->d);
        f->m = g->m[q][l];
        for (int c = 0; c < nc; c++)
            f->rho[c] = g->cand_rho[q][c][l];
        set_lane(&in, l, f->d, f->m, f->rho);
        put_kd(&in, l, f->kd);
    }
    float sums[BTF__LMBD_NSUMS][W];
    if (nc == 1)
        b->k->eval(n, b->ux, b->uy, b->uz, ych, &in, b->lc, pick, sums);
    else if (b->diffuse)
        b->k->eval3d(n, b->ux, b->uy, b->uz, b->zb, ych, &in, b->lc, pick, sums);
    else
        b->k->eval3(n, b->ux, b->uy, b->uz, ych, &in, b->lc, pick, sums);
    for (int l = 0; l < W; l++) {
        if (g->idx[l] < 0)
            continue;
        fit_state *f = &b->st[g->idx[l]];
        double rho[3], kd[3] = {0, 0, 0};
        double chi2 = b->diffuse ? lane_outcome_diffuse(b, (const float(*)[W])sums, l, f->rho,
                                                        f->kd, f->rmax, f->yyc, HUGE_VAL, rho, kd,
                                                        f->chi2c, f->alpha, f->beta)
                                 : lane_outcome(b, (const float(*)[W])sums, l, f->rho, f->rmax,
                                                f->yyc, rho, f->chi2c, f->alpha, f->beta);
        memcpy(f->rho, rho, sizeof rho);
        memcpy(f->kd, kd, sizeof kd);
        f->chi2 = chi2;
        if (!(chi2 < HUGE_VAL)) {
            f->fallback = 1;
            continue;
        }
        btf__tangent_basis(f->d, f->e1, f->e2);
        f->chi2_start = f->chi2;
        memcpy(f->chi2c_start, f->chi2c, sizeof f->chi2c);
        f->lambda = b->s.lambda_start;
    }
}

/* The data-driven start of the fits [i0, i1) of a block into b->st (lafortune_fit.c's
 * start_lobe), W texels at a time: the brightest sample's direction and the
 * value-weighted mean of the three brightest, an exponent for each by the
 * log-linear fit, the one with the lower chi-square wins; then the pass that
 * gives the LM its first normal matrix. A shared fit starts from the sum of
 * its channels and compares the candidates by the chi-square summed over
 * them. Returns BTF_OK or BTF_ERROR_BAD_VALUE for a non-finite sample. */
static btf_result start_block(btf__lm_batch *b, const float *y, size_t stride, size_t i0, size_t i1,
                              btf_lafortune_fit *out, size_t out_off, size_t *n_live,
                              btf_error *err) {
    /* per channel, the lanes the LM and the candidates read: the start
     * signal itself for one channel */
    float *ych = b->nc == 1 ? b->ys : b->ys3;
    size_t live = 0;
    for (size_t g0 = i0; g0 < i1; g0 += W) {
        start_group g;
        g.g0 = g0;
        g.lanes = (int)(i1 - g0 < W ? i1 - g0 : W);
        gather_lanes(b, ych, y, stride, &g);
        scan_lanes(b, ych, &g);
        for (int l = 0; l < W; l++) {
            btf_result r = start_lane(b, y, stride, ych, &g, l, out, out_off, &live, err);
            if (r != BTF_OK)
                return r;
        }
        /* lanes that are not fitted here read zeros (their columns may hold
         * a texel's samples) */
        for (int l = 0; l < W; l++)
            if (g.idx[l] < 0)
                zero_lane(b, ych, l);
        solve_candidates(b, &g);
        score_candidates(b, ych, &g);
        first_normal_matrix(b, ych, &g);
    }
    *n_live = live;
    return BTF_OK;
}

static void load_lane(btf__lm_batch *b, int l, const float *yi) {
    const size_t cs = (size_t)b->n * W;
    for (int c = 0; c < b->nc; c++)
        for (int s = 0; s < b->n; s++)
            b->yl[(size_t)c * cs + (size_t)s * W + l] = yi[(size_t)c * b->n + s];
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
                        const float *yi = y + f->index * stride;
                        btf_result r =
                            b->nc == 1
                                ? btf_lafortune_fitter_fit(b->scalar, yi, &out[f->index], err)
                                : btf_lafortune_fitter_fit_rgb(b->scalar, yi, &out[3 * f->index],
                                                               err);
                        if (r != BTF_OK)
                            return r;
                        if (b->diffuse)
                            for (int c = 0; c < 3; c++) {
                                /* the scalar fit is the lobe alone: no diffuse term */
                                btf_lafortune_fit *o = &out[3 * f->index + (size_t)c];
                                o->lobes = 2;
                                memset(o->params + 5, 0, 5 * sizeof(float));
                                o->params[8] = 1.0f;
                                o->params[9] = (float)b->dexp;
                            }
                        continue;
                    }
                    if (f->chi2 <= f->exact) {
                        finish(b, f, BTF_LM_STOP_EXACT, out);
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
                    finish(b, f, stop[l], out);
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
                put_kd(&in, l, f->kd);
                active++;
            } else if (!idle[l]) {
                /* once: an idle lane's inputs stay as they are */
                idle[l] = 1;
                clear_lane(&in, l);
                for (int c = 0; c < b->nc; c++)
                    for (int s = 0; s < b->n; s++)
                        b->yl[((size_t)c * (size_t)b->n + (size_t)s) * W + l] = 0.0f;
            }
        }
        if (!active)
            break;
        float sums[BTF__LMBD_NSUMS][W];
        if (b->nc == 1)
            b->k->eval(b->n, b->ux, b->uy, b->uz, b->yl, &in, NULL, NULL, sums);
        else if (b->diffuse)
            b->k->eval3d(b->n, b->ux, b->uy, b->uz, b->zb, b->yl, &in, NULL, NULL, sums);
        else
            b->k->eval3(b->n, b->ux, b->uy, b->uz, b->yl, &in, NULL, NULL, sums);
        for (int l = 0; l < W; l++) {
            if (lane_fit[l] < 0)
                continue;
            fit_state *f = &b->st[lane_fit[l]];
            btf_lm_stop st = BTF_LM_STOP_MAX_ITER;
            if (judge_trial(b, f, (const float(*)[W])sums, l, &st)) {
                need[l] = 1;
                continue;
            }
            finish(b, f, st, out);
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
        const float *p = params + i * param_stride;
        b->k->model(b->n_pad, b->ux, b->uy, b->uz, p, b->scratch);
        if (b->diffuse)
            for (size_t s = 0; s < n; s++)
                b->scratch[s] += p[5] * b->zb[s];
        memcpy(out + i * out_stride, b->scratch, sizeof(float) * n);
    }
}

btf_result btf__lm_batch_start(btf__lm_batch *b, const float *y, size_t stride, size_t count,
                               float *params, btf_error *err) {
    if (!b || (!y && count) || (!params && count))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "batch start: NULL argument");
    if (b && b->nc != 1)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "batch start: a per-channel batch only");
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
            fit_state one = *f;
            one.index = 0;
            finish(b, &one, BTF_LM_STOP_NONE, &o);
            memcpy(params + f->index * BTF_LAFORTUNE_PARAMS, o.params,
                   sizeof(float) * BTF_LAFORTUNE_PARAMS);
        }
    }
    return BTF_OK;
}
