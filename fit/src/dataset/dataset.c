/* Datasets on disk: layout detection, directions from names, and loading one
 * view's surface reflectance field at a time in texel-major order. */
/* madvise and MADV_HUGEPAGE are not in POSIX. */
#define _DEFAULT_SOURCE
#include "dataset/dataset_internal.h"
#include "dataset/dataset_ubo2014.h"

#include "core/parallel.h"

#include <dirent.h>
#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <pthread.h>
#include <stdatomic.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#define DEFAULT_BUDGET  ((size_t)8 << 30)
#define MAX_WARNINGS    32
#define MAX_TEXT_BYTES  ((size_t)64 << 20)
#define TRANSPOSE_BLOCK 16
#define ANGLE_TOL_DEG   0.5f

typedef struct ds_light {
    btf_direction dir;
    char *path;    /* NULL where the image is missing */
    char *missing; /* what is missing, where path is NULL */
} ds_light;

typedef struct ds_view {
    btf_direction dir;
    int n_lights;
    ds_light *lights;
} ds_view;

typedef struct str_list {
    char **items;
    int count, cap;
} str_list;

struct btf_dataset {
    btf_allocator allocator_copy;
    const btf_allocator *a; /* &allocator_copy, or NULL for malloc */
    btf_dataset_desc desc;
    char *path;
    int n_views;
    ds_view *views;
    str_list missing;
    str_list skipped; /* skip_missing_lights: the lights left out, described */
    str_list warnings;
    int warnings_dropped;
    const char *first_image;        /* the image whose header gave the size */
    btf_colorspace load_colorspace; /* what btf_image_load is asked for */
    size_t budget;
    int threads;
    btf__btf14 *btf14; /* a Bonn .btf file (dataset_ubo2014.c), else NULL */
};

/* ---- small helpers ------------------------------------------------------- */

const char *btf_layout_name(btf_layout layout) {
    switch (layout) {
    case BTF_LAYOUT_UBO2003:
        return "ubo2003";
    case BTF_LAYOUT_UTIA:
        return "utia";
    case BTF_LAYOUT_RTI:
        return "rti";
    case BTF_LAYOUT_BTFKIT:
        return "btfkit";
    case BTF_LAYOUT_UBO2014:
        return "ubo2014";
    case BTF_LAYOUT_UNKNOWN:
        break;
    }
    return "unknown";
}

/* The allocator interface has no realloc: grow by copying. */
static bool grow(const btf_allocator *a, void **arr, int *cap, int need, size_t elem) {
    if (need <= *cap)
        return true;
    if (need > INT32_MAX / 2)
        return false;
    int ncap = *cap ? *cap : 16;
    while (ncap < need)
        ncap *= 2;
    void *n = btf__calloc(a, (size_t)ncap, elem);
    if (!n)
        return false;
    if (*arr) {
        memcpy(n, *arr, (size_t)*cap * elem);
        btf__free(a, *arr);
    }
    *arr = n;
    *cap = ncap;
    return true;
}

static bool list_push(const btf_allocator *a, str_list *l, const char *s) {
    if (!grow(a, (void **)&l->items, &l->cap, l->count + 1, sizeof *l->items))
        return false;
    char *d = btf__strdup(a, s);
    if (!d)
        return false;
    l->items[l->count++] = d;
    return true;
}

static void list_free(const btf_allocator *a, str_list *l) {
    for (int i = 0; i < l->count; i++)
        btf__free(a, l->items[i]);
    btf__free(a, l->items);
    memset(l, 0, sizeof *l);
}

static char *join(const btf_allocator *a, const char *dir, const char *name) {
    if (name[0] == '/' || !dir[0])
        return btf__strdup(a, name);
    size_t nd = strlen(dir), nn = strlen(name);
    bool slash = dir[nd - 1] == '/';
    char *p = btf__alloc(a, nd + nn + 2);
    if (!p)
        return NULL;
    memcpy(p, dir, nd);
    if (!slash)
        p[nd++] = '/';
    memcpy(p + nd, name, nn + 1);
    return p;
}

static const char *base_name(const char *path) {
    const char *s = strrchr(path, '/');
    return s ? s + 1 : path;
}

static bool ends_with_ci(const char *s, const char *suffix) {
    size_t n = strlen(s), m = strlen(suffix);
    return n >= m && !strcasecmp(s + n - m, suffix);
}

static bool is_regular(const char *path) {
    struct stat st;
    return stat(path, &st) == 0 && S_ISREG(st.st_mode);
}

static bool is_dir(const char *path) {
    struct stat st;
    return stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}

static btf_result oom(btf_error *err, const char *path) {
    return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", path);
}

static void warn(btf_dataset *ds, const char *fmt, ...) BTF_PRINTF(2, 3);
static void warn(btf_dataset *ds, const char *fmt, ...) {
    if (ds->warnings.count >= MAX_WARNINGS) {
        ds->warnings_dropped++;
        return;
    }
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    /* A warning that cannot be stored is lost; nothing else depends on it. */
    (void)list_push(ds->a, &ds->warnings, msg);
}

static btf_result read_text(const btf_allocator *a, const char *path, char **out, size_t *len,
                            btf_error *err) {
    FILE *f = fopen(path, "rb");
    if (!f)
        return btf__fail(err, errno == ENOENT ? BTF_ERROR_NOT_FOUND : BTF_ERROR_IO,
                         "%s: cannot open: %s", path, strerror(errno));
    size_t cap = 4096, n = 0;
    char *buf = btf__alloc(a, cap);
    btf_result res = BTF_OK;
    while (buf) {
        if (n == cap) {
            if (cap >= MAX_TEXT_BYTES) {
                res = btf__fail(err, BTF_ERROR_LIMIT, "%s: larger than %zu MiB", path,
                                MAX_TEXT_BYTES >> 20);
                break;
            }
            char *nb = btf__alloc(a, cap * 2);
            if (!nb) {
                btf__free(a, buf);
                buf = NULL;
                break;
            }
            memcpy(nb, buf, n);
            btf__free(a, buf);
            buf = nb;
            cap *= 2;
        }
        size_t got = fread(buf + n, 1, cap - n, f);
        n += got;
        if (got == 0) {
            if (ferror(f))
                res = btf__fail(err, BTF_ERROR_IO, "%s: read error", path);
            break;
        }
    }
    fclose(f);
    if (!buf)
        return oom(err, path);
    if (res != BTF_OK) {
        btf__free(a, buf);
        return res;
    }
    *out = buf;
    *len = n;
    return BTF_OK;
}

static int cmp_str(const void *x, const void *y) {
    return strcmp(*(char *const *)x, *(char *const *)y);
}

/* Sorted entry names of a directory, dot files left out (which also skips
 * the "._tl000..." resource forks macOS leaves in archives). */
static btf_result list_dir(const btf_allocator *a, const char *dir, str_list *out, btf_error *err) {
    memset(out, 0, sizeof *out);
    DIR *d = opendir(dir);
    if (!d)
        return btf__fail(err, BTF_ERROR_IO, "%s: cannot read the directory: %s", dir,
                         strerror(errno));
    struct dirent *e;
    btf_result res = BTF_OK;
    while ((e = readdir(d)) != NULL) {
        if (e->d_name[0] == '.')
            continue;
        if (!list_push(a, out, e->d_name)) {
            res = oom(err, dir);
            break;
        }
    }
    closedir(d);
    if (res != BTF_OK) {
        list_free(a, out);
        return res;
    }
    if (out->count > 1) /* an empty folder has no items array: qsort(NULL) is undefined */
        qsort(out->items, (size_t)out->count, sizeof *out->items, cmp_str);
    return BTF_OK;
}

static int cmp_angles(float t1, float p1, float t2, float p2) {
    if (t1 != t2)
        return t1 < t2 ? -1 : 1;
    if (p1 != p2)
        return p1 < p2 ? -1 : 1;
    return 0;
}

static int cmp_light(const void *x, const void *y) {
    const ds_light *a = x, *b = y;
    return cmp_angles(a->dir.theta_deg, a->dir.phi_deg, b->dir.theta_deg, b->dir.phi_deg);
}

static int cmp_view(const void *x, const void *y) {
    const ds_view *a = x, *b = y;
    return cmp_angles(a->dir.theta_deg, a->dir.phi_deg, b->dir.theta_deg, b->dir.phi_deg);
}

