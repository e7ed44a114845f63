/* btf_fit_dataset (btf_fit.h): the views of a dataset into one material
 * file, one view at a time, with per-view checkpoints so that an interrupted
 * fit resumes where it stopped. */
#include "btf/btf_fit.h"

#include "core/internal.h"
#include "material/material_internal.h"

#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <time.h>
#include <unistd.h>

#define DIR_CAP  4096 /* a folder */
#define PATH_CAP 4400 /* a file in one */

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- the write hooks ---- */

typedef struct write_hooks {
    btf_fit_write_fn begin, end;
    void *user;
} write_hooks;

static void hooks_begin(const write_hooks *h) {
    if (h->begin)
        h->begin(h->user);
}

static void hooks_end(const write_hooks *h) {
    if (h->end)
        h->end(h->user);
}

/* ---- files and folders ---- */

/* Removes temporary files "<base>.tmp.<pid>.<salt>" in `dir` left by a run
 * that was killed (SIGKILL, power loss): those whose process is gone. With
 * `any_base` every such file in the folder goes (the checkpoint folder holds
 * nothing else); otherwise only temporaries of `base`. */
static void remove_stale_temps(const char *dir, const char *base, bool any_base,
                               const btf_fit_dataset_info *info) {
    DIR *d = opendir(dir);
    if (!d)
        return;
    size_t blen = strlen(base);
    struct dirent *e;
    char path[PATH_CAP];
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
        if (unlink(path) == 0 && info->on_event) {
            btf_fit_event ev = {.kind = BTF_FIT_EVENT_TEMP_REMOVED, .view = -1, .path = path};
            info->on_event(info->user, &ev);
        }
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

static void checkpoint_path(const char *dir, int view, char *buf, size_t cap) {
    snprintf(buf, cap, "%s/view%03d.exr", dir, view);
}

/* A view's fit error beside its checkpoint ("view007.err": MAE and RMSE),
 * so that a resumed run reports the error of the whole material and not
 * only of the views it fitted itself. Written before the checkpoint: a
 * checkpoint that exists has its error file complete. */
static void error_path(const char *checkpoint, char *buf, size_t cap) {
    size_t n = strlen(checkpoint);
    snprintf(buf, cap, "%.*s.err", (int)(n > 4 ? n - 4 : n), checkpoint);
}

static void write_view_error(const char *checkpoint, double mae, double rmse) {
    char path[PATH_CAP + 8];
    error_path(checkpoint, path, sizeof path);
    FILE *f = fopen(path, "w");
    if (!f)
        return; /* the checkpoint still works; its view's error is then unknown */
    fprintf(f, "mae %.17g rmse %.17g\n", mae, rmse);
    if (fclose(f) != 0)
        unlink(path);
}

/* false when the file is missing or unreadable (a checkpoint of an older
 * version, a failed write). */
static bool read_view_error(const char *checkpoint, double *mae, double *rmse) {
    char path[PATH_CAP + 8];
    error_path(checkpoint, path, sizeof path);
    FILE *f = fopen(path, "r");
    if (!f)
        return false;
    bool ok = fscanf(f, "mae %lf rmse %lf", mae, rmse) == 2 && isfinite(*mae) && isfinite(*rmse) &&
              *mae >= 0.0 && *rmse >= 0.0;
    fclose(f);
    return ok;
}

static void remove_checkpoints(const char *dir) {
    DIR *d = opendir(dir);
    if (!d)
        return;
    struct dirent *e;
    char path[PATH_CAP];
    while ((e = readdir(d)) != NULL) {
        if (e->d_name[0] == '.')
            continue;
        snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
        unlink(path);
    }
    closedir(d);
    rmdir(dir);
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

/* The free space of the output's folder, or a negative value when its file
 * system reports no sizes. */
static double free_bytes(const char *out) {
    char dir[4096];
    const char *base;
    split_path(out, dir, sizeof dir, &base);
    struct statvfs vfs;
    if (statvfs(dir, &vfs) != 0 || vfs.f_blocks == 0)
        return -1.0;
    return (double)vfs.f_bavail * (double)vfs.f_frsize;
}

/* The output can be created at all: a typo or a read-only folder is
 * reported before hours of fitting. */
static btf_result check_writable(const char *path, const write_hooks *hooks, btf_error *err) {
    char tmp[4096];
    hooks_begin(hooks);
    btf_result r = btf_temp_file_create(path, tmp, sizeof tmp, err);
    if (r == BTF_OK)
        btf_temp_file_discard(tmp);
    hooks_end(hooks);
    return r;
}

/* Whether the file `st` is `path` (same device and inode). */
static bool same_inode(const struct stat *st, const char *path) {
    struct stat o;
    return path && stat(path, &o) == 0 && o.st_dev == st->st_dev && o.st_ino == st->st_ino;
}

/* The output is checked before anything is fitted: an empty path, a folder
 * or a device would only fail at the final rename, after the whole fit, and
 * an output that is one of the dataset's files (its .lp, an image, compared
 * by device and inode so that links and other spellings are caught) would
 * overwrite the capture with the material. */
static btf_result check_output(const char *out, const btf_dataset *ds, btf_error *err) {
    size_t len = strlen(out);
    if (len == 0)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "the output path is empty; give the material's file name");
    struct stat st;
    if (out[len - 1] == '/' || (stat(out, &st) == 0 && S_ISDIR(st.st_mode)))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: the output is a folder; give the material's file name, e.g. "
                         "%s%smaterial.exr",
                         out, out, out[len - 1] == '/' ? "" : "/");
    if (stat(out, &st) != 0)
        return BTF_OK; /* a new file cannot be an input */
    if (!S_ISREG(st.st_mode))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: the output exists and is not a regular file", out);
    btf_dataset_desc desc;
    btf_dataset_get_desc(ds, &desc);
    for (int v = 0; v < desc.n_views; v++) {
        int nl = btf_dataset_light_count(ds, v);
        for (int l = 0; l < nl; l++) {
            const char *img = btf_dataset_image_path(ds, v, l);
            if (same_inode(&st, img))
                return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                                 "%s: the output is an image of the dataset (%s); writing the "
                                 "material there would destroy it: choose another output",
                                 out, img);
        }
    }
    /* the light positions (.lp), the manifest and whatever else the
     * dataset's folder holds at its top */
    if (!desc.path)
        return BTF_OK;
    if (same_inode(&st, desc.path))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: the output is the dataset itself (%s): choose another output", out,
                         desc.path);
    DIR *d = opendir(desc.path);
    if (!d)
        return BTF_OK;
    struct dirent *e;
    char path[PATH_CAP];
    btf_result r = BTF_OK;
    while (r == BTF_OK && (e = readdir(d)) != NULL) {
        if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, ".."))
            continue;
        snprintf(path, sizeof path, "%s/%s", desc.path, e->d_name);
        struct stat o;
        if (lstat(path, &o) == 0 && S_ISDIR(o.st_mode))
            continue;
        if (same_inode(&st, path))
            r = btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                          "%s: the output is a file of the dataset (%s); writing the material "
                          "there would destroy it: choose another output",
                          out, path);
    }
    closedir(d);
    return r;
}

