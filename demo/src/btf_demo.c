/* btf-demo: a headless offscreen render of a BTF-textured sphere through
 * libbtf_vk, written as PNG (sRGB, tone-mapped) and EXR (linear); the
 * measured data itself (--mode raw); the paper's comparison figure
 * (--figure); and the render benchmark (--bench). */
#include "demo_app.h"
#include "demo_mesh_import.h"

#include "btf/btf_image.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct options {
    demo_app_info app;
    const char *out;
    const char *exr;
    const char *figure;
    int bench;
    int frames;
    int json;
    int quiet;
    int size;
    int size_given;
    int tiles;
    int patch;
    int uv_scale_given;
    float light[2], camera[2];
    demo_mode mode;
    uint32_t variant;
} options;

static void usage(FILE *f) {
    fprintf(
        f,
        "usage: btf-demo [--material M.exr|procedural] [--dataset DIR] [--out sphere.png]\n"
        "                [--exr sphere.exr] [--size N] [--light THETA,PHI] [--camera THETA,PHI]\n"
        "                [--mode proposed|lafortune|raw|lambert] [--patch] [--device NAME]\n"
        "                [--tiles K] [--format float32|float16|unorm8] [--lobes K (procedural)]\n"
        "                [--nearest-view] [--nearest-light] [--exact] [--nearest-texel]\n"
        "                [--validate] [--quiet] [--version] [--any-dataset]\n"
        "                [--mesh FILE [--uv-scale U[,V]]]\n"
        "       btf-demo --figure FILE.png [--size PANEL] [material options]\n"
        "       btf-demo --bench [--size N] [--frames K] [--json] [material options]\n\n"
        "Renders a BTF-textured sphere (or with --patch a flat square) offscreen with\n"
        "libbtf_vk and writes it as PNG (sRGB, tone-mapped) and optionally EXR (linear\n"
        "radiance).\n"
        "Angles are THETA,PHI in degrees, in a frame fixed to the object: +z is the\n"
        "patch's normal and points at a camera at 0,0, +x points right and +y up in\n"
        "the picture; theta is the angle from +z (0 head-on, 90 grazing), phi\n"
        "the angle around z from +x towards +y (90: from above). Lights are directional.\n"
        "Defaults: --light 50,120 (from the upper left), --camera 25,90 (a little from\n"
        "above), --size 512, --tiles 4, --mode proposed, --format float32.\n"
        "Without --material the default is the synthetic wool BTF (btf synth), fitted\n"
        "with btf fit's defaults on first use and cached under the build\n"
        "folder (" BTF_DEMO_CACHE_DIR "; an installed btf-demo uses\n"
        "$XDG_CACHE_HOME/btfkit or ~/.cache/btfkit; $BTF_DEMO_CACHE overrides both); its images "
        "are the\n"
        "default --dataset. --material procedural uses demo_procedural_material\n"
        "instead: the paper's model written down directly for a woven pattern.\n"
        "--mode lafortune drops the polynomial remap (the lobes, and term, alone);\n"
        "--mode raw renders the measured images of --dataset, uploaded as a texture\n"
        "array, blended over the same 3 views x 3 lights as the model (--nearest-view,\n"
        "--nearest-light: nearest only; a dataset the material was not fitted from is\n"
        "refused unless --any-dataset); --mode lambert the benchmark's one-texture\n"
        "floor. --nearest-view, --nearest-light and --exact pick the shader's\n"
        "specialisation variants (--exact: triangle-walk interpolation instead of the\n"
        "lookup table); --nearest-texel uploads without mipmaps and samples nearest\n"
        "texels (the raw data's addressing); --validate enables the Khronos validation\n"
        "layer and fails on any message.\n"
        "--figure writes measured data / 1-lobe Lafortune / proposed model side by side\n"
        "on spheres and flat patches for a few light and view positions (--size: panel\n"
        "size, default 160). --bench times every variant, the raw data and the Lambert\n"
        "floor at 512x512 and 1024x1024 (or --size N), --frames K each (default 15),\n"
        "with image errors and device memory; --json prints that as JSON.\n"
        "--mesh FILE draws a mesh from a file instead of the sphere: OBJ, glTF 2.0\n"
        "(.gltf/.glb), PLY and the other formats assimp reads, centred and scaled into\n"
        "the unit sphere; it needs UVs; its tangents are used when it has them and\n"
        "generated (MikkTSpace convention) otherwise. --uv-scale U[,V] multiplies its\n"
        "UVs (default 1: the file's own; --tiles is for the sphere and the patch).\n"
        "btfkit's own cushion is %s.\n"
        "--quiet prints nothing but errors (and --json output).\n\n"
        "examples:\n"
        "  btf-demo --out sphere.png                     the default wool sphere\n"
        "  btf-demo --material wool64.exr --light 75,0  a fitted material, grazing light\n"
        "  btf-demo --mode raw --out measured.png        the measured images themselves\n"
        "  btf-demo --figure figure.png                  measured / 1-lobe / proposed\n"
        "  btf-demo --mesh cushion.gltf --uv-scale 3 --out cushion.png   on a mesh\n"
        "  btf-demo --bench --size 512 --frames 10 --json\n\n"
        "Exit codes: 0 success, 1 runtime error, 2 usage error.\n",
        demo_mesh_default_path());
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

/* 1 if PATH ends in EXT (".png"), ignoring case. */
static int has_extension(const char *path, const char *ext) {
    size_t n = strlen(path), k = strlen(ext);
    if (n <= k)
        return 0;
    for (size_t i = 0; i < k; ++i) {
        char c = path[n - k + i];
        if (c >= 'A' && c <= 'Z')
            c = (char)(c - 'A' + 'a');
        if (c != ext[i])
            return 0;
    }
    return 1;
}

/* The file formats are fixed (PNG for --out and --figure, OpenEXR for --exr):
 * a name that says otherwise is refused rather than written in another format. */
static int check_extension(const char *option, const char *path, const char *ext,
                           const char *format) {
    if (has_extension(path, ext))
        return 1;
    fprintf(stderr, "btf-demo: %s %s: writes %s; name the file *%s\n", option, path, format, ext);
    return 0;
}

/* The options that take a value (the next argument). */
static int takes_value(const char *a) {
    static const char *const names[] = {
        "--material", "--dataset", "--out",   "--exr",      "--figure", "--device",
        "--size",     "--frames",  "--tiles", "--lobes",    "--light",  "--camera",
        "--mode",     "--format",  "--mesh",  "--uv-scale",
    };
    for (size_t k = 0; k < sizeof names / sizeof names[0]; ++k)
        if (!strcmp(a, names[k]))
            return 1;
    return 0;
}

/* A flag without a value: 0 when set, -1 after --help or --version (nothing
 * more to do), 1 when a is no such flag. */
static int parse_flag(const char *a, options *o) {
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
        usage(stdout);
        return -1;
    } else if (!strcmp(a, "--version")) {
        printf("btf-demo (btfkit) %s\n", BTF_VERSION_STRING);
        return -1;
    } else if (!strcmp(a, "--quiet") || !strcmp(a, "-q")) {
        o->quiet = 1;
    } else if (!strcmp(a, "--nearest-view")) {
        o->variant |= BTF_VK_VARIANT_NEAREST_VIEW;
        o->app.raw_nearest_view = 1;
    } else if (!strcmp(a, "--nearest-light")) {
        o->variant |= BTF_VK_VARIANT_NEAREST_LIGHT;
        o->app.raw_nearest_light = 1;
    } else if (!strcmp(a, "--any-dataset")) {
        o->app.any_dataset = 1;
    } else if (!strcmp(a, "--exact")) {
        o->variant |= BTF_VK_VARIANT_EXACT;
    } else if (!strcmp(a, "--nearest-texel")) {
        o->app.filter = BTF_VK_FILTER_NEAREST;
        o->app.mip_levels = 1;
    } else if (!strcmp(a, "--patch")) {
        o->patch = 1;
    } else if (!strcmp(a, "--bench")) {
        o->bench = 1;
    } else if (!strcmp(a, "--json")) {
        o->json = 1;
    } else if (!strcmp(a, "--validate")) {
        o->app.validate = 1;
    } else {
        return 1;
    }
    return 0;
}

