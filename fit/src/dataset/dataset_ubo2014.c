/* The Bonn BTF database's `.btf` container, read with pread one view at a
 * time. The layout (docs/ubo2014.md) follows Zdravko Velinov's MIT-licensed
 * Free BTF Library, btf.hh; this is an independent reader in btfkit's style,
 * which checks every count against the file size before it trusts it. */
#define _DEFAULT_SOURCE
#include "dataset/dataset_ubo2014.h"

#include "btf/btf_sampling.h"

#include <errno.h>
#include <fcntl.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define HEADER_FIXED  264 /* Size, Version, 3 x 80 chars, PPMM, RGB */
#define READ_BUF      ((size_t)64 << 10)
#define CHUNK_BYTES   ((size_t)4 << 20) /* SxV floats decoded at once */
#define ROTATION_SIZE 36                /* a 3 x 3 float matrix */
#define THETA_TOL_DEG 0.01f             /* a stored 90 deg may round a little above */
#define RAD_TO_DEG    57.295779513082320876

typedef struct chan_layout {
    int scalar; /* bytes: 2, 4, 8 */
    int k;      /* components */
    uint64_t u_off, sxv_off;
} chan_layout;

typedef struct sorted_dir {
    btf_direction dir;
    int file_index;
} sorted_dir;

struct btf__btf14 {
    const btf_allocator *a;
    char *path;
    int fd;
    btf__btf14_info info;
    char signature[16];
    char description[512];
    sorted_dir *views;  /* n_views, by (theta, phi) */
    sorted_dir *lights; /* n_lights of view 0, by (theta, phi) */
    int *slot;          /* file light -> position in `lights` */
    float light_mismatch;
    int mismatch_view, mismatch_light;
    chan_layout ch[3];
};

/* ---- reading ------------------------------------------------------------- */

static btf_result pread_all(int fd, void *dst, size_t n, uint64_t off, const char *path,
                            btf_error *err) {
    uint8_t *d = dst;
    while (n > 0) {
        ssize_t got = pread(fd, d, n, (off_t)off);
        if (got < 0 && errno == EINTR)
            continue;
        if (got < 0)
            return btf__fail(err, BTF_ERROR_IO, "%s: read of %zu bytes at offset %llu failed: %s",
                             path, n, (unsigned long long)off, strerror(errno));
        if (got == 0)
            return btf__fail(err, BTF_ERROR_IO,
                             "%s: the file ended at offset %llu while reading (was it changed "
                             "while open?)",
                             path, (unsigned long long)off);
        d += got;
        n -= (size_t)got;
        off += (uint64_t)got;
    }
    return BTF_OK;
}

/* A forward cursor over the file with a read buffer; every read names the
 * field it is for, so that a truncated file says where it ends. */
typedef struct cursor {
    int fd;
    const char *path;
    uint64_t size, pos;
    uint8_t *buf;
    uint64_t at; /* buf holds [at, at + len) */
    size_t len;
    btf_error *err;
} cursor;

static btf_result truncated(cursor *c, const char *field, uint64_t need) {
    return btf__fail(c->err, BTF_ERROR_FORMAT,
                     "%s: truncated: %s needs %llu bytes at offset %llu, the file has %llu",
                     c->path, field, (unsigned long long)need, (unsigned long long)c->pos,
                     (unsigned long long)c->size);
}

static btf_result cur_read(cursor *c, void *dst, size_t n, const char *field) {
    if (n > c->size - c->pos)
        return truncated(c, field, n);
    uint8_t *d = dst;
    while (n > 0) {
        if (c->len > 0 && c->pos >= c->at && c->pos < c->at + c->len) {
            size_t off = (size_t)(c->pos - c->at);
            size_t take = c->len - off < n ? c->len - off : n;
            memcpy(d, c->buf + off, take);
            d += take;
            n -= take;
            c->pos += take;
            continue;
        }
        uint64_t left = c->size - c->pos;
        size_t want = left < READ_BUF ? (size_t)left : READ_BUF;
        c->len = 0;
        btf_result r = pread_all(c->fd, c->buf, want, c->pos, c->path, c->err);
        if (r != BTF_OK)
            return r;
        c->at = c->pos;
        c->len = want;
    }
    return BTF_OK;
}

static btf_result cur_skip(cursor *c, uint64_t n, const char *field) {
    if (n > c->size - c->pos)
        return truncated(c, field, n);
    c->pos += n;
    return BTF_OK;
}

