/* Image I/O front end: format names and detection and the load/probe/write
 * dispatch. The codecs live in image_png.c, image_jpeg.c and image_exr.c; the
 * helpers they share (transfer functions, size checks) in image_codec.c, so
 * the front end calls the codecs and nothing calls back. */
#include "image/image_internal.h"

#include <errno.h>
#include <fcntl.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

const char *btf_image_format_name(btf_image_format format) {
    switch (format) {
    case BTF_IMAGE_FORMAT_PNG:
        return "png";
    case BTF_IMAGE_FORMAT_JPEG:
        return "jpeg";
    case BTF_IMAGE_FORMAT_EXR:
        return "exr";
    case BTF_IMAGE_FORMAT_UNKNOWN:
        break;
    }
    return "unknown";
}

const char *btf_colorspace_name(btf_colorspace colorspace) {
    switch (colorspace) {
    case BTF_COLORSPACE_AUTO:
        return "auto";
    case BTF_COLORSPACE_LINEAR:
        return "linear";
    case BTF_COLORSPACE_SRGB:
        return "srgb";
    case BTF_COLORSPACE_GAMMA22:
        return "gamma2.2";
    }
    return "unknown";
}

/* ASCII only: locale-dependent tolower() would make ".PNG" depend on the
 * process locale. */
static bool ext_equal(const char *ext, const char *want) {
    for (; *ext && *want; ext++, want++) {
        char c = *ext;
        if (c >= 'A' && c <= 'Z')
            c = (char)(c - 'A' + 'a');
        if (c != *want)
            return false;
    }
    return *ext == '\0' && *want == '\0';
}

btf_image_format btf_image_format_from_path(const char *path) {
    if (!path)
        return BTF_IMAGE_FORMAT_UNKNOWN;
    const char *slash = strrchr(path, '/');
    const char *name = slash ? slash + 1 : path;
    const char *dot = strrchr(name, '.');
    if (!dot || dot == name)
        return BTF_IMAGE_FORMAT_UNKNOWN;
    const char *ext = dot + 1;
    if (ext_equal(ext, "png"))
        return BTF_IMAGE_FORMAT_PNG;
    if (ext_equal(ext, "jpg") || ext_equal(ext, "jpeg"))
        return BTF_IMAGE_FORMAT_JPEG;
    if (ext_equal(ext, "exr"))
        return BTF_IMAGE_FORMAT_EXR;
    return BTF_IMAGE_FORMAT_UNKNOWN;
}

/* ---- dispatch ------------------------------------------------------------ */

static const unsigned char png_magic[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
static const unsigned char jpeg_magic[3] = {0xff, 0xd8, 0xff};
static const unsigned char exr_magic[4] = {0x76, 0x2f, 0x31, 0x01};

/* Opens the file and identifies it by its content: a dataset's names can
 * lie (a JPEG saved as .png), its magic numbers do not. */
static btf_result open_and_sniff(const char *path, FILE **fp, btf_image_format *format,
                                 btf_error *err) {
    *fp = NULL;
    /* Non-blocking, so that a FIFO (or a device) named like an image does not
     * hang the open; anything but a regular file is refused. */
    int fd = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) {
        int e = errno;
        return btf__fail(err, e == ENOENT ? BTF_ERROR_NOT_FOUND : BTF_ERROR_IO,
                         "%s: cannot open: %s", path, strerror(e));
    }
    struct stat st;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        bool dir = S_ISDIR(st.st_mode);
        close(fd);
        return btf__fail(err, BTF_ERROR_IO, "%s: not a regular file (%s), not an image", path,
                         dir                    ? "a folder"
                         : S_ISFIFO(st.st_mode) ? "a FIFO"
                         : S_ISSOCK(st.st_mode) ? "a socket"
                                                : "a device");
    }
    int fl = fcntl(fd, F_GETFL);
    if (fl >= 0)
        fcntl(fd, F_SETFL, fl & ~O_NONBLOCK);
    FILE *f = fdopen(fd, "rb");
    if (!f) {
        int e = errno;
        close(fd);
        return btf__fail(err, BTF_ERROR_IO, "%s: cannot open: %s", path, strerror(e));
    }
    unsigned char head[8];
    size_t n = fread(head, 1, sizeof head, f);
    if (n < sizeof head && ferror(f)) {
        int e = errno;
        fclose(f);
        return btf__fail(err, BTF_ERROR_IO, "%s: cannot read: %s", path, strerror(e));
    }
    if (n >= sizeof png_magic && memcmp(head, png_magic, sizeof png_magic) == 0)
        *format = BTF_IMAGE_FORMAT_PNG;
    else if (n >= sizeof jpeg_magic && memcmp(head, jpeg_magic, sizeof jpeg_magic) == 0)
        *format = BTF_IMAGE_FORMAT_JPEG;
    else if (n >= sizeof exr_magic && memcmp(head, exr_magic, sizeof exr_magic) == 0)
        *format = BTF_IMAGE_FORMAT_EXR;
    else {
        fclose(f);
        if (n == 0)
            return btf__fail(err, BTF_ERROR_FORMAT, "%s: empty file, not an image", path);
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: not a PNG, JPEG or OpenEXR file", path);
    }
    if (fseek(f, 0, SEEK_SET) != 0) {
        int e = errno;
        fclose(f);
        return btf__fail(err, BTF_ERROR_IO, "%s: cannot seek: %s", path, strerror(e));
    }
    *fp = f;
    return BTF_OK;
}