static void format_angle(char *buf, size_t cap, float v) {
    if (v == floorf(v))
        snprintf(buf, cap, "%03d", (int)v);
    else
        snprintf(buf, cap, "%05.1f", (double)v);
}

static void ubo_name(char *buf, size_t cap, float tl, float pl, float tv, float pv, char sep) {
    char a[16], b[16], c[16], d[16];
    format_angle(a, sizeof a, tl);
    format_angle(b, sizeof b, pl);
    format_angle(c, sizeof c, tv);
    format_angle(d, sizeof d, pv);
    snprintf(buf, cap, "tl%s%cpl%s%ctv%s%cpv%s", a, sep, b, sep, c, sep, d);
}

/* ---- UBO2003 / UTIA ------------------------------------------------------ */

typedef struct ubo_rec {
    btf__ubo_name n;
    char *path;
    bool in_folder;
} ubo_rec;

typedef struct ubo_scan {
    ubo_rec *recs;
    int count, cap;
    int ignored;
    char first_ignored[256];
    int bad_folders;
} ubo_scan;

static int cmp_rec(const void *x, const void *y) {
    const ubo_rec *a = x, *b = y;
    int c = cmp_angles(a->n.tv, a->n.pv, b->n.tv, b->n.pv);
    return c ? c : cmp_angles(a->n.tl, a->n.pl, b->n.tl, b->n.pl);
}

/* Adds the images of one folder (the dataset's, or a per-view folder). */
static btf_result scan_folder(btf_dataset *ds, const char *dir, const char *rel, bool is_view,
                              float ftv, float fpv, ubo_scan *s, btf_error *err) {
    str_list names;
    btf_result res = list_dir(ds->a, dir, &names, err);
    if (res != BTF_OK)
        return res;
    for (int i = 0; i < names.count && res == BTF_OK; i++) {
        const char *name = names.items[i];
        char *full = join(ds->a, dir, name);
        if (!full) {
            res = oom(err, dir);
            break;
        }
        char why[512];
        why[0] = '\0';
        if (is_dir(full)) {
            float tv, pv;
            btf__name_status st = btf__parse_view_folder(name, &tv, &pv, why, sizeof why);
            if (!is_view && st == BTF__NAME_OK) {
                char sub[512];
                snprintf(sub, sizeof sub, "%s/", name);
                res = scan_folder(ds, full, sub, true, tv, pv, s, err);
            } else if (!is_view && st == BTF__NAME_BAD) {
                res = btf__fail(err, BTF_ERROR_FORMAT, "%s/%s", dir, why);
            }
            btf__free(ds->a, full);
            continue;
        }
        btf__ubo_name n;
        btf__name_status st = btf__parse_ubo_name(name, &n, why, sizeof why);
        if (st == BTF__NAME_BAD) {
            res = btf__fail(err, BTF_ERROR_FORMAT, "%s/%s", dir, why);
            btf__free(ds->a, full);
            break;
        }
        if (st == BTF__NAME_NO_MATCH) {
            if (btf_image_format_from_path(name) != BTF_IMAGE_FORMAT_UNKNOWN) {
                if (s->ignored++ == 0)
                    snprintf(s->first_ignored, sizeof s->first_ignored, "%s%s", rel, name);
            }
            btf__free(ds->a, full);
            continue;
        }
        if (is_view && (n.tv != ftv || n.pv != fpv))
            warn(ds,
                 "%s: lies in the folder of view tv%g pv%g but its name says tv%g pv%g; "
                 "using the name",
                 full, (double)ftv, (double)fpv, (double)n.tv, (double)n.pv);
        if (!grow(ds->a, (void **)&s->recs, &s->cap, s->count + 1, sizeof *s->recs)) {
            btf__free(ds->a, full);
            res = oom(err, dir);
            break;
        }
        s->recs[s->count++] = (ubo_rec){.n = n, .path = full, .in_folder = is_view};
    }
    list_free(ds->a, &names);
    return res;
}

/* Sorts the records by view and light, refuses two images of one light and
 * view, and sets the layout; *sep: the separator of the file names. */
static btf_result check_ubo_records(btf_dataset *ds, ubo_scan *s, char *sep, btf_error *err) {
    if (s->count > 1)
        qsort(s->recs, (size_t)s->count, sizeof *s->recs, cmp_rec);
    bool utia = true, spaces = false;
    for (int i = 0; i < s->count; i++) {
        const ubo_rec *r = &s->recs[i];
        if (!r->in_folder || r->n.spaces || r->n.index >= 0 || r->n.format == BTF_IMAGE_FORMAT_JPEG)
            utia = false;
        spaces |= r->n.spaces;
        if (i > 0 && cmp_rec(&s->recs[i - 1], r) == 0)
            return btf__fail(err, BTF_ERROR_MISMATCH,
                             "%s and %s: two images for the same light and view "
                             "(tl%g pl%g tv%g pv%g)",
                             s->recs[i - 1].path, r->path, (double)r->n.tl, (double)r->n.pl,
                             (double)r->n.tv, (double)r->n.pv);
    }
    ds->desc.layout = utia ? BTF_LAYOUT_UTIA : BTF_LAYOUT_UBO2003;
    *sep = spaces ? ' ' : '_';
    return BTF_OK;
}

/* Whether record i (of the sorted records) starts a view. */
static bool starts_view(const ubo_scan *s, int i) {
    return i == 0 || cmp_angles(s->recs[i - 1].n.tv, s->recs[i - 1].n.pv, s->recs[i].n.tv,
                                s->recs[i].n.pv) != 0;
}

/* Sets each view's direction and image count; returns the largest count. */
static int split_views(btf_dataset *ds, const ubo_scan *s) {
    int max_lights = 0;
    int v = -1, start = 0;
    for (int i = 0; i <= s->count; i++) {
        bool new_view = i == s->count || starts_view(s, i);
        if (!new_view)
            continue;
        if (v >= 0) {
            int count = i - start;
            if (count > max_lights)
                max_lights = count;
            ds->views[v].n_lights = count;
        }
        if (i == s->count)
            break;
        v++;
        start = i;
        ds->views[v].dir = btf_direction_from_angles(s->recs[i].n.tv, s->recs[i].n.pv);
    }
    return max_lights;
}

typedef struct light_key {
    float tl, pl;
    int views;
} light_key;

/* The distinct lights of the records, each with the number of its views. */
typedef struct light_set {
    light_key *keys;
    int n_keys;
    unsigned char *absent_flag; /* per key, for the view at hand */
    int nv, max_lights;
    char sep;
} light_set;

static void count_lights(const ubo_scan *s, light_set *ls) {
    for (int i = 0; i < s->count; i++) {
        int k = 0;
        while (k < ls->n_keys &&
               (ls->keys[k].tl != s->recs[i].n.tl || ls->keys[k].pl != s->recs[i].n.pl))
            k++;
        if (k == ls->n_keys)
            ls->keys[ls->n_keys++] = (light_key){s->recs[i].n.tl, s->recs[i].n.pl, 0};
        ls->keys[k].views++;
    }
}

/* Flags the lights of the dataset's light set that view v (whose images
 * start at first) lacks; returns how many. */
static int flag_absent_lights(const light_set *ls, const ubo_rec *first, int present) {
    int allowed = ls->max_lights - present;
    int absent = 0;
    memset(ls->absent_flag, 0, (size_t)ls->n_keys);
    for (int k = 0; k < ls->n_keys && absent < allowed; k++) {
        if (2 * ls->keys[k].views < ls->nv)
            continue;
        bool found = false;
        for (int j = 0; j < present && !found; j++)
            found = first[j].n.tl == ls->keys[k].tl && first[j].n.pl == ls->keys[k].pl;
        if (!found) {
            ls->absent_flag[k] = 1;
            absent++;
        }
    }
    return absent;
}

/* Fills view v's lights: its images (moved out of the records from rec on),
 * then the images it misses. */
