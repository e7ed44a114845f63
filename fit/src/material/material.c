/* A fitted material in memory: names of models and mappings, parameter
 * counts, creation, per-view parameter maps and release. The file format
 * lives in material_file.c. */
#include "btf/btf_material.h"
#include "core/internal.h"
#include "material/material_internal.h"

#include <math.h>
#include <string.h>

static const char *const model_names[] = {"laf", "laf-poly", "ptm", "hsh"};
static const char *const mapping_names[] = {"histogram", "mean"};

const char *btf_model_name(btf_model_kind model) {
    if ((int)model < 0 || (size_t)model >= sizeof model_names / sizeof model_names[0])
        return "unknown";
    return model_names[model];
}

int btf_model_parse(const char *name, btf_model_kind *out) {
    if (!name)
        return 0;
    for (size_t i = 0; i < sizeof model_names / sizeof model_names[0]; i++) {
        if (!strcmp(name, model_names[i])) {
            if (out)
                *out = (btf_model_kind)i;
            return 1;
        }
    }
    return 0;
}

const char *btf_mapping_name(btf_mapping_kind mapping) {
    if ((int)mapping < 0 || (size_t)mapping >= sizeof mapping_names / sizeof mapping_names[0])
        return "unknown";
    return mapping_names[mapping];
}

int btf_mapping_parse(const char *name, btf_mapping_kind *out) {
    if (!name)
        return 0;
    for (size_t i = 0; i < sizeof mapping_names / sizeof mapping_names[0]; i++) {
        if (!strcmp(name, mapping_names[i])) {
            if (out)
                *out = (btf_mapping_kind)i;
            return 1;
        }
    }
    return 0;
}

static const char *const lobe_shape_names[] = {"per-channel", "shared"};

const char *btf_lobe_shape_name(btf_lobe_shape shape) {
    if ((int)shape < 0 || (size_t)shape >= sizeof lobe_shape_names / sizeof lobe_shape_names[0])
        return "unknown";
    return lobe_shape_names[shape];
}

int btf_lobe_shape_parse(const char *name, btf_lobe_shape *out) {
    if (!name)
        return 0;
    for (size_t i = 0; i < sizeof lobe_shape_names / sizeof lobe_shape_names[0]; i++) {
        if (!strcmp(name, lobe_shape_names[i])) {
            if (out)
                *out = (btf_lobe_shape)i;
            return 1;
        }
    }
    return 0;
}

int btf_model_param_count(btf_model_kind model, int lobes) {
    switch (model) {
    case BTF_MODEL_LAFORTUNE:
    case BTF_MODEL_LAFORTUNE_POLY:
        if (lobes < 1 || lobes > BTF_MAX_LOBES)
            return 0;
        return BTF_LAFORTUNE_PARAMS * lobes;
    case BTF_MODEL_PTM:
        return 6;
    case BTF_MODEL_HSH:
        return 9;
    }
    return 0;
}

static bool direction_finite(const btf_direction *d) {
    return isfinite(d->theta_deg) && isfinite(d->phi_deg) && isfinite(d->x) && isfinite(d->y) &&
           isfinite(d->z);
}

/* The diffuse term of btf_material_validate: 0 (none), or an exponent in
 * (0, BTF_MATERIAL_DIFFUSE_MAX] on a shared-shape Lafortune material whose
 * last lobe is the term. */
static btf_result validate_diffuse(const btf_material *m, bool laf, const char *what,
                                   btf_error *err) {
    if (m->diffuse == 0.0)
        return BTF_OK;
    if (!(m->diffuse > 0.0 && m->diffuse <= BTF_MATERIAL_DIFFUSE_MAX))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: diffuse exponent %g, expected 0 (none) or (0, %g]", what, m->diffuse,
                         BTF_MATERIAL_DIFFUSE_MAX);
    if (!laf || m->lobe_shape != BTF_LOBE_SHAPE_SHARED || m->lobes < 2)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: a diffuse term (exponent %g) needs a Lafortune model of the "
                         "shared lobe shape with at least 2 lobes (the last is the term), "
                         "not model %s, %s lobes, %d lobes",
                         what, m->diffuse, btf_model_name(m->model),
                         btf_lobe_shape_name(m->lobe_shape), m->lobes);
    return BTF_OK;
}

