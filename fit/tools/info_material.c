/* `btf info MATERIAL.exr`: what a material file holds and what it costs on
 * disk, as text or as one JSON object. */
#include "btf/btf_compress.h"
#include "cli.h"

#include "btf/btf_material.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

/* "0-3,5,9-12" */
static void print_view_list(FILE *out, const int *views, int count) {
    if (count == 0) {
        fputs("none", out);
        return;
    }
    for (int i = 0; i < count;) {
        int j = i;
        while (j + 1 < count && views[j + 1] == views[j] + 1)
            j++;
        if (i > 0)
            fputc(',', out);
        if (j > i)
            fprintf(out, "%d-%d", views[i], views[j]);
        else
            fprintf(out, "%d", views[i]);
        i = j + 1;
    }
}

static void print_bytes(FILE *out, double bytes) {
    if (bytes >= 1e9)
        fprintf(out, "%.2f GB", bytes / 1e9);
    else if (bytes >= 1e6)
        fprintf(out, "%.2f MB", bytes / 1e6);
    else if (bytes >= 1e3)
        fprintf(out, "%.1f kB", bytes / 1e3);
    else
        fprintf(out, "%.0f B", bytes);
}

int btf_info_material(const char *path, bool json) {
    btf_error err = {0};
    int *views = NULL, n_present = 0;
    btf_result r = btf_material_file_views(path, NULL, &views, &n_present, &err);
    if (r != BTF_OK)
        return btf_cli_runtime_error("info", r, &err);
    /* Tables only: the parameters are not needed to describe the file. */
    static const int no_views[1] = {0};
    btf_material m;
    btf_material_read_info ri = {.path = path, .views = no_views, .n_views = 0};
    r = btf_material_read(&ri, &m, &err);
    if (r != BTF_OK) {
        free(views);
        return btf_cli_runtime_error("info", r, &err);
    }
    struct stat st;
    if (stat(path, &st) != 0) {
        free(views);
        btf_material_free(&m);
        snprintf(err.message, sizeof err.message, "%s: cannot stat the file", path);
        return btf_cli_runtime_error("info", BTF_ERROR_IO, &err);
    }
    double file_bytes = (double)st.st_size;
    /* The measured images the file replaces: 8-bit RGB per (view, light). */
    double raw_bytes = (double)n_present * m.n_lights * (double)m.width * m.height * 3.0;
    double ratio = file_bytes > 0 ? raw_bytes / file_bytes : 0.0;
    const char *precision = m.precision == BTF_PRECISION_HALF ? "half" : "float";
    bool remap = m.poly_degree > 0;

    if (json) {
        printf("{\"path\": ");
        btf_cli_json_string(stdout, path);
        printf(", \"format_version\": %d, \"model\": \"%s\", \"lobes\": %d, \"n_params\": %d",
               m.format_version, btf_model_name(m.model), m.lobes, m.n_params);
        printf(", \"lobe_shape\": \"%s\", \"diffuse\": %g", btf_lobe_shape_name(m.lobe_shape),
               m.diffuse);
        printf(", \"sampling\": \"%s\", \"n_views\": %d, \"views_present\": [",
               btf_sampling_kind_name(m.sampling), m.n_views);
        for (int i = 0; i < n_present; i++)
            printf(i ? ", %d" : "%d", views[i]);
        printf("], \"n_lights\": %d, \"width\": %d, \"height\": %d, \"precision\": \"%s\"",
               m.n_lights, m.width, m.height, precision);
        printf(", \"poly_degree\": %d, \"mapping\": \"%s\", \"settings\": ", m.poly_degree,
               btf_mapping_name(m.mapping));
        btf_cli_json_string(stdout, m.settings);
        printf(", \"bytes\": %.0f, \"raw_bytes\": %.0f, \"compression_ratio\": %.3f", file_bytes,
               raw_bytes, ratio);
        if (btf_material_is_compressed(&m))
            printf(", \"codebook_size\": %d, \"index_bits\": %d, \"index_views\": %d"
                   ", \"index_maps\": %d, \"payload_bytes\": %.0f",
                   m.codebook_size, m.index_bits, m.index_views, btf_material_index_map_count(&m),
                   btf_material_payload_bytes(&m));
        printf("}\n");
    } else {
        printf("material     %s (format version %d)\n", path, m.format_version);
        printf("model        %s", btf_model_name(m.model));
        if (m.lobes > 0)
            printf(", %d lobe%s", m.lobes, m.lobes == 1 ? "" : "s");
        printf(", %d parameters per texel and channel", m.n_params);
        if (m.lobe_shape == BTF_LOBE_SHAPE_SHARED && m.diffuse > 0.0)
            printf(" (shared lobe shape, the last lobe the diffuse term max(z, 0)^%g: %d stored "
                   "per texel)",
                   m.diffuse, 7 * (m.lobes - 1) + 3);
        else if (m.lobe_shape == BTF_LOBE_SHAPE_SHARED)
            printf(" (shared lobe shape: %d stored per texel)", 7 * m.lobes);
        printf("\n");
        printf("sampling     %s\n", btf_sampling_kind_name(m.sampling));
        printf("views        %d of %d present: ", n_present, m.n_views);
        print_view_list(stdout, views, n_present);
        printf("\nlights       %d\n", m.n_lights);
        printf("size         %d x %d texels\n", m.width, m.height);
        printf("precision    %s\n", precision);
        if (remap)
            printf("remap        polynomial of degree %d, %s mapping\n", m.poly_degree,
                   btf_mapping_name(m.mapping));
        else
            printf("remap        none (poly degree 0, mapping %s)\n", btf_mapping_name(m.mapping));
        printf("settings     %s\n", m.settings[0] ? m.settings : "(none)");
        if (btf_material_is_compressed(&m)) {
            int maps = btf_material_index_map_count(&m);
            printf("codebook     %d entries a view, %d-bit indices, %d view%s an index map (%d "
                   "map%s)\n",
                   m.codebook_size, m.index_bits, m.index_views, m.index_views == 1 ? "" : "s",
                   maps, maps == 1 ? "" : "s");
            printf("payload      ");
            print_bytes(stdout, btf_material_payload_bytes(&m));
            printf(" (indices at %d bits, codebooks at %s precision, remap in float)\n",
                   m.index_bits, precision);
        }
        printf("on disk      ");
        print_bytes(stdout, file_bytes);
        printf(" (%.0f bytes)\n", file_bytes);
        printf("compression  1:%.2f against raw 8-bit RGB images (", ratio);
        print_bytes(stdout, raw_bytes);
        printf(" for %d views x %d lights)\n", n_present, m.n_lights);
    }
    free(views);
    btf_material_free(&m);
    return BTF_EXIT_OK;
}
