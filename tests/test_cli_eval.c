/* `btf eval` end to end on the lion-head capture (tests/data/rti/loewenkopf):
 * the colour score of a fitted material, of one whose colour is known to be
 * wrong (R and B exchanged) and of one that is the dataset (images rendered
 * from the material itself); the holdout scoring one model one way; a
 * holdout that holds out nothing refused; the error map. */
#include "btf/btf_image.h"
#include "btf/btf_material.h"
#include "btf/btf_reference.h"
#include "test_util.h"

#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

static char *root; /* this test's folder */
static char *capture;
static char *laf;      /* --model laf --precision float (with the default diffuse term) */
static char *laf_lobe; /* the same with --no-diffuse: the lobe alone */
static char *lafpoly;  /* the default fit */

static int run(const char *args, const char *out_name) {
    char *out = btf_test_path(root, out_name);
    int rc = btf_test_system("'%s' %s > '%s' 2> '%s.err'", btf_test_cli(), args, out, out);
    free(out);
    return rc;
}

static char *read_out(const char *name) {
    char *p = btf_test_path(root, name);
    size_t n = 0;
    char *s = btf_test_read_file(p, &n);
    free(p);
    assert_non_null(s);
    return s;
}

/* The number after `"key":` at or after `from`; NAN when absent. */
static double json_num(const char *from, const char *key, const char **after) {
    char pat[128];
    snprintf(pat, sizeof pat, "\"%s\":", key);
    const char *p = strstr(from, pat);
    if (!p)
        return NAN;
    p += strlen(pat);
    if (after)
        *after = p;
    return strtod(p, NULL);
}

/* JSON keys searched for in the output; named once here (their braces stay
 * out of the test bodies, where a brace-counting reader would miscount). */
static const char colour_key[] = "\"colour\":{";
static const char baseline_key[] = "\"baseline\":{";
static const char model_key_fmt[] = "{\"model\":\"%s\"";

/* true when the JSON's baselines hold one for `model`. */
static bool has_model(const char *json, const char *model) {
    char pat[64];
    snprintf(pat, sizeof pat, model_key_fmt, model);
    return strstr(json, pat) != NULL;
}

/* The object text of the model ("model" part, before "baseline") or of a
 * baseline: a pointer to where its fields start. */
static const char *baseline_of(const char *json, const char *model) {
    const char *b = strstr(json, "\"baselines\":[");
    assert_non_null(b);
    char pat[64];
    snprintf(pat, sizeof pat, model_key_fmt, model);
    const char *p = strstr(b, pat);
    assert_non_null(p);
    return p;
}

static int setup(void **state) {
    (void)state;
    root = btf_test_dir("cli_eval");
    const char *data = getenv("BTF_TEST_DATA");
    assert_non_null(data);
    capture = btf_test_path(data, "rti/loewenkopf");
    laf = btf_test_path(root, "laf.exr");
    lafpoly = btf_test_path(root, "lafpoly.exr");
    char args[8192];
    snprintf(args, sizeof args, "fit '%s' -o '%s' --model laf --precision float --threads 2 -q",
             capture, laf);
    assert_int_equal(run(args, "fit_laf.out"), 0);
    laf_lobe = btf_test_path(root, "laf_lobe.exr");
    snprintf(args, sizeof args,
             "fit '%s' -o '%s' --model laf --no-diffuse --precision float --threads 2 -q", capture,
             laf_lobe);
    assert_int_equal(run(args, "fit_laf_lobe.out"), 0);
    snprintf(args, sizeof args, "fit '%s' -o '%s' --threads 2 -q", capture, lafpoly);
    assert_int_equal(run(args, "fit_lafpoly.out"), 0);
    return 0;
}

static int teardown(void **state) {
    (void)state;
    free(root);
    free(capture);
    free(laf);
    free(laf_lobe);
    free(lafpoly);
    return 0;
}

/* The JSON holds the colour score with its thresholds, for the model and
 * every baseline, and the text table shows it. */
