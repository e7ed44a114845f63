/* `btf eval`: how well a material reproduces its dataset (the paper's Table 1
 * and Fig. 6), next to the one-lobe Lafortune, PTM and HSH baselines, on the
 * fitted lights or on held-out ones, by MAE / RMSE / PSNR and by the colour
 * score (btf_reference.h). */
#include "cli.h"
#include "btf/btf_util.h"
#include "text/font5x7.h"

#include "btf/btf_dataset.h"
#include "btf/btf_image.h"
#include "btf/btf_material.h"
#include "btf/btf_model.h"
#include "btf/btf_reference.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static const char *const usage =
    "usage: btf eval MATERIAL DATASET [options]\n"
    "\n"
    "Scores MATERIAL against the images of DATASET: MAE, RMSE and PSNR (linear values,\n"
    "peak 1) per colour channel, per view and overall, and the colour score, for the\n"
    "material's model and for the one-lobe Lafortune, PTM and HSH baselines (fitted here\n"
    "on the same lights) side by side.\n"
    "\n"
    "The colour score: of the lit samples (measured luminance > 0.05, linear), the share\n"
    "whose modelled RGB is more than 20 degrees from the measured RGB (the angle between\n"
    "the two vectors); of all channel values, the share with an absolute error above\n"
    "0.1; and the largest modelled value against the largest measured one.\n"
    "\n"
    "options:\n"
    "  --holdout K     refit every model without every K-th light (lights K-1, 2K-1,\n"
    "                  ...) and score only the held-out images: the lobe (or PTM, HSH)\n"
    "                  at the exact light, the remap of the enclosing fitted lights\n"
    "                  blended with weights that sum to 1\n"
    "  --json          one JSON object on stdout (mae, rmse, psnr with r, g, b, mean;\n"
    "                  colour; baseline (laf 1-lobe; a diffuse material's lobe and\n"
    "                  term, \"diffuse\": E) and baselines with the same\n"
    "                  fields; views)\n"
    "  --csv FILE      per view and channel rows\n"
    "  --images DIR    original | 1-lobe | model strips (PNG) for a few lights of the\n"
    "                  first views\n"
    "  --error-map FILE.png\n"
    "                  per-texel error over the scored lights and views, a row per\n"
    "                  model: the largest |error| of a channel (scale 0 to 0.5), the\n"
    "                  mean |error| (0 to 0.05) and the largest colour angle of a lit\n"
    "                  sample (0 to 40 degrees; grey: never lit); legend below\n"
    "  --plot FILE.png the paper's Fig. 6 (MAE per view and channel, the model against\n"
    "                  the one-lobe Lafortune) above its Fig. 3 (the texel-averaged\n"
    "                  reflectance against the light for one view: measured, 1-lobe,\n"
    "                  model), drawn by gnuplot\n"
    "  --plot-view V   the view of the reflectance plot (default: the first view)\n"
    "  --skip-missing-lights\n"
    "                  leave out the lights whose image is missing, as `btf fit\n"
    "                  --skip-missing-lights` did for the material (with a warning)\n"
    "  --threads N     worker threads for the refits (default: all cores)\n"
    "  --any-dataset   score the material even though it records another dataset\n"
    "                  (other images, light or view directions) than DATASET\n"
    "  -q, --quiet     no progress output\n"
    "\n"
    "examples:\n"
    "  btf eval wool64.exr wool64\n"
    "  btf fit tests/data/rti/loewenkopf -o loewenkopf.exr   (the capture in the tree)\n"
    "  btf eval loewenkopf.exr tests/data/rti/loewenkopf --holdout 6 --json\n"
    "  btf eval loewenkopf.exr tests/data/rti/loewenkopf --error-map errors.png\n"
    "  btf eval wool64.exr wool64 --plot wool64-eval.png --plot-view 40\n";

/* The models scored: the material's own, then the baselines. */
enum { SLOT_MODEL, SLOT_LAF, SLOT_PTM, SLOT_HSH, N_SLOTS };

/* Error sums for one model on one view (or all), per channel. */
typedef struct err_acc {
    double abs[3], sq[3];
    double n; /* samples per channel */
} err_acc;

static void acc_add(err_acc *a, int c, double d) {
    a->abs[c] += fabs(d);
    a->sq[c] += d * d;
}

static void acc_merge(err_acc *into, const err_acc *a) {
    for (int c = 0; c < 3; c++) {
        into->abs[c] += a->abs[c];
        into->sq[c] += a->sq[c];
    }
    into->n += a->n;
}

typedef struct metrics {
    double mae[4], rmse[4], psnr[4]; /* r, g, b, mean */
} metrics;

static double psnr_of(double mse) {
    return mse > 0.0 ? 10.0 * log10(1.0 / mse) : 99.0;
}

static metrics metrics_of(const err_acc *a) {
    metrics m;
    double n = a->n > 0 ? a->n : 1;
    double mse_all = 0;
    for (int c = 0; c < 3; c++) {
        m.mae[c] = a->abs[c] / n;
        double mse = a->sq[c] / n;
        m.rmse[c] = sqrt(mse);
        m.psnr[c] = psnr_of(mse);
        mse_all += mse / 3;
    }
    m.mae[3] = (m.mae[0] + m.mae[1] + m.mae[2]) / 3;
    m.rmse[3] = sqrt(mse_all);
    m.psnr[3] = psnr_of(mse_all);
    return m;
}

/* JSON has no infinities: a non-finite figure (an overflowing refit) is null. */
static void json_number(FILE *f, double v) {
    if (isfinite(v))
        fprintf(f, "%.6g", v);
    else
        fputs("null", f);
}

static void json_metric(FILE *f, const char *name, const double v[4]) {
    static const char *const ch[] = {"r", "g", "b", "mean"};
    fprintf(f, "\"%s\":{", name);
    for (int c = 0; c < 4; c++) {
        fprintf(f, "%s\"%s\":", c ? "," : "", ch[c]);
        json_number(f, v[c]);
    }
    fputc('}', f);
}

static void json_colour(FILE *f, const btf_colour_score *s) {
    fprintf(f,
            "\"colour\":{\"lit_luminance\":%g,\"angle_deg\":%g,\"abs_error\":%g,"
            "\"lit_samples\":%llu,\"off_colour\":%llu,\"off_colour_share\":%.6g,"
            "\"values\":%llu,\"large_error\":%llu,\"large_error_share\":%.6g,"
            "\"non_finite\":%llu,\"max_modelled\":",
            (double)s->lit_luminance, (double)s->angle_deg, (double)s->abs_error,
            (unsigned long long)s->lit, (unsigned long long)s->off_colour,
            btf_colour_score_off_share(s), (unsigned long long)s->values,
            (unsigned long long)s->large_error, btf_colour_score_large_share(s),
            (unsigned long long)s->non_finite);
    json_number(f, s->max_modelled);
    fputs(",\"max_measured\":", f);
    json_number(f, s->max_measured);
    fputc('}', f);
}

static void json_metrics(FILE *f, const metrics *m, const btf_colour_score *s) {
    json_metric(f, "mae", m->mae);
    fputc(',', f);
    json_metric(f, "rmse", m->rmse);
    fputc(',', f);
    json_metric(f, "psnr", m->psnr);
    fputc(',', f);
    json_colour(f, s);
}

typedef struct eval_options {
    const char *material, *dataset, *csv, *images, *error_map, *plot;
    int holdout, threads;
    int plot_view; /* -1: the first scored view */
    bool json, quiet, skip_missing, any_dataset;
} eval_options;

/* The exponent of the diffuse term a material was fitted with (`btf fit
 * --diffuse`: btf_material.diffuse, or in files older than format version 4
 * "diffuse=E" in its settings; 0: none): its refits take the same. */
