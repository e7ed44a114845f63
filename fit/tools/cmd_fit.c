/* `btf fit`: a dataset into a material file, one view at a time, with
 * per-view checkpoints so that an interrupted fit resumes where it stopped. */
#include "cli.h"
#include "core/internal.h"
#include "material/material_internal.h"

#include "btf/btf_dataset.h"
#include "btf/btf_material.h"
#include "btf/btf_model.h"

#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

static const char *const usage =
    "usage: btf fit DATASET -o MATERIAL.exr [options]\n"
    "\n"
    "Fits the Filip-Haindl model (per-texel Lafortune lobes + per-image polynomial\n"
    "remap) or a baseline to every view of DATASET and writes one material file.\n"
    "\n"
    "options:\n"
    "  -o, --out FILE         material file to write (written atomically)\n"
    "  --model M              laf | laf-poly (default) | ptm | hsh\n"
    "  --lobes K              Lafortune lobes, 1..4 (default 1)\n"
    "  --poly-degree D        remap degree, 0..8 (default 4)\n"
    "  --mapping M            mean (default) | histogram\n"
    "  --lobe-shape S         shared (default: one lobe direction and exponent for\n"
    "                         the three colour channels) | per-channel\n"
    "  --views LIST           views to fit, e.g. 0-9,12 (default all): a shard\n"
    "  --threads N            threads that fit and decode (default: all cores); with\n"
    "                         more than 1 the next view is read and the last one\n"
    "                         checkpointed while a view is fitted\n"
    "  --precision P          half (default) | float, of the stored parameters\n"
    "  --max-iter N           LM iteration cap (default 100)\n"
    "  --ftol X               LM relative chi-square tolerance (default 1e-6)\n"
    "  --no-resume            ignore checkpoints of an earlier interrupted run\n"
    "  --skip-missing-lights  fit the images that exist: a light whose image is\n"
    "                         missing is left out (of every view), with a warning;\n"
    "                         refused when fewer than half or than 9 lights remain\n"
    "  --json                 print the report as JSON on stdout\n"
    "  -q, --quiet            no progress bar\n"
    "\n"
    "Finished views are checkpointed in MATERIAL.exr.ckpt/; rerunning the same\n"
    "command after an interruption (Ctrl-C, SIGTERM, even SIGKILL or a full disk)\n"
    "skips them. The checkpoints are removed when the material is written. The\n"
    "output folder's free space is checked against the output's size at start.\n"
    "\n"
    "examples:\n"
    "  btf synth --material wool --size 64 --out wool64\n"
    "  btf fit wool64 -o wool64.exr\n"
    "  btf fit wool64 -o shard0.exr --views 0-40 --precision float\n";

/* Parses "0-9,12,40-80" into flags over n_views views. */
bool btf_cli_parse_views(const char *command, const char *text, int n_views, unsigned char *flags) {
    memset(flags, 0, (size_t)n_views);
    const char *p = text;
    while (*p) {
        char *end;
        long a = strtol(p, &end, 10), b;
        if (end == p)
            goto bad;
        b = a;
        p = end;
        if (*p == '-') {
            b = strtol(p + 1, &end, 10);
            if (end == p + 1)
                goto bad;
            p = end;
        }
        if (a < 0 || b < a || b >= n_views) {
            btf_cli_usage_error(command,
                                "--views: range %ld-%ld is outside the dataset's views 0-%d", a, b,
                                n_views - 1);
            return false;
        }
        for (long v = a; v <= b; v++)
            flags[v] = 1;
        if (*p == ',')
            p++;
        else if (*p)
            goto bad;
    }
    return true;
bad:
    btf_cli_usage_error(command, "--views: cannot parse '%s' (expected e.g. 0-9,12)", text);
    return false;
}

typedef struct fit_options {
    const char *dataset, *out;
    btf_model_kind model;
    int lobes, poly_degree, threads, max_iter;
    double ftol;
    btf_mapping_kind mapping;
    btf_lobe_shape lobe_shape;
    btf_precision precision;
    const char *views;
    bool quiet, json, resume, skip_missing;
} fit_options;

static void progress_cb(void *user, double fraction) {
    btf_cli_progress_update(user, fraction);
}

/* The settings string stored in the material; a checkpoint is reused only
 * when it was written with the same one. */
