/* End-to-end tests of `btf fit` against interruption and full disks: a real
 * fit is interrupted part way (SIGINT, SIGTERM, SIGKILL) after its first
 * per-view checkpoint, then rerun; the rerun must resume from the
 * checkpoints and write a file byte-identical to an uninterrupted run's, and
 * no interruption may leave a partial material or a temporary file. */
#include "btf/btf_material.h"
#include "test_util.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

/* 16 of the 81 views keep each run near a second while still leaving many
 * views to do when the first checkpoint appears. */
#define VIEWS   "0-15"
#define N_VIEWS 16

static char *root;    /* this test's folder */
static char *dataset; /* btf synth --material stone --size 16 */
static char *ref;     /* uninterrupted fit of VIEWS */

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* Starts `btf fit DATASET -o out --views VIEWS --threads 1 [extra]` (extra:
 * arguments separated by spaces) with stdout and stderr in files beside
 * `out`. fsize_limit > 0 caps the size of any file it writes (RLIMIT_FSIZE),
 * which makes writes fail as on a full disk. */
static pid_t start_fit(const char *out, const char *extra, long fsize_limit) {
    char log_out[4200], log_err[4200];
    snprintf(log_out, sizeof log_out, "%s.stdout", out);
    snprintf(log_err, sizeof log_err, "%s.stderr", out);
    fflush(NULL);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        int fo = open(log_out, O_WRONLY | O_CREAT | O_TRUNC, 0644);
        int fe = open(log_err, O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (fo < 0 || fe < 0)
            _exit(126);
        dup2(fo, STDOUT_FILENO);
        dup2(fe, STDERR_FILENO);
        if (fsize_limit > 0) {
            struct rlimit rl = {.rlim_cur = (rlim_t)fsize_limit, .rlim_max = (rlim_t)fsize_limit};
            signal(SIGXFSZ, SIG_IGN); /* a failed write, not a killed process */
            setrlimit(RLIMIT_FSIZE, &rl);
        }
        const char *argv[16] = {btf_test_cli(), "fit", dataset,     "-o", out,
                                "--views",      VIEWS, "--threads", "1"};
        int argc = 9;
        char words[1024]; /* extra holds arguments separated by spaces */
        snprintf(words, sizeof words, "%s", extra ? extra : "");
        for (char *w = strtok(words, " "); w && argc < 15; w = strtok(NULL, " "))
            argv[argc++] = w;
        argv[argc] = NULL;
        execv(argv[0], (char *const *)argv);
        _exit(127);
    }
    return pid;
}

static int wait_status(pid_t pid) {
    int st;
    while (waitpid(pid, &st, 0) < 0)
        assert_int_equal(errno, EINTR);
    return st;
}

/* Runs a fit to the end; returns its exit code. */
static int run_fit(const char *out, const char *extra, long fsize_limit) {
    int st = wait_status(start_fit(out, extra, fsize_limit));
    assert_true(WIFEXITED(st));
    return WEXITSTATUS(st);
}

/* Finished checkpoints (view*.exr, not temporaries) in out.ckpt/. */
static int count_checkpoints(const char *out) {
    char dir[4200];
    snprintf(dir, sizeof dir, "%s.ckpt", out);
    DIR *d = opendir(dir);
    if (!d)
        return 0;
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d)) != NULL)
        if (!strncmp(e->d_name, "view", 4) && !strstr(e->d_name, ".tmp.") &&
            strstr(e->d_name, ".exr"))
            n++;
    closedir(d);
    return n;
}

/* Temporary files ("*.tmp.*") in a folder. */
static int count_temps(const char *dir) {
    DIR *d = opendir(dir);
    if (!d)
        return 0;
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d)) != NULL)
        if (strstr(e->d_name, ".tmp."))
            n++;
    closedir(d);
    return n;
}

static bool exists(const char *path) {
    struct stat st;
    return stat(path, &st) == 0;
}

static char *read_text(const char *out, const char *which) {
    char path[4200];
    int len = snprintf(path, sizeof path, "%s.%s", out, which);
    assert_true(len > 0 && (size_t)len < sizeof path);
    char *t = btf_test_read_file(path, NULL);
    assert_non_null(t);
    return t;
}