static double fitted_diffuse(const btf_material *m) {
    if (m->diffuse > 0.0)
        return m->lobes == 2 ? m->diffuse : 0.0;
    for (const char *s = strstr(m->settings, "diffuse="); s; s = strstr(s + 1, "diffuse=")) {
        double e;
        if ((s == m->settings || s[-1] == ' ') && sscanf(s + 8, "%lf", &e) == 1 && e > 0.0 &&
            e <= 500.0)
            return m->lobes == 2 ? e : 0.0;
    }
    return 0.0;
}

/* A one-view material of `model` fitted to `data` (its own lights), used for
 * the baselines and for the held-out refit. */
static btf_result fit_one_view(const btf_material *like, btf_model_kind model, int lobes,
                               int poly_degree, const btf_view_data *data, int view, int threads,
                               btf_material *out, btf_error *err) {
    btf_sampling views = {.kind = like->sampling, .count = like->n_views, .dirs = like->view_dirs};
    btf_sampling lights = {
        .kind = BTF_SAMPLING_CUSTOM, .count = data->n_lights, .dirs = data->light_dirs};
    if (model != BTF_MODEL_LAFORTUNE_POLY)
        poly_degree = 0;
    btf_material_create_info mi = {.model = model,
                                   .lobes = lobes,
                                   .width = like->width,
                                   .height = like->height,
                                   .poly_degree = poly_degree,
                                   .mapping = like->mapping,
                                   .lobe_shape = like->lobe_shape,
                                   .precision = BTF_PRECISION_FLOAT,
                                   .views = &views,
                                   .lights = &lights};
    btf_result r = btf_material_create(&mi, out, err);
    if (r != BTF_OK)
        return r;
    btf_fit_view_info fi = {.data = data,
                            .material = out,
                            .view = view,
                            .model = model,
                            .lobes = lobes,
                            .diffuse = lobes == 2 ? fitted_diffuse(like) : 0.0,
                            .poly_degree = poly_degree,
                            .mapping = like->mapping,
                            .threads = threads};
    r = btf_fit_view(&fi, NULL, err);
    if (r != BTF_OK)
        btf_material_free(out);
    return r;
}

/* Copies the lights of `data` for which keep[l] is set. */
static btf_result subset_lights(const btf_view_data *data, const unsigned char *keep,
                                btf_view_data *out, btf_error *err) {
    int n = 0;
    for (int l = 0; l < data->n_lights; l++)
        n += keep[l];
    size_t texels = (size_t)data->width * data->height;
    *out = *data;
    out->n_lights = n;
    out->light_dirs = calloc((size_t)n, sizeof *out->light_dirs);
    out->samples = calloc(texels * 3 * (size_t)n, sizeof(float));
    if (!out->light_dirs || !out->samples) {
        free(out->light_dirs);
        free(out->samples);
        return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "out of memory for the held-out refit");
    }
    for (int l = 0, k = 0; l < data->n_lights; l++)
        if (keep[l])
            out->light_dirs[k++] = data->light_dirs[l];
    for (size_t tc = 0; tc < texels * 3; tc++) {
        const float *src = data->samples + tc * (size_t)data->n_lights;
        float *dst = out->samples + tc * (size_t)n;
        for (int l = 0, k = 0; l < data->n_lights; l++)
            if (keep[l])
                dst[k++] = src[l];
    }
    return BTF_OK;
}

/* The light corners a held-out light is scored with: the enclosing triangle
 * of the fitted lights (exact barycentrics, which the renderer's walk
 * reproduces), the weights scaled to sum to 1. The renderer fades its values
 * towards the horizon beyond the outermost measured lights; a held-out light
 * on the capture's outer ring lies beyond the outermost FITTED lights but not
 * beyond the capture's, so the fade would score a darkening the full material
 * does not have, and would score a Lafortune model differently from the
 * same lobe evaluated on its own. Where no fitted light has weight (a light
 * between horizon vertices), the nearest fitted light stands in. */
typedef struct light_corners {
    int index[3];
    float weight[3];
} light_corners;

static light_corners corners_of(const btf_interp_tables *tables, const btf_material *m,
                                const btf_direction *l) {
    light_corners k;
    btf_triangulation_query(&tables->light_tri, l->x, l->y, l->z, k.index, k.weight);
    float sum = 0.0f;
    for (int i = 0; i < 3; i++)
        if (k.index[i] >= 0 && k.weight[i] > 0.0f)
            sum += k.weight[i];
    if (sum > 0.0f) {
        for (int i = 0; i < 3; i++)
            k.weight[i] = k.index[i] >= 0 && k.weight[i] > 0.0f ? k.weight[i] / sum : 0.0f;
        return k;
    }
    int best = 0;
    double best_dot = -2.0;
    for (int i = 0; i < m->n_lights; i++) {
        const btf_direction *d = &m->light_dirs[i];
        double dot = (double)d->x * l->x + (double)d->y * l->y + (double)d->z * l->z;
        if (dot > best_dot) {
            best_dot = dot;
            best = i;
        }
    }
    k.index[0] = best;
    k.weight[0] = 1.0f;
    k.index[1] = k.index[2] = -1;
    k.weight[1] = k.weight[2] = 0.0f;
    return k;
}

/* A model's value for texel t, channel c under light l of the view: at a
 * fitted light its own image's remap (corners NULL), at a held-out one the
 * blend of the corners. */
static float model_value(const btf_material *m, int v, int l, int t, int c, const btf_direction *ld,
                         const light_corners *k) {
    if (!k)
        return btf_reference_eval_measured(m, v, l, t, c);
    float dir[3] = {ld->x, ld->y, ld->z};
    return btf_reference_eval_view(m, v, t, c, dir, k->index, k->weight, 0);
}

static btf_result write_strip(const char *dir, int v, int l, const btf_view_data *data,
                              const float *base, const float *model, btf_error *err) {
    int w = data->width, h = data->height;
    float *px = calloc((size_t)w * 3 * h * 3, sizeof(float));
    if (!px)
        return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "out of memory for an image strip");
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            size_t t = (size_t)y * w + x;
            for (int c = 0; c < 3; c++) {
                size_t s = (t * 3 + c);
                float *row = px + ((size_t)y * w * 3) * 3;
                row[(size_t)x * 3 + c] = data->samples[s * data->n_lights + l];
                row[(size_t)(x + w) * 3 + c] = base[s];
                row[(size_t)(x + 2 * w) * 3 + c] = model[s];
            }
        }
    char path[4200];
    snprintf(path, sizeof path, "%s/view%03d_light%03d.png", dir, v, l);
    btf_image_write_info wi = {
        .path = path, .width = 3 * w, .height = h, .channels = 3, .pixels = px, .bits = 8};
    btf_result r = btf_image_write_png(&wi, err);
    free(px);
    return r;
}

/* ---- the error map ------------------------------------------------------ */

/* The three panels of a row and the value at the top of each scale. */
enum { PANEL_MAX, PANEL_MEAN, PANEL_ANGLE, N_PANELS };
static const float map_scale[N_PANELS] = {0.5f, 0.05f, 40.0f};

static float srgb_to_linear(float v) {
    return v <= 0.04045f ? v / 12.92f : powf((v + 0.055f) / 1.055f, 2.4f);
}

/* Black - purple - red - orange - pale yellow (display values), as linear
 * values for the PNG writer, which encodes sRGB. */
