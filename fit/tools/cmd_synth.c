/* `btf synth`: render a synthetic BTF dataset, or a contact sheet of all
 * materials. */
#include "cli.h"

#include "btf/btf_synth.h"
#include "text/font5x7.h"

#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define CMD "synth"

static void print_usage(FILE *out) {
    fprintf(
        out,
        "usage: btf synth --material NAME --out DIR [--size N] [--sampling ubo2003|ubo2014]\n"
        "                 [--format png|exr] [--seed S] [--threads T] [--noise SIGMA] "
        "[--quiet]\n"
        "                 [--json]\n"
        "       btf synth --contact-sheet OUT.png [--size N] [--seed S] [--threads T] [--json]\n\n"
        "Renders a synthetic BTF: every (view, light) image of a procedural height-field\n"
        "surface, rectified to the head-on view like the Bonn data, by ray casting the\n"
        "height field per texel and view (masking, parallax), casting the light ray from\n"
        "the hit (shadows), and shading with a Lambertian plus anisotropic GGX BRDF.\n"
        "Output: the btfkit layout, DIR/btfkit-dataset.txt and DIR/vVVV/lLLL.png|exr.\n\n"
        "materials:\n"
        "  wool       knitted yarn: interleaved loops, anisotropic, deep grooves, fuzz (hard)\n"
        "  stone      rough granite grains, near diffuse (easy)\n"
        "  leather    pebble grain with creases, moderately glossy\n"
        "  metal      plain weave of brushed brass wire, specular\n"
        "  lafortune  known per-texel one-lobe Lafortune parameters plus Gaussian noise;\n"
        "             the truth is written as the material file DIR/truth.exr\n\n"
        "options:\n"
        "  --material NAME       one of the above (required unless --contact-sheet)\n"
        "  --out DIR             output directory, created if needed (required)\n"
        "  --size N              images are N x N texels (default %d; contact sheet: the\n"
        "                        tile size, default 96)\n"
        "  --sampling KIND       view and light directions: ubo2003 (81, default) or\n"
        "                        ubo2014 (151)\n"
        "  --format FMT          png (sRGB 8-bit, default) or exr (linear half)\n"
        "  --seed S              0..2^63-1 (default 1); the output is a function of it\n"
        "  --threads T           worker threads (default 1); the bytes do not depend on it\n"
        "  --noise SIGMA         lafortune: Gaussian sigma added to each value (default "
        "%g;\n"
        "                        0 for none)\n"
        "  --contact-sheet PNG   write one PNG with a row of images per material instead\n"
        "  -q, --quiet           print nothing but errors (no progress, no summary)\n"
        "  --json                the summary as one JSON object on stdout (no progress)\n"
        "  -h, --help            this help\n\n"
        "examples:\n"
        "  btf synth --material wool --size 64 --out wool64 --threads 2\n"
        "  btf synth --material lafortune --format exr --noise 0.01 --out laf\n"
        "  btf synth --contact-sheet docs/images/synth-contact-sheet.png --size 96\n\n"
        "Exit codes: 0 success, 1 runtime error (names the path), 2 usage error.\n",
        BTF_SYNTH_DEFAULT_SIZE, (double)BTF_SYNTH_DEFAULT_NOISE);
}

/* Labels use the shared 5x7 bitmap font (fit/src/font5x7.h). */

typedef struct canvas {
    int w, h;
    float *px;
} canvas;

static void draw_text(canvas *cv, int x, int y, int scale, const char *text, float value) {
    const float color[3] = {value, value, value};
    btf__font_draw(cv->px, cv->w, cv->h, x, y, scale, text, color);
}

/* The columns: what each (view, light) pair shows. */
typedef struct sheet_column {
    const char *caption;
    float view_theta, view_phi, light_theta, light_phi;
} sheet_column;

static const sheet_column columns[] = {
    {"head-on", 0, 0, 0, 0},          {"light 75", 0, 0, 75, 0},
    {"light 60 az 90", 0, 0, 60, 90}, {"view 60 mirror", 60, 0, 45, 180},
    {"view 75", 75, 90, 30, 270},
};

