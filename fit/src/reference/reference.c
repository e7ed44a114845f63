/* CPU reference evaluator: the math of btf_reference.h, built on the model's
 * own evaluation functions (btf_model.h) and the interpolation tables
 * (btf_interp.h), so that fitter, evaluator and shader share one definition. */
#include "btf/btf_reference.h"
#include "btf/btf_model.h"
#include "core/internal.h"

#include <math.h>
#include <string.h>

static int material_usable(const btf_material *m) {
    return m && (m->params || m->codebook) && m->width > 0 && m->height > 0 && m->n_params > 0 &&
           m->n_views > 0 && m->n_lights > 0;
}

static int has_remap(const btf_material *m) {
    return m->model == BTF_MODEL_LAFORTUNE_POLY && m->poly_degree > 0 && m->poly && m->poly_range;
}

static float base_eval(const btf_material *m, const float *p, const float u[3]) {
    switch (m->model) {
    case BTF_MODEL_LAFORTUNE:
    case BTF_MODEL_LAFORTUNE_POLY:
        return btf_lafortune_eval(p, m->lobes, u[0], u[1], u[2]);
    case BTF_MODEL_PTM:
        return btf_ptm_eval(p, u[0], u[1], u[2]);
    case BTF_MODEL_HSH:
        return btf_hsh_eval(p, u[0], u[1], u[2]);
    }
    return 0.0f;
}

static float remap(const btf_material *m, int view, int light, int channel, float y) {
    size_t i = btf_material_image_index(m, view, light, channel);
    return btf_remap_eval(m->poly + i * (size_t)(m->poly_degree + 1), m->poly_degree,
                          m->poly_range[2 * i], m->poly_range[2 * i + 1], y);
}

static const float *texel_params(const btf_material *m, int view, int texel, int channel) {
    return btf_material_texel_params(m, view, (size_t)texel, channel);
}

/* Unit vector in float from any finite non-zero vector; 0 otherwise. */
static int normalise(const float in[3], float out[3]) {
    double x = in[0], y = in[1], z = in[2];
    double len = sqrt(x * x + y * y + z * z);
    if (!isfinite(len) || !(len > 0.0))
        return 0;
    out[0] = (float)(x / len);
    out[1] = (float)(y / len);
    out[2] = (float)(z / len);
    return 1;
}

/* Keeps only the corner of largest weight, at weight 1. */
static void keep_nearest(int index[3], float weight[3]) {
    int best = -1;
    for (int k = 0; k < 3; k++)
        if (index[k] >= 0 && weight[k] > 0.0f && (best < 0 || weight[k] > weight[best]))
            best = k;
    int bi = best >= 0 ? index[best] : -1;
    for (int k = 0; k < 3; k++) {
        index[k] = -1;
        weight[k] = 0.0f;
    }
    if (bi >= 0) {
        index[0] = bi;
        weight[0] = 1.0f;
    }
}

/* One view's M_j with a unit light above the horizon and corners already
 * reduced for NEAREST_LIGHT; arguments already checked. */
static float view_value(const btf_material *m, int view, int texel, int channel, const float l[3],
                        const int li[3], const float lw[3], unsigned flags) {
    float y = base_eval(m, texel_params(m, view, texel, channel), l);
    int remapped = has_remap(m) && !(flags & BTF_REFERENCE_NO_REMAP);
    float v = 0.0f;
    for (int k = 0; k < 3; k++) {
        if (li[k] < 0 || li[k] >= m->n_lights || !(lw[k] > 0.0f))
            continue;
        v += lw[k] * (remapped ? remap(m, view, li[k], channel, y) : y);
    }
    return v;
}

float btf_reference_eval_measured(const btf_material *material, int view, int light, int texel,
                                  int channel) {
    const btf_material *m = material;
    if (!material_usable(m) || view < 0 || view >= m->n_views || light < 0 ||
        light >= m->n_lights || channel < 0 || channel > 2 || texel < 0 ||
        (size_t)texel >= (size_t)m->width * (size_t)m->height ||
        !btf_material_view_loaded(m, view) || !m->light_dirs)
        return 0.0f;
    const btf_direction *d = &m->light_dirs[light];
    float u[3] = {d->x, d->y, d->z};
    float y = base_eval(m, texel_params(m, view, texel, channel), u);
    return has_remap(m) ? remap(m, view, light, channel, y) : y;
}

