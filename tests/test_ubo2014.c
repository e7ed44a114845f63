/* The Bonn BTF database `.btf` reader (fit/src/dataset/dataset_ubo2014.c)
 * through btf_dataset_open: every variant built by the tests' writer reads
 * back to the scalar precision, in the dataset's order, flipped; a file
 * truncated anywhere, or with any field made hostile, is refused with a
 * message naming the file and the field; the UBO2014 sampling is recognised
 * and a mismatch reported. */
#include "btf14_write.h"
#include "test_util.h"

#include "btf/btf_dataset.h"
#include "btf/btf_sampling.h"
#include "core/internal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

static char *dir;

/* 3 views, 4 lights, in an order the dataset must sort */
static const float view_deg[] = {45, 90, 0, 0, 30, 270};
static const float light_deg[] = {60, 10, 15, 200, 0, 0, 75, 330};

static float *radians(const float *deg, int n) {
    float *r = malloc((size_t)n * 2 * sizeof *r);
    for (int i = 0; i < 2 * n; i++)
        r[i] = (float)(deg[i] * PI / 180.0);
    return r;
}

static void small_spec(btf_test_btf14 *s, btf_test_btf14_kind kind, int scalar) {
    memset(s, 0, sizeof *s);
    s->kind = kind;
    s->rotations = -1;
    s->version = 1;
    s->scalar_size = scalar;
    s->n_views = 3;
    s->n_lights = 4;
    s->width = 5;
    s->height = 3;
    s->view_angles = radians(view_deg, 3);
    s->light_angles = radians(light_deg, 4);
    s->components[0] = 3;
    s->components[1] = kind == BTF_TEST_DFMF ? 2 : 3;
    s->components[2] = kind == BTF_TEST_DFMF ? 4 : 3;
}

static void free_spec(btf_test_btf14 *s) {
    free((void *)s->view_angles);
    free((void *)s->light_angles);
    btf_test_btf14_free(s);
}

static char *write_spec(btf_test_btf14 *s, const char *name, btf_test_bytes *bytes) {
    assert_int_equal(btf_test_btf14_build(s, bytes), 0);
    char *path = btf_test_path(dir, name);
    assert_int_equal(btf_test_write_file(path, bytes->data, bytes->size), 0);
    return path;
}

static int file_index(const float *deg_list, int n, const btf_direction *d) {
    for (int i = 0; i < n; i++)
        if (fabsf(deg_list[2 * i] - d->theta_deg) < 1e-3f &&
            (d->theta_deg < 1e-3f || fabsf(deg_list[2 * i + 1] - d->phi_deg) < 1e-3f))
            return i;
    return -1;
}

