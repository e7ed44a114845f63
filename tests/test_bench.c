/* `btf bench` runs end to end on a tiny size: the JSON report has its
 * top-level figures, finite, and a row per setting; --csv writes the same
 * rows. A benchmark, so nothing here asserts a time. */
#include "test_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The number after "key": in a flat JSON text; NAN when absent. */
static double json_number(const char *json, const char *key) {
    char pat[128];
    snprintf(pat, sizeof pat, "\"%s\":", key);
    const char *p = strstr(json, pat);
    if (!p)
        return NAN;
    char *end;
    double v = strtod(p + strlen(pat), &end);
    return end == p + strlen(pat) ? NAN : v;
}

static size_t count_of(const char *text, const char *what) {
    size_t n = 0;
    for (const char *p = text; (p = strstr(p, what)) != NULL; p += strlen(what))
        n++;
    return n;
}

static void test_bench_json(void **state) {
    (void)state;
    char *dir = btf_test_dir("bench_json");
    char *json_path = btf_test_path(dir, "bench.json");
    char *csv_path = btf_test_path(dir, "bench.csv");
    assert_int_equal(btf_test_system("'%s' bench --quick --texels 200 --json --csv '%s' > '%s'",
                                     btf_test_cli(), csv_path, json_path),
                     0);
    size_t size = 0;
    char *json = btf_test_read_file(json_path, &size);
    assert_non_null(json);
    json = realloc(json, size + 1);
    json[size] = '\0';
    static const char *const keys[] = {
        "fits_per_s_per_core",       "cminpack_fits_per_s_per_core",
        "speedup_vs_cminpack",       "median_residual_ratio_vs_cminpack",
        "worse_than_cminpack_share", "thread_scaling_2_vs_1"};
    for (size_t k = 0; k < sizeof keys / sizeof keys[0]; k++) {
        double v = json_number(json, keys[k]);
        print_message("%s = %g\n", keys[k], v);
        assert_true(isfinite(v));
        assert_true(v >= 0.0);
    }
    assert_true(json_number(json, "fits_per_s_per_core") > 0.0);
    assert_true(json_number(json, "worse_than_cminpack_share") <= 1.0);
    assert_non_null(strstr(json, "\"cpu_model\":\""));
    assert_non_null(strstr(json, "\"cases\":{\"wool\":{"));
    assert_non_null(strstr(json, "\"grazing\":{"));
    const char *settings = strstr(json, "\"settings\":[{");
    assert_non_null(settings);
    /* both cases, cminpack and the batched fitter, the remap degrees */
    assert_true(count_of(settings, "\"case\":\"wool\"") >= 8);
    assert_true(count_of(settings, "\"case\":\"grazing\"") >= 5);
    assert_true(count_of(settings, "\"method\":\"cminpack\"") >= 2);
    /* the shared lobe shape and the lobe + diffuse term of btf fit --diffuse: a row
     * per case, and its texels per second in the case's figures */
    assert_int_equal(count_of(settings, "\"method\":\"shared\""), 2);
    assert_int_equal(count_of(settings, "\"method\":\"diffuse\""), 2);
    assert_int_equal(count_of(json, "\"diffuse_texels_per_s_per_core\":"), 2);
    assert_true(json_number(json, "diffuse_texels_per_s_per_core") > 0.0);
    assert_non_null(strstr(settings, "\"method\":\"fit_view\""));
    assert_non_null(strstr(settings, "\"params\":\"half\""));
    assert_null(strstr(settings, "nan"));
    assert_null(strstr(settings, "inf"));
    /* the CSV: a header and one line per JSON row */
    char *csv = btf_test_read_file(csv_path, &size);
    assert_non_null(csv);
    csv = realloc(csv, size + 1);
    csv[size] = '\0';
    assert_int_equal(strncmp(csv, "case,method,", 12), 0);
    assert_int_equal(count_of(csv, "\n"), 1 + count_of(settings, "{\"case\""));
    free(csv);
    free(json);
    free(csv_path);
    free(json_path);
    free(dir);
}

static void test_bench_usage(void **state) {
    (void)state;
    assert_int_equal(btf_test_system("'%s' bench --texels 3 > /dev/null 2>&1", btf_test_cli()), 2);
    assert_int_equal(btf_test_system("'%s' bench --bogus > /dev/null 2>&1", btf_test_cli()), 2);
    assert_int_equal(
        btf_test_system("'%s' bench /nonexistent/dataset --quick > /dev/null 2>&1", btf_test_cli()),
        1);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bench_json),
        cmocka_unit_test(test_bench_usage),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
