/* The linear baselines, fitted by linear least squares per texel and channel:
 * polynomial texture maps (Malzbender et al. 2001, biquadratic in the
 * projected light direction) and order-2 hemispherical harmonics (Gautron et
 * al. 2004). The pseudo-inverse of one light set is computed once and applied
 * to every texel. */
#include "core/internal.h"
#include "core/linalg.h"
#include "model/model_internal.h"

#include <math.h>
#include <string.h>

/* Added to the unit diagonal of the equilibrated normal matrix: invisible on
 * well-spread lights, it keeps duplicated or coplanar light sets solvable. */
#define LINEAR_RIDGE 1e-9

static void ptm_basis(double lu, double lv, double *b) {
    b[0] = lu * lu;
    b[1] = lv * lv;
    b[2] = lu * lv;
    b[3] = lu;
    b[4] = lv;
    b[5] = 1.0;
}

/* Hemispherical harmonics: the spherical harmonics of the shifted polar
 * angle cos(theta') = 2 cos(theta) - 1, without the Condon-Shortley phase,
 * order (l, m) = (0,0), (1,-1), (1,0), (1,1), (2,-2), (2,-1), (2,0), (2,1), (2,2). */
static void hsh_basis(double ux, double uy, double uz, double *b) {
    const double pi = 3.14159265358979323846;
    double ct = uz < 0.0 ? 0.0 : (uz > 1.0 ? 1.0 : uz);
    double x = 2.0 * ct - 1.0;
    double sx2 = 1.0 - x * x;
    double sx = sx2 > 0.0 ? sqrt(sx2) : 0.0;
    double st = sqrt(ux * ux + uy * uy);
    double cp = 1.0, sp = 0.0;
    if (st > 1e-12) {
        cp = ux / st;
        sp = uy / st;
    }
    double c2p = cp * cp - sp * sp, s2p = 2.0 * sp * cp;
    const double r2 = sqrt(2.0);
    const double k00 = sqrt(1.0 / (2.0 * pi));
    const double k10 = sqrt(3.0 / (2.0 * pi));
    const double k11 = sqrt(3.0 / (2.0 * pi) / 2.0);
    const double k20 = sqrt(5.0 / (2.0 * pi));
    const double k21 = sqrt(5.0 / (2.0 * pi) / 6.0);
    const double k22 = sqrt(5.0 / (2.0 * pi) / 24.0);
    double p11 = sx, p21 = 3.0 * x * sx, p22 = 3.0 * sx2;
    b[0] = k00;
    b[1] = r2 * k11 * p11 * sp;
    b[2] = k10 * x;
    b[3] = r2 * k11 * p11 * cp;
    b[4] = r2 * k22 * p22 * s2p;
    b[5] = r2 * k21 * p21 * sp;
    b[6] = k20 * 0.5 * (3.0 * x * x - 1.0);
    b[7] = r2 * k21 * p21 * cp;
    b[8] = r2 * k22 * p22 * c2p;
}

int btf_linear_basis(btf_model_kind model, float ux, float uy, float uz, double *out) {
    switch (model) {
    case BTF_MODEL_PTM:
        ptm_basis(ux, uy, out);
        return BTF_PTM_COEFFS;
    case BTF_MODEL_HSH:
        hsh_basis(ux, uy, uz, out);
        return BTF_HSH_COEFFS;
    default:
        return 0;
    }
}

float btf_ptm_eval(const float *a, float ux, float uy, float uz) {
    (void)uz;
    return a[0] * ux * ux + a[1] * uy * uy + a[2] * ux * uy + a[3] * ux + a[4] * uy + a[5];
}

float btf_hsh_eval(const float *h, float ux, float uy, float uz) {
    double b[BTF_HSH_COEFFS];
    hsh_basis(ux, uy, uz, b);
    double v = 0.0;
    for (int k = 0; k < BTF_HSH_COEFFS; k++)
        v += h[k] * b[k];
    return (float)v;
}

struct btf_linear_fitter {
    btf_model_kind model;
    int n, p;
    double *pinv;            /* p x n: (B^T B)^-1 B^T */
    btf_allocator allocator; /* copy of the caller's (zero: malloc) */
};

