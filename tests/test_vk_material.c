/* libbtf_vk materials: device bytes (queried = allocated), precisions and
 * what they cost, view subsets, refusal of materials whose sampling
 * disagrees, out-of-memory at every host allocation and over a device
 * budget with nothing leaked. */
#include "vk_patch.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

#define W 64
#define H 64

static demo_gpu gpu;
static vk_patch scene;     /* target, patch mesh and its buffers */
static btf_material mat;   /* 16x16, 2 lobes, UBO2003 */
static btf_material small; /* 8x8, 1 lobe: the allocation-failure runs */

static btf_vk_context *make_context(const VkAllocationCallbacks *cb, VkDeviceSize budget,
                                    vk_test_messages *msgs) {
    return vk_patch_context(NULL, cb, budget, msgs);
}

/* ---- rendering the patch head-on, for the precision comparison ---- */

static void render_patch_on(demo_target *t, btf_vk_context *ctx, btf_vk_material *m, float tiles,
                            float *rgba) {
    const float camera[3] = {0.5f, 0.8f, 2.0f}, light[3] = {-0.3f, 0.4f, 0.85f};
    vk_patch_draw j;
    vk_patch_draw_init(&j, ctx, m, &scene, camera, light);
    j.draw.uv_scale[0] = j.draw.uv_scale[1] = tiles;
    btf_vk_frame_begin(ctx);
    const float clear[4] = {0, 0, 0, 0};
    assert_int_equal(demo_target_render(&gpu, t, clear, vk_patch_record, &j, rgba), 0);
}

static void render_near_normal(btf_vk_context *ctx, btf_vk_material *m, uint32_t variant,
                               float *rgba) {
    const float camera[3] = {0.0f, 0.0f, 6.0f}, light[3] = {0.5f, -0.2f, 0.7f};
    vk_patch_draw j;
    vk_patch_draw_init(&j, ctx, m, &scene, camera, light);
    j.draw.variant = variant;
    btf_vk_frame_begin(ctx);
    const float clear[4] = {0, 0, 0, 0};
    assert_int_equal(demo_target_render(&gpu, &scene.target, clear, vk_patch_record, &j, rgba), 0);
}

static void render_patch(btf_vk_context *ctx, btf_vk_material *m, float *rgba) {
    render_patch_on(&scene.target, ctx, m, 2.0f, rgba); /* minified: the mipmaps are used */
}

/* ---- tests ---- */

