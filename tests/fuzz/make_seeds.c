/* btf_fuzz_make_seeds DIR: writes the binary seed files of the material and
 * image corpora with libbtf_fit's own writers, so that the seeds are valid
 * files of every variant the readers take and can be remade after a format
 * change. Tiny on purpose: the fuzzer mutates faster the smaller a seed is. */
#include "btf/btf_image.h"
#include "btf/btf_compress.h"
#include "btf/btf_material.h"

#include <openexr.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int fail(const char *what, const btf_error *err) {
    fprintf(stderr, "btf_fuzz_make_seeds: %s: %s\n", what, err->message);
    return 1;
}

/* codebook > 0: written compressed (btf_material_compress, index_views views a map);
 * diffuse > 0: the shared lobe shape, the last lobe the diffuse term of that
 * exponent (format version 4) */
static int write_material_dz(const char *dir, const char *file, btf_model_kind model, int lobes,
                             int degree, btf_precision precision, int n_views_written, int codebook,
                             int index_views, double diffuse) {
    btf_direction views[2] = {btf_direction_from_angles(0, 0), btf_direction_from_angles(30, 90)};
    btf_direction lights[4] = {btf_direction_from_angles(0, 0), btf_direction_from_angles(30, 0),
                               btf_direction_from_angles(45, 120),
                               btf_direction_from_angles(60, 240)};
    btf_sampling vs = {.kind = BTF_SAMPLING_CUSTOM, .count = 2, .dirs = views};
    btf_sampling ls = {.kind = BTF_SAMPLING_CUSTOM, .count = 4, .dirs = lights};
    btf_material_create_info ci = {.model = model,
                                   .lobes = lobes,
                                   .width = 2,
                                   .height = 2,
                                   .poly_degree = degree,
                                   .lobe_shape = diffuse > 0.0 ? BTF_LOBE_SHAPE_SHARED
                                                               : BTF_LOBE_SHAPE_PER_CHANNEL,
                                   .diffuse = diffuse,
                                   .precision = precision,
                                   .views = &vs,
                                   .lights = &ls};
    btf_material m;
    btf_error err;
    if (btf_material_create(&ci, &m, &err) != BTF_OK)
        return fail(file, &err);
    snprintf(m.settings, sizeof m.settings, "model=%s seed=fuzz", btf_model_name(model));
    for (int v = 0; v < n_views_written; v++) {
        if (btf_material_alloc_view(&m, v, &err) != BTF_OK)
            return fail(file, &err);
        size_t n = (size_t)m.width * m.height * 3 * m.n_params;
        for (size_t i = 0; i < n; i++) {
            int k = (int)(i % (size_t)m.n_params);
            float val = 0.1f + 0.05f * (float)((i * 7 + (size_t)v) % 11);
            /* A valid lobe: unit direction straight up, positive exponent. */
            if (model == BTF_MODEL_LAFORTUNE || model == BTF_MODEL_LAFORTUNE_POLY)
                val = k % 5 == 1 || k % 5 == 2 ? 0.0f : k % 5 == 3 ? 1.0f : k % 5 == 4 ? 8.0f : val;
            if (diffuse > 0.0 && k == 5 * (lobes - 1) + 4)
                val = (float)diffuse;
            m.params[v][i] = val;
        }
    }
    if (degree > 0) {
        size_t imgs = (size_t)m.n_views * m.n_lights * 3;
        for (size_t i = 0; i < imgs; i++) {
            for (int j = 0; j <= degree; j++)
                m.poly[i * (size_t)(degree + 1) + (size_t)j] = j == 1 ? 1.0f : 0.0f;
            m.poly_range[2 * i] = 0.0f;
            m.poly_range[2 * i + 1] = 1.0f;
        }
    }
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, file);
    if (codebook > 0) {
        btf_compress_info zi = {.codebook_size = codebook, .index_views = index_views};
        btf_material z;
        if (btf_material_compress(&m, &zi, &z, &err) != BTF_OK) {
            btf_material_free(&m);
            return fail(file, &err);
        }
        btf_material_free(&m);
        m = z;
    }
    btf_result r = btf_material_write(path, &m, &err);
    btf_material_free(&m);
    return r == BTF_OK ? 0 : fail(path, &err);
}

