/* btfkit: CPU reference evaluator of a fitted material, the function the
 * shader of libbtf_vk implements and is tested against.
 *
 * Directions are in the surface frame (z = normal, btf_sampling.h) and point
 * away from the surface, towards the camera (view) and the light.
 *
 * The value at texel t, colour channel c, for a view direction v and a light
 * direction l (both unit, above the horizon; otherwise the value is 0):
 *
 *   (i_j, wv_j) j=0..2 = view corners of v,  (k_m, wl_m) m=0..2 = light corners of l,
 *                        both read from the lookup tables (btf_interp_table_lookup:
 *                        nearest texel, sorted by weight, zero weight = no corner)
 *   Y_j     = base model of view i_j at the EXACT light direction l
 *             (Lafortune: sum of rho * max(d . l, 0)^n over lobes; PTM, HSH: their basis)
 *   M_j     = sum_m wl_m * R_{i_j,k_m,c}(Y_j)
 *             R = the polynomial remap of image (view i_j, light k_m) with its own
 *             range clamp (btf_material.h); the identity R(Y) = Y without a remap
 *   value   = sum_j wv_j * M_j
 *
 * The remap is blended by its OUTPUTS, not by interpolating coefficients:
 * each polynomial is only ever evaluated on the clamp of its own fitted range,
 * which is the rule that stops it exploding; interpolated coefficients would
 * need an interpolated range the polynomial was never fitted on. Every user
 * of interpolated lights (the shader, the held-out-light error of `btf eval`)
 * must blend the same way; btf_reference_eval_view is that step on its own.
 *
 * Near the horizon the weights sum to less than 1 (btf_interp.h), so values
 * fade to 0 at 90 degrees, for views and for lights.
 *
 * Options, matching the shader's specialisations:
 *   BTF_REFERENCE_NO_REMAP       R is the identity: M_j = (sum_m wl_m) * Y_j
 *   BTF_REFERENCE_NEAREST_VIEW   only the view corner of largest weight, with weight 1
 *   BTF_REFERENCE_NEAREST_LIGHT  only the light corner of largest weight, with weight 1
 *                                (one light image per view; the lobe still sees l)
 * The nearest options do not fade to the horizon: they show the nearest
 * measured image wherever the direction is above the horizon.
 *   BTF_REFERENCE_EXACT          exact barycentrics of the triangulations held by
 *                                the tables instead of the table texels. Not what
 *                                the shader does: for measuring what the tables
 *                                cost, and for reproducing the measured images at
 *                                measured directions (the tables are only exact at
 *                                texel centres).
 *   BTF_REFERENCE_WALK           corners from the triangle walk of the tables
 *                                (btf_interp_walk_lookup, float, as a shader that
 *                                uses the walk does it): exact barycentrics to
 *                                float rounding.
 *
 * Texel addressing: x, y are texel coordinates (x = u * width for texture
 * coordinate u); the texel used is (floor(x) mod width, floor(y) mod height):
 * nearest, wrapping, like texelFetch of ivec2(floor(uv * size)) with repeat. */
#ifndef BTF_REFERENCE_H
#define BTF_REFERENCE_H

#include "btf_common.h"
#include "btf_interp.h"
#include "btf_material.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum btf_reference_flags {
    BTF_REFERENCE_NO_REMAP = 1u << 0,
    BTF_REFERENCE_NEAREST_VIEW = 1u << 1,
    BTF_REFERENCE_NEAREST_LIGHT = 1u << 2,
    BTF_REFERENCE_EXACT = 1u << 3,
    BTF_REFERENCE_WALK = 1u << 4,
} btf_reference_flags;

/* Builds the view and light tables of a material (its directions and
 * allocator). size 0: BTF_INTERP_DEFAULT_TABLE. Free with btf_interp_tables_free. */
btf_result btf_reference_tables_create(const btf_material *material, int size,
                                       btf_interp_tables *out, btf_error *err);

/* The model at a measured pair: the base model of `view` at the exact
 * direction of `light`, then the remap of image (view, light). texel is
 * y * width + x. Returns 0 for arguments out of range or a view whose
 * parameters are not loaded. */
