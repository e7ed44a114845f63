/* PNG through libpng. libpng reports errors by longjmp: every piece of state
 * that must survive the jump (the libpng structs, buffers, the stream) lives
 * in a struct reached through a pointer, and setjmp sits in a small function
 * with no locals of its own, so nothing the cleanup reads can be clobbered. */
#include "image/image_internal.h"

#include <errno.h>
#include <limits.h>
#include <png.h>
#include <setjmp.h>
#include <stdlib.h>
#include <math.h>
#include <string.h>

typedef struct png_reader {
    jmp_buf jmp;
    char msg[256];
    png_structp png;
    png_infop info;
    unsigned char *buf;    /* one row, or the whole image when interlaced */
    unsigned char **rows;  /* row pointers into buf when interlaced */
    btf__decode_request q; /* the call: file, options, outputs */
} png_reader;

static void png_on_error(png_structp png, png_const_charp msg) {
    png_reader *r = png_get_error_ptr(png);
    snprintf(r->msg, sizeof r->msg, "%s", msg ? msg : "unknown libpng error");
    longjmp(r->jmp, 1);
}

/* libpng prints warnings by default; a library must stay quiet. The damage
 * that matters (bad CRC in critical chunks, missing data) arrives as errors. */
static void png_on_warning(png_structp png, png_const_charp msg) {
    (void)png;
    (void)msg;
}

static void png_read_cb(png_structp png, png_bytep data, size_t len) {
    png_reader *r = png_get_io_ptr(png);
    if (fread(data, 1, len, r->q.f) != len) {
        if (ferror(r->q.f))
            png_error(png, "read error");
        png_error(png, "unexpected end of file (truncated?)");
    }
}

static void convert_row16(const unsigned char *src, int nch, int color, int w, const float *nodes,
                          float *dst) {
    int step = 2 * nch;
    if (color == 3) {
        for (int x = 0; x < w; x++, src += step, dst += 3) {
            dst[0] = btf__transfer_decode16(nodes, (unsigned)src[0] << 8 | src[1]);
            dst[1] = btf__transfer_decode16(nodes, (unsigned)src[2] << 8 | src[3]);
            dst[2] = btf__transfer_decode16(nodes, (unsigned)src[4] << 8 | src[5]);
        }
    } else {
        for (int x = 0; x < w; x++, src += step, dst += 3) {
            float v = btf__transfer_decode16(nodes, (unsigned)src[0] << 8 | src[1]);
            dst[0] = v;
            dst[1] = v;
            dst[2] = v;
        }
    }
}

/* AUTO follows the file where it is explicit: an sRGB chunk, or a gAMA of
 * 1.0 that declares linear data (what btf_image_write_png writes for
 * LINEAR); anything else is taken as sRGB. */
static btf_colorspace png_resolve_colorspace(png_reader *r) {
    if (r->q.cs != BTF_COLORSPACE_AUTO)
        return r->q.cs;
    if (png_get_valid(r->png, r->info, PNG_INFO_sRGB))
        return BTF_COLORSPACE_SRGB;
    png_fixed_point gamma;
    if (png_get_gAMA_fixed(r->png, r->info, &gamma) && gamma >= 99000 && gamma <= 101000)
        return BTF_COLORSPACE_LINEAR;
    return BTF_COLORSPACE_SRGB;
}

