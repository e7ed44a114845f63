/* Error measures of a model against measured RGB samples beyond MAE and
 * PSNR: the colour score of btf_reference.h (btf_colour_score). */
#include "btf/btf_reference.h"
#include "reference/colour_internal.h"

#include <float.h>
#include <math.h>
#include <stdbool.h>
#include <string.h>

static float or_default(float v, float def) {
    return isfinite(v) && v > 0.0f ? v : def;
}

void btf_colour_score_init(btf_colour_score *s, float lit_luminance, float angle_deg,
                           float abs_error) {
    if (!s)
        return;
    memset(s, 0, sizeof *s);
    s->lit_luminance = or_default(lit_luminance, BTF_COLOUR_LIT_LUMINANCE);
    s->angle_deg = or_default(angle_deg, BTF_COLOUR_ANGLE_DEG);
    s->abs_error = or_default(abs_error, BTF_COLOUR_ABS_ERROR);
    if (s->angle_deg > 180.0f)
        s->angle_deg = 180.0f;
}

float btf_colour_luminance(const float rgb[3]) {
    return 0.2126f * rgb[0] + 0.7152f * rgb[1] + 0.0722f * rgb[2];
}

float btf_colour_angle_deg(const float a[3], const float b[3]) {
    double aa = 0, bb = 0, ab = 0;
    for (int c = 0; c < 3; c++) {
        aa += (double)a[c] * a[c];
        bb += (double)b[c] * b[c];
        ab += (double)a[c] * b[c];
    }
    if (!isfinite(aa) || !isfinite(bb) || !isfinite(ab))
        return 180.0f;
    if (!(aa > 0.0) || !(bb > 0.0))
        return 90.0f; /* no colour to compare with: as far as an orthogonal one */
    double cs = ab / sqrt(aa * bb);
    cs = cs > 1.0 ? 1.0 : cs < -1.0 ? -1.0 : cs;
    return (float)(acos(cs) * (180.0 / 3.14159265358979323846));
}

/* Everything btf_colour_score_add counts but the off-colour test; returns
 * whether the sample is lit (then counted as such). */
static inline bool add_sample(btf_colour_score *s, const float measured[3],
                              const float modelled[3]) {
    bool first = s->samples == 0;
    s->samples++;
    bool finite = isfinite(modelled[0]) && isfinite(modelled[1]) && isfinite(modelled[2]);
    if (!finite)
        s->non_finite++;
    for (int c = 0; c < 3; c++) {
        s->values++;
        double d = (double)modelled[c] - measured[c];
        if (!finite || !(fabs(d) <= s->abs_error))
            s->large_error++;
        if (isfinite(modelled[c]) && (first || modelled[c] > s->max_modelled))
            s->max_modelled = modelled[c];
        if (first || measured[c] > s->max_measured)
            s->max_measured = measured[c];
        first = false;
    }
    if (!(btf_colour_luminance(measured) > s->lit_luminance))
        return false;
    s->lit++;
    return true;
}

float btf_colour_score_add(btf_colour_score *s, const float measured[3], const float modelled[3]) {
    if (!s || !measured || !modelled)
        return -1.0f;
    if (!add_sample(s, measured, modelled))
        return -1.0f;
    float angle = btf_colour_angle_deg(measured, modelled);
    if (angle > s->angle_deg)
        s->off_colour++;
    return angle;
}

/* The angle is above angle_deg where the cosine is below cos(angle_deg)
 * (acos decreases). 1e-6 of cosine is at least 5.7e-5 degrees, far more than
 * the rounding of the angle to float (at most 7.7e-6 degrees below 180) or
 * the error of cos and acos, so outside [lo, hi] the cosine decides what the
 * angle would; inside, the angle is computed as btf_colour_angle_deg does.
 * The cosine is compared squared with its sign, c |c| (increasing), as
 * ab |ab| against lo |lo| aa bb: no square root, no division; the products'
 * rounding (1e-16 relative) is far inside the band. */
void btf__colour_cut_init(btf__colour_cut *cut, const btf_colour_score *s) {
    double c = cos((double)s->angle_deg * (3.14159265358979323846 / 180.0));
    cut->lo = c - 1e-6;
    cut->hi = c + 1e-6;
    cut->lo2 = cut->lo * fabs(cut->lo);
    cut->hi2 = cut->hi * fabs(cut->hi);
}

