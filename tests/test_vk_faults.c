/* libbtf_vk faults: a queue family that does not exist or cannot draw,
 * requests the library must refuse (too many lobes, unknown formats and
 * filters, oversized tables, bad sizing), and host allocation failure at
 * every allocation of pipeline creation. Each refusal must come with a
 * message naming the problem, leak nothing through the engine's allocator,
 * and leave the device able to render a frame afterwards. */
#include "vk_patch.h"

#include "btf/btf_interp.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

#define W 32
#define H 32

static demo_gpu gpu;
static vk_patch scene;   /* target, patch mesh and its buffers */
static btf_material mat; /* 8x8, 1 lobe */

static btf_vk_init_info init_info(const VkAllocationCallbacks *cb, vk_test_messages *msgs) {
    btf_vk_init_info ii = demo_gpu_init_info(&gpu);
    ii.render_pass = scene.target.pass;
    ii.allocator = cb;
    ii.message = vk_test_on_message;
    ii.message_user = msgs;
    return ii;
}

/* ---- the proof that the device still works: one lit frame ---- */

/* Creates a context the right way, uploads, renders the patch head-on and
 * checks that it covered pixels with finite, non-black radiance. */
static void render_one_frame(const VkAllocationCallbacks *cb) {
    vk_test_messages msgs = {0};
    btf_vk_init_info ii = init_info(cb, &msgs);
    btf_vk_context *ctx = NULL;
    assert_int_equal(btf_vk_context_create(&ii, &ctx), BTF_VK_SUCCESS);
    btf_vk_material_info mi = {.material = &mat, .table_size = 32};
    btf_vk_material *m = NULL;
    assert_int_equal(btf_vk_material_create(ctx, &mi, &m), BTF_VK_SUCCESS);

    const float camera[3] = {0.0f, 0.0f, 3.0f}, light[3] = {0.0f, 0.0f, 1.0f};
    vk_patch_draw j;
    vk_patch_draw_init(&j, ctx, m, &scene, camera, light);
    btf_vk_frame_begin(ctx);
    static float rgba[W * H * 4];
    const float clear[4] = {0, 0, 0, 0};
    assert_int_equal(demo_target_render(&gpu, &scene.target, clear, vk_patch_record, &j, rgba), 0);
    int covered = 0;
    double sum = 0;
    for (int i = 0; i < W * H; i++) {
        const float *p = rgba + (size_t)i * 4;
        assert_true(isfinite(p[0]) && isfinite(p[1]) && isfinite(p[2]));
        if (p[3] == 1.0f) {
            ++covered;
            sum += (p[0] + p[1] + p[2]) / 3.0;
        }
    }
    assert_true(covered > W * H / 2);
    assert_true(sum / covered > 0.005);
    btf_vk_material_destroy(ctx, m);
    btf_vk_context_destroy(ctx);
    assert_int_equal(msgs.errors, 0);
}

/* ---- 1. no suitable queue ---- */

static void expect_queue_refused(uint32_t family) {
    counting c = {0};
    VkAllocationCallbacks cb = callbacks(&c);
    vk_test_messages msgs = {0};
    btf_vk_init_info ii = init_info(&cb, &msgs);
    ii.queue_family = family;
    btf_vk_context *ctx = (btf_vk_context *)&msgs; /* must be reset to NULL */
    assert_int_equal(btf_vk_context_create(&ii, &ctx), BTF_VK_ERROR_INVALID_ARGUMENT);
    assert_null(ctx);
    assert_int_equal(msgs.errors, 1);
    char want[64];
    snprintf(want, sizeof want, "queue family %u", family);
    assert_non_null(strstr(msgs.last, want));
    assert_non_null(strstr(msgs.last, "graphics"));
    assert_non_null(strstr(msgs.last, gpu.props.deviceName));
    assert_true(c.calls > 0); /* the context was allocated before the check */
    assert_int_equal(c.live, 0);
}

