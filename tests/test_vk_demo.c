/* btf-demo end to end: the program runs under the validation layer
 * (--validate makes it fail on any message), prints the device, writes a PNG
 * that is the tone-mapped, sRGB-encoded EXR, shows a lit sphere on the clear
 * colour, and rejects bad options with exit code 2. */
#include "btf/btf_image.h"
#include "test_vk_common.h"

#include <math.h>
#include <string.h>

#ifndef BTF_DEMO_EXE
#error "BTF_DEMO_EXE must name the btf-demo program"
#endif

static char *dir;

static void test_renders_sphere(void **state) {
    (void)state;
    char *png = btf_test_path(dir, "sphere.png");
    char *exr = btf_test_path(dir, "sphere.exr");
    char *log = btf_test_path(dir, "log.txt");
    /* The procedural material: no synthesis or fitting inside a unit test. */
    int rc = btf_test_system("'%s' --material procedural --validate --size 96 --tiles 2 "
                             "--light 60,0 --camera 0,0 --out '%s' --exr '%s' > '%s' 2>&1",
                             BTF_DEMO_EXE, png, exr, log);
    char *text = btf_test_read_file(log, NULL);
    assert_non_null(text);
    printf("%s", text);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(text, "device: "));
    free(text);

    btf_image a, b;
    btf_image_load_info la = {.path = png}, lb = {.path = exr};
    btf_error err;
    assert_int_equal(btf_image_load(&la, &a, &err), BTF_OK);
    assert_int_equal(btf_image_load(&lb, &b, &err), BTF_OK);
    assert_int_equal(a.width, 96);
    assert_int_equal(b.height, 96);
    /* PNG = sRGB(1 - exp(-1.6 x)) of the linear EXR, to 8-bit rounding. */
    double worst = 0.0;
    double left = 0.0, right = 0.0;
    for (int y = 0; y < 96; y++) {
        for (int x = 0; x < 96; x++) {
            for (int c = 0; c < 3; c++) {
                size_t i = ((size_t)y * 96 + (size_t)x) * 3 + (size_t)c;
                float lin = b.pixels[i];
                assert_true(isfinite(lin) && lin >= 0.0f);
                double want = 1.0 - exp(-1.6 * lin);
                /* btf_image_load decoded the PNG back to linear. */
                double d = fabs((double)a.pixels[i] - want);
                worst = d > worst ? d : worst;
                if (y > 30 && y < 66) {
                    if (x < 48)
                        left += lin;
                    else
                        right += lin;
                }
            }
        }
    }
    printf("  PNG against the tone-mapped EXR: max %.4f; left %.2f, right %.2f\n", worst, left,
           right);
    assert_true(worst < 0.02);
    /* Light from +x at 60 degrees: the right half is the bright one. */
    assert_true(right > 2.0 * left);
    /* Corners show the clear colour, not the sphere. */
    assert_true(fabsf(b.pixels[0] - 0.02f) < 1e-3f);
    btf_image_free(&a);
    btf_image_free(&b);
    free(png);
    free(exr);
    free(log);
}

static void test_bad_options(void **state) {
    (void)state;
    assert_int_equal(btf_test_system("'%s' --size 3 > /dev/null 2>&1", BTF_DEMO_EXE), 2);
    assert_int_equal(btf_test_system("'%s' --light 10 > /dev/null 2>&1", BTF_DEMO_EXE), 2);
    assert_int_equal(btf_test_system("'%s' --mode raw-ish > /dev/null 2>&1", BTF_DEMO_EXE), 2);
    assert_int_equal(btf_test_system("'%s' --bogus > /dev/null 2>&1", BTF_DEMO_EXE), 2);
    assert_int_equal(btf_test_system("'%s' --help > /dev/null 2>&1", BTF_DEMO_EXE), 0);
    /* A material file that does not exist is a runtime error, named. */
    char *log = btf_test_path(dir, "missing.txt");
    assert_int_equal(btf_test_system("'%s' --material '%s/none.exr' --out '%s/x.png' > '%s' 2>&1",
                                     BTF_DEMO_EXE, dir, dir, log),
                     1);
    char *text = btf_test_read_file(log, NULL);
    assert_non_null(text);
    assert_non_null(strstr(text, "none.exr"));
    free(text);
    free(log);
}

int main(void) {
    /* Skip exactly when the other Vulkan tests skip. */
    demo_gpu gpu;
    vk_test_gpu(&gpu, "vk_demo");
    demo_gpu_destroy(&gpu);
    dir = btf_test_dir("vk_demo");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_renders_sphere),
        cmocka_unit_test(test_bad_options),
    };
    int rc = cmocka_run_group_tests(tests, NULL, NULL);
    free(dir);
    return rc;
}
