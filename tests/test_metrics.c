/* The colour score (btf_reference.h): angles against values worked out here,
 * the thresholds at their edges, unlit samples, zero and non-finite models,
 * the largest values and merging. */
#include "btf/btf_reference.h"
#include "test_util.h"

#include <math.h>
#include <string.h>

#define PI 3.14159265358979323846

static void test_angle(void **state) {
    (void)state;
    const float red[3] = {1, 0, 0}, green[3] = {0, 1, 0}, grey[3] = {0.5f, 0.5f, 0.5f};
    const float bright_grey[3] = {4, 4, 4}, zero[3] = {0, 0, 0};
    assert_float_equal(btf_colour_angle_deg(red, green), 90.0, 1e-4);
    assert_float_equal(btf_colour_angle_deg(grey, bright_grey), 0.0, 1e-2); /* brightness only */
    /* grey against red: acos(1 / sqrt(3)) */
    assert_float_equal(btf_colour_angle_deg(grey, red), acos(1.0 / sqrt(3.0)) * 180.0 / PI, 1e-3);
    const float neg[3] = {-1, 0, 0};
    assert_float_equal(btf_colour_angle_deg(red, neg), 180.0, 1e-4);
    assert_float_equal(btf_colour_angle_deg(red, zero), 90.0, 0);
    const float inf[3] = {INFINITY, 0, 0};
    assert_float_equal(btf_colour_angle_deg(red, inf), 180.0, 0);
    assert_float_equal(btf_colour_luminance(grey), 0.5, 1e-6);
    assert_float_equal(btf_colour_luminance(green), 0.7152, 1e-6);
}

static void test_defaults_and_thresholds(void **state) {
    (void)state;
    btf_colour_score s;
    btf_colour_score_init(&s, 0, 0, 0);
    assert_float_equal(s.lit_luminance, BTF_COLOUR_LIT_LUMINANCE, 0);
    assert_float_equal(s.angle_deg, BTF_COLOUR_ANGLE_DEG, 0);
    assert_float_equal(s.abs_error, BTF_COLOUR_ABS_ERROR, 0);
    btf_colour_score_init(&s, NAN, -1, INFINITY);
    assert_float_equal(s.angle_deg, BTF_COLOUR_ANGLE_DEG, 0);
    assert_float_equal(s.abs_error, BTF_COLOUR_ABS_ERROR, 0);

    /* a measured white of luminance 0.3; models turned by 19 and 21 degrees
     * about the blue-free plane keep their length */
    btf_colour_score_init(&s, 0, 0, 0);
    const float meas[3] = {0.3f, 0.3f, 0.3f};
    double len = sqrt(3.0) * 0.3;
    for (int k = 0; k < 2; k++) {
        double a = (k == 0 ? 19.0 : 21.0) * PI / 180.0;
        /* unit vectors: w = white, q orthogonal to it */
        double w[3] = {1 / sqrt(3.0), 1 / sqrt(3.0), 1 / sqrt(3.0)};
        double q[3] = {1 / sqrt(2.0), -1 / sqrt(2.0), 0};
        float mod[3];
        for (int c = 0; c < 3; c++)
            mod[c] = (float)(len * (cos(a) * w[c] + sin(a) * q[c]));
        float angle = btf_colour_score_add(&s, meas, mod);
        assert_float_equal(angle, k == 0 ? 19.0 : 21.0, 1e-3);
    }
    assert_int_equal(s.samples, 2);
    assert_int_equal(s.lit, 2);
    assert_int_equal(s.off_colour, 1); /* 21 degrees only */
    assert_float_equal(btf_colour_score_off_share(&s), 0.5, 0);

    /* the luminance threshold: just above 0.05 is lit, below it is not */
    btf_colour_score_init(&s, 0, 0, 0);
    float above[3] = {0.0501f, 0.0501f, 0.0501f};
    const float blue[3] = {0, 0, 1};
    assert_true(btf_colour_score_add(&s, above, blue) > 20.0f);
    float dark[3] = {0.04f, 0.04f, 0.04f};
    assert_true(btf_colour_score_add(&s, dark, blue) < 0); /* unlit: no angle */
    assert_int_equal(s.samples, 2);
    assert_int_equal(s.lit, 1);

    /* large errors per channel value: 0.1 is not above 0.1, 0.1001 is */
    btf_colour_score_init(&s, 0, 0, 0);
    const float m0[3] = {0.5f, 0.5f, 0.5f};
    const float y0[3] = {0.5f, 0.5f + 0.1001f, 0.5f - 0.3f};
    btf_colour_score_add(&s, m0, y0);
    assert_int_equal(s.values, 3);
    assert_int_equal(s.large_error, 2);
    assert_float_equal(btf_colour_score_large_share(&s), 2.0 / 3.0, 1e-12);
    assert_float_equal(s.max_modelled, 0.6001f, 1e-6);
    assert_float_equal(s.max_measured, 0.5, 0);
}

