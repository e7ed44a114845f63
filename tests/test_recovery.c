/* Issue 3's recovery claim, end to end through the library: images rendered
 * from known per-texel Lafortune lobes plus Gaussian noise (btf synth
 * --material lafortune), fitted by btf_fit_view, reproduce the noiseless
 * images to within the added noise on at least 99.9% of texels. */
#include "btf/btf_material.h"
#include "btf/btf_model.h"
#include "btf/btf_synth.h"
#include "test_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { SIZE = 24 };

static void test_lafortune_recovery(void **state) {
    (void)state;
    btf_sampling ubo;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &ubo, NULL), BTF_OK);
    btf_synth_create_info si = {.material = BTF_SYNTH_LAFORTUNE, .size = SIZE, .seed = 7};
    btf_synth *synth = NULL;
    assert_int_equal(btf_synth_create(&si, &synth, NULL), BTF_OK);
    const float sigma = btf_synth_noise(synth);
    assert_true(sigma > 0.0f);

    const int n_l = ubo.count, texels = SIZE * SIZE;
    float *noisy = malloc(sizeof(float) * (size_t)texels * 3 * n_l);
    float *clean = malloc(sizeof(float) * (size_t)texels * 3 * n_l);
    float *img = malloc(sizeof(float) * (size_t)texels * 3);
    assert_non_null(noisy);
    assert_non_null(clean);
    assert_non_null(img);

    btf_material m;
    btf_material_create_info mi = {.model = BTF_MODEL_LAFORTUNE,
                                   .lobes = 1,
                                   .width = SIZE,
                                   .height = SIZE,
                                   .precision = BTF_PRECISION_FLOAT,
                                   .views = &ubo,
                                   .lights = &ubo};
    assert_int_equal(btf_material_create(&mi, &m, NULL), BTF_OK);

    /* a head-on, an oblique and a grazing view */
    const int views[] = {0, 40, 80};
    size_t within = 0, total = 0;
    double worst = 0.0;
    for (size_t k = 0; k < sizeof views / sizeof views[0]; k++) {
        int v = views[k];
        for (int l = 0; l < n_l; l++) {
            for (int pass = 0; pass < 2; pass++) {
                float *dst = pass ? clean : noisy;
                assert_int_equal(btf_synth_render(synth, &ubo.dirs[v], &ubo.dirs[l],
                                                  pass ? BTF_SYNTH_NO_NOISE : 0, img, NULL),
                                 BTF_OK);
                for (int t = 0; t < texels; t++)
                    for (int c = 0; c < 3; c++)
                        dst[((size_t)t * 3 + c) * n_l + l] = img[(size_t)t * 3 + c];
            }
        }
        btf_view_data data = {.view = v,
                              .width = SIZE,
                              .height = SIZE,
                              .n_lights = n_l,
                              .view_dir = ubo.dirs[v],
                              .light_dirs = ubo.dirs,
                              .samples = noisy};
        btf_fit_view_info fi = {.data = &data,
                                .material = &m,
                                .view = v,
                                .model = BTF_MODEL_LAFORTUNE,
                                .lobes = 1,
                                .threads = 2};
        btf_error err = {0};
        btf_result r = btf_fit_view(&fi, NULL, &err);
        if (r != BTF_OK)
            fail_msg("view %d: %s", v, err.message);
        /* per texel and channel: RMS over the lights of (fit - noiseless) */
        for (int t = 0; t < texels; t++)
            for (int c = 0; c < 3; c++) {
                const float *p = m.params[v] + ((size_t)t * 3 + c) * m.n_params;
                const float *truth = clean + ((size_t)t * 3 + c) * n_l;
                double sq = 0.0;
                for (int l = 0; l < n_l; l++) {
                    float y = btf_lafortune_eval(p, 1, ubo.dirs[l].x, ubo.dirs[l].y, ubo.dirs[l].z);
                    assert_true(isfinite(y));
                    sq += ((double)y - truth[l]) * ((double)y - truth[l]);
                }
                double rms = sqrt(sq / n_l);
                worst = fmax(worst, rms);
                within += rms <= sigma;
                total++;
            }
    }
    double share = (double)within / (double)total;
    printf("# recovery: %zu of %zu texel-channels within sigma %.4f of the noiseless images "
           "(%.3f%%), worst RMS %.4f\n",
           within, total, sigma, 100.0 * share, worst);
    assert_true(share >= 0.999);

    btf_material_free(&m);
    free(noisy);
    free(clean);
    free(img);
    btf_synth_destroy(synth);
    btf_sampling_free(&ubo);
}