/* Opens the file and compares every sample with the writer's values. */
static void check_reads_back(btf_test_btf14 *s, const char *path, double *worst_out) {
    btf_dataset_open_info oi = {.path = path};
    btf_dataset *ds = NULL;
    btf_error err = {0};
    btf_result r = btf_dataset_open(&oi, &ds, &err);
    if (r != BTF_OK)
        fail_msg("%s", err.message);
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.layout, BTF_LAYOUT_UBO2014);
    assert_string_equal(btf_layout_name(d.layout), "ubo2014");
    assert_int_equal(d.width, s->width);
    assert_int_equal(d.height, s->height);
    assert_int_equal(d.n_views, s->n_views);
    assert_int_equal(d.n_lights, s->n_lights);
    assert_int_equal(d.n_images, s->n_views * s->n_lights);
    assert_int_equal(d.n_missing, 0);
    const char *cont = btf_dataset_container(ds);
    assert_non_null(cont);
    static const char *const sig[] = {"!DFMF08FC", "!FMF12FCE", "!FMF06FC"};
    assert_non_null(strstr(cont, sig[s->kind]));
    btf_view_data reused = {0};
    double worst = 0.0;
    float prev_theta = -1.0f, prev_phi = -1.0f;
    for (int v = 0; v < d.n_views; v++) {
        const btf_direction *vd = btf_dataset_view_dir(ds, v);
        assert_true(vd->theta_deg > prev_theta ||
                    (vd->theta_deg == prev_theta && vd->phi_deg > prev_phi));
        prev_theta = vd->theta_deg;
        prev_phi = vd->phi_deg;
        int fv = file_index(view_deg, s->n_views, vd);
        assert_true(fv >= 0);
        btf_view_data vw = {0};
        r = btf_dataset_load_view(ds, v, &vw, &err);
        if (r != BTF_OK)
            fail_msg("%s", err.message);
        assert_int_equal(btf_dataset_reload_view(ds, v, &reused, &err), BTF_OK);
        assert_int_equal(vw.n_lights, s->n_lights);
        for (int l = 0; l < vw.n_lights; l++) {
            int fl = file_index(light_deg, s->n_lights, &vw.light_dirs[l]);
            assert_true(fl >= 0);
            for (int y = 0; y < s->height; y++)
                for (int x = 0; x < s->width; x++) {
                    double want[3];
                    btf_test_btf14_value(s, fv, fl, x, y, want);
                    size_t t = (size_t)y * (size_t)s->width + (size_t)x;
                    for (int c = 0; c < 3; c++) {
                        size_t i = (t * 3 + (size_t)c) * (size_t)vw.n_lights + (size_t)l;
                        double got = vw.samples[i];
                        double e = fabs(got - want[c]) / (1.0 + fabs(want[c]));
                        worst = e > worst ? e : worst;
                        if (e > 1e-5)
                            fail_msg("%s: view %d light %d texel (%d,%d) ch %d: got %.9g, want "
                                     "%.9g",
                                     path, v, l, x, y, c, got, want[c]);
                        assert_true(got >= 0.0);
                        assert_true(reused.samples[i] == vw.samples[i]);
                    }
                }
        }
        btf_view_data_free(&vw);
    }
    btf_view_data_free(&reused);
    btf_dataset_close(ds);
    if (worst_out)
        *worst_out = worst;
}

static void test_every_variant_reads_back(void **state) {
    (void)state;
    int files = 0;
    double worst_all[9] = {0};
    for (int kind = 0; kind < 3; kind++)
        for (int si = 0; si < 3; si++)
            for (int variant = 0; variant < 4; variant++) {
                static const int scalars[] = {2, 4, 8};
                btf_test_btf14 s;
                small_spec(&s, (btf_test_btf14_kind)kind, scalars[si]);
                s.version = 1 + variant;            /* every header version */
                s.rotations = variant & 1 ? 2 : -1; /* with and without 'R' */
                if (kind == BTF_TEST_DFMF)
                    s.color_model = variant >= 2 ? 11 : 0;
                if (kind == BTF_TEST_FMF1) {
                    s.ext_version = variant % 3; /* 0, 1, 2, 0 */
                    s.drr = s.ext_version >= 1 && variant != 2 ? 1 : 0;
                }
                bool logy = s.color_model == 11 || s.drr;
                /* log-space factors stay small; linear ones mostly positive */
                btf_test_btf14_random(&s, 100 + (uint64_t)files, logy ? -0.4 : -0.1,
                                      logy ? 0.4 : 0.9);
                char name[64];
                snprintf(name, sizeof name, "v%d_%d_%d.btf", kind, scalars[si], variant);
                btf_test_bytes bytes;
                char *path = write_spec(&s, name, &bytes);
                double worst = 0.0;
                check_reads_back(&s, path, &worst);
                int slot = kind * 3 + si;
                worst_all[slot] = worst > worst_all[slot] ? worst : worst_all[slot];
                btf_test_bytes_free(&bytes);
                free(path);
                free_spec(&s);
                files++;
            }
    for (int i = 0; i < 9; i++)
        printf("  kind %d, %d-byte scalars: worst relative error %.2e\n", i / 3,
               i % 3 == 0   ? 2
               : i % 3 == 1 ? 4
                            : 8,
               worst_all[i]);
    assert_int_equal(files, 36);
}

/* The file's origin is at the bottom: the first column of SxV is the bottom
 * left texel. One component, SxV = column index, U = 1. */
