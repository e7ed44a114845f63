/* The btfkit dataset manifest (btfkit-dataset.txt), documented in
 * btf_dataset.h. Strict about what it needs (version, size, every view and
 * light index once), lenient about what it does not know (unknown keys). */
#include "dataset/dataset_internal.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define LINE_MAX_FIELDS 8
#define LINE_CAP        512

typedef struct line_reader {
    const char *text;
    size_t len, pos;
    int line_no;
    char buf[LINE_CAP];
    char *fields[LINE_MAX_FIELDS];
    int nf;
} line_reader;

/* Next non-empty line, comments stripped, split at whitespace. Returns 0 at
 * the end, 1 with a line, -1 when the line is too long or has too many fields. */
static int next_line(line_reader *r) {
    while (r->pos < r->len) {
        size_t end = r->pos;
        while (end < r->len && r->text[end] != '\n')
            end++;
        size_t n = end - r->pos;
        r->line_no++;
        const char *src = r->text + r->pos;
        r->pos = end + 1;
        if (n >= LINE_CAP)
            return -1;
        memcpy(r->buf, src, n);
        r->buf[n] = '\0';
        char *hash = strchr(r->buf, '#');
        if (hash)
            *hash = '\0';
        r->nf = 0;
        char *p = r->buf;
        while (*p) {
            while (*p == ' ' || *p == '\t' || *p == '\r')
                p++;
            if (!*p)
                break;
            if (r->nf == LINE_MAX_FIELDS)
                return -1;
            r->fields[r->nf++] = p;
            while (*p && *p != ' ' && *p != '\t' && *p != '\r')
                p++;
            if (*p)
                *p++ = '\0';
        }
        if (r->nf > 0)
            return 1;
    }
    return 0;
}

static bool parse_ll(const char *s, long long min, long long max, long long *out) {
    char *end = NULL;
    errno = 0;
    long long v = strtoll(s, &end, 10);
    if (end == s || *end != '\0' || errno || v < min || v > max)
        return false;
    *out = v;
    return true;
}

static bool parse_angle(const char *s, float *out) {
    char *end = NULL;
    errno = 0;
    double v = strtod(s, &end);
    if (end == s || *end != '\0' || errno || !isfinite(v) || fabs(v) > 1e6)
        return false;
    *out = (float)v;
    return true;
}

/* Reads "view|light INDEX THETA PHI" into angles[2*INDEX]. */
static btf_result read_dir(line_reader *r, const char *name, int count, float *angles,
                           unsigned char *seen, btf_error *err) {
    const char *key = r->fields[0];
    long long idx;
    float theta, phi;
    if (r->nf < 4 || !parse_ll(r->fields[1], 0, count - 1, &idx) ||
        !parse_angle(r->fields[2], &theta) || !parse_angle(r->fields[3], &phi))
        return btf__fail(err, BTF_ERROR_FORMAT,
                         "%s:%d: expected '%s INDEX THETA PHI' with INDEX in 0..%d", name,
                         r->line_no, key, count - 1);
    if (theta < 0.0f || theta > 90.0f)
        return btf__fail(err, BTF_ERROR_FORMAT, "%s:%d: %s %lld: theta %g is outside [0, 90]", name,
                         r->line_no, key, idx, (double)theta);
    if (seen[idx])
        return btf__fail(err, BTF_ERROR_FORMAT, "%s:%d: %s %lld is given twice", name, r->line_no,
                         key, idx);
    seen[idx] = 1;
    phi = fmodf(phi, 360.0f);
    if (phi < 0.0f)
        phi += 360.0f;
    angles[2 * idx] = theta;
    angles[2 * idx + 1] = phi;
    return BTF_OK;
}

