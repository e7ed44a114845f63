/* btfkit: small helpers libbtf_fit is built on and exports for the programs
 * around it (the `btf` tools, btf-demo, libbtf_vk, an engine's importer):
 * IEEE half floats, the sRGB transfer functions and crash-safe file output.
 * None keeps state; all are safe to call from any thread. */
#ifndef BTF_UTIL_H
#define BTF_UTIL_H

#include "btf_common.h"

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ---- IEEE 754 half floats (binary16), round to nearest even ---- */

uint16_t btf_float_to_half(float f);
float btf_half_to_float(uint16_t h);
/* dst[i] = btf_float_to_half(src[i]) for i < n, bit for bit for every value
 * but NaN (which stays a NaN, its payload may differ); F16C where the CPU has
 * it, chosen at run time. */
void btf_floats_to_halves(const float *src, uint16_t *dst, size_t n);
/* dst[i] = btf_half_to_float(src[i]) for i < n, bit for bit but for NaNs
 * (which stay NaNs); F16C where the CPU has it. */
void btf_halves_to_floats(const uint16_t *src, float *dst, size_t n);

/* ---- sRGB transfer functions (IEC 61966-2-1) on [0, 1]; values outside
 * are clamped ---- */

float btf_srgb_to_linear(float v);
float btf_linear_to_srgb(float v);

/* ---- crash-safe output ----
 * Create a unique temporary file next to `final_path` (its name is written
 * into tmp_path, capacity cap), write it, then commit it (rename over the
 * final path: a reader, or a process killed at any point, sees the old file
 * or the complete new one) or discard it (unlink). The temporary is named
 * "<final_path>.tmp.<pid>.<salt>" and gets the permissions a new file of
 * the user gets. */

/* Fails with BTF_ERROR_INVALID_ARGUMENT when the name does not fit in cap and
 * BTF_ERROR_IO when the folder does not take a new file (the message names
 * final_path and the system's reason). */
btf_result btf_temp_file_create(const char *final_path, char *tmp_path, size_t cap, btf_error *err);
/* Fails with BTF_ERROR_IO (and removes the temporary) when the rename fails. */
btf_result btf_temp_file_commit(const char *tmp_path, const char *final_path, btf_error *err);
void btf_temp_file_discard(const char *tmp_path);

#ifdef __cplusplus
}
#endif

#endif /* BTF_UTIL_H */
