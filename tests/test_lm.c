/* The Levenberg-Marquardt at the edges: every case asserts finite parameters,
 * chi2_end <= chi2_start and no worse than the zero model; plus the measured
 * claim that the default tolerances reach the true residual on grazing lobes. */
#include "btf/btf_model.h"
#include "model/model_internal.h"
#include "test_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static btf_sampling ubo(void) {
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    return s;
}

static void lobe(float *p, float rho, float theta_deg, float phi_deg, float n) {
    btf_direction d = btf_direction_from_angles(theta_deg, phi_deg);
    p[0] = rho;
    p[1] = d.x;
    p[2] = d.y;
    p[3] = d.z;
    p[4] = n;
}

/* Fits y with 1 and 2 lobes and checks what every fit must satisfy. */
static void check_sane(const btf_direction *dirs, int n, const float *y, const char *what) {
    double yy = 0.0;
    for (int i = 0; i < n; i++)
        yy += (double)y[i] * y[i];
    for (int lobes = 1; lobes <= 2; lobes++) {
        btf_lafortune_fit fit;
        btf_error err = {0};
        btf_result r = btf_lafortune_fit_samples(y, dirs, n, lobes, NULL, &fit, &err);
        if (r != BTF_OK)
            fail_msg("%s, %d lobes: %s", what, lobes, err.message);
        for (int k = 0; k < 5 * lobes; k++)
            if (!isfinite(fit.params[k]))
                fail_msg("%s, %d lobes: parameter %d is not finite", what, lobes, k);
        for (int j = 0; j < lobes; j++) {
            const float *p = fit.params + 5 * j;
            assert_true(p[0] >= 0.0f);
            assert_true(p[4] >= BTF_LM_DEFAULT_N_MIN * 0.999f &&
                        p[4] <= BTF_LM_DEFAULT_N_MAX * 1.001f);
            double len = sqrt((double)p[1] * p[1] + (double)p[2] * p[2] + (double)p[3] * p[3]);
            assert_true(fabs(len - 1.0) < 1e-5);
        }
        assert_true(isfinite(fit.chi2_start) && isfinite(fit.chi2_end));
        if (!(fit.chi2_end <= fit.chi2_start))
            fail_msg("%s, %d lobes: chi2 %g above the start's %g", what, lobes, fit.chi2_end,
                     fit.chi2_start);
        if (!(fit.chi2_end <= yy * (1.0 + 1e-6) + 1e-30))
            fail_msg("%s, %d lobes: chi2 %g above the zero model's %g", what, lobes, fit.chi2_end,
                     yy);
        assert_true(fit.stop > BTF_LM_STOP_NONE && fit.stop < BTF_LM_STOP_COUNT);
        for (int i = 0; i < n; i++)
            assert_true(
                isfinite(btf_lafortune_eval(fit.params, lobes, dirs[i].x, dirs[i].y, dirs[i].z)));
    }
}

static void test_zero_constant_spike(void **state) {
    (void)state;
    btf_sampling s = ubo();
    float y[81] = {0};
    check_sane(s.dirs, 81, y, "all zero");
    btf_lafortune_fit fit;
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 81, 1, NULL, &fit, NULL), BTF_OK);
    assert_int_equal(fit.stop, BTF_LM_STOP_TRIVIAL);
    assert_true(fit.params[0] == 0.0f && fit.chi2_end == 0.0);
    for (int i = 0; i < 81; i++)
        y[i] = -0.01f * (float)(i % 3);
    check_sane(s.dirs, 81, y, "all non-positive");
    for (int i = 0; i < 81; i++)
        y[i] = 0.5f;
    check_sane(s.dirs, 81, y, "constant");
    /* a constant is best served by the flattest lobe on the normal */
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 81, 1, NULL, &fit, NULL), BTF_OK);
    assert_true(fit.params[4] < 1.0f && fit.params[3] > 0.9f);
    assert_true(fit.chi2_end < 0.25 * 81 * 0.25);
    for (int spike = 0; spike < 81; spike += 16) {
        memset(y, 0, sizeof y);
        y[spike] = 1.0f;
        check_sane(s.dirs, 81, y, "one spike");
        assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 81, 1, NULL, &fit, NULL), BTF_OK);
        /* the narrowest lobe on the spike explains nearly all of it */
        assert_true(fit.chi2_end < 0.05);
    }
    btf_sampling_free(&s);
}

