/* `btf fit`: a dataset into a material file, one view at a time, with
 * per-view checkpoints so that an interrupted fit resumes where it stopped. */
#include "cli.h"

#include "btf/btf_dataset.h"
#include "btf/btf_fit.h"
#include "btf/btf_material.h"
#include "btf/btf_model.h"
#include "btf/btf_util.h"

#include <signal.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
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
    "  --diffuse              one shared lobe plus a diffuse term k max(z, 0)^2 per\n"
    "                         channel (stored as its three albedos): the default\n"
    "                         with one shared lobe of laf or laf-poly\n"
    "  --diffuse-exponent E   the term's exponent E, (0, 500] (default 2)\n"
    "  --no-diffuse           the lobe alone (the paper's model; --lobes other than 1,\n"
    "                         --lobe-shape per-channel, ptm and hsh have no term)\n"
    "  --poly-degree D        remap degree, 0..8 (default 4)\n"
    "  --mapping M            mean (default) | histogram\n"
    "  --lobe-shape S         shared (default: one lobe direction and exponent for\n"
    "                         the three colour channels) | per-channel\n"
    "  --views LIST           views to fit, e.g. 0-9,12 (default all): a shard\n"
    "  --codebook K           then compress the material to K codebook entries a view\n"
    "                         (btf compress --codebook K --dataset DATASET)\n"
    "  --threads N            threads that fit and decode (default: all cores); with\n"
    "                         more than 1 the next view is read and the last one\n"
    "                         checkpointed while a view is fitted\n"
    "  --precision P          half (default) | float, of the stored parameters\n"
    "  --max-iter N           LM iteration cap (default 100)\n"
    "  --ftol X               LM relative chi-square tolerance (default 1e-6)\n"
    "  --no-resume            ignore checkpoints of an earlier interrupted run\n"
    "  --allow-below-horizon  fit even though lights lie below the horizon (z < 0)\n"
    "  --skip-missing-lights  fit the images that exist: a light whose image is\n"
    "                         missing is left out (of every view), with a warning;\n"
    "                         refused when fewer than half or than 9 lights remain\n"
    "  --json                 print the report as JSON on stdout\n"
    "  -q, --quiet            print nothing but errors and warnings (no progress, no\n"
    "                         per-view lines, no report; --json still prints it)\n"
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
    if (!*text) {
        btf_cli_usage_error(command, "--views: the list is empty (expected e.g. 0-9,12)");
        return false;
    }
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
        if (b < a) {
            btf_cli_usage_error(command, "--views: range %ld-%ld is reversed (write %ld-%ld)", a, b,
                                b, a);
            return false;
        }
        if (a < 0 || b >= n_views) {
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
    int lobes, poly_degree, threads, max_iter, codebook;
    double ftol;
    btf_mapping_kind mapping;
    btf_lobe_shape lobe_shape;
    btf_precision precision;
    const char *views;
    double diffuse;                 /* the diffuse term's exponent, 0: none */
    bool diffuse_asked, no_diffuse; /* --diffuse or --diffuse-exponent; --no-diffuse */
    bool quiet, json, resume, skip_missing, below_horizon;
} fit_options;

/* The values of --model, --mapping, --lobe-shape and --precision (NULL where
 * not given) into *o: BTF_EXIT_OK or a usage error naming the option. */
static int parse_choices(const char *cmd, const char *model, const char *mapping, const char *shape,
                         const char *precision, fit_options *o) {
    if (model && !btf_model_parse(model, &o->model))
        return btf_cli_usage_error(cmd, "--model: unknown model '%s' (laf, laf-poly, ptm, hsh)",
                                   model);
    if (mapping && !btf_mapping_parse(mapping, &o->mapping))
        return btf_cli_usage_error(cmd, "--mapping: unknown mapping '%s' (histogram, mean)",
                                   mapping);
    if (shape && !btf_lobe_shape_parse(shape, &o->lobe_shape))
        return btf_cli_usage_error(
            cmd, "--lobe-shape: unknown lobe shape '%s' (shared, per-channel)", shape);
    if (precision && !strcmp(precision, "half"))
        o->precision = BTF_PRECISION_HALF;
    else if (precision && !strcmp(precision, "float"))
        o->precision = BTF_PRECISION_FLOAT;
    else if (precision)
        return btf_cli_usage_error(cmd, "--precision: expected half or float, got '%s'", precision);
    return BTF_EXIT_OK;
}

/* The diffuse term is the default where it applies (one shared lobe of laf
 * or laf-poly; issue 13, docs/model.md): asked for explicitly it is refused
 * where it does not apply, left implicit it is just not used there. */
