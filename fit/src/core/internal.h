/* Internal helpers shared by the modules of libbtf_fit. Not installed. */
#ifndef BTF_INTERNAL_H
#define BTF_INTERNAL_H

#include "btf/btf_common.h"

#include <stdbool.h>
#include <stddef.h>

#if defined(__GNUC__)
#define BTF_PRINTF(fmt, args) __attribute__((format(printf, fmt, args)))
#else
#define BTF_PRINTF(fmt, args)
#endif

/* Writes a formatted message into `err` (if not NULL) and returns `result`,
 * so that failures read `return btf__fail(err, BTF_ERROR_IO, "%s: ...", path);` */
btf_result btf__fail(btf_error *err, btf_result result, const char *fmt, ...) BTF_PRINTF(3, 4);

/* Allocation through the optional engine allocator. */
void *btf__alloc(const btf_allocator *a, size_t size);
void *btf__calloc(const btf_allocator *a, size_t count, size_t size); /* zeroed, overflow-checked */
void btf__free(const btf_allocator *a, void *ptr);
char *btf__strdup(const btf_allocator *a, const char *s);
/* The copy an object keeps of its create info's allocator (NULL: all zero,
 * which is malloc/free): every object allocates and frees through its own
 * copy, so the caller's struct need not outlive it. */
static inline btf_allocator btf__allocator_copy(const btf_allocator *a) {
    btf_allocator none = {0};
    return a ? *a : none;
}

/* Overflow-checked size arithmetic: false when the result does not fit. */
bool btf__mul_size(size_t a, size_t b, size_t *out);
bool btf__mul3_size(size_t a, size_t b, size_t c, size_t *out);

/* Crash-safe output: create a unique temporary next to `final_path`
 * (written into `tmp_path`, capacity `cap`), write it, then commit (rename
 * over the final path) or discard (unlink). A reader never sees a partial file. */
btf_result btf__temp_create(const char *final_path, char *tmp_path, size_t cap, btf_error *err);
btf_result btf__temp_commit(const char *tmp_path, const char *final_path, btf_error *err);
void btf__temp_discard(const char *tmp_path);

/* IEEE half <-> float, round to nearest even. */
uint16_t btf__float_to_half(float f);
float btf__half_to_float(uint16_t h);
/* dst[i] = btf__float_to_half(src[i]) for i < n, bit for bit for every value
 * but NaN (which stays a NaN, its payload may differ); F16C where the CPU has
 * it, chosen at run time. */
void btf__floats_to_halves(const float *src, uint16_t *dst, size_t n);
/* dst[i] = btf__half_to_float(src[i]) for i < n, bit for bit but for NaNs
 * (which stay NaNs); F16C where the CPU has it. */
void btf__halves_to_floats(const uint16_t *src, float *dst, size_t n);

/* sRGB transfer functions on [0,1] (values outside are clamped). */
float btf__srgb_to_linear(float v);
float btf__linear_to_srgb(float v);

#endif /* BTF_INTERNAL_H */
