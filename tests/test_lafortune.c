/* Lafortune lobes: evaluation, analytic derivatives against finite
 * differences, the data-driven start, and recovery of known lobes (normal,
 * grazing, two lobes) from clean and noisy samples on the UBO2003 lights. */
#include "btf/btf_model.h"
#include "model/model_internal.h"
#include "test_util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static void lobe(float *p, float rho, float theta_deg, float phi_deg, float n) {
    btf_direction d = btf_direction_from_angles(theta_deg, phi_deg);
    p[0] = rho;
    p[1] = d.x;
    p[2] = d.y;
    p[3] = d.z;
    p[4] = n;
}

static void sample(const btf_sampling *s, const float *params, int lobes, float *y) {
    for (int i = 0; i < s->count; i++)
        y[i] = btf_lafortune_eval(params, lobes, s->dirs[i].x, s->dirs[i].y, s->dirs[i].z);
}

static double chi2_of(const btf_sampling *s, const float *params, int lobes, const float *y) {
    double c = 0.0;
    for (int i = 0; i < s->count; i++) {
        double m = 0.0;
        for (int j = 0; j < lobes; j++) {
            const float *p = params + 5 * j;
            double cs = (double)p[1] * s->dirs[i].x + (double)p[2] * s->dirs[i].y +
                        (double)p[3] * s->dirs[i].z;
            if (cs > 0.0)
                m += p[0] * pow(cs, p[4]);
        }
        double r = (double)y[i] - m;
        c += r * r;
    }
    return c;
}

/* atan2 of |a x b| and a.b: acos loses all precision near zero angles */
static double angle_deg(const float *a, const float *b) {
    double cx = (double)a[1] * b[2] - (double)a[2] * b[1];
    double cy = (double)a[2] * b[0] - (double)a[0] * b[2];
    double cz = (double)a[0] * b[1] - (double)a[1] * b[0];
    double dot = (double)a[0] * b[0] + (double)a[1] * b[1] + (double)a[2] * b[2];
    return atan2(sqrt(cx * cx + cy * cy + cz * cz), dot) * 57.29577951308232;
}

static void test_eval(void **state) {
    (void)state;
    float p[10];
    lobe(p, 2.0f, 0.0f, 0.0f, 3.0f);
    assert_float_equal(btf_lafortune_eval(p, 1, 0, 0, 1), 2.0f, 1e-6f);
    float c = cosf(0.5f);
    assert_float_equal(btf_lafortune_eval(p, 1, sinf(0.5f), 0, c), 2.0f * c * c * c, 1e-6f);
    /* behind the lobe: zero, never NaN from pow of a negative base */
    assert_float_equal(btf_lafortune_eval(p, 1, 0, 0, -1), 0.0f, 0.0f);
    p[4] = 2.5f;
    assert_float_equal(btf_lafortune_eval(p, 1, 1, 0, -0.2f), 0.0f, 0.0f);
    lobe(p + 5, 0.5f, 90.0f, 0.0f, 1.0f);
    assert_float_equal(btf_lafortune_eval(p, 2, 1, 0, 0), 0.5f, 1e-6f);
    assert_string_equal(btf_lm_stop_name(BTF_LM_STOP_CONVERGED), "converged");
    assert_string_equal(btf_lm_stop_name(BTF_LM_STOP_MAX_ITER), "max-iter");
    btf_lm_settings s = btf_lm_settings_resolve(NULL);
    assert_int_equal(s.max_iterations, BTF_LM_DEFAULT_MAX_ITERATIONS);
    assert_true(s.n_min == BTF_LM_DEFAULT_N_MIN && s.n_max == BTF_LM_DEFAULT_N_MAX);
}

/* Values at d = normalize(d0 + a e1 + b e2) and n = exp(m), for finite differences. */
static void values_at(btf_lafortune_fitter *f, const btf__laf_state *st, const btf__laf_eval *ev0,
                      int j, int q, double h, double *out) {
    btf__laf_state t = *st;
    double dd[3];
    for (int k = 0; k < 3; k++)
        dd[k] =
            st->d[j][k] + (q == 0 ? h * ev0->e1[j][k] : 0.0) + (q == 1 ? h * ev0->e2[j][k] : 0.0);
    double len = sqrt(dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2]);
    for (int k = 0; k < 3; k++)
        t.d[j][k] = dd[k] / len;
    if (q == 2)
        t.m[j] += h;
    btf__laf_evaluate(f, &t, &f->ev[1]);
    memcpy(out, f->ev[1].g + (size_t)j * f->n, sizeof(double) * (size_t)f->n);
}

