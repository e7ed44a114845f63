/* Image I/O: PNG/JPEG/EXR round trips against the reference libraries,
 * transfer functions, refusal of damaged files and bad values, limits,
 * atomic writes, and a byte-flip robustness loop. */
#include "btf/btf_image.h"
#include "image/image_internal.h"
#include "test_util.h"

#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <jpeglib.h>
#include <openexr.h>
#include <png.h>

/* ---- helpers ------------------------------------------------------------- */

static double ref_decode(btf_colorspace cs, double v) {
    if (cs == BTF_COLORSPACE_SRGB)
        return v <= 0.04045 ? v / 12.92 : pow((v + 0.055) / 1.055, 2.4);
    if (cs == BTF_COLORSPACE_GAMMA22)
        return pow(v, 2.2);
    return v;
}

static double ref_encode_srgb(double v) {
    v = v > 0 ? (v < 1 ? v : 1) : 0;
    return v <= 0.0031308 ? v * 12.92 : 1.055 * pow(v, 1 / 2.4) - 0.055;
}

static float rng_unit(uint64_t *s) {
    return (float)((rng_next(s) >> 40) * (1.0 / (double)(1u << 24)));
}

static btf_result load(const char *path, btf_colorspace cs, btf_image *img, btf_error *err) {
    btf_image_load_info li = {0};
    li.path = path;
    li.colorspace = cs;
    return btf_image_load(&li, img, err);
}

static btf_result write_img(const char *path, int w, int h, int ch, const float *px, int bits,
                            btf_colorspace cs) {
    btf_image_write_info wi = {0};
    wi.path = path;
    wi.width = w;
    wi.height = h;
    wi.channels = ch;
    wi.pixels = px;
    wi.bits = bits;
    wi.colorspace = cs;
    btf_error err = {0};
    btf_result r = btf_image_write(&wi, &err);
    if (r != BTF_OK)
        print_error("write %s: %s\n", path, err.message);
    return r;
}

static float *random_pixels(int n, uint64_t seed) {
    float *p = malloc((size_t)n * sizeof *p);
    uint64_t s = seed;
    for (int i = 0; i < n; i++)
        p[i] = rng_unit(&s);
    return p;
}

/* Writes a PNG of any colour type straight through libpng. */
static void write_png_raw(const char *path, int w, int h, int ctype, int depth, int interlace,
                          const unsigned char *data, size_t rowbytes, const png_color *palette,
                          int npal, const png_byte *trns, int ntrns) {
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, NULL, NULL);
    png_infop info = png_create_info_struct(png);
    assert_non_null(info);
    if (setjmp(png_jmpbuf(png)))
        fail_msg("libpng failed writing %s", path);
    png_init_io(png, f);
    png_set_IHDR(png, info, (png_uint_32)w, (png_uint_32)h, depth, ctype, interlace,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    if (palette)
        png_set_PLTE(png, info, palette, npal);
    if (trns)
        png_set_tRNS(png, info, trns, ntrns, NULL);
    png_write_info(png, info);
    png_bytep *rows = malloc((size_t)h * sizeof *rows);
    for (int y = 0; y < h; y++)
        rows[y] = (png_bytep)(data + (size_t)y * rowbytes);
    png_write_image(png, rows);
    png_write_end(png, NULL);
    png_destroy_write_struct(&png, &info);
    free(rows);
    fclose(f);
}

static void write_jpeg_raw(const char *path, int w, int h, int comps, const unsigned char *data) {
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    struct jpeg_compress_struct ci;
    struct jpeg_error_mgr em;
    ci.err = jpeg_std_error(&em);
    jpeg_create_compress(&ci);
    jpeg_stdio_dest(&ci, f);
    ci.image_width = (JDIMENSION)w;
    ci.image_height = (JDIMENSION)h;
    ci.input_components = comps;
    ci.in_color_space = comps == 1 ? JCS_GRAYSCALE : JCS_RGB;
    jpeg_set_defaults(&ci);
    jpeg_set_quality(&ci, 90, TRUE);
    jpeg_start_compress(&ci, TRUE);
    while (ci.next_scanline < ci.image_height) {
        JSAMPROW row = (JSAMPROW)(data + (size_t)ci.next_scanline * (size_t)w * (size_t)comps);
        jpeg_write_scanlines(&ci, &row, 1);
    }
    jpeg_finish_compress(&ci);
    jpeg_destroy_compress(&ci);
    fclose(f);
}

/* Reference decode with plain libjpeg (same settings as the loader). */
static unsigned char *decode_jpeg_ref(const char *path, int *w, int *h, int *comps) {
    FILE *f = fopen(path, "rb");
    assert_non_null(f);
    struct jpeg_decompress_struct ci;
    struct jpeg_error_mgr em;
    ci.err = jpeg_std_error(&em);
    jpeg_create_decompress(&ci);
    jpeg_stdio_src(&ci, f);
    jpeg_read_header(&ci, TRUE);
    ci.out_color_space = ci.jpeg_color_space == JCS_GRAYSCALE ? JCS_GRAYSCALE : JCS_RGB;
    ci.dct_method = JDCT_ISLOW;
    jpeg_start_decompress(&ci);
    *w = (int)ci.output_width;
    *h = (int)ci.output_height;
    *comps = ci.output_components;
    size_t stride = (size_t)*w * (size_t)*comps;
    unsigned char *buf = malloc(stride * (size_t)*h);
    while (ci.output_scanline < ci.output_height) {
        JSAMPROW row = buf + (size_t)ci.output_scanline * stride;
        jpeg_read_scanlines(&ci, &row, 1);
    }
    jpeg_finish_decompress(&ci);
    jpeg_destroy_decompress(&ci);
    fclose(f);
    return buf;
}

/* Writes an EXR through OpenEXRCore directly: tiled parts and uint
 * channels, which btf_image_write_exr does not produce. `data` is
 * interleaved, 4 bytes a sample (float or uint32). */
