/* Ray casting of the synthetic materials' height fields and their BRDF.
 *
 * Units: the surface is sampled on m x m cells per tile (m = size * cells per
 * texel); positions and heights are in cell units. The output is rectified
 * to the reference plane z = href (the mean height): output texel (x, y)
 * shows the surface point the view ray through the plane point under that
 * texel first hits, so a flat surface at href would look the same from every
 * view and relief shows as parallax and masking, as in the Bonn data. */
#include "synth/synth_internal.h"

#include <math.h>
#include <string.h>

#define PI_F 3.14159265358979f

/* Bounce light off the neighbouring relief, a fraction of the direct
 * irradiance: measured BTFs never have pitch-black shadows. */
#define AMBIENT 0.06f
/* Half-angle of the lamp (radians): soft shadow edges, as from a real lamp. */
#define LAMP_SLOPE 0.035f
/* Roughness of the fuzz's sheen lobe: low values push it towards grazing. */
#define SHEEN_ALPHA 0.35f
/* March steps are at most half a cell horizontally and vertically. */
#define MARCH_STEP 0.5f

static int wrapi(int i, int m) {
    int r = i % m;
    return r < 0 ? r + m : r;
}

/* Bilinear lookup on the periodic grid; cell centres at i + 0.5. */
typedef struct tap4 {
    size_t c00, c10, c01, c11;
    float wx, wy;
} tap4;

static tap4 taps(int m, float x, float y) {
    float fx = x - 0.5f, fy = y - 0.5f;
    float x0f = floorf(fx), y0f = floorf(fy);
    int x0 = wrapi((int)x0f, m), y0 = wrapi((int)y0f, m);
    int x1 = x0 + 1 == m ? 0 : x0 + 1, y1 = y0 + 1 == m ? 0 : y0 + 1;
    tap4 t;
    t.wx = fx - x0f;
    t.wy = fy - y0f;
    t.c00 = (size_t)y0 * (size_t)m + (size_t)x0;
    t.c10 = (size_t)y0 * (size_t)m + (size_t)x1;
    t.c01 = (size_t)y1 * (size_t)m + (size_t)x0;
    t.c11 = (size_t)y1 * (size_t)m + (size_t)x1;
    return t;
}

static float height_at(const btf__synth_grid *g, float x, float y) {
    tap4 t = taps(g->m, x, y);
    const float *h = g->height;
    float a = h[t.c00] + (h[t.c10] - h[t.c00]) * t.wx;
    float b = h[t.c01] + (h[t.c11] - h[t.c01]) * t.wx;
    return a + (b - a) * t.wy;
}

static void lerp_attr(const float *base, int stride, const tap4 *t, int count, float *out) {
    for (int k = 0; k < count; k++) {
        float a = base[t->c00 * stride + k] +
                  (base[t->c10 * stride + k] - base[t->c00 * stride + k]) * t->wx;
        float b = base[t->c01 * stride + k] +
                  (base[t->c11 * stride + k] - base[t->c01 * stride + k]) * t->wx;
        out[k] = a + (b - a) * t->wy;
    }
}

