/* Datasets: name, .lp and manifest parsers, every layout variant built on
 * disk with pixels that encode (view, light, x, y, channel), the bad inputs,
 * the two real RTI captures, and `btf info`. */
#include "btf/btf_dataset.h"
#include "dataset/dataset_internal.h"
#include "test_util.h"

#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define W 4
#define H 4

typedef struct angles {
    int theta, phi;
} angles;

/* In (theta, phi) order, which is the order the dataset must report. */
static const angles views3[] = {{0, 0}, {15, 0}, {15, 120}};
static const angles lights4[] = {{0, 0}, {15, 60}, {30, 90}, {45, 300}};

/* ---- helpers ------------------------------------------------------------- */

static int code_of(int v, int l, int x, int y, int c) {
    return (v * 53 + l * 31 + x * 7 + y * 13 + c * 3 + 1) % 251;
}

/* The value the loader must return for a pixel written by write_coded. */
static float expected(int v, int l, int x, int y, int c, bool exr) {
    int code = code_of(v, l, x, y, c);
    return exr ? (float)code / 256.0f : btf_srgb_to_linear((float)code / 255.0f);
}

static void write_coded_size(const char *path, int v, int l, int w, int h) {
    bool exr = strstr(path, ".exr") != NULL;
    float *px = malloc((size_t)w * h * 3 * sizeof(float));
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
            for (int c = 0; c < 3; c++)
                px[((size_t)y * w + x) * 3 + c] = expected(v, l, x % W, y % H, c, exr);
    btf_image_write_info wi = {.path = path,
                               .width = w,
                               .height = h,
                               .channels = 3,
                               .pixels = px,
                               .bits = exr ? 32 : 8,
                               .colorspace = BTF_COLORSPACE_SRGB};
    btf_error err = {0};
    btf_result r = btf_image_write(&wi, &err);
    if (r != BTF_OK)
        fail_msg("writing %s: %s", path, err.message);
    free(px);
}

static void write_coded(const char *path, int v, int l) {
    write_coded_size(path, v, l, W, H);
}

static void mkdir_p(const char *path) {
    assert_int_equal(btf_test_system("mkdir -p '%s'", path), 0);
}

static char *pathf(const char *dir, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static char *pathf(const char *dir, const char *fmt, ...) {
    char rel[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(rel, sizeof rel, fmt, ap);
    va_end(ap);
    return btf_test_path(dir, rel);
}

static btf_dataset *open_ok(const char *path) {
    btf_dataset_open_info info = {.path = path};
    btf_dataset *ds = NULL;
    btf_error err = {0};
    btf_result r = btf_dataset_open(&info, &ds, &err);
    if (r != BTF_OK)
        fail_msg("opening %s: %s", path, err.message);
    return ds;
}

static btf_result open_fail(const char *path, btf_error *err) {
    btf_dataset_open_info info = {.path = path};
    btf_dataset *ds = (btf_dataset *)&info; /* must be reset to NULL */
    btf_result r = btf_dataset_open(&info, &ds, err);
    assert_int_not_equal(r, BTF_OK);
    assert_null(ds);
    assert_true(strlen(err->message) > 0);
    return r;
}

static void assert_contains(const char *hay, const char *needle) {
    if (!hay || !strstr(hay, needle))
        fail_msg("'%s' does not contain '%s'", hay ? hay : "(null)", needle);
}

static void check_dirs(const btf_dataset *ds, const angles *views, int nv, const angles *lights,
                       int nl) {
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.n_views, nv);
    assert_int_equal(d.n_lights, nl);
    for (int v = 0; v < nv; v++) {
        const btf_direction *vd = btf_dataset_view_dir(ds, v);
        assert_non_null(vd);
        assert_float_equal(vd->theta_deg, views[v].theta, 1e-4);
        assert_float_equal(vd->phi_deg, views[v].phi, 1e-4);
        assert_int_equal(btf_dataset_light_count(ds, v), nl);
        for (int l = 0; l < nl; l++) {
            const btf_direction *ld = btf_dataset_light_dir(ds, v, l);
            assert_float_equal(ld->theta_deg, lights[l].theta, 1e-4);
            assert_float_equal(ld->phi_deg, lights[l].phi, 1e-4);
            double len =
                sqrt((double)ld->x * ld->x + (double)ld->y * ld->y + (double)ld->z * ld->z);
            assert_float_equal(len, 1.0, 1e-6);
            assert_non_null(btf_dataset_image_path(ds, v, l));
        }
    }
    assert_null(btf_dataset_view_dir(ds, nv));
    assert_null(btf_dataset_light_dir(ds, 0, nl));
}

/* Every sample must sit at ((t*3)+c)*n_lights + l with the value its image
 * was written with. */
static void check_samples(const btf_dataset *ds, int nv, int nl, bool exr) {
    for (int v = 0; v < nv; v++) {
        btf_view_data vd;
        btf_error err = {0};
        btf_result r = btf_dataset_load_view(ds, v, &vd, &err);
        if (r != BTF_OK)
            fail_msg("loading view %d: %s", v, err.message);
        assert_int_equal(vd.view, v);
        assert_int_equal(vd.width, W);
        assert_int_equal(vd.height, H);
        assert_int_equal(vd.n_lights, nl);
        for (int l = 0; l < nl; l++)
            assert_memory_equal(&vd.light_dirs[l], btf_dataset_light_dir(ds, v, l),
                                sizeof(btf_direction));
        for (int y = 0; y < H; y++)
            for (int x = 0; x < W; x++)
                for (int c = 0; c < 3; c++)
                    for (int l = 0; l < nl; l++) {
                        size_t t = (size_t)y * W + x;
                        float got = vd.samples[(t * 3 + c) * (size_t)nl + l];
                        float want = expected(v, l, x, y, c, exr);
                        if (fabsf(got - want) > (exr ? 0.0f : 1e-4f))
                            fail_msg("view %d light %d texel (%d,%d) channel %d: %g, want %g", v, l,
                                     x, y, c, (double)got, (double)want);
                    }
        btf_view_data_free(&vd);
        assert_null(vd.samples);
    }
}

/* Writes views3 x lights4 with a file name pattern taking (tl, pl, tv, pv),
 * in per-view folders named by folder_pattern (tv, pv) when it is set. */
static void write_ubo_in(const char *dir, const char *pattern, const char *folder_pattern,
                         const char *ext) {
    bool view_folders = folder_pattern != NULL;
    int index = 100;
    for (int v = 0; v < 3; v++)
        for (int l = 0; l < 4; l++) {
            char name[256], rel[512];
            if (strstr(pattern, "%05d")) /* index prefix, deliberately in reverse order */
                snprintf(name, sizeof name, pattern, index--, lights4[l].theta, lights4[l].phi,
                         views3[v].theta, views3[v].phi);
            else
                snprintf(name, sizeof name, pattern, lights4[l].theta, lights4[l].phi,
                         views3[v].theta, views3[v].phi);
            if (view_folders) {
                char folder[64];
                snprintf(folder, sizeof folder, folder_pattern, views3[v].theta, views3[v].phi);
                char *fd = btf_test_path(dir, folder);
                mkdir_p(fd);
                free(fd);
                snprintf(rel, sizeof rel, "%s/%s.%s", folder, name, ext);
            } else {
                snprintf(rel, sizeof rel, "%s.%s", name, ext);
            }
            char *p = btf_test_path(dir, rel);
            write_coded(p, v, l);
            free(p);
        }
}

static void write_ubo(const char *dir, const char *pattern, bool view_folders, const char *ext) {
    write_ubo_in(dir, pattern, view_folders ? "tv%03d_pv%03d" : NULL, ext);
}

static void check_ubo_variant_in(const char *test, const char *pattern, const char *folders,
                                 const char *ext, btf_layout layout) {
    char *dir = btf_test_dir(test);
    write_ubo_in(dir, pattern, folders, ext);
    btf_dataset *ds = open_ok(dir);
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.layout, layout);
    assert_int_equal(d.width, W);
    assert_int_equal(d.height, H);
    assert_int_equal(d.n_images, 12);
    assert_int_equal(d.n_missing, 0);
    assert_int_equal(d.sampling, BTF_SAMPLING_CUSTOM);
    bool exr = !strcmp(ext, "exr");
    assert_int_equal(d.format, exr ? BTF_IMAGE_FORMAT_EXR : BTF_IMAGE_FORMAT_PNG);
    assert_int_equal(d.colorspace, exr ? BTF_COLORSPACE_LINEAR : BTF_COLORSPACE_SRGB);
    assert_string_equal(d.path, dir);
    assert_int_equal(btf_dataset_warning_count(ds), 0);
    check_dirs(ds, views3, 3, lights4, 4);
    check_samples(ds, 3, 4, exr);
    btf_dataset_close(ds);
    free(dir);
}

