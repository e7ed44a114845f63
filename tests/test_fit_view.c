/* btf_fit_view on a small synthetic view: every model, the same result for
 * any thread count, the remap's gain, statistics, progress and the errors. */
#include "btf/btf_model.h"
#include "test_util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

enum { W = 16, H = 16, T = W * H };

typedef struct fixture {
    btf_sampling views, lights;
    btf_view_data data;
} fixture;

/* The synthetic view of btf_test_lobe_view as view 5; `distort` bends every
 * image by the same monotone curve, which the remap can undo and a lobe cannot. */
static void make_view(fixture *fx, int distort) {
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &fx->views, NULL), BTF_OK);
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &fx->lights, NULL), BTF_OK);
    btf_test_lobe_view(&fx->data, &fx->lights, 5, W, H, 1234, distort);
    fx->data.view_dir = fx->views.dirs[5];
}

static void free_fixture(fixture *fx) {
    free(fx->data.light_dirs);
    free(fx->data.samples);
    btf_sampling_free(&fx->views);
    btf_sampling_free(&fx->lights);
}

static void make_material(const fixture *fx, btf_model_kind model, int lobes, int degree,
                          btf_mapping_kind mapping, btf_material *m) {
    btf_material_create_info ci = {.model = model,
                                   .lobes = lobes,
                                   .width = W,
                                   .height = H,
                                   .poly_degree = degree,
                                   .mapping = mapping,
                                   .views = &fx->views,
                                   .lights = &fx->lights};
    btf_error err = {0};
    if (btf_material_create(&ci, m, &err) != BTF_OK)
        fail_msg("material: %s", err.message);
}

typedef struct progress_log {
    int calls;
    double last;
    int monotone;
} progress_log;

static void on_progress(void *user, double f) {
    progress_log *p = user;
    if (f < p->last)
        p->monotone = 0;
    p->last = f;
    p->calls++;
}

static void fit(const fixture *fx, btf_material *m, int threads, btf_fit_view_stats *st) {
    progress_log log = {.monotone = 1};
    btf_fit_view_info info = {.data = &fx->data,
                              .material = m,
                              .view = 5,
                              .model = m->model,
                              .lobes = m->lobes,
                              .poly_degree = m->poly_degree,
                              .mapping = m->mapping,
                              .threads = threads,
                              .progress = on_progress,
                              .progress_user = &log};
    btf_error err = {0};
    if (btf_fit_view(&info, st, &err) != BTF_OK)
        fail_msg("fit view: %s", err.message);
    assert_true(log.calls >= 1 && log.monotone);
    assert_float_equal(log.last, 1.0, 0.0);
}

static size_t param_floats(const btf_material *m) {
    return (size_t)T * 3 * (size_t)m->n_params;
}

static void check_invariance(btf_model_kind model, int lobes, int degree, int distort) {
    fixture fx;
    make_view(&fx, distort);
    btf_material a, b;
    make_material(&fx, model, lobes, degree, BTF_MAPPING_MEAN, &a);
    make_material(&fx, model, lobes, degree, BTF_MAPPING_MEAN, &b);
    btf_fit_view_stats sa, sb;
    fit(&fx, &a, 1, &sa);
    fit(&fx, &b, 3, &sb);
    assert_non_null(a.params[5]);
    assert_null(a.params[4]);
    assert_memory_equal(a.params[5], b.params[5], param_floats(&a) * sizeof(float));
    for (size_t i = 0; i < param_floats(&a); i++)
        assert_true(isfinite(a.params[5][i]));
    if (degree > 0) {
        size_t n = (size_t)a.n_views * (size_t)a.n_lights * 3;
        assert_memory_equal(a.poly, b.poly, n * (size_t)(degree + 1) * sizeof(float));
        assert_memory_equal(a.poly_range, b.poly_range, n * 2 * sizeof(float));
    }
    assert_true(sa.mae == sb.mae && sa.rmse == sb.rmse);
    assert_int_equal(sa.iterations_median, sb.iterations_median);
    assert_int_equal(sa.texels, T);
    assert_true(isfinite(sa.mae) && sa.mae > 0.0 && sa.rmse >= sa.mae);
    if (model == BTF_MODEL_LAFORTUNE || model == BTF_MODEL_LAFORTUNE_POLY) {
        size_t total = 0;
        for (int k = 0; k < BTF_LM_STOP_COUNT; k++)
            total += sa.stop_counts[k];
        assert_int_equal(total, 3 * T);
        assert_int_equal(sa.fits, 3 * T);
        assert_true(sa.iterations_median >= 1 && sa.iterations_p99 >= sa.iterations_median);
        print_message("model %d lobes %d: stops", model, lobes);
        for (int k = 0; k < BTF_LM_STOP_COUNT; k++)
            print_message(" %s %zu", btf_lm_stop_name((btf_lm_stop)k), sa.stop_counts[k]);
        print_message(", iterations median %d p99 %d\n", sa.iterations_median, sa.iterations_p99);
        assert_true(sa.stop_counts[BTF_LM_STOP_CONVERGED] + sa.stop_counts[BTF_LM_STOP_EXACT] >
                    3 * T * 95 / 100);
    }
    btf_material_free(&a);
    btf_material_free(&b);
    free_fixture(&fx);
}

