/* A UBO2014-sized `.btf` (151 views x 151 lights, btfkit's UBO2014
 * directions) end to end through the CLI: `btf info` recognises it, `btf fit`
 * fits it, `btf eval` scores the material against it, and (with Vulkan)
 * `btf-demo --material` renders the material under the validation layer and
 * `btf-demo --dataset FILE.btf --mode raw` the file's own data, which must
 * look the same.
 * The file is a rank-3 factorisation per channel, as the real ones are: three
 * Lafortune-like basis BRDFs (U) mixed per texel (SxV), in half. The texel
 * count is BTF_UBO2014_FIT_SIZE squared (16 by default; the `long` variant
 * uses 64, as the issue asks). */
#include "btf14_write.h"
#include "test_util.h"

#include "btf/btf_image.h"
#include "btf/btf_sampling.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifndef BTF_UBO2014_FIT_SIZE
#define BTF_UBO2014_FIT_SIZE 16
#endif

#define PI 3.14159265358979323846

static char *dir;

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* basis k under view v, light l: (kd + ks (r(l) . v)^n) cos(theta_l) */
static double basis(int k, const btf_direction *v, const btf_direction *l) {
    static const double kd[3] = {0.30, 0.10, 0.05}, ks[3] = {0.0, 0.6, 1.5}, n[3] = {1, 8, 40};
    double rv = -l->x * v->x - l->y * v->y + l->z * v->z;
    double spec = rv > 0.0 ? pow(rv, n[k]) : 0.0;
    return (kd[k] + ks[k] * spec) * (l->z > 0.0 ? l->z : 0.0);
}

static char *write_file(int size) {
    btf_sampling ubo;
    btf_error err = {0};
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2014, NULL, &ubo, &err), BTF_OK);
    float *rad = malloc(2 * (size_t)ubo.count * sizeof *rad);
    for (int i = 0; i < ubo.count; i++) {
        rad[2 * i] = (float)(ubo.dirs[i].theta_deg * PI / 180.0);
        rad[2 * i + 1] = (float)(ubo.dirs[i].phi_deg * PI / 180.0);
    }
    btf_test_btf14 s;
    memset(&s, 0, sizeof s);
    s.kind = BTF_TEST_DFMF;
    s.rotations = -1;
    s.version = 3;
    s.scalar_size = 2;
    s.n_views = s.n_lights = ubo.count;
    s.width = s.height = size;
    s.view_angles = rad;
    s.light_angles = rad;
    const size_t rows = (size_t)ubo.count * (size_t)ubo.count, T = (size_t)size * size;
    static const double tint[3][3] = {{1.0, 0.8, 0.6}, {0.7, 0.9, 0.8}, {0.9, 0.9, 1.0}};
    for (int c = 0; c < 3; c++) {
        s.components[c] = 3;
        s.u[c] = malloc(rows * 3 * sizeof(double));
        s.sxv[c] = malloc(T * 3 * sizeof(double));
        for (int v = 0; v < ubo.count; v++)
            for (int l = 0; l < ubo.count; l++)
                for (int k = 0; k < 3; k++)
                    s.u[c][((size_t)v * ubo.count + l) * 3 + k] =
                        tint[k][c] * basis(k, &ubo.dirs[v], &ubo.dirs[l]);
        for (size_t t = 0; t < T; t++) {
            double x = (double)(t % (size_t)size) / size, y = (double)(t / (size_t)size) / size;
            double w1 = 0.5 + 0.5 * sin(2 * PI * x), w2 = y;
            s.sxv[c][t * 3 + 0] = 1.0;
            s.sxv[c][t * 3 + 1] = w1;
            s.sxv[c][t * 3 + 2] = w2 * (1.0 - w1);
        }
    }
    btf_test_bytes bytes;
    assert_int_equal(btf_test_btf14_build(&s, &bytes), 0);
    char name[64];
    snprintf(name, sizeof name, "ubo2014_%dx%d.btf", size, size);
    char *path = btf_test_path(dir, name);
    assert_int_equal(btf_test_write_file(path, bytes.data, bytes.size), 0);
    printf("  %s: %zu bytes\n", name, bytes.size);
    btf_test_bytes_free(&bytes);
    btf_test_btf14_free(&s);
    free(rad);
    btf_sampling_free(&ubo);
    return path;
}

/* The "mean" of the object that follows `key`, searched from `from`. */
static double json_mean(const char *from, const char *key, const char **end) {
    const char *p = strstr(from, key);
    assert_non_null(p);
    p = strstr(p, "\"mean\":");
    assert_non_null(p);
    if (end)
        *end = p;
    return strtod(p + 7, NULL);
}

