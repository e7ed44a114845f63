/* Meshes from files through libbtf_vk, under the validation layer: golden
 * images of one material on the cushion as glTF with its own tangents, glTF
 * without (generated), and OBJ (generated); the mirrored-UV twin shades as
 * the mirror image of the original (and would not with a wrong tangent
 * sign); btf-demo --mesh renders the same offscreen.
 *
 * Scenes: 128 x 128, the 32 x 32 two-lobe procedural material of
 * demo_procedural_material, float32 parameters, nearest texels without
 * mipmaps, the cushion (tests/data/meshes) centred into the unit sphere with
 * its UVs x 3, btf-demo's camera (3.4 units, 38 degrees) at theta 55, phi 110
 * and a directional light at 50, 150. Tolerance: tests/golden/TOLERANCE.md
 * (3 codes of the tone-mapped sRGB PNG, at most 0.5% of the pixels over);
 * regenerate with tests/golden/regenerate (BTF_GOLDEN_REGENERATE=1). */
#include "btf/btf_image.h"
#include "btf/btf_util.h"
#include "demo_mesh_import.h"
#include "test_vk_common.h"

#include <math.h>
#include <string.h>

#ifndef BTF_GOLDEN_DIR
#error "BTF_GOLDEN_DIR must name tests/golden"
#endif
#ifndef BTF_DEMO_EXE
#error "BTF_DEMO_EXE must name the btf-demo program"
#endif

#define SIZE         128
#define TEX          32
#define FOV_DEG      38.0f
#define EYE          3.4f
#define GOLDEN_CODES 3     /* TOLERANCE.md */
#define GOLDEN_SHARE 0.005 /* TOLERANCE.md */
#define N_PIXELS     (SIZE * SIZE)

static struct {
    demo_gpu gpu;
    demo_target target;
    btf_vk_context *ctx;
    btf_material mat;
    btf_vk_material *gm;
    vk_test_messages msgs;
    char mesh_dir[4096];
    char *dir;
    int regenerate;
} fx;

/* A mesh on the device. */
typedef struct gpu_mesh {
    demo_mesh m;
    demo_buffer vb, ib;
} gpu_mesh;

static void load_mesh(const char *name, gpu_mesh *g) {
    char path[4200], err[1024];
    snprintf(path, sizeof path, "%s/%s", fx.mesh_dir, name);
    demo_mesh_import_info info = {.uv_scale = {3.0f, 3.0f}, .normalise = 1};
    int rc = demo_mesh_import(path, &info, &g->m, err, sizeof err);
    if (rc)
        printf("%s\n", err);
    assert_int_equal(rc, 0);
}

static void upload(gpu_mesh *g) {
    assert_int_equal(demo_buffer_create(&fx.gpu, VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, g->m.vertices,
                                        g->m.n_vertices * sizeof *g->m.vertices, &g->vb),
                     0);
    assert_int_equal(demo_buffer_create(&fx.gpu, VK_BUFFER_USAGE_INDEX_BUFFER_BIT, g->m.indices,
                                        g->m.n_indices * sizeof *g->m.indices, &g->ib),
                     0);
}

static void release(gpu_mesh *g) {
    demo_buffer_destroy(&fx.gpu, &g->vb);
    demo_buffer_destroy(&fx.gpu, &g->ib);
    demo_mesh_free(&g->m);
}

typedef struct draw_ctx {
    btf_vk_draw_info d;
} draw_ctx;

static int record(void *user, VkCommandBuffer cmd) {
    draw_ctx *c = user;
    return btf_vk_cmd_draw(fx.ctx, cmd, fx.gm, &c->d) == BTF_VK_SUCCESS ? 0 : 1;
}