static btf_result png_read_body(png_reader *r) {
    r->png = png_create_read_struct(PNG_LIBPNG_VER_STRING, r, png_on_error, png_on_warning);
    if (!r->png)
        return btf__fail(r->q.err, BTF_ERROR_OUT_OF_MEMORY, "%s: cannot create a PNG reader",
                         r->q.path);
    r->info = png_create_info_struct(r->png);
    if (!r->info)
        return btf__fail(r->q.err, BTF_ERROR_OUT_OF_MEMORY, "%s: cannot create a PNG reader",
                         r->q.path);
    png_set_read_fn(r->png, r, png_read_cb);
    png_read_info(r->png, r->info);

    png_uint_32 w, h;
    int depth, ctype, interlace;
    png_get_IHDR(r->png, r->info, &w, &h, &depth, &ctype, &interlace, NULL, NULL);
    if (w > INT_MAX || h > INT_MAX)
        return btf__fail(r->q.err, BTF_ERROR_LIMIT, "%s: PNG of %lux%lu pixels is too large",
                         r->q.path, (unsigned long)w, (unsigned long)h);
    r->q.width = (int)w;
    r->q.height = (int)h;
    /* deflate packs at most 1032:1; each row has a filter byte */
    int chans = ctype == PNG_COLOR_TYPE_GRAY || ctype == PNG_COLOR_TYPE_PALETTE ? 1
                : ctype == PNG_COLOR_TYPE_GRAY_ALPHA                            ? 2
                : ctype == PNG_COLOR_TYPE_RGB                                   ? 3
                                                                                : 4;
    double raw = (double)h * (1.0 + ceil((double)w * chans * depth / 8.0));
    /* (past the pixel limit the size is refused as such, BTF_ERROR_LIMIT) */
    if ((double)w * h <= (double)(r->q.max_pixels ? r->q.max_pixels : (size_t)1 << 28)) {
        btf_result pr = btf__image_check_plausible(r->q.path, r->q.f, "PNG", r->q.width,
                                                   r->q.height, raw, 1032.0, r->q.err);
        if (pr != BTF_OK)
            return pr;
    }
    if (r->q.header_only)
        return BTF_OK;

    btf_colorspace cs = png_resolve_colorspace(r);
    btf_result res = btf__image_alloc(r->q.path, r->q.width, r->q.height, r->q.max_pixels, r->q.a,
                                      false, r->q.out, r->q.err);
    if (res != BTF_OK)
        return res;

    if (ctype == PNG_COLOR_TYPE_PALETTE)
        png_set_palette_to_rgb(r->png);
    if ((ctype & PNG_COLOR_MASK_COLOR) == 0 && depth < 8)
        png_set_expand_gray_1_2_4_to_8(r->png);
    int passes = png_set_interlace_handling(r->png);
    png_read_update_info(r->png, r->info);

    /* Alpha (from the file or from tRNS expansion) is skipped while
     * converting rather than stripped by libpng: whatever layout the
     * transforms produce, the channel count tells where colour is. */
    int nch = png_get_channels(r->png, r->info);
    int out_depth = png_get_bit_depth(r->png, r->info);
    size_t rowbytes = png_get_rowbytes(r->png, r->info);
    if (nch < 1 || nch > 4 || (out_depth != 8 && out_depth != 16) ||
        rowbytes != (size_t)w * (size_t)nch * (size_t)(out_depth / 8))
        return btf__fail(r->q.err, BTF_ERROR_FORMAT, "%s: unsupported PNG layout", r->q.path);
    int color = nch >= 3 ? 3 : 1;

    float lut8[256];
    float nodes16[BTF__TRANSFER16_NODES];
    if (out_depth == 8)
        btf__transfer_table8(cs, lut8);
    else
        btf__transfer_nodes16(cs, nodes16);

    float *dst = r->q.out->pixels;
    size_t dst_row = (size_t)w * 3;
    if (passes > 1) {
        size_t total;
        if (!btf__mul_size(rowbytes, h, &total))
            return btf__fail(r->q.err, BTF_ERROR_LIMIT, "%s: PNG too large", r->q.path);
        r->buf = btf__alloc(r->q.a, total);
        r->rows = btf__calloc(r->q.a, h, sizeof *r->rows);
        if (!r->buf || !r->rows)
            return btf__fail(r->q.err, BTF_ERROR_OUT_OF_MEMORY,
                             "%s: cannot allocate the interlaced PNG buffer", r->q.path);
        for (png_uint_32 y = 0; y < h; y++)
            r->rows[y] = r->buf + (size_t)y * rowbytes;
        png_read_image(r->png, r->rows);
        for (png_uint_32 y = 0; y < h; y++, dst += dst_row) {
            if (out_depth == 8)
                btf__convert_row8(r->rows[y], nch, color, (int)w, lut8, dst);
            else
                convert_row16(r->rows[y], nch, color, (int)w, nodes16, dst);
        }
    } else {
        r->buf = btf__alloc(r->q.a, rowbytes);
        if (!r->buf)
            return btf__fail(r->q.err, BTF_ERROR_OUT_OF_MEMORY, "%s: cannot allocate a PNG row",
                             r->q.path);
        for (png_uint_32 y = 0; y < h; y++, dst += dst_row) {
            png_read_row(r->png, r->buf, NULL);
            if (out_depth == 8)
                btf__convert_row8(r->buf, nch, color, (int)w, lut8, dst);
            else
                convert_row16(r->buf, nch, color, (int)w, nodes16, dst);
        }
    }
    /* Reads up to IEND, so that a file cut after its image data is refused
     * like any other truncated file. */
    png_read_end(r->png, NULL);
    r->q.out->colorspace = cs;
    r->q.out->bits = out_depth;
    return BTF_OK;
}

