/* Levenberg-Marquardt for the Lafortune lobes, in the style of Numerical
 * Recipes' mrqmin / mrqcof, written for this model:
 *  - the albedos are linear and eliminated (variable projection): the LM runs
 *    over 3 parameters per lobe, the tangent-plane offsets (a, b) of the lobe
 *    direction and ln n, with Kaufman's Jacobian -(I - P_A) D;
 *  - the direction is re-centred after every accepted step, so (a, b) are
 *    always 0 at the current point and the parameterisation has no pole;
 *  - alpha = J^T J and beta = J^T r are accumulated in double, the damped
 *    system alpha_kk (1 + lambda) is solved by a small dense Cholesky;
 *  - lambda x 0.1 on success, x 10 on failure; the state only ever moves to a
 *    strictly lower chi-square, so the result is never worse than the start.
 * The dense Cholesky solve is core/linalg.c, shared with the polynomial and
 * linear least squares. */
#include "core/internal.h"
#include "core/linalg.h"
#include "model/lm_tuning.h"
#include "model/model_internal.h"

#include <float.h>
#include <math.h>
#include <string.h>

#define MAX_NP (3 * BTF_MAX_LOBES)

/* The products of the columns g and dg, shared by the channels. */
typedef struct column_products {
    const double *dcol[MAX_NP];
    double DD[MAX_NP * MAX_NP], GD[BTF_MAX_LOBES][MAX_NP], GG[BTF_MAX_LOBES * BTF_MAX_LOBES];
} column_products;

static void column_products_compute(int n, int K, const btf__laf_eval *ev, column_products *p) {
    const int np = 3 * K;
    for (int k = 0; k < np; k++)
        p->dcol[k] = ev->dg + (size_t)k * n;
    for (int k = 0; k < np; k++)
        for (int l = 0; l <= k; l++) {
            double s = 0.0;
            for (int i = 0; i < n; i++)
                s += p->dcol[k][i] * p->dcol[l][i];
            p->DD[k * np + l] = p->DD[l * np + k] = s;
        }
    for (int a = 0; a < K; a++) {
        const double *ga = ev->g + (size_t)a * n;
        for (int b = 0; b <= a; b++) {
            const double *gb = ev->g + (size_t)b * n;
            double s = 0.0;
            for (int i = 0; i < n; i++)
                s += ga[i] * gb[i];
            p->GG[a * K + b] = p->GG[b * K + a] = s;
        }
        for (int k = 0; k < np; k++) {
            double s = 0.0;
            for (int i = 0; i < n; i++)
                s += ga[i] * p->dcol[k][i];
            p->GD[a][k] = s;
        }
    }
}

/* One channel's free lobes A (act, na), their Gram matrix G and the
 * scaled products A^T D. */
typedef struct channel_active {
    int act[BTF_MAX_LOBES], na;
    double G[BTF_MAX_LOBES * BTF_MAX_LOBES];
    double AD[BTF_MAX_LOBES][MAX_NP]; /* (A^T D)[a][k] */
} channel_active;

/* Subtracts (A^T D)^T G^-1 (A^T D) from alpha, column by column. */
static void subtract_projection(const channel_active *ca, int np, double *alpha) {
    const int na = ca->na;
    for (int k = 0; k < np; k++) {
        double Gc[BTF_MAX_LOBES * BTF_MAX_LOBES], z[BTF_MAX_LOBES];
        memcpy(Gc, ca->G, sizeof(double) * (size_t)(na * na));
        for (int a = 0; a < na; a++)
            z[a] = ca->AD[a][k];
        if (btf__chol_solve(Gc, z, na) != 0)
            continue;
        for (int l = 0; l <= k; l++) {
            double s = 0.0;
            for (int a = 0; a < na; a++)
                s += ca->AD[a][l] * z[a];
            alpha[k * np + l] -= s;
            if (l != k)
                alpha[l * np + k] -= s;
        }
    }
}