static int resolve_diffuse(const char *cmd, fit_options *o) {
    bool applies = (o->model == BTF_MODEL_LAFORTUNE || o->model == BTF_MODEL_LAFORTUNE_POLY) &&
                   o->lobes == 1 && o->lobe_shape == BTF_LOBE_SHAPE_SHARED;
    if (o->no_diffuse) {
        if (o->diffuse_asked)
            return btf_cli_usage_error(cmd, "--no-diffuse and --diffuse%s contradict",
                                       o->diffuse > 0.0 ? "-exponent" : "");
        o->diffuse = 0.0;
        return BTF_EXIT_OK;
    }
    if (o->diffuse_asked) {
        if (o->model == BTF_MODEL_PTM || o->model == BTF_MODEL_HSH)
            return btf_cli_usage_error(cmd,
                                       "--diffuse: a Lafortune option (--model laf or laf-poly)");
        if (o->lobes != 1)
            return btf_cli_usage_error(cmd, "--diffuse: goes with one lobe, not --lobes %d",
                                       o->lobes);
        if (o->lobe_shape != BTF_LOBE_SHAPE_SHARED)
            return btf_cli_usage_error(cmd, "--diffuse: needs --lobe-shape shared");
    }
    if (applies && !(o->diffuse > 0.0))
        o->diffuse = BTF_DIFFUSE_DEFAULT_EXPONENT;
    if (!applies)
        o->diffuse = 0.0;
    return BTF_EXIT_OK;
}

static int parse_args(int argc, char **argv, fit_options *o) {
    *o = (fit_options){.model = BTF_MODEL_LAFORTUNE_POLY,
                       .lobes = 1,
                       .poly_degree = 4,
                       .threads = btf_cli_default_threads(),
                       .mapping = BTF_MAPPING_MEAN,
                       .lobe_shape = BTF_LOBE_SHAPE_SHARED,
                       .precision = BTF_PRECISION_HALF,
                       .resume = true};
    const char *cmd = argv[0];
    const char **positional[] = {&o->dataset};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *model = NULL, *mapping = NULL, *shape = NULL, *precision = NULL;
        int rc = BTF_EXIT_OK, flag = btf_cli_common_flag(a, usage, &o->quiet, &o->json);
        if (flag < 0)
            return -1; /* --help */
        if (flag > 0)
            continue; /* --quiet, --json */
        if (!strcmp(a, "--no-resume")) {
            o->resume = false;
        } else if (!strcmp(a, "--diffuse")) {
            o->diffuse_asked = true;
        } else if (!strcmp(a, "--no-diffuse")) {
            o->no_diffuse = true;
        } else if (!strcmp(a, "--allow-below-horizon")) {
            o->below_horizon = true;
        } else if (!strcmp(a, "--skip-missing-lights")) {
            o->skip_missing = true;
        } else if (!strcmp(a, "-o") && i + 1 < argc) {
            o->out = argv[++i];
        } else if (btf_cli_string_option(argc, argv, &i, "--out", &o->out, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--model", &model, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--mapping", &mapping, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--lobe-shape", &shape, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--precision", &precision, &rc) ||
                   btf_cli_int_option(argc, argv, &i, "--lobes", 1, BTF_MAX_LOBES, &o->lobes,
                                      &rc) ||
                   btf_cli_int_option(argc, argv, &i, "--poly-degree", 0, BTF_REMAP_MAX_DEGREE,
                                      &o->poly_degree, &rc) ||
                   btf_cli_int_option(argc, argv, &i, "--threads", 1, 256, &o->threads, &rc) ||
                   btf_cli_int_option(argc, argv, &i, "--max-iter", 1, 100000, &o->max_iter, &rc) ||
                   btf_cli_double_option(argc, argv, &i, "--ftol", 1e-16, 1.0, &o->ftol, &rc) ||
                   btf_cli_double_option(argc, argv, &i, "--diffuse-exponent", 1e-6, 500.0,
                                         &o->diffuse, &rc) ||
                   btf_cli_string_option(argc, argv, &i, "--views", &o->views, &rc) ||
                   btf_cli_int_option(argc, argv, &i, "--codebook", 1, 65536, &o->codebook, &rc)) {
            if (rc != BTF_EXIT_OK)
                return rc;
            if (!strncmp(a, "--diffuse-exponent", strlen("--diffuse-exponent")))
                o->diffuse_asked = true;
            if ((rc = parse_choices(cmd, model, mapping, shape, precision, o)) != BTF_EXIT_OK)
                return rc;
        } else if ((rc = btf_cli_positional(cmd, a, positional, 1)) != BTF_EXIT_OK) {
            return rc;
        }
    }
    if (!o->dataset)
        return btf_cli_usage_error(cmd, "missing DATASET");
    if (!o->out)
        return btf_cli_usage_error(cmd, "missing -o MATERIAL.exr");
    int rc = resolve_diffuse(cmd, o);
    if (rc != BTF_EXIT_OK)
        return rc;
    if (o->model != BTF_MODEL_LAFORTUNE_POLY)
        o->poly_degree = 0;
    if (o->model == BTF_MODEL_PTM || o->model == BTF_MODEL_HSH)
        o->lobes = 0;
    return BTF_EXIT_OK;
}

