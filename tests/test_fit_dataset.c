/* btf_fit_dataset (btf_fit.h): the loop `btf fit` runs, called as a library.
 * A fit through the API writes the bytes `btf fit` writes; a call whose final
 * write fails keeps its checkpoints and the next call resumes from them to
 * the same bytes; the events come in order; bad arguments are refused
 * before anything is written. */
#include "test_util.h"

#include "btf/btf_dataset.h"
#include "btf/btf_fit.h"
#include "btf/btf_material.h"
#include "btf/btf_synth.h"

#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#define N_VIEWS 6

static char *root;    /* this test's folder */
static char *dataset; /* btf synth --material stone --size 8 */
static btf_dataset *ds;
static const int views[N_VIEWS] = {0, 1, 2, 5, 9, 40};

static int setup(void **state) {
    (void)state;
    root = btf_test_dir("fit_dataset");
    dataset = btf_test_path(root, "stone8");
    btf_synth_create_info si = {.material = BTF_SYNTH_STONE, .size = 8, .seed = 3, .threads = 2};
    btf_error err = {0};
    if (btf_synth_generate(&si, dataset, &err) != BTF_OK) {
        fprintf(stderr, "synth: %s\n", err.message);
        return -1;
    }
    btf_dataset_open_info oi = {.path = dataset, .threads = 2};
    if (btf_dataset_open(&oi, &ds, &err) != BTF_OK) {
        fprintf(stderr, "open: %s\n", err.message);
        return -1;
    }
    return 0;
}

static int teardown(void **state) {
    (void)state;
    btf_dataset_close(ds);
    free(dataset);
    free(root);
    return 0;
}

/* The info `btf fit DATASET -o out --views 0-2,5,9,40` builds. */
static btf_fit_dataset_info cli_info(const char *out, const char *ckdir, int threads) {
    return (btf_fit_dataset_info){.dataset = ds,
                                  .output = out,
                                  .views = views,
                                  .n_views = N_VIEWS,
                                  .model = BTF_MODEL_LAFORTUNE_POLY,
                                  .lobes = 1,
                                  .poly_degree = 4,
                                  .mapping = BTF_MAPPING_MEAN,
                                  .lobe_shape = BTF_LOBE_SHAPE_SHARED,
                                  .diffuse = BTF_DIFFUSE_DEFAULT_EXPONENT,
                                  .precision = BTF_PRECISION_HALF,
                                  .threads = threads,
                                  .checkpoint_dir = ckdir,
                                  .resume = 1};
}

static void assert_same_file(const char *a, const char *b) {
    size_t na = 0, nb = 0;
    unsigned char *da = btf_test_read_file(a, &na), *db = btf_test_read_file(b, &nb);
    assert_non_null(da);
    assert_non_null(db);
    assert_int_equal(na, nb);
    assert_memory_equal(da, db, na);
    free(da);
    free(db);
}

static bool exists(const char *path) {
    struct stat st;
    return stat(path, &st) == 0;
}

/* What the events say, and that they come in order. */
typedef struct event_log {
    int begins, dones, progress, removed;
    int open_view; /* the view begun and not yet done, or -1 */
    double last_fraction;
    int last_index;
    bool in_order;
    const char *make_dir_at_last; /* a folder created where the output goes */
} event_log;

static void on_event(void *user, const btf_fit_event *ev) {
    event_log *g = user;
    switch (ev->kind) {
    case BTF_FIT_EVENT_TEMP_REMOVED:
        g->removed++;
        break;
    case BTF_FIT_EVENT_VIEW_BEGIN:
        g->in_order &= g->open_view < 0 && ev->index == g->last_index + 1 && ev->count > 0 &&
                       ev->index <= ev->count;
        g->open_view = ev->view;
        g->last_fraction = 0.0;
        g->begins++;
        break;
    case BTF_FIT_EVENT_VIEW_PROGRESS:
        g->in_order &=
            ev->view == g->open_view && ev->fraction >= g->last_fraction && ev->fraction <= 1.0;
        g->last_fraction = ev->fraction;
        g->progress++;
        break;
    case BTF_FIT_EVENT_VIEW_DONE:
        g->in_order &= ev->view == g->open_view && ev->stats &&
                       ev->stats->fits == 8 * 8 && /* shared lobe shape: one joint fit a texel */
                       ev->stats->rmse >= ev->stats->mae;
        g->open_view = -1;
        g->last_index = ev->index;
        g->dones++;
        if (g->make_dir_at_last && ev->index == ev->count)
            assert_int_equal(mkdir(g->make_dir_at_last, 0777), 0);
        break;
    }
}