static void check_ubo_variant(const char *test, const char *pattern, bool folders, const char *ext,
                              btf_layout layout) {
    check_ubo_variant_in(test, pattern, folders ? "tv%03d_pv%03d" : NULL, ext, layout);
}

/* ---- parsers ------------------------------------------------------------- */

static void test_parse_names(void **state) {
    (void)state;
    btf__ubo_name n;
    char why[256];
    assert_int_equal(btf__parse_ubo_name("tl015_pl000_tv015_pv120.png", &n, why, sizeof why),
                     BTF__NAME_OK);
    assert_float_equal(n.tl, 15, 0);
    assert_float_equal(n.pl, 0, 0);
    assert_float_equal(n.tv, 15, 0);
    assert_float_equal(n.pv, 120, 0);
    assert_int_equal(n.index, -1);
    assert_false(n.spaces);
    assert_int_equal(n.format, BTF_IMAGE_FORMAT_PNG);

    assert_int_equal(btf__parse_ubo_name("00012 tl075 pl345 tv060 pv018.JPG", &n, why, sizeof why),
                     BTF__NAME_OK);
    assert_int_equal(n.index, 12);
    assert_true(n.spaces);
    assert_float_equal(n.pl, 345, 0);
    assert_float_equal(n.pv, 18, 0);
    assert_int_equal(n.format, BTF_IMAGE_FORMAT_JPEG);

    /* other orders, UBO2014 fractional angles, phi 360 wraps to 0 */
    assert_int_equal(btf__parse_ubo_name("tv023.5_pv360_tl037.5_pl007.5.exr", &n, why, sizeof why),
                     BTF__NAME_OK);
    assert_float_equal(n.tv, 23.5, 1e-6);
    assert_float_equal(n.pv, 0, 0);
    assert_float_equal(n.tl, 37.5, 1e-6);
    assert_float_equal(n.pl, 7.5, 1e-6);
    assert_int_equal(n.format, BTF_IMAGE_FORMAT_EXR);
}

static void test_parse_names_prefixed(void **state) {
    (void)state;
    btf__ubo_name n;
    char why[256];
    /* anything before the angle tokens: a material's name, then an index */
    assert_int_equal(
        btf__parse_ubo_name("WoolPKNT008_00000_tl000_pl000_tv000_pv000.jpg", &n, why, sizeof why),
        BTF__NAME_OK);
    assert_int_equal(n.index, 0);
    assert_float_equal(n.tl, 0, 0);
    assert_int_equal(n.format, BTF_IMAGE_FORMAT_JPEG);
    assert_int_equal(
        btf__parse_ubo_name("Wool PKNT 008 00042 tl015 pl060 tv030 pv090.png", &n, why, sizeof why),
        BTF__NAME_OK);
    assert_int_equal(n.index, 42);
    assert_true(n.spaces);
    assert_float_equal(n.tl, 15, 0);
    assert_float_equal(n.pl, 60, 0);
    assert_float_equal(n.tv, 30, 0);
    assert_float_equal(n.pv, 90, 0);
    /* a prefix without an index, one that looks like a key (plaster), one
     * longer than a token may be, and more tokens than are kept */
    assert_int_equal(
        btf__parse_ubo_name("plaster_tl010_pl020_tv030_pv040.png", &n, why, sizeof why),
        BTF__NAME_OK);
    assert_int_equal(n.index, -1);
    assert_float_equal(n.tl, 10, 0);
    assert_float_equal(n.pv, 40, 0);
    char longname[512];
    snprintf(longname, sizeof longname,
             "%0100d_a_b_c_d_e_f_g_h_i_j_k_l_m_n_o_p_q_7_tl001_pl002_"
             "tv003_pv004.exr",
             5);
    assert_int_equal(btf__parse_ubo_name(longname, &n, why, sizeof why), BTF__NAME_OK);
    assert_int_equal(n.index, 7);
    assert_float_equal(n.tl, 1, 0);
    assert_float_equal(n.pv, 4, 0);
}

static void test_parse_names_bad(void **state) {
    (void)state;
    btf__ubo_name n;
    char why[256];
    /* the angles must come last, and together */
    assert_int_equal(
        btf__parse_ubo_name("tl015_pl000_tv015_pv000_WoolPKNT008.png", &n, why, sizeof why),
        BTF__NAME_BAD);
    assert_contains(why, "WoolPKNT008");
    assert_int_equal(
        btf__parse_ubo_name("Wool_tl015_pl000_foo_tv015_pv000.png", &n, why, sizeof why),
        BTF__NAME_BAD);
    assert_contains(why, "foo");
    assert_int_equal(btf__parse_ubo_name("WoolPKNT008_tl015_pl000_tv015.png", &n, why, sizeof why),
                     BTF__NAME_BAD);
    assert_contains(why, "pv");

    /* not a claim to be a UBO name */
    assert_int_equal(btf__parse_ubo_name("plot.png", &n, why, sizeof why), BTF__NAME_NO_MATCH);
    assert_int_equal(btf__parse_ubo_name("README.txt", &n, why, sizeof why), BTF__NAME_NO_MATCH);
    assert_int_equal(btf__parse_ubo_name("tl015_pl000_tv015_pv120.txt", &n, why, sizeof why),
                     BTF__NAME_NO_MATCH);
    assert_int_equal(btf__parse_ubo_name("image00.jpg", &n, why, sizeof why), BTF__NAME_NO_MATCH);

    /* looks like one but cannot be read: the reason names the part */
    assert_int_equal(btf__parse_ubo_name("tl0x5_pl000_tv000_pv000.png", &n, why, sizeof why),
                     BTF__NAME_BAD);
    assert_contains(why, "tl0x5");
    assert_int_equal(btf__parse_ubo_name("tl015_pl000_tv015.png", &n, why, sizeof why),
                     BTF__NAME_BAD);
    assert_contains(why, "pv");
    assert_int_equal(btf__parse_ubo_name("tl095_pl000_tv015_pv000.png", &n, why, sizeof why),
                     BTF__NAME_BAD);
    assert_contains(why, "90");
    assert_int_equal(btf__parse_ubo_name("tl015_tl000_tv015_pv000.png", &n, why, sizeof why),
                     BTF__NAME_BAD);
    assert_int_equal(btf__parse_ubo_name("tl015_pl000_tv015_pv000_x.png", &n, why, sizeof why),
                     BTF__NAME_BAD);
    assert_int_equal(btf__parse_ubo_name("tl1e3_pl000_tv015_pv000.png", &n, why, sizeof why),
                     BTF__NAME_BAD);
    assert_int_equal(btf__parse_ubo_name("tl15._pl000_tv015_pv000.png", &n, why, sizeof why),
                     BTF__NAME_BAD);
}

static void test_parse_view_folder(void **state) {
    (void)state;
    char why[256];
    float tv, pv;
    assert_int_equal(btf__parse_view_folder("tv030_pv030", &tv, &pv, why, sizeof why),
                     BTF__NAME_OK);
    assert_float_equal(tv, 30, 0);
    assert_float_equal(pv, 30, 0);
    assert_int_equal(btf__parse_view_folder("tv075 pv345", &tv, &pv, why, sizeof why),
                     BTF__NAME_OK);
    assert_float_equal(pv, 345, 0);
    assert_int_equal(btf__parse_view_folder("Wool PKNT 008 tv060 pv018", &tv, &pv, why, sizeof why),
                     BTF__NAME_OK);
    assert_float_equal(tv, 60, 0);
    assert_float_equal(pv, 18, 0);
    assert_int_equal(btf__parse_view_folder("WoolPKNT008_tv060_pv018", &tv, &pv, why, sizeof why),
                     BTF__NAME_OK);
    assert_float_equal(tv, 60, 0);
    assert_int_equal(btf__parse_view_folder("thumbs", &tv, &pv, why, sizeof why),
                     BTF__NAME_NO_MATCH);
    assert_int_equal(btf__parse_view_folder("tvx_pv030", &tv, &pv, why, sizeof why), BTF__NAME_BAD);
}