static void heat(float f, float out[3]) {
    static const float stops[5][3] = {{0.0f, 0.0f, 0.0f},
                                      {0.30f, 0.05f, 0.55f},
                                      {0.80f, 0.15f, 0.30f},
                                      {0.98f, 0.55f, 0.05f},
                                      {1.0f, 1.0f, 0.75f}};
    f = isfinite(f) ? (f < 0.0f ? 0.0f : f > 1.0f ? 1.0f : f) : 1.0f;
    float x = f * 4.0f;
    int i = x >= 4.0f ? 3 : (int)x;
    float u = x - (float)i;
    for (int c = 0; c < 3; c++)
        out[c] = srgb_to_linear(stops[i][c] + u * (stops[i + 1][c] - stops[i][c]));
}

/* Per texel and slot, over the scored lights and views: the worst |error| of
 * a channel, the sum of |error| over channels and samples (with the count of
 * samples), and the worst colour angle (< 0: never lit). */
typedef struct error_map {
    float *err[N_SLOTS], *angle[N_SLOTS];
    double *sum[N_SLOTS];
    double count;
} error_map;

static void fill_rect(float *px, int pw, int ph, int x0, int y0, int w, int h, const float c[3]) {
    for (int y = y0; y < y0 + h; y++)
        for (int x = x0; x < x0 + w; x++)
            if (x >= 0 && y >= 0 && x < pw && y < ph)
                memcpy(px + ((size_t)y * pw + x) * 3, c, 3 * sizeof(float));
}

static bool write_error_map(const char *path, const error_map *em, const char *const *names,
                            const bool *absent, int width, int height, btf_error *err) {
    /* small captures are scaled up so that the map is readable */
    int longest = width > height ? width : height;
    int s = longest >= 200 ? 1 : (200 + longest - 1) / longest;
    int pw = width * s, ph = height * s;
    int label_w = 0;
    for (int k = 0; k < N_SLOTS; k++) {
        int lw = btf__font_width(names[k], 2);
        label_w = lw > label_w ? lw : label_w;
    }
    int gap = 8, left = label_w + 2 * gap, top = 28, legend = 60, bw = 180;
    int iw = left + N_PANELS * (pw + gap), ih = top + N_SLOTS * (ph + gap) + legend;
    if (iw < gap + N_PANELS * (bw + 3 * gap))
        iw = gap + N_PANELS * (bw + 3 * gap);
    float *px = calloc((size_t)iw * ih * 3, sizeof(float));
    if (!px) {
        btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "out of memory for the error map");
        return false;
    }
    const float white[3] = {1, 1, 1};
    float grey[3];
    for (int c = 0; c < 3; c++)
        grey[c] = srgb_to_linear(0.35f);
    static const char *const titles[N_PANELS] = {"MAX ERROR", "MEAN ERROR", "COLOUR ANGLE"};
    for (int p = 0; p < N_PANELS; p++)
        btf__font_draw(px, iw, ih, left + p * (pw + gap), 8, 2, titles[p], white);
    double n = em->count > 0 ? em->count * 3 : 1;
    for (int k = 0; k < N_SLOTS; k++) {
        int y0 = top + k * (ph + gap);
        btf__font_draw(px, iw, ih, gap, y0 + ph / 2 - 8, 2, names[k], white);
        if (absent[k]) {
            btf__font_draw(px, iw, ih, left, y0 + ph / 2 - 8, 2, "NOT FITTED: TOO FEW LIGHTS",
                           white);
            continue;
        }
        for (int y = 0; y < ph; y++)
            for (int x = 0; x < pw; x++) {
                size_t t = (size_t)(y / s) * width + (size_t)(x / s);
                float *p = px + ((size_t)(y0 + y) * iw + left + x) * 3;
                heat(em->err[k][t] / map_scale[PANEL_MAX], p);
                p += (size_t)(pw + gap) * 3;
                heat((float)(em->sum[k][t] / n) / map_scale[PANEL_MEAN], p);
                p += (size_t)(pw + gap) * 3;
                float a = em->angle[k][t];
                if (a < 0.0f)
                    memcpy(p, grey, sizeof grey);
                else
                    heat(a / map_scale[PANEL_ANGLE], p);
            }
    }
    /* legend: the three scales, with their values at 0, half and full */
    int ly = top + N_SLOTS * (ph + gap) + 4;
    static const char *const ticks[N_PANELS][3] = {
        {"0", "0.25", "0.5+"}, {"0", "0.025", "0.05+"}, {"0", "20", "40+ DEG"}};
    for (int b = 0; b < N_PANELS; b++) {
        int x0 = gap + b * (bw + 3 * gap);
        for (int x = 0; x < bw; x++) {
            float c[3];
            heat((float)x / (float)(bw - 1), c);
            fill_rect(px, iw, ih, x0 + x, ly, 1, 14, c);
        }
        for (int i = 0; i < 3; i++) {
            int tx = x0 + i * (bw - 1) / 2;
            fill_rect(px, iw, ih, tx, ly + 14, 1, 4, white);
            int tw = btf__font_width(ticks[b][i], 1);
            int lx = i == 0 ? tx : i == 1 ? tx - tw / 2 : tx - tw + 1;
            btf__font_draw(px, iw, ih, lx, ly + 20, 1, ticks[b][i], white);
        }
    }
    fill_rect(px, iw, ih, gap, ly + 36, 10, 10, grey);
    btf__font_draw(px, iw, ih, gap + 14, ly + 38, 1,
                   "COLOUR ANGLE: NEVER LIT (LUMINANCE UNDER 0.05)", white);

    /* written atomically: no half-written map is left behind */
    btf_image_write_info wi = {
        .path = path, .width = iw, .height = ih, .channels = 3, .pixels = px, .bits = 8};
    btf_result r = btf_image_write_png(&wi, err);
    free(px);
    return r == BTF_OK;
}

static int parse_args(int argc, char **argv, eval_options *o) {
    *o = (eval_options){.threads = btf_cli_default_threads(), .plot_view = -1};
    const char *cmd = argv[0];
    const char **positional[] = {&o->material, &o->dataset};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        int rc = BTF_EXIT_OK, flag = btf_cli_common_flag(a, usage, &o->quiet, &o->json);
        if (flag < 0)
            return -1; /* --help */
        if (flag > 0)
            continue; /* --quiet, --json */
        if (!strcmp(a, "--skip-missing-lights")) {
            o->skip_missing = true;
        } else if (!strcmp(a, "--any-dataset")) {
            o->any_dataset = true;
        } else if (btf_cli_int_option(argc, argv, &i, "--holdout", 2, 1000, &o->holdout, &rc) ||
                   btf_cli_int_option(argc, argv, &i, "--threads", 1, 256, &o->threads, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--csv", &o->csv, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--images", &o->images, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--error-map", &o->error_map, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--plot", &o->plot, &rc) ||
                   btf_cli_int_option(argc, argv, &i, "--plot-view", 0, 1000000, &o->plot_view,
                                      &rc)) {
            if (rc != BTF_EXIT_OK)
                return rc;
        } else if ((rc = btf_cli_positional(cmd, a, positional, 2)) != BTF_EXIT_OK) {
            return rc;
        }
    }
    if (!o->material || !o->dataset)
        return btf_cli_usage_error(cmd, "expected MATERIAL and DATASET");
    return BTF_EXIT_OK;
}

typedef struct view_result {
    int view;
    float theta, phi;
    err_acc acc[N_SLOTS];
} view_result;

/* One view scored: every slot's errors into res, colour into colour, worst
 * errors into em (when its arrays are set). */
typedef struct view_job {
    const eval_options *o;
    const btf_material *m;
    int v;
    const btf_view_data *data;
    view_result *res;
    btf_colour_score *colour; /* N_SLOTS */
    error_map *em;
    int *strips;
    bool first_views; /* strips are written for this view */
    bool *absent;     /* N_SLOTS: set for a baseline with too few lights to fit */
    /* --plot's view only: per light the sums over texels and channels of
     * the measured, 1-lobe and model values (CURVE_* columns); NULL else */
    double *curve;
    unsigned char *curve_scored; /* per light: scored */
} view_job;