static void test_same_bytes_as_the_cli(void **state) {
    (void)state;
    char *cli_out = btf_test_path(root, "cli.exr"), *api_out = btf_test_path(root, "api.exr");
    assert_int_equal(btf_test_system("%s fit %s -o %s --views 0-2,5,9,40 --threads 2 -q",
                                     btf_test_cli(), dataset, cli_out),
                     0);
    for (int threads = 1; threads <= 3; threads += 2) {
        char *ckdir = btf_test_path(root, "api.ckpt");
        event_log g = {.open_view = -1, .in_order = true};
        btf_fit_dataset_info info = cli_info(api_out, ckdir, threads);
        info.on_event = on_event;
        info.user = &g;
        btf_fit_dataset_summary s;
        btf_error err = {0};
        assert_int_equal(btf_fit_dataset(&info, &s, &err), BTF_OK);
        assert_same_file(cli_out, api_out);
        assert_true(g.in_order);
        assert_int_equal(g.begins, N_VIEWS);
        assert_int_equal(g.dones, N_VIEWS);
        assert_true(g.progress >= N_VIEWS);
        assert_int_equal(s.views_selected, N_VIEWS);
        assert_int_equal(s.views_fitted, N_VIEWS);
        assert_int_equal(s.views_resumed, 0);
        assert_int_equal(s.fits, (size_t)N_VIEWS * 8 * 8);
        assert_int_equal(s.failed_stage, BTF_FIT_STAGE_NONE);
        assert_true(s.mae > 0.0 && s.rmse >= s.mae);
        assert_non_null(strstr(s.settings, "model=laf-poly lobes=2 poly_degree=4"));
        assert_non_null(strstr(s.settings, " diffuse=2"));
        assert_false(exists(ckdir)); /* removed with the material written */
        free(ckdir);
        unlink(api_out);
    }
    free(cli_out);
    free(api_out);
}

/* The final write fails (a folder stands where the material goes): the
 * checkpoints stay, and the next call writes the material from them alone. */
static void test_resume_after_a_failed_write(void **state) {
    (void)state;
    char *ref = btf_test_path(root, "ref.exr"), *out = btf_test_path(root, "resumed.exr");
    char *ckdir = btf_test_path(root, "resumed.ckpt");
    btf_fit_dataset_info info = cli_info(ref, NULL, 2);
    btf_error err = {0};
    btf_fit_dataset_summary full;
    assert_int_equal(btf_fit_dataset(&info, &full, &err), BTF_OK);
    assert_int_equal(full.views_in_error, N_VIEWS);

    event_log g = {.open_view = -1, .in_order = true, .make_dir_at_last = out};
    info = cli_info(out, ckdir, 2);
    info.on_event = on_event;
    info.user = &g;
    btf_fit_dataset_summary s;
    assert_int_not_equal(btf_fit_dataset(&info, &s, &err), BTF_OK);
    assert_int_equal(s.failed_stage, BTF_FIT_STAGE_WRITE);
    assert_int_equal(s.checkpoints_kept, N_VIEWS);
    assert_true(g.in_order);
    assert_int_equal(rmdir(out), 0);
    for (int i = 0; i < N_VIEWS; i++) {
        char name[32];
        snprintf(name, sizeof name, "view%03d.exr", views[i]);
        char *ck = btf_test_path(ckdir, name);
        assert_true(exists(ck));
        free(ck);
    }

    g = (event_log){.open_view = -1, .in_order = true};
    assert_int_equal(btf_fit_dataset(&info, &s, &err), BTF_OK);
    assert_int_equal(s.views_resumed, N_VIEWS);
    assert_int_equal(s.views_fitted, 0);
    assert_int_equal(g.begins, 0);
    /* the error is the whole material's, the resumed views' included */
    assert_int_equal(s.views_in_error, N_VIEWS);
    assert_true(fabs(s.mae - full.mae) < 1e-12);
    assert_true(fabs(s.rmse - full.rmse) < 1e-12);
    assert_same_file(ref, out);
    assert_false(exists(ckdir));

    /* without resume the same checkpoints would be ignored: all refitted */
    assert_int_equal(unlink(out), 0);
    assert_int_equal(mkdir(out, 0777), 0);
    g = (event_log){.open_view = -1, .in_order = true, .make_dir_at_last = NULL};
    assert_int_not_equal(btf_fit_dataset(&info, &s, &err), BTF_OK);
    assert_int_equal(rmdir(out), 0);
    info.resume = 0;
    assert_int_equal(btf_fit_dataset(&info, &s, &err), BTF_OK);
    assert_int_equal(s.views_resumed, 0);
    assert_int_equal(s.views_fitted, N_VIEWS);
    assert_same_file(ref, out);
    free(ref);
    free(out);
    free(ckdir);
}

