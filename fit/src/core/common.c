/* Result strings, error formatting, allocation, size checks, temporary files,
 * half floats and sRGB: the small pieces every module of libbtf_fit uses. */
#define _POSIX_C_SOURCE 200809L
#include "core/internal.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <fcntl.h>
#include <time.h>
#include <unistd.h>

const char *btf_strerror(btf_result result) {
    switch (result) {
    case BTF_OK:
        return "success";
    case BTF_ERROR_INVALID_ARGUMENT:
        return "invalid argument";
    case BTF_ERROR_OUT_OF_MEMORY:
        return "out of memory";
    case BTF_ERROR_IO:
        return "input/output error";
    case BTF_ERROR_FORMAT:
        return "malformed or unsupported file";
    case BTF_ERROR_NOT_FOUND:
        return "file not found";
    case BTF_ERROR_MISMATCH:
        return "sizes or counts disagree";
    case BTF_ERROR_BAD_VALUE:
        return "NaN, infinite or negative value";
    case BTF_ERROR_LIMIT:
        return "size overflows or exceeds the memory budget";
    case BTF_ERROR_UNSUPPORTED:
        return "unsupported";
    case BTF_ERROR_NUMERIC:
        return "numerical failure";
    case BTF_ERROR_CHECKSUM:
        return "checksum mismatch";
    case BTF_ERROR_VERSION:
        return "unsupported format version";
    case BTF_RESULT_COUNT:
        break;
    }
    return "unknown error";
}

btf_result btf_error_set(btf_error *err, btf_result result, const char *fmt, ...) {
    if (err) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err->message, sizeof err->message, fmt, ap);
        va_end(ap);
        err->result = result;
    }
    return result;
}

void *btf__alloc(const btf_allocator *a, size_t size) {
    if (size == 0)
        size = 1;
    if (a && a->alloc)
        return a->alloc(a->user, size);
    return malloc(size);
}

void *btf__calloc(const btf_allocator *a, size_t count, size_t size) {
    size_t total;
    if (!btf__mul_size(count, size, &total))
        return NULL;
    void *p = btf__alloc(a, total);
    if (p)
        memset(p, 0, total);
    return p;
}

void btf__free(const btf_allocator *a, void *ptr) {
    if (!ptr)
        return;
    if (a && a->free)
        a->free(a->user, ptr);
    else
        free(ptr);
}

char *btf__strdup(const btf_allocator *a, const char *s) {
    size_t n = strlen(s) + 1;
    char *d = btf__alloc(a, n);
    if (d)
        memcpy(d, s, n);
    return d;
}

bool btf__mul_size(size_t a, size_t b, size_t *out) {
    if (a != 0 && b > SIZE_MAX / a)
        return false;
    *out = a * b;
    return true;
}

bool btf__mul3_size(size_t a, size_t b, size_t c, size_t *out) {
    size_t ab;
    return btf__mul_size(a, b, &ab) && btf__mul_size(ab, c, out);
}

btf_result btf_temp_file_create(const char *final_path, char *tmp_path, size_t cap,
                                btf_error *err) {
    /* O_EXCL on a name made unique by pid, clock and stack address, rather
     * than mkstemp: mkstemp creates files 0600, and the finished file should
     * get the permissions any new file of this user gets (0666 less umask). */
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    uintptr_t salt = (uintptr_t)&ts ^ (uintptr_t)ts.tv_nsec;
    for (int attempt = 0; attempt < 64; attempt++) {
        int n = snprintf(tmp_path, cap, "%s.tmp.%ld.%lx", final_path, (long)getpid(),
                         (unsigned long)(salt + (uintptr_t)attempt * 0x9e3779b9u));
        if (n < 0 || (size_t)n >= cap)
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: path too long", final_path);
        int fd = open(tmp_path, O_WRONLY | O_CREAT | O_EXCL, 0666);
        if (fd >= 0) {
            close(fd);
            return BTF_OK;
        }
        if (errno != EEXIST)
            break;
    }
    return btf__fail(err, BTF_ERROR_IO, "%s: cannot create a temporary file next to it: %s",
                     final_path, strerror(errno));
}