/* An integer value of option a in lo..hi: 0, or 2 after saying what is expected. */
static int int_value(const char *a, const char *v, int lo, int hi, int *out) {
    if (parse_int(v, lo, hi, out))
        return 0;
    fprintf(stderr, "btf-demo: %s %s: expected %d..%d\n", a, v, lo, hi);
    return 2;
}

/* A THETA,PHI value of option a: 0, or 2 after saying what is expected. */
static int pair_value(const char *a, const char *v, float out[2]) {
    if (parse_pair(v, out))
        return 0;
    fprintf(stderr, "btf-demo: %s %s: expected THETA,PHI in degrees\n", a, v);
    return 2;
}

static int mode_value(const char *v, demo_mode *out) {
    if (!strcmp(v, "proposed")) {
        *out = DEMO_MODE_PROPOSED;
    } else if (!strcmp(v, "lafortune")) {
        *out = DEMO_MODE_LAFORTUNE;
    } else if (!strcmp(v, "raw")) {
        *out = DEMO_MODE_RAW;
    } else if (!strcmp(v, "lambert")) {
        *out = DEMO_MODE_LAMBERT;
    } else {
        fprintf(stderr, "btf-demo: --mode %s: expected proposed, lafortune, raw or lambert\n", v);
        return 2;
    }
    return 0;
}

