/* The Lafortune lobe model: evaluation, per-sample values and derivatives in
 * the fitted parameterisation and the linear albedo solve. The LM that steps
 * it is lafortune_lm.c, the per-texel fit around both lafortune_fit.c. */
#include "core/internal.h"
#include "core/linalg.h"
#include "model/lm_tuning.h"
#include "model/model_internal.h"

#include <float.h>
#include <math.h>
#include <string.h>

float btf_lafortune_eval(const float *params, int lobes, float ux, float uy, float uz) {
    float sum = 0.0f;
    for (int j = 0; j < lobes; j++) {
        const float *p = params + BTF_LAFORTUNE_PARAMS * j;
        float c = p[1] * ux + p[2] * uy + p[3] * uz;
        if (c > 0.0f)
            sum += p[0] * powf(c, p[4]);
    }
    return sum;
}

const char *btf_lm_stop_name(btf_lm_stop stop) {
    switch (stop) {
    case BTF_LM_STOP_NONE:
        return "none";
    case BTF_LM_STOP_TRIVIAL:
        return "trivial";
    case BTF_LM_STOP_EXACT:
        return "exact";
    case BTF_LM_STOP_CONVERGED:
        return "converged";
    case BTF_LM_STOP_LAMBDA:
        return "lambda";
    case BTF_LM_STOP_MAX_ITER:
        return "max-iter";
    case BTF_LM_STOP_COUNT:
        break;
    }
    return "unknown";
}

btf_lm_settings btf_lm_settings_resolve(const btf_lm_settings *in) {
    btf_lm_settings s = {0};
    if (in)
        s = *in;
    if (s.max_iterations <= 0)
        s.max_iterations = BTF_LM_DEFAULT_MAX_ITERATIONS;
    if (!(s.ftol > 0.0))
        s.ftol = BTF_LM_DEFAULT_FTOL;
    if (!(s.xtol > 0.0))
        s.xtol = BTF_LM_DEFAULT_XTOL;
    if (!(s.lambda_start > 0.0))
        s.lambda_start = BTF_LM_DEFAULT_LAMBDA_START;
    if (!(s.lambda_max > 0.0))
        s.lambda_max = BTF_LM_DEFAULT_LAMBDA_MAX;
    if (!(s.n_min > 0.0))
        s.n_min = BTF_LM_DEFAULT_N_MIN;
    if (!(s.n_max > 0.0))
        s.n_max = BTF_LM_DEFAULT_N_MAX;
    if (s.n_max < s.n_min)
        s.n_max = s.n_min;
    if (!(s.rho_bound > 0.0))
        s.rho_bound = BTF_LM_DEFAULT_RHO_BOUND;
    if (!(s.rho_max > 0.0))
        s.rho_max = HUGE_VAL;
    return s;
}

/* Bounded least squares for the albedos of one channel over the lobes'
 * columns g: min |y - sum_j rho_j g_j|^2 with 0 <= rho_j <= ub. G is the Gram
 * matrix of the columns, h their products with the channel's samples. The
 * problem is a convex box QP, so its minimum is the best of the KKT points:
 * every lobe at zero, free or at the bound (3^K small solves, K <= 4). */
static void solve_box(const double *G, const double *h, int K, double ub, double *rho) {
    if (K == 1) {
        double r = G[0] > DBL_MIN ? h[0] / G[0] : 0.0;
        if (!(r > 0.0) || !isfinite(r))
            r = 0.0;
        rho[0] = r > ub ? ub : r;
        return;
    }
    double best_obj = 0.0; /* objective -2 rho.h + rho.G.rho of rho = 0 */
    double best[BTF_MAX_LOBES] = {0};
    int combos = 1;
    for (int j = 0; j < K; j++)
        combos *= 3;
    for (int code = 1; code < combos; code++) {
        int st[BTF_MAX_LOBES], idx[BTF_MAX_LOBES], k = 0;
        double x[BTF_MAX_LOBES] = {0};
        for (int j = 0, c = code; j < K; j++, c /= 3) {
            st[j] = c % 3; /* 0: zero, 1: free, 2: at the bound */
            if (st[j] == 1)
                idx[k++] = j;
            else if (st[j] == 2)
                x[j] = ub;
        }
        if (k > 0) {
            double A[BTF_MAX_LOBES * BTF_MAX_LOBES], b[BTF_MAX_LOBES];
            for (int a = 0; a < k; a++) {
                b[a] = h[idx[a]];
                for (int j = 0; j < K; j++)
                    if (st[j] == 2)
                        b[a] -= G[idx[a] * K + j] * ub;
                for (int c = 0; c < k; c++)
                    A[a * k + c] = G[idx[a] * K + idx[c]];
            }
            if (btf__chol_solve(A, b, k) != 0)
                continue;
            int ok = 1;
            for (int a = 0; a < k; a++) {
                if (!(b[a] >= 0.0 && b[a] <= ub))
                    ok = 0;
                x[idx[a]] = b[a];
            }
            if (!ok)
                continue;
        }
        double obj = 0.0;
        for (int a = 0; a < K; a++) {
            obj -= 2.0 * x[a] * h[a];
            for (int c = 0; c < K; c++)
                obj += x[a] * G[a * K + c] * x[c];
        }
        if (obj < best_obj) {
            best_obj = obj;
            memcpy(best, x, sizeof best);
        }
    }
    for (int j = 0; j < K; j++)
        rho[j] = best[j];
}

