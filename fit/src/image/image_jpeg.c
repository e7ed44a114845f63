/* JPEG through libjpeg-turbo. Fatal errors leave through error_exit by
 * longjmp (state kept behind a pointer, as in image_png.c). libjpeg treats a
 * file that ends early, or entropy data that cannot be decoded, as a mere
 * warning and fills the rest of the image with grey: those warnings are
 * promoted to errors here, so that a truncated capture is never mistaken
 * for a dim one. */
#include "image/image_internal.h"

#include <setjmp.h>
#include <string.h>

#include <jpeglib.h>
#include <jerror.h>

typedef struct jpeg_reader {
    struct jpeg_error_mgr mgr; /* first, so that cinfo->err leads back here */
    jmp_buf jmp;
    char msg[JMSG_LENGTH_MAX];
    struct jpeg_decompress_struct cinfo;
    bool created;
    unsigned char *row;
    btf__decode_request q; /* the call: file, options, outputs */
} jpeg_reader;

static void jpeg_on_error(j_common_ptr c) {
    jpeg_reader *r = (jpeg_reader *)(void *)c->err;
    (*c->err->format_message)(c, r->msg);
    longjmp(r->jmp, 1);
}

static bool jpeg_warning_is_damage(int code) {
    switch (code) {
    case JWRN_JPEG_EOF:       /* file ended: the rest would be grey */
    case JWRN_HIT_MARKER:     /* a segment ended before its data */
    case JWRN_HUFF_BAD_CODE:  /* entropy data corrupt */
    case JWRN_ARITH_BAD_CODE: /* likewise for arithmetic coding */
    case JWRN_MUST_RESYNC:    /* lost restart markers: blocks skipped */
        return true;
    default:
        return false;
    }
}

/* level < 0 is a warning, >= 0 a trace message. */
static void jpeg_on_message(j_common_ptr c, int level) {
    if (level >= 0)
        return;
    c->err->num_warnings++;
    if (jpeg_warning_is_damage(c->err->msg_code))
        jpeg_on_error(c);
}

static void jpeg_on_output(j_common_ptr c) {
    (void)c;
}

static btf_result jpeg_read_body(jpeg_reader *r) {
    struct jpeg_decompress_struct *ci = &r->cinfo;
    jpeg_create_decompress(ci);
    r->created = true;
    jpeg_stdio_src(ci, r->q.f);
    if (jpeg_read_header(ci, TRUE) != JPEG_HEADER_OK)
        return btf__fail(r->q.err, BTF_ERROR_FORMAT, "%s: JPEG without an image", r->q.path);
    r->q.width = (int)ci->image_width;
    r->q.height = (int)ci->image_height;
    /* Baseline Huffman JPEG spends at least 2 bits (a DC code, an end of
     * block) on every 8x8 block of luma: at most 256 pixels a byte, taken
     * twice for slack. Progressive (end-of-band runs) and arithmetic coding
     * can go far lower and are left to the pixel limit. */
    if (!ci->progressive_mode && !ci->arith_code &&
        (double)r->q.width * r->q.height <=
            (double)(r->q.max_pixels ? r->q.max_pixels : (size_t)1 << 28)) {
        btf_result pr =
            btf__image_check_plausible(r->q.path, r->q.f, "JPEG", r->q.width, r->q.height,
                                       (double)r->q.width * r->q.height, 512.0, r->q.err);
        if (pr != BTF_OK)
            return pr;
    }
    if (r->q.header_only)
        return BTF_OK;

    switch (ci->jpeg_color_space) {
    case JCS_GRAYSCALE:
        ci->out_color_space = JCS_GRAYSCALE;
        break;
    case JCS_YCbCr:
    case JCS_RGB:
        ci->out_color_space = JCS_RGB;
        break;
    default:
        return btf__fail(r->q.err, BTF_ERROR_UNSUPPORTED,
                         "%s: JPEG colour space %d (CMYK/YCCK?) is not supported; gray and RGB "
                         "are",
                         r->q.path, (int)ci->jpeg_color_space);
    }
    btf_result res = btf__image_alloc(r->q.path, r->q.width, r->q.height, r->q.max_pixels, r->q.a,
                                      false, r->q.out, r->q.err);
    if (res != BTF_OK)
        return res;
    ci->dct_method = JDCT_ISLOW; /* the accurate one; SIMD makes it cheap */
    jpeg_start_decompress(ci);
    int nch = ci->output_components;
    if ((int)ci->output_width != r->q.width || (int)ci->output_height != r->q.height ||
        (nch != 1 && nch != 3))
        return btf__fail(r->q.err, BTF_ERROR_FORMAT, "%s: unexpected JPEG output layout",
                         r->q.path);
    r->row = btf__alloc(r->q.a, (size_t)r->q.width * (size_t)nch);
    if (!r->row)
        return btf__fail(r->q.err, BTF_ERROR_OUT_OF_MEMORY, "%s: cannot allocate a JPEG row",
                         r->q.path);

    btf_colorspace cs = r->q.cs == BTF_COLORSPACE_AUTO ? BTF_COLORSPACE_SRGB : r->q.cs;
    float lut[256];
    btf__transfer_table8(cs, lut);
    float *dst = r->q.out->pixels;
    size_t dst_row = (size_t)r->q.width * 3;
    while (ci->output_scanline < ci->output_height) {
        JSAMPROW rp = r->row;
        if (jpeg_read_scanlines(ci, &rp, 1) != 1)
            return btf__fail(r->q.err, BTF_ERROR_FORMAT, "%s: JPEG decoder stopped at row %u",
                             r->q.path, ci->output_scanline);
        btf__convert_row8(r->row, nch, nch, r->q.width, lut, dst);
        dst += dst_row;
    }
    /* Reads on to the end marker: damage after the last row still counts. */
    jpeg_finish_decompress(ci);
    r->q.out->colorspace = cs;
    r->q.out->bits = 8;
    return BTF_OK;
}

static btf_result jpeg_read_guarded(jpeg_reader *r) {
    if (setjmp(r->jmp))
        return btf__fail(r->q.err, BTF_ERROR_FORMAT, "%s: corrupt or truncated JPEG: %s", r->q.path,
                         r->msg);
    return jpeg_read_body(r);
}

static btf_result jpeg_read(jpeg_reader *r) {
    r->cinfo.err = jpeg_std_error(&r->mgr);
    r->mgr.error_exit = jpeg_on_error;
    r->mgr.emit_message = jpeg_on_message;
    r->mgr.output_message = jpeg_on_output;
    btf_result res = jpeg_read_guarded(r);
    if (r->created)
        jpeg_destroy_decompress(&r->cinfo);
    btf__free(r->q.a, r->row);
    return btf__decode_finish(&r->q, res);
}

btf_result btf__jpeg_load(FILE *f, const char *path, btf_colorspace cs, size_t max_pixels,
                          const btf_allocator *a, btf_image *out, btf_error *err) {
    jpeg_reader r;
    memset(&r, 0, sizeof r);
    r.q = btf__decode_load(f, path, cs, max_pixels, a, out, err);
    return jpeg_read(&r);
}

btf_result btf__jpeg_probe(FILE *f, const char *path, int *width, int *height, btf_error *err) {
    jpeg_reader r;
    memset(&r, 0, sizeof r);
    r.q = btf__decode_probe(f, path, err);
    return btf__decode_size(&r.q, jpeg_read(&r), width, height);
}