enum { CURVE_MEASURED, CURVE_LAF, CURVE_MODEL, N_CURVE };

/* The models a view is scored with, and what they own: the refit material
 * (--holdout), the baselines fitted here and the held-out light corners. */
typedef struct view_models {
    const btf_material *score[N_SLOTS];
    btf_view_data kept;     /* the fitted lights (all without --holdout) */
    btf_material lobe_only; /* SLOT_LAF */
    btf_material fitted, fit_laf, fit_ptm, fit_hsh;
    btf_interp_tables tables;
    light_corners *corners; /* per light, held out only */
    bool have_fitted, have_laf, have_ptm, have_hsh, have_tables;
} view_models;

static void view_models_free(view_models *vm, const btf_view_data *data) {
    if (vm->have_tables)
        btf_interp_tables_free(&vm->tables);
    if (vm->have_fitted)
        btf_material_free(&vm->fitted);
    if (vm->have_laf)
        btf_material_free(&vm->fit_laf);
    if (vm->have_ptm)
        btf_material_free(&vm->fit_ptm);
    if (vm->have_hsh)
        btf_material_free(&vm->fit_hsh);
    if (vm->kept.samples != data->samples) {
        free(vm->kept.samples);
        free(vm->kept.light_dirs);
    }
    free(vm->corners);
}

/* --holdout: the model refitted without the held-out lights, and the
 * corners of the fitted lights that enclose each held-out one. */
static btf_result refit_held_out(const view_job *j, const unsigned char *keep, view_models *vm,
                                 btf_error *err) {
    const eval_options *o = j->o;
    const btf_material *m = j->m;
    const btf_view_data *data = j->data;
    btf_result r;
    if ((r = subset_lights(data, keep, &vm->kept, err)) != BTF_OK)
        return r;
    r = fit_one_view(m, m->model, m->lobes, m->poly_degree, &vm->kept, j->v, o->threads,
                     &vm->fitted, err);
    if (r != BTF_OK)
        return r;
    vm->have_fitted = true;
    vm->score[SLOT_MODEL] = &vm->fitted;
    if ((r = btf_reference_tables_create(&vm->fitted, 0, &vm->tables, err)) != BTF_OK)
        return r;
    vm->have_tables = true;
    vm->corners = calloc((size_t)data->n_lights, sizeof *vm->corners);
    if (!vm->corners)
        return btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "out of memory");
    for (int l = 0; l < data->n_lights; l++)
        if (!keep[l])
            vm->corners[l] = corners_of(&vm->tables, &vm->fitted, &data->light_dirs[l]);
    return BTF_OK;
}

/* A linear baseline (PTM or HSH) into its slot: the model itself where it is
 * one, left out (absent) with fewer lights than coefficients (a model's own
 * fit refuses the same), else fitted on the kept lights. */
static btf_result linear_baseline(const view_job *j, view_models *vm, int slot, btf_model_kind kind,
                                  btf_material *fit, bool *have, btf_error *err) {
    const btf_material *own = vm->score[SLOT_MODEL];
    if (own->model != kind && vm->kept.n_lights < btf_model_param_count(kind, 0)) {
        j->absent[slot] = true;
    } else if (own->model == kind) {
        vm->score[slot] = own;
    } else {
        btf_result r = fit_one_view(j->m, kind, 0, 0, &vm->kept, j->v, j->o->threads, fit, err);
        if (r != BTF_OK)
            return r;
        *have = true;
        vm->score[slot] = fit;
    }
    return BTF_OK;
}

/* The baselines, fitted on the same lights; the model itself where it is
 * one (a one-lobe laf or laf-poly material already holds the lobe, a
 * diffuse one its lobe and term: it is scored without its remap). */
static btf_result fit_baselines(const view_job *j, view_models *vm, btf_error *err) {
    const btf_material *own = vm->score[SLOT_MODEL];
    if ((own->lobes == 1 || fitted_diffuse(j->m) > 0.0) &&
        (own->model == BTF_MODEL_LAFORTUNE_POLY || own->model == BTF_MODEL_LAFORTUNE)) {
        vm->lobe_only = *own;
        vm->lobe_only.model = BTF_MODEL_LAFORTUNE;
        vm->lobe_only.poly_degree = 0;
        vm->lobe_only.poly = vm->lobe_only.poly_range = NULL;
    } else {
        btf_result r = fit_one_view(j->m, BTF_MODEL_LAFORTUNE, 1, 0, &vm->kept, j->v, j->o->threads,
                                    &vm->fit_laf, err);
        if (r != BTF_OK)
            return r;
        vm->have_laf = true;
        vm->lobe_only = vm->fit_laf;
    }
    vm->score[SLOT_LAF] = &vm->lobe_only;
    btf_result r =
        linear_baseline(j, vm, SLOT_PTM, BTF_MODEL_PTM, &vm->fit_ptm, &vm->have_ptm, err);
    if (r != BTF_OK)
        return r;
    return linear_baseline(j, vm, SLOT_HSH, BTF_MODEL_HSH, &vm->fit_hsh, &vm->have_hsh, err);
}

/* Light l scored on every texel by every slot: errors into res, colour and
 * em; the model's and the 1-lobe baseline's values into img_model, img_base. */
static void score_light(const view_job *j, const view_models *vm, int l, float *img_base,
                        float *img_model) {
    const btf_view_data *data = j->data;
    size_t texels = (size_t)j->m->width * j->m->height;
    view_result *res = j->res;
    const btf_direction *ld = &data->light_dirs[l];
    /* held out: the model through its light corners; the baselines have
     * no remap and are their base model at the exact light (one corner
     * of weight 1), so that a laf model and the laf baseline reach the
     * same value by two paths */
    const light_corners *k = j->o->holdout ? &vm->corners[l] : NULL;
    const light_corners exact = {{0, -1, -1}, {1.0f, 0.0f, 0.0f}};
    for (size_t t = 0; t < texels; t++) {
        float meas[3];
        for (int c = 0; c < 3; c++)
            meas[c] = data->samples[(t * 3 + c) * data->n_lights + l];
        for (int s = 0; s < N_SLOTS; s++) {
            if (!vm->score[s])
                continue;
            float y[3];
            float worst = 0.0f, sum = 0.0f;
            for (int c = 0; c < 3; c++) {
                y[c] = model_value(vm->score[s], j->v, l, (int)t, c, ld,
                                   k && s != SLOT_MODEL ? &exact : k);
                double d = (double)y[c] - meas[c];
                acc_add(&res->acc[s], c, d);
                float ad = isfinite(d) ? (float)fabs(d) : INFINITY;
                worst = ad > worst ? ad : worst;
                sum += ad;
            }
            float angle = btf_colour_score_add(&j->colour[s], meas, y);
            if (j->em->err[s]) {
                if (worst > j->em->err[s][t])
                    j->em->err[s][t] = worst;
                if (angle > j->em->angle[s][t])
                    j->em->angle[s][t] = angle;
                j->em->sum[s][t] += sum;
            }
            if (s == SLOT_MODEL || s == SLOT_LAF)
                memcpy((s == SLOT_MODEL ? img_model : img_base) + t * 3, y, sizeof y);
            if (j->curve && (s == SLOT_MODEL || s == SLOT_LAF))
                j->curve[(size_t)l * N_CURVE + (s == SLOT_MODEL ? CURVE_MODEL : CURVE_LAF)] +=
                    (double)y[0] + y[1] + y[2];
        }
        if (j->curve)
            j->curve[(size_t)l * N_CURVE + CURVE_MEASURED] += (double)meas[0] + meas[1] + meas[2];
    }
    if (j->curve)
        j->curve_scored[l] = 1;
    for (int s = 0; s < N_SLOTS; s++)
        res->acc[s].n += (double)texels;
    j->em->count += 1.0;
}