static void test_parse_lp(void **state) {
    (void)state;
    /* count 3 but 4 listed, CRLF, trailing spaces, blank lines, a name with a
     * space, a tab, a non-unit vector, no final newline */
    const char text[] = "3  \r\n"
                        "img00.jpg 0.1 0.2 0.97   \r\n"
                        "\n"
                        "   \n"
                        "dir/my img01.jpg\t-0.5 0 0.5\n"
                        "img02.jpg 0 0 1.06\n"
                        "img03.jpg 1e-1 -2E-1 0.8";
    btf__lp lp;
    btf_error err = {0};
    assert_int_equal(btf__lp_parse(text, strlen(text), "t.lp", NULL, &lp, &err), BTF_OK);
    assert_int_equal(lp.declared, 3);
    assert_int_equal(lp.count, 4);
    assert_string_equal(lp.entries[0].file, "img00.jpg");
    assert_float_equal(lp.entries[0].z, 0.97, 1e-6);
    assert_string_equal(lp.entries[1].file, "dir/my img01.jpg");
    assert_int_equal(lp.entries[1].line, 5);
    assert_float_equal(lp.entries[1].x, -0.5, 1e-6);
    assert_float_equal(lp.entries[2].z, 1.06, 1e-6);
    assert_string_equal(lp.entries[3].file, "img03.jpg");
    assert_float_equal(lp.entries[3].y, -0.2, 1e-6);
    assert_int_equal(lp.entries[3].line, 7);
    btf__lp_free(&lp, NULL);

    /* no count line at all */
    const char nocount[] = "a.png 0 0 1\nb.png 0 1 1\n";
    assert_int_equal(btf__lp_parse(nocount, strlen(nocount), "n.lp", NULL, &lp, &err), BTF_OK);
    assert_int_equal(lp.declared, -1);
    assert_int_equal(lp.count, 2);
    btf__lp_free(&lp, NULL);

    const char badnum[] = "2\na.png 0 0 1\nb.png 0 zero 1\n";
    assert_int_equal(btf__lp_parse(badnum, strlen(badnum), "bad.lp", NULL, &lp, &err),
                     BTF_ERROR_FORMAT);
    assert_contains(err.message, "bad.lp:3");
    assert_contains(err.message, "b.png 0 zero 1");
    assert_null(lp.entries);

    const char shortline[] = "1\na.png 0 1\n";
    assert_int_equal(btf__lp_parse(shortline, strlen(shortline), "s.lp", NULL, &lp, &err),
                     BTF_ERROR_FORMAT);
    const char nanline[] = "1\na.png nan 0 1\n";
    assert_int_equal(btf__lp_parse(nanline, strlen(nanline), "s.lp", NULL, &lp, &err),
                     BTF_ERROR_FORMAT);
    const char zero[] = "1\na.png 0 0 0\n";
    assert_int_equal(btf__lp_parse(zero, strlen(zero), "z.lp", NULL, &lp, &err),
                     BTF_ERROR_BAD_VALUE);
    assert_contains(err.message, "z.lp:2");
    const char empty[] = "12\n\n";
    assert_int_equal(btf__lp_parse(empty, strlen(empty), "e.lp", NULL, &lp, &err),
                     BTF_ERROR_FORMAT);
    const char nul[] = {'1', '\n', 'a', 0, ' ', '0', ' ', '0', ' ', '1'};
    assert_int_equal(btf__lp_parse(nul, sizeof nul, "nul.lp", NULL, &lp, &err), BTF_ERROR_FORMAT);
    assert_int_equal(btf__lp_parse("", 0, "e.lp", NULL, &lp, &err), BTF_ERROR_FORMAT);

    /* issue 14 item 11: a UTF-8 byte-order mark before the count (a dirs.lp
     * saved by a Windows editor, CRLF), and CR-only line ends */
    const char bom[] = "\xef\xbb\xbf"
                       "2\r\nimg00.jpg 0 0 1\r\nimg01.jpg 0.5 0 0.8\r\n";
    assert_int_equal(btf__lp_parse(bom, strlen(bom), "bom.lp", NULL, &lp, &err), BTF_OK);
    assert_int_equal(lp.declared, 2);
    assert_int_equal(lp.count, 2);
    assert_string_equal(lp.entries[0].file, "img00.jpg");
    assert_int_equal(lp.entries[1].line, 3);
    btf__lp_free(&lp, NULL);
    const char bom_nocount[] = "\xef\xbb\xbfimg00.jpg 0 0 1\n";
    assert_int_equal(btf__lp_parse(bom_nocount, strlen(bom_nocount), "b.lp", NULL, &lp, &err),
                     BTF_OK);
    assert_string_equal(lp.entries[0].file, "img00.jpg");
    btf__lp_free(&lp, NULL);
    const char cr[] = "3\rimg00.jpg 0 0 1\rimg01.jpg 0.5 0 0.8\r\rimg02.jpg 0 0.5 0.8";
    assert_int_equal(btf__lp_parse(cr, strlen(cr), "cr.lp", NULL, &lp, &err), BTF_OK);
    assert_int_equal(lp.declared, 3);
    assert_int_equal(lp.count, 3);
    assert_string_equal(lp.entries[1].file, "img01.jpg");
    assert_float_equal(lp.entries[1].z, 0.8, 1e-6);
    assert_int_equal(lp.entries[2].line, 5);
    btf__lp_free(&lp, NULL);
}

static void test_parse_manifest(void **state) {
    (void)state;
    const char good[] = "# made by hand\n"
                        "btfkit-dataset 1\n"
                        "size 8 4\n"
                        "colorspace linear\n"
                        "material wool\n"
                        "seed 42\n"
                        "future-key whatever\n"
                        "view 1 15 120\n"
                        "view 0 0 0   # head-on\n"
                        "light 0 30 -90\n";
    btf__manifest m;
    btf_error err = {0};
    assert_int_equal(btf__manifest_parse(good, strlen(good), "m.txt", NULL, &m, &err), BTF_OK);
    assert_int_equal(m.width, 8);
    assert_int_equal(m.height, 4);
    assert_int_equal(m.colorspace, BTF_COLORSPACE_LINEAR);
    assert_int_equal(m.n_views, 2);
    assert_int_equal(m.n_lights, 1);
    assert_float_equal(m.view_angles[2], 15, 0);
    assert_float_equal(m.view_angles[3], 120, 0);
    assert_float_equal(m.light_angles[1], 270, 1e-4);
    assert_string_equal(m.material, "wool");
    assert_int_equal(m.seed, 42);
    btf__manifest_free(&m, NULL);

    const char *bad[] = {
        "size 8 4\nview 0 0 0\nlight 0 0 0\n",                                /* no header */
        "btfkit-dataset 1\nview 0 0 0\nlight 0 0 0\n",                        /* no size */
        "btfkit-dataset 1\nsize 8 4\nview 0 0 0\nview 0 15 0\nlight 0 0 0\n", /* twice */
        "btfkit-dataset 1\nsize 8 4\nview 1 0 0\nlight 0 0 0\n",  /* index out of range */
        "btfkit-dataset 1\nsize 8 4\nview 0 95 0\nlight 0 0 0\n", /* theta > 90 */
        "btfkit-dataset 1\nsize 0 4\nview 0 0 0\nlight 0 0 0\n",  /* zero size */
        "btfkit-dataset 1\nsize 8 4\nlight 0 0 0\n",              /* no view */
        "btfkit-dataset 1\nsize 8 4\ncolorspace xyz\nview 0 0 0\nlight 0 0 0\n",
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        err.message[0] = '\0';
        assert_int_equal(btf__manifest_parse(bad[i], strlen(bad[i]), "m.txt", NULL, &m, &err),
                         BTF_ERROR_FORMAT);
        assert_contains(err.message, "m.txt");
        assert_null(m.view_angles);
    }
    const char v2[] = "btfkit-dataset 2\nsize 8 4\nview 0 0 0\nlight 0 0 0\n";
    assert_int_equal(btf__manifest_parse(v2, strlen(v2), "m.txt", NULL, &m, &err),
                     BTF_ERROR_VERSION);
}