static void test_thread_invariance(void **state) {
    (void)state;
    check_invariance(BTF_MODEL_LAFORTUNE, 1, 0, 0);
    check_invariance(BTF_MODEL_LAFORTUNE, 2, 0, 0);
    check_invariance(BTF_MODEL_LAFORTUNE_POLY, 1, 4, 1);
    check_invariance(BTF_MODEL_PTM, 0, 0, 0);
    check_invariance(BTF_MODEL_HSH, 0, 0, 0);
}

static void test_accuracy(void **state) {
    (void)state;
    fixture fx;
    make_view(&fx, 0);
    btf_material m;
    make_material(&fx, BTF_MODEL_LAFORTUNE, 1, 0, BTF_MAPPING_MEAN, &m);
    btf_fit_view_stats st;
    fit(&fx, &m, 2, &st);
    /* uniform noise of width 0.005 has a mean absolute value of 0.00125 */
    assert_true(st.mae < 0.0016);
    btf_material_free(&m);
    free_fixture(&fx);

    /* the distorted view: the remap must win over the bare lobe */
    make_view(&fx, 1);
    btf_material laf, hist, mean;
    make_material(&fx, BTF_MODEL_LAFORTUNE, 1, 0, BTF_MAPPING_MEAN, &laf);
    make_material(&fx, BTF_MODEL_LAFORTUNE_POLY, 1, 4, BTF_MAPPING_HISTOGRAM, &hist);
    make_material(&fx, BTF_MODEL_LAFORTUNE_POLY, 1, 4, BTF_MAPPING_MEAN, &mean);
    btf_fit_view_stats s0, s1, s2;
    fit(&fx, &laf, 2, &s0);
    fit(&fx, &hist, 2, &s1);
    fit(&fx, &mean, 2, &s2);
    print_message("distorted view MAE: laf %.5f, laf-poly histogram %.5f, mean %.5f\n", s0.mae,
                  s1.mae, s2.mae);
    assert_true(s2.mae < s0.mae);
    assert_true(s1.mae <= s0.mae * 1.05);
    assert_true(s2.seconds_poly > 0.0 && s0.seconds_poly == 0.0);
    /* the lobes are the same fit in all three */
    assert_memory_equal(laf.params[5], mean.params[5], param_floats(&laf) * sizeof(float));
    btf_material_free(&laf);
    btf_material_free(&hist);
    btf_material_free(&mean);
    free_fixture(&fx);
}

/* The shared lobe shape through btf_fit_view: the batched fitter (1 lobe)
 * and the scalar one (2 lobes), thread-invariant, one direction and
 * exponent in the three channels, one fit per texel in the statistics, and
 * at half precision no rho above the largest half even where the data would
 * want it (samples of 1e5). */