/* The cut's verdict on a sample: 1 off colour, 0 not, -1 open (the angle
 * decides). */
static inline int cut_verdict(const btf__colour_cut *cut, const float a[3], const float b[3]) {
    double aa = 0, bb = 0, ab = 0;
    for (int c = 0; c < 3; c++) {
        aa += (double)a[c] * a[c];
        bb += (double)b[c] * b[c];
        ab += (double)a[c] * b[c];
    }
    double p = aa * bb, q = ab * fabs(ab);
    /* zero, huge, tiny or non-finite vectors: open */
    if (!(isfinite(ab) && p > 1e-280 && p < 1e280))
        return -1;
    return q < cut->lo2 * p ? 1 : q > cut->hi2 * p ? 0 : -1;
}

/* Whether a lit sample is off colour, as btf_colour_score_add decides. */
static inline bool off_colour(const btf_colour_score *s, const btf__colour_cut *cut,
                              const float a[3], const float b[3]) {
    int v = cut_verdict(cut, a, b);
    return v >= 0 ? v == 1 : btf_colour_angle_deg(a, b) > s->angle_deg;
}

void btf__colour_score_add_cut(btf_colour_score *s, const btf__colour_cut *cut,
                               const float measured[3], const float modelled[3]) {
    if (add_sample(s, measured, modelled) && off_colour(s, cut, measured, modelled))
        s->off_colour++;
}

/* The counts of samples [t0, t1) of the planes (not the first ever, not the
 * maxima); returns how many lit samples the cut leaves undecided (counted
 * neither off nor on). */
static size_t add_counts_scalar(btf_colour_score *s, const btf__colour_cut *cut,
                                const float *const me[3], const float *const mo[3], size_t t0,
                                size_t t1) {
    const double ae = s->abs_error, lo2 = cut->lo2, hi2 = cut->hi2;
    const float lit_lum = s->lit_luminance;
    uint64_t large = 0, nonfin = 0, lit = 0, off = 0, open = 0;
    double max_y = s->max_modelled, max_m = s->max_measured;
    for (size_t t = t0; t < t1; t++) {
        const float m0 = me[0][t], m1 = me[1][t], m2 = me[2][t];
        const float y0 = mo[0][t], y1 = mo[1][t], y2 = mo[2][t];
        for (int c = 0; c < 3; c++) { /* in add_sample's order */
            if (isfinite(mo[c][t]) && mo[c][t] > max_y)
                max_y = mo[c][t];
            if (me[c][t] > max_m)
                max_m = me[c][t];
        }
        const int fin = isfinite(y0) & isfinite(y1) & isfinite(y2);
        const double d0 = (double)y0 - m0, d1 = (double)y1 - m1, d2 = (double)y2 - m2;
        const int big = !(fabs(d0) <= ae) + !(fabs(d1) <= ae) + !(fabs(d2) <= ae);
        large += (uint64_t)(fin ? big : 3);
        nonfin += (uint64_t)!fin;
        const int is_lit = 0.2126f * m0 + 0.7152f * m1 + 0.0722f * m2 > lit_lum;
        double aa = 0.0, bb = 0.0, ab = 0.0;
        aa += (double)m0 * m0;
        bb += (double)y0 * y0;
        ab += (double)m0 * y0;
        aa += (double)m1 * m1;
        bb += (double)y1 * y1;
        ab += (double)m1 * y1;
        aa += (double)m2 * m2;
        bb += (double)y2 * y2;
        ab += (double)m2 * y2;
        const double p = aa * bb, q = ab * fabs(ab);
        const int ok = isfinite(ab) & (p > 1e-280) & (p < 1e280);
        const int sure_off = ok & (q < lo2 * p), sure_on = ok & (q > hi2 * p);
        lit += (uint64_t)is_lit;
        off += (uint64_t)(is_lit & sure_off);
        open += (uint64_t)(is_lit & !sure_off & !sure_on);
    }
    s->samples += t1 - t0;
    s->values += 3 * (t1 - t0);
    s->large_error += large;
    s->non_finite += nonfin;
    s->lit += lit;
    s->off_colour += off;
    s->max_modelled = max_y;
    s->max_measured = max_m;
    return (size_t)open;
}

