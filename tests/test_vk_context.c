/* libbtf_vk contexts: create/destroy, bad init info, two devices side by
 * side rendering the same picture, the per-frame draw limit, the embedded
 * SPIR-V, a sphere that looks lit from where the light is, and dynamic
 * rendering giving the same picture as a render pass. */
#include "test_vk_common.h"

#include <math.h>
#include <string.h>

#define W 64
#define H 64

static demo_gpu gpu;
static btf_material mat;

typedef struct device_scene {
    demo_gpu *gpu;
    demo_target target;
    btf_vk_context *ctx;
    btf_vk_material *m;
    demo_mesh mesh;
    demo_buffer vb, ib;
    btf_vk_draw_info draw;
    btf_vk_light light;
    int draws; /* draws per recorded frame */
    btf_vk_result last;
} device_scene;

static int record(void *user, VkCommandBuffer cmd) {
    device_scene *s = user;
    for (int i = 0; i < s->draws; i++) {
        s->last = btf_vk_cmd_draw(s->ctx, cmd, s->m, &s->draw);
        if (s->last != BTF_VK_SUCCESS)
            return 1;
    }
    return 0;
}

/* A sphere seen from +z with a directional light from `light`. */
static void scene_create_in(demo_gpu *g, device_scene *s, const float light[3], uint32_t max_draws,
                            int dynamic) {
    memset(s, 0, sizeof *s);
    s->gpu = g;
    s->draws = 1;
    assert_int_equal(demo_target_create(g, W, H, &s->target), 0);
    btf_vk_init_info ii = demo_gpu_init_info(g);
    if (dynamic) {
        s->target.dynamic = 1;
        ii.color_format = VK_FORMAT_R32G32B32A32_SFLOAT;
        ii.depth_format = VK_FORMAT_D32_SFLOAT;
    } else {
        ii.render_pass = s->target.pass;
    }
    ii.max_draws_per_frame = max_draws;
    assert_int_equal(btf_vk_context_create(&ii, &s->ctx), BTF_VK_SUCCESS);
    btf_vk_material_info mi = {.material = &mat, .table_size = 64};
    assert_int_equal(btf_vk_material_create(s->ctx, &mi, &s->m), BTF_VK_SUCCESS);
    assert_int_equal(demo_mesh_sphere(48, 24, &s->mesh), 0);
    assert_int_equal(demo_buffer_create(g, VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, s->mesh.vertices,
                                        s->mesh.n_vertices * sizeof *s->mesh.vertices, &s->vb),
                     0);
    assert_int_equal(demo_buffer_create(g, VK_BUFFER_USAGE_INDEX_BUFFER_BIT, s->mesh.indices,
                                        s->mesh.n_indices * sizeof *s->mesh.indices, &s->ib),
                     0);
    float eye[3] = {0.0f, 0.0f, 3.0f}, at[3] = {0, 0, 0}, up[3] = {0, 1, 0}, view[16], proj[16];
    demo_mat4_look_at(eye, at, up, view);
    demo_mat4_perspective(45.0f, 1.0f, 0.5f, 10.0f, proj);
    demo_mat4_mul(proj, view, s->draw.clip_from_object);
    demo_mat4_identity(s->draw.world_from_object);
    memcpy(s->draw.camera_position, eye, sizeof eye);
    s->draw.vertex_buffer = s->vb.buffer;
    s->draw.index_buffer = s->ib.buffer;
    s->draw.index_type = VK_INDEX_TYPE_UINT32;
    s->draw.count = s->mesh.n_indices;
    s->draw.uv_scale[0] = 4.0f;
    s->draw.uv_scale[1] = 2.0f;
    s->light.type = BTF_VK_LIGHT_DIRECTIONAL;
    memcpy(s->light.position, light, 3 * sizeof(float));
    s->light.intensity[0] = s->light.intensity[1] = s->light.intensity[2] = 1.0f;
    s->draw.lights = &s->light;
    s->draw.light_count = 1;
}

static void scene_create(demo_gpu *g, device_scene *s, const float light[3], uint32_t max_draws) {
    scene_create_in(g, s, light, max_draws, 0);
}

static void scene_destroy(device_scene *s) {
    btf_vk_material_destroy(s->ctx, s->m);
    btf_vk_context_destroy(s->ctx);
    demo_buffer_destroy(s->gpu, &s->vb);
    demo_buffer_destroy(s->gpu, &s->ib);
    demo_mesh_free(&s->mesh);
    demo_target_destroy(s->gpu, &s->target);
}

