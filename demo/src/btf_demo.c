/* btf-demo: a headless offscreen render of a BTF-textured sphere through
 * libbtf_vk, written as PNG (sRGB, tone-mapped) and EXR (linear). */
#include "demo_gpu.h"

#include "btf/btf_image.h"
#include "btf/btf_material.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

/* Where the default material is synthesised and fitted once (the build folder). */
#ifndef BTF_DEMO_CACHE_DIR
#define BTF_DEMO_CACHE_DIR "demo-cache"
#endif
/* The `btf` command built beside btf-demo. */
#ifndef BTF_DEMO_CLI
#define BTF_DEMO_CLI "btf"
#endif
#define DEFAULT_MATERIAL_SIZE 64

typedef struct options {
    const char *material;
    const char *out;
    const char *exr;
    const char *device;
    int size;
    int tiles;
    int lobes;
    float light[2], camera[2];
    uint32_t variant;
    btf_vk_param_format format;
    int validate;
} options;

static void usage(FILE *f) {
    fprintf(f,
            "usage: btf-demo [--material M.exr|procedural] [--out sphere.png] [--exr sphere.exr] "
            "[--size N]\n"
            "                [--light THETA,PHI] [--camera THETA,PHI] [--mode proposed|lafortune]\n"
            "                [--device NAME] [--tiles K] [--format float32|float16|unorm8]\n"
            "                [--lobes K (procedural)] [--nearest-view] [--nearest-light]\n"
            "                [--exact] [--validate]\n\n"
            "Renders a BTF-textured sphere offscreen with libbtf_vk and writes it as PNG\n"
            "(sRGB, tone-mapped) and optionally EXR (linear radiance). Angles in degrees:\n"
            "theta from the axis towards the default camera, phi from +x towards +y (up).\n"
            "Without --material the default is the synthetic wool BTF (btf synth), fitted\n"
            "with the paper's model (btf fit) on first use and cached under the build\n"
            "folder (" BTF_DEMO_CACHE_DIR ", or $BTF_DEMO_CACHE). --material procedural\n"
            "uses demo_procedural_material instead: the paper's model written down\n"
            "directly for a woven pattern, no fitting.\n"
            "--mode lafortune drops the polynomial remap; --nearest-view, --nearest-light and\n"
            "--exact pick the shader's specialisation variants (--exact: triangle-walk\n"
            "interpolation instead of the lookup table); --validate enables the Khronos\n"
            "validation layer and fails on any message.\n"
            "Exit codes: 0 success, 1 runtime error, 2 usage error.\n");
}

static int parse_int(const char *s, int lo, int hi, int *out) {
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < lo || v > hi)
        return 0;
    *out = (int)v;
    return 1;
}

static int parse_pair(const char *s, float out[2]) {
    char *end;
    errno = 0;
    double a = strtod(s, &end);
    if (errno || end == s || *end != ',')
        return 0;
    const char *t = end + 1;
    double b = strtod(t, &end);
    if (errno || end == t || *end || !isfinite(a) || !isfinite(b))
        return 0;
    out[0] = (float)a;
    out[1] = (float)b;
    return 1;
}