static bool same_file(const char *a, const char *b) {
    size_t na, nb;
    unsigned char *da = btf_test_read_file(a, &na), *db = btf_test_read_file(b, &nb);
    bool same = da && db && na == nb && memcmp(da, db, na) == 0;
    free(da);
    free(db);
    return same;
}

/* Starts a fit, waits for `checkpoints` finished checkpoints, sends `sig`. */
static int interrupt_after_checkpoints(const char *out, const char *extra, int checkpoints,
                                       int sig) {
    pid_t pid = start_fit(out, extra, 0);
    double t0 = now_s();
    while (count_checkpoints(out) < checkpoints) {
        int st;
        /* A fit that ends before it could be interrupted proves nothing. */
        assert_int_equal(waitpid(pid, &st, WNOHANG), 0);
        assert_true(now_s() - t0 < 60.0);
        nanosleep(&(struct timespec){.tv_nsec = 1000000}, NULL);
    }
    assert_int_equal(kill(pid, sig), 0);
    return wait_status(pid);
}

/* Reads "wrote OUT: laf-poly, N view(s) fitted, M resumed from checkpoints". */
static void read_report(const char *out, int *fitted, int *resumed) {
    char *report = read_text(out, "stdout");
    const char *p = strstr(report, "laf-poly, ");
    assert_non_null(p);
    char word[8];
    assert_int_equal(sscanf(p, "laf-poly, %d %7s fitted, %d resumed", fitted, word, resumed), 3);
    assert_string_equal(word, *fitted == 1 ? "view" : "views");
    free(report);
    print_message("%s: %d views fitted, %d resumed\n", out, *fitted, *resumed);
}

/* The report's "fit error ..." line. */
static char *error_line(const char *out) {
    char *report = read_text(out, "stdout");
    char *p = strstr(report, "fit error");
    assert_non_null(p);
    char *line = strndup(p, strcspn(p, "\n"));
    free(report);
    return line;
}

/* The rerun resumes and ends where an uninterrupted run does. */
static void rerun_and_check(const char *out, int min_resumed) {
    assert_int_equal(run_fit(out, NULL, 0), 0);
    int fitted, resumed;
    read_report(out, &fitted, &resumed);
    assert_true(resumed >= min_resumed);
    assert_int_equal(fitted + resumed, N_VIEWS);
    assert_true(same_file(out, ref));
    /* the error of the whole material, as the uninterrupted run reported it */
    char *line = error_line(out), *ref_line = error_line(ref);
    print_message("%s\n", line);
    assert_string_equal(line, ref_line);
    free(line);
    free(ref_line);
    char ck[4200];
    snprintf(ck, sizeof ck, "%s.ckpt", out);
    assert_false(exists(ck)); /* checkpoints go once the material is written */
    assert_int_equal(count_temps(root), 0);
}

static void check_interrupted(const char *out) {
    /* Never a partial material: the file does not exist yet. */
    assert_false(exists(out));
    assert_true(count_checkpoints(out) >= 1);
    assert_true(count_checkpoints(out) < N_VIEWS);
}

static void interrupt_and_resume(const char *name, const char *extra, int sig) {
    char *out = btf_test_path(root, name);
    int st = interrupt_after_checkpoints(out, extra, 1, sig);
    /* The handler exits with 128 + signal, having left no temporary file. */
    assert_true(WIFEXITED(st));
    assert_int_equal(WEXITSTATUS(st), 128 + sig);
    char *err = read_text(out, "stderr");
    assert_non_null(strstr(err, "interrupted"));
    free(err);
    check_interrupted(out);
    char ck[4200];
    snprintf(ck, sizeof ck, "%s.ckpt", out);
    assert_int_equal(count_temps(root), 0);
    assert_int_equal(count_temps(ck), 0);
    rerun_and_check(out, 1);
    free(out);
}

static void test_sigint_resumes_identical(void **state) {
    (void)state;
    interrupt_and_resume("sigint.exr", NULL, SIGINT);
}

/* With 2 threads a checkpoint is being written on its own thread while the
 * next view is fitted: the signal waits for that write, never cuts it. */
static void test_sigint_with_background_writes(void **state) {
    (void)state;
    interrupt_and_resume("sigint2.exr", "--threads=2", SIGINT);
}