/* Interruption. Temporary files exist only while a file is being written
 * (btf_temp_file_create .. btf_temp_file_commit), so a signal outside a write stops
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

/* Checks at the start that the output can be created at all, so that a
 * typo or a read-only folder is reported before the dataset is even read. */
static btf_result check_writable(const char *path, btf_error *err) {
    char tmp[4096];
    fit_write_begin();
    btf_result r = btf_temp_file_create(path, tmp, sizeof tmp, err);
    if (r == BTF_OK)
        btf_temp_file_discard(tmp);
    fit_write_end();
    return r;
}

static void on_write_begin(void *user) {
    (void)user;
    fit_write_begin();
}

static void on_write_end(void *user) {
    (void)user;
    fit_write_end();
}

/* What the fit shows while it runs: one progress line for the whole run
 * (the view being fitted, numbered as the dataset and the log lines number
 * it, the views done, texels per second, the run's ETA), a line per fitted
 * view, the temporary files it cleaned up. */
typedef struct fit_ui {
    const fit_options *o;
    const btf_dataset *ds;
    btf_cli_progress progress;
    bool progress_on;
    int resumed;   /* views taken from checkpoints: not part of the ETA */
    int done;      /* views fitted in this run */
    double texels; /* per view */
} fit_ui;

/* The run's fraction: views fitted now over the views left to fit. `view`:
 * the one being fitted, -1 between two. */
static void fit_ui_draw(fit_ui *ui, const btf_fit_event *ev, int view, double in_view) {
    int todo = ev->count - ui->resumed;
    double fraction = todo > 0 ? (ui->done + in_view) / todo : 1.0;
    double elapsed = btf_cli_now_s() - ui->progress.start_s;
    double rate = elapsed > 0.0 ? (ui->done + in_view) * ui->texels / elapsed : 0.0;
    char current[24] = "", resumed[32] = "";
    if (view >= 0)
        snprintf(current, sizeof current, "view %d, ", view);
    if (ui->resumed)
        snprintf(resumed, sizeof resumed, " (%d resumed)", ui->resumed);
    btf_cli_progress_note(&ui->progress, "%s%d/%d views done%s, %.1fk texels/s", current,
                          ui->resumed + ui->done, ev->count, resumed, rate / 1000.0);
    btf_cli_progress_update(&ui->progress, fraction);
}

static void fit_ui_end_progress(fit_ui *ui) {
    if (ui->progress_on)
        btf_cli_progress_end(&ui->progress);
    ui->progress_on = false;
}

static void on_fit_event(void *user, const btf_fit_event *ev) {
    fit_ui *ui = user;
    const bool quiet = ui->o->quiet || ui->o->json;
    switch (ev->kind) {
    case BTF_FIT_EVENT_TEMP_REMOVED:
        if (!quiet)
            fprintf(stderr, "btf fit: removed %s, left by an interrupted run\n", ev->path);
        break;
    case BTF_FIT_EVENT_VIEW_BEGIN:
        if (!ui->progress_on) { /* the first view this run fits */
            ui->resumed = ev->index - 1;
            btf_cli_progress_begin(&ui->progress, "fit", quiet);
            ui->progress_on = true;
        }
        fit_ui_draw(ui, ev, ev->view, 0.0);
        break;
    case BTF_FIT_EVENT_VIEW_PROGRESS:
        fit_ui_draw(ui, ev, ev->view, ev->fraction);
        break;
    case BTF_FIT_EVENT_VIEW_DONE: {
        ui->done++;
        const btf_direction *d = btf_dataset_view_dir(ui->ds, ev->view);
        const btf_fit_view_stats *st = ev->stats;
        btf_cli_progress_clear(&ui->progress);
        if (!quiet)
            fprintf(
                stderr, "view %3d (theta %4.1f, phi %5.1f): MAE %.5f RMSE %.5f, %zu fits, %.2fs\n",
                ev->view, d->theta_deg, d->phi_deg, st->mae, st->rmse, st->fits, st->seconds_total);
        fit_ui_draw(ui, ev, -1, 0.0);
        break;
    }
    }
}

