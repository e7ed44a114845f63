/* The synthetic BTF generator: determinism, thread independence, physical
 * sanity (shadows, masking), the lafortune truth, the written dataset and
 * the command's exit codes. */
#include "btf/btf_dataset.h"
#include "btf/btf_material.h"
#include "btf/btf_synth.h"
#include "core/internal.h"
#include "test_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The whole file as a NUL-terminated string (btf_test_read_file's buffer
 * is not terminated). */
static btf_synth *make(btf_synth_material m, int size, uint64_t seed, int threads) {
    btf_synth_create_info info = {.material = m, .size = size, .seed = seed, .threads = threads};
    btf_synth *s = NULL;
    btf_error err = {0};
    btf_result r = btf_synth_create(&info, &s, &err);
    if (r != BTF_OK)
        fail_msg("btf_synth_create: %s", err.message);
    return s;
}

static float *render(const btf_synth *s, float vt, float vp, float lt, float lp, unsigned flags) {
    int n = btf_synth_size(s);
    float *img = malloc((size_t)n * n * 3 * sizeof(float));
    btf_direction v = btf_direction_from_angles(vt, vp), l = btf_direction_from_angles(lt, lp);
    btf_error err = {0};
    if (btf_synth_render(s, &v, &l, flags, img, &err) != BTF_OK)
        fail_msg("btf_synth_render: %s", err.message);
    return img;
}

static double mean(const float *img, size_t count) {
    double sum = 0.0;
    for (size_t i = 0; i < count; i++)
        sum += img[i];
    return sum / (double)count;
}

static double mean_abs_diff(const float *a, const float *b, size_t count) {
    double sum = 0.0;
    for (size_t i = 0; i < count; i++)
        sum += fabs((double)a[i] - (double)b[i]);
    return sum / (double)count;
}

static void test_names(void **state) {
    (void)state;
    for (int i = 0; i < BTF_SYNTH_MATERIAL_COUNT; i++) {
        btf_synth_material m;
        assert_true(btf_synth_material_parse(btf_synth_material_name((btf_synth_material)i), &m));
        assert_int_equal(m, i);
    }
    btf_synth_material m;
    assert_false(btf_synth_material_parse("velvet", &m));
    assert_false(btf_synth_material_parse(NULL, &m));
    assert_string_equal(btf_synth_material_name(BTF_SYNTH_WOOL), "wool");
}

static void test_bad_arguments(void **state) {
    (void)state;
    btf_synth *s = (btf_synth *)1;
    btf_error err = {0};
    btf_synth_create_info bad[] = {
        {.size = -1},
        {.size = BTF_SYNTH_MAX_SIZE + 1},
        {.threads = -2},
        {.material = (btf_synth_material)99},
        {.sampling = (btf_sampling_kind)42},
        {.noise = NAN, .material = BTF_SYNTH_LAFORTUNE},
        {.noise = 2.0f, .material = BTF_SYNTH_LAFORTUNE},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        err.message[0] = '\0';
        assert_int_equal(btf_synth_create(&bad[i], &s, &err), BTF_ERROR_INVALID_ARGUMENT);
        assert_null(s);
        assert_true(strlen(err.message) > 0);
    }
    btf_synth_create_info jpeg = {.format = BTF_IMAGE_FORMAT_JPEG};
    assert_int_equal(btf_synth_create(&jpeg, &s, &err), BTF_ERROR_UNSUPPORTED);
    assert_int_equal(btf_synth_create(NULL, &s, &err), BTF_ERROR_INVALID_ARGUMENT);

    s = make(BTF_SYNTH_STONE, 8, 1, 1);
    float img[8 * 8 * 3];
    btf_direction horizon = btf_direction_from_angles(90.0f, 0.0f);
    btf_direction up = btf_direction_from_angles(0.0f, 0.0f);
    btf_direction zero = {0};
    assert_int_equal(btf_synth_render(s, &horizon, &up, 0, img, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "view"));
    assert_int_equal(btf_synth_render(s, &up, &zero, 0, img, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "light"));
    float params[8 * 8 * 15];
    assert_int_equal(btf_synth_lafortune_truth(s, &up, params, &err), BTF_ERROR_INVALID_ARGUMENT);
    /* a light below the horizon is valid and black */
    btf_direction below = {.x = 0.0f, .y = 0.6f, .z = -0.8f};
    assert_int_equal(btf_synth_render(s, &up, &below, 0, img, &err), BTF_OK);
    for (int i = 0; i < 8 * 8 * 3; i++)
        assert_true(img[i] == 0.0f);
    btf_synth_destroy(s);
}