static btf_result score_view(const view_job *j, btf_error *err) {
    const eval_options *o = j->o;
    const btf_material *m = j->m;
    const btf_view_data *data = j->data;
    size_t texels = (size_t)m->width * m->height;
    btf_result r = BTF_OK;
    unsigned char *keep = malloc((size_t)data->n_lights);
    float *img_base = calloc(texels * 3, sizeof(float));
    float *img_model = calloc(texels * 3, sizeof(float));
    view_models vm = {.score = {m}, .kept = *data};
    if (!keep || !img_base || !img_model) {
        r = btf_cli_fail(err, BTF_ERROR_OUT_OF_MEMORY, "out of memory");
        goto out;
    }
    /* held-out lights: l % K == K-1; without --holdout every light is scored */
    for (int l = 0; l < data->n_lights; l++)
        keep[l] = !(o->holdout && l % o->holdout == o->holdout - 1);
    if (o->holdout && (r = refit_held_out(j, keep, &vm, err)) != BTF_OK)
        goto out;
    if ((r = fit_baselines(j, &vm, err)) != BTF_OK)
        goto out;
    for (int l = 0; l < data->n_lights; l++) {
        if (o->holdout && keep[l])
            continue;
        score_light(j, &vm, l, img_base, img_model);
        /* a few strips of the first views: the lights at quarter steps */
        if (o->images && j->first_views && *j->strips < 12 &&
            (l % (data->n_lights / 4 > 0 ? data->n_lights / 4 : 1)) == 0) {
            if ((r = write_strip(o->images, j->v, l, data, img_base, img_model, err)) != BTF_OK)
                goto out; /* --images was asked for: a strip not written fails the run */
            (*j->strips)++;
        }
    }
out:
    view_models_free(&vm, data);
    free(keep);
    free(img_base);
    free(img_model);
    return r;
}

/* The material's shape and recorded dataset against DATASET's. */
static bool dataset_matches(const eval_options *o, const btf_material *m, btf_dataset *ds,
                            const btf_dataset_desc *desc) {
    if (desc->n_views != m->n_views || desc->width != m->width || desc->height != m->height) {
        fprintf(stderr,
                "btf eval: %s has %d views of %dx%d but the material %s has %d views of %dx%d\n",
                o->dataset, desc->n_views, desc->width, desc->height, o->material, m->n_views,
                m->width, m->height);
        return false;
    }
    /* A material scored against a dataset it was not fitted from (another
     * capture of the same shape) gives numbers that mean nothing: refused
     * unless asked for. The directions are compared per view, to half a degree
     * (the digest is exact, and a rewritten .lp may round differently). */
    char ident[BTF_DATASET_IDENTITY_MAX], why[200];
    btf_dataset_identity(ds, ident, sizeof ident);
    if (!o->any_dataset && !btf_dataset_identity_matches(
                               m->dataset, ident, BTF_DATASET_IDENTITY_FILES, why, sizeof why)) {
        fprintf(stderr,
                "btf eval: %s was fitted from another dataset than %s: %s; pass --any-dataset "
                "to score it anyway\n",
                o->material, o->dataset, why);
        return false;
    }
    return true;
}

/* --images DIR: created if missing (not its parents), and refused at once
 * when it cannot be written, rather than after the scoring */
static bool images_dir_ready(const char *dir) {
    struct stat st;
    if (mkdir(dir, 0777) != 0 && errno != EEXIST) {
        fprintf(stderr, "btf eval: --images %s: cannot create the folder: %s\n", dir,
                strerror(errno));
        return false;
    }
    if (stat(dir, &st) != 0 || !S_ISDIR(st.st_mode)) {
        fprintf(stderr, "btf eval: --images %s: not a folder\n", dir);
        return false;
    }
    if (access(dir, W_OK | X_OK) != 0) {
        fprintf(stderr, "btf eval: --images %s: cannot write into the folder: %s\n", dir,
                strerror(errno));
        return false;
    }
    return true;
}

static bool error_map_alloc(error_map *em, size_t texels) {
    for (int s = 0; s < N_SLOTS; s++) {
        em->err[s] = calloc(texels, sizeof(float));
        em->angle[s] = malloc(texels * sizeof(float));
        em->sum[s] = calloc(texels, sizeof(double));
        if (!em->err[s] || !em->angle[s] || !em->sum[s]) {
            fprintf(stderr, "btf eval: out of memory for the error map\n");
            return false;
        }
        for (size_t t = 0; t < texels; t++)
            em->angle[s][t] = -1.0f;
    }
    return true;
}

/* --plot: gnuplot present (before the run, not after it), the view of the
 * reflectance plot in the material, and its per-light sums. BTF_EXIT_OK or
 * the exit code. */
static int plot_prepare(const eval_options *o, const btf_material *m, int *view, double **curve,
                        unsigned char **scored, btf_error *err) {
    if (!btf_cli_gnuplot_available())
        return btf_cli_runtime_error("eval", btf_cli_plot_missing(o->plot, err), err);
    int v = o->plot_view;
    if (v < 0) {
        for (v = 0; v < m->n_views && !btf_material_view_loaded(m, v); v++)
            ;
    } else if (v >= m->n_views) {
        return btf_cli_usage_error("eval", "--plot-view %d: %s has views 0-%d", v, o->material,
                                   m->n_views - 1);
    } else if (!btf_material_view_loaded(m, v)) {
        return btf_cli_usage_error("eval", "--plot-view %d: %s holds no parameters for view %d", v,
                                   o->material, v);
    }
    *view = v;
    *curve = calloc((size_t)m->n_lights * N_CURVE, sizeof **curve);
    *scored = calloc((size_t)m->n_lights, 1);
    if (!*curve || !*scored) {
        fprintf(stderr, "btf eval: out of memory for the plot\n");
        return BTF_EXIT_RUNTIME;
    }
    return BTF_EXIT_OK;
}

/* View v of the dataset loaded into data, once its view and light directions
 * are the material's: BTF_EXIT_OK, or the exit code (data then freed). */
static int load_matching_view(const eval_options *o, const btf_material *m, btf_dataset *ds, int v,
                              btf_view_data *data, btf_error *err) {
    const btf_direction *dv = btf_dataset_view_dir(ds, v);
    double cosang = (double)dv->x * m->view_dirs[v].x + (double)dv->y * m->view_dirs[v].y +
                    (double)dv->z * m->view_dirs[v].z;
    if (cosang < cos(0.5 * 3.14159265358979 / 180.0)) {
        fprintf(stderr, "btf eval: view %d of %s (theta %.1f, phi %.1f) is not view %d of %s\n", v,
                o->dataset, dv->theta_deg, dv->phi_deg, v, o->material);
        return BTF_EXIT_RUNTIME;
    }
    btf_result r = btf_dataset_load_view(ds, v, data, err);
    if (r != BTF_OK)
        return btf_cli_runtime_error("eval", r, err);
    if (data->n_lights != m->n_lights) {
        fprintf(stderr, "btf eval: view %d of %s has %d lights, the material %d\n", v, o->dataset,
                data->n_lights, m->n_lights);
        btf_view_data_free(data);
        return BTF_EXIT_RUNTIME;
    }
    /* the light directions too (materials from before the dataset
     * identity record none) */
    int off = -1;
    for (int l = 0; l < m->n_lights && off < 0 && !o->any_dataset; l++) {
        const btf_direction *dl = &data->light_dirs[l], *ml = &m->light_dirs[l];
        double c = (double)dl->x * ml->x + (double)dl->y * ml->y + (double)dl->z * ml->z;
        if (c < cos(0.5 * 3.14159265358979 / 180.0))
            off = l;
    }
    if (off >= 0) {
        fprintf(stderr,
                "btf eval: light %d of view %d of %s (theta %.1f, phi %.1f) is not light %d of "
                "%s (theta %.1f, phi %.1f); pass --any-dataset to score it anyway\n",
                off, v, o->dataset, data->light_dirs[off].theta_deg, data->light_dirs[off].phi_deg,
                off, o->material, m->light_dirs[off].theta_deg, m->light_dirs[off].phi_deg);
        btf_view_data_free(data);
        return BTF_EXIT_RUNTIME;
    }
    return BTF_EXIT_OK;
}