static void test_sigterm_resumes_identical(void **state) {
    (void)state;
    interrupt_and_resume("sigterm.exr", NULL, SIGTERM);
}

/* A pid that is certainly not running: a child that has exited and been reaped. */
static long dead_pid(void) {
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0)
        _exit(0);
    wait_status(pid);
    return (long)pid;
}

static void test_sigkill_leaves_no_partial_file(void **state) {
    (void)state;
    char *out = btf_test_path(root, "sigkill.exr");
    int st = interrupt_after_checkpoints(out, NULL, 3, SIGKILL);
    assert_true(WIFSIGNALED(st));
    check_interrupted(out);

    /* What a SIGKILL in the middle of writes would leave: temporaries of a
     * dead process beside the material and in the checkpoint folder, and a
     * truncated checkpoint (as from a file system that lost its tail). The
     * rerun removes the temporaries, refits the damaged view, and keeps a
     * temporary that belongs to a live process (this one). */
    char ck[4200], p[4400];
    snprintf(ck, sizeof ck, "%s.ckpt", out);
    long dead = dead_pid();
    snprintf(p, sizeof p, "%s.tmp.%ld.1f", out, dead);
    assert_int_equal(btf_test_write_file(p, "partial", 7), 0);
    snprintf(p, sizeof p, "%s/view015.exr.tmp.%ld.2e", ck, dead);
    assert_int_equal(btf_test_write_file(p, "partial", 7), 0);
    char live[4400];
    snprintf(live, sizeof live, "%s.tmp.%ld.3d", out, (long)getpid());
    assert_int_equal(btf_test_write_file(live, "in use", 6), 0);
    snprintf(p, sizeof p, "%s/view000.exr", ck);
    size_t n;
    unsigned char *bytes = btf_test_read_file(p, &n);
    assert_non_null(bytes);
    assert_true(n > 100);
    assert_int_equal(btf_test_write_file(p, bytes, n / 2), 0);
    free(bytes);
    int before = count_checkpoints(out);

    assert_int_equal(run_fit(out, NULL, 0), 0);
    assert_true(exists(live));
    assert_int_equal(unlink(live), 0);
    int fitted, resumed;
    read_report(out, &fitted, &resumed);
    /* Every intact checkpoint was used, the truncated one was not. */
    assert_int_equal(resumed, before - 1);
    assert_int_equal(fitted + resumed, N_VIEWS);
    char *err = read_text(out, "stderr");
    assert_non_null(strstr(err, "left by an interrupted run"));
    free(err);
    assert_true(same_file(out, ref));
    assert_int_equal(count_temps(root), 0);
    free(out);
}

static void test_unwritable_output_fails_before_fitting(void **state) {
    (void)state;
    char *out = btf_test_path(root, "no-such-folder/material.exr");
    char logbase[4200];
    snprintf(logbase, sizeof logbase, "%s/unwritable", root);
    double t0 = now_s();
    /* The logs cannot go beside an output in a missing folder: run through a shell. */
    int rc = btf_test_system("'%s' fit '%s' -o '%s' --threads 1 -q > '%s.stdout' 2> '%s.stderr'",
                             btf_test_cli(), dataset, out, logbase, logbase);
    double dt = now_s() - t0;
    assert_int_equal(rc, 1);
    char *err = read_text(logbase, "stderr");
    print_message("%s (after %.2fs)", err, dt);
    assert_non_null(strstr(err, out)); /* names the path */
    /* Before any view was loaded: no "view N" progress or error. Looked for
     * after the path, which may itself contain "view" (a checkout named so). */
    const char *after_path = strstr(err, out) + strlen(out);
    assert_null(strstr(after_path, "view "));
    assert_null(strstr(after_path, "views"));
    free(err);
    free(out);
}

/* A folder too small for the output is refused before fitting. Needs a
 * small file system: a 256 KiB tmpfs where mounting is allowed (root in a
 * container or CI), skipped elsewhere. */