btf_result btf_material_validate(const btf_material *m, btf_material_scope scope, const char *what,
                                 btf_error *err) {
    if (!what)
        what = "material";
    if (!m)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: no material", what);
    if ((int)scope < 0 || scope > BTF_MATERIAL_TABLES)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: unknown validation scope %d", what,
                         (int)scope);
    if ((int)m->model < 0 || m->model > BTF_MODEL_HSH)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: unknown model %d", what,
                         (int)m->model);
    bool laf = m->model == BTF_MODEL_LAFORTUNE || m->model == BTF_MODEL_LAFORTUNE_POLY;
    if (laf && (m->lobes < 1 || m->lobes > BTF_MAX_LOBES))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: %d lobes, expected 1 to %d", what,
                         m->lobes, BTF_MAX_LOBES);
    if (!laf && m->lobes != 0)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: model %s has no lobes, found %d",
                         what, btf_model_name(m->model), m->lobes);
    if (m->n_params != btf_model_param_count(m->model, m->lobes))
        return btf__fail(err, BTF_ERROR_MISMATCH,
                         "%s: %d lobes with %d parameters per texel and channel, model %s has %d",
                         what, m->lobes, m->n_params, btf_model_name(m->model),
                         btf_model_param_count(m->model, m->lobes));
    if (m->width < 1 || m->height < 1 || m->width > BTF_MAX_SIDE || m->height > BTF_MAX_SIDE)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: size %d x %d, expected 1 to %d",
                         what, m->width, m->height, BTF_MAX_SIDE);
    if (m->n_views < 1 || m->n_views > BTF_MAX_DIRECTIONS || m->n_lights < 1 ||
        m->n_lights > BTF_MAX_DIRECTIONS)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: %d views and %d lights, expected 1 to %d of each", what, m->n_views,
                         m->n_lights, BTF_MAX_DIRECTIONS);
    if ((int)m->sampling < 0 || m->sampling > BTF_SAMPLING_UBO2014)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: unknown sampling %d", what,
                         (int)m->sampling);
    if (m->poly_degree < 0 || m->poly_degree > BTF_REMAP_MAX_DEGREE)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: polynomial degree %d, expected 0 to %d", what, m->poly_degree,
                         BTF_REMAP_MAX_DEGREE);
    /* The remap belongs to the paper's model only; a degree on another model
     * would be stored but ignored by every evaluator, which hides a mistake. */
    if (m->poly_degree > 0 && m->model != BTF_MODEL_LAFORTUNE_POLY)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: model %s has no polynomial remap, polynomial degree must be 0 "
                         "(got %d)",
                         what, btf_model_name(m->model), m->poly_degree);
    if ((int)m->mapping < 0 || m->mapping > BTF_MAPPING_MEAN)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: unknown mapping %d", what,
                         (int)m->mapping);
    if ((int)m->lobe_shape < 0 || m->lobe_shape > BTF_LOBE_SHAPE_SHARED)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: unknown lobe shape %d", what,
                         (int)m->lobe_shape);
    if (!laf && m->lobe_shape != BTF_LOBE_SHAPE_PER_CHANNEL)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: model %s has no lobes, its lobe shape must be per-channel", what,
                         btf_model_name(m->model));
    btf_result r = validate_diffuse(m, laf, what, err);
    if (r != BTF_OK)
        return r;
    if ((int)m->precision < 0 || m->precision > BTF_PRECISION_HALF)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: unknown precision %d", what,
                         (int)m->precision);
    if (!memchr(m->settings, '\0', sizeof m->settings))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: fit settings string is not NUL-terminated", what);
    if (m->codebook_size != 0) {
        if (m->codebook_size < 1 || m->codebook_size > 65536)
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "%s: codebook size %d, expected 1 to 65536", what, m->codebook_size);
        if (m->index_bits != 8 && m->index_bits != 16)
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "%s: index width %d bits, expected 8 or 16", what, m->index_bits);
        if (m->index_bits == 8 && m->codebook_size > 256)
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "%s: %d codebook entries do not fit 8-bit indices", what,
                             m->codebook_size);
        if (m->index_views < 1 || m->index_views > m->n_views)
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "%s: index_views %d (views an index map), expected 1 to %d", what,
                             m->index_views, m->n_views);
    }
    if (scope == BTF_MATERIAL_SHAPE)
        return BTF_OK;
    if (m->codebook_size != 0) {
        if (!m->codebook || !m->indices)
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "%s: codebook or index map tables are missing", what);
        size_t texels = (size_t)m->width * (size_t)m->height;
        for (int g = 0; g < btf_material_index_map_count(m); g++) {
            if (!m->indices[g])
                return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: index map %d is not loaded",
                                 what, g);
            for (size_t t = 0; t < texels; t++)
                if (m->indices[g][t] >= m->codebook_size)
                    return btf__fail(err, BTF_ERROR_BAD_VALUE,
                                     "%s: index map %d: texel %zu holds entry %u (x %zu, y %zu), "
                                     "the codebook has %d",
                                     what, g, t, (unsigned)m->indices[g][t], t % (size_t)m->width,
                                     t / (size_t)m->width, m->codebook_size);
        }
    }

    if (!m->view_dirs || !m->light_dirs || !m->params ||
        (m->poly_degree > 0 && (!m->poly || !m->poly_range)))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: material tables are missing (not created?)", what);
    for (int i = 0; i < m->n_views; i++)
        if (!direction_finite(&m->view_dirs[i]))
            return btf__fail(err, BTF_ERROR_BAD_VALUE, "%s: view direction %d is not finite", what,
                             i);
    for (int i = 0; i < m->n_lights; i++)
        if (!direction_finite(&m->light_dirs[i]))
            return btf__fail(err, BTF_ERROR_BAD_VALUE, "%s: light direction %d is not finite", what,
                             i);
    return BTF_OK;
}