static void test_view_bytes(void **state) {
    (void)state;
    size_t bytes = 0;
    btf_error err = {0};
    assert_int_equal(btf__dataset_view_bytes(256, 256, 81, 0, &bytes, &err), BTF_OK);
    assert_int_equal(bytes, (size_t)256 * 256 * 3 * 81 * 4 + 81 * sizeof(btf_direction));
    /* the product overflows size_t */
    assert_int_equal(btf__dataset_view_bytes(1LL << 40, 1LL << 40, 81, SIZE_MAX, &bytes, &err),
                     BTF_ERROR_LIMIT);
    assert_contains(err.message, "overflow");
    assert_int_equal(
        btf__dataset_view_bytes(INT32_MAX, INT32_MAX, INT32_MAX, SIZE_MAX, &bytes, &err),
        BTF_ERROR_LIMIT);
    /* fits size_t but not the budget */
    assert_int_equal(btf__dataset_view_bytes(4096, 4096, 151, 0, &bytes, &err), BTF_ERROR_LIMIT);
    assert_contains(err.message, "budget");
    assert_int_equal(btf__dataset_view_bytes(4, 4, 2, 100, &bytes, &err), BTF_ERROR_LIMIT);
    assert_int_equal(btf__dataset_view_bytes(0, 4, 2, 0, &bytes, &err), BTF_ERROR_INVALID_ARGUMENT);
}

static void test_transpose(void **state) {
    (void)state;
    /* 100 texels (not a multiple of the tile), 5 lights, written as two blocks */
    enum { T = 100, L = 5 };
    float img[L][T * 3], dst[T * 3 * L];
    for (int l = 0; l < L; l++)
        for (int k = 0; k < T * 3; k++)
            img[l][k] = (float)(l * 1000 + k);
    memset(dst, 0xff, sizeof dst);
    const float *first[3] = {img[0], img[1], img[2]};
    const float *second[2] = {img[3], img[4]};
    btf__transpose_block(first, 3, T, L, 0, dst);
    btf__transpose_block(second, 2, T, L, 3, dst);
    for (int t = 0; t < T; t++)
        for (int c = 0; c < 3; c++)
            for (int l = 0; l < L; l++)
                assert_float_equal(dst[(t * 3 + c) * L + l], l * 1000 + t * 3 + c, 0);
}

/* ---- layouts ------------------------------------------------------------- */

static void test_ubo_underscores(void **state) {
    (void)state;
    check_ubo_variant("ds_ubo_us", "tl%03d_pl%03d_tv%03d_pv%03d", false, "png", BTF_LAYOUT_UBO2003);
}

static void test_ubo_spaces(void **state) {
    (void)state;
    check_ubo_variant("ds_ubo_sp", "tl%03d pl%03d tv%03d pv%03d", false, "png", BTF_LAYOUT_UBO2003);
}

static void test_ubo_view_folders(void **state) {
    (void)state;
    check_ubo_variant("ds_ubo_fold", "tl%03d pl%03d tv%03d pv%03d", true, "png",
                      BTF_LAYOUT_UBO2003);
}

static void test_ubo_index_prefix(void **state) {
    (void)state;
    check_ubo_variant("ds_ubo_idx", "%05d tl%03d pl%03d tv%03d pv%03d", false, "png",
                      BTF_LAYOUT_UBO2003);
}

/* Bonn names with the material's name before the index, as the Bonn tools
 * read them: the angles from the end of the name, whatever comes before. */
static void test_ubo_material_prefix(void **state) {
    (void)state;
    check_ubo_variant("ds_ubo_material", "WoolPKNT008_%05d_tl%03d_pl%03d_tv%03d_pv%03d", false,
                      "png", BTF_LAYOUT_UBO2003);
}

/* Per-view folders and files with spaces and a material prefix in both. */
static void test_ubo_view_folders_spaces_prefix(void **state) {
    (void)state;
    check_ubo_variant_in("ds_ubo_folders_spaces", "Wool PKNT 008 %05d tl%03d pl%03d tv%03d pv%03d",
                         "Wool PKNT 008 tv%03d pv%03d", "png", BTF_LAYOUT_UBO2003);
}

static void test_utia_png(void **state) {
    (void)state;
    check_ubo_variant("ds_utia_png", "tl%03d_pl%03d_tv%03d_pv%03d", true, "png", BTF_LAYOUT_UTIA);
}

static void test_utia_exr(void **state) {
    (void)state;
    check_ubo_variant("ds_utia_exr", "tl%03d_pl%03d_tv%03d_pv%03d", true, "exr", BTF_LAYOUT_UTIA);
}

/* 81 views of the UBO2003 set, two lights each; in the head-on view the
 * light that would sit on the camera was moved to theta 10 (as some Bonn
 * datasets do): the angles must come from the name, and nothing is missing. */
static void test_ubo2003_sampling_and_moved_light(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_ubo81");
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    for (int v = 0; v < s.count; v++)
        for (int l = 0; l < 2; l++) {
            int tl = l ? 30 : 0, pl = l ? 90 : 0;
            if (v == 0 && l == 0)
                tl = 10;
            char *p = pathf(dir, "tl%03d_pl%03d_tv%03d_pv%03d.png", tl, pl,
                            (int)lroundf(s.dirs[v].theta_deg), (int)lroundf(s.dirs[v].phi_deg));
            float px[3] = {0.5f, 0.25f, 0.125f};
            btf_image_write_info wi = {
                .path = p, .width = 1, .height = 1, .channels = 3, .pixels = px, .bits = 8};
            assert_int_equal(btf_image_write(&wi, NULL), BTF_OK);
            free(p);
        }
    btf_dataset *ds = open_ok(dir);
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.n_views, 81);
    assert_int_equal(d.n_lights, 2);
    assert_int_equal(d.n_images, 162);
    assert_int_equal(d.n_missing, 0);
    assert_int_equal(d.sampling, BTF_SAMPLING_UBO2003);
    assert_int_equal(d.layout, BTF_LAYOUT_UBO2003);
    assert_float_equal(btf_dataset_light_dir(ds, 0, 0)->theta_deg, 10, 0);
    assert_float_equal(btf_dataset_light_dir(ds, 1, 0)->theta_deg, 0, 0);
    for (int v = 1; v < 81; v++) { /* views sorted by (theta, phi) */
        const btf_direction *a = btf_dataset_view_dir(ds, v - 1), *b = btf_dataset_view_dir(ds, v);
        assert_true(a->theta_deg < b->theta_deg ||
                    (a->theta_deg == b->theta_deg && a->phi_deg < b->phi_deg));
    }
    btf_dataset_close(ds);

    /* one view fewer: no longer the UBO2003 set */
    char *gone = pathf(dir, "tl000_pl000_tv075_pv345.png");
    char *gone2 = pathf(dir, "tl030_pl090_tv075_pv345.png");
    assert_int_equal(remove(gone), 0);
    assert_int_equal(remove(gone2), 0);
    ds = open_ok(dir);
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.n_views, 80);
    assert_int_equal(d.sampling, BTF_SAMPLING_CUSTOM);
    btf_dataset_close(ds);
    btf_sampling_free(&s);
    free(gone);
    free(gone2);
    free(dir);
}

/* 151 views of the UBO2014 set in a btfkit manifest, one 1x1 image each. */
static void test_ubo2014_sampling(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_ubo2014");
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2014, NULL, &s, NULL), BTF_OK);
    size_t cap = 64 * (size_t)s.count + 256, n = 0;
    char *text = malloc(cap);
    n += (size_t)snprintf(text + n, cap - n, "btfkit-dataset 1\nsize 1 1\nlight 0 0 0\n");
    for (int v = 0; v < s.count; v++) {
        n += (size_t)snprintf(text + n, cap - n, "view %d %.6g %.6g\n", v,
                              (double)s.dirs[v].theta_deg, (double)s.dirs[v].phi_deg);
        char *vd = pathf(dir, "v%03d", v);
        mkdir_p(vd);
        free(vd);
        char *p = pathf(dir, "v%03d/l000.png", v);
        float px[3] = {0.2f, 0.4f, 0.6f};
        btf_image_write_info wi = {
            .path = p, .width = 1, .height = 1, .channels = 3, .pixels = px, .bits = 8};
        assert_int_equal(btf_image_write(&wi, NULL), BTF_OK);
        free(p);
    }
    char *m = btf_test_path(dir, BTF_DATASET_MANIFEST);
    assert_int_equal(btf_test_write_file(m, text, n), 0);
    btf_dataset *ds = open_ok(dir);
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.n_views, 151);
    assert_int_equal(d.sampling, BTF_SAMPLING_UBO2014);
    assert_int_equal(d.colorspace, BTF_COLORSPACE_SRGB);
    btf_dataset_close(ds);
    btf_sampling_free(&s);
    free(m);
    free(text);
    free(dir);
}

static void write_lp(const char *path, const char *text) {
    assert_int_equal(btf_test_write_file(path, text, strlen(text)), 0);
}