btf_result btf_temp_file_commit(const char *tmp_path, const char *final_path, btf_error *err) {
    /* rename() is atomic: a reader, or a process killed at any point, sees
     * either the old file or the complete new one. No fsync: it cost 4 ms a
     * file here (30 s for a 6561-image dataset) and only matters for power
     * loss, which is not a promise this library makes. */
    if (rename(tmp_path, final_path) != 0) {
        int e = errno;
        unlink(tmp_path);
        return btf__fail(err, BTF_ERROR_IO, "%s: cannot move the finished file into place: %s",
                         final_path, strerror(e));
    }
    return BTF_OK;
}

void btf_temp_file_discard(const char *tmp_path) {
    unlink(tmp_path);
}

uint16_t btf_float_to_half(float f) {
    uint32_t x;
    memcpy(&x, &f, 4);
    uint32_t sign = (x >> 16) & 0x8000u;
    uint32_t exp = (x >> 23) & 0xffu;
    uint32_t mant = x & 0x7fffffu;
    if (exp == 0xffu) /* Inf or NaN (keep NaN quiet) */
        return (uint16_t)(sign | 0x7c00u | (mant ? 0x200u : 0u));
    int e = (int)exp - 127 + 15;
    if (e >= 31)
        return (uint16_t)(sign | 0x7c00u);
    if (e <= 0) { /* subnormal half or zero */
        if (e < -10)
            return (uint16_t)sign;
        mant |= 0x800000u;
        uint32_t shift = (uint32_t)(14 - e);
        uint32_t half = mant >> shift;
        uint32_t rem = mant & ((1u << shift) - 1u);
        uint32_t mid = 1u << (shift - 1u);
        if (rem > mid || (rem == mid && (half & 1u)))
            half++;
        return (uint16_t)(sign | half);
    }
    uint32_t half = sign | ((uint32_t)e << 10) | (mant >> 13);
    uint32_t rem = mant & 0x1fffu;
    if (rem > 0x1000u || (rem == 0x1000u && (half & 1u)))
        half++; /* may carry into the exponent, which is the correct rounding */
    return (uint16_t)half;
}

static void floats_to_halves_portable(const float *src, uint16_t *dst, size_t n) {
    for (size_t i = 0; i < n; i++)
        dst[i] = btf_float_to_half(src[i]);
}

#if (defined(__x86_64__) || defined(__i386__)) && defined(__GNUC__)
#include <immintrin.h>
#define BTF_HAVE_F16C 1

/* vcvtps2ph with an immediate round-to-nearest-even ignores MXCSR, so the
 * bits are those of btf_float_to_half whatever the caller's FP mode (tested
 * over all floats but NaNs in tests/test_half.c). The material writer runs it
 * over every stored value: 0.04 ns a value here against 2.2 ns for the
 * portable loop (in cache). */
__attribute__((target("f16c"))) static void floats_to_halves_f16c(const float *src, uint16_t *dst,
                                                                  size_t n) {
    size_t i = 0;
    for (; i + 8 <= n; i += 8) {
        __m128i h = _mm256_cvtps_ph(_mm256_loadu_ps(src + i), _MM_FROUND_TO_NEAREST_INT);
        _mm_storeu_si128((__m128i *)(void *)(dst + i), h);
    }
    if (i < n) {
        /* The tail goes through a padded block rather than the portable
         * loop, so that every value takes the same instruction. */
        float in[8] = {0};
        uint16_t out[8];
        memcpy(in, src + i, (n - i) * sizeof *in);
        __m128i h = _mm256_cvtps_ph(_mm256_loadu_ps(in), _MM_FROUND_TO_NEAREST_INT);
        _mm_storeu_si128((__m128i *)(void *)out, h);
        memcpy(dst + i, out, (n - i) * sizeof *out);
    }
}

/* Every half is a float, so vcvtph2ps is exact (tested over all halves but
 * NaNs in tests/test_half.c). */