static void test_create_destroy(void **state) {
    (void)state;
    demo_target t;
    assert_int_equal(demo_target_create(&gpu, 16, 16, &t), 0);
    btf_vk_init_info ii = demo_gpu_init_info(&gpu);
    ii.render_pass = t.pass;
    btf_vk_context *ctx = NULL;
    assert_int_equal(btf_vk_context_create(&ii, &ctx), BTF_VK_SUCCESS);
    assert_non_null(ctx);
    assert_string_equal(btf_vk_context_device_name(ctx), gpu.props.deviceName);
    /* The uniform ring: 2 frames x 64 draws of at least 512 bytes. */
    assert_true(btf_vk_context_device_bytes(ctx) >= 2u * 64u * BTF_VK_DRAW_UNIFORM_BYTES);
    btf_vk_context_destroy(ctx);
    btf_vk_context_destroy(NULL); /* harmless */

    /* Bad init info is refused with a message, and nothing is created. */
    vk_test_messages msgs = {0};
    btf_vk_init_info bad = ii;
    bad.device = VK_NULL_HANDLE;
    bad.message = vk_test_on_message;
    bad.message_user = &msgs;
    ctx = (btf_vk_context *)&msgs; /* must be reset to NULL */
    assert_int_equal(btf_vk_context_create(&bad, &ctx), BTF_VK_ERROR_INVALID_ARGUMENT);
    assert_null(ctx);
    assert_int_equal(msgs.errors, 1);
    bad = ii;
    bad.render_pass = VK_NULL_HANDLE; /* and no dynamic-rendering format either */
    assert_int_equal(btf_vk_context_create(&bad, &ctx), BTF_VK_ERROR_INVALID_ARGUMENT);
    bad = ii;
    bad.queue_family = 99;
    assert_int_equal(btf_vk_context_create(&bad, &ctx), BTF_VK_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_vk_context_create(NULL, &ctx), BTF_VK_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_vk_context_create(&ii, NULL), BTF_VK_ERROR_INVALID_ARGUMENT);
    demo_target_destroy(&gpu, &t);

    for (int r = 0; r < BTF_VK_RESULT_COUNT; r++)
        assert_true(strlen(btf_vk_strerror((btf_vk_result)r)) > 0);
    size_t bytes = 0;
    const uint32_t *code = btf_vk_shader_code(BTF_VK_SHADER_FRAGMENT, &bytes);
    assert_non_null(code);
    assert_true(bytes > 1000 && bytes % 4 == 0);
    assert_int_equal(code[0], 0x07230203u); /* SPIR-V magic */
    code = btf_vk_shader_code(BTF_VK_SHADER_VERTEX, &bytes);
    assert_int_equal(code[0], 0x07230203u);
    assert_int_equal(gpu.messages, 0);
}

/* Mean luminance of the covered pixels in the left and right halves. */
static void halves(const float *rgba, double *left, double *right) {
    double l = 0, r = 0;
    int nl = 0, nr = 0;
    for (int y = 0; y < H; y++) {
        for (int x = 0; x < W; x++) {
            const float *p = rgba + ((size_t)y * W + (size_t)x) * 4;
            double v = (p[0] + p[1] + p[2]) / 3.0;
            assert_true(isfinite(v));
            if (p[3] != 1.0f)
                continue;
            if (x < W / 2) {
                l += v;
                ++nl;
            } else {
                r += v;
                ++nr;
            }
        }
    }
    *left = nl ? l / nl : 0;
    *right = nr ? r / nr : 0;
}

static void test_two_devices_side_by_side(void **state) {
    (void)state;
    /* A second VkDevice (its own instance, too) with its own context. */
    demo_gpu other;
    demo_gpu_info gi = {.validation = 1};
    assert_int_equal(demo_gpu_create(&gi, &other), 0);
    float light[3] = {0.8f, 0.2f, 0.6f}; /* from the right */
    device_scene a, b;
    scene_create(&gpu, &a, light, 0);
    scene_create(&other, &b, light, 0);
    static float ia[W * H * 4], ib2[W * H * 4];
    const float clear[4] = {0, 0, 0, 0};
    /* Interleaved frames on both. */
    for (int frame = 0; frame < 2; frame++) {
        btf_vk_frame_begin(a.ctx);
        btf_vk_frame_begin(b.ctx);
        assert_int_equal(demo_target_render(&gpu, &a.target, clear, record, &a, ia), 0);
        assert_int_equal(demo_target_render(&other, &b.target, clear, record, &b, ib2), 0);
    }
    /* Same driver, same inputs: the same picture. */
    assert_memory_equal(ia, ib2, sizeof ia);
    double l, r;
    halves(ia, &l, &r);
    printf("  sphere lit from the right: left half %.4f, right half %.4f\n", l, r);
    assert_true(r > 3.0 * l);
    assert_true(r > 0.02);
    /* The background stays the clear colour. */
    assert_true(ia[3] == 0.0f && ia[0] == 0.0f);
    scene_destroy(&a);
    scene_destroy(&b);
    demo_gpu_destroy(&other);
    assert_int_equal(other.messages, 0);
    assert_int_equal(gpu.messages, 0);
}