/* Light vectors in file order, and the (theta, phi) order the dataset must
 * report: (0,0) < (45, 90) < (60, 180) < (60, 270). */
static void test_rti(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_rti");
    const char *files[4] = {"img_a.png", "img_b.png", "img_c.png", "img_d.png"};
    const int order[4] = {2, 0, 3, 1}; /* sorted index of each file */
    for (int i = 0; i < 4; i++) {
        char *p = btf_test_path(dir, files[i]);
        write_coded(p, 0, order[i]);
        free(p);
    }
    char *lp = btf_test_path(dir, "lights.lp");
    /* 0.866/0.5 at 60 deg, scaled by 2; a non-unit head-on vector; CRLF and
     * blank lines; no final newline */
    write_lp(lp, "4 \r\n"
                 "img_a.png -0.8660254 0.0 0.5  \r\n"
                 "\r\n"
                 "img_b.png 0 0 0.8\n"
                 "img_c.png 0.0 -1.7320508 1.0\n"
                 "\n"
                 "img_d.png 0 0.70710678 0.70710678");
    static const angles want[4] = {{0, 0}, {45, 90}, {60, 180}, {60, 270}};
    for (int pass = 0; pass < 2; pass++) { /* the folder, then the .lp itself */
        btf_dataset *ds = open_ok(pass ? lp : dir);
        btf_dataset_desc d;
        btf_dataset_get_desc(ds, &d);
        assert_int_equal(d.layout, BTF_LAYOUT_RTI);
        assert_int_equal(d.n_views, 1);
        assert_int_equal(d.n_lights, 4);
        assert_int_equal(d.n_images, 4);
        assert_int_equal(d.n_missing, 0);
        assert_int_equal(btf_dataset_warning_count(ds), 0);
        assert_float_equal(btf_dataset_view_dir(ds, 0)->z, 1.0f, 1e-6);
        check_dirs(ds, (const angles[]){{0, 0}}, 1, want, 4);
        check_samples(ds, 1, 4, false);
        assert_contains(btf_dataset_image_path(ds, 0, 0), "img_b.png");
        btf_dataset_close(ds);
    }
    free(lp);
    free(dir);
}

/* The real file's quirk: the count says 3, four lines follow, and one image
 * is missing. */
static void test_rti_count_and_missing(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_rti_bad");
    for (int i = 0; i < 3; i++) {
        char *p = pathf(dir, "i%d.png", i);
        write_coded(p, 0, i);
        free(p);
    }
    char *lp = btf_test_path(dir, "dirs.lp");
    write_lp(lp, "3\ni0.png 0 0 1\ni1.png 0.5 0 1\ni2.png 0 0.5 1\nnot_there.png 1 0 1\n");
    btf_dataset *ds = open_ok(dir);
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.n_lights, 4);
    assert_int_equal(d.n_images, 3);
    assert_int_equal(d.n_missing, 1);
    assert_contains(btf_dataset_missing_name(ds, 0), "not_there.png");
    assert_contains(btf_dataset_missing_name(ds, 0), "line 5");
    assert_null(btf_dataset_missing_name(ds, 1));
    assert_int_equal(btf_dataset_warning_count(ds), 1);
    assert_contains(btf_dataset_warning(ds, 0), "says 3");
    assert_contains(btf_dataset_warning(ds, 0), "4 are listed");
    int missing_light = -1;
    for (int l = 0; l < 4; l++)
        if (!btf_dataset_image_path(ds, 0, l))
            missing_light = l;
    assert_int_equal(missing_light, 3); /* theta 45 sorts last */
    btf_view_data vd;
    btf_error err = {0};
    assert_int_equal(btf_dataset_load_view(ds, 0, &vd, &err), BTF_ERROR_NOT_FOUND);
    assert_contains(err.message, "not_there.png");
    assert_null(vd.samples);
    btf_dataset_close(ds);
    free(lp);
    free(dir);
}

/* An .lp of n_listed lights (count line `declared`) whose images i0..i(n_present-1)
 * exist; the vectors spread over the upper hemisphere. */
static char *write_lp_set(const char *test, int declared, int n_listed, int n_present) {
    char *dir = btf_test_dir(test);
    char text[8192];
    int n = snprintf(text, sizeof text, "%d\n", declared);
    for (int i = 0; i < n_listed; i++) {
        double a = 2.0 * 3.14159265358979 * i / n_listed, r = 0.2 + 0.6 * (i % 3) / 2.0;
        n += snprintf(text + n, sizeof text - (size_t)n, "i%02d.png %.6f %.6f %.6f\n", i,
                      r * cos(a), r * sin(a), sqrt(1.0 - r * r));
        if (i < n_present) {
            char *p = pathf(dir, "i%02d.png", i);
            write_coded(p, 0, i);
            free(p);
        }
    }
    char *lp = btf_test_path(dir, "dirs.lp");
    write_lp(lp, text);
    free(lp);
    return dir;
}

/* The real quirk: the count says N, N+1 are listed, the last image is absent.
 * Without the option the load names the image and the option; with it the
 * light is left out, named in a warning and by btf_dataset_skipped_light. */
static void test_rti_skip_missing_lights(void **state) {
    (void)state;
    char *dir = write_lp_set("ds_rti_skip", 12, 13, 12);
    btf_dataset *ds = open_ok(dir);
    btf_view_data vd;
    btf_error err = {0};
    assert_int_equal(btf_dataset_load_view(ds, 0, &vd, &err), BTF_ERROR_NOT_FOUND);
    assert_contains(err.message, "i12.png");
    assert_contains(err.message, "--skip-missing-lights");
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.n_skipped, 0);
    assert_null(btf_dataset_skipped_light(ds, 0));
    btf_dataset_close(ds);

    btf_dataset_open_info info = {.path = dir, .skip_missing_lights = 1};
    ds = NULL;
    assert_int_equal(btf_dataset_open(&info, &ds, &err), BTF_OK);
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.n_lights, 12);
    assert_int_equal(d.n_images, 12);
    assert_int_equal(d.n_skipped, 1);
    assert_int_equal(d.n_missing, 1); /* still reported as missing */
    assert_contains(btf_dataset_skipped_light(ds, 0), "i12.png");
    assert_null(btf_dataset_skipped_light(ds, 1));
    bool warned = false;
    for (int i = 0; i < btf_dataset_warning_count(ds); i++)
        if (strstr(btf_dataset_warning(ds, i), "skipping") &&
            strstr(btf_dataset_warning(ds, i), "i12.png"))
            warned = true;
    assert_true(warned);
    for (int l = 0; l < 12; l++)
        assert_non_null(btf_dataset_image_path(ds, 0, l));
    assert_int_equal(btf_dataset_load_view(ds, 0, &vd, &err), BTF_OK);
    assert_int_equal(vd.n_lights, 12);
    btf_view_data_free(&vd);
    btf_dataset_close(ds);
    free(dir);

    /* too few remain: 12 listed, 5 present (fewer than 9, fewer than half) */
    dir = write_lp_set("ds_rti_skip_few", 12, 12, 5);
    ds = NULL;
    info.path = dir;
    assert_int_equal(btf_dataset_open(&info, &ds, &err), BTF_ERROR_NOT_FOUND);
    assert_null(ds);
    assert_contains(err.message, "too few");
    assert_contains(err.message, "keeps 5 of its 12");
    free(dir);
    /* 24 listed, 11 present: at least 9, but fewer than half */
    dir = write_lp_set("ds_rti_skip_half", 24, 24, 11);
    info.path = dir;
    assert_int_equal(btf_dataset_open(&info, &ds, &err), BTF_ERROR_NOT_FOUND);
    assert_contains(err.message, "keeps 11 of its 24");
    free(dir);
}

/* Two views of 10 lights, one image of view 1 absent: the light is left out
 * of both views, so that they keep one light set. */
