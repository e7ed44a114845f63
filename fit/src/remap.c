/* The per-image polynomial remap: from the Lafortune reconstruction Y and the
 * measured X of one image and channel, the mapping function on 256 levels of
 * Y (histogram matching or conditional mean), then a weighted least-squares
 * polynomial in s = (Y - lo) / (hi - lo), solved through the normal equations
 * in double in the Legendre basis and stored as plain monomials in s. */
#include "internal.h"
#include "model_internal.h"

#include <math.h>
#include <string.h>

#define L BTF_REMAP_LEVELS

float btf_remap_eval(const float *coeffs, int degree, float lo, float hi, float y) {
    float s = 0.0f;
    if (hi > lo) {
        s = (y - lo) / (hi - lo);
        /* also maps NaN to 0 */
        if (!(s > 0.0f))
            s = 0.0f;
        if (s > 1.0f)
            s = 1.0f;
    }
    float v = coeffs[degree];
    for (int j = degree - 1; j >= 0; j--)
        v = v * s + coeffs[j];
    return v;
}

/* Monomial coefficients in s of the Legendre polynomials P_j(2s - 1),
 * j <= degree: mono[j][i] is the coefficient of s^i in P_j. */
static void legendre_monomials(int degree, double mono[][BTF_REMAP_MAX_DEGREE + 1]) {
    double t[BTF_REMAP_MAX_DEGREE + 1][BTF_REMAP_MAX_DEGREE + 1];
    memset(t, 0, sizeof t);
    t[0][0] = 1.0;
    if (degree >= 1)
        t[1][1] = 1.0;
    for (int j = 1; j < degree; j++)
        for (int i = 0; i <= j + 1; i++) {
            double v = -(double)j * t[j - 1][i];
            if (i > 0)
                v += (2.0 * j + 1.0) * t[j][i - 1];
            t[j + 1][i] = v / (j + 1.0);
        }
    /* t^k = (2s - 1)^k = sum_i C(k, i) 2^i (-1)^(k - i) s^i */
    double binom[BTF_REMAP_MAX_DEGREE + 1][BTF_REMAP_MAX_DEGREE + 1];
    memset(binom, 0, sizeof binom);
    for (int k = 0; k <= degree; k++) {
        binom[k][0] = 1.0;
        for (int i = 1; i <= k; i++)
            binom[k][i] = binom[k - 1][i - 1] + (i <= k - 1 ? binom[k - 1][i] : 0.0);
    }
    for (int j = 0; j <= degree; j++) {
        for (int i = 0; i <= degree; i++)
            mono[j][i] = 0.0;
        for (int k = 0; k <= j; k++) {
            if (t[j][k] == 0.0)
                continue;
            for (int i = 0; i <= k; i++) {
                double c = binom[k][i] * ldexp(1.0, i) * (((k - i) & 1) ? -1.0 : 1.0);
                mono[j][i] += t[j][k] * c;
            }
        }
    }
}

static void legendre_values(int degree, double s, double *p) {
    double t = 2.0 * s - 1.0;
    p[0] = 1.0;
    if (degree >= 1)
        p[1] = t;
    for (int j = 1; j < degree; j++)
        p[j + 1] = ((2.0 * j + 1.0) * t * p[j] - j * p[j - 1]) / (j + 1.0);
}

/* Weighted least squares of points (s_k, t_k, w_k) by a degree-D polynomial,
 * returned as monomial coefficients in s. Legendre columns on [0, 1] are close
 * to orthogonal for spread-out data, and the equilibration takes care of the
 * scale; where the system is still singular the degree is lowered. */