static void format_settings(const fit_options *o, char *buf, size_t cap) {
    /* the resolved values, so that the file says what the defaults were */
    btf_lm_settings given = {.max_iterations = o->max_iter, .ftol = o->ftol};
    btf_lm_settings lm = btf_lm_settings_resolve(&given);
    snprintf(buf, cap,
             "model=%s lobes=%d poly_degree=%d mapping=%s lobe_shape=%s rho_bound=%g "
             "max_iter=%d ftol=%g xtol=%g precision=%s",
             btf_model_name(o->model), o->lobes, o->poly_degree, btf_mapping_name(o->mapping),
             btf_lobe_shape_name(o->model == BTF_MODEL_PTM || o->model == BTF_MODEL_HSH
                                     ? BTF_LOBE_SHAPE_PER_CHANNEL
                                     : o->lobe_shape),
             lm.rho_bound, lm.max_iterations, lm.ftol, lm.xtol,
             o->precision == BTF_PRECISION_HALF ? "half" : "float");
}

static int default_threads(void) {
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n > 0 ? (int)(n > 64 ? 64 : n) : 1;
}

static int parse_args(int argc, char **argv, fit_options *o) {
    *o = (fit_options){.model = BTF_MODEL_LAFORTUNE_POLY,
                       .lobes = 1,
                       .poly_degree = 4,
                       .threads = default_threads(),
                       .mapping = BTF_MAPPING_MEAN,
                       .lobe_shape = BTF_LOBE_SHAPE_SHARED,
                       .precision = BTF_PRECISION_HALF,
                       .resume = true};
    const char *cmd = argv[0];
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = NULL;
        bool missing = false;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            fputs(usage, stdout);
            return -1;
        } else if (!strcmp(a, "--quiet") || !strcmp(a, "-q")) {
            o->quiet = true;
        } else if (!strcmp(a, "--json")) {
            o->json = true;
        } else if (!strcmp(a, "--no-resume")) {
            o->resume = false;
        } else if (!strcmp(a, "--skip-missing-lights")) {
            o->skip_missing = true;
        } else if (!strcmp(a, "-o") && i + 1 < argc) {
            o->out = argv[++i];
        } else if (btf_cli_option(argc, argv, &i, "--out", &v, &missing)) {
            if (missing)
                return BTF_EXIT_USAGE;
            o->out = v;
        } else if (btf_cli_option(argc, argv, &i, "--model", &v, &missing)) {
            if (missing)
                return BTF_EXIT_USAGE;
            if (!btf_model_parse(v, &o->model))
                return btf_cli_usage_error(
                    cmd, "--model: unknown model '%s' (laf, laf-poly, ptm, hsh)", v);
        } else if (btf_cli_option(argc, argv, &i, "--mapping", &v, &missing)) {
            if (missing)
                return BTF_EXIT_USAGE;
            if (!btf_mapping_parse(v, &o->mapping))
                return btf_cli_usage_error(cmd, "--mapping: unknown mapping '%s' (histogram, mean)",
                                           v);
        } else if (btf_cli_option(argc, argv, &i, "--lobe-shape", &v, &missing)) {
            if (missing)
                return BTF_EXIT_USAGE;
            if (!btf_lobe_shape_parse(v, &o->lobe_shape))
                return btf_cli_usage_error(
                    cmd, "--lobe-shape: unknown lobe shape '%s' (shared, per-channel)", v);
        } else if (btf_cli_option(argc, argv, &i, "--precision", &v, &missing)) {
            if (missing)
                return BTF_EXIT_USAGE;
            if (!strcmp(v, "half"))
                o->precision = BTF_PRECISION_HALF;
            else if (!strcmp(v, "float"))
                o->precision = BTF_PRECISION_FLOAT;
            else
                return btf_cli_usage_error(cmd, "--precision: expected half or float, got '%s'", v);
        } else if (btf_cli_option(argc, argv, &i, "--lobes", &v, &missing)) {
            if (missing || !btf_cli_parse_int(cmd, "--lobes", v, 1, BTF_MAX_LOBES, &o->lobes))
                return BTF_EXIT_USAGE;
        } else if (btf_cli_option(argc, argv, &i, "--poly-degree", &v, &missing)) {
            if (missing || !btf_cli_parse_int(cmd, "--poly-degree", v, 0, BTF_REMAP_MAX_DEGREE,
                                              &o->poly_degree))
                return BTF_EXIT_USAGE;
        } else if (btf_cli_option(argc, argv, &i, "--threads", &v, &missing)) {
            if (missing || !btf_cli_parse_int(cmd, "--threads", v, 1, 256, &o->threads))
                return BTF_EXIT_USAGE;
        } else if (btf_cli_option(argc, argv, &i, "--max-iter", &v, &missing)) {
            if (missing || !btf_cli_parse_int(cmd, "--max-iter", v, 1, 100000, &o->max_iter))
                return BTF_EXIT_USAGE;
        } else if (btf_cli_option(argc, argv, &i, "--ftol", &v, &missing)) {
            if (missing || !btf_cli_parse_double(cmd, "--ftol", v, 1e-16, 1.0, &o->ftol))
                return BTF_EXIT_USAGE;
        } else if (btf_cli_option(argc, argv, &i, "--views", &v, &missing)) {
            if (missing)
                return BTF_EXIT_USAGE;
            o->views = v;
        } else if (a[0] == '-') {
            return btf_cli_usage_error(cmd, "unknown option '%s'", a);
        } else if (!o->dataset) {
            o->dataset = a;
        } else {
            return btf_cli_usage_error(cmd, "unexpected argument '%s'", a);
        }
    }
    if (!o->dataset)
        return btf_cli_usage_error(cmd, "missing DATASET");
    if (!o->out)
        return btf_cli_usage_error(cmd, "missing -o MATERIAL.exr");
    if (o->model != BTF_MODEL_LAFORTUNE_POLY)
        o->poly_degree = 0;
    if (o->model == BTF_MODEL_PTM || o->model == BTF_MODEL_HSH)
        o->lobes = 0;
    return BTF_EXIT_OK;
}