static void write_exr_core(const char *path, int w, int h, int ox, int oy, bool tiled,
                           exr_pixel_type_t type, int nch, const char *const *names,
                           const void *data) {
    exr_context_t ctxt;
    assert_int_equal(exr_start_write(&ctxt, path, EXR_WRITE_FILE_DIRECTLY, NULL), 0);
    int part;
    assert_int_equal(
        exr_add_part(ctxt, "", tiled ? EXR_STORAGE_TILED : EXR_STORAGE_SCANLINE, &part), 0);
    assert_int_equal(exr_initialize_required_attr_simple(ctxt, part, w, h, EXR_COMPRESSION_ZIP), 0);
    /* a data window away from the origin, as crops write */
    exr_attr_box2i_t dw;
    dw.min.x = ox;
    dw.min.y = oy;
    dw.max.x = ox + w - 1;
    dw.max.y = oy + h - 1;
    assert_int_equal(exr_set_data_window(ctxt, part, &dw), 0);
    const int tw = 16, th = 8;
    if (tiled)
        assert_int_equal(exr_set_tile_descriptor(ctxt, part, (uint32_t)tw, (uint32_t)th,
                                                 EXR_TILE_ONE_LEVEL, EXR_TILE_ROUND_DOWN),
                         0);
    for (int c = 0; c < nch; c++)
        assert_int_equal(
            exr_add_channel(ctxt, part, names[c], type, EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1), 0);
    assert_int_equal(exr_write_header(ctxt), 0);
    exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
    bool init = false;
    int32_t lpc = 1;
    if (!tiled)
        assert_int_equal(exr_get_scanlines_per_chunk(ctxt, part, &lpc), 0);
    int ntx = tiled ? (w + tw - 1) / tw : 1;
    int nty = tiled ? (h + th - 1) / th : (h + lpc - 1) / lpc;
    for (int ty = 0; ty < nty; ty++) {
        for (int tx = 0; tx < ntx; tx++) {
            exr_chunk_info_t ci;
            int x0 = tiled ? tx * tw : 0, y0 = tiled ? ty * th : ty * lpc;
            if (tiled)
                assert_int_equal(exr_write_tile_chunk_info(ctxt, part, tx, ty, 0, 0, &ci), 0);
            else
                assert_int_equal(exr_write_scanline_chunk_info(ctxt, part, oy + y0, &ci), 0);
            if (init)
                assert_int_equal(exr_encoding_update(ctxt, part, &ci, &enc), 0);
            else
                assert_int_equal(exr_encoding_initialize(ctxt, part, &ci, &enc), 0);
            for (int i = 0; i < enc.channel_count; i++) {
                int c = 0;
                while (c < nch && strcmp(names[c], enc.channels[i].channel_name) != 0)
                    c++;
                assert_true(c < nch);
                const uint8_t *base = (const uint8_t *)data;
                enc.channels[i].encode_from_ptr =
                    base + (((size_t)y0 * (size_t)w + (size_t)x0) * (size_t)nch + (size_t)c) * 4;
                enc.channels[i].user_pixel_stride = nch * 4;
                enc.channels[i].user_line_stride = w * nch * 4;
                enc.channels[i].user_data_type = (uint16_t)type;
                enc.channels[i].user_bytes_per_element = 4;
            }
            if (!init)
                assert_int_equal(exr_encoding_choose_default_routines(ctxt, part, &enc), 0);
            init = true;
            assert_int_equal(exr_encoding_run(ctxt, part, &enc), 0);
        }
    }
    exr_encoding_destroy(ctxt, &enc);
    assert_int_equal(exr_finish(&ctxt), 0);
}

static bool all_finite(const btf_image *img) {
    size_t n = (size_t)img->width * (size_t)img->height * 3;
    for (size_t i = 0; i < n; i++)
        if (!isfinite(img->pixels[i]))
            return false;
    return true;
}

static int count_entries(const char *dir) {
    DIR *d = opendir(dir);
    assert_non_null(d);
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d)) != NULL)
        if (strcmp(e->d_name, ".") != 0 && strcmp(e->d_name, "..") != 0)
            n++;
    closedir(d);
    return n;
}

static void assert_fails_naming(const char *path, btf_result want) {
    btf_image img;
    btf_error err = {0};
    btf_result r = load(path, BTF_COLORSPACE_AUTO, &img, &err);
    if (want != BTF_OK)
        assert_int_equal(r, want);
    else
        assert_int_not_equal(r, BTF_OK);
    assert_null(img.pixels);
    assert_non_null(strstr(err.message, path));
}

/* Small valid files of each format, written into `dir`. */
static char *make_png(const char *dir, const char *name, int bits) {
    char *p = btf_test_path(dir, name);
    float *px = random_pixels(12 * 9 * 3, 11);
    assert_int_equal(write_img(p, 12, 9, 3, px, bits, BTF_COLORSPACE_SRGB), BTF_OK);
    free(px);
    return p;
}

static char *make_jpeg(const char *dir, const char *name, int comps, int w, int h) {
    char *p = btf_test_path(dir, name);
    unsigned char *d = malloc((size_t)w * (size_t)h * (size_t)comps);
    for (int i = 0; i < w * h * comps; i++)
        d[i] = (unsigned char)((i * 37 + (i / (w * comps)) * 11) & 0xff);
    write_jpeg_raw(p, w, h, comps, d);
    free(d);
    return p;
}

static char *make_exr(const char *dir, const char *name, int bits) {
    char *p = btf_test_path(dir, name);
    float *px = random_pixels(12 * 9 * 3, 12);
    assert_int_equal(write_img(p, 12, 9, 3, px, bits, BTF_COLORSPACE_AUTO), BTF_OK);
    free(px);
    return p;
}

/* ---- names ------------------------------------------------------------- */

static void test_names(void **state) {
    (void)state;
    assert_string_equal(btf_image_format_name(BTF_IMAGE_FORMAT_PNG), "png");
    assert_string_equal(btf_image_format_name(BTF_IMAGE_FORMAT_JPEG), "jpeg");
    assert_string_equal(btf_image_format_name(BTF_IMAGE_FORMAT_EXR), "exr");
    assert_string_equal(btf_image_format_name(BTF_IMAGE_FORMAT_UNKNOWN), "unknown");
    assert_string_equal(btf_colorspace_name(BTF_COLORSPACE_AUTO), "auto");
    assert_string_equal(btf_colorspace_name(BTF_COLORSPACE_LINEAR), "linear");
    assert_string_equal(btf_colorspace_name(BTF_COLORSPACE_SRGB), "srgb");
    assert_string_equal(btf_colorspace_name(BTF_COLORSPACE_GAMMA22), "gamma2.2");
    assert_string_equal(btf_colorspace_name((btf_colorspace)99), "unknown");
    assert_int_equal(btf_image_format_from_path("a/b/c.png"), BTF_IMAGE_FORMAT_PNG);
    assert_int_equal(btf_image_format_from_path("C.PNG"), BTF_IMAGE_FORMAT_PNG);
    assert_int_equal(btf_image_format_from_path("x.JpEg"), BTF_IMAGE_FORMAT_JPEG);
    assert_int_equal(btf_image_format_from_path("x.jpg"), BTF_IMAGE_FORMAT_JPEG);
    assert_int_equal(btf_image_format_from_path("tl000 pl000.Exr"), BTF_IMAGE_FORMAT_EXR);
    assert_int_equal(btf_image_format_from_path("dir.png/file"), BTF_IMAGE_FORMAT_UNKNOWN);
    assert_int_equal(btf_image_format_from_path("x.png.gz"), BTF_IMAGE_FORMAT_UNKNOWN);
    assert_int_equal(btf_image_format_from_path("x.pngx"), BTF_IMAGE_FORMAT_UNKNOWN);
    assert_int_equal(btf_image_format_from_path(".png"), BTF_IMAGE_FORMAT_UNKNOWN);
    assert_int_equal(btf_image_format_from_path("png"), BTF_IMAGE_FORMAT_UNKNOWN);
    assert_int_equal(btf_image_format_from_path(NULL), BTF_IMAGE_FORMAT_UNKNOWN);
}

/* ---- transfer functions ------------------------------------------------ */

