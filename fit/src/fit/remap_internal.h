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

#endif
