/* libbtf_vk's two upload paths and its float16 fallback:
 *
 * - btf_vk_material_record (the engine's command buffer, the engine's submit
 *   and fence, the staging released by btf_vk_upload_release) renders
 *   exactly what btf_vk_material_create (submit and wait inside) renders;
 * - on both paths, every host allocation failing in turn gives
 *   BTF_VK_ERROR_OUT_OF_HOST_MEMORY, leaks nothing through the engine's
 *   allocator and no device bytes, and (recorded path) leaves nothing in the
 *   command buffer: it is submitted afterwards under the validation layer;
 * - a device that cannot filter R32G32B32A32_SFLOAT (simulated by the
 *   engine's vkGetInstanceProcAddr, through which the library loads every
 *   function) gets float32 requests as float16, with a warning, rendering
 *   within float16's tolerance of float32. */
#include "test_vk_common.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

#define W 64
#define H 64

static demo_gpu gpu;
static demo_target target;
static btf_material mat;   /* 16x16, 2 lobes, UBO2003 */
static btf_material small; /* 8x8, 1 lobe: the allocation-failure runs */
static demo_mesh patch;
static demo_buffer vb, ib;

/* The engine's side of a recorded upload: its own pool (on the driver's
 * allocator, as an engine's would be on its own), command buffer and fence. */
typedef struct engine_cmd {
    VkCommandPool pool;
    VkCommandBuffer cmd;
    VkFence fence;
} engine_cmd;

static void engine_cmd_create(engine_cmd *e) {
    VkCommandPoolCreateInfo pi = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
        .flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT,
        .queueFamilyIndex = gpu.family,
    };
    assert_int_equal(vkCreateCommandPool(gpu.device, &pi, gpu.allocator, &e->pool), VK_SUCCESS);
    VkCommandBufferAllocateInfo ai = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
        .commandPool = e->pool,
        .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY,
        .commandBufferCount = 1,
    };
    assert_int_equal(vkAllocateCommandBuffers(gpu.device, &ai, &e->cmd), VK_SUCCESS);
    VkFenceCreateInfo fi = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
    assert_int_equal(vkCreateFence(gpu.device, &fi, gpu.allocator, &e->fence), VK_SUCCESS);
}

static void engine_cmd_begin(engine_cmd *e) {
    assert_int_equal(vkResetCommandBuffer(e->cmd, 0), VK_SUCCESS);
    VkCommandBufferBeginInfo bi = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
        .flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT,
    };
    assert_int_equal(vkBeginCommandBuffer(e->cmd, &bi), VK_SUCCESS);
}

/* Ends, submits, waits on the fence (the engine's synchronisation). */
static void engine_cmd_submit_wait(engine_cmd *e) {
    assert_int_equal(vkEndCommandBuffer(e->cmd), VK_SUCCESS);
    VkSubmitInfo si = {
        .sType = VK_STRUCTURE_TYPE_SUBMIT_INFO,
        .commandBufferCount = 1,
        .pCommandBuffers = &e->cmd,
    };
    assert_int_equal(vkResetFences(gpu.device, 1, &e->fence), VK_SUCCESS);
    assert_int_equal(vkQueueSubmit(gpu.queue, 1, &si, e->fence), VK_SUCCESS);
    assert_int_equal(vkWaitForFences(gpu.device, 1, &e->fence, VK_TRUE, UINT64_MAX), VK_SUCCESS);
}

static void engine_cmd_destroy(engine_cmd *e) {
    vkDestroyFence(gpu.device, e->fence, gpu.allocator);
    vkDestroyCommandPool(gpu.device, e->pool, gpu.allocator);
}

static btf_vk_context *make_context(const btf_vk_init_info *base, const VkAllocationCallbacks *cb,
                                    vk_test_messages *msgs) {
    btf_vk_init_info ii = base ? *base : demo_gpu_init_info(&gpu);
    ii.render_pass = target.pass;
    ii.allocator = cb;
    ii.message = vk_test_on_message;
    ii.message_user = msgs;
    btf_vk_context *ctx = NULL;
    assert_int_equal(btf_vk_context_create(&ii, &ctx), BTF_VK_SUCCESS);
    assert_non_null(ctx);
    return ctx;
}

/* ---- the patch seen obliquely, tiled twice (the mipmaps are used) ---- */

typedef struct draw_job {
    btf_vk_context *ctx;
    btf_vk_material *m;
    btf_vk_draw_info draw;
    btf_vk_light light;
} draw_job;

static int record_draw(void *user, VkCommandBuffer cmd) {
    draw_job *j = user;
    return btf_vk_cmd_draw(j->ctx, cmd, j->m, &j->draw) == BTF_VK_SUCCESS ? 0 : 1;
}