btf_result btf__manifest_parse(const char *text, size_t len, const char *name,
                               const btf_allocator *allocator, btf__manifest *out, btf_error *err) {
    memset(out, 0, sizeof *out);
    out->seed = -1;
    for (size_t i = 0; i < len; i++)
        if (text[i] == '\0')
            return btf__fail(err, BTF_ERROR_FORMAT, "%s: contains a NUL byte: not a text file",
                             name);

    /* First pass: the header and the number of view and light records. */
    line_reader r = {.text = text, .len = len};
    int st, nv = 0, nl = 0;
    bool have_header = false;
    while ((st = next_line(&r)) == 1) {
        const char *key = r.fields[0];
        if (!have_header) {
            long long version;
            if (strcmp(key, "btfkit-dataset") != 0 || r.nf < 2 ||
                !parse_ll(r.fields[1], 0, 1000000, &version))
                return btf__fail(err, BTF_ERROR_FORMAT,
                                 "%s:%d: expected the header 'btfkit-dataset 1'", name, r.line_no);
            if (version != 1)
                return btf__fail(err, BTF_ERROR_VERSION,
                                 "%s: manifest version %lld, this build reads version 1", name,
                                 version);
            out->version = (int)version;
            have_header = true;
        } else if (!strcmp(key, "view")) {
            if (++nv > 1000000)
                return btf__fail(err, BTF_ERROR_LIMIT, "%s: too many views", name);
        } else if (!strcmp(key, "light")) {
            if (++nl > 1000000)
                return btf__fail(err, BTF_ERROR_LIMIT, "%s: too many lights", name);
        }
    }
    if (st < 0)
        return btf__fail(err, BTF_ERROR_FORMAT, "%s:%d: line too long or too many fields", name,
                         r.line_no);
    if (!have_header)
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: empty manifest (no 'btfkit-dataset 1')", name);
    if (nv == 0 || nl == 0)
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: needs at least one view and one light line",
                         name);

    out->view_angles = btf__calloc(allocator, (size_t)nv * 2, sizeof(float));
    out->light_angles = btf__calloc(allocator, (size_t)nl * 2, sizeof(float));
    unsigned char *seen_v = btf__calloc(allocator, (size_t)nv, 1);
    unsigned char *seen_l = btf__calloc(allocator, (size_t)nl, 1);
    btf_result res = BTF_OK;
    if (!out->view_angles || !out->light_angles || !seen_v || !seen_l)
        res = btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", name);
    out->n_views = nv;
    out->n_lights = nl;

    /* Second pass: the records. Every index appears once in 0..count-1, so
     * with as many records as indices all of them are covered. */
    r = (line_reader){.text = text, .len = len};
    bool header_seen = false;
    while (res == BTF_OK && next_line(&r) == 1) {
        const char *key = r.fields[0];
        if (!header_seen) {
            header_seen = true;
            continue;
        }
        if (!strcmp(key, "size")) {
            long long w, h;
            if (r.nf < 3 || !parse_ll(r.fields[1], 1, 1 << 20, &w) ||
                !parse_ll(r.fields[2], 1, 1 << 20, &h))
                res = btf__fail(err, BTF_ERROR_FORMAT,
                                "%s:%d: expected 'size W H' with W, H in 1..%d", name, r.line_no,
                                1 << 20);
            else {
                out->width = (int)w;
                out->height = (int)h;
            }
        } else if (!strcmp(key, "colorspace")) {
            if (r.nf >= 2 && !strcmp(r.fields[1], "srgb"))
                out->colorspace = BTF_COLORSPACE_SRGB;
            else if (r.nf >= 2 && !strcmp(r.fields[1], "linear"))
                out->colorspace = BTF_COLORSPACE_LINEAR;
            else if (r.nf >= 2 && !strcmp(r.fields[1], "gamma2.2"))
                out->colorspace = BTF_COLORSPACE_GAMMA22;
            else
                res =
                    btf__fail(err, BTF_ERROR_FORMAT,
                              "%s:%d: expected 'colorspace srgb|linear|gamma2.2'", name, r.line_no);
        } else if (!strcmp(key, "view")) {
            res = read_dir(&r, name, nv, out->view_angles, seen_v, err);
        } else if (!strcmp(key, "light")) {
            res = read_dir(&r, name, nl, out->light_angles, seen_l, err);
        } else if (!strcmp(key, "material") && r.nf >= 2) {
            snprintf(out->material, sizeof out->material, "%s", r.fields[1]);
        } else if (!strcmp(key, "seed") && r.nf >= 2) {
            long long s;
            if (parse_ll(r.fields[1], 0, INT64_MAX, &s))
                out->seed = s;
        }
    }
    if (res == BTF_OK && out->width == 0)
        res = btf__fail(err, BTF_ERROR_FORMAT, "%s: no 'size W H' line", name);
    btf__free(allocator, seen_v);
    btf__free(allocator, seen_l);
    if (res != BTF_OK)
        btf__manifest_free(out, allocator);
    return res;
}

void btf__manifest_free(btf__manifest *m, const btf_allocator *allocator) {
    if (!m)
        return;
    btf__free(allocator, m->view_angles);
    btf__free(allocator, m->light_angles);
    memset(m, 0, sizeof *m);
    m->seed = -1;
}