static int contact_sheet(const char *path, int tile, uint64_t seed, int threads, bool quiet,
                         bool json) {
    const int ncol = (int)(sizeof columns / sizeof columns[0]);
    const int nrow = BTF_SYNTH_MATERIAL_COUNT;
    const int gap = 4, label_w = 64, header_h = 14;
    /* A column is as wide as its tile or the widest caption, whichever is
     * more: small tiles (--size 32) would have the captions overprint. The
     * tile and its caption are centred in it. */
    int col_w = tile;
    for (int c = 0; c < ncol; c++) {
        int w = btf__font_width(columns[c].caption, 1);
        col_w = w > col_w ? w : col_w;
    }
    canvas cv = {label_w + ncol * (col_w + gap) + gap, header_h + nrow * (tile + gap) + gap, NULL};
    cv.px = calloc((size_t)cv.w * (size_t)cv.h * 3, sizeof(float));
    float *img = malloc((size_t)tile * (size_t)tile * 3 * sizeof(float));
    btf_error err = {0};
    btf_result r = BTF_OK;
    if (!cv.px || !img) {
        free(cv.px);
        free(img);
        fprintf(stderr, "btf " CMD ": %s: out of memory for a %d x %d sheet\n", path, cv.w, cv.h);
        return BTF_EXIT_RUNTIME;
    }
    for (size_t i = 0; i < (size_t)cv.w * (size_t)cv.h * 3; i++)
        cv.px[i] = 0.012f;
    for (int c = 0; c < ncol; c++)
        draw_text(&cv,
                  label_w + gap + c * (col_w + gap) +
                      (col_w - btf__font_width(columns[c].caption, 1)) / 2,
                  4, 1, columns[c].caption, 0.8f);
    btf_cli_progress progress;
    btf_cli_progress_begin(&progress, "contact sheet", quiet || json);
    for (int m = 0; m < nrow && r == BTF_OK; m++) {
        btf_synth *s = NULL;
        btf_synth_create_info info = {
            .material = (btf_synth_material)m, .size = tile, .seed = seed, .threads = threads};
        r = btf_synth_create(&info, &s, &err);
        int y0 = header_h + gap + m * (tile + gap);
        draw_text(&cv, 4, y0 + tile / 2 - 4, 1, btf_synth_material_name((btf_synth_material)m),
                  0.8f);
        for (int c = 0; c < ncol && r == BTF_OK; c++) {
            btf_direction v = btf_direction_from_angles(columns[c].view_theta, columns[c].view_phi);
            btf_direction l =
                btf_direction_from_angles(columns[c].light_theta, columns[c].light_phi);
            r = btf_synth_render(s, &v, &l, 0, img, &err);
            int x0 = label_w + gap + c * (col_w + gap) + (col_w - tile) / 2;
            for (int y = 0; y < tile && r == BTF_OK; y++)
                memcpy(cv.px + ((size_t)(y0 + y) * (size_t)cv.w + (size_t)x0) * 3,
                       img + (size_t)y * (size_t)tile * 3, (size_t)tile * 3 * sizeof(float));
            btf_cli_progress_update(&progress, (double)(m * ncol + c + 1) / (nrow * ncol));
        }
        btf_synth_destroy(s);
    }
    btf_cli_progress_end(&progress);
    if (r == BTF_OK) {
        btf_image_write_info wi = {.path = path,
                                   .width = cv.w,
                                   .height = cv.h,
                                   .channels = 3,
                                   .pixels = cv.px,
                                   .bits = 8,
                                   .colorspace = BTF_COLORSPACE_SRGB};
        r = btf_image_write_png(&wi, &err);
    }
    free(cv.px);
    free(img);
    if (r != BTF_OK)
        return btf_cli_runtime_error(CMD, r, &err);
    if (json) {
        printf("{\"contact_sheet\": ");
        btf_cli_json_string(stdout, path);
        printf(", \"width\": %d, \"height\": %d, \"materials\": %d, \"images_per_material\": %d, "
               "\"tile\": %d}\n",
               cv.w, cv.h, nrow, ncol, tile);
    } else if (!quiet) {
        printf("wrote %s (%d x %d: %d materials x %d images of %d x %d)\n", path, cv.w, cv.h, nrow,
               ncol, tile, tile);
    }
    return BTF_EXIT_OK;
}