static void test_shared_shape(void **state) {
    (void)state;
    for (int lobes = 1; lobes <= 2; lobes++) {
        fixture fx;
        make_view(&fx, 0);
        btf_material a, b;
        for (int k = 0; k < 2; k++) {
            btf_material *m = k ? &b : &a;
            btf_material_create_info ci = {.model = BTF_MODEL_LAFORTUNE_POLY,
                                           .lobes = lobes,
                                           .width = W,
                                           .height = H,
                                           .poly_degree = 4,
                                           .mapping = BTF_MAPPING_MEAN,
                                           .lobe_shape = BTF_LOBE_SHAPE_SHARED,
                                           .precision = BTF_PRECISION_HALF,
                                           .views = &fx.views,
                                           .lights = &fx.lights};
            assert_int_equal(btf_material_create(&ci, m, NULL), BTF_OK);
        }
        /* a few texels far beyond half's range */
        const size_t nl = (size_t)fx.data.n_lights;
        for (size_t t = 0; t < 4; t++)
            for (size_t i = 0; i < 3 * nl; i++)
                fx.data.samples[t * 3 * nl + i] *= 1e5f;
        btf_fit_view_stats sa, sb;
        fit(&fx, &a, 1, &sa);
        fit(&fx, &b, 3, &sb);
        assert_memory_equal(a.params[5], b.params[5], param_floats(&a) * sizeof(float));
        assert_int_equal(sa.fits, T);
        size_t total = 0;
        for (int k = 0; k < BTF_LM_STOP_COUNT; k++)
            total += sa.stop_counts[k];
        assert_int_equal(total, T);
        const size_t np = (size_t)a.n_params;
        size_t capped = 0;
        for (size_t t = 0; t < T; t++)
            for (size_t k = 0; k < np; k++) {
                const float *p = a.params[5] + t * 3 * np;
                if (k % 5 == 0) {
                    for (int c = 0; c < 3; c++)
                        assert_true(p[(size_t)c * np + k] >= 0.0f &&
                                    p[(size_t)c * np + k] <= 65504.0f);
                    for (int c = 0; c < 3; c++)
                        capped += p[(size_t)c * np + k] == 65504.0f;
                } else {
                    assert_true(p[np + k] == p[k] && p[2 * np + k] == p[k]);
                }
            }
        assert_true(capped > 0); /* the cap was reached, not merely not needed */
        assert_true(isfinite(sa.mae));
        /* and the half-precision material writes (the writer refuses > 65504) */
        char *dir = btf_test_dir("fit_view_shared");
        char *path = btf_test_path(dir, "shared.exr");
        btf_error err = {0};
        if (btf_material_write(path, &a, &err) != BTF_OK)
            fail_msg("write: %s", err.message);
        free(path);
        free(dir);
        btf_material_free(&a);
        btf_material_free(&b);
        free_fixture(&fx);
    }
}

/* Remap at light l of view 5, channel c, evaluated at y. */
static double remap_at(const btf_material *m, int l, int c, float y) {
    size_t i = btf_material_image_index(m, 5, l, c);
    return btf_remap_eval(m->poly + i * (size_t)(m->poly_degree + 1), m->poly_degree,
                          m->poly_range[2 * i], m->poly_range[2 * i + 1], y);
}

/* The remap's shrinkage towards the identity (leave-one-light-out over the
 * fitted lights): a gain of its own per light, which the neighbouring lights
 * do not share, cannot be predicted between lights and is mostly shrunk
 * away; a curve every light shares is kept whole (the remapped fit stays
 * far better than the bare lobe, test_accuracy). */
static void test_remap_shrinkage(void **state) {
    (void)state;
    fixture fx;
    make_view(&fx, 0);
    const int nl = fx.data.n_lights;
    double *gain = malloc(sizeof(double) * (size_t)nl);
    assert_non_null(gain);
    uint64_t rng = 99;
    for (int l = 0; l < nl; l++)
        gain[l] = 1.0 + 0.6 * (rng_uniform(&rng) - 0.5);
    for (size_t k = 0; k < (size_t)T * 3; k++)
        for (int l = 0; l < nl; l++)
            fx.data.samples[k * (size_t)nl + (size_t)l] *= (float)gain[l];
    double mean_gain = 0.0;
    for (int l = 0; l < nl; l++)
        mean_gain += gain[l] / nl;
    btf_material m;
    make_material(&fx, BTF_MODEL_LAFORTUNE_POLY, 1, 4, BTF_MAPPING_MEAN, &m);
    btf_fit_view_stats st;
    fit(&fx, &m, 2, &st);
    /* the stored remap's relative change of a mid-level value against the
     * light's own gain deviation */
    double kept = 0.0, own = 0.0;
    for (int l = 0; l < nl; l++)
        for (int c = 0; c < 3; c++) {
            size_t i = btf_material_image_index(&m, 5, l, c);
            float y = 0.5f * (m.poly_range[2 * i] + m.poly_range[2 * i + 1]);
            kept += fabs(remap_at(&m, l, c, y) / y - 1.0);
            own += fabs(gain[l] / mean_gain - 1.0);
        }
    print_message("per-light gains: the remaps keep %.3f of their deviation\n", kept / own);
    assert_true(kept < 0.5 * own);
    assert_true(isfinite(st.mae) && st.mae > 0.0);
    btf_material_free(&m);
    free(gain);
    free_fixture(&fx);
}

