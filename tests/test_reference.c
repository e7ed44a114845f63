/* CPU reference evaluator on a hand-built 2x2 material (UBO2003 views and
 * lights, one lobe, a known degree-2 remap): measured pairs against values
 * computed here by hand, continuous directions against the formula of
 * btf_reference.h, the option flags, horizon, wrapping and errors. */
#include "btf/btf_model.h"
#include "btf/btf_reference.h"
#include "test_util.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define PI  3.14159265358979323846
#define DEG 2

/* The parameters the material is built from, computed again independently. */
static void lobe_of(int v, int t, int c, double p[5]) {
    double dx = 0.1 * c + 0.02 * (v % 5), dy = 0.2, dz = 1.0;
    double len = sqrt(dx * dx + dy * dy + dz * dz);
    p[0] = 0.5 + 0.1 * c + 0.05 * t + 0.001 * v;
    p[1] = dx / len;
    p[2] = dy / len;
    p[3] = dz / len;
    p[4] = 2.0 + c;
}
static void poly_of(int v, int l, int c, double a[DEG + 1], double range[2]) {
    a[0] = 0.01 * l;
    a[1] = 1.0 + 0.001 * v + 0.1 * c;
    a[2] = 0.5 - 0.002 * l;
    range[0] = 0.05 * (l % 3);
    range[1] = 0.6 + 0.01 * l;
}

/* Base model and remap, written out here rather than taken from the library. */
static double lobe_value(int v, int t, int c, const double u[3]) {
    double p[5];
    lobe_of(v, t, c, p);
    double d = p[1] * u[0] + p[2] * u[1] + p[3] * u[2];
    return d > 0.0 ? p[0] * pow(d, p[4]) : 0.0;
}
static double remap_value(int v, int l, int c, double y) {
    double a[DEG + 1], r[2];
    poly_of(v, l, c, a, r);
    double s = (y - r[0]) / (r[1] - r[0]);
    s = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
    return a[0] + a[1] * s + a[2] * s * s;
}

typedef struct fixture {
    btf_sampling dirs;
    btf_material m;
    btf_interp_tables tabs;
} fixture;

static void build(fixture *f, btf_model_kind model) {
    btf_error err = {0};
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &f->dirs, NULL), BTF_OK);
    btf_material_create_info info = {.model = model,
                                     .lobes = 1,
                                     .width = 2,
                                     .height = 2,
                                     .poly_degree = model == BTF_MODEL_LAFORTUNE_POLY ? DEG : 0,
                                     .views = &f->dirs,
                                     .lights = &f->dirs};
    if (btf_material_create(&info, &f->m, &err) != BTF_OK)
        fail_msg("material: %s", err.message);
    btf_material *m = &f->m;
    for (int v = 0; v < m->n_views; v++) {
        assert_int_equal(btf_material_alloc_view(m, v, &err), BTF_OK);
        for (int t = 0; t < 4; t++)
            for (int c = 0; c < 3; c++) {
                float *p = m->params[v] + ((size_t)t * 3 + c) * m->n_params;
                if (model == BTF_MODEL_PTM) {
                    for (int k = 0; k < 6; k++)
                        p[k] = (float)(0.1 * (k + 1) - 0.05 * c + 0.01 * t + 0.001 * v);
                    continue;
                }
                double q[5];
                lobe_of(v, t, c, q);
                for (int k = 0; k < 5; k++)
                    p[k] = (float)q[k];
            }
        if (model != BTF_MODEL_LAFORTUNE_POLY)
            continue;
        assert_non_null(m->poly);
        assert_non_null(m->poly_range);
        for (int l = 0; l < m->n_lights; l++)
            for (int c = 0; c < 3; c++) {
                size_t i = ((size_t)v * m->n_lights + l) * 3 + c;
                double a[DEG + 1], r[2];
                poly_of(v, l, c, a, r);
                for (int j = 0; j <= DEG; j++)
                    m->poly[i * (DEG + 1) + j] = (float)a[j];
                m->poly_range[2 * i] = (float)r[0];
                m->poly_range[2 * i + 1] = (float)r[1];
            }
    }
    if (btf_reference_tables_create(m, 128, &f->tabs, &err) != BTF_OK)
        fail_msg("tables: %s", err.message);
}

static void destroy(fixture *f) {
    btf_interp_tables_free(&f->tabs);
    btf_material_free(&f->m);
    btf_sampling_free(&f->dirs);
}

static void dir_of(const btf_direction *d, double u[3]) {
    u[0] = d->x;
    u[1] = d->y;
    u[2] = d->z;
}