/* What is reported once every view is scored. */
typedef struct eval_report {
    const eval_options *o;
    const btf_material *m;
    const view_result *vr;
    int n_vr;
    const metrics *ms;              /* N_SLOTS, over all views */
    const btf_colour_score *colour; /* N_SLOTS */
    const bool *absent;             /* N_SLOTS */
    const char *const *names;       /* N_SLOTS */
} eval_report;

static void write_csv_rows(FILE *f, const eval_report *rp) {
    const view_result *vr = rp->vr;
    fprintf(f, "view,theta,phi,channel,mae,rmse,psnr,baseline_mae,baseline_rmse,"
               "baseline_psnr,ptm_mae,hsh_mae\n");
    static const char *const ch[] = {"r", "g", "b", "mean"};
    for (int i = 0; i < rp->n_vr; i++) {
        metrics a = metrics_of(&vr[i].acc[SLOT_MODEL]), b = metrics_of(&vr[i].acc[SLOT_LAF]),
                p = metrics_of(&vr[i].acc[SLOT_PTM]), h = metrics_of(&vr[i].acc[SLOT_HSH]);
        for (int c = 0; c < 4; c++) {
            /* an empty field for a baseline not fitted (too few lights) */
            char pm[32] = "", hm[32] = "";
            if (!rp->absent[SLOT_PTM])
                snprintf(pm, sizeof pm, "%.6g", p.mae[c]);
            if (!rp->absent[SLOT_HSH])
                snprintf(hm, sizeof hm, "%.6g", h.mae[c]);
            fprintf(f, "%d,%.2f,%.2f,%s,%.6g,%.6g,%.4f,%.6g,%.6g,%.4f,%s,%s\n", vr[i].view,
                    vr[i].theta, vr[i].phi, ch[c], a.mae[c], a.rmse[c], a.psnr[c], b.mae[c],
                    b.rmse[c], b.psnr[c], pm, hm);
        }
    }
}

/* --csv FILE, written atomically: BTF_EXIT_OK or the exit code. */
static int write_csv(const eval_report *rp, btf_error *err) {
    const char *path = rp->o->csv;
    char tmp[4200];
    btf_result r = btf_temp_file_create(path, tmp, sizeof tmp, err);
    if (r != BTF_OK)
        return btf_cli_runtime_error("eval", r, err);
    FILE *f = fopen(tmp, "w");
    bool wrote = f != NULL;
    if (f) {
        write_csv_rows(f, rp);
        wrote = fclose(f) == 0;
    }
    if (!wrote || btf_temp_file_commit(tmp, path, err) != BTF_OK) {
        btf_temp_file_discard(tmp);
        fprintf(stderr, "btf eval: %s: cannot write the CSV file\n", path);
        return BTF_EXIT_RUNTIME;
    }
    return BTF_EXIT_OK;
}

/* A file name for a gnuplot title: the last path component, with the
 * characters that would end or escape a double-quoted string replaced. */
static void plot_name(const char *path, char *out, size_t cap) {
    const char *slash = strrchr(path, '/');
    const char *base = slash && slash[1] ? slash + 1 : path;
    snprintf(out, cap, "%s", base);
    for (char *c = out; *c; c++)
        if (*c == '"' || *c == '\\' || *c == '\'' || *c == '@' || *c == '\n')
            *c = '_';
}

/* --plot: the paper's Fig. 6 (MAE per view and channel, model against the
 * one-lobe Lafortune) above its Fig. 3 (the texel-averaged reflectance
 * against the light for one view). BTF_EXIT_OK or the exit code. */
static int write_plot(const eval_report *rp, int view, const double *curve,
                      const unsigned char *scored, btf_error *err) {
    const eval_options *o = rp->o;
    const btf_material *m = rp->m;
    btf_cli_plot plot;
    btf_result r = btf_cli_plot_begin(&plot, o->plot, "eval", err);
    if (r != BTF_OK)
        return btf_cli_runtime_error("eval", r, err);
    const view_result *pv = NULL;
    for (int i = 0; i < rp->n_vr; i++) {
        metrics a = metrics_of(&rp->vr[i].acc[SLOT_MODEL]);
        metrics b = metrics_of(&rp->vr[i].acc[SLOT_LAF]);
        fprintf(plot.out, "%d %.7g %.7g %.7g %.7g %.7g %.7g\n", rp->vr[i].view, a.mae[0], a.mae[1],
                a.mae[2], b.mae[0], b.mae[1], b.mae[2]);
        if (rp->vr[i].view == view)
            pv = &rp->vr[i];
    }
    fprintf(plot.out, "\n\n");
    double n = 3.0 * (double)m->width * (double)m->height;
    int first_light = -1, last_light = 0;
    for (int l = 0; l < m->n_lights; l++) {
        if (!scored[l])
            continue;
        first_light = first_light < 0 ? l : first_light;
        last_light = l;
        const double *c = curve + (size_t)l * N_CURVE;
        fprintf(plot.out, "%d %.7g %.7g %.7g\n", l, c[CURVE_MEASURED] / n, c[CURVE_LAF] / n,
                c[CURVE_MODEL] / n);
    }
    char mat[256], ds[256], model[64];
    plot_name(o->material, mat, sizeof mat);
    plot_name(o->dataset, ds, sizeof ds);
    bool diffuse = fitted_diffuse(m) > 0.0;
    if (diffuse)
        snprintf(model, sizeof model, "%s, 1 lobe + diffuse term", rp->names[SLOT_MODEL]);
    else
        snprintf(model, sizeof model, "%s, %d %s", rp->names[SLOT_MODEL], m->lobes,
                 m->lobes == 1 ? "lobe" : "lobes");
    /* the baseline: the material's own lobe (and term) without its remap */
    const char *base = diffuse ? "1-lobe+diffuse" : "1-lobe";
    int v0 = rp->vr[0].view, v1 = rp->vr[rp->n_vr - 1].view;
    r = btf_cli_plot_finish(
        &plot, "pngcairo size 1100,900 font ',10'", err,
        "set multiplot layout 2,1 title \"btf eval: %s on %s%s\" noenhanced\n"
        "set grid\n"
        "set key outside right top noenhanced\n"
        "set format y '%%.4g'\n"
        "set xrange [%g:%g]\n"
        "%s"
        "set title \"Fig. 6: MAE per view and channel, %s (solid) against the %s "
        "Lafortune (dashed)\" noenhanced\n"
        "set xlabel 'view'\n"
        "set ylabel 'MAE'\n"
        "plot data index 0 using 1:2 with linespoints lw 2 pt 7 ps 0.6 lc rgb '#cc3311' "
        "title 'model R', \\\n"
        "     data index 0 using 1:3 with linespoints lw 2 pt 7 ps 0.6 lc rgb '#009944' "
        "title 'model G', \\\n"
        "     data index 0 using 1:4 with linespoints lw 2 pt 7 ps 0.6 lc rgb '#0055cc' "
        "title 'model B', \\\n"
        "     data index 0 using 1:5 with linespoints lw 1 dt 2 pt 6 ps 0.6 lc rgb '#cc3311' "
        "title '%s R', \\\n"
        "     data index 0 using 1:6 with linespoints lw 1 dt 2 pt 6 ps 0.6 lc rgb '#009944' "
        "title '%s G', \\\n"
        "     data index 0 using 1:7 with linespoints lw 1 dt 2 pt 6 ps 0.6 lc rgb '#0055cc' "
        "title '%s B'\n"
        "set title \"Fig. 3: reflectance averaged over texels and RGB, view %d (theta %.1f, "
        "phi %.1f)%s\" noenhanced\n"
        "set xrange [%g:%g]\n"
        "set xtics autofreq\n"
        "set xlabel \"light (in the dataset's order)\"\n"
        "set ylabel 'mean value'\n"
        "plot data index 1 using 1:2 with points pt 7 ps 0.7 lc rgb 'black' title 'measured', "
        "\\\n"
        "     data index 1 using 1:3 with lines lw 2 dt 2 lc rgb '#ee7733' title '%s', \\\n"
        "     data index 1 using 1:4 with lines lw 2 lc rgb '#0077bb' title \"%s\"\n"
        "unset multiplot\n",
        mat, ds, o->holdout ? " (held-out lights)" : "", v0 - 0.5, v1 + 0.5,
        v1 - v0 < 20 ? "set xtics 1\n" : "", model, diffuse ? "one-lobe + diffuse" : "one-lobe",
        base, base, base, view, pv ? pv->theta : 0.0, pv ? pv->phi : 0.0,
        o->holdout ? ", held-out lights" : "", first_light - 0.5, last_light + 0.5, base, model);
    if (r != BTF_OK)
        return btf_cli_runtime_error("eval", r, err);
    return BTF_EXIT_OK;
}

