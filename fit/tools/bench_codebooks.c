/* `btf bench DATASET --material MATERIAL --codebooks K1,K2,...`: run time
 * against error against size of compressed materials (issue 15). */
#define _POSIX_C_SOURCE 200809L
#include "btf/btf_compress.h"
#include "btf/btf_dataset.h"
#include "btf/btf_gpu_layout.h"
#include "btf/btf_material.h"
#include "btf/btf_reference.h"
#include "cli.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#define MAX_KS 32

typedef struct zrow {
    int k, bits, iv;
    double disk, device, mae, psnr, off_share, wall_s, cpu_s;
} zrow;

static double file_size(const char *path) {
    struct stat st;
    return stat(path, &st) == 0 ? (double)st.st_size : 0.0;
}

static double process_cpu_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double psnr_of(double mse) {
    return mse > 0.0 ? 10.0 * log10(1.0 / mse) : 99.0;
}

static int parse_list(const char *text, int *ks) {
    int n = 0;
    const char *p = text;
    while (*p && n < MAX_KS) {
        char *end = NULL;
        errno = 0;
        long k = strtol(p, &end, 10);
        if (end == p || errno || k < 1 || k > BTF_COMPRESS_MAX_CODEBOOK)
            return -1;
        ks[n++] = (int)k;
        p = end;
        if (*p == ',')
            p++;
        else if (*p)
            return -1;
    }
    return *p ? -1 : n;
}

static btf_result write_plot(const char *path, const char *name, double raw, const zrow *rows,
                             int n, const zrow *base, btf_error *err) {
    btf_cli_plot plot;
    btf_result r = btf_cli_plot_begin(&plot, path, "bench", err);
    if (r != BTF_OK)
        return r;
    for (int i = 0; i < n; i++)
        fprintf(plot.out, "%g %g K=%d %g\n", rows[i].disk, rows[i].mae, rows[i].k, rows[i].device);
    fprintf(plot.out, "\n\n%g %g\n", base->disk, base->mae);
    return btf_cli_plot_finish(
        &plot, "pngcairo size 900,560 font ',10'", err,
        "set title \"btf bench --codebooks: %s, bytes against laf-poly MAE\" noenhanced\n"
        "set xlabel 'bytes (log)'\n"
        "set ylabel 'MAE against the measured images'\n"
        "set logscale x\n"
        "set grid\n"
        "set key below horizontal\n"
        "set format y '%%.4f'\n"
        "set arrow from %g, graph 0 to %g, graph 1 nohead dt 2 lc rgb '#228833'\n"
        "set label '1:15 (paper)' at %g, graph 0.95 offset 0.5,0 tc rgb '#228833'\n"
        "set arrow from %g, graph 0 to %g, graph 1 nohead dt 3 lc rgb '#aa3377'\n"
        "set label '1:200' at %g, graph 0.90 offset 0.5,0 tc rgb '#aa3377'\n"
        "plot data index 0 using 1:2 with linespoints pt 7 lc rgb '#4477aa' "
        "title 'on disk', \\\n"
        "     data index 0 using 1:2:3 with labels offset 0,1 notitle, \\\n"
        "     data index 0 using 4:2 with linespoints pt 5 lc rgb '#ee6677' "
        "title 'on the GPU (float16 codebooks)', \\\n"
        "     data index 1 using 1:2 with points pt 9 ps 2.5 lc rgb 'black' "
        "title 'uncompressed (disk)'\n",
        name, raw / 15.0, raw / 15.0, raw / 15.0, raw / 200.0, raw / 200.0, raw / 200.0);
}

static void print_row(const zrow *r, double raw, double raw_gpu, double base_mae) {
    char k[32];
    if (r->k > 0)
        snprintf(k, sizeof k, "%d", r->k);
    else
        snprintf(k, sizeof k, "uncompressed");
    printf("| %s | %s | %.0f | %.0f | 1:%.1f | 1:%.1f | %.5f | %+.5f | %.2f | %.3f%% | %.1f / %.1f "
           "|\n",
           k, r->k > 0 ? (r->bits == 8 ? "8" : "16") : "-", r->disk, r->device, raw / r->disk,
           raw_gpu / r->device, r->mae, r->mae - base_mae, r->psnr, 100.0 * r->off_share, r->wall_s,
           r->cpu_s);
}

/* The inputs and results of one sweep. */
typedef struct sweep {
    const btf_bench_codebook_opts *o;
    btf_material in;
    btf_dataset *ds;
    double raw, raw_gpu;
    char dir[4096];
    bool own_dir;
    const char *name;
    zrow rows[MAX_KS], base;
    int done;
    btf_error err;
} sweep;