static uint32_t le32(const uint8_t *p) {
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static float lef32(const uint8_t *p) {
    uint32_t u = le32(p);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

static btf_result cur_u32(cursor *c, uint32_t *out, const char *field) {
    uint8_t b[4];
    btf_result r = cur_read(c, b, 4, field);
    if (r == BTF_OK)
        *out = le32(b);
    return r;
}

static btf_result cur_u8(cursor *c, uint32_t *out, const char *field) {
    uint8_t b;
    btf_result r = cur_read(c, &b, 1, field);
    if (r == BTF_OK)
        *out = b;
    return r;
}

static bool mul_u64(uint64_t a, uint64_t b, uint64_t *out) {
    if (a != 0 && b > UINT64_MAX / a)
        return false;
    *out = a * b;
    return true;
}

/* Bytes of a count x k matrix of `scalar`-byte values, overflow-checked. */
static btf_result matrix_bytes(cursor *c, const char *field, uint64_t count, uint64_t k,
                               uint64_t scalar, uint64_t *out) {
    uint64_t n;
    if (!mul_u64(count, k, &n) || !mul_u64(n, scalar, out))
        return btf__fail(c->err, BTF_ERROR_FORMAT,
                         "%s: %s of %llu x %llu scalars of %llu bytes: the size overflows 64 bits",
                         c->path, field, (unsigned long long)count, (unsigned long long)k,
                         (unsigned long long)scalar);
    return BTF_OK;
}

/* Copies a fixed-size, maybe unterminated string, printable characters only. */
static void copy_printable(char *dst, size_t cap, const uint8_t *src, size_t n) {
    size_t j = 0;
    for (size_t i = 0; i < n && src[i] && j + 1 < cap; i++)
        dst[j++] = src[i] >= 0x20 && src[i] < 0x7f ? (char)src[i] : '?';
    dst[j] = '\0';
}

/* ---- header -------------------------------------------------------------- */

static btf_result read_signature(btf__btf14 *b, cursor *c) {
    uint8_t s[9];
    btf_result r = cur_read(c, s, 5, "the signature");
    if (r != BTF_OK)
        return r;
    char shown[16];
    copy_printable(shown, sizeof shown, s, 5);
    if (s[0] != '!')
        return btf__fail(c->err, BTF_ERROR_FORMAT,
                         "%s: signature '%s' does not start with '!': not a Bonn BTF database "
                         "file (read: !DFMF08FC, !FMF12FCE, !FMF06FC)",
                         c->path, shown);
    static const struct {
        const char *head, *tail;
        btf__btf14_kind kind;
    } known[] = {{"DFMF", "08FC", BTF__BTF14_DFMF},
                 {"FMF1", "2FCE", BTF__BTF14_FMF1},
                 {"FMF0", "6FC", BTF__BTF14_FMF0}};
    for (size_t i = 0; i < sizeof known / sizeof known[0]; i++) {
        if (memcmp(s + 1, known[i].head, 4) != 0)
            continue;
        size_t n = strlen(known[i].tail);
        r = cur_read(c, s + 5, n, "the signature");
        if (r != BTF_OK)
            return r;
        if (memcmp(s + 5, known[i].tail, n) != 0) {
            copy_printable(shown, sizeof shown, s, 5 + n);
            return btf__fail(c->err, BTF_ERROR_FORMAT,
                             "%s: signature '%s' is not one read (!%s%s expected)", c->path, shown,
                             known[i].head, known[i].tail);
        }
        b->info.kind = known[i].kind;
        snprintf(b->signature, sizeof b->signature, "!%s%s", known[i].head, known[i].tail);
        return BTF_OK;
    }
    return btf__fail(c->err, BTF_ERROR_FORMAT,
                     "%s: signature '%s' is not one read (!DFMF08FC, !FMF12FCE, !FMF06FC; "
                     "!PVF0 and !BDIF files are not read, as by the reference)",
                     c->path, shown);
}

/* The common header, from its Size field to the last channel name. */
static btf_result read_common_header(btf__btf14 *b, cursor *c) {
    uint64_t start = c->pos;
    uint8_t h[HEADER_FIXED];
    btf_result r = cur_read(c, h, sizeof h, "the common header");
    if (r != BTF_OK)
        return r;
    uint32_t size = le32(h), version = le32(h + 4);
    if (version < 1 || version > 4)
        return btf__fail(c->err, BTF_ERROR_VERSION,
                         "%s: common header version %u is not one read (1 to 4)", c->path, version);
    b->info.version = version;
    for (int i = 0; i < 3; i++)
        copy_printable(b->info.setup[i], sizeof b->info.setup[i], h + 8 + 80 * i, 80);
    if (version > 1) {
        uint32_t cosine;
        if ((r = cur_u32(c, &cosine, "the cosine flag")) != BTF_OK)
            return r;
        if (cosine != 0)
            return btf__fail(c->err, BTF_ERROR_FORMAT,
                             "%s: cosine flag %u: only 0 is read (the reference reader leaves "
                             "the flag unimplemented, so what it asks for is not known)",
                             c->path, cosine);
    }
    if (version > 2) {
        if ((r = cur_u32(c, &b->info.xml_bytes, "the XML string length")) != BTF_OK)
            return r;
        if ((r = cur_skip(c, b->info.xml_bytes, "the XML string")) != BTF_OK)
            return r;
    }
    static const char *const rgb[3] = {"R", "G", "B"};
    for (int i = 0; i < 3; i++)
        snprintf(b->info.channel_names[i], sizeof b->info.channel_names[i], "%s", rgb[i]);
    if (version > 3) {
        uint32_t n;
        if ((r = cur_u32(c, &n, "the channel count")) != BTF_OK)
            return r;
        if (n != 3)
            return btf__fail(c->err, BTF_ERROR_FORMAT,
                             "%s: channel count %u: only 3 channels (RGB or YUV) are read", c->path,
                             n);
        for (int i = 0; i < 3; i++) {
            uint32_t len;
            char field[48];
            snprintf(field, sizeof field, "channel %d's name length", i);
            if ((r = cur_u32(c, &len, field)) != BTF_OK)
                return r;
            uint8_t name[15];
            size_t keep = len < sizeof name ? len : sizeof name;
            snprintf(field, sizeof field, "channel %d's name", i);
            if ((r = cur_read(c, name, keep, field)) != BTF_OK ||
                (r = cur_skip(c, len - keep, field)) != BTF_OK)
                return r;
            copy_printable(b->info.channel_names[i], sizeof b->info.channel_names[i], name, keep);
        }
    }
    if (c->pos - start != size)
        return btf__fail(c->err, BTF_ERROR_FORMAT,
                         "%s: header size field says %u bytes, but the version %u header takes "
                         "%llu",
                         c->path, size, version, (unsigned long long)(c->pos - start));
    return BTF_OK;
}

static btf_result read_angles(cursor *c, const uint8_t *p, const char *what, int index,
                              btf_direction *out) {
    float theta = lef32(p), phi = lef32(p + 4);
    double td = (double)theta * RAD_TO_DEG, pd = (double)phi * RAD_TO_DEG;
    if (!isfinite(theta) || !isfinite(phi) || td < 0.0 || td > 90.0 + THETA_TOL_DEG ||
        fabs(pd) > 1e6)
        return btf__fail(c->err, BTF_ERROR_FORMAT,
                         "%s: %s %d: angles (theta %g, phi %g rad) are not a direction above "
                         "the surface (theta 0 to pi/2)",
                         c->path, what, index, (double)theta, (double)phi);
    pd = fmod(pd, 360.0);
    if (pd < 0.0)
        pd += 360.0;
    if (pd >= 360.0 || td < 1e-4) /* at the pole the azimuth means nothing */
        pd = 0.0;
    *out = btf_direction_from_angles(td > 90.0 ? 90.0f : (float)td, (float)pd);
    return BTF_OK;
}

static int cmp_sorted(const void *x, const void *y) {
    const sorted_dir *a = x, *b = y;
    if (a->dir.theta_deg != b->dir.theta_deg)
        return a->dir.theta_deg < b->dir.theta_deg ? -1 : 1;
    if (a->dir.phi_deg != b->dir.phi_deg)
        return a->dir.phi_deg < b->dir.phi_deg ? -1 : 1;
    return a->file_index - b->file_index;
}

static double angle_between(const btf_direction *a, const btf_direction *b) {
    double d = (double)a->x * b->x + (double)a->y * b->y + (double)a->z * b->z;
    d = d > 1.0 ? 1.0 : d < -1.0 ? -1.0 : d;
    return acos(d) * RAD_TO_DEG;
}

/* Sorts by (theta, phi) and refuses two entries with the same angles: the
 * dataset's order must not depend on the file's. */
static btf_result sort_dirs(cursor *c, sorted_dir *d, int n, const char *what) {
    qsort(d, (size_t)n, sizeof *d, cmp_sorted);
    for (int i = 1; i < n; i++)
        if (d[i].dir.theta_deg == d[i - 1].dir.theta_deg &&
            d[i].dir.phi_deg == d[i - 1].dir.phi_deg)
            return btf__fail(c->err, BTF_ERROR_FORMAT,
                             "%s: %ss %d and %d have the same direction (theta %g, phi %g deg)",
                             c->path, what, d[i - 1].file_index, d[i].file_index,
                             (double)d[i].dir.theta_deg, (double)d[i].dir.phi_deg);
    return BTF_OK;
}

static btf_result read_directions(btf__btf14 *b, cursor *c) {
    uint32_t n_views;
    btf_result r = cur_u32(c, &n_views, "the view count");
    if (r != BTF_OK)
        return r;
    /* each view takes at least its angles and its light count */
    if (n_views < 1 || n_views > BTF__BTF14_MAX_DIRS)
        return btf__fail(c->err, BTF_ERROR_FORMAT, "%s: view count %u: expected 1 to %d", c->path,
                         n_views, BTF__BTF14_MAX_DIRS);
    if ((uint64_t)n_views * 12 > c->size - c->pos)
        return truncated(c, "the view list", (uint64_t)n_views * 12);
    b->views = btf__calloc(b->a, n_views, sizeof *b->views);
    if (!b->views)
        return btf__fail(c->err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", c->path);
    b->info.n_views = (int)n_views;
    uint8_t *list = NULL;
    btf_direction *first = NULL;
    uint32_t n_lights = 0;
    char field[64];
    for (uint32_t v = 0; v < n_views && r == BTF_OK; v++) {
        uint8_t head[12];
        snprintf(field, sizeof field, "view %u's angles and light count", v);
        if ((r = cur_read(c, head, sizeof head, field)) != BTF_OK)
            break;
        if ((r = read_angles(c, head, "view", (int)v, &b->views[v].dir)) != BTF_OK)
            break;
        b->views[v].file_index = (int)v;
        uint32_t n = le32(head + 8);
        if (v == 0) {
            if (n < 1 || n > BTF__BTF14_MAX_DIRS) {
                r = btf__fail(c->err, BTF_ERROR_FORMAT,
                              "%s: view 0's light count %u: expected 1 to %d", c->path, n,
                              BTF__BTF14_MAX_DIRS);
                break;
            }
            if ((uint64_t)n * 8 > c->size - c->pos) {
                r = truncated(c, "view 0's light angles", (uint64_t)n * 8);
                break;
            }
            n_lights = n;
            list = btf__alloc(b->a, (size_t)n * 8);
            first = btf__calloc(b->a, n, sizeof *first);
            b->lights = btf__calloc(b->a, n, sizeof *b->lights);
            b->slot = btf__calloc(b->a, n, sizeof *b->slot);
            if (!list || !first || !b->lights || !b->slot) {
                r = btf__fail(c->err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", c->path);
                break;
            }
        } else if (n != n_lights) {
            r = btf__fail(c->err, BTF_ERROR_FORMAT,
                          "%s: view %u lists %u lights, view 0 lists %u: every view must have "
                          "the same lights",
                          c->path, v, n, n_lights);
            break;
        }
        snprintf(field, sizeof field, "view %u's light angles", v);
        if ((r = cur_read(c, list, (size_t)n * 8, field)) != BTF_OK)
            break;
        for (uint32_t l = 0; l < n && r == BTF_OK; l++) {
            btf_direction d;
            snprintf(field, sizeof field, "view %u light", v);
            if ((r = read_angles(c, list + 8 * l, field, (int)l, &d)) != BTF_OK)
                break;
            if (v == 0) {
                first[l] = d;
                b->lights[l].dir = d;
                b->lights[l].file_index = (int)l;
                continue;
            }
            float diff = (float)angle_between(&d, &first[l]);
            if (diff > b->light_mismatch) {
                b->light_mismatch = diff;
                b->mismatch_view = (int)v;
                b->mismatch_light = (int)l;
            }
        }
    }
    btf__free(b->a, list);
    btf__free(b->a, first);
    if (r != BTF_OK)
        return r;
    b->info.n_lights = (int)n_lights;
    if ((r = sort_dirs(c, b->views, (int)n_views, "view")) != BTF_OK ||
        (r = sort_dirs(c, b->lights, (int)n_lights, "light")) != BTF_OK)
        return r;
    for (uint32_t l = 0; l < n_lights; l++)
        b->slot[b->lights[l].file_index] = (int)l;
    return BTF_OK;
}

static btf_result read_size_and_rotations(btf__btf14 *b, cursor *c) {
    uint32_t w, h;
    btf_result r;
    if ((r = cur_u32(c, &w, "the width")) != BTF_OK || (r = cur_u32(c, &h, "the height")) != BTF_OK)
        return r;
    if (w < 1 || h < 1 || w > INT_MAX || h > INT_MAX || (uint64_t)w * h > UINT32_MAX)
        return btf__fail(c->err, BTF_ERROR_FORMAT,
                         "%s: width x height %u x %u: expected positive sizes whose product "
                         "(the column count) fits 32 bits",
                         c->path, w, h);
    b->info.width = (int)w;
    b->info.height = (int)h;
    if (!b->info.rotations)
        return BTF_OK;
    if ((r = cur_u32(c, &b->info.n_rotations, "the rotation count")) != BTF_OK)
        return r;
    return cur_skip(c, (uint64_t)b->info.n_rotations * ROTATION_SIZE, "the rotations");
}

static btf_result check_scalar(cursor *c, uint32_t size, const char *what) {
    if (size == 2 || size == 4 || size == 8)
        return BTF_OK;
    return btf__fail(c->err, BTF_ERROR_FORMAT,
                     "%s: %s scalar size %u: expected 2 (half), 4 (float) or 8 (double)", c->path,
                     what, size);
}

static btf_result check_count(cursor *c, const char *field, uint32_t got, uint64_t want,
                              const char *meaning) {
    if (got == want)
        return BTF_OK;
    return btf__fail(c->err, BTF_ERROR_FORMAT, "%s: %s %u, but %s = %llu", c->path, field, got,
                     meaning, (unsigned long long)want);
}

/* Singular values, U and SxV of one factorisation: records where U and SxV
 * start and steps over them, each checked against the file size. */
static btf_result skip_matrices(cursor *c, const char *what, uint64_t rows, uint64_t cols,
                                uint32_t k, uint32_t scalar, chan_layout *out) {
    char field[64];
    uint64_t bytes;
    btf_result r;
    snprintf(field, sizeof field, "%s singular values", what);
    if ((r = matrix_bytes(c, field, 1, k, scalar, &bytes)) != BTF_OK ||
        (r = cur_skip(c, bytes, field)) != BTF_OK)
        return r;
    snprintf(field, sizeof field, "%s U", what);
    out->u_off = c->pos;
    if ((r = matrix_bytes(c, field, rows, k, scalar, &bytes)) != BTF_OK ||
        (r = cur_skip(c, bytes, field)) != BTF_OK)
        return r;
    snprintf(field, sizeof field, "%s SxV", what);
    out->sxv_off = c->pos;
    if ((r = matrix_bytes(c, field, cols, k, scalar, &bytes)) != BTF_OK ||
        (r = cur_skip(c, bytes, field)) != BTF_OK)
        return r;
    out->k = (int)k;
    out->scalar = (int)scalar;
    return BTF_OK;
}

static btf_result check_components(cursor *c, const char *what, uint32_t k) {
    if (k >= 1 && k <= INT_MAX)
        return BTF_OK;
    return btf__fail(c->err, BTF_ERROR_FORMAT, "%s: %s component count %u: expected 1 to %d",
                     c->path, what, k, INT_MAX);
}

static btf_result read_dfmf(btf__btf14 *b, cursor *c) {
    uint32_t k_all, model;
    btf_result r;
    if ((r = cur_u32(c, &k_all, "the component count")) != BTF_OK ||
        (r = cur_u32(c, &model, "the colour model")) != BTF_OK)
        return r;
    if (model != BTF__BTF14_COLOR_RGB && model != BTF__BTF14_COLOR_LOGYUV)
        return btf__fail(c->err, BTF_ERROR_FORMAT,
                         "%s: colour model %u is not one read (0: RGB, 11: YUV with log "
                         "luminance)",
                         c->path, model);
    b->info.color_model = model;
    /* colour mean (3 floats) and transform (3 x 3), unused by both models */
    if ((r = cur_skip(c, 48, "the colour mean and transform")) != BTF_OK)
        return r;
    const uint64_t rows = (uint64_t)b->info.n_views * (uint64_t)b->info.n_lights;
    const uint64_t cols = (uint64_t)b->info.width * (uint64_t)b->info.height;
    for (int ch = 0; ch < 3; ch++) {
        char what[32], field[64];
        uint32_t scalar, k, n_rows, n_cols;
        snprintf(what, sizeof what, "channel %d", ch);
        snprintf(field, sizeof field, "%s's scalar size", what);
        if ((r = cur_u8(c, &scalar, field)) != BTF_OK || (r = check_scalar(c, scalar, what)) != 0)
            return r;
        snprintf(field, sizeof field, "%s's component count", what);
        if ((r = cur_u32(c, &k, field)) != BTF_OK || (r = check_components(c, what, k)) != 0)
            return r;
        snprintf(field, sizeof field, "%s's row count", what);
        if ((r = cur_u32(c, &n_rows, field)) != BTF_OK ||
            (r = check_count(c, field, n_rows, rows, "views x lights")) != BTF_OK)
            return r;
        snprintf(field, sizeof field, "%s's column count", what);
        if ((r = cur_u32(c, &n_cols, field)) != BTF_OK ||
            (r = check_count(c, field, n_cols, cols, "width x height")) != BTF_OK)
            return r;
        if ((r = skip_matrices(c, what, rows, cols, k, scalar, &b->ch[ch])) != BTF_OK)
            return r;
    }
    return BTF_OK;
}

static btf_result read_fmf(btf__btf14 *b, cursor *c) {
    btf_result r;
    if (b->info.kind == BTF__BTF14_FMF1) {
        uint32_t ext;
        if ((r = cur_u8(c, &ext, "the extended header version")) != BTF_OK)
            return r;
        if (ext > 2)
            return btf__fail(c->err, BTF_ERROR_VERSION,
                             "%s: extended header version %u is not one read (0 to 2)", c->path,
                             ext);
        b->info.ext_version = ext;
        if (ext >= 1) {
            uint32_t drr;
            if ((r = cur_u32(c, &drr, "the dynamic range reduction flag")) != BTF_OK)
                return r;
            if (drr > 1)
                return btf__fail(c->err, BTF_ERROR_FORMAT,
                                 "%s: dynamic range reduction flag %u: expected 0 or 1", c->path,
                                 drr);
            b->info.drr = drr == 1;
        }
        if (ext >= 2) {
            uint32_t hw, hh;
            if ((r = cur_u32(c, &hw, "the height map width")) != BTF_OK ||
                (r = cur_u32(c, &hh, "the height map height")) != BTF_OK ||
                (r = cur_skip(c, (uint64_t)hw * hh * 2, "the height map")) != BTF_OK)
                return r;
        }
    }
    uint32_t k0, k1, scalar, n_rows, n_cols;
    if ((r = cur_u32(c, &k0, "the component count")) != BTF_OK ||
        (r = cur_u8(c, &scalar, "the scalar size")) != BTF_OK ||
        (r = check_scalar(c, scalar, "the")) != BTF_OK ||
        (r = cur_u32(c, &k1, "the second component count")) != BTF_OK)
        return r;
    /* the reference uses the smaller of the two */
    uint32_t k = k0 < k1 ? k0 : k1;
    if ((r = check_components(c, "the", k)) != BTF_OK)
        return r;
    const uint64_t rows = (uint64_t)b->info.n_views * (uint64_t)b->info.n_lights * 3;
    const uint64_t cols = (uint64_t)b->info.width * (uint64_t)b->info.height;
    if ((r = cur_u32(c, &n_rows, "the row count")) != BTF_OK ||
        (r = check_count(c, "the row count", n_rows, rows, "views x lights x 3 channels")) != 0 ||
        (r = cur_u32(c, &n_cols, "the column count")) != BTF_OK ||
        (r = check_count(c, "the column count", n_cols, cols, "width x height")) != BTF_OK)
        return r;
    if ((r = skip_matrices(c, "the", rows, cols, k, scalar, &b->ch[0])) != BTF_OK)
        return r;
    b->ch[1] = b->ch[2] = b->ch[0];
    return BTF_OK;
}

static btf_result parse(btf__btf14 *b, cursor *c) {
    btf_result r = read_signature(b, c);
    if (r != BTF_OK)
        return r;
    uint8_t flag;
    if ((r = cur_read(c, &flag, 1, "the common header")) != BTF_OK)
        return r;
    if (flag == 'R')
        b->info.rotations = true;
    else
        c->pos--; /* the byte belongs to the header's size field */
    if ((r = read_common_header(b, c)) != BTF_OK || (r = read_directions(b, c)) != BTF_OK ||
        (r = read_size_and_rotations(b, c)) != BTF_OK)
        return r;
    r = b->info.kind == BTF__BTF14_DFMF ? read_dfmf(b, c) : read_fmf(b, c);
    if (r != BTF_OK)
        return r;
    if (c->pos != c->size)
        return btf__fail(c->err, BTF_ERROR_FORMAT,
                         "%s: %llu bytes follow the last matrix at offset %llu (the counts "
                         "disagree with the file size)",
                         c->path, (unsigned long long)(c->size - c->pos),
                         (unsigned long long)c->pos);
    for (int ch = 0; ch < 3; ch++) {
        b->info.scalar_size[ch] = b->ch[ch].scalar;
        b->info.components[ch] = b->ch[ch].k;
    }
    if (b->info.rotations)
        strcat(b->signature, "R");
    b->info.signature = b->signature;
    return BTF_OK;
}

static const char *scalar_name(int size) {
    return size == 2 ? "half" : size == 4 ? "float" : "double";
}

static void describe(btf__btf14 *b) {
    const btf__btf14_info *i = &b->info;
    char scal[32], comp[48];
    if (i->scalar_size[0] == i->scalar_size[1] && i->scalar_size[1] == i->scalar_size[2])
        snprintf(scal, sizeof scal, "%s", scalar_name(i->scalar_size[0]));
    else
        snprintf(scal, sizeof scal, "%s/%s/%s", scalar_name(i->scalar_size[0]),
                 scalar_name(i->scalar_size[1]), scalar_name(i->scalar_size[2]));
    if (i->kind == BTF__BTF14_DFMF)
        snprintf(comp, sizeof comp, "%d/%d/%d components", i->components[0], i->components[1],
                 i->components[2]);
    else
        snprintf(comp, sizeof comp, "%d components shared", i->components[0]);
    const char *model = i->kind != BTF__BTF14_DFMF ? (i->drr ? "RGB, exp(v) - 1e-5" : "RGB")
                        : i->color_model == BTF__BTF14_COLOR_LOGYUV ? "YUV with log luminance"
                                                                    : "RGB";
    snprintf(b->description, sizeof b->description,
             "%s version %u, %s scalars, %s, %s, channels %s %s %s, %u rotation%s, %.1f MiB",
             b->signature, i->version, scal, comp, model, i->channel_names[0], i->channel_names[1],
             i->channel_names[2], i->n_rotations, i->n_rotations == 1 ? "" : "s",
             (double)i->file_size / 1048576.0);
}

btf_result btf__btf14_open(const char *path, const btf_allocator *allocator, btf__btf14 **out,
                           btf_error *err) {
    *out = NULL;
    btf__btf14 *b = btf__calloc(allocator, 1, sizeof *b);
    if (!b)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", path);
    b->a = allocator;
    b->fd = -1;
    b->path = btf__strdup(allocator, path);
    uint8_t *buf = btf__alloc(allocator, READ_BUF);
    if (!b->path || !buf) {
        btf__free(allocator, buf);
        btf__btf14_close(b);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", path);
    }
    btf_result r = BTF_OK;
    struct stat st;
    b->fd = open(path, O_RDONLY | O_CLOEXEC);
    if (b->fd < 0 || fstat(b->fd, &st) != 0)
        r = btf__fail(err, errno == ENOENT ? BTF_ERROR_NOT_FOUND : BTF_ERROR_IO, "%s: %s", path,
                      strerror(errno));
    else if (!S_ISREG(st.st_mode))
        r = btf__fail(err, BTF_ERROR_FORMAT, "%s: not a regular file", path);
    if (r == BTF_OK) {
        cursor c = {
            .fd = b->fd, .path = path, .size = (uint64_t)st.st_size, .buf = buf, .err = err};
        b->info.file_size = c.size;
        r = parse(b, &c);
    }
    btf__free(allocator, buf);
    if (r != BTF_OK) {
        btf__btf14_close(b);
        return r;
    }
    describe(b);
    *out = b;
    return BTF_OK;
}

void btf__btf14_close(btf__btf14 *b) {
    if (!b)
        return;
    if (b->fd >= 0)
        close(b->fd);
    btf__free(b->a, b->views);
    btf__free(b->a, b->lights);
    btf__free(b->a, b->slot);
    btf__free(b->a, b->path);
    btf__free(b->a, b);
}

const btf__btf14_info *btf__btf14_get_info(const btf__btf14 *b) {
    return &b->info;
}

const char *btf__btf14_description(const btf__btf14 *b) {
    return b->description;
}

btf_direction btf__btf14_view_dir(const btf__btf14 *b, int view) {
    return b->views[view].dir;
}

int btf__btf14_view_file_index(const btf__btf14 *b, int view) {
    return b->views[view].file_index;
}

btf_direction btf__btf14_light_dir(const btf__btf14 *b, int light) {
    return b->lights[light].dir;
}

int btf__btf14_light_file_index(const btf__btf14 *b, int light) {
    return b->lights[light].file_index;
}

float btf__btf14_light_mismatch(const btf__btf14 *b, int *view, int *light) {
    if (view)
        *view = b->mismatch_view;
    if (light)
        *light = b->mismatch_light;
    return b->light_mismatch;
}

/* ---- decoding ------------------------------------------------------------ */

/* src is the allocator's (aligned) read buffer: halves are put in host order
 * in place, then converted in bulk (F16C where the CPU has it). */
static void to_floats(uint8_t *src, int scalar, size_t n, float *dst) {
    if (scalar == 2) {
        uint16_t *h = (uint16_t *)(void *)src;
        for (size_t i = 0; i < n; i++)
            h[i] = (uint16_t)(src[2 * i] | src[2 * i + 1] << 8);
        btf_halves_to_floats(h, dst, n);
    } else if (scalar == 4) {
        for (size_t i = 0; i < n; i++)
            dst[i] = lef32(src + 4 * i);
    } else {
        for (size_t i = 0; i < n; i++) {
            uint64_t u = (uint64_t)le32(src + 8 * i) | (uint64_t)le32(src + 8 * i + 4) << 32;
            double d;
            memcpy(&d, &u, sizeof d);
            dst[i] = (float)d;
        }
    }
}

typedef struct view_work {
    const btf__btf14 *b;
    float *ut[3]; /* per channel: k x n_lights, U transposed, file light order */
    float *s;     /* chunk x k SxV floats */
    float *acc;   /* n_lights sums */
    uint8_t *raw; /* the bytes of the largest read */
    size_t chunk; /* texels per SxV read */
} view_work;

/* Reads `count` x k scalars at `off` into dst as floats. */
static btf_result read_floats(const view_work *w, uint64_t off, size_t count, int k, int scalar,
                              float *dst, btf_error *err) {
    size_t n = count * (size_t)k;
    btf_result r = pread_all(w->b->fd, w->raw, n * (size_t)scalar, off, w->b->path, err);
    if (r == BTF_OK)
        to_floats(w->raw, scalar, n, dst);
    return r;
}

/* out[((t * 3 + ch) * L + slot[l])] = U_l . SxV_t for the texels of chunk
 * j0, as n_lights multiply-adds per component on U transposed: the loop
 * over lights vectorises without reassociating a sum. */
static void multiply(const view_work *w, int ch, size_t j0, size_t n, float *samples) {
    const btf__btf14 *b = w->b;
    const size_t L = (size_t)b->info.n_lights, k = (size_t)b->ch[ch].k;
    const size_t W = (size_t)b->info.width, H = (size_t)b->info.height;
    const float *ut = w->ut[ch];
    float *acc = w->acc;
    for (size_t j = 0; j < n; j++) {
        size_t col = j0 + j, yf = col / W, x = col % W;
        size_t t = (H - 1 - yf) * W + x; /* the file's origin is at the bottom */
        float *out = samples + (t * 3 + (size_t)ch) * L;
        const float *s = w->s + j * k;
        for (size_t l = 0; l < L; l++)
            acc[l] = s[0] * ut[l];
        for (size_t i = 1; i < k; i++) {
            const float si = s[i], *row = ut + i * L;
            for (size_t l = 0; l < L; l++)
                acc[l] += si * row[l];
        }
        for (size_t l = 0; l < L; l++)
            out[b->slot[l]] = acc[l];
    }
}

static btf_result finish_values(const btf__btf14 *b, int view, float *samples, btf_error *err) {
    const size_t L = (size_t)b->info.n_lights;
    const size_t T = (size_t)b->info.width * (size_t)b->info.height;
    const bool yuv = b->info.color_model == BTF__BTF14_COLOR_LOGYUV, drr = b->info.drr;
    const float eps = BTF__BTF14_DRR_EPS;
    for (size_t t = 0; t < T; t++) {
        float *p = samples + t * 3 * L;
        for (size_t l = 0; l < L; l++) {
            float c[3] = {p[l], p[L + l], p[2 * L + l]};
            if (yuv) {
                float y = expf(c[0]) - eps;
                float u = c[1] * y + eps, v = c[2] * y + eps;
                c[0] = y + 1.13983f * v;
                c[1] = y - 0.39465f * u - 0.5806f * v;
                c[2] = y + 2.03211f * u;
            }
            for (int ch = 0; ch < 3; ch++) {
                float x = drr ? expf(c[ch]) - eps : c[ch];
                if (!(x <= FLT_MAX) || isnan(x)) {
                    size_t xi = t % (size_t)b->info.width, yi = t / (size_t)b->info.width;
                    return btf__fail(err, BTF_ERROR_BAD_VALUE,
                                     "%s: view %d (file view %d), texel (%zu, %zu), light %zu "
                                     "(file light %d), channel %d: the factors give %g",
                                     b->path, view, b->views[view].file_index, xi, yi, l,
                                     b->lights[l].file_index, ch, (double)x);
                }
                p[(size_t)ch * L + l] = x > 0.0f ? x : 0.0f;
            }
        }
    }
    return BTF_OK;
}

btf_result btf__btf14_read_view(const btf__btf14 *b, int view, float *samples, size_t budget,
                                btf_error *err) {
    if (view < 0 || view >= b->info.n_views)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: view %d does not exist (%d views)",
                         b->path, view, b->info.n_views);
    const int fv = b->views[view].file_index;
    const size_t L = (size_t)b->info.n_lights;
    const size_t T = (size_t)b->info.width * (size_t)b->info.height;
    const bool shared = b->info.kind != BTF__BTF14_DFMF;
    int kmax = 0, smax = 0;
    for (int ch = 0; ch < 3; ch++) {
        kmax = b->ch[ch].k > kmax ? b->ch[ch].k : kmax;
        smax = b->ch[ch].scalar > smax ? b->ch[ch].scalar : smax;
    }
    /* Working memory: the view's U rows (three channels, as read and
     * transposed), one SxV chunk in floats, and the raw bytes of the larger
     * read. All counts passed the file-size checks, so the products fit 64
     * bits; size_t may not. */
    view_work w = {.b = b};
    size_t chunk = CHUNK_BYTES / ((size_t)kmax * sizeof(float));
    w.chunk = chunk < 1 ? 1 : chunk > T ? T : chunk;
    uint64_t u_floats = (uint64_t)L * 3 * (uint64_t)kmax;
    uint64_t s_floats = (uint64_t)w.chunk * (uint64_t)kmax;
    uint64_t raw = (u_floats > s_floats ? u_floats : s_floats) * (uint64_t)smax;
    uint64_t total = (2 * u_floats + s_floats + L) * sizeof(float) + raw;
    if (budget && total > budget)
        return btf__fail(err, BTF_ERROR_LIMIT,
                         "%s: decoding a view needs %.1f MiB of factor rows, more than the memory "
                         "budget of %.1f MiB",
                         b->path, (double)total / 1048576.0, (double)budget / 1048576.0);
    if (total > SIZE_MAX / 2)
        return btf__fail(err, BTF_ERROR_LIMIT, "%s: decoding a view needs %.1f MiB", b->path,
                         (double)total / 1048576.0);
    float *u_all = btf__alloc(b->a, (size_t)u_floats * sizeof(float));
    float *ut_all = btf__alloc(b->a, (size_t)u_floats * sizeof(float));
    w.s = btf__alloc(b->a, (size_t)s_floats * sizeof(float));
    w.acc = btf__alloc(b->a, L * sizeof(float));
    w.raw = btf__alloc(b->a, (size_t)raw);
    btf_result r = BTF_OK;
    if (!u_all || !ut_all || !w.s || !w.acc || !w.raw)
        r = btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: view %d: cannot allocate %.1f MiB",
                      b->path, view, (double)total / 1048576.0);
    const float *u[3];
    size_t u_stride[3];
    if (r == BTF_OK && shared) {
        /* FMF rows are (view, light, channel): the view's rows are contiguous */
        const chan_layout *c = &b->ch[0];
        uint64_t off = c->u_off + (uint64_t)fv * L * 3 * (uint64_t)c->k * (uint64_t)c->scalar;
        r = read_floats(&w, off, L * 3, c->k, c->scalar, u_all, err);
        for (int ch = 0; ch < 3; ch++) {
            u[ch] = u_all + (size_t)ch * (size_t)c->k;
            u_stride[ch] = 3 * (size_t)c->k;
        }
    } else if (r == BTF_OK) {
        for (int ch = 0; ch < 3 && r == BTF_OK; ch++) {
            const chan_layout *c = &b->ch[ch];
            uint64_t off = c->u_off + (uint64_t)fv * L * (uint64_t)c->k * (uint64_t)c->scalar;
            u[ch] = u_all + (size_t)ch * L * (size_t)kmax;
            u_stride[ch] = (size_t)c->k;
            r = read_floats(&w, off, L, c->k, c->scalar, u_all + (size_t)ch * L * (size_t)kmax,
                            err);
        }
    }
    for (int ch = 0; ch < 3 && r == BTF_OK; ch++) {
        const size_t k = (size_t)b->ch[ch].k;
        w.ut[ch] = ut_all + (size_t)ch * L * (size_t)kmax;
        for (size_t l = 0; l < L; l++)
            for (size_t i = 0; i < k; i++)
                w.ut[ch][i * L + l] = u[ch][l * u_stride[ch] + i];
    }
    for (size_t j0 = 0; j0 < T && r == BTF_OK; j0 += w.chunk) {
        size_t n = T - j0 < w.chunk ? T - j0 : w.chunk;
        for (int ch = 0; ch < 3 && r == BTF_OK; ch++) {
            const chan_layout *c = &b->ch[ch];
            if (!shared || ch == 0)
                r = read_floats(&w, c->sxv_off + j0 * (uint64_t)c->k * (uint64_t)c->scalar, n, c->k,
                                c->scalar, w.s, err);
            if (r == BTF_OK)
                multiply(&w, ch, j0, n, samples);
        }
    }
    btf__free(b->a, u_all);
    btf__free(b->a, ut_all);
    btf__free(b->a, w.acc);
    btf__free(b->a, w.s);
    btf__free(b->a, w.raw);
    if (r != BTF_OK)
        return r;
    return finish_values(b, view, samples, err);
}

/* ---- the UBO2014 sampling ------------------------------------------------ */

static bool match_set(const sorted_dir *d, int n, const btf_sampling *s, float tol,
                      const char *what, unsigned char *used, char *why, size_t cap) {
    if (n != s->count) {
        snprintf(why, cap, "%d %ss, UBO2014 has %d", n, what, s->count);
        return false;
    }
    memset(used, 0, (size_t)s->count);
    for (int i = 0; i < n; i++) {
        int best = -1;
        double best_deg = 1e9;
        for (int j = 0; j < s->count; j++) {
            double a = angle_between(&d[i].dir, &s->dirs[j]);
            if (a < best_deg) {
                best_deg = a;
                best = j;
            }
        }
        const btf_direction *near = &s->dirs[best];
        if (best_deg > tol) {
            snprintf(why, cap,
                     "%s %d (theta %.2f, phi %.2f deg) is %.2f deg from the nearest UBO2014 "
                     "direction (theta %.2f, phi %.2f)",
                     what, d[i].file_index, (double)d[i].dir.theta_deg, (double)d[i].dir.phi_deg,
                     best_deg, (double)near->theta_deg, (double)near->phi_deg);
            return false;
        }
        if (used[best]) {
            snprintf(why, cap,
                     "two %ss are nearest to the UBO2014 direction (theta %.2f, phi %.2f)", what,
                     (double)near->theta_deg, (double)near->phi_deg);
            return false;
        }
        used[best] = 1;
    }
    return true;
}

bool btf__btf14_check_ubo2014(const btf__btf14 *b, float tol_deg, char *why, size_t cap) {
    btf_sampling s;
    why[0] = '\0';
    if (btf_sampling_create(BTF_SAMPLING_UBO2014, b->a, &s, NULL) != BTF_OK) {
        snprintf(why, cap, "the UBO2014 sampling could not be built");
        return false;
    }
    unsigned char *used = btf__calloc(b->a, (size_t)s.count, 1);
    bool ok = used && match_set(b->views, b->info.n_views, &s, tol_deg, "view", used, why, cap) &&
              match_set(b->lights, b->info.n_lights, &s, tol_deg, "light", used, why, cap);
    if (!used)
        snprintf(why, cap, "out of memory");
    btf__free(b->a, used);
    btf_sampling_free(&s);
    return ok;
}
