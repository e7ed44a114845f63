/* btf-view: look at a fitted BTF material interactively (view.h). */
#include "view.h"

#include "demo_mesh_import.h"

#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>

#include "btf/btf_image.h"

#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#define EXIT_SIGINT 130

static volatile sig_atomic_t interrupted;

static void on_signal(int sig) {
    interrupted = sig;
}

typedef struct options {
    const char *material; /* file, "procedural", or NULL: the default wool */
    const char *dataset;
    const char *device;
    const char *screenshot;
    const char *script;
    const char *mesh;  /* file, "sphere", or NULL: the cushion */
    float uv_scale[2]; /* 0,0: the mesh's default */
    int frames;        /* 0: until closed */
    int width, height;
    int vsync;
    int validate;
    demo_mode mode;
    btf_vk_param_format format;
    btf_vk_filter filter;
} options;

typedef struct viewer {
    options o;
    GLFWwindow *win;
    view_vk vk;
    int vk_ok;
    btf_vk_context *ctx;
    btf_material mat;
    btf_vk_material *gm;
    demo_mesh mesh;
    demo_buffer vb, ib;
    demo_pipe raw;
    int have_raw;
    int have_material_file;
    char material_path[4200];
    char dataset_path[4200];
    float uv_scale[2];
    view_state s;
    uint32_t prepared_variant;
    demo_mode prepared_mode;
    /* mouse */
    int drag; /* 0 none, 1 orbit, 2 pan, 3 light */
    double mx, my;
    int ui;
    char glfw_error[512];
} viewer;

static void usage(FILE *f) {
    fprintf(f, "usage: btf-view [MATERIAL.exr|procedural] [--mesh FILE|sphere] [--uv-scale U[,V]]\n"
               "                [--dataset DIR] [--mode proposed|lafortune|raw]\n"
               "                [--format float32|float16|unorm8] [--nearest-texel] [--size WxH]\n"
               "                [--no-vsync] [--device NAME] [--validate]\n"
               "                [--script FILE] [--frames N] [--screenshot FILE.png]\n\n"
               "Shows a BTF material on a mesh in a window, drawn through libbtf_vk as an\n"
               "engine draws it (subpass 0 of the viewer's render pass, linear radiance),\n"
               "tone-mapped as btf-demo's PNGs, with a Dear ImGui panel in the same pass.\n"
               "Without MATERIAL: btf-demo's default (the synthetic wool, fitted on first use\n"
               "and cached; its images are the default --dataset for --mode raw).\n"
               "--mesh FILE: OBJ, glTF 2.0, PLY or another format assimp reads, with UVs\n"
               "(tangents generated when the file has none), centred and scaled into the unit\n"
               "sphere; --mesh sphere: btf-demo's UV sphere. Default: btfkit's cushion\n"
               "(" BTF_DEMO_MESH_DIR "/cushion.gltf).\n"
               "--uv-scale U[,V] multiplies the mesh's UVs (the material's tiling): default 3\n"
               "for the cushion, 1 for a file, 8,4 for the sphere (btf-demo's).\n\n"
               "Mouse: left drag orbits the camera, middle drag (or shift + left) pans, the\n"
               "wheel zooms, right drag moves the light. Keys: 1 proposed, 2 lafortune, 3 raw\n"
               "(the measured images of --dataset); V nearest view, L nearest\n"
               "light, E exact barycentrics (the specialisation variants); F next parameter\n"
               "format, T trilinear / nearest texels (both re-upload); P point light on/off;\n"
               "H hide the panel; R reset the camera; Esc or Q quit.\n"
               "The panel shows the frame time, the device memory of the material\n"
               "(btf_vk_material_device_bytes, plus the context and the raw images when\n"
               "loaded), the variant and the swapchain.\n\n"
               "--size WxH   window size (default 960x720); --no-vsync presents with MAILBOX or\n"
               "             IMMEDIATE where the surface has them (default FIFO, vsync).\n"
               "--validate   Khronos validation layer on; any message makes the exit status 1.\n"
               "--frames N   exit after N frames; --screenshot FILE.png writes the last of them\n"
               "             (--frames defaults to 1 with it) as shown, panel included.\n"
               "--script FILE  steps of an unattended run, one a line: FRAME COMMAND [ARGS];\n"
               "             a step applies before frame FRAME (0: the first) is drawn, steps of\n"
               "             one frame in file order; '#' starts a comment. Commands:\n"
               "               camera THETA PHI [DIST]   camera direction (btf-demo's angles)\n"
               "               orbit DX DY | pan DX DY   as a left / middle drag of DX,DY pixels\n"
               "               zoom CLICKS               as the wheel (positive: closer)\n"
               "               light THETA PHI           light direction (btf-demo's angles)\n"
               "               drag-light DX DY          as a right drag\n"
               "               point on|off [DIST]       point light at DIST (default 3) along it\n"
               "               mode proposed|lafortune|raw\n"
               "               variant nearest-view|nearest-light|exact on|off\n"
               "               format float32|float16|unorm8   filter trilinear|nearest\n"
               "               panel on|off              resize W H    minimise    restore\n"
               "               screenshot FILE.png       the frame as presented\n"
               "               close                     as the window's close button\n"
               "             Without --frames a script run ends at `close` (or the window's).\n\n"
               "Without a display (no X server) btf-view exits with status 1 and says so: render\n"
               "headless with btf-demo instead (btf-demo --out sphere.png).\n"
               "Exit codes: 0 closed, 1 runtime error, 2 usage error, 130 interrupted (SIGINT),\n"
               "143 terminated (SIGTERM); both signals shut down cleanly first.\n");
}