/* Golub-Pereyra's second term, A (A^T A)^-1 (dA_k^T r), which Kaufman
 * drops: it is orthogonal to the first, so it adds (dg_k . r)(dg_l . r)
 * (G^-1)_jl to alpha. It carries the curvature that the residual sees
 * through rho, and without it the steps zig-zag along the curved
 * valley of grazing, narrow lobes, where d and n trade against each
 * other. */
static void add_golub_pereyra(const channel_active *ca, int K, const double *tr, double *alpha) {
    const int np = 3 * K, na = ca->na;
    int pos[BTF_MAX_LOBES];
    for (int j = 0; j < K; j++)
        pos[j] = -1;
    for (int a = 0; a < na; a++)
        pos[ca->act[a]] = a;
    double Ginv[BTF_MAX_LOBES * BTF_MAX_LOBES];
    int inv_ok = 1;
    for (int a = 0; a < na && inv_ok; a++) {
        double Gc[BTF_MAX_LOBES * BTF_MAX_LOBES], e[BTF_MAX_LOBES] = {0};
        memcpy(Gc, ca->G, sizeof(double) * (size_t)(na * na));
        e[a] = 1.0;
        if (btf__chol_solve(Gc, e, na) != 0)
            inv_ok = 0;
        for (int b = 0; inv_ok && b < na; b++)
            Ginv[b * na + a] = e[b];
    }
    if (!inv_ok)
        return;
    for (int k = 0; k < np; k++) {
        int pk = pos[k / 3];
        if (pk < 0)
            continue;
        for (int l = 0; l < np; l++) {
            int pl = pos[l / 3];
            if (pl >= 0)
                alpha[k * np + l] += tr[k] * tr[l] * Ginv[pk * na + pl];
        }
    }
}

/* Adds channel c's D^T D and D^T r to alpha and beta; tr: the unscaled
 * dg . r, scale: the rho of each column's lobe. */
static void add_channel_gradient(const btf_lafortune_fitter *f, const btf__laf_state *st,
                                 const btf__laf_eval *ev, const column_products *p, int c,
                                 double *scale, double *tr, double *alpha, double *beta) {
    const int n = f->n, K = st->lobes, np = 3 * K;
    const double *y = f->y + (size_t)c * n;
    double *r = f->r;
    for (int i = 0; i < n; i++) {
        double model = 0.0;
        for (int j = 0; j < K; j++)
            model += st->rho[j][c] * ev->g[(size_t)j * n + i];
        r[i] = y[i] - model;
    }
    for (int k = 0; k < np; k++) {
        scale[k] = st->rho[k / 3][c];
        double b = 0.0;
        for (int i = 0; i < n; i++)
            b += p->dcol[k][i] * r[i];
        tr[k] = b;
        beta[k] += scale[k] * b;
        for (int l = 0; l <= k; l++) {
            double v = scale[k] * scale[l] * p->DD[k * np + l];
            alpha[k * np + l] += v;
            if (l != k)
                alpha[l * np + k] += v;
        }
    }
}

/* mrqcof, summed over the fitter's channels: per channel c, with D_k =
 * rho_jc dg_{j,q} over the lobes with rho_jc > 0 and A the columns g of the
 * lobes whose rho_jc is free (strictly between 0 and the bound; a rho at its
 * bound is a constant of the channel's model),
 *     alpha_c = D^T D - (A^T D)^T (A^T A)^-1 (A^T D) + the Golub-Pereyra term,
 *     beta_c = D^T r_c.
 * The residual is orthogonal to A at the solved rho, so beta is the exact
 * negative half-gradient of chi-square. */