static btf_result fill_view_lights(btf_dataset *ds, ubo_scan *s, int v, int rec,
                                   const light_set *ls, btf_error *err) {
    ds_view *view = &ds->views[v];
    int present = view->n_lights;
    const ubo_rec *first = &s->recs[rec];
    int absent = flag_absent_lights(ls, first, present);
    view->lights = btf__calloc(ds->a, (size_t)(present + absent), sizeof *view->lights);
    if (!view->lights)
        return oom(err, ds->path);
    for (int j = 0; j < present; j++) {
        view->lights[j].dir = btf_direction_from_angles(first[j].n.tl, first[j].n.pl);
        view->lights[j].path = first[j].path;
        s->recs[rec + j].path = NULL; /* moved into the dataset */
    }
    btf_result res = BTF_OK;
    int m = present;
    for (int k = 0; k < ls->n_keys; k++) {
        if (!ls->absent_flag[k])
            continue;
        char name[160], full[256];
        ubo_name(name, sizeof name, ls->keys[k].tl, ls->keys[k].pl, view->dir.theta_deg,
                 view->dir.phi_deg, ls->sep);
        snprintf(full, sizeof full, "%s (view %d: tv%g pv%g)", name, v, (double)view->dir.theta_deg,
                 (double)view->dir.phi_deg);
        view->lights[m].dir = btf_direction_from_angles(ls->keys[k].tl, ls->keys[k].pl);
        view->lights[m].missing = btf__strdup(ds->a, name);
        if (!view->lights[m].missing || !list_push(ds->a, &ds->missing, full)) {
            res = oom(err, ds->path);
            break;
        }
        m++;
    }
    view->n_lights = m;
    return res;
}

static btf_result build_ubo(btf_dataset *ds, ubo_scan *s, btf_error *err) {
    light_set ls = {0};
    btf_result res = check_ubo_records(ds, s, &ls.sep, err);
    if (res != BTF_OK)
        return res;
    int nv = 0;
    for (int i = 0; i < s->count; i++)
        if (starts_view(s, i))
            nv++;

    /* Lights taken in at least half of the views are the dataset's light
     * set; a view lacking some of them, and having fewer images than the
     * fullest view, misses those images. A view whose light was moved (light
     * and camera coincide) has its full count and misses nothing. */
    ls.keys = btf__calloc(ds->a, (size_t)s->count, sizeof *ls.keys);
    ls.absent_flag = btf__calloc(ds->a, (size_t)s->count, 1);
    ds->views = btf__calloc(ds->a, (size_t)nv, sizeof *ds->views);
    if (!ls.keys || !ls.absent_flag || !ds->views) {
        btf__free(ds->a, ls.keys);
        btf__free(ds->a, ls.absent_flag);
        return oom(err, ds->path);
    }
    ds->n_views = nv;
    ls.nv = nv;
    ls.max_lights = split_views(ds, s);
    count_lights(s, &ls);

    int rec = 0;
    for (int v = 0; v < nv && res == BTF_OK; v++) {
        int present = ds->views[v].n_lights;
        res = fill_view_lights(ds, s, v, rec, &ls, err);
        rec += present;
    }
    btf__free(ds->a, ls.keys);
    btf__free(ds->a, ls.absent_flag);
    return res;
}

static btf_result open_ubo(btf_dataset *ds, const char *dir, btf_error *err) {
    ubo_scan s;
    memset(&s, 0, sizeof s);
    btf_result res = scan_folder(ds, dir, "", false, 0.0f, 0.0f, &s, err);
    if (res == BTF_OK && s.count == 0)
        res = btf__fail(err, BTF_ERROR_FORMAT,
                        "%s: matches no dataset layout: looked for %s (btfkit), one .lp light "
                        "file (RTI), and images named like tl015_pl000_tv015_pv120.png|jpg|exr "
                        "with '_' or ' ' between the parts (UBO2003, UTIA), also in per-view "
                        "folders like tv015_pv120/; found %d other image file%s%s%s",
                        dir, BTF_DATASET_MANIFEST, s.ignored, s.ignored == 1 ? "" : "s",
                        s.ignored ? ", e.g. " : "", s.first_ignored);
    if (res == BTF_OK)
        res = build_ubo(ds, &s, err);
    if (res == BTF_OK && s.ignored)
        warn(ds,
             "%d image file%s with names that carry no tl/pl/tv/pv angles were ignored (e.g. %s)",
             s.ignored, s.ignored == 1 ? "" : "s", s.first_ignored);
    for (int i = 0; i < s.count; i++)
        btf__free(ds->a, s.recs[i].path);
    btf__free(ds->a, s.recs);
    return res;
}

/* ---- RTI ----------------------------------------------------------------- */

static int cmp_entry_file(const void *x, const void *y) {
    const btf__lp_entry *a = *(const btf__lp_entry *const *)x,
                        *b = *(const btf__lp_entry *const *)y;
    int c = strcmp(a->file, b->file);
    return c ? c : (a->line > b->line) - (a->line < b->line);
}

static bool is_image_name(const char *name) {
    return ends_with_ci(name, ".png") || ends_with_ci(name, ".jpg") ||
           ends_with_ci(name, ".jpeg") || ends_with_ci(name, ".exr");
}

/* What an .lp can get wrong without being unreadable: lights below the
 * horizon (a surface is not lit from below: flipped axes), the same image
 * listed twice with different vectors, images beside the listed ones that
 * no line names. Warnings: the dataset still opens. */
static void check_rti_lights(btf_dataset *ds, const btf__lp *lp, const char *lp_name,
                             const char *dir) {
    int below = 0, first_below = -1;
    for (int i = 0; i < lp->count; i++)
        if (lp->entries[i].z < 0.0f && below++ == 0)
            first_below = i;
    if (below)
        warn(ds,
             "%s: %d of the %d lights %s below the horizon (z < 0; first: %s, line %d): a "
             "surface is not lit from below, check the file's axes",
             lp_name, below, lp->count, below == 1 ? "is" : "are", lp->entries[first_below].file,
             lp->entries[first_below].line);
    const btf__lp_entry **by = btf__calloc(ds->a, (size_t)lp->count, sizeof *by);
    if (!by)
        return;
    for (int i = 0; i < lp->count; i++)
        by[i] = &lp->entries[i];
    if (lp->count > 1)
        qsort(by, (size_t)lp->count, sizeof *by, cmp_entry_file);
    for (int i = 1; i < lp->count; i++)
        if (!strcmp(by[i]->file, by[i - 1]->file) &&
            (by[i]->x != by[i - 1]->x || by[i]->y != by[i - 1]->y || by[i]->z != by[i - 1]->z))
            warn(ds, "%s: %s is listed twice with different light vectors (lines %d and %d)",
                 lp_name, by[i]->file, by[i - 1]->line, by[i]->line);
    /* images in the folder of the first listed image that no line names */
    const char *f0 = lp->entries[0].file, *sl = strrchr(f0, '/');
    char sub[4096];
    snprintf(sub, sizeof sub, "%s%.*s", dir, sl ? (int)(sl - f0) : 0, f0);
    str_list names;
    btf_error ignored;
    if (list_dir(ds->a, sub[0] ? sub : ".", &names, &ignored) == BTF_OK) {
        int unlisted = 0;
        const char *first = NULL;
        size_t plen = sl ? (size_t)(sl - f0) + 1 : 0;
        for (int i = 0; i < names.count; i++) {
            if (!is_image_name(names.items[i]))
                continue;
            /* binary search of "sub/name" among the sorted listed files */
            char want[4096];
            snprintf(want, sizeof want, "%.*s%s", (int)plen, f0, names.items[i]);
            int lo = 0, hi = lp->count;
            while (lo < hi) {
                int mid = (lo + hi) / 2;
                if (strcmp(by[mid]->file, want) < 0)
                    lo = mid + 1;
                else
                    hi = mid;
            }
            if (lo < lp->count && !strcmp(by[lo]->file, want))
                continue;
            if (unlisted++ == 0)
                first = names.items[i];
        }
        if (unlisted)
            warn(ds, "%s: %d image%s beside the listed ones %s not listed (first: %s)", lp_name,
                 unlisted, unlisted == 1 ? "" : "s", unlisted == 1 ? "is" : "are", first);
        list_free(ds->a, &names);
    }
    btf__free(ds->a, by);
}

