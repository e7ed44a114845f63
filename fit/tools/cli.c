/* Shared helpers of the `btf` subcommands. */
#include "cli.h"
#include "btf/btf_util.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

int btf_cli_usage_error(const char *command, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "btf %s: ", command);
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\nTry 'btf %s --help'.\n", command);
    va_end(ap);
    return BTF_EXIT_USAGE;
}

btf_result btf_cli_fail(btf_error *err, btf_result result, const char *fmt, ...) {
    if (err) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err->message, sizeof err->message, fmt, ap);
        va_end(ap);
        err->result = result;
    }
    return result;
}

int btf_cli_runtime_error(const char *command, btf_result result, const btf_error *err) {
    if (err && err->message[0])
        fprintf(stderr, "btf %s: %s\n", command, err->message);
    else
        fprintf(stderr, "btf %s: %s\n", command, btf_strerror(result));
    return BTF_EXIT_RUNTIME;
}

bool btf_cli_parse_int(const char *command, const char *option, const char *text, int min, int max,
                       int *out) {
    char *end = NULL;
    errno = 0;
    long v = strtol(text, &end, 10);
    if (errno || end == text || *end != '\0' || v < min || v > max) {
        btf_cli_usage_error(command, "%s: expected an integer in [%d, %d], got '%s'", option, min,
                            max, text);
        return false;
    }
    *out = (int)v;
    return true;
}

bool btf_cli_parse_double(const char *command, const char *option, const char *text, double min,
                          double max, double *out) {
    char *end = NULL;
    errno = 0;
    double v = strtod(text, &end);
    if (errno || end == text || *end != '\0' || !isfinite(v) || v < min || v > max) {
        btf_cli_usage_error(command, "%s: expected a number in [%g, %g], got '%s'", option, min,
                            max, text);
        return false;
    }
    *out = v;
    return true;
}

bool btf_cli_option(int argc, char **argv, int *i, const char *name, const char **value,
                    bool *missing) {
    const char *arg = argv[*i];
    size_t n = strlen(name);
    if (strncmp(arg, name, n) != 0)
        return false;
    if (arg[n] == '=') {
        *value = arg + n + 1;
        return true;
    }
    if (arg[n] != '\0')
        return false;
    if (*i + 1 >= argc) {
        *missing = true;
        fprintf(stderr, "btf %s: option %s needs a value\n", argv[0], name);
        return true;
    }
    *i += 1;
    *value = argv[*i];
    return true;
}

int btf_cli_common_flag(const char *arg, const char *usage, bool *quiet, bool *json) {
    if (!strcmp(arg, "--help") || !strcmp(arg, "-h")) {
        fputs(usage, stdout);
        return -1;
    }
    if (quiet && (!strcmp(arg, "--quiet") || !strcmp(arg, "-q"))) {
        *quiet = true;
        return 1;
    }
    if (json && !strcmp(arg, "--json")) {
        *json = true;
        return 1;
    }
    return 0;
}

bool btf_cli_string_option(int argc, char **argv, int *i, const char *name, const char **out,
                           int *rc) {
    const char *v = NULL;
    bool missing = false;
    if (!btf_cli_option(argc, argv, i, name, &v, &missing))
        return false;
    if (missing)
        *rc = BTF_EXIT_USAGE;
    else
        *out = v;
    return true;
}

bool btf_cli_int_option(int argc, char **argv, int *i, const char *name, int min, int max, int *out,
                        int *rc) {
    const char *v = NULL;
    bool missing = false;
    if (!btf_cli_option(argc, argv, i, name, &v, &missing))
        return false;
    if (missing || !btf_cli_parse_int(argv[0], name, v, min, max, out))
        *rc = BTF_EXIT_USAGE;
    return true;
}

int btf_cli_positional(const char *command, const char *arg, const char **slots[], int n) {
    if (arg[0] == '-')
        return btf_cli_usage_error(command, "unknown option '%s'", arg);
    for (int k = 0; k < n; k++) {
        if (!*slots[k]) {
            *slots[k] = arg;
            return BTF_EXIT_OK;
        }
    }
    return btf_cli_usage_error(command, "unexpected argument '%s'", arg);
}

double btf_cli_now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

bool btf_cli_use_color(FILE *stream) {
    const char *nc = getenv("NO_COLOR");
    if (nc && nc[0])
        return false;
    return isatty(fileno(stream));
}

void btf_cli_json_string(FILE *out, const char *s) {
    fputc('"', out);
    for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
        if (*p == '"' || *p == '\\')
            fprintf(out, "\\%c", *p);
        else if (*p == '\n')
            fputs("\\n", out);
        else if (*p == '\t')
            fputs("\\t", out);
        else if (*p < 0x20)
            fprintf(out, "\\u%04x", *p);
        else
            fputc(*p, out);
    }
    fputc('"', out);
}

int btf_cli_default_threads(void) {
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n > 0 ? (int)(n > 64 ? 64 : n) : 1;
}

void btf_cli_progress_begin(btf_cli_progress *p, const char *label, bool quiet) {
    p->enabled = !quiet && isatty(fileno(stderr));
    p->start_s = btf_cli_now_s();
    p->last_draw_s = 0.0;
    p->fraction = 0.0;
    p->label = label;
    p->note[0] = '\0';
}

