/* What the libbtf_vk upload tests share (test_vk_upload, test_vk_compressed):
 * the engine's side of a recorded upload, both upload paths behind one call,
 * the two tests of every host allocation failing in turn, and the patch of
 * vk_patch.h seen obliquely with the image comparison. They draw on the
 * program's vk_patch_group (its gpu, scene, size and `small` material),
 * which main fills before running the tests. */
#ifndef BTF_TEST_VK_UPLOAD_PATHS_H
#define BTF_TEST_VK_UPLOAD_PATHS_H

#include "vk_patch.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

/* The engine's side of a recorded upload: its own pool (on the driver's
 * allocator, as an engine's would be on its own), command buffer and fence. */
typedef struct engine_cmd {
    demo_gpu *gpu;
    VkCommandPool pool;
    VkCommandBuffer cmd;
    VkFence fence;
} engine_cmd;

static inline void engine_cmd_create(demo_gpu *gpu, engine_cmd *e) {
    e->gpu = gpu;
    VkCommandPoolCreateInfo pi = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
        .flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT,
        .queueFamilyIndex = gpu->family,
    };
    assert_int_equal(vkCreateCommandPool(gpu->device, &pi, gpu->allocator, &e->pool), VK_SUCCESS);
    VkCommandBufferAllocateInfo ai = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
        .commandPool = e->pool,
        .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY,
        .commandBufferCount = 1,
    };
    assert_int_equal(vkAllocateCommandBuffers(gpu->device, &ai, &e->cmd), VK_SUCCESS);
    VkFenceCreateInfo fi = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
    assert_int_equal(vkCreateFence(gpu->device, &fi, gpu->allocator, &e->fence), VK_SUCCESS);
}

static inline void engine_cmd_begin(engine_cmd *e) {
    assert_int_equal(vkResetCommandBuffer(e->cmd, 0), VK_SUCCESS);
    VkCommandBufferBeginInfo bi = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
        .flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT,
    };
    assert_int_equal(vkBeginCommandBuffer(e->cmd, &bi), VK_SUCCESS);
}

/* Ends, submits, waits on the fence (the engine's synchronisation). */
static inline void engine_cmd_submit_wait(engine_cmd *e) {
    demo_gpu *gpu = e->gpu;
    assert_int_equal(vkEndCommandBuffer(e->cmd), VK_SUCCESS);
    VkSubmitInfo si = {
        .sType = VK_STRUCTURE_TYPE_SUBMIT_INFO,
        .commandBufferCount = 1,
        .pCommandBuffers = &e->cmd,
    };
    assert_int_equal(vkResetFences(gpu->device, 1, &e->fence), VK_SUCCESS);
    assert_int_equal(vkQueueSubmit(gpu->queue, 1, &si, e->fence), VK_SUCCESS);
    assert_int_equal(vkWaitForFences(gpu->device, 1, &e->fence, VK_TRUE, UINT64_MAX), VK_SUCCESS);
}

static inline void engine_cmd_destroy(engine_cmd *e) {
    vkDestroyFence(e->gpu->device, e->fence, e->gpu->allocator);
    vkDestroyCommandPool(e->gpu->device, e->pool, e->gpu->allocator);
}

/* A context drawing into the scene's render pass on `base` (NULL: the
 * device's own init info), on the host allocator `cb`, reporting into `msgs`. */
static inline btf_vk_context *make_context(const btf_vk_init_info *base,
                                           const VkAllocationCallbacks *cb,
                                           vk_test_messages *msgs) {
    demo_gpu *gpu = vk_patch_group.gpu;
    btf_vk_init_info ii = base ? *base : demo_gpu_init_info(gpu);
    ii.render_pass = vk_patch_group.scene->target.pass;
    ii.allocator = cb;
    ii.message = vk_test_on_message;
    ii.message_user = msgs;
    btf_vk_context *ctx = NULL;
    assert_int_equal(btf_vk_context_create(&ii, &ctx), BTF_VK_SUCCESS);
    assert_non_null(ctx);
    return ctx;
}

