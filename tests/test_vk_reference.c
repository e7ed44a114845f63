/* GPU against CPU: flat patches rendered by libbtf_vk on the device, every
 * pixel compared with btf_reference_eval at the same texel and directions.
 *
 * Tolerance policy (both are floats, linear values around 0..1):
 *   per channel |gpu - cpu| <= 1e-4 + 1e-3 * |cpu| on at least 99.5% of the
 *   covered pixels, and <= 0.05 + 0.1 * |cpu| on all of them.
 * Why: the shader and the reference do the same float operations, but the
 * GPU's pow/normalize differ in the last bits (lavapipe uses LLVM's fast
 * math, as GPUs do; measured on lavapipe: max 2e-6 absolute), and other
 * devices' pow is allowed a few ulp more. Where a view
 * or light direction lies within rounding of a lookup-table texel edge the
 * two may pick neighbouring table entries; their weights differ by one
 * texel's worth of gradient, which the loose bound covers and the share
 * keeps rare. The measured worst case is printed per scene. */
#include "btf/btf_reference.h"
#include "test_vk_common.h"

#include <math.h>
#include <string.h>

#define W   64 /* render size: 2x2 pixels per texel of the 32x32 material */
#define H   64
#define TEX 32

typedef struct fixture {
    demo_gpu gpu;
    demo_target target;
    btf_vk_context *ctx;
    btf_material mat;
    btf_vk_material *gm;
    btf_interp_tables tables;
    demo_mesh patch;
    demo_buffer vb, ib;
    vk_test_messages msgs;
} fixture;

static fixture fx;

typedef struct scene {
    float world_from_object[16];
    float camera[3];
    btf_vk_light lights[2];
    uint32_t light_count;
    uint32_t variant;
    btf_vk_draw_info draw;
} scene;

static int record(void *user, VkCommandBuffer cmd) {
    scene *s = user;
    btf_vk_result r = btf_vk_cmd_draw(fx.ctx, cmd, fx.gm, &s->draw);
    return r == BTF_VK_SUCCESS ? 0 : 1;
}

static void transform_point(const float m[16], const float p[3], float out[3]) {
    for (int r = 0; r < 3; r++)
        out[r] = m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r];
}

static void transform_dir(const float m[16], const float d[3], float out[3]) {
    for (int r = 0; r < 3; r++)
        out[r] = m[r] * d[0] + m[4 + r] * d[1] + m[8 + r] * d[2];
}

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

/* Inverse transpose of the 3x3 part applied to n (cofactor matrix; the
 * scale of the result does not matter, it is normalised). */
static void normal_dir(const float m[16], const float n[3], float out[3]) {
    float c0[3] = {m[0], m[1], m[2]}, c1[3] = {m[4], m[5], m[6]}, c2[3] = {m[8], m[9], m[10]};
    float r0[3], r1[3], r2[3];
    cross3(c1, c2, r0);
    cross3(c2, c0, r1);
    cross3(c0, c1, r2);
    for (int i = 0; i < 3; i++)
        out[i] = r0[i] * n[0] + r1[i] * n[1] + r2[i] * n[2];
    normalize3(out);
}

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

/* The CPU value of pixel (i, j): the patch point under its centre, its
 * frame, the directions, the reference evaluator, the lights' irradiance. */
static void expected_pixel(const scene *s, int i, int j, float rgb[3]) {
    float x = -1.0f + (2.0f * (float)i + 1.0f) / W, y = 1.0f - (2.0f * (float)j + 1.0f) / H;
    float u = (x + 1.0f) * 0.5f, v = (1.0f - y) * 0.5f;
    float p_obj[3] = {x, y, 0.0f}, p[3];
    transform_point(s->world_from_object, p_obj, p);
    float n_obj[3] = {0, 0, 1}, t_obj[3] = {1, 0, 0}, n[3], t[3], b[3];
    normal_dir(s->world_from_object, n_obj, n);
    transform_dir(s->world_from_object, t_obj, t);
    float tn = dot3(n, t);
    for (int k = 0; k < 3; k++)
        t[k] -= n[k] * tn;
    normalize3(t);
    cross3(n, t, b);
    float wo_w[3] = {s->camera[0] - p[0], s->camera[1] - p[1], s->camera[2] - p[2]};
    normalize3(wo_w);
    float wo[3] = {dot3(wo_w, t), dot3(wo_w, b), dot3(wo_w, n)};
    rgb[0] = rgb[1] = rgb[2] = 0.0f;
    for (uint32_t l = 0; l < s->light_count; l++) {
        const btf_vk_light *L = &s->lights[l];
        float e[3] = {L->intensity[0], L->intensity[1], L->intensity[2]}, lw[3];
        if (L->type == BTF_VK_LIGHT_DIRECTIONAL) {
            memcpy(lw, L->position, sizeof lw);
        } else {
            for (int k = 0; k < 3; k++)
                lw[k] = L->position[k] - p[k];
            float d2 = dot3(lw, lw);
            for (int k = 0; k < 3; k++)
                e[k] /= d2;
        }
        normalize3(lw);
        float wi[3] = {dot3(lw, t), dot3(lw, b), dot3(lw, n)};
        float c[3];
        btf_error err;
        assert_int_equal(btf_reference_eval(&fx.mat, &fx.tables, u * TEX, v * TEX, wo, wi,
                                            reference_flags(s->variant), c, &err),
                         BTF_OK);
        for (int k = 0; k < 3; k++)
            rgb[k] += e[k] * c[k];
    }
}