static void test_measured(void **state) {
    (void)state;
    fixture f;
    build(&f, BTF_MODEL_LAFORTUNE_POLY);
    /* by hand: view 0, light 0 (both the normal), texel 0, red: d = (0, .2, 1)/|.|,
     * Y = 0.5 * (1/1.04) = 0.480769, range [0, 0.6] -> s = 0.801282,
     * M = 0 + 1.0 * s + 0.5 * s^2 = 1.1223085 */
    assert_float_equal(btf_reference_eval_measured(&f.m, 0, 0, 0, 0), 1.1223085f, 2e-6f);
    for (int v = 0; v < f.m.n_views; v += 7)
        for (int l = 0; l < f.m.n_lights; l++)
            for (int t = 0; t < 4; t++)
                for (int c = 0; c < 3; c++) {
                    double u[3];
                    dir_of(&f.m.light_dirs[l], u);
                    double want = remap_value(v, l, c, lobe_value(v, t, c, u));
                    assert_float_equal(btf_reference_eval_measured(&f.m, v, l, t, c), want,
                                       2e-6 * (1.0 + fabs(want)));
                }
    assert_true(btf_reference_eval_measured(&f.m, 81, 0, 0, 0) == 0.0f);
    assert_true(btf_reference_eval_measured(&f.m, 0, -1, 0, 0) == 0.0f);
    assert_true(btf_reference_eval_measured(&f.m, 0, 0, 4, 0) == 0.0f);
    assert_true(btf_reference_eval_measured(&f.m, 0, 0, 0, 3) == 0.0f);
    assert_true(btf_reference_eval_measured(NULL, 0, 0, 0, 0) == 0.0f);
    destroy(&f);
}

/* At measured directions the continuous evaluator gives the measured pair:
 * with exact barycentrics always, with the tables in the nearest modes. */
static void test_at_measured_directions(void **state) {
    (void)state;
    fixture f;
    build(&f, BTF_MODEL_LAFORTUNE_POLY);
    unsigned modes[3] = {BTF_REFERENCE_EXACT, BTF_REFERENCE_WALK,
                         BTF_REFERENCE_NEAREST_VIEW | BTF_REFERENCE_NEAREST_LIGHT};
    for (int mode = 0; mode < 3; mode++)
        for (int v = 0; v < f.m.n_views; v += 3)
            for (int l = 0; l < f.m.n_lights; l += 2) {
                const btf_direction *dv = &f.m.view_dirs[v], *dl = &f.m.light_dirs[l];
                float vd[3] = {dv->x, dv->y, dv->z}, ld[3] = {dl->x, dl->y, dl->z};
                float rgb[3];
                btf_error err = {0};
                int t = (v + l) % 4;
                assert_int_equal(btf_reference_eval(&f.m, &f.tabs, (float)(t % 2) + 0.5f,
                                                    (float)(t / 2) + 0.25f, vd, ld, modes[mode],
                                                    rgb, &err),
                                 BTF_OK);
                for (int c = 0; c < 3; c++) {
                    float want = btf_reference_eval_measured(&f.m, v, l, t, c);
                    assert_float_equal(rgb[c], want, 1e-5f * (1.0f + fabsf(want)));
                }
            }
    destroy(&f);
}

/* The formula of btf_reference.h, with corners from the interpolation API. */
static void expected(const fixture *f, const double vd[3], const double ld[3], int t,
                     unsigned flags, double out[3]) {
    int vi[3], li[3];
    float vw[3], lw[3];
    float fv[3] = {(float)vd[0], (float)vd[1], (float)vd[2]};
    float fl[3] = {(float)ld[0], (float)ld[1], (float)ld[2]};
    if (flags & BTF_REFERENCE_EXACT) {
        btf_triangulation_query(&f->tabs.view_tri, fv[0], fv[1], fv[2], vi, vw);
        btf_triangulation_query(&f->tabs.light_tri, fl[0], fl[1], fl[2], li, lw);
    } else if (flags & BTF_REFERENCE_WALK) {
        btf_interp_walk_lookup(&f->tabs.view_walk, fv[0], fv[1], fv[2], vi, vw);
        btf_interp_walk_lookup(&f->tabs.light_walk, fl[0], fl[1], fl[2], li, lw);
    } else {
        btf_interp_table_lookup(&f->tabs.view, fv[0], fv[1], fv[2], vi, vw);
        btf_interp_table_lookup(&f->tabs.light, fl[0], fl[1], fl[2], li, lw);
    }
    /* corners come sorted: the nearest is corner 0 */
    if ((flags & BTF_REFERENCE_NEAREST_VIEW) && vw[0] > 0.0f) {
        vw[0] = 1.0f;
        vw[1] = vw[2] = 0.0f;
    }
    if ((flags & BTF_REFERENCE_NEAREST_LIGHT) && lw[0] > 0.0f) {
        lw[0] = 1.0f;
        lw[1] = lw[2] = 0.0f;
    }
    for (int c = 0; c < 3; c++) {
        out[c] = 0.0;
        for (int j = 0; j < 3; j++) {
            if (!(vw[j] > 0.0f))
                continue;
            double y = lobe_value(vi[j], t, c, ld), mj = 0.0;
            for (int k = 0; k < 3; k++)
                if (lw[k] > 0.0f)
                    mj += lw[k] *
                          ((flags & BTF_REFERENCE_NO_REMAP) ? y : remap_value(vi[j], li[k], c, y));
            out[c] += vw[j] * mj;
        }
    }
}