static void mrqcof(const btf_lafortune_fitter *f, const btf__laf_state *st, const btf__laf_eval *ev,
                   double *alpha, double *beta) {
    const int K = st->lobes, np = 3 * K;
    column_products p;
    column_products_compute(f->n, K, ev, &p);
    memset(alpha, 0, sizeof(double) * (size_t)(np * np));
    memset(beta, 0, sizeof(double) * (size_t)np);
    for (int c = 0; c < f->nc; c++) {
        double scale[MAX_NP], tr[MAX_NP];
        add_channel_gradient(f, st, ev, &p, c, scale, tr, alpha, beta);
        channel_active ca;
        ca.na = 0;
        for (int j = 0; j < K; j++)
            if (st->rho[j][c] > 0.0 && st->rho[j][c] < f->rmax[c])
                ca.act[ca.na++] = j;
        if (ca.na == 0)
            continue;
        for (int a = 0; a < ca.na; a++) {
            for (int b = 0; b < ca.na; b++)
                ca.G[a * ca.na + b] = p.GG[ca.act[a] * K + ca.act[b]];
            for (int k = 0; k < np; k++)
                ca.AD[a][k] = scale[k] * p.GD[ca.act[a]][k];
        }
        subtract_projection(&ca, np, alpha);
        add_golub_pereyra(&ca, K, tr, alpha);
    }
}

/* Applies the step (a, b, dln n per lobe) to st into trial and returns the
 * largest effective change (radians of turn, change of ln n). */
static double apply_step(const btf_lafortune_fitter *f, const btf__laf_state *st,
                         const btf__laf_eval *ev, const double *delta, btf__laf_state *trial) {
    *trial = *st;
    double size = 0.0;
    for (int j = 0; j < st->lobes; j++) {
        double a = delta[3 * j], b = delta[3 * j + 1];
        double t = sqrt(a * a + b * b);
        if (t > MAX_TURN) {
            a *= MAX_TURN / t;
            b *= MAX_TURN / t;
        }
        double d[3], len2 = 0.0;
        for (int k = 0; k < 3; k++) {
            d[k] = st->d[j][k] + a * ev->e1[j][k] + b * ev->e2[j][k];
            len2 += d[k] * d[k];
        }
        double len = sqrt(len2);
        for (int k = 0; k < 3; k++)
            d[k] /= len;
        /* the lobe stays in the upper hemisphere (docs/model.md, "Bounded lobes") */
        if (btf__laf_upper(d))
            memcpy(trial->d[j], d, sizeof d);
        double turn = atan(t > MAX_TURN ? MAX_TURN : t);
        double m = st->m[j] + delta[3 * j + 2];
        if (m < f->m_lo)
            m = f->m_lo;
        if (m > f->m_hi)
            m = f->m_hi;
        if (!isfinite(m))
            m = st->m[j];
        trial->m[j] = m;
        double dm = fabs(m - st->m[j]);
        if (turn > size)
            size = turn;
        if (dm > size)
            size = dm;
    }
    return size;
}

/* Solves (alpha + lambda diag(alpha)) delta = beta with the frozen
 * parameters held at zero step. */
static int damped_solve(const double *alpha, const double *beta, int np, double lambda,
                        const int *frozen, double *delta) {
    double A[MAX_NP * MAX_NP];
    for (int k = 0; k < np; k++) {
        delta[k] = frozen[k] ? 0.0 : beta[k];
        for (int l = 0; l < np; l++)
            A[k * np + l] = (frozen[k] || frozen[l]) ? 0.0 : alpha[k * np + l];
        A[k * np + k] = frozen[k] ? 1.0 : alpha[k * np + k] * (1.0 + lambda);
    }
    return btf__chol_solve(A, delta, np) == 0;
}