static void test_perfect_and_wrong_colour(void **state) {
    (void)state;
    btf_colour_score perfect, swapped;
    btf_colour_score_init(&perfect, 0, 0, 0);
    btf_colour_score_init(&swapped, 0, 0, 0);
    uint64_t rng = 7;
    for (int i = 0; i < 1000; i++) {
        /* a warm colour (R > G > B) at random brightness, some of it unlit */
        float b = (float)rng_uniform(&rng);
        float meas[3] = {b, 0.6f * b, 0.25f * b};
        float swap[3] = {meas[2], meas[1], meas[0]}; /* the channels exchanged */
        assert_true(btf_colour_score_add(&perfect, meas, meas) <= 0.01f);
        btf_colour_score_add(&swapped, meas, swap);
    }
    assert_true(perfect.lit > 800 && perfect.lit < 1000);
    assert_int_equal(perfect.off_colour, 0);
    assert_int_equal(perfect.large_error, 0);
    assert_float_equal(btf_colour_score_off_share(&perfect), 0.0, 0);
    assert_float_equal(perfect.max_modelled, perfect.max_measured, 0);
    assert_int_equal(swapped.lit, perfect.lit);
    assert_int_equal(swapped.off_colour, swapped.lit); /* every lit sample */
    assert_float_equal(btf_colour_score_off_share(&swapped), 1.0, 0);
    assert_true(swapped.large_error > 0);

    /* zero and non-finite models */
    btf_colour_score s;
    btf_colour_score_init(&s, 0, 0, 0);
    const float meas[3] = {0.5f, 0.4f, 0.3f}, zero[3] = {0, 0, 0}, nan3[3] = {NAN, 0.4f, 0.3f};
    assert_float_equal(btf_colour_score_add(&s, meas, zero), 90.0, 0);
    assert_float_equal(btf_colour_score_add(&s, meas, nan3), 180.0, 0);
    assert_int_equal(s.off_colour, 2);
    assert_int_equal(s.non_finite, 1);
    assert_int_equal(s.large_error, 3 + 3);      /* 0.5, 0.4, 0.3 off and the non-finite sample */
    assert_float_equal(s.max_modelled, 0.4f, 0); /* the finite values only */

    /* merging two halves gives the whole */
    btf_colour_score a, b2, whole;
    btf_colour_score_init(&a, 0, 0, 0);
    btf_colour_score_init(&b2, 0, 0, 0);
    btf_colour_score_init(&whole, 0, 0, 0);
    rng = 11;
    for (int i = 0; i < 200; i++) {
        float m[3], y[3];
        for (int c = 0; c < 3; c++) {
            m[c] = (float)rng_uniform(&rng);
            y[c] = m[c] + (float)(0.3 * rng_gauss(&rng));
        }
        btf_colour_score_add(i < 100 ? &a : &b2, m, y);
        btf_colour_score_add(&whole, m, y);
    }
    btf_colour_score_merge(&a, &b2);
    assert_int_equal(a.samples, whole.samples);
    assert_int_equal(a.lit, whole.lit);
    assert_int_equal(a.off_colour, whole.off_colour);
    assert_int_equal(a.large_error, whole.large_error);
    assert_float_equal(a.max_modelled, whole.max_modelled, 0);
    assert_float_equal(a.max_measured, whole.max_measured, 0);
    btf_colour_score empty;
    btf_colour_score_init(&empty, 0, 0, 0);
    assert_float_equal(btf_colour_score_off_share(&empty), 0.0, 0);
    assert_float_equal(btf_colour_score_large_share(&empty), 0.0, 0);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_angle),
        cmocka_unit_test(test_defaults_and_thresholds),
        cmocka_unit_test(test_perfect_and_wrong_colour),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
