/* Procedural materials of the synthetic BTF generator: counter-based hashing,
 * periodic noise, and the five materials' surfaces. Every pattern is periodic
 * over the unit tile so that a renderer tiling the texture shows no seams. */
#include "synth/synth_internal.h"

#include <math.h>
#include <string.h>

#define PI_F 3.14159265358979f

static uint64_t mix64(uint64_t x) {
    /* splitmix64 finaliser: a bijection with full avalanche. */
    x ^= x >> 30;
    x *= 0xbf58476d1ce4e5b9ull;
    x ^= x >> 27;
    x *= 0x94d049bb133111ebull;
    x ^= x >> 31;
    return x;
}

uint64_t btf__synth_hash(uint64_t seed, uint64_t a, uint64_t b, uint64_t c) {
    uint64_t h = mix64(seed + 0x9e3779b97f4a7c15ull);
    h = mix64(h ^ (a + 0x632be59bd9b4e019ull));
    h = mix64(h ^ (b + 0x8cb92ba72f3d8dd7ull));
    return mix64(h ^ (c + 0xd1b54a32d192ed03ull));
}

float btf__synth_u01(uint64_t h) {
    return (float)(h >> 40) * (1.0f / 16777216.0f);
}

float btf__synth_gauss(uint64_t h) {
    /* Box-Muller on two 24-bit uniforms; u1 is never 0, so the log is finite
     * (the tail is cut at 5.9 sigma) */
    float u1 = ((float)(h >> 40) + 1.0f) * (1.0f / 16777216.0f);
    float u2 = (float)((h >> 8) & 0xffffffull) * (1.0f / 16777216.0f);
    return sqrtf(-2.0f * logf(u1)) * cosf(6.2831853f * u2);
}

static int wrap(int i, int p) {
    int r = i % p;
    return r < 0 ? r + p : r;
}

static float clampf(float x, float lo, float hi) {
    return x < lo ? lo : (x > hi ? hi : x);
}

static float smoothstepf(float e0, float e1, float x) {
    float t = clampf((x - e0) / (e1 - e0), 0.0f, 1.0f);
    return t * t * (3.0f - 2.0f * t);
}

/* Value noise in [-1, 1] on a lattice of px x py cells that repeats over
 * x in [0, px), y in [0, py). */
static float vnoise(uint64_t seed, float x, float y, int px, int py) {
    float fx0 = floorf(x), fy0 = floorf(y);
    int ix = (int)fx0, iy = (int)fy0;
    float fx = x - fx0, fy = y - fy0;
    /* quintic fade: continuous second derivative, so normals have no creases */
    float sx = fx * fx * fx * (fx * (fx * 6.0f - 15.0f) + 10.0f);
    float sy = fy * fy * fy * (fy * (fy * 6.0f - 15.0f) + 10.0f);
    int x0 = wrap(ix, px), x1 = wrap(ix + 1, px), y0 = wrap(iy, py), y1 = wrap(iy + 1, py);
    float a = btf__synth_u01(btf__synth_hash(seed, (uint64_t)x0, (uint64_t)y0, 1));
    float b = btf__synth_u01(btf__synth_hash(seed, (uint64_t)x1, (uint64_t)y0, 1));
    float c = btf__synth_u01(btf__synth_hash(seed, (uint64_t)x0, (uint64_t)y1, 1));
    float d = btf__synth_u01(btf__synth_hash(seed, (uint64_t)x1, (uint64_t)y1, 1));
    float v = (a + (b - a) * sx) + ((c + (d - c) * sx) - (a + (b - a) * sx)) * sy;
    return 2.0f * v - 1.0f;
}

/* Fractal sum over tile coordinates (u, v); octave o has period
 * (px << o, py << o) cells per tile. Roughly in [-1, 1]. */
static float fbm2(uint64_t seed, float u, float v, int px, int py, int octaves, float gain) {
    float sum = 0.0f, amp = 1.0f, norm = 0.0f;
    for (int o = 0; o < octaves; o++) {
        sum += amp * vnoise(seed + (uint64_t)o * 7919u, u * (float)px, v * (float)py, px, py);
        norm += amp;
        amp *= gain;
        px *= 2;
        py *= 2;
    }
    return sum / norm;
}

