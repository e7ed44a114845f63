/* btf compress: a fitted material into codebooks and index maps
 * (btf_material_compress, btf_compress.h). */
#include "btf/btf_compress.h"
#include "btf/btf_dataset.h"
#include "btf/btf_material.h"
#include "cli.h"

#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

static const char *const usage =
    "usage: btf compress MATERIAL -o OUT (--codebook K | --max-mae E) [--dataset DIR]\n"
    "                    [--index-views N] [--seed S] [--threads N] [--quiet] [--json]\n"
    "\n"
    "Replaces the per-texel parameters of every view by a codebook of K entries and\n"
    "an index map per N consecutive views (material format version 3, 4 with a\n"
    "diffuse term). Texels are clustered by what they look like (their remapped\n"
    "values under the view's lights), each entry is fitted again over its texels\n"
    "(a diffuse term stays (0, 0, 1, E), its albedos are refitted) and the\n"
    "polynomial remap is fitted again after the quantisation.\n"
    "docs/material-format.md, docs/benchmarks.md.\n"
    "\n"
    "options:\n"
    "  -o, --output OUT     the compressed material file, written atomically (required)\n"
    "  --codebook K         codebook entries per view, 1 to 65536 (8-bit indices up\n"
    "                       to 256, else 16-bit); K >= texels is lossless\n"
    "  --max-mae E          instead of K: the smallest K whose mean absolute error is at\n"
    "                       most E above the uncompressed material's against the\n"
    "                       dataset (with --dataset), or at most E from the uncompressed\n"
    "                       material's values (without); tries K = 8, 16, ... then bisects\n"
    "  --dataset DIR        the measured images the material was fitted from: the entries\n"
    "                       and the remap are fitted to them, and the error is measured\n"
    "                       against them\n"
    "  --index-views N      consecutive views sharing one index map (default 1; the\n"
    "                       material's view count: one map for all)\n"
    "  --seed S             seed of the clustering (default 1); the output is a function\n"
    "                       of the material, the options and the seed, not of --threads\n"
    "  --threads N          worker threads (default: one per CPU)\n"
    "  -q, --quiet          no progress line\n"
    "  --json               the summary as JSON on stdout\n"
    "  -h, --help           this text\n"
    "\n"
    "examples:\n"
    "  btf compress wool64.exr -o wool64-k256.exr --codebook 256 --dataset wool64\n"
    "  btf compress wool64.exr -o wool64-z.exr --max-mae 0.002 --dataset wool64 --index-views 9\n";

typedef struct compress_options {
    const char *material, *output, *dataset;
    int codebook, index_views, threads;
    double max_mae;
    long long seed;
    bool quiet, json;
} compress_options;

static int parse_args(int argc, char **argv, compress_options *o) {
    *o = (compress_options){.threads = btf_cli_default_threads(), .seed = 1};
    const char *cmd = argv[0];
    const char **positional[] = {&o->material};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *value = NULL;
        bool missing = false;
        int flag = btf_cli_common_flag(a, usage, &o->quiet, &o->json), rc = BTF_EXIT_OK;
        if (flag != 0) {
            if (flag < 0)
                return -1;
        } else if (!strcmp(a, "-o")) {
            if (i + 1 >= argc)
                return btf_cli_usage_error(cmd, "-o needs a value");
            o->output = argv[++i];
        } else if (btf_cli_string_option(argc, argv, &i, "--output", &o->output, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--dataset", &o->dataset, &rc) ||
                   btf_cli_int_option(argc, argv, &i, "--codebook", 1, BTF_COMPRESS_MAX_CODEBOOK,
                                      &o->codebook, &rc) ||
                   btf_cli_int_option(argc, argv, &i, "--index-views", 1, 100000, &o->index_views,
                                      &rc) ||
                   btf_cli_int_option(argc, argv, &i, "--threads", 1, 256, &o->threads, &rc)) {
            if (rc != BTF_EXIT_OK)
                return rc;
        } else if (btf_cli_option(argc, argv, &i, "--max-mae", &value, &missing)) {
            if (missing || !btf_cli_parse_double(cmd, "--max-mae", value, 1e-9, 1.0, &o->max_mae))
                return BTF_EXIT_USAGE;
        } else if (btf_cli_option(argc, argv, &i, "--seed", &value, &missing)) {
            int seed = 0;
            if (missing || !btf_cli_parse_int(cmd, "--seed", value, 0, 2147483647, &seed))
                return BTF_EXIT_USAGE;
            o->seed = seed;
        } else if ((rc = btf_cli_positional(cmd, a, positional, 1)) != BTF_EXIT_OK) {
            return rc;
        }
    }
    if (!o->material)
        return btf_cli_usage_error(cmd, "expected MATERIAL");
    if (!o->output)
        return btf_cli_usage_error(cmd, "expected -o OUT");
    if ((o->codebook > 0) == (o->max_mae > 0.0))
        return btf_cli_usage_error(cmd, "give exactly one of --codebook K and --max-mae E");
    if (!strcmp(o->material, o->output))
        return btf_cli_usage_error(cmd, "-o %s would overwrite the input material", o->output);
    return BTF_EXIT_OK;
}