static void test_no_suitable_queue(void **state) {
    (void)state;
    PFN_vkGetPhysicalDeviceQueueFamilyProperties get_families =
        (PFN_vkGetPhysicalDeviceQueueFamilyProperties)demo_gpu_init_info(&gpu)
            .get_instance_proc_addr(gpu.instance, "vkGetPhysicalDeviceQueueFamilyProperties");
    assert_non_null(get_families);
    uint32_t n = 0;
    get_families(gpu.physical, &n, NULL);
    VkQueueFamilyProperties props[32];
    if (n > 32)
        n = 32;
    get_families(gpu.physical, &n, props);
    assert_true(n >= 1);

    /* Families that do not exist: just past the end, and far past it. */
    expect_queue_refused(n);
    expect_queue_refused(UINT32_MAX);
    /* Families that exist but cannot draw (compute- or transfer-only). */
    int without_graphics = 0;
    for (uint32_t f = 0; f < n; f++) {
        if (!(props[f].queueFlags & VK_QUEUE_GRAPHICS_BIT)) {
            expect_queue_refused(f);
            ++without_graphics;
        }
    }
    printf("  %u queue families, %d without graphics refused\n", n, without_graphics);

    counting c = {0};
    VkAllocationCallbacks cb = callbacks(&c);
    render_one_frame(&cb);
    assert_int_equal(c.live, 0);
    assert_int_equal(gpu.messages, 0);
}

/* ---- 2. requests the library must refuse ---- */

static void expect_context_refused(const btf_vk_init_info *bad, btf_vk_result want,
                                   const char *says, vk_test_messages *msgs, counting *c) {
    int errors = msgs->errors;
    long live = c->live;
    btf_vk_context *ctx = (btf_vk_context *)msgs;
    assert_int_equal(btf_vk_context_create(bad, &ctx), want);
    assert_null(ctx);
    assert_int_equal(msgs->errors, errors + 1);
    assert_non_null(strstr(msgs->last, says));
    assert_int_equal(c->live, live);
}

static void expect_material_refused(btf_vk_context *ctx, const btf_vk_material_info *mi,
                                    btf_vk_result want, const char *says, vk_test_messages *msgs,
                                    counting *c) {
    int errors = msgs->errors;
    long live = c->live;
    VkDeviceSize bytes = btf_vk_context_device_bytes(ctx);
    btf_vk_material *m = (btf_vk_material *)msgs;
    assert_int_equal(btf_vk_material_create(ctx, mi, &m), want);
    assert_null(m);
    assert_int_equal(msgs->errors, errors + 1);
    assert_non_null(strstr(msgs->last, says));
    assert_int_equal(c->live, live);
    assert_int_equal(btf_vk_context_device_bytes(ctx), bytes);
    /* The size query validates the same way and reports the same. */
    VkDeviceSize q = 12345;
    assert_int_equal(btf_vk_material_query_device_bytes(ctx, mi, &q), want);
    assert_int_equal(q, 0);
    assert_int_equal(c->live, live);
}