static void render_patch(btf_vk_context *ctx, btf_vk_material *m, float *rgba) {
    draw_job j;
    memset(&j, 0, sizeof j);
    j.ctx = ctx;
    j.m = m;
    float clip[16] = {1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0.5f, 1};
    memcpy(j.draw.clip_from_object, clip, sizeof clip);
    demo_mat4_identity(j.draw.world_from_object);
    j.draw.camera_position[0] = 0.5f;
    j.draw.camera_position[1] = 0.8f;
    j.draw.camera_position[2] = 2.0f;
    j.draw.vertex_buffer = vb.buffer;
    j.draw.index_buffer = ib.buffer;
    j.draw.index_type = VK_INDEX_TYPE_UINT32;
    j.draw.count = patch.n_indices;
    j.draw.uv_scale[0] = j.draw.uv_scale[1] = 2.0f;
    j.light.type = BTF_VK_LIGHT_DIRECTIONAL;
    j.light.position[0] = -0.3f;
    j.light.position[1] = 0.4f;
    j.light.position[2] = 0.85f;
    j.light.intensity[0] = j.light.intensity[1] = j.light.intensity[2] = 1.0f;
    j.draw.lights = &j.light;
    j.draw.light_count = 1;
    btf_vk_frame_begin(ctx);
    const float clear[4] = {0, 0, 0, 0};
    assert_int_equal(demo_target_render(&gpu, &target, clear, record_draw, &j, rgba), 0);
}

/* Mean absolute difference over RGB, and the mean of `ref`. */
static double mean_abs_diff(const float *a, const float *ref, double *mean_ref) {
    double sum = 0.0, mr = 0.0;
    for (size_t i = 0; i < (size_t)W * H; i++) {
        for (int k = 0; k < 3; k++) {
            sum += fabs((double)a[4 * i + (size_t)k] - ref[4 * i + (size_t)k]);
            mr += ref[4 * i + (size_t)k];
        }
    }
    *mean_ref = mr / (3.0 * W * H);
    return sum / (3.0 * W * H);
}

/* ---- 1. the recorded path renders what the simple path renders ---- */