static int fit_poly(const double *s, const double *t, const double *w, int npts, int degree,
                    double *coeffs) {
    for (int D = degree; D >= 0; D--) {
        const int np = D + 1;
        double N[(BTF_REMAP_MAX_DEGREE + 1) * (BTF_REMAP_MAX_DEGREE + 1)] = {0};
        double rhs[BTF_REMAP_MAX_DEGREE + 1] = {0};
        for (int k = 0; k < npts; k++) {
            double p[BTF_REMAP_MAX_DEGREE + 1];
            legendre_values(D, s[k], p);
            for (int a = 0; a < np; a++) {
                rhs[a] += w[k] * t[k] * p[a];
                for (int b = 0; b <= a; b++)
                    N[a * np + b] += w[k] * p[a] * p[b];
            }
        }
        double scale[BTF_REMAP_MAX_DEGREE + 1];
        int ok = 1;
        for (int a = 0; a < np; a++) {
            if (!(N[a * np + a] > 0.0)) {
                ok = 0;
                break;
            }
            scale[a] = 1.0 / sqrt(N[a * np + a]);
        }
        if (!ok)
            continue;
        for (int a = 0; a < np; a++) {
            rhs[a] *= scale[a];
            for (int b = 0; b <= a; b++) {
                N[a * np + b] *= scale[a] * scale[b];
                N[b * np + a] = N[a * np + b];
            }
        }
        /* the equilibrated matrix has a unit diagonal; a pivot this small
         * means the levels cannot tell this degree's columns apart */
        double Nc[(BTF_REMAP_MAX_DEGREE + 1) * (BTF_REMAP_MAX_DEGREE + 1)];
        memcpy(Nc, N, sizeof Nc);
        if (btf__chol_solve(Nc, rhs, np) != 0)
            continue;
        double cond_probe = 1.0;
        for (int a = 0; a < np; a++)
            cond_probe = fmin(cond_probe, Nc[a * np + a]);
        if (cond_probe < 1e-7)
            continue;
        double mono[BTF_REMAP_MAX_DEGREE + 1][BTF_REMAP_MAX_DEGREE + 1];
        legendre_monomials(D, mono);
        for (int i = 0; i <= degree; i++)
            coeffs[i] = 0.0;
        for (int j = 0; j < np; j++) {
            double cj = rhs[j] * scale[j];
            for (int i = 0; i <= j; i++)
                coeffs[i] += cj * mono[j][i];
        }
        for (int i = 0; i <= degree; i++)
            if (!isfinite(coeffs[i]) || fabs(coeffs[i]) > 3.0e38)
                return -1;
        return D;
    }
    return -1;
}

/* Four partial sums: one running sum is a chain of dependent additions that
 * the division in the evaluation cannot hide. The order is fixed, so the
 * result is still a function of the data alone. */
static double remap_sse(const float *model, size_t ms, const float *measured, size_t xs,
                        size_t count, const float *coeffs, int degree, float lo, float hi) {
    double part[4] = {0.0, 0.0, 0.0, 0.0};
    for (size_t i = 0; i < count; i++) {
        double r = (double)measured[i * xs] -
                   (double)btf_remap_eval(coeffs, degree, lo, hi, model[i * ms]);
        part[i & 3] += r * r;
    }
    return (part[0] + part[1]) + (part[2] + part[3]);
}

