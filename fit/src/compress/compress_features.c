/* The appearance space the compressor clusters in (compress_internal.h):
 * remapped model values at a spread of an index map's (view, light) pairs,
 * and their principal components. */
#include "compress/compress_internal.h"
#include "core/internal.h"

#include <math.h>
#include <stdbool.h>
#include <string.h>

void btf__cz_features_choose(const btf_material *m, int v0, int nv, btf__cz_features *f) {
    memset(f, 0, sizeof *f);
    int vu = nv < BTF__CZ_MAX_VIEWS ? nv : BTF__CZ_MAX_VIEWS;
    /* views spread over the map's: the centre of each of vu equal slices */
    for (int i = 0; i < vu; i++)
        f->views[i] = v0 + (int)(((2 * (long)i + 1) * nv) / (2 * (long)vu));
    int lu = BTF__CZ_MAX_FEATURES / 3 / vu;
    if (lu < 3)
        lu = 3;
    if (lu > m->n_lights)
        lu = m->n_lights;
    /* the lights are ordered by (theta, phi): equal steps through the list
     * cover the elevations */
    for (int j = 0; j < lu; j++)
        f->lights[j] = (int)(((2 * (long)j + 1) * m->n_lights) / (2 * (long)lu));
    f->n_views = vu;
    f->n_lights = lu;
    f->count = vu * lu * 3;
}

float btf__cz_base_eval(const btf_material *m, const float *p, const btf_direction *u) {
    float x = (float)u->x, y = (float)u->y, z = (float)u->z;
    switch (m->model) {
    case BTF_MODEL_LAFORTUNE:
    case BTF_MODEL_LAFORTUNE_POLY:
        return btf_lafortune_eval(p, m->lobes, x, y, z);
    case BTF_MODEL_PTM:
        return btf_ptm_eval(p, x, y, z);
    case BTF_MODEL_HSH:
        return btf_hsh_eval(p, x, y, z);
    }
    return 0.0f;
}

float btf__cz_remap(const btf_material *m, int view, int light, int channel, float y) {
    if (m->model != BTF_MODEL_LAFORTUNE_POLY || m->poly_degree <= 0 || !m->poly || !m->poly_range)
        return y;
    size_t i = btf_material_image_index(m, view, light, channel);
    return btf_remap_eval(m->poly + i * (size_t)(m->poly_degree + 1), m->poly_degree,
                          m->poly_range[2 * i], m->poly_range[2 * i + 1], y);
}

void btf__cz_texel_values(const btf_material *m, const float *p, const int *lights, int nl,
                          float *out) {
    const int P = m->n_params;
    bool laf = m->model == BTF_MODEL_LAFORTUNE || m->model == BTF_MODEL_LAFORTUNE_POLY;
    if (laf && m->lobe_shape == BTF_LOBE_SHAPE_SHARED) {
        for (int j = 0; j < nl; j++) {
            const btf_direction *u = &m->light_dirs[lights ? lights[j] : j];
            float ux = (float)u->x, uy = (float)u->y, uz = (float)u->z;
            float v0 = 0.0f, v1 = 0.0f, v2 = 0.0f;
            for (int k = 0; k < m->lobes; k++) {
                const float *q = p + BTF_LAFORTUNE_PARAMS * k;
                float c = q[1] * ux + q[2] * uy + q[3] * uz;
                if (c > 0.0f) {
                    float g = powf(c, q[4]);
                    v0 += q[0] * g;
                    v1 += q[P] * g;
                    v2 += q[2 * P] * g;
                }
            }
            out[j] = v0;
            out[nl + j] = v1;
            out[2 * nl + j] = v2;
        }
        return;
    }
    for (int c = 0; c < 3; c++)
        for (int j = 0; j < nl; j++)
            out[c * nl + j] =
                btf__cz_base_eval(m, p + (size_t)c * P, &m->light_dirs[lights ? lights[j] : j]);
}

void btf__cz_features_eval(const btf_material *m, const btf__cz_features *f,
                           btf__cz_params_fn params, const void *ctx, float *out) {
    int k = 0;
    for (int i = 0; i < f->n_views; i++) {
        int v = f->views[i];
        /* the three channels' parameters are consecutive in params and codebooks */
        btf__cz_texel_values(m, params(ctx, v, 0), f->lights, f->n_lights, out + k);
        for (int c = 0; c < 3; c++)
            for (int j = 0; j < f->n_lights; j++, k++)
                out[k] = btf__cz_remap(m, v, f->lights[j], c, out[k]);
    }
}

