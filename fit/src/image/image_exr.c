/* OpenEXR through the OpenEXRCore C API. The file is read and written
 * through our own pread/pwrite callbacks: with the library's built-in file
 * I/O the context's user data is taken over by its file handle, and the
 * error handler could not find where to put the message. The handler keeps
 * the library's first message (the cause; later ones are consequences) so
 * that it ends up in the btf_error instead of on stderr. */
#include "core/exr_util.h"
#include "image/image_internal.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <openexr.h>

typedef struct exr_io {
    int fd;
    bool have_msg;
    char msg[512];
} exr_io;

static void exr_on_error(exr_const_context_t ctxt, exr_result_t code, const char *msg) {
    void *ud = NULL;
    if (!ctxt || exr_get_user_data(ctxt, &ud) != EXR_ERR_SUCCESS || !ud)
        return;
    exr_io *io = ud;
    if (io->have_msg)
        return;
    snprintf(io->msg, sizeof io->msg, "%s", msg ? msg : exr_get_default_error_message(code));
    io->have_msg = true;
}

/* The error handler of write contexts: OpenEXRCore calls handlers with a
 * write context's lock held and exr_get_user_data takes it again, so
 * exr_on_error would deadlock on a failed write (a full disk). exr_write_cb
 * records its own message instead. */
static void exr_on_write_error(exr_const_context_t ctxt, exr_result_t code, const char *msg) {
    (void)ctxt;
    (void)code;
    (void)msg;
}

/* A transfer of sz bytes at offset whose end int64_t holds. */
static bool exr_span_ok(uint64_t sz, uint64_t offset) {
    return offset <= (uint64_t)INT64_MAX && sz <= (uint64_t)INT64_MAX - offset;
}

/* The bytes of the next pread / pwrite of such a transfer, `done` of them
 * done: at most SSIZE_MAX / 2, so that the count fits ssize_t. */
static size_t exr_chunk(uint64_t sz, uint64_t done) {
    return sz - done > (uint64_t)(SSIZE_MAX / 2) ? (size_t)(SSIZE_MAX / 2) : (size_t)(sz - done);
}

static int64_t exr_read_cb(exr_const_context_t ctxt, void *ud, void *buffer, uint64_t sz,
                           uint64_t offset, exr_stream_error_func_ptr_t error_cb) {
    exr_io *io = ud;
    unsigned char *p = buffer;
    uint64_t done = 0;
    if (!exr_span_ok(sz, offset))
        return -1;
    while (done < sz) {
        ssize_t n = pread(io->fd, p + done, exr_chunk(sz, done), (off_t)(offset + done));
        if (n < 0) {
            if (errno == EINTR)
                continue;
            if (error_cb)
                error_cb(ctxt, EXR_ERR_READ_IO, "read error: %s", strerror(errno));
            return -1;
        }
        if (n == 0)
            break; /* end of file: the library reports the short read */
        done += (uint64_t)n;
    }
    return (int64_t)done;
}

static int64_t exr_size_cb(exr_const_context_t ctxt, void *ud) {
    (void)ctxt;
    exr_io *io = ud;
    struct stat st;
    if (fstat(io->fd, &st) != 0)
        return -1;
    return (int64_t)st.st_size;
}

static int64_t exr_write_cb(exr_const_context_t ctxt, void *ud, const void *buffer, uint64_t sz,
                            uint64_t offset, exr_stream_error_func_ptr_t error_cb) {
    exr_io *io = ud;
    const unsigned char *p = buffer;
    uint64_t done = 0;
    if (!exr_span_ok(sz, offset))
        return -1;
    while (done < sz) {
        ssize_t n = pwrite(io->fd, p + done, exr_chunk(sz, done), (off_t)(offset + done));
        if (n <= 0) {
            if (n < 0 && errno == EINTR)
                continue;
            if (!io->have_msg) {
                snprintf(io->msg, sizeof io->msg, "write error: %s",
                         n < 0 ? strerror(errno) : "no progress");
                io->have_msg = true;
            }
            if (error_cb)
                error_cb(ctxt, EXR_ERR_WRITE_IO, "%s", io->msg);
            return -1;
        }
        done += (uint64_t)n;
    }
    return (int64_t)done;
}

