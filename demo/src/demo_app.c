/* btf-demo's scene (demo_app.h). */
#include "demo_app.h"
#include "demo_mesh_import.h"

#include "btf/btf_image.h"
#include "btf/btf_reference.h"

#include <errno.h>
#include <stdarg.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#ifndef BTF_DEMO_CACHE_DIR
#define BTF_DEMO_CACHE_DIR "demo-cache"
#endif
#define DEFAULT_MATERIAL_SIZE 64

const char *demo_mode_name(demo_mode mode) {
    switch (mode) {
    case DEMO_MODE_PROPOSED:
        return "proposed";
    case DEMO_MODE_LAFORTUNE:
        return "lafortune";
    case DEMO_MODE_RAW:
        return "raw";
    case DEMO_MODE_LAMBERT:
        return "lambert";
    }
    return "?";
}

float demo_tone_map(float x) {
    if (!(x > 0.0f))
        return 0.0f;
    return 1.0f - expf(-1.6f * x);
}

int demo_write_png(const char *path, const float *rgb, int w, int h) {
    size_t n = (size_t)w * (size_t)h * 3;
    float *t = malloc(n * sizeof *t);
    if (!t) {
        fprintf(stderr, "btf-demo: out of memory for %s\n", path);
        return 1;
    }
    for (size_t i = 0; i < n; ++i)
        t[i] = demo_tone_map(rgb[i]);
    btf_error err;
    memset(&err, 0, sizeof err);
    btf_image_write_info pi = {.path = path,
                               .width = w,
                               .height = h,
                               .channels = 3,
                               .pixels = t,
                               .bits = 8,
                               .colorspace = BTF_COLORSPACE_SRGB};
    int rc = btf_image_write_png(&pi, &err) == BTF_OK ? 0 : 1;
    if (rc)
        fprintf(stderr, "btf-demo: %s\n", err.message);
    free(t);
    return rc;
}

int demo_parse_uv_scale(const char *v, float out[2]) {
    char *end;
    errno = 0;
    double a = strtod(v, &end), b = a;
    int ok = !errno && end != v;
    if (ok && *end == ',') {
        const char *t = end + 1;
        b = strtod(t, &end);
        ok = !errno && end != t;
    }
    ok = ok && !*end && isfinite(a) && isfinite(b) && a != 0.0 && b != 0.0 && fabs(a) <= 1e6 &&
         fabs(b) <= 1e6;
    if (!ok)
        return 0;
    out[0] = (float)a;
    out[1] = (float)b;
    return 1;
}