static void test_colour_score_fields(void **state) {
    (void)state;
    char args[8192];
    snprintf(args, sizeof args, "eval '%s' '%s' --json --threads 2", lafpoly, capture);
    assert_int_equal(run(args, "eval.json"), 0);
    char *j = read_out("eval.json");
    const char *model = strstr(j, colour_key);
    assert_non_null(model);
    assert_float_equal(json_num(model, "lit_luminance", NULL), 0.05, 1e-9);
    assert_float_equal(json_num(model, "angle_deg", NULL), 20.0, 0);
    assert_float_equal(json_num(model, "abs_error", NULL), 0.1, 1e-9);
    double lit = json_num(model, "lit_samples", NULL);
    assert_true(lit > 1000 && lit <= 64.0 * 43 * 240);
    double off = json_num(model, "off_colour_share", NULL);
    assert_true(off >= 0.0 && off < 0.5);
    double max_meas = json_num(model, "max_measured", NULL);
    assert_true(max_meas > 0.5 && max_meas <= 1.0);
    assert_true(json_num(model, "max_modelled", NULL) > 0.1);
    static const char *const bases[] = {"laf", "ptm", "hsh"};
    for (int i = 0; i < 3; i++) {
        const char *b = baseline_of(j, bases[i]);
        const char *c = strstr(b, colour_key);
        assert_non_null(c);
        double s = json_num(c, "off_colour_share", NULL);
        assert_true(s >= 0.0 && s <= 1.0);
        assert_float_equal(json_num(c, "max_measured", NULL), max_meas, 0);
        assert_float_equal(json_num(c, "lit_samples", NULL), lit, 0);
    }
    free(j);
    snprintf(args, sizeof args, "eval '%s' '%s' --threads 2", lafpoly, capture);
    assert_int_equal(run(args, "eval.txt"), 0);
    char *t = read_out("eval.txt");
    assert_non_null(strstr(t, "colour score"));
    assert_non_null(strstr(t, "off colour"));
    assert_non_null(strstr(t, "\nptm "));
    assert_non_null(strstr(t, "\nhsh "));
    free(t);
}

/* R and B exchanged in every texel's lobes: most lit samples are off colour;
 * the PTM baseline, fitted here on the images, is not. */
static void test_wrong_colour_scores_high(void **state) {
    (void)state;
    btf_error err = {0};
    btf_material m = {0};
    btf_material_read_info ri = {.path = laf};
    assert_int_equal(btf_material_read(&ri, &m, &err), BTF_OK);
    size_t texels = (size_t)m.width * m.height;
    for (int v = 0; v < m.n_views; v++)
        for (size_t t = 0; t < texels; t++) {
            float *r = m.params[v] + (t * 3 + 0) * m.n_params;
            float *b = m.params[v] + (t * 3 + 2) * m.n_params;
            for (int k = 0; k < m.n_params; k++) {
                float x = r[k];
                r[k] = b[k];
                b[k] = x;
            }
        }
    char *swapped = btf_test_path(root, "swapped.exr");
    assert_int_equal(btf_material_write(swapped, &m, &err), BTF_OK);
    btf_material_free(&m);
    char args[8192];
    snprintf(args, sizeof args, "eval '%s' '%s' --json --threads 2", swapped, capture);
    assert_int_equal(run(args, "swapped.json"), 0);
    char *j = read_out("swapped.json");
    double off = json_num(strstr(j, colour_key), "off_colour_share", NULL);
    assert_true(off > 0.5);
    double ptm = json_num(strstr(baseline_of(j, "ptm"), colour_key), "off_colour_share", NULL);
    assert_true(ptm < 0.01);
    free(j);
    free(swapped);
}

/* A dataset rendered from the material (float EXR images under the
 * material's own lights): the model scores zero. */