/* The failure, and for the checkpoint and final write what is kept and how
 * to go on. */
static int report_failure(const char *cmd, const fit_options *o, btf_result r, const btf_error *err,
                          const btf_fit_dataset_summary *s) {
    if (s->failed_stage == BTF_FIT_STAGE_FREE_SPACE) {
        fprintf(stderr, "btf %s: %s; free some space or choose another -o\n", cmd, err->message);
        return BTF_EXIT_RUNTIME;
    }
    int rc = btf_cli_runtime_error(cmd, r, err);
    /* only a failed write is the disk's: a value the file cannot hold is not */
    if (s->failed_stage == BTF_FIT_STAGE_CHECKPOINT)
        fprintf(stderr,
                "btf fit: view %d was fitted but its checkpoint could not be written%s; the %d "
                "views before it are kept in %s.ckpt/: fix the cause and rerun the same command "
                "to resume\n",
                s->failed_view, r == BTF_ERROR_IO ? " (disk full?)" : "", s->checkpoints_kept,
                o->out);
    else if (s->failed_stage == BTF_FIT_STAGE_WRITE)
        fprintf(stderr,
                "btf fit: %s was not written (an earlier file of that name, if any, is "
                "untouched); all %d fitted views are kept in %s.ckpt/: free some space or fix the "
                "folder and rerun the same command, which writes the material without refitting\n",
                o->out, s->checkpoints_kept, o->out);
    return rc;
}

static void print_report(const fit_options *o, const btf_fit_dataset_summary *s, double wall) {
    struct stat sb;
    long long bytes = stat(o->out, &sb) == 0 ? (long long)sb.st_size : -1;
    if (o->json) {
        fputs("{\"material\":", stdout);
        btf_cli_json_string(stdout, o->out);
        printf(",\"model\":\"%s\",\"views_fitted\":%d,\"views_resumed\":%d,"
               "\"fits\":%zu,\"mae\":%.6g,\"rmse\":%.6g,\"views_in_error\":%d,\"seconds\":{"
               "\"wall\":%.3f,\"io\":%.3f,"
               "\"lm\":%.3f,\"poly\":%.3f,\"write\":%.3f},\"bytes\":%lld,\"threads\":%d}\n",
               btf_model_name(o->model), s->views_fitted, s->views_resumed, s->fits, s->mae,
               s->rmse, s->views_in_error, wall, s->seconds_read, s->seconds_fit, s->seconds_poly,
               s->seconds_write, bytes, o->threads);
        return;
    }
    printf("wrote %s: %s, %d %s fitted, %d resumed from checkpoints, %lld bytes\n", o->out,
           btf_model_name(o->model), s->views_fitted, s->views_fitted == 1 ? "view" : "views",
           s->views_resumed, bytes);
    /* The material's error: the resumed views' come from their checkpoints. */
    int views = s->views_fitted + s->views_resumed;
    if (s->views_in_error == views)
        printf("fit error (mean over the %d %s): MAE %.5f  RMSE %.5f\n", views,
               views == 1 ? "view" : "views", s->mae, s->rmse);
    else if (s->views_in_error == 0)
        printf("fit error: unknown (the %d resumed checkpoints kept no error)\n", s->views_resumed);
    else
        printf("fit error (mean over %d of the %d views; %d checkpoints kept no error): MAE %.5f  "
               "RMSE %.5f\n",
               s->views_in_error, views, views - s->views_in_error, s->mae, s->rmse);
    printf("time: %.2fs wall = read %.2fs + fit %.2fs + remap %.2fs + write %.2fs (+ other), "
           "%d threads\n",
           wall, s->seconds_read, s->seconds_fit, s->seconds_poly, s->seconds_write, o->threads);
    if (s->fits) {
        printf("LM: %zu fits, iterations median <= %d, p99 <= %d; stops:", s->fits,
               s->iterations_median_max, s->iterations_p99_max);
        for (int k = 1; k < BTF_LM_STOP_COUNT; k++)
            if (s->stop_counts[k])
                printf(" %s %zu", btf_lm_stop_name((btf_lm_stop)k), s->stop_counts[k]);
        printf("\n");
    }
    if (o->poly_degree > 0)
        printf("remap: degree %d, %s mapping, %zu images fell back to identity\n", o->poly_degree,
               btf_mapping_name(o->mapping), s->remap_identity);
}