/* Interruption. Temporary files exist only while a file is being written
 * (btf__temp_create .. btf__temp_commit), so a signal outside a write stops
 * the fit at once, and one during a write is held until the write has been
 * committed or discarded: either way no temporary file is left behind and
 * the finished views stay in their checkpoints. A second signal during a
 * write exits at once; its stray *.tmp.* file is removed by the next run.
 * This is the tool's only process-wide state: a signal handler can reach
 * nothing else. Lock-free atomics are async-signal-safe (C11 7.14.1.1).
 * fit_writing counts the writes in progress: a checkpoint is written on its
 * own thread while the next view is fitted, and the write that ends last
 * carries out a held signal. */
static atomic_int fit_signal;
static atomic_int fit_writing;

static void fit_on_signal(int sig) {
    int first = atomic_exchange(&fit_signal, sig) == 0;
    if (atomic_load(&fit_writing) > 0 && first)
        return;
    static const char msg[] = "\nbtf fit: interrupted; finished views are kept in the checkpoint "
                              "folder, rerun the same command to resume\n";
    ssize_t ignored = write(STDERR_FILENO, msg, sizeof msg - 1);
    (void)ignored;
    _exit(128 + sig);
}

static void fit_signals_install(bool install) {
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = install ? fit_on_signal : SIG_DFL;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGHUP, &sa, NULL);
}

static void fit_write_begin(void) {
    atomic_fetch_add(&fit_writing, 1);
}

/* Ends a write; a signal that arrived during it takes effect now, unless
 * another write is still going (that one's end carries it out). */
static void fit_write_end(void) {
    int left = atomic_fetch_sub(&fit_writing, 1) - 1;
    int sig = atomic_load(&fit_signal);
    if (sig && left == 0)
        fit_on_signal(sig);
}

/* Removes temporary files "<base>.tmp.<pid>.<salt>" in `dir` left by a run
 * that was killed (SIGKILL, power loss): those whose process is gone. With
 * `any_base` every such file in the folder goes (the checkpoint folder holds
 * nothing else); otherwise only temporaries of `base`. */
static void remove_stale_temps(const char *dir, const char *base, bool any_base) {
    DIR *d = opendir(dir);
    if (!d)
        return;
    size_t blen = strlen(base);
    struct dirent *e;
    char path[4400];
    while ((e = readdir(d)) != NULL) {
        const char *tmp = strstr(e->d_name, ".tmp.");
        if (!tmp || e->d_name[0] == '.')
            continue;
        if (!any_base && ((size_t)(tmp - e->d_name) != blen || strncmp(e->d_name, base, blen) != 0))
            continue;
        char *end;
        long pid = strtol(tmp + 5, &end, 10);
        if (end == tmp + 5 || *end != '.' || pid <= 0)
            continue;
        if (pid != (long)getpid() && kill((pid_t)pid, 0) == 0)
            continue; /* a live fit writing the same output */
        if (pid != (long)getpid() && errno != ESRCH)
            continue;
        snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
        if (unlink(path) == 0)
            fprintf(stderr, "btf fit: removed %s, left by an interrupted run\n", path);
    }
    closedir(d);
}

static void split_path(const char *path, char *dir, size_t cap, const char **base) {
    const char *slash = strrchr(path, '/');
    if (!slash) {
        snprintf(dir, cap, ".");
        *base = path;
    } else {
        int n = (int)(slash - path);
        snprintf(dir, cap, "%.*s", n > 0 ? n : 1, path);
        *base = slash + 1;
    }
}