static void test_determinism(void **state) {
    (void)state;
    const int n = 12;
    const size_t count = (size_t)n * n * 3;
    for (int m = 0; m < BTF_SYNTH_MATERIAL_COUNT; m++) {
        btf_synth *a = make((btf_synth_material)m, n, 7, 1);
        btf_synth *b = make((btf_synth_material)m, n, 7, 1);
        btf_synth *c = make((btf_synth_material)m, n, 8, 1);
        float *ia = render(a, 45, 60, 30, 200, 0);
        float *ib = render(b, 45, 60, 30, 200, 0);
        float *ic = render(c, 45, 60, 30, 200, 0);
        assert_memory_equal(ia, ib, count * sizeof(float));
        assert_true(memcmp(ia, ic, count * sizeof(float)) != 0);
        assert_true(mean_abs_diff(ia, ic, count) > 1e-3);
        free(ia);
        free(ib);
        free(ic);
        btf_synth_destroy(a);
        btf_synth_destroy(b);
        btf_synth_destroy(c);
    }
}

static void test_threads_identical(void **state) {
    (void)state;
    const int n = 13; /* odd, so the thread ranges are uneven */
    const size_t count = (size_t)n * n * 3;
    for (int m = 0; m < BTF_SYNTH_MATERIAL_COUNT; m++) {
        btf_synth *a = make((btf_synth_material)m, n, 3, 1);
        btf_synth *b = make((btf_synth_material)m, n, 3, 3);
        float *ia = render(a, 60, 300, 75, 90, 0);
        float *ib = render(b, 60, 300, 75, 90, 0);
        assert_memory_equal(ia, ib, count * sizeof(float));
        free(ia);
        free(ib);
        btf_synth_destroy(a);
        btf_synth_destroy(b);
    }
}

static void test_physical_sanity(void **state) {
    (void)state;
    const int n = 16;
    const size_t count = (size_t)n * n * 3;
    const float dirs[][4] = {
        {0, 0, 0, 0}, {0, 0, 75, 0}, {75, 90, 0, 0}, {60, 0, 60, 180}, {30, 120, 45, 300}};
    for (int m = 0; m < BTF_SYNTH_MATERIAL_COUNT; m++) {
        btf_synth *s = make((btf_synth_material)m, n, 11, 2);
        for (size_t d = 0; d < sizeof dirs / sizeof dirs[0]; d++) {
            float *img = render(s, dirs[d][0], dirs[d][1], dirs[d][2], dirs[d][3], 0);
            double mu = mean(img, count);
            for (size_t i = 0; i < count; i++) {
                assert_true(isfinite(img[i]));
                assert_true(img[i] >= 0.0f);
                assert_true(img[i] < 50.0f);
            }
            /* a real picture, neither black nor blown out */
            assert_true(mu > 0.003);
            assert_true(mu < 2.0);
            free(img);
        }
        btf_synth_destroy(s);
    }
}

/* Cast shadows: at grazing light a height field is darker than the same
 * render without the light ray, and darker than head-on on average; the
 * knit's deep grooves shadow far more than the stone's low relief. */
static void test_shadows(void **state) {
    (void)state;
    const int n = 24;
    const size_t count = (size_t)n * n * 3;
    const btf_synth_material mats[] = {BTF_SYNTH_STONE, BTF_SYNTH_WOOL, BTF_SYNTH_LEATHER,
                                       BTF_SYNTH_METAL};
    double stone_loss = 0.0;
    for (size_t m = 0; m < sizeof mats / sizeof mats[0]; m++) {
        btf_synth *s = make(mats[m], n, 5, 2);
        float *head = render(s, 0, 0, 0, 0, 0);
        float *head_ns = render(s, 0, 0, 0, 0, BTF_SYNTH_NO_SHADOWS);
        float *graze = render(s, 0, 0, 75, 30, 0);
        float *graze_ns = render(s, 0, 0, 75, 30, BTF_SYNTH_NO_SHADOWS);
        /* a light straight above casts no shadow on a height field */
        assert_memory_equal(head, head_ns, count * sizeof(float));
        double g = mean(graze, count), gns = mean(graze_ns, count), h = mean(head, count);
        if (mats[m] != BTF_SYNTH_METAL) /* metal's Fresnel rises towards grazing */
            assert_true(g < h);
        assert_true(g < gns);
        double loss = 1.0 - g / gns;
        if (mats[m] == BTF_SYNTH_STONE) {
            stone_loss = loss;
            assert_true(loss < 0.1); /* the easy case */
        } else {
            assert_true(loss > 0.05);
            /* shadowed texels exist: some are far darker than without */
            int dark = 0;
            for (size_t i = 0; i < count; i++)
                dark += graze[i] < 0.5f * graze_ns[i];
            assert_true(dark > (int)(count / 50));
        }
        if (mats[m] == BTF_SYNTH_WOOL) /* the hard case */
            assert_true(loss > 0.15 && loss > 3.0 * stone_loss);
        free(head);
        free(head_ns);
        free(graze);
        free(graze_ns);
        btf_synth_destroy(s);
    }
}

