/* `btf merge`: joins material shards (`btf fit --views LIST`) into the file a
 * single run over all their views writes. Each view's parameters and remap
 * tables are taken as stored and written again by btf_material_write, so the
 * result is byte for byte the single run's file. Shards that disagree on
 * anything but their views, or that hold the same view, are refused. */
#include "cli.h"

#include "btf/btf_material.h"

#include <stdlib.h>
#include <string.h>

static const char *const usage =
    "usage: btf merge SHARD.exr... -o MATERIAL.exr\n"
    "\n"
    "Joins material shards written by `btf fit --views LIST` into one material\n"
    "file, the same bytes a single `btf fit` over all their views writes. The\n"
    "shards must come from the same dataset with the same settings and hold\n"
    "disjoint views. Views that no shard holds stay absent (the result is then\n"
    "itself a shard, and the command says which views are missing).\n"
    "\n"
    "options:\n"
    "  -o, --out FILE   material file to write (atomically)\n"
    "  --json           print the summary as one JSON object\n"
    "  -q, --quiet      print nothing but errors (no summary; --json still prints)\n"
    "\n"
    "example:\n"
    "  btf fit wool -o part0.exr --views 0-40\n"
    "  btf fit wool -o part1.exr --views 41-80\n"
    "  btf merge part0.exr part1.exr -o wool.exr\n";

/* What two shards must share; NULL when they agree, else what differs. */
static const char *shard_mismatch(const btf_material *a, const btf_material *b, char *buf,
                                  size_t cap) {
    if (a->model != b->model) {
        snprintf(buf, cap, "model %s vs %s", btf_model_name(b->model), btf_model_name(a->model));
        return buf;
    }
    if (a->lobes != b->lobes || a->n_params != b->n_params) {
        snprintf(buf, cap, "%d lobes vs %d", b->lobes, a->lobes);
        return buf;
    }
    if (a->width != b->width || a->height != b->height) {
        snprintf(buf, cap, "size %d x %d vs %d x %d", b->width, b->height, a->width, a->height);
        return buf;
    }
    if (a->n_views != b->n_views || a->n_lights != b->n_lights) {
        snprintf(buf, cap, "%d views x %d lights vs %d x %d", b->n_views, b->n_lights, a->n_views,
                 a->n_lights);
        return buf;
    }
    if (a->sampling != b->sampling ||
        memcmp(a->view_dirs, b->view_dirs, sizeof(btf_direction) * (size_t)a->n_views) != 0 ||
        memcmp(a->light_dirs, b->light_dirs, sizeof(btf_direction) * (size_t)a->n_lights) != 0) {
        snprintf(buf, cap, "view or light directions (sampling)");
        return buf;
    }
    if (a->poly_degree != b->poly_degree || a->mapping != b->mapping) {
        snprintf(buf, cap, "remap degree %d (%s) vs %d (%s)", b->poly_degree,
                 btf_mapping_name(b->mapping), a->poly_degree, btf_mapping_name(a->mapping));
        return buf;
    }
    if (a->precision != b->precision) {
        snprintf(buf, cap, "parameter precision");
        return buf;
    }
    if (a->diffuse != b->diffuse) {
        snprintf(buf, cap, "diffuse term exponent %g vs %g (0: none)", b->diffuse, a->diffuse);
        return buf;
    }
    if (strcmp(a->settings, b->settings) != 0) {
        snprintf(buf, cap, "fit settings '%s' vs '%s'", b->settings, a->settings);
        return buf;
    }
    return NULL;
}

typedef struct merge_opts {
    const char *out;
    bool quiet, json;
    const char **shards; /* argc slots, n_shards used */
    int n_shards;
} merge_opts;

/* Returns BTF_EXIT_OK to go on, -1 after --help, or an exit code. */
static int parse_args(int argc, char **argv, merge_opts *o) {
    const char *cmd = argv[0];
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        int flag = btf_cli_common_flag(a, usage, &o->quiet, &o->json), rc = BTF_EXIT_OK;
        if (flag != 0) {
            if (flag < 0)
                return -1;
        } else if (!strcmp(a, "-o") && i + 1 < argc) {
            o->out = argv[++i];
        } else if (btf_cli_string_option(argc, argv, &i, "--out", &o->out, &rc)) {
            if (rc != BTF_EXIT_OK)
                return rc;
        } else if (a[0] == '-' && a[1] != '\0') {
            return btf_cli_usage_error(cmd, "unknown option '%s'", a);
        } else {
            o->shards[o->n_shards++] = a;
        }
    }
    if (o->n_shards == 0 || !o->out)
        return btf_cli_usage_error(cmd,
                                   o->n_shards == 0 ? "no SHARD given" : "missing -o MATERIAL.exr");
    return BTF_EXIT_OK;
}

/* Reads every shard into mats (*loaded of them read) and checks that each
 * belongs with the first. */
static int load_shards(const char *cmd, const merge_opts *o, btf_material *mats, int *loaded) {
    btf_error err = {0};
    for (int s = 0; s < o->n_shards; s++) {
        btf_material_read_info ri = {.path = o->shards[s]};
        btf_result r = btf_material_read(&ri, &mats[s], &err);
        if (r != BTF_OK)
            return btf_cli_runtime_error(cmd, r, &err);
        (*loaded)++;
        char why[1400];
        const char *bad = s > 0 ? shard_mismatch(&mats[0], &mats[s], why, sizeof why) : NULL;
        if (bad) {
            fprintf(stderr, "btf merge: %s does not belong with %s: %s\n", o->shards[s],
                    o->shards[0], bad);
            return BTF_EXIT_RUNTIME;
        }
    }
    return BTF_EXIT_OK;
}