static int writes_open;
static int writes_seen;
static void write_begin(void *user) {
    (void)user;
    __atomic_add_fetch(&writes_open, 1, __ATOMIC_SEQ_CST);
    __atomic_add_fetch(&writes_seen, 1, __ATOMIC_SEQ_CST);
}
static void write_end(void *user) {
    (void)user;
    __atomic_sub_fetch(&writes_open, 1, __ATOMIC_SEQ_CST);
}

/* Every file written is bracketed by the hooks: the output check, one
 * checkpoint a view and the material. */
static void test_write_hooks(void **state) {
    (void)state;
    char *out = btf_test_path(root, "hooks.exr"), *ckdir = btf_test_path(root, "hooks.ckpt");
    btf_fit_dataset_info info = cli_info(out, ckdir, 2);
    info.write_begin = write_begin;
    info.write_end = write_end;
    btf_error err = {0};
    assert_int_equal(btf_fit_dataset(&info, NULL, &err), BTF_OK);
    assert_int_equal(writes_open, 0);
    assert_int_equal(writes_seen, 1 + N_VIEWS + 1);
    free(out);
    free(ckdir);
}

static void test_bad_arguments(void **state) {
    (void)state;
    char *out = btf_test_path(root, "bad.exr");
    btf_error err = {0};
    btf_fit_dataset_summary s;
    int bad[2] = {0, 81};
    btf_fit_dataset_info info = cli_info(out, NULL, 1);
    info.views = bad;
    info.n_views = 2;
    assert_int_equal(btf_fit_dataset(&info, &s, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "view 81"));
    assert_int_equal(s.failed_stage, BTF_FIT_STAGE_SETUP);
    info.n_views = 0;
    assert_int_equal(btf_fit_dataset(&info, &s, &err), BTF_ERROR_INVALID_ARGUMENT);
    info = cli_info(out, NULL, 1);
    info.write_begin = write_begin;
    assert_int_equal(btf_fit_dataset(&info, &s, &err), BTF_ERROR_INVALID_ARGUMENT);
    info = cli_info("/nonexistent-folder/x.exr", NULL, 1);
    assert_int_equal(btf_fit_dataset(&info, &s, &err), BTF_ERROR_IO);
    assert_non_null(strstr(err.message, "/nonexistent-folder/x.exr"));
    assert_int_equal(btf_fit_dataset(NULL, &s, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_false(exists(out));
    free(out);
}

/* Issue 14 item 2: checkpoints of one dataset are not resumed into a fit of
 * another of the same shape (a synthetic wool after a stone of the same
 * size), nor after the dataset's images changed; the run is refused with a
 * message naming the checkpoint, and nothing is fitted. */
static void test_checkpoints_of_another_dataset(void **state) {
    (void)state;
    char *out = btf_test_path(root, "ident.exr"), *ckdir = btf_test_path(root, "ident.ckpt");
    char *other = btf_test_path(root, "wool8");
    btf_synth_create_info si = {.material = BTF_SYNTH_WOOL, .size = 8, .seed = 3, .threads = 2};
    btf_error err = {0};
    assert_int_equal(btf_synth_generate(&si, other, &err), BTF_OK);
    btf_dataset *ds2 = NULL;
    btf_dataset_open_info oi = {.path = other, .threads = 2};
    assert_int_equal(btf_dataset_open(&oi, &ds2, &err), BTF_OK);

    /* stone's checkpoints, kept by a failed final write */
    event_log g = {.open_view = -1, .in_order = true, .make_dir_at_last = out};
    btf_fit_dataset_info info = cli_info(out, ckdir, 2);
    info.on_event = on_event;
    info.user = &g;
    btf_fit_dataset_summary s;
    assert_int_not_equal(btf_fit_dataset(&info, &s, &err), BTF_OK);
    assert_int_equal(s.checkpoints_kept, N_VIEWS);
    assert_int_equal(rmdir(out), 0);

    /* the same command on wool: refused, the checkpoints untouched */
    info = cli_info(out, ckdir, 2);
    info.dataset = ds2;
    assert_int_equal(btf_fit_dataset(&info, &s, &err), BTF_ERROR_MISMATCH);
    assert_int_equal(s.failed_stage, BTF_FIT_STAGE_SETUP);
    assert_int_equal(s.views_fitted, 0);
    assert_non_null(strstr(err.message, "view000.exr"));
    assert_non_null(strstr(err.message, "another dataset"));
    assert_non_null(strstr(err.message, "image files"));
    assert_false(exists(out));
    char *ck0 = btf_test_path(ckdir, "view000.exr");
    assert_true(exists(ck0));

    /* stone with one image touched: refused too */
    char ident[BTF_DATASET_IDENTITY_MAX];
    btf_dataset_identity(ds, ident, sizeof ident);
    const char *img = btf_dataset_image_path(ds, 0, 0);
    assert_non_null(img);
    struct timespec later[2] = {{.tv_sec = 1000000000}, {.tv_sec = 1000000000}};
    assert_int_equal(utimensat(AT_FDCWD, img, later, 0), 0);
    char touched[BTF_DATASET_IDENTITY_MAX];
    btf_dataset_identity(ds, touched, sizeof touched);
    assert_string_not_equal(ident, touched);
    assert_true(btf_dataset_identity_matches(
        ident, touched, BTF_DATASET_IDENTITY_DIRS | BTF_DATASET_IDENTITY_FILES, NULL, 0));
    info.dataset = ds;
    assert_int_equal(btf_fit_dataset(&info, &s, &err), BTF_ERROR_MISMATCH);
    assert_non_null(strstr(err.message, "modification times"));

    /* without resume the run fits afresh and records its dataset */
    info.resume = 0;
    assert_int_equal(btf_fit_dataset(&info, &s, &err), BTF_OK);
    assert_int_equal(s.views_fitted, N_VIEWS);
    btf_material m;
    btf_material_read_info ri = {.path = out};
    assert_int_equal(btf_material_read(&ri, &m, &err), BTF_OK);
    assert_string_equal(m.dataset, touched);
    char why[200];
    char ident2[BTF_DATASET_IDENTITY_MAX];
    btf_dataset_identity(ds2, ident2, sizeof ident2);
    assert_false(btf_dataset_identity_matches(m.dataset, ident2, BTF_DATASET_IDENTITY_FILES, why,
                                              sizeof why));
    assert_non_null(strstr(why, "image files"));
    btf_material_free(&m);
    btf_dataset_close(ds2);
    free(ck0);
    free(out);
    free(ckdir);
    free(other);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_same_bytes_as_the_cli),
        cmocka_unit_test(test_resume_after_a_failed_write),
        cmocka_unit_test(test_write_hooks),
        cmocka_unit_test(test_bad_arguments),
        cmocka_unit_test(test_checkpoints_of_another_dataset),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