static void scene_init(scene *s, uint32_t variant) {
    memset(s, 0, sizeof *s);
    /* A rotated, non-uniformly scaled, translated patch: exercises the
     * normal matrix and the tangent frame, not just the identity. */
    float c = cosf(0.6f), sn = sinf(0.6f);
    float rot[16] = {c, sn, 0, 0, -sn, c, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    float tilt[16] = {1, 0,           0,          0, 0, cosf(0.3f), sinf(0.3f), 0,
                      0, -sinf(0.3f), cosf(0.3f), 0, 0, 0,          0,          1};
    float scale[16] = {1.5f, 0, 0, 0, 0, 0.8f, 0, 0, 0, 0, 1, 0, 0.2f, -0.1f, 0.3f, 1};
    float tmp[16];
    demo_mat4_mul(rot, scale, tmp);
    demo_mat4_mul(tilt, tmp, s->world_from_object);
    s->camera[0] = 0.7f;
    s->camera[1] = -1.1f;
    s->camera[2] = 2.6f;
    s->variant = variant;
    s->draw.vertex_buffer = fx.vb.buffer;
    s->draw.index_buffer = fx.ib.buffer;
    s->draw.index_type = VK_INDEX_TYPE_UINT32;
    s->draw.count = fx.patch.n_indices;
    /* Clip space straight from the object: the patch fills the target
     * (object y up = image up), independent of the world used for shading. */
    float clip[16] = {1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0.5f, 1};
    memcpy(s->draw.clip_from_object, clip, sizeof clip);
    memcpy(s->draw.world_from_object, s->world_from_object, sizeof s->world_from_object);
    memcpy(s->draw.camera_position, s->camera, sizeof s->camera);
    s->draw.variant = variant;
}

static void add_light(scene *s, btf_vk_light_type type, float x, float y, float z, float e) {
    btf_vk_light *l = &s->lights[s->light_count++];
    l->type = type;
    l->position[0] = x;
    l->position[1] = y;
    l->position[2] = z;
    l->intensity[0] = e;
    l->intensity[1] = 0.9f * e;
    l->intensity[2] = 0.8f * e;
    s->draw.lights = s->lights;
    s->draw.light_count = s->light_count;
}

static void compare(const char *name, scene *s) {
    static float rgba[W * H * 4];
    const float clear[4] = {0, 0, 0, 0};
    assert_int_equal(demo_target_render(&fx.gpu, &fx.target, clear, record, s, rgba), 0);
    int loose = 0, tight_fail = 0, covered = 0, nonzero = 0;
    double worst = 0.0, sum_abs = 0.0;
    for (int j = 0; j < H; j++) {
        for (int i = 0; i < W; i++) {
            float want[3];
            expected_pixel(s, i, j, want);
            const float *got = rgba + ((size_t)j * W + (size_t)i) * 4;
            assert_true(got[3] == 1.0f); /* the patch covers every pixel */
            ++covered;
            int tight_ok = 1;
            for (int k = 0; k < 3; k++) {
                assert_true(isfinite(got[k]));
                double d = fabs((double)got[k] - (double)want[k]);
                sum_abs += d;
                worst = d > worst ? d : worst;
                if (d > 1e-4 + 1e-3 * fabs(want[k]))
                    tight_ok = 0;
                if (d > 0.05 + 0.1 * fabs(want[k]))
                    ++loose;
                nonzero += want[k] > 1e-3f;
            }
            tight_fail += !tight_ok;
        }
    }
    printf("  %-28s max |gpu-cpu| %.2e, mean %.2e, %d of %d pixels outside the tight bound\n", name,
           worst, sum_abs / (3.0 * covered), tight_fail, covered);
    assert_int_equal(loose, 0);
    assert_true(tight_fail * 1000 <= covered * 5);
    /* A comparison of two black images would prove nothing. */
    assert_true(nonzero > covered);
    assert_int_equal(fx.gpu.messages, 0);
}

static void test_directional_all_variants(void **state) {
    (void)state;
    static const struct {
        uint32_t variant;
        const char *name;
    } variants[] = {
        {BTF_VK_VARIANT_FULL, "full model"},
        {BTF_VK_VARIANT_NO_REMAP, "no remap (lafortune)"},
        {BTF_VK_VARIANT_NEAREST_VIEW, "nearest view"},
        {BTF_VK_VARIANT_NEAREST_LIGHT, "nearest light"},
        {BTF_VK_VARIANT_NEAREST_VIEW | BTF_VK_VARIANT_NEAREST_LIGHT, "nearest view + light"},
        {BTF_VK_VARIANT_EXACT, "exact (triangle walk)"},
        {BTF_VK_VARIANT_EXACT | BTF_VK_VARIANT_NO_REMAP, "exact, no remap"},
        {BTF_VK_VARIANT_EXACT | BTF_VK_VARIANT_NEAREST_VIEW, "exact, nearest view"},
    };
    for (size_t i = 0; i < sizeof variants / sizeof variants[0]; i++) {
        scene s;
        scene_init(&s, variants[i].variant);
        add_light(&s, BTF_VK_LIGHT_DIRECTIONAL, -0.4f, 0.5f, 0.8f, 1.0f);
        compare(variants[i].name, &s);
    }
}

static void test_point_and_two_lights(void **state) {
    (void)state;
    scene s;
    scene_init(&s, BTF_VK_VARIANT_FULL);
    add_light(&s, BTF_VK_LIGHT_POINT, 1.2f, 0.9f, 1.5f, 3.0f);
    compare("point light", &s);
    add_light(&s, BTF_VK_LIGHT_DIRECTIONAL, 0.2f, -0.9f, 0.5f, 0.7f);
    compare("point + grazing directional", &s);
    s.variant = s.draw.variant = BTF_VK_VARIANT_EXACT;
    compare("exact, point + grazing", &s);
}

/* Every lobe count the shader compiles (the group count follows it). */
static void test_lobe_counts(void **state) {
    (void)state;
    btf_material keep_mat = fx.mat;
    btf_vk_material *keep_gm = fx.gm;
    btf_interp_tables keep_tables = fx.tables;
    for (int lobes = 1; lobes <= BTF_MAX_LOBES; lobes += (lobes == 1 ? 2 : 1)) {
        btf_error err;
        assert_int_equal(demo_procedural_material(TEX, TEX, lobes, &fx.mat, &err), BTF_OK);
        assert_int_equal(btf_reference_tables_create(&fx.mat, 0, &fx.tables, &err), BTF_OK);
        btf_vk_material_info mi = {
            .material = &fx.mat, .filter = BTF_VK_FILTER_NEAREST, .mip_levels = 1};
        fx.gm = NULL;
        assert_int_equal(btf_vk_material_create(fx.ctx, &mi, &fx.gm), BTF_VK_SUCCESS);
        char name[32];
        snprintf(name, sizeof name, "%d lobes", lobes);
        scene s;
        scene_init(&s, BTF_VK_VARIANT_FULL);
        add_light(&s, BTF_VK_LIGHT_DIRECTIONAL, 0.3f, 0.6f, 0.7f, 1.0f);
        compare(name, &s);
        btf_vk_material_destroy(fx.ctx, fx.gm);
        btf_interp_tables_free(&fx.tables);
        btf_material_free(&fx.mat);
    }
    fx.mat = keep_mat;
    fx.gm = keep_gm;
    fx.tables = keep_tables;
}

/* The shared lobe shape: the procedural material with channel R's lobe
 * directions and exponents in G and B goes up in its compact groups (2 for
 * 1 lobe, 4 for 2, not 4 and 8) and renders as the CPU reference evaluates
 * the material layout. A "shared" material whose channels differ is refused. */
static void test_shared_lobe_shape(void **state) {
    (void)state;
    btf_material keep_mat = fx.mat;
    btf_vk_material *keep_gm = fx.gm;
    btf_interp_tables keep_tables = fx.tables;
    for (int lobes = 1; lobes <= 2; lobes++) {
        btf_error err;
        assert_int_equal(demo_procedural_material(TEX, TEX, lobes, &fx.mat, &err), BTF_OK);
        const size_t np = (size_t)fx.mat.n_params, texels = (size_t)TEX * TEX;
        for (int v = 0; v < fx.mat.n_views; v++)
            for (size_t t = 0; t < texels; t++)
                for (size_t k = 0; k < np; k++)
                    for (size_t c = 1; c < 3 && k % 5 != 0; c++)
                        fx.mat.params[v][(t * 3 + c) * np + k] = fx.mat.params[v][t * 3 * np + k];
        fx.mat.lobe_shape = BTF_LOBE_SHAPE_SHARED;
        assert_int_equal(btf_reference_tables_create(&fx.mat, 0, &fx.tables, &err), BTF_OK);
        btf_vk_material_info mi = {
            .material = &fx.mat, .filter = BTF_VK_FILTER_NEAREST, .mip_levels = 1};
        fx.gm = NULL;
        assert_int_equal(btf_vk_material_create(fx.ctx, &mi, &fx.gm), BTF_VK_SUCCESS);
        char name[32];
        snprintf(name, sizeof name, "shared shape, %d lobes", lobes);
        scene s;
        scene_init(&s, BTF_VK_VARIANT_FULL);
        add_light(&s, BTF_VK_LIGHT_DIRECTIONAL, 0.3f, 0.6f, 0.7f, 1.0f);
        add_light(&s, BTF_VK_LIGHT_POINT, 1.2f, 0.9f, 1.5f, 3.0f);
        compare(name, &s);
        btf_vk_material_destroy(fx.ctx, fx.gm);
        /* channel B's exponent no longer repeats channel R's */
        fx.mat.params[0][(7 * 3 + 2) * np + 4] += 1.0f;
        btf_vk_material *bad = NULL;
        int errors = fx.msgs.errors;
        assert_int_equal(btf_vk_material_create(fx.ctx, &mi, &bad), BTF_VK_ERROR_INVALID_ARGUMENT);
        assert_null(bad);
        assert_int_equal(fx.msgs.errors, errors + 1);
        assert_non_null(strstr(fx.msgs.last, "shared lobe shape"));
        assert_int_equal(fx.gpu.messages, 0);
        btf_interp_tables_free(&fx.tables);
        btf_material_free(&fx.mat);
    }
    fx.mat = keep_mat;
    fx.gm = keep_gm;
    fx.tables = keep_tables;
}

/* Compressed materials (issue 15): a codebook per view and index maps, one
 * for all views or one per view, decoded by the compressed fragment module
 * against the CPU reference, which reads the same material through
 * btf_material_texel_params; the same tolerance as above. */
static void test_compressed(void **state) {
    (void)state;
    btf_material keep_mat = fx.mat;
    btf_vk_material *keep_gm = fx.gm;
    btf_interp_tables keep_tables = fx.tables;
    static const struct {
        int k, index_views; /* 0: all views */
        btf_lobe_shape shape;
    } cases[] = {
        {40, 0, BTF_LOBE_SHAPE_PER_CHANNEL},
        {300, 1, BTF_LOBE_SHAPE_PER_CHANNEL}, /* 16-bit indices, a map per view */
        {24, 27, BTF_LOBE_SHAPE_SHARED},      /* three maps, the view -> map table */
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        btf_error err;
        assert_int_equal(demo_procedural_material(TEX, TEX, 2, &fx.mat, &err), BTF_OK);
        if (cases[i].shape == BTF_LOBE_SHAPE_SHARED) {
            const size_t np = (size_t)fx.mat.n_params, texels = (size_t)TEX * TEX;
            for (int v = 0; v < fx.mat.n_views; v++)
                for (size_t t = 0; t < texels; t++)
                    for (size_t k = 0; k < np; k++)
                        for (size_t c = 1; c < 3 && k % 5 != 0; c++)
                            fx.mat.params[v][(t * 3 + c) * np + k] =
                                fx.mat.params[v][t * 3 * np + k];
            fx.mat.lobe_shape = BTF_LOBE_SHAPE_SHARED;
        }
        int iv = cases[i].index_views ? cases[i].index_views : fx.mat.n_views;
        assert_int_equal(vk_test_compress(&fx.mat, cases[i].k, iv), 0);
        assert_int_equal(btf_reference_tables_create(&fx.mat, 0, &fx.tables, &err), BTF_OK);
        btf_vk_material_info mi = {.material = &fx.mat,
                                   .format = BTF_VK_PARAM_FLOAT32,
                                   .filter = BTF_VK_FILTER_NEAREST,
                                   .mip_levels = 1};
        fx.gm = NULL;
        assert_int_equal(btf_vk_material_create(fx.ctx, &mi, &fx.gm), BTF_VK_SUCCESS);
        static const uint32_t variants[] = {BTF_VK_VARIANT_FULL, BTF_VK_VARIANT_EXACT,
                                            BTF_VK_VARIANT_NEAREST_VIEW |
                                                BTF_VK_VARIANT_NEAREST_LIGHT};
        for (size_t vi = 0; vi < sizeof variants / sizeof variants[0]; vi++) {
            char name[64];
            snprintf(name, sizeof name, "K %d, %d map(s), variant %u", cases[i].k,
                     btf_material_index_map_count(&fx.mat), variants[vi]);
            scene s;
            scene_init(&s, variants[vi]);
            add_light(&s, BTF_VK_LIGHT_DIRECTIONAL, 0.3f, 0.6f, 0.7f, 1.0f);
            add_light(&s, BTF_VK_LIGHT_POINT, 1.2f, 0.9f, 1.5f, 3.0f);
            compare(name, &s);
        }
        btf_vk_material_destroy(fx.ctx, fx.gm);
        btf_interp_tables_free(&fx.tables);
        btf_material_free(&fx.mat);
    }
    fx.mat = keep_mat;
    fx.gm = keep_gm;
    fx.tables = keep_tables;
}

static void test_light_below_horizon_is_black(void **state) {
    (void)state;
    scene s;
    scene_init(&s, BTF_VK_VARIANT_FULL);
    /* Opposite the patch's world normal: nothing may come back. */
    float n_obj[3] = {0, 0, 1}, n[3];
    normal_dir(s.world_from_object, n_obj, n);
    add_light(&s, BTF_VK_LIGHT_DIRECTIONAL, -n[0], -n[1], -n[2], 1.0f);
    static float rgba[W * H * 4];
    const float clear[4] = {0, 0, 0, 0};
    assert_int_equal(demo_target_render(&fx.gpu, &fx.target, clear, record, &s, rgba), 0);
    for (size_t i = 0; i < (size_t)W * H; i++) {
        for (int k = 0; k < 3; k++)
            assert_true(rgba[4 * i + (size_t)k] == 0.0f);
    }
    assert_int_equal(fx.gpu.messages, 0);
}

static int setup(void **state) {
    (void)state;
    btf_error err;
    if (demo_procedural_material(TEX, TEX, 2, &fx.mat, &err) != BTF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    if (btf_reference_tables_create(&fx.mat, 0, &fx.tables, &err) != BTF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    if (demo_target_create(&fx.gpu, W, H, &fx.target) != 0 || demo_mesh_patch(&fx.patch) != 0 ||
        demo_buffer_create(&fx.gpu, VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, fx.patch.vertices,
                           fx.patch.n_vertices * sizeof *fx.patch.vertices, &fx.vb) != 0 ||
        demo_buffer_create(&fx.gpu, VK_BUFFER_USAGE_INDEX_BUFFER_BIT, fx.patch.indices,
                           fx.patch.n_indices * sizeof *fx.patch.indices, &fx.ib) != 0) {
        fprintf(stderr, "%s\n", fx.gpu.error);
        return 1;
    }
    btf_vk_init_info ii = demo_gpu_init_info(&fx.gpu);
    ii.render_pass = fx.target.pass;
    ii.message = vk_test_on_message;
    ii.message_user = &fx.msgs;
    ii.max_draws_per_frame = 64;
    if (btf_vk_context_create(&ii, &fx.ctx) != BTF_VK_SUCCESS)
        return 1;
    /* Nearest texels and no mipmaps: the reference's addressing. */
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
    demo_buffer_destroy(&fx.gpu, &fx.vb);
    demo_buffer_destroy(&fx.gpu, &fx.ib);
    demo_mesh_free(&fx.patch);
    demo_target_destroy(&fx.gpu, &fx.target);
    demo_gpu_destroy(&fx.gpu);
    btf_interp_tables_free(&fx.tables);
    btf_material_free(&fx.mat);
    /* Object tracking reports leaks at vkDestroyDevice. */
    if (fx.gpu.messages != 0) {
        fprintf(stderr, "%d validation messages\n", fx.gpu.messages);
        return 1;
    }
    return 0;
}

int main(void) {
    vk_test_gpu(&fx.gpu, "vk_reference");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_directional_all_variants),
        cmocka_unit_test(test_point_and_two_lights),
        cmocka_unit_test(test_lobe_counts),
        cmocka_unit_test(test_shared_lobe_shape),
        cmocka_unit_test(test_compressed),
        cmocka_unit_test(test_light_below_horizon_is_black),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
