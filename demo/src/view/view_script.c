/* btf-view --script: the steps of an unattended run (format in btf-view
 * --help and docs/viewer.md: "FRAME COMMAND ARGS" a line). */
#include "view.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct command {
    const char *name;
    view_step_kind kind;
    int numbers;  /* numbers that must follow */
    int optional; /* numbers that may follow after them */
    int word;     /* 1: one word follows (a name); 2: a name then on|off */
} command;

static const command commands[] = {
    {"camera", VIEW_STEP_CAMERA, 2, 1, 0},   {"orbit", VIEW_STEP_ORBIT, 2, 0, 0},
    {"pan", VIEW_STEP_PAN, 2, 0, 0},         {"zoom", VIEW_STEP_ZOOM, 1, 0, 0},
    {"light", VIEW_STEP_LIGHT, 2, 0, 0},     {"drag-light", VIEW_STEP_DRAG, 2, 0, 0},
    {"point", VIEW_STEP_POINT, 0, 1, 1},     {"mode", VIEW_STEP_MODE, 0, 0, 1},
    {"variant", VIEW_STEP_VARIANT, 0, 0, 2}, {"format", VIEW_STEP_FORMAT, 0, 0, 1},
    {"filter", VIEW_STEP_FILTER, 0, 0, 1},   {"panel", VIEW_STEP_PANEL, 0, 0, 1},
    {"resize", VIEW_STEP_RESIZE, 2, 0, 0},   {"minimise", VIEW_STEP_MINIMISE, 0, 0, 0},
    {"restore", VIEW_STEP_RESTORE, 0, 0, 0}, {"screenshot", VIEW_STEP_SCREENSHOT, 0, 0, 1},
    {"close", VIEW_STEP_CLOSE, 0, 0, 0},
};

static int bad(const char *path, int line, const char *what, const char *arg) {
    fprintf(stderr, "btf-view: %s:%d: %s%s%s%s\n", path, line, what, arg ? " '" : "",
            arg ? arg : "", arg ? "'" : "");
    return 1;
}

static int number(const char *s, float *out) {
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (errno || end == s || *end || !isfinite(v) || fabs(v) > 1e6)
        return 0;
    *out = (float)v;
    return 1;
}

/* The word after a name-taking command: checked here, so a typo fails at
 * load, not in the middle of a run. */
static int check_word(const view_step *st, const char *w) {
    static const char *const modes[] = {"proposed", "lafortune", "raw", NULL};
    static const char *const variants[] = {"nearest-view", "nearest-light", "exact", NULL};
    static const char *const formats[] = {"float32", "float16", "unorm8", NULL};
    static const char *const filters[] = {"trilinear", "nearest", NULL};
    static const char *const onoff[] = {"off", "on", NULL};
    const char *const *list = NULL;
    switch (st->kind) {
    case VIEW_STEP_MODE:
        list = modes;
        break;
    case VIEW_STEP_VARIANT:
        list = variants;
        break;
    case VIEW_STEP_FORMAT:
        list = formats;
        break;
    case VIEW_STEP_FILTER:
        list = filters;
        break;
    case VIEW_STEP_PANEL:
    case VIEW_STEP_POINT:
        list = onoff;
        break;
    default: { /* screenshot: a PNG file name */
        size_t n = strlen(w);
        return n > 4 && (!strcmp(w + n - 4, ".png") || !strcmp(w + n - 4, ".PNG"));
    }
    }
    for (int i = 0; list[i]; ++i)
        if (!strcmp(w, list[i]))
            return 1;
    return 0;
}

