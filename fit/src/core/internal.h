/* Internal helpers shared by the modules of libbtf_fit. Not installed. */
#ifndef BTF_INTERNAL_H
#define BTF_INTERNAL_H

#include "btf/btf_common.h"
#include "btf/btf_util.h"

#include <stdbool.h>
#include <stddef.h>

#if defined(__GNUC__)
#define BTF_PRINTF(fmt, args) __attribute__((format(printf, fmt, args)))
#else
#define BTF_PRINTF(fmt, args)
#endif

/* btf_error_set (btf_common.h) under the library's internal name, so that
 * failures read `return btf__fail(err, BTF_ERROR_IO, "%s: ...", path);` */
#define btf__fail btf_error_set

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

/* Half floats, sRGB and crash-safe output are public: btf/btf_util.h. */

#endif /* BTF_INTERNAL_H */