static void test_free_space_checked_at_start(void **state) {
    (void)state;
    char *small = btf_test_path(root, "small-fs");
    assert_int_equal(btf_test_system("mkdir -p '%s'", small), 0);
    if (btf_test_system("mount -t tmpfs -o size=256k tmpfs '%s' 2>/dev/null", small) != 0) {
        print_message("cannot mount a small tmpfs here: free-space check not tested\n");
        free(small);
        skip();
    }
    char *out = btf_test_path(small, "material.exr");
    char logbase[4200];
    snprintf(logbase, sizeof logbase, "%s/small-fs", root);
    int rc = btf_test_system("'%s' fit '%s' -o '%s' --views %s --threads 1 -q > '%s.stdout' "
                             "2> '%s.stderr'",
                             btf_test_cli(), dataset, out, VIEWS, logbase, logbase);
    char ck[4200];
    snprintf(ck, sizeof ck, "%s.ckpt", out);
    bool ckdir = exists(ck);
    bool material = exists(out);
    btf_test_system("umount '%s'", small);
    char *err = read_text(logbase, "stderr");
    print_message("%s", err);
    assert_int_equal(rc, 1);
    assert_non_null(strstr(err, out));
    assert_non_null(strstr(err, "MiB free"));
    free(err);
    assert_false(ckdir); /* nothing was created */
    assert_false(material);
    free(out);
    free(small);
}

static void test_disk_full_at_the_end(void **state) {
    (void)state;
    char *out = btf_test_path(root, "full.exr");
    /* Below the 16-view material, above one view's checkpoint. */
    size_t ref_size;
    void *ref_bytes = btf_test_read_file(ref, &ref_size);
    assert_non_null(ref_bytes);
    free(ref_bytes);
    long limit = (long)(ref_size / 3);
    assert_int_equal(run_fit(out, NULL, limit), 1);
    char *err = read_text(out, "stderr");
    print_message("%s", err);
    assert_non_null(strstr(err, out));
    assert_non_null(strstr(err, "was not written"));
    assert_non_null(strstr(err, "rerun the same command"));
    free(err);
    assert_false(exists(out));
    assert_int_equal(count_checkpoints(out), N_VIEWS);
    assert_int_equal(count_temps(root), 0);
    /* With space again, the rerun only writes. */
    rerun_and_check(out, N_VIEWS);
    free(out);
}

/* A checkpoint that cannot be written (every file capped below one view's
 * checkpoint) stops the run with the view named, both when it is written in
 * turn (--threads 1) and on its own thread beside the next view's fit
 * (--threads 2); nothing half-written stays. */
static void test_disk_full_at_a_checkpoint(void **state) {
    (void)state;
    static const char *const modes[2] = {NULL, "--threads=2"};
    for (int k = 0; k < 2; k++) {
        char *out = btf_test_path(root, k ? "ckfull2.exr" : "ckfull1.exr");
        assert_int_equal(run_fit(out, modes[k], 1024), 1);
        char *err = read_text(out, "stderr");
        print_message("%s", err);
        assert_non_null(strstr(err, "view 0 was fitted but its checkpoint could not be written"));
        /* a failed write: the one case that may blame the disk */
        assert_non_null(strstr(err, "(disk full?)"));
        assert_non_null(strstr(err, "the 0 views before it are kept"));
        free(err);
        assert_false(exists(out));
        assert_int_equal(count_checkpoints(out), 0);
        assert_int_equal(count_temps(root), 0);
        char ck[4200];
        snprintf(ck, sizeof ck, "%s.ckpt", out);
        assert_int_equal(count_temps(ck), 0);
        /* With space again, the rerun fits everything. */
        rerun_and_check(out, 0);
        free(out);
    }
}

/* --lobe-shape: the default is shared, per-channel is recorded as asked, a
 * bad value is a usage error naming the option and the choices. */