double demo_now_seconds(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void demo_log(FILE *out, const char *fmt, ...) {
    if (!out)
        return;
    va_list ap;
    va_start(ap, fmt);
    vfprintf(out, fmt, ap);
    va_end(ap);
}

/* Where the default material is cached: $BTF_DEMO_CACHE, else the build
 * tree's cache folder when it can be written (the in-tree demo/run), else
 * $XDG_CACHE_HOME/btfkit or ~/.cache/btfkit (an installed btf-demo). */
static void find_cache_dir(char *buf, size_t cap) {
    const char *env = getenv("BTF_DEMO_CACHE");
    if (env && *env) {
        snprintf(buf, cap, "%s", env);
        return;
    }
    char parent[4096];
    snprintf(parent, sizeof parent, "%s", BTF_DEMO_CACHE_DIR);
    char *slash = strrchr(parent, '/');
    if (slash)
        *slash = '\0';
    if (slash && access(parent, W_OK) == 0) {
        snprintf(buf, cap, "%s", BTF_DEMO_CACHE_DIR);
        return;
    }
    const char *xdg = getenv("XDG_CACHE_HOME"), *home = getenv("HOME");
    if (xdg && *xdg)
        snprintf(buf, cap, "%s/btfkit", xdg);
    else if (home && *home)
        snprintf(buf, cap, "%s/.cache/btfkit", home);
    else
        snprintf(buf, cap, "%s", BTF_DEMO_CACHE_DIR);
}

/* Threads for the demo's own work: one per online CPU, at most 64. */
static int online_cores(void) {
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n > 0 ? (int)(n > 64 ? 64 : n) : 1;
}

/* Creates dir and its missing parents. */
static int make_dirs(const char *dir) {
    char tmp[4096];
    if ((size_t)snprintf(tmp, sizeof tmp, "%s", dir) >= sizeof tmp)
        return -1;
    for (char *p = tmp + 1; *p; p++)
        if (*p == '/') {
            *p = '\0';
            if (mkdir(tmp, 0777) != 0 && errno != EEXIST)
                return -1;
            *p = '/';
        }
    return mkdir(tmp, 0777) != 0 && errno != EEXIST ? -1 : 0;
}

/* The default material: synthetic wool, synthesised and fitted once with the
 * defaults of `btf fit` (one shared lobe plus the diffuse term,
 * conditional-mean remap), then read from the cache. Writes the material's
 * and the dataset's paths. The name says the model, so a cache made before
 * the diffuse term was the default is not taken for it. */
int demo_app_default_material(FILE *out, char *path, size_t cap, char *data, size_t data_cap) {
    char dir[4096];
    find_cache_dir(dir, sizeof dir);
    if ((size_t)snprintf(path, cap, "%s/wool%d-diffuse.exr", dir, DEFAULT_MATERIAL_SIZE) >= cap ||
        (size_t)snprintf(data, data_cap, "%s/wool%d", dir, DEFAULT_MATERIAL_SIZE) >= data_cap) {
        fprintf(stderr, "btf-demo: cache path %s too long\n", dir);
        return 1;
    }
    struct stat st;
    if (stat(path, &st) == 0)
        return 0;
    if (make_dirs(dir) != 0) {
        fprintf(stderr, "btf-demo: cannot create %s: %s\n", dir, strerror(errno));
        return 1;
    }
    demo_log(out, "default material: synthesising and fitting the wool BTF once into %s\n", path);
    int threads = online_cores();
    btf_error err;
    memset(&err, 0, sizeof err);
    if (demo_default_material(data, path, DEFAULT_MATERIAL_SIZE, threads, &err) != BTF_OK) {
        fprintf(stderr, "btf-demo: default material: %s (try --material procedural)\n",
                err.message);
        return 1;
    }
    return 0;
}

static void print_message(void *user, btf_vk_severity severity, const char *message) {
    (void)user;
    if (severity != BTF_VK_SEVERITY_INFO)
        fprintf(stderr, "btf_vk %s: %s\n", severity == BTF_VK_SEVERITY_ERROR ? "error" : "warning",
                message);
}

static int mesh_buffers(demo_gpu *gpu, const demo_mesh *m, demo_buffer *vb, demo_buffer *ib) {
    return demo_buffer_create(gpu, VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, m->vertices,
                              m->n_vertices * sizeof *m->vertices, vb) ||
           demo_buffer_create(gpu, VK_BUFFER_USAGE_INDEX_BUFFER_BIT, m->indices,
                              m->n_indices * sizeof *m->indices, ib);
}

/* First of demo_app_create's steps: a bad file fails before the slow material work. */
static int app_import_mesh(demo_app *app) {
    const demo_app_info *info = &app->info;
    char why[1024];
    demo_mesh_import_info import_info = {
        .uv_scale = {info->mesh_uv_scale[0], info->mesh_uv_scale[1]}, .normalise = 1};
    if (demo_mesh_import(info->mesh, &import_info, &app->mesh, why, sizeof why) != 0) {
        fprintf(stderr, "btf-demo: --mesh %s\n", why);
        return 1;
    }
    demo_log(app->out, "mesh: %s, %u vertices, %u triangles\n", info->mesh, app->mesh.n_vertices,
             app->mesh.n_indices / 3);
    return 0;
}

/* A shard (btf fit --views) holds only some views; the renderer needs them
 * all, so say so here, naming the file. */
static int check_all_views(const btf_material *mat, const char *source) {
    int present = 0, first_absent = -1;
    for (int v = 0; v < mat->n_views; v++) {
        if (btf_material_view_loaded(mat, v)) /* compressed or not */
            present++;
        else if (first_absent < 0)
            first_absent = v;
    }
    if (present < mat->n_views) {
        fprintf(stderr,
                "btf-demo: %s is a shard: it holds %d of the material's %d views (view %d "
                "is not in it); join the shards first: btf merge SHARD.exr... -o "
                "MATERIAL.exr\n",
                source, present, mat->n_views, first_absent);
        return 1;
    }
    return 0;
}

/* The material file named by --material, or the default one (fitted and cached if need be). */
static int app_read_material_file(demo_app *app, btf_error *err) {
    const char *source = app->info.material;
    if (!source) {
        if (demo_app_default_material(app->out, app->material_path, sizeof app->material_path,
                                      app->dataset_path, sizeof app->dataset_path) != 0)
            return 1;
        source = app->material_path;
    } else {
        snprintf(app->material_path, sizeof app->material_path, "%s", source);
    }
    app->source = app->material_path;
    btf_material_read_info ri = {.path = source};
    if (btf_material_read(&ri, &app->mat, err) != BTF_OK) {
        fprintf(stderr, "btf-demo: %s\n", err->message);
        return 1;
    }
    if (check_all_views(&app->mat, source) != 0)
        return 1;
    app->have_material_file = 1;
    return 0;
}

static int app_load_material(demo_app *app) {
    const demo_app_info *info = &app->info;
    btf_error err;
    memset(&err, 0, sizeof err);
    if (info->material && !strcmp(info->material, "procedural")) {
        if (demo_procedural_material(64, 64, info->lobes ? info->lobes : 2, &app->mat, &err) !=
            BTF_OK) {
            fprintf(stderr, "btf-demo: procedural material: %s\n", err.message);
            return 1;
        }
        app->source = "procedural (demo_procedural_material)";
    } else if (app_read_material_file(app, &err) != 0) {
        return 1;
    }
    if (info->dataset)
        snprintf(app->dataset_path, sizeof app->dataset_path, "%s", info->dataset);
    return 0;
}

static void log_material(FILE *out, const char *source, const btf_material *mat) {
    demo_log(out,
             "material: %s, %dx%d texels, %d view%s x %d light%s, model %s, %d lobe%s, remap "
             "degree %d\n",
             source, mat->width, mat->height, mat->n_views, mat->n_views == 1 ? "" : "s",
             mat->n_lights, mat->n_lights == 1 ? "" : "s", btf_model_name(mat->model), mat->lobes,
             mat->lobes == 1 ? "" : "s", mat->poly_degree);
    if (btf_material_is_compressed(mat))
        demo_log(out, "compressed: %d codebook entries a view, %d index map%s of %d bits\n",
                 mat->codebook_size, btf_material_index_map_count(mat),
                 btf_material_index_map_count(mat) == 1 ? "" : "s", mat->index_bits);
}

/* The Vulkan device, the size x size render target and the btf_vk context on them. */
static int app_create_gpu(demo_app *app, int size) {
    demo_gpu_info gi = {.validation = app->info.validate, .device_name = app->info.device};
    int g = demo_gpu_create(&gi, &app->gpu);
    app->gpu_ok = 1;
    if (g != 0) {
        fprintf(stderr, "btf-demo: %s\n", app->gpu.error);
        return g;
    }
    demo_log(app->out, "device: %s\n", app->gpu.props.deviceName);
    if (demo_target_create(&app->gpu, size, size, &app->target) != 0) {
        fprintf(stderr, "btf-demo: %s\n", app->gpu.error);
        return 1;
    }
    btf_vk_init_info ii = demo_gpu_init_info(&app->gpu);
    ii.render_pass = app->target.pass;
    ii.message = print_message;
    btf_vk_result r = btf_vk_context_create(&ii, &app->ctx);
    if (r != BTF_VK_SUCCESS) {
        fprintf(stderr, "btf-demo: btf_vk_context_create: %s\n", btf_vk_strerror(r));
        return 1;
    }
    return 0;
}

static int app_upload_material(demo_app *app) {
    const demo_app_info *info = &app->info;
    btf_vk_material_info mi = {.material = &app->mat,
                               .format = info->format,
                               .filter = info->filter,
                               .mip_levels = info->mip_levels};
    struct timespec t1, t2;
    clock_gettime(CLOCK_MONOTONIC, &t1);
    btf_vk_result r = btf_vk_material_create(app->ctx, &mi, &app->gm);
    if (r != BTF_VK_SUCCESS) {
        fprintf(stderr, "btf-demo: btf_vk_material_create: %s\n", btf_vk_strerror(r));
        return 1;
    }
    clock_gettime(CLOCK_MONOTONIC, &t2);
    demo_log(app->out, "upload: %.1f MiB on the device (%s parameters), %.0f ms\n",
             (double)btf_vk_material_device_bytes(app->gm) / (1024.0 * 1024.0),
             btf_vk_param_format_name(info->format),
             1e3 * (double)(t2.tv_sec - t1.tv_sec) + 1e-6 * (double)(t2.tv_nsec - t1.tv_nsec));
    return 0;
}

/* The sphere, the flat patch and the --mesh, on the device. */
static int app_create_meshes(demo_app *app) {
    if (demo_mesh_sphere(128, 64, &app->sphere) != 0 || demo_mesh_patch(&app->patch) != 0 ||
        mesh_buffers(&app->gpu, &app->sphere, &app->sphere_vb, &app->sphere_ib) != 0 ||
        mesh_buffers(&app->gpu, &app->patch, &app->patch_vb, &app->patch_ib) != 0) {
        fprintf(stderr, "btf-demo: meshes: %s\n", app->gpu.error);
        return 1;
    }
    if (app->info.mesh) {
        if (mesh_buffers(&app->gpu, &app->mesh, &app->mesh_vb, &app->mesh_ib) != 0) {
            fprintf(stderr, "btf-demo: --mesh %s: %s\n", app->info.mesh, app->gpu.error);
            return 1;
        }
    }
    return 0;
}

int demo_app_create(const demo_app_info *info, int size, demo_app *app) {
    memset(app, 0, sizeof *app);
    app->info = *info;
    app->out = info->quiet ? NULL : info->log_to_stderr ? stderr : stdout;
    if (info->mesh && app_import_mesh(app) != 0)
        return 1;
    if (app_load_material(app) != 0)
        return 1;
    log_material(app->out, app->source, &app->mat);
    int g = app_create_gpu(app, size);
    if (g != 0)
        return g;
    if (app_upload_material(app) != 0 || app_create_meshes(app) != 0)
        return 1;
    return 0;
}

void demo_app_destroy(demo_app *app) {
    if (app->gpu_ok) {
        if (app->gpu.device)
            vkDeviceWaitIdle(app->gpu.device);
        demo_pipe_destroy(&app->gpu, &app->raw);
        demo_pipe_destroy(&app->gpu, &app->lambert);
        demo_buffer_destroy(&app->gpu, &app->sphere_vb);
        demo_buffer_destroy(&app->gpu, &app->sphere_ib);
        demo_buffer_destroy(&app->gpu, &app->patch_vb);
        demo_buffer_destroy(&app->gpu, &app->patch_ib);
        demo_buffer_destroy(&app->gpu, &app->mesh_vb);
        demo_buffer_destroy(&app->gpu, &app->mesh_ib);
        btf_vk_material_destroy(app->ctx, app->gm);
        btf_vk_context_destroy(app->ctx);
        demo_target_destroy(&app->gpu, &app->target);
        demo_gpu_destroy(&app->gpu);
    }
    demo_mesh_free(&app->sphere);
    demo_mesh_free(&app->patch);
    demo_mesh_free(&app->mesh);
    btf_material_free(&app->mat);
}

int demo_app_resize(demo_app *app, int size) {
    if (app->target.width == size)
        return 0;
    /* The new target's pass is compatible with the first (same formats),
     * so every pipeline made for that one draws into it. */
    demo_target t;
    if (demo_target_create(&app->gpu, size, size, &t) != 0) {
        fprintf(stderr, "btf-demo: %s\n", app->gpu.error);
        return 1;
    }
    VkRenderPass keep = app->target.pass;
    app->target.pass = VK_NULL_HANDLE;
    demo_target_destroy(&app->gpu, &app->target);
    /* Keep the original pass alive: the context was created with it. */
    vkDestroyRenderPass(app->gpu.device, t.pass, app->gpu.allocator);
    t.pass = keep;
    app->target = t;
    return 0;
}

/* The Lambert floor's albedo: the model at the head-on view and light, per texel. */
static int lambert_albedo(const btf_material *m, float **out) {
    size_t n = (size_t)m->width * (size_t)m->height;
    float *a = malloc(n * 3 * sizeof *a);
    if (!a)
        return 1;
    int view = 0, light = 0;
    float best_v = -2.0f, best_l = -2.0f;
    for (int v = 0; v < m->n_views; ++v)
        if (m->view_dirs[v].z > best_v) {
            best_v = m->view_dirs[v].z;
            view = v;
        }
    for (int l = 0; l < m->n_lights; ++l)
        if (m->light_dirs[l].z > best_l) {
            best_l = m->light_dirs[l].z;
            light = l;
        }
    for (size_t t = 0; t < n; ++t)
        for (int c = 0; c < 3; ++c)
            a[3 * t + (size_t)c] = btf_reference_eval_measured(m, view, light, (int)t, c);
    *out = a;
    return 0;
}

int demo_app_prepare(demo_app *app, demo_mode mode, uint32_t variant) {
    if (mode == DEMO_MODE_RAW && !app->have_raw) {
        if (!app->dataset_path[0]) {
            fprintf(stderr, "btf-demo: --mode raw needs --dataset DIR (the measured images of "
                            "the material)\n");
            return 1;
        }
        struct timespec t1, t2;
        clock_gettime(CLOCK_MONOTONIC, &t1);
        demo_raw_info ri = {.dataset = app->dataset_path,
                            .view_interp = !app->info.raw_nearest_view,
                            .light_interp = !app->info.raw_nearest_light,
                            .threads = online_cores(),
                            .material = app->have_material_file ? &app->mat : NULL,
                            .material_path = app->material_path,
                            .any_dataset = app->info.any_dataset};
        if (demo_raw_create(&app->gpu, app->target.pass, &ri, &app->raw) != 0) {
            fprintf(stderr, "btf-demo: raw data: %s\n", app->gpu.error);
            return 1;
        }
        clock_gettime(CLOCK_MONOTONIC, &t2);
        app->raw_seconds =
            (double)(t2.tv_sec - t1.tv_sec) + 1e-9 * (double)(t2.tv_nsec - t1.tv_nsec);
        app->have_raw = 1;
        demo_log(app->out,
                 "raw data: %s, %d views as a texture array, %.1f MiB on the device, %.1f s\n",
                 app->dataset_path, app->raw.layers, (double)app->raw.device_bytes / 1048576.0,
                 app->raw_seconds);
    }
    if (mode == DEMO_MODE_LAMBERT && !app->have_lambert) {
        float *albedo = NULL;
        if (lambert_albedo(&app->mat, &albedo) != 0) {
            fprintf(stderr, "btf-demo: out of memory\n");
            return 1;
        }
        int rc = demo_lambert_create(&app->gpu, app->target.pass, app->mat.width, app->mat.height,
                                     albedo, &app->lambert);
        free(albedo);
        if (rc != 0) {
            fprintf(stderr, "btf-demo: lambert: %s\n", app->gpu.error);
            return 1;
        }
        app->have_lambert = 1;
    }
    if (mode == DEMO_MODE_PROPOSED || mode == DEMO_MODE_LAFORTUNE) {
        uint32_t v = variant | (mode == DEMO_MODE_LAFORTUNE ? BTF_VK_VARIANT_NO_REMAP : 0u);
        btf_vk_result r = btf_vk_prepare(app->ctx, app->gm, v);
        if (r != BTF_VK_SUCCESS) {
            fprintf(stderr, "btf-demo: btf_vk_prepare: %s\n", btf_vk_strerror(r));
            return 1;
        }
    }
    return 0;
}

typedef struct record_ctx {
    demo_app *app;
    const btf_vk_draw_info *draw;
    demo_mode mode;
} record_ctx;

static int record(void *user, VkCommandBuffer cmd) {
    record_ctx *r = user;
    if (r->mode == DEMO_MODE_RAW) {
        demo_pipe_record(&r->app->raw, cmd, r->draw);
        return 0;
    }
    if (r->mode == DEMO_MODE_LAMBERT) {
        demo_pipe_record(&r->app->lambert, cmd, r->draw);
        return 0;
    }
    btf_vk_result res = btf_vk_cmd_draw(r->app->ctx, cmd, r->app->gm, r->draw);
    if (res != BTF_VK_SUCCESS) {
        fprintf(stderr, "btf-demo: btf_vk_cmd_draw: %s\n", btf_vk_strerror(res));
        return 1;
    }
    return 0;
}

int demo_app_render(demo_app *app, const demo_shot *shot, float *rgba) {
    if (demo_app_prepare(app, shot->mode, shot->variant) != 0)
        return 1;
    btf_vk_draw_info d;
    memset(&d, 0, sizeof d);
    float dir[3], eye[3], target_pt[3] = {0.0f, 0.0f, 0.0f};
    demo_direction(shot->camera[0], shot->camera[1], dir);
    /* The patch is 2 x 2 in the z = 0 plane: a little closer keeps it large. */
    float dist = shot->patch ? 3.0f : 3.4f;
    for (int i = 0; i < 3; ++i)
        eye[i] = dist * dir[i];
    float up[3] = {0.0f, 1.0f, 0.0f};
    if (fabsf(dir[1]) > 0.999f) {
        up[1] = 0.0f;
        up[2] = -1.0f;
    }
    float view[16], proj[16];
    demo_mat4_look_at(eye, target_pt, up, view);
    demo_mat4_perspective(38.0f, 1.0f, 0.5f, 10.0f, proj);
    demo_mat4_identity(d.world_from_object);
    if (shot->patch && app->mat.width != app->mat.height) {
        /* The patch takes the material's aspect (a 64x43 capture is 2 x 1.34,
         * not stretched onto the square): the longer side stays 2. */
        float aspect = (float)app->mat.width / (float)app->mat.height;
        d.world_from_object[aspect > 1.0f ? 5 : 0] = aspect > 1.0f ? 1.0f / aspect : aspect;
    }
    float clip_from_world[16];
    demo_mat4_mul(proj, view, clip_from_world);
    demo_mat4_mul(clip_from_world, d.world_from_object, d.clip_from_object);
    memcpy(d.camera_position, eye, sizeof eye);
    const demo_mesh *m = shot->patch ? &app->patch : &app->sphere;
    d.vertex_buffer = shot->patch ? app->patch_vb.buffer : app->sphere_vb.buffer;
    d.index_buffer = shot->patch ? app->patch_ib.buffer : app->sphere_ib.buffer;
    d.index_type = VK_INDEX_TYPE_UINT32;
    d.count = m->n_indices;
    float tiles = shot->tiles > 0.0f ? shot->tiles : 4.0f;
    /* The sphere's u runs around 2 pi, v over pi: twice the tiles along u keeps texels square. */
    d.uv_scale[0] = shot->patch ? tiles : 2.0f * tiles;
    d.uv_scale[1] = tiles;
    if (shot->mesh) {
        if (!app->mesh.n_indices) {
            fprintf(stderr, "btf-demo: no --mesh loaded\n");
            return 1;
        }
        /* Its UVs were scaled on import (--uv-scale); the draw adds nothing. */
        d.vertex_buffer = app->mesh_vb.buffer;
        d.index_buffer = app->mesh_ib.buffer;
        d.count = app->mesh.n_indices;
        d.uv_scale[0] = d.uv_scale[1] = 1.0f;
    }
    btf_vk_light lights[BTF_VK_MAX_LIGHTS];
    memset(lights, 0, sizeof lights);
    lights[0].type = BTF_VK_LIGHT_DIRECTIONAL;
    lights[0].intensity[0] = lights[0].intensity[1] = lights[0].intensity[2] = 1.0f;
    demo_direction(shot->light[0], shot->light[1], lights[0].position);
    uint32_t n = 1;
    for (uint32_t i = 0; i < shot->extra_count && n < BTF_VK_MAX_LIGHTS; ++i)
        lights[n++] = shot->extra_lights[i];
    d.lights = lights;
    d.light_count = n;
    d.variant = shot->variant | (shot->mode == DEMO_MODE_LAFORTUNE ? BTF_VK_VARIANT_NO_REMAP : 0u);
    if (shot->mode == DEMO_MODE_RAW && demo_pipe_update(&app->gpu, &app->raw, &d) != 0)
        return 1;
    if (shot->mode == DEMO_MODE_LAMBERT && demo_pipe_update(&app->gpu, &app->lambert, &d) != 0)
        return 1;
    btf_vk_frame_begin(app->ctx);
    record_ctx rc = {app, &d, shot->mode};
    const float clear[4] = {0.02f, 0.02f, 0.025f, 1.0f};
    if (demo_target_render(&app->gpu, &app->target, clear, record, &rc, rgba) != 0) {
        fprintf(stderr, "btf-demo: render: %s\n",
                app->gpu.error[0] ? app->gpu.error : "draw failed");
        return 1;
    }
    return 0;
}
