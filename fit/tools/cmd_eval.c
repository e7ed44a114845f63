/* `btf eval`: how well a material reproduces its dataset (the paper's Table 1
 * and Fig. 6), next to the one-lobe Lafortune baseline, on the fitted lights
 * or on held-out ones. */
#include "cli.h"
#include "core/internal.h"

#include "btf/btf_dataset.h"
#include "btf/btf_image.h"
#include "btf/btf_material.h"
#include "btf/btf_model.h"
#include "btf/btf_reference.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static const char *const usage =
    "usage: btf eval MATERIAL DATASET [options]\n"
    "\n"
    "Scores MATERIAL against the images of DATASET: MAE, RMSE and PSNR (linear values,\n"
    "peak 1) per colour channel, per view and overall, for the material's model and for\n"
    "the one-lobe Lafortune baseline side by side.\n"
    "\n"
    "options:\n"
    "  --holdout K     refit the material's model without every K-th light (lights\n"
    "                  K-1, 2K-1, ...) and score only the held-out images, blending the\n"
    "                  remap of the neighbouring lights as the renderer does\n"
    "  --json          one JSON object on stdout (mae, rmse, psnr with r, g, b, mean;\n"
    "                  baseline with the same fields; views)\n"
    "  --csv FILE      per view and channel rows\n"
    "  --images DIR    original | 1-lobe | model strips (PNG) for a few lights of the\n"
    "                  first views\n"
    "  --threads N     worker threads for the refits (default: all cores)\n"
    "  -q, --quiet     no progress output\n"
    "\n"
    "examples:\n"
    "  btf eval wool64.exr wool64\n"
    "  btf eval icon.exr ../shared/data/rti/icon-san-michele --holdout 6 --json\n";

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

static void json_metric(FILE *f, const char *name, const double v[4]) {
    fprintf(f, "\"%s\":{\"r\":%.6g,\"g\":%.6g,\"b\":%.6g,\"mean\":%.6g}", name, v[0], v[1], v[2],
            v[3]);
}

static void json_metrics(FILE *f, const metrics *m) {
    json_metric(f, "mae", m->mae);
    fputc(',', f);
    json_metric(f, "rmse", m->rmse);
    fputc(',', f);
    json_metric(f, "psnr", m->psnr);
}

typedef struct eval_options {
    const char *material, *dataset, *csv, *images;
    int holdout, threads;
    bool json, quiet;
} eval_options;

/* A one-view material of `model` fitted to `data` (its own lights), used for
 * the baseline and for the held-out refit. */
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
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "out of memory for the held-out refit");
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

/* The model's value at an arbitrary light of view v: lobe at the exact
 * direction, remap blended over the corners of the enclosing triangle of the
 * fitted lights (exact barycentrics, which the renderer's walk reproduces). */
static float eval_at(const btf_material *m, const btf_interp_tables *tables, int v, int t, int c,
                     const btf_direction *l) {
    float dir[3] = {l->x, l->y, l->z};
    int idx[3];
    float w[3];
    btf_triangulation_query(&tables->light_tri, l->x, l->y, l->z, idx, w);
    return btf_reference_eval_view(m, v, t, c, dir, idx, w, 0);
}

static void write_strip(const char *dir, int v, int l, const btf_view_data *data, const float *base,
                        const float *model, btf_error *err) {
    int w = data->width, h = data->height;
    float *px = calloc((size_t)w * 3 * h * 3, sizeof(float));
    if (!px)
        return;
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
    if (btf_image_write_png(&wi, err) != BTF_OK)
        fprintf(stderr, "btf eval: %s\n", err->message);
    free(px);
}