/* The albedos of every channel for the lobes' columns g: one Gram matrix,
 * one bounded solve per channel. */
static void solve_rho(const btf_lafortune_fitter *f, btf__laf_state *st, const double *g) {
    const int n = f->n, K = st->lobes;
    double G[BTF_MAX_LOBES * BTF_MAX_LOBES];
    for (int j = 0; j < K; j++) {
        const double *gj = g + (size_t)j * n;
        for (int k = 0; k <= j; k++) {
            const double *gk = g + (size_t)k * n;
            double s = 0.0;
            for (int i = 0; i < n; i++)
                s += gj[i] * gk[i];
            G[j * K + k] = G[k * K + j] = s;
        }
    }
    for (int c = 0; c < f->nc; c++) {
        const double *y = f->y + (size_t)c * n;
        double h[BTF_MAX_LOBES], rho[BTF_MAX_LOBES];
        for (int j = 0; j < K; j++) {
            const double *gj = g + (size_t)j * n;
            double hy = 0.0;
            for (int i = 0; i < n; i++)
                hy += gj[i] * y[i];
            h[j] = hy;
        }
        solve_box(G, h, K, f->rmax[c], rho);
        for (int j = 0; j < K; j++)
            st->rho[j][c] = rho[j];
    }
}

void btf__laf_evaluate(const btf_lafortune_fitter *f, btf__laf_state *st, btf__laf_eval *ev) {
    const int n = f->n;
    for (int j = 0; j < st->lobes; j++) {
        const double *d = st->d[j];
        double *e1 = ev->e1[j], *e2 = ev->e2[j];
        btf__tangent_basis(d, e1, e2);
        const double nexp = exp(st->m[j]);
        double *g = ev->g + (size_t)j * n;
        double *da = ev->dg + (size_t)(j * 3 + 0) * n;
        double *db = ev->dg + (size_t)(j * 3 + 1) * n;
        double *dm = ev->dg + (size_t)(j * 3 + 2) * n;
        for (int i = 0; i < n; i++) {
            double c = d[0] * f->ux[i] + d[1] * f->uy[i] + d[2] * f->uz[i];
            if (c > 0.0) {
                /* c <= 1 for unit vectors, so the exponent is <= 0 and exp
                 * cannot overflow; tiny c underflows cleanly to 0. */
                double lc = log(c);
                double v = exp(nexp * lc);
                double cb = c > LAF_BASE_EPS ? c : LAF_BASE_EPS;
                double vn = v * nexp / cb;
                g[i] = v;
                da[i] = vn * (e1[0] * f->ux[i] + e1[1] * f->uy[i] + e1[2] * f->uz[i]);
                db[i] = vn * (e2[0] * f->ux[i] + e2[1] * f->uy[i] + e2[2] * f->uz[i]);
                dm[i] = v * lc * nexp;
            } else {
                g[i] = da[i] = db[i] = dm[i] = 0.0;
            }
        }
    }
    solve_rho(f, st, ev->g);
    double chi2 = 0.0;
    for (int c = 0; c < f->nc; c++) {
        const double *y = f->y + (size_t)c * n;
        for (int i = 0; i < n; i++) {
            double model = 0.0;
            for (int j = 0; j < st->lobes; j++)
                model += st->rho[j][c] * ev->g[(size_t)j * n + i];
            double r = y[i] - model;
            chi2 += r * r;
        }
    }
    st->chi2 = isfinite(chi2) ? chi2 : HUGE_VAL;
}

double btf__laf_exact_chi2(const btf_lafortune_fitter *f) {
    double yy = 0.0;
    for (int i = 0; i < f->nc * f->n; i++)
        yy += f->y[i] * f->y[i];
    /* float has a 2^-24 relative rounding: residuals below ~1e-7 of the data
     * are the data's own precision. */
    return 1e-14 * yy;
}