btf_result btf_linear_fitter_create(btf_model_kind model, const btf_direction *dirs, int n_dirs,
                                    const btf_allocator *allocator, btf_linear_fitter **out,
                                    btf_error *err) {
    if (!out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "linear fitter: NULL argument");
    *out = NULL;
    double probe[BTF_HSH_COEFFS];
    int p = btf_linear_basis(model, 0, 0, 1, probe);
    if (p == 0)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "linear fitter: model %d is not a linear model (ptm or hsh)", (int)model);
    if (!dirs || n_dirs < p)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "linear fitter: %d light directions for %d coefficients",
                         dirs ? n_dirs : 0, p);
    for (int i = 0; i < n_dirs; i++)
        if (!isfinite(dirs[i].x) || !isfinite(dirs[i].y) || !isfinite(dirs[i].z))
            return btf__fail(err, BTF_ERROR_BAD_VALUE,
                             "linear fitter: light direction %d is not finite", i);
    btf_linear_fitter *f = btf__calloc(allocator, 1, sizeof *f);
    double *B = btf__calloc(allocator, (size_t)n_dirs * (size_t)p, sizeof(double));
    double *pinv = btf__calloc(allocator, (size_t)n_dirs * (size_t)p, sizeof(double));
    if (!f || !B || !pinv) {
        btf__free(allocator, f);
        btf__free(allocator, B);
        btf__free(allocator, pinv);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "linear fitter: out of memory");
    }
    for (int i = 0; i < n_dirs; i++)
        btf_linear_basis(model, dirs[i].x, dirs[i].y, dirs[i].z, B + (size_t)i * p);
    double N[BTF_HSH_COEFFS * BTF_HSH_COEFFS] = {0}, scale[BTF_HSH_COEFFS];
    for (int i = 0; i < n_dirs; i++)
        for (int a = 0; a < p; a++)
            for (int b = 0; b < p; b++)
                N[a * p + b] += B[(size_t)i * p + a] * B[(size_t)i * p + b];
    for (int a = 0; a < p; a++)
        scale[a] = N[a * p + a] > 0.0 ? 1.0 / sqrt(N[a * p + a]) : 1.0;
    for (int a = 0; a < p; a++)
        for (int b = 0; b < p; b++)
            N[a * p + b] *= scale[a] * scale[b];
    for (int a = 0; a < p; a++)
        N[a * p + a] += LINEAR_RIDGE;
    /* pinv column i = scale .* (N^-1 (scale .* B_i)) */
    int ok = 1;
    for (int i = 0; i < n_dirs && ok; i++) {
        double A[BTF_HSH_COEFFS * BTF_HSH_COEFFS], x[BTF_HSH_COEFFS];
        memcpy(A, N, sizeof(double) * (size_t)(p * p));
        for (int a = 0; a < p; a++)
            x[a] = scale[a] * B[(size_t)i * p + a];
        if (btf__chol_solve(A, x, p) != 0)
            ok = 0;
        for (int a = 0; a < p; a++)
            pinv[(size_t)a * n_dirs + i] = scale[a] * x[a];
    }
    btf__free(allocator, B);
    if (!ok) {
        btf__free(allocator, pinv);
        btf__free(allocator, f);
        return btf__fail(err, BTF_ERROR_NUMERIC,
                         "linear fitter: the %d light directions do not determine the basis",
                         n_dirs);
    }
    f->model = model;
    f->n = n_dirs;
    f->p = p;
    f->pinv = pinv;
    f->allocator = btf__allocator_copy(allocator);
    *out = f;
    return BTF_OK;
}

void btf_linear_fitter_fit(const btf_linear_fitter *f, const float *y, float *coeffs) {
    for (int a = 0; a < f->p; a++) {
        const double *row = f->pinv + (size_t)a * f->n;
        double s = 0.0;
        for (int i = 0; i < f->n; i++)
            s += row[i] * y[i];
        float v = (float)s;
        coeffs[a] = isfinite(v) ? v : 0.0f;
    }
}

void btf_linear_fitter_destroy(btf_linear_fitter *f) {
    if (!f)
        return;
    btf_allocator a = f->allocator; /* outlives f */
    btf__free(&a, f->pinv);
    btf__free(&a, f);
}