/* Renders g with the camera and the light at (theta, phi) each. */
static void render(const gpu_mesh *g, float cam_theta, float cam_phi, float light_theta,
                   float light_phi, float *rgba) {
    draw_ctx c;
    memset(&c, 0, sizeof c);
    float dir[3], eye[3], origin[3] = {0, 0, 0}, up[3] = {0, 1, 0}, view[16], proj[16];
    demo_direction(cam_theta, cam_phi, dir);
    for (int i = 0; i < 3; i++)
        eye[i] = EYE * dir[i];
    demo_mat4_look_at(eye, origin, up, view);
    demo_mat4_perspective(FOV_DEG, 1.0f, 0.5f, 10.0f, proj);
    demo_mat4_mul(proj, view, c.d.clip_from_object);
    demo_mat4_identity(c.d.world_from_object);
    memcpy(c.d.camera_position, eye, sizeof eye);
    c.d.vertex_buffer = g->vb.buffer;
    c.d.index_buffer = g->ib.buffer;
    c.d.index_type = VK_INDEX_TYPE_UINT32;
    c.d.count = g->m.n_indices;
    btf_vk_light light = {.type = BTF_VK_LIGHT_DIRECTIONAL, .intensity = {1, 1, 1}};
    demo_direction(light_theta, light_phi, light.position);
    c.d.lights = &light;
    c.d.light_count = 1;
    btf_vk_frame_begin(fx.ctx);
    const float clear[4] = {0, 0, 0, 0};
    assert_int_equal(demo_target_render(&fx.gpu, &fx.target, clear, record, &c, rgba), 0);
    assert_int_equal(fx.gpu.messages, 0);
    assert_int_equal(fx.msgs.errors, 0);
}

/* The render as a golden stores it: btf-demo's tone map, sRGB 8-bit codes. */
static void to_codes(const float *rgba, unsigned char *codes) {
    for (size_t i = 0; i < N_PIXELS; i++)
        for (int c = 0; c < 3; c++) {
            float l = rgba[4 * i + (size_t)c];
            float t = l > 0.0f ? 1.0f - expf(-1.6f * l) : 0.0f;
            codes[3 * i + (size_t)c] = (unsigned char)(btf_linear_to_srgb(t) * 255.0f + 0.5f);
        }
}

/* Pixels whose worst channel differs by more than GOLDEN_CODES; *max_out the largest difference. */
static int pixels_over(const unsigned char *a, const unsigned char *b, int *max_out) {
    int over = 0, worst = 0;
    for (size_t i = 0; i < N_PIXELS; i++) {
        int w = 0;
        for (int c = 0; c < 3; c++) {
            int d = abs((int)a[3 * i + (size_t)c] - (int)b[3 * i + (size_t)c]);
            w = d > w ? d : w;
        }
        over += w > GOLDEN_CODES;
        worst = w > worst ? w : worst;
    }
    if (max_out)
        *max_out = worst;
    return over;
}

/* Pixels that are not the clear colour (the mesh's coverage). */
static int covered(const float *rgba) {
    int n = 0;
    for (size_t i = 0; i < N_PIXELS; i++)
        n += rgba[4 * i + 3] > 0.5f;
    return n;
}

static void write_codes(const char *path, const unsigned char *codes) {
    static float rgb[N_PIXELS * 3];
    for (size_t i = 0; i < (size_t)N_PIXELS * 3; i++)
        rgb[i] = (float)codes[i] / 255.0f;
    btf_error err;
    /* LINEAR: the codes are written as they are (they are sRGB already). */
    btf_image_write_info wi = {.path = path,
                               .width = SIZE,
                               .height = SIZE,
                               .channels = 3,
                               .pixels = rgb,
                               .bits = 8,
                               .colorspace = BTF_COLORSPACE_LINEAR};
    assert_int_equal(btf_image_write_png(&wi, &err), BTF_OK);
}

static void compare_golden(const char *name, const float *rgba) {
    static unsigned char got[N_PIXELS * 3], want[N_PIXELS * 3];
    to_codes(rgba, got);
    char file[4200];
    snprintf(file, sizeof file, "%s/%s.png", BTF_GOLDEN_DIR, name);
    btf_image img;
    btf_error err;
    btf_image_load_info li = {.path = file, .colorspace = BTF_COLORSPACE_LINEAR};
    int have = btf_image_load(&li, &img, &err) == BTF_OK;
    if (have) {
        have = img.width == SIZE && img.height == SIZE;
        for (size_t i = 0; have && i < (size_t)N_PIXELS * 3; i++)
            want[i] = (unsigned char)lrintf(img.pixels[i] * 255.0f);
        btf_image_free(&img);
    }
    int worst = 0, over = have ? pixels_over(got, want, &worst) : N_PIXELS;
    int ok = have && over <= (int)(GOLDEN_SHARE * N_PIXELS);
    printf("  %-22s golden: %s, max %d codes, %d pixels over %d codes (allowed %d)\n", name,
           have ? "compared" : "MISSING", worst, over, GOLDEN_CODES,
           (int)(GOLDEN_SHARE * N_PIXELS));
    if (fx.regenerate || !ok) {
        char actual[256];
        snprintf(actual, sizeof actual, "%s-actual.png", name);
        char *path = btf_test_path(fx.dir, actual);
        write_codes(path, got);
        printf("    render: %s\n", path);
        free(path);
        if (fx.regenerate) {
            write_codes(file, got);
            printf("    regenerated %s\n", file);
            return;
        }
    }
    if (!have)
        fail_msg("%s missing: run tests/golden/regenerate", file);
    assert_true(ok);
}

