/* btfkit: image files in and out through libpng, libjpeg-turbo and OpenEXRCore.
 *
 * In memory an image is always linear-light float RGB (3 channels,
 * interleaved, row-major, top row first). 8- and 16-bit files are decoded
 * from their transfer function (sRGB unless told otherwise); EXR is linear. */
#ifndef BTF_IMAGE_H
#define BTF_IMAGE_H

#include "btf_common.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum btf_image_format {
    BTF_IMAGE_FORMAT_UNKNOWN = 0,
    BTF_IMAGE_FORMAT_PNG,
    BTF_IMAGE_FORMAT_JPEG,
    BTF_IMAGE_FORMAT_EXR,
} btf_image_format;

/* The transfer function of stored integer pixel values. AUTO means: sRGB for
 * 8/16-bit files, linear for EXR. The chosen one is recorded in the image.
 * (AUTO on a PNG honours an explicit linear tag, gAMA = 1.0, as
 * btf_image_write_png writes for LINEAR; any other PNG is sRGB.) */
typedef enum btf_colorspace {
    BTF_COLORSPACE_AUTO = 0,
    BTF_COLORSPACE_LINEAR,
    BTF_COLORSPACE_SRGB,
    BTF_COLORSPACE_GAMMA22, /* pure power 2.2, as some RTI rigs write */
} btf_colorspace;

const char *btf_image_format_name(btf_image_format format); /* "png", "jpeg", "exr" */
const char *
btf_colorspace_name(btf_colorspace colorspace); /* "auto", "linear", "srgb", "gamma2.2" */
btf_image_format btf_image_format_from_path(const char *path); /* by extension, case-insensitive */

typedef struct btf_image {
    int width, height;
    float *pixels;             /* width*height*3 linear floats */
    btf_image_format format;   /* what the file was */
    btf_colorspace colorspace; /* transfer function that was decoded */
    int bits;                  /* 8, 16 (PNG/JPEG) or 16/32 (EXR half/float) */
    btf_allocator allocator;   /* copy of the load info's (zero: malloc), for btf_image_free */
} btf_image;

typedef struct btf_image_load_info {
    const char *path;
    btf_colorspace colorspace;      /* override, AUTO by default; EXR is always linear */
    const btf_allocator *allocator; /* NULL: malloc */
    size_t max_pixels;              /* refuse larger images before allocating; 0: 1<<28 */
} btf_image_load_info;

/* Reads PNG (gray/RGB/RGBA, palette, 8/16-bit), JPEG (gray/RGB) or EXR
 * (half/float/uint, scanline or tiled, first part, channels R,G,B or Y).
 * Alpha is dropped, gray is replicated to RGB. Refuses truncated or corrupt
 * files, and NaN, Inf or negative values in an EXR, naming the file. The
 * format is identified by the file's content, not its extension. An EXR's
 * data window is the image. Errors: NOT_FOUND, IO, FORMAT, UNSUPPORTED,
 * LIMIT (size over max_pixels, checked before allocating), BAD_VALUE. */
btf_result btf_image_load(const btf_image_load_info *info, btf_image *out, btf_error *err);
void btf_image_free(btf_image *image);

/* Reads only the header: size and format. */
btf_result btf_image_probe(const char *path, int *width, int *height, btf_image_format *format,
                           btf_error *err);

typedef struct btf_image_write_info {
    const char *path;
    int width, height;
    int channels;              /* 1 (gray) or 3 (RGB) */
    const float *pixels;       /* width*height*channels linear floats */
    int bits;                  /* PNG: 8 or 16; EXR: 16 (half) or 32 (float); 0: 8 / 16 */
    btf_colorspace colorspace; /* PNG encoding: SRGB (default for AUTO), LINEAR or GAMMA22 */
} btf_image_write_info;

/* Writes atomically (temporary file, then rename). PNG values are clamped to
 * [0,1] and encoded; EXR values are written as they are (ZIP compression). */
btf_result btf_image_write_png(const btf_image_write_info *info, btf_error *err);
btf_result btf_image_write_exr(const btf_image_write_info *info, btf_error *err);
/* Chooses the writer from the path's extension. */
btf_result btf_image_write(const btf_image_write_info *info, btf_error *err);

#ifdef __cplusplus
}
#endif

#endif /* BTF_IMAGE_H */