static void test_perfect_scores_zero(void **state) {
    (void)state;
    btf_error err = {0};
    btf_material m = {0};
    btf_material_read_info ri = {.path = laf};
    assert_int_equal(btf_material_read(&ri, &m, &err), BTF_OK);
    char *dir = btf_test_path(root, "perfect");
    assert_int_equal(btf_test_system("mkdir -p '%s'", dir), 0);
    size_t texels = (size_t)m.width * m.height;
    float *px = malloc(texels * 3 * sizeof(float));
    assert_non_null(px);
    size_t cap = 64 + (size_t)m.n_lights * 96, len = 0;
    char *lp = malloc(cap);
    assert_non_null(lp);
    len += (size_t)snprintf(lp + len, cap - len, "%d\n", m.n_lights);
    for (int l = 0; l < m.n_lights; l++) {
        for (size_t t = 0; t < texels; t++)
            for (int c = 0; c < 3; c++)
                px[t * 3 + c] = btf_reference_eval_measured(&m, 0, l, (int)t, c);
        char name[64], *path;
        snprintf(name, sizeof name, "light%03d.exr", l);
        path = btf_test_path(dir, name);
        btf_image_write_info wi = {.path = path,
                                   .width = m.width,
                                   .height = m.height,
                                   .channels = 3,
                                   .pixels = px,
                                   .bits = 32};
        assert_int_equal(btf_image_write_exr(&wi, &err), BTF_OK);
        free(path);
        const btf_direction *d = &m.light_dirs[l];
        len += (size_t)snprintf(lp + len, cap - len, "%s %.9g %.9g %.9g\n", name, (double)d->x,
                                (double)d->y, (double)d->z);
    }
    char *lp_path = btf_test_path(dir, "dirs.lp");
    assert_int_equal(btf_test_write_file(lp_path, lp, len), 0);
    free(lp_path);
    free(lp);
    free(px);
    btf_material_free(&m);
    char args[8192];
    /* rendered, not the images laf.exr was fitted from: --any-dataset */
    snprintf(args, sizeof args, "eval '%s' '%s' --json --threads 2 --any-dataset", laf, dir);
    assert_int_equal(run(args, "perfect.json"), 0);
    char *j = read_out("perfect.json");
    const char *c = strstr(j, colour_key);
    assert_non_null(c);
    assert_true(json_num(c, "lit_samples", NULL) > 1000);
    assert_float_equal(json_num(c, "off_colour", NULL), 0.0, 0);
    assert_float_equal(json_num(c, "large_error", NULL), 0.0, 0);
    assert_float_equal(json_num(c, "max_modelled", NULL), json_num(c, "max_measured", NULL), 1e-5);
    assert_true(json_num(j, "mean", NULL) < 1e-5); /* the model's MAE comes first */
    free(j);
    free(dir);
}

/* --model laf: the model and the one-lobe baseline are the same model and
 * must show one figure, on all lights and held out; with the default
 * diffuse term the baseline is the lobe and the term ("laf+diff"). */
static void test_holdout_one_model_one_figure(void **state) {
    (void)state;
    for (int run_i = 0; run_i < 4; run_i++) {
        int holdout = run_i & 1, diffuse = run_i < 2;
        const char *material = diffuse ? laf : laf_lobe;
        char args[8192];
        snprintf(args, sizeof args, "eval '%s' '%s' --json --threads 2 %s", material, capture,
                 holdout ? "--holdout 6" : "");
        assert_int_equal(run(args, "holdout.json"), 0);
        char *j = read_out("holdout.json");
        const char *after = NULL;
        double model_mae = json_num(j, "mean", &after);
        const char *base = strstr(j, baseline_key);
        assert_non_null(base);
        /* the baseline says whether it has the term */
        assert_int_equal(
            !strncmp(base, "\"baseline\":{\"model\":\"laf\",\"lobes\":1,\"diffuse\":2,",
                     strlen("\"baseline\":{\"model\":\"laf\",\"lobes\":1,\"diffuse\":2,")),
            diffuse);
        double base_mae = json_num(base, "mean", NULL);
        assert_true(model_mae > 0.005 && model_mae < 0.05);
        assert_float_equal(model_mae, base_mae, 0);
        double off_m = json_num(strstr(j, colour_key), "off_colour_share", NULL);
        double off_b = json_num(strstr(base, colour_key), "off_colour_share", NULL);
        assert_float_equal(off_m, off_b, 0);
        free(j);
        /* the text table too */
        snprintf(args, sizeof args, "eval '%s' '%s' --threads 2 %s", material, capture,
                 holdout ? "--holdout 6" : "");
        assert_int_equal(run(args, "holdout.txt"), 0);
        char *t = read_out("holdout.txt");
        const char *a = strstr(t, "\nlaf        MAE");
        const char *b = strstr(t, diffuse ? "\nlaf+diff   MAE" : "\nlaf 1-lobe MAE");
        assert_non_null(a);
        assert_non_null(b);
        const char *ea = strchr(a + 1, '\n'), *eb = strchr(b + 1, '\n');
        assert_non_null(ea);
        assert_non_null(eb);
        /* the figures after the labels, both columns aligned */
        assert_int_equal(ea - a, eb - b);
        assert_memory_equal(a + 16, b + 16, (size_t)(ea - a - 16));
        free(t);
    }
}