static void on_progress(void *user, double fraction) {
    btf_cli_progress_update(user, fraction);
}

static bool parse_seed(const char *text, uint64_t *out) {
    char *end = NULL;
    errno = 0;
    if (text[0] == '-' || text[0] == '+' || text[0] == '\0')
        return false;
    unsigned long long v = strtoull(text, &end, 10);
    if (errno || *end != '\0' || v > (unsigned long long)INT64_MAX)
        return false;
    *out = (uint64_t)v;
    return true;
}

/* The command line, as given. */
typedef struct synth_args {
    const char *material, *out, *sampling, *format, *sheet;
    const char *size_s, *seed_s, *threads_s, *noise_s;
    bool quiet, json;
} synth_args;

/* -1 after --help, else BTF_EXIT_OK or the exit code. */
static int parse_synth_args(int argc, char **argv, synth_args *o) {
    *o = (synth_args){0};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *val = NULL;
        bool missing = false;
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            print_usage(stdout);
            return -1;
        } else if (!strcmp(a, "--quiet") || !strcmp(a, "-q")) {
            o->quiet = true;
        } else if (!strcmp(a, "--json")) {
            o->json = true;
        } else if (btf_cli_option(argc, argv, &i, "--material", &val, &missing)) {
            o->material = val;
        } else if (btf_cli_option(argc, argv, &i, "--out", &val, &missing)) {
            o->out = val;
        } else if (btf_cli_option(argc, argv, &i, "--size", &val, &missing)) {
            o->size_s = val;
        } else if (btf_cli_option(argc, argv, &i, "--sampling", &val, &missing)) {
            o->sampling = val;
        } else if (btf_cli_option(argc, argv, &i, "--format", &val, &missing)) {
            o->format = val;
        } else if (btf_cli_option(argc, argv, &i, "--seed", &val, &missing)) {
            o->seed_s = val;
        } else if (btf_cli_option(argc, argv, &i, "--threads", &val, &missing)) {
            o->threads_s = val;
        } else if (btf_cli_option(argc, argv, &i, "--noise", &val, &missing)) {
            o->noise_s = val;
        } else if (btf_cli_option(argc, argv, &i, "--contact-sheet", &val, &missing)) {
            o->sheet = val;
        } else {
            return btf_cli_usage_error(CMD, "unknown option or argument '%s'", a);
        }
        if (missing)
            return BTF_EXIT_USAGE;
    }
    return BTF_EXIT_OK;
}

/* The dataset options (--material, --out, --sampling, --format, --noise)
 * into info: BTF_EXIT_OK or the exit code. */
static int synth_dataset_options(const synth_args *o, btf_synth_create_info *info) {
    if (!o->material)
        return btf_cli_usage_error(CMD, "--material is required (wool, stone, leather, metal, "
                                        "lafortune)");
    if (!btf_synth_material_parse(o->material, &info->material))
        return btf_cli_usage_error(CMD,
                                   "--material: unknown material '%s' (wool, stone, leather, "
                                   "metal, lafortune)",
                                   o->material);
    if (!o->out)
        return btf_cli_usage_error(CMD, "--out DIR is required");
    if (o->sampling) {
        if (!btf_sampling_kind_parse(o->sampling, &info->sampling))
            return btf_cli_usage_error(CMD, "--sampling: expected ubo2003 or ubo2014, got '%s'",
                                       o->sampling);
    }
    if (o->format) {
        if (!strcmp(o->format, "png"))
            info->format = BTF_IMAGE_FORMAT_PNG;
        else if (!strcmp(o->format, "exr"))
            info->format = BTF_IMAGE_FORMAT_EXR;
        else
            return btf_cli_usage_error(CMD, "--format: expected png or exr, got '%s'", o->format);
    }
    if (o->noise_s) {
        double sigma;
        if (info->material != BTF_SYNTH_LAFORTUNE)
            return btf_cli_usage_error(CMD, "--noise applies only to --material lafortune");
        if (!btf_cli_parse_double(CMD, "--noise", o->noise_s, 0.0, 1.0, &sigma))
            return BTF_EXIT_USAGE;
        /* the library reads 0 as "default" and a negative sigma as "none" */
        info->noise = sigma > 0.0 ? (float)sigma : -1.0f;
    }
    return BTF_EXIT_OK;
}