static void print_json(const eval_report *rp) {
    const eval_options *o = rp->o;
    const metrics *ms = rp->ms;
    const btf_colour_score *colour = rp->colour;
    const view_result *vr = rp->vr;
    fputs("{\"material\":", stdout);
    btf_cli_json_string(stdout, o->material);
    fputs(",\"dataset\":", stdout);
    btf_cli_json_string(stdout, o->dataset);
    printf(",\"model\":\"%s\",\"holdout\":%d,", btf_model_name(rp->m->model), o->holdout);
    json_metrics(stdout, &ms[SLOT_MODEL], &colour[SLOT_MODEL]);
    /* the diffuse term: a diffuse material's baseline is its own lobe and term */
    double diffuse = fitted_diffuse(rp->m);
    char diffuse_json[48] = "";
    if (diffuse > 0.0)
        snprintf(diffuse_json, sizeof diffuse_json, "\"diffuse\":%g,", diffuse);
    printf(",\"baseline\":{\"model\":\"laf\",\"lobes\":1,%s", diffuse_json);
    json_metrics(stdout, &ms[SLOT_LAF], &colour[SLOT_LAF]);
    printf("},\"baselines\":[");
    static const char *const base_json[N_SLOTS] = {"", "{\"model\":\"laf\",\"lobes\":1,",
                                                   "{\"model\":\"ptm\",", "{\"model\":\"hsh\","};
    for (int s = SLOT_LAF; s < N_SLOTS; s++) {
        if (rp->absent[s])
            continue; /* too few lights to fit it */
        printf("%s%s%s", s > SLOT_LAF ? "," : "", base_json[s], s == SLOT_LAF ? diffuse_json : "");
        json_metrics(stdout, &ms[s], &colour[s]);
        putchar('}');
    }
    printf("],\"views\":[");
    for (int i = 0; i < rp->n_vr; i++) {
        metrics a = metrics_of(&vr[i].acc[SLOT_MODEL]), b = metrics_of(&vr[i].acc[SLOT_LAF]);
        printf("%s{\"view\":%d,\"theta\":%.2f,\"phi\":%.2f,\"mae\":", i ? "," : "", vr[i].view,
               vr[i].theta, vr[i].phi);
        json_number(stdout, a.mae[3]);
        fputs(",\"baseline_mae\":", stdout);
        json_number(stdout, b.mae[3]);
        putchar('}');
    }
    printf("]}\n");
}

static void print_table(const eval_report *rp) {
    const eval_options *o = rp->o;
    const metrics *ms = rp->ms;
    const btf_colour_score *colour = rp->colour;
    const bool *absent = rp->absent;
    const char *const *names = rp->names;
    int n_vr = rp->n_vr;
    printf("%s on %s, %d %s%s\n", o->material, o->dataset, n_vr, n_vr == 1 ? "view" : "views",
           o->holdout ? " (held-out lights only)" : "");
    printf("%-10s %-6s %9s %9s %9s %9s\n", "model", "", "R", "G", "B", "mean");
    for (int k = 0; k < N_SLOTS; k++) {
        if (absent[k]) {
            printf("%-10s (not fitted: too few lights)\n", names[k]);
            continue;
        }
        printf("%-10s %-6s %9.5f %9.5f %9.5f %9.5f\n", names[k], "MAE", ms[k].mae[0], ms[k].mae[1],
               ms[k].mae[2], ms[k].mae[3]);
        printf("%-10s %-6s %9.5f %9.5f %9.5f %9.5f\n", "", "RMSE", ms[k].rmse[0], ms[k].rmse[1],
               ms[k].rmse[2], ms[k].rmse[3]);
        printf("%-10s %-6s %9.2f %9.2f %9.2f %9.2f\n", "", "PSNR", ms[k].psnr[0], ms[k].psnr[1],
               ms[k].psnr[2], ms[k].psnr[3]);
    }
    printf("\ncolour score (lit: luminance > %g; off colour: > %g degrees from the measured "
           "RGB; large error: |error| > %g)\n",
           (double)colour[0].lit_luminance, (double)colour[0].angle_deg,
           (double)colour[0].abs_error);
    printf("%-10s %11s %12s %13s %13s\n", "model", "off colour", "large error", "max modelled",
           "max measured");
    for (int k = 0; k < N_SLOTS; k++)
        if (!absent[k])
            printf("%-10s %10.4f%% %11.4f%% %13.5g %13.5g\n", names[k],
                   100.0 * btf_colour_score_off_share(&colour[k]),
                   100.0 * btf_colour_score_large_share(&colour[k]), colour[k].max_modelled,
                   colour[k].max_measured);
}

/* The views of a scoring run, and what they fill in. */
typedef struct eval_run {
    const eval_options *o;
    const btf_material *m;
    btf_dataset *ds;
    view_result *vr; /* n_vr of them scored */
    int n_vr;
    btf_colour_score *colour; /* N_SLOTS, over all views */
    error_map *em;
    bool *absent;  /* N_SLOTS */
    int plot_view; /* the view whose lights are curved for --plot; -1: none */
    double *curve; /* view_job's */
    unsigned char *curve_scored;
    btf_error *err;
} eval_run;

/* Every view of the material scored, with progress: BTF_EXIT_OK or the exit
 * code. */