/* Bytes the output needs at most, uncompressed: per fitted view its
 * parameters at the stored precision, its remap tables and a part header,
 * once in the material and once in its checkpoint, which coexist until the
 * material is written. (A checkpoint's tables of other views are zeros and
 * compress to almost nothing.) */
static double estimate_output_bytes(const btf_material *m, int n_views_fitted) {
    double per_value = m->precision == BTF_PRECISION_HALF ? 2.0 : 4.0;
    double params = (double)m->width * m->height * 3.0 * m->n_params * per_value;
    double tables =
        m->poly_degree > 0 ? (double)m->n_lights * 3.0 * (m->poly_degree + 3) * 4.0 : 0.0;
    double per_view = params + tables + 4096.0;
    return 2.0 * per_view * n_views_fitted + 65536.0;
}

/* Refuses to start a fit whose output cannot fit in the folder's free space,
 * rather than failing at the end; file systems that report no sizes pass. */
static bool check_free_space(const char *cmd, const char *out, double need) {
    char dir[4096];
    const char *base;
    split_path(out, dir, sizeof dir, &base);
    struct statvfs vfs;
    if (statvfs(dir, &vfs) != 0 || vfs.f_blocks == 0)
        return true;
    double avail = (double)vfs.f_bavail * (double)vfs.f_frsize;
    if (avail >= need)
        return true;
    fprintf(stderr,
            "btf %s: %s: the output folder has %.1f MiB free but the material and its "
            "checkpoints need up to %.1f MiB; free some space or choose another -o\n",
            cmd, out, avail / 1048576.0, need / 1048576.0);
    return false;
}

/* Checks at the start that the output can be created at all, so that a
 * typo or a read-only folder is reported before hours of fitting. */
static btf_result check_writable(const char *path, btf_error *err) {
    char tmp[4096];
    btf_result r = btf__temp_create(path, tmp, sizeof tmp, err);
    if (r == BTF_OK)
        btf__temp_discard(tmp);
    return r;
}

static void checkpoint_path(const char *dir, int view, char *buf, size_t cap) {
    snprintf(buf, cap, "%s/view%03d.exr", dir, view);
}

static void remove_checkpoints(const char *dir) {
    DIR *d = opendir(dir);
    if (!d)
        return;
    struct dirent *e;
    char path[4200];
    while ((e = readdir(d)) != NULL) {
        if (e->d_name[0] == '.')
            continue;
        snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
        unlink(path);
    }
    closedir(d);
    rmdir(dir);
}

/* Loads view `v` of an earlier run's checkpoint into `m` when it exists and
 * was made with the same settings and directions. */
static bool load_checkpoint(const char *path, int v, btf_material *m) {
    int views[1] = {v};
    btf_material ck;
    btf_material_read_info ri = {.path = path, .views = views, .n_views = 1};
    if (btf_material_read(&ri, &ck, NULL) != BTF_OK)
        return false;
    bool ok = ck.model == m->model && ck.lobes == m->lobes && ck.width == m->width &&
              ck.height == m->height && ck.n_views == m->n_views && ck.n_lights == m->n_lights &&
              ck.poly_degree == m->poly_degree && !strcmp(ck.settings, m->settings) &&
              ck.params[v] != NULL;
    if (ok) {
        size_t n = (size_t)m->width * m->height * 3 * m->n_params;
        memcpy(m->params[v], ck.params[v], n * sizeof(float));
        if (m->poly_degree > 0) {
            size_t np = (size_t)m->n_lights * 3 * (m->poly_degree + 1),
                   nr = (size_t)m->n_lights * 6;
            memcpy(m->poly + v * np, ck.poly + v * np, np * sizeof(float));
            memcpy(m->poly_range + v * nr, ck.poly_range + v * nr, nr * sizeof(float));
        }
    }
    btf_material_free(&ck);
    return ok;
}

/* A view's checkpoint is written on a helper thread while the next view is
 * fitted: the write (conversion to half, the file, its CRC) was a serial
 * step between two fits. The thread reads only view `view` of the material,
 * which no fit touches again, through a copy of the material's header whose
 * parameter table lists that view alone. */
typedef struct checkpoint_writer {
    btf_material shard;
    float **only; /* n_views entries, one of them set */
    int view;
    char path[4400];
    btf_result r;
    btf_error err;
    pthread_t thread;
    bool running; /* on its thread */
    bool pending; /* started, its result not yet taken */
    int written;  /* checkpoints finished and on disk */
} checkpoint_writer;