float btf_reference_eval_measured(const btf_material *material, int view, int light, int texel,
                                  int channel);

/* M_j of the comment above for one view: the base model of `view` at
 * light_dir (normalised here), remapped by the light corners given
 * (indices into the material's lights, -1 or weight 0: no corner) and
 * blended by their weights. Honours NO_REMAP and NEAREST_LIGHT. Returns 0 for
 * arguments out of range, an unloaded view or a light below the horizon. */
float btf_reference_eval_view(const btf_material *material, int view, int texel, int channel,
                              const float light_dir[3], const int light_index[3],
                              const float light_weight[3], unsigned flags);

/* The full value, RGB. tables must be made for this material's directions
 * (BTF_ERROR_MISMATCH otherwise). Fails with BTF_ERROR_INVALID_ARGUMENT for a
 * non-finite texel coordinate or direction, or when a view the directions
 * need is not loaded (naming it); rgb is zero on failure. */
btf_result btf_reference_eval(const btf_material *material, const btf_interp_tables *tables,
                              float x, float y, const float view_dir[3], const float light_dir[3],
                              unsigned flags, float rgb[3], btf_error *err);

/* The colour score: what MAE does not see. Per RGB sample (one texel under
 * one light), measured against modelled:
 *   - lit: the measured luminance (Rec. 709, linear: 0.2126 R + 0.7152 G +
 *     0.0722 B) is above lit_luminance;
 *   - off colour: a lit sample whose modelled RGB vector is more than
 *     angle_deg from the measured RGB vector (the angle between the two
 *     vectors: hue and saturation, not brightness; a zero modelled vector is
 *     90 degrees away, a non-finite one 180);
 *   - large error: a channel value whose absolute error exceeds abs_error
 *     (counted per channel value, like MAE);
 *   - the largest modelled and the largest measured channel value (a lobe
 *     with a hidden peak shows as a modelled maximum far above the measured).
 * The shares are off_colour / lit and large_error / values. */
#define BTF_COLOUR_LIT_LUMINANCE 0.05f
#define BTF_COLOUR_ANGLE_DEG     20.0f
#define BTF_COLOUR_ABS_ERROR     0.1f

typedef struct btf_colour_score {
    float lit_luminance, angle_deg, abs_error; /* the thresholds */
    uint64_t samples;                          /* RGB samples added */
    uint64_t lit;                              /* of them, lit */
    uint64_t off_colour;                       /* of the lit, off colour */
    uint64_t values;                           /* channel values added (3 a sample) */
    uint64_t large_error; /* of them, a large error (a non-finite model value counts) */
    uint64_t non_finite;  /* samples with a non-finite modelled value */
    double max_modelled;  /* largest finite modelled channel value (0 before any) */
    double max_measured;  /* largest measured channel value */
} btf_colour_score;

/* Empties a score and sets its thresholds; 0 (or any value that is not
 * finite and positive) takes the default (BTF_COLOUR_*). */
void btf_colour_score_init(btf_colour_score *score, float lit_luminance, float angle_deg,
                           float abs_error);

/* Adds one sample. Returns the colour angle in degrees for a lit sample, -1
 * for one that is not lit. */
float btf_colour_score_add(btf_colour_score *score, const float measured[3],
                           const float modelled[3]);

/* Adds `from` into `into` (same thresholds assumed). */
void btf_colour_score_merge(btf_colour_score *into, const btf_colour_score *from);

/* off_colour / lit and large_error / values; 0 when there is nothing to divide. */
double btf_colour_score_off_share(const btf_colour_score *score);
double btf_colour_score_large_share(const btf_colour_score *score);

/* The angle in degrees between two RGB vectors (0..180; 90 when either is
 * zero, 180 when either is not finite), and the Rec. 709 luminance. */
float btf_colour_angle_deg(const float a[3], const float b[3]);
float btf_colour_luminance(const float rgb[3]);

#ifdef __cplusplus
}
#endif

#endif /* BTF_REFERENCE_H */
