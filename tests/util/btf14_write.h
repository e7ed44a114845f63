/* A writer of the Bonn BTF database `.btf` container for the tests: small
 * files of every variant the reader takes (!DFMF08FC / !FMF12FCE / !FMF06FC,
 * with and without rotations, half / float / double, colour model 0 / 11,
 * dynamic range reduction), built from known factors, with the offset of
 * every section recorded so that tests can truncate or patch the file there.
 * The layout is docs/ubo2014.md; this is written from that description, not
 * from the reader's code. */
#ifndef BTF_TEST_BTF14_WRITE_H
#define BTF_TEST_BTF14_WRITE_H

#include <stddef.h>
#include <stdint.h>

typedef enum btf_test_btf14_kind {
    BTF_TEST_DFMF = 0, /* !DFMF08FC */
    BTF_TEST_FMF1,     /* !FMF12FCE */
    BTF_TEST_FMF0,     /* !FMF06FC */
} btf_test_btf14_kind;

typedef struct btf_test_btf14 {
    btf_test_btf14_kind kind;
    int rotations;   /* -1: no 'R' after the signature; else that many matrices */
    int version;     /* common header version 1..4 */
    int scalar_size; /* 2, 4 or 8, every channel */
    int color_model; /* DFMF: 0 or 11 */
    int ext_version; /* FMF1: extended header version 0..2 */
    int drr;         /* FMF1 with ext_version >= 1: the flag */
    int n_views, n_lights, width, height;
    const float *view_angles;  /* n_views x (theta, phi), radians, file order */
    const float *light_angles; /* n_lights x (theta, phi), radians; every view lists them */
    int components[3];         /* DFMF: per channel; FMF: components[0] */
    /* The factors. DFMF: u[c] is (n_views * n_lights) x components[c], row
     * view * n_lights + light; sxv[c] is (width * height) x components[c].
     * FMF: u[0] is (n_views * n_lights * 3) x k, row (view * n_lights +
     * light) * 3 + c; sxv[0] is (width * height) x k. The writer rounds each
     * value to the scalar type and stores the rounded value back, so that the
     * test knows what the file holds. */
    double *u[3], *sxv[3];
} btf_test_btf14;

#define BTF_TEST_BTF14_MARKS 64

typedef struct btf_test_bytes {
    uint8_t *data;
    size_t size, cap;
    int n_marks;
    size_t mark[BTF_TEST_BTF14_MARKS]; /* offset where each section starts */
    char mark_name[BTF_TEST_BTF14_MARKS][40];
} btf_test_bytes;

/* Builds the file in memory; 0 on success. */
int btf_test_btf14_build(btf_test_btf14 *spec, btf_test_bytes *out);
void btf_test_bytes_free(btf_test_bytes *b);
/* Offset of the section named `name`, or (size_t)-1. */
size_t btf_test_bytes_mark(const btf_test_bytes *b, const char *name);
/* Overwrites 4 bytes at `off` with v, little-endian. */
void btf_test_bytes_put_u32(btf_test_bytes *b, size_t off, uint32_t v);

/* What the reader should give for file view fv, file light fl, texel (x, y)
 * counted from the top of the image (the file's column (height-1-y)*width+x):
 * the dot products in double, then the colour model and the dynamic range
 * reduction, then negatives set to 0. */
void btf_test_btf14_value(const btf_test_btf14 *spec, int fv, int fl, int x, int y, double rgb[3]);

/* Fills spec's factors (malloc'd; free with btf_test_btf14_free) with
 * deterministic values in [lo, hi] exactly representable as halves. */
void btf_test_btf14_random(btf_test_btf14 *spec, uint64_t seed, double lo, double hi);
void btf_test_btf14_free(btf_test_btf14 *spec);

#endif /* BTF_TEST_BTF14_WRITE_H */
