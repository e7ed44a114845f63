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

/* A compressed material against its decoded maps: the medians of both over
 * the rounds (each round times both, so the machine's load hits both). */
typedef struct compressed_timing {
    double compressed_ms, uncompressed_ms, ratio;
    double compressed_cpu_ms, uncompressed_cpu_ms, cpu_ratio;
    int rounds, ran;
} compressed_timing;

#define COMPRESSED_ROUNDS 7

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
    /* A compressed material: the same material decoded into parameter maps,
     * timed against it in alternating rounds (compressed_compare). */
    btf_material decoded;
    btf_vk_material *decoded_gm;
    /* Both again with trilinear filtering and full mip chains (the bench
     * itself samples nearest texels without mipmaps). */
    btf_vk_material *trilinear_gm, *trilinear_decoded_gm;
    compressed_timing ctime[2][2][2]; /* size, nearest / trilinear, full / nearest_view_light */
} bench_state;

/* The device bytes of the material against the raw BTF, and the CPU name. */
typedef struct bench_memory {
    VkDeviceSize mat_bytes[3];     /* by btf_vk_param_format */
    VkDeviceSize decoded_bytes[3]; /* a compressed material's decoded twin */
    double raw8;                   /* the raw BTF as an RGBA8 array */
    double raw8_mips;              /* the same with its mip chain (btf_gpu_raw_rgba8_bytes) */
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

/* The uncompressed twin of a compressed material: the same header and
 * remap, every texel's decoded parameters in params. */
static int decode_material(const btf_material *c, btf_material *out) {
    btf_sampling views = {.kind = c->sampling, .count = c->n_views, .dirs = c->view_dirs};
    btf_sampling lights = {.kind = c->sampling, .count = c->n_lights, .dirs = c->light_dirs};
    btf_material_create_info ci = {
        .model = c->model,
        .lobes = c->lobes,
        .width = c->width,
        .height = c->height,
        .poly_degree = c->poly_degree,
        .mapping = c->mapping,
        .lobe_shape = c->lobe_shape,
        .precision = c->precision,
        .views = &views,
        .lights = &lights,
    };
    btf_error err;
    if (btf_material_create(&ci, out, &err) != BTF_OK) {
        fprintf(stderr, "btf-demo: --bench: %s\n", err.message);
        return 1;
    }
    size_t images = (size_t)c->n_views * (size_t)c->n_lights * 3;
    if (c->poly_degree > 0) {
        memcpy(out->poly, c->poly, images * (size_t)(c->poly_degree + 1) * sizeof(float));
        memcpy(out->poly_range, c->poly_range, images * 2 * sizeof(float));
    }
    size_t texels = (size_t)c->width * (size_t)c->height;
    for (int v = 0; v < c->n_views; v++) {
        if (btf_material_alloc_view(out, v, &err) != BTF_OK) {
            fprintf(stderr, "btf-demo: --bench: %s\n", err.message);
            return 1;
        }
        for (size_t t = 0; t < texels; t++)
            for (int ch = 0; ch < 3; ch++)
                memcpy(out->params[v] + btf_material_param_index(out, t, ch),
                       btf_material_texel_params(c, v, t, ch), (size_t)c->n_params * sizeof(float));
    }
    return 0;
}

/* Alternating rounds of the compressed material and its decoded twin, for
 * the full model and the nearest view + light variant, with the bench's
 * nearest texels and with trilinear filtering. */
static int compressed_compare(bench_state *b, int si, demo_shot *shot) {
    demo_app *app = b->app;
    static const uint32_t cvariants[2] = {BTF_VK_VARIANT_FULL, BTF_VK_VARIANT_NEAREST_VIEW |
                                                                   BTF_VK_VARIANT_NEAREST_LIGHT};
    btf_vk_material *compressed = app->gm;
    btf_vk_material *pairs[2][2] = {{compressed, b->decoded_gm},
                                    {b->trilinear_gm, b->trilinear_decoded_gm}};
    for (int fi = 0; fi < 2; fi++) {
        for (int k = 0; k < 2; k++) {
            double c[COMPRESSED_ROUNDS], u[COMPRESSED_ROUNDS], cc[COMPRESSED_ROUNDS],
                uc[COMPRESSED_ROUNDS];
            shot->mode = DEMO_MODE_PROPOSED;
            shot->variant = cvariants[k];
            for (int r = 0; r < COMPRESSED_ROUNDS; r++) {
                bench_result t;
                for (int which = 0; which < 2; which++) {
                    app->gm = pairs[fi][which];
                    /* the first frame of each creates the pipeline and warms caches */
                    if (demo_app_render(app, shot, NULL) != 0 || time_frames(b, shot, &t) != 0) {
                        app->gm = compressed;
                        return 1;
                    }
                    (which == 0 ? c : u)[r] = t.median_ms;
                    (which == 0 ? cc : uc)[r] = t.cpu_ms;
                }
            }
            app->gm = compressed;
            compressed_timing *ct = &b->ctime[si][fi][k];
            ct->compressed_ms = sorted_median(c, COMPRESSED_ROUNDS);
            ct->uncompressed_ms = sorted_median(u, COMPRESSED_ROUNDS);
            ct->compressed_cpu_ms = sorted_median(cc, COMPRESSED_ROUNDS);
            ct->uncompressed_cpu_ms = sorted_median(uc, COMPRESSED_ROUNDS);
            ct->ratio = ct->compressed_ms / ct->uncompressed_ms;
            ct->cpu_ratio = ct->compressed_cpu_ms / ct->uncompressed_cpu_ms;
            ct->rounds = COMPRESSED_ROUNDS;
            ct->ran = 1;
            if (!b->info->json)
                fprintf(stderr,
                        "  %4d %-9s %-18s compressed %8.2f ms, decoded maps %8.2f ms: %.2fx\n",
                        b->sizes[si], fi ? "trilinear" : "nearest",
                        k == 0 ? "full" : "nearest_view_light", ct->compressed_ms,
                        ct->uncompressed_ms, ct->ratio);
        }
    }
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
    if (b->trilinear_gm && compressed_compare(b, si, &shot) != 0)
        return 1;
    bench_result *res = b->res[si];
    for (int v = 0; v < N_VARIANTS; ++v)
        if (res[v].ran) {
            res[v].ratio = res[v].median_ms / res[0].median_ms;
            res[v].cpu_ratio = res[v].cpu_ms / res[0].cpu_ms;
        }
    return 0;
}

/* Memory: the material in each parameter format against the raw BTF. */
static void measure_memory(demo_app *app, const btf_material *decoded, bench_memory *m) {
    for (int f = 0; f < 3; ++f) {
        btf_vk_material_info mi = {.material = &app->mat, .format = (btf_vk_param_format)f};
        if (btf_vk_material_query_device_bytes(app->ctx, &mi, &m->mat_bytes[f]) != BTF_VK_SUCCESS)
            m->mat_bytes[f] = 0;
        mi.material = decoded;
        if (!decoded || btf_vk_material_query_device_bytes(app->ctx, &mi, &m->decoded_bytes[f]) !=
                            BTF_VK_SUCCESS)
            m->decoded_bytes[f] = 0;
    }
    m->raw8 = (double)app->mat.width * app->mat.height * 4.0 * app->mat.n_views * app->mat.n_lights;
    m->raw8_mips = (double)btf_gpu_raw_rgba8_bytes(&app->mat);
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

/* A compressed material: its shape, bytes and ratios against the raw RGBA8
 * array with mips and its decoded twin, and the alternating timings. */
static void print_json_compressed(const bench_state *b, const bench_memory *m) {
    const btf_material *mat = &b->app->mat;
    printf("  \"compressed\": {\"codebook_size\": %d, \"index_bits\": %d, \"index_maps\": %d,\n",
           mat->codebook_size, mat->index_bits, btf_material_index_map_count(mat));
    static const char *names[3] = {"float32", "float16", "unorm8"};
    printf("    \"bytes\": {");
    for (int f = 0; f < 3; f++)
        printf("%s\"%s\": %llu, \"%s_decoded\": %llu, \"%s_raw_ratio\": %.1f", f ? ", " : "",
               names[f], (unsigned long long)m->mat_bytes[f], names[f],
               (unsigned long long)m->decoded_bytes[f], names[f],
               m->mat_bytes[f] ? m->raw8_mips / (double)m->mat_bytes[f] : 0.0);
    printf("},\n    \"timing\": [");
    for (int si = 0; si < b->n_sizes; si++)
        for (int fi = 0; fi < 2; fi++)
            for (int k = 0; k < 2; k++) {
                const compressed_timing *ct = &b->ctime[si][fi][k];
                printf("%s\n      {\"size\": %d, \"filter\": \"%s\", \"variant\": \"%s\", "
                       "\"rounds\": %d, \"ms_compressed\": %.6g, \"ms_decoded\": %.6g, "
                       "\"ratio\": %.4g, \"cpu_ms_compressed\": %.6g, \"cpu_ms_decoded\": %.6g, "
                       "\"cpu_ratio\": %.4g}",
                       si || fi || k ? "," : "", b->sizes[si], fi ? "trilinear" : "nearest",
                       k == 0 ? "full" : "nearest_view_light", ct->rounds, ct->compressed_ms,
                       ct->uncompressed_ms, ct->ratio, ct->compressed_cpu_ms,
                       ct->uncompressed_cpu_ms, ct->cpu_ratio);
            }
    printf("\n    ]},\n");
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
    printf("  \"raw_rgba8_array_with_mips\": %.0f,\n", m->raw8_mips);
    if (b->decoded_gm)
        print_json_compressed(b, m);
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
           "BTF as an RGBA8 texture array %.1f MiB (RGBA16F %.1f MiB; RGBA8 with mips %.1f "
           "MiB)\n",
           (double)m->mat_bytes[0] / 1048576.0, (double)m->mat_bytes[1] / 1048576.0,
           (double)m->mat_bytes[2] / 1048576.0, m->raw8 / 1048576.0, 2.0 * m->raw8 / 1048576.0,
           m->raw8_mips / 1048576.0);
    if (!b->decoded_gm)
        return;
    printf("compressed (K %d, %d index map(s) of %d bits): 1:%.0f (float32), 1:%.0f (float16), "
           "1:%.0f (unorm8) of the RGBA8 array with mips; decoded maps float16 %.1f MiB\n",
           b->app->mat.codebook_size, btf_material_index_map_count(&b->app->mat),
           b->app->mat.index_bits, m->raw8_mips / (double)m->mat_bytes[0],
           m->raw8_mips / (double)m->mat_bytes[1], m->raw8_mips / (double)m->mat_bytes[2],
           (double)m->decoded_bytes[1] / 1048576.0);
    for (int si = 0; si < b->n_sizes; si++)
        for (int fi = 0; fi < 2; fi++)
            for (int k = 0; k < 2; k++) {
                const compressed_timing *ct = &b->ctime[si][fi][k];
                printf("  %d %-9s %-18s compressed %.2f ms, decoded maps %.2f ms: %.2fx (CPU "
                       "%.2f ms against %.2f ms: %.2fx), median of %d alternating rounds\n",
                       b->sizes[si], fi ? "trilinear" : "nearest",
                       k == 0 ? "full" : "nearest_view_light", ct->compressed_ms,
                       ct->uncompressed_ms, ct->ratio, ct->compressed_cpu_ms,
                       ct->uncompressed_cpu_ms, ct->cpu_ratio, ct->rounds);
            }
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
    if (btf_material_is_compressed(&app->mat)) {
        /* The decoded twin, uploaded as the material is. */
        if (decode_material(&app->mat, &b.decoded) != 0)
            goto done;
        btf_vk_material_info mi = {.material = &b.decoded,
                                   .format = app->info.format,
                                   .filter = app->info.filter,
                                   .mip_levels = app->info.mip_levels};
        btf_vk_result r = btf_vk_material_create(app->ctx, &mi, &b.decoded_gm);
        mi.filter = BTF_VK_FILTER_TRILINEAR;
        mi.mip_levels = 0;
        if (r == BTF_VK_SUCCESS)
            r = btf_vk_material_create(app->ctx, &mi, &b.trilinear_decoded_gm);
        mi.material = &app->mat;
        if (r == BTF_VK_SUCCESS)
            r = btf_vk_material_create(app->ctx, &mi, &b.trilinear_gm);
        if (r != BTF_VK_SUCCESS) {
            fprintf(stderr, "btf-demo: --bench: decoded or trilinear material: %s\n",
                    btf_vk_strerror(r));
            goto done;
        }
    }
    for (int si = 0; si < b.n_sizes; ++si)
        if (bench_size(&b, si) != 0)
            goto done;

    bench_memory m;
    memset(&m, 0, sizeof m);
    measure_memory(app, b.decoded_gm ? &b.decoded : NULL, &m);
    if (info->json)
        print_json(&b, &m);
    else
        print_text(&b, &m);
    rc = 0;
done:
    if (b.decoded_gm)
        btf_vk_material_destroy(app->ctx, b.decoded_gm);
    if (b.trilinear_gm)
        btf_vk_material_destroy(app->ctx, b.trilinear_gm);
    if (b.trilinear_decoded_gm)
        btf_vk_material_destroy(app->ctx, b.trilinear_decoded_gm);
    btf_material_free(&b.decoded);
    free(b.times);
    free(b.cpu);
    free(b.full);
    free(b.raw);
    free(b.img);
    return rc;
}