static void test_derivatives(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    btf_lafortune_fitter_info fi = {.dirs = s.dirs, .n_dirs = s.count, .lobes = 2};
    btf_lafortune_fitter *f;
    assert_int_equal(btf_lafortune_fitter_create(&fi, &f, NULL), BTF_OK);
    uint64_t rng = 7;
    for (int trial = 0; trial < 50; trial++) {
        btf__laf_state st;
        memset(&st, 0, sizeof st);
        st.lobes = 2;
        for (int j = 0; j < 2; j++) {
            btf_direction d = btf_direction_from_angles((float)(80.0 * rng_uniform(&rng)),
                                                        (float)(360.0 * rng_uniform(&rng)));
            /* unit in double: a float-rounded direction would be renormalised by the
             * perturbation and swamp the difference quotient */
            double len = sqrt((double)d.x * d.x + (double)d.y * d.y + (double)d.z * d.z);
            st.d[j][0] = d.x / len;
            st.d[j][1] = d.y / len;
            st.d[j][2] = d.z / len;
            st.m[j] = log(0.6 + 100.0 * rng_uniform(&rng));
        }
        for (int i = 0; i < f->n; i++)
            f->y[i] = rng_uniform(&rng);
        btf__laf_evaluate(f, &st, &f->ev[0]);
        btf__laf_eval ev0 = f->ev[0];
        double *plus = malloc(sizeof(double) * (size_t)f->n);
        double *minus = malloc(sizeof(double) * (size_t)f->n);
        for (int j = 0; j < 2; j++)
            for (int q = 0; q < 3; q++) {
                const double h = 1e-6;
                values_at(f, &st, &ev0, j, q, h, plus);
                values_at(f, &st, &ev0, j, q, -h, minus);
                const double *an = ev0.dg + (size_t)(j * 3 + q) * f->n;
                for (int i = 0; i < f->n; i++) {
                    double fd = (plus[i] - minus[i]) / (2 * h);
                    double scale = fabs(fd) + fabs(an[i]) + 1e-6;
                    if (fabs(fd - an[i]) > 1e-4 * scale)
                        fail_msg("lobe %d param %d sample %d: analytic %.9g, finite diff %.9g, n "
                                 "%g g %g",
                                 j, q, i, an[i], fd, exp(st.m[j]), ev0.g[(size_t)j * f->n + i]);
                }
            }
        free(plus);
        free(minus);
        /* the values themselves are the model the shader evaluates */
        for (int i = 0; i < f->n; i++) {
            double c =
                st.d[0][0] * s.dirs[i].x + st.d[0][1] * s.dirs[i].y + st.d[0][2] * s.dirs[i].z;
            double want = c > 0 ? pow(c, exp(st.m[0])) : 0.0;
            assert_true(fabs(ev0.g[i] - want) <= 1e-9 * (1 + want));
        }
        assert_true(isfinite(st.chi2));
    }
    btf_lafortune_fitter_destroy(f);
    btf_sampling_free(&s);
}