static int score_views(eval_run *run) {
    const eval_options *o = run->o;
    const btf_material *m = run->m;
    int strips = 0;
    /* Per-view lines are progress: only on a terminal, like the bar. */
    btf_cli_progress progress;
    btf_cli_progress_begin(&progress, "eval", o->quiet || o->json);
    int n_present = 0;
    for (int v = 0; v < m->n_views; v++)
        n_present += btf_material_view_loaded(m, v);
    for (int v = 0; v < m->n_views; v++) {
        if (!btf_material_view_loaded(m, v))
            continue;
        btf_cli_progress_note(&progress, "view %d, %d/%d views done", v, run->n_vr, n_present);
        btf_cli_progress_update(&progress, (double)run->n_vr / n_present);
        btf_view_data data;
        int rc = load_matching_view(o, m, run->ds, v, &data, run->err);
        if (rc != BTF_EXIT_OK)
            return rc;
        const btf_direction *dv = btf_dataset_view_dir(run->ds, v);
        view_result *res = &run->vr[run->n_vr++];
        res->view = v;
        res->theta = dv->theta_deg;
        res->phi = dv->phi_deg;
        btf_colour_score view_colour[N_SLOTS];
        for (int s = 0; s < N_SLOTS; s++)
            btf_colour_score_init(&view_colour[s], 0, 0, 0);
        view_job job = {.o = o,
                        .m = m,
                        .v = v,
                        .data = &data,
                        .res = res,
                        .colour = view_colour,
                        .em = run->em,
                        .strips = &strips,
                        .first_views = run->n_vr <= 3,
                        .absent = run->absent,
                        .curve = v == run->plot_view ? run->curve : NULL,
                        .curve_scored = run->curve_scored};
        btf_result r = score_view(&job, run->err);
        btf_view_data_free(&data);
        if (r != BTF_OK)
            return btf_cli_runtime_error("eval", r, run->err);
        for (int s = 0; s < N_SLOTS; s++)
            btf_colour_score_merge(&run->colour[s], &view_colour[s]);
        if (progress.enabled) {
            btf_cli_progress_clear(&progress);
            metrics a = metrics_of(&res->acc[SLOT_MODEL]), b = metrics_of(&res->acc[SLOT_LAF]);
            fprintf(stderr, "view %3d: MAE %.5f (1-lobe %.5f), colour %.3f%% (1-lobe %.3f%%)\n", v,
                    a.mae[3], b.mae[3], 100.0 * btf_colour_score_off_share(&view_colour[0]),
                    100.0 * btf_colour_score_off_share(&view_colour[SLOT_LAF]));
        }
    }
    btf_cli_progress_note(&progress, "%d/%d views done", run->n_vr, n_present);
    btf_cli_progress_end(&progress);
    return BTF_EXIT_OK;
}

/* --holdout K must hold out a light of the material; says so when not. */
static bool holdout_holds_out(const eval_options *o, const btf_material *m) {
    if (!o->holdout || o->holdout <= m->n_lights)
        return true;
    fprintf(stderr,
            "btf eval: --holdout %d holds out no light: the material has %d lights (the lights "
            "held out are %d, %d, ...; use at most --holdout %d)\n",
            o->holdout, m->n_lights, o->holdout - 1, 2 * o->holdout - 1, m->n_lights);
    return false;
}

int btf_cmd_eval(int argc, char **argv) {
    const char *cmd = argv[0];
    eval_options o;
    int rc = parse_args(argc, argv, &o);
    if (rc != BTF_EXIT_OK)
        return rc < 0 ? BTF_EXIT_OK : rc;

    btf_error err = {0};
    btf_material m = {0};
    btf_material_read_info ri = {.path = o.material};
    btf_result r = btf_material_read(&ri, &m, &err);
    if (r != BTF_OK)
        return btf_cli_runtime_error(cmd, r, &err);
    btf_dataset *ds = NULL;
    btf_dataset_open_info oi = {.path = o.dataset, .skip_missing_lights = o.skip_missing};
    r = btf_dataset_open(&oi, &ds, &err);
    if (r != BTF_OK) {
        btf_material_free(&m);
        return btf_cli_runtime_error(cmd, r, &err);
    }
    btf_dataset_desc desc;
    btf_dataset_get_desc(ds, &desc);
    for (int i = 0; i < desc.n_skipped; i++)
        fprintf(stderr, "btf eval: warning: skipping %s: the image is missing\n",
                btf_dataset_skipped_light(ds, i));
    view_result *vr = calloc((size_t)m.n_views, sizeof *vr);
    btf_colour_score colour[N_SLOTS];
    for (int s = 0; s < N_SLOTS; s++)
        btf_colour_score_init(&colour[s], 0, 0, 0);
    error_map em = {0};
    bool absent[N_SLOTS] = {false};
    int plot_view = -1;
    double *curve = NULL; /* --plot: per light of plot_view */
    unsigned char *curve_scored = NULL;
    size_t texels = (size_t)m.width * m.height;
    rc = BTF_EXIT_RUNTIME;
    if (!vr)
        goto done;
    if (!dataset_matches(&o, &m, ds, &desc))
        goto done;
    if (o.images && !images_dir_ready(o.images))
        goto done;
    if (!holdout_holds_out(&o, &m)) {
        rc = BTF_EXIT_USAGE;
        goto done;
    }
    if (o.error_map && !error_map_alloc(&em, texels))
        goto done;
    if (o.plot &&
        (rc = plot_prepare(&o, &m, &plot_view, &curve, &curve_scored, &err)) != BTF_EXIT_OK)
        goto done;
    rc = BTF_EXIT_RUNTIME;
    eval_run run = {.o = &o,
                    .m = &m,
                    .ds = ds,
                    .vr = vr,
                    .colour = colour,
                    .em = &em,
                    .absent = absent,
                    .plot_view = plot_view,
                    .curve = curve,
                    .curve_scored = curve_scored,
                    .err = &err};
    if ((rc = score_views(&run)) != BTF_EXIT_OK)
        goto done;
    rc = BTF_EXIT_RUNTIME;
    int n_vr = run.n_vr;
    if (n_vr == 0) {
        fprintf(stderr, "btf eval: %s holds no views\n", o.material);
        goto done;
    }

    err_acc all[N_SLOTS] = {0};
    metrics ms[N_SLOTS];
    for (int s = 0; s < N_SLOTS; s++) {
        for (int i = 0; i < n_vr; i++)
            acc_merge(&all[s], &vr[i].acc[s]);
        ms[s] = metrics_of(&all[s]);
    }
    const char *names[N_SLOTS] = {btf_model_name(m.model),
                                  fitted_diffuse(&m) > 0.0 ? "laf+diff" : "laf 1-lobe", "ptm",
                                  "hsh"};
    eval_report report = {.o = &o,
                          .m = &m,
                          .vr = vr,
                          .n_vr = n_vr,
                          .ms = ms,
                          .colour = colour,
                          .absent = absent,
                          .names = names};
    if (o.csv && (rc = write_csv(&report, &err)) != BTF_EXIT_OK)
        goto done;
    rc = BTF_EXIT_RUNTIME;
    if (o.error_map && !write_error_map(o.error_map, &em, names, absent, m.width, m.height, &err)) {
        fprintf(stderr, "btf eval: %s: cannot write the error map: %s\n", o.error_map, err.message);
        goto done;
    }
    if (o.plot && (rc = write_plot(&report, plot_view, curve, curve_scored, &err)) != BTF_EXIT_OK)
        goto done;
    rc = BTF_EXIT_RUNTIME;
    if (o.json)
        print_json(&report);
    else
        print_table(&report);
    rc = BTF_EXIT_OK;
done:
    free(curve);
    free(curve_scored);
    for (int s = 0; s < N_SLOTS; s++) {
        free(em.err[s]);
        free(em.angle[s]);
        free(em.sum[s]);
    }
    free(vr);
    btf_dataset_close(ds);
    btf_material_free(&m);
    return rc;
}
