/* One allocator rule for every object: the allocator is copied at create and
 * used at free, and free functions take only the object. Each object here is
 * created through a counting allocator whose struct the caller then points at
 * a decoy counter: the object must free every block through its own copy
 * (the real counter back to zero) and never touch the decoy. */
#include "btf/btf_dataset.h"
#include "btf/btf_image.h"
#include "btf/btf_interp.h"
#include "btf/btf_material.h"
#include "btf/btf_model.h"
#include "btf/btf_sampling.h"
#include "btf/btf_synth.h"
#include "test_util.h"

#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

/* Atomic: the dataset decodes its images on worker threads, which allocate
 * through the same allocator at once. */
typedef struct counter {
    atomic_long live, calls;
} counter;

static void *count_alloc(void *user, size_t size) {
    counter *c = user;
    c->live++;
    c->calls++;
    return malloc(size);
}

static void count_free(void *user, void *ptr) {
    counter *c = user;
    c->live--;
    c->calls++;
    free(ptr);
}

typedef struct fixture {
    counter real, decoy;
    btf_allocator a; /* the caller's struct: repointed at the decoy after create */
} fixture;

static void arm(fixture *f) {
    memset(f, 0, sizeof *f);
    f->a = (btf_allocator){count_alloc, count_free, &f->real};
}

/* After the create: the caller's struct changes (as a stack struct that went
 * out of scope would); the object must not notice. */
static void repoint(fixture *f) {
    assert_true(f->real.live > 0);
    f->a.user = &f->decoy;
}

static void check_released(const fixture *f, const char *what) {
    if (f->real.live != 0 || f->decoy.calls != 0)
        fail_msg("%s: %ld blocks left in the create allocator, %ld calls on the caller's "
                 "changed struct",
                 what, (long)atomic_load(&f->real.live), (long)atomic_load(&f->decoy.calls));
}

static void test_sampling_and_interp(void **state) {
    (void)state;
    fixture f;
    arm(&f);
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, &f.a, &s, NULL), BTF_OK);
    repoint(&f);
    btf_sampling_free(&s);
    check_released(&f, "btf_sampling");

    btf_sampling v, l;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &v, NULL), BTF_OK);
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &l, NULL), BTF_OK);
    arm(&f);
    btf_interp_tables t;
    btf_interp_tables_create_info ti = {.views = &v, .lights = &l, .size = 16, .allocator = &f.a};
    assert_int_equal(btf_interp_tables_create(&ti, &t, NULL), BTF_OK);
    repoint(&f);
    btf_interp_tables_free(&t);
    check_released(&f, "btf_interp_tables");

    arm(&f);
    btf_triangulation tri;
    btf_triangulation_create_info tci = {.sampling = &v, .allocator = &f.a};
    assert_int_equal(btf_triangulation_create(&tci, &tri, NULL), BTF_OK);
    btf_interp_table table;
    btf_interp_walk walk;
    assert_int_equal(btf_interp_table_create(&tri, 8, &table, NULL), BTF_OK);
    assert_int_equal(btf_interp_walk_create(&tri, 8, &walk, NULL), BTF_OK);
    repoint(&f);
    btf_interp_table_free(&table);
    btf_interp_walk_free(&walk);
    btf_triangulation_free(&tri);
    check_released(&f, "btf_triangulation, btf_interp_table, btf_interp_walk");

    arm(&f);
    btf_lafortune_fitter *lf = NULL;
    btf_lafortune_fitter_info li = {
        .dirs = l.dirs, .n_dirs = l.count, .lobes = 2, .allocator = &f.a};
    assert_int_equal(btf_lafortune_fitter_create(&li, &lf, NULL), BTF_OK);
    btf_linear_fitter *hf = NULL;
    assert_int_equal(btf_linear_fitter_create(BTF_MODEL_HSH, l.dirs, l.count, &f.a, &hf, NULL),
                     BTF_OK);
    btf_fit_workspace *ws = NULL;
    assert_int_equal(btf_fit_workspace_create(&f.a, &ws, NULL), BTF_OK);
    repoint(&f);
    btf_lafortune_fitter_destroy(lf);
    btf_linear_fitter_destroy(hf);
    btf_fit_workspace_destroy(ws);
    check_released(&f, "fitters and workspace");
    btf_sampling_free(&v);
    btf_sampling_free(&l);
}