static btf_result open_rti(btf_dataset *ds, const char *lp_path, btf_error *err) {
    char *text = NULL;
    size_t len = 0;
    btf_result res = read_text(ds->a, lp_path, &text, &len, err);
    if (res != BTF_OK)
        return res;
    btf__lp lp;
    res = btf__lp_parse(text, len, lp_path, ds->a, &lp, err);
    btf__free(ds->a, text);
    if (res != BTF_OK)
        return res;
    ds->desc.layout = BTF_LAYOUT_RTI;
    const char *lp_name = base_name(lp_path);
    if (lp.declared < 0)
        warn(ds, "%s: no count line; using the %d lights listed", lp_name, lp.count);
    else if (lp.declared != lp.count)
        warn(ds, "%s: the first line says %d light%s but %d are listed; using the %d listed",
             lp_name, lp.declared, lp.declared == 1 ? "" : "s", lp.count, lp.count);

    char *dir = btf__strdup(ds->a, lp_path);
    ds->views = btf__calloc(ds->a, 1, sizeof *ds->views);
    if (!dir || !ds->views) {
        btf__free(ds->a, dir);
        btf__lp_free(&lp, ds->a);
        return oom(err, lp_path);
    }
    char *slash = strrchr(dir, '/');
    if (slash)
        slash[1] = '\0';
    else
        dir[0] = '\0';
    ds->n_views = 1;
    ds_view *view = &ds->views[0];
    view->dir = btf_direction_from_angles(0.0f, 0.0f);
    view->lights = btf__calloc(ds->a, (size_t)lp.count, sizeof *view->lights);
    if (!view->lights)
        res = oom(err, lp_path);
    for (int i = 0; i < lp.count && res == BTF_OK; i++) {
        btf__lp_entry *e = &lp.entries[i];
        for (char *p = e->file; *p; p++) /* files written on Windows */
            if (*p == '\\')
                *p = '/';
        ds_light *l = &view->lights[view->n_lights++];
        res = btf_direction_from_vector(e->x, e->y, e->z, &l->dir, err);
        if (res != BTF_OK) {
            btf__fail(err, res, "%s:%d: %s: light vector (%g, %g, %g) has no direction", lp_path,
                      e->line, e->file, (double)e->x, (double)e->y, (double)e->z);
            break;
        }
        char *full = join(ds->a, dir, e->file);
        if (!full) {
            res = oom(err, lp_path);
            break;
        }
        if (is_regular(full)) {
            l->path = full;
            continue;
        }
        btf__free(ds->a, full);
        char what[1024];
        snprintf(what, sizeof what, "%s (%s line %d)", e->file, lp_name, e->line);
        l->missing = btf__strdup(ds->a, e->file);
        if (!l->missing || !list_push(ds->a, &ds->missing, what))
            res = oom(err, lp_path);
    }
    if (res == BTF_OK)
        check_rti_lights(ds, &lp, lp_name, dir);
    btf__free(ds->a, dir);
    btf__lp_free(&lp, ds->a);
    return res;
}

/* ---- btfkit -------------------------------------------------------------- */

static btf_result open_btfkit(btf_dataset *ds, const char *dir, btf_error *err) {
    char *mpath = join(ds->a, dir, BTF_DATASET_MANIFEST);
    if (!mpath)
        return oom(err, dir);
    char *text = NULL;
    size_t len = 0;
    btf__manifest m;
    btf_result res = read_text(ds->a, mpath, &text, &len, err);
    if (res == BTF_OK) {
        res = btf__manifest_parse(text, len, mpath, ds->a, &m, err);
        btf__free(ds->a, text);
    }
    btf__free(ds->a, mpath);
    if (res != BTF_OK)
        return res;
    ds->desc.layout = BTF_LAYOUT_BTFKIT;
    ds->desc.width = m.width;
    ds->desc.height = m.height;
    if (ds->load_colorspace == BTF_COLORSPACE_AUTO)
        ds->load_colorspace = m.colorspace;
    ds->views = btf__calloc(ds->a, (size_t)m.n_views, sizeof *ds->views);
    if (!ds->views) {
        btf__manifest_free(&m, ds->a);
        return oom(err, dir);
    }
    ds->n_views = m.n_views;
    for (int v = 0; v < m.n_views && res == BTF_OK; v++) {
        ds_view *view = &ds->views[v];
        view->dir = btf_direction_from_angles(m.view_angles[2 * v], m.view_angles[2 * v + 1]);
        view->lights = btf__calloc(ds->a, (size_t)m.n_lights, sizeof *view->lights);
        if (!view->lights) {
            res = oom(err, dir);
            break;
        }
        view->n_lights = m.n_lights;
        for (int l = 0; l < m.n_lights && res == BTF_OK; l++) {
            ds_light *li = &view->lights[l];
            li->dir = btf_direction_from_angles(m.light_angles[2 * l], m.light_angles[2 * l + 1]);
            char rel[64];
            static const char *const exts[] = {"png", "exr"};
            for (int e = 0; e < 2 && !li->path; e++) {
                snprintf(rel, sizeof rel, "v%03d/l%03d.%s", v, l, exts[e]);
                char *full = join(ds->a, dir, rel);
                if (!full) {
                    res = oom(err, dir);
                    break;
                }
                if (is_regular(full))
                    li->path = full;
                else
                    btf__free(ds->a, full);
            }
            if (res != BTF_OK || li->path)
                continue;
            snprintf(rel, sizeof rel, "v%03d/l%03d.png|exr", v, l);
            li->missing = btf__strdup(ds->a, rel);
            if (!li->missing || !list_push(ds->a, &ds->missing, rel))
                res = oom(err, dir);
        }
    }
    btf__manifest_free(&m, ds->a);
    return res;
}

/* ---- open / close -------------------------------------------------------- */

static void detect_sampling(btf_dataset *ds) {
    static const btf_sampling_kind kinds[] = {BTF_SAMPLING_UBO2003, BTF_SAMPLING_UBO2014};
    ds->desc.sampling = BTF_SAMPLING_CUSTOM;
    for (int k = 0; k < 2; k++) {
        btf_sampling s;
        if (btf_sampling_create(kinds[k], ds->a, &s, NULL) != BTF_OK)
            continue;
        bool match = s.count == ds->n_views;
        unsigned char *used = match ? btf__calloc(ds->a, (size_t)s.count, 1) : NULL;
        match = match && used;
        for (int v = 0; v < ds->n_views && match; v++) {
            int i = btf_sampling_find(&s, ds->views[v].dir.theta_deg, ds->views[v].dir.phi_deg,
                                      ANGLE_TOL_DEG);
            match = i >= 0 && !used[i];
            if (match)
                used[i] = 1;
        }
        btf__free(ds->a, used);
        btf_sampling_free(&s);
        if (match) {
            ds->desc.sampling = kinds[k];
            return;
        }
    }
}

/* skip_missing_lights: a light whose image is missing in a view is left out
 * of EVERY view (the views of a material share one light set), each named
 * in a warning; refused when a view would keep fewer than
 * BTF_DATASET_MIN_LIGHTS lights or fewer than half of those it lists. */
static btf_result skip_missing_lights(btf_dataset *ds, btf_error *err) {
    const float cos_tol = cosf(ANGLE_TOL_DEG * 3.14159265f / 180.0f);
    int *listed = btf__calloc(ds->a, (size_t)ds->n_views + 1, sizeof *listed);
    if (!listed)
        return oom(err, ds->path);
    for (int v = 0; v < ds->n_views; v++)
        listed[v] = ds->views[v].n_lights;
    btf_result res = BTF_OK;
    for (int v = 0; v < ds->n_views && res == BTF_OK; v++)
        for (int l = 0; l < ds->views[v].n_lights && res == BTF_OK;) {
            const ds_light *gone = &ds->views[v].lights[l];
            if (gone->path) {
                l++;
                continue;
            }
            btf_direction d = gone->dir; /* copied: the lights move below */
            char what[1200], where[32] = "";
            if (ds->n_views > 1)
                snprintf(where, sizeof where, ", view %d", v);
            snprintf(what, sizeof what, "%s (light theta %.1f, phi %.1f%s)",
                     gone->missing ? gone->missing : "?", (double)d.theta_deg, (double)d.phi_deg,
                     where);
            int copies = 0; /* images of that light in other views, left out too */
            for (int u = 0; u < ds->n_views; u++) {
                ds_view *view = &ds->views[u];
                int kept = 0;
                for (int k = 0; k < view->n_lights; k++) {
                    ds_light *x = &view->lights[k];
                    if (x->dir.x * d.x + x->dir.y * d.y + x->dir.z * d.z >= cos_tol) {
                        copies += x->path != NULL;
                        btf__free(ds->a, x->path);
                        btf__free(ds->a, x->missing);
                        continue;
                    }
                    view->lights[kept++] = *x;
                }
                view->n_lights = kept;
            }
            if (!list_push(ds->a, &ds->skipped, what))
                res = oom(err, ds->path);
            else if (copies > 0)
                warn(ds,
                     "skipping %s: the image is missing; left out of the %d other views that "
                     "have it, so that all keep one light set",
                     what, copies);
            else
                warn(ds, "skipping %s: the image is missing", what);
            l = 0; /* this view was compacted: look again from its start */
        }
    for (int v = 0; v < ds->n_views && res == BTF_OK && ds->skipped.count > 0; v++) {
        int kept = ds->views[v].n_lights;
        if (kept < BTF_DATASET_MIN_LIGHTS || 2 * kept < listed[v])
            res = btf__fail(err, BTF_ERROR_NOT_FOUND,
                            "%s: with the missing images skipped, view %d keeps %d of its %d "
                            "lights (first skipped: %s): too few to fit; at least %d and at "
                            "least half must remain",
                            ds->path, v, kept, listed[v], ds->skipped.items[0],
                            BTF_DATASET_MIN_LIGHTS);
    }
    btf__free(ds->a, listed);
    ds->desc.n_skipped = ds->skipped.count;
    return res;
}

