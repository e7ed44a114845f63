/* Parsers of the dataset layer, exposed so that tests and fuzz harnesses can
 * call them on raw strings and bytes without touching the file system. Not
 * installed. */
#ifndef BTF_DATASET_INTERNAL_H
#define BTF_DATASET_INTERNAL_H

#include "btf/btf_dataset.h"
#include "core/internal.h"

#include <stdbool.h>
#include <stddef.h>

/* ---- UBO2003 / UTIA file names ------------------------------------------ */

typedef enum btf__name_status {
    BTF__NAME_NO_MATCH = 0, /* not a UBO-style name at all (README.txt, plot.png) */
    BTF__NAME_OK,
    BTF__NAME_BAD, /* looks like "tl.._pl.._tv.._pv.." but cannot be read: `why` says why */
} btf__name_status;

typedef struct btf__ubo_name {
    float tl, pl, tv, pv; /* degrees; phi normalised to [0, 360) */
    int index;            /* the optional numeric prefix ("00012 tl..."), -1 when absent */
    bool spaces;          /* at least one separator was a space */
    btf_image_format format;
} btf__ubo_name;

/* Parses a file name (no directory part) such as "tl015_pl000_tv015_pv120.png",
 * "00012 tl015 pl000 tv015 pv120.jpg" or "tv000_pv000_tl000_pl000.exr": four
 * tokens tl/pl/tv/pv with a number each, in any order, separated by '_' or ' ',
 * an optional leading 1-6 digit index, and an image extension. Numbers are
 * digits with an optional fraction ("023.5"); theta must lie in [0, 90]. */
btf__name_status btf__parse_ubo_name(const char *name, btf__ubo_name *out, char *why,
                                     size_t why_cap);

/* Parses a per-view folder name "tv030_pv030" (or with a space). */
btf__name_status btf__parse_view_folder(const char *name, float *tv, float *pv, char *why,
                                        size_t why_cap);

/* ---- RTI light position files (.lp) -------------------------------------- */

typedef struct btf__lp_entry {
    char *file; /* as written, relative to the .lp's folder */
    float x, y, z;
    int line; /* 1-based line number in the file */
} btf__lp_entry;

typedef struct btf__lp {
    int declared; /* the count on the first line, -1 when the file has none */
    int count;    /* entries actually listed */
    btf__lp_entry *entries;
} btf__lp;

/* Parses .lp text of `len` bytes (need not be NUL-terminated). Blank lines,
 * trailing spaces, CRLF and a missing final newline are accepted; a file
 * name may contain spaces (the last three fields are the vector). The
 * vectors are kept as written (not normalised). `name` is used in messages. */
btf_result btf__lp_parse(const char *text, size_t len, const char *name,
                         const btf_allocator *allocator, btf__lp *out, btf_error *err);
void btf__lp_free(btf__lp *lp, const btf_allocator *allocator);

/* ---- btfkit manifest (btfkit-dataset.txt) -------------------------------- */

typedef struct btf__manifest {
    int version;
    int width, height;
    btf_colorspace colorspace; /* AUTO when the manifest does not say */
    int n_views, n_lights;
    float *view_angles;  /* n_views x (theta, phi), indexed by V */
    float *light_angles; /* n_lights x (theta, phi), indexed by L */
    char material[64];
    long long seed; /* -1 when absent */
} btf__manifest;

btf_result btf__manifest_parse(const char *text, size_t len, const char *name,
                               const btf_allocator *allocator, btf__manifest *out, btf_error *err);
void btf__manifest_free(btf__manifest *m, const btf_allocator *allocator);

/* ---- sizes --------------------------------------------------------------- */

/* Bytes one loaded view of width x height texels and n_lights lights takes
 * (samples plus light directions), overflow-checked; BTF_ERROR_LIMIT when it
 * overflows or exceeds `budget` (0: the 8 GiB default). */
btf_result btf__dataset_view_bytes(long long width, long long height, long long n_lights,
                                   size_t budget, size_t *bytes, btf_error *err);

/* Transposes `count` interleaved RGB images (n_texels x 3 floats each) into
 * the texel-major layout dst[(t*3 + c)*n_lights + first + i], in blocks so
 * that both sides stay in cache. */
void btf__transpose_block(const float *const *images, int count, size_t n_texels, int n_lights,
                          int first, float *dst);

#endif /* BTF_DATASET_INTERNAL_H */