static void *checkpoint_thread(void *arg) {
    checkpoint_writer *cw = arg;
    /* Uncompressed: the fitted views stay in memory and the material
     * compresses them once at the end, so zlib on a checkpoint would be paid
     * twice per view (a checkpoint is read back only on resume, and holds the
     * same values either way). */
    const btf__material_write_override raw = {.uncompressed = true, .threads = 1};
    fit_write_begin();
    cw->r = btf__material_write_ex(cw->path, &cw->shard, &raw, &cw->err);
    fit_write_end();
    return NULL;
}

/* Waits for the checkpoint being written, if any; its result. */
static btf_result checkpoint_finish(checkpoint_writer *cw, btf_error *err) {
    if (!cw->pending)
        return BTF_OK;
    if (cw->running)
        pthread_join(cw->thread, NULL);
    cw->running = false;
    cw->pending = false;
    cw->only[cw->view] = NULL;
    if (cw->r == BTF_OK)
        cw->written++;
    else if (err)
        *err = cw->err;
    return cw->r;
}

/* Starts writing view v's checkpoint (the previous one must be finished), on
 * a thread when background is set. Without one the write happens here and
 * checkpoint_finish only reports it: slower, same file. */
static void checkpoint_start(checkpoint_writer *cw, const char *path, const btf_material *m, int v,
                             bool background) {
    cw->shard = *m;
    cw->shard.params = cw->only;
    cw->only[v] = m->params[v];
    cw->view = v;
    snprintf(cw->path, sizeof cw->path, "%s", path);
    cw->r = BTF_OK;
    cw->err.message[0] = '\0';
    cw->pending = true;
    cw->running = background && pthread_create(&cw->thread, NULL, checkpoint_thread, cw) == 0;
    if (!cw->running)
        checkpoint_thread(cw);
}

/* The next view is read on a helper thread while the current one is fitted:
 * decoding the images leaves cores idle that the fit's threads cannot use
 * (between its passes), and the read no longer adds to the wall time. With
 * --threads 1 nothing runs beside the fit: the read happens in turn, so that
 * one thread means one core (shards run side by side, one per core). */
typedef struct view_reader {
    const btf_dataset *ds;
    int view;
    btf_view_data *data;
    btf_result r;
    btf_error err;
    pthread_t thread;
    bool running;
} view_reader;

static void *read_view_thread(void *arg) {
    view_reader *rd = arg;
    rd->r = btf_dataset_reload_view(rd->ds, rd->view, rd->data, &rd->err);
    return NULL;
}

/* ahead: on a thread. Without one the read happens here: slower, same result. */
static void reader_start(view_reader *rd, const btf_dataset *ds, int view, btf_view_data *data,
                         bool ahead) {
    rd->ds = ds;
    rd->view = view;
    rd->data = data;
    rd->r = BTF_OK;
    rd->err.message[0] = '\0';
    rd->running = ahead && pthread_create(&rd->thread, NULL, read_view_thread, rd) == 0;
    if (!rd->running)
        read_view_thread(rd);
}

static btf_result reader_finish(view_reader *rd, btf_error *err) {
    if (rd->running) {
        pthread_join(rd->thread, NULL);
        rd->running = false;
    }
    if (rd->r != BTF_OK && err)
        *err = rd->err;
    return rd->r;
}

/* A checkpoint write failed: the `kept` views checkpointed before it are
 * safe, the run stops. */
static int checkpoint_failed(const char *cmd, btf_result r, const btf_error *err, int view,
                             int kept, const char *ckdir) {
    int rc = btf_cli_runtime_error(cmd, r, err);
    /* only a failed write is the disk's: a value the file cannot hold is not */
    fprintf(stderr,
            "btf fit: view %d was fitted but its checkpoint could not be written%s; "
            "the %d views before it are kept in %s/: fix the cause and rerun the same command to "
            "resume\n",
            view, r == BTF_ERROR_IO ? " (disk full?)" : "", kept, ckdir);
    return rc;
}

typedef struct fit_totals {
    double s_io, s_fit, s_poly, s_write;
    double mae_sum, rmse2_sum;
    int views_fitted, views_resumed;
    size_t fits, stops[BTF_LM_STOP_COUNT], remap_identity;
    int iter_median_max, iter_p99_max;
} fit_totals;

