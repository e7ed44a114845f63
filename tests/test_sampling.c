/* Samplings: counts, ring layout, unit vectors, lookups, custom lists. */
#include "btf/btf_sampling.h"
#include "test_util.h"

#include <math.h>

static void check_unit(const btf_sampling *s) {
    for (int i = 0; i < s->count; i++) {
        const btf_direction *d = &s->dirs[i];
        double len = sqrt((double)d->x * d->x + (double)d->y * d->y + (double)d->z * d->z);
        assert_float_equal(len, 1.0, 1e-6);
        assert_true(d->z > 0.0f);
    }
}

static void test_ubo2003(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    assert_int_equal(s.count, 81);
    check_unit(&s);
    assert_float_equal(s.dirs[0].theta_deg, 0.0f, 0.0f);
    /* ring at 75 deg has 24 azimuths 15 deg apart, and is the last one */
    assert_float_equal(s.dirs[80].theta_deg, 75.0f, 0.0f);
    assert_float_equal(s.dirs[80].phi_deg, 345.0f, 1e-4f);
    assert_int_equal(btf_sampling_find(&s, 15.0f, 120.0f, 1.0f), 3);
    assert_int_equal(btf_sampling_find(&s, 75.0f, 345.0f, 0.5f), 80);
    assert_int_equal(btf_sampling_find(&s, 90.0f, 0.0f, 5.0f), -1);
    btf_sampling_free(&s);
}

static void test_ubo2014(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2014, NULL, &s, NULL), BTF_OK);
    assert_int_equal(s.count, 151);
    check_unit(&s);
    btf_sampling_free(&s);
    btf_sampling_kind k;
    assert_true(btf_sampling_kind_parse("UTIA", &k));
    assert_int_equal(k, BTF_SAMPLING_UBO2003);
    assert_false(btf_sampling_kind_parse("bonn", &k));
}

static void test_vectors_are_normalised(void **state) {
    (void)state;
    const float xyz[] = {0, 0, 2, 0.8f, 0, 0.8f, 0, -1.06f, 0};
    btf_sampling s;
    assert_int_equal(btf_sampling_from_vectors(xyz, 3, NULL, &s, NULL), BTF_OK);
    check_unit(&(btf_sampling){.count = 2, .dirs = s.dirs});
    assert_float_equal(s.dirs[1].theta_deg, 45.0f, 1e-4f);
    assert_float_equal(s.dirs[1].phi_deg, 0.0f, 1e-4f);
    assert_float_equal(s.dirs[2].theta_deg, 90.0f, 1e-4f);
    assert_float_equal(s.dirs[2].phi_deg, 270.0f, 1e-4f);
    btf_sampling_free(&s);

    const float bad[] = {0, 0, 1, 0, 0, 0};
    btf_error err = {0};
    assert_int_equal(btf_sampling_from_vectors(bad, 2, NULL, &s, &err), BTF_ERROR_BAD_VALUE);
    assert_null(s.dirs);
    const float nan_v[] = {NAN, 0, 1};
    assert_int_equal(btf_sampling_from_vectors(nan_v, 1, NULL, &s, &err), BTF_ERROR_BAD_VALUE);
}

static void test_angles(void **state) {
    (void)state;
    const float tp[] = {0, 0, 60, 90};
    btf_sampling s;
    assert_int_equal(btf_sampling_from_angles(tp, 2, NULL, &s, NULL), BTF_OK);
    assert_float_equal(s.dirs[1].y, sinf(60.0f * 3.14159265f / 180.0f), 1e-6f);
    assert_float_equal(s.dirs[1].x, 0.0f, 1e-6f);
    btf_sampling_free(&s);
    const float bad[] = {200, 0};
    assert_int_equal(btf_sampling_from_angles(bad, 1, NULL, &s, NULL), BTF_ERROR_BAD_VALUE);
    assert_int_equal(btf_sampling_from_angles(tp, 0, NULL, &s, NULL), BTF_ERROR_INVALID_ARGUMENT);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_ubo2003),
        cmocka_unit_test(test_ubo2014),
        cmocka_unit_test(test_vectors_are_normalised),
        cmocka_unit_test(test_angles),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
