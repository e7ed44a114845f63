/* btfkit: shared result codes, error messages and allocator hooks of libbtf_fit.
 *
 * Every fallible call returns a btf_result and, when the caller passes a
 * btf_error, writes a human-readable message into it that names the file or
 * argument and what is wrong. The library keeps no global state.
 */
#ifndef BTF_COMMON_H
#define BTF_COMMON_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define BTF_VERSION_MAJOR  0
#define BTF_VERSION_MINOR  4
#define BTF_VERSION_PATCH  0
#define BTF_VERSION_STRING "0.4.0"

typedef enum btf_result {
    BTF_OK = 0,
    BTF_ERROR_INVALID_ARGUMENT, /* a parameter of the call is out of its domain */
    BTF_ERROR_OUT_OF_MEMORY,    /* an allocation failed */
    BTF_ERROR_IO,               /* a file could not be opened, read or written */
    BTF_ERROR_FORMAT,           /* a file's content is malformed, truncated or unsupported */
    BTF_ERROR_NOT_FOUND,        /* a file the dataset or material names does not exist */
    BTF_ERROR_MISMATCH,         /* sizes, counts or samplings disagree */
    BTF_ERROR_BAD_VALUE,        /* NaN, Inf or negative values where none may be */
    BTF_ERROR_LIMIT,            /* a size overflows or exceeds the memory budget */
    BTF_ERROR_UNSUPPORTED,      /* a valid request this build cannot serve */
    BTF_ERROR_NUMERIC,          /* a computation could not produce a finite result */
    BTF_ERROR_CHECKSUM,         /* stored data does not match its checksum */
    BTF_ERROR_VERSION,          /* a file of a format version this build does not read */
    BTF_RESULT_COUNT
} btf_result;

/* A short static description of a result code ("file format error"). */
const char *btf_strerror(btf_result result);

/* Optional detailed message. Calls that fail fill `message` (always
 * NUL-terminated); calls that succeed leave it untouched. */
typedef struct btf_error {
    btf_result result;
    char message[1024];
} btf_error;

/* Fills `err` (when not NULL) with `result` and a printf-style message, and
 * returns `result`: how code built on libbtf_fit reports its own failures in
 * the btf_error its calls fill, e.g.
 * `return btf_error_set(err, BTF_ERROR_IO, "%s: cannot write", path);` */
btf_result btf_error_set(btf_error *err, btf_result result, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* Engine-supplied memory callbacks. A NULL btf_allocator pointer, or NULL
 * members, mean malloc/free. `alloc` must return memory aligned for any
 * scalar type (like malloc).
 *
 * One rule for every object of libbtf_fit: the allocator given at create (or
 * load, open, read) is copied into the object, which allocates and frees
 * through that copy; the caller's struct need not outlive the call, and every
 * free or destroy function takes only the object. `user` must stay valid as
 * long as the objects made with it. */
typedef struct btf_allocator {
    void *(*alloc)(void *user, size_t size);
    void (*free)(void *user, void *ptr);
    void *user;
} btf_allocator;

#ifdef __cplusplus
}
#endif

#endif /* BTF_COMMON_H */
