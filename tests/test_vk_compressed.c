/* libbtf_vk with compressed materials (issue 15, btf_gpu_layout.h):
 *
 * - decode then blend: a compressed material renders as the same material
 *   decoded into ordinary parameter maps and filtered by the sampler
 *   (bilinear and nearest), so the compressed module's manual filtering is
 *   the hardware's;
 * - device bytes: btf_vk_material_device_bytes is what
 *   btf_vk_material_query_device_bytes predicts, and btf_gpu_material_bytes
 *   (the formula benches use without a device) plus the walk buffer and
 *   alignment;
 * - both upload paths: the recorded upload renders what the simple one
 *   renders; every host allocation failing in turn gives a clean error and
 *   leaks nothing;
 * - refusals: entries out of range, the wrong index width, a missing index
 *   map, a non-finite codebook entry.
 * Every test runs under the validation layer and checks it stayed silent. */
#include "test_vk_common.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

#define W 64
#define H 64

static demo_gpu gpu;
static demo_target target;
static btf_material cmat;   /* 16x16, 2 lobes, compressed: K 32, one index map */
static btf_material dmat;   /* cmat decoded into parameter maps */
static btf_material csmall; /* 8x8, 1 lobe, K 8: the allocation-failure runs */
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

/* Largest absolute difference over RGB. */
static double max_abs_diff(const float *a, const float *b) {
    double m = 0.0;
    for (size_t i = 0; i < (size_t)W * H; i++)
        for (int k = 0; k < 3; k++) {
            double d = fabs((double)a[4 * i + (size_t)k] - b[4 * i + (size_t)k]);
            m = d > m ? d : m;
        }
    return m;
}

/* ---- 1. decode then blend = filtering the decoded maps ---- */

static void test_decode_then_blend(void **state) {
    (void)state;
    vk_test_messages msgs = {0};
    btf_vk_context *ctx = make_context(NULL, NULL, &msgs);
    static float ci[W * H * 4], di[W * H * 4];
    static const btf_vk_filter filters[] = {BTF_VK_FILTER_TRILINEAR, BTF_VK_FILTER_NEAREST};
    /* The codebook words of each coding (btf_gpu_layout.h): a float, two
     * halves, four unorm bytes a word. */
    static const btf_vk_param_format formats[] = {BTF_VK_PARAM_FLOAT32, BTF_VK_PARAM_FLOAT16,
                                                  BTF_VK_PARAM_UNORM8};
    for (int f = 0; f < 2; f++) {
        for (int p = 0; p < 3; p++) {
            btf_vk_material_info info = {
                .material = &cmat, .format = formats[p], .filter = filters[f], .mip_levels = 1};
            btf_vk_material *cm = NULL, *dm = NULL;
            assert_int_equal(btf_vk_material_create(ctx, &info, &cm), BTF_VK_SUCCESS);
            info.material = &dmat;
            assert_int_equal(btf_vk_material_create(ctx, &info, &dm), BTF_VK_SUCCESS);
            render_patch(ctx, cm, ci);
            render_patch(ctx, dm, di);
            double mean = 0.0;
            double diff = mean_abs_diff(ci, di, &mean), worst = max_abs_diff(ci, di);
            printf("  %s, %s: compressed against its decoded maps filtered by the sampler: "
                   "mean difference %.2e, max %.2e (mean value %.3f)\n",
                   filters[f] == BTF_VK_FILTER_NEAREST ? "nearest" : "bilinear",
                   btf_vk_param_format_name(formats[p]), diff, worst, mean);
            assert_true(mean > 0.02);
            /* The sampler's bilinear weights are fixed point (8 bits on
             * lavapipe), the compressed module's float: a small share of the
             * value. Nearest texels are the same texels. */
            if (filters[f] == BTF_VK_FILTER_NEAREST) {
                assert_true(diff < 1e-5 * mean + 1e-7);
            } else {
                assert_true(diff < 5e-3 * mean);
                assert_true(worst < 0.05);
            }
            btf_vk_material_destroy(ctx, cm);
            btf_vk_material_destroy(ctx, dm);
        }
    }
    btf_vk_context_destroy(ctx);
    assert_int_equal(msgs.errors, 0);
    assert_int_equal(gpu.messages, 0);
}

/* ---- 2. device bytes ---- */