static void test_flip_and_order(void **state) {
    (void)state;
    btf_test_btf14 s;
    small_spec(&s, BTF_TEST_FMF0, 4);
    s.components[0] = s.components[1] = s.components[2] = 1;
    btf_test_btf14_random(&s, 1, 0.0, 1.0);
    for (int i = 0; i < s.n_views * s.n_lights * 3; i++)
        s.u[0][i] = 1.0 + (i % 3); /* R = col, G = 2 col, B = 3 col */
    for (int j = 0; j < s.width * s.height; j++)
        s.sxv[0][j] = j;
    btf_test_bytes bytes;
    char *path = write_spec(&s, "flip.btf", &bytes);
    btf_dataset_open_info oi = {.path = path};
    btf_dataset *ds = NULL;
    btf_error err = {0};
    assert_int_equal(btf_dataset_open(&oi, &ds, &err), BTF_OK);
    btf_view_data vw = {0};
    assert_int_equal(btf_dataset_load_view(ds, 0, &vw, &err), BTF_OK);
    const int L = vw.n_lights;
    /* texel (0, 0), the top left, is the file's column (height - 1) * width */
    assert_true(vw.samples[0] == (float)((s.height - 1) * s.width));
    /* texel (4, 2), the bottom right, is column 4 */
    size_t t = 2 * 5 + 4;
    assert_true(vw.samples[(t * 3 + 0) * (size_t)L] == 4.0f);
    assert_true(vw.samples[(t * 3 + 2) * (size_t)L + 3] == 12.0f);
    btf_view_data_free(&vw);
    /* out of range views are refused, not read */
    assert_int_equal(btf_dataset_load_view(ds, 3, &vw, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, path));
    btf_dataset_close(ds);
    btf_test_bytes_free(&bytes);
    free(path);
    free_spec(&s);
}

static void expect_refused(const char *path, btf_result want, const char *words) {
    btf_dataset_open_info oi = {.path = path};
    btf_dataset *ds = NULL;
    btf_error err = {0};
    btf_result r = btf_dataset_open(&oi, &ds, &err);
    if (r == BTF_OK)
        fail_msg("%s: opened, expected a refusal mentioning '%s'", path, words);
    assert_null(ds);
    if (want != BTF_OK && r != want)
        fail_msg("%s: result %d (%s), expected %d mentioning '%s'", path, r, err.message, want,
                 words);
    if (!strstr(err.message, path) || (words && !strstr(err.message, words)))
        fail_msg("%s: message '%s' does not name the file and '%s'", path, err.message, words);
}

/* Every prefix of two small files is refused as truncated, naming the
 * section it stops in; a byte too many is refused too. */
static void test_truncated_everywhere(void **state) {
    (void)state;
    for (int which = 0; which < 2; which++) {
        btf_test_btf14 s;
        small_spec(&s, which == 0 ? BTF_TEST_DFMF : BTF_TEST_FMF1, 2);
        s.version = 4;
        s.rotations = 1;
        s.ext_version = 2;
        s.drr = 1;
        s.n_views = 2; /* keep the file small: every prefix is opened */
        s.components[0] = s.components[1] = s.components[2] = 2;
        s.width = 2;
        s.height = 2;
        btf_test_btf14_random(&s, 7, 0.0, 0.5);
        btf_test_bytes bytes;
        assert_int_equal(btf_test_btf14_build(&s, &bytes), 0);
        char *path = btf_test_path(dir, "cut.btf");
        int at_marks = 0;
        for (size_t n = 0; n < bytes.size; n++) {
            assert_int_equal(btf_test_write_file(path, bytes.data, n), 0);
            expect_refused(path, BTF_ERROR_FORMAT, "truncated");
            for (int m = 0; m < bytes.n_marks; m++)
                if (bytes.mark[m] == n && m + 1 < bytes.n_marks)
                    at_marks++;
        }
        /* the message names the section: a cut inside the first U */
        const char *u_name = which == 0 ? "channel 0 U" : "the U";
        size_t u = btf_test_bytes_mark(&bytes, which == 0 ? "channel 0 U" : "U");
        assert_int_equal(btf_test_write_file(path, bytes.data, u + 3), 0);
        expect_refused(path, BTF_ERROR_FORMAT, u_name);
        size_t view1 = btf_test_bytes_mark(&bytes, "view 1");
        assert_int_equal(btf_test_write_file(path, bytes.data, view1 + 15), 0);
        expect_refused(path, BTF_ERROR_FORMAT, "view 1's light angles");
        /* the whole file opens; one byte more does not */
        assert_int_equal(btf_test_write_file(path, bytes.data, bytes.size), 0);
        btf_dataset_open_info oi = {.path = path};
        btf_dataset *ds = NULL;
        btf_error err = {0};
        assert_int_equal(btf_dataset_open(&oi, &ds, &err), BTF_OK);
        btf_dataset_close(ds);
        bytes.data = realloc(bytes.data, bytes.size + 1);
        bytes.data[bytes.size] = 0;
        assert_int_equal(btf_test_write_file(path, bytes.data, bytes.size + 1), 0);
        expect_refused(path, BTF_ERROR_FORMAT, "follow the last matrix");
        printf("  %s: %zu prefixes refused (%d at section boundaries)\n",
               which == 0 ? "!DFMF08FCR" : "!FMF12FCER", bytes.size, at_marks);
        assert_true(at_marks >= 15);
        btf_test_bytes_free(&bytes);
        free(path);
        free_spec(&s);
    }
}