static btf_result exr_fail(btf_error *err, const exr_io *io, exr_result_t rv, const char *path,
                           const char *what) {
    btf_result code = BTF_ERROR_FORMAT;
    if (rv == EXR_ERR_OUT_OF_MEMORY)
        code = BTF_ERROR_OUT_OF_MEMORY;
    else if (rv == EXR_ERR_FILE_ACCESS || rv == EXR_ERR_WRITE_IO)
        code = BTF_ERROR_IO;
    const char *detail = io->have_msg ? io->msg : exr_get_default_error_message(rv);
    return btf__fail(err, code, "%s: %s: %s", path, what, detail);
}

/* ---- reader ---------------------------------------------------------------- */

typedef struct exr_layout {
    int width, height;
    int min_x, min_y;
    bool tiled;
    bool rgb;    /* R, G and B are read; else Y alone */
    int bits;    /* 16 when every channel read is half, else 32 */
    int n_total; /* channels in the file */
} exr_layout;

static int exr_channel_slot(const char *name);
static const char *const exr_slot_names[4];

/* Which channels are read: R, G, B, or Y alone. Checked when the file is
 * probed too, so that `btf info` refuses what the decoder would. */
static btf_result exr_choose_channels(exr_context_t ctxt, exr_io *io, const char *path,
                                      exr_layout *lay, btf_error *err) {
    const exr_attr_chlist_t *chl = NULL;
    exr_result_t rv = exr_get_channels(ctxt, 0, &chl);
    if (rv != EXR_ERR_SUCCESS || !chl)
        return exr_fail(err, io, rv, path, "OpenEXR file without channels");
    const exr_attr_chlist_entry_t *found[4] = {NULL, NULL, NULL, NULL};
    bool chroma = false;
    for (int i = 0; i < chl->num_channels; i++) {
        const char *name = chl->entries[i].name.str;
        int slot = exr_channel_slot(name);
        if (slot >= 0)
            found[slot] = &chl->entries[i];
        if (name && (!strcmp(name, "RY") || !strcmp(name, "BY")))
            chroma = true;
    }
    bool rgb = found[0] && found[1] && found[2];
    if (!rgb && found[3] && chroma)
        return btf__fail(err, BTF_ERROR_UNSUPPORTED,
                         "%s: luminance/chroma OpenEXR (Y, RY, BY channels, as written with "
                         "WRITE_YC) is not supported; save the image as RGB",
                         path);
    if (!rgb && !found[3])
        return btf__fail(err, BTF_ERROR_UNSUPPORTED,
                         "%s: OpenEXR file has neither R, G, B nor Y channels", path);
    int first = rgb ? 0 : 3, last = rgb ? 2 : 3;
    lay->bits = 16;
    for (int s = first; s <= last; s++) {
        if (found[s]->x_sampling != 1 || found[s]->y_sampling != 1)
            return btf__fail(err, BTF_ERROR_UNSUPPORTED,
                             "%s: OpenEXR channel %s is subsampled (%dx%d), which is not supported",
                             path, exr_slot_names[s], found[s]->x_sampling, found[s]->y_sampling);
        if (found[s]->pixel_type != EXR_PIXEL_HALF)
            lay->bits = 32;
    }
    lay->rgb = rgb;
    lay->n_total = chl->num_channels;
    return BTF_OK;
}