/* --holdout K beyond the light count holds out nothing: refused. */
static void test_holdout_of_nothing_refused(void **state) {
    (void)state;
    char args[8192];
    snprintf(args, sizeof args, "eval '%s' '%s' --holdout 241 --threads 2", laf, capture);
    assert_int_not_equal(run(args, "nothing.txt"), 0);
    char *e = read_out("nothing.txt.err");
    assert_non_null(strstr(e, "holds out no light"));
    assert_non_null(strstr(e, "240 lights"));
    free(e);
    /* 240 holds out exactly one light: accepted */
    snprintf(args, sizeof args, "eval '%s' '%s' --holdout 240 --threads 2 -q", laf, capture);
    assert_int_equal(run(args, "one.txt"), 0);
}

/* The error map is a PNG a few times the capture's size; an unwritable path
 * fails with an error and leaves nothing. */
static void test_error_map(void **state) {
    (void)state;
    char *map = btf_test_path(root, "map.png");
    char args[8192];
    snprintf(args, sizeof args, "eval '%s' '%s' --error-map '%s' --threads 2 -q", lafpoly, capture,
             map);
    assert_int_equal(run(args, "map.txt"), 0);
    int w = 0, h = 0;
    btf_image_format fmt;
    btf_error err = {0};
    assert_int_equal(btf_image_probe(map, &w, &h, &fmt, &err), BTF_OK);
    assert_int_equal(fmt, BTF_IMAGE_FORMAT_PNG);
    assert_true(w > 3 * 64 && h > 4 * 43);
    btf_image img = {0};
    btf_image_load_info li = {.path = map};
    assert_int_equal(btf_image_load(&li, &img, &err), BTF_OK);
    /* not a black picture: the panels show errors */
    double sum = 0;
    for (size_t i = 0; i < (size_t)img.width * img.height * 3; i++)
        sum += img.pixels[i];
    assert_true(sum > 0.01 * img.width * img.height);
    btf_image_free(&img);
    free(map);
    snprintf(args, sizeof args, "eval '%s' '%s' --error-map '%s/no/such/dir/map.png' -q", lafpoly,
             capture, root);
    assert_int_not_equal(run(args, "map_bad.txt"), 0);
    char *e = read_out("map_bad.txt.err");
    assert_non_null(strstr(e, "error map"));
    free(e);
}

/* --plot: a PNG of Fig. 6 above Fig. 3 with something drawn, the data file
 * gnuplot read removed; a view not in the material refused before any
 * scoring; without gnuplot on PATH a clear error before the run and no file
 * (and `btf bench --plot`, on the same code, the same error). */