static void test_device_bytes(void **state) {
    (void)state;
    vk_test_messages msgs = {0};
    btf_vk_context *ctx = make_context(NULL, NULL, &msgs);
    static const btf_vk_param_format formats[] = {BTF_VK_PARAM_FLOAT32, BTF_VK_PARAM_FLOAT16,
                                                  BTF_VK_PARAM_UNORM8};
    static const int texel_bytes[] = {BTF_GPU_TEXEL_BYTES_FLOAT32, BTF_GPU_TEXEL_BYTES_FLOAT16,
                                      BTF_GPU_TEXEL_BYTES_UNORM8};
    for (int f = 0; f < 3; f++) {
        for (int mips = 0; mips <= 1; mips++) {
            btf_vk_material_info info = {
                .material = &cmat, .format = formats[f], .mip_levels = mips};
            VkDeviceSize query = 0;
            assert_int_equal(btf_vk_material_query_device_bytes(ctx, &info, &query),
                             BTF_VK_SUCCESS);
            btf_vk_material *cm = NULL, *dm = NULL;
            assert_int_equal(btf_vk_material_create(ctx, &info, &cm), BTF_VK_SUCCESS);
            VkDeviceSize got = btf_vk_material_device_bytes(cm);
            assert_int_equal(got, query);
            info.material = &dmat;
            assert_int_equal(btf_vk_material_create(ctx, &info, &dm), BTF_VK_SUCCESS);
            size_t formula = btf_gpu_material_bytes(&cmat, texel_bytes[f], mips, 0);
            size_t dformula = btf_gpu_material_bytes(&dmat, texel_bytes[f], mips, 0);
            printf("  %s, mip_levels %d: compressed %llu device bytes (formula %zu), "
                   "uncompressed %llu (formula %zu)\n",
                   btf_vk_param_format_name(formats[f]), mips, (unsigned long long)got, formula,
                   (unsigned long long)btf_vk_material_device_bytes(dm), dformula);
            /* The formula leaves out the walk buffer (40 KiB for UBO2003),
             * the alignment of a dozen resources and the driver's padding of
             * small images: lavapipe rounds heights up to 4 rows and row
             * strides up to 64 bytes, which for this 16x16 material's mip
             * levels and its 8x4 unorm8 codebooks (32-byte rows) is up to
             * 28% (none of it at realistic sizes: 256x256 maps, K >= 256). */
            assert_true(got >= formula);
            assert_true(got <= formula + formula / 10 + 128 * 1024);
            VkDeviceSize dgot = btf_vk_material_device_bytes(dm);
            assert_true(dgot >= dformula);
            assert_true(dgot <= dformula + dformula / 3 + 64 * 1024);
            /* The codebooks and index maps are smaller than the maps they replace. */
            assert_true(btf_gpu_compressed_bytes(&cmat, texel_bytes[f], mips) <
                        btf_gpu_param_bytes(&dmat, texel_bytes[f], mips));
            assert_true(got < btf_vk_material_device_bytes(dm));
            btf_vk_material_destroy(ctx, cm);
            btf_vk_material_destroy(ctx, dm);
        }
    }
    btf_vk_context_destroy(ctx);
    assert_int_equal(msgs.errors, 0);
    assert_int_equal(gpu.messages, 0);
}

/* ---- 3. both upload paths, every allocation failing in turn ---- */

typedef enum upload_path { PATH_SIMPLE, PATH_RECORDED } upload_path;

static btf_vk_result create_on(upload_path path, btf_vk_context *ctx,
                               const btf_vk_material_info *mi, engine_cmd *e, btf_vk_material **out,
                               btf_vk_upload **up) {
    if (path == PATH_SIMPLE)
        return btf_vk_material_create(ctx, mi, out);
    btf_vk_upload_info ui = {.command_buffer = e->cmd};
    return btf_vk_material_record(ctx, mi, &ui, out, up);
}

static void test_recorded_matches_simple(void **state) {
    (void)state;
    vk_test_messages msgs = {0};
    btf_vk_context *ctx = make_context(NULL, NULL, &msgs);
    engine_cmd e;
    engine_cmd_create(&e);
    static float simple_img[W * H * 4], recorded_img[W * H * 4];
    btf_vk_material_info mi = {.material = &cmat, .format = BTF_VK_PARAM_UNORM8};
    btf_vk_material *simple = NULL, *recorded = NULL;
    btf_vk_upload *up = NULL;
    assert_int_equal(btf_vk_material_create(ctx, &mi, &simple), BTF_VK_SUCCESS);
    engine_cmd_begin(&e);
    assert_int_equal(create_on(PATH_RECORDED, ctx, &mi, &e, &recorded, &up), BTF_VK_SUCCESS);
    engine_cmd_submit_wait(&e);
    btf_vk_upload_release(ctx, up);
    assert_int_equal(btf_vk_material_device_bytes(recorded), btf_vk_material_device_bytes(simple));
    render_patch(ctx, simple, simple_img);
    render_patch(ctx, recorded, recorded_img);
    double mean = 0.0;
    mean_abs_diff(recorded_img, simple_img, &mean);
    assert_true(mean > 0.02);
    assert_memory_equal(recorded_img, simple_img, sizeof simple_img);
    btf_vk_material_destroy(ctx, simple);
    btf_vk_material_destroy(ctx, recorded);
    engine_cmd_destroy(&e);
    btf_vk_context_destroy(ctx);
    assert_int_equal(msgs.errors, 0);
    assert_int_equal(gpu.messages, 0);
}