static void test_fit_end_to_end(void **state) {
    (void)state;
    const int size = BTF_UBO2014_FIT_SIZE;
    char *btf = write_file(size);
    char *log = btf_test_path(dir, "log.txt");
    char *mat = btf_test_path(dir, "material.exr");

    assert_int_equal(btf_test_system("'%s' info '%s' --json > '%s' 2>&1", btf_test_cli(), btf, log),
                     0);
    char *text = btf_test_read_file(log, NULL);
    printf("%s", text);
    assert_non_null(strstr(text, "\"layout\": \"ubo2014\""));
    assert_non_null(strstr(text, "\"sampling\": \"ubo2014\""));
    assert_non_null(strstr(text, "\"views\": 151"));
    assert_non_null(strstr(text, "!DFMF08FC version 3, half scalars, 3/3/3 components"));
    free(text);

    double t0 = now_s();
    int rc = btf_test_system("'%s' fit '%s' -o '%s' -q > '%s' 2>&1", btf_test_cli(), btf, mat, log);
    text = btf_test_read_file(log, NULL);
    printf("%s", text);
    free(text);
    assert_int_equal(rc, 0);
    printf("  btf fit: %.1f s\n", now_s() - t0);

    rc =
        btf_test_system("'%s' eval '%s' '%s' --json -q > '%s' 2>&1", btf_test_cli(), mat, btf, log);
    text = btf_test_read_file(log, NULL);
    assert_int_equal(rc, 0);
    /* the overall figures come first, the one-lobe baseline's after them */
    const char *rest;
    double rmse = json_mean(text, "\"rmse\"", NULL);
    double psnr = json_mean(text, "\"psnr\"", NULL);
    json_mean(text, "\"baseline\"", &rest);
    double base_rmse = json_mean(rest, "\"rmse\"", NULL);
    printf("  btf eval: rmse %.4f, psnr %.1f dB (1-lobe baseline rmse %.4f)\n", rmse, psnr,
           base_rmse);
    assert_true(rmse > 0.0 && rmse < 0.04);
    assert_true(psnr > 28.0);
    assert_true(rmse < base_rmse);
    free(text);

#ifdef BTF_DEMO_EXE
    char *png = btf_test_path(dir, "sphere.png");
    rc = btf_test_system("'%s' --material '%s' --validate --size 96 --light 45,0 --camera 0,0 "
                         "--out '%s' > '%s' 2>&1",
                         BTF_DEMO_EXE, mat, png, log);
    text = btf_test_read_file(log, NULL);
    printf("%s", text);
    free(text);
    assert_int_equal(rc, 0);
    btf_image img;
    btf_image_load_info li = {.path = png};
    btf_error err;
    assert_int_equal(btf_image_load(&li, &img, &err), BTF_OK);
    assert_int_equal(img.width, 96);
    /* the lit sphere is brighter in the middle than in the corner */
    size_t mid = ((size_t)48 * 96 + 48) * 3, corner = 0;
    printf("  btf-demo: centre %.3f, corner %.3f\n", (double)img.pixels[mid],
           (double)img.pixels[corner]);
    assert_true(img.pixels[mid] > img.pixels[corner] + 0.05f);

    /* the measured data itself: btf-demo --dataset FILE.btf --mode raw
     * uploads every view of the file; the sphere must look like the fit */
    char *raw = btf_test_path(dir, "raw.png");
    rc = btf_test_system("'%s' --material '%s' --dataset '%s' --mode raw --validate --size 96 "
                         "--light 45,0 --camera 0,0 --out '%s' > '%s' 2>&1",
                         BTF_DEMO_EXE, mat, btf, raw, log);
    text = btf_test_read_file(log, NULL);
    printf("%s", text);
    assert_non_null(strstr(text, "151 views as a texture array"));
    free(text);
    assert_int_equal(rc, 0);
    btf_image measured;
    li.path = raw;
    assert_int_equal(btf_image_load(&li, &measured, &err), BTF_OK);
    double diff = 0.0, sum = 0.0;
    size_t n = (size_t)96 * 96 * 3;
    for (size_t i = 0; i < n; i++) {
        diff += fabs((double)img.pixels[i] - (double)measured.pixels[i]);
        sum += measured.pixels[i];
    }
    printf("  raw against model: mean |difference| %.4f, mean raw %.4f\n", diff / (double)n,
           sum / (double)n);
    assert_true(sum / (double)n > 0.05);
    assert_true(diff / (double)n < 0.02);
    btf_image_free(&measured);
    btf_image_free(&img);
    free(raw);
    free(png);
#endif
    free(btf);
    free(log);
    free(mat);
}

int main(void) {
    char name[64];
    snprintf(name, sizeof name, "ubo2014_fit_%d", BTF_UBO2014_FIT_SIZE);
    dir = btf_test_dir(name);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_fit_end_to_end),
    };
    int rc = cmocka_run_group_tests(tests, NULL, NULL);
    free(dir);
    return rc;
}
