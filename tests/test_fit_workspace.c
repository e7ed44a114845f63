/* btf_fit_workspace: a workspace reused across views of different sizes and
 * models gives the bytes a call without one gives, its memory comes from its
 * allocator and all goes back, and an allocation failure is reported. Also
 * btf_fit_view's vectorised check for non-finite samples. */
#include "btf/btf_model.h"
#include "test_util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Counts the allocator's traffic and fails every allocation from number
 * `fail_at` on (0: never). */
typedef struct counting {
    size_t allocs, frees, fail_at, live_bytes_max;
    int failed;
} counting;

static void *count_alloc(void *user, size_t size) {
    counting *c = user;
    if (c->fail_at && c->allocs + 1 >= c->fail_at) {
        c->failed = 1;
        return NULL;
    }
    c->allocs++;
    if (size > c->live_bytes_max)
        c->live_bytes_max = size;
    return malloc(size);
}

static void count_free(void *user, void *p) {
    counting *c = user;
    if (p)
        c->frees++;
    free(p);
}

typedef struct view {
    int w, h;
    btf_view_data data;
} view;

/* The synthetic view of btf_test_lobe_view, bent by the curve the remap
 * undoes: a view the remap does not fall back to the identity on. */
static void make_view(view *v, const btf_sampling *lights, int w, int h, uint64_t seed) {
    v->w = w;
    v->h = h;
    btf_test_lobe_view(&v->data, lights, 3, w, h, seed, 1);
}

static void free_view(view *v) {
    free(v->data.light_dirs);
    free(v->data.samples);
}

static void make_material(const btf_sampling *views, const btf_sampling *lights,
                          btf_model_kind model, int w, int h, btf_material *m) {
    btf_material_create_info ci = {.model = model,
                                   .lobes = model == BTF_MODEL_PTM ? 0 : 1,
                                   .width = w,
                                   .height = h,
                                   .poly_degree = model == BTF_MODEL_LAFORTUNE_POLY ? 4 : 0,
                                   .mapping = BTF_MAPPING_HISTOGRAM,
                                   .views = views,
                                   .lights = lights};
    btf_error err = {0};
    if (btf_material_create(&ci, m, &err) != BTF_OK)
        fail_msg("material: %s", err.message);
}

static btf_result fit(const view *v, btf_material *m, btf_fit_workspace *ws, int threads,
                      btf_fit_view_stats *st, btf_error *err) {
    btf_fit_view_info info = {.data = &v->data,
                              .material = m,
                              .view = 3,
                              .model = m->model,
                              .lobes = m->lobes,
                              .poly_degree = m->poly_degree,
                              .mapping = m->mapping,
                              .threads = threads,
                              .workspace = ws};
    return btf_fit_view(&info, st, err);
}

static void assert_same(const btf_material *a, const btf_material *b, const btf_fit_view_stats *sa,
                        const btf_fit_view_stats *sb) {
    const size_t pf = (size_t)a->width * (size_t)a->height * 3 * (size_t)a->n_params;
    assert_memory_equal(a->params[3], b->params[3], pf * sizeof(float));
    if (a->poly_degree > 0) {
        const size_t n = (size_t)a->n_views * (size_t)a->n_lights * 3;
        assert_memory_equal(a->poly, b->poly, n * (size_t)(a->poly_degree + 1) * sizeof(float));
        assert_memory_equal(a->poly_range, b->poly_range, n * 2 * sizeof(float));
    }
    assert_true(sa->mae == sb->mae && sa->rmse == sb->rmse);
    assert_int_equal(sa->iterations_median, sb->iterations_median);
    assert_int_equal(sa->iterations_p99, sb->iterations_p99);
    assert_int_equal(sa->remap_identity, sb->remap_identity);
}

/* Big, small, big again, across models and thread counts: the workspace
 * grows, is reused for less, and keeps nothing that leaks into a result. */