void btf__laf_lm(btf_lafortune_fitter *f, btf__laf_state *st, int *iterations, btf_lm_stop *stop) {
    const btf_lm_settings *s = &f->s;
    const int np = 3 * st->lobes;
    const double exact = btf__laf_exact_chi2(f);
    double alpha[MAX_NP * MAX_NP], beta[MAX_NP];
    double lambda = s->lambda_start;
    int it = 0, small = 0;
    *stop = BTF_LM_STOP_MAX_ITER;
    if (st->chi2 <= exact) {
        *stop = BTF_LM_STOP_EXACT;
        *iterations = 0;
        return;
    }
    mrqcof(f, st, &f->ev[0], alpha, beta);
    while (it < s->max_iterations) {
        it++;
        double maxdiag = 0.0;
        for (int k = 0; k < np; k++)
            if (alpha[k * np + k] > maxdiag)
                maxdiag = alpha[k * np + k];
        if (!(maxdiag > 0.0) || !isfinite(maxdiag)) {
            /* no parameter moves chi-square: a stationary point */
            *stop = BTF_LM_STOP_CONVERGED;
            break;
        }
        int frozen[MAX_NP];
        for (int k = 0; k < np; k++)
            /* a parameter without influence (an unused lobe) */
            frozen[k] = alpha[k * np + k] <= 1e-13 * maxdiag;
        double delta[MAX_NP];
        int solved = damped_solve(alpha, beta, np, lambda, frozen, delta);
        /* An exponent at its bound that the step pushes further out is held
         * there and the rest re-solved: clamping it after the solve would
         * leave the other parameters with a step computed for a move of n
         * that cannot happen, and the fit crawls. Likewise a lobe on the
         * horizon that the step pushes below it: at z = 0 the tangent basis
         * has one horizontal and one vertical axis, and the vertical one is
         * held. */
        for (int pass = 0; solved && pass < 2 * st->lobes; pass++) {
            int changed = 0;
            for (int j = 0; j < st->lobes; j++) {
                int k = 3 * j + 2;
                if (!frozen[k] && ((st->m[j] <= f->m_lo && delta[k] < 0.0) ||
                                   (st->m[j] >= f->m_hi && delta[k] > 0.0))) {
                    frozen[k] = 1;
                    changed = 1;
                }
                if (st->d[j][2] <= 0.0) {
                    const double *e1 = f->ev[0].e1[j], *e2 = f->ev[0].e2[j];
                    int q = fabs(e1[2]) >= fabs(e2[2]) ? 0 : 1;
                    double ez = q == 0 ? e1[2] : e2[2];
                    if (!frozen[3 * j + q] && delta[3 * j + q] * ez < 0.0) {
                        frozen[3 * j + q] = 1;
                        changed = 1;
                    }
                }
            }
            if (!changed)
                break;
            solved = damped_solve(alpha, beta, np, lambda, frozen, delta);
        }
        double chi2_trial = HUGE_VAL, step = HUGE_VAL;
        btf__laf_state trial = *st;
        if (solved) {
            step = apply_step(f, st, &f->ev[0], delta, &trial);
            btf__laf_evaluate(f, &trial, &f->ev[1]);
            chi2_trial = trial.chi2;
        }
        if (chi2_trial < st->chi2) {
            double rel = (st->chi2 - chi2_trial) / st->chi2;
            *st = trial;
            btf__laf_eval tmp = f->ev[0];
            f->ev[0] = f->ev[1];
            f->ev[1] = tmp;
            lambda *= 0.1;
            if (lambda < LAMBDA_MIN)
                lambda = LAMBDA_MIN;
            if (st->chi2 <= exact) {
                *stop = BTF_LM_STOP_EXACT;
                break;
            }
            small = rel < s->ftol ? small + 1 : 0;
            /* Both small: converged. Negligible gains in a row with larger steps:
             * a flat valley (a lobe fitting noise, the active set of the
             * albedos switching) where further steps only wander. */
            if ((rel < s->ftol && step < s->xtol) || small >= SMALL_GAINS) {
                *stop = BTF_LM_STOP_CONVERGED;
                break;
            }
            mrqcof(f, st, &f->ev[0], alpha, beta);
        } else {
            /* a step that changes nothing measurable means we are there */
            if (solved && isfinite(chi2_trial) && (chi2_trial - st->chi2) <= s->ftol * st->chi2 &&
                step < s->xtol) {
                *stop = BTF_LM_STOP_CONVERGED;
                break;
            }
            lambda *= 10.0;
            if (lambda > s->lambda_max) {
                *stop = BTF_LM_STOP_LAMBDA;
                break;
            }
        }
    }
    *iterations = it;
}
