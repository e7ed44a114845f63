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
    if (strcmp(a->settings, b->settings) != 0) {
        snprintf(buf, cap, "fit settings '%s' vs '%s'", b->settings, a->settings);
        return buf;
    }
    return NULL;
}

int btf_cmd_merge(int argc, char **argv) {
    const char *cmd = argv[0];
    const char *out = NULL;
    bool quiet = false, json = false;
    const char **shards = calloc((size_t)argc, sizeof *shards);
    int n_shards = 0;
    if (!shards) {
        fprintf(stderr, "btf merge: out of memory\n");
        return BTF_EXIT_RUNTIME;
    }
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = NULL;
        bool missing = false;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            fputs(usage, stdout);
            free(shards);
            return BTF_EXIT_OK;
        } else if (!strcmp(a, "--quiet") || !strcmp(a, "-q")) {
            quiet = true;
        } else if (!strcmp(a, "--json")) {
            json = true;
        } else if (!strcmp(a, "-o") && i + 1 < argc) {
            out = argv[++i];
        } else if (btf_cli_option(argc, argv, &i, "--out", &v, &missing)) {
            if (missing) {
                free(shards);
                return BTF_EXIT_USAGE;
            }
            out = v;
        } else if (a[0] == '-' && a[1] != '\0') {
            free(shards);
            return btf_cli_usage_error(cmd, "unknown option '%s'", a);
        } else {
            shards[n_shards++] = a;
        }
    }
    if (n_shards == 0 || !out) {
        free(shards);
        return btf_cli_usage_error(cmd,
                                   n_shards == 0 ? "no SHARD given" : "missing -o MATERIAL.exr");
    }

    int rc = BTF_EXIT_RUNTIME;
    btf_error err = {0};
    btf_result r = BTF_OK;
    btf_material *mats = calloc((size_t)n_shards, sizeof *mats);
    int *owner = NULL;
    float **params = NULL, *poly = NULL, *range = NULL;
    int loaded = 0;
    if (!mats) {
        fprintf(stderr, "btf merge: out of memory\n");
        goto done;
    }
    for (int s = 0; s < n_shards; s++) {
        btf_material_read_info ri = {.path = shards[s]};
        r = btf_material_read(&ri, &mats[s], &err);
        if (r != BTF_OK) {
            rc = btf_cli_runtime_error(cmd, r, &err);
            goto done;
        }
        loaded++;
        char why[1400];
        const char *bad = s > 0 ? shard_mismatch(&mats[0], &mats[s], why, sizeof why) : NULL;
        if (bad) {
            fprintf(stderr, "btf merge: %s does not belong with %s: %s\n", shards[s], shards[0],
                    bad);
            goto done;
        }
    }
    const btf_material *m0 = &mats[0];
    owner = malloc(sizeof(int) * (size_t)m0->n_views);
    params = calloc((size_t)m0->n_views, sizeof *params);
    if (!owner || !params) {
        fprintf(stderr, "btf merge: out of memory\n");
        goto done;
    }
    for (int v = 0; v < m0->n_views; v++)
        owner[v] = -1;
    for (int s = 0; s < n_shards; s++)
        for (int v = 0; v < m0->n_views; v++) {
            if (!mats[s].params[v])
                continue;
            if (owner[v] >= 0) {
                fprintf(stderr,
                        "btf merge: view %d is in both %s and %s: shards must not overlap\n", v,
                        shards[owner[v]], shards[s]);
                goto done;
            }
            owner[v] = s;
            params[v] = mats[s].params[v];
        }
    size_t per_poly = 0, per_range = 0;
    if (m0->poly_degree > 0) {
        per_poly = (size_t)m0->n_lights * 3 * (size_t)(m0->poly_degree + 1);
        per_range = (size_t)m0->n_lights * 3 * 2;
        poly = calloc(per_poly * (size_t)m0->n_views, sizeof(float));
        range = calloc(per_range * (size_t)m0->n_views, sizeof(float));
        if (!poly || !range) {
            fprintf(stderr, "btf merge: out of memory\n");
            goto done;
        }
        for (int v = 0; v < m0->n_views; v++) {
            if (owner[v] < 0)
                continue;
            const btf_material *ms = &mats[owner[v]];
            memcpy(poly + (size_t)v * per_poly, ms->poly + (size_t)v * per_poly,
                   per_poly * sizeof(float));
            memcpy(range + (size_t)v * per_range, ms->poly_range + (size_t)v * per_range,
                   per_range * sizeof(float));
        }
    }
    btf_material merged = *m0;
    merged.params = params;
    if (m0->poly_degree > 0) {
        merged.poly = poly;
        merged.poly_range = range;
    }
    r = btf_material_write(out, &merged, &err);
    if (r != BTF_OK) {
        rc = btf_cli_runtime_error(cmd, r, &err);
        goto done;
    }
    if (json) {
        int present = 0;
        for (int v = 0; v < m0->n_views; v++)
            present += owner[v] >= 0;
        printf("{\"material\":");
        btf_cli_json_string(stdout, out);
        printf(",\"views_present\":%d,\"views\":%d,\"shards\":%d,\"missing_views\":[", present,
               m0->n_views, n_shards);
        for (int v = 0, first = 1; v < m0->n_views; v++)
            if (owner[v] < 0) {
                printf("%s%d", first ? "" : ",", v);
                first = 0;
            }
        printf("]}\n");
    } else if (!quiet) {
        int present = 0;
        for (int v = 0; v < m0->n_views; v++)
            present += owner[v] >= 0;
        printf("wrote %s: %d of %d views from %d %s\n", out, present, m0->n_views, n_shards,
               n_shards == 1 ? "shard" : "shards");
        if (present < m0->n_views) {
            printf("missing views:");
            for (int v = 0; v < m0->n_views; v++)
                if (owner[v] < 0)
                    printf(" %d", v);
            printf("\n");
        }
    }
    rc = BTF_EXIT_OK;
done:
    for (int s = 0; s < loaded; s++)
        btf_material_free(&mats[s]);
    free(mats);
    free(owner);
    free(params);
    free(poly);
    free(range);
    free(shards);
    return rc;
}