static void test_transfer_tables(void **state) {
    (void)state;
    const btf_colorspace css[3] = {BTF_COLORSPACE_LINEAR, BTF_COLORSPACE_SRGB,
                                   BTF_COLORSPACE_GAMMA22};
    float lut[256];
    float nodes[BTF__TRANSFER16_NODES];
    for (int k = 0; k < 3; k++) {
        btf__transfer_table8(css[k], lut);
        for (int c = 0; c < 256; c++)
            assert_true(lut[c] == (float)ref_decode(css[k], c / 255.0));
        btf__transfer_nodes16(css[k], nodes);
        double worst = 0;
        for (unsigned c = 0; c < 65536; c++) {
            double want = ref_decode(css[k], c / 65535.0);
            double got = btf__transfer_decode16(nodes, c);
            worst = fmax(worst, fabs(got - want));
        }
        /* interpolation between nodes: far below one 16-bit step (1.5e-5) */
        if (worst > 1.5e-7)
            fail_msg("colorspace %d: 16-bit decode off by %g", (int)css[k], worst);
        assert_true(btf__transfer_decode16(nodes, 0) == 0.0f);
        assert_true(btf__transfer_decode16(nodes, 65535) == 1.0f);
    }
    assert_true(btf__transfer_encode(BTF_COLORSPACE_SRGB, NAN) == 0.0f);
    assert_true(btf__transfer_encode(BTF_COLORSPACE_SRGB, -1.0f) == 0.0f);
    assert_true(btf__transfer_encode(BTF_COLORSPACE_LINEAR, 7.0f) == 1.0f);
    assert_true(btf__transfer_encode(BTF_COLORSPACE_LINEAR, INFINITY) == 1.0f);
}

/* ---- PNG ------------------------------------------------------------------ */

static void test_png8_srgb_round_trip(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_png8");
    char *a = btf_test_path(dir, "a.png"), *b = btf_test_path(dir, "b.png");
    const int w = 37, h = 23, n = w * h * 3;
    float *px = random_pixels(n, 1);
    px[0] = -0.5f;
    px[1] = 2.0f;
    px[2] = NAN;
    px[3] = INFINITY;
    assert_int_equal(write_img(a, w, h, 3, px, 8, BTF_COLORSPACE_AUTO), BTF_OK);
    btf_image img;
    btf_error err = {0};
    assert_int_equal(load(a, BTF_COLORSPACE_AUTO, &img, &err), BTF_OK);
    assert_int_equal(img.width, w);
    assert_int_equal(img.height, h);
    assert_int_equal(img.format, BTF_IMAGE_FORMAT_PNG);
    assert_int_equal(img.colorspace, BTF_COLORSPACE_SRGB);
    assert_int_equal(img.bits, 8);
    for (int i = 0; i < n; i++) {
        float v = px[i];
        double want = isnan(v) ? 0 : fmin(fmax(v, 0), 1); /* clamped, NaN -> 0 */
        double e_want = ref_encode_srgb(want), e_got = ref_encode_srgb(img.pixels[i]);
        assert_true(fabs(e_got - e_want) <= 0.5 / 255 + 1e-5);
        /* and exactly a decoded 8-bit code */
        double code = round(e_got * 255);
        assert_true(fabs(img.pixels[i] - ref_decode(BTF_COLORSPACE_SRGB, code / 255)) < 1e-7);
    }
    assert_true(img.pixels[0] == 0.0f && img.pixels[1] == 1.0f && img.pixels[2] == 0.0f &&
                img.pixels[3] == 1.0f);
    /* re-encoding what was read reproduces it exactly */
    assert_int_equal(write_img(b, w, h, 3, img.pixels, 8, BTF_COLORSPACE_SRGB), BTF_OK);
    btf_image img2;
    assert_int_equal(load(b, BTF_COLORSPACE_AUTO, &img2, &err), BTF_OK);
    assert_memory_equal(img.pixels, img2.pixels, (size_t)n * sizeof(float));
    btf_image_free(&img);
    btf_image_free(&img2);
    assert_null(img.pixels);
    free(px);
    free(a);
    free(b);
    free(dir);
}

static void test_png16_round_trip(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_png16");
    char *a = btf_test_path(dir, "a.png");
    const int w = 29, h = 17, n = w * h * 3;
    float *px = random_pixels(n, 2);
    const btf_colorspace css[3] = {BTF_COLORSPACE_SRGB, BTF_COLORSPACE_LINEAR,
                                   BTF_COLORSPACE_GAMMA22};
    for (int k = 0; k < 3; k++) {
        assert_int_equal(write_img(a, w, h, 3, px, 16, css[k]), BTF_OK);
        btf_image img;
        btf_error err = {0};
        /* gamma 2.2 is not recognisable from the file: ask for it */
        btf_colorspace ask = css[k] == BTF_COLORSPACE_GAMMA22 ? css[k] : BTF_COLORSPACE_AUTO;
        assert_int_equal(load(a, ask, &img, &err), BTF_OK);
        assert_int_equal(img.bits, 16);
        assert_int_equal(img.colorspace, css[k]);
        double worst = 0;
        for (int i = 0; i < n; i++)
            worst = fmax(worst, fabs(img.pixels[i] - px[i]));
        /* half a 16-bit step times the steepest slope of the decode curve */
        assert_true(worst < 2.5e-5);
        btf_image_free(&img);
    }
    free(px);
    free(a);
    free(dir);
}

static void test_png_linear_and_override(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_png_linear");
    char *a = btf_test_path(dir, "lin.png");
    const int w = 16, h = 5, n = w * h * 3;
    float *px = random_pixels(n, 3);
    assert_int_equal(write_img(a, w, h, 3, px, 8, BTF_COLORSPACE_LINEAR), BTF_OK);
    btf_image img;
    btf_error err = {0};
    /* the writer tags gAMA 1.0, which AUTO follows */
    assert_int_equal(load(a, BTF_COLORSPACE_AUTO, &img, &err), BTF_OK);
    assert_int_equal(img.colorspace, BTF_COLORSPACE_LINEAR);
    for (int i = 0; i < n; i++)
        assert_true(img.pixels[i] == (float)(round(px[i] * 255.0) / 255.0));
    btf_image_free(&img);
    /* overriding decodes the same codes through another curve */
    const btf_colorspace css[2] = {BTF_COLORSPACE_SRGB, BTF_COLORSPACE_GAMMA22};
    for (int k = 0; k < 2; k++) {
        assert_int_equal(load(a, css[k], &img, &err), BTF_OK);
        assert_int_equal(img.colorspace, css[k]);
        for (int i = 0; i < n; i++)
            assert_true(fabs(img.pixels[i] - ref_decode(css[k], round(px[i] * 255.0) / 255.0)) <
                        1e-7);
        btf_image_free(&img);
    }
    /* an out-of-range colorspace is an argument error */
    assert_int_equal(load(a, (btf_colorspace)42, &img, &err), BTF_ERROR_INVALID_ARGUMENT);
    free(px);
    free(a);
    free(dir);
}

static void test_png_gray_replicated(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_png_gray");
    char *a = btf_test_path(dir, "g.png");
    const int w = 11, h = 7;
    float *px = random_pixels(w * h, 4);
    for (int bits = 8; bits <= 16; bits += 8) {
        assert_int_equal(write_img(a, w, h, 1, px, bits, BTF_COLORSPACE_SRGB), BTF_OK);
        btf_image img;
        btf_error err = {0};
        assert_int_equal(load(a, BTF_COLORSPACE_AUTO, &img, &err), BTF_OK);
        assert_int_equal(img.bits, bits);
        for (int i = 0; i < w * h; i++) {
            assert_true(img.pixels[3 * i] == img.pixels[3 * i + 1]);
            assert_true(img.pixels[3 * i] == img.pixels[3 * i + 2]);
            assert_true(fabs(img.pixels[3 * i] - px[i]) < (bits == 8 ? 5e-3 : 2.5e-5));
        }
        btf_image_free(&img);
    }
    free(px);
    free(a);
    free(dir);
}