typedef struct patch {
    const char *mark;
    int offset;     /* bytes after the mark */
    uint32_t value; /* written as u32, or as one byte when byte is set */
    int byte;
    btf_result want;
    const char *words;
} patch;

static void apply_and_expect(btf_test_btf14_kind kind, const patch *p) {
    btf_test_btf14 s;
    small_spec(&s, kind, 2);
    s.version = 4;
    s.rotations = 0;
    s.ext_version = 1;
    btf_test_btf14_random(&s, 3, 0.0, 0.5);
    btf_test_bytes bytes;
    assert_int_equal(btf_test_btf14_build(&s, &bytes), 0);
    size_t at = btf_test_bytes_mark(&bytes, p->mark);
    if (at == (size_t)-1)
        fail_msg("no mark '%s'", p->mark);
    at += (size_t)p->offset;
    if (p->byte)
        bytes.data[at] = (uint8_t)p->value;
    else
        btf_test_bytes_put_u32(&bytes, at, p->value);
    char *path = btf_test_path(dir, "hostile.btf");
    assert_int_equal(btf_test_write_file(path, bytes.data, bytes.size), 0);
    expect_refused(path, p->want, p->words);
    btf_test_bytes_free(&bytes);
    free(path);
    free_spec(&s);
}

static void test_hostile_fields(void **state) {
    (void)state;
    const uint32_t nan_bits = 0x7fc00000u, two_rad = 0x40000000u; /* 2.0f */
    static const patch common[] = {
        {"signature", 0, '?', 1, BTF_ERROR_FORMAT, "does not start with '!'"},
        {"signature", 1, 'X', 1, BTF_ERROR_FORMAT, "signature"},
        {"signature", 6, 'X', 1, BTF_ERROR_FORMAT, "signature"},
        {"header", 4, 0, 0, BTF_ERROR_VERSION, "version 0"},
        {"header", 4, 5, 0, BTF_ERROR_VERSION, "version 5"},
        {"header", 4, 0xffffffffu, 0, BTF_ERROR_VERSION, "version 4294967295"},
        {"header", 0, 1000, 0, BTF_ERROR_FORMAT, "header size"},
        {"cosine flag", 0, 1, 0, BTF_ERROR_FORMAT, "cosine flag 1"},
        {"xml", 0, 0xfffffff0u, 0, BTF_ERROR_FORMAT, "XML string"},
        {"channels", 0, 4, 0, BTF_ERROR_FORMAT, "channel count 4"},
        {"channels", 4, 0xfffffff0u, 0, BTF_ERROR_FORMAT, "channel 0's name"},
        {"view count", 0, 0, 0, BTF_ERROR_FORMAT, "view count 0"},
        {"view count", 0, 0xffffffffu, 0, BTF_ERROR_FORMAT, "view count"},
        {"view count", 0, 60000, 0, BTF_ERROR_FORMAT, "truncated: the view list"},
        {"view 0", 0, nan_bits, 0, BTF_ERROR_FORMAT, "view 0: angles"},
        {"view 0", 0, two_rad, 0, BTF_ERROR_FORMAT, "not a direction above"},
        {"lights", 8, 0xbf800000u, 0, BTF_ERROR_FORMAT, "view 0 light 1: angles"},
        {"light count", 0, 0, 0, BTF_ERROR_FORMAT, "light count 0"},
        {"light count", 0, 0x7fffffffu, 0, BTF_ERROR_FORMAT, "light count"},
        {"light count", 0, 60000, 0, BTF_ERROR_FORMAT, "truncated: view 0's light angles"},
        {"view 1", 8, 5, 0, BTF_ERROR_FORMAT, "view 1 lists 5 lights"},
        {"view 0", 0, 0, 0, BTF_ERROR_FORMAT, "same direction"}, /* (0, 90) is (0, 0) */
        {"width", 0, 0, 0, BTF_ERROR_FORMAT, "width x height 0 x 3"},
        {"width", 0, 0x80000000u, 0, BTF_ERROR_FORMAT, "width x height"},
        {"height", 0, 0x40000000u, 0, BTF_ERROR_FORMAT, "fits 32 bits"},
        {"rotation count", 0, 0x10000000u, 0, BTF_ERROR_FORMAT, "truncated: the rotations"},
    };
    for (int kind = 0; kind < 2; kind++)
        for (size_t i = 0; i < sizeof common / sizeof common[0]; i++)
            apply_and_expect(kind == 0 ? BTF_TEST_DFMF : BTF_TEST_FMF1, &common[i]);
    static const patch dfmf[] = {
        {"colour model", 0, 5, 0, BTF_ERROR_FORMAT, "colour model 5"},
        {"channel 1 scalar size", 0, 3, 1, BTF_ERROR_FORMAT, "channel 1 scalar size 3"},
        {"channel 0 components", 0, 0, 0, BTF_ERROR_FORMAT, "channel 0 component count 0"},
        {"channel 0 components", 0, 0xffffffffu, 0, BTF_ERROR_FORMAT, "count 4294967295"},
        {"channel 2 components", 0, 0x40000000u, 0, BTF_ERROR_FORMAT, "truncated"},
        {"channel 1 rows", 0, 11, 0, BTF_ERROR_FORMAT, "channel 1's row count 11"},
        {"channel 2 columns", 0, 16, 0, BTF_ERROR_FORMAT, "channel 2's column count 16"},
    };
    for (size_t i = 0; i < sizeof dfmf / sizeof dfmf[0]; i++)
        apply_and_expect(BTF_TEST_DFMF, &dfmf[i]);
    static const patch fmf[] = {
        {"ext version", 0, 3, 1, BTF_ERROR_VERSION, "extended header version 3"},
        {"drr", 0, 2, 0, BTF_ERROR_FORMAT, "dynamic range reduction flag 2"},
        {"scalar size", 0, 16, 1, BTF_ERROR_FORMAT, "scalar size 16"},
        {"components", 0, 0, 0, BTF_ERROR_FORMAT, "component count 0"},
        {"components 2", 0, 0xffffffffu, 0, BTF_OK, NULL}, /* the smaller count is used */
        {"rows", 0, 35, 0, BTF_ERROR_FORMAT, "the row count 35, but views x lights x 3"},
        {"columns", 0, 0xffffffffu, 0, BTF_ERROR_FORMAT, "the column count 4294967295"},
    };
    for (size_t i = 0; i < sizeof fmf / sizeof fmf[0]; i++) {
        if (fmf[i].want == BTF_OK) { /* must still open */
            btf_test_btf14 s;
            small_spec(&s, BTF_TEST_FMF1, 2);
            s.ext_version = 1;
            btf_test_btf14_random(&s, 3, 0.0, 0.5);
            btf_test_bytes bytes;
            assert_int_equal(btf_test_btf14_build(&s, &bytes), 0);
            btf_test_bytes_put_u32(&bytes, btf_test_bytes_mark(&bytes, fmf[i].mark), fmf[i].value);
            char *path = btf_test_path(dir, "k1.btf");
            assert_int_equal(btf_test_write_file(path, bytes.data, bytes.size), 0);
            check_reads_back(&s, path, NULL);
            btf_test_bytes_free(&bytes);
            free(path);
            free_spec(&s);
            continue;
        }
        apply_and_expect(BTF_TEST_FMF1, &fmf[i]);
    }
    /* signatures the reference names but does not read */
    char *path = btf_test_path(dir, "pvf.btf");
    assert_int_equal(btf_test_write_file(path, "!PVF0xxxxxxxxxxxx", 17), 0);
    expect_refused(path, BTF_ERROR_FORMAT, "PVF0");
    free(path);
    /* not a regular file, and a missing one */
    path = btf_test_path(dir, "folder.btf");
    assert_int_equal(btf_test_system("mkdir -p '%s'", path), 0);
    btf_dataset_open_info oi = {.path = path};
    btf_dataset *ds = NULL;
    btf_error err = {0};
    assert_int_not_equal(btf_dataset_open(&oi, &ds, &err), BTF_OK);
    free(path);
    path = btf_test_path(dir, "none.btf");
    oi.path = path;
    assert_int_equal(btf_dataset_open(&oi, &ds, &err), BTF_ERROR_NOT_FOUND);
    free(path);
}