static btf_result exr_open_read(exr_io *io, const char *path, exr_context_t *ctxt, exr_layout *lay,
                                btf_error *err) {
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    init.error_handler_fn = exr_on_error;
    init.user_data = io;
    init.read_fn = exr_read_cb;
    init.size_fn = exr_size_cb;
    /* A damaged chunk table must fail the read, not be guessed around. */
    init.flags = EXR_CONTEXT_FLAG_DISABLE_CHUNK_RECONSTRUCTION;
    exr_result_t rv = exr_start_read(ctxt, path, &init);
    if (rv != EXR_ERR_SUCCESS)
        return exr_fail(err, io, rv, path, "not a readable OpenEXR file");
    int parts = 0;
    rv = exr_get_count(*ctxt, &parts);
    if (rv != EXR_ERR_SUCCESS || parts < 1)
        return exr_fail(err, io, rv, path, "OpenEXR file without parts");
    exr_storage_t storage;
    rv = exr_get_storage(*ctxt, 0, &storage);
    if (rv != EXR_ERR_SUCCESS)
        return exr_fail(err, io, rv, path, "bad OpenEXR part");
    if (storage != EXR_STORAGE_SCANLINE && storage != EXR_STORAGE_TILED)
        return btf__fail(err, BTF_ERROR_UNSUPPORTED,
                         "%s: deep OpenEXR data is not supported (scanline and tiled are)", path);
    exr_attr_box2i_t dw;
    rv = exr_get_data_window(*ctxt, 0, &dw);
    if (rv != EXR_ERR_SUCCESS)
        return exr_fail(err, io, rv, path, "OpenEXR file without a data window");
    int64_t w = (int64_t)dw.max.x - dw.min.x + 1;
    int64_t h = (int64_t)dw.max.y - dw.min.y + 1;
    if (w <= 0 || h <= 0)
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: empty OpenEXR data window", path);
    if (w > INT_MAX || h > INT_MAX)
        return btf__fail(err, BTF_ERROR_LIMIT, "%s: OpenEXR image of %lldx%lld is too large", path,
                         (long long)w, (long long)h);
    lay->width = (int)w;
    lay->height = (int)h;
    lay->min_x = dw.min.x;
    lay->min_y = dw.min.y;
    lay->tiled = storage == EXR_STORAGE_TILED;
    return exr_choose_channels(*ctxt, io, path, lay, err);
}

typedef struct exr_decoder {
    exr_context_t ctxt;
    exr_io *io;
    const char *path;
    exr_decode_pipeline_t dec;
    bool initialised;
    float *pixels;
    int width;
    int target[4]; /* output channel of R, G, B, Y; -1 when not read */
    /* Where the channels not read are decoded to: OpenEXRCore's unpackers
     * for common channel counts write every channel and do not skip one
     * without a destination (a null write on a Y file with two other
     * channels, or on Y, RY, BY). */
    float *scratch;
    size_t scratch_cap; /* floats */
    const btf_allocator *alloc;
    btf_error *err;
} exr_decoder;

static int exr_channel_slot(const char *name) {
    if (!name || !name[0] || name[1])
        return -1;
    switch (name[0]) {
    case 'R':
        return 0;
    case 'G':
        return 1;
    case 'B':
        return 2;
    case 'Y':
        return 3;
    default:
        return -1;
    }
}

/* Decodes one chunk straight into the interleaved float output at (x, y):
 * the library converts half/uint to float while unpacking. */
