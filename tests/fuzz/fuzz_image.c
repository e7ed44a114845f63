/* The image readers (PNG, JPEG, EXR) through btf_image_load, which picks the
 * decoder from the file's content: one harness reaches all three. */
#include "btf_fuzz.h"

#include "btf/btf_image.h"

#include <math.h>
#include <stdio.h>

/* Small enough that the fuzzer's 2 GB memory limit is never the finding;
 * the size check before allocating is exercised all the same. */
#define FUZZ_MAX_PIXELS ((size_t)1 << 20)

int btf_fuzz_image(const uint8_t *data, size_t size) {
    char path[512];
    if (!btf_fuzz_write_temp("image", ".img", data, size, path, sizeof path))
        return 0;
    static const btf_colorspace spaces[] = {BTF_COLORSPACE_AUTO, BTF_COLORSPACE_GAMMA22};
    /* The override only matters for 8/16-bit files; one byte of the input
     * picks it so that both decode paths are covered. */
    btf_colorspace cs = spaces[size > 0 ? data[size - 1] & 1 : 0];
    btf_image_load_info info = {.path = path, .colorspace = cs, .max_pixels = FUZZ_MAX_PIXELS};
    btf_image img;
    btf_error err;
    err.message[0] = '\0';
    btf_result r = btf_image_load(&info, &img, &err);
    if (r == BTF_OK) {
        if (img.width <= 0 || img.height <= 0 || !img.pixels)
            btf_fuzz_fail("image", "success without pixels");
        if ((size_t)img.width * (size_t)img.height > FUZZ_MAX_PIXELS)
            btf_fuzz_fail("image", "image over max_pixels accepted");
        if (img.format == BTF_IMAGE_FORMAT_UNKNOWN)
            btf_fuzz_fail("image", "success with an unknown format");
        size_t n = (size_t)img.width * img.height * 3;
        for (size_t i = 0; i < n; i++)
            if (!isfinite(img.pixels[i]) || img.pixels[i] < 0.0f)
                btf_fuzz_fail("image", "NaN, Inf or negative pixel accepted");
        btf_image_free(&img);
    } else if (!err.message[0]) {
        btf_fuzz_fail("image", "error without a message");
    }

    /* The header-only probe must agree with the full load on what it accepts. */
    int w = 0, h = 0;
    btf_image_format fmt;
    err.message[0] = '\0';
    btf_result rp = btf_image_probe(path, &w, &h, &fmt, &err);
    if (rp == BTF_OK && (w <= 0 || h <= 0))
        btf_fuzz_fail("image", "probe succeeded with a non-positive size");
    if (rp != BTF_OK && !err.message[0])
        btf_fuzz_fail("image", "probe error without a message");
    if (r == BTF_OK && rp != BTF_OK)
        btf_fuzz_fail("image", "probe refused a file that loads");
    remove(path);
    return 0;
}