static void test_unsupported_requests(void **state) {
    (void)state;
    counting c = {0};
    VkAllocationCallbacks cb = callbacks(&c);
    vk_test_messages msgs = {0};
    btf_vk_init_info ii = init_info(&cb, &msgs);

    btf_vk_init_info bad = ii;
    bad.frames_in_flight = 17;
    expect_context_refused(&bad, BTF_VK_ERROR_INVALID_ARGUMENT, "frames_in_flight 17", &msgs, &c);
    bad = ii;
    bad.max_draws_per_frame = 65537;
    expect_context_refused(&bad, BTF_VK_ERROR_INVALID_ARGUMENT, "max_draws_per_frame 65537", &msgs,
                           &c);
    VkAllocationCallbacks half = cb;
    half.pfnFree = NULL;
    bad = ii;
    bad.allocator = &half;
    expect_context_refused(&bad, BTF_VK_ERROR_INVALID_ARGUMENT, "pfnFree", &msgs, &c);
    bad = ii;
    bad.render_pass = VK_NULL_HANDLE;
    expect_context_refused(&bad, BTF_VK_ERROR_INVALID_ARGUMENT, "color_format", &msgs, &c);
    /* sample counts the device cannot render (64: lavapipe crashed in
     * vkCreateGraphicsPipelines before the library checked), or not one bit */
    bad = ii;
    bad.samples = VK_SAMPLE_COUNT_64_BIT;
    expect_context_refused(&bad, BTF_VK_ERROR_UNSUPPORTED, "samples 0x40", &msgs, &c);
    bad = ii;
    bad.samples = (VkSampleCountFlagBits)3;
    expect_context_refused(&bad, BTF_VK_ERROR_UNSUPPORTED, "samples 0x3", &msgs, &c);
    /* dynamic-rendering formats that cannot be attachments */
    bad = ii;
    bad.render_pass = VK_NULL_HANDLE;
    bad.color_format = VK_FORMAT_BC1_RGB_UNORM_BLOCK;
    expect_context_refused(&bad, BTF_VK_ERROR_UNSUPPORTED, "color_format", &msgs, &c);
    bad = ii;
    bad.render_pass = VK_NULL_HANDLE;
    bad.color_format = VK_FORMAT_R8G8B8A8_UNORM;
    bad.depth_format = VK_FORMAT_R8G8B8A8_UNORM;
    expect_context_refused(&bad, BTF_VK_ERROR_UNSUPPORTED, "depth_format", &msgs, &c);
    assert_int_equal(c.live, 0);

    btf_vk_context *ctx = NULL;
    assert_int_equal(btf_vk_context_create(&ii, &ctx), BTF_VK_SUCCESS);

    /* More lobes than the shaders have room for. The shallow copy's parameter
     * arrays are those of one lobe: the refusal must come before any read. */
    btf_material five = mat;
    five.lobes = BTF_MAX_LOBES + 1;
    five.n_params = BTF_LAFORTUNE_PARAMS * five.lobes;
    btf_vk_material_info mi = {.material = &five};
    char lobes_msg[32];
    snprintf(lobes_msg, sizeof lobes_msg, "%d lobes, expected 1 to %d", five.lobes, BTF_MAX_LOBES);
    expect_material_refused(ctx, &mi, BTF_VK_ERROR_INVALID_ARGUMENT, lobes_msg, &msgs, &c);
    /* A remap degree past the shared limit. */
    btf_material steep = mat;
    steep.model = BTF_MODEL_LAFORTUNE_POLY;
    steep.poly_degree = BTF_REMAP_MAX_DEGREE + 1;
    mi.material = &steep;
    expect_material_refused(ctx, &mi, BTF_VK_ERROR_INVALID_ARGUMENT, "polynomial degree", &msgs,
                            &c);
    btf_material none = mat;
    none.lobes = 0;
    none.n_params = 0;
    mi.material = &none;
    expect_material_refused(ctx, &mi, BTF_VK_ERROR_INVALID_ARGUMENT, "0 lobes", &msgs, &c);
    /* Lobe count and parameter count disagreeing. */
    btf_material torn = mat;
    torn.n_params = 6;
    mi.material = &torn;
    expect_material_refused(ctx, &mi, BTF_VK_ERROR_INVALID_ARGUMENT, "with 6 parameters", &msgs,
                            &c);

    mi = (btf_vk_material_info){.material = &mat, .format = (btf_vk_param_format)3};
    expect_material_refused(ctx, &mi, BTF_VK_ERROR_INVALID_ARGUMENT, "format 3", &msgs, &c);
    mi.format = (btf_vk_param_format)-1;
    expect_material_refused(ctx, &mi, BTF_VK_ERROR_INVALID_ARGUMENT, "format -1", &msgs, &c);
    assert_string_equal(btf_vk_param_format_name((btf_vk_param_format)3), "unknown");
    mi = (btf_vk_material_info){.material = &mat, .filter = (btf_vk_filter)2};
    expect_material_refused(ctx, &mi, BTF_VK_ERROR_INVALID_ARGUMENT, "filter 2", &msgs, &c);
    mi = (btf_vk_material_info){.material = &mat, .table_size = 1};
    expect_material_refused(ctx, &mi, BTF_VK_ERROR_INVALID_ARGUMENT, "table_size 1", &msgs, &c);
    mi.table_size = BTF_INTERP_MAX_TABLE + 1;
    expect_material_refused(ctx, &mi, BTF_VK_ERROR_INVALID_ARGUMENT, "table_size", &msgs, &c);
    mi = (btf_vk_material_info){.material = &mat, .expect_views = mat.n_views + 1};
    expect_material_refused(ctx, &mi, BTF_VK_ERROR_MISMATCH, "views where", &msgs, &c);
    mi = (btf_vk_material_info){.material = NULL};
    expect_material_refused(ctx, &mi, BTF_VK_ERROR_INVALID_ARGUMENT, "no material", &msgs, &c);

    /* A pipeline variant the library does not know. */
    mi = (btf_vk_material_info){.material = &mat, .table_size = 32};
    btf_vk_material *m = NULL;
    assert_int_equal(btf_vk_material_create(ctx, &mi, &m), BTF_VK_SUCCESS);
    int errors = msgs.errors;
    assert_int_equal(btf_vk_prepare(ctx, m, 1u << 4), BTF_VK_ERROR_INVALID_ARGUMENT);
    assert_int_equal(msgs.errors, errors + 1);
    assert_non_null(strstr(msgs.last, "0x10"));
    assert_int_equal(btf_vk_prepare(ctx, m, BTF_VK_VARIANT_FULL), BTF_VK_SUCCESS);
    btf_vk_material_destroy(ctx, m);
    btf_vk_context_destroy(ctx);
    assert_int_equal(c.live, 0);

    render_one_frame(&cb);
    assert_int_equal(c.live, 0);
    assert_int_equal(gpu.messages, 0);
}