/* Loads view `v` of an earlier run's checkpoint into `m` when it exists and
 * was made with the same settings and directions: 1. 0 when it is of other
 * settings (refitted). A checkpoint fitted from another dataset, or from this
 * one before its images or light angles changed, is refused (-1, err set):
 * resuming it would mix two datasets in one material. */
static int load_checkpoint(const char *path, int v, btf_material *m, btf_error *err) {
    int views[1] = {v};
    btf_material ck;
    btf_material_read_info ri = {.path = path, .views = views, .n_views = 1};
    if (btf_material_read(&ri, &ck, NULL) != BTF_OK)
        return 0;
    char why[200];
    if (!btf_dataset_identity_matches(ck.dataset, m->dataset,
                                      BTF_DATASET_IDENTITY_DIRS | BTF_DATASET_IDENTITY_FILES |
                                          BTF_DATASET_IDENTITY_MTIMES,
                                      why, sizeof why)) {
        btf_material_free(&ck);
        btf__fail(err, BTF_ERROR_MISMATCH,
                  "%s: this checkpoint was fitted from another dataset than this run's: %s; "
                  "remove the checkpoint folder or rerun with --no-resume",
                  path, why);
        return -1;
    }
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
    return ok ? 1 : 0;
}

/* ---- the checkpoint writer ---- */

