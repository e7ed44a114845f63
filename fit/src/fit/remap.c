/* The per-image polynomial remap: from the Lafortune reconstruction Y and the
 * measured X of one image and channel, the mapping function on 256 levels of
 * Y (histogram matching or conditional mean), then a weighted least-squares
 * polynomial in s = (Y - lo) / (hi - lo), solved through the normal equations
 * in double in the Legendre basis and stored as plain monomials in s. */
#include "core/internal.h"
#include "core/linalg.h"
#include "model/model_internal.h"
#include "fit/remap_internal.h"

#include <math.h>
#include <stdint.h>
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

/* The error of the fitted and of the identity remap in one pass, eight
 * texels a step in vectors of four (GCC / Clang vector extensions: SSE2 on
 * x86-64, scalar code where the target has none), with one double
 * accumulator per lane: a single running sum would be a chain of dependent
 * additions, and the compiler's own vectorisation of the scalar loop spilled
 * its accumulators (measured: 48 -> 29 ms per 256 x 256 x 81 view).
 * The per-texel values are btf_remap_eval's float operations in its order,
 * so the sums are those of the renderer's remap; lane k adds texels k, k + 4,
 * k + 8, ... in order, so they are a function of the data alone. The
 * identity is id1 * s + id0 (its coefficients above the first are zero, and
 * Horner over zeros gives exactly this). out: fit |e|, fit e^2, identity
 * |e|, identity e^2. */
typedef float v4f __attribute__((vector_size(16)));
typedef double v2d __attribute__((vector_size(16)));
typedef int v4i __attribute__((vector_size(16)));
typedef long long v2l __attribute__((vector_size(16)));

static inline v4f v4f_load(const float *p) {
    v4f v;
    memcpy(&v, p, sizeof v);
    return v;
}

static inline v4f v4f_splat(float a) {
    return (v4f){a, a, a, a};
}

#if defined(__has_builtin)
#if __has_builtin(__builtin_shufflevector)
#define BTF_HAVE_SHUFFLEVECTOR 1
#endif
#endif

/* lanes 0, 1 and 2, 3 in double (cvtps2pd on x86-64) */
static inline v2d widen_lo(v4f a) {
#if defined(BTF_HAVE_SHUFFLEVECTOR)
    return __builtin_convertvector(__builtin_shufflevector(a, a, 0, 1), v2d);
#else
    return (v2d){(double)a[0], (double)a[1]};
#endif
}

static inline v2d widen_hi(v4f a) {
#if defined(BTF_HAVE_SHUFFLEVECTOR)
    return __builtin_convertvector(__builtin_shufflevector(a, a, 2, 3), v2d);
#else
    return (v2d){(double)a[2], (double)a[3]};
#endif
}

static inline v2d v2d_abs(v2d a) {
    const v2l mask = {0x7fffffffffffffffLL, 0x7fffffffffffffffLL};
    return (v2d)((v2l)a & mask);
}

/* a where m, else b */
static inline v4f v4f_select(v4i m, v4f a, v4f b) {
    return (v4f)((m & (v4i)a) | (~m & (v4i)b));
}

static void remap_errors(const float *model, size_t ms, const float *measured, size_t xs,
                         size_t count, const float *cf, int degree, float lo, float hi, float id0,
                         float id1, double out[4]) {
    const int ranged = hi > lo;
    const float span = ranged ? hi - lo : 1.0f;
    const v4f vlo = v4f_splat(lo), vspan = v4f_splat(span), zero = v4f_splat(0.0f);
    const v4f one = v4f_splat(1.0f), vid0 = v4f_splat(id0), vid1 = v4f_splat(id1);
    v4f vcf[BTF_REMAP_MAX_DEGREE + 1];
    for (int j = 0; j <= degree; j++)
        vcf[j] = v4f_splat(cf[j]);
    v2d fae[2] = {{0}}, fse[2] = {{0}}, iae[2] = {{0}}, ise[2] = {{0}};
    size_t i = 0;
    if (ms == 1 && xs == 1) {
        for (; i + 8 <= count; i += 8) {
            /* two vectors a step: independent chains through the polynomial */
            v4f s[2], vf[2], vi[2];
            for (int g = 0; g < 2; g++) {
                v4f sg = ranged ? (v4f_load(model + i + 4 * (size_t)g) - vlo) / vspan : zero;
                sg = v4f_select(sg > zero, sg, zero); /* also maps NaN to 0 */
                s[g] = v4f_select(sg > one, one, sg);
                vf[g] = vcf[degree];
                vi[g] = degree >= 1 ? vid1 * s[g] + vid0 : vid0;
            }
            for (int j = degree - 1; j >= 0; j--)
                for (int g = 0; g < 2; g++)
                    vf[g] = vf[g] * s[g] + vcf[j];
            for (int g = 0; g < 2; g++) {
                const v4f x = v4f_load(measured + i + 4 * (size_t)g);
                const v2d xd[2] = {widen_lo(x), widen_hi(x)};
                const v2d ef[2] = {widen_lo(vf[g]) - xd[0], widen_hi(vf[g]) - xd[1]};
                const v2d ei[2] = {widen_lo(vi[g]) - xd[0], widen_hi(vi[g]) - xd[1]};
                for (int h = 0; h < 2; h++) {
                    fae[h] += v2d_abs(ef[h]);
                    fse[h] += ef[h] * ef[h];
                    iae[h] += v2d_abs(ei[h]);
                    ise[h] += ei[h] * ei[h];
                }
            }
        }
    }
    double acc[4][4];
    for (int k = 0; k < 4; k++) {
        acc[0][k] = fae[k / 2][k % 2];
        acc[1][k] = fse[k / 2][k % 2];
        acc[2][k] = iae[k / 2][k % 2];
        acc[3][k] = ise[k / 2][k % 2];
    }
    /* the rest, and strided input, one texel at a time in the same lanes */
    for (int k = (int)(i % 4); i < count; i++, k = (k + 1) % 4) {
        float sk = ranged ? (model[i * ms] - lo) / span : 0.0f;
        sk = sk > 0.0f ? sk : 0.0f;
        sk = sk > 1.0f ? 1.0f : sk;
        float f = cf[degree];
        for (int j = degree - 1; j >= 0; j--)
            f = f * sk + cf[j];
        const float d = degree >= 1 ? id1 * sk + id0 : id0;
        double x = (double)measured[i * xs];
        double ef = (double)f - x, ei = (double)d - x;
        acc[0][k] += fabs(ef);
        acc[1][k] += ef * ef;
        acc[2][k] += fabs(ei);
        acc[3][k] += ei * ei;
    }
    for (int q = 0; q < 4; q++)
        out[q] = (acc[q][0] + acc[q][1]) + (acc[q][2] + acc[q][3]);
}