static btf_result png_read_guarded(png_reader *r) {
    if (setjmp(r->jmp))
        return btf__fail(r->q.err, BTF_ERROR_FORMAT, "%s: corrupt or truncated PNG: %s", r->q.path,
                         r->msg);
    return png_read_body(r);
}

static btf_result png_read(png_reader *r) {
    btf_result res = png_read_guarded(r);
    if (r->png)
        png_destroy_read_struct(&r->png, r->info ? &r->info : NULL, NULL);
    btf__free(r->q.a, r->rows);
    btf__free(r->q.a, r->buf);
    return btf__decode_finish(&r->q, res);
}

btf_result btf__png_load(FILE *f, const char *path, btf_colorspace cs, size_t max_pixels,
                         const btf_allocator *a, btf_image *out, btf_error *err) {
    png_reader r;
    memset(&r, 0, sizeof r);
    r.q = btf__decode_load(f, path, cs, max_pixels, a, out, err);
    return png_read(&r);
}

btf_result btf__png_probe(FILE *f, const char *path, int *width, int *height, btf_error *err) {
    png_reader r;
    memset(&r, 0, sizeof r);
    r.q = btf__decode_probe(f, path, err);
    return btf__decode_size(&r.q, png_read(&r), width, height);
}

/* ---- writer ---------------------------------------------------------------- */

typedef struct png_writer {
    jmp_buf jmp;
    char msg[256];
    png_structp png;
    png_infop info;
    FILE *f;
    unsigned char *row;
    const btf_image_write_info *wi;
    btf_colorspace cs;
    int bits;
    btf_error *err;
} png_writer;

static void png_write_cb(png_structp png, png_bytep data, size_t len) {
    png_writer *w = png_get_io_ptr(png);
    if (fwrite(data, 1, len, w->f) != len)
        png_error(png, strerror(errno));
}

static void png_flush_cb(png_structp png) {
    png_writer *w = png_get_io_ptr(png);
    if (fflush(w->f) != 0)
        png_error(png, strerror(errno));
}

static void png_on_write_error(png_structp png, png_const_charp msg) {
    png_writer *w = png_get_error_ptr(png);
    snprintf(w->msg, sizeof w->msg, "%s", msg ? msg : "unknown libpng error");
    longjmp(w->jmp, 1);
}