static void test_recorded_matches_simple(void **state) {
    (void)state;
    vk_test_messages msgs = {0};
    btf_vk_context *ctx = make_context(NULL, NULL, &msgs);
    VkDeviceSize ctx_bytes = btf_vk_context_device_bytes(ctx);
    static float simple_img[W * H * 4], recorded_img[W * H * 4];
    static const btf_vk_param_format formats[] = {BTF_VK_PARAM_FLOAT32, BTF_VK_PARAM_UNORM8};
    engine_cmd e;
    engine_cmd_create(&e);
    for (int f = 0; f < 2; f++) {
        btf_vk_material_info mi = {.material = &mat, .format = formats[f]};
        btf_vk_material *simple = NULL, *recorded = NULL;
        assert_int_equal(btf_vk_material_create(ctx, &mi, &simple), BTF_VK_SUCCESS);
        VkDeviceSize material_bytes = btf_vk_material_device_bytes(simple);

        engine_cmd_begin(&e);
        btf_vk_upload_info ui = {.command_buffer = e.cmd};
        btf_vk_upload *up = NULL;
        assert_int_equal(btf_vk_material_record(ctx, &mi, &ui, &recorded, &up), BTF_VK_SUCCESS);
        assert_non_null(recorded);
        assert_non_null(up);
        assert_int_equal(btf_vk_material_device_bytes(recorded), material_bytes);
        /* The staging memory stays (and counts) until released. */
        VkDeviceSize staging = btf_vk_upload_staging_bytes(up);
        assert_true(staging > 0);
        assert_int_equal(btf_vk_context_device_bytes(ctx),
                         ctx_bytes + 2 * material_bytes + staging);
        engine_cmd_submit_wait(&e);
        btf_vk_upload_release(ctx, up);
        assert_int_equal(btf_vk_context_device_bytes(ctx), ctx_bytes + 2 * material_bytes);

        render_patch(ctx, simple, simple_img);
        render_patch(ctx, recorded, recorded_img);
        double mean = 0.0;
        double diff = mean_abs_diff(recorded_img, simple_img, &mean);
        printf("  %s: recorded upload (%llu staging bytes, released after the engine's fence) "
               "against btf_vk_material_create: mean difference %.3g, mean value %.3f\n",
               btf_vk_param_format_name(formats[f]), (unsigned long long)staging, diff, mean);
        assert_true(mean > 0.02);
        assert_memory_equal(recorded_img, simple_img, sizeof simple_img);
        btf_vk_material_destroy(ctx, simple);
        btf_vk_material_destroy(ctx, recorded);
    }
    assert_int_equal(btf_vk_context_device_bytes(ctx), ctx_bytes);

    /* Draws recorded right after the upload in the same command buffer are
     * ordered by the recorded barrier: no fence between upload and use. */
    btf_vk_material_info mi = {.material = &mat};
    btf_vk_material *simple = NULL, *recorded = NULL;
    assert_int_equal(btf_vk_material_create(ctx, &mi, &simple), BTF_VK_SUCCESS);
    render_patch(ctx, simple, simple_img);
    engine_cmd_begin(&e);
    btf_vk_upload_info ui = {.command_buffer = e.cmd};
    btf_vk_upload *up = NULL;
    assert_int_equal(btf_vk_material_record(ctx, &mi, &ui, &recorded, &up), BTF_VK_SUCCESS);
    assert_int_equal(vkEndCommandBuffer(e.cmd), VK_SUCCESS);
    VkSubmitInfo si = {
        .sType = VK_STRUCTURE_TYPE_SUBMIT_INFO,
        .commandBufferCount = 1,
        .pCommandBuffers = &e.cmd,
    };
    assert_int_equal(vkQueueSubmit(gpu.queue, 1, &si, VK_NULL_HANDLE), VK_SUCCESS);
    render_patch(ctx, recorded, recorded_img); /* submitted after it on the same queue */
    btf_vk_upload_release(ctx, up); /* the render waited for its own fence, hence the upload */
    assert_memory_equal(recorded_img, simple_img, sizeof simple_img);
    btf_vk_material_destroy(ctx, simple);
    btf_vk_material_destroy(ctx, recorded);

    /* Refusals: no command buffer, missing outputs, a bad material. */
    int errors = msgs.errors;
    btf_vk_upload_info none = {0};
    recorded = (btf_vk_material *)&msgs;
    up = (btf_vk_upload *)&msgs;
    assert_int_equal(btf_vk_material_record(ctx, &mi, &none, &recorded, &up),
                     BTF_VK_ERROR_INVALID_ARGUMENT);
    assert_null(recorded);
    assert_null(up);
    assert_non_null(strstr(msgs.last, "command_buffer"));
    assert_int_equal(btf_vk_material_record(ctx, &mi, &ui, &recorded, NULL),
                     BTF_VK_ERROR_INVALID_ARGUMENT);
    btf_vk_material_info bad = {.material = &mat, .table_size = 1};
    engine_cmd_begin(&e);
    assert_int_equal(btf_vk_material_record(ctx, &bad, &ui, &recorded, &up),
                     BTF_VK_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(msgs.last, "table_size 1"));
    assert_int_equal(msgs.errors, errors + 3);
    engine_cmd_submit_wait(&e); /* nothing was recorded: nothing for the layer to object to */
    btf_vk_upload_release(ctx, NULL);
    assert_int_equal(btf_vk_context_device_bytes(ctx), ctx_bytes);

    engine_cmd_destroy(&e);
    btf_vk_context_destroy(ctx);
    assert_int_equal(msgs.errors, errors + 3);
    assert_int_equal(gpu.messages, 0);
}

/* ---- 2. every host allocation failing in turn, on both paths ---- */

typedef enum upload_path { PATH_SIMPLE, PATH_RECORDED } upload_path;

static btf_vk_result create_on(upload_path path, btf_vk_context *ctx,
                               const btf_vk_material_info *mi, engine_cmd *e, btf_vk_material **out,
                               btf_vk_upload **up) {
    if (path == PATH_SIMPLE)
        return btf_vk_material_create(ctx, mi, out);
    btf_vk_upload_info ui = {.command_buffer = e->cmd};
    return btf_vk_material_record(ctx, mi, &ui, out, up);
}

