/* The demo's procedural material: the paper's model written down directly
 * instead of fitted. Each view's parameter maps come from a small analytic
 * weave (threads as half-cylinders in a basket pattern); the per-image remap
 * carries what a one-lobe model misses (self-shadowing at grazing lights,
 * masking at grazing views, compressed highlights). */
#include "demo_gpu.h"

#include "btf/btf_dataset.h"
#include "btf/btf_fit.h"
#include "btf/btf_sampling.h"
#include "btf/btf_synth.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define PERIOD 8 /* texels per thread crossing: two threads of 4 */

typedef struct weave_point {
    float normal[3]; /* tilted thread normal */
    float height;    /* 0 in the gaps, 1 on the thread's crest */
    int weft;        /* 0: warp thread (runs along y), 1: weft (along x) */
} weave_point;

static float wrapf(float v, float period) {
    return v - floorf(v / period) * period;
}

static weave_point weave_at(float x, float y) {
    weave_point w;
    float bx = wrapf(x, (float)PERIOD), by = wrapf(y, (float)PERIOD);
    int cell = ((int)(bx / (PERIOD / 2)) + (int)(by / (PERIOD / 2))) & 1;
    w.weft = cell;
    /* across-thread coordinate in [-1, 1] */
    float across = cell ? wrapf(by, PERIOD / 2.0f) : wrapf(bx, PERIOD / 2.0f);
    float s = across / (PERIOD / 4.0f) - 1.0f;
    float tilt = s * 0.9f; /* radians at the thread's edge */
    w.height = 1.0f - s * s;
    float t[3] = {sinf(tilt), 0.0f, cosf(tilt)};
    if (cell) { /* weft: tilts along y */
        t[1] = t[0];
        t[0] = 0.0f;
    }
    memcpy(w.normal, t, sizeof t);
    return w;
}

static void texel_params(float x, float y, const btf_direction *view, int lobes, float *out) {
    /* Parallax: threads stand out of the surface, so a tilted view sees the
     * pattern shifted by the thread height. */
    float vz = view->z > 0.2f ? view->z : 0.2f;
    float shift = 1.2f;
    weave_point w = weave_at(x + 0.5f - shift * view->x / vz, y + 0.5f - shift * view->y / vz);
    static const float warp_albedo[3] = {0.62f, 0.11f, 0.09f};
    static const float weft_albedo[3] = {0.78f, 0.68f, 0.52f};
    const float *albedo = w.weft ? weft_albedo : warp_albedo;
    /* Gaps between threads are seen less at grazing views (masking). */
    float gap = 0.25f + 0.75f * w.height;
    float mask = 0.55f + 0.45f * view->z;
    float v[3] = {view->x, view->y, view->z};
    float nv = w.normal[0] * v[0] + w.normal[1] * v[1] + w.normal[2] * v[2];
    float r[3] = {2.0f * nv * w.normal[0] - v[0], 2.0f * nv * w.normal[1] - v[1],
                  2.0f * nv * w.normal[2] - v[2]};
    demo_normalize3(r);
    for (int c = 0; c < 3; c++) {
        float *p = out + c * 5 * lobes;
        /* Lobe 0: the broad, slightly forward-tilted body reflection. */
        float d0[3] = {w.normal[0] + 0.3f * r[0], w.normal[1] + 0.3f * r[1],
                       w.normal[2] + 0.3f * r[2]};
        demo_normalize3(d0);
        p[0] = albedo[c] * gap * mask;
        p[1] = d0[0];
        p[2] = d0[1];
        p[3] = d0[2];
        p[4] = lobes == 1 ? 2.0f : 1.3f;
        for (int j = 1; j < lobes; j++) {
            /* Further lobes: the fibres' sheen around the mirror direction,
             * narrower with each lobe and whiter than the body. */
            float *q = p + 5 * j;
            q[0] = (0.18f + 0.1f * albedo[c]) * w.height / (float)j;
            q[1] = r[0];
            q[2] = r[1];
            q[3] = r[2];
            q[4] = 8.0f * (float)(j * j) + 4.0f;
        }
    }
}

