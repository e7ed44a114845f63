/* Golden images of libbtf_vk renders, the same scenes against the CPU
 * reference evaluator, and a flat patch against the measured images it was
 * fitted to. Policy: tests/golden/TOLERANCE.md. Regenerate the goldens with
 * tests/golden/regenerate (BTF_GOLDEN_REGENERATE=1 makes this test rewrite
 * them and save the difference images instead of failing).
 *
 * Scenes (128 x 128, the 32 x 32 two-lobe procedural material, float32
 * parameters, nearest texels without mipmaps, so the CPU reference sees the
 * same texels): the sphere under a grazing and under a head-on light, with
 * two lights, and with each specialisation variant. */
#include "btf/btf_compress.h"
#include "btf/btf_dataset.h"
#include "btf/btf_image.h"
#include "btf/btf_reference.h"
#include "demo_pipe.h"
#include "core/internal.h"
#include "test_vk_common.h"

#include <math.h>
#include <string.h>

#ifndef BTF_GOLDEN_DIR
#error "BTF_GOLDEN_DIR must name tests/golden"
#endif

#define SIZE    128
#define TEX     32
#define SLICES  256
#define STACKS  128
#define FOV_DEG 38.0f
#define EYE     3.4f

/* TOLERANCE.md: per channel, on the 8-bit sRGB codes of the tone-mapped image. */
#define GOLDEN_CODES 3     /* allowed difference */
#define GOLDEN_SHARE 0.005 /* share of pixels allowed above it */

typedef struct fixture {
    demo_gpu gpu;
    demo_target target;
    btf_vk_context *ctx;
    btf_material mat;
    btf_vk_material *gm;
    btf_interp_tables tables;
    demo_mesh sphere, patch;
    demo_buffer svb, sib, pvb, pib;
    vk_test_messages msgs;
    char *dir;
    int regenerate;
    int regenerated;
} fixture;

static fixture fx;

typedef struct scene {
    const char *name;
    float camera[2]; /* theta, phi (demo_direction) */
    int n_lights;
    btf_vk_light lights[2];
    uint32_t variant;
} scene;

#define DIR_LIGHT(e0, e1, e2)                                                                      \
    {                                                                                              \
        BTF_VK_LIGHT_DIRECTIONAL, {0, 0, 0}, {                                                     \
            e0, e1, e2                                                                             \
        }                                                                                          \
    }

static float eye[3], fwd[3], side[3], upv[3];