/* One line into st: 0, 1 on a bad line (printed), -1 for a blank line. */
static int parse_line(const char *path, int line, char *text, view_step *st) {
    char *hash = strchr(text, '#');
    if (hash)
        *hash = '\0';
    char *tok[8];
    int n = 0;
    for (char *t = strtok(text, " \t\r\n"); t; t = strtok(NULL, " \t\r\n"))
        if (n < 8)
            tok[n++] = t;
        else
            return bad(path, line, "too many words", NULL);
    if (n == 0)
        return -1;
    memset(st, 0, sizeof *st);
    st->line = line;
    char *end;
    errno = 0;
    long f = strtol(tok[0], &end, 10);
    if (errno || end == tok[0] || *end || f < 0 || f > 10000000)
        return bad(path, line, "expected a frame number first, got", tok[0]);
    st->frame = (int)f;
    if (n < 2)
        return bad(path, line, "a frame number without a command", NULL);
    const command *c = NULL;
    for (size_t k = 0; k < sizeof commands / sizeof commands[0]; ++k)
        if (!strcmp(tok[1], commands[k].name))
            c = &commands[k];
    if (!c)
        return bad(path, line, "unknown command", tok[1]);
    st->kind = c->kind;
    int i = 2;
    if (c->word) {
        if (i >= n)
            return bad(path, line, "missing the name after", tok[1]);
        if (!check_word(st, tok[i]))
            return bad(path, line,
                       st->kind == VIEW_STEP_SCREENSHOT ? "screenshot writes PNG: name the file "
                                                          "*.png, not"
                                                        : "unknown value",
                       tok[i]);
        snprintf(st->name, sizeof st->name, "%s", tok[i]);
        st->on = !strcmp(tok[i], "on");
        ++i;
        if (c->word == 2) {
            if (i >= n || (strcmp(tok[i], "on") && strcmp(tok[i], "off")))
                return bad(path, line, "expected on or off after", tok[i - 1]);
            st->on = !strcmp(tok[i], "on");
            ++i;
        }
    }
    float *num[3] = {&st->a, &st->b, &st->c};
    int got = 0;
    for (; i < n && got < c->numbers + c->optional; ++i, ++got)
        if (!number(tok[i], num[got]))
            return bad(path, line, "expected a number, got", tok[i]);
    if (got < c->numbers)
        return bad(path, line, "missing numbers after", tok[1]);
    if (i < n)
        return bad(path, line, "unexpected", tok[i]);
    if (c->kind == VIEW_STEP_RESIZE && (st->a < 1 || st->b < 1 || st->a > 8192 || st->b > 8192 ||
                                        st->a != floorf(st->a) || st->b != floorf(st->b)))
        return bad(path, line, "resize takes a width and height in 1..8192", NULL);
    if (c->kind == VIEW_STEP_CAMERA && got == 3 && !(st->c > 0.0f))
        return bad(path, line, "the camera distance must be positive", NULL);
    return 0;
}

int view_script_load(const char *path, view_script *out) {
    memset(out, 0, sizeof *out);
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "btf-view: --script %s: %s\n", path, strerror(errno));
        return 1;
    }
    char text[1024];
    int line = 0, cap = 0, rc = 0, last = 0;
    while (fgets(text, sizeof text, f)) {
        ++line;
        if (!strchr(text, '\n') && !feof(f)) {
            rc = bad(path, line, "line too long", NULL);
            break;
        }
        view_step st;
        int r = parse_line(path, line, text, &st);
        if (r < 0)
            continue;
        if (r > 0) {
            rc = 1;
            break;
        }
        if (st.frame < last) {
            rc = bad(path, line, "frames must not decrease", NULL);
            break;
        }
        last = st.frame;
        if (out->n == cap) {
            int ncap = cap ? 2 * cap : 16;
            view_step *ns = realloc(out->steps, (size_t)ncap * sizeof *ns);
            if (!ns) {
                rc = bad(path, line, "out of memory", NULL);
                break;
            }
            out->steps = ns;
            cap = ncap;
        }
        out->steps[out->n++] = st;
    }
    if (!rc && ferror(f))
        rc = bad(path, line, "read error", NULL);
    fclose(f);
    if (rc)
        view_script_free(out);
    return rc;
}

void view_script_free(view_script *s) {
    free(s->steps);
    s->steps = NULL;
    s->n = 0;
}