static int write_material_z(const char *dir, const char *file, btf_model_kind model, int lobes,
                            int degree, btf_precision precision, int n_views_written, int codebook,
                            int index_views) {
    return write_material_dz(dir, file, model, lobes, degree, precision, n_views_written, codebook,
                             index_views, 0.0);
}

static int write_material(const char *dir, const char *file, btf_model_kind model, int lobes,
                          int degree, btf_precision precision, int n_views_written) {
    return write_material_z(dir, file, model, lobes, degree, precision, n_views_written, 0, 0);
}

static int write_image(const char *dir, const char *file, int w, int h, int channels, int bits,
                       btf_colorspace cs) {
    float px[8 * 8 * 3];
    for (int i = 0; i < w * h * channels; i++)
        px[i] = (float)((i * 37) % 64) / 63.0f;
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, file);
    btf_image_write_info wi = {.path = path,
                               .width = w,
                               .height = h,
                               .channels = channels,
                               .pixels = px,
                               .bits = bits,
                               .colorspace = cs};
    btf_error err;
    if (btf_image_write(&wi, &err) != BTF_OK)
        return fail(path, &err);
    return 0;
}

/* An OpenEXR file with the given channels (name, x and y sampling) written
 * straight through OpenEXRCore, for the flavours btf_image_write_exr does not
 * write: luminance/chroma (Y plus 2x2-subsampled RY, BY, as OpenEXR's
 * RgbaOutputFile writes with WRITE_YC) and other subsampled channels. */
typedef struct seed_channel {
    const char *name;
    int xs, ys;
} seed_channel;