void btf_cli_progress_note(btf_cli_progress *p, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(p->note, sizeof p->note, fmt, ap);
    va_end(ap);
}

void btf_cli_progress_clear(btf_cli_progress *p) {
    if (!p->enabled || p->last_draw_s == 0.0)
        return;
    fputs("\r\033[K", stderr);
    p->last_draw_s = 0.0;
}

void btf_cli_progress_update(btf_cli_progress *p, double fraction) {
    if (!p->enabled)
        return;
    double now = btf_cli_now_s();
    if (now - p->last_draw_s < 0.1 && fraction < 1.0)
        return;
    p->last_draw_s = now;
    if (!(fraction >= 0.0))
        fraction = 0.0;
    if (fraction > 1.0)
        fraction = 1.0;
    p->fraction = fraction;
    double elapsed = now - p->start_s;
    char eta[32];
    if (fraction >= 1.0)
        snprintf(eta, sizeof eta, "done");
    else if (fraction < 0.05 || elapsed < 1.0)
        snprintf(eta, sizeof eta, "ETA --");
    else
        snprintf(eta, sizeof eta, "ETA %.1fs", elapsed * (1.0 - fraction) / fraction);
    int width = 30, filled = (int)(fraction * width + 0.5);
    char bar[32];
    for (int k = 0; k < width; k++)
        bar[k] = k < filled ? '#' : '.';
    bar[width] = '\0';
    fprintf(stderr, "\r\033[K%s [%s] %5.1f%%%s%s  %.1fs elapsed  %s", p->label, bar,
            100.0 * fraction, p->note[0] ? "  " : "", p->note, elapsed, eta);
    fflush(stderr);
}

void btf_cli_progress_end(btf_cli_progress *p) {
    if (!p->enabled)
        return;
    btf_cli_progress_update(p, 1.0);
    fputc('\n', stderr);
}

/* ---- PNG plots through gnuplot ---- */

btf_result btf_cli_plot_missing(const char *path, btf_error *err) {
    return btf_cli_fail(err, BTF_ERROR_IO,
                        "%s: gnuplot was not found: install it (Debian: apt-get install "
                        "gnuplot-nox) or leave out --plot",
                        path);
}

bool btf_cli_gnuplot_available(void) {
    return system("command -v gnuplot >/dev/null 2>&1") == 0;
}

btf_result btf_cli_plot_begin(btf_cli_plot *p, const char *path, const char *command,
                              btf_error *err) {
    memset(p, 0, sizeof *p);
    p->path = path;
    const char *tmpdir = getenv("TMPDIR");
    const char *dir = tmpdir && *tmpdir ? tmpdir : "/tmp";
    snprintf(p->data, sizeof p->data, "%s/btf-%s-XXXXXX", dir, command);
    int fd = mkstemp(p->data);
    if (fd < 0)
        return btf_cli_fail(err, BTF_ERROR_IO, "%s: cannot create a temporary data file in %s: %s",
                            path, dir, strerror(errno));
    p->out = fdopen(fd, "w");
    if (!p->out) {
        close(fd);
        unlink(p->data);
        return btf_cli_fail(err, BTF_ERROR_IO, "%s: cannot create a temporary data file", path);
    }
    return BTF_OK;
}

void btf_cli_plot_abort(btf_cli_plot *p) {
    if (p->out)
        fclose(p->out);
    p->out = NULL;
    if (p->data[0])
        unlink(p->data);
    p->data[0] = '\0';
}

btf_result btf_cli_plot_finish(btf_cli_plot *p, const char *terminal, btf_error *err,
                               const char *script, ...) {
    const char *path = p->path;
    int closed = fclose(p->out);
    p->out = NULL;
    if (closed != 0) {
        btf_cli_plot_abort(p);
        return btf_cli_fail(err, BTF_ERROR_IO, "%s: cannot write the plot data", path);
    }
    char tmp[4200];
    btf_result r = btf_temp_file_create(path, tmp, sizeof tmp, err);
    if (r != BTF_OK) {
        btf_cli_plot_abort(p);
        return r;
    }
    /* gnuplot's messages go to stderr: stdout may carry --json */
    FILE *g = popen("gnuplot 1>&2", "w");
    if (!g) {
        btf_cli_plot_abort(p);
        btf_temp_file_discard(tmp);
        return btf_cli_fail(err, BTF_ERROR_IO, "%s: cannot run gnuplot", path);
    }
    fprintf(g, "set terminal %s\nset output '%s'\ndata = '%s'\n", terminal, tmp, p->data);
    va_list ap;
    va_start(ap, script);
    vfprintf(g, script, ap);
    va_end(ap);
    int status = pclose(g);
    btf_cli_plot_abort(p);
    if (status != 0) {
        btf_temp_file_discard(tmp);
        if (WIFEXITED(status) && WEXITSTATUS(status) == 127)
            return btf_cli_plot_missing(path, err);
        return btf_cli_fail(err, BTF_ERROR_IO, "%s: gnuplot failed (exit status %d)", path,
                            WEXITSTATUS(status));
    }
    return btf_temp_file_commit(tmp, path, err);
}
