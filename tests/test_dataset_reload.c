/* btf_dataset_reload_view: loading views one after another into the same
 * btf_view_data gives exactly what a fresh btf_dataset_load_view gives, keeps
 * the buffers when the size matches (the sample buffer and, through the
 * data's cache, the decoded images'), and leaves the data freed and zeroed on
 * failure. */
#include "btf/btf_dataset.h"
#include "test_util.h"

#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void test_reload_matches_fresh_loads(void **state) {
    (void)state;
    char *dir = btf_test_dir("dataset_reload");
    char *data = btf_test_path(dir, "wool8");
    assert_int_equal(
        btf_test_system("'%s' synth --material wool --size 8 --out '%s' --quiet --threads 2",
                        btf_test_cli(), data),
        0);
    btf_dataset_open_info oi = {.path = data, .threads = 2};
    btf_dataset *ds = NULL;
    btf_error err = {0};
    assert_int_equal(btf_dataset_open(&oi, &ds, &err), BTF_OK);
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    assert_true(d.n_views >= 3);

    btf_view_data reused;
    memset(&reused, 0, sizeof reused);
    const float *first = NULL;
    /* out of order, and one view twice, so that every load overwrites
     * different earlier contents */
    const int order[] = {2, 0, d.n_views - 1, 0, 1};
    for (size_t k = 0; k < sizeof order / sizeof order[0]; k++) {
        const int v = order[k];
        btf_view_data fresh;
        assert_int_equal(btf_dataset_load_view(ds, v, &fresh, &err), BTF_OK);
        if (btf_dataset_reload_view(ds, v, &reused, &err) != BTF_OK)
            fail_msg("reload of view %d: %s", v, err.message);
        if (k == 0)
            first = reused.samples;
        else
            assert_ptr_equal(reused.samples, first);
        assert_int_equal(reused.view, v);
        assert_int_equal(reused.width, fresh.width);
        assert_int_equal(reused.height, fresh.height);
        assert_int_equal(reused.n_lights, fresh.n_lights);
        assert_memory_equal(&reused.view_dir, &fresh.view_dir, sizeof fresh.view_dir);
        assert_memory_equal(reused.light_dirs, fresh.light_dirs,
                            sizeof(btf_direction) * (size_t)fresh.n_lights);
        assert_memory_equal(reused.samples, fresh.samples,
                            sizeof(float) * 3 * (size_t)fresh.width * (size_t)fresh.height *
                                (size_t)fresh.n_lights);
        btf_view_data_free(&fresh);
    }

    /* a failed reload frees what the data held */
    assert_int_equal(btf_dataset_reload_view(ds, d.n_views, &reused, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_null(reused.samples);
    assert_null(reused.light_dirs);
    assert_int_equal(reused.n_lights, 0);
    assert_int_equal(btf_dataset_reload_view(ds, 0, NULL, &err), BTF_ERROR_INVALID_ARGUMENT);
    /* and the zeroed data loads again */
    assert_int_equal(btf_dataset_reload_view(ds, 1, &reused, &err), BTF_OK);
    assert_non_null(reused.samples);
    btf_view_data_free(&reused);
    btf_dataset_close(ds);
    free(data);
    free(dir);
}

/* Atomic: the dataset's decoders allocate from several threads at once. */
typedef struct counting {
    atomic_long allocs, frees;
} counting;

static void *count_alloc(void *user, size_t size) {
    atomic_fetch_add(&((counting *)user)->allocs, 1);
    return malloc(size);
}

static void count_free(void *user, void *p) {
    if (p)
        atomic_fetch_add(&((counting *)user)->frees, 1);
    free(p);
}

/* A reload into the same data decodes into the images of the last one: far
 * fewer allocations than a fresh load, which takes one buffer per image at
 * least; every allocation is given back, on failure too. */
static void test_reload_reuses_image_buffers(void **state) {
    (void)state;
    char *dir = btf_test_dir("dataset_reload_cache");
    char *data = btf_test_path(dir, "stone8");
    assert_int_equal(
        btf_test_system("'%s' synth --material stone --size 8 --out '%s' --quiet --threads 2",
                        btf_test_cli(), data),
        0);
    counting c;
    atomic_init(&c.allocs, 0);
    atomic_init(&c.frees, 0);
    const btf_allocator a = {count_alloc, count_free, &c};
    btf_dataset_open_info oi = {.path = data, .threads = 2, .allocator = &a};
    btf_dataset *ds = NULL;
    btf_error err = {0};
    assert_int_equal(btf_dataset_open(&oi, &ds, &err), BTF_OK);
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);

    btf_view_data fresh = {0}, reused = {0};
    const long held_by_dataset = c.allocs - c.frees;
    long a0 = c.allocs;
    assert_int_equal(btf_dataset_load_view(ds, 0, &fresh, &err), BTF_OK);
    const long per_fresh_load = c.allocs - a0;
    const int n_lights = fresh.n_lights;
    assert_true(per_fresh_load > 4);
    print_message("allocations of a fresh load: %ld (%d images)\n", per_fresh_load, n_lights);
    btf_view_data_free(&fresh);
    assert_int_equal(c.allocs - c.frees, held_by_dataset);

    assert_int_equal(btf_dataset_reload_view(ds, 0, &reused, &err), BTF_OK);
    assert_non_null(reused.cache);
    a0 = c.allocs;
    assert_int_equal(btf_dataset_reload_view(ds, 1, &reused, &err), BTF_OK);
    const long per_reload = c.allocs - a0;
    print_message("allocations of a reload: %ld\n", per_reload);
    assert_true(per_reload < per_fresh_load / 2);
    /* and the reloaded view is the one a fresh load gives */
    assert_int_equal(btf_dataset_load_view(ds, 1, &fresh, &err), BTF_OK);
    assert_memory_equal(reused.samples, fresh.samples,
                        sizeof(float) * 3 * (size_t)fresh.width * (size_t)fresh.height *
                            (size_t)fresh.n_lights);
    btf_view_data_free(&fresh);

    /* a failed reload releases the cache with the rest */
    assert_int_equal(btf_dataset_reload_view(ds, d.n_views, &reused, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_null(reused.cache);
    assert_int_equal(btf_dataset_reload_view(ds, 2, &reused, &err), BTF_OK);
    btf_view_data_free(&reused);
    assert_null(reused.cache);
    assert_int_equal(c.allocs - c.frees, held_by_dataset);
    btf_dataset_close(ds);
    assert_int_equal(c.allocs, c.frees);
    free(data);
    free(dir);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_reload_matches_fresh_loads),
        cmocka_unit_test(test_reload_reuses_image_buffers),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
