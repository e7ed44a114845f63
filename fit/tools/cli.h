/* Shared conventions of the `btf` subcommands: exit codes, option parsing,
 * error output and progress bars. */
#ifndef BTF_CLI_H
#define BTF_CLI_H

#include "btf/btf_common.h"

#include <stdbool.h>
#include <stdio.h>

enum { BTF_EXIT_OK = 0, BTF_EXIT_RUNTIME = 1, BTF_EXIT_USAGE = 2 };

/* A subcommand: argv[0] is the subcommand's name. Returns a BTF_EXIT_* code. */
typedef int (*btf_cli_command_fn)(int argc, char **argv);

/* Prints "btf NAME: message" on stderr and returns BTF_EXIT_USAGE. */
int btf_cli_usage_error(const char *command, const char *fmt, ...)
    __attribute__((format(printf, 2, 3)));
/* Prints "btf NAME: <err->message>" (or the result's string) on stderr and
 * returns BTF_EXIT_RUNTIME. */
int btf_cli_runtime_error(const char *command, btf_result result, const btf_error *err);

/* Writes a formatted message into `err` (if not NULL) and returns `result`:
 * how a subcommand's own steps fail, as libbtf_fit's calls do. */
btf_result btf_cli_fail(btf_error *err, btf_result result, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* Option value parsing; on failure print a usage error naming the option. */
bool btf_cli_parse_int(const char *command, const char *option, const char *text, int min, int max,
                       int *out);
bool btf_cli_parse_double(const char *command, const char *option, const char *text, double min,
                          double max, double *out);

/* true when `arg` is "--name" (value in the next argv) or "--name=value";
 * advances *i and sets *value. Prints a usage error and sets *missing when
 * the value is absent. */
bool btf_cli_option(int argc, char **argv, int *i, const char *name, const char **value,
                    bool *missing);

/* The flags most subcommands share: --help/-h prints `usage` on stdout and
 * returns -1; --quiet/-q and --json set *quiet / *json and return 1 (not
 * matched where that pointer is NULL); anything else returns 0. */
int btf_cli_common_flag(const char *arg, const char *usage, bool *quiet, bool *json);
/* btf_cli_option for an option with a string value: on a match stores it in
 * *out, or sets *rc to BTF_EXIT_USAGE when the value is missing. */
bool btf_cli_string_option(int argc, char **argv, int *i, const char *name, const char **out,
                           int *rc);
/* The same for an integer in [min, max] (btf_cli_parse_int's error when not). */
bool btf_cli_int_option(int argc, char **argv, int *i, const char *name, int min, int max, int *out,
                        int *rc);
/* `arg` is neither a flag nor a known option: an unknown option ('-...') is a
 * usage error; otherwise it fills the first of slots[0..n-1] still NULL, and
 * is a usage error when all are taken. Returns BTF_EXIT_OK or BTF_EXIT_USAGE. */
int btf_cli_positional(const char *command, const char *arg, const char **slots[], int n);

/* Progress on stderr, only when stderr is a terminal and not quiet: one
 * line for the whole run, redrawn in place ("LABEL [####....]  42.0%  NOTE
 * 3.1s elapsed  ETA 4.2s"). The ETA is withheld ("ETA --") until 5% of the
 * run and one second have passed: before that the rate is mostly start-up. */
typedef struct btf_cli_progress {
    bool enabled;
    double start_s;
    double last_draw_s;
    double fraction;
    const char *label;
    char note[96]; /* shown after the percentage, e.g. "view 12, 5/81 done" */
} btf_cli_progress;
void btf_cli_progress_begin(btf_cli_progress *p, const char *label, bool quiet);
void btf_cli_progress_update(btf_cli_progress *p, double fraction);
/* Sets the note; drawn with the next update. */
void btf_cli_progress_note(btf_cli_progress *p, const char *fmt, ...)
    __attribute__((format(printf, 2, 3)));
/* Clears the line so that a log line can be printed; the next update redraws it. */
void btf_cli_progress_clear(btf_cli_progress *p);
void btf_cli_progress_end(btf_cli_progress *p);

double btf_cli_now_s(void);
/* The default of --threads: one per online CPU, at most 64. */
int btf_cli_default_threads(void);
/* NO_COLOR honoured, and colour only on a terminal. */
bool btf_cli_use_color(FILE *stream);
/* Writes `s` as a JSON string literal (quoted, escaped). */
void btf_cli_json_string(FILE *out, const char *s);

/* Parses a view list such as "0-9,12" into n_views flags (1 = selected). */
bool btf_cli_parse_views(const char *command, const char *text, int n_views, unsigned char *flags);

/* PNG plots drawn by gnuplot (`btf bench --plot`, `btf eval --plot`): the
 * caller writes its data blocks into `out` (a private file in $TMPDIR), then
 * btf_cli_plot_finish runs gnuplot with the terminal, the output (a
 * temporary beside `path`, renamed over it once gnuplot succeeded: no
 * half-written plot) and the string variable `data` (the data file) set
 * before `script`, a printf format. A missing gnuplot is an error naming
 * it. The data file is removed in every case; btf_cli_plot_abort removes
 * it when the caller gives up before finishing. */
typedef struct btf_cli_plot {
    const char *path;
    char data[4096];
    FILE *out;
} btf_cli_plot;
btf_result btf_cli_plot_begin(btf_cli_plot *p, const char *path, const char *command,
                              btf_error *err);
btf_result btf_cli_plot_finish(btf_cli_plot *p, const char *terminal, btf_error *err,
                               const char *script, ...) __attribute__((format(printf, 4, 5)));
void btf_cli_plot_abort(btf_cli_plot *p);
/* Whether `gnuplot` is on PATH (checked before a long run that will plot). */
bool btf_cli_gnuplot_available(void);
/* The error of a missing gnuplot for the plot `path`: BTF_ERROR_IO. */
btf_result btf_cli_plot_missing(const char *path, btf_error *err);

/* Subcommands, one file each (cmd_NAME.c). */
int btf_cmd_fit(int argc, char **argv);
int btf_cmd_eval(int argc, char **argv);
int btf_cmd_info(int argc, char **argv);
/* `btf info` on a material file (.exr): fit/tools/info_material.c. */
int btf_info_material(const char *path, bool json);

int btf_cmd_synth(int argc, char **argv);
int btf_cmd_bench(int argc, char **argv);
int btf_cmd_merge(int argc, char **argv);

#endif /* BTF_CLI_H */