static void test_plot(void **state) {
    (void)state;
    if (btf_test_system("command -v gnuplot > /dev/null 2>&1") != 0 && !getenv("CI")) {
        printf("  gnuplot is not installed (cmake/deps.sh installs gnuplot-nox): skipped\n");
        skip();
    }
    char *plot = btf_test_path(root, "plot.png");
    char *tmpdir = btf_test_path(root, "plot_tmp");
    assert_int_equal(btf_test_system("rm -rf '%s' && mkdir -p '%s'", tmpdir, tmpdir), 0);
    char args[8192];
    snprintf(args, sizeof args, "eval '%s' '%s' --plot '%s' --threads 2 -q", lafpoly, capture,
             plot);
    int rc = btf_test_system("TMPDIR='%s' '%s' %s > '%s/plot.txt' 2> '%s/plot.txt.err'", tmpdir,
                             btf_test_cli(), args, root, root);
    assert_int_equal(rc, 0);
    int w = 0, h = 0;
    btf_image_format fmt;
    btf_error err = {0};
    assert_int_equal(btf_image_probe(plot, &w, &h, &fmt, &err), BTF_OK);
    assert_int_equal(fmt, BTF_IMAGE_FORMAT_PNG);
    assert_int_equal(w, 1100);
    assert_int_equal(h, 900);
    btf_image img = {0};
    btf_image_load_info li = {.path = plot};
    assert_int_equal(btf_image_load(&li, &img, &err), BTF_OK);
    /* the curves are coloured: some pixels far from grey */
    size_t coloured = 0;
    for (size_t i = 0; i < (size_t)img.width * img.height; i++) {
        const float *p = img.pixels + 3 * i;
        if (fabsf(p[0] - p[2]) > 0.3f || fabsf(p[1] - p[2]) > 0.3f)
            coloured++;
    }
    assert_true(coloured > 500);
    btf_image_free(&img);
    /* gnuplot's data file is gone, and gnuplot printed nothing */
    assert_int_equal(btf_test_system("[ -z \"$(ls -A '%s')\" ]", tmpdir), 0);
    char *e = read_out("plot.txt.err");
    assert_string_equal(e, "");
    free(e);
    char *t = read_out("plot.txt");
    assert_non_null(strstr(t, "laf+diff")); /* the default material has the diffuse term */
    free(t);

    /* a view the material does not have: a usage error naming it */
    snprintf(args, sizeof args, "eval '%s' '%s' --plot '%s.v' --plot-view 1 -q", lafpoly, capture,
             plot);
    assert_int_equal(run(args, "plot_view.txt"), 2);
    e = read_out("plot_view.txt.err");
    assert_non_null(strstr(e, "--plot-view 1"));
    assert_non_null(strstr(e, "views 0-0"));
    free(e);

    /* no gnuplot on PATH: the error names it and the plot, nothing is written */
    assert_int_equal(btf_test_system("rm -f '%s'", plot), 0);
    snprintf(args, sizeof args, "eval '%s' '%s' --plot '%s' -q", lafpoly, capture, plot);
    rc = btf_test_system("PATH=/nonexistent '%s' %s > '%s/plot_none.txt' 2> '%s/plot_none.txt.err'",
                         btf_test_cli(), args, root, root);
    assert_int_equal(rc, 1);
    e = read_out("plot_none.txt.err");
    assert_non_null(strstr(e, "gnuplot was not found"));
    assert_non_null(strstr(e, "plot.png"));
    free(e);
    t = read_out("plot_none.txt");
    assert_string_equal(t, ""); /* refused before scoring anything */
    free(t);
    struct stat st;
    assert_int_not_equal(stat(plot, &st), 0);
    rc = btf_test_system("PATH=/nonexistent '%s' bench --quick --texels 50 -q --plot '%s' > "
                         "'%s/bench_none.txt' 2> '%s/bench_none.txt.err'",
                         btf_test_cli(), plot, root, root);
    assert_int_equal(rc, 1);
    e = read_out("bench_none.txt.err");
    assert_non_null(strstr(e, "gnuplot was not found"));
    free(e);
    assert_int_not_equal(stat(plot, &st), 0);
    free(plot);
    free(tmpdir);
}

/* The real quirk on a copy of the capture: dirs.lp says 240, lists 241 and
 * the 241st image is absent. btf fit refuses naming the image and the
 * option; with --skip-missing-lights fit, eval and info go on with the 240
 * images, naming the skipped light, and the material holds the 240 lights
 * used (the same file as a fit of the intact capture). */
