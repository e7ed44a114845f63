/* The per-image polynomial remap: from the Lafortune reconstruction Y and the
 * measured X of one image and channel, the mapping function on 256 levels of
 * Y (histogram matching or conditional mean), then a weighted least-squares
 * polynomial in s = (Y - lo) / (hi - lo), solved through the normal equations
 * in double in the Legendre basis and stored as plain monomials in s. */
#include "internal.h"
#include "model_internal.h"
#include "remap_internal.h"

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

/* The error of the fitted and of the identity remap in one pass, in blocks
 * of EB texels with one double accumulator per lane, which the compiler
 * turns into vector code (a single running sum is a chain of dependent
 * additions). The per-texel values are btf_remap_eval's float operations, so
 * the sums are those of the renderer's remap; the order is fixed, so they are
 * a function of the data alone. out: fit |e|, fit e^2, identity |e|,
 * identity e^2. */
#define EB 8
static void remap_errors(const float *model, size_t ms, const float *measured, size_t xs,
                         size_t count, const float *cf, const float *ci, int degree, float lo,
                         float hi, double out[4]) {
    double fae[EB] = {0}, fse[EB] = {0}, iae[EB] = {0}, ise[EB] = {0};
    const int ranged = hi > lo;
    const float span = hi - lo;
    size_t i = 0;
    for (; i + EB <= count; i += EB) {
        float s[EB], vf[EB], vi[EB];
        double x[EB];
        for (int k = 0; k < EB; k++) {
            float sk = ranged ? (model[(i + (size_t)k) * ms] - lo) / span : 0.0f;
            sk = sk > 0.0f ? sk : 0.0f;
            s[k] = sk > 1.0f ? 1.0f : sk;
            x[k] = (double)measured[(i + (size_t)k) * xs];
            vf[k] = cf[degree];
            vi[k] = ci[degree];
        }
        for (int j = degree - 1; j >= 0; j--)
            for (int k = 0; k < EB; k++) {
                vf[k] = vf[k] * s[k] + cf[j];
                vi[k] = vi[k] * s[k] + ci[j];
            }
        for (int k = 0; k < EB; k++) {
            double ef = (double)vf[k] - x[k], ei = (double)vi[k] - x[k];
            fae[k] += fabs(ef);
            fse[k] += ef * ef;
            iae[k] += fabs(ei);
            ise[k] += ei * ei;
        }
    }
    for (int k = 0; i < count; i++, k++) {
        float sk = ranged ? (model[i * ms] - lo) / span : 0.0f;
        sk = sk > 0.0f ? sk : 0.0f;
        sk = sk > 1.0f ? 1.0f : sk;
        float f = cf[degree], d = ci[degree];
        for (int j = degree - 1; j >= 0; j--) {
            f = f * sk + cf[j];
            d = d * sk + ci[j];
        }
        double x = (double)measured[i * xs];
        double ef = (double)f - x, ei = (double)d - x;
        fae[k] += fabs(ef);
        fse[k] += ef * ef;
        iae[k] += fabs(ei);
        ise[k] += ei * ei;
    }
    for (int q = 0; q < 4; q++)
        out[q] = 0.0;
    for (int k = 0; k < EB; k++) {
        out[0] += fae[k];
        out[1] += fse[k];
        out[2] += iae[k];
        out[3] += ise[k];
    }
}

/* Levels of Y (count, sum of s, sum of X) and, for the histogram mapping,
 * the histogram of X, in one pass. The level indices of a block are found
 * first in float, a loop the compiler vectorises; the table updates follow.
 * Neighbouring texels usually share a level, so two copies of the tables
 * (even and odd texels) keep consecutive updates of one slot from waiting on
 * each other; they are added in a fixed order afterwards. The sum of s is
 * kept as the sum of Y and converted per level. */
typedef struct ylevel {
    double cnt, ysum, xsum, pad;
} ylevel;

#define QB 256