/* ---- Bonn .btf file ------------------------------------------------------ */

/* Takes the directions and sizes from the file; there are no images, so
 * finish() does not run. */
static btf_result open_btf14(btf_dataset *ds, const char *path, btf_error *err) {
    btf_result res = btf__btf14_open(path, ds->a, &ds->btf14, err);
    if (res != BTF_OK)
        return res;
    const btf__btf14_info *fi = btf__btf14_get_info(ds->btf14);
    ds->views = btf__calloc(ds->a, (size_t)fi->n_views, sizeof *ds->views);
    if (!ds->views)
        return oom(err, path);
    ds->n_views = fi->n_views;
    for (int v = 0; v < fi->n_views; v++) {
        ds_view *view = &ds->views[v];
        view->dir = btf__btf14_view_dir(ds->btf14, v);
        view->lights = btf__calloc(ds->a, (size_t)fi->n_lights, sizeof *view->lights);
        if (!view->lights)
            return oom(err, path);
        view->n_lights = fi->n_lights;
        for (int l = 0; l < fi->n_lights; l++)
            view->lights[l].dir = btf__btf14_light_dir(ds->btf14, l);
    }
    btf_dataset_desc *d = &ds->desc;
    d->layout = BTF_LAYOUT_UBO2014;
    d->path = ds->path;
    d->width = fi->width;
    d->height = fi->height;
    d->n_views = fi->n_views;
    d->n_lights = fi->n_lights;
    d->n_images = fi->n_views * fi->n_lights;
    d->format = BTF_IMAGE_FORMAT_UNKNOWN;
    d->colorspace = BTF_COLORSPACE_LINEAR;
    detect_sampling(ds);
    int mv, ml;
    float off = btf__btf14_light_mismatch(ds->btf14, &mv, &ml);
    if (off > ANGLE_TOL_DEG)
        warn(ds,
             "the lights of file view %d differ from those of view 0 (light %d by %.2f deg); "
             "view 0's are used for every view, as by the reference reader",
             mv, ml, (double)off);
    /* UBO2014 only when the lights are too (detect_sampling looks at views) */
    char why[256];
    if (d->sampling != BTF_SAMPLING_UBO2003 &&
        !btf__btf14_check_ubo2014(ds->btf14, ANGLE_TOL_DEG, why, sizeof why)) {
        d->sampling = BTF_SAMPLING_CUSTOM;
        warn(ds, "the directions are not btfkit's UBO2014 sampling: %s", why);
    }
    return BTF_OK;
}

static btf_result finish(btf_dataset *ds, btf_error *err) {
    if (ds->n_views > 1)
        qsort(ds->views, (size_t)ds->n_views, sizeof *ds->views, cmp_view);
    const char *first = NULL;
    int max_lights = 0, images = 0;
    for (int v = 0; v < ds->n_views; v++) {
        ds_view *view = &ds->views[v];
        if (view->n_lights > 1)
            qsort(view->lights, (size_t)view->n_lights, sizeof *view->lights, cmp_light);
        if (view->n_lights > max_lights)
            max_lights = view->n_lights;
        for (int l = 0; l < view->n_lights; l++)
            if (view->lights[l].path) {
                images++;
                if (!first)
                    first = view->lights[l].path;
            }
    }
    if (!first)
        return btf__fail(err, BTF_ERROR_NOT_FOUND,
                         "%s: none of the %d images the dataset lists exists (first: %s)", ds->path,
                         ds->missing.count, ds->missing.count ? ds->missing.items[0] : "?");
    int w, h;
    btf_image_format fmt;
    btf_result res = btf_image_probe(first, &w, &h, &fmt, err);
    if (res != BTF_OK)
        return res;
    /* the image loader's limit, applied to the dataset before anything
     * (a material, the images of a view) is sized by it */
    if ((size_t)w * (size_t)h > ((size_t)1 << 28))
        return btf__fail(err, BTF_ERROR_LIMIT,
                         "%s: images of %d x %d pixels exceed the limit of %zu pixels an image",
                         first, w, h, (size_t)1 << 28);
    if (ds->desc.layout == BTF_LAYOUT_BTFKIT && (w != ds->desc.width || h != ds->desc.height))
        return btf__fail(err, BTF_ERROR_MISMATCH, "%s: %d x %d, but %s says %d x %d", first, w, h,
                         BTF_DATASET_MANIFEST, ds->desc.width, ds->desc.height);
    ds->first_image = first;
    ds->desc.width = w;
    ds->desc.height = h;
    ds->desc.format = fmt;
    ds->desc.n_views = ds->n_views;
    ds->desc.n_lights = max_lights;
    ds->desc.n_images = images;
    ds->desc.n_missing = ds->missing.count;
    ds->desc.path = ds->path;
    if (ds->load_colorspace != BTF_COLORSPACE_AUTO)
        ds->desc.colorspace = ds->load_colorspace;
    else
        ds->desc.colorspace =
            fmt == BTF_IMAGE_FORMAT_EXR ? BTF_COLORSPACE_LINEAR : BTF_COLORSPACE_SRGB;
    detect_sampling(ds);
    return BTF_OK;
}

