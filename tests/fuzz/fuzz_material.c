/* The material file reader (multi-part OpenEXR) on arbitrary bytes. */
#include "btf_fuzz.h"

#include "btf/btf_material.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

static void check_material(const btf_material *m, int expect_views_loaded) {
    if (m->width <= 0 || m->height <= 0 || m->n_views <= 0 || m->n_lights <= 0)
        btf_fuzz_fail("material", "accepted a non-positive size or count");
    if (m->n_params != btf_model_param_count(m->model, m->lobes))
        btf_fuzz_fail("material", "n_params disagrees with the model");
    if (!m->view_dirs || !m->light_dirs || !m->params)
        btf_fuzz_fail("material", "success without tables");
    for (int i = 0; i < m->n_views; i++)
        if (!isfinite(m->view_dirs[i].x) || !isfinite(m->view_dirs[i].z))
            btf_fuzz_fail("material", "non-finite view direction");
    int loaded = 0;
    size_t texels = (size_t)m->width * m->height;
    size_t n = texels * 3 * (size_t)m->n_params;
    if (btf_material_is_compressed(m)) {
        /* version 3: a codebook per view, indices below the codebook size */
        if (m->codebook_size > 65536 || (m->index_bits != 8 && m->index_bits != 16) ||
            (m->index_bits == 8 && m->codebook_size > 256) || m->index_views < 1 ||
            m->index_views > m->n_views || !m->codebook || !m->indices)
            btf_fuzz_fail("material", "accepted a bad codebook header");
        n = (size_t)m->codebook_size * 3 * (size_t)m->n_params;
        for (int g = 0; expect_views_loaded != 0 && g < btf_material_index_map_count(m); g++) {
            if (!m->indices[g])
                btf_fuzz_fail("material", "an index map is missing");
            for (size_t t = 0; t < texels; t++)
                if (m->indices[g][t] >= m->codebook_size)
                    btf_fuzz_fail("material", "an index beyond the codebook accepted");
        }
    }
    for (int v = 0; v < m->n_views; v++) {
        const float *p = btf_material_is_compressed(m) ? m->codebook[v] : m->params[v];
        if (!p)
            continue;
        loaded++;
        for (size_t i = 0; i < n; i++)
            if (!isfinite(p[i]))
                btf_fuzz_fail("material", "non-finite parameter accepted");
    }
    if (expect_views_loaded >= 0 && loaded != expect_views_loaded)
        btf_fuzz_fail("material", "loaded a different number of views than listed");
    if (m->poly_degree > 0) {
        if (!m->poly || !m->poly_range)
            btf_fuzz_fail("material", "remap model without coefficients");
        size_t np = (size_t)m->n_views * m->n_lights * 3;
        for (size_t i = 0; i < np * (size_t)(m->poly_degree + 1); i++)
            if (!isfinite(m->poly[i]))
                btf_fuzz_fail("material", "non-finite remap coefficient accepted");
        for (size_t i = 0; i < np * 2; i++)
            if (!isfinite(m->poly_range[i]))
                btf_fuzz_fail("material", "non-finite remap range accepted");
    }
}

int btf_fuzz_material(const uint8_t *data, size_t size) {
    char path[512];
    if (!btf_fuzz_write_temp("material", ".exr", data, size, path, sizeof path))
        return 0;
    btf_error err;

    /* The view listing first: what it reports is what a full read must load. */
    int *views = NULL, count = 0;
    err.message[0] = '\0';
    btf_result rv = btf_material_file_views(path, NULL, &views, &count, &err);
    if (rv != BTF_OK && !err.message[0])
        btf_fuzz_fail("material", "view listing error without a message");
    if (rv == BTF_OK)
        for (int i = 1; i < count; i++)
            if (views[i] <= views[i - 1])
                btf_fuzz_fail("material", "view listing not ascending");

    btf_material m;
    btf_material_read_info info = {.path = path};
    err.message[0] = '\0';
    btf_result r = btf_material_read(&info, &m, &err);
    if (r == BTF_OK) {
        check_material(&m, rv == BTF_OK ? count : -1);
        btf_material_free(&m);
    } else if (!err.message[0]) {
        btf_fuzz_fail("material", "read error without a message");
    }

    /* Tables only, then the first listed view alone: the partial paths. */
    if (rv == BTF_OK && count > 0) {
        int none[1] = {0};
        btf_material_read_info ti = {.path = path, .views = none, .n_views = 0};
        if (btf_material_read(&ti, &m, &err) == BTF_OK) {
            check_material(&m, 0);
            btf_material_free(&m);
        }
        btf_material_read_info vi = {.path = path, .views = views, .n_views = 1};
        if (btf_material_read(&vi, &m, &err) == BTF_OK) {
            check_material(&m, 1);
            btf_material_free(&m);
        }
    }
    free(views);
    remove(path);
    return 0;
}