/* --views as a list of indices (NULL, 0 for every view); -1: a usage error
 * was printed, -2: out of memory. */
static int selected_views(const char *cmd, const fit_options *o, int n_views, int **out) {
    *out = NULL;
    if (!o->views)
        return 0;
    unsigned char *want = calloc((size_t)n_views, 1);
    int *list = calloc((size_t)n_views, sizeof *list);
    int n = 0;
    if (!want || !list) {
        n = -2;
    } else if (!btf_cli_parse_views(cmd, o->views, n_views, want)) {
        n = -1;
    } else {
        for (int v = 0; v < n_views; v++)
            if (want[v])
                list[n++] = v;
    }
    free(want);
    if (n < 0)
        free(list);
    else
        *out = list;
    return n;
}

static int fit_run(const char *cmd, const fit_options *o) {
    btf_error err = {0};
    btf_result r = check_writable(o->out, &err);
    if (r != BTF_OK)
        return btf_cli_runtime_error(cmd, r, &err);
    double t_start = btf_cli_now_s();
    btf_dataset *ds = NULL;
    /* the decoder takes as many threads as the fit: --threads bounds both */
    btf_dataset_open_info oi = {
        .path = o->dataset, .threads = o->threads, .skip_missing_lights = o->skip_missing};
    if ((r = btf_dataset_open(&oi, &ds, &err)) != BTF_OK)
        return btf_cli_runtime_error(cmd, r, &err);
    btf_dataset_desc desc;
    btf_dataset_get_desc(ds, &desc);
    for (int i = 0; i < desc.n_skipped; i++)
        fprintf(stderr, "btf fit: warning: skipping %s: the image is missing\n",
                btf_dataset_skipped_light(ds, i));
    /* A light below the horizon (an .lp with flipped axes) lights nothing
     * a camera above sees; fitting it gives absurd lobes. */
    for (int v = 0; v < desc.n_views && !o->below_horizon; v++)
        for (int l = 0; l < btf_dataset_light_count(ds, v); l++) {
            const btf_direction *d = btf_dataset_light_dir(ds, v, l);
            if (d->theta_deg > 90.0f) {
                fprintf(stderr,
                        "btf fit: %s: light %d of view %d (theta %.1f) is below the horizon; fix "
                        "the light directions, or pass --allow-below-horizon to fit anyway\n",
                        o->dataset, l, v, d->theta_deg);
                btf_dataset_close(ds);
                return BTF_EXIT_RUNTIME;
            }
        }
    int *views = NULL;
    int n_views = selected_views(cmd, o, desc.n_views, &views);
    if (n_views < 0) {
        btf_dataset_close(ds);
        if (n_views == -1)
            return BTF_EXIT_USAGE;
        fprintf(stderr, "btf fit: out of memory\n");
        return BTF_EXIT_RUNTIME;
    }
    char ckdir[4200];
    snprintf(ckdir, sizeof ckdir, "%s.ckpt", o->out);
    fit_ui ui = {.o = o, .ds = ds, .texels = (double)desc.width * desc.height};
    btf_fit_dataset_info fi = {.dataset = ds,
                               .output = o->out,
                               .views = views,
                               .n_views = n_views,
                               .model = o->model,
                               .lobes = o->lobes,
                               .diffuse = o->diffuse,
                               .poly_degree = o->poly_degree,
                               .mapping = o->mapping,
                               .lobe_shape = o->lobe_shape,
                               .lm = {.max_iterations = o->max_iter, .ftol = o->ftol},
                               .precision = o->precision,
                               .threads = o->threads,
                               .checkpoint_dir = ckdir,
                               .resume = o->resume,
                               .on_event = on_fit_event,
                               .write_begin = on_write_begin,
                               .write_end = on_write_end,
                               .user = &ui};
    btf_fit_dataset_summary sum;
    r = btf_fit_dataset(&fi, &sum, &err);
    fit_ui_end_progress(&ui);
    int rc = BTF_EXIT_OK;
    if (r != BTF_OK)
        rc = report_failure(cmd, o, r, &err, &sum);
    else if (!o->quiet || o->json)
        print_report(o, &sum, btf_cli_now_s() - t_start);
    if (rc == BTF_EXIT_OK && o->codebook > 0)
        rc = btf_cli_compress_fitted(cmd, o->out, ds, o->codebook, o->threads, o->quiet || o->json);
    free(views);
    btf_dataset_close(ds);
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