btf_result btf_dataset_open(const btf_dataset_open_info *info, btf_dataset **out, btf_error *err) {
    if (!out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_dataset_open: out is NULL");
    *out = NULL;
    if (!info || !info->path || !info->path[0])
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_dataset_open: no path given");
    const char *path = info->path;
    struct stat st;
    if (stat(path, &st) != 0)
        return btf__fail(err, errno == ENOENT ? BTF_ERROR_NOT_FOUND : BTF_ERROR_IO, "%s: %s", path,
                         strerror(errno));

    btf_dataset *ds = btf__calloc(info->allocator, 1, sizeof *ds);
    if (!ds)
        return oom(err, path);
    if (info->allocator) {
        ds->allocator_copy = *info->allocator;
        ds->a = &ds->allocator_copy;
    }
    ds->budget = info->memory_budget ? info->memory_budget : DEFAULT_BUDGET;
    ds->threads = info->threads;
    ds->load_colorspace = info->colorspace;
    ds->path = btf__strdup(ds->a, path);
    if (!ds->path) {
        btf__free(info->allocator, ds);
        return oom(err, path);
    }

    btf_result res;
    if (S_ISREG(st.st_mode)) {
        if (ends_with_ci(path, ".lp")) {
            res = open_rti(ds, path, err);
        } else if (ends_with_ci(path, ".btf")) {
            res = open_btf14(ds, path, err);
        } else if (!strcmp(base_name(path), BTF_DATASET_MANIFEST)) {
            char *dir = btf__strdup(ds->a, path);
            res = dir ? BTF_OK : oom(err, path);
            if (dir) {
                char *slash = strrchr(dir, '/');
                if (slash)
                    *slash = '\0';
                else
                    strcpy(dir, ".");
                res = open_btfkit(ds, dir, err);
                btf__free(ds->a, dir);
            }
        } else {
            res = btf__fail(err, BTF_ERROR_FORMAT,
                            "%s: is a file; a dataset is a directory, an RTI .lp file, a Bonn "
                            ".btf file or a %s",
                            path, BTF_DATASET_MANIFEST);
        }
    } else if (S_ISDIR(st.st_mode)) {
        char *manifest = join(ds->a, path, BTF_DATASET_MANIFEST);
        str_list names;
        memset(&names, 0, sizeof names);
        res = manifest ? list_dir(ds->a, path, &names, err) : oom(err, path);
        if (res == BTF_OK && is_regular(manifest)) {
            res = open_btfkit(ds, path, err);
        } else if (res == BTF_OK) {
            int n_lp = 0;
            const char *lp = NULL;
            char others[512] = "";
            for (int i = 0; i < names.count; i++) {
                if (!ends_with_ci(names.items[i], ".lp"))
                    continue;
                if (n_lp++ == 0)
                    lp = names.items[i];
                else if (strlen(others) + strlen(names.items[i]) + 3 < sizeof others) {
                    strcat(others, ", ");
                    strcat(others, names.items[i]);
                }
            }
            if (n_lp > 1) {
                res = btf__fail(err, BTF_ERROR_FORMAT,
                                "%s: holds %d .lp light files (%s%s): pass the one to use", path,
                                n_lp, lp, others);
            } else if (n_lp == 1) {
                char *lp_path = join(ds->a, path, lp);
                res = lp_path ? open_rti(ds, lp_path, err) : oom(err, path);
                btf__free(ds->a, lp_path);
            } else {
                res = open_ubo(ds, path, err);
            }
        }
        list_free(ds->a, &names);
        btf__free(ds->a, manifest);
    } else {
        res = btf__fail(err, BTF_ERROR_FORMAT, "%s: neither a directory nor a regular file", path);
    }
    if (res == BTF_OK && info->skip_missing_lights && !ds->btf14)
        res = skip_missing_lights(ds, err);
    if (res == BTF_OK && !ds->btf14)
        res = finish(ds, err);
    if (res == BTF_OK && ds->warnings_dropped)
        warn(ds, "(%d more warnings)", ds->warnings_dropped);
    if (res != BTF_OK) {
        btf_dataset_close(ds);
        return res;
    }
    *out = ds;
    return BTF_OK;
}

void btf_dataset_close(btf_dataset *ds) {
    if (!ds)
        return;
    const btf_allocator *a = ds->a;
    for (int v = 0; v < ds->n_views; v++) {
        ds_view *view = &ds->views[v];
        if (!view->lights)
            continue;
        for (int l = 0; l < view->n_lights; l++) {
            btf__free(a, view->lights[l].path);
            btf__free(a, view->lights[l].missing);
        }
        btf__free(a, view->lights);
    }
    btf__free(a, ds->views);
    btf__btf14_close(ds->btf14);
    list_free(a, &ds->missing);
    list_free(a, &ds->skipped);
    list_free(a, &ds->warnings);
    btf__free(a, ds->path);
    /* The struct holds the allocator copy: take it out before freeing. */
    btf_allocator copy = ds->allocator_copy;
    btf__free(a ? &copy : NULL, ds);
}

/* ---- queries ------------------------------------------------------------- */

void btf_dataset_get_desc(const btf_dataset *ds, btf_dataset_desc *out) {
    *out = ds->desc;
}

const btf_direction *btf_dataset_view_dir(const btf_dataset *ds, int view) {
    if (!ds || view < 0 || view >= ds->n_views)
        return NULL;
    return &ds->views[view].dir;
}

int btf_dataset_light_count(const btf_dataset *ds, int view) {
    if (!ds || view < 0 || view >= ds->n_views)
        return 0;
    return ds->views[view].n_lights;
}

static const ds_light *light_at(const btf_dataset *ds, int view, int light) {
    if (!ds || view < 0 || view >= ds->n_views || light < 0 || light >= ds->views[view].n_lights)
        return NULL;
    return &ds->views[view].lights[light];
}

const btf_direction *btf_dataset_light_dir(const btf_dataset *ds, int view, int light) {
    const ds_light *l = light_at(ds, view, light);
    return l ? &l->dir : NULL;
}

const char *btf_dataset_image_path(const btf_dataset *ds, int view, int light) {
    const ds_light *l = light_at(ds, view, light);
    return l ? l->path : NULL;
}

const char *btf_dataset_missing_name(const btf_dataset *ds, int i) {
    if (!ds || i < 0 || i >= ds->missing.count)
        return NULL;
    return ds->missing.items[i];
}

const char *btf_dataset_skipped_light(const btf_dataset *ds, int i) {
    if (!ds || i < 0 || i >= ds->skipped.count)
        return NULL;
    return ds->skipped.items[i];
}

int btf_dataset_warning_count(const btf_dataset *ds) {
    return ds ? ds->warnings.count : 0;
}

const char *btf_dataset_container(const btf_dataset *ds) {
    return ds && ds->btf14 ? btf__btf14_description(ds->btf14) : NULL;
}

const char *btf_dataset_warning(const btf_dataset *ds, int i) {
    if (!ds || i < 0 || i >= ds->warnings.count)
        return NULL;
    return ds->warnings.items[i];
}

/* ---- loading ------------------------------------------------------------- */

btf_result btf__dataset_view_bytes(long long width, long long height, long long n_lights,
                                   size_t budget, size_t *bytes, btf_error *err) {
    if (width <= 0 || height <= 0 || n_lights <= 0)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "view of %lld x %lld texels and %lld lights: sizes must be positive",
                         width, height, n_lights);
    if (budget == 0)
        budget = DEFAULT_BUDGET;
    size_t samples, total, dirs;
    if ((unsigned long long)width > SIZE_MAX || (unsigned long long)height > SIZE_MAX ||
        (unsigned long long)n_lights > SIZE_MAX ||
        !btf__mul3_size((size_t)width, (size_t)height, 3, &samples) ||
        !btf__mul3_size(samples, (size_t)n_lights, sizeof(float), &total) ||
        !btf__mul_size((size_t)n_lights, sizeof(btf_direction), &dirs) || total > SIZE_MAX - dirs)
        return btf__fail(err, BTF_ERROR_LIMIT,
                         "view of %lld x %lld texels x 3 channels x %lld lights: the size "
                         "overflows",
                         width, height, n_lights);
    total += dirs;
    if (total > budget)
        return btf__fail(err, BTF_ERROR_LIMIT,
                         "view of %lld x %lld texels and %lld lights needs %.1f MiB, more than "
                         "the memory budget of %.1f MiB",
                         width, height, n_lights, (double)total / 1048576.0,
                         (double)budget / 1048576.0);
    *bytes = total;
    return BTF_OK;
}

void btf__transpose_block(const float *const *images, int count, size_t n_texels, int n_lights,
                          int first, float *dst) {
    /* One block of lights at a time: each (texel, channel) row receives
     * `count` contiguous floats (a cache line for 16), while the `count`
     * source images are read as sequential streams. Measured on 256x256 x
     * 81: as fast as texel tiling, and simpler. */
    const size_t n = n_texels * 3;
    for (size_t k = 0; k < n; k++) {
        float *d = dst + k * (size_t)n_lights + (size_t)first;
        for (int i = 0; i < count; i++)
            d[i] = images[i][k];
    }
}

static btf_result check_values(const char *path, const btf_image *img, btf_error *err) {
    size_t n = (size_t)img->width * (size_t)img->height * 3;
    for (size_t i = 0; i < n; i++) {
        float v = img->pixels[i];
        if (!(v >= 0.0f && v <= FLT_MAX)) {
            size_t px = i / 3;
            return btf__fail(err, BTF_ERROR_BAD_VALUE,
                             "%s: pixel (%zu, %zu) channel %zu is %g: values must be finite and "
                             "not negative",
                             path, px % (size_t)img->width, px / (size_t)img->width, i % 3,
                             (double)v);
        }
    }
    return BTF_OK;
}

/* Image buffers recycled across the blocks of one load, and by
 * btf_dataset_reload_view across the loads into one btf_view_data (its
 * cache): every image of a view has the same size, and handing a freed
 * buffer back to the next decode avoids the page faults of a fresh mapping
 * per image, which cost more than the transpose. Thread-safe, since decoders
 * run in parallel. */
#define POOL_SLOTS (2 * TRANSPOSE_BLOCK + 8)
#define POOL_ALIGN (sizeof(max_align_t) > 16 ? sizeof(max_align_t) : 16)

typedef struct buf_pool {
    const btf_allocator *a;
    pthread_mutex_t lock;
    void *slot[POOL_SLOTS]; /* free blocks, size stored in their header */
    int n;
} buf_pool;