/* The uncompressed material (refused if compressed) and the dataset. */
static int open_inputs(sweep *s) {
    const char *cmd = "bench";
    const btf_bench_codebook_opts *o = s->o;
    btf_material_read_info ri = {.path = o->material};
    btf_result r = btf_material_read(&ri, &s->in, &s->err);
    if (r != BTF_OK)
        return btf_cli_runtime_error(cmd, r, &s->err);
    if (btf_material_is_compressed(&s->in)) {
        btf_material_free(&s->in);
        return btf_cli_usage_error(cmd, "--material %s is compressed already", o->material);
    }
    btf_dataset_open_info oi = {.path = o->dataset, .threads = o->threads > 8 ? 8 : o->threads};
    if ((r = btf_dataset_open(&oi, &s->ds, &s->err)) != BTF_OK) {
        btf_material_free(&s->in);
        return btf_cli_runtime_error(cmd, r, &s->err);
    }
    return BTF_EXIT_OK;
}

/* s->dir: --out-dir, or a new temporary folder removed at the end. */
static bool make_out_dir(sweep *s) {
    s->own_dir = !s->o->out_dir;
    if (!s->own_dir) {
        snprintf(s->dir, sizeof s->dir, "%s", s->o->out_dir);
        return true;
    }
    const char *tmpdir = getenv("TMPDIR");
    snprintf(s->dir, sizeof s->dir, "%s/btf-zbench-XXXXXX", tmpdir && *tmpdir ? tmpdir : "/tmp");
    return mkdtemp(s->dir) != NULL;
}

/* Compresses to codebook size k (the i-th of the sweep), writes it and adds its row. */
static int measure_codebook(sweep *s, int i, int k) {
    const char *cmd = "bench";
    btf_compress_stats st = {0};
    btf_compress_info info = {.codebook_size = k,
                              .index_views = s->o->index_views,
                              .seed = 1,
                              .threads = s->o->threads,
                              .dataset = s->ds,
                              .stats = &st};
    double w0 = btf_cli_now_s(), c0 = process_cpu_s();
    btf_material z;
    btf_result r = btf_material_compress(&s->in, &info, &z, &s->err);
    double w1 = btf_cli_now_s(), c1 = process_cpu_s();
    if (r != BTF_OK)
        return btf_cli_runtime_error(cmd, r, &s->err);
    char path[4200];
    snprintf(path, sizeof path, "%s/%s-k%d.exr", s->dir, s->name, k);
    r = btf_material_write(path, &z, &s->err);
    zrow *row = &s->rows[s->done];
    row->k = z.codebook_size;
    row->bits = z.index_bits;
    row->iv = z.index_views;
    row->device = (double)btf_gpu_material_bytes(&z, BTF_GPU_TEXEL_BYTES_FLOAT16, 0, 0);
    btf_material_free(&z);
    if (r != BTF_OK)
        return btf_cli_runtime_error(cmd, r, &s->err);
    row->disk = file_size(path);
    if (s->own_dir)
        unlink(path);
    bool lossless = st.mae == 0.0 && st.mse == 0.0 && st.colour.samples == 0;
    zrow *base = &s->base;
    if (i == 0 || base->mae == 0.0) {
        base->mae = st.mae_uncompressed;
        base->psnr = psnr_of(st.mse_uncompressed);
        base->off_share = btf_colour_score_off_share(&st.colour_uncompressed);
    }
    row->mae = lossless ? base->mae : st.mae;
    row->psnr = lossless ? base->psnr : psnr_of(st.mse);
    row->off_share = lossless ? base->off_share : btf_colour_score_off_share(&st.colour);
    row->wall_s = w1 - w0;
    row->cpu_s = c1 - c0;
    s->done++;
    return BTF_EXIT_OK;
}

