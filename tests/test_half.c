/* btf_floats_to_halves and btf_halves_to_floats (F16C where the CPU has
 * it) against the portable btf_float_to_half and btf_half_to_float: the
 * material file's bytes and checksums depend on the two agreeing bit for
 * bit. All 2^32 floats take about 9 s here, too long for the suite, so the
 * test takes every float whose exponent lies where half rounding has edges
 * (half subnormals, the normal boundary, overflow), and elsewhere every
 * pattern of the bits that rounding looks at. */
#include "core/internal.h"
#include "test_util.h"

#include <fenv.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#define BLOCK 65536

typedef struct half_check {
    float src[BLOCK];
    uint16_t got[BLOCK];
    size_t n;
    uint64_t checked;
} half_check;

static bool is_nan_bits(uint32_t u) {
    return (u & 0x7f800000u) == 0x7f800000u && (u & 0x7fffffu) != 0;
}

static void check_flush(half_check *c) {
    btf_floats_to_halves(c->src, c->got, c->n);
    for (size_t i = 0; i < c->n; i++) {
        uint16_t want = btf_float_to_half(c->src[i]);
        if (c->got[i] != want) {
            uint32_t u;
            memcpy(&u, &c->src[i], 4);
            fail_msg("float 0x%08x (%g): bulk 0x%04x, btf_float_to_half 0x%04x", (unsigned)u,
                     (double)c->src[i], (unsigned)c->got[i], (unsigned)want);
        }
    }
    c->checked += c->n;
    c->n = 0;
}

static void check_add(half_check *c, uint32_t u) {
    if (is_nan_bits(u))
        return;
    memcpy(&c->src[c->n++], &u, 4);
    if (c->n == BLOCK)
        check_flush(c);
}

/* Float biased exponents whose every mantissa is checked: 101..113 cover
 * underflow to zero (below 2^-25), every half subnormal and the first half
 * normal; 141..143 cover 65504, the ties above it and overflow to infinity. */
static bool exhaustive_exponent(uint32_t e) {
    return (e >= 101 && e <= 113) || (e >= 141 && e <= 143);
}

static void check_floats(half_check *c) {
    c->n = 0;
    c->checked = 0;
    for (uint32_t sign = 0; sign < 2; sign++)
        for (uint32_t e = 0; e < 256; e++) {
            uint32_t base = sign << 31 | e << 23;
            /* Positive only: the sign bit is copied through by both, and
             * the negative side still gets the sampled patterns below. */
            if (sign == 0 && exhaustive_exponent(e)) {
                for (uint32_t m = 0; m < (1u << 23); m++)
                    check_add(c, base | m);
                continue;
            }
            /* Normal halves drop 13 mantissa bits and look at the kept
             * lowest one: all 2^14 low patterns under a few high ones. */
            static const uint32_t high[] = {0x000u, 0x155u, 0x1ffu};
            for (size_t h = 0; h < sizeof high / sizeof high[0]; h++)
                for (uint32_t low = 0; low < (1u << 14); low++)
                    check_add(c, base | high[h] << 14 | low);
        }
    /* And a sparse sweep of everything, with a prime stride. */
    for (uint64_t u = 0; u < (1ull << 32); u += 4093)
        check_add(c, (uint32_t)u);
    check_flush(c);
}

static void test_bulk_matches_scalar(void **state) {
    (void)state;
    half_check *c = test_malloc(sizeof *c);
#if defined(__x86_64__) || defined(__i386__)
    print_message("F16C: %s\n", __builtin_cpu_supports("f16c") ? "yes" : "no (portable loop)");
#endif
    check_floats(c);
    /* every exhaustive exponent, plus the sampled rest */
    assert_true(c->checked > 16ull * (1u << 23));
    test_free(c);
}

/* The hardware rounding is fixed by the instruction's immediate, not by
 * the caller's rounding mode. */