/* Every colour type and depth, written by libpng itself, against the codes. */
static void test_png_color_types(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_png_types");
    char *a = btf_test_path(dir, "t.png");
    const int w = 13, h = 6;
    unsigned char data[13 * 6 * 8];
    uint64_t s = 5;
    for (size_t i = 0; i < sizeof data; i++)
        data[i] = (unsigned char)(rng_next(&s) >> 56);
    struct {
        int ctype, depth, interlace;
    } cases[] = {
        {PNG_COLOR_TYPE_RGB, 8, PNG_INTERLACE_NONE},
        {PNG_COLOR_TYPE_RGB, 8, PNG_INTERLACE_ADAM7},
        {PNG_COLOR_TYPE_RGB, 16, PNG_INTERLACE_ADAM7},
        {PNG_COLOR_TYPE_RGB_ALPHA, 8, PNG_INTERLACE_NONE},
        {PNG_COLOR_TYPE_RGB_ALPHA, 16, PNG_INTERLACE_NONE},
        {PNG_COLOR_TYPE_GRAY, 8, PNG_INTERLACE_NONE},
        {PNG_COLOR_TYPE_GRAY, 16, PNG_INTERLACE_NONE},
        {PNG_COLOR_TYPE_GRAY, 1, PNG_INTERLACE_NONE},
        {PNG_COLOR_TYPE_GRAY, 2, PNG_INTERLACE_NONE},
        {PNG_COLOR_TYPE_GRAY, 4, PNG_INTERLACE_ADAM7},
        {PNG_COLOR_TYPE_GRAY_ALPHA, 8, PNG_INTERLACE_NONE},
        {PNG_COLOR_TYPE_GRAY_ALPHA, 16, PNG_INTERLACE_NONE},
        {PNG_COLOR_TYPE_PALETTE, 8, PNG_INTERLACE_NONE},
        {PNG_COLOR_TYPE_PALETTE, 4, PNG_INTERLACE_NONE},
    };
    png_color pal[256];
    png_byte trns[16];
    for (int i = 0; i < 256; i++) {
        pal[i].red = (png_byte)i;
        pal[i].green = (png_byte)(255 - i);
        pal[i].blue = (png_byte)(i * 7);
    }
    for (int i = 0; i < 16; i++)
        trns[i] = (png_byte)(i * 16);
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        int ct = cases[k].ctype, depth = cases[k].depth;
        int samples = ct == PNG_COLOR_TYPE_RGB          ? 3
                      : ct == PNG_COLOR_TYPE_RGB_ALPHA  ? 4
                      : ct == PNG_COLOR_TYPE_GRAY_ALPHA ? 2
                                                        : 1;
        size_t rowbytes = ((size_t)w * (size_t)samples * (size_t)depth + 7) / 8;
        bool pal_case = ct == PNG_COLOR_TYPE_PALETTE;
        /* palette with tRNS: alpha appears after expansion and must be dropped */
        write_png_raw(a, w, h, ct, depth, cases[k].interlace, data, rowbytes, pal_case ? pal : NULL,
                      pal_case ? (depth == 8 ? 256 : 16) : 0, pal_case ? trns : NULL,
                      pal_case ? 16 : 0);
        btf_image img;
        btf_error err = {0};
        assert_int_equal(load(a, BTF_COLORSPACE_SRGB, &img, &err), BTF_OK);
        assert_int_equal(img.width, w);
        assert_int_equal(img.height, h);
        assert_int_equal(img.bits, depth == 16 ? 16 : 8);
        for (int y = 0; y < h; y++) {
            const unsigned char *row = data + (size_t)y * rowbytes;
            for (int x = 0; x < w; x++) {
                double want[3];
                if (depth == 16) {
                    for (int c = 0; c < 3; c++) {
                        int sc = samples >= 3 ? c : 0;
                        const unsigned char *p = row + ((size_t)x * samples + sc) * 2;
                        want[c] = ref_decode(BTF_COLORSPACE_SRGB, (p[0] << 8 | p[1]) / 65535.0);
                    }
                } else if (depth == 8 && !pal_case) {
                    for (int c = 0; c < 3; c++) {
                        int sc = samples >= 3 ? c : 0;
                        want[c] =
                            ref_decode(BTF_COLORSPACE_SRGB, row[(size_t)x * samples + sc] / 255.0);
                    }
                } else {
                    int bit = x * depth;
                    int v = (row[bit / 8] >> (8 - depth - bit % 8)) & ((1 << depth) - 1);
                    if (pal_case) {
                        want[0] = ref_decode(BTF_COLORSPACE_SRGB, pal[v].red / 255.0);
                        want[1] = ref_decode(BTF_COLORSPACE_SRGB, pal[v].green / 255.0);
                        want[2] = ref_decode(BTF_COLORSPACE_SRGB, pal[v].blue / 255.0);
                    } else {
                        double g = ref_decode(BTF_COLORSPACE_SRGB, v / (double)((1 << depth) - 1));
                        want[0] = want[1] = want[2] = g;
                    }
                }
                for (int c = 0; c < 3; c++) {
                    float got = img.pixels[((size_t)y * w + x) * 3 + c];
                    if (fabs(got - want[c]) > (depth == 16 ? 1.5e-7 : 6e-8 * want[c]))
                        fail_msg("case %zu (type %d depth %d) pixel %d,%d ch %d: %g vs %g", k, ct,
                                 depth, x, y, c, got, want[c]);
                }
            }
        }
        btf_image_free(&img);
    }
    free(a);
    free(dir);
}

/* ---- EXR ------------------------------------------------------------------ */

static void test_exr_round_trips(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_exr");
    char *a = btf_test_path(dir, "a.exr");
    const int w = 21, h = 35, n = w * h * 3; /* 35 rows: a partial last ZIP chunk */
    float *px = malloc((size_t)n * sizeof *px);
    uint64_t s = 6;
    for (int bits = 16; bits <= 32; bits += 16) {
        for (int ch = 1; ch <= 3; ch += 2) {
            for (int i = 0; i < w * h * ch; i++) {
                if (bits == 16) /* any finite non-negative half */
                    px[i] = btf_half_to_float((uint16_t)(rng_next(&s) % 0x7c00u));
                else {
                    uint32_t u = (uint32_t)(rng_next(&s) % 0x7f800000u);
                    memcpy(&px[i], &u, 4);
                }
            }
            assert_int_equal(write_img(a, w, h, ch, px, bits, BTF_COLORSPACE_AUTO), BTF_OK);
            btf_image img;
            btf_error err = {0};
            assert_int_equal(load(a, BTF_COLORSPACE_AUTO, &img, &err), BTF_OK);
            assert_int_equal(img.format, BTF_IMAGE_FORMAT_EXR);
            assert_int_equal(img.colorspace, BTF_COLORSPACE_LINEAR);
            assert_int_equal(img.bits, bits);
            assert_int_equal(img.width, w);
            assert_int_equal(img.height, h);
            for (int i = 0; i < w * h; i++)
                for (int c = 0; c < 3; c++)
                    assert_true(img.pixels[3 * i + c] == px[ch == 3 ? 3 * i + c : i]);
            btf_image_free(&img);
            /* EXR holds linear values: a transfer override does not apply */
            assert_int_equal(load(a, BTF_COLORSPACE_SRGB, &img, &err), BTF_OK);
            assert_int_equal(img.colorspace, BTF_COLORSPACE_LINEAR);
            assert_true(img.pixels[0] == px[0]);
            btf_image_free(&img);
        }
    }
    free(px);
    free(a);
    free(dir);
}