static void test_reuse_across_sizes(void **state) {
    (void)state;
    btf_sampling views, lights;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &views, NULL), BTF_OK);
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &lights, NULL), BTF_OK);
    static const struct {
        int w, h, threads;
        btf_model_kind model;
    } runs[] = {
        {20, 18, 2, BTF_MODEL_LAFORTUNE_POLY},
        {7, 5, 1, BTF_MODEL_LAFORTUNE_POLY},
        {9, 11, 3, BTF_MODEL_PTM},
        {12, 4, 2, BTF_MODEL_LAFORTUNE},
        {24, 20, 1, BTF_MODEL_LAFORTUNE_POLY},
        {3, 2, 2, BTF_MODEL_LAFORTUNE_POLY},
    };
    counting cnt = {0};
    btf_allocator alloc = {count_alloc, count_free, &cnt};
    btf_fit_workspace *ws = NULL;
    btf_error err = {0};
    assert_int_equal(btf_fit_workspace_create(&alloc, &ws, &err), BTF_OK);
    assert_non_null(ws);
    for (size_t i = 0; i < sizeof runs / sizeof runs[0]; i++) {
        view v;
        make_view(&v, &lights, runs[i].w, runs[i].h, 77 + i);
        btf_material a, b;
        make_material(&views, &lights, runs[i].model, runs[i].w, runs[i].h, &a);
        make_material(&views, &lights, runs[i].model, runs[i].w, runs[i].h, &b);
        btf_fit_view_stats sa, sb;
        if (fit(&v, &a, NULL, runs[i].threads, &sa, &err) != BTF_OK)
            fail_msg("fit without workspace: %s", err.message);
        if (fit(&v, &b, ws, runs[i].threads, &sb, &err) != BTF_OK)
            fail_msg("fit with workspace: %s", err.message);
        assert_same(&a, &b, &sa, &sb);
        if (runs[i].model == BTF_MODEL_LAFORTUNE_POLY)
            assert_true(sb.remap_identity < (size_t)lights.count * 3);
        btf_material_free(&a);
        btf_material_free(&b);
        free_view(&v);
    }
    /* the buffers came from the workspace's allocator, and stay there
     * between calls: the last, smallest view allocated nothing new */
    const size_t before_last = cnt.allocs;
    {
        view v;
        make_view(&v, &lights, 5, 5, 5);
        btf_material m;
        make_material(&views, &lights, BTF_MODEL_LAFORTUNE_POLY, 5, 5, &m);
        if (fit(&v, &m, ws, 2, NULL, &err) != BTF_OK)
            fail_msg("fit with workspace: %s", err.message);
        btf_material_free(&m);
        free_view(&v);
    }
    assert_int_equal(cnt.allocs, before_last);
    /* the two 24 x 20 image-major copies */
    assert_true(cnt.live_bytes_max >= (size_t)24 * 20 * 3 * (size_t)lights.count * sizeof(float));
    assert_true(cnt.allocs > cnt.frees);
    btf_fit_workspace_destroy(ws);
    assert_int_equal(cnt.allocs, cnt.frees);
    btf_fit_workspace_destroy(NULL);
    btf_sampling_free(&views);
    btf_sampling_free(&lights);
}

/* Every allocation the workspace makes fails in turn: each is reported as
 * out of memory, and the same workspace then fits the view as if nothing had
 * happened. */