/* The one-line summary (or JSON object) of a dataset written. */
static void print_summary(const synth_args *o, const btf_synth_create_info *info,
                          const btf_synth *s, double t0) {
    int n = info->sampling == BTF_SAMPLING_UBO2014 ? 151 : 81;
    if (o->json) {
        printf("{\"out\": ");
        btf_cli_json_string(stdout, o->out);
        printf(", \"material\": \"%s\", \"views\": %d, \"lights\": %d, \"size\": %d, "
               "\"format\": \"%s\", \"seed\": %" PRIu64,
               btf_synth_material_name(info->material), n, n, btf_synth_size(s),
               info->format == BTF_IMAGE_FORMAT_EXR ? "exr" : "png", info->seed);
        if (info->material == BTF_SYNTH_LAFORTUNE)
            printf(", \"noise\": %g", (double)btf_synth_noise(s));
        printf(", \"seconds\": %.3f}\n", btf_cli_now_s() - t0);
    } else if (!o->quiet) {
        printf("wrote %s: %s, %d views x %d lights of %d x %d %s, seed %" PRIu64, o->out,
               o->material, n, n, btf_synth_size(s), btf_synth_size(s),
               info->format == BTF_IMAGE_FORMAT_EXR ? "exr" : "png", info->seed);
        if (info->material == BTF_SYNTH_LAFORTUNE)
            printf(", noise %g, truth %s/truth.exr", (double)btf_synth_noise(s), o->out);
        printf(", %.1f s\n", btf_cli_now_s() - t0);
    }
}

int btf_cmd_synth(int argc, char **argv) {
    synth_args o;
    int rc = parse_synth_args(argc, argv, &o);
    if (rc != BTF_EXIT_OK)
        return rc < 0 ? BTF_EXIT_OK : rc;

    btf_synth_create_info info = {.seed = 1, .threads = 1};
    if (o.size_s && !btf_cli_parse_int(CMD, "--size", o.size_s, 1, BTF_SYNTH_MAX_SIZE, &info.size))
        return BTF_EXIT_USAGE;
    if (o.threads_s && !btf_cli_parse_int(CMD, "--threads", o.threads_s, 1, 256, &info.threads))
        return BTF_EXIT_USAGE;
    if (o.seed_s && !parse_seed(o.seed_s, &info.seed))
        return btf_cli_usage_error(CMD, "--seed: expected an integer in [0, 2^63-1], got '%s'",
                                   o.seed_s);

    if (o.sheet) {
        if (o.material || o.out || o.sampling || o.format || o.noise_s)
            return btf_cli_usage_error(CMD, "--contact-sheet takes only --size, --seed, "
                                            "--threads, --quiet and --json");
        return contact_sheet(o.sheet, info.size ? info.size : 96, info.seed, info.threads, o.quiet,
                             o.json);
    }
    if ((rc = synth_dataset_options(&o, &info)) != BTF_EXIT_OK)
        return rc;

    btf_cli_progress progress;
    btf_cli_progress_begin(&progress, "synth", o.quiet || o.json);
    if (progress.enabled) {
        info.progress = on_progress;
        info.progress_user = &progress;
    }
    double t0 = btf_cli_now_s();
    btf_error err = {0};
    btf_synth *s = NULL;
    btf_result r = btf_synth_create(&info, &s, &err);
    if (r == BTF_OK)
        r = btf_synth_write_dataset(s, o.out, &err);
    btf_cli_progress_end(&progress);
    if (r != BTF_OK) {
        btf_synth_destroy(s);
        return btf_cli_runtime_error(CMD, r, &err);
    }
    print_summary(&o, &info, s, t0);
    btf_synth_destroy(s);
    return BTF_EXIT_OK;
}