static void normalize3(float v[3]) {
    float l = sqrtf(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    v[0] /= l;
    v[1] /= l;
    v[2] /= l;
}

static float dot3(const float a[3], const float b[3]) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void cross3(const float a[3], const float b[3], float out[3]) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

static void set_light(btf_vk_light *l, float theta, float phi) {
    demo_direction(theta, phi, l->position);
}

typedef struct draw_ctx {
    btf_vk_draw_info d;
} draw_ctx;

static int record(void *user, VkCommandBuffer cmd) {
    draw_ctx *c = user;
    return btf_vk_cmd_draw(fx.ctx, cmd, fx.gm, &c->d) == BTF_VK_SUCCESS ? 0 : 1;
}

/* The demo's camera: at EYE along (theta, phi), looking at the origin. */
static void camera_for(const scene *s, btf_vk_draw_info *d) {
    float dir[3];
    demo_direction(s->camera[0], s->camera[1], dir);
    for (int i = 0; i < 3; i++)
        eye[i] = EYE * dir[i];
    float up[3] = {0.0f, 1.0f, 0.0f}, origin[3] = {0, 0, 0};
    float view[16], proj[16];
    demo_mat4_look_at(eye, origin, up, view);
    demo_mat4_perspective(FOV_DEG, 1.0f, 0.5f, 10.0f, proj);
    demo_mat4_mul(proj, view, d->clip_from_object);
    demo_mat4_identity(d->world_from_object);
    memcpy(d->camera_position, eye, sizeof eye);
    /* The same basis demo_mat4_look_at builds, for the CPU rays. */
    for (int i = 0; i < 3; i++)
        fwd[i] = -eye[i];
    normalize3(fwd);
    cross3(fwd, up, side);
    normalize3(side);
    cross3(side, fwd, upv);
}

static void render_scene(const scene *s, float *rgba) {
    draw_ctx c;
    memset(&c, 0, sizeof c);
    camera_for(s, &c.d);
    c.d.vertex_buffer = fx.svb.buffer;
    c.d.index_buffer = fx.sib.buffer;
    c.d.index_type = VK_INDEX_TYPE_UINT32;
    c.d.count = fx.sphere.n_indices;
    c.d.uv_scale[0] = 4.0f; /* u runs around 2 pi: twice the tiles of v */
    c.d.uv_scale[1] = 2.0f;
    c.d.lights = s->lights;
    c.d.light_count = (uint32_t)s->n_lights;
    c.d.variant = s->variant;
    btf_vk_frame_begin(fx.ctx);
    const float clear[4] = {0, 0, 0, 0};
    assert_int_equal(demo_target_render(&fx.gpu, &fx.target, clear, record, &c, rgba), 0);
    assert_int_equal(fx.gpu.messages, 0);
}

static unsigned char code_of(float linear) {
    float t = linear > 0.0f ? 1.0f - expf(-1.6f * linear) : 0.0f; /* btf-demo's tone map */
    return (unsigned char)(btf_linear_to_srgb(t) * 255.0f + 0.5f);
}

static int write_png(const char *path, const float *rgb, btf_colorspace cs) {
    btf_error err;
    btf_image_write_info wi = {.path = path,
                               .width = SIZE,
                               .height = SIZE,
                               .channels = 3,
                               .pixels = rgb,
                               .bits = 8,
                               .colorspace = cs};
    if (btf_image_write_png(&wi, &err) != BTF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    return 0;
}

/* The render as the golden stores it: tone-mapped, sRGB 8-bit codes. */
static void encode(const float *rgba, unsigned char *codes) {
    for (size_t i = 0; i < (size_t)SIZE * SIZE; i++)
        for (int c = 0; c < 3; c++)
            codes[3 * i + (size_t)c] = code_of(rgba[4 * i + (size_t)c]);
}

/* Difference image: |a - b| x 16 in grey, pixels over the tolerance in red. */
static void save_difference(const char *name, const unsigned char *a, const unsigned char *b) {
    static float diff[SIZE * SIZE * 3];
    for (size_t i = 0; i < (size_t)SIZE * SIZE; i++) {
        int worst = 0;
        for (int c = 0; c < 3; c++) {
            int d = abs((int)a[3 * i + (size_t)c] - (int)b[3 * i + (size_t)c]);
            worst = d > worst ? d : worst;
        }
        float g = fminf(1.0f, (float)worst * 16.0f / 255.0f);
        diff[3 * i] = worst > GOLDEN_CODES ? 1.0f : g;
        diff[3 * i + 1] = worst > GOLDEN_CODES ? 0.0f : g;
        diff[3 * i + 2] = worst > GOLDEN_CODES ? 0.0f : g;
    }
    char file[256];
    snprintf(file, sizeof file, "%s-diff.png", name);
    char *path = btf_test_path(fx.dir, file);
    if (write_png(path, diff, BTF_COLORSPACE_LINEAR) == 0)
        printf("    difference image: %s\n", path);
    free(path);
}

static void check_golden(const scene *s, const float *rgba) {
    static unsigned char got[SIZE * SIZE * 3], want[SIZE * SIZE * 3];
    static float rgb[SIZE * SIZE * 3];
    encode(rgba, got);
    char file[256];
    snprintf(file, sizeof file, "%s/%s.png", BTF_GOLDEN_DIR, s->name);
    btf_image img;
    btf_error err;
    /* LINEAR: the stored codes / 255, not decoded. */
    btf_image_load_info li = {.path = file, .colorspace = BTF_COLORSPACE_LINEAR};
    int have = btf_image_load(&li, &img, &err) == BTF_OK;
    if (have && (img.width != SIZE || img.height != SIZE)) {
        btf_image_free(&img);
        have = 0;
    }
    if (have) {
        for (size_t i = 0; i < (size_t)SIZE * SIZE * 3; i++)
            want[i] = (unsigned char)lrintf(img.pixels[i] * 255.0f);
        btf_image_free(&img);
    }
    int over = 0, worst = 0;
    if (have) {
        for (size_t i = 0; i < (size_t)SIZE * SIZE; i++) {
            int w = 0;
            for (int c = 0; c < 3; c++) {
                int d = abs((int)got[3 * i + (size_t)c] - (int)want[3 * i + (size_t)c]);
                w = d > w ? d : w;
            }
            over += w > GOLDEN_CODES;
            worst = w > worst ? w : worst;
        }
    }
    int ok = have && over <= (int)(GOLDEN_SHARE * SIZE * SIZE);
    printf("  %-22s golden: %s, max %d codes, %d pixels over %d codes (allowed %d)\n", s->name,
           have ? "compared" : "MISSING", worst, over, GOLDEN_CODES,
           (int)(GOLDEN_SHARE * SIZE * SIZE));
    if (fx.regenerate || !ok) {
        char actual[256];
        snprintf(actual, sizeof actual, "%s-actual.png", s->name);
        char *path = btf_test_path(fx.dir, actual);
        for (size_t i = 0; i < (size_t)SIZE * SIZE * 3; i++) {
            float l = rgba[(i / 3) * 4 + i % 3];
            rgb[i] = l > 0.0f ? 1.0f - expf(-1.6f * l) : 0.0f;
        }
        assert_int_equal(write_png(path, rgb, BTF_COLORSPACE_SRGB), 0);
        printf("    render: %s\n", path);
        free(path);
        if (have)
            save_difference(s->name, got, want);
        if (fx.regenerate) {
            assert_int_equal(write_png(file, rgb, BTF_COLORSPACE_SRGB), 0);
            printf("    regenerated %s\n", file);
            ++fx.regenerated;
            return;
        }
    }
    if (!have)
        fail_msg("%s missing: run tests/golden/regenerate", file);
    assert_true(ok);
}

/* ---- the CPU reference on the same triangles ---- */

static unsigned reference_flags(uint32_t variant) {
    unsigned f = 0;
    if (variant & BTF_VK_VARIANT_NO_REMAP)
        f |= BTF_REFERENCE_NO_REMAP;
    if (variant & BTF_VK_VARIANT_NEAREST_VIEW)
        f |= BTF_REFERENCE_NEAREST_VIEW;
    if (variant & BTF_VK_VARIANT_NEAREST_LIGHT)
        f |= BTF_REFERENCE_NEAREST_LIGHT;
    if (variant & BTF_VK_VARIANT_EXACT)
        f |= BTF_REFERENCE_WALK;
    return f;
}

/* Ray against one triangle of the mesh (Moller-Trumbore); barycentrics out. */
static int hit_triangle(const float o[3], const float d[3], const btf_vk_vertex *a,
                        const btf_vk_vertex *b, const btf_vk_vertex *c, float *t, float *bu,
                        float *bv) {
    float e1[3], e2[3], p[3], q[3], s[3];
    for (int i = 0; i < 3; i++) {
        e1[i] = b->position[i] - a->position[i];
        e2[i] = c->position[i] - a->position[i];
        s[i] = o[i] - a->position[i];
    }
    cross3(d, e2, p);
    float det = dot3(e1, p);
    if (fabsf(det) < 1e-12f)
        return 0;
    float inv = 1.0f / det;
    float u = dot3(s, p) * inv;
    if (u < -1e-6f || u > 1.0f + 1e-6f)
        return 0;
    cross3(s, e1, q);
    float v = dot3(d, q) * inv;
    if (v < -1e-6f || u + v > 1.0f + 1e-6f)
        return 0;
    float tt = dot3(e2, q) * inv;
    if (tt <= 0.0f)
        return 0;
    *t = tt;
    *bu = u;
    *bv = v;
    return 1;
}

/* The surface under pixel (i, j): the tessellated sphere's triangle, its
 * attributes interpolated at the hit point (what perspective-correct
 * rasterisation interpolates). 0 when the ray misses or grazes. */
static int surface_at(int i, int j, float p[3], float n[3], float tan4[4], float uv[2]) {
    float th = tanf(0.5f * FOV_DEG * 3.14159265f / 180.0f);
    float nx = (2.0f * (float)i + 1.0f) / SIZE - 1.0f, ny = (2.0f * (float)j + 1.0f) / SIZE - 1.0f;
    float d[3];
    for (int k = 0; k < 3; k++)
        d[k] = nx * th * side[k] - ny * th * upv[k] + fwd[k];
    normalize3(d);
    /* The unit sphere first, to find which quads to try. */
    float b = dot3(eye, d), c = dot3(eye, eye) - 1.0f, disc = b * b - c;
    if (disc <= 0.0f)
        return 0;
    float t0 = -b - sqrtf(disc);
    float q[3] = {eye[0] + t0 * d[0], eye[1] + t0 * d[1], eye[2] + t0 * d[2]};
    float theta = acosf(fmaxf(-1.0f, fminf(1.0f, q[1])));
    float phi = atan2f(-q[2], q[0]);
    if (phi < 0.0f)
        phi += 2.0f * 3.14159265f;
    int qi = (int)(phi / (2.0f * 3.14159265f) * SLICES), qj = (int)(theta / 3.14159265f * STACKS);
    float best = INFINITY;
    const btf_vk_vertex *va = NULL, *vb = NULL, *vc = NULL;
    float bu = 0, bv = 0;
    for (int dj = -1; dj <= 1; dj++) {
        int jj = qj + dj;
        if (jj < 0 || jj >= STACKS)
            continue;
        for (int di = -1; di <= 1; di++) {
            int ii = ((qi + di) % SLICES + SLICES) % SLICES;
            uint32_t a0 = (uint32_t)(jj * (SLICES + 1) + ii), b0 = a0 + 1;
            uint32_t c0 = a0 + (uint32_t)(SLICES + 1), d0 = c0 + 1;
            uint32_t tri[2][3] = {{a0, c0, b0}, {b0, c0, d0}};
            for (int k = 0; k < 2; k++) {
                const btf_vk_vertex *x = &fx.sphere.vertices[tri[k][0]];
                const btf_vk_vertex *y = &fx.sphere.vertices[tri[k][1]];
                const btf_vk_vertex *z = &fx.sphere.vertices[tri[k][2]];
                float t, u, v;
                if (hit_triangle(eye, d, x, y, z, &t, &u, &v) && t < best) {
                    best = t;
                    va = x;
                    vb = y;
                    vc = z;
                    bu = u;
                    bv = v;
                }
            }
        }
    }
    if (!va)
        return 0;
    float w0 = 1.0f - bu - bv;
    for (int k = 0; k < 3; k++) {
        p[k] = eye[k] + best * d[k];
        n[k] = w0 * va->normal[k] + bu * vb->normal[k] + bv * vc->normal[k];
        tan4[k] = w0 * va->tangent[k] + bu * vb->tangent[k] + bv * vc->tangent[k];
    }
    tan4[3] = va->tangent[3];
    for (int k = 0; k < 2; k++)
        uv[k] = w0 * va->uv[k] + bu * vb->uv[k] + bv * vc->uv[k];
    normalize3(n);
    float v[3] = {-d[0], -d[1], -d[2]};
    return dot3(n, v) > 0.2f; /* silhouettes: a pixel's footprint spans several texels */
}

static void check_reference(const scene *s, const float *rgba) {
    int covered = 0, tight_fail = 0, nonzero = 0;
    double worst = 0.0, sum = 0.0;
    for (int j = 0; j < SIZE; j++) {
        for (int i = 0; i < SIZE; i++) {
            float p[3], n[3], t[4], uv[2];
            const float *got = rgba + ((size_t)j * SIZE + (size_t)i) * 4;
            if (!surface_at(i, j, p, n, t, uv) || got[3] != 1.0f)
                continue;
            float tn = dot3(n, t);
            for (int k = 0; k < 3; k++)
                t[k] -= n[k] * tn;
            normalize3(t);
            float bt[3];
            cross3(n, t, bt);
            float wo_w[3] = {eye[0] - p[0], eye[1] - p[1], eye[2] - p[2]};
            normalize3(wo_w);
            float wo[3] = {dot3(wo_w, t), dot3(wo_w, bt), dot3(wo_w, n)};
            float want[3] = {0, 0, 0};
            for (int l = 0; l < s->n_lights; l++) {
                float lw[3];
                memcpy(lw, s->lights[l].position, sizeof lw);
                normalize3(lw);
                float wi[3] = {dot3(lw, t), dot3(lw, bt), dot3(lw, n)};
                float c[3];
                btf_error err;
                assert_int_equal(btf_reference_eval(&fx.mat, &fx.tables, uv[0] * 4.0f * TEX,
                                                    uv[1] * 2.0f * TEX, wo, wi,
                                                    reference_flags(s->variant), c, &err),
                                 BTF_OK);
                for (int k = 0; k < 3; k++)
                    want[k] += s->lights[l].intensity[k] * c[k];
            }
            ++covered;
            int ok = 1;
            for (int k = 0; k < 3; k++) {
                double dd = fabs((double)got[k] - (double)want[k]);
                sum += dd;
                worst = dd > worst ? dd : worst;
                ok &= dd <= 1e-3 + 1e-2 * fabs(want[k]);
                nonzero += want[k] > 1e-3f;
            }
            tight_fail += !ok;
        }
    }
    printf("  %-22s cpu reference: %d pixels, mean |gpu-cpu| %.2e, max %.2e, %d outside "
           "1e-3 + 1e-2 |cpu|\n",
           s->name, covered, sum / (3.0 * covered), worst, tight_fail);
    assert_true(covered > SIZE * SIZE / 4);
    assert_true(nonzero > covered); /* not a comparison of two black images */
    /* TOLERANCE.md: 0.5% of the pixels may pick a neighbouring texel or table entry. */
    assert_true(tight_fail * 200 <= covered);
    assert_true(sum / (3.0 * covered) < 1e-4);
}

static void run_scene(const scene *s) {
    static float rgba[SIZE * SIZE * 4];
    render_scene(s, rgba);
    check_golden(s, rgba);
    check_reference(s, rgba);
}

static scene sphere_scene(const char *name, float lt, float lp, uint32_t variant) {
    scene s = {.name = name, .camera = {20.0f, 90.0f}, .n_lights = 1, .variant = variant};
    btf_vk_light l = DIR_LIGHT(1.6f, 1.6f, 1.6f);
    s.lights[0] = l;
    set_light(&s.lights[0], lt, lp);
    return s;
}

static void test_sphere_grazing(void **state) {
    (void)state;
    scene s = sphere_scene("sphere_grazing", 80.0f, 10.0f, BTF_VK_VARIANT_FULL);
    s.camera[0] = 0.0f;
    run_scene(&s);
}

static void test_sphere_head_on(void **state) {
    (void)state;
    scene s = sphere_scene("sphere_head_on", 0.0f, 0.0f, BTF_VK_VARIANT_FULL);
    s.camera[0] = 0.0f;
    run_scene(&s);
}

static void test_sphere_two_lights(void **state) {
    (void)state;
    scene s = sphere_scene("sphere_two_lights", 55.0f, 150.0f, BTF_VK_VARIANT_FULL);
    btf_vk_light l = DIR_LIGHT(0.4f, 0.7f, 1.5f);
    s.lights[1] = l;
    set_light(&s.lights[1], 65.0f, 330.0f);
    s.n_lights = 2;
    run_scene(&s);
}

static void test_sphere_variants(void **state) {
    (void)state;
    static const struct {
        const char *name;
        uint32_t variant;
    } v[] = {
        {"variant_no_remap", BTF_VK_VARIANT_NO_REMAP},
        {"variant_nearest_light", BTF_VK_VARIANT_NEAREST_LIGHT},
        {"variant_nearest_view", BTF_VK_VARIANT_NEAREST_VIEW},
        {"variant_nearest_both", BTF_VK_VARIANT_NEAREST_VIEW | BTF_VK_VARIANT_NEAREST_LIGHT},
        {"variant_exact", BTF_VK_VARIANT_EXACT},
    };
    for (size_t i = 0; i < sizeof v / sizeof v[0]; i++) {
        scene s = sphere_scene(v[i].name, 45.0f, 60.0f, v[i].variant);
        run_scene(&s);
    }
}

/* ---- a compressed material, magnified and minified ----
 * btf_material_compress's output for the scenes' material (K 64, one index
 * map for all views), uploaded with trilinear filtering and the index maps'
 * full mip chain (btf_material_mip_entries: each level's own codebook
 * entries, clusters of its averaged texels): decode, evaluate, then blend when magnified
 * (12 pixels a texel: bilinear between decoded texels, no blocks of one
 * entry), the clustered mip levels when minified (about 5 texels a pixel:
 * no aliasing of single entries). The CPU reference addresses nearest
 * texels without mipmaps, so these scenes have goldens only; the minified
 * one is also scored against its 4 x 4 supersampled level 0, next to the
 * decoded material filtered by the sampler (mipmaps of averaged parameters)
 * and to the compressed material without mipmaps. */
static void render_with(btf_vk_material *m, demo_target *target, const scene *s, float u_tiles,
                        float v_tiles, float *rgba) {
    draw_ctx c;
    memset(&c, 0, sizeof c);
    camera_for(s, &c.d);
    c.d.vertex_buffer = fx.svb.buffer;
    c.d.index_buffer = fx.sib.buffer;
    c.d.index_type = VK_INDEX_TYPE_UINT32;
    c.d.count = fx.sphere.n_indices;
    c.d.uv_scale[0] = u_tiles;
    c.d.uv_scale[1] = v_tiles;
    c.d.lights = s->lights;
    c.d.light_count = (uint32_t)s->n_lights;
    c.d.variant = s->variant;
    btf_vk_material *keep = fx.gm;
    fx.gm = m;
    btf_vk_frame_begin(fx.ctx);
    const float clear[4] = {0, 0, 0, 0};
    assert_int_equal(demo_target_render(&fx.gpu, target, clear, record, &c, rgba), 0);
    fx.gm = keep;
    assert_int_equal(fx.gpu.messages, 0);
}

static void test_compressed_filtering(void **state) {
    (void)state;
    btf_material cm;
    btf_error err;
    btf_compress_info ci = {.codebook_size = 64, .index_views = fx.mat.n_views, .seed = 1};
    assert_int_equal(btf_material_compress(&fx.mat, &ci, &cm, &err), BTF_OK);
    btf_material dm; /* cm decoded into parameter maps */
    assert_int_equal(demo_procedural_material(TEX, TEX, 2, &dm, &err), BTF_OK);
    vk_test_decode_into(&cm, &dm);
    memcpy(dm.poly, cm.poly,
           (size_t)cm.n_views * (size_t)cm.n_lights * 3 * (size_t)(cm.poly_degree + 1) *
               sizeof(float));
    memcpy(dm.poly_range, cm.poly_range,
           (size_t)cm.n_views * (size_t)cm.n_lights * 3 * 2 * sizeof(float));
    btf_vk_material_info mi = {.material = &cm, .format = BTF_VK_PARAM_FLOAT32};
    btf_vk_material *cgm = NULL, *dgm = NULL;
    assert_int_equal(btf_vk_material_create(fx.ctx, &mi, &cgm), BTF_VK_SUCCESS);
    mi.material = &dm;
    assert_int_equal(btf_vk_material_create(fx.ctx, &mi, &dgm), BTF_VK_SUCCESS);

    static float rgba[SIZE * SIZE * 4], twin[SIZE * SIZE * 4];
    scene mag = sphere_scene("compressed_magnified", 45.0f, 60.0f, BTF_VK_VARIANT_FULL);
    render_with(cgm, &fx.target, &mag, 0.5f, 0.25f, rgba);
    check_golden(&mag, rgba);
    scene mini = sphere_scene("compressed_minified", 45.0f, 60.0f, BTF_VK_VARIANT_FULL);
    render_with(cgm, &fx.target, &mini, 32.0f, 16.0f, rgba);
    render_with(dgm, &fx.target, &mini, 32.0f, 16.0f, twin);
    /* What a minified pixel should show: the average of the material's
     * look over its footprint, here the decoded level 0 (which the
     * compressed level 0 equals) rendered 4 x 4 times supersampled. */
    mi.mip_levels = 1;
    btf_vk_material *lgm = NULL, *c1 = NULL;
    assert_int_equal(btf_vk_material_create(fx.ctx, &mi, &lgm), BTF_VK_SUCCESS);
    /* The compressed material without mipmaps: what the mip levels save. */
    static float nomip[SIZE * SIZE * 4];
    mi.material = &cm;
    assert_int_equal(btf_vk_material_create(fx.ctx, &mi, &c1), BTF_VK_SUCCESS);
    render_with(c1, &fx.target, &mini, 32.0f, 16.0f, nomip);
    btf_vk_material_destroy(fx.ctx, c1);
    demo_target big;
    assert_int_equal(demo_target_create(&fx.gpu, 4 * SIZE, 4 * SIZE, &big), 0);
    float *super = malloc((size_t)16 * SIZE * SIZE * 4 * sizeof *super);
    assert_non_null(super);
    render_with(lgm, &big, &mini, 32.0f, 16.0f, super);
    demo_target_destroy(&fx.gpu, &big);
    btf_vk_material_destroy(fx.ctx, lgm);
    double sum = 0.0, sum_twin = 0.0, sum_truth = 0.0, e_c = 0.0, e_twin = 0.0, e_nomip = 0.0;
    for (int j = 0; j < SIZE; j++)
        for (int i = 0; i < SIZE; i++)
            for (int k = 0; k < 3; k++) {
                double t = 0.0;
                for (int y = 0; y < 4; y++)
                    for (int x = 0; x < 4; x++)
                        t += super[((size_t)(4 * j + y) * 4 * SIZE + (size_t)(4 * i + x)) * 4 +
                                   (size_t)k];
                t /= 16.0;
                size_t o = ((size_t)j * SIZE + (size_t)i) * 4 + (size_t)k;
                sum += rgba[o];
                sum_twin += twin[o];
                sum_truth += t;
                e_c += fabs(rgba[o] - t);
                e_twin += fabs(twin[o] - t);
                e_nomip += fabs(nomip[o] - t);
            }
    free(super);
    double n = 3.0 * SIZE * SIZE;
    printf("  minified, against the 4x4-supersampled level 0 (mean %.4f): compressed with "
           "mip-level entries mean %.4f, mean |error| %.5f (without mips %.5f); its decoded "
           "maps with averaged parameter mips mean %.4f, mean |error| %.5f\n",
           sum_truth / n, sum / n, e_c / n, e_nomip / n, sum_twin / n, e_twin / n);
    check_golden(&mini, rgba);
    assert_true(sum_truth > 0.0);
    /* Measured (lavapipe), the filtered variants evaluating the lobes per
     * footprint texel, then blending (so the truth is the exact bilinear
     * filter of the model's output): truth 0.1458; mip-level entries
     * 0.1363, error 0.0329; no mips 0.0391; averaged parameters 0.1368,
     * error 0.0327. Blending the parameters instead (before) gave a darker
     * truth, 0.1388, with mip-level entries 0.1369, error 0.0316, no mips
     * 0.0428, averaged parameters 0.1371, error 0.0311. A mip texel's lobe
     * is still the lobe of averaged parameters, which is darker than the
     * average of its texels' lobes: 6.5% here, what the mip levels cost
     * (integration.md, Minification). The levels' own entries (K / 4^l of
     * them, clusters of the averaged texels) come within 1% of the averaged
     * parameters' error. Held here: the brightness within 8% of the truth
     * and within 2% of the averaged parameters', the error within 1.1 x
     * that of averaged parameters and below level 0's. */
    assert_true(fabs(sum - sum_truth) < 0.08 * sum_truth);
    assert_true(fabs(sum - sum_twin) < 0.02 * sum_twin);
    assert_true(e_c < 1.1 * e_twin);
    assert_true(e_c < e_nomip);
    btf_vk_material_destroy(fx.ctx, cgm);
    btf_vk_material_destroy(fx.ctx, dgm);
    btf_material_free(&cm);
    btf_material_free(&dm);
}

/* ---- a flat patch against the measured images ---- */

static int nearest_dir(const btf_direction *d, int n, float theta, float phi) {
    int best = -1;
    float bd = 1e9f;
    float u[3];
    demo_direction(theta, phi, u);
    for (int i = 0; i < n; i++) {
        float c = 1.0f - (d[i].x * u[0] + d[i].y * u[1] + d[i].z * u[2]);
        if (c < bd) {
            bd = c;
            best = i;
        }
    }
    return best;
}

typedef struct patch_ctx {
    btf_vk_material *gm;
    btf_vk_draw_info d;
    const demo_pipe *raw; /* set: btf-demo's raw-data pipeline draws instead */
} patch_ctx;

static int record_patch(void *user, VkCommandBuffer cmd) {
    patch_ctx *c = user;
    if (c->raw) {
        demo_pipe_record(c->raw, cmd, &c->d);
        return 0;
    }
    return btf_vk_cmd_draw(fx.ctx, cmd, c->gm, &c->d) == BTF_VK_SUCCESS ? 0 : 1;
}

/* The patch's draw, head-on from far away (the light is set by the caller). */
static void patch_draw(patch_ctx *pc) {
    static const float clip[16] = {1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0.5f, 1};
    memset(&pc->d, 0, sizeof pc->d);
    pc->d.vertex_buffer = fx.pvb.buffer;
    pc->d.index_buffer = fx.pib.buffer;
    pc->d.index_type = VK_INDEX_TYPE_UINT32;
    pc->d.count = fx.patch.n_indices;
    memcpy(pc->d.clip_from_object, clip, sizeof clip);
    demo_mat4_identity(pc->d.world_from_object);
    /* Far along +z: every pixel sees the patch within 1e-4 rad of head-on. */
    pc->d.camera_position[2] = 1.0e4f;
}

/* MAE sums of the GPU and of the model against the measured image, with the
 * remap ([0]) and without it ([1]). */
typedef struct patch_errors {
    double e_gpu[2], e_model[2], mean_data;
    int worse; /* values where the GPU is off the model by more than 2e-3 */
} patch_errors;

static patch_errors score_variants(patch_ctx *pc, const btf_material *m, const btf_view_data *vd,
                                   int view, int light, int dlight, const btf_vk_light *L) {
    patch_errors pe = {{0, 0}, {0, 0}, 0.0, 0};
    double *e_gpu = pe.e_gpu, *e_model = pe.e_model;
    for (int variant = 0; variant < 2; variant++) {
        pc->d.variant = BTF_VK_VARIANT_EXACT | (variant ? BTF_VK_VARIANT_NO_REMAP : 0u);
        static float rgba[SIZE * SIZE * 4];
        btf_vk_frame_begin(fx.ctx);
        const float clear[4] = {0, 0, 0, 0};
        assert_int_equal(demo_target_render(&fx.gpu, &fx.target, clear, record_patch, pc, rgba), 0);
        for (int j = 0; j < SIZE; j++) {
            for (int i = 0; i < SIZE; i++) {
                int tx = i * m->width / SIZE, ty = j * m->height / SIZE;
                int t = ty * m->width + tx;
                for (int c = 0; c < 3; c++) {
                    float got = rgba[((size_t)j * SIZE + (size_t)i) * 4 + (size_t)c];
                    float meas = vd->samples[((size_t)t * 3 + (size_t)c) * (size_t)vd->n_lights +
                                             (size_t)dlight];
                    float model =
                        variant
                            ? btf_reference_eval_view(
                                  m, view, t, c,
                                  (const float[3]){L->position[0], L->position[1], L->position[2]},
                                  (const int[3]){light, -1, -1}, (const float[3]){1.0f, 0.0f, 0.0f},
                                  BTF_REFERENCE_NO_REMAP)
                            : btf_reference_eval_measured(m, view, light, t, c);
                    double eg = fabs((double)got - meas), em = fabs((double)model - meas);
                    e_gpu[variant] += eg;
                    e_model[variant] += em;
                    if (!variant)
                        pe.mean_data += meas;
                    pe.worse += eg > em + 2e-3;
                }
            }
        }
        assert_int_equal(fx.gpu.messages, 0);
    }
    return pe;
}

/* btf-demo --mode raw with the nearest view and light, drawn with the
 * patch's draw: the largest difference to the measured image. */
static double raw_worst_error(patch_ctx *pc, demo_pipe *raw, const btf_material *m,
                              const btf_view_data *vd, int dlight) {
    pc->raw = raw;
    assert_int_equal(demo_pipe_update(&fx.gpu, raw, &pc->d), 0);
    static float rgba[SIZE * SIZE * 4];
    const float clear[4] = {0, 0, 0, 0};
    assert_int_equal(demo_target_render(&fx.gpu, &fx.target, clear, record_patch, pc, rgba), 0);
    pc->raw = NULL;
    double raw_worst = 0.0;
    for (int j = 0; j < SIZE; j++) {
        for (int i = 0; i < SIZE; i++) {
            int t = (j * m->height / SIZE) * m->width + i * m->width / SIZE;
            for (int c = 0; c < 3; c++) {
                double d = fabs((double)rgba[((size_t)j * SIZE + (size_t)i) * 4 + (size_t)c] -
                                vd->samples[((size_t)t * 3 + (size_t)c) * (size_t)vd->n_lights +
                                            (size_t)dlight]);
                raw_worst = d > raw_worst ? d : raw_worst;
            }
        }
    }
    return raw_worst;
}

/* A 16 x 16 synthetic wool BTF fitted by `btf fit`, drawn as a patch that
 * fills the target, seen head-on from far away (the measured view at
 * theta 0) under a directional light at a measured light direction, with
 * the exact (triangle walk) weights: each pixel must be the dataset's
 * image at that view and light up to the model's own error there. */
static void test_patch_matches_dataset(void **state) {
    (void)state;
    const char *cli = btf_test_cli();
    char *data = btf_test_path(fx.dir, "wool16");
    char *mpath = btf_test_path(fx.dir, "wool16.exr");
    assert_int_equal(btf_test_system("'%s' synth --material wool --size 16 --out '%s' --threads 2 "
                                     "--quiet",
                                     cli, data),
                     0);
    assert_int_equal(btf_test_system("'%s' fit '%s' -o '%s' --threads 2 --precision float -q > "
                                     "/dev/null",
                                     cli, data, mpath),
                     0);
    btf_material m;
    btf_error err;
    btf_material_read_info ri = {.path = mpath};
    assert_int_equal(btf_material_read(&ri, &m, &err), BTF_OK);
    btf_vk_material_info mi = {.material = &m,
                               .format = BTF_VK_PARAM_FLOAT32,
                               .filter = BTF_VK_FILTER_NEAREST,
                               .mip_levels = 1};
    patch_ctx pc;
    memset(&pc, 0, sizeof pc);
    assert_int_equal(btf_vk_material_create(fx.ctx, &mi, &pc.gm), BTF_VK_SUCCESS);
    btf_dataset *ds;
    btf_dataset_open_info oi = {.path = data};
    assert_int_equal(btf_dataset_open(&oi, &ds, &err), BTF_OK);

    int view = nearest_dir(m.view_dirs, m.n_views, 0.0f, 0.0f);
    int dview = -1;
    for (int v = 0; v < m.n_views; v++) {
        const btf_direction *d = btf_dataset_view_dir(ds, v);
        if (d->z > 0.9999f)
            dview = v;
    }
    assert_true(view >= 0 && dview >= 0);
    btf_view_data vd;
    assert_int_equal(btf_dataset_load_view(ds, dview, &vd, &err), BTF_OK);
    demo_pipe raw;
    demo_raw_info rinfo = {.dataset = data, .threads = 2};
    if (demo_raw_create(&fx.gpu, fx.target.pass, &rinfo, &raw) != 0)
        fail_msg("raw pipeline: %s", fx.gpu.error);

    static const float light_angles[][2] = {{45.0f, 60.0f}, {75.0f, 195.0f}, {15.0f, 300.0f}};
    for (size_t li = 0; li < sizeof light_angles / sizeof light_angles[0]; li++) {
        int light = nearest_dir(m.light_dirs, m.n_lights, light_angles[li][0], light_angles[li][1]);
        int dlight = -1;
        for (int l = 0; l < vd.n_lights; l++) {
            const btf_direction *a = &vd.light_dirs[l], *b = &m.light_dirs[light];
            if (a->x * b->x + a->y * b->y + a->z * b->z > 0.99999f)
                dlight = l;
        }
        assert_true(light >= 0 && dlight >= 0);
        patch_draw(&pc);
        btf_vk_light L = {BTF_VK_LIGHT_DIRECTIONAL,
                          {m.light_dirs[light].x, m.light_dirs[light].y, m.light_dirs[light].z},
                          {1.0f, 1.0f, 1.0f}};
        pc.d.lights = &L;
        pc.d.light_count = 1;
        patch_errors pe = score_variants(&pc, &m, &vd, view, light, dlight, &L);
        const double *e_gpu = pe.e_gpu, *e_model = pe.e_model, mean_data = pe.mean_data;
        const int worse = pe.worse;
        double n = 3.0 * SIZE * SIZE;
        printf("  patch, light %2.0f/%3.0f: MAE against the measured image: gpu %.4f (model's own "
               "%.4f), lafortune only: gpu %.4f (model's own %.4f); mean measured %.3f; %d values "
               "off the model by > 2e-3\n",
               (double)light_angles[li][0], (double)light_angles[li][1], e_gpu[0] / n,
               e_model[0] / n, e_gpu[1] / n, e_model[1] / n, mean_data / n, worse);
        assert_true(mean_data / n > 0.02);  /* a lit image, not black */
        assert_true(e_model[0] / n < 0.05); /* the fit itself is sane */
        assert_true(e_gpu[0] <= e_model[0] * 1.01 + 1e-4 * n);
        assert_true(e_gpu[1] <= e_model[1] * 1.01 + 1e-4 * n);
        assert_int_equal(worse, 0);
        /* At measured lights the remap must help (the paper's claim, true of this fit). */
        assert_true(e_model[0] < e_model[1]);

        /* btf-demo --mode raw with the nearest view and light: the measured
         * image itself, to the sampler's sRGB decode of the same 8-bit codes. */
        double raw_worst = raw_worst_error(&pc, &raw, &m, &vd, dlight);
        printf("  patch, light %2.0f/%3.0f: raw mode against the measured image: max %.2e\n",
               (double)light_angles[li][0], (double)light_angles[li][1], raw_worst);
        assert_true(raw_worst < 2e-3);
        assert_int_equal(fx.gpu.messages, 0);
    }
    demo_pipe_destroy(&fx.gpu, &raw);
    btf_view_data_free(&vd);
    btf_dataset_close(ds);
    btf_vk_material_destroy(fx.ctx, pc.gm);
    btf_material_free(&m);
    free(data);
    free(mpath);
}

static int setup(void **state) {
    (void)state;
    btf_error err;
    if (demo_procedural_material(TEX, TEX, 2, &fx.mat, &err) != BTF_OK ||
        btf_reference_tables_create(&fx.mat, 0, &fx.tables, &err) != BTF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    if (demo_target_create(&fx.gpu, SIZE, SIZE, &fx.target) != 0 ||
        demo_mesh_sphere(SLICES, STACKS, &fx.sphere) != 0 || demo_mesh_patch(&fx.patch) != 0 ||
        demo_buffer_create(&fx.gpu, VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, fx.sphere.vertices,
                           fx.sphere.n_vertices * sizeof *fx.sphere.vertices, &fx.svb) != 0 ||
        demo_buffer_create(&fx.gpu, VK_BUFFER_USAGE_INDEX_BUFFER_BIT, fx.sphere.indices,
                           fx.sphere.n_indices * sizeof *fx.sphere.indices, &fx.sib) != 0 ||
        demo_buffer_create(&fx.gpu, VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, fx.patch.vertices,
                           fx.patch.n_vertices * sizeof *fx.patch.vertices, &fx.pvb) != 0 ||
        demo_buffer_create(&fx.gpu, VK_BUFFER_USAGE_INDEX_BUFFER_BIT, fx.patch.indices,
                           fx.patch.n_indices * sizeof *fx.patch.indices, &fx.pib) != 0) {
        fprintf(stderr, "%s\n", fx.gpu.error);
        return 1;
    }
    btf_vk_init_info ii = demo_gpu_init_info(&fx.gpu);
    ii.render_pass = fx.target.pass;
    ii.message = vk_test_on_message;
    ii.message_user = &fx.msgs;
    if (btf_vk_context_create(&ii, &fx.ctx) != BTF_VK_SUCCESS)
        return 1;
    btf_vk_material_info mi = {.material = &fx.mat,
                               .format = BTF_VK_PARAM_FLOAT32,
                               .filter = BTF_VK_FILTER_NEAREST,
                               .mip_levels = 1};
    if (btf_vk_material_create(fx.ctx, &mi, &fx.gm) != BTF_VK_SUCCESS)
        return 1;
    return 0;
}

static int teardown(void **state) {
    (void)state;
    btf_vk_material_destroy(fx.ctx, fx.gm);
    btf_vk_context_destroy(fx.ctx);
    demo_buffer_destroy(&fx.gpu, &fx.svb);
    demo_buffer_destroy(&fx.gpu, &fx.sib);
    demo_buffer_destroy(&fx.gpu, &fx.pvb);
    demo_buffer_destroy(&fx.gpu, &fx.pib);
    demo_mesh_free(&fx.sphere);
    demo_mesh_free(&fx.patch);
    demo_target_destroy(&fx.gpu, &fx.target);
    demo_gpu_destroy(&fx.gpu);
    btf_interp_tables_free(&fx.tables);
    btf_material_free(&fx.mat);
    if (fx.gpu.messages != 0 || fx.msgs.errors != 0) {
        fprintf(stderr, "%d validation messages, %d libbtf_vk errors\n", fx.gpu.messages,
                fx.msgs.errors);
        return 1;
    }
    return 0;
}

int main(void) {
    vk_test_gpu(&fx.gpu, "vk_golden");
    const char *regen = getenv("BTF_GOLDEN_REGENERATE");
    fx.regenerate = regen && *regen && strcmp(regen, "0") != 0;
    fx.dir = btf_test_dir("vk_golden");
    printf("vk_golden: goldens in %s, renders and differences on failure in %s\n", BTF_GOLDEN_DIR,
           fx.dir);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sphere_grazing),        cmocka_unit_test(test_sphere_head_on),
        cmocka_unit_test(test_sphere_two_lights),     cmocka_unit_test(test_sphere_variants),
        cmocka_unit_test(test_patch_matches_dataset), cmocka_unit_test(test_compressed_filtering),
    };
    int rc = cmocka_run_group_tests(tests, setup, teardown);
    if (fx.regenerate)
        printf("vk_golden: regenerated %d goldens\n", fx.regenerated);
    free(fx.dir);
    return rc;
}