static int format_value(const char *v, btf_vk_param_format *out) {
    if (!strcmp(v, "float32")) {
        *out = BTF_VK_PARAM_FLOAT32;
    } else if (!strcmp(v, "float16")) {
        *out = BTF_VK_PARAM_FLOAT16;
    } else if (!strcmp(v, "unorm8")) {
        *out = BTF_VK_PARAM_UNORM8;
    } else {
        fprintf(stderr, "btf-demo: --format %s: expected float32, float16 or unorm8\n", v);
        return 2;
    }
    return 0;
}

/* --uv-scale U or U,V: finite, non-zero factors. */
static int uv_scale_value(const char *v, float out[2]) {
    if (!demo_parse_uv_scale(v, out)) {
        fprintf(stderr, "btf-demo: --uv-scale %s: expected U or U,V (non-zero factors)\n", v);
        return 2;
    }
    return 0;
}

/* Option a (one that takes_value) with its value v: 0, or 2 for a bad value. */
static int parse_value(const char *a, const char *v, options *o) {
    if (!strcmp(a, "--material")) {
        o->app.material = v;
    } else if (!strcmp(a, "--dataset")) {
        o->app.dataset = v;
    } else if (!strcmp(a, "--out")) {
        o->out = v;
    } else if (!strcmp(a, "--exr")) {
        o->exr = v;
    } else if (!strcmp(a, "--figure")) {
        o->figure = v;
    } else if (!strcmp(a, "--device")) {
        o->app.device = v;
    } else if (!strcmp(a, "--size")) {
        if (int_value(a, v, 16, 4096, &o->size) != 0)
            return 2;
        o->size_given = 1;
    } else if (!strcmp(a, "--frames")) {
        return int_value(a, v, 1, 10000, &o->frames);
    } else if (!strcmp(a, "--tiles")) {
        return int_value(a, v, 1, 256, &o->tiles);
    } else if (!strcmp(a, "--lobes")) {
        return int_value(a, v, 1, 4, &o->app.lobes);
    } else if (!strcmp(a, "--light")) {
        return pair_value(a, v, o->light);
    } else if (!strcmp(a, "--camera")) {
        return pair_value(a, v, o->camera);
    } else if (!strcmp(a, "--mode")) {
        return mode_value(v, &o->mode);
    } else if (!strcmp(a, "--format")) {
        return format_value(v, &o->app.format);
    } else if (!strcmp(a, "--mesh")) {
        o->app.mesh = v;
    } else if (!strcmp(a, "--uv-scale")) {
        o->uv_scale_given = 1;
        return uv_scale_value(v, o->app.mesh_uv_scale);
    }
    return 0;
}

/* Options that do not go together, and output names that do not say PNG or
 * OpenEXR. */
static int check_options(const options *o) {
    if (o->bench && o->figure) {
        fprintf(stderr, "btf-demo: --bench and --figure are separate runs\n");
        return 2;
    }
    if (o->app.mesh && (o->bench || o->figure || o->patch)) {
        fprintf(stderr, "btf-demo: --mesh goes with a single render (not --bench, --figure or "
                        "--patch)\n");
        return 2;
    }
    if (o->uv_scale_given && !o->app.mesh) {
        fprintf(stderr, "btf-demo: --uv-scale goes with --mesh (--tiles tiles the sphere)\n");
        return 2;
    }
    if (o->json && !o->bench) {
        fprintf(stderr, "btf-demo: --json goes with --bench\n");
        return 2;
    }
    if (!check_extension("--out", o->out, ".png", "PNG") ||
        (o->figure && !check_extension("--figure", o->figure, ".png", "PNG")) ||
        (o->exr && !check_extension("--exr", o->exr, ".exr", "OpenEXR")))
        return 2;
    return 0;
}