static void test_material(void **state) {
    (void)state;
    btf_sampling v, l;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &v, NULL), BTF_OK);
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &l, NULL), BTF_OK);
    fixture f;
    arm(&f);
    btf_material_create_info ci = {.model = BTF_MODEL_LAFORTUNE_POLY,
                                   .lobes = 1,
                                   .width = 4,
                                   .height = 4,
                                   .poly_degree = 2,
                                   .views = &v,
                                   .lights = &l,
                                   .allocator = &f.a};
    btf_material m;
    assert_int_equal(btf_material_create(&ci, &m, NULL), BTF_OK);
    repoint(&f);
    /* allocations after the create go through the copy too */
    assert_int_equal(btf_material_alloc_view(&m, 3, NULL), BTF_OK);
    assert_int_equal(f.decoy.calls, 0);
    char *dir = btf_test_dir("allocator");
    char *path = btf_test_path(dir, "m.exr");
    assert_int_equal(btf_material_write(path, &m, NULL), BTF_OK);
    btf_material_free(&m);
    check_released(&f, "btf_material (created)");

    arm(&f);
    int view = 3;
    btf_material_read_info ri = {.path = path, .views = &view, .n_views = 1, .allocator = &f.a};
    assert_int_equal(btf_material_read(&ri, &m, NULL), BTF_OK);
    repoint(&f);
    btf_material_free(&m);
    check_released(&f, "btf_material (read)");
    free(path);
    free(dir);
    btf_sampling_free(&v);
    btf_sampling_free(&l);
}

static void test_image_dataset_synth(void **state) {
    (void)state;
    char *dir = btf_test_dir("allocator-image");
    char *path = btf_test_path(dir, "i.png");
    float px[4 * 3 * 3] = {0.5f};
    btf_image_write_info wi = {.path = path, .width = 4, .height = 3, .channels = 3, .pixels = px};
    assert_int_equal(btf_image_write(&wi, NULL), BTF_OK);
    fixture f;
    arm(&f);
    btf_image img;
    btf_image_load_info li = {.path = path, .allocator = &f.a};
    assert_int_equal(btf_image_load(&li, &img, NULL), BTF_OK);
    repoint(&f);
    btf_image_free(&img);
    check_released(&f, "btf_image");
    free(path);
    free(dir);

    /* A view's data outlives its dataset and is freed without it. */
    char *lp = btf_test_path(getenv("BTF_TEST_DATA"), "rti/loewenkopf/dirs.lp");
    arm(&f);
    btf_dataset *ds = NULL;
    btf_dataset_open_info oi = {.path = lp, .allocator = &f.a, .threads = 2};
    btf_error err = {0};
    if (btf_dataset_open(&oi, &ds, &err) != BTF_OK)
        fail_msg("%s", err.message);
    btf_view_data vd = {0};
    assert_int_equal(btf_dataset_load_view(ds, 0, &vd, &err), BTF_OK);
    btf_view_data again = {0};
    assert_int_equal(btf_dataset_reload_view(ds, 0, &again, &err), BTF_OK);
    assert_int_equal(btf_dataset_reload_view(ds, 0, &again, &err), BTF_OK); /* reuses */
    repoint(&f);
    btf_dataset_close(ds);
    assert_true(f.real.live > 0); /* the views' blocks */
    btf_view_data_free(&vd);
    btf_view_data_free(&again);
    check_released(&f, "btf_dataset, btf_view_data");
    free(lp);

    arm(&f);
    btf_synth *s = NULL;
    btf_synth_create_info si = {.material = BTF_SYNTH_WOOL, .size = 16, .allocator = &f.a};
    assert_int_equal(btf_synth_create(&si, &s, NULL), BTF_OK);
    repoint(&f);
    btf_synth_destroy(s);
    check_released(&f, "btf_synth");
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sampling_and_interp),
        cmocka_unit_test(test_material),
        cmocka_unit_test(test_image_dataset_synth),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