static void recover(const btf_sampling *s, float rho, float theta, float phi, float n, double noise,
                    uint64_t seed) {
    float truth[5], y[81];
    lobe(truth, rho, theta, phi, n);
    sample(s, truth, 1, y);
    uint64_t rng = seed;
    for (int i = 0; i < s->count; i++)
        y[i] += (float)(noise * rho * rng_gauss(&rng));
    btf_lafortune_fit fit;
    btf_error err = {0};
    assert_int_equal(btf_lafortune_fit_samples(y, s->dirs, s->count, 1, NULL, &fit, &err), BTF_OK);
    assert_true(fit.chi2_end <= fit.chi2_start);
    double c_true = chi2_of(s, truth, 1, y);
    double c_fit = chi2_of(s, fit.params, 1, y);
    assert_true(fabs(c_fit - fit.chi2_end) <= 1e-6 * (c_fit + 1e-30));
    double ang = angle_deg(fit.params + 1, truth + 1);
    if (noise == 0.0) {
        if (!(c_fit <= 1e-10 * rho * rho))
            fail_msg("clean lobe theta %g n %g: chi2 %g (stop %s, %d iterations)", theta, n, c_fit,
                     btf_lm_stop_name(fit.stop), fit.iterations);
        assert_true(ang < 0.01);
        assert_float_equal(fit.params[0], rho, 1e-4 * rho);
        assert_float_equal(fit.params[4], n, 1e-3 * n);
    } else {
        /* the truth is one feasible point: the least-squares fit must not be worse */
        if (!(c_fit <= c_true * (1.0 + 1e-6)))
            fail_msg("noisy lobe theta %g n %g: chi2 %g above the truth's %g (stop %s)", theta, n,
                     c_fit, c_true, btf_lm_stop_name(fit.stop));
        assert_true(ang < 3.0);
        assert_true(fabs(fit.params[4] - n) < 0.25 * n);
    }
}

static void test_recovery(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    recover(&s, 0.8f, 30.0f, 40.0f, 12.0f, 0.0, 1);
    recover(&s, 0.5f, 0.0f, 0.0f, 1.0f, 0.0, 2);
    recover(&s, 2.0f, 52.0f, 200.0f, 80.0f, 0.0, 3);
    /* grazing: peak between the 60 and 75 degree rings, narrow */
    recover(&s, 1.0f, 70.0f, 10.0f, 40.0f, 0.0, 4);
    recover(&s, 1.0f, 72.0f, 97.0f, 40.0f, 0.0, 5);
    for (int k = 0; k < 20; k++) {
        recover(&s, 0.8f, 30.0f, 40.0f + 7.0f * k, 12.0f, 0.01, 100 + k);
        recover(&s, 1.0f, 70.0f, 3.0f + 17.0f * k, 40.0f, 0.01, 200 + k);
    }
    btf_sampling_free(&s);
}

static void test_two_lobes(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    float truth[10], y[81];
    lobe(truth, 0.3f, 0.0f, 0.0f, 1.0f);
    lobe(truth + 5, 1.0f, 45.0f, 120.0f, 30.0f);
    sample(&s, truth, 2, y);
    btf_lafortune_fit one, two;
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, s.count, 1, NULL, &one, NULL), BTF_OK);
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, s.count, 2, NULL, &two, NULL), BTF_OK);
    assert_int_equal(two.lobes, 2);
    assert_true(two.chi2_end <= two.chi2_start);
    assert_true(two.chi2_end < 1e-3 * one.chi2_end);
    double yy = 0;
    for (int i = 0; i < 81; i++)
        yy += (double)y[i] * y[i];
    assert_true(two.chi2_end < 1e-8 * yy);
    for (int k = 0; k < 10; k++)
        assert_true(isfinite(two.params[k]));
    btf_sampling_free(&s);
}

static void test_rejections(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    float y[81] = {0};
    btf_lafortune_fit fit;
    btf_error err = {0};
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 3, 1, NULL, &fit, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "3 light directions"));
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 7, 2, NULL, &fit, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 81, 5, NULL, &fit, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 4, 1, NULL, &fit, &err), BTF_OK);
    y[17] = NAN;
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 81, 1, NULL, &fit, &err),
                     BTF_ERROR_BAD_VALUE);
    assert_non_null(strstr(err.message, "sample 17 is NaN"));
    y[17] = INFINITY;
    assert_int_equal(btf_lafortune_fit_samples(y, s.dirs, 81, 1, NULL, &fit, &err),
                     BTF_ERROR_BAD_VALUE);
    assert_non_null(strstr(err.message, "infinite"));
    btf_sampling_free(&s);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_eval),       cmocka_unit_test(test_derivatives),
        cmocka_unit_test(test_recovery),   cmocka_unit_test(test_two_lobes),
        cmocka_unit_test(test_rejections),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