static int write_exr_channels(const char *dir, const char *file, int w, int h,
                              const seed_channel *chs, int n) {
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, file);
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    exr_context_t ctxt = NULL;
    exr_result_t rv = exr_start_write(&ctxt, path, EXR_WRITE_FILE_DIRECTLY, &init);
    int part = 0;
    if (rv == EXR_ERR_SUCCESS)
        rv = exr_add_part(ctxt, "", EXR_STORAGE_SCANLINE, &part);
    if (rv == EXR_ERR_SUCCESS)
        rv = exr_initialize_required_attr_simple(ctxt, part, w, h, EXR_COMPRESSION_NONE);
    for (int c = 0; c < n && rv == EXR_ERR_SUCCESS; c++)
        rv = exr_add_channel(ctxt, part, chs[c].name, EXR_PIXEL_HALF, EXR_PERCEPTUALLY_LOGARITHMIC,
                             chs[c].xs, chs[c].ys);
    if (rv == EXR_ERR_SUCCESS)
        rv = exr_write_header(ctxt);
    float px[64];
    for (int i = 0; i < 64; i++)
        px[i] = 0.1f + 0.01f * (float)(i % 17);
    exr_encode_pipeline_t enc;
    bool enc_init = false;
    for (int y = 0; y < h && rv == EXR_ERR_SUCCESS; y++) {
        exr_chunk_info_t ci;
        rv = exr_write_scanline_chunk_info(ctxt, part, y, &ci);
        if (rv == EXR_ERR_SUCCESS)
            rv = enc_init ? exr_encoding_update(ctxt, part, &ci, &enc)
                          : exr_encoding_initialize(ctxt, part, &ci, &enc);
        if (rv != EXR_ERR_SUCCESS)
            break;
        bool first = !enc_init;
        enc_init = true;
        for (int i = 0; i < enc.channel_count; i++) {
            exr_coding_channel_info_t *ch = &enc.channels[i];
            ch->encode_from_ptr = (const uint8_t *)px;
            ch->user_pixel_stride = (int32_t)sizeof(float);
            ch->user_line_stride = (int32_t)(ch->width * (int32_t)sizeof(float));
            ch->user_data_type = EXR_PIXEL_FLOAT;
            ch->user_bytes_per_element = (int16_t)sizeof(float);
        }
        if (first)
            rv = exr_encoding_choose_default_routines(ctxt, part, &enc);
        if (rv == EXR_ERR_SUCCESS)
            rv = exr_encoding_run(ctxt, part, &enc);
    }
    if (enc_init)
        exr_encoding_destroy(ctxt, &enc);
    exr_result_t fin = ctxt ? exr_finish(&ctxt) : EXR_ERR_SUCCESS;
    if (rv != EXR_ERR_SUCCESS || fin != EXR_ERR_SUCCESS) {
        fprintf(stderr, "btf_fuzz_make_seeds: %s: %s\n", path,
                exr_get_default_error_message(rv != EXR_ERR_SUCCESS ? rv : fin));
        return 1;
    }
    return 0;
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: btf_fuzz_make_seeds MATERIAL_DIR IMAGE_DIR\n");
        return 2;
    }
    const char *md = argv[1], *id = argv[2];
    int bad = 0;
    bad |= write_material(md, "laf-poly-half.exr", BTF_MODEL_LAFORTUNE_POLY, 1, 2,
                          BTF_PRECISION_HALF, 2);
    bad |= write_material(md, "laf2-float.exr", BTF_MODEL_LAFORTUNE, 2, 0, BTF_PRECISION_FLOAT, 2);
    bad |= write_material(md, "ptm-shard.exr", BTF_MODEL_PTM, 0, 0, BTF_PRECISION_HALF, 1);
    bad |= write_material(md, "hsh-float.exr", BTF_MODEL_HSH, 0, 0, BTF_PRECISION_FLOAT, 2);
    /* format version 3: codebooks and index maps */
    bad |= write_material_z(md, "laf-poly-z2.exr", BTF_MODEL_LAFORTUNE_POLY, 1, 2,
                            BTF_PRECISION_HALF, 2, 2, 1);
    bad |= write_material_z(md, "laf-z3-shared-map.exr", BTF_MODEL_LAFORTUNE, 1, 0,
                            BTF_PRECISION_FLOAT, 2, 3, 2);
    /* format version 4: the diffuse term as three albedo channels */
    bad |= write_material_dz(md, "laf-poly-diffuse-half.exr", BTF_MODEL_LAFORTUNE_POLY, 2, 2,
                             BTF_PRECISION_HALF, 2, 0, 0, 2.0);
    bad |= write_material_dz(md, "laf-diffuse-z2.exr", BTF_MODEL_LAFORTUNE, 2, 0,
                             BTF_PRECISION_FLOAT, 2, 2, 1, 2.0);
    bad |= write_image(id, "rgb8.png", 4, 3, 3, 8, BTF_COLORSPACE_SRGB);
    bad |= write_image(id, "gray16-linear.png", 3, 2, 1, 16, BTF_COLORSPACE_LINEAR);
    bad |= write_image(id, "rgb16-gamma.png", 2, 2, 3, 16, BTF_COLORSPACE_GAMMA22);
    bad |= write_image(id, "rgb-half.exr", 4, 2, 3, 16, BTF_COLORSPACE_AUTO);
    bad |= write_image(id, "gray-float.exr", 2, 3, 1, 32, BTF_COLORSPACE_AUTO);
    static const seed_channel yc[] = {{"BY", 2, 2}, {"RY", 2, 2}, {"Y", 1, 1}};
    static const seed_channel yca[] = {{"A", 1, 1}, {"BY", 2, 2}, {"RY", 2, 2}, {"Y", 1, 1}};
    static const seed_channel rgb_sub[] = {{"B", 2, 2}, {"G", 1, 1}, {"R", 2, 1}};
    static const seed_channel rgb_extra[] = {{"B", 1, 1}, {"G", 1, 1}, {"R", 1, 1}, {"Z", 2, 2}};
    static const seed_channel y_extra[] = {{"A", 1, 1}, {"Y", 1, 1}, {"Z", 1, 1}};
    bad |= write_exr_channels(id, "y-two-unread.exr", 4, 4, y_extra, 3);
    bad |= write_exr_channels(id, "yc-luma-chroma.exr", 4, 4, yc, 3);
    bad |= write_exr_channels(id, "yca-luma-chroma-alpha.exr", 4, 4, yca, 4);
    bad |= write_exr_channels(id, "rgb-subsampled.exr", 4, 4, rgb_sub, 3);
    bad |= write_exr_channels(id, "rgb-subsampled-extra.exr", 4, 4, rgb_extra, 4);
    return bad;
}