static void test_draw_limit_and_arguments(void **state) {
    (void)state;
    float light[3] = {-0.8f, 0.2f, 0.6f}; /* from the left */
    device_scene s;
    scene_create(&gpu, &s, light, 2);
    static float img[W * H * 4];
    const float clear[4] = {0, 0, 0, 0};
    /* Two draws fit a frame of two; a third is refused until the next frame. */
    s.draws = 2;
    btf_vk_frame_begin(s.ctx);
    assert_int_equal(demo_target_render(&gpu, &s.target, clear, record, &s, img), 0);
    double l, r;
    halves(img, &l, &r);
    assert_true(l > 3.0 * r);
    s.draws = 1;
    assert_int_equal(demo_target_render(&gpu, &s.target, clear, record, &s, img), 1);
    assert_int_equal(s.last, BTF_VK_ERROR_LIMIT);
    btf_vk_frame_begin(s.ctx);
    assert_int_equal(demo_target_render(&gpu, &s.target, clear, record, &s, img), 0);

    /* Bad draws are refused before anything is recorded. */
    btf_vk_draw_info d = s.draw;
    d.light_count = BTF_VK_MAX_LIGHTS + 1;
    assert_int_equal(btf_vk_cmd_draw(s.ctx, s.target.cmd, s.m, &d), BTF_VK_ERROR_INVALID_ARGUMENT);
    d = s.draw;
    memset(d.world_from_object, 0, sizeof d.world_from_object);
    assert_int_equal(btf_vk_cmd_draw(s.ctx, s.target.cmd, s.m, &d), BTF_VK_ERROR_INVALID_ARGUMENT);
    d = s.draw;
    d.clip_from_object[3] = NAN;
    assert_int_equal(btf_vk_cmd_draw(s.ctx, s.target.cmd, s.m, &d), BTF_VK_ERROR_INVALID_ARGUMENT);
    d = s.draw;
    d.variant = 0x80;
    assert_int_equal(btf_vk_cmd_draw(s.ctx, s.target.cmd, s.m, &d), BTF_VK_ERROR_INVALID_ARGUMENT);
    /* Every variant's pipeline can be made ahead. */
    for (uint32_t v = 0; v <= BTF_VK_VARIANT_ALL; v++)
        assert_int_equal(btf_vk_prepare(s.ctx, s.m, v), BTF_VK_SUCCESS);
    scene_destroy(&s);
    assert_int_equal(gpu.messages, 0);
}

static void test_dynamic_rendering(void **state) {
    (void)state;
    demo_gpu dr;
    demo_gpu_info gi = {.validation = 1, .dynamic_rendering = 1};
    assert_int_equal(demo_gpu_create(&gi, &dr), 0);
    if (!dr.dynamic_rendering) {
        printf("  %s has no Vulkan 1.3 dynamic rendering: not tested\n", dr.props.deviceName);
        demo_gpu_destroy(&dr);
        skip();
    }
    float light[3] = {0.3f, 0.7f, 0.6f};
    device_scene pass, dyn;
    scene_create_in(&dr, &pass, light, 0, 0);
    scene_create_in(&dr, &dyn, light, 0, 1);
    static float a[W * H * 4], b[W * H * 4];
    const float clear[4] = {0, 0, 0, 0};
    btf_vk_frame_begin(pass.ctx);
    btf_vk_frame_begin(dyn.ctx);
    assert_int_equal(demo_target_render(&dr, &pass.target, clear, record, &pass, a), 0);
    assert_int_equal(demo_target_render(&dr, &dyn.target, clear, record, &dyn, b), 0);
    /* Same pipeline state, other way of beginning the pass: the same picture. */
    assert_memory_equal(a, b, sizeof a);
    double l, r;
    halves(b, &l, &r);
    assert_true(l + r > 0.02);
    scene_destroy(&pass);
    scene_destroy(&dyn);
    demo_gpu_destroy(&dr);
    assert_int_equal(dr.messages, 0);
}

static int setup(void **state) {
    (void)state;
    btf_error err;
    if (demo_procedural_material(16, 16, 1, &mat, &err) != BTF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    return 0;
}

static int teardown(void **state) {
    (void)state;
    demo_gpu_destroy(&gpu);
    btf_material_free(&mat);
    if (gpu.messages != 0) {
        fprintf(stderr, "%d validation messages\n", gpu.messages);
        return 1;
    }
    return 0;
}

int main(void) {
    vk_test_gpu(&gpu, "vk_context");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_create_destroy),
        cmocka_unit_test(test_two_devices_side_by_side),
        cmocka_unit_test(test_draw_limit_and_arguments),
        cmocka_unit_test(test_dynamic_rendering),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
