/* Pieces shared by the image codecs (image.c, image_png.c, image_jpeg.c,
 * image_exr.c). Not installed. */
#ifndef BTF_IMAGE_INTERNAL_H
#define BTF_IMAGE_INTERNAL_H

#include "btf/btf_image.h"
#include "core/internal.h"

#include <stdio.h>

/* 16-bit codes are decoded by linear interpolation between exact values at
 * every 15th code: 65535 = 15 * 4369, so codes 0 and 65535 fall on nodes and
 * the interpolation error of the smooth transfer curves stays below 3e-8,
 * under float resolution near 1. Building 4370 nodes per call costs far less
 * than the 65536 powers of a full table, and the nodes fit on the stack. */
#define BTF__TRANSFER16_STEP  15
#define BTF__TRANSFER16_NODES (65535 / BTF__TRANSFER16_STEP + 1)

/* Exact decode of code/255 for every 8-bit code. cs must not be AUTO. */
void btf__transfer_table8(btf_colorspace cs, float table[256]);
/* Nodes for btf__transfer_decode16. cs must not be AUTO. */
void btf__transfer_nodes16(btf_colorspace cs, float nodes[BTF__TRANSFER16_NODES]);

static inline float btf__transfer_decode16(const float *nodes, unsigned code) {
    unsigned i = code / BTF__TRANSFER16_STEP;
    unsigned r = code - i * BTF__TRANSFER16_STEP;
    if (r == 0)
        return nodes[i];
    float a = nodes[i];
    return a + (nodes[i + 1] - a) * ((float)r * (1.0f / BTF__TRANSFER16_STEP));
}

/* Decodes one row of 8-bit samples with `nch` samples a pixel, of which the
 * first `color` (1 or 3) are colour, into w linear RGB pixels. */
static inline void btf__convert_row8(const unsigned char *src, int nch, int color, int w,
                                     const float *lut, float *dst) {
    if (color == 3) {
        for (int x = 0; x < w; x++, src += nch, dst += 3) {
            dst[0] = lut[src[0]];
            dst[1] = lut[src[1]];
            dst[2] = lut[src[2]];
        }
    } else {
        for (int x = 0; x < w; x++, src += nch, dst += 3) {
            float v = lut[src[0]];
            dst[0] = v;
            dst[1] = v;
            dst[2] = v;
        }
    }
}

/* Encodes a linear value for an integer file: clamps to [0,1], NaN to 0. */
float btf__transfer_encode(btf_colorspace cs, float v);

/* Checks the size against the budget, then allocates out->pixels
 * (width*height*3 floats) through `a` and sets width and height. */
btf_result btf__image_alloc(const char *path, int width, int height, size_t max_pixels,
                            const btf_allocator *a, bool zeroed, btf_image *out, btf_error *err);

/* A header whose size the file could not hold: `raw_bytes` of decoded data
 * from a file of fstat(f) bytes at a compression ratio of at most
 * `max_ratio` (deflate's is 1032). Refused before anything is allocated or
 * decoded (a 69-byte PNG claiming 16384x16384 took 65 s and 15.7 GB to fail). */
btf_result btf__image_check_plausible(const char *path, FILE *f, const char *format, int width,
                                      int height, double raw_bytes, double max_ratio,
                                      btf_error *err);

/* Common argument checks of the writers; *count receives width*height*channels. */
btf_result btf__image_check_write(const btf_image_write_info *info, const char *writer,
                                  size_t *count, btf_error *err);

/* Decoders. `f` is open at offset 0; `out` is zeroed and on failure is left
 * with pixels == NULL (the decoder frees what it allocated). */
btf_result btf__png_load(FILE *f, const char *path, btf_colorspace cs, size_t max_pixels,
                         const btf_allocator *a, btf_image *out, btf_error *err);
btf_result btf__jpeg_load(FILE *f, const char *path, btf_colorspace cs, size_t max_pixels,
                          const btf_allocator *a, btf_image *out, btf_error *err);
btf_result btf__exr_load(FILE *f, const char *path, size_t max_pixels, const btf_allocator *a,
                         btf_image *out, btf_error *err);

/* What a PNG or JPEG decode is asked for and where it reports: the file, the
 * requested colour space (AUTO: resolved from the file), the pixel limit and
 * allocator, header_only for a probe; the decoder fills width and height
 * (and out, unless header_only). */
typedef struct btf__decode_request {
    FILE *f;
    const char *path;
    const btf_allocator *a;
    btf_colorspace cs;
    size_t max_pixels;
    bool header_only;
    int width, height;
    btf_image *out;
    btf_error *err;
} btf__decode_request;

/* The request of a load and of a probe. */
btf__decode_request btf__decode_load(FILE *f, const char *path, btf_colorspace cs,
                                     size_t max_pixels, const btf_allocator *a, btf_image *out,
                                     btf_error *err);
btf__decode_request btf__decode_probe(FILE *f, const char *path, btf_error *err);
/* The end of a decode that returned `res`: on failure the pixels it
 * allocated are freed (out->pixels NULL). Returns res. */
btf_result btf__decode_finish(const btf__decode_request *q, btf_result res);
/* The end of a probe: the size into *width, *height when res is BTF_OK. */
btf_result btf__decode_size(const btf__decode_request *q, btf_result res, int *width, int *height);

btf_result btf__png_probe(FILE *f, const char *path, int *width, int *height, btf_error *err);
btf_result btf__jpeg_probe(FILE *f, const char *path, int *width, int *height, btf_error *err);
btf_result btf__exr_probe(FILE *f, const char *path, int *width, int *height, btf_error *err);

#endif /* BTF_IMAGE_INTERNAL_H */