static void level_pass(const float *model, size_t ms, const float *measured, size_t xs,
                       size_t count, float lo, float hi, float xlo, float xhi, int with_x,
                       double *cnt, double *ssum, double *xsum, double *xc, double *xm) {
    ylevel yl[2][L];
    double hc[2][L], hm[2][L];
    memset(yl, 0, sizeof yl);
    memset(hc, 0, sizeof hc);
    memset(hm, 0, sizeof hm);
    const float span = hi - lo, xspan = xhi - xlo;
    const float qs = span > 0.0f ? (float)(L - 1) / span : 0.0f;
    const float xqs = xspan > 0.0f ? (float)(L - 1) / xspan : 0.0f;
    for (size_t i0 = 0; i0 < count; i0 += QB) {
        const size_t n = count - i0 < QB ? count - i0 : QB;
        float yb[QB], xb[QB];
        int qy[QB], qx[QB];
        const float *yv = model + i0, *xv = measured + i0;
        if (ms != 1 || xs != 1) {
            for (size_t k = 0; k < n; k++) {
                yb[k] = model[(i0 + k) * ms];
                xb[k] = measured[(i0 + k) * xs];
            }
            yv = yb;
            xv = xb;
        }
        for (size_t k = 0; k < n; k++) {
            float q = (yv[k] - lo) * qs + 0.5f, b = (xv[k] - xlo) * xqs + 0.5f;
            q = q > 0.0f ? q : 0.0f;
            b = b > 0.0f ? b : 0.0f;
            q = q < (float)(L - 1) ? q : (float)(L - 1);
            b = b < (float)(L - 1) ? b : (float)(L - 1);
            qy[k] = (int)q;
            qx[k] = (int)b;
        }
        for (size_t k = 0; k < n; k++) {
            ylevel *e = &yl[k & 1][qy[k]];
            e->cnt += 1.0;
            e->ysum += (double)yv[k];
            e->xsum += (double)xv[k];
        }
        if (with_x)
            for (size_t k = 0; k < n; k++) {
                hc[k & 1][qx[k]] += 1.0;
                hm[k & 1][qx[k]] += (double)xv[k];
            }
    }
    const double inv = span > 0.0f ? 1.0 / ((double)hi - (double)lo) : 0.0;
    for (int q = 0; q < L; q++) {
        cnt[q] = yl[0][q].cnt + yl[1][q].cnt;
        ssum[q] = (yl[0][q].ysum + yl[1][q].ysum - cnt[q] * (double)lo) * inv;
        xsum[q] = yl[0][q].xsum + yl[1][q].xsum;
        xc[q] = hc[0][q] + hc[1][q];
        xm[q] = hm[0][q] + hm[1][q];
    }
}

/* Everything after the ranges: levels, mapping, polynomial, and the choice
 * between it and the identity. */
static void remap_core(const float *model, size_t ms, const float *measured, size_t xs,
                       size_t count, int degree, btf_mapping_kind mapping, float lo, float hi,
                       float xlo, float xhi, float *coeffs, float range[2],
                       btf_remap_report *report, double abs_sq[2]) {
    double cnt[L], ssum[L], xsum[L], xc[L], xm[L];
    level_pass(model, ms, measured, xs, count, lo, hi, xlo, xhi, mapping != BTF_MAPPING_MEAN, cnt,
               ssum, xsum, xc, xm);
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
    double e[4];
    remap_errors(model, ms, measured, xs, count, fit_ok ? fc : ident, ident, degree, lo, hi, e);
    const double sse_id = e[3], sse_fit = fit_ok ? e[1] : HUGE_VAL;
    int identity = !(sse_fit <= sse_id);
    memcpy(coeffs, identity ? ident : fc, sizeof(float) * (size_t)(degree + 1));
    range[0] = lo;
    range[1] = hi;
    if (abs_sq) {
        abs_sq[0] = identity ? e[2] : e[0];
        abs_sq[1] = identity ? e[3] : e[1];
    }
    if (report) {
        report->sse_identity = sse_id;
        report->sse_remap = identity ? sse_id : sse_fit;
        report->levels_used = npts;
        report->identity = identity;
    }
}

void btf__remap_fit_ranged(const float *model, const float *measured, size_t count, int degree,
                           btf_mapping_kind mapping, float lo, float hi, float xlo, float xhi,
                           float *coeffs, float range[2], btf_remap_report *report,
                           double abs_sq[2]) {
    remap_core(model, 1, measured, 1, count, degree, mapping, lo, hi, xlo, xhi, coeffs, range,
               report, abs_sq);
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

    remap_core(model, ms, measured, xs, count, degree, mapping, lo, hi, xlo, xhi, coeffs, range,
               report, NULL);
    return BTF_OK;
}