static float fbm(uint64_t seed, float u, float v, int period, int octaves, float gain) {
    return fbm2(seed, u, v, period, period, octaves, gain);
}

/* Periodic Voronoi over p x p jittered feature points per tile. f1, f2 are
 * the distances (in cell units) to the nearest and second-nearest points. */
typedef struct voronoi_t {
    float f1, f2;
    uint64_t id;
} voronoi_t;

static voronoi_t voronoi(uint64_t seed, float u, float v, int p) {
    float x = u * (float)p, y = v * (float)p;
    int ix = (int)floorf(x), iy = (int)floorf(y);
    voronoi_t r = {1e9f, 1e9f, 0};
    for (int dy = -2; dy <= 2; dy++)
        for (int dx = -2; dx <= 2; dx++) {
            int cx = ix + dx, cy = iy + dy;
            uint64_t h = btf__synth_hash(seed, (uint64_t)wrap(cx, p), (uint64_t)wrap(cy, p), 2);
            float fx = (float)cx + 0.1f + 0.8f * btf__synth_u01(h);
            float fy = (float)cy + 0.1f + 0.8f * btf__synth_u01(mix64(h));
            float d = sqrtf((fx - x) * (fx - x) + (fy - y) * (fy - y));
            if (d < r.f1) {
                r.f2 = r.f1;
                r.f1 = d;
                r.id = h;
            } else if (d < r.f2) {
                r.f2 = d;
            }
        }
    return r;
}

static void set3(float *d, float a, float b, float c) {
    d[0] = a;
    d[1] = b;
    d[2] = c;
}

/* Distance from p to segment a-b, the clamped parameter along it, and the
 * signed perpendicular offset. Wrapping is the caller's business. */
static float seg_dist(float px, float py, float ax, float ay, float bx, float by, float *s_out,
                      float *side) {
    float dx = bx - ax, dy = by - ay;
    float len2 = dx * dx + dy * dy;
    float s = ((px - ax) * dx + (py - ay) * dy) / len2;
    float sc = clampf(s, 0.0f, 1.0f);
    float qx = ax + sc * dx - px, qy = ay + sc * dy - py;
    *s_out = sc;
    *side = ((px - ax) * dy - (py - ay) * dx) / sqrtf(len2);
    return sqrtf(qx * qx + qy * qy);
}

/* Knitted stockinette: columns (wales) of V-shaped stitches made of two
 * tilted yarn legs each, the legs' ends dipping under the neighbouring
 * stitches so that they interlock, two twisted plies per yarn (the fibres
 * run along the twist, which is what the anisotropic highlight follows),
 * and deep gaps between legs where only the back loops show. Over it all
 * lies a thin layer of loose fibre ends (fuzz): it scatters light towards
 * grazing angles (sheen) and dims the direct light more the more grazing
 * the light or view, the same for every texel of an image, which a
 * per-texel lobe cannot express and a per-image remap can. */