static int parse_args(int argc, char **argv, options *o) {
    memset(o, 0, sizeof *o);
    o->out = "sphere.png";
    o->size = 512;
    o->tiles = 4;
    o->lobes = 2;
    o->light[0] = 50.0f;
    o->light[1] = 120.0f;
    o->camera[0] = 25.0f;
    o->camera[1] = 90.0f;
    for (int i = 1; i < argc; ++i) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
#define NEED_VALUE                                                                                 \
    if (!v) {                                                                                      \
        fprintf(stderr, "btf-demo: %s needs a value\n", a);                                        \
        return 2;                                                                                  \
    }                                                                                              \
    ++i;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            return -1;
        } else if (!strcmp(a, "--material")) {
            NEED_VALUE o->material = v;
        } else if (!strcmp(a, "--out")) {
            NEED_VALUE o->out = v;
        } else if (!strcmp(a, "--exr")) {
            NEED_VALUE o->exr = v;
        } else if (!strcmp(a, "--device")) {
            NEED_VALUE o->device = v;
        } else if (!strcmp(a, "--size")) {
            NEED_VALUE if (!parse_int(v, 16, 4096, &o->size)) {
                fprintf(stderr, "btf-demo: --size %s: expected 16..4096\n", v);
                return 2;
            }
        } else if (!strcmp(a, "--tiles")) {
            NEED_VALUE if (!parse_int(v, 1, 256, &o->tiles)) {
                fprintf(stderr, "btf-demo: --tiles %s: expected 1..256\n", v);
                return 2;
            }
        } else if (!strcmp(a, "--lobes")) {
            NEED_VALUE if (!parse_int(v, 1, 4, &o->lobes)) {
                fprintf(stderr, "btf-demo: --lobes %s: expected 1..4\n", v);
                return 2;
            }
        } else if (!strcmp(a, "--light")) {
            NEED_VALUE if (!parse_pair(v, o->light)) {
                fprintf(stderr, "btf-demo: --light %s: expected THETA,PHI in degrees\n", v);
                return 2;
            }
        } else if (!strcmp(a, "--camera")) {
            NEED_VALUE if (!parse_pair(v, o->camera)) {
                fprintf(stderr, "btf-demo: --camera %s: expected THETA,PHI in degrees\n", v);
                return 2;
            }
        } else if (!strcmp(a, "--mode")) {
            NEED_VALUE if (!strcmp(v, "proposed")) {
                o->variant &= ~(uint32_t)BTF_VK_VARIANT_NO_REMAP;
            }
            else if (!strcmp(v, "lafortune")) {
                o->variant |= BTF_VK_VARIANT_NO_REMAP;
            }
            else {
                fprintf(stderr, "btf-demo: --mode %s: expected proposed or lafortune\n", v);
                return 2;
            }
        } else if (!strcmp(a, "--format")) {
            NEED_VALUE if (!strcmp(v, "float32")) {
                o->format = BTF_VK_PARAM_FLOAT32;
            }
            else if (!strcmp(v, "float16")) {
                o->format = BTF_VK_PARAM_FLOAT16;
            }
            else if (!strcmp(v, "unorm8")) {
                o->format = BTF_VK_PARAM_UNORM8;
            }
            else {
                fprintf(stderr, "btf-demo: --format %s: expected float32, float16 or unorm8\n", v);
                return 2;
            }
        } else if (!strcmp(a, "--nearest-view")) {
            o->variant |= BTF_VK_VARIANT_NEAREST_VIEW;
        } else if (!strcmp(a, "--nearest-light")) {
            o->variant |= BTF_VK_VARIANT_NEAREST_LIGHT;
        } else if (!strcmp(a, "--exact")) {
            o->variant |= BTF_VK_VARIANT_EXACT;
        } else if (!strcmp(a, "--validate")) {
            o->validate = 1;
        } else {
            fprintf(stderr, "btf-demo: unknown option '%s' (see --help)\n", a);
            return 2;
        }
#undef NEED_VALUE
    }
    return 0;
}

/* Runs argv[0] with its arguments and waits; 0 when it exited with 0. */
static int run_command(char *const argv[]) {
    fflush(stdout);
    pid_t pid = fork();
    if (pid < 0) {
        fprintf(stderr, "btf-demo: fork: %s\n", strerror(errno));
        return 1;
    }
    if (pid == 0) {
        execv(argv[0], argv);
        fprintf(stderr, "btf-demo: cannot run %s: %s\n", argv[0], strerror(errno));
        _exit(127);
    }
    int status = 0;
    while (waitpid(pid, &status, 0) < 0) {
        if (errno != EINTR) {
            fprintf(stderr, "btf-demo: waitpid: %s\n", strerror(errno));
            return 1;
        }
    }
    return WIFEXITED(status) && WEXITSTATUS(status) == 0 ? 0 : 1;
}

/* The default material: synthetic wool, synthesised and fitted once, then
 * read from the cache. Writes the material path into `path`. */
