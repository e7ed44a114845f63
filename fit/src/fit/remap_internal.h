/* The remap of one image with its ranges already known (remap.c), for
 * btf_fit_view, which finds the ranges while it writes the image-major
 * copies and needs the error of the stored remap as well. Not installed. */
#ifndef BTF_REMAP_INTERNAL_H
#define BTF_REMAP_INTERNAL_H

#include "btf/btf_model.h"

/* As btf_remap_fit with unit strides, where lo / hi and xlo / xhi are the
 * minimum and maximum of model[] and measured[], all finite (the caller has
 * checked). abs_sq receives the sums over texels of |X - M(Y)| and
 * (X - M(Y))^2 in double for the coefficients stored. */
void btf__remap_fit_ranged(const float *model, const float *measured, size_t count, int degree,
                           btf_mapping_kind mapping, float lo, float hi, float xlo, float xhi,
                           float *coeffs, float range[2], btf_remap_report *report,
                           double abs_sq[2]);

/* The sums over texels of |X - M(Y)| and (X - M(Y))^2 for the remap
 * (coeffs, degree, lo, hi), in the order of btf__remap_fit_ranged's. */
void btf__remap_errors(const float *model, const float *measured, size_t count, const float *coeffs,
                       int degree, float lo, float hi, double abs_sq[2]);

/* The sums over texels i = 0, step, 2 step, ... of a * a, a * b and b * b,
 * added to sums[0..2], for the blend of n remaps M_k (coeffs[k], degree,
 * lo[k], hi[k]) with weights w_k, as the renderer blends the remaps of the
 * lights around a direction: a = X - sum_k w_k I_k(Y) and b = sum_k w_k
 * (M_k(Y) - I_k(Y)), where I_k is the identity of M_k's range (Y clamped to
 * [lo_k, hi_k], what btf_remap_eval computes for identity coefficients).
 * The remaps shrunk towards their identities by lambda, I + lambda (M - I),
 * then err by a - lambda b: the squared error is sums[0] - 2 lambda sums[1]
 * + lambda^2 sums[2]. */
void btf__remap_blend_sums(int n, const float *const *coeffs, const float *lo, const float *hi,
                           const float *weight, int degree, const float *model,
                           const float *measured, size_t count, size_t step, double sums[3]);

#endif