static void wool_point(uint64_t seed, float u, float v, btf__synth_point *o) {
    const int cols = 4, rows = 6;
    const float cw = 1.0f / (float)cols, rh = 1.0f / (float)rows;
    const float r = 0.25f * cw;   /* yarn half-width */
    const float rz = 1.5f * r;    /* yarn height: legs lie on the loops below */
    const float twist = 0.60f;    /* ply twist angle, radians */
    const float pitch = 0.9f * r; /* ply repeat along the yarn */
    int ci = (int)floorf(u * (float)cols), rj = (int)floorf(v * (float)rows);

    float best = -1.0f, tx = 1.0f, ty = 0.0f;
    uint64_t stitch = 0;
    for (int dj = -1; dj <= 1; dj++)
        for (int di = -1; di <= 1; di++) {
            int i = ci + di, j = rj + dj;
            uint64_t sh =
                btf__synth_hash(seed, (uint64_t)wrap(i, cols), (uint64_t)wrap(j, rows), 3);
            /* slight per-stitch irregularity, as in real knitting */
            float jx = 0.04f * cw * (btf__synth_u01(sh) - 0.5f);
            float jy = 0.06f * rh * (btf__synth_u01(mix64(sh)) - 0.5f);
            for (int leg = 0; leg < 2; leg++) {
                float sgn = leg ? -1.0f : 1.0f;
                float x0 = (float)i * cw + 0.5f * cw - sgn * 0.40f * cw + jx;
                float y0 = ((float)j + 1.22f) * rh + jy; /* top end of the leg */
                float x1 = (float)i * cw + 0.5f * cw - sgn * 0.06f * cw + jx;
                float y1 = ((float)j - 0.02f) * rh + jy; /* bottom end near the V's tip */
                float s, side;
                float d = seg_dist(u, v, x0, y0, x1, y1, &s, &side);
                if (d >= r)
                    continue;
                float cross = sqrtf(1.0f - (d / r) * (d / r));
                float along = 0.42f + 0.58f * sqrtf(sinf(PI_F * s));
                float lx = x1 - x0, ly = y1 - y0, ll = sqrtf(lx * lx + ly * ly);
                float a = s * ll;
                float phase = 2.0f * PI_F * (a + sgn * side * tanf(twist)) / pitch;
                float ply = 0.5f + 0.5f * cosf(phase);
                float h = rz * cross * along * (1.0f - 0.16f * ply * ply * ply);
                if (h > best) {
                    best = h;
                    float ux = lx / ll, uy = ly / ll;
                    float ct = cosf(sgn * twist), st = sinf(sgn * twist);
                    tx = ux * ct - uy * st;
                    ty = ux * st + uy * ct;
                    stitch = sh;
                }
            }
        }
    /* back loops under the legs, running across the wale */
    float base = rz * (0.10f + 0.08f * fbm(seed + 11, u, v, 8, 3, 0.5f));
    int on_leg = best > base;
    float h = on_leg ? best : base;
    if (!on_leg) {
        tx = 1.0f;
        ty = 0.0f;
        stitch = 0;
    }
    float fuzz = fbm(seed + 12, u, v, 32, 3, 0.5f);
    h += 0.04f * rz * fuzz;
    o->height = h;
    float tint = 1.0f + 0.07f * (btf__synth_u01(stitch) - 0.5f) + 0.08f * fuzz;
    /* fibres shade each other towards a yarn's flanks and in the gaps */
    float dark = on_leg ? 0.72f + 0.28f * sqrtf(best / rz) : 0.55f;
    set3(o->albedo, 0.66f * tint * dark, 0.54f * tint * dark, 0.40f * tint * dark);
    set3(o->f0, 0.045f, 0.045f, 0.045f);
    o->alpha_t = 0.20f;
    o->alpha_b = 0.60f;
    /* wool is fuzzy: loose fibre ends scatter light towards grazing angles */
    o->sheen = on_leg ? 0.9f : 0.5f;
    o->fuzz = 0.15f;
    o->tangent[0] = tx;
    o->tangent[1] = ty;
}

/* Granite: Voronoi grains of three minerals, each grain a slightly tilted
 * facet, on a rough fractal relief; very rough, so nearly Lambertian. */
static void stone_point(uint64_t seed, float u, float v, btf__synth_point *o) {
    voronoi_t g = voronoi(seed + 21, u, v, 22);
    float kind = btf__synth_u01(g.id);
    float grain_h = 0.006f * btf__synth_u01(mix64(g.id));
    float relief = fbm(seed + 22, u, v, 6, 5, 0.55f);
    float boundary = smoothstepf(0.0f, 0.12f, g.f2 - g.f1);
    o->height = 0.013f * relief + grain_h + 0.002f * boundary;
    float fine = 1.0f + 0.12f * fbm(seed + 23, u, v, 48, 2, 0.5f);
    if (kind < 0.5f) { /* quartz / light feldspar */
        float t = 0.9f + 0.2f * btf__synth_u01(mix64(mix64(g.id)));
        set3(o->albedo, 0.43f * t * fine, 0.42f * t * fine, 0.40f * t * fine);
        o->alpha_t = o->alpha_b = 0.85f;
    } else if (kind < 0.86f) { /* pink feldspar */
        set3(o->albedo, 0.52f * fine, 0.38f * fine, 0.32f * fine);
        o->alpha_t = o->alpha_b = 0.8f;
    } else { /* biotite: dark and a little shinier */
        set3(o->albedo, 0.05f * fine, 0.05f * fine, 0.055f * fine);
        o->alpha_t = o->alpha_b = 0.5f;
    }
    set3(o->f0, 0.04f, 0.04f, 0.04f);
    o->tangent[0] = 1.0f;
    o->tangent[1] = 0.0f;
}