static int default_material(char *path, size_t cap) {
    const char *dir = getenv("BTF_DEMO_CACHE");
    if (!dir || !*dir)
        dir = BTF_DEMO_CACHE_DIR;
    char data[4096], size[24], threads[24];
    snprintf(size, sizeof size, "%d", DEFAULT_MATERIAL_SIZE);
    long cores = sysconf(_SC_NPROCESSORS_ONLN);
    snprintf(threads, sizeof threads, "%ld", cores > 0 ? cores : 1);
    if ((size_t)snprintf(path, cap, "%s/wool%s.exr", dir, size) >= cap ||
        (size_t)snprintf(data, sizeof data, "%s/wool%s", dir, size) >= sizeof data) {
        fprintf(stderr, "btf-demo: cache path %s too long\n", dir);
        return 1;
    }
    struct stat st;
    if (stat(path, &st) == 0)
        return 0;
    if (mkdir(dir, 0777) != 0 && errno != EEXIST) {
        fprintf(stderr, "btf-demo: cannot create %s: %s\n", dir, strerror(errno));
        return 1;
    }
    printf("default material: synthesising and fitting the wool BTF once into %s\n", path);
    char *synth[] = {BTF_DEMO_CLI, "synth", "--material", "wool",  "--size",  size,
                     "--out",      data,    "--threads",  threads, "--quiet", NULL};
    if (run_command(synth) != 0) {
        fprintf(stderr, "btf-demo: '%s synth' failed (try --material procedural)\n", BTF_DEMO_CLI);
        return 1;
    }
    /* btf fit writes the material atomically, so an interrupted run leaves no
     * half material behind and the next run starts again. */
    char *fit[] = {BTF_DEMO_CLI, "fit", data, "-o", path, "--threads", threads, "-q", NULL};
    if (run_command(fit) != 0) {
        fprintf(stderr, "btf-demo: '%s fit' failed (try --material procedural)\n", BTF_DEMO_CLI);
        return 1;
    }
    return 0;
}