/* A view's checkpoint is written on a helper thread while the next view is
 * fitted: the write (conversion to half, the file, its CRC) was a serial
 * step between two fits. The thread reads only view `view` of the material,
 * which no fit touches again, through a copy of the material's header whose
 * parameter table lists that view alone. */
typedef struct checkpoint_writer {
    btf_material shard;
    float **only; /* n_views entries, one of them set */
    int view;
    double mae, rmse; /* the view's fit error, written beside its checkpoint */
    char path[PATH_CAP];
    const write_hooks *hooks;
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
    hooks_begin(cw->hooks);
    write_view_error(cw->path, cw->mae, cw->rmse);
    cw->r = btf__material_write_ex(cw->path, &cw->shard, &raw, &cw->err);
    hooks_end(cw->hooks);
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
                             const btf_fit_view_stats *st, bool background) {
    cw->mae = st->mae;
    cw->rmse = st->rmse;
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

/* ---- the read-ahead ---- */

/* The next view is read on a helper thread while the current one is fitted:
 * decoding the images leaves cores idle that the fit's threads cannot use
 * (between its passes), and the read no longer adds to the wall time. With
 * one thread nothing runs beside the fit: the read happens in turn, so that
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

/* ---- one call ---- */

typedef struct fit_run {
    btf_fit_dataset_info o; /* the info, lobes and degree resolved */
    const btf_dataset *ds;
    btf_fit_dataset_summary *sum;
    btf_error *err;
    write_hooks hooks;
    int n_views;         /* of the dataset */
    unsigned char *want; /* n_views flags: selected */
    int *pending;        /* the selected views not resumed, ascending */
    int n_pending;
    btf_material m;
    btf_view_data bufs[2]; /* one being fitted, one being read */
    view_reader rd;
    checkpoint_writer cw;
    btf_fit_workspace *fws; /* the fits' buffers, kept from view to view */
    bool background;        /* read-ahead and checkpoint thread */
    char ckdir[DIR_CAP];    /* "" without checkpoints */
    bool ckdir_created;     /* by this run: removed again if it fails with it empty */
    double rmse2_sum, mae_sum;
} fit_run;

static btf_result stop_at(fit_run *run, btf_fit_stage stage, int view, btf_result r) {
    run->sum->failed_stage = stage;
    run->sum->failed_view = view;
    return r;
}

static btf_result check_info(const btf_fit_dataset_info *info, btf_error *err) {
    if (!info || !info->dataset || !info->output)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_fit_dataset: info, its dataset and its output are required");
    if (!info->write_begin != !info->write_end)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_fit_dataset: write_begin and write_end go together");
    if (info->views && info->n_views < 1)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_fit_dataset: no view selected");
    if (info->threads < 0)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_fit_dataset: threads %d < 0",
                         info->threads);
    if (!(info->diffuse >= 0.0 && info->diffuse <= 500.0))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_fit_dataset: diffuse exponent %g outside [0, 500] (0: none)",
                         info->diffuse);
    if (info->diffuse > 0.0) {
        if (info->model != BTF_MODEL_LAFORTUNE && info->model != BTF_MODEL_LAFORTUNE_POLY)
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "btf_fit_dataset: the diffuse term is a Lafortune option, not %s",
                             btf_model_name(info->model));
        if (info->lobes > 1)
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "btf_fit_dataset: the diffuse term goes with one lobe, not %d",
                             info->lobes);
        if (info->lobe_shape != BTF_LOBE_SHAPE_SHARED)
            return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                             "btf_fit_dataset: the diffuse term needs the shared lobe shape");
    }
    return BTF_OK;
}

