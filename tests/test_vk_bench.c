/* btf-demo --bench end to end on a tiny size: the JSON report carries the
 * keys the documentation promises (ms_per_frame and ratio_to_plain per
 * variant, image errors, device memory), with finite, positive values; the
 * Lambert floor's ratio is 1. It never checks a time. */
#include "btf/btf_compress.h"
#include "test_vk_common.h"

#include <math.h>
#include <string.h>

#ifndef BTF_DEMO_EXE
#error "BTF_DEMO_EXE must name the btf-demo program"
#endif

static char *dir;

/* The number after "key": inside the object that starts at `from`. */
static double number_after(const char *from, const char *key) {
    char pat[128];
    snprintf(pat, sizeof pat, "\"%s\": ", key);
    const char *p = strstr(from, pat);
    if (!p)
        return NAN;
    p += strlen(pat);
    if (!strncmp(p, "null", 4))
        return -1.0;
    char *end;
    double v = strtod(p, &end);
    return end == p ? NAN : v;
}

static void test_bench_json(void **state) {
    (void)state;
    char *json = btf_test_path(dir, "bench.json");
    char *log = btf_test_path(dir, "bench.log");
    int rc = btf_test_system("'%s' --material procedural --lobes 1 --validate --bench --size 64 "
                             "--frames 3 --json > '%s' 2> '%s'",
                             BTF_DEMO_EXE, json, log);
    char *text = btf_test_read_file(json, NULL);
    char *errs = btf_test_read_file(log, NULL);
    assert_non_null(text);
    printf("%s%s", text, errs ? errs : "");
    assert_int_equal(rc, 0);
    /* stdout is the JSON document alone; progress went to stderr. */
    assert_true(text[0] == '{');
    size_t len = strlen(text);
    assert_true(len > 2 && text[len - 2] == '}' && text[len - 1] == '\n');
    assert_non_null(strstr(text, "\"device\": "));
    assert_non_null(strstr(text, "\"cpu\": "));
    const char *size = strstr(text, "\"size\": 64");
    assert_non_null(size);
    static const char *names[] = {"plain_lambert", "full",         "no_remap",
                                  "nearest_light", "nearest_view", "nearest_view_light",
                                  "exact"};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
        char key[64];
        snprintf(key, sizeof key, "\"%s\": {", names[i]);
        const char *obj = strstr(size, key);
        assert_non_null(obj);
        double ms = number_after(obj, "ms_per_frame");
        double p95 = number_after(obj, "p95_ms");
        double ratio = number_after(obj, "ratio_to_plain");
        assert_true(isfinite(ms) && ms > 0.0);
        assert_true(isfinite(p95) && p95 >= ms);
        assert_true(isfinite(ratio) && ratio > 0.0);
        double cpu = number_after(obj, "cpu_ms_per_frame");
        assert_true(isfinite(cpu) && cpu > 0.0);
        assert_true(isfinite(number_after(obj, "cpu_ratio_to_plain")));
        if (i == 0)
            assert_true(fabs(ratio - 1.0) < 1e-9);
        double mae = number_after(obj, "mae_vs_full");
        assert_false(isnan(mae)); /* present: a number, or null for the Lambert floor */
        if (i == 1)
            assert_true(mae == 0.0);
        /* Without a dataset there is no raw data to compare with. */
        assert_true(number_after(obj, "mae_vs_raw") == -1.0);
    }
    /* No dataset given: no raw variant. */
    assert_null(strstr(text, "\"raw\": {"));
    const char *mem = strstr(text, "\"memory\": ");
    assert_non_null(mem);
    double f32 = number_after(mem, "material_float32"), f16 = number_after(mem, "material_float16");
    double u8 = number_after(mem, "material_unorm8"), raw8 = number_after(mem, "raw_rgba8_array");
    assert_true(f32 > f16 && f16 > u8 && u8 > 0.0);
    /* 64 x 64 texels x 81 x 81 images x 4 bytes. */
    assert_true(raw8 == 64.0 * 64.0 * 4.0 * 81.0 * 81.0);
    free(text);
    free(errs);
    free(json);
    free(log);
}