/* Values the factors cannot give: Inf in U, exp overflow; negatives -> 0. */
static void test_values_checked(void **state) {
    (void)state;
    btf_test_btf14 s;
    small_spec(&s, BTF_TEST_FMF1, 2);
    s.ext_version = 1;
    s.drr = 1;
    btf_test_btf14_random(&s, 5, -0.2, 0.2);
    s.sxv[0][0] = 1000.0; /* 3 components x 1000 x U: exp overflows float */
    for (int i = 0; i < 3 * 3; i++)
        s.u[0][i] = 0.25; /* file view 0, light 0..2, three channels */
    btf_test_bytes bytes;
    char *path = write_spec(&s, "overflow.btf", &bytes);
    btf_dataset_open_info oi = {.path = path, .memory_budget = 0};
    btf_dataset *ds = NULL;
    btf_error err = {0};
    assert_int_equal(btf_dataset_open(&oi, &ds, &err), BTF_OK);
    btf_view_data vw = {0};
    int bad = -1;
    for (int v = 0; v < 3; v++)
        if (btf_dataset_load_view(ds, v, &vw, &err) != BTF_OK) {
            assert_null(vw.samples);
            /* SxV column 0 is the bottom left texel */
            assert_non_null(strstr(err.message, "texel (0, 2)"));
            assert_non_null(strstr(err.message, "inf"));
            bad = v;
        } else {
            btf_view_data_free(&vw);
        }
    assert_true(bad >= 0);
    btf_dataset_close(ds);
    /* the memory budget bounds the view */
    oi.memory_budget = 100;
    assert_int_equal(btf_dataset_open(&oi, &ds, &err), BTF_OK);
    assert_int_equal(btf_dataset_load_view(ds, 0, &vw, &err), BTF_ERROR_LIMIT);
    assert_non_null(strstr(err.message, path));
    btf_dataset_close(ds);
    btf_test_bytes_free(&bytes);
    free(path);
    free_spec(&s);

    /* negative products are 0, not refused */
    small_spec(&s, BTF_TEST_DFMF, 4);
    btf_test_btf14_random(&s, 9, -1.0, -0.5);
    for (int c = 0; c < 3; c++)
        for (int i = 0; i < s.width * s.height * s.components[c]; i++)
            s.sxv[c][i] = 0.5;
    path = write_spec(&s, "negative.btf", &bytes);
    oi.path = path;
    oi.memory_budget = 0;
    assert_int_equal(btf_dataset_open(&oi, &ds, &err), BTF_OK);
    assert_int_equal(btf_dataset_load_view(ds, 1, &vw, &err), BTF_OK);
    for (size_t i = 0; i < (size_t)s.width * s.height * 3 * s.n_lights; i++)
        assert_true(vw.samples[i] == 0.0f);
    btf_view_data_free(&vw);
    btf_dataset_close(ds);
    btf_test_bytes_free(&bytes);
    free(path);
    free_spec(&s);
}