/* OpenEXRCore 3.1 garbles a ZIP chunk whose compressed size equals its raw
 * size (fit/src/exr_internal.h); small half images of noise hit it often
 * (btf synth --material lafortune --size 8 --format exr did, in 50 of 81
 * views). Every one of these must read back exactly. */
static void test_exr_small_half_round_trip(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_exr_small");
    char *path = btf_test_path(dir, "small.exr");
    float px[8 * 8 * 3];
    uint32_t h = 12345u;
    for (int k = 0; k < 800; k++) {
        /* sweep the compressibility across the raw size: the first values
         * are constant, the rest noise (representable in half) */
        int constant = (k * 7) % (8 * 8 * 3);
        for (int i = 0; i < 8 * 8 * 3; i++) {
            h = h * 1664525u + 1013904223u;
            px[i] = i < constant ? 0.5f : (float)(h >> 21) / 2048.0f;
        }
        btf_image_write_info wi = {
            .path = path, .width = 8, .height = 8, .channels = 3, .pixels = px, .bits = 16};
        assert_int_equal(btf_image_write_exr(&wi, NULL), BTF_OK);
        btf_image img;
        btf_image_load_info li = {.path = path};
        btf_error err = {0};
        btf_result r = btf_image_load(&li, &img, &err);
        if (r != BTF_OK)
            fail_msg("image %d: %s", k, err.message);
        for (int i = 0; i < 8 * 8 * 3; i++)
            if (img.pixels[i] != px[i])
                fail_msg("image %d value %d: wrote %g, read %g", k, i, px[i], img.pixels[i]);
        btf_image_free(&img);
    }
    free(path);
    free(dir);
}

static void test_exr_tiled_and_uint(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_exr_core");
    char *a = btf_test_path(dir, "tiled.exr"), *b = btf_test_path(dir, "uint.exr");
    char *c = btf_test_path(dir, "onlyA.exr");
    const int w = 37, h = 19; /* not a multiple of the 16x8 tiles */
    float *fx = random_pixels(w * h * 4, 7);
    static const char *const rgba[4] = {"R", "G", "B", "A"};
    write_exr_core(a, w, h, 5, -3, true, EXR_PIXEL_FLOAT, 4, rgba, fx);
    btf_image img;
    btf_error err = {0};
    assert_int_equal(load(a, BTF_COLORSPACE_AUTO, &img, &err), BTF_OK);
    assert_int_equal(img.bits, 32);
    for (int i = 0; i < w * h; i++)
        for (int k = 0; k < 3; k++)
            assert_true(img.pixels[3 * i + k] == fx[4 * i + k]);
    btf_image_free(&img);

    uint32_t *ux = malloc((size_t)w * h * sizeof *ux);
    for (int i = 0; i < w * h; i++)
        ux[i] = (uint32_t)(i * 131u);
    static const char *const y[1] = {"Y"};
    write_exr_core(b, w, h, -2, 7, false, EXR_PIXEL_UINT, 1, y, ux);
    assert_int_equal(load(b, BTF_COLORSPACE_AUTO, &img, &err), BTF_OK);
    assert_int_equal(img.bits, 32);
    for (int i = 0; i < w * h; i++)
        for (int k = 0; k < 3; k++)
            assert_true(img.pixels[3 * i + k] == (float)ux[i]);
    btf_image_free(&img);

    static const char *const alpha[1] = {"A"};
    write_exr_core(c, w, h, 0, 0, false, EXR_PIXEL_FLOAT, 1, alpha, fx);
    assert_int_equal(load(c, BTF_COLORSPACE_AUTO, &img, &err), BTF_ERROR_UNSUPPORTED);
    assert_non_null(strstr(err.message, c));
    free(ux);
    free(fx);
    free(a);
    free(b);
    free(c);
    free(dir);
}

static void test_exr_bad_values(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_exr_bad");
    char *a = btf_test_path(dir, "bad.exr");
    const int w = 8, h = 6;
    float px[8 * 6 * 3];
    struct {
        int x, y, c, ch, bits;
        float v;
        const char *what, *chname;
    } cases[] = {
        {3, 2, 1, 3, 32, NAN, "NaN", "G"},
        {7, 5, 2, 3, 32, INFINITY, "infinite", "B"},
        {0, 1, 0, 3, 16, -0.25f, "negative", "R"},
        {5, 0, 2, 3, 16, 1e6f, "infinite", "B"}, /* overflows half */
        {4, 4, 0, 1, 16, -1.0f, "negative", "Y"},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        int ch = cases[k].ch;
        for (int i = 0; i < w * h * ch; i++)
            px[i] = 0.5f;
        px[(cases[k].y * w + cases[k].x) * ch + cases[k].c] = cases[k].v;
        /* a later bad value must not be the one reported */
        px[w * h * ch - 1] = NAN;
        if (cases[k].x == 7 && cases[k].y == 5)
            px[w * h * ch - 1] = cases[k].v;
        assert_int_equal(write_img(a, w, h, ch, px, cases[k].bits, BTF_COLORSPACE_AUTO), BTF_OK);
        btf_image img;
        btf_error err = {0};
        assert_int_equal(load(a, BTF_COLORSPACE_AUTO, &img, &err), BTF_ERROR_BAD_VALUE);
        assert_null(img.pixels);
        char where[64];
        snprintf(where, sizeof where, "pixel (%d, %d) channel %s is %s", cases[k].x, cases[k].y,
                 cases[k].chname, cases[k].what);
        if (!strstr(err.message, a) || !strstr(err.message, where))
            fail_msg("case %zu: message '%s' lacks '%s'", k, err.message, where);
    }
    free(a);
    free(dir);
}

/* ---- JPEG ----------------------------------------------------------------- */

static char *find_real_jpeg(void) {
    const char *name = "Loewenkopf_klein_0001.jpg";
    const char *bases[2] = {getenv("BTF_TEST_DATA"), getenv("BTF_SHARED_DATA")};
    const char *subs[2] = {"rti/loewenkopf/jpg", "rti/loewenkopf"};
    char p[4096];
    for (int b = 0; b < 2; b++) {
        if (!bases[b] || !bases[b][0])
            continue;
        for (int s = 0; s < 2; s++) {
            snprintf(p, sizeof p, "%s/%s/%s", bases[b], subs[s], name);
            struct stat st;
            if (stat(p, &st) == 0)
                return strdup(p);
        }
    }
    return NULL;
}