/* Masking and parallax: the grazing view differs from the head-on one under
 * the same light, and from its own rendering without parallax. */
static void test_masking(void **state) {
    (void)state;
    const int n = 32;
    const size_t count = (size_t)n * n * 3;
    const btf_synth_material mats[] = {BTF_SYNTH_WOOL, BTF_SYNTH_LEATHER, BTF_SYNTH_METAL};
    for (size_t m = 0; m < sizeof mats / sizeof mats[0]; m++) {
        btf_synth *s = make(mats[m], n, 9, 2);
        float *head = render(s, 0, 0, 30, 0, 0);
        float *head_np = render(s, 0, 0, 30, 0, BTF_SYNTH_NO_PARALLAX);
        float *graze = render(s, 75, 90, 30, 0, 0);
        float *graze_np = render(s, 75, 90, 30, 0, BTF_SYNTH_NO_PARALLAX);
        /* head-on, the view ray hits the texel's own column */
        assert_true(mean_abs_diff(head, head_np, count) < 1e-4);
        double d_view = mean_abs_diff(head, graze, count);
        double d_par = mean_abs_diff(graze, graze_np, count);
        double mu = mean(head, count);
        assert_true(d_view > 0.1 * mu);
        assert_true(d_par > 0.05 * mu);
        free(head);
        free(head_np);
        free(graze);
        free(graze_np);
        btf_synth_destroy(s);
    }
}

/* The truth is what the images show: evaluated directly it reproduces the
 * noiseless image, and the noisy one to within the noise. */
static void test_lafortune_truth(void **state) {
    (void)state;
    const int n = 32;
    const size_t texels = (size_t)n * n;
    btf_synth *s = make(BTF_SYNTH_LAFORTUNE, n, 21, 2);
    const float sigma = btf_synth_noise(s);
    assert_float_equal(sigma, BTF_SYNTH_DEFAULT_NOISE, 0.0f);
    float *params = malloc(texels * 15 * sizeof(float));
    const float views[][2] = {{0, 0}, {45, 120}, {75, 330}};
    const float lights[][2] = {{0, 0}, {30, 60}, {60, 200}, {75, 15}, {45, 270}, {15, 300}};
    int grazing = 0;
    for (size_t vi = 0; vi < sizeof views / sizeof views[0]; vi++) {
        btf_direction v = btf_direction_from_angles(views[vi][0], views[vi][1]);
        btf_error err = {0};
        assert_int_equal(btf_synth_lafortune_truth(s, &v, params, &err), BTF_OK);
        for (size_t t = 0; t < texels * 3; t++) {
            const float *p = params + t * 5;
            double len = sqrt((double)p[1] * p[1] + (double)p[2] * p[2] + (double)p[3] * p[3]);
            assert_float_equal(len, 1.0, 1e-5);
            assert_true(p[0] >= 0.1f && p[0] <= 0.9f);
            assert_true(p[4] >= 1.8f && p[4] <= 64.0f);
            double theta = acos(p[3]) * 57.29577951308232;
            if (theta > 61.0) { /* only the deliberate grazing lobes lean further */
                assert_true(theta > 66.0 && theta < 74.0);
                assert_true(p[4] > 30.0f && p[4] < 50.0f);
                grazing += vi == 0 && t % 3 == 0;
            }
        }
        double sq = 0.0, worst = 0.0;
        size_t used = 0;
        for (size_t li = 0; li < sizeof lights / sizeof lights[0]; li++) {
            btf_direction l = btf_direction_from_angles(lights[li][0], lights[li][1]);
            float *clean = render(s, views[vi][0], views[vi][1], lights[li][0], lights[li][1],
                                  BTF_SYNTH_NO_NOISE);
            float *noisy = render(s, views[vi][0], views[vi][1], lights[li][0], lights[li][1], 0);
            for (size_t t = 0; t < texels * 3; t++) {
                const float *p = params + t * 5;
                double du = p[1] * l.x + p[2] * l.y + p[3] * l.z;
                double truth = du > 0.0 ? p[0] * pow(du, p[4]) : 0.0;
                assert_float_equal(clean[t], truth, 1e-5 + 1e-4 * truth);
                double r = (double)noisy[t] - truth;
                assert_true(noisy[t] >= 0.0f);
                if (truth > 4.0 * sigma) { /* away from the clamp at zero */
                    sq += r * r;
                    used++;
                    if (fabs(r) > worst)
                        worst = fabs(r);
                }
            }
            free(clean);
            free(noisy);
        }
        double rms = sqrt(sq / (double)used);
        assert_true(used > 1000);
        assert_true(rms > 0.9 * sigma && rms < 1.1 * sigma);
        assert_true(worst < 6.5 * sigma);
    }
    /* a few percent of texels carry the grazing lobe */
    assert_true(grazing > (int)(texels / 100));
    assert_true(grazing < (int)(texels / 10));
    free(params);
    btf_synth_destroy(s);
}