btf_result btf_material_create(const btf_material_create_info *info, btf_material *out,
                               btf_error *err) {
    if (!out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_material_create: out is NULL");
    memset(out, 0, sizeof *out);
    if (!info || !info->views || !info->lights)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_material_create: info, views and lights are required");
    const btf_sampling *views = info->views, *lights = info->lights;
    if (views->count < 1 || !views->dirs || lights->count < 1 || !lights->dirs)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_material_create: empty view or light sampling");
    btf_material m = {0};
    m.model = info->model;
    /* PTM and HSH have no lobes; a caller's default lobe count means nothing there. */
    m.lobes = (info->model == BTF_MODEL_PTM || info->model == BTF_MODEL_HSH) ? 0 : info->lobes;
    m.n_params = btf_model_param_count(info->model, m.lobes);
    m.width = info->width;
    m.height = info->height;
    m.n_views = views->count;
    m.n_lights = lights->count;
    m.sampling = views->kind == lights->kind ? views->kind : BTF_SAMPLING_CUSTOM;
    m.poly_degree = info->poly_degree;
    m.mapping = info->mapping;
    /* PTM and HSH have no lobes: a caller's default shape means nothing there */
    m.lobe_shape = (info->model == BTF_MODEL_PTM || info->model == BTF_MODEL_HSH)
                       ? BTF_LOBE_SHAPE_PER_CHANNEL
                       : info->lobe_shape;
    m.diffuse = info->diffuse;
    m.precision = info->precision;
    m.allocator = btf__allocator_copy(info->allocator);
    btf_result r = btf_material_validate(&m, BTF_MATERIAL_SHAPE, "btf_material_create", err);
    if (r != BTF_OK)
        return r;
    /* the file stores the exponent as a float: the field holds what reads back */
    if (m.diffuse > 0.0) {
        m.diffuse = (double)(float)m.diffuse;
        if (!(m.diffuse > 0.0))
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "btf_material_create: diffuse exponent %g is below the float range",
                             info->diffuse);
    }
    for (int i = 0; i < views->count; i++)
        if (!direction_finite(&views->dirs[i]))
            return btf__fail(err, BTF_ERROR_BAD_VALUE,
                             "btf_material_create: view direction %d is not finite", i);
    for (int i = 0; i < lights->count; i++)
        if (!direction_finite(&lights->dirs[i]))
            return btf__fail(err, BTF_ERROR_BAD_VALUE,
                             "btf_material_create: light direction %d is not finite", i);

    /* Texel products must fit a size_t for btf_material_alloc_view. */
    size_t per_view;
    if (!btf__mul3_size((size_t)m.width * (size_t)m.height, 3, (size_t)m.n_params, &per_view) ||
        !btf__mul_size(per_view, sizeof(float), &per_view))
        return btf__fail(err, BTF_ERROR_LIMIT, "btf_material_create: %d x %d texels overflow",
                         m.width, m.height);

    m.view_dirs = btf__calloc(&m.allocator, (size_t)m.n_views, sizeof *m.view_dirs);
    m.light_dirs = btf__calloc(&m.allocator, (size_t)m.n_lights, sizeof *m.light_dirs);
    m.params = btf__calloc(&m.allocator, (size_t)m.n_views, sizeof *m.params);
    bool ok = m.view_dirs && m.light_dirs && m.params;
    if (ok && m.poly_degree > 0) {
        size_t images = (size_t)m.n_views * (size_t)m.n_lights * 3;
        m.poly = btf__calloc(&m.allocator, images * (size_t)(m.poly_degree + 1), sizeof(float));
        m.poly_range = btf__calloc(&m.allocator, images * 2, sizeof(float));
        ok = m.poly && m.poly_range;
    }
    if (!ok) {
        btf_material_free(&m);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                         "btf_material_create: out of memory for %d views x %d lights",
                         views->count, lights->count);
    }
    memcpy(m.view_dirs, views->dirs, (size_t)m.n_views * sizeof *m.view_dirs);
    memcpy(m.light_dirs, lights->dirs, (size_t)m.n_lights * sizeof *m.light_dirs);
    *out = m;
    return BTF_OK;
}