/* Pebble-grain leather: domed cells between a network of creases at two
 * scales, the dye collecting in the creases; a glossy finish. */
static void leather_point(uint64_t seed, float u, float v, btf__synth_point *o) {
    voronoi_t c1 = voronoi(seed + 31, u, v, 7);
    voronoi_t c2 = voronoi(seed + 32, u, v, 17);
    float g1 = smoothstepf(0.0f, 0.30f, c1.f2 - c1.f1);
    float g2 = smoothstepf(0.0f, 0.25f, c2.f2 - c2.f1);
    float dome = 1.0f - 0.35f * c1.f1 * c1.f1;
    float n = fbm(seed + 33, u, v, 16, 3, 0.5f);
    o->height = 0.022f * sqrtf(g1) * dome + 0.007f * g2 + 0.002f * n;
    float cell = 1.0f + 0.12f * (btf__synth_u01(c1.id) - 0.5f);
    float crease = (0.45f + 0.55f * g1) * (0.75f + 0.25f * g2);
    float t = cell * crease * (1.0f + 0.06f * n);
    set3(o->albedo, 0.21f * t, 0.10f * t, 0.048f * t);
    float f = 0.045f * (0.5f + 0.5f * g1);
    set3(o->f0, f, f, f);
    o->alpha_t = o->alpha_b = 0.30f + 0.15f * (1.0f - g1);
    o->tangent[0] = 1.0f;
    o->tangent[1] = 0.0f;
}

/* Plain weave of flat brass wire: warp threads along +y, weft along +x,
 * each passing over and under the other alternately; brushed along the
 * wire, so the highlight is anisotropic and follows the thread. */
static void metal_point(uint64_t seed, float u, float v, btf__synth_point *o) {
    const int p = 6; /* threads per tile; even, so the over/under pattern tiles */
    const float pitch = 1.0f / (float)p;
    const float r = 0.44f * pitch, rz = 0.30f * pitch, amp = 0.22f * pitch;
    int i = (int)floorf(u * (float)p), k = (int)floorf(v * (float)p);
    float du = u - ((float)i + 0.5f) * pitch, dv = v - ((float)k + 0.5f) * pitch;
    float hw = -1.0f, hf = -1.0f;
    if (fabsf(du) < r) {
        float cross = sqrtf(1.0f - (du / r) * (du / r));
        float und = cosf(PI_F * (v / pitch - 0.5f) + PI_F * (float)i);
        hw = rz * sqrtf(cross) + amp * (1.0f + und);
    }
    if (fabsf(dv) < r) {
        float cross = sqrtf(1.0f - (dv / r) * (dv / r));
        float und = -cosf(PI_F * (u / pitch - 0.5f) + PI_F * (float)k);
        hf = rz * sqrtf(cross) + amp * (1.0f + und);
    }
    int warp = hw >= hf;
    float h = warp ? hw : hf;
    int thread = warp ? wrap(i, p) : p + wrap(k, p);
    /* brushing marks: noise stretched along the wire */
    float brush =
        warp ? fbm2(seed + 41, u, v, 64, 2, 3, 0.5f) : fbm2(seed + 41, u, v, 2, 64, 3, 0.5f);
    float tint =
        1.0f + 0.06f * (btf__synth_u01(btf__synth_hash(seed, (uint64_t)thread, 0, 4)) - 0.5f);
    if (h < 0.0f) { /* a hole in the weave: the dark backing far below */
        o->height = -0.2f * pitch;
        set3(o->albedo, 0.02f, 0.02f, 0.02f);
        set3(o->f0, 0.04f, 0.04f, 0.04f);
        o->alpha_t = o->alpha_b = 0.6f;
        o->tangent[0] = 1.0f;
        o->tangent[1] = 0.0f;
        return;
    }
    o->height = h + 0.0015f * brush;
    float b = tint * (0.92f + 0.08f * brush);
    set3(o->albedo, 0.035f * b, 0.028f * b, 0.015f * b);
    set3(o->f0, 0.62f * b, 0.48f * b, 0.25f * b); /* aged brass */
    o->alpha_t = 0.20f + 0.04f * brush;
    o->alpha_b = 0.45f;
    o->tangent[0] = warp ? 0.0f : 1.0f;
    o->tangent[1] = warp ? 1.0f : 0.0f;
}

