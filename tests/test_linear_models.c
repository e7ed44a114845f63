/* PTM and HSH baselines: exact recovery on data from their own basis, the HSH
 * basis orthonormal on the hemisphere, degenerate light sets, errors. */
#include "btf/btf_model.h"
#include "test_util.h"

#include <math.h>
#include <string.h>

static float eval(btf_model_kind model, const float *c, const btf_direction *d) {
    return model == BTF_MODEL_PTM ? btf_ptm_eval(c, d->x, d->y, d->z)
                                  : btf_hsh_eval(c, d->x, d->y, d->z);
}

static void exact_on_own_basis(btf_model_kind model, int p) {
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    btf_linear_fitter *f;
    assert_int_equal(btf_linear_fitter_create(model, s.dirs, s.count, NULL, &f, NULL), BTF_OK);
    uint64_t rng = 21;
    for (int rep = 0; rep < 20; rep++) {
        float truth[9], got[9], y[81];
        for (int k = 0; k < p; k++)
            truth[k] = (float)(2.0 * rng_uniform(&rng) - 1.0);
        for (int i = 0; i < 81; i++)
            y[i] = eval(model, truth, &s.dirs[i]);
        btf_linear_fitter_fit(f, y, got);
        for (int k = 0; k < p; k++)
            assert_float_equal(got[k], truth[k], 2e-4);
        for (int i = 0; i < 81; i++)
            assert_float_equal(eval(model, got, &s.dirs[i]), y[i], 1e-5);
    }
    btf_linear_fitter_destroy(f);
    btf_sampling_free(&s);
}

static void test_ptm_exact(void **state) {
    (void)state;
    exact_on_own_basis(BTF_MODEL_PTM, BTF_PTM_COEFFS);
    const float a[6] = {1, 2, 3, 4, 5, 6};
    /* a0 lu^2 + a1 lv^2 + a2 lu lv + a3 lu + a4 lv + a5 */
    assert_float_equal(btf_ptm_eval(a, 0.5f, -0.25f, 0.8f),
                       0.25f + 2 * 0.0625f - 3 * 0.125f + 2.0f - 1.25f + 6.0f, 1e-6f);
}

static void test_hsh_exact(void **state) {
    (void)state;
    exact_on_own_basis(BTF_MODEL_HSH, BTF_HSH_COEFFS);
}

static void test_hsh_orthonormal(void **state) {
    (void)state;
    /* midpoint rule over the hemisphere, d omega = sin theta d theta d phi */
    const int nt = 300, np = 300;
    const double pi = 3.14159265358979323846;
    double gram[81] = {0};
    for (int a = 0; a < nt; a++) {
        double th = (a + 0.5) * (pi / 2) / nt;
        for (int b = 0; b < np; b++) {
            double ph = (b + 0.5) * 2 * pi / np;
            double w = sin(th) * (pi / 2 / nt) * (2 * pi / np), h[9];
            btf_linear_basis(BTF_MODEL_HSH, (float)(sin(th) * cos(ph)), (float)(sin(th) * sin(ph)),
                             (float)cos(th), h);
            for (int k = 0; k < 9; k++)
                for (int l = 0; l < 9; l++)
                    gram[k * 9 + l] += w * h[k] * h[l];
        }
    }
    for (int k = 0; k < 9; k++)
        for (int l = 0; l < 9; l++)
            if (fabs(gram[k * 9 + l] - (k == l)) > 2e-3)
                fail_msg("HSH <H%d, H%d> = %g", k, l, gram[k * 9 + l]);
    double h[9];
    assert_int_equal(btf_linear_basis(BTF_MODEL_LAFORTUNE, 0, 0, 1, h), 0);
    /* at the pole only the m = 0 functions are non-zero */
    assert_int_equal(btf_linear_basis(BTF_MODEL_HSH, 0, 0, 1, h), 9);
    assert_float_equal(h[1], 0.0, 1e-12);
    assert_float_equal(h[3], 0.0, 1e-12);
    assert_float_equal(h[8], 0.0, 1e-12);
    assert_float_equal(h[0], 1.0 / sqrt(2 * pi), 1e-9);
}

static void test_degenerate_lights(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    btf_linear_fitter *f;
    btf_error err = {0};
    assert_int_equal(btf_linear_fitter_create(BTF_MODEL_PTM, s.dirs, 5, NULL, &f, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "5 light directions for 6 coefficients"));
    assert_int_equal(btf_linear_fitter_create(BTF_MODEL_HSH, s.dirs, 8, NULL, &f, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_linear_fitter_create(BTF_MODEL_LAFORTUNE, s.dirs, 81, NULL, &f, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    /* one direction repeated, and lights in one half-plane: finite, and as
     * good as the basis allows on the samples */
    btf_direction same[20], half[81];
    int nh = 0;
    for (int i = 0; i < 20; i++)
        same[i] = s.dirs[7];
    for (int i = 0; i < 81; i++)
        if (s.dirs[i].x >= 0.0f)
            half[nh++] = s.dirs[i];
    float y[81], c[9];
    for (int m = 0; m < 2; m++) {
        btf_model_kind model = m ? BTF_MODEL_HSH : BTF_MODEL_PTM;
        assert_int_equal(btf_linear_fitter_create(model, same, 20, NULL, &f, NULL), BTF_OK);
        for (int i = 0; i < 20; i++)
            y[i] = 0.25f;
        btf_linear_fitter_fit(f, y, c);
        for (int k = 0; k < 9 && k < (m ? 9 : 6); k++)
            assert_true(isfinite(c[k]));
        assert_float_equal(eval(model, c, &same[0]), 0.25f, 1e-3f);
        btf_linear_fitter_destroy(f);
        assert_int_equal(btf_linear_fitter_create(model, half, nh, NULL, &f, NULL), BTF_OK);
        /* half the hemisphere still determines every coefficient */
        const float truth[9] = {0.3f, -0.2f, 0.1f, 0.5f, -0.4f, 0.25f, 0.05f, -0.15f, 0.2f};
        for (int i = 0; i < nh; i++)
            y[i] = eval(model, truth, &half[i]);
        btf_linear_fitter_fit(f, y, c);
        for (int k = 0; k < (m ? 9 : 6); k++)
            assert_float_equal(c[k], truth[k], 1e-3f);
        btf_linear_fitter_destroy(f);
    }
    btf_sampling_free(&s);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_ptm_exact),
        cmocka_unit_test(test_hsh_exact),
        cmocka_unit_test(test_hsh_orthonormal),
        cmocka_unit_test(test_degenerate_lights),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