/* ---- 3. host allocation failure while creating pipelines ---- */

/* Fails the next host allocation of btf_vk_prepare; expects the refusal with
 * `says` in the message and nothing left behind. */
static void expect_prepare_oom(btf_vk_context *ctx, const btf_vk_material *m, uint32_t variant,
                               long n, const char *says, vk_test_messages *msgs, counting *c) {
    int errors = msgs->errors;
    long live = c->live;
    c->fail_at = c->calls + n;
    btf_vk_result r = btf_vk_prepare(ctx, m, variant);
    c->fail_at = 0;
    assert_int_equal(r, BTF_VK_ERROR_OUT_OF_HOST_MEMORY);
    assert_int_equal(msgs->errors, errors + 1);
    assert_non_null(strstr(msgs->last, says));
    assert_int_equal(c->live, live);
}

static void test_prepare_allocation_failure(void **state) {
    (void)state;
    counting c = {0};
    VkAllocationCallbacks cb = callbacks(&c);
    vk_test_messages msgs = {0};
    btf_vk_init_info ii = init_info(&cb, &msgs);
    btf_vk_material_info mi = {.material = &mat, .table_size = 32};
    btf_vk_context *ctx = NULL;
    assert_int_equal(btf_vk_context_create(&ii, &ctx), BTF_VK_SUCCESS);
    btf_vk_material *m = NULL;
    assert_int_equal(btf_vk_material_create(ctx, &mi, &m), BTF_VK_SUCCESS);
    gpu.expect_oom = 1;

    /* The first pipeline of a context allocates the pipeline list (8). */
    expect_prepare_oom(ctx, m, BTF_VK_VARIANT_FULL, 1, "pipeline list of 8", &msgs, &c);
    for (uint32_t v = 0; v < 8; v++)
        assert_int_equal(btf_vk_prepare(ctx, m, v), BTF_VK_SUCCESS);
    /* The ninth grows it to 16; failing that keeps the eight made so far:
     * asking for them again allocates nothing and succeeds. */
    expect_prepare_oom(ctx, m, 8, 1, "pipeline list of 16", &msgs, &c);
    long calls = c.calls;
    c.fail_at = c.calls + 1;
    for (uint32_t v = 0; v < 8; v++)
        assert_int_equal(btf_vk_prepare(ctx, m, v), BTF_VK_SUCCESS);
    c.fail_at = 0;
    assert_int_equal(c.calls, calls);
    assert_int_equal(btf_vk_prepare(ctx, m, 8), BTF_VK_SUCCESS);

    /* With room in the list, what remains is the driver's own allocations
     * for a pipeline (through the engine's allocator): count them on one
     * variant, then fail each in turn on another. */
    long before = c.calls, live = c.live;
    assert_int_equal(btf_vk_prepare(ctx, m, 9), BTF_VK_SUCCESS);
    long pipeline_calls = c.calls - before;
    long pipeline_live = c.live - live;
    for (long n = 1; n <= pipeline_calls; n++)
        expect_prepare_oom(ctx, m, 10, n, "vkCreateGraphicsPipelines", &msgs, &c);
    gpu.expect_oom = 0;
    printf("  %s: a pipeline takes %ld host allocations (%ld kept) beyond the list, each "
           "failed in turn, nothing leaked\n",
           gpu.props.deviceName, pipeline_calls, pipeline_live);
    /* A failed creation caches nothing: the variant now succeeds and draws. */
    live = c.live;
    assert_int_equal(btf_vk_prepare(ctx, m, 10), BTF_VK_SUCCESS);
    assert_int_equal(c.live, live + pipeline_live);
    btf_vk_material_destroy(ctx, m);
    btf_vk_context_destroy(ctx);
    assert_int_equal(c.live, 0);

    render_one_frame(&cb);
    assert_int_equal(c.live, 0);
    assert_int_equal(gpu.messages, 0);
}

int main(void) {
    vk_test_gpu(&gpu, "vk_faults");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_no_suitable_queue),
        cmocka_unit_test(test_unsupported_requests),
        cmocka_unit_test(test_prepare_allocation_failure),
    };
    vk_patch_group = (vk_patch_fixture){&gpu, &scene, NULL, &mat, W, H};
    return cmocka_run_group_tests(tests, vk_patch_group_setup, vk_patch_group_teardown);
}
