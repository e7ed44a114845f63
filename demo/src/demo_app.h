/* btf-demo's scene: one device, one libbtf_vk context and material, the
 * sphere and the flat patch, and (on demand) the raw-data and Lambert
 * pipelines; renders a shot of either mesh in any mode. Shared by the
 * single render, --figure and --bench (internal to demo/). */
#ifndef BTF_DEMO_APP_H
#define BTF_DEMO_APP_H

#include "demo_pipe.h"

#include "btf/btf_material.h"

#include <stdio.h>

typedef enum demo_mode {
    DEMO_MODE_PROPOSED = 0, /* libbtf_vk, the variant's flags */
    DEMO_MODE_LAFORTUNE,    /* libbtf_vk with BTF_VK_VARIANT_NO_REMAP added */
    DEMO_MODE_RAW,          /* the measured images (demo_raw_create) */
    DEMO_MODE_LAMBERT,      /* one albedo texture (the benchmark's floor) */
} demo_mode;

const char *demo_mode_name(demo_mode mode);

/* Progress output: printf to `out`, or nothing when out is NULL (--quiet). */
void demo_log(FILE *out, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* --uv-scale U or U,V (btf-demo and btf-view): finite, non-zero factors of
 * magnitude at most 1e6. 1 with out set, or 0 (out untouched). */
int demo_parse_uv_scale(const char *v, float out[2]);
/* CLOCK_MONOTONIC in seconds. */
double demo_now_seconds(void);

typedef struct demo_app_info {
    const char *material; /* file, "procedural", or NULL: the cached wool */
    const char *dataset;  /* raw mode's images; NULL: the cached wool's when default */
    const char *device;
    int validate;
    int lobes; /* procedural */
    btf_vk_param_format format;
    btf_vk_filter filter;
    int mip_levels;
    int raw_nearest_view, raw_nearest_light;
    int any_dataset;   /* --mode raw: draw a dataset the material was not fitted from */
    int log_to_stderr; /* progress lines on stderr (stdout carries JSON) */
    /* --mesh: a mesh file (demo_mesh_import, centred and scaled into the
     * unit sphere) drawn instead of the sphere; its UVs times mesh_uv_scale
     * (0,0: 1,1). */
    const char *mesh;
    float mesh_uv_scale[2];
    int quiet; /* no progress lines at all (errors still go to stderr) */
} demo_app_info;

typedef struct demo_app {
    demo_app_info info;
    demo_gpu gpu;
    int gpu_ok;
    demo_target target; /* the current size; its pass is what pipelines are made for */
    btf_vk_context *ctx;
    btf_material mat;
    btf_vk_material *gm;
    demo_mesh sphere, patch;
    demo_buffer sphere_vb, sphere_ib, patch_vb, patch_ib;
    demo_mesh mesh; /* --mesh (info.mesh), empty otherwise */
    demo_buffer mesh_vb, mesh_ib;
    demo_pipe raw, lambert;
    int have_raw, have_lambert;
    int have_material_file; /* mat was read from material_path (not procedural) */
    char material_path[4200];
    char dataset_path[4200];
    const char *source; /* what the material is, for printing */
    FILE *out;          /* progress lines */
    double raw_seconds; /* time to load and upload the raw images */
} demo_app;

/* What one picture shows. Angles in degrees: theta from +z (towards the
 * default camera / the patch's normal), phi from +x towards +y (up). */
typedef struct demo_shot {
    int patch; /* 0: the sphere, 1: the flat patch */
    int mesh;  /* 1: the --mesh mesh (app->mesh) instead of either */
    float camera[2];
    float light[2];
    float tiles; /* sphere: tiles along v (twice along u); patch: along each axis */
    demo_mode mode;
    uint32_t variant;
    /* Optional extra lights (two-light scenes); light[] is the first. */
    const btf_vk_light *extra_lights;
    uint32_t extra_count;
} demo_shot;

/* The default material's file and its dataset folder in the cache (made
 * on first use, as btf-demo does): 0, or 1 after printing why. */
int demo_app_default_material(FILE *out, char *path, size_t cap, char *data, size_t data_cap);
/* 0 on success, DEMO_UNAVAILABLE without a device, 1 otherwise (printed). */
int demo_app_create(const demo_app_info *info, int size, demo_app *app);
void demo_app_destroy(demo_app *app);
/* Makes the render target size x size (recreated when it differs). */
int demo_app_resize(demo_app *app, int size);
/* Loads the raw images or builds the Lambert floor the first time a shot needs them. */
int demo_app_prepare(demo_app *app, demo_mode mode, uint32_t variant);
/* Renders a shot into rgba (size*size*4 linear floats), or only renders and
 * waits when rgba is NULL. */
int demo_app_render(demo_app *app, const demo_shot *shot, float *rgba);
/* The tone map of the PNGs: 1 - exp(-1.6 x), linear near black, never clips hard. */
float demo_tone_map(float x);
/* Writes rgba (size x size) as sRGB PNG after the tone map. */
int demo_write_png(const char *path, const float *rgb, int w, int h);

int demo_figure(demo_app *app, const char *path, int panel);

typedef struct demo_bench_info {
    int size;   /* 0: 512 and 1024 */
    int frames; /* per variant and size */
    int json;
} demo_bench_info;
int demo_bench(demo_app *app, const demo_bench_info *info);

#endif