static int count_substr(const char *text, const char *needle) {
    int k = 0;
    for (const char *p = text; (p = strstr(p, needle)) != NULL; p++)
        k++;
    return k;
}

/* The written dataset opens as a btfkit dataset of 81 x 81 images whose
 * pixels are the in-memory renders, with the truth beside them. */
static void test_dataset(void **state) {
    (void)state;
    const int n = 8;
    char *dir = btf_test_dir("synth_dataset");
    char *out = btf_test_path(dir, "laf");
    btf_synth_create_info info = {.material = BTF_SYNTH_LAFORTUNE,
                                  .size = n,
                                  .seed = 4,
                                  .threads = 2,
                                  .format = BTF_IMAGE_FORMAT_PNG};
    btf_synth *s = NULL;
    btf_error err = {0};
    assert_int_equal(btf_synth_create(&info, &s, &err), BTF_OK);
    btf_result r = btf_synth_write_dataset(s, out, &err);
    if (r != BTF_OK)
        fail_msg("write: %s", err.message);

    char *manifest = btf_test_path(out, BTF_DATASET_MANIFEST);
    char *text = btf_test_read_file(manifest, NULL);
    assert_non_null(text);
    assert_non_null(strstr(text, "btfkit-dataset 1\n"));
    assert_non_null(strstr(text, "\nmaterial lafortune\n"));
    assert_non_null(strstr(text, "\nseed 4\n"));
    assert_non_null(strstr(text, "\nnoise 0.005"));
    assert_non_null(strstr(text, "\ncolorspace srgb\n"));
    assert_int_equal(count_substr(text, "\nview "), 81);
    assert_int_equal(count_substr(text, "\nlight "), 81);
    free(text);

    btf_dataset_open_info oi = {.path = out};
    btf_dataset *ds = NULL;
    r = btf_dataset_open(&oi, &ds, &err);
    if (r != BTF_OK)
        fail_msg("open: %s", err.message);
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.layout, BTF_LAYOUT_BTFKIT);
    assert_int_equal(d.n_views, 81);
    assert_int_equal(d.n_lights, 81);
    assert_int_equal(d.n_missing, 0);
    assert_int_equal(d.width, n);
    assert_int_equal(d.height, n);
    assert_int_equal(d.sampling, BTF_SAMPLING_UBO2003);

    /* one view's pixels against the in-memory render (8-bit sRGB in the file);
     * the noise is keyed on the exact direction, so use the sampling's */
    btf_sampling dirs;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &dirs, &err), BTF_OK);
    const int view = 37;
    btf_view_data vd;
    assert_int_equal(btf_dataset_load_view(ds, view, &vd, &err), BTF_OK);
    int sv = btf_sampling_find(&dirs, vd.view_dir.theta_deg, vd.view_dir.phi_deg, 0.5f);
    assert_true(sv >= 0);
    float *img = malloc((size_t)n * n * 3 * sizeof(float));
    for (int l = 0; l < vd.n_lights; l += 10) {
        int sl =
            btf_sampling_find(&dirs, vd.light_dirs[l].theta_deg, vd.light_dirs[l].phi_deg, 0.5f);
        assert_true(sl >= 0);
        assert_int_equal(btf_synth_render(s, &dirs.dirs[sv], &dirs.dirs[sl], 0, img, &err), BTF_OK);
        for (int t = 0; t < n * n; t++)
            for (int c = 0; c < 3; c++) {
                float want = img[t * 3 + c];
                float got = vd.samples[((size_t)t * 3 + c) * vd.n_lights + l];
                float enc = btf_linear_to_srgb(want); /* PNG clamps to [0, 1] */
                assert_float_equal(btf_linear_to_srgb(got), enc, 0.51f / 255.0f);
            }
    }
    free(img);

    /* the truth file holds the parameters the images were made from */
    char *truth = btf_test_path(out, "truth.exr");
    int views[1] = {sv};
    btf_material_read_info ri = {.path = truth, .views = views, .n_views = 1};
    btf_material mat;
    r = btf_material_read(&ri, &mat, &err);
    if (r != BTF_OK)
        fail_msg("truth: %s", err.message);
    assert_int_equal(mat.model, BTF_MODEL_LAFORTUNE);
    assert_int_equal(mat.lobes, 1);
    assert_int_equal(mat.n_views, 81);
    assert_int_equal(mat.width, n);
    assert_non_null(mat.params[sv]);
    float *params = malloc((size_t)n * n * 15 * sizeof(float));
    assert_int_equal(btf_synth_lafortune_truth(s, &dirs.dirs[sv], params, &err), BTF_OK);
    for (int i = 0; i < n * n * 15; i++)
        assert_float_equal(mat.params[sv][i], params[i], 1e-6f);
    btf_sampling_free(&dirs);
    free(params);
    btf_material_free(&mat);
    btf_view_data_free(&vd);
    btf_dataset_close(ds);
    btf_synth_destroy(s);
    btf_test_system("rm -rf '%s'", dir); /* 6561 files: do not leave them behind */
    free(truth);
    free(manifest);
    free(out);
    free(dir);
}