__attribute__((target("f16c"))) static void halves_to_floats_f16c(const uint16_t *src, float *dst,
                                                                  size_t n) {
    size_t i = 0;
    for (; i + 8 <= n; i += 8)
        _mm256_storeu_ps(
            dst + i, _mm256_cvtph_ps(_mm_loadu_si128((const __m128i *)(const void *)(src + i))));
    if (i < n) {
        uint16_t in[8] = {0};
        float out[8];
        memcpy(in, src + i, (n - i) * sizeof *in);
        _mm256_storeu_ps(out, _mm256_cvtph_ps(_mm_loadu_si128((const __m128i *)(void *)in)));
        memcpy(dst + i, out, (n - i) * sizeof *out);
    }
}
#endif

/* F16C and AVX from cpuid, and the OS saving the YMM state (xgetbv), without
 * which VEX-encoded instructions fault. Read with cpuid rather than
 * __builtin_cpu_supports("f16c"), which clang 14 (the fuzzing build) lacks. */
#ifdef BTF_HAVE_F16C
#include <cpuid.h>
static bool have_f16c_now(void) {
    unsigned eax, ebx, ecx, edx;
    if (!__get_cpuid(1, &eax, &ebx, &ecx, &edx))
        return false;
    const unsigned f16c = 1u << 29, avx = 1u << 28, osxsave = 1u << 27;
    if ((ecx & (f16c | avx | osxsave)) != (f16c | avx | osxsave))
        return false;
    unsigned xcr0_lo, xcr0_hi;
    __asm__("xgetbv" : "=a"(xcr0_lo), "=d"(xcr0_hi) : "c"(0));
    (void)xcr0_hi;
    return (xcr0_lo & 6u) == 6u; /* XMM and YMM state */
}
#define HAVE_F16C_NOW() have_f16c_now()
#endif

void btf_floats_to_halves(const float *src, uint16_t *dst, size_t n) {
#ifdef BTF_HAVE_F16C
    if (HAVE_F16C_NOW()) {
        floats_to_halves_f16c(src, dst, n);
        return;
    }
#endif
    floats_to_halves_portable(src, dst, n);
}

void btf_halves_to_floats(const uint16_t *src, float *dst, size_t n) {
#ifdef BTF_HAVE_F16C
    if (HAVE_F16C_NOW()) {
        halves_to_floats_f16c(src, dst, n);
        return;
    }
#endif
    for (size_t i = 0; i < n; i++)
        dst[i] = btf_half_to_float(src[i]);
}

float btf_half_to_float(uint16_t h) {
    uint32_t sign = (uint32_t)(h & 0x8000u) << 16;
    uint32_t exp = (h >> 10) & 0x1fu;
    uint32_t mant = h & 0x3ffu;
    uint32_t x;
    if (exp == 0) {
        if (mant == 0) {
            x = sign;
        } else { /* subnormal: normalise */
            int e = -1;
            do {
                e++;
                mant <<= 1;
            } while (!(mant & 0x400u));
            x = sign | ((uint32_t)(127 - 15 - e) << 23) | ((mant & 0x3ffu) << 13);
        }
    } else if (exp == 31) {
        x = sign | 0x7f800000u | (mant << 13);
    } else {
        x = sign | ((exp + 127 - 15) << 23) | (mant << 13);
    }
    float f;
    memcpy(&f, &x, 4);
    return f;
}

float btf_srgb_to_linear(float v) {
    if (!(v > 0.0f))
        return 0.0f;
    if (v >= 1.0f)
        return 1.0f;
    return v <= 0.04045f ? v / 12.92f : powf((v + 0.055f) / 1.055f, 2.4f);
}

float btf_linear_to_srgb(float v) {
    if (!(v > 0.0f))
        return 0.0f;
    if (v >= 1.0f)
        return 1.0f;
    return v <= 0.0031308f ? v * 12.92f : 1.055f * powf(v, 1.0f / 2.4f) - 0.055f;
}
