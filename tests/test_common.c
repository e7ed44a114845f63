/* Result strings, size checks, half floats, sRGB and the temporary-file commit. */
#include "core/internal.h"
#include "test_util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

static void test_strerror_covers_every_result(void **state) {
    (void)state;
    for (int r = 0; r < BTF_RESULT_COUNT; r++) {
        const char *s = btf_strerror((btf_result)r);
        assert_non_null(s);
        assert_string_not_equal(s, "unknown error");
    }
    assert_string_equal(btf_strerror(BTF_RESULT_COUNT), "unknown error");
}

static void test_fail_formats_message(void **state) {
    (void)state;
    btf_error err = {0};
    assert_int_equal(btf__fail(&err, BTF_ERROR_IO, "%s: %d", "a.png", 7), BTF_ERROR_IO);
    assert_string_equal(err.message, "a.png: 7");
    assert_int_equal(err.result, BTF_ERROR_IO);
    assert_int_equal(btf__fail(NULL, BTF_ERROR_FORMAT, "x"), BTF_ERROR_FORMAT);
}

static void test_size_overflow(void **state) {
    (void)state;
    size_t out;
    assert_true(btf__mul_size(1000, 1000, &out));
    assert_int_equal(out, 1000000);
    assert_false(btf__mul_size(SIZE_MAX / 2, 3, &out));
    assert_false(btf__mul3_size(1u << 22, 1u << 22, 1u << 22, &out));
    assert_null(btf__calloc(NULL, SIZE_MAX / 4, 8));
}

static void test_half_round_trip(void **state) {
    (void)state;
    /* every finite half converts to float and back unchanged */
    for (uint32_t h = 0; h < 0x10000u; h++) {
        uint16_t hh = (uint16_t)h;
        if ((hh & 0x7c00u) == 0x7c00u)
            continue;
        assert_int_equal(btf_float_to_half(btf_half_to_float(hh)), hh);
    }
    assert_int_equal(btf_float_to_half(1.0f), 0x3c00);
    assert_int_equal(btf_float_to_half(65504.0f), 0x7bff);
    assert_int_equal(btf_float_to_half(1e6f), 0x7c00);  /* overflow to Inf */
    assert_int_equal(btf_float_to_half(1e-9f), 0x0000); /* underflow to zero */
    assert_true(isnan(btf_half_to_float(btf_float_to_half(NAN))));
    /* round to nearest even: 1 + 2^-11 lies halfway between 1 and 1+2^-10 */
    assert_int_equal(btf_float_to_half(1.0f + 0x1p-11f), 0x3c00);
    assert_int_equal(btf_float_to_half(1.0f + 3 * 0x1p-11f), 0x3c02);
}

static void test_srgb(void **state) {
    (void)state;
    assert_float_equal(btf_srgb_to_linear(0.0f), 0.0f, 0.0f);
    assert_float_equal(btf_srgb_to_linear(1.0f), 1.0f, 0.0f);
    assert_float_equal(btf_srgb_to_linear(0.5f), 0.214041f, 1e-5f);
    assert_float_equal(btf_srgb_to_linear(NAN), 0.0f, 0.0f);
    for (int i = 0; i <= 255; i++) {
        float v = (float)i / 255.0f;
        assert_float_equal(btf_linear_to_srgb(btf_srgb_to_linear(v)), v, 1e-5f);
    }
}

static void test_temp_commit_and_discard(void **state) {
    (void)state;
    char *dir = btf_test_dir("common_temp");
    char *final = btf_test_path(dir, "out.bin");
    char tmp[4096];
    btf_error err = {0};
    assert_int_equal(btf_temp_file_create(final, tmp, sizeof tmp, &err), BTF_OK);
    assert_int_equal(btf_test_write_file(tmp, "abc", 3), 0);
    struct stat st;
    assert_int_not_equal(stat(final, &st), 0); /* nothing at the final name yet */
    assert_int_equal(btf_temp_file_commit(tmp, final, &err), BTF_OK);
    assert_int_equal(stat(final, &st), 0);
    assert_int_equal(st.st_size, 3);
    assert_int_not_equal(stat(tmp, &st), 0);

    assert_int_equal(btf_temp_file_create(final, tmp, sizeof tmp, &err), BTF_OK);
    btf_temp_file_discard(tmp);
    assert_int_not_equal(stat(tmp, &st), 0);

    /* an unwritable directory is reported with the path */
    assert_int_equal(btf_temp_file_create("/nonexistent-dir/x.bin", tmp, sizeof tmp, &err),
                     BTF_ERROR_IO);
    assert_non_null(strstr(err.message, "/nonexistent-dir/x.bin"));
    free(final);
    free(dir);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_strerror_covers_every_result),
        cmocka_unit_test(test_fail_formats_message),
        cmocka_unit_test(test_size_overflow),
        cmocka_unit_test(test_half_round_trip),
        cmocka_unit_test(test_srgb),
        cmocka_unit_test(test_temp_commit_and_discard),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