static float img_a[N_PIXELS * 4], img_b[N_PIXELS * 4];

/* The three files of one cushion: each against its golden, and with each
 * other: OBJ and glTF without tangents get the same generated tangents (same
 * image within the golden tolerance); the glTF's own analytic tangents
 * differ from generated ones by a few degrees at most, which moves only a
 * few pixels of this material by more than 3 codes. */
static void test_mesh_goldens(void **state) {
    (void)state;
    static const char *const files[3] = {"cushion.gltf", "cushion_notangents.gltf", "cushion.obj"};
    static const char *const names[3] = {"mesh_gltf_tangents", "mesh_gltf_generated", "mesh_obj"};
    static unsigned char codes[3][N_PIXELS * 3];
    for (int k = 0; k < 3; k++) {
        gpu_mesh g;
        memset(&g, 0, sizeof g);
        load_mesh(files[k], &g);
        upload(&g);
        render(&g, 55.0f, 110.0f, 50.0f, 150.0f, img_a);
        release(&g);
        int n = covered(img_a);
        printf("  %s: %d of %d pixels covered\n", files[k], n, N_PIXELS);
        assert_true(n > N_PIXELS / 5 && n < N_PIXELS * 4 / 5);
        compare_golden(names[k], img_a);
        to_codes(img_a, codes[k]);
    }
    int worst, over = pixels_over(codes[1], codes[2], &worst);
    printf("  glTF without tangents vs OBJ: max %d codes, %d pixels over\n", worst, over);
    assert_true(over <= (int)(GOLDEN_SHARE * N_PIXELS));
    over = pixels_over(codes[0], codes[1], &worst);
    printf("  glTF tangents vs generated: max %d codes, %d pixels over\n", worst, over);
    assert_true(over <= (int)(0.02 * N_PIXELS));
}

/* The twin is the cushion mirrored in x with the UVs kept: its UV layout is
 * mirrored (w = -1). Seen by the mirrored camera under the mirrored light
 * (phi -> 180 - phi), it must be the mirror image of the original's render:
 * the shader's tangent frame, hence the BTF's local light and view
 * directions, mirror with it only when w is right. Checked for the OBJ
 * (generated tangents) and the glTF (the file's). Then the same twin with
 * its w forced to +1 (the bug this guards against) is shown to differ. */
static void test_mirrored_twin_shades_the_same(void **state) {
    (void)state;
    static unsigned char a[N_PIXELS * 3], b[N_PIXELS * 3];
    static const char *const pairs[2][2] = {{"cushion.obj", "cushion_mirrored.obj"},
                                            {"cushion.gltf", "cushion_mirrored.gltf"}};
    for (int k = 0; k < 3; k++) {
        const char *const *p = pairs[k == 2 ? 0 : k];
        gpu_mesh g, t;
        memset(&g, 0, sizeof g);
        memset(&t, 0, sizeof t);
        load_mesh(p[0], &g);
        load_mesh(p[1], &t);
        if (k == 2)
            for (uint32_t i = 0; i < t.m.n_vertices; i++)
                t.m.vertices[i].tangent[3] = 1.0f;
        upload(&g);
        upload(&t);
        render(&g, 55.0f, 110.0f, 50.0f, 150.0f, img_a);
        render(&t, 55.0f, 70.0f, 50.0f, 30.0f, img_b);
        release(&g);
        release(&t);
        /* b mirrored left-right */
        for (int y = 0; y < SIZE; y++)
            for (int x = 0; x < SIZE / 2; x++)
                for (int c = 0; c < 4; c++) {
                    size_t i = ((size_t)y * SIZE + (size_t)x) * 4 + (size_t)c;
                    size_t j = ((size_t)y * SIZE + (size_t)(SIZE - 1 - x)) * 4 + (size_t)c;
                    float s = img_b[i];
                    img_b[i] = img_b[j];
                    img_b[j] = s;
                }
        to_codes(img_a, a);
        to_codes(img_b, b);
        int worst, over = pixels_over(a, b, &worst);
        printf("  %s vs mirrored %s%s: max %d codes, %d pixels over %d codes\n", p[0], p[1],
               k == 2 ? " with w forced to +1" : "", worst, over, GOLDEN_CODES);
        if (k < 2) {
            assert_true(covered(img_a) > N_PIXELS / 5);
            assert_true(over <= (int)(GOLDEN_SHARE * N_PIXELS));
        } else {
            assert_true(over > 20 * (int)(GOLDEN_SHARE * N_PIXELS));
        }
    }
}