static btf_result exr_decode_chunk(exr_decoder *d, const exr_chunk_info_t *ci, int x, int y) {
    exr_result_t rv = d->initialised ? exr_decoding_update(d->ctxt, 0, ci, &d->dec)
                                     : exr_decoding_initialize(d->ctxt, 0, ci, &d->dec);
    if (rv != EXR_ERR_SUCCESS)
        return exr_fail(d->err, d->io, rv, d->path, "cannot decode OpenEXR chunk");
    d->initialised = true;
    float *base = d->pixels + ((size_t)y * (size_t)d->width + (size_t)x) * 3;
    size_t need = (size_t)ci->width * (size_t)ci->height;
    if (need > d->scratch_cap) {
        btf__free(d->alloc, d->scratch);
        d->scratch_cap = 0;
        d->scratch = btf__calloc(d->alloc, need, sizeof(float));
        if (!d->scratch)
            return btf__fail(d->err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", d->path);
        d->scratch_cap = need;
    }
    for (int i = 0; i < d->dec.channel_count; i++) {
        exr_coding_channel_info_t *ch = &d->dec.channels[i];
        int slot = exr_channel_slot(ch->channel_name);
        int t = slot >= 0 ? d->target[slot] : -1;
        if (t < 0) {
            /* a subsampled channel has ch->width x ch->height <= the chunk */
            ch->decode_to_ptr = (uint8_t *)d->scratch;
            ch->user_pixel_stride = (int32_t)sizeof(float);
            ch->user_line_stride = ch->width * (int32_t)sizeof(float);
            ch->user_data_type = EXR_PIXEL_FLOAT;
            ch->user_bytes_per_element = (int16_t)sizeof(float);
            continue;
        }
        ch->decode_to_ptr = (uint8_t *)(base + t);
        ch->user_pixel_stride = 3 * (int32_t)sizeof(float);
        ch->user_line_stride = d->width * 3 * (int32_t)sizeof(float);
        ch->user_data_type = EXR_PIXEL_FLOAT;
        ch->user_bytes_per_element = (int16_t)sizeof(float);
    }
    rv = exr_decoding_choose_default_routines(d->ctxt, 0, &d->dec);
    if (rv == EXR_ERR_SUCCESS)
        rv = exr_decoding_run(d->ctxt, 0, &d->dec);
    if (rv != EXR_ERR_SUCCESS)
        return exr_fail(d->err, d->io, rv, d->path, "corrupt or truncated OpenEXR data");
    return BTF_OK;
}

static btf_result exr_check_chunk(const exr_decoder *d, const exr_chunk_info_t *ci, int x, int y,
                                  int height) {
    if (x < 0 || y < 0 || ci->width <= 0 || ci->height <= 0 || ci->width > d->width - x ||
        ci->height > height - y)
        return btf__fail(d->err, BTF_ERROR_FORMAT,
                         "%s: OpenEXR chunk at (%d, %d) of %dx%d lies outside the image", d->path,
                         x, y, ci->width, ci->height);
    return BTF_OK;
}

static btf_result exr_decode_scanlines(exr_decoder *d, const exr_layout *lay) {
    int32_t lpc = 0;
    exr_result_t rv = exr_get_scanlines_per_chunk(d->ctxt, 0, &lpc);
    if (rv != EXR_ERR_SUCCESS || lpc <= 0)
        return exr_fail(d->err, d->io, rv, d->path, "bad OpenEXR scanline layout");
    for (int64_t y = 0; y < lay->height; y += lpc) {
        exr_chunk_info_t ci;
        d->io->have_msg = false; /* only this chunk's message explains its failure */
        rv = exr_read_scanline_chunk_info(d->ctxt, 0, (int)(lay->min_y + y), &ci);
        if (rv != EXR_ERR_SUCCESS)
            return exr_fail(d->err, d->io, rv, d->path, "corrupt or truncated OpenEXR file");
        int cx = (int)((int64_t)ci.start_x - lay->min_x);
        int cy = (int)((int64_t)ci.start_y - lay->min_y);
        btf_result r = exr_check_chunk(d, &ci, cx, cy, lay->height);
        if (r == BTF_OK)
            r = exr_decode_chunk(d, &ci, cx, cy);
        if (r != BTF_OK)
            return r;
    }
    return BTF_OK;
}

static btf_result exr_decode_tiles(exr_decoder *d, const exr_layout *lay) {
    int32_t tw = 0, th = 0;
    exr_result_t rv = exr_get_tile_sizes(d->ctxt, 0, 0, 0, &tw, &th);
    if (rv != EXR_ERR_SUCCESS || tw <= 0 || th <= 0)
        return exr_fail(d->err, d->io, rv, d->path, "bad OpenEXR tile layout");
    /* Level (0, 0) is the full-resolution image in mipmapped and ripmapped
     * files too. */
    int64_t ntx = ((int64_t)lay->width + tw - 1) / tw;
    int64_t nty = ((int64_t)lay->height + th - 1) / th;
    for (int64_t ty = 0; ty < nty; ty++) {
        for (int64_t tx = 0; tx < ntx; tx++) {
            exr_chunk_info_t ci;
            d->io->have_msg = false;
            rv = exr_read_tile_chunk_info(d->ctxt, 0, (int)tx, (int)ty, 0, 0, &ci);
            if (rv != EXR_ERR_SUCCESS)
                return exr_fail(d->err, d->io, rv, d->path, "corrupt or truncated OpenEXR file");
            int x = (int)(tx * tw), y = (int)(ty * th);
            btf_result r = exr_check_chunk(d, &ci, x, y, lay->height);
            if (r == BTF_OK)
                r = exr_decode_chunk(d, &ci, x, y);
            if (r != BTF_OK)
                return r;
        }
    }
    return BTF_OK;
}

static const char *const exr_slot_names[4] = {"R", "G", "B", "Y"};

/* NaN, Inf or negative radiance would poison every fit downstream; name the
 * first offender so that the capture can be fixed. */
static btf_result exr_check_values(const float *p, int w, int h, int nch, bool gray,
                                   const char *path, btf_error *err) {
    for (int y = 0; y < h; y++) {
        for (int x = 0; x < w; x++, p += 3) {
            for (int c = 0; c < nch; c++) {
                float v = p[c];
                if (isfinite(v) && v >= 0.0f)
                    continue;
                const char *what = isnan(v) ? "NaN" : isinf(v) ? "infinite" : "negative";
                return btf__fail(err, BTF_ERROR_BAD_VALUE,
                                 "%s: pixel (%d, %d) channel %s is %s (%g); radiance must be "
                                 "finite and non-negative",
                                 path, x, y, exr_slot_names[gray ? 3 : c], what, (double)v);
            }
        }
    }
    return BTF_OK;
}

static btf_result exr_read_pixels(exr_decoder *d, const exr_layout *lay, size_t max_pixels,
                                  const btf_allocator *a, btf_image *out) {
    bool rgb = lay->rgb;
    int bits = lay->bits;
    for (int s = 0; s < 4; s++)
        d->target[s] = -1;
    for (int s = rgb ? 0 : 3; s <= (rgb ? 2 : 3); s++)
        d->target[s] = rgb ? s : 0;
    d->alloc = a;
    if ((int64_t)lay->width * 3 * (int64_t)sizeof(float) > INT32_MAX)
        return btf__fail(d->err, BTF_ERROR_LIMIT, "%s: OpenEXR rows of %d pixels are too long",
                         d->path, lay->width);
    /* Zeroed, so that nothing uninitialised could ever reach a caller even
     * if the library skipped part of a chunk. */
    btf_result r =
        btf__image_alloc(d->path, lay->width, lay->height, max_pixels, a, true, out, d->err);
    if (r != BTF_OK)
        return r;
    d->pixels = out->pixels;
    d->width = lay->width;
    r = lay->tiled ? exr_decode_tiles(d, lay) : exr_decode_scanlines(d, lay);
    if (r != BTF_OK)
        return r;
    int nch = rgb ? 3 : 1;
    r = exr_check_values(out->pixels, lay->width, lay->height, nch, !rgb, d->path, d->err);
    if (r != BTF_OK)
        return r;
    if (!rgb) {
        float *p = out->pixels;
        size_t n = (size_t)lay->width * (size_t)lay->height;
        for (size_t i = 0; i < n; i++, p += 3)
            p[1] = p[2] = p[0];
    }
    out->bits = bits;
    out->colorspace = BTF_COLORSPACE_LINEAR;
    return BTF_OK;
}

btf_result btf__exr_load(FILE *f, const char *path, size_t max_pixels, const btf_allocator *a,
                         btf_image *out, btf_error *err) {
    exr_io io;
    memset(&io, 0, sizeof io);
    io.fd = fileno(f);
    exr_decoder d;
    memset(&d, 0, sizeof d);
    d.io = &io;
    d.path = path;
    d.err = err;
    exr_layout lay;
    btf_result r = exr_open_read(&io, path, &d.ctxt, &lay, err);
    if (r == BTF_OK)
        r = exr_read_pixels(&d, &lay, max_pixels, a, out);
    if (d.initialised)
        exr_decoding_destroy(d.ctxt, &d.dec);
    btf__free(a, d.scratch);
    if (d.ctxt)
        exr_finish(&d.ctxt);
    if (r != BTF_OK) {
        btf__free(a, out->pixels);
        out->pixels = NULL;
    }
    return r;
}

btf_result btf__exr_probe(FILE *f, const char *path, int *width, int *height, btf_error *err) {
    exr_io io;
    memset(&io, 0, sizeof io);
    io.fd = fileno(f);
    exr_context_t ctxt = NULL;
    exr_layout lay;
    btf_result r = exr_open_read(&io, path, &ctxt, &lay, err);
    if (ctxt)
        exr_finish(&ctxt);
    if (r == BTF_OK) {
        *width = lay.width;
        *height = lay.height;
    }
    return r;
}

/* ---- writer ---------------------------------------------------------------- */

typedef struct exr_writer {
    exr_context_t ctxt;
    exr_io io;
    exr_encode_pipeline_t enc;
    btf__exr_compress_guard guard;
    bool initialised;
    const btf_image_write_info *wi;
    btf_error *err;
} exr_writer;

static btf_result exr_write_body(exr_writer *w, exr_pixel_type_t type) {
    const btf_image_write_info *wi = w->wi;
    const char *path = wi->path;
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    init.error_handler_fn = exr_on_write_error;
    init.user_data = &w->io;
    init.write_fn = exr_write_cb;
    exr_result_t rv = exr_start_write(&w->ctxt, path, EXR_WRITE_FILE_DIRECTLY, &init);
    if (rv != EXR_ERR_SUCCESS)
        return exr_fail(w->err, &w->io, rv, path, "cannot start OpenEXR output");
    int part = 0;
    rv = exr_add_part(w->ctxt, "", EXR_STORAGE_SCANLINE, &part);
    if (rv == EXR_ERR_SUCCESS)
        rv = exr_initialize_required_attr_simple(w->ctxt, part, wi->width, wi->height,
                                                 EXR_COMPRESSION_ZIP);
    static const char *const rgb_names[3] = {"R", "G", "B"};
    for (int c = 0; c < wi->channels && rv == EXR_ERR_SUCCESS; c++)
        rv = exr_add_channel(w->ctxt, part, wi->channels == 1 ? "Y" : rgb_names[c], type,
                             EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1);
    if (rv == EXR_ERR_SUCCESS)
        rv = exr_write_header(w->ctxt);
    if (rv != EXR_ERR_SUCCESS)
        return exr_fail(w->err, &w->io, rv, path, "cannot write OpenEXR header");
    int32_t lpc = 0;
    rv = exr_get_scanlines_per_chunk(w->ctxt, part, &lpc);
    if (rv != EXR_ERR_SUCCESS || lpc <= 0)
        return exr_fail(w->err, &w->io, rv, path, "bad OpenEXR scanline layout");
    size_t nch = (size_t)wi->channels;
    for (int64_t y = 0; y < wi->height; y += lpc) {
        exr_chunk_info_t ci;
        rv = exr_write_scanline_chunk_info(w->ctxt, part, (int)y, &ci);
        if (rv == EXR_ERR_SUCCESS)
            rv = w->initialised ? exr_encoding_update(w->ctxt, part, &ci, &w->enc)
                                : exr_encoding_initialize(w->ctxt, part, &ci, &w->enc);
        if (rv != EXR_ERR_SUCCESS)
            return exr_fail(w->err, &w->io, rv, path, "cannot encode OpenEXR chunk");
        bool first = !w->initialised;
        w->initialised = true;
        const float *base = wi->pixels + (size_t)y * (size_t)wi->width * nch;
        for (int i = 0; i < w->enc.channel_count; i++) {
            exr_coding_channel_info_t *ch = &w->enc.channels[i];
            int slot = exr_channel_slot(ch->channel_name);
            int c = slot == 3 ? 0 : slot;
            if (c < 0)
                return btf__fail(w->err, BTF_ERROR_FORMAT, "%s: unexpected channel %s", path,
                                 ch->channel_name ? ch->channel_name : "(null)");
            ch->encode_from_ptr = (const uint8_t *)(base + c);
            ch->user_pixel_stride = (int32_t)(nch * sizeof(float));
            ch->user_line_stride = (int32_t)((size_t)wi->width * nch * sizeof(float));
            ch->user_data_type = EXR_PIXEL_FLOAT;
            ch->user_bytes_per_element = (int16_t)sizeof(float);
        }
        if (first) {
            rv = exr_encoding_choose_default_routines(w->ctxt, part, &w->enc);
            if (rv == EXR_ERR_SUCCESS)
                btf__exr_guard_compression(&w->enc, &w->guard);
        }
        if (rv == EXR_ERR_SUCCESS)
            rv = exr_encoding_run(w->ctxt, part, &w->enc);
        if (rv != EXR_ERR_SUCCESS)
            return exr_fail(w->err, &w->io, rv, path, "cannot write OpenEXR data");
    }
    return BTF_OK;
}

btf_result btf_image_write_exr(const btf_image_write_info *info, btf_error *err) {
    size_t count;
    btf_result r = btf__image_check_write(info, "OpenEXR", &count, err);
    if (r != BTF_OK)
        return r;
    int bits = info->bits ? info->bits : 16;
    if (bits != 16 && bits != 32)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: OpenEXR takes 16 (half) or 32 (float) bits, not %d", info->path,
                         info->bits);
    if ((int64_t)info->width * info->channels * (int64_t)sizeof(float) > INT32_MAX)
        return btf__fail(err, BTF_ERROR_LIMIT, "%s: rows of %d pixels are too long", info->path,
                         info->width);
    char tmp[4096];
    r = btf_temp_file_create(info->path, tmp, sizeof tmp, err);
    if (r != BTF_OK)
        return r;
    exr_writer w;
    memset(&w, 0, sizeof w);
    w.wi = info;
    w.err = err;
    w.io.fd = open(tmp, O_WRONLY | O_TRUNC | O_CLOEXEC);
    if (w.io.fd < 0) {
        int e = errno;
        btf_temp_file_discard(tmp);
        return btf__fail(err, BTF_ERROR_IO, "%s: cannot open a temporary file: %s", info->path,
                         strerror(e));
    }
    r = exr_write_body(&w, bits == 16 ? EXR_PIXEL_HALF : EXR_PIXEL_FLOAT);
    if (w.initialised)
        exr_encoding_destroy(w.ctxt, &w.enc);
    if (w.ctxt) {
        /* Writes the chunk offset table: the file is incomplete without it. */
        exr_result_t rv = exr_finish(&w.ctxt);
        if (rv != EXR_ERR_SUCCESS && r == BTF_OK)
            r = exr_fail(err, &w.io, rv, info->path, "cannot finish OpenEXR file");
    }
    if (close(w.io.fd) != 0 && r == BTF_OK)
        r = btf__fail(err, BTF_ERROR_IO, "%s: cannot write OpenEXR file: %s", info->path,
                      strerror(errno));
    if (r != BTF_OK) {
        btf_temp_file_discard(tmp);
        return r;
    }
    return btf_temp_file_commit(tmp, info->path, err);
}
