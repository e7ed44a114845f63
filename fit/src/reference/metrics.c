/* Error measures of a model against measured RGB samples beyond MAE and
 * PSNR: the colour score of btf_reference.h (btf_colour_score). */
#include "btf/btf_reference.h"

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

float btf_colour_score_add(btf_colour_score *s, const float measured[3], const float modelled[3]) {
    if (!s || !measured || !modelled)
        return -1.0f;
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
        return -1.0f;
    s->lit++;
    float angle = btf_colour_angle_deg(measured, modelled);
    if (angle > s->angle_deg)
        s->off_colour++;
    return angle;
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