btf_result btf_material_alloc_view(btf_material *material, int view, btf_error *err) {
    if (!material || !material->params)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_material_alloc_view: material is not created");
    if (view < 0 || view >= material->n_views)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_material_alloc_view: view %d out of range (0 to %d)", view,
                         material->n_views - 1);
    if (material->params[view])
        return BTF_OK;
    size_t count =
        (size_t)material->width * (size_t)material->height * 3 * (size_t)material->n_params;
    material->params[view] = btf__calloc(&material->allocator, count, sizeof(float));
    if (!material->params[view])
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                         "btf_material_alloc_view: out of memory for view %d (%zu floats)", view,
                         count);
    return BTF_OK;
}

void btf_material_free(btf_material *material) {
    if (!material)
        return;
    const btf_allocator *a = &material->allocator;
    if (material->params) {
        for (int v = 0; v < material->n_views; v++)
            btf__free(a, material->params[v]);
        btf__free(a, material->params);
    }
    if (material->codebook) {
        for (int v = 0; v < material->n_views; v++)
            btf__free(a, material->codebook[v]);
        btf__free(a, material->codebook);
    }
    if (material->indices) {
        int maps = btf_material_index_map_count(material);
        for (int i = 0; i < maps; i++)
            btf__free(a, material->indices[i]);
        btf__free(a, material->indices);
    }
    btf__free(a, material->view_dirs);
    btf__free(a, material->light_dirs);
    btf__free(a, material->poly);
    btf__free(a, material->poly_range);
    memset(material, 0, sizeof *material);
}
