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
#include "vk_upload_paths.h"

#define W 64
#define H 64

static demo_gpu gpu;
static vk_patch scene;
static btf_material mat;   /* 16x16, 2 lobes, UBO2003 */
static btf_material small; /* 8x8, 1 lobe: the allocation-failure runs */

/* ---- 1. the recorded path renders what the simple path renders ---- */

static void test_recorded_matches_simple(void **state) {
    (void)state;
    vk_test_messages msgs = {0};
    btf_vk_context *ctx = make_context(NULL, NULL, &msgs);
    VkDeviceSize ctx_bytes = btf_vk_context_device_bytes(ctx);
    static float simple_img[W * H * 4], recorded_img[W * H * 4];
    static const btf_vk_param_format formats[] = {BTF_VK_PARAM_FLOAT32, BTF_VK_PARAM_UNORM8};
    engine_cmd e;
    engine_cmd_create(&gpu, &e);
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

/* ---- 2. every host allocation failing in turn, on both paths: vk_upload_paths.h ---- */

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

int main(void) {
    vk_test_gpu(&gpu, "vk_upload");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_recorded_matches_simple),
        cmocka_unit_test(test_simple_path_allocation_failure),
        cmocka_unit_test(test_recorded_path_allocation_failure),
        cmocka_unit_test(test_float32_falls_back_to_float16),
    };
    vk_patch_group = (vk_patch_fixture){&gpu, &scene, &mat, &small, W, H};
    return cmocka_run_group_tests(tests, vk_patch_group_setup, vk_patch_group_teardown);
}