btf_result btf_image_load(const btf_image_load_info *info, btf_image *out, btf_error *err) {
    if (out)
        memset(out, 0, sizeof *out);
    if (!info || !out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_image_load: %s is NULL",
                         info ? "out" : "info");
    const char *path = info->path;
    if (!path || !path[0])
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_image_load: no path given");
    out->allocator = btf__allocator_copy(info->allocator);
    btf_colorspace cs = info->colorspace;
    if (cs != BTF_COLORSPACE_AUTO && cs != BTF_COLORSPACE_LINEAR && cs != BTF_COLORSPACE_SRGB &&
        cs != BTF_COLORSPACE_GAMMA22)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: unknown colorspace %d", path,
                         (int)cs);
    size_t max_pixels = info->max_pixels ? info->max_pixels : (size_t)1 << 28;

    FILE *f;
    btf_image_format format;
    btf_result r = open_and_sniff(path, &f, &format, err);
    if (r != BTF_OK)
        return r;
    if (format == BTF_IMAGE_FORMAT_PNG)
        r = btf__png_load(f, path, cs, max_pixels, info->allocator, out, err);
    else if (format == BTF_IMAGE_FORMAT_JPEG)
        r = btf__jpeg_load(f, path, cs, max_pixels, info->allocator, out, err);
    else
        r = btf__exr_load(f, path, max_pixels, info->allocator, out, err);
    fclose(f);
    if (r != BTF_OK) {
        btf__free(info->allocator, out->pixels);
        memset(out, 0, sizeof *out);
        return r;
    }
    out->format = format;
    return BTF_OK;
}

void btf_image_free(btf_image *image) {
    if (!image)
        return;
    btf__free(&image->allocator, image->pixels);
    memset(image, 0, sizeof *image);
}

btf_result btf_image_probe(const char *path, int *width, int *height, btf_image_format *format,
                           btf_error *err) {
    if (!path || !path[0])
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_image_probe: no path given");
    FILE *f;
    btf_image_format fmt;
    btf_result r = open_and_sniff(path, &f, &fmt, err);
    if (r != BTF_OK)
        return r;
    int w = 0, h = 0;
    if (fmt == BTF_IMAGE_FORMAT_PNG)
        r = btf__png_probe(f, path, &w, &h, err);
    else if (fmt == BTF_IMAGE_FORMAT_JPEG)
        r = btf__jpeg_probe(f, path, &w, &h, err);
    else
        r = btf__exr_probe(f, path, &w, &h, err);
    fclose(f);
    if (r != BTF_OK)
        return r;
    if (width)
        *width = w;
    if (height)
        *height = h;
    if (format)
        *format = fmt;
    return BTF_OK;
}

btf_result btf_image_write(const btf_image_write_info *info, btf_error *err) {
    if (!info || !info->path || !info->path[0])
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_image_write: no output path given");
    switch (btf_image_format_from_path(info->path)) {
    case BTF_IMAGE_FORMAT_PNG:
        return btf_image_write_png(info, err);
    case BTF_IMAGE_FORMAT_EXR:
        return btf_image_write_exr(info, err);
    case BTF_IMAGE_FORMAT_JPEG:
        return btf__fail(err, BTF_ERROR_UNSUPPORTED,
                         "%s: writing JPEG is not supported (lossy); use .png or .exr", info->path);
    case BTF_IMAGE_FORMAT_UNKNOWN:
        break;
    }
    return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                     "%s: unknown image extension; use .png or .exr", info->path);
}
