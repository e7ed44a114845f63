/* The material file: round trips of every model at float and half precision,
 * shards and view subsets, byte-identical output, and the refusals of
 * truncated, corrupted, wrong-version, foreign and inconsistent files. */
#include "btf/btf_compress.h"
#include "btf/btf_image.h"
#include "btf/btf_material.h"
#include "core/internal.h"
#include "material/material_internal.h"
#include "test_util.h"

#include <dirent.h>
#include <fcntl.h>
#include <math.h>
#include <openexr.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int btf_info_material(const char *path, bool json); /* fit/tools/info_material.c */

/* ---- a deterministic synthetic material ------------------------------------ */

static uint32_t rng32_next(uint32_t *s) {
    *s = *s * 1664525u + 1013904223u;
    return *s >> 8;
}

static float rng_unit(uint32_t *s) {
    return (float)rng32_next(s) / (float)(1u << 24);
}

typedef struct spec {
    btf_model_kind model;
    int lobes, width, height, poly_degree, n_views, n_lights;
    btf_precision precision;
} spec;

static void make_samplings(int n_views, int n_lights, btf_sampling *views, btf_sampling *lights) {
    float vt[2 * 64], lt[2 * 128];
    assert_true(n_views <= 64 && n_lights <= 128);
    for (int i = 0; i < n_views; i++) {
        vt[2 * i] = (float)(i * 75) / (float)(n_views > 1 ? n_views - 1 : 1);
        vt[2 * i + 1] = (float)((i * 37) % 360);
    }
    for (int i = 0; i < n_lights; i++) {
        lt[2 * i] = (float)(i * 80) / (float)(n_lights > 1 ? n_lights - 1 : 1);
        lt[2 * i + 1] = (float)((i * 53) % 360);
    }
    assert_int_equal(btf_sampling_from_angles(vt, n_views, NULL, views, NULL), BTF_OK);
    assert_int_equal(btf_sampling_from_angles(lt, n_lights, NULL, lights, NULL), BTF_OK);
}

/* Values shaped like fitted ones (a smooth texture, lobes near the normal,
 * exponents 1..40), with the noisy low bits a real fit leaves. */
static void fill_view(btf_material *m, int v, uint32_t seed) {
    assert_int_equal(btf_material_alloc_view(m, v, NULL), BTF_OK);
    float *p = m->params[v];
    uint32_t s = seed * 2654435761u + (uint32_t)v;
    for (int y = 0; y < m->height; y++)
        for (int x = 0; x < m->width; x++)
            for (int c = 0; c < 3; c++)
                for (int k = 0; k < m->n_params; k++) {
                    float tex = 0.5f + 0.3f * sinf(0.3f * (float)x + (float)c) *
                                           cosf(0.2f * (float)y + 0.1f * (float)v);
                    float val;
                    if (m->model == BTF_MODEL_LAFORTUNE || m->model == BTF_MODEL_LAFORTUNE_POLY) {
                        switch (k % 5) {
                        case 0:
                            val = tex * (0.8f + 0.4f * rng_unit(&s));
                            break;
                        case 1:
                            val = 0.2f * (tex - 0.5f) + 0.01f * rng_unit(&s);
                            break;
                        case 2:
                            val = -0.1f * (tex - 0.5f) + 0.01f * rng_unit(&s);
                            break;
                        case 3:
                            val = 0.97f + 0.01f * rng_unit(&s);
                            break;
                        default:
                            val = 1.0f + 39.0f * tex * rng_unit(&s);
                            break;
                        }
                    } else {
                        val = (tex - 0.5f) * 2.0f + 0.05f * (rng_unit(&s) - 0.5f);
                    }
                    p[((size_t)(y * m->width + x) * 3 + (size_t)c) * (size_t)m->n_params +
                      (size_t)k] = val;
                }
    if (m->poly_degree > 0) {
        size_t per = (size_t)m->n_lights * 3 * (size_t)(m->poly_degree + 1);
        for (size_t i = 0; i < per; i++)
            m->poly[(size_t)v * per + i] = rng_unit(&s) - 0.5f;
        size_t per_r = (size_t)m->n_lights * 3 * 2;
        for (size_t i = 0; i < per_r; i += 2) {
            m->poly_range[(size_t)v * per_r + i] = 0.01f * rng_unit(&s);
            m->poly_range[(size_t)v * per_r + i + 1] = 0.5f + rng_unit(&s);
        }
    }
}

/* All views allocated when `all`, none otherwise. */
static void make_material(const spec *sp, bool all, btf_material *m) {
    btf_sampling views, lights;
    make_samplings(sp->n_views, sp->n_lights, &views, &lights);
    btf_material_create_info ci = {
        .model = sp->model,
        .lobes = sp->lobes,
        .width = sp->width,
        .height = sp->height,
        .poly_degree = sp->poly_degree,
        .mapping = BTF_MAPPING_MEAN,
        .precision = sp->precision,
        .views = &views,
        .lights = &lights,
    };
    btf_error err = {0};
    assert_int_equal(btf_material_create(&ci, m, &err), BTF_OK);
    btf_sampling_free(&views);
    btf_sampling_free(&lights);
    snprintf(m->settings, sizeof m->settings, "model=%s lobes=%d tol=1e-6 \"quoted\"",
             btf_model_name(sp->model), sp->lobes);
    if (all)
        for (int v = 0; v < m->n_views; v++)
            fill_view(m, v, 7);
}

static const spec default_spec = {BTF_MODEL_LAFORTUNE_POLY, 1, 24, 20, 4, 5, 7,
                                  BTF_PRECISION_FLOAT};

static btf_result read_views(const char *path, const int *views, int n, btf_material *out,
                             btf_error *err) {
    btf_material_read_info ri = {.path = path, .views = views, .n_views = n};
    return btf_material_read(&ri, out, err);
}

static void assert_tables_equal(const btf_material *a, const btf_material *b) {
    assert_int_equal(a->model, b->model);
    assert_int_equal(a->lobes, b->lobes);
    assert_int_equal(a->n_params, b->n_params);
    assert_int_equal(a->width, b->width);
    assert_int_equal(a->height, b->height);
    assert_int_equal(a->n_views, b->n_views);
    assert_int_equal(a->n_lights, b->n_lights);
    assert_int_equal(a->sampling, b->sampling);
    assert_int_equal(a->poly_degree, b->poly_degree);
    assert_int_equal(a->mapping, b->mapping);
    assert_int_equal(a->precision, b->precision);
    assert_string_equal(a->settings, b->settings);
    assert_memory_equal(a->view_dirs, b->view_dirs, (size_t)a->n_views * sizeof *a->view_dirs);
    assert_memory_equal(a->light_dirs, b->light_dirs, (size_t)a->n_lights * sizeof *a->light_dirs);
}

static size_t view_floats(const btf_material *m) {
    return (size_t)m->width * (size_t)m->height * 3 * (size_t)m->n_params;
}

static void assert_view_equal(const btf_material *a, const btf_material *b, int v) {
    assert_non_null(a->params[v]);
    assert_non_null(b->params[v]);
    assert_memory_equal(a->params[v], b->params[v], view_floats(a) * sizeof(float));
    if (a->poly_degree > 0) {
        size_t per = (size_t)a->n_lights * 3 * (size_t)(a->poly_degree + 1);
        assert_memory_equal(a->poly + (size_t)v * per, b->poly + (size_t)v * per,
                            per * sizeof(float));
        size_t per_r = (size_t)a->n_lights * 6;
        assert_memory_equal(a->poly_range + (size_t)v * per_r, b->poly_range + (size_t)v * per_r,
                            per_r * sizeof(float));
    }
}