static void every_allocation_fails(upload_path path) {
    counting c = {0};
    VkAllocationCallbacks cb = callbacks(&c);
    vk_test_messages msgs = {0};
    btf_vk_context *ctx = make_context(NULL, &cb, &msgs);
    long live = c.live;
    VkDeviceSize dev_bytes = btf_vk_context_device_bytes(ctx);
    btf_vk_material_info mi = {.material = &small, .table_size = 32};
    engine_cmd e;
    engine_cmd_create(&e);

    engine_cmd_begin(&e);
    long before = c.calls;
    btf_vk_material *m = NULL;
    btf_vk_upload *up = NULL;
    assert_int_equal(create_on(path, ctx, &mi, &e, &m, &up), BTF_VK_SUCCESS);
    long calls = c.calls - before;
    if (path == PATH_RECORDED) {
        engine_cmd_submit_wait(&e);
        btf_vk_upload_release(ctx, up);
    }
    btf_vk_material_destroy(ctx, m);
    assert_int_equal(c.live, live);
    assert_true(calls > 10);

    /* All the failing calls record into one command buffer, submitted at
     * the end: had any of them left a command behind, it would refer to
     * destroyed objects and the validation layer would say so. */
    engine_cmd_begin(&e);
    gpu.expect_oom = 1;
    int oom_before = gpu.oom_reports;
    for (long n = 1; n <= calls; n++) {
        int errors = msgs.errors;
        c.fail_at = c.calls + n;
        m = (btf_vk_material *)&msgs;
        up = (btf_vk_upload *)&msgs;
        btf_vk_result r = create_on(path, ctx, &mi, &e, &m, &up);
        c.fail_at = 0;
        assert_int_equal(r, BTF_VK_ERROR_OUT_OF_HOST_MEMORY);
        assert_null(m);
        if (path == PATH_RECORDED)
            assert_null(up);
        assert_int_equal(msgs.errors, errors + 1); /* a clean error: one message */
        assert_int_equal(c.live, live);
        assert_int_equal(btf_vk_context_device_bytes(ctx), dev_bytes);
    }
    gpu.expect_oom = 0;
    engine_cmd_submit_wait(&e);
    printf("  %s path: %ld host allocations, each failed in turn, nothing leaked or recorded "
           "(%d out-of-memory returns reported by the layer)\n",
           path == PATH_SIMPLE ? "simple" : "recorded", calls, gpu.oom_reports - oom_before);

    /* Still works afterwards. */
    engine_cmd_begin(&e);
    up = NULL;
    assert_int_equal(create_on(path, ctx, &mi, &e, &m, &up), BTF_VK_SUCCESS);
    engine_cmd_submit_wait(&e);
    btf_vk_upload_release(ctx, up);
    btf_vk_material_destroy(ctx, m);
    engine_cmd_destroy(&e);
    btf_vk_context_destroy(ctx);
    assert_int_equal(c.live, 0);
    assert_int_equal(gpu.messages, 0);
}

static void test_simple_path_allocation_failure(void **state) {
    (void)state;
    every_allocation_fails(PATH_SIMPLE);
}

static void test_recorded_path_allocation_failure(void **state) {
    (void)state;
    every_allocation_fails(PATH_RECORDED);
}

/* ---- 3. float32 on a device that cannot filter it ---- */

static PFN_vkGetInstanceProcAddr real_get_instance_proc_addr;
static PFN_vkGetPhysicalDeviceFormatProperties real_get_format_properties;

static void VKAPI_PTR no_float32_filtering(VkPhysicalDevice physical, VkFormat format,
                                           VkFormatProperties *out) {
    real_get_format_properties(physical, format, out);
    if (format == VK_FORMAT_R32G32B32A32_SFLOAT)
        out->optimalTilingFeatures &=
            ~(VkFormatFeatureFlags)VK_FORMAT_FEATURE_SAMPLED_IMAGE_FILTER_LINEAR_BIT;
}

/* The engine's loader entry point, as a device without float32 filtering
 * would answer it. */
static PFN_vkVoidFunction VKAPI_PTR fake_get_instance_proc_addr(VkInstance instance,
                                                                const char *name) {
    if (strcmp(name, "vkGetPhysicalDeviceFormatProperties") == 0)
        return (PFN_vkVoidFunction)no_float32_filtering;
    return real_get_instance_proc_addr(instance, name);
}