/* The paper's claim on synthetic data (issue 3): on wool the polynomial
 * remap cuts the one-lobe error to at most 0.85x per channel; on stone it is
 * not worse. Three views of a 32x32 render, fitted once with the remap. */
static void remap_gain(btf_synth_material material, double *ratio) {
    btf_sampling ubo;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &ubo, NULL), BTF_OK);
    enum { S = 32 };
    btf_synth_create_info si = {.material = material, .size = S, .seed = 1, .threads = 2};
    btf_synth *synth = NULL;
    assert_int_equal(btf_synth_create(&si, &synth, NULL), BTF_OK);
    const int n_l = ubo.count, texels = S * S;
    float *samples = malloc(sizeof(float) * (size_t)texels * 3 * n_l);
    float *img = malloc(sizeof(float) * (size_t)texels * 3);
    assert_non_null(samples);
    assert_non_null(img);
    btf_material m;
    btf_material_create_info mi = {.model = BTF_MODEL_LAFORTUNE_POLY,
                                   .lobes = 1,
                                   .width = S,
                                   .height = S,
                                   .poly_degree = 4,
                                   .precision = BTF_PRECISION_FLOAT,
                                   .views = &ubo,
                                   .lights = &ubo};
    assert_int_equal(btf_material_create(&mi, &m, NULL), BTF_OK);
    double err_poly[3] = {0}, err_lobe[3] = {0};
    const int views[] = {0, 40, 80};
    for (size_t k = 0; k < 3; k++) {
        int v = views[k];
        for (int l = 0; l < n_l; l++) {
            assert_int_equal(btf_synth_render(synth, &ubo.dirs[v], &ubo.dirs[l], 0, img, NULL),
                             BTF_OK);
            for (int t = 0; t < texels; t++)
                for (int c = 0; c < 3; c++)
                    samples[((size_t)t * 3 + c) * n_l + l] = img[(size_t)t * 3 + c];
        }
        btf_view_data data = {.view = v,
                              .width = S,
                              .height = S,
                              .n_lights = n_l,
                              .view_dir = ubo.dirs[v],
                              .light_dirs = ubo.dirs,
                              .samples = samples};
        btf_fit_view_info fi = {.data = &data,
                                .material = &m,
                                .view = v,
                                .model = BTF_MODEL_LAFORTUNE_POLY,
                                .lobes = 1,
                                .poly_degree = 4,
                                .threads = 2};
        assert_int_equal(btf_fit_view(&fi, NULL, NULL), BTF_OK);
        for (int l = 0; l < n_l; l++)
            for (int t = 0; t < texels; t++)
                for (int c = 0; c < 3; c++) {
                    size_t i = ((size_t)t * 3 + c);
                    float meas = samples[i * n_l + l];
                    const float *p = m.params[v] + i * m.n_params;
                    float y = btf_lafortune_eval(p, 1, ubo.dirs[l].x, ubo.dirs[l].y, ubo.dirs[l].z);
                    size_t pi = ((size_t)v * n_l + l) * 3 + c;
                    float mm = btf_remap_eval(m.poly + pi * 5, 4, m.poly_range[2 * pi],
                                              m.poly_range[2 * pi + 1], y);
                    err_lobe[c] += fabs((double)y - meas);
                    err_poly[c] += fabs((double)mm - meas);
                }
    }
    for (int c = 0; c < 3; c++)
        ratio[c] = err_poly[c] / err_lobe[c];
    printf("# %s: laf-poly / 1-lobe MAE per channel %.3f %.3f %.3f\n",
           btf_synth_material_name(material), ratio[0], ratio[1], ratio[2]);
    btf_material_free(&m);
    free(samples);
    free(img);
    btf_synth_destroy(synth);
    btf_sampling_free(&ubo);
}

static void test_wool_remap_gain(void **state) {
    (void)state;
    double r[3];
    remap_gain(BTF_SYNTH_WOOL, r);
    for (int c = 0; c < 3; c++)
        assert_true(r[c] <= 0.85);
}

static void test_stone_remap_not_worse(void **state) {
    (void)state;
    double r[3];
    remap_gain(BTF_SYNTH_STONE, r);
    for (int c = 0; c < 3; c++)
        assert_true(r[c] <= 1.0);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_lafortune_recovery),
        cmocka_unit_test(test_wool_remap_gain),
        cmocka_unit_test(test_stone_remap_not_worse),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
