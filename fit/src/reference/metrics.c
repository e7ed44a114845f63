/* Error measures of a model against measured RGB samples beyond MAE and
 * PSNR: the colour score of btf_reference.h (btf_colour_score). */
#include "btf/btf_reference.h"
#include "reference/colour_internal.h"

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

/* Whether a lit sample is off colour, as btf_colour_score_add decides. */
static inline bool off_colour(const btf_colour_score *s, const btf__colour_cut *cut,
                              const float a[3], const float b[3]) {
    double aa = 0, bb = 0, ab = 0;
    for (int c = 0; c < 3; c++) {
        aa += (double)a[c] * a[c];
        bb += (double)b[c] * b[c];
        ab += (double)a[c] * b[c];
    }
    double p = aa * bb, q = ab * fabs(ab);
    /* zero, huge, tiny or non-finite vectors: the angle itself */
    if (isfinite(ab) && p > 1e-280 && p < 1e280) {
        if (q < cut->lo2 * p)
            return true;
        if (q > cut->hi2 * p)
            return false;
    }
    return btf_colour_angle_deg(a, b) > s->angle_deg;
}

void btf__colour_score_add_cut(btf_colour_score *s, const btf__colour_cut *cut,
                               const float measured[3], const float modelled[3]) {
    if (add_sample(s, measured, modelled) && off_colour(s, cut, measured, modelled))
        s->off_colour++;
}

void btf__colour_score_add_planes(btf_colour_score *s, const btf__colour_cut *cut,
                                  const float *const measured[3], const float *const modelled[3],
                                  size_t n) {
    for (size_t t = 0; t < n; t++) {
        const float m[3] = {measured[0][t], measured[1][t], measured[2][t]};
        const float y[3] = {modelled[0][t], modelled[1][t], modelled[2][t]};
        if (add_sample(s, m, y) && off_colour(s, cut, m, y))
            s->off_colour++;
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