/* Lobes and degree as the material stores them. */
static void resolve_model(btf_fit_dataset_info *o) {
    if (o->model != BTF_MODEL_LAFORTUNE_POLY)
        o->poly_degree = 0;
    if (o->model == BTF_MODEL_PTM || o->model == BTF_MODEL_HSH)
        o->lobes = 0;
    else if (o->lobes == 0)
        o->lobes = 1;
    if (o->diffuse > 0.0)
        o->lobes = 2; /* the lobe and the diffuse term */
    if (o->threads < 1)
        o->threads = 1;
}

static btf_result select_views(fit_run *run) {
    const btf_allocator *a = run->o.allocator;
    run->want = btf__calloc(a, (size_t)run->n_views, 1);
    run->pending = btf__calloc(a, (size_t)run->n_views, sizeof *run->pending);
    if (!run->want || !run->pending)
        return btf__fail(run->err, BTF_ERROR_OUT_OF_MEMORY, "out of memory");
    if (!run->o.views) {
        memset(run->want, 1, (size_t)run->n_views);
    } else {
        for (int i = 0; i < run->o.n_views; i++) {
            int v = run->o.views[i];
            if (v < 0 || v >= run->n_views)
                return btf__fail(run->err, BTF_ERROR_INVALID_ARGUMENT,
                                 "btf_fit_dataset: view %d is outside the dataset's views 0-%d", v,
                                 run->n_views - 1);
            run->want[v] = 1;
        }
    }
    for (int v = 0; v < run->n_views; v++)
        run->sum->views_selected += run->want[v];
    return BTF_OK;
}

/* The settings string stored in the material; a checkpoint is reused only
 * when it was written with the same one. */
static void format_settings(const btf_fit_dataset_info *o, char *buf, size_t cap) {
    /* the resolved values, so that the file says what the defaults were */
    btf_lm_settings lm = btf_lm_settings_resolve(&o->lm);
    const bool laf = o->model == BTF_MODEL_LAFORTUNE || o->model == BTF_MODEL_LAFORTUNE_POLY;
    snprintf(buf, cap,
             "model=%s lobes=%d poly_degree=%d mapping=%s lobe_shape=%s rho_bound=%g "
             "max_iter=%d ftol=%g xtol=%g precision=%s",
             btf_model_name(o->model), o->lobes, o->poly_degree, btf_mapping_name(o->mapping),
             btf_lobe_shape_name(laf ? o->lobe_shape : BTF_LOBE_SHAPE_PER_CHANNEL), lm.rho_bound,
             lm.max_iterations, lm.ftol, lm.xtol,
             o->precision == BTF_PRECISION_HALF ? "half" : "float");
    /* only when set: the settings of every other fit stay as they were */
    if (o->diffuse > 0.0) {
        const size_t len = strlen(buf);
        snprintf(buf + len, cap - len, " diffuse=%g", o->diffuse);
    }
}

/* The material's lights are those of the first selected view; every view
 * must have the same (btf_fit_view checks the directions). */