static void test_lobe_shape_option(void **state) {
    (void)state;
    btf_material m;
    btf_material_read_info ri = {.path = ref, .views = (const int[]){0}, .n_views = 0};
    assert_int_equal(btf_material_read(&ri, &m, NULL), BTF_OK);
    assert_int_equal(m.lobe_shape, BTF_LOBE_SHAPE_SHARED);
    assert_int_equal(m.mapping, BTF_MAPPING_MEAN);
    /* the default's diffuse term is stored as format version 4 */
    assert_int_equal(m.format_version, BTF_MATERIAL_FORMAT_VERSION_DIFFUSE);
    assert_non_null(strstr(m.settings, "lobe_shape=shared"));
    btf_material_free(&m);
    char *out = btf_test_path(root, "per_channel.exr");
    assert_int_equal(run_fit(out, "--lobe-shape=per-channel", 0), 0);
    ri.path = out;
    assert_int_equal(btf_material_read(&ri, &m, NULL), BTF_OK);
    assert_int_equal(m.lobe_shape, BTF_LOBE_SHAPE_PER_CHANNEL);
    assert_non_null(strstr(m.settings, "lobe_shape=per-channel"));
    btf_material_free(&m);
    char *bad = btf_test_path(root, "bad_shape.exr");
    assert_int_equal(run_fit(bad, "--lobe-shape=round", 0), 2);
    char *err = read_text(bad, "stderr");
    assert_non_null(strstr(err, "--lobe-shape"));
    assert_non_null(strstr(err, "'round'"));
    assert_non_null(strstr(err, "shared, per-channel"));
    assert_false(exists(bad));
    free(err);
    free(bad);
    free(out);
}

/* The channel names of the first part of an OpenEXR file (its "channels"
 * attribute, entries of name + 16 bytes up to an empty name), joined by ' ';
 * the count. */
static int first_part_channels(const char *path, char *names, size_t cap) {
    size_t n;
    unsigned char *d = btf_test_read_file(path, &n);
    assert_non_null(d);
    static const char key[] = "channels\0chlist\0";
    size_t at = SIZE_MAX;
    for (size_t i = 0; i + sizeof key - 1 <= n && at == SIZE_MAX; i++)
        if (!memcmp(d + i, key, sizeof key - 1))
            at = i + sizeof key - 1 + 4; /* past the attribute's size */
    assert_true(at < n);
    int count = 0;
    names[0] = '\0';
    while (at < n && d[at]) {
        const char *name = (const char *)d + at;
        const size_t len = strnlen(name, n - at);
        assert_true(at + len + 17 <= n);
        snprintf(names + strlen(names), cap - strlen(names), "%s%s", count ? " " : "", name);
        at += len + 1 + 16;
        count++;
    }
    free(d);
    return count;
}

/* --diffuse writes format version 4: the lobe's 7 values and the term's
 * three albedos a texel (10 channels, not the 14 of two lobes), the exponent
 * in the material's diffuse field and in its settings. */
static void test_diffuse_format_version_4(void **state) {
    (void)state;
    char *out = btf_test_path(root, "diffuse.exr");
    assert_int_equal(run_fit(out, "--diffuse", 0), 0);
    btf_material m;
    btf_material_read_info ri = {.path = out};
    assert_int_equal(btf_material_read(&ri, &m, NULL), BTF_OK);
    assert_int_equal(m.format_version, BTF_MATERIAL_FORMAT_VERSION_DIFFUSE);
    assert_true(m.diffuse == 2.0);
    assert_int_equal(m.lobes, 2);
    assert_int_equal(m.lobe_shape, BTF_LOBE_SHAPE_SHARED);
    assert_non_null(strstr(m.settings, "diffuse=2"));
    const size_t np = (size_t)m.n_params, texels = (size_t)m.width * (size_t)m.height;
    int present = 0;
    for (int v = 0; v < m.n_views; v++)
        for (size_t i = 0; m.params[v] && i < texels * 3; i++) {
            present += i == 0;
            const float *q = m.params[v] + i * np + 5;
            assert_true(q[0] >= 0.0f && q[1] == 0.0f && q[2] == 0.0f && q[3] == 1.0f &&
                        q[4] == 2.0f);
        }
    assert_true(present > 0);
    btf_material_free(&m);
    char names[512];
    assert_int_equal(first_part_channels(out, names, sizeof names), 10);
    assert_string_equal(names, "diffuse.B diffuse.G diffuse.R lobe0.dx lobe0.dy lobe0.dz lobe0.n "
                               "lobe0.rho.B lobe0.rho.G lobe0.rho.R");
    free(out);
}

/* The diffuse term (issue 13) is the default where it applies, one shared
 * lobe of laf or laf-poly; --no-diffuse leaves the lobe alone; other lobe
 * counts, per-channel lobes and the linear models go without it unless it
 * is asked for, and then the command is refused naming the option. */