static void test_saturated_and_range(void **state) {
    (void)state;
    btf_sampling s = ubo();
    float p[5], y[81];
    lobe(p, 3.0f, 20.0f, 50.0f, 5.0f);
    for (int i = 0; i < 81; i++) {
        float v = btf_lafortune_eval(p, 1, s.dirs[i].x, s.dirs[i].y, s.dirs[i].z);
        y[i] = v > 1.0f ? 1.0f : v;
    }
    check_sane(s.dirs, 81, y, "saturated");
    for (int i = 0; i < 81; i++)
        y[i] = 1.0f;
    check_sane(s.dirs, 81, y, "all saturated");
    uint64_t rng = 11;
    for (int rep = 0; rep < 20; rep++) {
        for (int i = 0; i < 81; i++)
            y[i] = (float)pow(10.0, -6.0 + 12.0 * rng_uniform(&rng));
        check_sane(s.dirs, 81, y, "1e-6 to 1e6");
        /* and a tidy lobe scaled to 1e6 and 1e-6 */
        lobe(p, rep % 2 ? 1e6f : 1e-6f, 40.0f, 10.0f * rep, 20.0f);
        for (int i = 0; i < 81; i++)
            y[i] = btf_lafortune_eval(p, 1, s.dirs[i].x, s.dirs[i].y, s.dirs[i].z);
        check_sane(s.dirs, 81, y, "scaled lobe");
        btf_lafortune_fit fit;
        assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 81, 1, NULL, &fit, NULL), BTF_OK);
        assert_float_equal(fit.params[0], p[0], 1e-3 * p[0]);
        assert_float_equal(fit.params[4], 20.0f, 0.02f);
    }
    btf_sampling_free(&s);
}

static void test_half_plane_and_duplicates(void **state) {
    (void)state;
    btf_sampling s = ubo();
    btf_direction half[81];
    int nh = 0;
    for (int i = 0; i < 81; i++)
        if (s.dirs[i].y >= 0.0f)
            half[nh++] = s.dirs[i];
    assert_true(nh > 8 && nh < 81);
    float p[5], y[200];
    uint64_t rng = 5;
    for (int rep = 0; rep < 10; rep++) {
        /* lobes inside and outside the lit half */
        lobe(p, 1.0f, 10.0f + 6.0f * rep, rep % 2 ? 90.0f : 270.0f, 3.0f + 5.0f * rep);
        for (int i = 0; i < nh; i++)
            y[i] = btf_lafortune_eval(p, 1, half[i].x, half[i].y, half[i].z) +
                   0.01f * (float)rng_gauss(&rng);
        check_sane(half, nh, y, "lights in one half-plane");
    }
    /* every light twice, the copies disagreeing by noise */
    btf_direction dup[162];
    lobe(p, 1.0f, 35.0f, 80.0f, 15.0f);
    for (int i = 0; i < 162; i++) {
        dup[i] = s.dirs[i % 81];
        y[i] =
            btf_lafortune_eval(p, 1, dup[i].x, dup[i].y, dup[i].z) + 0.02f * (float)rng_gauss(&rng);
    }
    check_sane(dup, 162, y, "duplicated directions");
    btf_lafortune_fit fit;
    assert_int_equal(btf_lafortune_fit_samples(y, dup, 162, 1, NULL, &fit, NULL), BTF_OK);
    assert_float_equal(fit.params[4], 15.0f, 3.0f);
    /* one direction only, repeated: nothing but rho is determined */
    btf_direction same[12];
    for (int i = 0; i < 12; i++) {
        same[i] = s.dirs[30];
        y[i] = 0.3f + 0.01f * (float)i;
    }
    check_sane(same, 12, y, "one direction repeated");
    /* lights below the horizon and grazing only */
    btf_direction low[24];
    for (int i = 0; i < 24; i++) {
        low[i] = btf_direction_from_angles(i < 12 ? 89.0f : 95.0f, 15.0f * (float)i);
        y[i] = (float)rng_uniform(&rng);
    }
    check_sane(low, 24, y, "horizon lights");
    btf_sampling_free(&s);
}