/* btf-demo --mesh: the same offscreen render through the program, under
 * --validate (which fails on any validation message). */
static void test_btf_demo_mesh(void **state) {
    (void)state;
    char *png = btf_test_path(fx.dir, "demo_cushion.png");
    char *log = btf_test_path(fx.dir, "demo_cushion.log");
    int rc = btf_test_system("'%s' --material procedural --validate --size 96 --mesh "
                             "'%s/cushion.gltf' --uv-scale 3 --out '%s' > '%s' 2>&1",
                             BTF_DEMO_EXE, fx.mesh_dir, png, log);
    char *text = btf_test_read_file(log, NULL);
    assert_non_null(text);
    printf("%s", text);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(text, "mesh: "));
    assert_non_null(strstr(text, "1024 triangles"));
    free(text);
    btf_image img;
    btf_error err;
    btf_image_load_info li = {.path = png};
    assert_int_equal(btf_image_load(&li, &img, &err), BTF_OK);
    assert_int_equal(img.width, 96);
    /* The cushion in the middle, lit; the corner is btf-demo's clear colour. */
    const float *centre = img.pixels + ((size_t)48 * 96 + 48) * 3;
    assert_true(centre[0] + centre[1] + centre[2] > 0.1f);
    assert_true(img.pixels[0] < 0.05f);
    btf_image_free(&img);
    free(png);
    free(log);
}

static int setup(void **state) {
    (void)state;
    btf_error err;
    if (demo_procedural_material(TEX, TEX, 2, &fx.mat, &err) != BTF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    if (demo_target_create(&fx.gpu, SIZE, SIZE, &fx.target) != 0) {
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
    return btf_vk_material_create(fx.ctx, &mi, &fx.gm) == BTF_VK_SUCCESS ? 0 : 1;
}

static int teardown(void **state) {
    (void)state;
    btf_vk_material_destroy(fx.ctx, fx.gm);
    btf_vk_context_destroy(fx.ctx);
    demo_target_destroy(&fx.gpu, &fx.target);
    demo_gpu_destroy(&fx.gpu);
    btf_material_free(&fx.mat);
    if (fx.gpu.messages != 0 || fx.msgs.errors != 0) {
        fprintf(stderr, "%d validation messages, %d libbtf_vk errors\n", fx.gpu.messages,
                fx.msgs.errors);
        return 1;
    }
    return 0;
}

int main(void) {
    const char *data = getenv("BTF_TEST_DATA");
    snprintf(fx.mesh_dir, sizeof fx.mesh_dir, "%s/meshes", data ? data : "tests/data");
    vk_test_gpu(&fx.gpu, "vk_mesh");
    const char *regen = getenv("BTF_GOLDEN_REGENERATE");
    fx.regenerate = regen && *regen && strcmp(regen, "0") != 0;
    fx.dir = btf_test_dir("vk_mesh");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_mesh_goldens),
        cmocka_unit_test(test_mirrored_twin_shades_the_same),
        cmocka_unit_test(test_btf_demo_mesh),
    };
    int rc = cmocka_run_group_tests(tests, setup, teardown);
    free(fx.dir);
    return rc;
}