void btf__synth_material_point(btf_synth_material material, uint64_t seed, float u, float v,
                               btf__synth_point *out) {
    memset(out, 0, sizeof *out);
    switch (material) {
    case BTF_SYNTH_WOOL:
        wool_point(seed, u, v, out);
        break;
    case BTF_SYNTH_STONE:
        stone_point(seed, u, v, out);
        break;
    case BTF_SYNTH_LEATHER:
        leather_point(seed, u, v, out);
        break;
    case BTF_SYNTH_METAL:
        metal_point(seed, u, v, out);
        break;
    default:
        out->tangent[0] = 1.0f;
        break;
    }
}

static btf_result build_grid(btf_synth *s, btf_error *err) {
    btf__synth_grid *g = &s->grid;
    int m = s->size * BTF__SYNTH_CELLS_PER_TEXEL;
    size_t cells = (size_t)m * (size_t)m;
    g->m = m;
    g->height = btf__calloc(&s->allocator, cells, sizeof(float));
    g->normal = btf__calloc(&s->allocator, cells, 3 * sizeof(float));
    g->shade = btf__calloc(&s->allocator, cells, BTF__SYNTH_SHADE_FLOATS * sizeof(float));
    if (!g->height || !g->normal || !g->shade)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "synth: cannot allocate a %d x %d surface",
                         m, m);
    double sum = 0.0;
    g->hmin = 1e30f;
    g->hmax = -1e30f;
    for (int j = 0; j < m; j++)
        for (int i = 0; i < m; i++) {
            btf__synth_point pt;
            btf__synth_material_point(s->material, s->seed, ((float)i + 0.5f) / (float)m,
                                      ((float)j + 0.5f) / (float)m, &pt);
            size_t c = (size_t)j * (size_t)m + (size_t)i;
            float h = pt.height * (float)m;
            g->height[c] = h;
            sum += h;
            if (h < g->hmin)
                g->hmin = h;
            if (h > g->hmax)
                g->hmax = h;
            float *sh = g->shade + c * BTF__SYNTH_SHADE_FLOATS;
            memcpy(sh, pt.albedo, sizeof pt.albedo);
            memcpy(sh + 3, pt.f0, sizeof pt.f0);
            sh[6] = pt.alpha_t;
            sh[7] = pt.alpha_b;
            sh[8] = pt.tangent[0];
            sh[9] = pt.tangent[1];
            sh[10] = pt.sheen;
            sh[11] = pt.fuzz;
        }
    g->href = (float)(sum / (double)cells);
    for (int j = 0; j < m; j++)
        for (int i = 0; i < m; i++) {
            int il = wrap(i - 1, m), ir = wrap(i + 1, m), jd = wrap(j - 1, m), ju = wrap(j + 1, m);
            float dx = 0.5f * (g->height[(size_t)j * m + ir] - g->height[(size_t)j * m + il]);
            float dy = 0.5f * (g->height[(size_t)ju * m + i] - g->height[(size_t)jd * m + i]);
            float inv = 1.0f / sqrtf(dx * dx + dy * dy + 1.0f);
            float *n = g->normal + ((size_t)j * m + i) * 3;
            n[0] = -dx * inv;
            n[1] = -dy * inv;
            n[2] = inv;
        }
    return BTF_OK;
}

/* The lafortune material's per-texel truth: smooth colour and lobe fields
 * (so the images look like a texture) with per-texel jitter (so neighbours
 * differ and a fit cannot lean on them), and a few percent of texels with a
 * grazing, sharp lobe (peak near 70 deg, n ~ 40), the case loose stopping
 * rules get wrong. */