static btf_result create_material(fit_run *run) {
    btf_dataset_desc desc;
    btf_dataset_get_desc(run->ds, &desc);
    const btf_allocator *a = run->o.allocator;
    int first = 0;
    while (!run->want[first])
        first++;
    int n_lights = btf_dataset_light_count(run->ds, first);
    btf_direction *ldirs = btf__calloc(a, (size_t)n_lights, sizeof *ldirs);
    btf_direction *vdirs = btf__calloc(a, (size_t)desc.n_views, sizeof *vdirs);
    btf_result r = BTF_OK;
    if (!ldirs || !vdirs) {
        r = btf__fail(run->err, BTF_ERROR_OUT_OF_MEMORY, "out of memory");
        goto out;
    }
    for (int l = 0; l < n_lights; l++)
        ldirs[l] = *btf_dataset_light_dir(run->ds, first, l);
    for (int v = 0; v < desc.n_views; v++)
        vdirs[v] = *btf_dataset_view_dir(run->ds, v);
    btf_sampling views = {.kind = desc.sampling, .count = desc.n_views, .dirs = vdirs};
    btf_sampling lights = {.kind = BTF_SAMPLING_CUSTOM, .count = n_lights, .dirs = ldirs};
    if (desc.n_views == n_lights && desc.sampling != BTF_SAMPLING_CUSTOM)
        lights.kind = desc.sampling;
    btf_material_create_info mi = {.model = run->o.model,
                                   .lobes = run->o.lobes,
                                   .width = desc.width,
                                   .height = desc.height,
                                   .poly_degree = run->o.poly_degree,
                                   .mapping = run->o.mapping,
                                   .lobe_shape = run->o.lobe_shape,
                                   .diffuse = run->o.diffuse,
                                   .precision = run->o.precision,
                                   .views = &views,
                                   .lights = &lights,
                                   .allocator = a};
    r = btf_material_create(&mi, &run->m, run->err);
    if (r == BTF_OK) {
        format_settings(&run->o, run->m.settings, sizeof run->m.settings);
        btf_dataset_identity(run->ds, run->m.dataset, sizeof run->m.dataset);
    }
out:
    btf__free(a, ldirs);
    btf__free(a, vdirs);
    return r;
}

/* The checkpoint folder (emptied first without resume), then the temporary
 * files killed runs left beside the output and in the folder. */
static btf_result prepare_folders(fit_run *run) {
    if (run->o.checkpoint_dir) {
        snprintf(run->ckdir, sizeof run->ckdir, "%s", run->o.checkpoint_dir);
        if (!run->o.resume)
            remove_checkpoints(run->ckdir);
        if (mkdir(run->ckdir, 0777) == 0)
            run->ckdir_created = true;
        else if (errno != EEXIST)
            return btf__fail(run->err, BTF_ERROR_IO, "%s: cannot create the checkpoint folder: %s",
                             run->ckdir, strerror(errno));
    }
    char outdir[4096];
    const char *outbase;
    split_path(run->o.output, outdir, sizeof outdir, &outbase);
    remove_stale_temps(outdir, outbase, false, &run->o);
    if (run->ckdir[0])
        remove_stale_temps(run->ckdir, "", true, &run->o);
    return BTF_OK;
}

/* Refuses to start a fit whose output cannot fit in the folder's free space,
 * rather than failing at the end; file systems that report no sizes pass. */
static btf_result check_free_space(fit_run *run) {
    btf_fit_dataset_summary *s = run->sum;
    s->bytes_needed = estimate_output_bytes(&run->m, s->views_selected);
    double avail = free_bytes(run->o.output);
    if (avail < 0.0 || avail >= s->bytes_needed)
        return BTF_OK;
    s->bytes_free = avail;
    if (run->ckdir[0])
        rmdir(run->ckdir); /* only when empty: an earlier run's checkpoints stay */
    return btf__fail(run->err, BTF_ERROR_LIMIT,
                     "%s: the output folder has %.1f MiB free but the material and its "
                     "checkpoints need up to %.1f MiB",
                     run->o.output, avail / 1048576.0, s->bytes_needed / 1048576.0);
}

/* The memory the fit needs at most, against what the process may have (the
 * machine's memory, an address-space limit), checked before the material's
 * views are allocated: a dataset of huge images is refused at once instead
 * of failing deep in an allocation (or thrashing). */