static int parse_size(const char *v, int *w, int *h) {
    char *end;
    errno = 0;
    long a = strtol(v, &end, 10);
    if (errno || end == v || *end != 'x')
        return 0;
    const char *t = end + 1;
    long b = strtol(t, &end, 10);
    if (errno || end == t || *end || a < 64 || b < 64 || a > 8192 || b > 8192)
        return 0;
    *w = (int)a;
    *h = (int)b;
    return 1;
}

static int parse_mode(const char *v, demo_mode *out) {
    static const char *const names[] = {"proposed", "lafortune", "raw"};
    for (int i = 0; i < 3; ++i)
        if (!strcmp(v, names[i])) {
            *out = (demo_mode)i;
            return 1;
        }
    return 0;
}

static int parse_format(const char *v, btf_vk_param_format *out) {
    static const char *const names[] = {"float32", "float16", "unorm8"};
    for (int i = 0; i < 3; ++i)
        if (!strcmp(v, names[i])) {
            *out = (btf_vk_param_format)i;
            return 1;
        }
    return 0;
}

static int has_png_extension(const char *path) {
    size_t n = strlen(path);
    return n > 4 && (!strcmp(path + n - 4, ".png") || !strcmp(path + n - 4, ".PNG"));
}

/* 0 ok, -1 done (help/version), 2 usage error. */
static int parse_args(int argc, char **argv, options *o) {
    memset(o, 0, sizeof *o);
    o->width = 960;
    o->height = 720;
    o->vsync = 1;
    int frames_given = 0;
    for (int i = 1; i < argc; ++i) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            return -1;
        }
        if (!strcmp(a, "--version")) {
            printf("btf-view (btfkit) %s\n", BTF_VERSION_STRING);
            return -1;
        }
        if (!strcmp(a, "--no-vsync")) {
            o->vsync = 0;
            continue;
        }
        if (!strcmp(a, "--validate")) {
            o->validate = 1;
            continue;
        }
        if (!strcmp(a, "--nearest-texel")) {
            o->filter = BTF_VK_FILTER_NEAREST;
            continue;
        }
        if (a[0] != '-') {
            if (o->material) {
                fprintf(stderr, "btf-view: one material only ('%s' and '%s')\n", o->material, a);
                return 2;
            }
            o->material = a;
            continue;
        }
        static const char *const valued[] = {"--dataset", "--device",  "--screenshot", "--script",
                                             "--frames",  "--size",    "--mode",       "--format",
                                             "--mesh",    "--uv-scale"};
        int known = 0;
        for (size_t k = 0; k < sizeof valued / sizeof valued[0]; ++k)
            known |= !strcmp(a, valued[k]);
        if (!known) {
            fprintf(stderr, "btf-view: unknown option '%s' (see --help)\n", a);
            return 2;
        }
        if (!v) {
            fprintf(stderr, "btf-view: %s needs a value\n", a);
            return 2;
        }
        ++i;
        if (!strcmp(a, "--dataset")) {
            o->dataset = v;
        } else if (!strcmp(a, "--mesh")) {
            o->mesh = v;
        } else if (!strcmp(a, "--uv-scale")) {
            if (!demo_parse_uv_scale(v, o->uv_scale)) {
                fprintf(stderr, "btf-view: --uv-scale %s: expected U or U,V (non-zero factors)\n",
                        v);
                return 2;
            }
        } else if (!strcmp(a, "--device")) {
            o->device = v;
        } else if (!strcmp(a, "--screenshot")) {
            if (!has_png_extension(v)) {
                fprintf(stderr, "btf-view: --screenshot %s: writes PNG; name the file *.png\n", v);
                return 2;
            }
            o->screenshot = v;
        } else if (!strcmp(a, "--script")) {
            o->script = v;
        } else if (!strcmp(a, "--frames")) {
            char *end;
            errno = 0;
            long n = strtol(v, &end, 10);
            if (errno || end == v || *end || n < 1 || n > 10000000) {
                fprintf(stderr, "btf-view: --frames %s: expected 1..10000000\n", v);
                return 2;
            }
            o->frames = (int)n;
            frames_given = 1;
        } else if (!strcmp(a, "--size")) {
            if (!parse_size(v, &o->width, &o->height)) {
                fprintf(stderr, "btf-view: --size %s: expected WxH, each 64..8192\n", v);
                return 2;
            }
        } else if (!strcmp(a, "--mode")) {
            if (!parse_mode(v, &o->mode)) {
                fprintf(stderr, "btf-view: --mode %s: expected proposed, lafortune or raw\n", v);
                return 2;
            }
        } else if (!strcmp(a, "--format")) {
            if (!parse_format(v, &o->format)) {
                fprintf(stderr, "btf-view: --format %s: expected float32, float16 or unorm8\n", v);
                return 2;
            }
        }
    }
    if (o->screenshot && !frames_given)
        o->frames = 1;
    return 0;
}

/* ---- camera and light ---- */

