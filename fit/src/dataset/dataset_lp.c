/* RTI light position files: a count line, then "file x y z" per light.
 * Real files carry trailing spaces, CRLF, blank lines, no final newline, file
 * names with spaces and counts that disagree with the lines, a UTF-8
 * byte-order mark, CR-only line ends; this parser accepts all of that and leaves the judgement to
 * the dataset layer. */
#include "dataset/dataset_internal.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_FIELDS 64

static bool is_space(char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

/* Whole-token number: refuses "1.0abc", NaN and Inf. */
static bool parse_float(const char *tok, float *out) {
    char *end = NULL;
    errno = 0;
    double v = strtod(tok, &end);
    if (end == tok || *end != '\0' || errno == ERANGE || !isfinite(v) || fabs(v) > 1e30)
        return false;
    *out = (float)v;
    return true;
}

static bool parse_count(const char *tok, int *out) {
    if (!*tok)
        return false;
    long long v = 0;
    for (const char *p = tok; *p; p++) {
        if (*p < '0' || *p > '9')
            return false;
        v = v * 10 + (*p - '0');
        if (v > 100000000)
            return false;
    }
    *out = (int)v;
    return true;
}

/* Splits `line` in place at whitespace; returns the field count (at most
 * MAX_FIELDS, the rest is merged into the last field's span via `starts`). */
static int split(char *line, char **fields, int max) {
    int n = 0;
    char *p = line;
    while (*p) {
        while (*p && is_space(*p))
            p++;
        if (!*p)
            break;
        if (n == max)
            return n + 1; /* too many: caller refuses */
        fields[n++] = p;
        while (*p && !is_space(*p))
            p++;
        if (*p)
            *p++ = '\0';
    }
    return n;
}

static void shorten(const char *src, size_t len, char *dst, size_t cap) {
    size_t n = len < cap - 4 ? len : cap - 4;
    memcpy(dst, src, n);
    dst[n] = '\0';
    for (size_t i = 0; i < n; i++)
        if (!isprint((unsigned char)dst[i]))
            dst[i] = '?';
    if (n < len)
        strcat(dst, "...");
}

btf_result btf__lp_parse(const char *text, size_t len, const char *name,
                         const btf_allocator *allocator, btf__lp *out, btf_error *err) {
    memset(out, 0, sizeof *out);
    out->declared = -1;
    /* A UTF-8 byte-order mark, as Windows editors save it, is not content. */
    if (len >= 3 && (unsigned char)text[0] == 0xef && (unsigned char)text[1] == 0xbb &&
        (unsigned char)text[2] == 0xbf) {
        text += 3;
        len -= 3;
    }
    size_t max_entries = 1;
    for (size_t i = 0; i < len; i++) {
        if (text[i] == '\0')
            return btf__fail(err, BTF_ERROR_FORMAT, "%s: contains a NUL byte: not a text file",
                             name);
        if (text[i] == '\n' || text[i] == '\r')
            max_entries++;
    }
    out->entries = btf__calloc(allocator, max_entries, sizeof *out->entries);
    if (!out->entries)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: cannot allocate %zu entries", name,
                         max_entries);
    char *buf = NULL;
    size_t buf_cap = 0;
    btf_result res = BTF_OK;
    bool first = true;
    int line_no = 0;
    size_t pos = 0;
    while (pos < len && res == BTF_OK) {
        /* Lines end at LF, CRLF or a lone CR (old Mac editors) alike. */
        size_t end = pos;
        while (end < len && text[end] != '\n' && text[end] != '\r')
            end++;
        size_t line_len = end - pos;
        line_no++;
        if (line_len + 1 > buf_cap) {
            btf__free(allocator, buf);
            buf_cap = line_len + 1;
            buf = btf__alloc(allocator, buf_cap);
            if (!buf) {
                res = btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: line %d is too long", name,
                                line_no);
                break;
            }
        }
        memcpy(buf, text + pos, line_len);
        buf[line_len] = '\0';
        const char *line_start = text + pos;
        pos = end + 1;
        if (end < len && text[end] == '\r' && pos < len && text[pos] == '\n')
            pos++; /* CRLF is one line end */

        char *fields[MAX_FIELDS];
        int nf = split(buf, fields, MAX_FIELDS);
        if (nf == 0)
            continue;
        if (first) {
            first = false;
            int count;
            if (nf == 1 && parse_count(fields[0], &count)) {
                out->declared = count;
                continue;
            }
            /* no count line: fall through and read it as an entry */
        }
        char shown[80];
        shorten(line_start, line_len, shown, sizeof shown);
        float v[3];
        if (nf < 4 || nf > MAX_FIELDS || !parse_float(fields[nf - 3], &v[0]) ||
            !parse_float(fields[nf - 2], &v[1]) || !parse_float(fields[nf - 1], &v[2])) {
            res = btf__fail(err, BTF_ERROR_FORMAT,
                            "%s:%d: expected 'file x y z' (finite numbers), got '%s'", name,
                            line_no, shown);
            break;
        }
        if (v[0] == 0.0f && v[1] == 0.0f && v[2] == 0.0f) {
            res = btf__fail(err, BTF_ERROR_BAD_VALUE,
                            "%s:%d: light vector (0, 0, 0) has no direction", name, line_no);
            break;
        }
        /* The file name runs from the first field to the end of the field
         * before the vector, spaces inside it included. */
        size_t name_len =
            (size_t)(fields[nf - 4] - buf) + strlen(fields[nf - 4]) - (size_t)(fields[0] - buf);
        char *file = btf__alloc(allocator, name_len + 1);
        if (!file) {
            res = btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s:%d: out of memory", name, line_no);
            break;
        }
        memcpy(file, text + (line_start - text) + (fields[0] - buf), name_len);
        file[name_len] = '\0';
        btf__lp_entry *e = &out->entries[out->count++];
        e->file = file;
        e->x = v[0];
        e->y = v[1];
        e->z = v[2];
        e->line = line_no;
    }
    btf__free(allocator, buf);
    if (res == BTF_OK && out->count == 0)
        res = btf__fail(err, BTF_ERROR_FORMAT, "%s: lists no lights", name);
    if (res != BTF_OK)
        btf__lp_free(out, allocator);
    return res;
}

void btf__lp_free(btf__lp *lp, const btf_allocator *allocator) {
    if (!lp)
        return;
    if (lp->entries)
        for (int i = 0; i < lp->count; i++)
            btf__free(allocator, lp->entries[i].file);
    btf__free(allocator, lp->entries);
    memset(lp, 0, sizeof *lp);
    lp->declared = -1;
}