static btf_result build_lafortune(btf_synth *s, btf_error *err) {
    int n = s->size;
    s->laf =
        btf__calloc(&s->allocator, (size_t)n * (size_t)n, BTF__SYNTH_LAF_FLOATS * sizeof(float));
    if (!s->laf)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                         "synth: cannot allocate %d x %d Lafortune parameters", n, n);
    for (int y = 0; y < n; y++)
        for (int x = 0; x < n; x++) {
            float u = ((float)x + 0.5f) / (float)n, v = ((float)y + 0.5f) / (float)n;
            int t = y * n + x;
            float *p = s->laf + (size_t)t * BTF__SYNTH_LAF_FLOATS;
            uint64_t h = btf__synth_hash(s->seed, (uint64_t)t, 0, 5);
            for (int c = 0; c < 3; c++) {
                float f = clampf(0.5f + 0.9f * fbm(s->seed + 51 + (uint64_t)c, u, v, 4, 3, 0.5f),
                                 0.0f, 1.0f);
                float j =
                    0.06f *
                    (btf__synth_u01(btf__synth_hash(s->seed, (uint64_t)t, (uint64_t)c, 6)) - 0.5f);
                p[c] = clampf(0.15f + 0.75f * f + j, 0.1f, 0.9f);
            }
            float ft = clampf(0.5f + 0.9f * fbm(s->seed + 55, u, v, 3, 3, 0.5f), 0.0f, 1.0f);
            float fp = 0.5f + 0.5f * fbm(s->seed + 56, u, v, 2, 2, 0.5f);
            float fn = clampf(0.5f + 0.9f * fbm(s->seed + 57, u, v, 5, 3, 0.5f), 0.0f, 1.0f);
            float jt = btf__synth_u01(h), jp = btf__synth_u01(mix64(h)),
                  jn = btf__synth_u01(mix64(mix64(h)));
            int grazing = btf__synth_u01(mix64(h ^ 0x5a5aull)) < 0.04f;
            if (grazing) {
                p[3] = (68.0f + 4.0f * jt) * (PI_F / 180.0f);
                p[5] = 35.0f + 10.0f * jn;
            } else {
                p[3] = clampf(45.0f * ft + 6.0f * (jt - 0.5f), 0.0f, 50.0f) * (PI_F / 180.0f);
                p[5] = 2.0f * powf(30.0f, clampf(fn + 0.1f * (jn - 0.5f), 0.0f, 1.0f));
            }
            p[4] = 2.0f * PI_F * (2.0f * fp + 0.15f * jp);
            p[6] = grazing ? 1.0f : 0.0f;
        }
    return BTF_OK;
}

void btf__synth_laf_params(const btf_synth *s, int t, int c, const float view[3], float out[5]) {
    const float *p = s->laf + (size_t)t * BTF__SYNTH_LAF_FLOATS;
    float th = p[3], ph = p[4];
    float d[3] = {sinf(th) * cosf(ph), sinf(th) * sinf(ph), cosf(th)};
    if (p[6] == 0.0f) {
        /* the lobe leans towards the view's mirror direction, as a glossy
         * surface's does, so the truth varies from view to view */
        d[0] -= 0.3f * view[0];
        d[1] -= 0.3f * view[1];
        float len = sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        for (int k = 0; k < 3; k++)
            d[k] /= len;
        const float zmin = 0.5f; /* cos 60 deg: keep the lobe within 60 deg of the normal */
        if (d[2] < zmin) {
            float hl = sqrtf(d[0] * d[0] + d[1] * d[1]);
            float sn = sqrtf(1.0f - zmin * zmin);
            d[0] = d[0] / hl * sn;
            d[1] = d[1] / hl * sn;
            d[2] = zmin;
        }
    }
    out[0] = p[c];
    out[1] = d[0];
    out[2] = d[1];
    out[3] = d[2];
    out[4] = p[5] * (1.0f + 0.06f * (float)(c - 1));
}

btf_result btf__synth_build(btf_synth *s, btf_error *err) {
    if (s->material == BTF_SYNTH_LAFORTUNE)
        return build_lafortune(s, err);
    return build_grid(s, err);
}