static void test_device_bytes_and_precisions(void **state) {
    (void)state;
    vk_test_messages msgs = {0};
    btf_vk_context *ctx = make_context(NULL, 0, &msgs);
    VkDeviceSize ctx_bytes = btf_vk_context_device_bytes(ctx);
    assert_true(ctx_bytes > 0);
    static float ref[W * H * 4], img[W * H * 4];
    static const btf_vk_param_format formats[] = {BTF_VK_PARAM_FLOAT32, BTF_VK_PARAM_FLOAT16,
                                                  BTF_VK_PARAM_UNORM8};
    VkDeviceSize bytes[3];
    for (int f = 0; f < 3; f++) {
        btf_vk_material_info mi = {.material = &mat, .format = formats[f]};
        VkDeviceSize queried = 0;
        assert_int_equal(btf_vk_material_query_device_bytes(ctx, &mi, &queried), BTF_VK_SUCCESS);
        assert_int_equal(btf_vk_context_device_bytes(ctx),
                         ctx_bytes); /* a query allocates nothing */
        btf_vk_material *m = NULL;
        assert_int_equal(btf_vk_material_create(ctx, &mi, &m), BTF_VK_SUCCESS);
        bytes[f] = btf_vk_material_device_bytes(m);
        assert_int_equal(bytes[f], queried);
        assert_int_equal(btf_vk_context_device_bytes(ctx), ctx_bytes + bytes[f]);
        /* At least the parameter maps themselves: 81 layers of 16x16 x 8 groups x texel. */
        VkDeviceSize texel = f == 0 ? 16 : (f == 1 ? 8 : 4);
        assert_true(bytes[f] >= 81u * 16u * 16u * 8u * texel);
        render_patch(ctx, m, f == 0 ? ref : img);
        if (f > 0) {
            double worst = 0.0, sum = 0.0, mean_ref = 0.0;
            for (size_t i = 0; i < (size_t)W * H; i++) {
                for (int k = 0; k < 3; k++) {
                    double d = fabs((double)img[4 * i + (size_t)k] - ref[4 * i + (size_t)k]);
                    worst = d > worst ? d : worst;
                    sum += d;
                    mean_ref += ref[4 * i + (size_t)k];
                }
            }
            sum /= 3.0 * W * H;
            mean_ref /= 3.0 * W * H;
            printf("  %-8s %8llu device bytes (float32: %llu), image error against float32: "
                   "mean %.2e, max %.2e (mean value %.3f)\n",
                   btf_vk_param_format_name(formats[f]), (unsigned long long)bytes[f],
                   (unsigned long long)bytes[0], sum, worst, mean_ref);
            assert_true(mean_ref > 0.02);
            /* half: 11-bit mantissa; 8 bits per parameter over its whole range. */
            assert_true(sum < (f == 1 ? 2e-3 : 3e-2) * mean_ref);
        }
        btf_vk_material_destroy(ctx, m);
        assert_int_equal(btf_vk_context_device_bytes(ctx), ctx_bytes);
    }
    assert_true(bytes[1] < bytes[0]);
    assert_true(bytes[2] < bytes[1]);

    /* Only the views a camera near the normal can use: the same picture for
     * fewer bytes. The patch spans [-1,1]^2, the camera is 6 units above its
     * centre, so every view direction is within 15 degrees of the normal. */
    int subset[81], n_sub = 0;
    const float axis[3] = {0.0f, 0.0f, 1.0f};
    assert_int_equal(btf_vk_views_for_cone(ctx, &mat, axis, 15.0f, 0, subset, &n_sub),
                     BTF_VK_SUCCESS);
    assert_true(n_sub > 1 && n_sub < 81);
    for (int i = 0; i < n_sub; i++)
        assert_true(mat.view_dirs[subset[i]].theta_deg <= 45.0f);
    int n_all = 0;
    assert_int_equal(btf_vk_views_for_cone(ctx, &mat, axis, 90.0f, 0, subset + 0, &n_all),
                     BTF_VK_SUCCESS);
    assert_int_equal(n_all, 81);
    assert_int_equal(btf_vk_views_for_cone(ctx, &mat, axis, 15.0f, 0, subset, &n_sub),
                     BTF_VK_SUCCESS);
    btf_vk_material_info full = {.material = &mat};
    btf_vk_material_info part = {.material = &mat, .views = subset, .n_views = n_sub};
    btf_vk_material *mf = NULL, *mp = NULL;
    assert_int_equal(btf_vk_material_create(ctx, &full, &mf), BTF_VK_SUCCESS);
    assert_int_equal(btf_vk_material_create(ctx, &part, &mp), BTF_VK_SUCCESS);
    VkDeviceSize sub = btf_vk_material_device_bytes(mp);
    static float a[W * H * 4], b[W * H * 4];
    render_near_normal(ctx, mf, BTF_VK_VARIANT_FULL, a);
    render_near_normal(ctx, mp, BTF_VK_VARIANT_FULL, b);
    assert_memory_equal(a, b, sizeof a);
    render_near_normal(ctx, mf, BTF_VK_VARIANT_EXACT, a);
    render_near_normal(ctx, mp, BTF_VK_VARIANT_EXACT, b);
    assert_memory_equal(a, b, sizeof a);
    printf("  views within 15 deg of the normal: %d of 81, %llu device bytes (all: %llu), "
           "%.1f%% saved, identical image\n",
           n_sub, (unsigned long long)sub, (unsigned long long)bytes[0],
           100.0 * (1.0 - (double)sub / (double)bytes[0]));
    assert_true(sub < bytes[0]);
    btf_vk_material_destroy(ctx, mf);
    btf_vk_material_destroy(ctx, mp);

    btf_vk_context_destroy(ctx);
    assert_int_equal(msgs.errors, 0);
    assert_int_equal(gpu.messages, 0);
}

