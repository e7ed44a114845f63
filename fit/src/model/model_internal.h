/* Internal pieces of the Lafortune model shared by model/ (lafortune.c,
 * lafortune_lm.c, lafortune_fit.c) and fit/ (the batched fitter, fit_view.c).
 * Not installed. */
#ifndef BTF_MODEL_INTERNAL_H
#define BTF_MODEL_INTERNAL_H

#include "btf/btf_model.h"

#include <math.h>

/* Colour channels a fitter fits at once: 1 (per-channel lobes) or 3 (a
 * shared lobe shape). */
#define BTF__LAF_MAX_CH 3

/* The state of one texel's Lafortune fit: per lobe a unit direction in the
 * closed upper hemisphere (d[2] >= 0), the log of the exponent and, per
 * channel, the albedo eliminated by bounded linear least squares. */
typedef struct btf__laf_state {
    int lobes;
    double d[BTF_MAX_LOBES][3];
    double m[BTF_MAX_LOBES]; /* ln n */
    /* least squares for the current d, m within 0 <= rho <= the fitter's rmax */
    double rho[BTF_MAX_LOBES][BTF__LAF_MAX_CH];
    double chi2; /* summed over the channels */
} btf__laf_state;

/* Per-lobe sample values g and their derivatives along the lobe's tangent
 * basis (a, b) and ln n, for one state. */
typedef struct btf__laf_eval {
    double *g;  /* [lobe * n + i] */
    double *dg; /* [(lobe * 3 + q) * n + i], q = 0: a, 1: b, 2: ln n */
    double e1[BTF_MAX_LOBES][3], e2[BTF_MAX_LOBES][3];
} btf__laf_eval;

struct btf_lafortune_fitter {
    int n, lobes;
    int nc; /* channels fitted at once: 1, or 3 for the shared shape */
    btf_lm_settings s;
    double m_lo, m_hi;       /* ln n_min, ln n_max */
    btf_allocator allocator; /* copy of the create info's (zero: malloc) */
    double *ux, *uy, *uz;    /* n */
    double *tsum;            /* n, the start's sum over channels */
    double *y;               /* nc * n, the current target (channel c at y + c * n) */
    double *r;               /* nc * n, scratch */
    /* per channel, the bound of rho: rho_bound times the brightest sample */
    double rmax[BTF__LAF_MAX_CH];
    btf__laf_eval ev[2]; /* current and trial, swapped on acceptance */
    void *block;
};

/* Evaluates g (and dg) for st, then solves rho and chi2 into st. */
void btf__laf_evaluate(const btf_lafortune_fitter *f, btf__laf_state *st, btf__laf_eval *ev);

/* Moves a unit direction that left the upper hemisphere onto the horizon
 * (z = 0, renormalised); returns 0 when there is no horizontal direction to
 * move it to (d was the nadir). */
static inline int btf__laf_upper(double d[3]) {
    if (d[2] >= 0.0)
        return 1;
    double h = sqrt(d[0] * d[0] + d[1] * d[1]);
    if (!(h > 1e-12))
        return 0;
    d[0] /= h;
    d[1] /= h;
    d[2] = 0.0;
    return 1;
}

/* Runs the Levenberg-Marquardt on st (evaluated into f->ev[0] on entry);
 * st only ever moves to lower chi2. */
void btf__laf_lm(btf_lafortune_fitter *f, btf__laf_state *st, int *iterations, btf_lm_stop *stop);

/* chi2 below which the residual is at the float precision of the data. */
double btf__laf_exact_chi2(const btf_lafortune_fitter *f);

/* An orthonormal tangent basis (e1, e2) of the unit vector d, shared by the
 * scalar and the batched fitter so both step the lobe alike: the lobe moves
 * as normalize(d + a e1 + b e2), which has no pole, unlike (theta, phi).
 * Inline: the batched fitter runs it once per trial of every lane, and a call
 * kept the lanes' square roots and divisions from overlapping. */
static inline void btf__tangent_basis(const double d[3], double e1[3], double e2[3]) {
    double ax = fabs(d[0]), ay = fabs(d[1]), az = fabs(d[2]);
    double t[3] = {0, 0, 0};
    if (ax <= ay && ax <= az)
        t[0] = 1;
    else if (ay <= az)
        t[1] = 1;
    else
        t[2] = 1;
    /* e1 = normalize(t x d) */
    e1[0] = t[1] * d[2] - t[2] * d[1];
    e1[1] = t[2] * d[0] - t[0] * d[2];
    e1[2] = t[0] * d[1] - t[1] * d[0];
    double inv_len = 1.0 / sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]);
    for (int k = 0; k < 3; k++)
        e1[k] *= inv_len;
    e2[0] = d[1] * e1[2] - d[2] * e1[1];
    e2[1] = d[2] * e1[0] - d[0] * e1[2];
    e2[2] = d[0] * e1[1] - d[1] * e1[0];
}

#endif