/* owner[v]: the shard holding view v, or -1; params[v] its parameters.
 * false (reported) when two shards hold the same view. */
static bool assign_views(const merge_opts *o, const btf_material *mats, int *owner,
                         float **params) {
    const int n_views = mats[0].n_views;
    for (int v = 0; v < n_views; v++)
        owner[v] = -1;
    for (int s = 0; s < o->n_shards; s++)
        for (int v = 0; v < n_views; v++) {
            if (!mats[s].params[v])
                continue;
            if (owner[v] >= 0) {
                fprintf(stderr,
                        "btf merge: view %d is in both %s and %s: shards must not overlap\n", v,
                        o->shards[owner[v]], o->shards[s]);
                return false;
            }
            owner[v] = s;
            params[v] = mats[s].params[v];
        }
    return true;
}

/* The remap tables of every present view, gathered from its shard into
 * *poly and *range (left NULL without a remap). false when out of memory. */
static bool gather_remap(const btf_material *mats, const int *owner, float **poly, float **range) {
    const btf_material *m0 = &mats[0];
    if (m0->poly_degree <= 0)
        return true;
    size_t per_poly = (size_t)m0->n_lights * 3 * (size_t)(m0->poly_degree + 1);
    size_t per_range = (size_t)m0->n_lights * 3 * 2;
    *poly = calloc(per_poly * (size_t)m0->n_views, sizeof(float));
    *range = calloc(per_range * (size_t)m0->n_views, sizeof(float));
    if (!*poly || !*range)
        return false;
    for (int v = 0; v < m0->n_views; v++) {
        if (owner[v] < 0)
            continue;
        const btf_material *ms = &mats[owner[v]];
        memcpy(*poly + (size_t)v * per_poly, ms->poly + (size_t)v * per_poly,
               per_poly * sizeof(float));
        memcpy(*range + (size_t)v * per_range, ms->poly_range + (size_t)v * per_range,
               per_range * sizeof(float));
    }
    return true;
}

static void print_summary(const merge_opts *o, const int *owner, int n_views) {
    int present = 0;
    for (int v = 0; v < n_views; v++)
        present += owner[v] >= 0;
    if (o->json) {
        printf("{\"material\":");
        btf_cli_json_string(stdout, o->out);
        printf(",\"views_present\":%d,\"views\":%d,\"shards\":%d,\"missing_views\":[", present,
               n_views, o->n_shards);
        for (int v = 0, first = 1; v < n_views; v++)
            if (owner[v] < 0) {
                printf("%s%d", first ? "" : ",", v);
                first = 0;
            }
        printf("]}\n");
    } else if (!o->quiet) {
        printf("wrote %s: %d of %d views from %d %s\n", o->out, present, n_views, o->n_shards,
               o->n_shards == 1 ? "shard" : "shards");
        if (present < n_views) {
            printf("missing views:");
            for (int v = 0; v < n_views; v++)
                if (owner[v] < 0)
                    printf(" %d", v);
            printf("\n");
        }
    }
}

int btf_cmd_merge(int argc, char **argv) {
    const char *cmd = argv[0];
    merge_opts o = {.shards = calloc((size_t)argc, sizeof *o.shards)};
    if (!o.shards) {
        fprintf(stderr, "btf merge: out of memory\n");
        return BTF_EXIT_RUNTIME;
    }
    int rc = parse_args(argc, argv, &o);
    if (rc != BTF_EXIT_OK) {
        free(o.shards);
        return rc < 0 ? BTF_EXIT_OK : rc;
    }

    rc = BTF_EXIT_RUNTIME;
    btf_error err = {0};
    btf_material *mats = calloc((size_t)o.n_shards, sizeof *mats);
    int *owner = NULL;
    float **params = NULL, *poly = NULL, *range = NULL;
    int loaded = 0;
    if (!mats) {
        fprintf(stderr, "btf merge: out of memory\n");
        goto done;
    }
    rc = load_shards(cmd, &o, mats, &loaded);
    if (rc != BTF_EXIT_OK)
        goto done;
    rc = BTF_EXIT_RUNTIME;
    const btf_material *m0 = &mats[0];
    owner = malloc(sizeof(int) * (size_t)m0->n_views);
    params = calloc((size_t)m0->n_views, sizeof *params);
    if (!owner || !params) {
        fprintf(stderr, "btf merge: out of memory\n");
        goto done;
    }
    if (!assign_views(&o, mats, owner, params))
        goto done;
    if (!gather_remap(mats, owner, &poly, &range)) {
        fprintf(stderr, "btf merge: out of memory\n");
        goto done;
    }
    btf_material merged = *m0;
    merged.params = params;
    if (m0->poly_degree > 0) {
        merged.poly = poly;
        merged.poly_range = range;
    }
    btf_result r = btf_material_write(o.out, &merged, &err);
    if (r != BTF_OK) {
        rc = btf_cli_runtime_error(cmd, r, &err);
        goto done;
    }
    print_summary(&o, owner, m0->n_views);
    rc = BTF_EXIT_OK;
done:
    for (int s = 0; s < loaded; s++)
        btf_material_free(&mats[s]);
    free(mats);
    free(owner);
    free(params);
    free(poly);
    free(range);
    free(o.shards);
    return rc;
}