btf_result btf_remap_fit(const float *model, size_t model_stride, const float *measured,
                         size_t measured_stride, size_t count, int degree, btf_mapping_kind mapping,
                         float *coeffs, float range[2], btf_remap_report *report, btf_error *err) {
    if (!model || !measured || !coeffs || !range || count == 0)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "remap: no data");
    if (degree < 0 || degree > BTF_REMAP_MAX_DEGREE)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "remap: degree %d, must be 0..%d", degree,
                         BTF_REMAP_MAX_DEGREE);
    if (mapping != BTF_MAPPING_HISTOGRAM && mapping != BTF_MAPPING_MEAN)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "remap: unknown mapping %d",
                         (int)mapping);
    const size_t ms = model_stride ? model_stride : 1;
    const size_t xs = measured_stride ? measured_stride : 1;
    float lo = model[0], hi = model[0], xlo = measured[0], xhi = measured[0];
    for (size_t i = 0; i < count; i++) {
        float y = model[i * ms], x = measured[i * xs];
        if (!isfinite(y))
            return btf__fail(err, BTF_ERROR_BAD_VALUE, "remap: model value of texel %zu is %s", i,
                             isnan(y) ? "NaN" : "infinite");
        if (!isfinite(x))
            return btf__fail(err, BTF_ERROR_BAD_VALUE, "remap: measured value of texel %zu is %s",
                             i, isnan(x) ? "NaN" : "infinite");
        /* plain comparisons: both are finite here, and fminf / fmaxf are
         * library calls under strict C that cost more than the rest of the
         * loop (measured: 40% of a 256 x 256 image's remap) */
        lo = y < lo ? y : lo;
        hi = y > hi ? y : hi;
        xlo = x < xlo ? x : xlo;
        xhi = x > xhi ? x : xhi;
    }

    /* levels of Y: count, sum of s, sum of X */
    double cnt[L] = {0}, ssum[L] = {0}, xsum[L] = {0};
    const double span = (double)hi - (double)lo;
    for (size_t i = 0; i < count; i++) {
        double s = span > 0.0 ? ((double)model[i * ms] - lo) / span : 0.0;
        int q = (int)(s * (L - 1) + 0.5);
        q = q < 0 ? 0 : (q > L - 1 ? L - 1 : q);
        cnt[q] += 1.0;
        ssum[q] += s;
        xsum[q] += measured[i * xs];
    }
    double ps[L], pt[L], pw[L];
    int npts = 0;
    if (mapping == BTF_MAPPING_MEAN) {
        for (int q = 0; q < L; q++)
            if (cnt[q] > 0.0) {
                ps[npts] = ssum[q] / cnt[q];
                pt[npts] = xsum[q] / cnt[q];
                pw[npts] = cnt[q];
                npts++;
            }
    } else {
        /* histogram of X on 256 levels of its own range; each Y level takes
         * the mean of the X values of the same ranks (the overlap of the two
         * cumulative histograms), the CDF-to-CDF matching of the paper */
        double xc[L] = {0}, xm[L] = {0};
        const double xspan = (double)xhi - (double)xlo;
        for (size_t i = 0; i < count; i++) {
            double x = measured[i * xs];
            double u = xspan > 0.0 ? (x - xlo) / xspan : 0.0;
            int q = (int)(u * (L - 1) + 0.5);
            q = q < 0 ? 0 : (q > L - 1 ? L - 1 : q);
            xc[q] += 1.0;
            xm[q] += x;
        }
        for (int q = 0; q < L; q++)
            if (xc[q] > 0.0)
                xm[q] /= xc[q];
        int b = 0;
        double b_lo = 0.0; /* ranks before X bin b */
        double a_lo = 0.0; /* ranks before Y level q */
        for (int q = 0; q < L; q++) {
            if (cnt[q] <= 0.0)
                continue;
            double a_hi = a_lo + cnt[q], acc = 0.0;
            while (b < L) {
                double b_hi = b_lo + xc[b];
                double ov = fmin(a_hi, b_hi) - fmax(a_lo, b_lo);
                if (ov > 0.0)
                    acc += ov * xm[b];
                if (b_hi > a_hi)
                    break; /* bin b continues into the next Y level */
                b_lo = b_hi;
                b++;
            }
            ps[npts] = ssum[q] / cnt[q];
            pt[npts] = acc / cnt[q];
            pw[npts] = cnt[q];
            npts++;
            a_lo = a_hi;
        }
    }

    float ident[BTF_REMAP_MAX_DEGREE + 1] = {0};
    ident[0] = lo;
    if (degree >= 1)
        ident[1] = hi - lo;
    double c[BTF_REMAP_MAX_DEGREE + 1];
    int used = fit_poly(ps, pt, pw, npts, degree, c);
    float fc[BTF_REMAP_MAX_DEGREE + 1] = {0};
    int fit_ok = used >= 0;
    for (int j = 0; fit_ok && j <= degree; j++) {
        fc[j] = (float)c[j];
        if (!isfinite(fc[j]))
            fit_ok = 0;
    }
    double sse_id = remap_sse(model, ms, measured, xs, count, ident, degree, lo, hi);
    double sse_fit =
        fit_ok ? remap_sse(model, ms, measured, xs, count, fc, degree, lo, hi) : HUGE_VAL;
    int identity = !(sse_fit <= sse_id);
    memcpy(coeffs, identity ? ident : fc, sizeof(float) * (size_t)(degree + 1));
    range[0] = lo;
    range[1] = hi;
    if (report) {
        report->sse_identity = sse_id;
        report->sse_remap = identity ? sse_id : sse_fit;
        report->levels_used = npts;
        report->identity = identity;
    }
    return BTF_OK;
}