static void test_bulk_ignores_rounding_mode(void **state) {
    (void)state;
    static const int modes[] = {FE_UPWARD, FE_DOWNWARD, FE_TOWARDZERO};
    half_check *c = test_malloc(sizeof *c);
    for (size_t i = 0; i < sizeof modes / sizeof modes[0]; i++) {
        int old = fegetround();
        if (fesetround(modes[i]) != 0)
            continue;
        c->n = 0;
        c->checked = 0;
        for (uint32_t m = 0; m < (1u << 15); m++) {
            check_add(c, 112u << 23 | m << 8 | 0x80u); /* half subnormals, a tie each */
            check_add(c, 142u << 23 | m << 8 | 0xffu); /* up to 65504 and just above */
        }
        check_flush(c);
        fesetround(old);
        assert_int_equal(c->checked, 2u << 15);
    }
    test_free(c);
}

/* Lengths that are not whole vectors, at every alignment of both ends. */
static void test_bulk_tails_and_alignment(void **state) {
    (void)state;
    float src[64];
    uint16_t dst[64 + 2];
    uint32_t x = 12345u;
    for (int i = 0; i < 64; i++) {
        x = x * 1664525u + 1013904223u;
        uint32_t u = (x >> 1) & 0x47ffffffu; /* sign, exponents 0..143 */
        memcpy(&src[i], &u, 4);
    }
    for (size_t off = 0; off < 4; off++)
        for (size_t n = 0; n + off <= 40; n++) {
            for (size_t i = 0; i < 64 + 2; i++)
                dst[i] = 0xdead;
            btf_floats_to_halves(src + off, dst + 1, n);
            assert_int_equal(dst[0], 0xdead);
            for (size_t i = 0; i < n; i++)
                assert_int_equal(dst[1 + i], btf_float_to_half(src[off + i]));
            assert_int_equal(dst[1 + n], 0xdead); /* nothing written past n */
        }
}

/* The material writer takes a half whose exponent is all ones as an
 * overflow or a non-finite input: a NaN must come out as one too. */
static void test_bulk_nan_stays_nan(void **state) {
    (void)state;
    const uint32_t nans[] = {0x7fc00000u, 0xffc00000u, 0x7f800001u, 0x7fbfffffu, 0xff800001u};
    float src[5];
    uint16_t dst[5];
    memcpy(src, nans, sizeof src);
    btf_floats_to_halves(src, dst, 5);
    for (int i = 0; i < 5; i++) {
        assert_int_equal(dst[i] & 0x7c00u, 0x7c00u);
        assert_int_not_equal(dst[i] & 0x3ffu, 0);
    }
}

/* The reader's direction: every half but the NaNs, bit for bit, and a NaN
 * stays a NaN (the reader refuses it afterwards). */
static void test_halves_to_floats_all(void **state) {
    (void)state;
    uint16_t *h = test_malloc(65536 * sizeof *h);
    float *f = test_malloc(65536 * sizeof *f);
    for (uint32_t i = 0; i < 65536; i++)
        h[i] = (uint16_t)i;
    for (size_t off = 0; off < 3; off++) { /* and odd lengths and alignments */
        size_t n = 65536 - off * 5;
        btf_halves_to_floats(h + off, f, n);
        for (size_t i = 0; i < n; i++) {
            uint16_t x = h[off + i];
            float want = btf_half_to_float(x);
            if ((x & 0x7c00u) == 0x7c00u && (x & 0x3ffu)) {
                assert_true(isnan(f[i]));
                continue;
            }
            if (memcmp(&f[i], &want, 4) != 0)
                fail_msg("half 0x%04x: bulk %a, btf_half_to_float %a", (unsigned)x, (double)f[i],
                         (double)want);
        }
    }
    test_free(h);
    test_free(f);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bulk_matches_scalar),
        cmocka_unit_test(test_bulk_ignores_rounding_mode),
        cmocka_unit_test(test_bulk_tails_and_alignment),
        cmocka_unit_test(test_bulk_nan_stays_nan),
        cmocka_unit_test(test_halves_to_floats_all),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