static float dot3(const float *a, const float *b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void normalize3(float *a) {
    float l = sqrtf(dot3(a, a));
    if (l > 0.0f) {
        a[0] /= l;
        a[1] /= l;
        a[2] /= l;
    }
}

/* First intersection of the view ray with the height field: march down from
 * the top of the relief, then bisect the bracketing step. Where the ray
 * reaches z = hmin it is under every point, so a hit always exists. */
static void march_view(const btf__synth_grid *g, const float v[3], float sx, float sy,
                       float out[3]) {
    float sin_t = sqrtf(v[0] * v[0] + v[1] * v[1]);
    if (sin_t < 1e-6f) {
        out[0] = sx;
        out[1] = sy;
        out[2] = height_at(g, sx, sy);
        return;
    }
    float t_top = (g->hmax - g->href) / v[2], t_bot = (g->hmin - g->href) / v[2];
    float dt = MARCH_STEP / (sin_t > v[2] ? sin_t : v[2]);
    float t = t_top, tn = t_top;
    for (;;) {
        tn = t - dt;
        if (tn < t_bot)
            tn = t_bot;
        float f = g->href + v[2] * tn - height_at(g, sx + v[0] * tn, sy + v[1] * tn);
        if (f <= 0.0f || tn <= t_bot)
            break;
        t = tn;
    }
    /* f(t) > 0 >= f(tn): bisect */
    float hi = t, lo = tn;
    for (int it = 0; it < 12; it++) {
        float mid = 0.5f * (hi + lo);
        float f = g->href + v[2] * mid - height_at(g, sx + v[0] * mid, sy + v[1] * mid);
        if (f > 0.0f)
            hi = mid;
        else
            lo = mid;
    }
    float th = 0.5f * (hi + lo);
    out[0] = sx + v[0] * th;
    out[1] = sy + v[1] * th;
    out[2] = g->href + v[2] * th;
}

/* Fraction of the lamp visible from p: march towards the light until the
 * ray is above the whole relief; a blocker's clearance relative to the
 * lamp's cone gives a soft edge. */
static float march_shadow(const btf__synth_grid *g, const float p[3], const float l[3]) {
    float sin_l = sqrtf(l[0] * l[0] + l[1] * l[1]);
    if (sin_l < 1e-6f)
        return 1.0f;
    float z0 = p[2] + 0.02f;
    float t_exit = (g->hmax - z0) / l[2];
    float dt = MARCH_STEP / (sin_l > l[2] ? sin_l : l[2]);
    float vis = 1.0f;
    for (float t = dt; t < t_exit; t += dt) {
        float f = z0 + l[2] * t - height_at(g, p[0] + l[0] * t, p[1] + l[1] * t);
        float w = LAMP_SLOPE * t + 0.08f;
        float s = 0.5f + 0.5f * f / w;
        if (s < vis) {
            vis = s;
            if (vis <= 0.0f)
                return 0.0f;
        }
    }
    return vis;
}

static float smith_lambda(const btf__synth_hit *h, const float w[3]) {
    float wt = dot3(w, h->t), wb = dot3(w, h->b), wn = dot3(w, h->n);
    if (wn < 1e-4f)
        wn = 1e-4f;
    float a2 = (h->alpha_t * h->alpha_t * wt * wt + h->alpha_b * h->alpha_b * wb * wb) / (wn * wn);
    return 0.5f * (-1.0f + sqrtf(1.0f + a2));
}

void btf__synth_trace_view(const btf_synth *s, const float view[3], unsigned flags, int y0, int y1,
                           btf__synth_hit *hits) {
    const btf__synth_grid *g = &s->grid;
    const int n = s->size, ss = BTF__SYNTH_SUBSAMPLES, cpt = BTF__SYNTH_CELLS_PER_TEXEL;
    float hrange = g->hmax - g->hmin;
    size_t k = 0;
    for (int y = y0; y < y1; y++)
        for (int x = 0; x < n; x++)
            for (int sj = 0; sj < ss; sj++)
                for (int si = 0; si < ss; si++, k++) {
                    btf__synth_hit *h = &hits[k];
                    /* image rows run down, the surface's +y up */
                    float sx = ((float)x + ((float)si + 0.5f) / (float)ss) * (float)cpt;
                    float sy = ((float)(n - y) - ((float)sj + 0.5f) / (float)ss) * (float)cpt;
                    if (flags & BTF_SYNTH_NO_PARALLAX) {
                        h->p[0] = sx;
                        h->p[1] = sy;
                        h->p[2] = height_at(g, sx, sy);
                    } else {
                        march_view(g, view, sx, sy, h->p);
                    }
                    tap4 t = taps(g->m, h->p[0], h->p[1]);
                    lerp_attr(g->normal, 3, &t, 3, h->n);
                    normalize3(h->n);
                    float a[BTF__SYNTH_SHADE_FLOATS];
                    lerp_attr(g->shade, BTF__SYNTH_SHADE_FLOATS, &t, BTF__SYNTH_SHADE_FLOATS, a);
                    memcpy(h->albedo, a, sizeof h->albedo);
                    memcpy(h->f0, a + 3, sizeof h->f0);
                    h->alpha_t = a[6] > 0.02f ? a[6] : 0.02f;
                    h->alpha_b = a[7] > 0.02f ? a[7] : 0.02f;
                    h->sheen = a[10];
                    h->fuzz = a[11];
                    /* the fuzz lies over the mean plane: its path length
                     * follows the macroscopic angle */
                    h->fuzz_v = expf(-h->fuzz / (view[2] > 0.05f ? view[2] : 0.05f));
                    /* fibre tangent projected into the shading plane */
                    float tg[3] = {a[8], a[9], 0.0f};
                    float d = dot3(tg, h->n);
                    for (int c = 0; c < 3; c++)
                        h->t[c] = tg[c] - d * h->n[c];
                    if (dot3(h->t, h->t) < 1e-8f) {
                        h->t[0] = h->n[2];
                        h->t[1] = 0.0f;
                        h->t[2] = -h->n[0];
                    }
                    normalize3(h->t);
                    h->b[0] = h->n[1] * h->t[2] - h->n[2] * h->t[1];
                    h->b[1] = h->n[2] * h->t[0] - h->n[0] * h->t[2];
                    h->b[2] = h->n[0] * h->t[1] - h->n[1] * h->t[0];
                    float nv = dot3(h->n, view);
                    h->nv = nv > 1e-4f ? nv : 1e-4f;
                    h->lambda_v = smith_lambda(h, view);
                    float depth = hrange > 0.0f ? (h->p[2] - g->hmin) / hrange : 1.0f;
                    if (depth < 0.0f)
                        depth = 0.0f;
                    if (depth > 1.0f)
                        depth = 1.0f;
                    /* deep points see less of the bounce light */
                    h->ambient = 0.35f + 0.65f * depth;
                }
}

void btf__synth_shadow_map(const btf_synth *s, const float light[3], unsigned flags, int j0, int j1,
                           uint16_t *map) {
    const btf__synth_grid *g = &s->grid;
    const int m = g->m;
    for (int j = j0; j < j1; j++)
        for (int i = 0; i < m; i++) {
            size_t c = (size_t)j * (size_t)m + (size_t)i;
            float vis;
            if (light[2] < 0.01f) /* within 0.6 deg of the horizon (or below): the
                                     relief hides the lamp, and marching would not end */
                vis = 0.0f;
            else if (flags & BTF_SYNTH_NO_SHADOWS)
                vis = 1.0f;
            else {
                float p[3] = {(float)i + 0.5f, (float)j + 0.5f, g->height[c]};
                vis = march_shadow(g, p, light);
            }
            map[c] = (uint16_t)lrintf(vis * 65535.0f);
        }
}

static float vis_at(const btf__synth_grid *g, const uint16_t *map, float x, float y) {
    tap4 t = taps(g->m, x, y);
    float a = (float)map[t.c00] + ((float)map[t.c10] - (float)map[t.c00]) * t.wx;
    float b = (float)map[t.c01] + ((float)map[t.c11] - (float)map[t.c01]) * t.wx;
    return (a + (b - a) * t.wy) * (1.0f / 65535.0f);
}

/* Lambertian plus anisotropic GGX (Smith masking, Schlick Fresnel), under a
 * lamp whose irradiance at normal incidence is pi, so that a white
 * Lambertian surface lit head-on has radiance 1. */
static void shade_hit(const btf_synth *s, const btf__synth_hit *h, const float v[3],
                      const float l[3], const uint16_t *vis_map, float out[3]) {
    float amb = AMBIENT * l[2] * h->ambient;
    for (int c = 0; c < 3; c++)
        out[c] = amb * h->albedo[c];
    float nl = dot3(h->n, l);
    if (nl <= 0.0f)
        return;
    float vis = vis_at(&s->grid, vis_map, h->p[0], h->p[1]);
    if (vis <= 0.0f)
        return;
    float hv[3] = {l[0] + v[0], l[1] + v[1], l[2] + v[2]};
    normalize3(hv);
    float spec = 0.0f;
    float hn = dot3(hv, h->n);
    if (hn > 0.0f) {
        float ht = dot3(hv, h->t) / h->alpha_t, hb = dot3(hv, h->b) / h->alpha_b;
        float q = ht * ht + hb * hb + hn * hn;
        float dist = 1.0f / (PI_F * h->alpha_t * h->alpha_b * q * q);
        float g2 = 1.0f / (1.0f + h->lambda_v + smith_lambda(h, l));
        /* pi * nl * D G F / (4 nl nv): the nl cancels */
        spec = PI_F * dist * g2 / (4.0f * h->nv);
    }
    /* asperity scattering of fuzz (Estevez & Kulla's "Charlie" sheen with
     * Neubelt & Pettineo's visibility), times pi * nl as above */
    float sheen = 0.0f;
    if (h->sheen > 0.0f) {
        float sin2 = 1.0f - hn * hn;
        float sin_h = sin2 > 0.0f ? sqrtf(sin2) : 0.0f;
        const float inv_a = 1.0f / SHEEN_ALPHA;
        float dist = (2.0f + inv_a) * powf(sin_h, inv_a) / (2.0f * PI_F);
        float nv = h->nv;
        sheen = h->sheen * PI_F * nl * dist / (4.0f * (nl + nv - nl * nv));
    }
    float fuzz = h->fuzz > 0.0f ? h->fuzz_v * expf(-h->fuzz / (l[2] > 0.05f ? l[2] : 0.05f)) : 1.0f;
    float vh = dot3(v, hv);
    if (vh < 0.0f)
        vh = 0.0f;
    float m1 = 1.0f - vh, m5 = m1 * m1 * m1 * m1 * m1;
    for (int c = 0; c < 3; c++) {
        float f = h->f0[c] + (1.0f - h->f0[c]) * m5;
        out[c] += vis * fuzz * (h->albedo[c] * (nl + sheen) + f * spec);
    }
}

void btf__synth_shade(const btf_synth *s, const float view[3], const float light[3], int y0, int y1,
                      const btf__synth_hit *hits, const uint16_t *vis_map, float *rgb) {
    const int n = s->size, spp = BTF__SYNTH_SUBSAMPLES * BTF__SYNTH_SUBSAMPLES;
    const float inv = 1.0f / (float)spp;
    size_t k = 0;
    for (int y = y0; y < y1; y++)
        for (int x = 0; x < n; x++) {
            float acc[3] = {0.0f, 0.0f, 0.0f};
            if (light[2] > 0.0f)
                for (int j = 0; j < spp; j++) {
                    float c3[3];
                    shade_hit(s, &hits[k + (size_t)j], view, light, vis_map, c3);
                    acc[0] += c3[0];
                    acc[1] += c3[1];
                    acc[2] += c3[2];
                }
            k += (size_t)spp;
            float *o = rgb + ((size_t)(y - y0) * (size_t)n + (size_t)x) * 3;
            o[0] = acc[0] * inv;
            o[1] = acc[1] * inv;
            o[2] = acc[2] * inv;
        }
}

static uint64_t dir_key(const float v[3]) {
    uint32_t b[3];
    memcpy(b, v, sizeof b);
    return ((uint64_t)b[0] << 32) ^ ((uint64_t)b[1] << 11) ^ (uint64_t)b[2];
}

void btf__synth_laf_view(const btf_synth *s, const float view[3], int y0, int y1, float *params) {
    const int n = s->size;
    for (int y = y0; y < y1; y++)
        for (int x = 0; x < n; x++) {
            int t = y * n + x;
            for (int c = 0; c < 3; c++)
                btf__synth_laf_params(
                    s, t, c, view,
                    params + (((size_t)(y - y0) * (size_t)n + (size_t)x) * 3 + (size_t)c) * 5);
        }
}

void btf__synth_shade_lafortune(const btf_synth *s, const float view[3], const float light[3],
                                unsigned flags, int y0, int y1, const float *params, float *rgb) {
    const int n = s->size;
    uint64_t key = btf__synth_hash(s->seed, dir_key(view), dir_key(light), 7);
    /* no light, no signal and no noise: black, like the height-field materials */
    int noisy = !(flags & BTF_SYNTH_NO_NOISE) && s->noise > 0.0f && light[2] > 0.0f;
    for (int y = y0; y < y1; y++)
        for (int x = 0; x < n; x++) {
            int t = y * n + x;
            size_t o = ((size_t)(y - y0) * (size_t)n + (size_t)x) * 3;
            for (int c = 0; c < 3; c++) {
                const float *p = params + (o + (size_t)c) * 5;
                float du = p[1] * light[0] + p[2] * light[1] + p[3] * light[2];
                float val = 0.0f;
                if (light[2] > 0.0f && du > 0.0f)
                    val = p[0] * powf(du, p[4]);
                if (noisy) {
                    val += s->noise *
                           btf__synth_gauss(btf__synth_hash(key, (uint64_t)t, (uint64_t)c, 8));
                    /* datasets refuse negative values; the clamp only
                     * touches texels within a few sigma of black */
                    if (val < 0.0f)
                        val = 0.0f;
                }
                rgb[o + (size_t)c] = val;
            }
        }
}