static void random_dir(uint32_t *s, double max_theta_deg, double u[3]) {
    *s = *s * 1664525u + 1013904223u;
    double a = (*s >> 8) / 16777216.0;
    *s = *s * 1664525u + 1013904223u;
    double b = (*s >> 8) / 16777216.0;
    double th = acos(1.0 - a * (1.0 - cos(max_theta_deg * PI / 180.0))), ph = 2.0 * PI * b;
    u[0] = sin(th) * cos(ph);
    u[1] = sin(th) * sin(ph);
    u[2] = cos(th);
}

static void test_continuous_and_flags(void **state) {
    (void)state;
    fixture f;
    build(&f, BTF_MODEL_LAFORTUNE_POLY);
    unsigned all[] = {0,
                      BTF_REFERENCE_NO_REMAP,
                      BTF_REFERENCE_NEAREST_VIEW,
                      BTF_REFERENCE_NEAREST_LIGHT,
                      BTF_REFERENCE_NEAREST_VIEW | BTF_REFERENCE_NEAREST_LIGHT |
                          BTF_REFERENCE_NO_REMAP,
                      BTF_REFERENCE_EXACT,
                      BTF_REFERENCE_EXACT | BTF_REFERENCE_NEAREST_LIGHT,
                      BTF_REFERENCE_WALK};
    int n_flags = (int)(sizeof all / sizeof all[0]);
    uint32_t seed = 5u;
    double differs[8] = {0}, walk_vs_exact = 0.0;
    for (int q = 0; q < 400; q++) {
        double vd[3], ld[3];
        random_dir(&seed, 88.0, vd);
        random_dir(&seed, 88.0, ld);
        float fv[3] = {(float)vd[0], (float)vd[1], (float)vd[2]};
        float fl[3] = {(float)ld[0], (float)ld[1], (float)ld[2]};
        int t = q % 4;
        float base[3], exact[3];
        for (int k = 0; k < n_flags; k++) {
            float rgb[3];
            double want[3];
            btf_error err = {0};
            assert_int_equal(btf_reference_eval(&f.m, &f.tabs, (float)(t % 2), (float)(t / 2), fv,
                                                fl, all[k], rgb, &err),
                             BTF_OK);
            expected(&f, vd, ld, t, all[k], want);
            for (int c = 0; c < 3; c++) {
                assert_false(isnan(rgb[c]));
                assert_float_equal(rgb[c], want[c], 2e-5 * (1.0 + fabs(want[c])));
                if (k == 5)
                    exact[c] = rgb[c];
                if (k == 7)
                    walk_vs_exact = fmax(walk_vs_exact, fabs(rgb[c] - exact[c]));
                if (k == 0)
                    base[c] = rgb[c];
                else
                    differs[k] = fmax(differs[k], fabs(rgb[c] - base[c]));
            }
        }
    }
    /* each option changes the result somewhere */
    for (int k = 1; k < n_flags; k++)
        assert_true(differs[k] > 1e-3);
    printf("# table vs exact barycentrics on this material: max |diff| %.4f\n", differs[5]);
    printf("# walk vs exact: max |diff| %.2g\n", walk_vs_exact);
    assert_true(walk_vs_exact < 1e-4);

    /* the remap is blended by outputs: one view, two lights with weights
     * .25/.75 give .25 R_a(Y) + .75 R_b(Y) */
    double ld[3] = {0.3, 0.1, 0.0};
    ld[2] = sqrt(1.0 - ld[0] * ld[0] - ld[1] * ld[1]);
    float fl[3] = {(float)ld[0], (float)ld[1], (float)ld[2]};
    int li[3] = {4, 17, -1};
    float lw[3] = {0.25f, 0.75f, 0.0f};
    double y = lobe_value(9, 2, 1, ld);
    double want = 0.25 * remap_value(9, 4, 1, y) + 0.75 * remap_value(9, 17, 1, y);
    assert_float_equal(btf_reference_eval_view(&f.m, 9, 2, 1, fl, li, lw, 0), want, 1e-5);
    assert_float_equal(btf_reference_eval_view(&f.m, 9, 2, 1, fl, li, lw, BTF_REFERENCE_NO_REMAP),
                       y, 1e-5);
    assert_float_equal(
        btf_reference_eval_view(&f.m, 9, 2, 1, fl, li, lw, BTF_REFERENCE_NEAREST_LIGHT),
        remap_value(9, 17, 1, y), 1e-5);
    float below[3] = {0.5f, 0.0f, -0.1f};
    assert_true(btf_reference_eval_view(&f.m, 9, 2, 1, below, li, lw, 0) == 0.0f);
    destroy(&f);
}