static double now_seconds(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void print_message(void *user, btf_vk_severity severity, const char *message) {
    (void)user;
    if (severity != BTF_VK_SEVERITY_INFO)
        fprintf(stderr, "btf_vk %s: %s\n", severity == BTF_VK_SEVERITY_ERROR ? "error" : "warning",
                message);
}

typedef struct scene {
    btf_vk_context *ctx;
    btf_vk_material *material;
    btf_vk_draw_info draw;
    int result;
} scene;

static int record(void *user, VkCommandBuffer cmd) {
    scene *s = user;
    btf_vk_result r = btf_vk_cmd_draw(s->ctx, cmd, s->material, &s->draw);
    if (r != BTF_VK_SUCCESS) {
        fprintf(stderr, "btf-demo: btf_vk_cmd_draw: %s\n", btf_vk_strerror(r));
        return 1;
    }
    return 0;
}

/* A simple exponential tone map: linear near black, never clips hard. */
static float tone_map(float x) {
    if (!(x > 0.0f))
        return 0.0f;
    return 1.0f - expf(-1.6f * x);
}

static int run(const options *o) {
    int rc = 1;
    btf_material mat;
    memset(&mat, 0, sizeof mat);
    btf_error err;
    memset(&err, 0, sizeof err);
    double t0 = now_seconds();
    char cached[4200];
    const char *source = o->material;
    if (source && !strcmp(source, "procedural")) {
        if (demo_procedural_material(64, 64, o->lobes, &mat, &err) != BTF_OK) {
            fprintf(stderr, "btf-demo: procedural material: %s\n", err.message);
            return 1;
        }
        source = "procedural (demo_procedural_material)";
    } else {
        if (!source) {
            if (default_material(cached, sizeof cached) != 0)
                return 1;
            source = cached;
        }
        btf_material_read_info ri = {.path = source};
        if (btf_material_read(&ri, &mat, &err) != BTF_OK) {
            fprintf(stderr, "btf-demo: %s\n", err.message);
            return 1;
        }
    }
    printf("material: %s, %dx%d texels, %d views x %d lights, model %s, %d lobes, remap degree "
           "%d\n",
           source, mat.width, mat.height, mat.n_views, mat.n_lights, btf_model_name(mat.model),
           mat.lobes, mat.poly_degree);

    demo_gpu gpu;
    demo_gpu_info gi = {.validation = o->validate, .device_name = o->device};
    int g = demo_gpu_create(&gi, &gpu);
    if (g != 0) {
        fprintf(stderr, "btf-demo: %s\n", gpu.error);
        demo_gpu_destroy(&gpu);
        btf_material_free(&mat);
        return 1;
    }
    printf("device: %s\n", gpu.props.deviceName);

    demo_target target;
    demo_mesh mesh;
    memset(&mesh, 0, sizeof mesh);
    demo_buffer vb, ib;
    memset(&vb, 0, sizeof vb);
    memset(&ib, 0, sizeof ib);
    btf_vk_context *ctx = NULL;
    btf_vk_material *gm = NULL;
    float *rgba = NULL;
    float *rgb = NULL;
    if (demo_target_create(&gpu, o->size, o->size, &target) != 0) {
        fprintf(stderr, "btf-demo: %s\n", gpu.error);
        goto done;
    }
    btf_vk_init_info ii = demo_gpu_init_info(&gpu);
    ii.render_pass = target.pass;
    ii.message = print_message;
    btf_vk_result r = btf_vk_context_create(&ii, &ctx);
    if (r != BTF_VK_SUCCESS) {
        fprintf(stderr, "btf-demo: btf_vk_context_create: %s\n", btf_vk_strerror(r));
        goto done;
    }
    btf_vk_material_info mi = {.material = &mat, .format = o->format};
    double t1 = now_seconds();
    r = btf_vk_material_create(ctx, &mi, &gm);
    if (r != BTF_VK_SUCCESS) {
        fprintf(stderr, "btf-demo: btf_vk_material_create: %s\n", btf_vk_strerror(r));
        goto done;
    }
    double t2 = now_seconds();
    printf("upload: %.1f MiB on the device (%s parameters), %.0f ms\n",
           (double)btf_vk_material_device_bytes(gm) / (1024.0 * 1024.0),
           btf_vk_param_format_name(o->format), 1000.0 * (t2 - t1));

    if (demo_mesh_sphere(128, 64, &mesh) != 0 ||
        demo_buffer_create(&gpu, VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, mesh.vertices,
                           mesh.n_vertices * sizeof *mesh.vertices, &vb) != 0 ||
        demo_buffer_create(&gpu, VK_BUFFER_USAGE_INDEX_BUFFER_BIT, mesh.indices,
                           mesh.n_indices * sizeof *mesh.indices, &ib) != 0) {
        fprintf(stderr, "btf-demo: sphere mesh: %s\n", gpu.error);
        goto done;
    }

    scene s;
    memset(&s, 0, sizeof s);
    s.ctx = ctx;
    s.material = gm;
    float dir[3], eye[3], target_pt[3] = {0.0f, 0.0f, 0.0f};
    /* Spherical angles in the world with y up and z towards the default camera. */
    demo_direction(o->camera[0], o->camera[1], dir);
    float cam_dir[3] = {dir[0], dir[1], dir[2]};
    for (int i = 0; i < 3; ++i)
        eye[i] = 3.4f * cam_dir[i];
    float up[3] = {0.0f, 1.0f, 0.0f};
    if (fabsf(cam_dir[1]) > 0.999f) {
        up[1] = 0.0f;
        up[2] = -1.0f;
    }
    float view[16], proj[16];
    demo_mat4_look_at(eye, target_pt, up, view);
    demo_mat4_perspective(38.0f, 1.0f, 0.5f, 10.0f, proj);
    demo_mat4_identity(s.draw.world_from_object);
    demo_mat4_mul(proj, view, s.draw.clip_from_object);
    memcpy(s.draw.camera_position, eye, sizeof eye);
    s.draw.vertex_buffer = vb.buffer;
    s.draw.index_buffer = ib.buffer;
    s.draw.index_type = VK_INDEX_TYPE_UINT32;
    s.draw.count = mesh.n_indices;
    /* The sphere's u runs around 2 pi, v over pi: twice the tiles along u keeps texels square. */
    s.draw.uv_scale[0] = 2.0f * (float)o->tiles;
    s.draw.uv_scale[1] = (float)o->tiles;
    btf_vk_light light = {.type = BTF_VK_LIGHT_DIRECTIONAL, .intensity = {1.0f, 1.0f, 1.0f}};
    demo_direction(o->light[0], o->light[1], light.position);
    s.draw.lights = &light;
    s.draw.light_count = 1;
    s.draw.variant = o->variant;

    rgba = malloc((size_t)o->size * (size_t)o->size * 4 * sizeof(float));
    rgb = malloc((size_t)o->size * (size_t)o->size * 3 * sizeof(float));
    if (!rgba || !rgb) {
        fprintf(stderr, "btf-demo: out of memory for a %dx%d image\n", o->size, o->size);
        goto done;
    }
    r = btf_vk_prepare(ctx, gm, o->variant);
    if (r != BTF_VK_SUCCESS) {
        fprintf(stderr, "btf-demo: btf_vk_prepare: %s\n", btf_vk_strerror(r));
        goto done;
    }
    const float clear[4] = {0.02f, 0.02f, 0.025f, 1.0f};
    btf_vk_frame_begin(ctx);
    double t3 = now_seconds();
    if (demo_target_render(&gpu, &target, clear, record, &s, rgba) != 0) {
        fprintf(stderr, "btf-demo: render: %s\n", gpu.error[0] ? gpu.error : "draw failed");
        goto done;
    }
    double t4 = now_seconds();
    printf("render: %dx%d in %.1f ms (incl. readback)\n", o->size, o->size, 1000.0 * (t4 - t3));

    size_t n = (size_t)o->size * (size_t)o->size;
    for (size_t i = 0; i < n; ++i) {
        for (int c = 0; c < 3; ++c)
            rgb[3 * i + (size_t)c] = rgba[4 * i + (size_t)c];
    }
    if (o->exr) {
        btf_image_write_info wi = {.path = o->exr,
                                   .width = o->size,
                                   .height = o->size,
                                   .channels = 3,
                                   .pixels = rgb,
                                   .bits = 32};
        if (btf_image_write_exr(&wi, &err) != BTF_OK) {
            fprintf(stderr, "btf-demo: %s\n", err.message);
            goto done;
        }
        printf("wrote %s\n", o->exr);
    }
    for (size_t i = 0; i < 3 * n; ++i)
        rgb[i] = tone_map(rgb[i]);
    btf_image_write_info pi = {.path = o->out,
                               .width = o->size,
                               .height = o->size,
                               .channels = 3,
                               .pixels = rgb,
                               .bits = 8,
                               .colorspace = BTF_COLORSPACE_SRGB};
    if (btf_image_write_png(&pi, &err) != BTF_OK) {
        fprintf(stderr, "btf-demo: %s\n", err.message);
        goto done;
    }
    printf("wrote %s (total %.1f s)\n", o->out, now_seconds() - t0);
    rc = 0;

done:
    free(rgba);
    free(rgb);
    demo_buffer_destroy(&gpu, &vb);
    demo_buffer_destroy(&gpu, &ib);
    demo_mesh_free(&mesh);
    btf_vk_material_destroy(ctx, gm);
    btf_vk_context_destroy(ctx);
    demo_target_destroy(&gpu, &target);
    demo_gpu_destroy(&gpu);
    if (o->validate && gpu.messages) {
        fprintf(stderr, "btf-demo: %d validation messages\n", gpu.messages);
        rc = 1;
    }
    btf_material_free(&mat);
    return rc;
}

int main(int argc, char **argv) {
    options o;
    int p = parse_args(argc, argv, &o);
    if (p < 0)
        return 0;
    if (p > 0)
        return p;
    return run(&o);
}
