/* libbtf_vk with compressed materials (issue 15, btf_gpu_layout.h):
 *
 * - decode then blend: a compressed material renders as the same material
 *   decoded into ordinary parameter maps and filtered by the sampler
 *   (bilinear and nearest), so the compressed module's manual filtering is
 *   the hardware's;
 * - the mip levels' own codebook entries: within K and the levels' texels,
 *   the codebook image within 4096 rows for K 65536;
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
#include "vk_upload_paths.h"

#define W 64
#define H 64

static int mip_dim(int d, int l) {
    return d >> l > 0 ? d >> l : 1;
}

static demo_gpu gpu;
static vk_patch scene;      /* target, patch mesh and its buffers */
static btf_material cmat;   /* 16x16, 2 lobes, compressed: K 32, one index map */
static btf_material dmat;   /* cmat decoded into parameter maps */
static btf_material csmall; /* 8x8, 1 lobe, K 8: the allocation-failure runs */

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

/* ---- 1. decode, evaluate, blend = the decoded maps filtered ---- */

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
            printf("  %s, %s: compressed against its decoded maps: "
                   "mean difference %.2e, max %.2e (mean value %.3f)\n",
                   filters[f] == BTF_VK_FILTER_NEAREST ? "nearest" : "bilinear",
                   btf_vk_param_format_name(formats[p]), diff, worst, mean);
            assert_true(mean > 0.02);
            /* Both modules evaluate the lobes of the same footprint texels
             * with the same float weights, then blend (nearest: the same
             * texel), so only the decode can differ: measured on lavapipe
             * 0 for float32 and float16, mean 1.6e-8, max 2.1e-7 for unorm8
             * (bilinear; nearest 1.2e-8, 1.2e-7). When the sampler blended
             * the decoded maps' parameters, its 8-bit fixed-point weights
             * allowed 5e-3 of the value. */
            assert_true(diff < 1e-5 * mean + 1e-7);
            assert_true(worst < 1e-5);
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

/* The mip levels' entries (btf_gpu_mip_entries): at most K and the
 * level's texels, so 8-bit maps hold them; the codebook image's rows for
 * K 65536 and the largest index maps a device takes stay within the 4096
 * every device allows. */
static void test_mip_entry_rows(void **state) {
    (void)state;
    static const int ks[] = {1, 7, 64, 256, 1020, 65536};
    for (size_t i = 0; i < sizeof ks / sizeof ks[0]; i++)
        for (int side = 1; side <= 16384; side *= 2) {
            int k = ks[i], levels = btf_gpu_mip_levels(side, side / 2 > 0 ? side / 2 : 1, 0);
            int base = k;
            for (int l = 1; l < levels; l++) {
                int kl = btf_gpu_mip_entries(k, side, side / 2 > 0 ? side / 2 : 1, l);
                size_t texels =
                    (size_t)mip_dim(side, l) * (size_t)mip_dim(side / 2 > 0 ? side / 2 : 1, l);
                assert_true(kl >= 1 && kl <= k && (size_t)kl <= texels);
                assert_int_equal(btf_gpu_mip_base(k, side, side / 2 > 0 ? side / 2 : 1, l), base);
                base += kl;
            }
            int cw = btf_gpu_codebook_width(k);
            assert_true((base + cw - 1) / cw <= 4096);
        }
    int cw = btf_gpu_codebook_width(65536);
    int rows = (btf_gpu_mip_base(65536, 16384, 16384, 15) + cw - 1) / cw;
    printf("  K 65536, 16384 x 16384 index maps: codebook image %d x %d\n", cw, rows);
    assert_true(rows <= 4096);
}

/* ---- 3. both upload paths; every allocation failing in turn: vk_upload_paths.h ---- */

static void test_recorded_matches_simple(void **state) {
    (void)state;
    vk_test_messages msgs = {0};
    btf_vk_context *ctx = make_context(NULL, NULL, &msgs);
    engine_cmd e;
    engine_cmd_create(&gpu, &e);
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

/* cmat and csmall procedural (vk_patch_group_setup), then compressed;
 * dmat the decoded cmat. */
static int setup(void **state) {
    if (vk_patch_group_setup(state) != 0)
        return 1;
    btf_error err;
    if (demo_procedural_material(16, 16, 2, &dmat, &err) != BTF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    if (vk_test_compress(&cmat, 32, cmat.n_views) != 0 ||
        vk_test_compress(&csmall, 8, csmall.n_views) != 0) {
        fprintf(stderr, "vk_test_compress failed\n");
        return 1;
    }
    vk_test_decode_into(&cmat, &dmat);
    return 0;
}

static int teardown(void **state) {
    btf_material_free(&dmat);
    return vk_patch_group_teardown(state);
}

int main(void) {
    vk_test_gpu(&gpu, "vk_compressed");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_decode_then_blend),
        cmocka_unit_test(test_device_bytes),
        cmocka_unit_test(test_mip_entry_rows),
        cmocka_unit_test(test_recorded_matches_simple),
        cmocka_unit_test(test_simple_path_allocation_failure),
        cmocka_unit_test(test_recorded_path_allocation_failure),
        cmocka_unit_test(test_refusals),
    };
    vk_patch_group = (vk_patch_fixture){&gpu, &scene, &cmat, &csmall, W, H};
    return cmocka_run_group_tests(tests, setup, teardown);
}