static void test_horizon_and_wrap(void **state) {
    (void)state;
    fixture f;
    build(&f, BTF_MODEL_LAFORTUNE_POLY);
    btf_error err = {0};
    float rgb[3], ref[3];
    float v[3] = {0.2f, 0.1f, 0.9f}, l[3] = {-0.3f, 0.2f, 0.8f};
    float flat[3] = {0.6f, 0.8f, 0.0f}, under[3] = {0.6f, 0.0f, -0.8f};
    unsigned modes[3] = {0, BTF_REFERENCE_EXACT, BTF_REFERENCE_WALK};
    for (int k = 0; k < 3; k++) {
        assert_int_equal(btf_reference_eval(&f.m, &f.tabs, 0, 0, flat, l, modes[k], rgb, &err),
                         BTF_OK);
        assert_true(rgb[0] == 0.0f && rgb[1] == 0.0f && rgb[2] == 0.0f);
        assert_int_equal(btf_reference_eval(&f.m, &f.tabs, 0, 0, v, under, modes[k], rgb, &err),
                         BTF_OK);
        assert_true(rgb[0] == 0.0f && rgb[1] == 0.0f && rgb[2] == 0.0f);
        /* fading: light and view at 89.5 deg give a fraction of the value at 80 */
        double th = 89.5 * PI / 180.0, th0 = 80.0 * PI / 180.0;
        float lg[3] = {(float)sin(th), 0.0f, (float)cos(th)};
        float l80[3] = {(float)sin(th0), 0.0f, (float)cos(th0)};
        btf_reference_eval(&f.m, &f.tabs, 0, 0, v, l80, modes[k], ref, &err);
        btf_reference_eval(&f.m, &f.tabs, 0, 0, v, lg, modes[k], rgb, &err);
        assert_true(ref[0] > 0.0f);
        assert_true(rgb[0] < 0.2f * ref[0]);
        float vg[3] = {0.0f, (float)sin(th), (float)cos(th)};
        float v80[3] = {0.0f, (float)sin(th0), (float)cos(th0)};
        btf_reference_eval(&f.m, &f.tabs, 0, 0, v80, l, modes[k], ref, &err);
        btf_reference_eval(&f.m, &f.tabs, 0, 0, vg, l, modes[k], rgb, &err);
        assert_true(ref[1] > 0.0f);
        assert_true(rgb[1] < 0.2f * ref[1]);
    }

    /* nearest texel, wrapping: (-0.7, 2.2) is texel (1, 0) = index 1 */
    float a[3], b[3];
    assert_int_equal(btf_reference_eval(&f.m, &f.tabs, -0.7f, 2.2f, v, l, 0, a, &err), BTF_OK);
    assert_int_equal(btf_reference_eval(&f.m, &f.tabs, 1.0f, 0.999f, v, l, 0, b, &err), BTF_OK);
    assert_memory_equal(a, b, sizeof a);
    assert_int_equal(btf_reference_eval(&f.m, &f.tabs, 1.0f, 1.0f, v, l, 0, b, &err), BTF_OK);
    assert_true(memcmp(a, b, sizeof a) != 0);
    assert_int_equal(btf_reference_eval(&f.m, &f.tabs, 1e9f, -3e8f, v, l, 0, b, &err), BTF_OK);
    assert_false(isnan(b[0]));
    destroy(&f);
}