static void test_errors(void **state) {
    (void)state;
    fixture fx;
    make_view(&fx, 0);
    btf_material m;
    make_material(&fx, BTF_MODEL_LAFORTUNE, 1, 0, BTF_MAPPING_MEAN, &m);
    btf_fit_view_info info = {
        .data = &fx.data, .material = &m, .view = 5, .model = BTF_MODEL_LAFORTUNE, .lobes = 1};
    btf_error err = {0};

    info.model = BTF_MODEL_PTM;
    assert_int_equal(btf_fit_view(&info, NULL, &err), BTF_ERROR_MISMATCH);
    info.model = BTF_MODEL_LAFORTUNE;
    info.lobes = 2;
    assert_int_equal(btf_fit_view(&info, NULL, &err), BTF_ERROR_MISMATCH);
    info.lobes = 1;
    info.view = 81;
    assert_int_equal(btf_fit_view(&info, NULL, &err), BTF_ERROR_INVALID_ARGUMENT);
    info.view = 5;

    fx.data.light_dirs[40].x += 0.01f;
    assert_int_equal(btf_fit_view(&info, NULL, &err), BTF_ERROR_MISMATCH);
    assert_non_null(strstr(err.message, "light 40"));
    fx.data.light_dirs[40].x -= 0.01f;
    fx.data.light_dirs[40].y += 5e-4f; /* within 1e-3: the same light */
    assert_int_equal(btf_fit_view(&info, NULL, &err), BTF_OK);

    fx.data.width = 8;
    fx.data.height = 32;
    assert_int_equal(btf_fit_view(&info, NULL, &err), BTF_ERROR_MISMATCH);
    fx.data.width = W;
    fx.data.height = H;

    const size_t t = 2 * W + 3;
    fx.data.samples[(t * 3 + 1) * 81 + 7] = NAN;
    assert_int_equal(btf_fit_view(&info, NULL, &err), BTF_ERROR_BAD_VALUE);
    assert_non_null(strstr(err.message, "view 5: texel 35 (x 3, y 2) channel G light 7"));
    assert_non_null(strstr(err.message, "NaN"));
    btf_material_free(&m);

    /* fewer lights than the model's parameters */
    btf_sampling few;
    const float few_angles[] = {0, 0, 30, 0, 30, 120, 30, 240, 60, 60, 60, 180, 60, 300, 75, 0};
    assert_int_equal(btf_sampling_from_angles(few_angles, 8, NULL, &few, NULL), BTF_OK);
    btf_sampling_free(&fx.lights);
    fx.lights = few;
    fx.data.n_lights = 8;
    memcpy(fx.data.light_dirs, few.dirs, 8 * sizeof(btf_direction));
    make_material(&fx, BTF_MODEL_LAFORTUNE, 3, 0, BTF_MAPPING_MEAN, &m);
    info.lobes = 3;
    assert_int_equal(btf_fit_view(&info, NULL, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "8 lights for 12 free parameters"));
    btf_material_free(&m);
    make_material(&fx, BTF_MODEL_HSH, 0, 0, BTF_MAPPING_MEAN, &m);
    info.model = BTF_MODEL_HSH;
    info.lobes = 0;
    assert_int_equal(btf_fit_view(&info, NULL, &err), BTF_ERROR_INVALID_ARGUMENT);
    btf_material_free(&m);
    free_fixture(&fx);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_thread_invariance),
        cmocka_unit_test(test_accuracy),
        cmocka_unit_test(test_shared_shape),
        cmocka_unit_test(test_remap_shrinkage),
        cmocka_unit_test(test_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