float btf_reference_eval_view(const btf_material *material, int view, int texel, int channel,
                              const float light_dir[3], const int light_index[3],
                              const float light_weight[3], unsigned flags) {
    const btf_material *m = material;
    float l[3];
    if (!material_usable(m) || view < 0 || view >= m->n_views || channel < 0 || channel > 2 ||
        texel < 0 || (size_t)texel >= (size_t)m->width * (size_t)m->height ||
        !btf_material_view_loaded(m, view) || !light_dir || !light_index || !light_weight ||
        !normalise(light_dir, l) || !(l[2] > 0.0f))
        return 0.0f;
    int li[3];
    float lw[3];
    memcpy(li, light_index, sizeof li);
    memcpy(lw, light_weight, sizeof lw);
    if (flags & BTF_REFERENCE_NEAREST_LIGHT)
        keep_nearest(li, lw);
    return view_value(m, view, texel, channel, l, li, lw, flags);
}

btf_result btf_reference_tables_create(const btf_material *material, int size,
                                       btf_interp_tables *out, btf_error *err) {
    if (out)
        memset(out, 0, sizeof(*out));
    if (!material || !out || !material->view_dirs || !material->light_dirs)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_reference_tables_create: material without directions");
    /* The samplings only borrow the material's direction arrays. */
    btf_sampling views = {
        .kind = material->sampling, .count = material->n_views, .dirs = material->view_dirs};
    btf_sampling lights = {
        .kind = material->sampling, .count = material->n_lights, .dirs = material->light_dirs};
    btf_interp_tables_create_info info = {
        .views = &views, .lights = &lights, .size = size, .allocator = &material->allocator};
    return btf_interp_tables_create(&info, out, err);
}

static int wrap(float coord, int size) {
    double f = floor((double)coord);
    double m = f - floor(f / size) * size;
    int i = (int)m;
    return i < 0 || i >= size ? 0 : i;
}

static int corners(const btf_interp_tables *t, int light, const float u[3], unsigned flags,
                   int index[3], float weight[3]) {
    if (flags & BTF_REFERENCE_EXACT)
        return btf_triangulation_query(light ? &t->light_tri : &t->view_tri, u[0], u[1], u[2],
                                       index, weight);
    if (flags & BTF_REFERENCE_WALK)
        return btf_interp_walk_lookup(light ? &t->light_walk : &t->view_walk, u[0], u[1], u[2],
                                      index, weight);
    return btf_interp_table_lookup(light ? &t->light : &t->view, u[0], u[1], u[2], index, weight);
}

btf_result btf_reference_eval(const btf_material *material, const btf_interp_tables *tables,
                              float x, float y, const float view_dir[3], const float light_dir[3],
                              unsigned flags, float rgb[3], btf_error *err) {
    if (!rgb)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_reference_eval: rgb is NULL");
    rgb[0] = rgb[1] = rgb[2] = 0.0f;
    const btf_material *m = material;
    if (!material_usable(m) || !tables)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_reference_eval: material or tables missing");
    int ready = (flags & BTF_REFERENCE_EXACT)
                    ? tables->view_tri.triangles && tables->light_tri.triangles
                : (flags & BTF_REFERENCE_WALK) ? tables->view_walk.start && tables->light_walk.start
                                               : tables->view.index && tables->light.index;
    if (tables->view.n_measured != m->n_views || tables->light.n_measured != m->n_lights || !ready)
        return btf__fail(err, BTF_ERROR_MISMATCH,
                         "btf_reference_eval: tables for %d views and %d lights, material has "
                         "%d and %d",
                         tables->view.n_measured, tables->light.n_measured, m->n_views,
                         m->n_lights);
    if (!isfinite(x) || !isfinite(y))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_reference_eval: texel coordinate (%g, %g) is not finite", (double)x,
                         (double)y);
    float v[3], l[3];
    if (!view_dir || !normalise(view_dir, v))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_reference_eval: view direction is zero or not finite");
    if (!light_dir || !normalise(light_dir, l))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_reference_eval: light direction is zero or not finite");
    if (!(v[2] > 0.0f) || !(l[2] > 0.0f))
        return BTF_OK; /* at or below the horizon: nothing */

    int vi[3], li[3];
    float vw[3], lw[3];
    corners(tables, 0, v, flags, vi, vw);
    corners(tables, 1, l, flags, li, lw);
    if (flags & BTF_REFERENCE_NEAREST_VIEW)
        keep_nearest(vi, vw);
    if (flags & BTF_REFERENCE_NEAREST_LIGHT)
        keep_nearest(li, lw);
    for (int j = 0; j < 3; j++)
        if (vi[j] >= 0 && vw[j] > 0.0f && !btf_material_view_loaded(m, vi[j]))
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "btf_reference_eval: view %d is needed but not loaded", vi[j]);
    int texel = wrap(y, m->height) * m->width + wrap(x, m->width);
    for (int j = 0; j < 3; j++) {
        if (vi[j] < 0 || !(vw[j] > 0.0f))
            continue;
        for (int c = 0; c < 3; c++)
            rgb[c] += vw[j] * view_value(m, vi[j], texel, c, l, li, lw, flags);
    }
    return BTF_OK;
}