static void test_ubo_skip_missing_lights(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_ubo_skip");
    for (int v = 0; v < 2; v++)
        for (int l = 0; l < 10; l++) {
            if (v == 1 && l == 4)
                continue;
            char *p = pathf(dir, "tl%03d_pl%03d_tv%03d_pv000.png", 10 + 5 * (l % 5),
                            (l / 5) * 90 + l * 7, v * 30);
            write_coded(p, v, l);
            free(p);
        }
    btf_dataset_open_info info = {.path = dir, .skip_missing_lights = 1};
    btf_dataset *ds = NULL;
    btf_error err = {0};
    assert_int_equal(btf_dataset_open(&info, &ds, &err), BTF_OK);
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.n_views, 2);
    assert_int_equal(d.n_skipped, 1);
    assert_int_equal(btf_dataset_light_count(ds, 0), 9);
    assert_int_equal(btf_dataset_light_count(ds, 1), 9);
    for (int l = 0; l < 9; l++) {
        const btf_direction *a = btf_dataset_light_dir(ds, 0, l),
                            *b = btf_dataset_light_dir(ds, 1, l);
        assert_float_equal(a->theta_deg, b->theta_deg, 1e-4);
        assert_float_equal(a->phi_deg, b->phi_deg, 1e-4);
        assert_false(fabsf(a->theta_deg - 30.0f) < 1e-3f && fabsf(a->phi_deg - 28.0f) < 1e-3f);
    }
    assert_contains(btf_dataset_skipped_light(ds, 0), "view 1");
    bool warned = false;
    for (int i = 0; i < btf_dataset_warning_count(ds); i++)
        if (strstr(btf_dataset_warning(ds, i), "1 other views"))
            warned = true;
    assert_true(warned);
    btf_dataset_close(ds);
    free(dir);
}

static void test_btfkit(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_btfkit");
    /* manifest indices deliberately not in (theta, phi) order */
    static const angles mviews[3] = {{15, 120}, {0, 0}, {15, 0}};
    static const angles mlights[4] = {{30, 90}, {0, 0}, {45, 300}, {15, 60}};
    const int vsorted[3] = {2, 0, 1}, lsorted[4] = {2, 0, 3, 1};
    char text[1024];
    int n = snprintf(text, sizeof text,
                     "btfkit-dataset 1\nsize %d %d\ncolorspace linear\nmaterial test\n", W, H);
    for (int v = 0; v < 3; v++)
        n += snprintf(text + n, sizeof text - (size_t)n, "view %d %d %d\n", v, mviews[v].theta,
                      mviews[v].phi);
    for (int l = 0; l < 4; l++)
        n += snprintf(text + n, sizeof text - (size_t)n, "light %d %d %d\n", l, mlights[l].theta,
                      mlights[l].phi);
    char *mpath = btf_test_path(dir, BTF_DATASET_MANIFEST);
    write_lp(mpath, text);
    for (int v = 0; v < 3; v++) {
        char *vd = pathf(dir, "v%03d", v);
        mkdir_p(vd);
        free(vd);
        for (int l = 0; l < 4; l++) {
            char *p = pathf(dir, "v%03d/l%03d.exr", v, l);
            write_coded(p, vsorted[v], lsorted[l]);
            free(p);
        }
    }
    btf_dataset *ds = open_ok(dir);
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.layout, BTF_LAYOUT_BTFKIT);
    assert_int_equal(d.colorspace, BTF_COLORSPACE_LINEAR);
    assert_int_equal(d.format, BTF_IMAGE_FORMAT_EXR);
    assert_int_equal(d.n_images, 12);
    check_dirs(ds, views3, 3, lights4, 4);
    check_samples(ds, 3, 4, true);
    btf_dataset_close(ds);

    /* the manifest file itself opens the same dataset */
    ds = open_ok(mpath);
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.n_views, 3);
    btf_dataset_close(ds);

    /* a missing image is reported by its name and stops that view's load */
    char *gone = pathf(dir, "v001/l002.exr");
    assert_int_equal(remove(gone), 0);
    ds = open_ok(dir);
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.n_missing, 1);
    assert_contains(btf_dataset_missing_name(ds, 0), "v001/l002");
    btf_view_data vd;
    btf_error err = {0};
    /* manifest view 1 is (0,0): sorted view 0 */
    assert_int_equal(btf_dataset_load_view(ds, 0, &vd, &err), BTF_ERROR_NOT_FOUND);
    assert_contains(err.message, "v001/l002");
    assert_int_equal(btf_dataset_load_view(ds, 1, &vd, &err), BTF_OK);
    btf_view_data_free(&vd);
    btf_dataset_close(ds);

    /* the manifest's size must be the images' size */
    write_lp(mpath, "btfkit-dataset 1\nsize 5 4\nview 0 0 0\nlight 0 0 0\n");
    open_fail(dir, &err);
    assert_int_equal(err.result, BTF_ERROR_MISMATCH);
    assert_contains(err.message, "5 x 4");
    free(gone);
    free(mpath);
    free(dir);
}

/* ---- bad input ----------------------------------------------------------- */

static void test_missing_image(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_missing");
    write_ubo(dir, "tl%03d_pl%03d_tv%03d_pv%03d", false, "png");
    char *gone = pathf(dir, "tl030_pl090_tv015_pv000.png");
    assert_int_equal(remove(gone), 0);
    btf_dataset *ds = open_ok(dir);
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.n_images, 11);
    assert_int_equal(d.n_missing, 1);
    assert_int_equal(d.n_lights, 4);
    assert_int_equal(btf_dataset_light_count(ds, 1), 4);
    assert_contains(btf_dataset_missing_name(ds, 0), "tl030_pl090_tv015_pv000");
    assert_null(btf_dataset_image_path(ds, 1, 2));
    assert_float_equal(btf_dataset_light_dir(ds, 1, 2)->theta_deg, 30, 0);
    btf_view_data vd;
    btf_error err = {0};
    assert_int_equal(btf_dataset_load_view(ds, 1, &vd, &err), BTF_ERROR_NOT_FOUND);
    assert_contains(err.message, "tl030_pl090_tv015_pv000");
    assert_int_equal(btf_dataset_load_view(ds, 0, &vd, &err), BTF_OK);
    btf_view_data_free(&vd);
    btf_dataset_close(ds);
    free(gone);
    free(dir);
}

static void test_size_mismatch(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_size");
    write_ubo(dir, "tl%03d_pl%03d_tv%03d_pv%03d", false, "png");
    char *odd = pathf(dir, "tl015_pl060_tv015_pv120.png");
    write_coded_size(odd, 2, 1, 8, 6);
    btf_dataset *ds = open_ok(dir);
    btf_view_data vd;
    btf_error err = {0};
    assert_int_equal(btf_dataset_load_view(ds, 2, &vd, &err), BTF_ERROR_MISMATCH);
    assert_contains(err.message, "tl015_pl060_tv015_pv120.png");
    assert_contains(err.message, "8 x 6");
    assert_contains(err.message, "4 x 4");
    assert_null(vd.samples);
    btf_dataset_close(ds);
    free(odd);
    free(dir);
}

static void test_truncated_and_corrupt(void **state) {
    (void)state;
    const char *exts[] = {"png", "exr"};
    for (int e = 0; e < 2; e++) {
        char *dir = btf_test_dir(e ? "ds_trunc_exr" : "ds_trunc_png");
        write_ubo(dir, "tl%03d_pl%03d_tv%03d_pv%03d", true, exts[e]);
        char *victim = pathf(dir, "tv015_pv000/tl015_pl060_tv015_pv000.%s", exts[e]);
        size_t size = 0;
        unsigned char *bytes = btf_test_read_file(victim, &size);
        assert_non_null(bytes);
        assert_int_equal(btf_test_write_file(victim, bytes, size / 2), 0);
        btf_dataset *ds = open_ok(dir);
        btf_view_data vd;
        btf_error err = {0};
        assert_int_not_equal(btf_dataset_load_view(ds, 1, &vd, &err), BTF_OK);
        assert_contains(err.message, "tl015_pl060_tv015_pv000");
        assert_null(vd.samples);
        /* garbage with the right extension */
        assert_int_equal(btf_test_write_file(victim, "not an image at all", 19), 0);
        assert_int_not_equal(btf_dataset_load_view(ds, 1, &vd, &err), BTF_OK);
        assert_contains(err.message, "tl015_pl060_tv015_pv000");
        assert_int_equal(btf_dataset_load_view(ds, 0, &vd, &err), BTF_OK);
        btf_view_data_free(&vd);
        btf_dataset_close(ds);
        free(bytes);
        free(victim);
        free(dir);
    }
}