static btf_result png_write_body(png_writer *w) {
    const btf_image_write_info *wi = w->wi;
    w->png = png_create_write_struct(PNG_LIBPNG_VER_STRING, w, png_on_write_error, png_on_warning);
    if (!w->png)
        return btf__fail(w->err, BTF_ERROR_OUT_OF_MEMORY, "%s: cannot create a PNG writer",
                         wi->path);
    w->info = png_create_info_struct(w->png);
    if (!w->info)
        return btf__fail(w->err, BTF_ERROR_OUT_OF_MEMORY, "%s: cannot create a PNG writer",
                         wi->path);
    png_set_write_fn(w->png, w, png_write_cb, png_flush_cb);
    int ctype = wi->channels == 1 ? PNG_COLOR_TYPE_GRAY : PNG_COLOR_TYPE_RGB;
    png_set_IHDR(w->png, w->info, (png_uint_32)wi->width, (png_uint_32)wi->height, w->bits, ctype,
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    /* Tag the transfer function so that other tools (and AUTO here) read
     * the values back as they were meant. */
    if (w->cs == BTF_COLORSPACE_SRGB)
        png_set_sRGB_gAMA_and_cHRM(w->png, w->info, PNG_sRGB_INTENT_PERCEPTUAL);
    else if (w->cs == BTF_COLORSPACE_LINEAR)
        png_set_gAMA_fixed(w->png, w->info, PNG_GAMMA_LINEAR);
    else
        png_set_gAMA_fixed(w->png, w->info, 45455); /* 1/2.2 */
    png_write_info(w->png, w->info);

    size_t per_row = (size_t)wi->width * (size_t)wi->channels;
    w->row = malloc(per_row * (size_t)(w->bits / 8));
    if (!w->row)
        return btf__fail(w->err, BTF_ERROR_OUT_OF_MEMORY, "%s: cannot allocate a PNG row",
                         wi->path);
    const float *src = wi->pixels;
    for (int y = 0; y < wi->height; y++, src += per_row) {
        if (w->bits == 8) {
            for (size_t i = 0; i < per_row; i++)
                w->row[i] = (unsigned char)(btf__transfer_encode(w->cs, src[i]) * 255.0f + 0.5f);
        } else {
            for (size_t i = 0; i < per_row; i++) {
                unsigned v = (unsigned)(btf__transfer_encode(w->cs, src[i]) * 65535.0f + 0.5f);
                w->row[2 * i] = (unsigned char)(v >> 8);
                w->row[2 * i + 1] = (unsigned char)(v & 0xffu);
            }
        }
        png_write_row(w->png, w->row);
    }
    png_write_end(w->png, w->info);
    return BTF_OK;
}

static btf_result png_write_guarded(png_writer *w) {
    if (setjmp(w->jmp))
        return btf__fail(w->err, BTF_ERROR_IO, "%s: cannot write PNG: %s", w->wi->path, w->msg);
    return png_write_body(w);
}

btf_result btf_image_write_png(const btf_image_write_info *info, btf_error *err) {
    size_t count;
    btf_result r = btf__image_check_write(info, "PNG", &count, err);
    if (r != BTF_OK)
        return r;
    int bits = info->bits ? info->bits : 8;
    if (bits != 8 && bits != 16)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: PNG takes 8 or 16 bits, not %d",
                         info->path, info->bits);
    btf_colorspace cs =
        info->colorspace == BTF_COLORSPACE_AUTO ? BTF_COLORSPACE_SRGB : info->colorspace;
    if (cs != BTF_COLORSPACE_SRGB && cs != BTF_COLORSPACE_LINEAR && cs != BTF_COLORSPACE_GAMMA22)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: unknown colorspace %d", info->path,
                         (int)info->colorspace);

    char tmp[4096];
    r = btf_temp_file_create(info->path, tmp, sizeof tmp, err);
    if (r != BTF_OK)
        return r;
    png_writer w;
    memset(&w, 0, sizeof w);
    w.wi = info;
    w.cs = cs;
    w.bits = bits;
    w.err = err;
    w.f = fopen(tmp, "wb");
    if (!w.f) {
        int e = errno;
        btf_temp_file_discard(tmp);
        return btf__fail(err, BTF_ERROR_IO, "%s: cannot open a temporary file: %s", info->path,
                         strerror(e));
    }
    r = png_write_guarded(&w);
    if (w.png)
        png_destroy_write_struct(&w.png, w.info ? &w.info : NULL);
    free(w.row);
    if (fclose(w.f) != 0 && r == BTF_OK)
        r = btf__fail(err, BTF_ERROR_IO, "%s: cannot write PNG: %s", info->path, strerror(errno));
    if (r != BTF_OK) {
        btf_temp_file_discard(tmp);
        return r;
    }
    return btf_temp_file_commit(tmp, info->path, err);
}