static void print_json(const sweep *s) {
    const btf_bench_codebook_opts *o = s->o;
    const zrow *rows = s->rows, *base = &s->base;
    double raw = s->raw, raw_gpu = s->raw_gpu;
    printf("{\"material\": ");
    btf_cli_json_string(stdout, o->material);
    printf(", \"raw_bytes\": %.0f, \"raw_rgba8_mip_bytes\": %.0f, \"index_views\": %d, "
           "\"uncompressed\": {\"bytes_on_disk\": %.0f, \"device_bytes\": %.0f, \"mae\": %.6g, "
           "\"psnr\": %.4f, \"off_colour_share\": %.6g}, \"rows\": [",
           raw, raw_gpu, o->index_views > 0 ? o->index_views : 1, base->disk, base->device,
           base->mae, base->psnr, base->off_share);
    for (int i = 0; i < s->done; i++)
        printf("%s{\"codebook\": %d, \"index_bits\": %d, \"bytes_on_disk\": %.0f, "
               "\"device_bytes\": %.0f, \"ratio_raw\": %.3f, \"ratio_rgba8_mip\": %.3f, "
               "\"mae\": %.6g, \"mae_excess\": %.6g, \"psnr\": %.4f, "
               "\"off_colour_share\": %.6g, \"wall_s\": %.3f, \"cpu_s\": %.3f}",
               i ? ", " : "", rows[i].k, rows[i].bits, rows[i].disk, rows[i].device,
               raw / rows[i].disk, raw_gpu / rows[i].device, rows[i].mae, rows[i].mae - base->mae,
               rows[i].psnr, rows[i].off_share, rows[i].wall_s, rows[i].cpu_s);
    printf("]}\n");
}

static void print_table(const sweep *s) {
    const btf_bench_codebook_opts *o = s->o;
    printf("%s: raw 8-bit RGB images %.0f bytes, RGBA8 texture array with mips %.0f bytes; "
           "%d view%s an index map\n\n",
           o->material, s->raw, s->raw_gpu, o->index_views > 0 ? o->index_views : 1,
           o->index_views > 1 ? "s" : "");
    printf("| K | index bits | bytes on disk | bytes on GPU | ratio disk (raw RGB8) | ratio GPU "
           "(RGBA8 + mips) | MAE | MAE - uncompressed | PSNR dB | off colour | time s wall / "
           "CPU |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    print_row(&s->base, s->raw, s->raw_gpu, s->base.mae);
    for (int i = 0; i < s->done; i++)
        print_row(&s->rows[i], s->raw, s->raw_gpu, s->base.mae);
}

int btf_bench_codebooks(const btf_bench_codebook_opts *o) {
    const char *cmd = "bench";
    int ks[MAX_KS];
    int nk = parse_list(o->list, ks);
    if (nk <= 0)
        return btf_cli_usage_error(cmd,
                                   "--codebooks: expected a list of 1 to %d sizes in [1, %d], "
                                   "e.g. 64,256,4096 (got '%s')",
                                   MAX_KS, BTF_COMPRESS_MAX_CODEBOOK, o->list);
    sweep sw = {.o = o}, *s = &sw;
    if (o->plot && !btf_cli_gnuplot_available()) /* before the sweep, not after it */
        return btf_cli_runtime_error(cmd, btf_cli_plot_missing(o->plot, &s->err), &s->err);
    int rc = open_inputs(s);
    if (rc != BTF_EXIT_OK)
        return rc;
    s->raw = btf_material_raw_bytes(&s->in);
    s->raw_gpu = (double)btf_gpu_raw_rgba8_bytes(&s->in);
    s->base.disk = file_size(o->material);
    s->base.device = (double)btf_gpu_material_bytes(&s->in, BTF_GPU_TEXEL_BYTES_FLOAT16, 0, 0);
    if (!make_out_dir(s)) {
        btf_dataset_close(s->ds);
        btf_material_free(&s->in);
        fprintf(stderr, "btf bench: cannot create a temporary folder: %s\n", strerror(errno));
        return BTF_EXIT_RUNTIME;
    }
    s->name = strrchr(o->material, '/') ? strrchr(o->material, '/') + 1 : o->material;
    btf_cli_progress progress;
    btf_cli_progress_begin(&progress, "bench", o->quiet || o->json);
    for (int i = 0; i < nk && rc == BTF_EXIT_OK; i++) {
        btf_cli_progress_note(&progress, "K %d, %d/%d done", ks[i], i, nk);
        btf_cli_progress_update(&progress, (double)i / nk);
        rc = measure_codebook(s, i, ks[i]);
    }
    btf_cli_progress_end(&progress);
    if (s->own_dir)
        rmdir(s->dir);
    if (rc == BTF_EXIT_OK && o->plot) {
        btf_result r = write_plot(o->plot, s->name, s->raw, s->rows, s->done, &s->base, &s->err);
        if (r != BTF_OK)
            rc = btf_cli_runtime_error(cmd, r, &s->err);
    }
    if (o->json)
        print_json(s);
    else if (s->done > 0)
        print_table(s);
    btf_dataset_close(s->ds);
    btf_material_free(&s->in);
    return rc;
}