static double unit_rand(uint64_t *s) {
    *s = btf__cz_mix(*s);
    return ((double)(*s >> 11) + 0.5) * (1.0 / 9007199254740992.0) * 2.0 - 1.0;
}

/* Modified Gram-Schmidt on the rows of q (dims x dim); a row that vanishes is
 * replaced by a unit axis not yet spanned. */
static void orthonormalise(double *q, int dims, int dim) {
    for (int a = 0; a < dims; a++) {
        double *r = q + (size_t)a * dim;
        for (int pass = 0; pass < 2; pass++)
            for (int b = 0; b < a; b++) {
                const double *o = q + (size_t)b * dim;
                double dot = 0.0;
                for (int i = 0; i < dim; i++)
                    dot += r[i] * o[i];
                for (int i = 0; i < dim; i++)
                    r[i] -= dot * o[i];
            }
        double len = 0.0;
        for (int i = 0; i < dim; i++)
            len += r[i] * r[i];
        len = sqrt(len);
        if (len > 1e-12) {
            for (int i = 0; i < dim; i++)
                r[i] /= len;
            continue;
        }
        /* degenerate: try the axes in order */
        for (int axis = 0; axis < dim; axis++) {
            for (int i = 0; i < dim; i++)
                r[i] = i == axis ? 1.0 : 0.0;
            for (int b = 0; b < a; b++) {
                const double *o = q + (size_t)b * dim;
                double dot = o[axis];
                for (int i = 0; i < dim; i++)
                    r[i] -= dot * o[i];
            }
            len = 0.0;
            for (int i = 0; i < dim; i++)
                len += r[i] * r[i];
            len = sqrt(len);
            if (len > 1e-6) {
                for (int i = 0; i < dim; i++)
                    r[i] /= len;
                break;
            }
        }
    }
}

void btf__cz_pca(const float *x, const double *w, size_t count, int dim, int dims, uint64_t seed,
                 double *mean, double *basis) {
    double wsum = 0.0;
    memset(mean, 0, (size_t)dim * sizeof *mean);
    for (size_t i = 0; i < count; i++) {
        double wi = w ? w[i] : 1.0;
        wsum += wi;
        for (int k = 0; k < dim; k++)
            mean[k] += wi * x[i * (size_t)dim + k];
    }
    if (wsum > 0.0)
        for (int k = 0; k < dim; k++)
            mean[k] /= wsum;
    /* covariance, upper triangle then mirrored */
    double cov[BTF__CZ_MAX_FEATURES * BTF__CZ_MAX_FEATURES];
    memset(cov, 0, sizeof(double) * (size_t)dim * (size_t)dim);
    double row[BTF__CZ_MAX_FEATURES];
    for (size_t i = 0; i < count; i++) {
        double wi = w ? w[i] : 1.0;
        if (!(wi > 0.0))
            continue;
        for (int k = 0; k < dim; k++)
            row[k] = x[i * (size_t)dim + k] - mean[k];
        for (int a = 0; a < dim; a++) {
            double ra = wi * row[a];
            double *ca = cov + (size_t)a * dim;
            for (int b = a; b < dim; b++)
                ca[b] += ra * row[b];
        }
    }
    for (int a = 0; a < dim; a++)
        for (int b = 0; b < a; b++)
            cov[(size_t)a * dim + b] = cov[(size_t)b * dim + a];
    /* subspace iteration */
    uint64_t s = seed ^ 0x5ca1ab1e0ddba11ull;
    for (size_t i = 0; i < (size_t)dims * (size_t)dim; i++)
        basis[i] = unit_rand(&s);
    orthonormalise(basis, dims, dim);
    double next[BTF__CZ_DIMS * BTF__CZ_MAX_FEATURES];
    for (int it = 0; it < 24; it++) {
        for (int a = 0; a < dims; a++)
            for (int i = 0; i < dim; i++) {
                double sum = 0.0;
                const double *ci = cov + (size_t)i * dim;
                const double *qa = basis + (size_t)a * dim;
                for (int j = 0; j < dim; j++)
                    sum += ci[j] * qa[j];
                next[(size_t)a * dim + i] = sum;
            }
        memcpy(basis, next, sizeof(double) * (size_t)dims * (size_t)dim);
        orthonormalise(basis, dims, dim);
    }
}