static int count_entries(const char *dir) {
    DIR *d = opendir(dir);
    assert_non_null(d);
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d)))
        if (strcmp(e->d_name, ".") && strcmp(e->d_name, ".."))
            n++;
    closedir(d);
    return n;
}

/* ---- names and the in-memory material --------------------------------------- */

static void test_names_and_counts(void **state) {
    (void)state;
    const char *names[] = {"laf", "laf-poly", "ptm", "hsh"};
    for (int i = 0; i < 4; i++) {
        btf_model_kind k;
        assert_string_equal(btf_model_name((btf_model_kind)i), names[i]);
        assert_true(btf_model_parse(names[i], &k));
        assert_int_equal(k, i);
    }
    btf_model_kind k = BTF_MODEL_PTM;
    assert_false(btf_model_parse("lafortune", &k));
    assert_false(btf_model_parse(NULL, &k));
    assert_int_equal(k, BTF_MODEL_PTM);
    btf_mapping_kind mk;
    assert_string_equal(btf_mapping_name(BTF_MAPPING_HISTOGRAM), "histogram");
    assert_string_equal(btf_mapping_name(BTF_MAPPING_MEAN), "mean");
    assert_true(btf_mapping_parse("mean", &mk));
    assert_int_equal(mk, BTF_MAPPING_MEAN);
    assert_true(btf_mapping_parse("histogram", &mk));
    assert_int_equal(mk, BTF_MAPPING_HISTOGRAM);
    assert_false(btf_mapping_parse("cdf", &mk));
    assert_int_equal(btf_model_param_count(BTF_MODEL_LAFORTUNE, 1), 5);
    assert_int_equal(btf_model_param_count(BTF_MODEL_LAFORTUNE_POLY, 3), 15);
    assert_int_equal(btf_model_param_count(BTF_MODEL_LAFORTUNE, 0), 0);
    assert_int_equal(btf_model_param_count(BTF_MODEL_PTM, 0), 6);
    assert_int_equal(btf_model_param_count(BTF_MODEL_HSH, 0), 9);
}

/* The index helpers are the layout documented in btf_material.h. */
static void test_index_helpers(void **state) {
    (void)state;
    btf_material m = {.n_params = 15, .n_lights = 81};
    assert_int_equal(btf_material_param_index(&m, 0, 0), 0);
    assert_int_equal(btf_material_param_index(&m, 0, 2), 30);
    assert_int_equal(btf_material_param_index(&m, 7, 1), (7 * 3 + 1) * 15);
    size_t big = (size_t)1 << 32; /* no int overflow on large maps */
    assert_true(btf_material_param_index(&m, big, 2) == (big * 3 + 2) * 15);
    assert_int_equal(btf_material_image_index(&m, 0, 0, 1), 1);
    assert_int_equal(btf_material_image_index(&m, 0, 1, 0), 3);
    assert_int_equal(btf_material_image_index(&m, 2, 5, 2), (2 * 81 + 5) * 3 + 2);
    m.n_lights = 65535;
    assert_true(btf_material_image_index(&m, 65534, 65534, 2) ==
                ((size_t)65534 * 65535 + 65534) * 3 + 2);
}

static void test_create_validates(void **state) {
    (void)state;
    btf_sampling views, lights;
    make_samplings(3, 4, &views, &lights);
    btf_material_create_info ci = {.model = BTF_MODEL_LAFORTUNE,
                                   .lobes = 2,
                                   .width = 4,
                                   .height = 3,
                                   .views = &views,
                                   .lights = &lights};
    btf_material m;
    btf_error err = {0};
    assert_int_equal(btf_material_create(&ci, &m, &err), BTF_OK);
    assert_int_equal(m.n_params, 10);
    assert_null(m.poly);
    assert_null(m.params[0]);
    assert_int_equal(btf_material_alloc_view(&m, 2, &err), BTF_OK);
    for (size_t i = 0; i < view_floats(&m); i++)
        assert_true(m.params[2][i] == 0.0f);
    m.params[2][5] = 3.0f;
    assert_int_equal(btf_material_alloc_view(&m, 2, &err), BTF_OK); /* kept */
    assert_true(m.params[2][5] == 3.0f);
    assert_int_equal(btf_material_alloc_view(&m, 3, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "view 3"));
    btf_material_free(&m);
    btf_material_free(&m); /* safe twice */

    ci.lobes = 0;
    assert_int_equal(btf_material_create(&ci, &m, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "lobes"));
    ci.lobes = 1;
    ci.poly_degree = 4; /* no remap on plain Lafortune */
    assert_int_equal(btf_material_create(&ci, &m, &err), BTF_ERROR_INVALID_ARGUMENT);
    ci.model = BTF_MODEL_LAFORTUNE_POLY;
    assert_int_equal(btf_material_create(&ci, &m, &err), BTF_OK);
    assert_non_null(m.poly);
    assert_non_null(m.poly_range);
    btf_material_free(&m);
    ci.width = 0;
    assert_int_equal(btf_material_create(&ci, &m, &err), BTF_ERROR_INVALID_ARGUMENT);
    ci.width = 4;
    ci.model = BTF_MODEL_HSH;
    ci.poly_degree = 0;
    assert_int_equal(btf_material_create(&ci, &m, &err), BTF_OK);
    assert_int_equal(m.lobes, 0);
    assert_int_equal(m.n_params, 9);
    btf_material_free(&m);
    btf_sampling_free(&views);
    btf_sampling_free(&lights);
}

/* ---- round trips -------------------------------------------------------------- */

static void test_roundtrip_float_all_models(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_float");
    const spec specs[] = {
        {BTF_MODEL_LAFORTUNE, 2, 17, 33, 0, 3, 5, BTF_PRECISION_FLOAT},
        {BTF_MODEL_LAFORTUNE_POLY, 1, 24, 20, 4, 4, 7, BTF_PRECISION_FLOAT},
        {BTF_MODEL_LAFORTUNE_POLY, 3, 8, 8, 2, 2, 3, BTF_PRECISION_FLOAT},
        {BTF_MODEL_PTM, 0, 16, 9, 0, 2, 9, BTF_PRECISION_FLOAT},
        {BTF_MODEL_HSH, 0, 5, 40, 0, 3, 6, BTF_PRECISION_FLOAT},
    };
    for (size_t i = 0; i < sizeof specs / sizeof specs[0]; i++) {
        btf_material m, r;
        make_material(&specs[i], true, &m);
        char name[32];
        snprintf(name, sizeof name, "m%zu.exr", i);
        char *path = btf_test_path(dir, name);
        btf_error err = {0};
        assert_int_equal(btf_material_write(path, &m, &err), BTF_OK);
        assert_int_equal(read_views(path, NULL, 0, &r, &err), BTF_OK);
        assert_tables_equal(&m, &r);
        for (int v = 0; v < m.n_views; v++)
            assert_view_equal(&m, &r, v);
        btf_material_free(&m);
        btf_material_free(&r);
        free(path);
    }
    assert_int_equal(count_entries(dir), 5); /* no temporaries left */
    free(dir);
}