static void test_float32_falls_back_to_float16(void **state) {
    (void)state;
    btf_vk_init_info real = demo_gpu_init_info(&gpu);
    real_get_instance_proc_addr = real.get_instance_proc_addr;
    real_get_format_properties =
        (PFN_vkGetPhysicalDeviceFormatProperties)real.get_instance_proc_addr(
            gpu.instance, "vkGetPhysicalDeviceFormatProperties");
    assert_non_null(real_get_format_properties);
    VkFormatProperties fp;
    real_get_format_properties(gpu.physical, VK_FORMAT_R32G32B32A32_SFLOAT, &fp);
    int device_filters =
        (fp.optimalTilingFeatures & VK_FORMAT_FEATURE_SAMPLED_IMAGE_FILTER_LINEAR_BIT) != 0;

    vk_test_messages msgs = {0}, fmsgs = {0};
    btf_vk_context *ctx = make_context(NULL, NULL, &msgs);
    btf_vk_init_info fake = real;
    fake.get_instance_proc_addr = fake_get_instance_proc_addr;
    btf_vk_context *fctx = make_context(&fake, NULL, &fmsgs);
    assert_int_equal(fmsgs.warnings, 0); /* the context itself is fine without it */

    btf_vk_material_info f32 = {.material = &mat, .format = BTF_VK_PARAM_FLOAT32};
    btf_vk_material_info f16 = {.material = &mat, .format = BTF_VK_PARAM_FLOAT16};
    btf_vk_material *m32 = NULL, *m16 = NULL, *fallback = NULL;
    assert_int_equal(btf_vk_material_create(ctx, &f32, &m32), BTF_VK_SUCCESS);
    assert_int_equal(btf_vk_material_create(ctx, &f16, &m16), BTF_VK_SUCCESS);
    assert_int_equal(msgs.warnings, device_filters ? 0 : 2);
    VkDeviceSize query = 0;
    assert_int_equal(btf_vk_material_query_device_bytes(fctx, &f32, &query), BTF_VK_SUCCESS);
    assert_int_equal(fmsgs.warnings, 1);
    assert_int_equal(btf_vk_material_create(fctx, &f32, &fallback), BTF_VK_SUCCESS);
    /* The fallback was taken: a warning naming it, float16's bytes. */
    assert_int_equal(fmsgs.warnings, 2);
    assert_non_null(strstr(fmsgs.last, "not filterable"));
    assert_non_null(strstr(fmsgs.last, "float16"));
    assert_int_equal(fmsgs.errors, 0);
    assert_int_equal(btf_vk_material_device_bytes(fallback), btf_vk_material_device_bytes(m16));
    assert_int_equal(query, btf_vk_material_device_bytes(m16));
    if (device_filters)
        assert_true(btf_vk_material_device_bytes(m32) > btf_vk_material_device_bytes(m16));

    static float img32[W * H * 4], img16[W * H * 4], imgf[W * H * 4];
    render_patch(ctx, m32, img32);
    render_patch(ctx, m16, img16);
    render_patch(fctx, fallback, imgf);
    double mean = 0.0;
    double err = mean_abs_diff(imgf, img32, &mean);
    printf("  float32 requested without float32 filtering: float16 taken, %llu device bytes "
           "(float32: %llu); image error against float32: mean %.2e (mean value %.3f)\n",
           (unsigned long long)btf_vk_material_device_bytes(fallback),
           (unsigned long long)btf_vk_material_device_bytes(m32), err, mean);
    assert_true(mean > 0.02);
    assert_true(err < 2e-3 * mean); /* half: 11-bit mantissa (as test_vk_material) */
    assert_memory_equal(imgf, img16, sizeof img16); /* exactly the float16 upload */

    btf_vk_material_destroy(ctx, m32);
    btf_vk_material_destroy(ctx, m16);
    btf_vk_material_destroy(fctx, fallback);
    btf_vk_context_destroy(fctx);
    btf_vk_context_destroy(ctx);
    assert_int_equal(msgs.errors, 0);
    assert_int_equal(gpu.messages, 0);
}

static int setup(void **state) {
    (void)state;
    btf_error err;
    if (demo_procedural_material(16, 16, 2, &mat, &err) != BTF_OK ||
        demo_procedural_material(8, 8, 1, &small, &err) != BTF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    if (demo_target_create(&gpu, W, H, &target) != 0 || demo_mesh_patch(&patch) != 0 ||
        demo_buffer_create(&gpu, VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, patch.vertices,
                           patch.n_vertices * sizeof *patch.vertices, &vb) != 0 ||
        demo_buffer_create(&gpu, VK_BUFFER_USAGE_INDEX_BUFFER_BIT, patch.indices,
                           patch.n_indices * sizeof *patch.indices, &ib) != 0) {
        fprintf(stderr, "%s\n", gpu.error);
        return 1;
    }
    return 0;
}

static int teardown(void **state) {
    (void)state;
    demo_buffer_destroy(&gpu, &vb);
    demo_buffer_destroy(&gpu, &ib);
    demo_mesh_free(&patch);
    demo_target_destroy(&gpu, &target);
    demo_gpu_destroy(&gpu);
    btf_material_free(&mat);
    btf_material_free(&small);
    if (gpu.messages != 0) {
        fprintf(stderr, "%d validation messages\n", gpu.messages);
        return 1;
    }
    return 0;
}

int main(void) {
    vk_test_gpu(&gpu, "vk_upload");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_recorded_matches_simple),
        cmocka_unit_test(test_simple_path_allocation_failure),
        cmocka_unit_test(test_recorded_path_allocation_failure),
        cmocka_unit_test(test_float32_falls_back_to_float16),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