static btf_result check_memory(fit_run *run) {
    const btf_material *m = &run->m;
    double texels = (double)m->width * m->height;
    double params = (double)run->sum->views_selected * texels * 3.0 * m->n_params * sizeof(float);
    double images =
        (run->background ? 2.0 : 1.0) * (double)m->n_lights * texels * 3.0 * sizeof(float);
    double need = params + images;
    double avail = -1.0;
    long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
    if (pages > 0 && page > 0)
        avail = (double)pages * (double)page;
    struct rlimit rl;
    if (getrlimit(RLIMIT_AS, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY &&
        (avail < 0.0 || (double)rl.rlim_cur < avail))
        avail = (double)rl.rlim_cur;
    if (avail < 0.0 || need <= avail)
        return BTF_OK;
    const double gib = 1024.0 * 1024.0 * 1024.0;
    return btf__fail(run->err, BTF_ERROR_LIMIT,
                     "%s: fitting %d views of %d x %d texels needs %.1f GiB of memory (%.1f GiB "
                     "of parameters, %.1f GiB for the images of a view), more than the %.1f GiB "
                     "available; fit fewer views at a time (--views) or smaller images",
                     run->o.output, run->sum->views_selected, m->width, m->height, need / gib,
                     params / gib, images / gib, avail / gib);
}

/* Checkpoints first, so that the views left to fit are known and each one's
 * read can start while the one before it is fitted. */
static btf_result load_checkpoints(fit_run *run) {
    for (int v = 0; v < run->n_views; v++) {
        if (!run->want[v])
            continue;
        btf_result r = btf_material_alloc_view(&run->m, v, run->err);
        if (r != BTF_OK)
            return r;
        char ck[PATH_CAP];
        if (run->ckdir[0]) {
            checkpoint_path(run->ckdir, v, ck, sizeof ck);
            int got = run->o.resume && access(ck, F_OK) == 0
                          ? load_checkpoint(ck, v, &run->m, run->err)
                          : 0;
            if (got < 0)
                return BTF_ERROR_MISMATCH;
            if (got > 0) {
                run->sum->views_resumed++;
                double mae, rmse;
                if (read_view_error(ck, &mae, &rmse)) {
                    run->mae_sum += mae;
                    run->rmse2_sum += rmse * rmse;
                    run->sum->views_in_error++;
                }
                continue;
            }
        }
        run->pending[run->n_pending++] = v;
    }
    run->cw.only = btf__calloc(run->o.allocator, (size_t)run->n_views, sizeof *run->cw.only);
    if (!run->cw.only)
        return btf__fail(run->err, BTF_ERROR_OUT_OF_MEMORY, "out of memory");
    run->cw.hooks = &run->hooks;
    return btf_fit_workspace_create(run->o.allocator, &run->fws, run->err);
}

static void emit(const fit_run *run, btf_fit_event *ev) {
    if (run->o.on_event)
        run->o.on_event(run->o.user, ev);
}

typedef struct view_progress {
    const fit_run *run;
    btf_fit_event ev;
} view_progress;

static void on_view_progress(void *user, double fraction) {
    view_progress *p = user;
    p->ev.fraction = fraction;
    emit(p->run, &p->ev);
}

static void add_stats(btf_fit_dataset_summary *s, fit_run *run, const btf_fit_view_stats *st) {
    s->seconds_fit += st->seconds_fit;
    s->seconds_poly += st->seconds_poly;
    run->mae_sum += st->mae;
    run->rmse2_sum += st->rmse * st->rmse;
    s->views_in_error++;
    s->fits += st->fits;
    s->remap_identity += st->remap_identity;
    for (int k = 0; k < BTF_LM_STOP_COUNT; k++)
        s->stop_counts[k] += st->stop_counts[k];
    if (st->iterations_median > s->iterations_median_max)
        s->iterations_median_max = st->iterations_median;
    if (st->iterations_p99 > s->iterations_p99_max)
        s->iterations_p99_max = st->iterations_p99;
    s->views_fitted++;
}

/* Fits view pending[i], whose samples are (being) read into bufs[i & 1]. */
static btf_result fit_one(fit_run *run, int i, btf_fit_view_stats *st) {
    btf_fit_dataset_summary *s = run->sum;
    const int v = run->pending[i];
    /* only the wait counts as reading: the rest overlapped the fit */
    double t0 = now_s();
    btf_result r = reader_finish(&run->rd, run->err);
    s->seconds_read += now_s() - t0;
    if (r != BTF_OK)
        return stop_at(run, BTF_FIT_STAGE_READ, v, r);
    if (i + 1 < run->n_pending && run->background)
        reader_start(&run->rd, run->ds, run->pending[i + 1], &run->bufs[(i + 1) & 1], true);

    view_progress p = {.run = run,
                       .ev = {.kind = BTF_FIT_EVENT_VIEW_BEGIN,
                              .view = v,
                              .index = s->views_resumed + s->views_fitted + 1,
                              .count = s->views_selected}};
    emit(run, &p.ev);
    p.ev.kind = BTF_FIT_EVENT_VIEW_PROGRESS;
    btf_fit_view_info fi = {.data = &run->bufs[i & 1],
                            .material = &run->m,
                            .view = v,
                            .model = run->o.model,
                            .lobes = run->o.lobes,
                            .diffuse = run->o.diffuse,
                            .lm = run->o.lm,
                            .poly_degree = run->o.poly_degree,
                            .mapping = run->o.mapping,
                            .threads = run->o.threads,
                            .progress = on_view_progress,
                            .progress_user = &p,
                            .workspace = run->fws};
    r = btf_fit_view(&fi, st, run->err);
    if (r != BTF_OK)
        return stop_at(run, BTF_FIT_STAGE_FIT, v, r);
    add_stats(s, run, st);
    return BTF_OK;
}

/* Waits for the checkpoint being written; only the wait counts as writing. */
static btf_result checkpoint_wait(fit_run *run) {
    double tw = now_s();
    btf_result r = checkpoint_finish(&run->cw, run->err);
    run->sum->seconds_write += now_s() - tw;
    if (r != BTF_OK) {
        run->sum->checkpoints_kept = run->sum->views_resumed + run->cw.written;
        return stop_at(run, BTF_FIT_STAGE_CHECKPOINT, run->cw.view, r);
    }
    return BTF_OK;
}

/* After view pending[i] was fitted: the previous checkpoint finished, this
 * one's started (in turn without helper threads, then the next read). */
static btf_result save_one(fit_run *run, int i, const btf_fit_view_stats *st) {
    btf_result r = checkpoint_wait(run);
    if (r != BTF_OK || !run->ckdir[0])
        goto next_read;
    char ck[PATH_CAP];
    checkpoint_path(run->ckdir, run->pending[i], ck, sizeof ck);
    /* with a helper thread only checkpoint_wait counts; without one the
     * write happens in checkpoint_start */
    double tw = now_s();
    checkpoint_start(&run->cw, ck, &run->m, run->pending[i], st, run->background);
    if (!run->background) {
        run->sum->seconds_write += now_s() - tw;
        if ((r = checkpoint_wait(run)) != BTF_OK)
            return r;
    }
next_read:
    if (r == BTF_OK && !run->background && i + 1 < run->n_pending) {
        double t_read = now_s();
        reader_start(&run->rd, run->ds, run->pending[i + 1], &run->bufs[(i + 1) & 1], false);
        run->sum->seconds_read += now_s() - t_read;
    }
    return r;
}

static btf_result fit_views(fit_run *run) {
    double t_read = now_s();
    if (run->n_pending > 0)
        reader_start(&run->rd, run->ds, run->pending[0], &run->bufs[0], run->background);
    run->sum->seconds_read += now_s() - t_read;
    for (int i = 0; i < run->n_pending; i++) {
        btf_fit_view_stats st;
        btf_result r = fit_one(run, i, &st);
        if (r == BTF_OK)
            r = save_one(run, i, &st);
        if (r != BTF_OK)
            return r;
        btf_fit_event ev = {.kind = BTF_FIT_EVENT_VIEW_DONE,
                            .view = run->pending[i],
                            .index = run->sum->views_resumed + run->sum->views_fitted,
                            .count = run->sum->views_selected,
                            .fraction = 1.0,
                            .stats = &st};
        emit(run, &ev);
    }
    return BTF_OK;
}

/* The last checkpoint, then the material; the checkpoints go once it is
 * written. */
static btf_result write_material(fit_run *run) {
    btf_fit_dataset_summary *s = run->sum;
    double tw = now_s();
    btf_result r = checkpoint_finish(&run->cw, run->err);
    if (r != BTF_OK) {
        s->checkpoints_kept = s->views_resumed + run->cw.written;
        return stop_at(run, BTF_FIT_STAGE_CHECKPOINT, run->cw.view, r);
    }
    hooks_begin(&run->hooks);
    const btf__material_write_override final_write = {.threads = run->o.threads};
    r = btf__material_write_ex(run->o.output, &run->m, &final_write, run->err);
    hooks_end(&run->hooks);
    s->seconds_write += now_s() - tw;
    if (r != BTF_OK) {
        s->checkpoints_kept = run->ckdir[0] ? s->views_fitted + s->views_resumed : 0;
        return stop_at(run, BTF_FIT_STAGE_WRITE, -1, r);
    }
    if (run->ckdir[0])
        remove_checkpoints(run->ckdir);
    return BTF_OK;
}

static btf_result setup(fit_run *run) {
    btf_result r = check_output(run->o.output, run->ds, run->err);
    if (r == BTF_OK)
        r = check_writable(run->o.output, &run->hooks, run->err);
    if (r == BTF_OK)
        r = select_views(run);
    if (r == BTF_OK)
        r = create_material(run);
    if (r == BTF_OK)
        r = prepare_folders(run);
    if (r != BTF_OK)
        return stop_at(run, BTF_FIT_STAGE_SETUP, -1, r);
    if ((r = check_memory(run)) != BTF_OK)
        return stop_at(run, BTF_FIT_STAGE_SETUP, -1, r);
    if ((r = check_free_space(run)) != BTF_OK)
        return stop_at(run, BTF_FIT_STAGE_FREE_SPACE, -1, r);
    if ((r = load_checkpoints(run)) != BTF_OK)
        return stop_at(run, BTF_FIT_STAGE_SETUP, -1, r);
    return BTF_OK;
}

static void finish_run(fit_run *run) {
    btf_fit_dataset_summary *s = run->sum;
    int nf = s->views_in_error > 0 ? s->views_in_error : 1;
    s->mae = run->mae_sum / nf;
    s->rmse = sqrt(run->rmse2_sum / nf);
    snprintf(s->settings, sizeof s->settings, "%s", run->m.settings);
    checkpoint_finish(&run->cw, NULL);
    btf__free(run->o.allocator, run->cw.only);
    reader_finish(&run->rd, NULL); /* before its buffer goes */
    btf_view_data_free(&run->bufs[0]);
    btf_view_data_free(&run->bufs[1]);
    btf__free(run->o.allocator, run->pending);
    btf__free(run->o.allocator, run->want);
    btf_fit_workspace_destroy(run->fws);
    btf_material_free(&run->m);
}

btf_result btf_fit_dataset(const btf_fit_dataset_info *info, btf_fit_dataset_summary *summary,
                           btf_error *err) {
    btf_fit_dataset_summary local;
    btf_fit_dataset_summary *s = summary ? summary : &local;
    memset(s, 0, sizeof *s);
    s->failed_view = -1;
    btf_result r = check_info(info, err);
    if (r != BTF_OK) {
        s->failed_stage = BTF_FIT_STAGE_SETUP;
        return r;
    }
    double t_start = now_s();
    fit_run run = {.o = *info, .ds = info->dataset, .sum = s, .err = err};
    resolve_model(&run.o);
    run.hooks = (write_hooks){info->write_begin, info->write_end, info->user};
    run.background = run.o.threads > 1;
    btf_dataset_desc desc;
    btf_dataset_get_desc(run.ds, &desc);
    run.n_views = desc.n_views;
    r = setup(&run);
    if (r == BTF_OK)
        r = fit_views(&run);
    if (r == BTF_OK)
        r = write_material(&run);
    finish_run(&run);
    if (r != BTF_OK && run.ckdir_created)
        rmdir(run.ckdir); /* only when empty: no view got as far as its checkpoint */
    s->seconds_total = now_s() - t_start;
    return r;
}