static void normalize3(float v[3]) {
    float l = sqrtf(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (l > 0.0f)
        for (int i = 0; i < 3; ++i)
            v[i] /= l;
}

static void cross3(const float a[3], const float b[3], float out[3]) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/* Rotates v about the unit axis by angle (radians), Rodrigues. */
static void rotate(float v[3], const float axis[3], float angle) {
    float c = cosf(angle), s = sinf(angle), k[3], out[3];
    cross3(axis, v, k);
    float d = axis[0] * v[0] + axis[1] * v[1] + axis[2] * v[2];
    for (int i = 0; i < 3; ++i)
        out[i] = v[i] * c + k[i] * s + axis[i] * d * (1.0f - c);
    memcpy(v, out, sizeof out);
}

/* The camera's right and up vectors (world), as demo_mat4_look_at builds them. */
static void camera_basis(const view_state *s, float right[3], float up[3]) {
    float fwd[3] = {-s->cam_dir[0], -s->cam_dir[1], -s->cam_dir[2]};
    float world_up[3] = {0.0f, 1.0f, 0.0f};
    cross3(fwd, world_up, right);
    normalize3(right);
    cross3(right, fwd, up);
    normalize3(up);
}

void view_state_reset_camera(view_state *s) {
    demo_direction(25.0f, 90.0f, s->cam_dir); /* btf-demo's --camera default */
    s->cam_dist = 3.4f;
    memset(s->target, 0, sizeof s->target);
}

#define VIEW_RAD_PER_PX 0.01f

void view_orbit(view_state *s, float dx, float dy) {
    float yaxis[3] = {0.0f, 1.0f, 0.0f}, right[3], up[3];
    rotate(s->cam_dir, yaxis, -dx * VIEW_RAD_PER_PX);
    camera_basis(s, right, up);
    float before[3];
    memcpy(before, s->cam_dir, sizeof before);
    rotate(s->cam_dir, right, dy * VIEW_RAD_PER_PX);
    normalize3(s->cam_dir);
    if (fabsf(s->cam_dir[1]) > 0.995f) /* not over the pole: the up vector would flip */
        memcpy(s->cam_dir, before, sizeof before);
}

void view_pan(view_state *s, float dx, float dy, float height_px) {
    float right[3], up[3];
    camera_basis(s, right, up);
    /* A pixel at the target's depth: 2 d tan(fov / 2) / height. */
    float px = 2.0f * s->cam_dist * tanf(0.5f * 38.0f * 3.14159265f / 180.0f) /
               (height_px > 1.0f ? height_px : 1.0f);
    for (int i = 0; i < 3; ++i)
        s->target[i] += (-dx * right[i] + dy * up[i]) * px;
}

void view_zoom(view_state *s, float clicks) {
    s->cam_dist *= powf(0.9f, clicks);
    if (s->cam_dist < 1.2f)
        s->cam_dist = 1.2f;
    if (s->cam_dist > 30.0f)
        s->cam_dist = 30.0f;
}

void view_drag_light(view_state *s, float dx, float dy) {
    float right[3], up[3];
    camera_basis(s, right, up);
    /* Dragging right moves the light to the right, as seen. */
    rotate(s->light_dir, up, dx * VIEW_RAD_PER_PX);
    rotate(s->light_dir, right, -dy * VIEW_RAD_PER_PX);
    normalize3(s->light_dir);
}

void view_variant_name(uint32_t variant, demo_mode mode, char *buf, size_t cap) {
    if (mode == DEMO_MODE_RAW) {
        snprintf(buf, cap, "raw (btf-demo's pipeline)");
        return;
    }
    if (mode == DEMO_MODE_LAFORTUNE)
        variant |= BTF_VK_VARIANT_NO_REMAP;
    buf[0] = '\0';
    size_t len = 0;
    static const char *const names[] = {"no-remap", "nearest-light", "nearest-view", "exact"};
    for (int b = 0; b < 4; ++b)
        if (variant & (1u << b))
            len += (size_t)snprintf(buf + len, len < cap ? cap - len : 0, "%s%s", len ? "+" : "",
                                    names[b]);
    if (!len)
        snprintf(buf, cap, "full");
}

/* ---- material and meshes ---- */

static void print_message(void *user, btf_vk_severity severity, const char *message) {
    (void)user;
    if (severity != BTF_VK_SEVERITY_INFO)
        fprintf(stderr, "btf_vk %s: %s\n", severity == BTF_VK_SEVERITY_ERROR ? "error" : "warning",
                message);
}

static int load_material(viewer *v) {
    btf_error err;
    memset(&err, 0, sizeof err);
    const char *src = v->o.material;
    if (src && !strcmp(src, "procedural")) {
        if (demo_procedural_material(64, 64, 2, &v->mat, &err) != BTF_OK) {
            fprintf(stderr, "btf-view: procedural material: %s\n", err.message);
            return 1;
        }
        v->s.material_name = "procedural";
    } else {
        if (!src) {
            if (demo_app_default_material(stdout, v->material_path, sizeof v->material_path,
                                          v->dataset_path, sizeof v->dataset_path) != 0)
                return 1;
        } else {
            snprintf(v->material_path, sizeof v->material_path, "%s", src);
        }
        btf_material_read_info ri = {.path = v->material_path};
        if (btf_material_read(&ri, &v->mat, &err) != BTF_OK) {
            fprintf(stderr, "btf-view: %s\n", err.message);
            return 1;
        }
        for (int k = 0; k < v->mat.n_views; ++k)
            if (!v->mat.params[k]) {
                fprintf(stderr,
                        "btf-view: %s is a shard (view %d is not in it); join the shards "
                        "first: btf merge SHARD.exr... -o MATERIAL.exr\n",
                        v->material_path, k);
                return 1;
            }
        v->have_material_file = 1;
        const char *slash = strrchr(v->material_path, '/');
        v->s.material_name = slash ? slash + 1 : v->material_path;
    }
    if (v->o.dataset)
        snprintf(v->dataset_path, sizeof v->dataset_path, "%s", v->o.dataset);
    v->s.have_dataset = v->dataset_path[0] != '\0';
    return 0;
}

/* (Re)uploads the material with the state's format and filter. */
static int upload_material(viewer *v) {
    if (v->gm) {
        vkDeviceWaitIdle(v->vk.gpu.device);
        btf_vk_material_destroy(v->ctx, v->gm);
        v->gm = NULL;
    }
    btf_vk_material_info mi = {.material = &v->mat,
                               .format = v->s.format,
                               .filter = v->s.filter,
                               .mip_levels = v->s.filter == BTF_VK_FILTER_NEAREST ? 1 : 0};
    btf_vk_result r = btf_vk_material_create(v->ctx, &mi, &v->gm);
    if (r != BTF_VK_SUCCESS) {
        fprintf(stderr, "btf-view: btf_vk_material_create: %s\n", btf_vk_strerror(r));
        return 1;
    }
    v->prepared_variant = UINT32_MAX;
    return 0;
}

/* The mesh on the CPU (before the slow material work, so a bad file fails at once). */
static int load_mesh(viewer *v) {
    const char *m = v->o.mesh;
    float *uv = v->o.uv_scale;
    int given = uv[0] != 0.0f;
    if (m && !strcmp(m, "sphere")) {
        if (demo_mesh_sphere(128, 64, &v->mesh) != 0) {
            fprintf(stderr, "btf-view: out of memory for the sphere\n");
            return 1;
        }
        v->s.mesh_name = "sphere";
        /* btf-demo's tiling: 4 tiles along v, twice that along u (texels stay square). */
        v->uv_scale[0] = given ? uv[0] : 8.0f;
        v->uv_scale[1] = given ? uv[1] : 4.0f;
        return 0;
    }
    const char *path = m ? m : demo_mesh_default_path();
    char why[1024];
    demo_mesh_import_info ii = {.uv_scale = {1.0f, 1.0f}, .normalise = 1};
    if (demo_mesh_import(path, &ii, &v->mesh, why, sizeof why) != 0) {
        fprintf(stderr, "btf-view: --mesh %s\n", why);
        return 1;
    }
    const char *slash = strrchr(path, '/');
    v->s.mesh_name = slash ? slash + 1 : path;
    float def = m ? 1.0f : 3.0f; /* the cushion's UVs cover each face once */
    v->uv_scale[0] = given ? uv[0] : def;
    v->uv_scale[1] = given ? uv[1] : def;
    printf("mesh: %s, %u vertices, %u triangles\n", path, v->mesh.n_vertices,
           v->mesh.n_indices / 3);
    return 0;
}

static int create_mesh_buffers(viewer *v) {
    demo_gpu *g = &v->vk.gpu;
    if (demo_buffer_create(g, VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, v->mesh.vertices,
                           v->mesh.n_vertices * sizeof *v->mesh.vertices, &v->vb) != 0 ||
        demo_buffer_create(g, VK_BUFFER_USAGE_INDEX_BUFFER_BIT, v->mesh.indices,
                           v->mesh.n_indices * sizeof *v->mesh.indices, &v->ib) != 0) {
        fprintf(stderr, "btf-view: mesh buffers: %s\n", g->error);
        return 1;
    }
    return 0;
}

/* Loads what a mode needs the first time (raw images, Lambert floor) and
 * compiles the variant's pipeline; on failure the mode reverts. */
static int prepare_mode(viewer *v) {
    view_state *s = &v->s;
    if (s->mode == v->prepared_mode && s->variant == v->prepared_variant)
        return 0;
    if (s->mode == DEMO_MODE_RAW && !v->have_raw) {
        if (!v->dataset_path[0]) {
            snprintf(s->status, sizeof s->status, "raw needs --dataset DIR");
            fprintf(stderr, "btf-view: mode raw needs --dataset DIR (the measured images)\n");
            s->mode = v->prepared_mode;
            return 0;
        }
        demo_raw_info ri = {.dataset = v->dataset_path,
                            .view_interp = 1,
                            .light_interp = 1,
                            .threads = 4,
                            .material = v->have_material_file ? &v->mat : NULL,
                            .material_path = v->material_path};
        vkDeviceWaitIdle(v->vk.gpu.device);
        if (demo_raw_create(&v->vk.gpu, v->vk.pass, &ri, &v->raw) != 0) {
            snprintf(s->status, sizeof s->status, "raw: %s", v->vk.gpu.error);
            fprintf(stderr, "btf-view: raw data: %s\n", v->vk.gpu.error);
            demo_pipe_destroy(&v->vk.gpu, &v->raw);
            memset(&v->raw, 0, sizeof v->raw);
            s->mode = v->prepared_mode;
            return 0;
        }
        v->have_raw = 1;
    }
    if (s->mode == DEMO_MODE_PROPOSED || s->mode == DEMO_MODE_LAFORTUNE) {
        uint32_t var = s->variant | (s->mode == DEMO_MODE_LAFORTUNE ? BTF_VK_VARIANT_NO_REMAP : 0);
        btf_vk_result r = btf_vk_prepare(v->ctx, v->gm, var);
        if (r != BTF_VK_SUCCESS) {
            fprintf(stderr, "btf-view: btf_vk_prepare: %s\n", btf_vk_strerror(r));
            return 1;
        }
    }
    s->status[0] = '\0';
    v->prepared_mode = s->mode;
    v->prepared_variant = s->variant;
    return 0;
}

/* ---- drawing ---- */

static void fill_draw(viewer *v, btf_vk_draw_info *d, btf_vk_light *light) {
    view_state *s = &v->s;
    memset(d, 0, sizeof *d);
    float eye[3], up[3] = {0.0f, 1.0f, 0.0f};
    for (int i = 0; i < 3; ++i)
        eye[i] = s->target[i] + s->cam_dist * s->cam_dir[i];
    float view[16], proj[16], clip_from_world[16];
    demo_mat4_look_at(eye, s->target, up, view);
    float aspect = (float)v->vk.extent.width / (float)v->vk.extent.height;
    demo_mat4_perspective(38.0f, aspect, 0.1f, 100.0f, proj);
    demo_mat4_mul(proj, view, clip_from_world);
    demo_mat4_identity(d->world_from_object);
    demo_mat4_mul(clip_from_world, d->world_from_object, d->clip_from_object);
    memcpy(d->camera_position, eye, sizeof eye);
    d->vertex_buffer = v->vb.buffer;
    d->index_buffer = v->ib.buffer;
    d->index_type = VK_INDEX_TYPE_UINT32;
    d->count = v->mesh.n_indices;
    d->uv_scale[0] = v->uv_scale[0];
    d->uv_scale[1] = v->uv_scale[1];
    memset(light, 0, sizeof *light);
    if (s->point_light) {
        light->type = BTF_VK_LIGHT_POINT;
        float r2 = s->light_dist * s->light_dist; /* irradiance 1 at the origin */
        for (int i = 0; i < 3; ++i) {
            light->position[i] = s->light_dist * s->light_dir[i];
            light->intensity[i] = r2;
        }
    } else {
        light->type = BTF_VK_LIGHT_DIRECTIONAL;
        for (int i = 0; i < 3; ++i) {
            light->position[i] = s->light_dir[i];
            light->intensity[i] = 1.0f;
        }
    }
    d->lights = light;
    d->light_count = 1;
    d->variant = s->variant | (s->mode == DEMO_MODE_LAFORTUNE ? BTF_VK_VARIANT_NO_REMAP : 0u);
}

typedef struct frame_ctx {
    viewer *v;
    btf_vk_draw_info d;
} frame_ctx;

static int record_scene(void *user, VkCommandBuffer cmd) {
    frame_ctx *f = user;
    viewer *v = f->v;
    if (v->s.mode == DEMO_MODE_RAW) {
        demo_pipe_record(&v->raw, cmd, &f->d);
        return 0;
    }
    btf_vk_result r = btf_vk_cmd_draw(v->ctx, cmd, v->gm, &f->d);
    if (r != BTF_VK_SUCCESS) {
        fprintf(stderr, "btf-view: btf_vk_cmd_draw: %s\n", btf_vk_strerror(r));
        return 1;
    }
    return 0;
}

static void record_overlay(void *user, VkCommandBuffer cmd) {
    (void)user;
    view_ui_record(cmd);
}

static int write_shot(const char *path, const unsigned char *rgb, VkExtent2D e) {
    size_t n = (size_t)e.width * e.height * 3;
    float *f = malloc(n * sizeof *f);
    if (!f) {
        fprintf(stderr, "btf-view: out of memory for %s\n", path);
        return 1;
    }
    for (size_t i = 0; i < n; ++i)
        f[i] = (float)rgb[i] / 255.0f;
    btf_error err;
    memset(&err, 0, sizeof err);
    /* LINEAR: the codes as they are (they are already sRGB-encoded). */
    btf_image_write_info wi = {.path = path,
                               .width = (int)e.width,
                               .height = (int)e.height,
                               .channels = 3,
                               .pixels = f,
                               .bits = 8,
                               .colorspace = BTF_COLORSPACE_LINEAR};
    int rc = btf_image_write_png(&wi, &err) == BTF_OK ? 0 : 1;
    free(f);
    if (rc)
        fprintf(stderr, "btf-view: %s\n", err.message);
    else
        printf("wrote %s (%ux%u)\n", path, e.width, e.height);
    return rc;
}

/* ---- input ---- */

static void on_key(GLFWwindow *w, int key, int scancode, int action, int mods) {
    (void)scancode;
    (void)mods;
    viewer *v = glfwGetWindowUserPointer(w);
    if (action != GLFW_PRESS || (v->ui && view_ui_wants_keyboard()))
        return;
    view_state *s = &v->s;
    switch (key) {
    case GLFW_KEY_1:
    case GLFW_KEY_2:
    case GLFW_KEY_3:
        s->mode = (demo_mode)(key - GLFW_KEY_1);
        break;
    case GLFW_KEY_V:
        s->variant ^= BTF_VK_VARIANT_NEAREST_VIEW;
        break;
    case GLFW_KEY_L:
        s->variant ^= BTF_VK_VARIANT_NEAREST_LIGHT;
        break;
    case GLFW_KEY_E:
        s->variant ^= BTF_VK_VARIANT_EXACT;
        break;
    case GLFW_KEY_F:
        s->format = (btf_vk_param_format)((s->format + 1) % 3);
        s->material_dirty = 1;
        break;
    case GLFW_KEY_T:
        s->filter =
            s->filter == BTF_VK_FILTER_NEAREST ? BTF_VK_FILTER_TRILINEAR : BTF_VK_FILTER_NEAREST;
        s->material_dirty = 1;
        break;
    case GLFW_KEY_P:
        s->point_light = !s->point_light;
        break;
    case GLFW_KEY_H:
        s->panel = !s->panel;
        break;
    case GLFW_KEY_R:
        view_state_reset_camera(s);
        break;
    case GLFW_KEY_ESCAPE:
    case GLFW_KEY_Q:
        glfwSetWindowShouldClose(w, GLFW_TRUE);
        break;
    default:
        break;
    }
}

static void on_button(GLFWwindow *w, int button, int action, int mods) {
    viewer *v = glfwGetWindowUserPointer(w);
    if (action == GLFW_RELEASE) {
        v->drag = 0;
        return;
    }
    if (v->ui && view_ui_wants_mouse())
        return;
    glfwGetCursorPos(w, &v->mx, &v->my);
    if (button == GLFW_MOUSE_BUTTON_LEFT)
        v->drag = (mods & GLFW_MOD_SHIFT) ? 2 : 1;
    else if (button == GLFW_MOUSE_BUTTON_MIDDLE)
        v->drag = 2;
    else if (button == GLFW_MOUSE_BUTTON_RIGHT)
        v->drag = 3;
}

static void on_cursor(GLFWwindow *w, double x, double y) {
    viewer *v = glfwGetWindowUserPointer(w);
    float dx = (float)(x - v->mx), dy = (float)(y - v->my);
    v->mx = x;
    v->my = y;
    if (v->drag == 1)
        view_orbit(&v->s, dx, dy);
    else if (v->drag == 2)
        view_pan(&v->s, dx, dy, (float)v->vk.extent.height);
    else if (v->drag == 3)
        view_drag_light(&v->s, dx, dy);
}

static void on_scroll(GLFWwindow *w, double dx, double dy) {
    (void)dx;
    viewer *v = glfwGetWindowUserPointer(w);
    if (!(v->ui && view_ui_wants_mouse()))
        view_zoom(&v->s, (float)dy);
}

static void on_glfw_error(int code, const char *text) {
    (void)code;
    fprintf(stderr, "btf-view: GLFW: %s\n", text);
}

/* ---- the script ---- */

/* Applies one step; screenshot steps add their file to shots. */
static void apply_step(viewer *v, const view_step *st, const char **shots, int *n_shots) {
    view_state *s = &v->s;
    switch (st->kind) {
    case VIEW_STEP_CAMERA:
        demo_direction(st->a, st->b, s->cam_dir);
        if (st->c > 0.0f)
            s->cam_dist = st->c;
        break;
    case VIEW_STEP_ORBIT:
        view_orbit(s, st->a, st->b);
        break;
    case VIEW_STEP_PAN:
        view_pan(s, st->a, st->b, (float)v->vk.extent.height);
        break;
    case VIEW_STEP_ZOOM:
        view_zoom(s, st->a);
        break;
    case VIEW_STEP_LIGHT:
        demo_direction(st->a, st->b, s->light_dir);
        break;
    case VIEW_STEP_DRAG:
        view_drag_light(s, st->a, st->b);
        break;
    case VIEW_STEP_POINT:
        s->point_light = st->on;
        if (st->a > 0.0f)
            s->light_dist = st->a;
        break;
    case VIEW_STEP_MODE:
        parse_mode(st->name, &s->mode);
        break;
    case VIEW_STEP_VARIANT: {
        uint32_t flag = !strcmp(st->name, "nearest-view")    ? BTF_VK_VARIANT_NEAREST_VIEW
                        : !strcmp(st->name, "nearest-light") ? BTF_VK_VARIANT_NEAREST_LIGHT
                                                             : BTF_VK_VARIANT_EXACT;
        s->variant = st->on ? (s->variant | flag) : (s->variant & ~flag);
        break;
    }
    case VIEW_STEP_FORMAT: {
        btf_vk_param_format f = s->format;
        parse_format(st->name, &f);
        s->material_dirty |= f != s->format;
        s->format = f;
        break;
    }
    case VIEW_STEP_FILTER: {
        btf_vk_filter f =
            !strcmp(st->name, "nearest") ? BTF_VK_FILTER_NEAREST : BTF_VK_FILTER_TRILINEAR;
        s->material_dirty |= f != s->filter;
        s->filter = f;
        break;
    }
    case VIEW_STEP_PANEL:
        s->panel = st->on;
        break;
    case VIEW_STEP_RESIZE:
        glfwSetWindowSize(v->win, (int)st->a, (int)st->b);
        break;
    case VIEW_STEP_MINIMISE:
        glfwIconifyWindow(v->win);
        break;
    case VIEW_STEP_RESTORE:
        glfwRestoreWindow(v->win);
        break;
    case VIEW_STEP_SCREENSHOT:
        if (*n_shots < 8)
            shots[(*n_shots)++] = st->name;
        break;
    case VIEW_STEP_CLOSE:
        glfwSetWindowShouldClose(v->win, GLFW_TRUE);
        break;
    }
}

/* ---- set-up and the loop ---- */

/* Before anything slow: without a display there is nothing to do. */
static int init_glfw(void) {
    glfwSetErrorCallback(on_glfw_error);
    if (!glfwInit()) {
        fprintf(stderr,
                "btf-view: cannot open a window: no display (DISPLAY=%s). btf-view needs an X11 "
                "display; to render without one use btf-demo, e.g. btf-demo --out sphere.png\n",
                getenv("DISPLAY") ? getenv("DISPLAY") : "unset");
        return 1;
    }
    if (!glfwVulkanSupported()) {
        fprintf(stderr, "btf-view: GLFW finds no Vulkan loader or ICD that can present; render "
                        "headless with btf-demo instead\n");
        return 1;
    }
    return 0;
}

static int open_window(viewer *v) {
    glfwWindowHint(GLFW_CLIENT_API, GLFW_NO_API);
    char title[512];
    snprintf(title, sizeof title, "btf-view: %s", v->s.material_name);
    v->win = glfwCreateWindow(v->o.width, v->o.height, title, NULL, NULL);
    if (!v->win) {
        fprintf(stderr, "btf-view: glfwCreateWindow failed\n");
        return 1;
    }
    glfwSetWindowUserPointer(v->win, v);
    glfwSetKeyCallback(v->win, on_key);
    glfwSetMouseButtonCallback(v->win, on_button);
    glfwSetCursorPosCallback(v->win, on_cursor);
    glfwSetScrollCallback(v->win, on_scroll);
    return 0;
}

static int setup(viewer *v) {
    if (init_glfw() != 0 || load_mesh(v) != 0 || load_material(v) != 0)
        return 1;
    if (open_window(v) != 0)
        return 1;
    view_vk_info vi = {.window = v->win,
                       .validation = v->o.validate,
                       .vsync = v->o.vsync,
                       .device_name = v->o.device};
    v->vk_ok = 1;
    if (view_vk_create(&vi, &v->vk) != 0) {
        fprintf(stderr, "btf-view: %s\n", v->vk.gpu.error);
        return 1;
    }
    v->s.device_name = v->vk.gpu.props.deviceName;
    v->s.present_mode = view_present_mode_name(v->vk.present_mode);
    printf("device: %s, swapchain %ux%u, %u images, %s\n", v->vk.gpu.props.deviceName,
           v->vk.extent.width, v->vk.extent.height, v->vk.n_images, v->s.present_mode);
    btf_vk_init_info ii = demo_gpu_init_info(&v->vk.gpu);
    ii.render_pass = v->vk.pass; /* subpass 0: the scene */
    ii.subpass = 0;
    ii.frames_in_flight = VIEW_FRAMES_IN_FLIGHT;
    ii.message = print_message;
    btf_vk_result r = btf_vk_context_create(&ii, &v->ctx);
    if (r != BTF_VK_SUCCESS) {
        fprintf(stderr, "btf-view: btf_vk_context_create: %s\n", btf_vk_strerror(r));
        return 1;
    }
    if (upload_material(v) != 0 || create_mesh_buffers(v) != 0)
        return 1;
    if (view_ui_create(v->win, &v->vk) != 0) {
        fprintf(stderr, "btf-view: ImGui's Vulkan or GLFW backend failed to start\n");
        return 1;
    }
    v->ui = 1;
    v->prepared_mode = DEMO_MODE_PROPOSED;
    v->prepared_variant = UINT32_MAX;
    return prepare_mode(v);
}

static void teardown(viewer *v) {
    if (v->vk_ok && v->vk.gpu.device)
        vkDeviceWaitIdle(v->vk.gpu.device);
    if (v->ui)
        view_ui_destroy();
    if (v->vk_ok && v->vk.gpu.device) {
        demo_pipe_destroy(&v->vk.gpu, &v->raw);
        demo_buffer_destroy(&v->vk.gpu, &v->vb);
        demo_buffer_destroy(&v->vk.gpu, &v->ib);
        btf_vk_material_destroy(v->ctx, v->gm);
        btf_vk_context_destroy(v->ctx);
    }
    if (v->vk_ok)
        view_vk_destroy(&v->vk);
    if (v->win)
        glfwDestroyWindow(v->win);
    glfwTerminate();
    demo_mesh_free(&v->mesh);
    btf_material_free(&v->mat);
}

static int recreate(viewer *v) {
    int w = 0, h = 0;
    glfwGetFramebufferSize(v->win, &w, &h);
    if (w == 0 || h == 0)
        return 0; /* minimised: the loop waits */
    if (view_vk_recreate(&v->vk, w, h) != 0) {
        fprintf(stderr, "btf-view: swapchain: %s\n", v->vk.gpu.error);
        return 1;
    }
    view_ui_set_min_images(v->vk.min_images);
    return 0;
}

/* State changes that need the device: a re-upload, a mode's data, a pipeline. */
static int apply_state(viewer *v) {
    if (v->s.material_dirty) {
        v->s.material_dirty = 0;
        if (upload_material(v) != 0)
            return 1;
    }
    if (prepare_mode(v) != 0)
        return 1;
    v->s.device_bytes = btf_vk_context_device_bytes(v->ctx) + btf_vk_material_device_bytes(v->gm) +
                        (v->have_raw ? v->raw.device_bytes : 0);
    v->s.extent = v->vk.extent;
    return 0;
}

/* One frame: 0 drawn, 1 skipped (out of date: recreated), -1 error. */
static int draw_frame(viewer *v, const char **shots, int n_shots) {
    uint32_t image = 0;
    int r = view_vk_begin_frame(&v->vk, &image);
    if (r < 0) {
        fprintf(stderr, "btf-view: %s\n", v->vk.gpu.error);
        return -1;
    }
    if (r > 0)
        return recreate(v) ? -1 : 1;
    frame_ctx fc = {.v = v};
    btf_vk_light light;
    fill_draw(v, &fc.d, &light);
    if (v->s.mode == DEMO_MODE_RAW) {
        /* The raw pipeline has one uniform buffer: no frame may still read it. */
        if (view_vk_wait_frames(&v->vk) != 0 || demo_pipe_update(&v->vk.gpu, &v->raw, &fc.d) != 0) {
            fprintf(stderr, "btf-view: %s\n", v->vk.gpu.error);
            return -1;
        }
    }
    btf_vk_frame_begin(v->ctx);
    view_record rec = {record_scene, record_overlay, &fc};
    unsigned char *shot = NULL;
    VkExtent2D e = v->vk.extent;
    if (n_shots > 0) {
        shot = malloc((size_t)e.width * e.height * 3);
        if (!shot) {
            fprintf(stderr, "btf-view: out of memory for a screenshot\n");
            return -1;
        }
    }
    r = view_vk_end_frame(&v->vk, image, &rec, shot);
    int rc = 0;
    if (r < 0) {
        fprintf(stderr, "btf-view: %s\n", v->vk.gpu.error);
        rc = -1;
    }
    for (int i = 0; rc == 0 && i < n_shots; ++i)
        if (write_shot(shots[i], shot, e) != 0)
            rc = -1;
    free(shot);
    if (rc == 0 && r > 0 && recreate(v) != 0)
        rc = -1;
    return rc;
}

/* The frame loop: script steps, events, state, draw. Steps of frame N
 * apply before frame N is drawn; a frame that could not be drawn (the
 * swapchain was out of date) is drawn again after the recreation, with its
 * screenshots still pending. */
static int run(viewer *v, const view_script *script) {
    int frame = 0, next = 0, shown = 0, n_shots = 0;
    const char *shots[8];
    double last = demo_now_seconds();
    while (!interrupted) {
        glfwPollEvents();
        int window_step = 0;
        for (; next < script->n && script->steps[next].frame <= frame; ++next) {
            view_step_kind k = script->steps[next].kind;
            window_step |=
                k == VIEW_STEP_RESIZE || k == VIEW_STEP_MINIMISE || k == VIEW_STEP_RESTORE;
            apply_step(v, &script->steps[next], shots, &n_shots);
        }
        /* The server applies a resize asynchronously: wait (up to 0.5 s) until
         * the framebuffer has the new size, so the frame after the step has it. */
        for (int k = 0; window_step && k < 50; ++k) {
            int w = 0, h = 0;
            glfwWaitEventsTimeout(0.01);
            glfwGetFramebufferSize(v->win, &w, &h);
            if ((uint32_t)w != v->vk.extent.width || (uint32_t)h != v->vk.extent.height)
                break;
        }
        if (glfwWindowShouldClose(v->win))
            break;
        int w = 0, h = 0;
        glfwGetFramebufferSize(v->win, &w, &h);
        if (w == 0 || h == 0) {
            glfwWaitEventsTimeout(0.1); /* minimised: nothing to draw into */
            continue;
        }
        if (((uint32_t)w != v->vk.extent.width || (uint32_t)h != v->vk.extent.height) &&
            recreate(v) != 0)
            return 1;
        view_ui_frame(&v->s);
        if (apply_state(v) != 0)
            return 1;
        int r = draw_frame(v, shots, n_shots);
        if (r < 0)
            return 1;
        if (r > 0)
            continue; /* recreated: draw this frame again */
        n_shots = 0;
        double t = demo_now_seconds();
        double ms = 1e3 * (t - last);
        last = t;
        v->s.frame_ms = shown ? 0.9 * v->s.frame_ms + 0.1 * ms : ms;
        shown = 1;
        ++frame;
        if (v->o.frames && frame >= v->o.frames)
            break;
    }
    printf("%d frame%s drawn, swapchain recreated %d time%s%s\n", frame, frame == 1 ? "" : "s",
           v->vk.recreations, v->vk.recreations == 1 ? "" : "s",
           interrupted ? (interrupted == SIGINT ? ", interrupted (SIGINT)" : ", terminated") : "");
    return 0;
}

int main(int argc, char **argv) {
    viewer *v = calloc(1, sizeof *v);
    if (!v) {
        fprintf(stderr, "btf-view: out of memory\n");
        return 1;
    }
    int p = parse_args(argc, argv, &v->o);
    if (p != 0) {
        free(v);
        return p < 0 ? 0 : p;
    }
    view_script script = {0};
    if (v->o.script && view_script_load(v->o.script, &script) != 0) {
        free(v);
        return 2;
    }
    /* The last frame's screenshot (--screenshot) as a step of its own. */
    if (v->o.screenshot) {
        view_step *ns = realloc(script.steps, (size_t)(script.n + 1) * sizeof *ns);
        if (!ns) {
            fprintf(stderr, "btf-view: out of memory\n");
            view_script_free(&script);
            free(v);
            return 1;
        }
        script.steps = ns;
        view_step *st = &script.steps[script.n++];
        memset(st, 0, sizeof *st);
        st->frame = v->o.frames - 1;
        st->kind = VIEW_STEP_SCREENSHOT;
        snprintf(st->name, sizeof st->name, "%s", v->o.screenshot);
        /* keep the order by frame */
        for (int i = script.n - 1; i > 0 && script.steps[i - 1].frame > script.steps[i].frame;
             --i) {
            view_step t = script.steps[i];
            script.steps[i] = script.steps[i - 1];
            script.steps[i - 1] = t;
        }
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);

    v->s.panel = 1;
    v->s.mode = v->o.mode;
    v->s.format = v->o.format;
    v->s.filter = v->o.filter;
    v->s.light_dist = 3.0f;
    view_state_reset_camera(&v->s);
    demo_direction(50.0f, 120.0f, v->s.light_dir); /* btf-demo's --light default */

    int rc = setup(v);
    if (rc == 0)
        rc = run(v, &script);
    teardown(v);
    if (v->o.validate && v->vk.gpu.messages) {
        fprintf(stderr, "btf-view: %d validation messages\n", v->vk.gpu.messages);
        rc = 1;
    }
    view_script_free(&script);
    int sig = interrupted;
    free(v);
    if (rc == 0 && sig)
        return sig == SIGINT ? EXIT_SIGINT : 128 + sig;
    return rc;
}
