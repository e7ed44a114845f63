/* btf-demo --bench: frame times of every specialisation variant of the
 * proposed shader, the raw data and a plain one-texture Lambert shader on
 * the same sphere; the image error of each against the full model and the
 * raw data; device bytes of the material against the raw BTF. */
#include "demo_app.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct bench_variant {
    const char *name;
    demo_mode mode;
    uint32_t variant;
} bench_variant;

static const bench_variant variants[] = {
    {"plain_lambert", DEMO_MODE_LAMBERT, 0},
    {"full", DEMO_MODE_PROPOSED, BTF_VK_VARIANT_FULL},
    {"no_remap", DEMO_MODE_PROPOSED, BTF_VK_VARIANT_NO_REMAP},
    {"nearest_light", DEMO_MODE_PROPOSED, BTF_VK_VARIANT_NEAREST_LIGHT},
    {"nearest_view", DEMO_MODE_PROPOSED, BTF_VK_VARIANT_NEAREST_VIEW},
    {"nearest_view_light", DEMO_MODE_PROPOSED,
     BTF_VK_VARIANT_NEAREST_VIEW | BTF_VK_VARIANT_NEAREST_LIGHT},
    {"exact", DEMO_MODE_PROPOSED, BTF_VK_VARIANT_EXACT},
    {"raw", DEMO_MODE_RAW, 0},
};
#define N_VARIANTS ((int)(sizeof variants / sizeof variants[0]))

typedef struct bench_result {
    double median_ms, p95_ms, ratio;
    double cpu_ms, cpu_ratio; /* median CPU time of the process (all driver threads) */
    double mae_full, mae_raw; /* < 0: not measured */
    int ran;
} bench_result;

static double now_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e3 * (double)ts.tv_sec + 1e-6 * (double)ts.tv_nsec;
}

/* CPU time of the whole process: on a software rasteriser sharing a loaded
 * machine it measures the work of a frame, which wall time mixes with the
 * other processes' share of the cores. */
static double cpu_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return 1e3 * (double)ts.tv_sec + 1e-6 * (double)ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static void cpu_model(char *out, size_t cap) {
    snprintf(out, cap, "unknown");
    FILE *f = fopen("/proc/cpuinfo", "r");
    if (!f)
        return;
    char line[512];
    while (fgets(line, sizeof line, f)) {
        if (!strncmp(line, "model name", 10)) {
            const char *c = strchr(line, ':');
            if (c) {
                c += 1 + (c[1] == ' ');
                snprintf(out, cap, "%s", c);
                out[strcspn(out, "\n")] = '\0';
            }
            break;
        }
    }
    fclose(f);
}

/* Mean absolute difference over the pixels `ref` covers (not the clear colour). */
static double image_mae(const float *a, const float *ref, size_t n) {
    double sum = 0.0;
    size_t covered = 0;
    for (size_t i = 0; i < n; ++i) {
        const float *r = ref + 4 * i;
        if (r[0] == 0.02f && r[1] == 0.02f && r[2] == 0.025f)
            continue;
        ++covered;
        for (int c = 0; c < 3; ++c)
            sum += fabs((double)a[4 * i + (size_t)c] - (double)r[c]);
    }
    return covered ? sum / (3.0 * (double)covered) : 0.0;
}

static void json_string(const char *s) {
    putchar('"');
    for (; *s; ++s) {
        if (*s == '"' || *s == '\\')
            printf("\\%c", *s);
        else if ((unsigned char)*s >= 0x20)
            putchar(*s);
    }
    putchar('"');
}

static void json_number(double v) {
    if (v < 0.0 || !isfinite(v))
        printf("null");
    else
        printf("%.6g", v);
}

/* Everything one --bench run measures, and the buffers it measures with. */
typedef struct bench_state {
    demo_app *app;
    const demo_bench_info *info;
    int sizes[2], n_sizes;
    int frames;
    int raw_ok;
    double *times, *cpu; /* one per timed frame */
    float *full, *raw, *img;
    bench_result res[2][N_VARIANTS];
} bench_state;

/* The device bytes of the material against the raw BTF, and the CPU name. */
typedef struct bench_memory {
    VkDeviceSize mat_bytes[3]; /* by btf_vk_param_format */
    double raw8;               /* the raw BTF as an RGBA8 array */
    char cpu_name[256];
} bench_memory;