typedef float cs_v4f __attribute__((vector_size(16)));
typedef int cs_v4i __attribute__((vector_size(16)));
typedef double cs_v2d __attribute__((vector_size(16)));
typedef long long cs_v2l __attribute__((vector_size(16)));

static inline cs_v4f cs_load(const float *p) {
    cs_v4f v;
    memcpy(&v, p, sizeof v);
    return v;
}

/* lanes 2h and 2h + 1 of a, in double */
static inline cs_v2d cs_widen(cs_v4f a, int h) {
    return (cs_v2d){(double)a[2 * h], (double)a[2 * h + 1]};
}

static inline cs_v2l cs_widen_mask(cs_v4i a, int h) {
    return (cs_v2l){(long long)a[2 * h], (long long)a[2 * h + 1]};
}

static inline cs_v2d cs_abs(cs_v2d a) {
    const cs_v2l m = {0x7fffffffffffffffLL, 0x7fffffffffffffffLL};
    return (cs_v2d)((cs_v2l)a & m);
}

/* a where m, else b */
static inline cs_v4f cs_select(cs_v4i m, cs_v4f a, cs_v4f b) {
    return (cs_v4f)((m & (cs_v4i)a) | (~m & (cs_v4i)b));
}

/* *max after the values of planes p[0..2] at [t0, t1) in add_sample's
 * order, from the lanes' maxima: the same value; where that is a zero, the
 * sign of the first zero in that order (the one a strict > keeps). */
static void merge_max(double *max, cs_v4f lanes, const float *const p[3], size_t t0, size_t t1) {
    float best = lanes[0];
    for (int k = 1; k < 4; k++)
        best = lanes[k] > best ? lanes[k] : best;
    if (!((double)best > *max))
        return;
    *max = best;
    if (best != 0.0f)
        return;
    for (size_t t = t0; t < t1; t++)
        for (int c = 0; c < 3; c++)
            if (p[c][t] == 0.0f) {
                *max = p[c][t];
                return;
            }
}

/* add_counts_scalar four samples a step: the same operations on each lane
 * (SSE2 on x86-64), the flags as masks; the rest of the range by the scalar
 * code. */
static size_t add_counts(btf_colour_score *s, const btf__colour_cut *cut, const float *const me[3],
                         const float *const mo[3], size_t t0, size_t t1) {
    const double ae = s->abs_error;
    const float ll = s->lit_luminance;
    const cs_v2d vae = {ae, ae}, vlo2 = {cut->lo2, cut->lo2}, vhi2 = {cut->hi2, cut->hi2};
    const cs_v2d tiny = {1e-280, 1e-280}, huge = {1e280, 1e280}, dmax = {DBL_MAX, DBL_MAX};
    const cs_v4i expo = {0x7f800000, 0x7f800000, 0x7f800000, 0x7f800000};
    const cs_v4f w0 = {0.2126f, 0.2126f, 0.2126f, 0.2126f},
                 w1 = {0.7152f, 0.7152f, 0.7152f, 0.7152f};
    const cs_v4f w2 = {0.0722f, 0.0722f, 0.0722f, 0.0722f}, vll = {ll, ll, ll, ll};
    const cs_v2l three = {3, 3};
    cs_v4i nonfin = {0, 0, 0, 0}, lit = {0, 0, 0, 0};
    cs_v4f max_y = {-INFINITY, -INFINITY, -INFINITY, -INFINITY}, max_m = max_y;
    cs_v2l large = {0, 0}, off = {0, 0}, open = {0, 0};
    size_t t = t0;
    for (; t + 4 <= t1; t += 4) {
        cs_v4f m[3], y[3];
        for (int c = 0; c < 3; c++) {
            m[c] = cs_load(me[c] + t);
            y[c] = cs_load(mo[c] + t);
        }
        cs_v4i fin = {-1, -1, -1, -1};
        for (int c = 0; c < 3; c++) {
            const cs_v4i fc = ((cs_v4i)y[c] & expo) != expo;
            fin &= fc;
            max_y = cs_select(fc & (y[c] > max_y), y[c], max_y);
            max_m = cs_select(m[c] > max_m, m[c], max_m);
        }
        nonfin -= ~fin;
        const cs_v4i is_lit = w0 * m[0] + w1 * m[1] + w2 * m[2] > vll;
        lit -= is_lit;
        for (int h = 0; h < 2; h++) {
            cs_v2d md[3], yd[3];
            cs_v2l big = {0, 0};
            for (int c = 0; c < 3; c++) {
                md[c] = cs_widen(m[c], h);
                yd[c] = cs_widen(y[c], h);
                big -= ~(cs_abs(yd[c] - md[c]) <= vae);
            }
            const cs_v2l f = cs_widen_mask(fin, h);
            large += (big & f) | (three & ~f);
            cs_v2d aa = {0.0, 0.0}, bb = {0.0, 0.0}, ab = {0.0, 0.0};
            for (int c = 0; c < 3; c++) {
                aa += md[c] * md[c];
                bb += yd[c] * yd[c];
                ab += md[c] * yd[c];
            }
            const cs_v2d p = aa * bb, q = ab * cs_abs(ab);
            const cs_v2l ok = (cs_abs(ab) <= dmax) & (p > tiny) & (p < huge);
            const cs_v2l sure_off = ok & (q < vlo2 * p), sure_on = ok & (q > vhi2 * p);
            const cs_v2l l = cs_widen_mask(is_lit, h);
            off -= l & sure_off;
            open -= l & ~sure_off & ~sure_on;
        }
    }
    uint64_t n4 = (uint64_t)(t - t0);
    s->samples += n4;
    s->values += 3 * n4;
    s->large_error += (uint64_t)(large[0] + large[1]);
    s->non_finite += (uint64_t)(nonfin[0] + nonfin[1] + nonfin[2] + nonfin[3]);
    s->lit += (uint64_t)(lit[0] + lit[1] + lit[2] + lit[3]);
    s->off_colour += (uint64_t)(off[0] + off[1]);
    merge_max(&s->max_modelled, max_y, mo, t0, t);
    merge_max(&s->max_measured, max_m, me, t0, t);
    return (size_t)(open[0] + open[1]) + add_counts_scalar(s, cut, me, mo, t, t1);
}