/* What filtering the non-linear parameters costs: a patch tiled 16 times
 * (4 texels per pixel) rendered with the mipmaps, and without them, against
 * the average of 8x8 nearest-texel samples per pixel (the reflectance the
 * pixel's footprint really has). */
static void test_minification_cost(void **state) {
    (void)state;
    enum { SS = 8 };
    vk_test_messages msgs = {0};
    demo_target big;
    assert_int_equal(demo_target_create(&gpu, W * SS, H * SS, &big), 0);
    btf_vk_init_info ii = demo_gpu_init_info(&gpu);
    ii.render_pass = scene.target.pass; /* compatible with big's pass */
    ii.message = vk_test_on_message;
    ii.message_user = &msgs;
    btf_vk_context *ctx = NULL;
    assert_int_equal(btf_vk_context_create(&ii, &ctx), BTF_VK_SUCCESS);
    btf_vk_material_info trilinear = {.material = &mat};
    btf_vk_material_info nearest = {
        .material = &mat, .filter = BTF_VK_FILTER_NEAREST, .mip_levels = 1};
    btf_vk_material *mt = NULL, *mn = NULL;
    assert_int_equal(btf_vk_material_create(ctx, &trilinear, &mt), BTF_VK_SUCCESS);
    assert_int_equal(btf_vk_material_create(ctx, &nearest, &mn), BTF_VK_SUCCESS);
    float *hi = malloc(sizeof(float) * 4 * W * H * SS * SS);
    static float truth[W * H * 4], mip[W * H * 4], alias[W * H * 4];
    assert_non_null(hi);
    render_patch_on(&big, ctx, mn, 16.0f, hi);
    for (int y = 0; y < H; y++) {
        for (int x = 0; x < W; x++) {
            for (int k = 0; k < 4; k++) {
                double sum = 0.0;
                for (int sy = 0; sy < SS; sy++) {
                    for (int sx = 0; sx < SS; sx++)
                        sum += hi[(((size_t)(y * SS + sy) * W * SS) + (size_t)(x * SS + sx)) * 4 +
                                  (size_t)k];
                }
                truth[((size_t)y * W + (size_t)x) * 4 + (size_t)k] = (float)(sum / (SS * SS));
            }
        }
    }
    free(hi);
    render_patch_on(&scene.target, ctx, mt, 16.0f, mip);
    render_patch_on(&scene.target, ctx, mn, 16.0f, alias);
    double e_mip = 0.0, e_alias = 0.0, mean = 0.0;
    for (size_t i = 0; i < (size_t)W * H; i++) {
        for (int k = 0; k < 3; k++) {
            size_t o = 4 * i + (size_t)k;
            e_mip += fabs((double)mip[o] - truth[o]);
            e_alias += fabs((double)alias[o] - truth[o]);
            mean += truth[o];
        }
    }
    e_mip /= 3.0 * W * H;
    e_alias /= 3.0 * W * H;
    mean /= 3.0 * W * H;
    printf("  4:1 minification, mean abs error against the 8x8 supersampled image (mean %.3f): "
           "mipmapped parameters %.4f (%.1f%%), one nearest sample %.4f (%.1f%%)\n",
           mean, e_mip, 100.0 * e_mip / mean, e_alias, 100.0 * e_alias / mean);
    /* Mipmaps must beat aliasing, though filtering parameters is not free. */
    assert_true(e_mip < e_alias);
    assert_true(mean > 0.02);
    btf_vk_material_destroy(ctx, mt);
    btf_vk_material_destroy(ctx, mn);
    btf_vk_context_destroy(ctx);
    demo_target_destroy(&gpu, &big);
    assert_int_equal(gpu.messages, 0);
}