static void on_progress(void *user, double fraction) {
    btf_cli_progress_update(user, fraction);
}

static double file_bytes(const char *path) {
    struct stat st;
    return stat(path, &st) == 0 ? (double)st.st_size : 0.0;
}

/* btf_material_compress with the progress line and the stats, then `in`
 * freed (raw: its raw 8-bit image bytes, btf_material_raw_bytes). */
static btf_result compress_and_free(btf_material *in, btf_compress_info *info,
                                    btf_cli_progress *progress, btf_compress_stats *st,
                                    btf_material *out, double *raw, btf_error *err) {
    info->progress = on_progress;
    info->progress_user = progress;
    info->stats = st;
    btf_result r = btf_material_compress(in, info, out, err);
    btf_cli_progress_end(progress);
    *raw = btf_material_raw_bytes(in);
    btf_material_free(in);
    return r;
}

/* A colour score as a JSON object (btf_reference.h). */
static void print_colour_json(const char *key, const btf_colour_score *c) {
    printf(", \"%s\": {\"lit\": %llu, \"off_colour\": %llu, \"off_share\": %.6g,"
           " \"large_error_share\": %.6g, \"non_finite\": %llu, \"max_modelled\": %.9g,"
           " \"max_measured\": %.9g}",
           key, (unsigned long long)c->lit, (unsigned long long)c->off_colour,
           btf_colour_score_off_share(c), btf_colour_score_large_share(c),
           (unsigned long long)c->non_finite, c->max_modelled, c->max_measured);
}

int btf_cli_compress_fitted(const char *cmd, const char *path, const btf_dataset *ds, int codebook,
                            int threads, bool quiet) {
    btf_error err = {0};
    btf_material in;
    btf_material_read_info ri = {.path = path};
    btf_result r = btf_material_read(&ri, &in, &err);
    if (r != BTF_OK)
        return btf_cli_runtime_error(cmd, r, &err);
    for (int v = 0; v < in.n_views; v++)
        if (!in.params[v]) {
            btf_material_free(&in);
            fprintf(stderr, "btf %s: --codebook needs every view; %s is a shard (--views)\n", cmd,
                    path);
            return BTF_EXIT_USAGE;
        }
    btf_cli_progress progress;
    btf_cli_progress_begin(&progress, "compress", quiet);
    btf_cli_progress_note(&progress, "K %d, %d views", codebook, in.n_views);
    btf_compress_stats st = {0};
    btf_compress_info info = {
        .codebook_size = codebook, .index_views = 1, .seed = 1, .threads = threads, .dataset = ds};
    btf_material out;
    double raw;
    r = compress_and_free(&in, &info, &progress, &st, &out, &raw, &err);
    if (r == BTF_OK) {
        r = btf_material_write(path, &out, &err);
        btf_material_free(&out);
    }
    if (r != BTF_OK)
        return btf_cli_runtime_error(cmd, r, &err);
    if (!quiet)
        printf("compressed %s: codebook of %d entries, %.0f bytes, 1:%.1f against the raw 8-bit "
               "images, MAE %.5f (uncompressed %.5f), %.1f s\n",
               path, st.codebook_size, file_bytes(path),
               file_bytes(path) > 0 ? raw / file_bytes(path) : 0.0, st.mae, st.mae_uncompressed,
               st.seconds_total);
    return BTF_EXIT_OK;
}