static void test_settings_and_stops(void **state) {
    (void)state;
    btf_sampling s = ubo();
    float p[5], y[81];
    lobe(p, 0.7f, 50.0f, 30.0f, 25.0f);
    uint64_t rng = 3;
    for (int i = 0; i < 81; i++)
        y[i] = btf_lafortune_eval(p, 1, s.dirs[i].x, s.dirs[i].y, s.dirs[i].z) +
               0.01f * (float)rng_gauss(&rng);
    btf_lm_settings one = {.max_iterations = 1};
    btf_lafortune_fit fit;
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 81, 1, &one, &fit, NULL), BTF_OK);
    assert_int_equal(fit.iterations, 1);
    assert_true(fit.chi2_end <= fit.chi2_start);
    btf_lafortune_fit full;
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 81, 1, NULL, &full, NULL), BTF_OK);
    assert_int_equal(full.stop, BTF_LM_STOP_CONVERGED);
    assert_true(full.iterations > 1 && full.iterations < BTF_LM_DEFAULT_MAX_ITERATIONS);
    assert_true(full.chi2_end < fit.chi2_end);
    /* the exponent bounds are honoured */
    btf_lm_settings bounded = {.n_min = 2.0, .n_max = 8.0};
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 81, 1, &bounded, &fit, NULL), BTF_OK);
    assert_true(fit.params[4] >= 2.0f && fit.params[4] <= 8.0f + 1e-5f);
    assert_true(fit.chi2_end <= fit.chi2_start);
    /* a clean lobe, with tolerances tighter than the data's float precision, stops as exact */
    for (int i = 0; i < 81; i++) {
        /* in double: powf's rounding, amplified by n, would be above float precision */
        double c =
            (double)p[1] * s.dirs[i].x + (double)p[2] * s.dirs[i].y + (double)p[3] * s.dirs[i].z;
        y[i] = c > 0.0 ? (float)(p[0] * pow(c, p[4])) : 0.0f;
    }
    btf_lm_settings tight = {.ftol = 1e-14, .xtol = 1e-12};
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 81, 1, &tight, &fit, NULL), BTF_OK);
    assert_int_equal(fit.stop, BTF_LM_STOP_EXACT);
    for (int k = BTF_LM_STOP_NONE; k < BTF_LM_STOP_COUNT; k++)
        assert_string_not_equal(btf_lm_stop_name((btf_lm_stop)k), "unknown");
    btf_sampling_free(&s);
}

/* How many of `count` noisy grazing fits with `settings` end more than 1%
 * above the same fit driven to full convergence. */
static int grazing_worse(const btf_sampling *s, const btf_lm_settings *settings, int count,
                         double noise, double *mean_iters) {
    btf_lm_settings tight = {.ftol = 1e-15, .xtol = 1e-13, .max_iterations = 5000};
    btf_lafortune_fitter_info fi = {.dirs = s->dirs, .n_dirs = s->count, .settings = settings};
    btf_lafortune_fitter *f, *ft;
    assert_int_equal(btf_lafortune_fitter_create(&fi, &f, NULL), BTF_OK);
    fi.settings = &tight;
    assert_int_equal(btf_lafortune_fitter_create(&fi, &ft, NULL), BTF_OK);
    uint64_t rng = 99;
    int worse = 0;
    long iters = 0;
    for (int k = 0; k < count; k++) {
        float p[5], y[81];
        lobe(p, (float)(0.2 + rng_uniform(&rng)), (float)(65.0 + 10.0 * rng_uniform(&rng)),
             (float)(360.0 * rng_uniform(&rng)), (float)(30.0 + 20.0 * rng_uniform(&rng)));
        for (int i = 0; i < 81; i++)
            y[i] = btf_lafortune_eval(p, 1, s->dirs[i].x, s->dirs[i].y, s->dirs[i].z) +
                   (float)(noise * p[0] * rng_gauss(&rng));
        btf_lafortune_fit a, b;
        assert_int_equal(btf_lafortune_fitter_fit(f, y, &a, NULL), BTF_OK);
        assert_int_equal(btf_lafortune_fitter_fit(ft, y, &b, NULL), BTF_OK);
        iters += a.iterations;
        if (a.chi2_end > 1.01 * b.chi2_end)
            worse++;
    }
    btf_lafortune_fitter_destroy(f);
    btf_lafortune_fitter_destroy(ft);
    *mean_iters = (double)iters / count;
    return worse;
}

static void test_grazing_tolerances(void **state) {
    (void)state;
    btf_sampling s = ubo();
    const int count = 3000;
    double it_def, it_loose;
    int def = grazing_worse(&s, NULL, count, 0.03, &it_def);
    btf_lm_settings loose = {.ftol = 1e-2, .xtol = 1e-1};
    int lz = grazing_worse(&s, &loose, count, 0.03, &it_loose);
    printf("grazing lobes (peak 65-75 deg, n 30-50, 3%% noise), %d fits more than 1%% above "
           "the converged residual: defaults %d (%.2f iterations), ftol 1e-2 xtol 1e-1 %d "
           "(%.2f iterations)\n",
           count, def, it_def, lz, it_loose);
    /* at most 0.1%, the target of the speed work */
    assert_true(def <= count / 1000);
    assert_true(it_def < 20.0);
    btf_sampling_free(&s);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_zero_constant_spike),
        cmocka_unit_test(test_saturated_and_range),
        cmocka_unit_test(test_half_plane_and_duplicates),
        cmocka_unit_test(test_settings_and_stops),
        cmocka_unit_test(test_grazing_tolerances),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