static void test_sampling_mismatch_is_refused(void **state) {
    (void)state;
    vk_test_messages msgs = {0};
    btf_vk_context *ctx = make_context(NULL, 0, &msgs);
    btf_vk_material *m = NULL;

    btf_vk_material_info mi = {.material = &small, .expect_sampling = BTF_SAMPLING_UBO2014};
    assert_int_equal(btf_vk_material_create(ctx, &mi, &m), BTF_VK_ERROR_MISMATCH);
    assert_null(m);
    assert_non_null(strstr(msgs.last, "ubo2014"));

    btf_vk_material_info mv = {.material = &small, .expect_views = 151};
    assert_int_equal(btf_vk_material_create(ctx, &mv, &m), BTF_VK_ERROR_MISMATCH);
    btf_vk_material_info ml = {.material = &small, .expect_lights = 80};
    assert_int_equal(btf_vk_material_create(ctx, &ml, &m), BTF_VK_ERROR_MISMATCH);

    /* The material claims UBO2003 but one of its views sits 3 degrees off. */
    btf_direction saved = small.view_dirs[17];
    small.view_dirs[17] = btf_direction_from_angles(saved.theta_deg + 3.0f, saved.phi_deg);
    btf_vk_material_info mo = {.material = &small};
    assert_int_equal(btf_vk_material_create(ctx, &mo, &m), BTF_VK_ERROR_MISMATCH);
    assert_non_null(strstr(msgs.last, "view 17"));
    small.view_dirs[17] = saved;

    /* Matching expectations are accepted. */
    btf_vk_material_info ok = {.material = &small,
                               .expect_sampling = BTF_SAMPLING_UBO2003,
                               .expect_views = 81,
                               .expect_lights = 81};
    assert_int_equal(btf_vk_material_create(ctx, &ok, &m), BTF_VK_SUCCESS);
    btf_vk_material_destroy(ctx, m);

    /* A non-finite parameter, an unloaded view, a bad view index. */
    float keep = small.params[3][7];
    small.params[3][7] = NAN;
    m = NULL;
    assert_int_equal(btf_vk_material_create(ctx, &mo, &m), BTF_VK_ERROR_INVALID_ARGUMENT);
    assert_null(m);
    small.params[3][7] = keep;
    int bad_views[2] = {0, 81};
    btf_vk_material_info mb = {.material = &small, .views = bad_views, .n_views = 2};
    assert_int_equal(btf_vk_material_create(ctx, &mb, &m), BTF_VK_ERROR_INVALID_ARGUMENT);

    btf_vk_context_destroy(ctx);
    assert_int_equal(gpu.messages, 0);
}