#define PLANE_CHUNK 1024

void btf__colour_score_add_planes(btf_colour_score *s, const btf__colour_cut *cut,
                                  const float *const measured[3], const float *const modelled[3],
                                  size_t n) {
    size_t t = 0;
    if (n > 0 && s->samples == 0) { /* the first sample sets the maxima */
        const float m[3] = {measured[0][0], measured[1][0], measured[2][0]};
        const float y[3] = {modelled[0][0], modelled[1][0], modelled[2][0]};
        btf__colour_score_add_cut(s, cut, m, y);
        t = 1;
    }
    for (; t < n; t += PLANE_CHUNK) {
        size_t t1 = n - t < PLANE_CHUNK ? n : t + PLANE_CHUNK;
        size_t open = add_counts(s, cut, measured, modelled, t, t1);
        /* the samples the cut left open: the angle decides (rare) */
        for (size_t i = t; open > 0 && i < t1; i++) { /* open: whether to look */
            const float m[3] = {measured[0][i], measured[1][i], measured[2][i]};
            const float y[3] = {modelled[0][i], modelled[1][i], modelled[2][i]};
            if (!(btf_colour_luminance(m) > s->lit_luminance))
                continue;
            if (cut_verdict(cut, m, y) < 0 && btf_colour_angle_deg(m, y) > s->angle_deg)
                s->off_colour++;
        }
    }
}

void btf_colour_score_merge(btf_colour_score *into, const btf_colour_score *from) {
    if (!into || !from || from->samples == 0)
        return;
    if (into->samples == 0) {
        into->max_modelled = from->max_modelled;
        into->max_measured = from->max_measured;
    } else {
        if (from->max_modelled > into->max_modelled)
            into->max_modelled = from->max_modelled;
        if (from->max_measured > into->max_measured)
            into->max_measured = from->max_measured;
    }
    into->samples += from->samples;
    into->lit += from->lit;
    into->off_colour += from->off_colour;
    into->values += from->values;
    into->large_error += from->large_error;
    into->non_finite += from->non_finite;
}

double btf_colour_score_off_share(const btf_colour_score *s) {
    return s && s->lit ? (double)s->off_colour / (double)s->lit : 0.0;
}

double btf_colour_score_large_share(const btf_colour_score *s) {
    return s && s->values ? (double)s->large_error / (double)s->values : 0.0;
}