/* A truncated JPEG in a copy of the bundled capture (images under jpg/). */
static void test_truncated_jpeg(void **state) {
    (void)state;
    const char *base = getenv("BTF_TEST_DATA");
    if (!base || !base[0])
        skip();
    char *src = btf_test_path(base, "rti/loewenkopf");
    char *dir = btf_test_dir("ds_trunc_jpg");
    assert_int_equal(btf_test_system("cp -R '%s'/. '%s' && chmod -R u+w '%s'", src, dir, dir), 0);
    char *victim = btf_test_path(dir, "jpg/Loewenkopf_klein_0100.jpg");
    size_t size = 0;
    unsigned char *bytes = btf_test_read_file(victim, &size);
    assert_non_null(bytes);
    assert_int_equal(btf_test_write_file(victim, bytes, size / 3), 0);
    btf_dataset *ds = open_ok(dir);
    btf_view_data vd;
    btf_error err = {0};
    assert_int_not_equal(btf_dataset_load_view(ds, 0, &vd, &err), BTF_OK);
    assert_contains(err.message, "Loewenkopf_klein_0100.jpg");
    assert_null(vd.samples);
    btf_dataset_close(ds);
    free(bytes);
    free(victim);
    free(dir);
    free(src);
}

static void test_bad_values(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_nan");
    write_ubo(dir, "tl%03d_pl%03d_tv%03d_pv%03d", true, "exr");
    const float bad[3] = {NAN, INFINITY, -1.0f};
    btf_dataset *ds = open_ok(dir);
    for (int k = 0; k < 3; k++) {
        float px[W * H * 3];
        for (int i = 0; i < W * H * 3; i++)
            px[i] = 0.5f;
        px[7] = bad[k];
        char *p = pathf(dir, "tv015_pv120/tl045_pl300_tv015_pv120.exr");
        btf_image_write_info wi = {
            .path = p, .width = W, .height = H, .channels = 3, .pixels = px, .bits = 32};
        assert_int_equal(btf_image_write_exr(&wi, NULL), BTF_OK);
        btf_view_data vd;
        btf_error err = {0};
        assert_int_equal(btf_dataset_load_view(ds, 2, &vd, &err), BTF_ERROR_BAD_VALUE);
        assert_contains(err.message, "tl045_pl300_tv015_pv120.exr");
        assert_null(vd.samples);
        free(p);
    }
    btf_dataset_close(ds);
    free(dir);
}

static void test_bad_angles_in_name(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_badname");
    write_ubo(dir, "tl%03d_pl%03d_tv%03d_pv%03d", false, "png");
    char *p = pathf(dir, "tl0x5_pl000_tv000_pv000.png");
    write_coded(p, 0, 0);
    btf_error err = {0};
    assert_int_equal(open_fail(dir, &err), BTF_ERROR_FORMAT);
    assert_contains(err.message, "tl0x5_pl000_tv000_pv000.png");
    assert_contains(err.message, "tl0x5");
    free(p);
    /* a view folder with a broken angle */
    char *dir2 = btf_test_dir("ds_badfolder");
    char *f = pathf(dir2, "tv01a_pv000");
    mkdir_p(f);
    assert_int_equal(open_fail(dir2, &err), BTF_ERROR_FORMAT);
    assert_contains(err.message, "tv01a");
    free(f);
    free(dir2);
    free(dir);
}

static void test_duplicate_image(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_dup");
    write_ubo(dir, "tl%03d_pl%03d_tv%03d_pv%03d", false, "png");
    char *p = pathf(dir, "00001 tl015 pl060 tv015 pv120.png");
    write_coded(p, 0, 0);
    btf_error err = {0};
    assert_int_equal(open_fail(dir, &err), BTF_ERROR_MISMATCH);
    assert_contains(err.message, "tl015_pl060_tv015_pv120.png");
    assert_contains(err.message, "00001 tl015 pl060 tv015 pv120.png");
    free(p);
    free(dir);
}

static void test_no_layout(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_none");
    char *p = btf_test_path(dir, "photo.png");
    write_coded(p, 0, 0);
    char *t = btf_test_path(dir, "notes.txt");
    write_lp(t, "hello\n");
    btf_error err = {0};
    assert_int_equal(open_fail(dir, &err), BTF_ERROR_FORMAT);
    assert_contains(err.message, dir);
    assert_contains(err.message, "looked for");
    assert_contains(err.message, BTF_DATASET_MANIFEST);
    assert_contains(err.message, ".lp");
    assert_contains(err.message, "tl015_pl000_tv015_pv120");
    assert_contains(err.message, "photo.png");
    /* a plain file that is no dataset */
    assert_int_equal(open_fail(t, &err), BTF_ERROR_FORMAT);
    assert_contains(err.message, "notes.txt");
    /* two .lp files: ambiguous */
    char *a = btf_test_path(dir, "a.lp"), *b = btf_test_path(dir, "b.lp");
    write_lp(a, "1\nphoto.png 0 0 1\n");
    write_lp(b, "1\nphoto.png 0 0 1\n");
    assert_int_equal(open_fail(dir, &err), BTF_ERROR_FORMAT);
    assert_contains(err.message, "a.lp");
    assert_contains(err.message, "b.lp");
    btf_dataset *ds = open_ok(a); /* naming one resolves it */
    btf_dataset_close(ds);
    free(a);
    free(b);
    free(t);
    free(p);
    free(dir);
}

static void test_nonexistent(void **state) {
    (void)state;
    btf_error err = {0};
    assert_int_equal(open_fail("/nonexistent/btfkit/dataset", &err), BTF_ERROR_NOT_FOUND);
    assert_contains(err.message, "/nonexistent/btfkit/dataset");
    assert_int_equal(open_fail("/nonexistent/lights.lp", &err), BTF_ERROR_NOT_FOUND);
    btf_dataset *ds = NULL;
    assert_int_equal(btf_dataset_open(NULL, &ds, &err), BTF_ERROR_INVALID_ARGUMENT);
    btf_dataset_open_info info = {0};
    assert_int_equal(btf_dataset_open(&info, &ds, &err), BTF_ERROR_INVALID_ARGUMENT);
    /* an .lp whose images all are missing */
    char *dir = btf_test_dir("ds_allgone");
    char *lp = btf_test_path(dir, "x.lp");
    write_lp(lp, "1\nnothing.jpg 0 0 1\n");
    assert_int_equal(open_fail(dir, &err), BTF_ERROR_NOT_FOUND);
    assert_contains(err.message, "nothing.jpg");
    free(lp);
    free(dir);
}

static void *count_alloc(void *user, size_t size) {
    (*(int *)user)++;
    return malloc(size);
}
static void count_free(void *user, void *p) {
    (*(int *)user)--;
    free(p);
}

static void test_budget_and_allocator(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_budget");
    write_ubo(dir, "tl%03d_pl%03d_tv%03d_pv%03d", false, "png");
    int counting_allocs = 0;
    btf_allocator a = {count_alloc, count_free, &counting_allocs};
    btf_dataset_open_info info = {.path = dir, .allocator = &a, .memory_budget = 100};
    btf_dataset *ds = NULL;
    btf_error err = {0};
    assert_int_equal(btf_dataset_open(&info, &ds, &err), BTF_OK);
    assert_true(counting_allocs > 0);
    btf_view_data vd;
    assert_int_equal(btf_dataset_load_view(ds, 0, &vd, &err), BTF_ERROR_LIMIT);
    assert_contains(err.message, "budget");
    assert_int_equal(btf_dataset_load_view(ds, 3, &vd, &err), BTF_ERROR_INVALID_ARGUMENT);
    btf_dataset_close(ds);
    /* exactly enough for one view; decoded on the calling thread alone */
    info.memory_budget = (size_t)W * H * 3 * 4 * sizeof(float) + 4 * sizeof(btf_direction);
    info.threads = 1;
    assert_int_equal(btf_dataset_open(&info, &ds, &err), BTF_OK);
    assert_int_equal(btf_dataset_load_view(ds, 0, &vd, &err), BTF_OK);
    /* index 5 = (texel 0 * 3 + channel 1) * 4 lights + light 1 */
    assert_float_equal(vd.samples[5], expected(0, 1, 0, 0, 1, false), 1e-4);
    btf_view_data_free(&vd);
    btf_dataset_close(ds);
    assert_int_equal(counting_allocs, 0); /* everything went back through the allocator */
    free(dir);
}

/* ---- real captures ------------------------------------------------------- */

