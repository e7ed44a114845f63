/* What the codecs share: transfer-function tables and the size checks and
 * allocation of decoded and written images. Depends on nothing of the front
 * end (image.c), which calls the codecs. */
#include "image/image_internal.h"

#include <math.h>
#include <stdio.h>
#include <sys/stat.h>
#include <stdint.h>

/* ---- transfer functions ---------------------------------------------- */

/* Double precision so that the tables are correctly rounded floats. */
static double transfer_decode(btf_colorspace cs, double v) {
    switch (cs) {
    case BTF_COLORSPACE_SRGB:
        return v <= 0.04045 ? v / 12.92 : pow((v + 0.055) / 1.055, 2.4);
    case BTF_COLORSPACE_GAMMA22:
        return pow(v, 2.2);
    case BTF_COLORSPACE_LINEAR:
    case BTF_COLORSPACE_AUTO:
        break;
    }
    return v;
}

void btf__transfer_table8(btf_colorspace cs, float table[256]) {
    for (int k = 0; k < 256; k++)
        table[k] = (float)transfer_decode(cs, k / 255.0);
}

void btf__transfer_nodes16(btf_colorspace cs, float nodes[BTF__TRANSFER16_NODES]) {
    for (int i = 0; i < BTF__TRANSFER16_NODES; i++)
        nodes[i] = (float)transfer_decode(cs, (double)(i * BTF__TRANSFER16_STEP) / 65535.0);
}

float btf__transfer_encode(btf_colorspace cs, float v) {
    if (!(v > 0.0f)) /* also NaN */
        return 0.0f;
    if (v >= 1.0f)
        return 1.0f;
    switch (cs) {
    case BTF_COLORSPACE_LINEAR:
        return v;
    case BTF_COLORSPACE_GAMMA22:
        return powf(v, 1.0f / 2.2f);
    case BTF_COLORSPACE_SRGB:
    case BTF_COLORSPACE_AUTO:
        break;
    }
    return btf_linear_to_srgb(v);
}

/* ---- shared checks ------------------------------------------------------ */

btf_result btf__image_check_plausible(const char *path, FILE *f, const char *format, int width,
                                      int height, double raw_bytes, double max_ratio,
                                      btf_error *err) {
    struct stat st;
    if (fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode))
        return BTF_OK;
    double can = (double)st.st_size * max_ratio + 65536.0;
    if (raw_bytes <= can)
        return BTF_OK;
    return btf__fail(err, BTF_ERROR_FORMAT,
                     "%s: the %s header claims %dx%d pixels, more than the file's %lld bytes can "
                     "hold (truncated or damaged)",
                     path, format, width, height, (long long)st.st_size);
}

btf_result btf__image_alloc(const char *path, int width, int height, size_t max_pixels,
                            const btf_allocator *a, bool zeroed, btf_image *out, btf_error *err) {
    if (width <= 0 || height <= 0)
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: invalid image size %dx%d", path, width,
                         height);
    size_t pixels, count;
    if (!btf__mul_size((size_t)width, (size_t)height, &pixels) || pixels > max_pixels)
        return btf__fail(err, BTF_ERROR_LIMIT,
                         "%s: image of %dx%d pixels exceeds the limit of %zu pixels", path, width,
                         height, max_pixels);
    if (!btf__mul3_size(pixels, 3, sizeof(float), &count))
        return btf__fail(err, BTF_ERROR_LIMIT, "%s: image of %dx%d pixels is too large", path,
                         width, height);
    out->allocator = btf__allocator_copy(a);
    float *p = zeroed ? btf__calloc(a, pixels * 3, sizeof(float)) : btf__alloc(a, count);
    if (!p)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                         "%s: cannot allocate %zu bytes for a %dx%d image", path, count, width,
                         height);
    out->pixels = p;
    out->width = width;
    out->height = height;
    return BTF_OK;
}

btf_result btf__image_check_write(const btf_image_write_info *info, const char *writer,
                                  size_t *count, btf_error *err) {
    if (!info || !info->path || !info->path[0])
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s writer: no output path given",
                         writer);
    if (info->width <= 0 || info->height <= 0)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: invalid image size %dx%d",
                         info->path, info->width, info->height);
    if (info->channels != 1 && info->channels != 3)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: %d channels given, the %s writer takes 1 (gray) or 3 (RGB)",
                         info->path, info->channels, writer);
    if (!info->pixels)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: no pixels given", info->path);
    if (!btf__mul3_size((size_t)info->width, (size_t)info->height, (size_t)info->channels, count) ||
        *count > SIZE_MAX / sizeof(float))
        return btf__fail(err, BTF_ERROR_LIMIT, "%s: image of %dx%d pixels is too large", info->path,
                         info->width, info->height);
    return BTF_OK;
}

btf__decode_request btf__decode_load(FILE *f, const char *path, btf_colorspace cs,
                                     size_t max_pixels, const btf_allocator *a, btf_image *out,
                                     btf_error *err) {
    btf__decode_request q = {
        .f = f, .path = path, .a = a, .cs = cs, .max_pixels = max_pixels, .out = out, .err = err};
    return q;
}

btf__decode_request btf__decode_probe(FILE *f, const char *path, btf_error *err) {
    btf__decode_request q = {.f = f, .path = path, .header_only = true, .err = err};
    return q;
}

btf_result btf__decode_finish(const btf__decode_request *q, btf_result res) {
    if (res != BTF_OK && q->out) {
        btf__free(q->a, q->out->pixels);
        q->out->pixels = NULL;
    }
    return res;
}

btf_result btf__decode_size(const btf__decode_request *q, btf_result res, int *width, int *height) {
    if (res == BTF_OK) {
        *width = q->width;
        *height = q->height;
    }
    return res;
}