static void test_roundtrip_half(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_half");
    char *path = btf_test_path(dir, "half.exr");
    spec sp = default_spec;
    sp.precision = BTF_PRECISION_HALF;
    sp.lobes = 2;
    btf_material m, r;
    make_material(&sp, true, &m);
    m.params[1][0] = 1e-6f;    /* subnormal in half */
    m.params[1][1] = 65504.0f; /* the largest half */
    m.params[1][2] = -0.0f;
    btf_error err = {0};
    assert_int_equal(btf_material_write(path, &m, &err), BTF_OK);
    assert_int_equal(read_views(path, NULL, 0, &r, &err), BTF_OK);
    assert_tables_equal(&m, &r);
    double worst_rel = 0.0;
    for (int v = 0; v < m.n_views; v++) {
        for (size_t i = 0; i < view_floats(&m); i++) {
            float a = m.params[v][i], b = r.params[v][i];
            /* exactly the library's round-to-nearest-even half */
            assert_true(b == btf_half_to_float(btf_float_to_half(a)));
            double bound = fabs((double)a) * ldexp(1.0, -11) + ldexp(1.0, -25);
            assert_true(fabs((double)a - (double)b) <= bound);
            if (fabs(a) > 1e-3)
                worst_rel = fmax(worst_rel, fabs((double)a - (double)b) / fabs((double)a));
        }
        /* the remap tables stay float whatever the parameters' precision */
        size_t per = (size_t)m.n_lights * 3 * 5;
        assert_memory_equal(m.poly + (size_t)v * per, r.poly + (size_t)v * per,
                            per * sizeof(float));
    }
    assert_true(worst_rel > 0.0 && worst_rel <= ldexp(1.0, -11));
    btf_material_free(&m);
    btf_material_free(&r);
    free(path);
    free(dir);
}