static void *pool_alloc(void *user, size_t size) {
    buf_pool *p = user;
    pthread_mutex_lock(&p->lock);
    for (int i = 0; i < p->n; i++) {
        size_t *hdr = p->slot[i];
        if (*hdr == size) {
            p->slot[i] = p->slot[--p->n];
            pthread_mutex_unlock(&p->lock);
            return (char *)hdr + POOL_ALIGN;
        }
    }
    pthread_mutex_unlock(&p->lock);
    if (size > SIZE_MAX - POOL_ALIGN)
        return NULL;
    size_t *hdr = btf__alloc(p->a, size + POOL_ALIGN);
    if (!hdr)
        return NULL;
    *hdr = size;
    return (char *)hdr + POOL_ALIGN;
}

static void pool_free(void *user, void *ptr) {
    buf_pool *p = user;
    if (!ptr)
        return;
    void *hdr = (char *)ptr - POOL_ALIGN;
    pthread_mutex_lock(&p->lock);
    if (p->n < POOL_SLOTS) {
        p->slot[p->n++] = hdr;
        hdr = NULL;
    }
    pthread_mutex_unlock(&p->lock);
    if (hdr)
        btf__free(p->a, hdr);
}

static void pool_drain(buf_pool *p) {
    for (int i = 0; i < p->n; i++)
        btf__free(p->a, p->slot[i]);
    p->n = 0;
}

static void pool_release(buf_pool *p) {
    pool_drain(p);
    pthread_mutex_destroy(&p->lock);
}

struct btf_view_cache {
    buf_pool pool;           /* pool.a = &allocator */
    btf_allocator allocator; /* copy of the dataset's: the cache outlives no dataset */
};

static void cache_free(struct btf_view_cache *c) {
    if (!c)
        return;
    pool_release(&c->pool);
    btf_allocator a = c->allocator; /* outlives c */
    btf__free(&a, c);
}

static bool same_allocator(const btf_allocator *x, const btf_allocator *y) {
    return x->alloc == y->alloc && x->free == y->free && x->user == y->user;
}

typedef struct decode_job {
    const char *path;
    btf_image img;
    btf_result res;
    bool loaded;
    btf_error err;
} decode_job;

typedef struct decode_batch {
    const btf_dataset *ds;
    const btf_allocator *pool_alloc;
    decode_job *jobs;
    int count;
    atomic_int next; /* the next job to take */
} decode_batch;

static void decode_one(const decode_batch *b, decode_job *j) {
    const int w = b->ds->desc.width, h = b->ds->desc.height;
    int iw, ih;
    btf_image_format fmt;
    /* The header first, so that a wrong-sized image is reported as such and
     * a huge one is never decoded. */
    j->res = btf_image_probe(j->path, &iw, &ih, &fmt, &j->err);
    if (j->res == BTF_OK && (iw != w || ih != h))
        j->res = btf__fail(&j->err, BTF_ERROR_MISMATCH,
                           "%s: image is %d x %d, but the dataset's images are %d x %d "
                           "(first image: %s)",
                           j->path, iw, ih, w, h, b->ds->first_image);
    if (j->res != BTF_OK)
        return;
    btf_image_load_info li = {.path = j->path,
                              .colorspace = b->ds->load_colorspace,
                              .allocator = b->pool_alloc,
                              .max_pixels = (size_t)w * (size_t)h};
    j->res = btf_image_load(&li, &j->img, &j->err);
    if (j->res != BTF_OK)
        return;
    j->loaded = true;
    if (j->img.width != w || j->img.height != h)
        j->res = btf__fail(&j->err, BTF_ERROR_MISMATCH,
                           "%s: image is %d x %d, but the dataset's images are %d x %d", j->path,
                           j->img.width, j->img.height, w, h);
    else
        j->res = check_values(j->path, &j->img, &j->err);
}

static int decode_worker(void *arg, int worker, int workers) {
    (void)worker;
    (void)workers;
    decode_batch *b = arg;
    for (int i; (i = atomic_fetch_add(&b->next, 1)) < b->count;)
        decode_one(b, &b->jobs[i]);
    return 0;
}

/* Decodes the jobs on up to `threads` workers, the caller's thread among
 * them, each taking the next job left. */
static void decode_all(decode_batch *b, int threads) {
    atomic_init(&b->next, 0);
    btf__parallel_for(threads < b->count ? threads : b->count, decode_worker, b);
}

/* A view is tens of MiB written in strided passes; on 4 KiB pages its first
 * touch alone took longer than decoding its images (165 ms against 17 ms for
 * 64 MiB on 2 MiB pages, measured on the project's VM). Only a hint. */
static void advise_huge(void *p, size_t size) {
#if defined(MADV_HUGEPAGE)
    const uintptr_t huge = (uintptr_t)2 << 20;
    uintptr_t lo = ((uintptr_t)p + huge - 1) & ~(huge - 1);
    uintptr_t hi = ((uintptr_t)p + size) & ~(huge - 1);
    if (hi > lo)
        (void)madvise((void *)lo, hi - lo, MADV_HUGEPAGE);
#else
    (void)p;
    (void)size;
#endif
}

/* The dataset's thread count, at most a block's images; by default one per
 * online CPU, at most 8. */
static int decoder_threads(const btf_dataset *ds) {
    return btf__thread_count(ds->threads, ds->threads > 0 ? TRANSPOSE_BLOCK : 8);
}

/* A view of a .btf file: the buffers of load_view, filled by the factor
 * product (no images, no decoder threads, no cache). */
static btf_result load_view_btf14(const btf_dataset *ds, int view, btf_view_data *out, int reuse,
                                  btf_error *err) {
    const int w = ds->desc.width, h = ds->desc.height, n = ds->desc.n_lights;
    size_t bytes;
    btf_error why = {0};
    btf_result res = view >= 0 && view < ds->n_views
                         ? btf__dataset_view_bytes(w, h, n, ds->budget, &bytes, &why)
                         : btf__fail(&why, BTF_ERROR_INVALID_ARGUMENT,
                                     "view %d does not exist (%d views)", view, ds->n_views);
    const btf_allocator alloc = btf__allocator_copy(ds->a);
    bool keep = res == BTF_OK && reuse && out->samples && out->light_dirs && out->width == w &&
                out->height == h && out->n_lights == n && same_allocator(&out->allocator, &alloc);
    float *samples = keep ? out->samples : NULL;
    btf_direction *dirs = keep ? out->light_dirs : NULL;
    if (keep) { /* out's copies go, the buffers stay */
        out->samples = NULL;
        out->light_dirs = NULL;
    }
    if (reuse)
        btf_view_data_free(out);
    memset(out, 0, sizeof *out);
    out->allocator = alloc;
    if (res != BTF_OK)
        return btf__fail(err, res, "%s: %s", ds->path, why.message);
    out->samples = samples ? samples : btf__alloc(ds->a, bytes - (size_t)n * sizeof *dirs);
    out->light_dirs = dirs ? dirs : btf__calloc(ds->a, (size_t)n, sizeof *dirs);
    if (!out->samples || !out->light_dirs) {
        btf_view_data_free(out);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: view %d: cannot allocate %.1f MiB",
                         ds->path, view, (double)bytes / 1048576.0);
    }
    res = btf__btf14_read_view(ds->btf14, view, out->samples, ds->budget, err);
    if (res != BTF_OK) {
        btf_view_data_free(out);
        return res;
    }
    for (int l = 0; l < n; l++)
        out->light_dirs[l] = ds->views[view].lights[l].dir;
    out->view = view;
    out->width = w;
    out->height = h;
    out->n_lights = n;
    out->view_dir = ds->views[view].dir;
    return BTF_OK;
}

/* What load_view takes over from an earlier load of the same struct. */
typedef struct old_view_bufs {
    float *samples;
    btf_direction *dirs;
    size_t values;
    int lights;
    /* the cache goes with the struct's buffers: kept by a reload, released
     * with them on every failure */
    struct btf_view_cache *cache;
} old_view_bufs;

static void drop_old_bufs(const btf_allocator *a, old_view_bufs *old) {
    btf__free(a, old->samples);
    btf__free(a, old->dirs);
    cache_free(old->cache);
}