/* Levels of Y (count, sum of s and, for the mean mapping, sum of X) and, for
 * the histogram mapping, the histogram of X (count, sum of X), in one pass;
 * each mapping updates only the tables it reads. The level indices of a
 * block are found first in float, a loop the compiler vectorises; the table
 * updates follow. Neighbouring texels usually share a level, so two copies
 * of the tables (even and odd texels) keep consecutive updates of one slot
 * from waiting on each other; they are added in a fixed order afterwards.
 * Counts are integers: exact in any order, and one instruction to update.
 * The sum of s is kept as the sum of Y and converted per level. */
#define QB 256

static void level_pass(const float *model, size_t ms, const float *measured, size_t xs,
                       size_t count, float lo, float hi, float xlo, float xhi, int with_x,
                       double *cnt, double *ssum, double *xsum, double *xc, double *xm) {
    uint64_t yn[2][L], xn[2][L];
    double ys[2][L], xv_sum[2][L];
    memset(yn, 0, sizeof yn);
    memset(ys, 0, sizeof ys);
    memset(xv_sum, 0, sizeof xv_sum);
    if (with_x)
        memset(xn, 0, sizeof xn);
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
        if (with_x) {
            for (size_t k = 0; k < n; k++) {
                yn[k & 1][qy[k]]++;
                ys[k & 1][qy[k]] += (double)yv[k];
                xn[k & 1][qx[k]]++;
                xv_sum[k & 1][qx[k]] += (double)xv[k];
            }
        } else {
            for (size_t k = 0; k < n; k++) {
                yn[k & 1][qy[k]]++;
                ys[k & 1][qy[k]] += (double)yv[k];
                xv_sum[k & 1][qy[k]] += (double)xv[k];
            }
        }
    }
    const double inv = span > 0.0f ? 1.0 / ((double)hi - (double)lo) : 0.0;
    for (int q = 0; q < L; q++) {
        cnt[q] = (double)(yn[0][q] + yn[1][q]);
        ssum[q] = (ys[0][q] + ys[1][q] - cnt[q] * (double)lo) * inv;
        const double xsq = xv_sum[0][q] + xv_sum[1][q];
        xsum[q] = with_x ? 0.0 : xsq;
        xc[q] = with_x ? (double)(xn[0][q] + xn[1][q]) : 0.0;
        xm[q] = with_x ? xsq : 0.0;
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
    remap_errors(model, ms, measured, xs, count, fit_ok ? fc : ident, degree, lo, hi, ident[0],
                 ident[1], e);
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

void btf__remap_errors(const float *model, const float *measured, size_t count, const float *coeffs,
                       int degree, float lo, float hi, double abs_sq[2]) {
    double e[4];
    remap_errors(model, 1, measured, 1, count, coeffs, degree, lo, hi, lo, hi - lo, e);
    abs_sq[0] = e[0];
    abs_sq[1] = e[1];
}

void btf__remap_blend_sums(int n, const float *const *coeffs, const float *lo, const float *hi,
                           const float *weight, int degree, const float *model,
                           const float *measured, size_t count, size_t step, double sums[3]) {
    double aa = 0.0, ab = 0.0, bb = 0.0;
    for (size_t i = 0; i < count; i += step) {
        const float y = model[i];
        double ident = 0.0, dev = 0.0;
        for (int k = 0; k < n; k++) {
            float yc = lo[k];
            if (hi[k] > lo[k]) {
                yc = y > lo[k] ? y : lo[k]; /* also maps NaN to lo */
                yc = yc < hi[k] ? yc : hi[k];
            }
            const float r = btf_remap_eval(coeffs[k], degree, lo[k], hi[k], y);
            ident += (double)weight[k] * (double)yc;
            dev += (double)weight[k] * ((double)r - (double)yc);
        }
        const double a = (double)measured[i] - ident;
        aa += a * a;
        ab += a * dev;
        bb += dev * dev;
    }
    sums[0] += aa;
    sums[1] += ab;
    sums[2] += bb;
}