/* A file with btfkit's 151 UBO2014 directions is recognised as such; a view
 * moved by 2 degrees, or a later view listing other lights, is reported. */
static void test_ubo2014_sampling(void **state) {
    (void)state;
    btf_sampling ubo;
    btf_error err = {0};
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2014, NULL, &ubo, &err), BTF_OK);
    assert_int_equal(ubo.count, 151);
    float *rad = malloc(2 * 151 * sizeof *rad);
    for (int i = 0; i < 151; i++) {
        rad[2 * i] = (float)(ubo.dirs[i].theta_deg * PI / 180.0);
        rad[2 * i + 1] = (float)(ubo.dirs[i].phi_deg * PI / 180.0);
    }
    for (int variant = 0; variant < 4; variant++) {
        btf_test_btf14 s;
        memset(&s, 0, sizeof s);
        s.kind = BTF_TEST_DFMF;
        s.rotations = -1;
        s.version = 2;
        s.scalar_size = 2;
        s.n_views = s.n_lights = 151;
        s.width = s.height = 1;
        s.components[0] = s.components[1] = s.components[2] = 1;
        float *va = malloc(2 * 151 * sizeof *va);
        memcpy(va, rad, 2 * 151 * sizeof *va);
        float *la = malloc(2 * 151 * sizeof *la);
        memcpy(la, rad, 2 * 151 * sizeof *la);
        if (variant == 1)
            va[2 * 40] += (float)(2.0 * PI / 180.0);
        if (variant == 3) /* every view lists the same lights, one of them moved */
            la[2 * 100] -= (float)(1.0 * PI / 180.0);
        s.view_angles = va;
        s.light_angles = la;
        btf_test_btf14_random(&s, 11, 0.1, 0.9);
        btf_test_bytes bytes;
        assert_int_equal(btf_test_btf14_build(&s, &bytes), 0);
        if (variant == 2) { /* view 7 lists light 3 at another theta */
            size_t v1 = btf_test_bytes_mark(&bytes, "view 1");
            size_t per_view = 12 + 151 * 8;
            size_t at = v1 + 6 * per_view + 12 + 3 * 8;
            float t = rad[6] + (float)(3.0 * PI / 180.0);
            uint32_t u;
            memcpy(&u, &t, 4);
            btf_test_bytes_put_u32(&bytes, at, u);
        }
        char *path = btf_test_path(dir, "ubo151.btf");
        assert_int_equal(btf_test_write_file(path, bytes.data, bytes.size), 0);
        btf_dataset_open_info oi = {.path = path};
        btf_dataset *ds = NULL;
        assert_int_equal(btf_dataset_open(&oi, &ds, &err), BTF_OK);
        btf_dataset_desc d;
        btf_dataset_get_desc(ds, &d);
        int nw = btf_dataset_warning_count(ds);
        for (int i = 0; i < nw; i++)
            printf("  variant %d warning: %s\n", variant, btf_dataset_warning(ds, i));
        if (variant == 0) {
            assert_int_equal(d.sampling, BTF_SAMPLING_UBO2014);
            assert_int_equal(nw, 0);
        } else if (variant == 1) {
            assert_int_equal(d.sampling, BTF_SAMPLING_CUSTOM);
            assert_int_equal(nw, 1);
            assert_non_null(strstr(btf_dataset_warning(ds, 0), "not btfkit's UBO2014"));
            assert_non_null(strstr(btf_dataset_warning(ds, 0), "view 40"));
            assert_non_null(strstr(btf_dataset_warning(ds, 0), "2.00 deg"));
        } else if (variant == 3) {
            assert_int_equal(d.sampling, BTF_SAMPLING_CUSTOM);
            assert_int_equal(nw, 1);
            assert_non_null(strstr(btf_dataset_warning(ds, 0), "light 100"));
            assert_non_null(strstr(btf_dataset_warning(ds, 0), "1.00 deg"));
        } else {
            assert_int_equal(d.sampling, BTF_SAMPLING_UBO2014);
            assert_int_equal(nw, 1);
            assert_non_null(strstr(btf_dataset_warning(ds, 0), "file view 7"));
            assert_non_null(strstr(btf_dataset_warning(ds, 0), "light 3 by 3.00 deg"));
        }
        btf_dataset_close(ds);
        btf_test_bytes_free(&bytes);
        free(path);
        free(va);
        free(la);
        btf_test_btf14_free(&s);
    }
    free(rad);
    btf_sampling_free(&ubo);
}

int main(void) {
    dir = btf_test_dir("ubo2014");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_every_variant_reads_back), cmocka_unit_test(test_flip_and_order),
        cmocka_unit_test(test_truncated_everywhere),     cmocka_unit_test(test_hostile_fields),
        cmocka_unit_test(test_values_checked),           cmocka_unit_test(test_ubo2014_sampling),
    };
    int rc = cmocka_run_group_tests(tests, NULL, NULL);
    free(dir);
    return rc;
}