btf_result demo_procedural_material(int width, int height, int lobes, btf_material *out,
                                    btf_error *err) {
    memset(out, 0, sizeof *out);
    if (width < 1 || height < 1 || width > 4096 || height > 4096 || lobes < 1 || lobes > 4) {
        if (err) {
            err->result = BTF_ERROR_INVALID_ARGUMENT;
            strcpy(err->message, "demo_procedural_material: size 1..4096, lobes 1..4");
        }
        return BTF_ERROR_INVALID_ARGUMENT;
    }
    btf_sampling s;
    btf_result r = btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, err);
    if (r != BTF_OK)
        return r;
    const int degree = 4;
    btf_material_create_info ci = {
        .model = BTF_MODEL_LAFORTUNE_POLY,
        .lobes = lobes,
        .width = width,
        .height = height,
        .poly_degree = degree,
        .mapping = BTF_MAPPING_HISTOGRAM,
        .precision = BTF_PRECISION_FLOAT,
        .views = &s,
        .lights = &s,
    };
    r = btf_material_create(&ci, out, err);
    btf_sampling_free(&s);
    if (r != BTF_OK)
        return r;
    snprintf(out->settings, sizeof out->settings, "source=demo_procedural_material lobes=%d",
             lobes);
    int np = out->n_params;
    float peak[3] = {0.0f, 0.0f, 0.0f}; /* largest rho sum per channel, for the ranges */
    for (int v = 0; v < out->n_views; v++) {
        r = btf_material_alloc_view(out, v, err);
        if (r != BTF_OK) {
            btf_material_free(out);
            return r;
        }
        for (int y = 0; y < height; y++) {
            for (int x = 0; x < width; x++) {
                float *p =
                    out->params[v] + ((size_t)y * (size_t)width + (size_t)x) * 3 * (size_t)np;
                texel_params((float)x, (float)y, &out->view_dirs[v], lobes, p);
                for (int c = 0; c < 3; c++) {
                    float sum = 0.0f;
                    for (int j = 0; j < lobes; j++)
                        sum += p[c * np + 5 * j];
                    peak[c] = sum > peak[c] ? sum : peak[c];
                }
            }
        }
    }
    for (int v = 0; v < out->n_views; v++) {
        const btf_direction *vd = &out->view_dirs[v];
        for (int l = 0; l < out->n_lights; l++) {
            const btf_direction *ld = &out->light_dirs[l];
            /* Self-shadowing darkens grazing lights, more so seen from grazing views. */
            float shadow = 0.45f + 0.55f * powf(ld->z, 0.6f + 0.8f * (1.0f - vd->z));
            float curve = 0.3f * (1.0f - vd->z); /* highlight compression */
            float bump = 0.15f * (1.0f - ld->z) * (1.0f - vd->z);
            for (int c = 0; c < 3; c++) {
                size_t i = ((size_t)v * (size_t)out->n_lights + (size_t)l) * 3 + (size_t)c;
                float lo = 0.0f;
                /* Half of the images were "fitted" on a narrower range than
                 * the model reaches, so the clamp rule is exercised. */
                float hi = peak[c] * (((v + l + c) % 2) ? 1.0f : 0.6f);
                float span = hi - lo;
                float *a = out->poly + i * (size_t)(degree + 1);
                /* M(s) = shadow * (lo + span * (s + curve s (1 - s)) + bump s^2 (1 - s)^2) */
                a[0] = shadow * lo;
                a[1] = shadow * span * (1.0f + curve);
                a[2] = shadow * (-span * curve + bump);
                a[3] = shadow * (-2.0f * bump);
                a[4] = shadow * bump;
                out->poly_range[2 * i] = lo;
                out->poly_range[2 * i + 1] = hi;
            }
        }
    }
    return BTF_OK;
}

btf_result demo_default_material(const char *dataset_dir, const char *material_path, int size,
                                 int threads, btf_error *err) {
    /* the defaults of `btf synth` (seed 1, PNG) */
    btf_synth_create_info si = {
        .material = BTF_SYNTH_WOOL, .size = size, .seed = 1, .threads = threads};
    btf_result r = btf_synth_generate(&si, dataset_dir, err);
    if (r != BTF_OK)
        return r;
    btf_dataset *ds = NULL;
    btf_dataset_open_info oi = {.path = dataset_dir, .threads = threads};
    r = btf_dataset_open(&oi, &ds, err);
    if (r != BTF_OK)
        return r;
    char ckdir[4200];
    snprintf(ckdir, sizeof ckdir, "%s.ckpt", material_path);
    /* the defaults of `btf fit` */
    btf_fit_dataset_info fi = {.dataset = ds,
                               .output = material_path,
                               .model = BTF_MODEL_LAFORTUNE_POLY,
                               .lobes = 1,
                               .poly_degree = 4,
                               .mapping = BTF_MAPPING_MEAN,
                               .lobe_shape = BTF_LOBE_SHAPE_SHARED,
                               .diffuse = BTF_DIFFUSE_DEFAULT_EXPONENT,
                               .precision = BTF_PRECISION_HALF,
                               .threads = threads,
                               .checkpoint_dir = ckdir,
                               .resume = 1};
    r = btf_fit_dataset(&fi, NULL, err);
    btf_dataset_close(ds);
    return r;
}