int btf_cmd_compress(int argc, char **argv) {
    compress_options o;
    int rc = parse_args(argc, argv, &o);
    if (rc < 0)
        return BTF_EXIT_OK;
    if (rc != BTF_EXIT_OK)
        return rc;
    const char *cmd = argv[0];
    btf_error err = {0};
    btf_material in;
    btf_material_read_info ri = {.path = o.material};
    btf_result r = btf_material_read(&ri, &in, &err);
    if (r != BTF_OK)
        return btf_cli_runtime_error(cmd, r, &err);
    if (btf_material_is_compressed(&in)) {
        btf_material_free(&in);
        return btf_cli_usage_error(cmd, "%s is compressed already (codebook of %d entries)",
                                   o.material, in.codebook_size);
    }
    for (int v = 0; v < in.n_views; v++)
        if (!in.params[v]) {
            btf_material_free(&in);
            return btf_cli_usage_error(cmd,
                                       "%s lacks view %d (a shard?): compress the merged "
                                       "material (btf merge)",
                                       o.material, v);
        }
    if (o.index_views > in.n_views) {
        btf_material_free(&in);
        return btf_cli_usage_error(cmd, "--index-views %d: %s has %d views", o.index_views,
                                   o.material, in.n_views);
    }
    btf_dataset *ds = NULL;
    if (o.dataset) {
        btf_dataset_open_info oi = {.path = o.dataset, .threads = o.threads > 8 ? 8 : o.threads};
        if ((r = btf_dataset_open(&oi, &ds, &err)) != BTF_OK) {
            btf_material_free(&in);
            return btf_cli_runtime_error(cmd, r, &err);
        }
        char id[BTF_DATASET_IDENTITY_MAX], why[256];
        btf_dataset_identity(ds, id, sizeof id);
        if (!btf_dataset_identity_matches(in.dataset, id,
                                          BTF_DATASET_IDENTITY_DIRS | BTF_DATASET_IDENTITY_FILES,
                                          why, sizeof why)) {
            fprintf(stderr, "btf %s: --dataset %s is not the dataset %s was fitted from: %s\n", cmd,
                    o.dataset, o.material, why);
            btf_dataset_close(ds);
            btf_material_free(&in);
            return BTF_EXIT_USAGE;
        }
    }
    btf_cli_progress progress;
    btf_cli_progress_begin(&progress, "compress", o.quiet || o.json);
    if (o.codebook > 0)
        btf_cli_progress_note(&progress, "K %d, %d views", o.codebook, in.n_views);
    else
        btf_cli_progress_note(&progress, "max MAE %g, %d views", o.max_mae, in.n_views);
    btf_compress_stats st = {0};
    btf_compress_info info = {.codebook_size = o.codebook,
                              .max_mae = o.max_mae,
                              .index_views = o.index_views,
                              .seed = (uint64_t)o.seed,
                              .threads = o.threads,
                              .dataset = ds};
    btf_material out;
    double raw, in_bytes = file_bytes(o.material);
    r = compress_and_free(&in, &info, &progress, &st, &out, &raw, &err);
    if (ds)
        btf_dataset_close(ds);
    if (r != BTF_OK)
        return btf_cli_runtime_error(cmd, r, &err);
    r = btf_material_write(o.output, &out, &err);
    double payload = btf_material_payload_bytes(&out);
    btf_material_free(&out);
    if (r != BTF_OK)
        return btf_cli_runtime_error(cmd, r, &err);
    double disk = file_bytes(o.output);
    if (o.json) {
        printf("{\"output\": ");
        btf_cli_json_string(stdout, o.output);
        printf(", \"codebook\": %d, \"index_bits\": %d, \"index_views\": %d, \"trials\": %d,"
               " \"bytes_on_disk\": %.0f, \"bytes_payload\": %.0f, \"bytes_input\": %.0f,"
               " \"bytes_raw\": %.0f, \"ratio_raw\": %.2f, \"mae\": %.6g,"
               " \"mae_uncompressed\": %.6g, \"mae_before_remap\": %.6g, \"remap_refit\": %d,"
               " \"against\": \"%s\", \"seconds_cluster\": %.3f, \"seconds_refine\": %.3f,"
               " \"seconds_total\": %.3f",
               st.codebook_size, st.index_bits, st.index_views, st.trials, disk, payload, in_bytes,
               raw, disk > 0 ? raw / disk : 0.0, st.mae, st.mae_uncompressed, st.mae_before_remap,
               st.remap_refit, o.dataset ? "dataset" : "material", st.seconds_cluster,
               st.seconds_refine, st.seconds_total);
        if (o.dataset) {
            print_colour_json("colour", &st.colour);
            print_colour_json("colour_uncompressed", &st.colour_uncompressed);
        }
        printf("}\n");
        return BTF_EXIT_OK;
    }
    if (!o.quiet) {
        printf("wrote %s: codebook of %d entries, %d-bit indices, %d view%s an index map\n",
               o.output, st.codebook_size, st.index_bits, st.index_views,
               st.index_views == 1 ? "" : "s");
        printf("  %.0f bytes on disk (input %.0f), 1:%.1f against the raw 8-bit images "
               "(%.0f bytes)\n",
               disk, in_bytes, disk > 0 ? raw / disk : 0.0, raw);
        if (o.dataset)
            printf("  MAE against the dataset %.5f (uncompressed %.5f, +%.5f); before the "
                   "remap refit %.5f\n",
                   st.mae, st.mae_uncompressed, st.mae - st.mae_uncompressed, st.mae_before_remap);
        else
            printf("  MAE against the uncompressed material %.5f (before the remap refit "
                   "%.5f)\n",
                   st.mae, st.mae_before_remap);
        printf("  %.1f s (clustering %.1f s, fits and remap %.1f s, %d trial%s)\n",
               st.seconds_total, st.seconds_cluster, st.seconds_refine, st.trials,
               st.trials == 1 ? "" : "s");
    }
    return BTF_EXIT_OK;
}