/* The patch seen obliquely, tiled twice (the mipmaps are used), into rgba
 * (the scene's size, RGBA float). */
static inline void render_patch(btf_vk_context *ctx, btf_vk_material *m, float *rgba) {
    vk_patch *scene = vk_patch_group.scene;
    const float camera[3] = {0.5f, 0.8f, 2.0f}, light[3] = {-0.3f, 0.4f, 0.85f};
    vk_patch_draw j;
    vk_patch_draw_init(&j, ctx, m, scene, camera, light);
    j.draw.uv_scale[0] = j.draw.uv_scale[1] = 2.0f;
    btf_vk_frame_begin(ctx);
    const float clear[4] = {0, 0, 0, 0};
    assert_int_equal(
        demo_target_render(vk_patch_group.gpu, &scene->target, clear, vk_patch_record, &j, rgba),
        0);
}

/* Mean absolute difference over RGB of two images of the scene's size, and
 * the mean of `ref`. */
static inline double mean_abs_diff(const float *a, const float *ref, double *mean_ref) {
    const size_t pixels = (size_t)vk_patch_group.width * (size_t)vk_patch_group.height;
    double sum = 0.0, mr = 0.0;
    for (size_t i = 0; i < pixels; i++) {
        for (int k = 0; k < 3; k++) {
            sum += fabs((double)a[4 * i + (size_t)k] - ref[4 * i + (size_t)k]);
            mr += ref[4 * i + (size_t)k];
        }
    }
    *mean_ref = mr / (3.0 * (double)pixels);
    return sum / (3.0 * (double)pixels);
}

typedef enum upload_path { PATH_SIMPLE, PATH_RECORDED } upload_path;

static inline btf_vk_result create_on(upload_path path, btf_vk_context *ctx,
                                      const btf_vk_material_info *mi, engine_cmd *e,
                                      btf_vk_material **out, btf_vk_upload **up) {
    if (path == PATH_SIMPLE)
        return btf_vk_material_create(ctx, mi, out);
    btf_vk_upload_info ui = {.command_buffer = e->cmd};
    return btf_vk_material_record(ctx, mi, &ui, out, up);
}

/* Uploads vk_patch_group.small on `path` with every host allocation
 * failing in turn: each gives BTF_VK_ERROR_OUT_OF_HOST_MEMORY with one
 * message, leaks nothing (host or device) and, recorded, leaves nothing in
 * the command buffer; the upload works afterwards. */
static inline void every_allocation_fails(upload_path path) {
    demo_gpu *gpu = vk_patch_group.gpu;
    counting c = {0};
    VkAllocationCallbacks cb = callbacks(&c);
    vk_test_messages msgs = {0};
    btf_vk_context *ctx = make_context(NULL, &cb, &msgs);
    long live = c.live;
    VkDeviceSize dev_bytes = btf_vk_context_device_bytes(ctx);
    btf_vk_material_info mi = {.material = vk_patch_group.small, .table_size = 32};
    engine_cmd e;
    engine_cmd_create(gpu, &e);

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
    gpu->expect_oom = 1;
    int oom_before = gpu->oom_reports;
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
    gpu->expect_oom = 0;
    engine_cmd_submit_wait(&e);
    printf("  %s path: %ld host allocations, each failed in turn, nothing leaked or recorded "
           "(%d out-of-memory returns reported by the layer)\n",
           path == PATH_SIMPLE ? "simple" : "recorded", calls, gpu->oom_reports - oom_before);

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
    assert_int_equal(gpu->messages, 0);
}

static void test_simple_path_allocation_failure(void **state) {
    (void)state;
    every_allocation_fails(PATH_SIMPLE);
}

static void test_recorded_path_allocation_failure(void **state) {
    (void)state;
    every_allocation_fails(PATH_RECORDED);
}

#endif