static void test_diffuse_option(void **state) {
    (void)state;
    btf_material m;
    btf_material_read_info ri = {.path = ref, .views = (const int[]){0}, .n_views = 0};
    assert_int_equal(btf_material_read(&ri, &m, NULL), BTF_OK);
    assert_int_equal(m.lobes, 2); /* the lobe and the term */
    assert_non_null(strstr(m.settings, " diffuse=2"));
    btf_material_free(&m);
    static const struct {
        const char *args;
        int lobes;           /* of the material written */
        const char *diffuse; /* in its settings; NULL: none */
    } ok[] = {
        {"--no-diffuse", 1, NULL},
        {"--lobes 2", 2, NULL},
        {"--lobe-shape per-channel", 1, NULL},
        {"--diffuse-exponent 1.5", 2, " diffuse=1.5"},
        {"--diffuse --model laf", 2, " diffuse=2"},
    };
    char *out = btf_test_path(root, "diffuse.exr");
    for (size_t i = 0; i < sizeof ok / sizeof ok[0]; i++) {
        assert_int_equal(run_fit(out, ok[i].args, 0), 0);
        ri.path = out;
        assert_int_equal(btf_material_read(&ri, &m, NULL), BTF_OK);
        assert_int_equal(m.lobes, ok[i].lobes);
        assert_int_equal(m.diffuse > 0.0, ok[i].diffuse != NULL);
        assert_int_equal(m.format_version, ok[i].diffuse
                                               ? BTF_MATERIAL_FORMAT_VERSION_DIFFUSE
                                               : BTF_MATERIAL_FORMAT_VERSION_UNCOMPRESSED);
        if (ok[i].diffuse)
            assert_non_null(strstr(m.settings, ok[i].diffuse));
        else
            assert_null(strstr(m.settings, "diffuse="));
        btf_material_free(&m);
    }
    static const struct {
        const char *args, *message;
    } refused[] = {
        {"--diffuse --lobes 2", "--diffuse: goes with one lobe, not --lobes 2"},
        {"--diffuse --lobe-shape per-channel", "--diffuse: needs --lobe-shape shared"},
        {"--diffuse --model ptm", "--diffuse: a Lafortune option"},
        {"--no-diffuse --diffuse-exponent 3", "--no-diffuse and --diffuse-exponent contradict"},
    };
    char *bad = btf_test_path(root, "bad_diffuse.exr");
    for (size_t i = 0; i < sizeof refused / sizeof refused[0]; i++) {
        assert_int_equal(run_fit(bad, refused[i].args, 0), 2);
        char *err = read_text(bad, "stderr");
        if (!strstr(err, refused[i].message))
            fail_msg("btf fit %s: expected '%s' in: %s", refused[i].args, refused[i].message, err);
        assert_false(exists(bad));
        free(err);
    }
    free(bad);
    free(out);
}

static int setup(void **state) {
    (void)state;
    root = btf_test_dir("cli_fit");
    dataset = btf_test_path(root, "stone16");
    if (btf_test_system("'%s' synth --material stone --size 16 --out '%s' --quiet", btf_test_cli(),
                        dataset) != 0)
        return -1;
    ref = btf_test_path(root, "reference.exr");
    return run_fit(ref, NULL, 0) == 0 ? 0 : -1;
}

static int teardown(void **state) {
    (void)state;
    free(root);
    free(dataset);
    free(ref);
    return 0;
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sigint_resumes_identical),
        cmocka_unit_test(test_sigint_with_background_writes),
        cmocka_unit_test(test_sigterm_resumes_identical),
        cmocka_unit_test(test_sigkill_leaves_no_partial_file),
        cmocka_unit_test(test_unwritable_output_fails_before_fitting),
        cmocka_unit_test(test_free_space_checked_at_start),
        cmocka_unit_test(test_disk_full_at_the_end),
        cmocka_unit_test(test_disk_full_at_a_checkpoint),
        cmocka_unit_test(test_lobe_shape_option),
        cmocka_unit_test(test_diffuse_option),
        cmocka_unit_test(test_diffuse_format_version_4),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