static void test_other_models_and_errors(void **state) {
    (void)state;
    fixture f;
    btf_error err = {0};
    float rgb[3];
    float v[3] = {0.2f, 0.1f, 0.9f}, l[3] = {-0.3f, 0.2f, 0.8f};

    /* PTM: the value at a measured pair is the biquadratic at the light */
    build(&f, BTF_MODEL_PTM);
    const btf_direction *d = &f.m.light_dirs[30];
    const float *p = f.m.params[5] + ((size_t)2 * 3 + 1) * f.m.n_params;
    double lu = d->x, lv = d->y;
    double want = p[0] * lu * lu + p[1] * lv * lv + p[2] * lu * lv + p[3] * lu + p[4] * lv + p[5];
    assert_float_equal(btf_reference_eval_measured(&f.m, 5, 30, 2, 1), want, 1e-5);
    /* no remap in the model: the same as asking for none */
    float a[3], b[3];
    assert_int_equal(btf_reference_eval(&f.m, &f.tabs, 0, 0, v, l, 0, a, &err), BTF_OK);
    assert_int_equal(btf_reference_eval(&f.m, &f.tabs, 0, 0, v, l, BTF_REFERENCE_NO_REMAP, b, &err),
                     BTF_OK);
    assert_memory_equal(a, b, sizeof a);

    /* tables of another sampling */
    btf_sampling s14;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2014, NULL, &s14, NULL), BTF_OK);
    btf_interp_tables other;
    btf_interp_tables_create_info ti = {.views = &s14, .lights = &s14, .size = 16};
    assert_int_equal(btf_interp_tables_create(&ti, &other, &err), BTF_OK);
    assert_int_equal(btf_reference_eval(&f.m, &other, 0, 0, v, l, 0, rgb, &err),
                     BTF_ERROR_MISMATCH);
    assert_non_null(strstr(err.message, "151"));
    btf_interp_tables_free(&other);
    btf_sampling_free(&s14);

    assert_int_equal(btf_reference_eval(&f.m, &f.tabs, NAN, 0, v, l, 0, rgb, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_true(rgb[0] == 0.0f && rgb[1] == 0.0f && rgb[2] == 0.0f);
    float zero[3] = {0, 0, 0}, inf[3] = {INFINITY, 0, 1};
    assert_int_equal(btf_reference_eval(&f.m, &f.tabs, 0, 0, zero, l, 0, rgb, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_reference_eval(&f.m, &f.tabs, 0, 0, v, inf, 0, rgb, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_reference_eval(NULL, &f.tabs, 0, 0, v, l, 0, rgb, &err),
                     BTF_ERROR_INVALID_ARGUMENT);

    /* a view the directions need but that was not loaded */
    int vi[3];
    float vw[3];
    double vn = sqrt((double)v[0] * v[0] + (double)v[1] * v[1] + (double)v[2] * v[2]);
    btf_interp_table_lookup(&f.tabs.view, (float)(v[0] / vn), (float)(v[1] / vn),
                            (float)(v[2] / vn), vi, vw);
    assert_true(vi[0] >= 0);
    float *saved = f.m.params[vi[0]];
    f.m.params[vi[0]] = NULL;
    assert_int_equal(btf_reference_eval(&f.m, &f.tabs, 0, 0, v, l, 0, rgb, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    char name[32];
    snprintf(name, sizeof name, "view %d ", vi[0]);
    assert_non_null(strstr(err.message, name));
    assert_true(btf_reference_eval_measured(&f.m, vi[0], 0, 0, 0) == 0.0f);
    f.m.params[vi[0]] = saved;
    destroy(&f);

    /* Lafortune without remap: M = (sum of light weights) * Y */
    build(&f, BTF_MODEL_LAFORTUNE);
    assert_int_equal(btf_reference_eval(&f.m, &f.tabs, 1, 1, v, l, BTF_REFERENCE_EXACT, a, &err),
                     BTF_OK);
    double vd[3] = {v[0], v[1], v[2]}, ld[3] = {l[0], l[1], l[2]}, w[3];
    double nv = sqrt(vd[0] * vd[0] + vd[1] * vd[1] + vd[2] * vd[2]);
    double nl = sqrt(ld[0] * ld[0] + ld[1] * ld[1] + ld[2] * ld[2]);
    for (int k = 0; k < 3; k++) {
        vd[k] /= nv;
        ld[k] /= nl;
    }
    expected(&f, vd, ld, 3, BTF_REFERENCE_EXACT | BTF_REFERENCE_NO_REMAP, w);
    for (int c = 0; c < 3; c++)
        assert_float_equal(a[c], w[c], 2e-5);
    destroy(&f);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_measured),
        cmocka_unit_test(test_at_measured_directions),
        cmocka_unit_test(test_continuous_and_flags),
        cmocka_unit_test(test_horizon_and_wrap),
        cmocka_unit_test(test_other_models_and_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