/* Sorts v and returns its median. */
static double sorted_median(double *v, int n) {
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/* The timed frames of one variant: median GPU and CPU time, p95. */
static int time_frames(bench_state *b, const demo_shot *shot, bench_result *r) {
    int frames = b->frames;
    for (int f = 0; f < frames; ++f) {
        double t0 = now_ms(), c0 = cpu_ms();
        if (demo_app_render(b->app, shot, NULL) != 0)
            return 1;
        b->times[f] = now_ms() - t0;
        b->cpu[f] = cpu_ms() - c0;
    }
    r->cpu_ms = sorted_median(b->cpu, frames);
    r->median_ms = sorted_median(b->times, frames);
    int p = (int)ceil(0.95 * (double)frames) - 1;
    r->p95_ms = b->times[p < 0 ? 0 : p];
    return 0;
}

/* One variant at one size: its error against the full model and the raw
 * data, then its frame times. */
static int bench_variant_run(bench_state *b, int si, int v, demo_shot *shot) {
    size_t n = (size_t)b->sizes[si] * (size_t)b->sizes[si];
    shot->mode = variants[v].mode;
    shot->variant = variants[v].variant;
    /* First frame: pipeline creation and caches; not timed. */
    if (demo_app_render(b->app, shot, b->img) != 0)
        return 1;
    bench_result *r = &b->res[si][v];
    r->mae_full =
        variants[v].mode == DEMO_MODE_LAMBERT || v == 1 ? -1.0 : image_mae(b->img, b->full, n);
    if (v == 1)
        r->mae_full = 0.0;
    r->mae_raw =
        b->raw_ok && variants[v].mode != DEMO_MODE_RAW ? image_mae(b->img, b->raw, n) : -1.0;
    if (time_frames(b, shot, r) != 0)
        return 1;
    r->ran = 1;
    if (!b->info->json)
        fprintf(stderr, "  %4d %-20s %8.2f ms (p95 %.2f)\n", b->sizes[si], variants[v].name,
                r->median_ms, r->p95_ms);
    return 0;
}

/* Every variant at one target size, with the references it is scored
 * against. */
static int bench_size(bench_state *b, int si) {
    int size = b->sizes[si];
    size_t n = (size_t)size * (size_t)size;
    free(b->full);
    free(b->raw);
    free(b->img);
    b->full = malloc(n * 4 * sizeof(float));
    b->raw = malloc(n * 4 * sizeof(float));
    b->img = malloc(n * 4 * sizeof(float));
    if (!b->full || !b->raw || !b->img || demo_app_resize(b->app, size) != 0)
        return 1;
    /* The demo's sphere, camera and light (btf-demo's defaults). */
    demo_shot shot = {.camera = {25.0f, 90.0f}, .light = {50.0f, 120.0f}, .tiles = 4.0f};
    shot.mode = DEMO_MODE_PROPOSED;
    if (demo_app_render(b->app, &shot, b->full) != 0)
        return 1;
    if (b->raw_ok) {
        shot.mode = DEMO_MODE_RAW;
        if (demo_app_render(b->app, &shot, b->raw) != 0)
            return 1;
    }
    for (int v = 0; v < N_VARIANTS; ++v) {
        if (variants[v].mode == DEMO_MODE_RAW && !b->raw_ok)
            continue;
        if (bench_variant_run(b, si, v, &shot) != 0)
            return 1;
    }
    bench_result *res = b->res[si];
    for (int v = 0; v < N_VARIANTS; ++v)
        if (res[v].ran) {
            res[v].ratio = res[v].median_ms / res[0].median_ms;
            res[v].cpu_ratio = res[v].cpu_ms / res[0].cpu_ms;
        }
    return 0;
}

/* Memory: the material in each parameter format against the raw BTF. */
static void measure_memory(demo_app *app, bench_memory *m) {
    for (int f = 0; f < 3; ++f) {
        btf_vk_material_info mi = {.material = &app->mat, .format = (btf_vk_param_format)f};
        if (btf_vk_material_query_device_bytes(app->ctx, &mi, &m->mat_bytes[f]) != BTF_VK_SUCCESS)
            m->mat_bytes[f] = 0;
    }
    m->raw8 = (double)app->mat.width * app->mat.height * 4.0 * app->mat.n_views * app->mat.n_lights;
    cpu_model(m->cpu_name, sizeof m->cpu_name);
}

static void print_json_variant(const bench_result *r, const char *name, int first) {
    printf("%s      \"%s\": {\"ms_per_frame\": ", first ? "" : ",\n", name);
    json_number(r->median_ms);
    printf(", \"p95_ms\": ");
    json_number(r->p95_ms);
    printf(", \"ratio_to_plain\": ");
    json_number(r->ratio);
    printf(", \"cpu_ms_per_frame\": ");
    json_number(r->cpu_ms);
    printf(", \"cpu_ratio_to_plain\": ");
    json_number(r->cpu_ratio);
    printf(", \"mae_vs_full\": ");
    json_number(r->mae_full);
    printf(", \"mae_vs_raw\": ");
    json_number(r->mae_raw);
    printf("}");
}

static void print_json(const bench_state *b, const bench_memory *m) {
    const demo_app *app = b->app;
    printf("{\n  \"device\": ");
    json_string(app->gpu.props.deviceName);
    printf(",\n  \"cpu\": ");
    json_string(m->cpu_name);
    printf(",\n  \"material\": ");
    json_string(app->source);
    printf(",\n  \"texels\": [%d, %d], \"views\": %d, \"lights\": %d, \"lobes\": %d,\n",
           app->mat.width, app->mat.height, app->mat.n_views, app->mat.n_lights, app->mat.lobes);
    printf("  \"frames\": %d,\n  \"filter\": \"nearest texel, no mipmaps\",\n", b->frames);
    printf("  \"sizes\": [\n");
    for (int si = 0; si < b->n_sizes; ++si) {
        printf("    {\"size\": %d, \"variants\": {\n", b->sizes[si]);
        int first = 1;
        for (int v = 0; v < N_VARIANTS; ++v) {
            const bench_result *r = &b->res[si][v];
            if (!r->ran)
                continue;
            print_json_variant(r, variants[v].name, first);
            first = 0;
        }
        printf("\n    }}%s\n", si + 1 < b->n_sizes ? "," : "");
    }
    printf("  ],\n  \"memory\": {\"material_float32\": %llu, \"material_float16\": %llu, "
           "\"material_unorm8\": %llu, \"raw_rgba8_array\": %.0f, \"raw_rgba16f_array\": "
           "%.0f, \"raw_uploaded\": %llu},\n",
           (unsigned long long)m->mat_bytes[0], (unsigned long long)m->mat_bytes[1],
           (unsigned long long)m->mat_bytes[2], m->raw8, 2.0 * m->raw8,
           (unsigned long long)(app->have_raw ? app->raw.device_bytes : 0));
    printf("  \"targets\": {\"full_over_plain_512_max\": 4, \"nearest_view_light_over_plain_"
           "512_max\": 2}\n}\n");
}

static void print_text(const bench_state *b, const bench_memory *m) {
    printf("device: %s, cpu: %s, %d frames a variant (median, p95), nearest texels\n",
           b->app->gpu.props.deviceName, m->cpu_name, b->frames);
    for (int si = 0; si < b->n_sizes; ++si) {
        /* a label over every column: GPU time per frame (median, p95) and
         * against the Lambert floor, the same for the CPU time, errors */
        printf("%dx%d:\n  %-20s %9s %9s %7s %9s %7s %11s %11s\n", b->sizes[si], b->sizes[si],
               "variant", "ms", "p95 ms", "x plain", "CPU ms", "CPU x", "MAE vs full",
               "MAE vs raw");
        for (int v = 0; v < N_VARIANTS; ++v) {
            const bench_result *r = &b->res[si][v];
            if (!r->ran)
                continue;
            printf("  %-20s %9.2f %9.2f %7.2f %9.2f %7.2f", variants[v].name, r->median_ms,
                   r->p95_ms, r->ratio, r->cpu_ms, r->cpu_ratio);
            if (r->mae_full >= 0.0)
                printf(" %11.4f", r->mae_full);
            else
                printf(" %11s", "-");
            if (r->mae_raw >= 0.0)
                printf(" %11.4f\n", r->mae_raw);
            else
                printf(" %11s\n", "-");
        }
    }
    printf("device bytes: material float32 %.1f MiB, float16 %.1f MiB, unorm8 %.1f MiB; raw "
           "BTF as an RGBA8 texture array %.1f MiB (RGBA16F %.1f MiB)\n",
           (double)m->mat_bytes[0] / 1048576.0, (double)m->mat_bytes[1] / 1048576.0,
           (double)m->mat_bytes[2] / 1048576.0, m->raw8 / 1048576.0, 2.0 * m->raw8 / 1048576.0);
}

int demo_bench(demo_app *app, const demo_bench_info *info) {
    bench_state b;
    memset(&b, 0, sizeof b);
    b.app = app;
    b.info = info;
    b.sizes[0] = 512;
    b.sizes[1] = 1024;
    b.n_sizes = 2;
    if (info->size > 0) {
        b.sizes[0] = info->size;
        b.n_sizes = 1;
    }
    b.raw_ok = app->dataset_path[0] != '\0';
    b.frames = info->frames > 0 ? info->frames : 15;
    b.times = malloc((size_t)b.frames * sizeof *b.times);
    b.cpu = malloc((size_t)b.frames * sizeof *b.cpu);
    int rc = 1;
    if (!b.times || !b.cpu)
        goto done;
    for (int si = 0; si < b.n_sizes; ++si)
        if (bench_size(&b, si) != 0)
            goto done;

    bench_memory m = {{0, 0, 0}, 0.0, ""};
    measure_memory(app, &m);
    if (info->json)
        print_json(&b, &m);
    else
        print_text(&b, &m);
    rc = 0;
done:
    free(b.times);
    free(b.cpu);
    free(b.full);
    free(b.raw);
    free(b.img);
    return rc;
}