static int parse_args(int argc, char **argv, eval_options *o) {
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    *o = (eval_options){.threads = n > 0 ? (int)n : 1};
    const char *cmd = argv[0];
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = NULL;
        bool missing = false;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            fputs(usage, stdout);
            return -1;
        } else if (!strcmp(a, "--json")) {
            o->json = true;
        } else if (!strcmp(a, "--quiet") || !strcmp(a, "-q")) {
            o->quiet = true;
        } else if (btf_cli_option(argc, argv, &i, "--holdout", &v, &missing)) {
            if (missing || !btf_cli_parse_int(cmd, "--holdout", v, 2, 1000, &o->holdout))
                return BTF_EXIT_USAGE;
        } else if (btf_cli_option(argc, argv, &i, "--threads", &v, &missing)) {
            if (missing || !btf_cli_parse_int(cmd, "--threads", v, 1, 256, &o->threads))
                return BTF_EXIT_USAGE;
        } else if (btf_cli_option(argc, argv, &i, "--csv", &v, &missing)) {
            if (missing)
                return BTF_EXIT_USAGE;
            o->csv = v;
        } else if (btf_cli_option(argc, argv, &i, "--images", &v, &missing)) {
            if (missing)
                return BTF_EXIT_USAGE;
            o->images = v;
        } else if (a[0] == '-') {
            return btf_cli_usage_error(cmd, "unknown option '%s'", a);
        } else if (!o->material) {
            o->material = a;
        } else if (!o->dataset) {
            o->dataset = a;
        } else {
            return btf_cli_usage_error(cmd, "unexpected argument '%s'", a);
        }
    }
    if (!o->material || !o->dataset)
        return btf_cli_usage_error(cmd, "expected MATERIAL and DATASET");
    return BTF_EXIT_OK;
}