static void check_jpeg_against_libjpeg(const char *path) {
    int w, h, comps;
    unsigned char *ref = decode_jpeg_ref(path, &w, &h, &comps);
    const btf_colorspace css[3] = {BTF_COLORSPACE_AUTO, BTF_COLORSPACE_LINEAR,
                                   BTF_COLORSPACE_GAMMA22};
    for (int k = 0; k < 3; k++) {
        btf_image img;
        btf_error err = {0};
        assert_int_equal(load(path, css[k], &img, &err), BTF_OK);
        btf_colorspace cs = css[k] == BTF_COLORSPACE_AUTO ? BTF_COLORSPACE_SRGB : css[k];
        assert_int_equal(img.format, BTF_IMAGE_FORMAT_JPEG);
        assert_int_equal(img.colorspace, cs);
        assert_int_equal(img.bits, 8);
        assert_int_equal(img.width, w);
        assert_int_equal(img.height, h);
        for (int i = 0; i < w * h; i++)
            for (int c = 0; c < 3; c++) {
                int code = ref[(size_t)i * comps + (comps == 3 ? c : 0)];
                assert_true(img.pixels[3 * i + c] == (float)ref_decode(cs, code / 255.0));
            }
        btf_image_free(&img);
    }
    int pw, ph;
    btf_image_format fmt;
    btf_error err = {0};
    assert_int_equal(btf_image_probe(path, &pw, &ph, &fmt, &err), BTF_OK);
    assert_int_equal(pw, w);
    assert_int_equal(ph, h);
    assert_int_equal(fmt, BTF_IMAGE_FORMAT_JPEG);
    free(ref);
}

static void test_jpeg_real_capture(void **state) {
    (void)state;
    char *p = find_real_jpeg();
    if (!p) {
        print_message("Loewenkopf capture not found; skipping\n");
        skip();
    }
    check_jpeg_against_libjpeg(p);
    free(p);
}

static void test_jpeg_gray_and_rgb(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_jpeg");
    char *g = make_jpeg(dir, "g.jpg", 1, 19, 13);
    char *c = make_jpeg(dir, "c.jpg", 3, 19, 13);
    check_jpeg_against_libjpeg(g);
    check_jpeg_against_libjpeg(c);
    btf_image img;
    btf_error err = {0};
    assert_int_equal(load(g, BTF_COLORSPACE_AUTO, &img, &err), BTF_OK);
    for (int i = 0; i < 19 * 13; i++)
        assert_true(img.pixels[3 * i] == img.pixels[3 * i + 1] &&
                    img.pixels[3 * i] == img.pixels[3 * i + 2]);
    btf_image_free(&img);
    free(g);
    free(c);
    free(dir);
}

/* ---- damaged input -------------------------------------------------------- */

static void check_truncations(const char *dir, const char *src, const char *name) {
    size_t n;
    unsigned char *bytes = btf_test_read_file(src, &n);
    assert_non_null(bytes);
    char *t = btf_test_path(dir, name);
    size_t lens[] = {0, 1, 4, 8, 20, 33, 60, n / 4, n / 2, (3 * n) / 4, n - 20, n - 2, n - 1};
    for (size_t k = 0; k < sizeof lens / sizeof lens[0]; k++) {
        if (lens[k] >= n)
            continue;
        unlink(t);
        assert_int_equal(btf_test_write_file(t, bytes, lens[k]), 0);
        btf_image img;
        btf_error err = {0};
        btf_result r = load(t, BTF_COLORSPACE_AUTO, &img, &err);
        if (r == BTF_OK)
            fail_msg("%s cut to %zu of %zu bytes was accepted", src, lens[k], n);
        assert_null(img.pixels);
        assert_non_null(strstr(err.message, t));
    }
    /* the complete file still loads */
    assert_int_equal(btf_test_write_file(t, bytes, n), 0);
    btf_image img;
    btf_error err = {0};
    assert_int_equal(load(t, BTF_COLORSPACE_AUTO, &img, &err), BTF_OK);
    btf_image_free(&img);
    free(t);
    free(bytes);
}

static void test_truncated_files(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_trunc");
    char *p8 = make_png(dir, "a.png", 8), *p16 = make_png(dir, "b.png", 16);
    char *j = make_jpeg(dir, "a.jpg", 3, 24, 24);
    char *eh = make_exr(dir, "a.exr", 16), *ef = make_exr(dir, "b.exr", 32);
    check_truncations(dir, p8, "t8.png");
    check_truncations(dir, p16, "t16.png");
    check_truncations(dir, j, "t.jpg");
    check_truncations(dir, eh, "th.exr");
    check_truncations(dir, ef, "tf.exr");
    free(p8);
    free(p16);
    free(j);
    free(eh);
    free(ef);
    free(dir);
}