static int parse_args(int argc, char **argv, options *o) {
    memset(o, 0, sizeof *o);
    o->out = "sphere.png";
    o->size = 512;
    o->tiles = 4;
    o->frames = 15;
    o->app.lobes = 2;
    o->light[0] = 50.0f;
    o->light[1] = 120.0f;
    o->camera[0] = 25.0f;
    o->camera[1] = 90.0f;
    for (int i = 1; i < argc; ++i) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        int rc = parse_flag(a, o);
        if (rc != 1) {
            if (rc != 0)
                return rc;
            continue;
        }
        if (!takes_value(a)) {
            fprintf(stderr, "btf-demo: unknown option '%s' (see --help)\n", a);
            return 2;
        }
        if (!v) {
            fprintf(stderr, "btf-demo: %s needs a value\n", a);
            return 2;
        }
        ++i;
        rc = parse_value(a, v, o);
        if (rc != 0)
            return rc;
    }
    return check_options(o);
}

static int render_one(demo_app *app, const options *o, double t0) {
    int rc = 1;
    size_t n = (size_t)o->size * (size_t)o->size;
    float *rgba = malloc(n * 4 * sizeof(float));
    float *rgb = malloc(n * 3 * sizeof(float));
    if (!rgba || !rgb) {
        fprintf(stderr, "btf-demo: out of memory for a %dx%d image\n", o->size, o->size);
        goto done;
    }
    demo_shot shot = {.patch = o->patch,
                      .mesh = o->app.mesh != NULL,
                      .camera = {o->camera[0], o->camera[1]},
                      .light = {o->light[0], o->light[1]},
                      .tiles = o->patch ? (float)o->tiles / 4.0f : (float)o->tiles,
                      .mode = o->mode,
                      .variant = o->variant};
    if (demo_app_prepare(app, o->mode, o->variant) != 0)
        goto done;
    double t3 = demo_now_seconds();
    if (demo_app_render(app, &shot, rgba) != 0)
        goto done;
    double t4 = demo_now_seconds();
    if (!o->quiet)
        printf("render: %dx%d, mode %s, in %.1f ms (incl. readback)\n", o->size, o->size,
               demo_mode_name(o->mode), 1000.0 * (t4 - t3));
    for (size_t i = 0; i < n; ++i)
        for (int c = 0; c < 3; ++c)
            rgb[3 * i + (size_t)c] = rgba[4 * i + (size_t)c];
    if (o->exr) {
        btf_error err;
        memset(&err, 0, sizeof err);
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
        if (!o->quiet)
            printf("wrote %s\n", o->exr);
    }
    if (demo_write_png(o->out, rgb, o->size, o->size) != 0)
        goto done;
    if (!o->quiet)
        printf("wrote %s (total %.1f s)\n", o->out, demo_now_seconds() - t0);
    rc = 0;
done:
    free(rgba);
    free(rgb);
    return rc;
}

int main(int argc, char **argv) {
    options o;
    int p = parse_args(argc, argv, &o);
    if (p < 0)
        return 0;
    if (p > 0)
        return p;
    double t0 = demo_now_seconds();
    o.app.log_to_stderr = o.json;
    o.app.quiet = o.quiet;
    if (o.bench || o.figure) {
        /* Model and raw data at the same addressing, so their difference is the model's. */
        o.app.filter = BTF_VK_FILTER_NEAREST;
        o.app.mip_levels = 1;
    }
    int first =
        o.figure ? (o.size_given ? o.size : 160) : (o.bench && !o.size_given ? 512 : o.size);
    demo_app app;
    int rc = demo_app_create(&o.app, first, &app);
    if (rc == 0) {
        if (o.figure)
            rc = demo_figure(&app, o.figure, first);
        else if (o.bench) {
            demo_bench_info bi = {
                .size = o.size_given ? o.size : 0, .frames = o.frames, .json = o.json};
            rc = demo_bench(&app, &bi);
        } else
            rc = render_one(&app, &o, t0);
    } else if (rc != 1) {
        rc = 1;
    }
    demo_app_destroy(&app);
    if (o.app.validate && app.gpu.messages) {
        fprintf(stderr, "btf-demo: %d validation messages\n", app.gpu.messages);
        rc = 1;
    }
    return rc;
}