typedef struct view_result {
    int view;
    float theta, phi;
    err_acc model, base;
} view_result;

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
    btf_dataset_open_info oi = {.path = o.dataset};
    r = btf_dataset_open(&oi, &ds, &err);
    if (r != BTF_OK) {
        btf_material_free(&m);
        return btf_cli_runtime_error(cmd, r, &err);
    }
    btf_dataset_desc desc;
    btf_dataset_get_desc(ds, &desc);
    view_result *vr = calloc((size_t)m.n_views, sizeof *vr);
    int n_vr = 0;
    rc = BTF_EXIT_RUNTIME;
    if (!vr)
        goto done;
    if (desc.n_views != m.n_views || desc.width != m.width || desc.height != m.height) {
        fprintf(stderr,
                "btf eval: %s has %d views of %dx%d but the material %s has %d views of %dx%d\n",
                o.dataset, desc.n_views, desc.width, desc.height, o.material, m.n_views, m.width,
                m.height);
        goto done;
    }
    int strips = 0;
    size_t texels = (size_t)m.width * m.height;
    /* Per-view lines are progress: only on a terminal, like the bars. */
    btf_cli_progress progress;
    btf_cli_progress_begin(&progress, "eval", o.quiet || o.json);
    for (int v = 0; v < m.n_views; v++) {
        if (!m.params[v])
            continue;
        const btf_direction *dv = btf_dataset_view_dir(ds, v);
        double cosang = (double)dv->x * m.view_dirs[v].x + (double)dv->y * m.view_dirs[v].y +
                        (double)dv->z * m.view_dirs[v].z;
        if (cosang < cos(0.5 * 3.14159265358979 / 180.0)) {
            fprintf(stderr, "btf eval: view %d of %s (theta %.1f, phi %.1f) is not view %d of %s\n",
                    v, o.dataset, dv->theta_deg, dv->phi_deg, v, o.material);
            goto done;
        }
        btf_view_data data;
        if ((r = btf_dataset_load_view(ds, v, &data, &err)) != BTF_OK) {
            rc = btf_cli_runtime_error(cmd, r, &err);
            goto done;
        }
        if (data.n_lights != m.n_lights) {
            fprintf(stderr, "btf eval: view %d of %s has %d lights, the material %d\n", v,
                    o.dataset, data.n_lights, m.n_lights);
            btf_view_data_free(ds, &data);
            goto done;
        }
        view_result *res = &vr[n_vr++];
        res->view = v;
        res->theta = dv->theta_deg;
        res->phi = dv->phi_deg;

        /* held-out lights: l % K == K-1; without --holdout every light is scored */
        unsigned char *keep = malloc((size_t)data.n_lights);
        float *img_base = calloc(texels * 3, sizeof(float));
        float *img_model = calloc(texels * 3, sizeof(float));
        btf_material fitted = {0}, base = {0};
        btf_interp_tables tables = {0};
        bool have_fitted = false, have_base = false, have_tables = false;
        bool ok = keep && img_base && img_model;
        for (int l = 0; ok && l < data.n_lights; l++)
            keep[l] = !(o.holdout && l % o.holdout == o.holdout - 1);
        const btf_material *score = &m; /* the model scored */
        btf_view_data kept = data;
        if (ok && o.holdout) {
            r = subset_lights(&data, keep, &kept, &err);
            ok = r == BTF_OK;
            if (ok) {
                r = fit_one_view(&m, m.model, m.lobes, m.poly_degree, &kept, v, o.threads, &fitted,
                                 &err);
                ok = r == BTF_OK;
                have_fitted = ok;
                score = &fitted;
            }
            if (ok) {
                r = btf_reference_tables_create(&fitted, 0, &tables, &err);
                ok = have_tables = r == BTF_OK;
            }
        }
        /* the baseline: one Lafortune lobe without remap, fitted on the same
         * lights; a one-lobe laf-poly material already holds it */
        bool reuse_lobe = score->lobes == 1 && (score->model == BTF_MODEL_LAFORTUNE_POLY ||
                                                score->model == BTF_MODEL_LAFORTUNE);
        btf_material lobe_only;
        if (ok && reuse_lobe) {
            lobe_only = *score;
            lobe_only.model = BTF_MODEL_LAFORTUNE;
            lobe_only.poly_degree = 0;
            lobe_only.poly = lobe_only.poly_range = NULL;
        } else if (ok) {
            r = fit_one_view(&m, BTF_MODEL_LAFORTUNE, 1, 0, &kept, v, o.threads, &base, &err);
            ok = have_base = r == BTF_OK;
            lobe_only = base;
        }
        if (ok) {
            for (int l = 0; l < data.n_lights; l++) {
                if (o.holdout && keep[l])
                    continue;
                const btf_direction *ld = &data.light_dirs[l];
                for (size_t t = 0; t < texels; t++)
                    for (int c = 0; c < 3; c++) {
                        float meas = data.samples[(t * 3 + c) * data.n_lights + l];
                        float ym = o.holdout ? eval_at(score, &tables, v, (int)t, c, ld)
                                             : btf_reference_eval_measured(score, v, l, (int)t, c);
                        /* the baseline is the plain lobe at the exact direction */
                        const float *p = lobe_only.params[v] + (t * 3 + c) * lobe_only.n_params;
                        float yb = btf_lafortune_eval(p, 1, ld->x, ld->y, ld->z);
                        acc_add(&res->model, c, (double)ym - meas);
                        acc_add(&res->base, c, (double)yb - meas);
                        img_model[t * 3 + c] = ym;
                        img_base[t * 3 + c] = yb;
                    }
                res->model.n += (double)texels;
                res->base.n += (double)texels;
                /* a few strips of the first views: the lights at quarter steps */
                if (o.images && n_vr <= 3 && strips < 12 &&
                    (l % (data.n_lights / 4 > 0 ? data.n_lights / 4 : 1)) == 0) {
                    write_strip(o.images, v, l, &data, img_base, img_model, &err);
                    strips++;
                }
            }
        }
        if (!ok && r == BTF_OK)
            r = btf__fail(&err, BTF_ERROR_OUT_OF_MEMORY, "out of memory");
        if (have_tables)
            btf_interp_tables_free(&tables);
        if (have_fitted)
            btf_material_free(&fitted);
        if (have_base)
            btf_material_free(&base);
        if (kept.samples != data.samples) {
            free(kept.samples);
            free(kept.light_dirs);
        }
        free(keep);
        free(img_base);
        free(img_model);
        btf_view_data_free(ds, &data);
        if (!ok) {
            rc = btf_cli_runtime_error(cmd, r, &err);
            goto done;
        }
        if (progress.enabled) {
            metrics a = metrics_of(&res->model), b = metrics_of(&res->base);
            fprintf(stderr, "view %3d: MAE %.5f (1-lobe %.5f)\n", v, a.mae[3], b.mae[3]);
        }
    }
    if (n_vr == 0) {
        fprintf(stderr, "btf eval: %s holds no views\n", o.material);
        goto done;
    }

    err_acc all_m = {0}, all_b = {0};
    for (int i = 0; i < n_vr; i++) {
        acc_merge(&all_m, &vr[i].model);
        acc_merge(&all_b, &vr[i].base);
    }
    metrics mm = metrics_of(&all_m), mb = metrics_of(&all_b);
    if (o.csv) {
        char tmp[4200];
        if ((r = btf__temp_create(o.csv, tmp, sizeof tmp, &err)) != BTF_OK) {
            rc = btf_cli_runtime_error(cmd, r, &err);
            goto done;
        }
        FILE *f = fopen(tmp, "w");
        bool wrote = f != NULL;
        if (f) {
            fprintf(f, "view,theta,phi,channel,mae,rmse,psnr,baseline_mae,baseline_rmse,"
                       "baseline_psnr\n");
            static const char *const ch[] = {"r", "g", "b", "mean"};
            for (int i = 0; i < n_vr; i++) {
                metrics a = metrics_of(&vr[i].model), b = metrics_of(&vr[i].base);
                for (int c = 0; c < 4; c++)
                    fprintf(f, "%d,%.2f,%.2f,%s,%.6g,%.6g,%.4f,%.6g,%.6g,%.4f\n", vr[i].view,
                            vr[i].theta, vr[i].phi, ch[c], a.mae[c], a.rmse[c], a.psnr[c], b.mae[c],
                            b.rmse[c], b.psnr[c]);
            }
            wrote = fclose(f) == 0;
        }
        if (!wrote || btf__temp_commit(tmp, o.csv, &err) != BTF_OK) {
            btf__temp_discard(tmp);
            fprintf(stderr, "btf eval: %s: cannot write the CSV file\n", o.csv);
            goto done;
        }
    }
    if (o.json) {
        printf("{\"material\":\"%s\",\"dataset\":\"%s\",\"model\":\"%s\",\"holdout\":%d,",
               o.material, o.dataset, btf_model_name(m.model), o.holdout);
        json_metrics(stdout, &mm);
        printf(",\"baseline\":{\"model\":\"laf\",\"lobes\":1,");
        json_metrics(stdout, &mb);
        printf("},\"views\":[");
        for (int i = 0; i < n_vr; i++) {
            metrics a = metrics_of(&vr[i].model), b = metrics_of(&vr[i].base);
            printf("%s{\"view\":%d,\"theta\":%.2f,\"phi\":%.2f,\"mae\":%.6g,\"baseline_mae\":%.6g}",
                   i ? "," : "", vr[i].view, vr[i].theta, vr[i].phi, a.mae[3], b.mae[3]);
        }
        printf("]}\n");
    } else {
        printf("%s on %s, %d views%s\n", o.material, o.dataset, n_vr,
               o.holdout ? " (held-out lights only)" : "");
        printf("%-10s %-6s %9s %9s %9s %9s\n", "model", "", "R", "G", "B", "mean");
        const char *names[2] = {btf_model_name(m.model), "laf 1-lobe"};
        const metrics *ms[2] = {&mm, &mb};
        for (int k = 0; k < 2; k++) {
            printf("%-10s %-6s %9.5f %9.5f %9.5f %9.5f\n", names[k], "MAE", ms[k]->mae[0],
                   ms[k]->mae[1], ms[k]->mae[2], ms[k]->mae[3]);
            printf("%-10s %-6s %9.5f %9.5f %9.5f %9.5f\n", "", "RMSE", ms[k]->rmse[0],
                   ms[k]->rmse[1], ms[k]->rmse[2], ms[k]->rmse[3]);
            printf("%-10s %-6s %9.2f %9.2f %9.2f %9.2f\n", "", "PSNR", ms[k]->psnr[0],
                   ms[k]->psnr[1], ms[k]->psnr[2], ms[k]->psnr[3]);
        }
    }
    rc = BTF_EXIT_OK;
done:
    free(vr);
    btf_dataset_close(ds);
    btf_material_free(&m);
    return rc;
}