/* Empties out, keeping in *old what a reload can reuse. */
static void take_old_bufs(btf_view_data *out, int reuse, const btf_allocator *old_alloc,
                          const btf_allocator *new_alloc, old_view_bufs *old) {
    old->cache = reuse ? out->cache : NULL;
    if (reuse)
        out->cache = NULL;
    if (reuse && !same_allocator(old_alloc, new_alloc)) {
        /* loaded through another dataset's allocator: nothing to reuse */
        cache_free(old->cache);
        old->cache = NULL;
        btf_view_data_free(out);
    } else if (reuse && out->samples && out->light_dirs && out->width > 0 && out->height > 0 &&
               out->n_lights > 0) {
        old->samples = out->samples;
        old->dirs = out->light_dirs;
        old->values = (size_t)out->width * (size_t)out->height * 3 * (size_t)out->n_lights;
        old->lights = out->n_lights;
    } else if (reuse) {
        btf_view_data_free(out);
    }
    memset(out, 0, sizeof *out);
    out->allocator = *new_alloc;
}

/* The view's sample and light buffers: the old ones when they have the
 * right size, otherwise new ones. */
static btf_result view_buffers(const btf_dataset *ds, int view, btf_view_data *out,
                               old_view_bufs *old, int n, size_t bytes, btf_error *err) {
    const btf_allocator *a = ds->a;
    const size_t sample_bytes = bytes - (size_t)n * sizeof(btf_direction);
    if (old->samples && old->values * sizeof(float) == sample_bytes && old->lights == n) {
        out->samples = old->samples;
        out->light_dirs = old->dirs;
        return BTF_OK;
    }
    btf__free(a, old->samples);
    btf__free(a, old->dirs);
    if (old->cache) /* images of another size: its buffers would only sit there */
        pool_drain(&old->cache->pool);
    out->samples = btf__alloc(a, sample_bytes);
    out->light_dirs = btf__calloc(a, (size_t)n, sizeof *out->light_dirs);
    if (!out->samples || !out->light_dirs) {
        btf_view_data_free(out);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: view %d: cannot allocate %.1f MiB",
                         ds->path, view, (double)bytes / 1048576.0);
    }
    advise_huge(out->samples, sample_bytes);
    return BTF_OK;
}

/* The pool the decoded images come from: out's cache with reuse (created
 * here on a first load), otherwise *local, which the caller releases. */
static btf_result decode_pool(const btf_dataset *ds, int view, btf_view_data *out, int reuse,
                              buf_pool *local, buf_pool **pool, btf_error *err) {
    const btf_allocator *a = ds->a;
    if (reuse && !out->cache) {
        out->cache = btf__calloc(a, 1, sizeof *out->cache);
        if (!out->cache || pthread_mutex_init(&out->cache->pool.lock, NULL) != 0) {
            btf__free(a, out->cache);
            out->cache = NULL;
            btf_view_data_free(out);
            return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: view %d: cannot create a cache",
                             ds->path, view);
        }
        out->cache->allocator = out->allocator;
        out->cache->pool.a = &out->cache->allocator;
    }
    if (reuse) {
        *pool = &out->cache->pool;
    } else if (pthread_mutex_init(&local->lock, NULL) != 0) {
        btf_view_data_free(out);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: view %d: cannot create a mutex",
                         ds->path, view);
    }
    return BTF_OK;
}

/* Decodes the view's images block by block and transposes them into
 * samples. */
static btf_result decode_view_images(const btf_dataset *ds, const ds_view *v,
                                     const btf_allocator *pool_allocator, float *samples,
                                     btf_error *err) {
    const int n = v->n_lights;
    const size_t n_texels = (size_t)ds->desc.width * (size_t)ds->desc.height;
    const int threads = decoder_threads(ds);
    decode_job jobs[TRANSPOSE_BLOCK];
    const float *planes[TRANSPOSE_BLOCK];
    btf_result res = BTF_OK;
    for (int l0 = 0; l0 < n && res == BTF_OK; l0 += TRANSPOSE_BLOCK) {
        int count = n - l0 < TRANSPOSE_BLOCK ? n - l0 : TRANSPOSE_BLOCK;
        memset(jobs, 0, sizeof jobs);
        for (int i = 0; i < count; i++)
            jobs[i].path = v->lights[l0 + i].path;
        decode_batch batch = {.ds = ds, .pool_alloc = pool_allocator, .jobs = jobs, .count = count};
        decode_all(&batch, threads);
        /* the first failure in light order, so the message does not depend
         * on thread timing */
        for (int i = 0; i < count && res == BTF_OK; i++)
            if (jobs[i].res != BTF_OK) {
                res = jobs[i].res;
                if (err)
                    *err = jobs[i].err;
            }
        if (res == BTF_OK) {
            for (int i = 0; i < count; i++)
                planes[i] = jobs[i].img.pixels;
            btf__transpose_block(planes, count, n_texels, n, l0, samples);
        }
        for (int i = 0; i < count; i++)
            if (jobs[i].loaded)
                btf_image_free(&jobs[i].img);
    }
    return res;
}

/* reuse: out->samples / out->light_dirs of an earlier load, kept when they
 * have the size this view needs (its pages are already mapped and faulted
 * in, which for a 256 x 256 x 81 view costs more than decoding a light). */
static btf_result load_view(const btf_dataset *ds, int view, btf_view_data *out, int reuse,
                            btf_error *err) {
    if (ds && ds->btf14)
        return load_view_btf14(ds, view, out, reuse, err);
    old_view_bufs old = {0};
    btf_allocator none = {0};
    /* what the struct's buffers came from, and what the new ones come from */
    const btf_allocator old_alloc = reuse ? out->allocator : none;
    const btf_allocator new_alloc = btf__allocator_copy(ds ? ds->a : NULL);
    take_old_bufs(out, reuse, &old_alloc, &new_alloc, &old);
    if (!ds || view < 0 || view >= ds->n_views) {
        drop_old_bufs(&old_alloc, &old);
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: view %d does not exist (%d views)",
                         ds ? ds->path : "dataset", view, ds ? ds->n_views : 0);
    }
    const ds_view *v = &ds->views[view];
    const btf_allocator *a = ds->a;
    for (int l = 0; l < v->n_lights; l++)
        if (!v->lights[l].path) {
            drop_old_bufs(a, &old);
            return btf__fail(err, BTF_ERROR_NOT_FOUND,
                             "%s: view %d (theta %g, phi %g): image %s is missing (to fit the "
                             "images that exist, pass --skip-missing-lights)",
                             ds->path, view, (double)v->dir.theta_deg, (double)v->dir.phi_deg,
                             v->lights[l].missing ? v->lights[l].missing : "?");
        }
    const int w = ds->desc.width, h = ds->desc.height, n = v->n_lights;
    size_t bytes;
    btf_error why = {0};
    btf_result res = btf__dataset_view_bytes(w, h, n, ds->budget, &bytes, &why);
    if (res != BTF_OK) { /* say which dataset the limit applies to */
        drop_old_bufs(a, &old);
        return btf__fail(err, res, "%s: view %d: %s", ds->path, view, why.message);
    }
    res = view_buffers(ds, view, out, &old, n, bytes, err);
    if (res != BTF_OK)
        return res;
    out->cache = old.cache; /* from here on btf_view_data_free releases it */
    buf_pool local = {.a = a};
    buf_pool *pool = &local;
    res = decode_pool(ds, view, out, reuse, &local, &pool, err);
    if (res != BTF_OK)
        return res;
    const btf_allocator pool_allocator = {pool_alloc, pool_free, pool};
    res = decode_view_images(ds, v, &pool_allocator, out->samples, err);
    if (!reuse)
        pool_release(&local);
    if (res != BTF_OK) {
        btf_view_data_free(out);
        return res;
    }
    for (int l = 0; l < n; l++)
        out->light_dirs[l] = v->lights[l].dir;
    out->view = view;
    out->width = w;
    out->height = h;
    out->n_lights = n;
    out->view_dir = v->dir;
    return BTF_OK;
}

btf_result btf_dataset_load_view(const btf_dataset *ds, int view, btf_view_data *out,
                                 btf_error *err) {
    if (!out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_dataset_load_view: out is NULL");
    return load_view(ds, view, out, 0, err);
}

btf_result btf_dataset_reload_view(const btf_dataset *ds, int view, btf_view_data *data,
                                   btf_error *err) {
    if (!data)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_dataset_reload_view: data is NULL");
    return load_view(ds, view, data, 1, err);
}

void btf_view_data_free(btf_view_data *data) {
    if (!data)
        return;
    btf_allocator a = data->allocator;
    btf__free(&a, data->samples);
    btf__free(&a, data->light_dirs);
    cache_free(data->cache);
    memset(data, 0, sizeof *data);
}