static void test_skip_missing_lights(void **state) {
    (void)state;
    char *copy = btf_test_path(root, "lk241");
    assert_int_equal(btf_test_system("cp -r '%s' '%s' && printf '\\njpg/Loewenkopf_klein_0241.jpg "
                                     "0.5 0.5 0.70710678\\n' >> '%s/dirs.lp'",
                                     capture, copy, copy),
                     0);
    char *out = btf_test_path(root, "lk241.exr");
    char args[8192];
    snprintf(args, sizeof args, "fit '%s' -o '%s' --threads 2 -q", copy, out);
    assert_int_not_equal(run(args, "skip_refused.txt"), 0);
    char *e = read_out("skip_refused.txt.err");
    assert_non_null(strstr(e, "Loewenkopf_klein_0241.jpg"));
    assert_non_null(strstr(e, "--skip-missing-lights"));
    free(e);
    struct stat st;
    assert_int_not_equal(stat(out, &st), 0); /* nothing written */

    snprintf(args, sizeof args, "fit '%s' -o '%s' --threads 2 -q --skip-missing-lights", copy, out);
    assert_int_equal(run(args, "skip_fit.txt"), 0);
    e = read_out("skip_fit.txt.err");
    assert_non_null(strstr(e, "warning: skipping jpg/Loewenkopf_klein_0241.jpg"));
    free(e);
    btf_error err = {0};
    btf_material m = {0};
    btf_material_read_info ri = {.path = out};
    assert_int_equal(btf_material_read(&ri, &m, &err), BTF_OK);
    assert_int_equal(m.n_lights, 240);
    btf_material ref = {0};
    ri.path = lafpoly;
    assert_int_equal(btf_material_read(&ri, &ref, &err), BTF_OK);
    for (int l = 0; l < 240; l++) {
        assert_float_equal(m.light_dirs[l].x, ref.light_dirs[l].x, 0);
        assert_float_equal(m.light_dirs[l].z, ref.light_dirs[l].z, 0);
    }
    btf_material_free(&m);
    btf_material_free(&ref);

    snprintf(args, sizeof args, "eval '%s' '%s' --threads 2 --json", out, copy);
    assert_int_not_equal(run(args, "skip_eval_refused.json"), 0);
    snprintf(args, sizeof args, "eval '%s' '%s' --threads 2 --json --skip-missing-lights", out,
             copy);
    assert_int_equal(run(args, "skip_eval.json"), 0);
    char *j = read_out("skip_eval.json");
    assert_true(json_num(j, "mean", NULL) < 0.02);
    free(j);
    e = read_out("skip_eval.json.err");
    assert_non_null(strstr(e, "Loewenkopf_klein_0241.jpg"));
    free(e);

    snprintf(args, sizeof args, "info '%s' --json --skip-missing-lights", copy);
    run(args, "skip_info.json"); /* exit 1: the count line and the skip are warnings */
    j = read_out("skip_info.json");
    assert_float_equal(json_num(j, "n_skipped", NULL), 1, 0);
    assert_non_null(strstr(j, "\"lights_per_view\": [240]"));
    free(j);
    free(out);
    free(copy);
}

/* Eight lights: too few for HSH's nine coefficients. The material is scored
 * with the baselines that can be fitted; HSH is named as not fitted. */
static void test_baseline_with_too_few_lights(void **state) {
    (void)state;
    char *dir = btf_test_path(root, "lk8");
    assert_int_equal(btf_test_system("mkdir -p '%s' && cp -r '%s/jpg' '%s/' && (echo 8; sed -n "
                                     "2,9p '%s/dirs.lp') > '%s/dirs.lp'",
                                     dir, capture, dir, capture, dir),
                     0);
    char *mat = btf_test_path(root, "lk8.exr");
    char args[8192];
    snprintf(args, sizeof args, "fit '%s' -o '%s' --threads 2 -q", dir, mat);
    assert_int_equal(run(args, "lk8_fit.txt"), 0);
    snprintf(args, sizeof args, "eval '%s' '%s' --threads 2 --json", mat, dir);
    assert_int_equal(run(args, "lk8.json"), 0);
    char *j = read_out("lk8.json");
    assert_true(has_model(j, "ptm"));
    assert_false(has_model(j, "hsh"));
    free(j);
    snprintf(args, sizeof args, "eval '%s' '%s' --threads 2", mat, dir);
    assert_int_equal(run(args, "lk8.txt"), 0);
    char *t = read_out("lk8.txt");
    assert_non_null(strstr(t, "hsh        (not fitted: too few lights)"));
    free(t);
    free(mat);
    free(dir);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_colour_score_fields),
        cmocka_unit_test(test_wrong_colour_scores_high),
        cmocka_unit_test(test_perfect_scores_zero),
        cmocka_unit_test(test_holdout_one_model_one_figure),
        cmocka_unit_test(test_holdout_of_nothing_refused),
        cmocka_unit_test(test_error_map),
        cmocka_unit_test(test_plot),
        cmocka_unit_test(test_skip_missing_lights),
        cmocka_unit_test(test_baseline_with_too_few_lights),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