/* A compressed material file (a 16 x 16 procedural material compressed by
 * btf_material_compress, written by btf_material_write): btf-demo reads it,
 * renders it under the validation layer and --bench reports its bytes and
 * ratios and times it against its decoded twin. */
static void test_bench_compressed(void **state) {
    (void)state;
    btf_material m, c;
    btf_error err;
    assert_int_equal(demo_procedural_material(16, 16, 1, &m, &err), BTF_OK);
    btf_compress_info ci = {.codebook_size = 16, .index_views = m.n_views, .seed = 3};
    assert_int_equal(btf_material_compress(&m, &ci, &c, &err), BTF_OK);
    char *path = btf_test_path(dir, "compressed.exr");
    assert_int_equal(btf_material_write(path, &c, &err), BTF_OK);
    btf_material_free(&m);
    btf_material_free(&c);
    char *json = btf_test_path(dir, "compressed.json");
    char *log = btf_test_path(dir, "compressed.log");
    int rc = btf_test_system("'%s' --material '%s' --validate --bench --size 64 --frames 2 --json "
                             "> '%s' 2> '%s'",
                             BTF_DEMO_EXE, path, json, log);
    char *text = btf_test_read_file(json, NULL);
    char *errs = btf_test_read_file(log, NULL);
    assert_non_null(text);
    printf("%s%s", text, errs ? errs : "");
    assert_int_equal(rc, 0);
    assert_non_null(errs);
    assert_non_null(strstr(errs, "compressed: 16 codebook entries a view, 1 index map of 8 bits"));
    const char *cz = strstr(text, "\"compressed\": {");
    assert_non_null(cz);
    assert_true(number_after(cz, "codebook_size") == 16.0);
    assert_true(number_after(cz, "index_maps") == 1.0);
    double f16 = number_after(cz, "float16"), d16 = number_after(cz, "float16_decoded");
    double ratio = number_after(cz, "float16_raw_ratio");
    double raw = number_after(text, "raw_rgba8_array_with_mips");
    assert_true(f16 > 0.0 && d16 > f16);
    assert_true(fabs(ratio - raw / f16) < 0.06);
    static const char *timed[] = {"\"filter\": \"nearest\", \"variant\": \"full\"",
                                  "\"filter\": \"nearest\", \"variant\": \"nearest_view_light\"",
                                  "\"filter\": \"trilinear\", \"variant\": \"full\"",
                                  "\"filter\": \"trilinear\", \"variant\": \"nearest_view_light\""};
    for (int k = 0; k < 4; k++) {
        const char *t = strstr(cz, timed[k]);
        assert_non_null(t);
        double mc = number_after(t, "ms_compressed"), md = number_after(t, "ms_decoded");
        assert_true(isfinite(mc) && mc > 0.0 && isfinite(md) && md > 0.0);
        assert_true(fabs(number_after(t, "ratio") - mc / md) < 1e-3 * (mc / md));
        assert_true(number_after(t, "rounds") >= 3.0);
    }
    free(text);
    free(errs);
    free(json);
    free(log);
    free(path);
}

static void test_bench_options(void **state) {
    (void)state;
    assert_int_equal(btf_test_system("'%s' --json > /dev/null 2>&1", BTF_DEMO_EXE), 2);
    assert_int_equal(btf_test_system("'%s' --bench --frames 0 > /dev/null 2>&1", BTF_DEMO_EXE), 2);
    assert_int_equal(btf_test_system("'%s' --bench --figure x.png > /dev/null 2>&1", BTF_DEMO_EXE),
                     2);
}

int main(void) {
    demo_gpu gpu;
    vk_test_gpu(&gpu, "vk_bench");
    demo_gpu_destroy(&gpu);
    dir = btf_test_dir("vk_bench");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bench_json),
        cmocka_unit_test(test_bench_compressed),
        cmocka_unit_test(test_bench_options),
    };
    int rc = cmocka_run_group_tests(tests, NULL, NULL);
    free(dir);
    return rc;
}