static void test_every_host_allocation_failure(void **state) {
    (void)state;
    counting c = {0};
    VkAllocationCallbacks cb = callbacks(&c);
    vk_test_messages msgs = {0};
    /* The context first: each of its allocations failing in turn. */
    btf_vk_init_info ii = demo_gpu_init_info(&gpu);
    ii.render_pass = scene.target.pass;
    ii.allocator = &cb;
    long before = c.calls;
    btf_vk_context *ctx = NULL;
    assert_int_equal(btf_vk_context_create(&ii, &ctx), BTF_VK_SUCCESS);
    btf_vk_context_destroy(ctx);
    long ctx_calls = c.calls - before;
    assert_int_equal(c.live, 0);
    gpu.expect_oom = 1;
    for (long n = 1; n <= ctx_calls; n++) {
        c.fail_at = c.calls + n;
        ctx = NULL;
        btf_vk_result r = btf_vk_context_create(&ii, &ctx);
        c.fail_at = 0;
        assert_int_equal(r, BTF_VK_ERROR_OUT_OF_HOST_MEMORY);
        assert_null(ctx);
        assert_int_equal(c.live, 0);
    }

    ctx = make_context(&cb, 0, &msgs);
    long live = c.live;
    VkDeviceSize dev_bytes = btf_vk_context_device_bytes(ctx);
    btf_vk_material_info mi = {.material = &small, .table_size = 32};
    before = c.calls;
    btf_vk_material *m = NULL;
    assert_int_equal(btf_vk_material_create(ctx, &mi, &m), BTF_VK_SUCCESS);
    btf_vk_material_destroy(ctx, m);
    long upload_calls = c.calls - before;
    assert_int_equal(c.live, live);
    assert_true(upload_calls > 10);
    for (long n = 1; n <= upload_calls; n++) {
        c.fail_at = c.calls + n;
        m = NULL;
        btf_vk_result r = btf_vk_material_create(ctx, &mi, &m);
        c.fail_at = 0;
        assert_int_equal(r, BTF_VK_ERROR_OUT_OF_HOST_MEMORY);
        assert_null(m);
        assert_int_equal(c.live, live);
        assert_int_equal(btf_vk_context_device_bytes(ctx), dev_bytes);
    }
    gpu.expect_oom = 0;
    printf("  context: %ld host allocations, upload: %ld; each failed in turn, nothing leaked "
           "(%d out-of-memory returns reported by the layer)\n",
           ctx_calls, upload_calls, gpu.oom_reports);
    assert_true(gpu.oom_reports > 0);
    /* Still works afterwards. */
    assert_int_equal(btf_vk_material_create(ctx, &mi, &m), BTF_VK_SUCCESS);
    btf_vk_material_destroy(ctx, m);
    btf_vk_context_destroy(ctx);
    assert_int_equal(c.live, 0);
    assert_int_equal(gpu.messages, 0);
}

static void test_device_budget(void **state) {
    (void)state;
    vk_test_messages msgs = {0};
    btf_vk_context *probe = make_context(NULL, 0, &msgs);
    VkDeviceSize ring = btf_vk_context_device_bytes(probe);
    btf_vk_material_info mi = {.material = &small};
    VkDeviceSize need = 0;
    assert_int_equal(btf_vk_material_query_device_bytes(probe, &mi, &need), BTF_VK_SUCCESS);
    btf_vk_context_destroy(probe);

    /* Room for the material's block but not for its staging copy as well. */
    btf_vk_context *ctx = make_context(NULL, ring + need + need / 4, &msgs);
    btf_vk_material *m = NULL;
    assert_int_equal(btf_vk_material_create(ctx, &mi, &m), BTF_VK_ERROR_OUT_OF_DEVICE_MEMORY);
    assert_null(m);
    assert_int_equal(btf_vk_context_device_bytes(ctx), ring);
    btf_vk_context_destroy(ctx);
    /* Twice the material (block + staging) fits. */
    ctx = make_context(NULL, ring + 3 * need, &msgs);
    assert_int_equal(btf_vk_material_create(ctx, &mi, &m), BTF_VK_SUCCESS);
    btf_vk_material_destroy(ctx, m);
    btf_vk_context_destroy(ctx);
    assert_int_equal(gpu.messages, 0);
}

int main(void) {
    vk_test_gpu(&gpu, "vk_material");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_device_bytes_and_precisions),
        cmocka_unit_test(test_minification_cost),
        cmocka_unit_test(test_sampling_mismatch_is_refused),
        cmocka_unit_test(test_every_host_allocation_failure),
        cmocka_unit_test(test_device_budget),
    };
    vk_patch_group = (vk_patch_fixture){&gpu, &scene, &mat, &small, W, H};
    return cmocka_run_group_tests(tests, vk_patch_group_setup, vk_patch_group_teardown);
}