static void every_allocation_fails(upload_path path) {
    counting c = {0};
    VkAllocationCallbacks cb = callbacks(&c);
    vk_test_messages msgs = {0};
    btf_vk_context *ctx = make_context(NULL, &cb, &msgs);
    long live = c.live;
    VkDeviceSize dev_bytes = btf_vk_context_device_bytes(ctx);
    btf_vk_material_info mi = {.material = &csmall, .table_size = 32};
    engine_cmd e;
    engine_cmd_create(&e);

    engine_cmd_begin(&e);
    long before = c.calls;
    btf_vk_material *m = NULL;
    btf_vk_upload *up = NULL;
    assert_int_equal(create_on(path, ctx, &mi, &e, &m, &up), BTF_VK_SUCCESS);
    long calls = c.calls - before;
    engine_cmd_submit_wait(&e);
    btf_vk_upload_release(ctx, up);
    btf_vk_material_destroy(ctx, m);
    assert_int_equal(c.live, live);
    assert_true(calls > 10);

    engine_cmd_begin(&e);
    gpu.expect_oom = 1;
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
        assert_int_equal(msgs.errors, errors + 1);
        assert_int_equal(c.live, live);
        assert_int_equal(btf_vk_context_device_bytes(ctx), dev_bytes);
    }
    gpu.expect_oom = 0;
    engine_cmd_submit_wait(&e);
    printf("  compressed, %s path: %ld host allocations, each failed in turn, nothing leaked\n",
           path == PATH_SIMPLE ? "simple" : "recorded", calls);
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

/* ---- 4. refusals ---- */

/* The message names what is wrong: btf_material_validate's words or
 * libbtf_vk's own (either may see it first), `needle` or `or_needle`. */
static void expect_refused(btf_vk_context *ctx, vk_test_messages *msgs, const char *needle,
                           const char *or_needle) {
    btf_vk_material_info mi = {.material = &csmall};
    btf_vk_material *m = (btf_vk_material *)msgs;
    int errors = msgs->errors;
    assert_int_equal(btf_vk_material_create(ctx, &mi, &m), BTF_VK_ERROR_INVALID_ARGUMENT);
    assert_null(m);
    assert_int_equal(msgs->errors, errors + 1);
    int found = strstr(msgs->last, needle) || strstr(msgs->last, or_needle);
    if (!found)
        printf("  expected \"%s\" or \"%s\" in: %s\n", needle, or_needle, msgs->last);
    assert_true(found);
}

static void test_refusals(void **state) {
    (void)state;
    vk_test_messages msgs = {0};
    btf_vk_context *ctx = make_context(NULL, NULL, &msgs);
    btf_material *m = &csmall;
    uint16_t keep = m->indices[0][5];
    m->indices[0][5] = (uint16_t)m->codebook_size;
    expect_refused(ctx, &msgs, "texel (5, 0) holds entry 8", "texel 5 holds entry 8");
    m->indices[0][5] = keep;

    m->index_bits = 8;
    m->codebook_size = 300; /* 8-bit indices cannot hold it */
    expect_refused(ctx, &msgs, "8-bit indices", "8 bits");
    m->codebook_size = 8;

    m->index_views = 0;
    expect_refused(ctx, &msgs, "0 views an index map", "index_views 0");
    m->index_views = m->n_views;

    float kept = m->codebook[3][7];
    m->codebook[3][7] = NAN;
    expect_refused(ctx, &msgs, "view 3 codebook entry 0 channel 1 parameter 2",
                   "view 3 codebook entry 0");
    m->codebook[3][7] = kept;

    uint16_t *map = m->indices[0];
    m->indices[0] = NULL;
    expect_refused(ctx, &msgs, "index map 0 is missing", "not loaded");
    m->indices[0] = map;

    btf_vk_material_info mi = {.material = m};
    btf_vk_material *ok = NULL;
    assert_int_equal(btf_vk_material_create(ctx, &mi, &ok), BTF_VK_SUCCESS);
    btf_vk_material_destroy(ctx, ok);
    btf_vk_context_destroy(ctx);
    assert_int_equal(gpu.messages, 0);
}

static int setup(void **state) {
    (void)state;
    btf_error err;
    if (demo_procedural_material(16, 16, 2, &cmat, &err) != BTF_OK ||
        demo_procedural_material(16, 16, 2, &dmat, &err) != BTF_OK ||
        demo_procedural_material(8, 8, 1, &csmall, &err) != BTF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    if (vk_test_compress(&cmat, 32, cmat.n_views) != 0 ||
        vk_test_compress(&csmall, 8, csmall.n_views) != 0) {
        fprintf(stderr, "vk_test_compress failed\n");
        return 1;
    }
    vk_test_decode_into(&cmat, &dmat);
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
    btf_material_free(&cmat);
    btf_material_free(&dmat);
    btf_material_free(&csmall);
    if (gpu.messages != 0) {
        fprintf(stderr, "%d validation messages\n", gpu.messages);
        return 1;
    }
    return 0;
}

int main(void) {
    vk_test_gpu(&gpu, "vk_compressed");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_decode_then_blend),
        cmocka_unit_test(test_device_bytes),
        cmocka_unit_test(test_recorded_matches_simple),
        cmocka_unit_test(test_simple_path_allocation_failure),
        cmocka_unit_test(test_recorded_path_allocation_failure),
        cmocka_unit_test(test_refusals),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