static int fit_run(const char *cmd, const fit_options *opts) {
    const fit_options o = *opts;
    int rc;
    btf_error err = {0};
    fit_write_begin();
    btf_result r = check_writable(o.out, &err);
    fit_write_end();
    if (r != BTF_OK)
        return btf_cli_runtime_error(cmd, r, &err);

    double t_start = btf_cli_now_s();
    btf_dataset *ds = NULL;
    /* the decoder takes as many threads as the fit: --threads bounds both */
    btf_dataset_open_info oi = {
        .path = o.dataset, .threads = o.threads, .skip_missing_lights = o.skip_missing};
    r = btf_dataset_open(&oi, &ds, &err);
    if (r != BTF_OK)
        return btf_cli_runtime_error(cmd, r, &err);
    btf_dataset_desc desc;
    btf_dataset_get_desc(ds, &desc);
    for (int i = 0; i < desc.n_skipped; i++)
        fprintf(stderr, "btf fit: warning: skipping %s: the image is missing\n",
                btf_dataset_skipped_light(ds, i));

    unsigned char *want = calloc((size_t)desc.n_views, 1);
    btf_direction *vdirs = calloc((size_t)desc.n_views, sizeof *vdirs);
    btf_material m = {0};
    fit_totals tot = {0};
    /* two sample buffers, reused across views: one being fitted, one being
     * read; reloading saves mapping and zeroing 3*W*H*lights floats per view */
    btf_view_data bufs[2] = {{0}, {0}};
    view_reader rd = {0};
    int *pending = NULL;
    btf_fit_workspace *fws = NULL; /* the fits' buffers, kept from view to view */
    checkpoint_writer cw = {0};
    char ckdir[4200] = "";
    rc = BTF_EXIT_RUNTIME;
    if (!want || !vdirs) {
        fprintf(stderr, "btf fit: out of memory\n");
        goto done;
    }
    if (o.views) {
        if (!btf_cli_parse_views(cmd, o.views, desc.n_views, want)) {
            rc = BTF_EXIT_USAGE;
            goto done;
        }
    } else {
        memset(want, 1, (size_t)desc.n_views);
    }

    /* The material's lights are those of the first view; every view must
     * have the same (btf_fit_view checks the directions). */
    int first = 0;
    while (!want[first])
        first++;
    int n_lights = btf_dataset_light_count(ds, first);
    btf_direction *ldirs = calloc((size_t)n_lights, sizeof *ldirs);
    if (!ldirs) {
        fprintf(stderr, "btf fit: out of memory\n");
        goto done;
    }
    for (int l = 0; l < n_lights; l++)
        ldirs[l] = *btf_dataset_light_dir(ds, first, l);
    for (int v = 0; v < desc.n_views; v++)
        vdirs[v] = *btf_dataset_view_dir(ds, v);
    btf_sampling views = {.kind = desc.sampling, .count = desc.n_views, .dirs = vdirs};
    btf_sampling lights = {.kind = BTF_SAMPLING_CUSTOM, .count = n_lights, .dirs = ldirs};
    if (desc.n_views == n_lights && desc.sampling != BTF_SAMPLING_CUSTOM)
        lights.kind = desc.sampling;
    btf_material_create_info mi = {.model = o.model,
                                   .lobes = o.lobes,
                                   .width = desc.width,
                                   .height = desc.height,
                                   .poly_degree = o.poly_degree,
                                   .mapping = o.mapping,
                                   .lobe_shape = o.lobe_shape,
                                   .precision = o.precision,
                                   .views = &views,
                                   .lights = &lights};
    r = btf_material_create(&mi, &m, &err);
    free(ldirs);
    if (r != BTF_OK) {
        rc = btf_cli_runtime_error(cmd, r, &err);
        goto done;
    }
    format_settings(&o, m.settings, sizeof m.settings);

    snprintf(ckdir, sizeof ckdir, "%s.ckpt", o.out);
    if (!o.resume)
        remove_checkpoints(ckdir);
    if (mkdir(ckdir, 0777) != 0 && errno != EEXIST) {
        fprintf(stderr, "btf fit: %s: cannot create the checkpoint folder: %s\n", ckdir,
                strerror(errno));
        goto done;
    }
    {
        char outdir[4096];
        const char *outbase;
        split_path(o.out, outdir, sizeof outdir, &outbase);
        remove_stale_temps(outdir, outbase, false);
        remove_stale_temps(ckdir, "", true);
    }

    int n_want = 0, done_views = 0;
    for (int v = 0; v < desc.n_views; v++)
        n_want += want[v];
    if (!check_free_space(cmd, o.out, estimate_output_bytes(&m, n_want))) {
        rmdir(ckdir); /* only when empty: an earlier run's checkpoints stay */
        goto done;
    }
    char label[64];
    /* Checkpoints first, so that the views left to fit are known and each
     * one's read can start while the one before it is fitted. */
    int n_pending = 0;
    pending = calloc((size_t)desc.n_views, sizeof *pending);
    if (!pending) {
        fprintf(stderr, "btf fit: out of memory\n");
        goto done;
    }
    for (int v = 0; v < desc.n_views; v++) {
        if (!want[v])
            continue;
        char ck[4400];
        checkpoint_path(ckdir, v, ck, sizeof ck);
        if ((r = btf_material_alloc_view(&m, v, &err)) != BTF_OK) {
            rc = btf_cli_runtime_error(cmd, r, &err);
            goto done;
        }
        if (o.resume && access(ck, F_OK) == 0 && load_checkpoint(ck, v, &m)) {
            tot.views_resumed++;
            done_views++;
            continue;
        }
        pending[n_pending++] = v;
    }
    cw.only = calloc((size_t)desc.n_views, sizeof *cw.only);
    if (!cw.only) {
        fprintf(stderr, "btf fit: out of memory\n");
        goto done;
    }
    if ((r = btf_fit_workspace_create(NULL, &fws, &err)) != BTF_OK) {
        rc = btf_cli_runtime_error(cmd, r, &err);
        goto done;
    }
    const bool background = o.threads > 1; /* read-ahead and checkpoint thread */
    double t_read = btf_cli_now_s();
    if (n_pending > 0)
        reader_start(&rd, ds, pending[0], &bufs[0], background);
    tot.s_io += btf_cli_now_s() - t_read;
    for (int i = 0; i < n_pending; i++) {
        const int v = pending[i];
        char ck[4400];
        checkpoint_path(ckdir, v, ck, sizeof ck);
        /* only the wait counts as reading: the rest overlapped the fit */
        double t0 = btf_cli_now_s();
        r = reader_finish(&rd, &err);
        tot.s_io += btf_cli_now_s() - t0;
        if (r != BTF_OK) {
            rc = btf_cli_runtime_error(cmd, r, &err);
            goto done;
        }
        btf_view_data *data = &bufs[i & 1];
        if (i + 1 < n_pending && background)
            reader_start(&rd, ds, pending[i + 1], &bufs[(i + 1) & 1], true);

        btf_cli_progress progress;
        snprintf(label, sizeof label, "view %d/%d", done_views + 1, n_want);
        btf_cli_progress_begin(&progress, label, o.quiet || o.json);
        btf_fit_view_info fi = {.data = data,
                                .material = &m,
                                .view = v,
                                .model = o.model,
                                .lobes = o.lobes,
                                .lm = {.max_iterations = o.max_iter, .ftol = o.ftol},
                                .poly_degree = o.poly_degree,
                                .mapping = o.mapping,
                                .threads = o.threads,
                                .progress = progress_cb,
                                .progress_user = &progress,
                                .workspace = fws};
        btf_fit_view_stats st;
        r = btf_fit_view(&fi, &st, &err);
        btf_cli_progress_end(&progress);
        if (r != BTF_OK) {
            rc = btf_cli_runtime_error(cmd, r, &err);
            goto done;
        }
        tot.s_fit += st.seconds_fit;
        tot.s_poly += st.seconds_poly;
        tot.mae_sum += st.mae;
        tot.rmse2_sum += st.rmse * st.rmse;
        tot.fits += st.fits;
        tot.remap_identity += st.remap_identity;
        for (int k = 0; k < BTF_LM_STOP_COUNT; k++)
            tot.stops[k] += st.stop_counts[k];
        if (st.iterations_median > tot.iter_median_max)
            tot.iter_median_max = st.iterations_median;
        if (st.iterations_p99 > tot.iter_p99_max)
            tot.iter_p99_max = st.iterations_p99;
        tot.views_fitted++;
        done_views++;

        /* the previous view's checkpoint; only the wait counts as writing */
        double tw = btf_cli_now_s();
        r = checkpoint_finish(&cw, &err);
        tot.s_write += btf_cli_now_s() - tw;
        if (r != BTF_OK) {
            rc = checkpoint_failed(cmd, r, &err, cw.view, tot.views_resumed + cw.written, ckdir);
            goto done;
        }
        tw = btf_cli_now_s();
        checkpoint_start(&cw, ck, &m, v, background);
        if (!background) {
            r = checkpoint_finish(&cw, &err);
            tot.s_write += btf_cli_now_s() - tw;
            if (r != BTF_OK) {
                rc =
                    checkpoint_failed(cmd, r, &err, cw.view, tot.views_resumed + cw.written, ckdir);
                goto done;
            }
            if (i + 1 < n_pending) {
                t_read = btf_cli_now_s();
                reader_start(&rd, ds, pending[i + 1], &bufs[(i + 1) & 1], false);
                tot.s_io += btf_cli_now_s() - t_read;
            }
        }
        if (!o.quiet && !o.json)
            fprintf(stderr,
                    "view %3d (theta %4.1f, phi %5.1f): MAE %.5f RMSE %.5f, %zu fits, %.2fs\n", v,
                    vdirs[v].theta_deg, vdirs[v].phi_deg, st.mae, st.rmse, st.fits,
                    st.seconds_total);
    }

    double tw = btf_cli_now_s();
    r = checkpoint_finish(&cw, &err);
    if (r != BTF_OK) {
        rc = checkpoint_failed(cmd, r, &err, cw.view, tot.views_resumed + cw.written, ckdir);
        goto done;
    }
    fit_write_begin();
    const btf__material_write_override final_write = {.threads = o.threads};
    r = btf__material_write_ex(o.out, &m, &final_write, &err);
    fit_write_end();
    tot.s_write += btf_cli_now_s() - tw;
    if (r != BTF_OK) {
        rc = btf_cli_runtime_error(cmd, r, &err);
        fprintf(stderr,
                "btf fit: %s was not written (an earlier file of that name, if any, is "
                "untouched); all %d fitted views are kept in %s/: free some space or fix the "
                "folder and rerun the same command, which writes the material without refitting\n",
                o.out, tot.views_fitted + tot.views_resumed, ckdir);
        goto done;
    }
    remove_checkpoints(ckdir);
    double wall = btf_cli_now_s() - t_start;
    int nf = tot.views_fitted > 0 ? tot.views_fitted : 1;
    struct stat sb;
    long long bytes = stat(o.out, &sb) == 0 ? (long long)sb.st_size : -1;
    if (o.json) {
        printf("{\"material\":\"%s\",\"model\":\"%s\",\"views_fitted\":%d,\"views_resumed\":%d,"
               "\"fits\":%zu,\"mae\":%.6g,\"rmse\":%.6g,\"seconds\":{\"wall\":%.3f,\"io\":%.3f,"
               "\"lm\":%.3f,\"poly\":%.3f,\"write\":%.3f},\"bytes\":%lld,\"threads\":%d}\n",
               o.out, btf_model_name(o.model), tot.views_fitted, tot.views_resumed, tot.fits,
               tot.mae_sum / nf, sqrt(tot.rmse2_sum / nf), wall, tot.s_io, tot.s_fit, tot.s_poly,
               tot.s_write, bytes, o.threads);
    } else {
        printf("wrote %s: %s, %d views fitted, %d resumed from checkpoints, %lld bytes\n", o.out,
               btf_model_name(o.model), tot.views_fitted, tot.views_resumed, bytes);
        printf("fit error (mean over views): MAE %.5f  RMSE %.5f\n", tot.mae_sum / nf,
               sqrt(tot.rmse2_sum / nf));
        printf("time: %.2fs wall = read %.2fs + fit %.2fs + remap %.2fs + write %.2fs (+ other), "
               "%d threads\n",
               wall, tot.s_io, tot.s_fit, tot.s_poly, tot.s_write, o.threads);
        if (tot.fits) {
            printf("LM: %zu fits, iterations median <= %d, p99 <= %d; stops:", tot.fits,
                   tot.iter_median_max, tot.iter_p99_max);
            for (int k = 1; k < BTF_LM_STOP_COUNT; k++)
                if (tot.stops[k])
                    printf(" %s %zu", btf_lm_stop_name((btf_lm_stop)k), tot.stops[k]);
            printf("\n");
        }
        if (o.poly_degree > 0)
            printf("remap: degree %d, %s mapping, %zu images fell back to identity\n",
                   o.poly_degree, btf_mapping_name(o.mapping), tot.remap_identity);
    }
    rc = BTF_EXIT_OK;
done:
    checkpoint_finish(&cw, NULL);
    free(cw.only);
    reader_finish(&rd, NULL); /* before its buffer goes */
    btf_view_data_free(ds, &bufs[0]);
    btf_view_data_free(ds, &bufs[1]);
    free(pending);
    btf_fit_workspace_destroy(fws);
    btf_material_free(&m);
    btf_dataset_close(ds);
    free(want);
    free(vdirs);
    return rc;
}

int btf_cmd_fit(int argc, char **argv) {
    fit_options o;
    int rc = parse_args(argc, argv, &o);
    if (rc != BTF_EXIT_OK)
        return rc < 0 ? BTF_EXIT_OK : rc;
    atomic_store(&fit_signal, 0);
    atomic_store(&fit_writing, 0);
    fit_signals_install(true);
    rc = fit_run(argv[0], &o);
    fit_signals_install(false);
    return rc;
}