static void check_real(const char *path, int lights, int width, int height) {
    btf_dataset *ds = open_ok(path);
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    assert_int_equal(d.layout, BTF_LAYOUT_RTI);
    assert_int_equal(d.n_views, 1);
    assert_int_equal(d.n_lights, lights);
    assert_int_equal(d.n_images, lights);
    assert_int_equal(d.n_missing, 0);
    assert_int_equal(d.format, BTF_IMAGE_FORMAT_JPEG);
    assert_int_equal(d.colorspace, BTF_COLORSPACE_SRGB);
    if (width) {
        assert_int_equal(d.width, width);
        assert_int_equal(d.height, height);
    }
    assert_int_equal(btf_dataset_warning_count(ds), 0);
    for (int l = 0; l < lights; l++) {
        const btf_direction *ld = btf_dataset_light_dir(ds, 0, l);
        double len = sqrt((double)ld->x * ld->x + (double)ld->y * ld->y + (double)ld->z * ld->z);
        assert_float_equal(len, 1.0, 1e-5);
        assert_true(ld->z > 0.0f);
        if (l)
            assert_true(btf_dataset_light_dir(ds, 0, l - 1)->theta_deg <= ld->theta_deg);
    }
    btf_view_data vd;
    btf_error err = {0};
    if (btf_dataset_load_view(ds, 0, &vd, &err) != BTF_OK)
        fail_msg("%s: %s", path, err.message);
    size_t n = (size_t)d.width * d.height * 3 * (size_t)lights;
    double sum = 0.0;
    for (size_t i = 0; i < n; i++) {
        assert_true(vd.samples[i] >= 0.0f && vd.samples[i] <= 1.0f);
        sum += vd.samples[i];
    }
    assert_true(sum / (double)n > 0.005); /* real photographs, not black */
    btf_view_data_free(&vd);
    btf_dataset_close(ds);
}

static void test_real_icon(void **state) {
    (void)state;
    char *p = btf_test_shared("rti/icon-san-michele");
    if (!p)
        skip();
    check_real(p, 72, 0, 0);
    free(p);
}

static void test_real_loewenkopf(void **state) {
    (void)state;
    char *p = btf_test_shared("rti/loewenkopf");
    if (!p)
        skip();
    check_real(p, 240, 64, 43);
    free(p);
}

/* The copy in tests/data had its JPEG metadata stripped: it must decode to
 * exactly the pixels of the original where that is at hand. */
static void test_bundled_loewenkopf(void **state) {
    (void)state;
    const char *base = getenv("BTF_TEST_DATA");
    if (!base || !base[0])
        skip();
    char *p = btf_test_path(base, "rti/loewenkopf");
    check_real(p, 240, 64, 43);
    char *orig = btf_test_shared("rti/loewenkopf");
    if (orig) {
        btf_dataset *a = open_ok(p), *b = open_ok(orig);
        btf_view_data va, vb;
        assert_int_equal(btf_dataset_load_view(a, 0, &va, NULL), BTF_OK);
        assert_int_equal(btf_dataset_load_view(b, 0, &vb, NULL), BTF_OK);
        assert_memory_equal(va.samples, vb.samples, (size_t)64 * 43 * 3 * 240 * sizeof(float));
        btf_view_data_free(&va);
        btf_view_data_free(&vb);
        btf_dataset_close(a);
        btf_dataset_close(b);
        free(orig);
    }
    free(p);
}

/* ---- btf info ------------------------------------------------------------ */

static char *cli_output(const char *args, const char *out_name, int *rc) {
    char *dir = btf_test_dir(out_name);
    char *out = btf_test_path(dir, "out.txt");
    *rc = btf_test_system("'%s' %s > '%s' 2>&1", btf_test_cli(), args, out);
    size_t size = 0;
    char *raw = btf_test_read_file(out, &size);
    assert_non_null(raw);
    char *text = malloc(size + 1);
    memcpy(text, raw, size);
    text[size] = '\0';
    free(raw);
    free(out);
    free(dir);
    return text;
}

static void test_cli_info(void **state) {
    (void)state;
    char *dir = btf_test_dir("ds_cli_utia");
    write_ubo(dir, "tl%03d_pl%03d_tv%03d_pv%03d", true, "png");
    char args[1024];
    int rc;
    snprintf(args, sizeof args, "info '%s'", dir);
    char *out = cli_output(args, "ds_cli_out1", &rc);
    assert_int_equal(rc, 0);
    assert_contains(out, "layout:      utia");
    assert_contains(out, "views:       3");
    assert_contains(out, "lights:      4 per view");
    assert_contains(out, "size:        4 x 4");
    assert_contains(out, "format:      png");
    assert_contains(out, "colorspace:  srgb");
    assert_contains(out, "sampling:    custom");
    assert_contains(out, "images:      12 found, 0 missing");
    free(out);

    snprintf(args, sizeof args, "info --json '%s'", dir);
    out = cli_output(args, "ds_cli_out2", &rc);
    assert_int_equal(rc, 0);
    assert_contains(out, "\"layout\": \"utia\"");
    assert_contains(out, "\"views\": 3");
    assert_contains(out, "\"n_missing\": 0");
    assert_contains(out, "\"lights_per_view\": [4, 4, 4]");
    free(out);

    /* missing image and count warning: reported, exit 1 */
    char *rti = btf_test_dir("ds_cli_rti");
    char *img = btf_test_path(rti, "a.png");
    write_coded(img, 0, 0);
    char *lp = btf_test_path(rti, "dirs.lp");
    write_lp(lp, "1\na.png 0 0 1\nb.png 0.3 0 1");
    snprintf(args, sizeof args, "info '%s'", rti);
    out = cli_output(args, "ds_cli_out3", &rc);
    assert_int_equal(rc, 1);
    assert_contains(out, "layout:      rti");
    assert_contains(out, "images:      1 found, 1 missing");
    assert_contains(out, "b.png (dirs.lp line 3)");
    assert_contains(out, "says 1 light but 2 are listed");
    free(out);

    /* an .exr is taken for a material file: an image is not one */
    char *exr = btf_test_path(rti, "image.exr");
    write_coded(exr, 0, 0);
    snprintf(args, sizeof args, "info '%s'", exr);
    out = cli_output(args, "ds_cli_out8", &rc);
    assert_int_equal(rc, 1);
    assert_contains(out, "image.exr");
    free(out);
    free(exr);

    out = cli_output("info /nonexistent/btfkit/path", "ds_cli_out4", &rc);
    assert_int_equal(rc, 1);
    assert_contains(out, "/nonexistent/btfkit/path");
    free(out);

    out = cli_output("info", "ds_cli_out5", &rc);
    assert_int_equal(rc, 2);
    assert_contains(out, "PATH");
    free(out);
    out = cli_output("info --bogus x", "ds_cli_out6", &rc);
    assert_int_equal(rc, 2);
    free(out);
    out = cli_output("info --help", "ds_cli_out7", &rc);
    assert_int_equal(rc, 0);
    assert_contains(out, "example");
    free(out);

    free(lp);
    free(img);
    free(rti);
    free(dir);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_parse_names),
        cmocka_unit_test(test_parse_names_prefixed),
        cmocka_unit_test(test_parse_names_bad),
        cmocka_unit_test(test_parse_view_folder),
        cmocka_unit_test(test_parse_lp),
        cmocka_unit_test(test_parse_manifest),
        cmocka_unit_test(test_view_bytes),
        cmocka_unit_test(test_transpose),
        cmocka_unit_test(test_ubo_underscores),
        cmocka_unit_test(test_ubo_spaces),
        cmocka_unit_test(test_ubo_view_folders),
        cmocka_unit_test(test_ubo_index_prefix),
        cmocka_unit_test(test_ubo_material_prefix),
        cmocka_unit_test(test_ubo_view_folders_spaces_prefix),
        cmocka_unit_test(test_utia_png),
        cmocka_unit_test(test_utia_exr),
        cmocka_unit_test(test_ubo2003_sampling_and_moved_light),
        cmocka_unit_test(test_ubo2014_sampling),
        cmocka_unit_test(test_rti),
        cmocka_unit_test(test_rti_count_and_missing),
        cmocka_unit_test(test_rti_skip_missing_lights),
        cmocka_unit_test(test_ubo_skip_missing_lights),
        cmocka_unit_test(test_btfkit),
        cmocka_unit_test(test_missing_image),
        cmocka_unit_test(test_size_mismatch),
        cmocka_unit_test(test_truncated_and_corrupt),
        cmocka_unit_test(test_truncated_jpeg),
        cmocka_unit_test(test_bad_values),
        cmocka_unit_test(test_bad_angles_in_name),
        cmocka_unit_test(test_duplicate_image),
        cmocka_unit_test(test_no_layout),
        cmocka_unit_test(test_nonexistent),
        cmocka_unit_test(test_budget_and_allocator),
        cmocka_unit_test(test_real_icon),
        cmocka_unit_test(test_real_loewenkopf),
        cmocka_unit_test(test_bundled_loewenkopf),
        cmocka_unit_test(test_cli_info),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