static void test_garbage_and_wrong_names(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_garbage");
    char *g = btf_test_path(dir, "noise.png");
    unsigned char noise[600];
    uint64_t s = 9;
    for (size_t i = 0; i < sizeof noise; i++)
        noise[i] = (unsigned char)(rng_next(&s) >> 56);
    noise[0] = 0x11; /* no accidental magic */
    assert_int_equal(btf_test_write_file(g, noise, sizeof noise), 0);
    assert_fails_naming(g, BTF_ERROR_FORMAT);
    assert_int_equal(btf_test_write_file(g, "hello, world\n", 13), 0);
    assert_fails_naming(g, BTF_ERROR_FORMAT);
    assert_int_equal(btf_test_write_file(g, "", 0), 0);
    assert_fails_naming(g, BTF_ERROR_FORMAT);
    /* right magic, garbage behind it */
    static const unsigned char magics[3][8] = {{0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'},
                                               {0xff, 0xd8, 0xff, 0xe0},
                                               {0x76, 0x2f, 0x31, 0x01}};
    for (int m = 0; m < 3; m++) {
        memcpy(noise, magics[m], m == 0 ? 8 : 4);
        assert_int_equal(btf_test_write_file(g, noise, sizeof noise), 0);
        assert_fails_naming(g, BTF_OK);
    }
    /* a name that lies about the content: the content decides */
    char *j = make_jpeg(dir, "real.jpg", 3, 8, 8);
    char *p = make_png(dir, "real.png", 8);
    char *jp = btf_test_path(dir, "jpeg_named.png"), *pe = btf_test_path(dir, "png_named.exr");
    assert_int_equal(rename(j, jp), 0);
    assert_int_equal(rename(p, pe), 0);
    btf_image img;
    btf_error err = {0};
    assert_int_equal(load(jp, BTF_COLORSPACE_AUTO, &img, &err), BTF_OK);
    assert_int_equal(img.format, BTF_IMAGE_FORMAT_JPEG);
    btf_image_free(&img);
    assert_int_equal(load(pe, BTF_COLORSPACE_AUTO, &img, &err), BTF_OK);
    assert_int_equal(img.format, BTF_IMAGE_FORMAT_PNG);
    btf_image_free(&img);
    /* a directory and a missing file */
    assert_fails_naming(dir, BTF_ERROR_IO);
    char *missing = btf_test_path(dir, "missing.png");
    assert_fails_naming(missing, BTF_ERROR_NOT_FOUND);
    assert_int_equal(btf_image_probe(missing, NULL, NULL, NULL, &err), BTF_ERROR_NOT_FOUND);
    assert_non_null(strstr(err.message, missing));
    assert_int_equal(btf_image_load(NULL, &img, &err), BTF_ERROR_INVALID_ARGUMENT);
    btf_image_load_info li = {0};
    assert_int_equal(btf_image_load(&li, &img, &err), BTF_ERROR_INVALID_ARGUMENT);
    free(missing);
    free(j);
    free(p);
    free(jp);
    free(pe);
    free(g);
    free(dir);
}

static void test_max_pixels_and_probe(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_limit");
    char *files[3] = {make_png(dir, "a.png", 8), make_jpeg(dir, "a.jpg", 3, 12, 9),
                      make_exr(dir, "a.exr", 16)};
    const btf_image_format fmts[3] = {BTF_IMAGE_FORMAT_PNG, BTF_IMAGE_FORMAT_JPEG,
                                      BTF_IMAGE_FORMAT_EXR};
    for (int k = 0; k < 3; k++) {
        btf_image_load_info li = {0};
        li.path = files[k];
        li.max_pixels = 12 * 9 - 1;
        btf_image img;
        btf_error err = {0};
        assert_int_equal(btf_image_load(&li, &img, &err), BTF_ERROR_LIMIT);
        assert_null(img.pixels);
        assert_non_null(strstr(err.message, files[k]));
        li.max_pixels = 12 * 9;
        assert_int_equal(btf_image_load(&li, &img, &err), BTF_OK);
        btf_image_free(&img);

        int w = 0, h = 0;
        btf_image_format f = BTF_IMAGE_FORMAT_UNKNOWN;
        assert_int_equal(btf_image_probe(files[k], &w, &h, &f, &err), BTF_OK);
        assert_int_equal(w, 12);
        assert_int_equal(h, 9);
        assert_int_equal(f, fmts[k]);
    }
    /* the probe reads only the header: files cut inside their image data
     * still probe, and fail to load */
    for (int k = 0; k < 3; k++) {
        size_t n;
        unsigned char *bytes = btf_test_read_file(files[k], &n);
        assert_non_null(bytes);
        size_t at = n - 10;
        for (size_t i = 0; i + 4 < n && k < 2; i++) {
            if (k == 0 && memcmp(bytes + i, "IDAT", 4) == 0) {
                at = i + 4 + 10; /* into the first IDAT's data */
                break;
            }
            if (k == 1 && bytes[i] == 0xff && bytes[i + 1] == 0xda) {
                at = i + 2 + ((size_t)bytes[i + 2] << 8 | bytes[i + 3]) + 10; /* past SOS */
                break;
            }
        }
        assert_true(at < n);
        char *cut = btf_test_path(dir, k == 0 ? "cut.png" : k == 1 ? "cut.jpg" : "cut.exr");
        assert_int_equal(btf_test_write_file(cut, bytes, at), 0);
        int w = 0, h = 0;
        btf_error err = {0};
        assert_int_equal(btf_image_probe(cut, &w, &h, NULL, &err), BTF_OK);
        assert_int_equal(w, 12);
        assert_int_equal(h, 9);
        assert_fails_naming(cut, BTF_ERROR_FORMAT);
        free(bytes);
        free(cut);
    }
    for (int k = 0; k < 3; k++)
        free(files[k]);
    free(dir);
}

/* ---- writers -------------------------------------------------------------- */

static void test_write_errors_leave_nothing(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_write_err");
    float px[4 * 3 * 3] = {0};
    const char *names[4] = {"missing/out.png", "missing/out.exr", "file/out.png", "file/out.exr"};
    char *file = btf_test_path(dir, "file");
    assert_int_equal(btf_test_write_file(file, "x", 1), 0);
    for (int k = 0; k < 4; k++) {
        char *p = btf_test_path(dir, names[k]);
        btf_image_write_info wi = {0};
        wi.path = p;
        wi.width = 4;
        wi.height = 3;
        wi.channels = 3;
        wi.pixels = px;
        btf_error err = {0};
        assert_int_equal(btf_image_write(&wi, &err), BTF_ERROR_IO);
        assert_non_null(strstr(err.message, p));
        free(p);
    }
    assert_int_equal(count_entries(dir), 1); /* only "file": no temporaries */

    char *ok = btf_test_path(dir, "ok.png");
    btf_image_write_info wi = {0};
    wi.path = ok;
    wi.width = 4;
    wi.height = 3;
    wi.channels = 2;
    wi.pixels = px;
    btf_error err = {0};
    assert_int_equal(btf_image_write(&wi, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, ok));
    wi.channels = 3;
    wi.bits = 12;
    assert_int_equal(btf_image_write_png(&wi, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_image_write_exr(&wi, &err), BTF_ERROR_INVALID_ARGUMENT);
    wi.bits = 0;
    wi.pixels = NULL;
    assert_int_equal(btf_image_write(&wi, &err), BTF_ERROR_INVALID_ARGUMENT);
    wi.pixels = px;
    wi.width = 0;
    assert_int_equal(btf_image_write(&wi, &err), BTF_ERROR_INVALID_ARGUMENT);
    wi.width = 4;
    char *jpg = btf_test_path(dir, "x.jpg"), *tif = btf_test_path(dir, "x.tif");
    wi.path = jpg;
    assert_int_equal(btf_image_write(&wi, &err), BTF_ERROR_UNSUPPORTED);
    wi.path = tif;
    assert_int_equal(btf_image_write(&wi, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(count_entries(dir), 1);
    /* a successful write replaces an existing file and leaves no temporary */
    wi.path = ok;
    assert_int_equal(btf_test_write_file(ok, "old", 3), 0);
    assert_int_equal(btf_image_write(&wi, &err), BTF_OK);
    assert_int_equal(count_entries(dir), 2);
    btf_image img;
    assert_int_equal(load(ok, BTF_COLORSPACE_AUTO, &img, &err), BTF_OK);
    btf_image_free(&img);
    free(jpg);
    free(tif);
    free(ok);
    free(file);
    free(dir);
}

typedef struct counting_alloc {
    int live, total;
} counting_alloc;

static void *count_alloc(void *user, size_t size) {
    counting_alloc *c = user;
    c->live++;
    c->total++;
    return malloc(size);
}

static void count_free(void *user, void *p) {
    counting_alloc *c = user;
    c->live--;
    free(p);
}

static void test_allocator_is_used(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_alloc");
    char *files[3] = {make_png(dir, "a.png", 16), make_jpeg(dir, "a.jpg", 3, 12, 9),
                      make_exr(dir, "a.exr", 32)};
    counting_alloc c = {0, 0};
    btf_allocator a = {count_alloc, count_free, &c};
    for (int k = 0; k < 3; k++) {
        btf_image_load_info li = {0};
        li.path = files[k];
        li.allocator = &a;
        btf_image img;
        btf_error err = {0};
        assert_int_equal(btf_image_load(&li, &img, &err), BTF_OK);
        assert_int_equal(c.live, 1); /* the pixels; scratch buffers are back */
        btf_image_free(&img);
        assert_int_equal(c.live, 0);
    }
    assert_true(c.total >= 3);
    for (int k = 0; k < 3; k++)
        free(files[k]);
    free(dir);
}

/* ---- robustness ----------------------------------------------------------- */

static uint32_t crc32_png(const unsigned char *p, size_t n) {
    uint32_t c = 0xffffffffu;
    for (size_t i = 0; i < n; i++) {
        c ^= p[i];
        for (int k = 0; k < 8; k++)
            c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
    }
    return c ^ 0xffffffffu;
}

/* Re-seals every chunk whose length still parses, so that a flipped byte
 * gets past libpng's CRC check and into the decoder proper. */
static void fix_png_crcs(unsigned char *b, size_t n) {
    size_t pos = 8;
    while (pos + 12 <= n) {
        size_t len =
            (size_t)b[pos] << 24 | (size_t)b[pos + 1] << 16 | (size_t)b[pos + 2] << 8 | b[pos + 3];
        if (len > n - pos - 12)
            break;
        uint32_t c = crc32_png(b + pos + 4, len + 4);
        unsigned char *q = b + pos + 8 + len;
        q[0] = (unsigned char)(c >> 24);
        q[1] = (unsigned char)(c >> 16);
        q[2] = (unsigned char)(c >> 8);
        q[3] = (unsigned char)c;
        pos += 12 + len;
    }
}

static void mutate_loop(const char *dir, const char *src, const char *name, int rounds,
                        uint64_t seed) {
    size_t n;
    unsigned char *orig = btf_test_read_file(src, &n);
    assert_non_null(orig);
    unsigned char *buf = malloc(n);
    char *t = btf_test_path(dir, name);
    uint64_t s = seed;
    int ok = 0;
    for (int r = 0; r < rounds; r++) {
        memcpy(buf, orig, n);
        int flips = 1 + (int)(rng_next(&s) % 4);
        for (int f = 0; f < flips; f++) {
            size_t at = (size_t)(rng_next(&s) % n);
            buf[at] ^= (unsigned char)(1 + rng_next(&s) % 255);
        }
        if ((r & 1) && memcmp(orig, "\x89PNG", 4) == 0)
            fix_png_crcs(buf, n);
        /* a fresh file each time: truncating one in place makes ext4 flush it */
        unlink(t);
        assert_int_equal(btf_test_write_file(t, buf, n), 0);
        btf_image img;
        btf_error err = {0};
        btf_image_load_info li = {0};
        li.path = t;
        li.max_pixels = 1u << 20;
        btf_result res = btf_image_load(&li, &img, &err);
        if (res == BTF_OK) {
            ok++;
            assert_true(img.width > 0 && img.height > 0);
            assert_true(all_finite(&img));
            btf_image_free(&img);
        } else {
            assert_null(img.pixels);
            assert_true(err.message[0] != '\0');
        }
        int w, h;
        (void)btf_image_probe(t, &w, &h, NULL, &err);
    }
    print_message("%s: %d of %d mutants decoded\n", name, ok, rounds);
    free(t);
    free(buf);
    free(orig);
}

static void test_mutations_never_crash(void **state) {
    (void)state;
    char *dir = btf_test_dir("image_mutate");
    char *p = make_png(dir, "a.png", 8), *p16 = make_png(dir, "b.png", 16);
    char *j = make_jpeg(dir, "a.jpg", 3, 16, 16), *jg = make_jpeg(dir, "g.jpg", 1, 16, 16);
    char *e = make_exr(dir, "a.exr", 16), *ef = make_exr(dir, "b.exr", 32);
    mutate_loop(dir, p, "m8.png", 200, 101);
    mutate_loop(dir, p16, "m16.png", 100, 102);
    mutate_loop(dir, j, "m.jpg", 200, 103);
    mutate_loop(dir, jg, "mg.jpg", 100, 104);
    mutate_loop(dir, e, "mh.exr", 200, 105);
    mutate_loop(dir, ef, "mf.exr", 100, 106);
    free(p);
    free(p16);
    free(j);
    free(jg);
    free(e);
    free(ef);
    free(dir);
}

/* Issue 14 item 1: OpenEXR flavours beyond plain RGB/Y, from the EXR seeds
 * of the fuzz corpus (btf_fuzz_make_seeds). A Y file with two channels not
 * read and a luminance/chroma file (Y, RY, BY subsampled 2x2) crashed in
 * OpenEXRCore's unpacker; YC and subsampled R, G, B are refused, naming the
 * file, by the load and by the probe alike. */
static void test_exr_flavours(void **state) {
    (void)state;
    char path[4096];
    btf_image img;
    btf_error err;
    int w = 0, h = 0;
    btf_image_format fmt;

    snprintf(path, sizeof path, "%s/y-two-unread.exr", BTF_TEST_IMAGE_CORPUS);
    assert_int_equal(load(path, BTF_COLORSPACE_AUTO, &img, &err), BTF_OK);
    assert_int_equal(img.width, 4);
    assert_int_equal(img.height, 4);
    for (int y = 0; y < 4; y++)
        for (int x = 0; x < 4; x++)
            for (int c = 0; c < 3; c++)
                assert_float_equal(img.pixels[(y * 4 + x) * 3 + c], 0.1f + 0.01f * (float)x, 1e-3);
    btf_image_free(&img);

    snprintf(path, sizeof path, "%s/rgb-subsampled-extra.exr", BTF_TEST_IMAGE_CORPUS);
    assert_int_equal(load(path, BTF_COLORSPACE_AUTO, &img, &err), BTF_OK);
    assert_float_equal(img.pixels[3 * 3 + 1], 0.13f, 1e-3);
    btf_image_free(&img);

    static const char *const refused[][2] = {
        {"yc-luma-chroma.exr", "luminance/chroma"},
        {"yca-luma-chroma-alpha.exr", "luminance/chroma"},
        {"rgb-subsampled.exr", "subsampled"},
    };
    for (size_t i = 0; i < sizeof refused / sizeof refused[0]; i++) {
        snprintf(path, sizeof path, "%s/%s", BTF_TEST_IMAGE_CORPUS, refused[i][0]);
        memset(&img, 0, sizeof img);
        assert_int_equal(load(path, BTF_COLORSPACE_AUTO, &img, &err), BTF_ERROR_UNSUPPORTED);
        assert_null(img.pixels);
        assert_non_null(strstr(err.message, path));
        assert_non_null(strstr(err.message, refused[i][1]));
        assert_int_equal(btf_image_probe(path, &w, &h, &fmt, &err), BTF_ERROR_UNSUPPORTED);
        assert_non_null(strstr(err.message, refused[i][1]));
    }
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_names),
        cmocka_unit_test(test_exr_small_half_round_trip),
        cmocka_unit_test(test_transfer_tables),
        cmocka_unit_test(test_png8_srgb_round_trip),
        cmocka_unit_test(test_png16_round_trip),
        cmocka_unit_test(test_png_linear_and_override),
        cmocka_unit_test(test_png_gray_replicated),
        cmocka_unit_test(test_png_color_types),
        cmocka_unit_test(test_exr_round_trips),
        cmocka_unit_test(test_exr_tiled_and_uint),
        cmocka_unit_test(test_exr_bad_values),
        cmocka_unit_test(test_jpeg_real_capture),
        cmocka_unit_test(test_jpeg_gray_and_rgb),
        cmocka_unit_test(test_truncated_files),
        cmocka_unit_test(test_garbage_and_wrong_names),
        cmocka_unit_test(test_max_pixels_and_probe),
        cmocka_unit_test(test_write_errors_leave_nothing),
        cmocka_unit_test(test_allocator_is_used),
        cmocka_unit_test(test_mutations_never_crash),
        cmocka_unit_test(test_exr_flavours),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