static int cli(const char *args, const char *log) {
    return btf_test_system("'%s' synth %s >'%s' 2>&1", btf_test_cli(), args, log);
}

static void assert_log_has(const char *log, const char *needle) {
    char *text = btf_test_read_file(log, NULL);
    assert_non_null(text);
    if (!strstr(text, needle))
        fail_msg("expected '%s' in: %s", needle, text);
    free(text);
}

static void test_cli(void **state) {
    (void)state;
    char *dir = btf_test_dir("synth_cli");
    char *log = btf_test_path(dir, "log.txt");
    char args[4096];
    assert_int_equal(cli("--help", log), 0);
    assert_log_has(log, "examples:");

    const struct {
        const char *args, *names;
    } usage[] = {
        {"", "--material"},
        {"--material wool", "--out"},
        {"--material velvet --out x", "velvet"},
        {"--material wool --out x --size abc", "--size"},
        {"--material wool --out x --size 0", "--size"},
        {"--material wool --out x --threads 0", "--threads"},
        {"--material wool --out x --seed -3", "--seed"},
        {"--material wool --out x --format jpg", "--format"},
        {"--material wool --out x --sampling bonn", "--sampling"},
        {"--material wool --out x --noise 0.01", "--noise"},
        {"--material lafortune --out x --noise -1", "--noise"},
        {"--material wool --out x --frobnicate", "--frobnicate"},
        {"--material wool --out", "--out"},
        {"--contact-sheet x.png --material wool", "--contact-sheet"},
    };
    for (size_t i = 0; i < sizeof usage / sizeof usage[0]; i++) {
        int rc = cli(usage[i].args, log);
        if (rc != 2)
            fail_msg("'btf synth %s' exited %d, expected 2", usage[i].args, rc);
        assert_log_has(log, usage[i].names);
    }

    /* a runtime error names the path: the output is a regular file */
    char *file = btf_test_path(dir, "not-a-dir");
    assert_int_equal(btf_test_write_file(file, "x", 1), 0);
    snprintf(args, sizeof args, "--material stone --size 4 --out '%s' --quiet", file);
    assert_int_equal(cli(args, log), 1);
    assert_log_has(log, file);

    /* the contact sheet is one PNG with a row per material */
    char *sheet = btf_test_path(dir, "sheet.png");
    snprintf(args, sizeof args, "--contact-sheet '%s' --size 8 --threads 2", sheet);
    assert_int_equal(cli(args, log), 0);
    btf_image_load_info li = {.path = sheet};
    btf_image img;
    btf_error err = {0};
    assert_int_equal(btf_image_load(&li, &img, &err), BTF_OK);
    assert_true(img.width > 5 * 8 && img.height > BTF_SYNTH_MATERIAL_COUNT * 8);
    btf_image_free(&img);
    free(sheet);
    free(file);
    free(log);
    free(dir);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_names),           cmocka_unit_test(test_bad_arguments),
        cmocka_unit_test(test_determinism),     cmocka_unit_test(test_threads_identical),
        cmocka_unit_test(test_physical_sanity), cmocka_unit_test(test_shadows),
        cmocka_unit_test(test_masking),         cmocka_unit_test(test_lafortune_truth),
        cmocka_unit_test(test_dataset),         cmocka_unit_test(test_cli),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