static void test_shards_and_subsets(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_shard");
    char *full = btf_test_path(dir, "full.exr");
    char *shard = btf_test_path(dir, "shard.exr");
    btf_material m, r;
    make_material(&default_spec, true, &m);
    btf_error err = {0};
    assert_int_equal(btf_material_write(full, &m, &err), BTF_OK);

    /* a subset of a full file, in any order: only those views are loaded */
    const int want[] = {4, 0};
    assert_int_equal(read_views(full, want, 2, &r, &err), BTF_OK);
    assert_tables_equal(&m, &r);
    assert_view_equal(&m, &r, 4);
    assert_view_equal(&m, &r, 0);
    for (int v = 1; v < 4; v++)
        assert_null(r.params[v]);
    btf_material_free(&r);

    /* tables only */
    assert_int_equal(read_views(full, want, 0, &r, &err), BTF_OK);
    for (int v = 0; v < r.n_views; v++)
        assert_null(r.params[v]);
    assert_memory_equal(m.poly, r.poly,
                        (size_t)m.n_views * (size_t)m.n_lights * 15 * sizeof(float));
    btf_material_free(&r);

    /* a shard: views 1 and 3 only */
    btf_material s;
    make_material(&default_spec, false, &s);
    fill_view(&s, 1, 7);
    fill_view(&s, 3, 7);
    assert_int_equal(btf_material_write(shard, &s, &err), BTF_OK);
    int *views = NULL, count = 0;
    assert_int_equal(btf_material_file_views(shard, NULL, &views, &count, &err), BTF_OK);
    assert_int_equal(count, 2);
    assert_int_equal(views[0], 1);
    assert_int_equal(views[1], 3);
    free(views);
    assert_int_equal(read_views(shard, NULL, 0, &r, &err), BTF_OK);
    assert_tables_equal(&s, &r);
    assert_view_equal(&m, &r, 1);
    assert_view_equal(&m, &r, 3);
    assert_null(r.params[0]);
    assert_null(r.params[2]);
    assert_null(r.params[4]);
    size_t per = (size_t)m.n_lights * 15;
    for (size_t i = 0; i < per; i++)
        assert_true(r.poly[i] == 0.0f); /* view 0 absent: no remap */
    btf_material_free(&r);

    const int absent[] = {3, 2};
    assert_int_equal(read_views(shard, absent, 2, &r, &err), BTF_ERROR_NOT_FOUND);
    assert_non_null(strstr(err.message, "view 2"));
    assert_null(r.params);
    const int outside[] = {5};
    assert_int_equal(read_views(shard, outside, 1, &r, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "view 5"));

    /* a shard with no view at all is refused, and leaves no file */
    btf_material e;
    make_material(&default_spec, false, &e);
    char *empty = btf_test_path(dir, "empty.exr");
    assert_int_equal(btf_material_write(empty, &e, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(access(empty, F_OK), -1);
    btf_material_free(&e);
    assert_int_equal(count_entries(dir), 2);

    btf_material_free(&m);
    btf_material_free(&s);
    free(full);
    free(shard);
    free(empty);
    free(dir);
}

/* Same material, same bytes; and shards merged in memory reproduce a single
 * run's file byte for byte (what `btf merge` relies on). */
static void test_determinism(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_determinism");
    char *a = btf_test_path(dir, "a.exr"), *b = btf_test_path(dir, "b.exr");
    char *s1 = btf_test_path(dir, "s1.exr"), *s2 = btf_test_path(dir, "s2.exr");
    char *merged = btf_test_path(dir, "merged.exr");
    spec sp = default_spec;
    sp.precision = BTF_PRECISION_HALF;
    btf_material m, x, y;
    make_material(&sp, true, &m);
    btf_error err = {0};
    assert_int_equal(btf_material_write(a, &m, &err), BTF_OK);
    assert_int_equal(btf_material_write(b, &m, &err), BTF_OK);
    size_t na, nb;
    unsigned char *da = btf_test_read_file(a, &na), *db = btf_test_read_file(b, &nb);
    assert_int_equal(na, nb);
    assert_memory_equal(da, db, na);
    free(db);
    /* the same bytes for any number of writer threads, including more
     * threads than chunks */
    for (int t = 1; t <= 9; t += 4) {
        const btf__material_write_override ov = {.threads = t};
        assert_int_equal(btf__material_write_ex(b, &m, &ov, &err), BTF_OK);
        db = btf_test_read_file(b, &nb);
        assert_int_equal(na, nb);
        assert_memory_equal(da, db, na);
        free(db);
    }

    make_material(&sp, false, &x);
    make_material(&sp, false, &y);
    for (int v = 0; v < 2; v++)
        fill_view(&x, v, 7);
    for (int v = 2; v < sp.n_views; v++)
        fill_view(&y, v, 7);
    assert_int_equal(btf_material_write(s1, &x, &err), BTF_OK);
    assert_int_equal(btf_material_write(s2, &y, &err), BTF_OK);
    btf_material_free(&x);
    btf_material_free(&y);
    assert_int_equal(read_views(s1, NULL, 0, &x, &err), BTF_OK);
    assert_int_equal(read_views(s2, NULL, 0, &y, &err), BTF_OK);
    size_t per = (size_t)x.n_lights * 15, per_r = (size_t)x.n_lights * 6;
    for (int v = 2; v < sp.n_views; v++) { /* move y's views into x */
        x.params[v] = y.params[v];
        y.params[v] = NULL;
        memcpy(x.poly + (size_t)v * per, y.poly + (size_t)v * per, per * sizeof(float));
        memcpy(x.poly_range + (size_t)v * per_r, y.poly_range + (size_t)v * per_r,
               per_r * sizeof(float));
    }
    assert_int_equal(btf_material_write(merged, &x, &err), BTF_OK);
    size_t nm;
    unsigned char *dm = btf_test_read_file(merged, &nm);
    assert_int_equal(nm, na);
    assert_memory_equal(dm, da, na);
    free(dm);
    free(da);
    btf_material_free(&m);
    btf_material_free(&x);
    btf_material_free(&y);
    free(a);
    free(b);
    free(s1);
    free(s2);
    free(merged);
    free(dir);
}

/* OpenEXRCore 3.1 corrupts a chunk whose zlib output is exactly as long as
 * the raw data; ZIPS on this noisy material hits that case in view 3 (found
 * by a round trip that failed before the writer's workaround). */
static void test_exact_size_chunks(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_exact_size");
    char *path = btf_test_path(dir, "m.exr");
    spec sp = {BTF_MODEL_LAFORTUNE, 1, 64, 32, 0, 8, 3, BTF_PRECISION_FLOAT};
    btf_material m, r;
    make_material(&sp, false, &m);
    uint32_t s = 1;
    for (int v = 0; v < sp.n_views; v++) {
        assert_int_equal(btf_material_alloc_view(&m, v, NULL), BTF_OK);
        for (int y = 0; y < sp.height; y++)
            for (int x = 0; x < sp.width; x++)
                for (int c = 0; c < 3; c++) {
                    float tex = 0.5f + 0.3f * sinf(0.3f * (float)x + (float)c) *
                                           cosf(0.2f * (float)y + 0.1f * (float)v);
                    float *q = m.params[v] + ((size_t)(y * sp.width + x) * 3 + (size_t)c) * 5;
                    float dx = 0.2f * (tex - 0.5f) + 0.02f * rng_unit(&s);
                    float dy = -0.1f * (tex - 0.5f) + 0.02f * rng_unit(&s);
                    q[0] = tex * (0.9f + 0.2f * rng_unit(&s));
                    q[1] = dx;
                    q[2] = dy;
                    q[3] = sqrtf(1.0f - dx * dx - dy * dy);
                    q[4] = 1.0f + 39.0f * tex * (0.8f + 0.4f * rng_unit(&s));
                }
    }
    btf__material_write_override ov = {.single_line_zip = true};
    btf_error err = {0};
    assert_int_equal(btf__material_write_ex(path, &m, &ov, &err), BTF_OK);
    assert_int_equal(read_views(path, NULL, 0, &r, &err), BTF_OK);
    for (int v = 0; v < sp.n_views; v++)
        assert_view_equal(&m, &r, v);
    btf_material_free(&m);
    btf_material_free(&r);
    free(path);
    free(dir);
}

/* ---- refusals ----------------------------------------------------------------- */

static char *write_default(const char *dirname, btf_precision precision, size_t *size) {
    char *dir = btf_test_dir(dirname);
    char *path = btf_test_path(dir, "m.exr");
    free(dir);
    spec sp = default_spec;
    sp.precision = precision;
    btf_material m;
    make_material(&sp, true, &m);
    btf_error err = {0};
    assert_int_equal(btf_material_write(path, &m, &err), BTF_OK);
    btf_material_free(&m);
    struct stat st;
    assert_int_equal(stat(path, &st), 0);
    *size = (size_t)st.st_size;
    return path;
}

static void test_truncated(void **state) {
    (void)state;
    size_t size;
    char *path = write_default("material_truncated", BTF_PRECISION_FLOAT, &size);
    size_t n;
    unsigned char *data = btf_test_read_file(path, &n);
    assert_int_equal(n, size);
    char *cut = btf_test_path(getenv("BTF_TEST_TMP") ? getenv("BTF_TEST_TMP") : "/tmp",
                              "material_truncated/cut.exr");
    const size_t offsets[] = {0,        2,        8,           100,      1000,    size / 10,
                              size / 4, size / 2, size - 1000, size - 8, size - 1};
    for (size_t i = 0; i < sizeof offsets / sizeof offsets[0]; i++) {
        assert_int_equal(btf_test_write_file(cut, data, offsets[i]), 0);
        btf_material r;
        btf_error err = {0};
        btf_result res = read_views(cut, NULL, 0, &r, &err);
        assert_int_equal(res, BTF_ERROR_FORMAT);
        assert_non_null(strstr(err.message, cut));
        if (offsets[i] >= 8) /* past the magic number the reader can tell it is cut */
            assert_non_null(strstr(err.message, "truncated"));
        assert_null(r.params);
        /* asking for one view does not hide a cut tail */
        const int first[] = {0};
        assert_int_equal(read_views(cut, first, 1, &r, &err), BTF_ERROR_FORMAT);
    }
    free(data);
    free(cut);
    free(path);
}

static void test_flipped_bytes(void **state) {
    (void)state;
    size_t size;
    char *path = write_default("material_flipped", BTF_PRECISION_HALF, &size);
    size_t n;
    unsigned char *data = btf_test_read_file(path, &n);
    char *bad = btf_test_path(getenv("BTF_TEST_TMP") ? getenv("BTF_TEST_TMP") : "/tmp",
                              "material_flipped/bad.exr");
    /* the middle of the file is parameter data: a clear corruption error */
    data[n / 2] ^= 0x10;
    assert_int_equal(btf_test_write_file(bad, data, n), 0);
    btf_material r;
    btf_error err = {0};
    assert_int_equal(read_views(bad, NULL, 0, &r, &err), BTF_ERROR_CHECKSUM);
    assert_non_null(strstr(err.message, "corrupted"));
    assert_non_null(strstr(err.message, "\"view0"));
    data[n / 2] ^= 0x10;

    /* a flip anywhere is refused or, where it lands in a part not asked for,
     * harmless; never a crash and never a silently different value */
    btf_material ref;
    assert_int_equal(read_views(path, NULL, 0, &ref, &err), BTF_OK);
    int refused = 0, trials = 0;
    for (size_t pos = 0; pos < n; pos += n / 97 + 1, trials++) {
        data[pos] ^= 0x01;
        assert_int_equal(btf_test_write_file(bad, data, n), 0);
        btf_result res = read_views(bad, NULL, 0, &r, &err);
        if (res != BTF_OK) {
            refused++;
            assert_true(err.message[0] != '\0');
        } else {
            for (int v = 0; v < ref.n_views; v++)
                assert_view_equal(&ref, &r, v);
            btf_material_free(&r);
        }
        data[pos] ^= 0x01;
    }
    /* nearly every byte matters; the exceptions are padding such as the
     * unused high bits of header values that the library ignores */
    assert_true(refused >= trials * 9 / 10);
    btf_material_free(&ref);

    /* the header tables have their own checksum: patch one light direction */
    float needle;
    btf_material m;
    make_material(&default_spec, false, &m);
    needle = m.light_dirs[3].x;
    btf_material_free(&m);
    unsigned char *hit = NULL;
    for (size_t i = 0; i + 4 <= n && !hit; i++)
        if (!memcmp(data + i, &needle, 4))
            hit = data + i;
    assert_non_null(hit);
    hit[0] ^= 0x01;
    assert_int_equal(btf_test_write_file(bad, data, n), 0);
    assert_int_equal(read_views(bad, NULL, 0, &r, &err), BTF_ERROR_CHECKSUM);
    assert_non_null(strstr(err.message, "header checksum"));
    free(data);
    free(bad);
    free(path);
}

/* The parameter checksum on its own, where zlib cannot see anything wrong. */
static void test_params_checksum(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_params_crc");
    char *path = btf_test_path(dir, "m.exr");
    btf_material m, r;
    make_material(&default_spec, true, &m);
    btf__material_write_override ov = {.params_crc_xor = 0x00010000u};
    btf_error err = {0};
    assert_int_equal(btf__material_write_ex(path, &m, &ov, &err), BTF_OK);
    assert_int_equal(read_views(path, NULL, 0, &r, &err), BTF_ERROR_CHECKSUM);
    assert_non_null(strstr(err.message, "parameter data checksum mismatch for view 0"));
    assert_non_null(strstr(err.message, "view000"));
    /* the tables alone do not need the parameter data */
    assert_int_equal(read_views(path, (const int[]){0}, 0, &r, &err), BTF_OK);
    btf_material_free(&r);
    btf_material_free(&m);
    free(path);
    free(dir);
}

static void test_wrong_version(void **state) {
    (void)state;
    size_t size;
    char *path = write_default("material_version", BTF_PRECISION_FLOAT, &size);
    size_t n;
    unsigned char *data = btf_test_read_file(path, &n);
    /* name, type name, size 4, value 2 (little-endian): an uncompressed
     * material is written as version 2, the oldest that holds it */
    static const char attr[] = "btfkit.version\0int\0\4\0\0\0\2\0\0\0";
    size_t len = sizeof attr - 1, hits = 0;
    for (size_t i = 0; i + len <= n; i++)
        if (!memcmp(data + i, attr, len)) {
            data[i + len - 4] = 5;
            hits++;
        }
    assert_int_equal(hits, (size_t)default_spec.n_views);
    char *bad = btf_test_path(getenv("BTF_TEST_TMP") ? getenv("BTF_TEST_TMP") : "/tmp",
                              "material_version/v5.exr");
    assert_int_equal(btf_test_write_file(bad, data, n), 0);
    btf_material r;
    btf_error err = {0};
    assert_int_equal(read_views(bad, NULL, 0, &r, &err), BTF_ERROR_VERSION);
    assert_non_null(strstr(err.message, "version 5"));
    assert_non_null(strstr(err.message, "versions 1 to 4"));

    /* a consistent file of another version, as a newer writer would make */
    btf_material m;
    make_material(&default_spec, true, &m);
    btf__material_write_override ov = {.version = 7};
    assert_int_equal(btf__material_write_ex(bad, &m, &ov, &err), BTF_OK);
    assert_int_equal(read_views(bad, NULL, 0, &r, &err), BTF_ERROR_VERSION);
    assert_non_null(strstr(err.message, "version 7"));
    assert_non_null(strstr(err.message, "newer"));
    btf_material_free(&m);
    free(data);
    free(bad);
    free(path);
}

/* Format version 1 (no lobe shape: per-channel lobes) still reads; version 2
 * stores a shared shape's direction and exponent once per lobe (7 channels a
 * lobe instead of 15), reads back the same values in every channel, and
 * refuses to write a "shared" material whose channels disagree. */
static void test_lobe_shape_and_version_1(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_shape");
    char *v1 = btf_test_path(dir, "v1.exr"), *v2 = btf_test_path(dir, "v2.exr");
    char *sh = btf_test_path(dir, "shared.exr");
    btf_material m, r;
    btf_error err = {0};
    make_material(&default_spec, true, &m);
    btf__material_write_override ov = {.version = 1};
    assert_int_equal(btf__material_write_ex(v1, &m, &ov, &err), BTF_OK);
    assert_int_equal(btf_material_write(v2, &m, &err), BTF_OK);
    for (int k = 0; k < 2; k++) {
        assert_int_equal(read_views(k ? v2 : v1, NULL, 0, &r, &err), BTF_OK);
        assert_int_equal(r.lobe_shape, BTF_LOBE_SHAPE_PER_CHANNEL);
        assert_tables_equal(&m, &r);
        for (int v = 0; v < m.n_views; v++)
            assert_view_equal(&m, &r, v);
        btf_material_free(&r);
    }
    /* the shared shape: channel R's direction and exponent in G and B */
    spec sp = default_spec;
    sp.lobes = 2;
    btf_material s2;
    make_material(&sp, true, &s2);
    s2.lobe_shape = BTF_LOBE_SHAPE_SHARED;
    const size_t np = (size_t)s2.n_params, texels = (size_t)s2.width * (size_t)s2.height;
    for (int v = 0; v < s2.n_views; v++)
        for (size_t t = 0; t < texels; t++)
            for (size_t k = 0; k < np; k++)
                for (size_t c = 1; c < 3 && k % 5; c++)
                    s2.params[v][(t * 3 + c) * np + k] = s2.params[v][t * 3 * np + k];
    assert_int_equal(btf_material_write(sh, &s2, &err), BTF_OK);
    assert_int_equal(read_views(sh, NULL, 0, &r, &err), BTF_OK);
    assert_int_equal(r.lobe_shape, BTF_LOBE_SHAPE_SHARED);
    assert_tables_equal(&s2, &r);
    for (int v = 0; v < s2.n_views; v++)
        assert_view_equal(&s2, &r, v);
    btf_material_free(&r);
    /* 2 lobes x (3 rho + 4 shared) channels, against 2 x 15 per channel */
    s2.lobe_shape = BTF_LOBE_SHAPE_PER_CHANNEL;
    char *pc = btf_test_path(dir, "per_channel.exr");
    assert_int_equal(btf_material_write(pc, &s2, &err), BTF_OK);
    size_t n_sh, n_pc;
    unsigned char *d_sh = btf_test_read_file(sh, &n_sh), *d_pc = btf_test_read_file(pc, &n_pc);
    assert_true(n_sh < n_pc);
    free(d_sh);
    free(d_pc);
    /* a "shared" material whose channels disagree is refused, and named */
    s2.lobe_shape = BTF_LOBE_SHAPE_SHARED;
    s2.params[1][(5 * 3 + 2) * np + 4] += 1.0f;
    assert_int_equal(btf_material_write(sh, &s2, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "view 1"));
    assert_non_null(strstr(err.message, "lobe0.n.B"));
    assert_non_null(strstr(err.message, "shared lobe shape"));
    btf_material_free(&s2);
    btf_material_free(&m);
    free(v1);
    free(v2);
    free(sh);
    free(pc);
    free(dir);
}

/* ---- the diffuse term (format version 4) ------------------------------------ */

/* A 2-lobe shared material whose last lobe is the diffuse term (0, 0, 1, e)
 * (e == 0: written without the field, as builds before version 4 did). */
static void make_diffuse(btf_precision precision, double e, bool field, btf_material *m) {
    btf_sampling views, lights;
    make_samplings(default_spec.n_views, default_spec.n_lights, &views, &lights);
    btf_material_create_info ci = {
        .model = BTF_MODEL_LAFORTUNE_POLY,
        .lobes = 2,
        .width = default_spec.width,
        .height = default_spec.height,
        .poly_degree = default_spec.poly_degree,
        .mapping = BTF_MAPPING_MEAN,
        .lobe_shape = BTF_LOBE_SHAPE_SHARED,
        .diffuse = field ? e : 0.0,
        .precision = precision,
        .views = &views,
        .lights = &lights,
    };
    btf_error err = {0};
    assert_int_equal(btf_material_create(&ci, m, &err), BTF_OK);
    btf_sampling_free(&views);
    btf_sampling_free(&lights);
    snprintf(m->settings, sizeof m->settings, "model=laf-poly lobes=2 lobe_shape=shared diffuse=%g",
             e);
    const size_t np = (size_t)m->n_params, texels = (size_t)m->width * (size_t)m->height;
    const float fix[4] = {0.0f, 0.0f, 1.0f, (float)e};
    for (int v = 0; v < m->n_views; v++) {
        fill_view(m, v, 11);
        for (size_t t = 0; t < texels; t++)
            for (size_t c = 0; c < 3; c++) {
                float *p = m->params[v] + (t * 3 + c) * np;
                for (size_t k = 1; k < 5; k++)
                    p[k] = m->params[v][t * 3 * np + k]; /* lobe 0 shared */
                memcpy(p + 6, fix, sizeof fix);          /* lobe 1: the term */
            }
    }
}

/* The channel names of part `part` of an OpenEXR file, sorted, joined by ' '. */
static int exr_channels(const char *path, int part, char *names, size_t cap) {
    exr_context_t ctx = NULL;
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    assert_int_equal(exr_start_read(&ctx, path, &init), EXR_ERR_SUCCESS);
    const exr_attr_chlist_t *cl = NULL;
    assert_int_equal(exr_get_channels(ctx, part, &cl), EXR_ERR_SUCCESS);
    names[0] = '\0';
    for (int i = 0; i < cl->num_channels; i++)
        snprintf(names + strlen(names), cap - strlen(names), "%s%s", i ? " " : "",
                 cl->entries[i].name.str);
    int n = cl->num_channels;
    exr_finish(&ctx);
    return n;
}

/* In place: every occurrence of `from` in the file becomes `to` (same
 * length); the count of occurrences. */
static size_t patch_file(const char *path, const void *from, const void *to, size_t len) {
    size_t n, hits = 0;
    unsigned char *data = btf_test_read_file(path, &n);
    assert_non_null(data);
    for (size_t i = 0; i + len <= n; i++)
        if (!memcmp(data + i, from, len)) {
            memcpy(data + i, to, len);
            hits++;
        }
    assert_int_equal(btf_test_write_file(path, data, n), 0);
    free(data);
    return hits;
}

/* A diffuse material round-trips at float and half with 10 channels a
 * texel (lobe 0's 7 + diffuse.R/G/B), the exponent in btfkit.diffuse, as
 * version 4; an exponent half cannot hold reads back exactly. */
static void test_diffuse_roundtrip(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_diffuse");
    char *path = btf_test_path(dir, "d.exr"), *two = btf_test_path(dir, "two.exr");
    const double exps[2] = {2.0, 2.3};
    for (int pi = 0; pi < 2; pi++)
        for (int ei = 0; ei < 2; ei++) {
            const btf_precision prec = pi ? BTF_PRECISION_HALF : BTF_PRECISION_FLOAT;
            btf_material m, r;
            btf_error err = {0};
            make_diffuse(prec, exps[ei], true, &m);
            assert_true(m.diffuse == (double)(float)exps[ei]);
            assert_int_equal(btf_material_write(path, &m, &err), BTF_OK);
            assert_int_equal(read_views(path, NULL, 0, &r, &err), BTF_OK);
            assert_int_equal(r.format_version, BTF_MATERIAL_FORMAT_VERSION_DIFFUSE);
            assert_true(r.diffuse == m.diffuse);
            assert_tables_equal(&m, &r);
            for (int v = 0; v < m.n_views; v++) {
                if (!pi) {
                    assert_view_equal(&m, &r, v);
                    continue;
                }
                for (size_t i = 0; i < view_floats(&m); i++) {
                    const size_t k = i % (size_t)m.n_params;
                    /* the term's direction and exponent exactly, the rest as half */
                    const float want = k > 5 ? m.params[v][i]
                                             : btf_half_to_float(btf_float_to_half(m.params[v][i]));
                    assert_memory_equal(&r.params[v][i], &want, sizeof want);
                }
            }
            /* written again it is the same file */
            assert_int_equal(btf_material_write(two, &r, &err), BTF_OK);
            size_t n1, n2;
            unsigned char *a = btf_test_read_file(path, &n1), *b = btf_test_read_file(two, &n2);
            assert_int_equal(n1, n2);
            assert_memory_equal(a, b, n1);
            free(a);
            free(b);
            btf_material_free(&r);
            char names[512];
            assert_int_equal(exr_channels(path, 0, names, sizeof names), 10);
            assert_string_equal(names, "diffuse.B diffuse.G diffuse.R lobe0.dx lobe0.dy lobe0.dz "
                                       "lobe0.n lobe0.rho.B lobe0.rho.G lobe0.rho.R");
            /* payload: 10 values a texel, against 14 for the 2-lobe layout */
            const double texels = (double)m.width * m.height * m.n_views;
            const double remap = (double)m.n_views * m.n_lights * 3.0 * (m.poly_degree + 3) * 4.0;
            const double bytes = pi ? 2.0 : 4.0;
            assert_true(btf_material_payload_bytes(&m) == texels * 10.0 * bytes + remap);
            m.diffuse = 0.0;
            assert_true(btf_material_payload_bytes(&m) == texels * 14.0 * bytes + remap);
            /* the same parameters as two lobes: 14 channels, version 2, larger */
            assert_int_equal(btf_material_write(two, &m, &err), BTF_OK);
            assert_int_equal(exr_channels(two, 0, names, sizeof names), 14);
            struct stat s1, s2;
            assert_int_equal(stat(path, &s1), 0);
            assert_int_equal(stat(two, &s2), 0);
            assert_true(s1.st_size < s2.st_size);
            assert_int_equal(read_views(two, NULL, 0, &r, &err), BTF_OK);
            assert_int_equal(r.format_version, BTF_MATERIAL_FORMAT_VERSION_UNCOMPRESSED);
            assert_true(r.diffuse == 0.0);
            btf_material_free(&r);
            btf_material_free(&m);
        }
    free(path);
    free(two);
    free(dir);
}

/* What btf_material_validate and the writer refuse of a diffuse material:
 * the wrong model or shape, an exponent out of range, a last lobe that is not
 * the term (named with its view, texel and value; no file left). */
static void test_diffuse_refusals(void **state) {
    (void)state;
    btf_sampling views, lights;
    make_samplings(2, 4, &views, &lights);
    btf_material_create_info ci = {.model = BTF_MODEL_LAFORTUNE,
                                   .lobes = 2,
                                   .width = 4,
                                   .height = 3,
                                   .lobe_shape = BTF_LOBE_SHAPE_SHARED,
                                   .diffuse = 2.0,
                                   .views = &views,
                                   .lights = &lights};
    btf_material m;
    btf_error err = {0};
    assert_int_equal(btf_material_create(&ci, &m, &err), BTF_OK);
    btf_material_free(&m);
    const struct {
        btf_model_kind model;
        int lobes;
        btf_lobe_shape shape;
        double e;
        const char *msg;
    } bad[] = {
        {BTF_MODEL_LAFORTUNE, 1, BTF_LOBE_SHAPE_SHARED, 2.0, "at least 2 lobes"},
        {BTF_MODEL_LAFORTUNE, 2, BTF_LOBE_SHAPE_PER_CHANNEL, 2.0, "shared lobe shape"},
        {BTF_MODEL_HSH, 0, BTF_LOBE_SHAPE_PER_CHANNEL, 2.0, "Lafortune"},
        {BTF_MODEL_LAFORTUNE, 2, BTF_LOBE_SHAPE_SHARED, 500.5, "diffuse exponent 500.5"},
        {BTF_MODEL_LAFORTUNE, 2, BTF_LOBE_SHAPE_SHARED, -1.0, "diffuse exponent -1"},
        {BTF_MODEL_LAFORTUNE, 2, BTF_LOBE_SHAPE_SHARED, NAN, "diffuse exponent"},
        {BTF_MODEL_LAFORTUNE, 2, BTF_LOBE_SHAPE_SHARED, 1e-300, "below the float range"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        ci.model = bad[i].model;
        ci.lobes = bad[i].lobes;
        ci.lobe_shape = bad[i].shape;
        ci.diffuse = bad[i].e;
        assert_int_equal(btf_material_create(&ci, &m, &err), BTF_ERROR_INVALID_ARGUMENT);
        if (!strstr(err.message, bad[i].msg))
            fail_msg("case %zu: %s", i, err.message);
    }
    btf_sampling_free(&views);
    btf_sampling_free(&lights);

    char *dir = btf_test_dir("material_diffuse_bad");
    char *path = btf_test_path(dir, "d.exr");
    make_diffuse(BTF_PRECISION_HALF, 2.0, true, &m);
    const size_t np = (size_t)m.n_params;
    const size_t t = 1 * (size_t)m.width + 3; /* texel (3, 1) */
    const int field[4] = {6, 7, 8, 9};
    const char *names[4] = {"lobe1.dx", "lobe1.dy", "lobe1.dz", "lobe1.n"};
    for (int f = 0; f < 4; f++)
        for (size_t c = 0; c < 3; c++) {
            float *x = &m.params[2][(t * 3 + c) * np + (size_t)field[f]];
            const float keep = *x;
            *x = f == 2 ? 0.75f : 0.25f;
            assert_int_equal(btf_material_write(path, &m, &err), BTF_ERROR_INVALID_ARGUMENT);
            assert_non_null(strstr(err.message, "view 2, texel (3, 1)"));
            assert_non_null(strstr(err.message, names[f]));
            assert_non_null(strstr(err.message, f == 2 ? "0.75" : "0.25"));
            assert_non_null(strstr(err.message, "(0, 0, 1, 2)"));
            assert_int_equal(access(path, F_OK), -1); /* nothing written */
            assert_int_equal(count_entries(dir), 0);
            *x = keep;
        }
    /* -0 is not 0 either: the reader would give +0 back */
    m.params[0][6] = -0.0f;
    assert_int_equal(btf_material_write(path, &m, &err), BTF_ERROR_INVALID_ARGUMENT);
    m.params[0][6] = 0.0f;
    assert_int_equal(btf_material_write(path, &m, &err), BTF_OK);
    btf_material_free(&m);
    free(path);
    free(dir);
}

/* The reader refuses a version 4 file whose diffuse attribute and channels
 * disagree or whose attribute is damaged, and a version 3 file (a 2-lobe
 * diffuse material of the builds before) still reads as it did. */
static void test_diffuse_reader(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_diffuse_read");
    char *path = btf_test_path(dir, "d.exr");
    btf_material m, r;
    btf_error err = {0};
    make_diffuse(BTF_PRECISION_HALF, 2.0, true, &m);
    /* "btfkit.diffuse" float 2.0 (little-endian) */
    static const char attr2[] = "btfkit.diffuse\0float\0\4\0\0\0\0\0\0\x40";
    char attr3[sizeof attr2], attrn[sizeof attr2], renamed[sizeof attr2];
    const size_t len = sizeof attr2 - 1;
    memcpy(attr3, attr2, sizeof attr2);
    attr3[len - 2] = 0x40; /* 3.0f = 0x40400000 */
    memcpy(attrn, attr2, sizeof attr2);
    attrn[len - 1] = (char)0xc0; /* -2.0f */
    memcpy(renamed, attr2, sizeof attr2);
    renamed[13] = 'F'; /* btfkit.diffusF: not the attribute */
    const struct {
        const char *to;
        btf_result r;
        const char *msg;
    } cases[] = {
        {attr3, BTF_ERROR_CHECKSUM, "header checksum mismatch"},
        {attrn, BTF_ERROR_FORMAT, "btfkit.diffuse is -2"},
        {renamed, BTF_ERROR_CHECKSUM, "header checksum mismatch"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        assert_int_equal(btf_material_write(path, &m, &err), BTF_OK);
        assert_int_equal(patch_file(path, attr2, cases[i].to, len), (size_t)m.n_views);
        assert_int_equal(read_views(path, NULL, 0, &r, &err), cases[i].r);
        if (!strstr(err.message, cases[i].msg) || !strstr(err.message, path))
            fail_msg("case %zu: %s", i, err.message);
        assert_non_null(strstr(err.message, "view000"));
    }
    /* the attribute in a file of an older version */
    btf__material_write_override ov = {.version = 3};
    assert_int_equal(btf__material_write_ex(path, &m, &ov, &err), BTF_OK);
    assert_int_equal(read_views(path, NULL, 0, &r, &err), BTF_ERROR_FORMAT);
    assert_non_null(strstr(err.message, "btfkit.diffuse in a version 3 file"));
    /* the channels of the term without the attribute that gives its exponent */
    btf__material_write_override no_attr = {.no_diffuse_attr = true};
    assert_int_equal(btf__material_write_ex(path, &m, &no_attr, &err), BTF_OK);
    assert_int_equal(read_views(path, NULL, 0, &r, &err), BTF_ERROR_FORMAT);
    assert_non_null(strstr(err.message, "of a diffuse term, but the part has no btfkit.diffuse"));
    btf_material_free(&m);

    /* a version 3 file of the 2-lobe layout, as `btf fit --diffuse` wrote it */
    make_diffuse(BTF_PRECISION_HALF, 2.0, false, &m);
    assert_int_equal(btf__material_write_ex(path, &m, &ov, &err), BTF_OK);
    char names[512];
    assert_int_equal(exr_channels(path, 0, names, sizeof names), 14);
    assert_int_equal(read_views(path, NULL, 0, &r, &err), BTF_OK);
    assert_int_equal(r.format_version, 3);
    assert_true(r.diffuse == 0.0);
    assert_int_equal(r.lobes, 2);
    assert_tables_equal(&m, &r);
    assert_non_null(strstr(r.settings, "diffuse=2"));
    for (int v = 0; v < m.n_views; v++)
        for (size_t i = 0; i < view_floats(&m); i++)
            assert_true(r.params[v][i] == btf_half_to_float(btf_float_to_half(m.params[v][i])));
    btf_material_free(&r);
    btf_material_free(&m);
    free(path);
    free(dir);
}

static void test_view_count_mismatch(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_count");
    char *path = btf_test_path(dir, "m.exr");
    btf_material m, r;
    make_material(&default_spec, false, &m);
    fill_view(&m, 2, 1);
    btf__material_write_override ov = {.n_parts_delta = 1};
    btf_error err = {0};
    assert_int_equal(btf__material_write_ex(path, &m, &ov, &err), BTF_OK);
    assert_int_equal(read_views(path, NULL, 0, &r, &err), BTF_ERROR_MISMATCH);
    assert_non_null(strstr(err.message, "1 parts but its header says 2"));
    int *views = NULL, count = 0;
    assert_int_equal(btf_material_file_views(path, NULL, &views, &count, &err), BTF_ERROR_MISMATCH);
    assert_null(views);
    btf_material_free(&m);
    free(path);
    free(dir);
}

static void test_foreign_files(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_foreign");
    char *img = btf_test_path(dir, "image.exr");
    float px[4 * 3 * 3];
    for (int i = 0; i < 36; i++)
        px[i] = (float)i / 36.0f;
    btf_image_write_info wi = {
        .path = img, .width = 4, .height = 3, .channels = 3, .pixels = px, .bits = 16};
    btf_error err = {0};
    assert_int_equal(btf_image_write_exr(&wi, &err), BTF_OK);
    btf_material r;
    assert_int_equal(read_views(img, NULL, 0, &r, &err), BTF_ERROR_FORMAT);
    assert_non_null(strstr(err.message, "not a btfkit material"));

    char *txt = btf_test_path(dir, "notes.exr");
    assert_int_equal(btf_test_write_file(txt, "hello, world\n", 13), 0);
    assert_int_equal(read_views(txt, NULL, 0, &r, &err), BTF_ERROR_FORMAT);
    assert_non_null(strstr(err.message, "not an OpenEXR file"));

    char *missing = btf_test_path(dir, "missing.exr");
    assert_int_equal(read_views(missing, NULL, 0, &r, &err), BTF_ERROR_NOT_FOUND);
    assert_non_null(strstr(err.message, "missing.exr"));
    assert_int_equal(read_views(dir, NULL, 0, &r, &err), BTF_ERROR_IO); /* a directory */
    free(img);
    free(txt);
    free(missing);
    free(dir);
}

static void test_unwritable(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_unwritable");
    btf_material m;
    make_material(&default_spec, true, &m);
    btf_error err = {0};
    char *nodir = btf_test_path(dir, "no/such/dir/m.exr");
    assert_int_equal(btf_material_write(nodir, &m, &err), BTF_ERROR_IO);
    assert_non_null(strstr(err.message, nodir));
    /* a parent that is a file */
    char *file = btf_test_path(dir, "file");
    assert_int_equal(btf_test_write_file(file, "x", 1), 0);
    char *under = btf_test_path(file, "m.exr");
    assert_int_equal(btf_material_write(under, &m, &err), BTF_ERROR_IO);
    /* permissions only bind a non-root user */
    char *ro = btf_test_path(dir, "ro");
    assert_int_equal(mkdir(ro, 0555), 0);
    char *inro = btf_test_path(ro, "m.exr");
    if (geteuid() != 0) {
        assert_int_equal(btf_material_write(inro, &m, &err), BTF_ERROR_IO);
        assert_int_equal(count_entries(ro), 0);
    }
    chmod(ro, 0755);
    assert_int_equal(count_entries(dir), 2); /* "file" and "ro": nothing else left */
    btf_material_free(&m);
    free(nodir);
    free(file);
    free(under);
    free(ro);
    free(inro);
    free(dir);
}

static void test_bad_values_refused(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_nan");
    char *path = btf_test_path(dir, "m.exr");
    btf_material m;
    make_material(&default_spec, true, &m);
    btf_error err = {0};
    size_t where = (size_t)((3 * 24 + 5) * 3 + 1) * 5 + 4; /* texel (5, 3), G, n */
    m.params[2][where] = NAN;
    assert_int_equal(btf_material_write(path, &m, &err), BTF_ERROR_BAD_VALUE);
    assert_non_null(strstr(err.message, "NaN"));
    assert_non_null(strstr(err.message, "view 2"));
    assert_non_null(strstr(err.message, "texel (5, 3), lobe0.n.G"));
    m.params[2][where] = INFINITY;
    assert_int_equal(btf_material_write(path, &m, &err), BTF_ERROR_BAD_VALUE);
    m.params[2][where] = 1.0f;
    m.poly[17] = NAN;
    assert_int_equal(btf_material_write(path, &m, &err), BTF_ERROR_BAD_VALUE);
    assert_non_null(strstr(err.message, "polynomial"));
    m.poly[17] = 0.0f;
    m.poly_range[3] = -INFINITY;
    assert_int_equal(btf_material_write(path, &m, &err), BTF_ERROR_BAD_VALUE);
    m.poly_range[3] = 1.0f;
    m.precision = BTF_PRECISION_HALF;
    m.params[0][0] = 1e6f; /* fine in float, infinite in half */
    assert_int_equal(btf_material_write(path, &m, &err), BTF_ERROR_BAD_VALUE);
    assert_non_null(strstr(err.message, "half"));
    assert_int_equal(count_entries(dir), 0);
    m.precision = BTF_PRECISION_FLOAT;
    assert_int_equal(btf_material_write(path, &m, &err), BTF_OK);
    assert_int_equal(count_entries(dir), 1);
    btf_material_free(&m);
    free(path);
    free(dir);
}

/* ---- btf info ------------------------------------------------------------------ */

static char *capture_info(const char *path, bool json, int *rc) {
    char *dir = btf_test_dir("material_info_out");
    char *out = btf_test_path(dir, json ? "out.json" : "out.txt");
    fflush(stdout);
    int saved = dup(1);
    int fd = open(out, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    assert_true(saved >= 0 && fd >= 0);
    dup2(fd, 1);
    close(fd);
    *rc = btf_info_material(path, json);
    fflush(stdout);
    dup2(saved, 1);
    close(saved);
    size_t n;
    char *text = btf_test_read_file(out, &n);
    assert_non_null(text);
    char *z = realloc(text, n + 1);
    z[n] = '\0';
    free(out);
    free(dir);
    return z;
}

static void test_info(void **state) {
    (void)state;
    char *dir = btf_test_dir("material_info");
    char *path = btf_test_path(dir, "m.exr");
    btf_material m;
    spec sp = default_spec;
    sp.precision = BTF_PRECISION_HALF;
    make_material(&sp, false, &m);
    for (int v = 0; v < 5; v++)
        if (v != 2)
            fill_view(&m, v, 3);
    btf_error err = {0};
    assert_int_equal(btf_material_write(path, &m, &err), BTF_OK);
    btf_material_free(&m);
    struct stat st;
    assert_int_equal(stat(path, &st), 0);

    int rc;
    char *text = capture_info(path, false, &rc);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(text, "laf-poly, 1 lobe"));
    assert_non_null(strstr(text, "4 of 5 present: 0-1,3-4"));
    assert_non_null(strstr(text, "24 x 20"));
    assert_non_null(strstr(text, "half"));
    assert_non_null(strstr(text, "degree 4, mean mapping"));
    assert_non_null(strstr(text, "tol=1e-6"));
    char bytes[64];
    snprintf(bytes, sizeof bytes, "(%lld bytes)", (long long)st.st_size);
    assert_non_null(strstr(text, bytes));
    free(text);

    text = capture_info(path, true, &rc);
    assert_int_equal(rc, 0);
    assert_int_equal(text[0], '{');
    assert_non_null(strstr(text, "\"views_present\": [0, 1, 3, 4]"));
    assert_non_null(
        strstr(text, "\"settings\": \"model=laf-poly lobes=1 tol=1e-6 \\\"quoted\\\"\""));
    snprintf(bytes, sizeof bytes, "\"bytes\": %lld,", (long long)st.st_size);
    assert_non_null(strstr(text, bytes));
    /* raw: 4 views x 7 lights x 24 x 20 x 3 bytes */
    assert_non_null(strstr(text, "\"raw_bytes\": 40320,"));
    char ratio[64];
    snprintf(ratio, sizeof ratio, "\"compression_ratio\": %.3f}", 40320.0 / (double)st.st_size);
    assert_non_null(strstr(text, ratio));
    free(text);

    char *missing = btf_test_path(dir, "missing.exr");
    fflush(stderr);
    text = capture_info(missing, false, &rc);
    assert_int_equal(rc, 1);
    free(text);
    free(missing);
    free(path);
    free(dir);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_names_and_counts),
        cmocka_unit_test(test_index_helpers),
        cmocka_unit_test(test_create_validates),
        cmocka_unit_test(test_roundtrip_float_all_models),
        cmocka_unit_test(test_roundtrip_half),
        cmocka_unit_test(test_shards_and_subsets),
        cmocka_unit_test(test_determinism),
        cmocka_unit_test(test_exact_size_chunks),
        cmocka_unit_test(test_truncated),
        cmocka_unit_test(test_flipped_bytes),
        cmocka_unit_test(test_params_checksum),
        cmocka_unit_test(test_wrong_version),
        cmocka_unit_test(test_lobe_shape_and_version_1),
        cmocka_unit_test(test_diffuse_roundtrip),
        cmocka_unit_test(test_diffuse_refusals),
        cmocka_unit_test(test_diffuse_reader),
        cmocka_unit_test(test_view_count_mismatch),
        cmocka_unit_test(test_foreign_files),
        cmocka_unit_test(test_unwritable),
        cmocka_unit_test(test_bad_values_refused),
        cmocka_unit_test(test_info),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