static void test_allocation_failure(void **state) {
    (void)state;
    btf_sampling views, lights;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &views, NULL), BTF_OK);
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &lights, NULL), BTF_OK);
    view v;
    make_view(&v, &lights, 10, 9, 3);
    btf_material ref;
    make_material(&views, &lights, BTF_MODEL_LAFORTUNE_POLY, 10, 9, &ref);
    btf_fit_view_stats sr;
    btf_error err = {0};
    if (fit(&v, &ref, NULL, 2, &sr, &err) != BTF_OK)
        fail_msg("reference fit: %s", err.message);

    static char sentinel;
    btf_fit_workspace *ws = (btf_fit_workspace *)(void *)&sentinel; /* must be overwritten */
    counting failing = {.fail_at = 1};
    btf_allocator fa = {count_alloc, count_free, &failing};
    assert_int_equal(btf_fit_workspace_create(&fa, &ws, &err), BTF_ERROR_OUT_OF_MEMORY);
    assert_null(ws);
    assert_non_null(strstr(err.message, "out of memory"));
    assert_int_equal(btf_fit_workspace_create(NULL, NULL, &err), BTF_ERROR_INVALID_ARGUMENT);

    int failures = 0;
    for (size_t at = 2;; at++) {
        counting cnt = {.fail_at = at};
        btf_allocator alloc = {count_alloc, count_free, &cnt};
        assert_int_equal(btf_fit_workspace_create(&alloc, &ws, &err), BTF_OK);
        btf_material m;
        make_material(&views, &lights, BTF_MODEL_LAFORTUNE_POLY, 10, 9, &m);
        memset(err.message, 0, sizeof err.message);
        btf_fit_view_stats st;
        btf_result r = fit(&v, &m, ws, 2, &st, &err);
        if (!cnt.failed) {
            /* past the last allocation: every buffer was had */
            assert_int_equal(r, BTF_OK);
            assert_same(&ref, &m, &sr, &st);
            btf_material_free(&m);
            btf_fit_workspace_destroy(ws);
            assert_int_equal(cnt.allocs, cnt.frees);
            break;
        }
        failures++;
        assert_int_equal(r, BTF_ERROR_OUT_OF_MEMORY);
        assert_non_null(strstr(err.message, "view 3"));
        assert_non_null(strstr(err.message, "out of memory"));
        /* the workspace survives the failure and serves the next call */
        cnt.fail_at = 0;
        if (fit(&v, &m, ws, 2, &st, &err) != BTF_OK)
            fail_msg("fit after a failure: %s", err.message);
        assert_same(&ref, &m, &sr, &st);
        btf_material_free(&m);
        btf_fit_workspace_destroy(ws);
        assert_int_equal(cnt.allocs, cnt.frees);
        assert_true(at < 100);
    }
    /* recon, meas and the smaller buffers: several allocations were tried */
    assert_true(failures >= 5);
    btf_material_free(&ref);
    free_view(&v);
    btf_sampling_free(&views);
    btf_sampling_free(&lights);
}

/* The finiteness check runs four samples at a time with a scalar tail: a bad
 * sample in either part, and the first of two, is the one named. */
static void test_nonfinite_named(void **state) {
    (void)state;
    btf_sampling views, lights;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &views, NULL), BTF_OK);
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &lights, NULL), BTF_OK);
    /* 7 x 5 texels x 3 x 81 samples: 8505, one past a multiple of four */
    view v;
    make_view(&v, &lights, 7, 5, 9);
    const size_t nl = (size_t)lights.count, n = 7 * 5 * 3 * nl;
    btf_material m;
    make_material(&views, &lights, BTF_MODEL_LAFORTUNE_POLY, 7, 5, &m);
    btf_error err = {0};
    v.data.samples[n - 1] = INFINITY;
    assert_int_equal(fit(&v, &m, NULL, 2, NULL, &err), BTF_ERROR_BAD_VALUE);
    assert_non_null(
        strstr(err.message, "texel 34 (x 6, y 4) channel B light 80: sample is infinite"));
    v.data.samples[(12 * 3 + 0) * nl + 5] = -INFINITY;
    v.data.samples[(20 * 3 + 2) * nl + 9] = NAN;
    assert_int_equal(fit(&v, &m, NULL, 1, NULL, &err), BTF_ERROR_BAD_VALUE);
    assert_non_null(
        strstr(err.message, "texel 12 (x 5, y 1) channel R light 5: sample is infinite"));
    btf_material_free(&m);
    free_view(&v);
    btf_sampling_free(&views);
    btf_sampling_free(&lights);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_reuse_across_sizes),
        cmocka_unit_test(test_allocation_failure),
        cmocka_unit_test(test_nonfinite_named),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
