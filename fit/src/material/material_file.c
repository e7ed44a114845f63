/* The material file: one multi-part OpenEXR file, one scanline part per view
 * present, written and read through OpenEXRCore. docs/material-format.md is
 * the specification; keep the two in step. */
#include "btf/btf_material.h"
#include "core/exr_util.h"
#include "core/internal.h"
#include "core/parallel.h"
#include "material/material_internal.h"

#include <openexr.h>
#include <zlib.h>

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* ZIP (16 scanlines a chunk): on a synthetic 64x64 laf-poly material it beat
 * PIZ for float and matched it for half, and it is lossless for both. zlib
 * level 4: on the 256 x 256 wool material (101.5 MB at level 6) it writes
 * 1.4% more bytes with 36% less CPU time, and deflate is nearly all of the
 * write (docs/material-format.md has the figures). */
#define MATERIAL_COMPRESSION EXR_COMPRESSION_ZIP
#define MATERIAL_ZIP_LEVEL   4
/* Index maps are most of a compressed material's bytes and little of its
 * write time (a few MB of indices, deflated in well under a second at
 * 256 x 256 x 81 maps), so they take zlib's best. */
#define INDEX_ZIP_LEVEL 9
#define DIR_FLOATS      5              /* theta, phi, x, y, z per direction */
#define WRITE_BUFFER    (256u * 1024u) /* bytes gathered a pwrite (see exr_io) */

static const char *const laf_fields[5] = {"rho", "dx", "dy", "dz", "n"};
static const char colour_letters[3] = {'R', 'G', 'B'};

/* ---- names ---------------------------------------------------------------- */

/* The lobe of a material that is its diffuse term (version 4), -1: none. */
static int diffuse_lobe(const btf_material *m) {
    return m->diffuse > 0.0 ? m->lobes - 1 : -1;
}

/* Whether parameter k of colour channel c is a channel of the file: a
 * shared lobe shape stores its direction and exponent once (as channel 0's
 * values, which the other two channels repeat in memory), rho per channel;
 * the diffuse term (lobe dl, -1: none) only its rho, the albedo, per channel. */
static bool stored_param(btf_model_kind model, btf_lobe_shape shape, int dl, int k, int c) {
    if (shape != BTF_LOBE_SHAPE_SHARED ||
        (model != BTF_MODEL_LAFORTUNE && model != BTF_MODEL_LAFORTUNE_POLY))
        return true;
    if (dl >= 0 && k / 5 == dl)
        return k % 5 == 0;
    return c == 0 || k % 5 == 0;
}

/* The file channels of a material of this model and shape. */
static int stored_channels(btf_model_kind model, btf_lobe_shape shape, int dl, int n_params) {
    int count = 0;
    for (int c = 0; c < 3; c++)
        for (int k = 0; k < n_params; k++)
            count += stored_param(model, shape, dl, k, c);
    return count;
}

/* The channel name of parameter k of colour channel c; a shared shape's
 * direction and exponent carry no colour letter ("lobe0.dx"), the albedo of
 * the diffuse term (lobe dl) is "diffuse.R". */
static void channel_name(char *buf, size_t cap, btf_model_kind model, btf_lobe_shape shape, int dl,
                         int k, int c) {
    switch (model) {
    case BTF_MODEL_PTM:
        snprintf(buf, cap, "ptm.a%d.%c", k, colour_letters[c]);
        return;
    case BTF_MODEL_HSH:
        snprintf(buf, cap, "hsh.h%d.%c", k, colour_letters[c]);
        return;
    case BTF_MODEL_LAFORTUNE:
    case BTF_MODEL_LAFORTUNE_POLY:
        break;
    }
    if (shape == BTF_LOBE_SHAPE_SHARED && dl >= 0 && k / 5 == dl && k % 5 == 0)
        snprintf(buf, cap, "diffuse.%c", colour_letters[c]);
    else if (shape == BTF_LOBE_SHAPE_SHARED && k % 5 != 0)
        snprintf(buf, cap, "lobe%d.%s", k / 5, laf_fields[k % 5]);
    else
        snprintf(buf, cap, "lobe%d.%s.%c", k / 5, laf_fields[k % 5], colour_letters[c]);
}

static void part_name(char *buf, size_t cap, int view) {
    snprintf(buf, cap, "view%03d", view);
}

static const char *precision_name(btf_precision p) {
    return p == BTF_PRECISION_HALF ? "half" : "float";
}

/* ---- checksums ------------------------------------------------------------ */

/* Every checksummed value is fed little-endian, whatever the host, so that
 * the checksum is a property of the file and not of the machine. */
typedef struct crc_stream {
    uint32_t crc;
    unsigned char buf[4096];
    size_t n;
} crc_stream;

static void crc_begin(crc_stream *s) {
    s->crc = (uint32_t)crc32(0L, Z_NULL, 0);
    s->n = 0;
}

static void crc_flush(crc_stream *s) {
    if (s->n) {
        s->crc = (uint32_t)crc32(s->crc, s->buf, (uInt)s->n);
        s->n = 0;
    }
}

static void crc_byte(crc_stream *s, unsigned char b) {
    if (s->n == sizeof s->buf)
        crc_flush(s);
    s->buf[s->n++] = b;
}

static void crc_u32(crc_stream *s, uint32_t v) {
    for (int i = 0; i < 4; i++)
        crc_byte(s, (unsigned char)((v >> (8 * i)) & 0xffu));
}

static void crc_i32(crc_stream *s, int32_t v) {
    crc_u32(s, (uint32_t)v);
}

static void crc_f32(crc_stream *s, float f) {
    uint32_t u;
    memcpy(&u, &f, 4);
    crc_u32(s, u);
}

static void crc_floats(crc_stream *s, const float *f, int32_t n) {
    for (int32_t i = 0; i < n; i++)
        crc_f32(s, f[i]);
}

static void crc_string(crc_stream *s, const char *str) {
    for (; *str; str++)
        crc_byte(s, (unsigned char)*str);
    crc_byte(s, 0);
}

static uint32_t crc_end(crc_stream *s) {
    crc_flush(s);
    return s->crc;
}

/* ---- the attributes of one part ------------------------------------------- */

typedef struct part_attrs {
    int32_t version, lobes, n_params, width, height, n_views, n_lights, n_parts, view;
    int32_t poly_degree;
    const char *model, *sampling, *precision, *mapping, *settings;
    const char *lobe_shape; /* version 2 on; "per-channel" for version 1 */
    float diffuse;          /* btfkit.diffuse (version 4): > 0 where present, else 0 */
    const char *dataset;    /* btfkit.dataset, optional: "" when absent */
    float view_dir[2];
    const float *view_dirs, *light_dirs, *poly, *poly_range;
    int32_t n_view_dirs, n_light_dirs, n_poly, n_poly_range; /* float counts */
    uint32_t params_crc, header_crc;
    /* version 3, compressed materials: every view part carries these, and the
     * index parts (is_index) carry them with index_map and index_crc */
    int32_t codebook_size, index_bits, index_views, mat_width, mat_height;
    bool is_index;
    int32_t index_map;
    uint32_t index_crc;
} part_attrs;

/* The order here is the order docs/material-format.md specifies. */
static uint32_t header_crc(const part_attrs *a) {
    crc_stream s;
    crc_begin(&s);
    crc_i32(&s, a->version);
    crc_string(&s, a->model);
    crc_i32(&s, a->lobes);
    crc_i32(&s, a->n_params);
    crc_i32(&s, a->width);
    crc_i32(&s, a->height);
    crc_i32(&s, a->n_views);
    crc_i32(&s, a->n_lights);
    crc_i32(&s, a->n_parts);
    crc_string(&s, a->sampling);
    crc_i32(&s, a->view);
    crc_floats(&s, a->view_dir, 2);
    crc_floats(&s, a->view_dirs, a->n_view_dirs);
    crc_floats(&s, a->light_dirs, a->n_light_dirs);
    crc_string(&s, a->precision);
    crc_i32(&s, a->poly_degree);
    crc_string(&s, a->mapping);
    if (a->version >= 2)
        crc_string(&s, a->lobe_shape);
    if (a->diffuse > 0.0f) /* files without it keep their CRC */
        crc_f32(&s, a->diffuse);
    crc_floats(&s, a->poly, a->n_poly);
    crc_floats(&s, a->poly_range, a->n_poly_range);
    crc_string(&s, a->settings);
    if (a->dataset && a->dataset[0]) /* files without it keep their CRC */
        crc_string(&s, a->dataset);
    crc_u32(&s, a->params_crc);
    if (a->version >= 3 && a->codebook_size > 0) {
        crc_i32(&s, a->codebook_size);
        crc_i32(&s, a->index_bits);
        crc_i32(&s, a->index_views);
        crc_i32(&s, a->mat_width);
        crc_i32(&s, a->mat_height);
    }
    return crc_end(&s);
}

/* The header checksum of an index part, in the order of docs/material-format.md. */
static uint32_t index_header_crc(const part_attrs *a) {
    crc_stream s;
    crc_begin(&s);
    crc_i32(&s, a->version);
    crc_i32(&s, a->index_map);
    crc_i32(&s, a->n_parts);
    crc_i32(&s, a->codebook_size);
    crc_i32(&s, a->index_bits);
    crc_i32(&s, a->index_views);
    crc_i32(&s, a->width);
    crc_i32(&s, a->height);
    crc_u32(&s, a->index_crc);
    return crc_end(&s);
}

static void index_part_name(char *buf, size_t cap, int map) {
    snprintf(buf, cap, "index%03d", map);
}

/* ---- OpenEXRCore glue ----------------------------------------------------- */

typedef struct exr_io {
    int fd;
    int64_t size;
    bool hit_eof;      /* a read asked for bytes past the end of the file */
    char message[512]; /* the last message OpenEXRCore reported */
    /* Writing: contiguous writes are gathered into one pwrite. OpenEXRCore
     * writes each attribute and each chunk leader on its own, about 700
     * writes for one uncompressed 256x256 view, and a system call here
     * costs more than the copy. NULL: every write goes straight out. */
    unsigned char *wbuf;
    size_t wcap, wlen;
    uint64_t woff; /* the file offset of wbuf[0] */
} exr_io;

static void on_exr_error(exr_const_context_t ctxt, exr_result_t code, const char *msg) {
    void *ud = NULL;
    if (exr_get_user_data(ctxt, &ud) != EXR_ERR_SUCCESS || !ud)
        return;
    exr_io *io = ud;
    snprintf(io->message, sizeof io->message, "%s",
             msg && msg[0] ? msg : exr_get_default_error_message(code));
}

/* The error handler of write contexts. OpenEXRCore calls handlers with a
 * write context's lock held, and exr_get_user_data takes that lock again, so
 * on_exr_error would deadlock on the first failed write (found with a full
 * disk). io_write records its own message instead. */
static void on_exr_write_error(exr_const_context_t ctxt, exr_result_t code, const char *msg) {
    (void)ctxt;
    (void)code;
    (void)msg;
}

static const char *exr_message(const exr_io *io, exr_result_t rv) {
    return io->message[0] ? io->message : exr_get_default_error_message(rv);
}

static int64_t io_read(exr_const_context_t ctxt, void *ud, void *buffer, uint64_t sz,
                       uint64_t offset, exr_stream_error_func_ptr_t error_cb) {
    exr_io *io = ud;
    unsigned char *p = buffer;
    uint64_t done = 0;
    while (done < sz) {
        ssize_t n = pread(io->fd, p + done, (size_t)(sz - done), (off_t)(offset + done));
        if (n < 0 && errno == EINTR)
            continue;
        if (n < 0) {
            error_cb(ctxt, EXR_ERR_READ_IO, "read of %llu bytes at offset %llu failed: %s",
                     (unsigned long long)sz, (unsigned long long)offset, strerror(errno));
            return -1;
        }
        if (n == 0) {
            io->hit_eof = true;
            break;
        }
        done += (uint64_t)n;
    }
    return (int64_t)done;
}

static int64_t io_size(exr_const_context_t ctxt, void *ud) {
    (void)ctxt;
    return ((exr_io *)ud)->size;
}

/* Writes all of p[0..sz) at offset; false with io->message set on failure. */
static bool io_pwrite_all(exr_io *io, const unsigned char *p, uint64_t sz, uint64_t offset) {
    uint64_t done = 0;
    while (done < sz) {
        ssize_t n = pwrite(io->fd, p + done, (size_t)(sz - done), (off_t)(offset + done));
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0) {
            snprintf(io->message, sizeof io->message,
                     "write of %llu bytes at offset %llu failed: %s", (unsigned long long)sz,
                     (unsigned long long)offset, n < 0 ? strerror(errno) : "no space written");
            return false;
        }
        done += (uint64_t)n;
    }
    return true;
}

static bool io_flush(exr_io *io) {
    size_t n = io->wlen;
    io->wlen = 0;
    return n == 0 || io_pwrite_all(io, io->wbuf, n, io->woff);
}

static int64_t io_write(exr_const_context_t ctxt, void *ud, const void *buffer, uint64_t sz,
                        uint64_t offset, exr_stream_error_func_ptr_t error_cb) {
    exr_io *io = ud;
    bool ok = true;
    if (io->wbuf) {
        /* A write elsewhere (a part's chunk offset table) or one that does
         * not fit sends out what is gathered first, so the file sees the
         * same bytes in the same places. */
        if (io->wlen && (offset != io->woff + io->wlen || sz > io->wcap - io->wlen))
            ok = io_flush(io);
        if (ok && sz <= io->wcap) {
            if (io->wlen == 0)
                io->woff = offset;
            memcpy(io->wbuf + io->wlen, buffer, (size_t)sz);
            io->wlen += (size_t)sz;
            return (int64_t)sz;
        }
    }
    if (ok)
        ok = io_pwrite_all(io, buffer, sz, offset);
    if (!ok) {
        error_cb(ctxt, EXR_ERR_WRITE_IO, "%s", io->message);
        return -1;
    }
    return (int64_t)sz;
}

/* ---- writing ---------------------------------------------------------------- */

static size_t view_values(const btf_material *m) {
    return (size_t)m->width * (size_t)m->height * 3 * (size_t)m->n_params;
}

static void describe_value(char *buf, size_t cap, const btf_material *m, size_t i) {
    int k = (int)(i % (size_t)m->n_params);
    int c = (int)((i / (size_t)m->n_params) % 3);
    size_t t = i / ((size_t)m->n_params * 3);
    char name[64];
    channel_name(name, sizeof name, m->model, BTF_LOBE_SHAPE_PER_CHANNEL, -1, k, c);
    snprintf(buf, cap, "texel (%zu, %zu), %s", t % (size_t)m->width, t / (size_t)m->width, name);
}

/* ---- the check and checksum pass -------------------------------------------
 * One pass over each present view, the views spread over threads, both
 * refuses what cannot be stored (NaN, infinity, a value that overflows half)
 * and computes the view's parameter checksum: the checksum goes in the
 * header, which is written before any pixel data, so it cannot ride along
 * with the compression. The values are converted to half in blocks that stay
 * in cache, then converted again by the chunk encoders: two cheap F16C passes
 * instead of holding every view's halves (as many bytes as the file). */

#define SCAN_BLOCK         4096 /* values a block: 8 KiB of halves on the stack */
#define MAX_ENCODE_THREADS 8

/* requested: 0 for one per online CPU; either way at most MAX_ENCODE_THREADS */
static int encode_threads(int requested) {
    return btf__thread_count(requested, MAX_ENCODE_THREADS);
}

/* CRC-32 of values fed little-endian (see crc_stream); on a little-endian
 * host that is their memory, which zlib takes a block at a time. */
static uint32_t crc_le16(uint32_t crc, const uint16_t *v, size_t n) {
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    return (uint32_t)crc32(crc, (const Bytef *)v, (uInt)(n * 2));
#else
    for (size_t i = 0; i < n; i++) {
        unsigned char b[2] = {(unsigned char)(v[i] & 0xffu), (unsigned char)(v[i] >> 8)};
        crc = (uint32_t)crc32(crc, b, 2);
    }
    return crc;
#endif
}

static uint32_t crc_le32(uint32_t crc, const float *v, size_t n) {
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    return (uint32_t)crc32(crc, (const Bytef *)v, (uInt)(n * 4));
#else
    for (size_t i = 0; i < n; i++) {
        uint32_t u;
        memcpy(&u, &v[i], 4);
        unsigned char b[4] = {(unsigned char)(u & 0xffu), (unsigned char)((u >> 8) & 0xffu),
                              (unsigned char)((u >> 16) & 0xffu), (unsigned char)(u >> 24)};
        crc = (uint32_t)crc32(crc, b, 4);
    }
    return crc;
#endif
}

typedef struct view_scan {
    uint32_t crc; /* of the values as stored; valid where bad == SIZE_MAX */
    size_t bad;   /* index of the first value that cannot be stored, or SIZE_MAX */
} view_scan;

static void scan_view(const btf_material *m, const float *p, view_scan *out) {
    const size_t n = view_values(m);
    const bool half = m->precision == BTF_PRECISION_HALF;
    uint32_t crc = (uint32_t)crc32(0L, Z_NULL, 0);
    uint16_t h[SCAN_BLOCK];
    out->bad = SIZE_MAX;
    for (size_t i0 = 0; i0 < n; i0 += SCAN_BLOCK) {
        const size_t len = n - i0 < SCAN_BLOCK ? n - i0 : SCAN_BLOCK;
        /* Branch-free tests the compiler vectorises; the block is searched
         * again only when it holds a bad value. A half with an all-ones
         * exponent comes from an infinity, a NaN or an overflow. */
        unsigned any = 0;
        if (half) {
            btf_floats_to_halves(p + i0, h, len);
            for (size_t i = 0; i < len; i++)
                any |= (h[i] & 0x7c00u) == 0x7c00u;
        } else {
            for (size_t i = 0; i < len; i++) {
                uint32_t u;
                memcpy(&u, &p[i0 + i], 4);
                any |= (u & 0x7f800000u) == 0x7f800000u;
            }
        }
        if (any) {
            for (size_t i = 0; i < len; i++)
                if (half ? (h[i] & 0x7c00u) == 0x7c00u : !isfinite(p[i0 + i])) {
                    out->bad = i0 + i;
                    return;
                }
        }
        crc = half ? crc_le16(crc, h, len) : crc_le32(crc, p + i0, len);
    }
    out->crc = crc;
}

typedef struct scan_job {
    const btf_material *m;
    view_scan *scans;
    atomic_int next; /* the next view to take */
} scan_job;

static int scan_views(void *arg, int worker, int workers) {
    (void)worker;
    (void)workers;
    scan_job *j = arg;
    for (;;) {
        const int v = atomic_fetch_add(&j->next, 1);
        if (v >= j->m->n_views)
            return 0;
        if (j->m->params[v])
            scan_view(j->m, j->m->params[v], &j->scans[v]);
    }
}

/* Fills scans[v] for every present view, on up to `threads` workers (the
 * calling thread among them), each taking the next view left. */
static void scan_all_views(const btf_material *m, view_scan *scans, int threads) {
    scan_job j = {.m = m, .scans = scans};
    atomic_init(&j.next, 0);
    btf__parallel_for(threads, scan_views, &j);
}

/* The first value of the diffuse term (lobe dl) of a present view that is
 * not its fixed (0, 0, 1, diffuse): the file does not store them. entries:
 * m is a compressed material's codebooks (texels are entries). */
static btf_result check_diffuse_lobe(const char *path, const btf_material *m, bool entries,
                                     btf_error *err) {
    const int dl = diffuse_lobe(m);
    if (dl < 0)
        return BTF_OK;
    const size_t np = (size_t)m->n_params, texels = (size_t)m->width * (size_t)m->height;
    const float want[5] = {0.0f, 0.0f, 0.0f, 1.0f, (float)m->diffuse};
    for (int v = 0; v < m->n_views; v++) {
        const float *p = m->params[v];
        for (size_t t = 0; p && t < texels; t++)
            for (size_t c = 0; c < 3; c++)
                for (int f = 1; f < 5; f++) {
                    const float x = p[(t * 3 + c) * np + (size_t)dl * 5 + (size_t)f];
                    if (!memcmp(&x, &want[f], sizeof x))
                        continue;
                    char where[96];
                    if (entries)
                        snprintf(where, sizeof where, "codebook entry %zu", t);
                    else
                        snprintf(where, sizeof where, "texel (%zu, %zu)", t % (size_t)m->width,
                                 t / (size_t)m->width);
                    return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                                     "%s: view %d, %s, channel %c: lobe%d.%s of the diffuse term "
                                     "is %.9g, a diffuse material's last lobe is (0, 0, 1, %g) "
                                     "in every texel and channel",
                                     path, v, where, colour_letters[c], dl, laf_fields[f],
                                     (double)x, m->diffuse);
                }
    }
    return BTF_OK;
}

/* Everything is checked before the temporary file exists, so that a refused
 * material leaves nothing behind. On success *crcs (n_views entries, from the
 * material's allocator) holds each present view's parameter checksum.
 * entries: m is a compressed material's codebooks. */
static btf_result check_for_write(const char *path, const btf_material *m, bool entries,
                                  int max_threads, int *n_present, uint32_t **crcs,
                                  btf_error *err) {
    *crcs = NULL;
    btf_result r = btf_material_validate(m, BTF_MATERIAL_TABLES, path, err);
    if (r != BTF_OK)
        return r;
    int present = 0;
    for (int v = 0; v < m->n_views; v++)
        present += m->params[v] != NULL;
    view_scan *scans = btf__calloc(&m->allocator, (size_t)m->n_views, sizeof *scans);
    uint32_t *out = btf__calloc(&m->allocator, (size_t)m->n_views, sizeof *out);
    if (!scans || !out) {
        btf__free(&m->allocator, scans);
        btf__free(&m->allocator, out);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory while writing", path);
    }
    const int threads = encode_threads(max_threads);
    /* the diffuse term's direction and exponent are not stored at all */
    r = check_diffuse_lobe(path, m, entries, err);
    if (r != BTF_OK) {
        btf__free(&m->allocator, scans);
        btf__free(&m->allocator, out);
        return r;
    }
    /* a shared shape stores channel 0's direction and exponent for all three */
    const bool laf = m->model == BTF_MODEL_LAFORTUNE || m->model == BTF_MODEL_LAFORTUNE_POLY;
    for (int v = 0; laf && m->lobe_shape == BTF_LOBE_SHAPE_SHARED && v < m->n_views; v++) {
        const float *p = m->params[v];
        const size_t np = (size_t)m->n_params, texels = (size_t)m->width * (size_t)m->height;
        for (size_t t = 0; p && t < texels; t++)
            for (size_t k = 0; k < np; k++)
                for (size_t c = 1; c < 3 && k % 5 != 0; c++)
                    if (memcmp(&p[(t * 3 + c) * np + k], &p[t * 3 * np + k], sizeof(float))) {
                        btf__free(&m->allocator, scans);
                        btf__free(&m->allocator, out);
                        char where[128];
                        describe_value(where, sizeof where, m, (t * 3 + c) * np + k);
                        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                                         "%s: view %d, %s differs from channel R's: a material "
                                         "of the shared lobe shape has one lobe direction and "
                                         "exponent for the three channels",
                                         path, v, where);
                    }
    }
    scan_all_views(m, scans, present < threads ? present : threads);

    /* The first refusal in view order, as a serial check would find it. */
    size_t per_view_poly = (size_t)m->n_lights * 3 * (size_t)(m->poly_degree + 1);
    size_t per_view_range = (size_t)m->n_lights * 3 * 2;
    for (int v = 0; v < m->n_views && r == BTF_OK; v++) {
        const float *p = m->params[v];
        if (!p)
            continue;
        const size_t i = scans[v].bad;
        if (i != SIZE_MAX) {
            char where[128];
            describe_value(where, sizeof where, m, i);
            if (!isfinite(p[i]))
                r = btf__fail(err, BTF_ERROR_BAD_VALUE, "%s: view %d, %s is %s", path, v, where,
                              isnan(p[i]) ? "NaN" : "infinite");
            else
                r = btf__fail(err, BTF_ERROR_BAD_VALUE,
                              "%s: view %d, %s = %g exceeds the half-float range (65504); "
                              "write with float precision",
                              path, v, where, (double)p[i]);
            break;
        }
        out[v] = scans[v].crc;
        if (m->poly_degree > 0) {
            const float *poly = m->poly + (size_t)v * per_view_poly;
            for (size_t k = 0; k < per_view_poly && r == BTF_OK; k++)
                if (!isfinite(poly[k]))
                    r = btf__fail(err, BTF_ERROR_BAD_VALUE,
                                  "%s: view %d, light %zu, channel %c: polynomial coefficient "
                                  "%zu is not finite",
                                  path, v, k / (3 * (size_t)(m->poly_degree + 1)),
                                  colour_letters[(k / (size_t)(m->poly_degree + 1)) % 3],
                                  k % (size_t)(m->poly_degree + 1));
            const float *range = m->poly_range + (size_t)v * per_view_range;
            for (size_t k = 0; k < per_view_range && r == BTF_OK; k++)
                if (!isfinite(range[k]))
                    r = btf__fail(err, BTF_ERROR_BAD_VALUE,
                                  "%s: view %d, light %zu, channel %c: polynomial range is "
                                  "not finite",
                                  path, v, k / 6, colour_letters[(k / 2) % 3]);
        }
    }
    btf__free(&m->allocator, scans);
    if (r == BTF_OK && present == 0)
        r = btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                      "%s: no view has parameters, nothing to write", path);
    if (r != BTF_OK) {
        btf__free(&m->allocator, out);
        return r;
    }
    *n_present = present;
    *crcs = out;
    return BTF_OK;
}

static float *dir_table(const btf_allocator *a, const btf_direction *d, int count) {
    float *t = btf__calloc(a, (size_t)count * DIR_FLOATS, sizeof(float));
    if (!t)
        return NULL;
    for (int i = 0; i < count; i++) {
        float *o = t + (size_t)i * DIR_FLOATS;
        o[0] = d[i].theta_deg;
        o[1] = d[i].phi_deg;
        o[2] = d[i].x;
        o[3] = d[i].y;
        o[4] = d[i].z;
    }
    return t;
}

static exr_result_t set_part_attrs(exr_context_t ctx, int part, const part_attrs *a) {
    exr_result_t rv = EXR_ERR_SUCCESS;
    exr_attr_v2f_t vd;
    vd.x = a->view_dir[0];
    vd.y = a->view_dir[1];
#define SET(call)                                                                                  \
    do {                                                                                           \
        if (rv == EXR_ERR_SUCCESS)                                                                 \
            rv = (call);                                                                           \
    } while (0)
    SET(exr_attr_set_int(ctx, part, "btfkit.version", a->version));
    SET(exr_attr_set_string(ctx, part, "btfkit.model", a->model));
    SET(exr_attr_set_int(ctx, part, "btfkit.lobes", a->lobes));
    SET(exr_attr_set_int(ctx, part, "btfkit.nParams", a->n_params));
    SET(exr_attr_set_int(ctx, part, "btfkit.nViews", a->n_views));
    SET(exr_attr_set_int(ctx, part, "btfkit.nLights", a->n_lights));
    SET(exr_attr_set_int(ctx, part, "btfkit.nParts", a->n_parts));
    SET(exr_attr_set_string(ctx, part, "btfkit.sampling", a->sampling));
    SET(exr_attr_set_int(ctx, part, "btfkit.view", a->view));
    SET(exr_attr_set_v2f(ctx, part, "btfkit.viewDir", &vd));
    SET(exr_attr_set_float_vector(ctx, part, "btfkit.viewDirs", a->n_view_dirs, a->view_dirs));
    SET(exr_attr_set_float_vector(ctx, part, "btfkit.lightDirs", a->n_light_dirs, a->light_dirs));
    SET(exr_attr_set_string(ctx, part, "btfkit.precision", a->precision));
    SET(exr_attr_set_int(ctx, part, "btfkit.polyDegree", a->poly_degree));
    SET(exr_attr_set_string(ctx, part, "btfkit.mapping", a->mapping));
    if (a->version >= 2)
        SET(exr_attr_set_string(ctx, part, "btfkit.lobeShape", a->lobe_shape));
    if (a->diffuse > 0.0f)
        SET(exr_attr_set_float(ctx, part, "btfkit.diffuse", a->diffuse));
    if (a->poly_degree > 0) {
        SET(exr_attr_set_float_vector(ctx, part, "btfkit.poly", a->n_poly, a->poly));
        SET(exr_attr_set_float_vector(ctx, part, "btfkit.polyRange", a->n_poly_range,
                                      a->poly_range));
    }
    SET(exr_attr_set_string(ctx, part, "btfkit.settings", a->settings));
    if (a->dataset && a->dataset[0])
        SET(exr_attr_set_string(ctx, part, "btfkit.dataset", a->dataset));
    SET(exr_attr_set_int(ctx, part, "btfkit.paramsCrc32", (int32_t)a->params_crc));
    if (a->version >= 3 && a->codebook_size > 0) {
        SET(exr_attr_set_int(ctx, part, "btfkit.codebookSize", a->codebook_size));
        SET(exr_attr_set_int(ctx, part, "btfkit.indexBits", a->index_bits));
        SET(exr_attr_set_int(ctx, part, "btfkit.indexViews", a->index_views));
        SET(exr_attr_set_int(ctx, part, "btfkit.width", a->mat_width));
        SET(exr_attr_set_int(ctx, part, "btfkit.height", a->mat_height));
    }
    SET(exr_attr_set_int(ctx, part, "btfkit.headerCrc32", (int32_t)a->header_crc));
#undef SET
    return rv;
}

/* Points each encoder (or decoder) channel at its place in the interleaved
 * parameter layout; `map` gives the layout offset (c*n_params + k) of each
 * channel in the part's (alphabetical) channel order. */
static void point_channels(exr_coding_channel_info_t *ch, int count, const int *map,
                           unsigned char *base, int start_y, int width, int n_params, int bytes,
                           uint16_t type) {
    size_t pixel = (size_t)3 * (size_t)n_params * (size_t)bytes;
    for (int i = 0; i < count; i++) {
        ch[i].user_pixel_stride = (int32_t)pixel;
        ch[i].user_line_stride = (int32_t)(pixel * (size_t)width);
        ch[i].user_bytes_per_element = (int16_t)bytes;
        ch[i].user_data_type = type;
        ch[i].decode_to_ptr =
            base + (size_t)start_y * (size_t)width * pixel + (size_t)map[i] * (size_t)bytes;
    }
}

/* Fills map[i] from the channel names of a coding pipeline; -1 for an
 * unknown name. */
static void map_channels(const exr_coding_channel_info_t *ch, int count, btf_model_kind model,
                         btf_lobe_shape shape, int dl, int n_params, int *map) {
    for (int i = 0; i < count; i++) {
        map[i] = -1;
        for (int c = 0; c < 3 && map[i] < 0; c++)
            for (int k = 0; k < n_params; k++) {
                char name[64];
                if (!stored_param(model, shape, dl, k, c))
                    continue;
                channel_name(name, sizeof name, model, shape, dl, k, c);
                if (ch[i].channel_name && !strcmp(ch[i].channel_name, name)) {
                    map[i] = c * n_params + k;
                    break;
                }
            }
    }
}

/* ---- the chunk pipeline ----------------------------------------------------
 * Worker threads convert and compress the chunks of all parts, in file order,
 * into a ring of slots; the calling thread writes each finished chunk as soon
 * as it is the next one the file takes, so compression and the writes
 * overlap and the threads start once a file. Each chunk's bytes depend only
 * on its own pixels and the fixed zlib level, so the file is the same for
 * any thread count. The ring bounds the memory to a few chunks a thread.
 *
 * A slot carries a group of consecutive chunks of one part, at least
 * GROUP_LINES scanlines: uncompressed chunks are one scanline each, and
 * handing those over one at a time cost more in locking and wake-ups than
 * packing them (an uncompressed 256x256 view took longer on two threads
 * than on one). */

#define MAX_CODED_PARAMS 64 /* per channel; the models have at most 20 */
#define SLOTS_PER_THREAD 4
#define GROUP_LINES      16
#define MAX_GROUP        16 /* chunks a slot; GROUP_LINES / one line a chunk */

typedef struct chunk_buf {
    unsigned char *data; /* kept from use to use, grown as needed */
    size_t cap;
    uint64_t bytes;
} chunk_buf;

typedef struct group_slot {
    chunk_buf chunk[MAX_GROUP];
    exr_result_t rv; /* the first failure among the group's chunks */
    bool ready;      /* under the pipe's lock */
} group_slot;

typedef struct write_pipe {
    exr_context_t ctx;
    const btf_material *m;
    const int *views; /* the view each part holds */
    int chunks_per_part, group, groups_per_part;
    int64_t n_groups; /* of all parts */
    /* The library's chunk info of part 0: every part has the same data
     * window, channels and compression, so it serves them all (the writer
     * checks each against the library's own). */
    const exr_chunk_info_t *ci;
    int bytes;
    uint16_t type;
    group_slot *slots;
    int n_slots;
    pthread_mutex_t lock;
    pthread_cond_t ready; /* a slot was filled: the writer waits on it */
    pthread_cond_t room;  /* a slot was freed or the write ends: workers wait */
    int64_t next;         /* the next group a worker takes */
    int64_t written;      /* the groups before this one are written, their slots free */
    bool stop;
} write_pipe;

typedef struct pipe_worker {
    btf__exr_compress_guard guard; /* first: the guard's user data is this struct */
    write_pipe *pipe;
    chunk_buf *cur;
    uint16_t *halves; /* one chunk of halves; NULL for float */
    exr_encode_pipeline_t enc;
    int enc_part; /* the part `enc` is initialised for, -1: none */
    int map[3 * MAX_CODED_PARAMS];
    pthread_t thread;
} pipe_worker;

/* write_fn of the pipelines: keep the chunk's bytes for the in-order write. */
static exr_result_t capture_chunk(exr_encode_pipeline_t *enc) {
    pipe_worker *w = enc->encoding_user_data;
    chunk_buf *b = w->cur;
    const void *src = enc->compressed_buffer ? enc->compressed_buffer : enc->packed_buffer;
    uint64_t n = enc->compressed_buffer ? enc->compressed_bytes : enc->packed_bytes;
    if (!src || n == 0 || n > SIZE_MAX)
        return EXR_ERR_INVALID_ARGUMENT;
    if (n > b->cap) {
        const btf_allocator *a = &w->pipe->m->allocator;
        btf__free(a, b->data);
        b->cap = 0;
        b->data = btf__alloc(a, (size_t)n);
        if (!b->data)
            return EXR_ERR_OUT_OF_MEMORY;
        b->cap = (size_t)n;
    }
    memcpy(b->data, src, (size_t)n);
    b->bytes = n;
    return EXR_ERR_SUCCESS;
}

/* yield_until_ready_fn: the default checks that the chunk is the next one the
 * file takes, which is the writer's business here, not the encoder's. */
static exr_result_t no_wait(exr_encode_pipeline_t *enc) {
    (void)enc;
    return EXR_ERR_SUCCESS;
}

/* Converts and compresses chunk c of `part` into b. */
static exr_result_t encode_chunk(pipe_worker *w, int part, int c, chunk_buf *b) {
    write_pipe *p = w->pipe;
    const btf_material *m = p->m;
    const exr_chunk_info_t *ci = &p->ci[c];
    const size_t row = (size_t)m->width * 3 * (size_t)m->n_params;
    const float *params = m->params[p->views[part]] + (size_t)ci->start_y * row;
    unsigned char *base = (unsigned char *)params;
    if (w->halves) {
        btf_floats_to_halves(params, w->halves, (size_t)ci->height * row);
        base = (unsigned char *)w->halves;
    }
    exr_result_t rv;
    if (w->enc_part == part) {
        rv = exr_encoding_update(p->ctx, part, ci, &w->enc);
    } else {
        /* A pipeline belongs to one part: start a new one for the next. */
        if (w->enc_part >= 0)
            exr_encoding_destroy(p->ctx, &w->enc);
        w->enc_part = -1;
        w->enc = (exr_encode_pipeline_t)EXR_ENCODE_PIPELINE_INITIALIZER;
        rv = exr_encoding_initialize(p->ctx, part, ci, &w->enc);
        if (rv != EXR_ERR_SUCCESS)
            return rv;
        w->enc_part = part;
        map_channels(w->enc.channels, w->enc.channel_count, m->model, m->lobe_shape,
                     diffuse_lobe(m), m->n_params, w->map);
    }
    if (rv != EXR_ERR_SUCCESS)
        return rv;
    /* start_y 0: base already points at the chunk's first line. */
    point_channels(w->enc.channels, w->enc.channel_count, w->map, base, 0, m->width, m->n_params,
                   p->bytes, p->type);
    rv = exr_encoding_choose_default_routines(p->ctx, part, &w->enc);
    if (rv != EXR_ERR_SUCCESS)
        return rv;
    w->enc.encoding_user_data = w;
    btf__exr_guard_compression(&w->enc, &w->guard);
    w->enc.write_fn = capture_chunk;
    w->enc.yield_until_ready_fn = no_wait;
    w->cur = b;
    return exr_encoding_run(p->ctx, part, &w->enc);
}

static int group_chunks(const write_pipe *p, int64_t g, int *part, int *c0) {
    *part = (int)(g / p->groups_per_part);
    *c0 = (int)(g % p->groups_per_part) * p->group;
    const int left = p->chunks_per_part - *c0;
    return left < p->group ? left : p->group;
}

static exr_result_t encode_group(pipe_worker *w, int64_t g, group_slot *slot) {
    int part, c0;
    const int n = group_chunks(w->pipe, g, &part, &c0);
    exr_result_t rv = EXR_ERR_SUCCESS;
    for (int i = 0; i < n && rv == EXR_ERR_SUCCESS; i++)
        rv = encode_chunk(w, part, c0 + i, &slot->chunk[i]);
    return rv;
}

static void *pipe_work(void *arg) {
    pipe_worker *w = arg;
    write_pipe *p = w->pipe;
    for (;;) {
        pthread_mutex_lock(&p->lock);
        while (!p->stop && p->next < p->n_groups && p->next >= p->written + p->n_slots)
            pthread_cond_wait(&p->room, &p->lock);
        if (p->stop || p->next >= p->n_groups) {
            pthread_mutex_unlock(&p->lock);
            return NULL;
        }
        const int64_t g = p->next++;
        pthread_mutex_unlock(&p->lock);
        /* The slot is this worker's alone until it is marked ready: the
         * writer freed it before `written` let the claim through. */
        group_slot *slot = &p->slots[g % p->n_slots];
        exr_result_t rv = encode_group(w, g, slot);
        pthread_mutex_lock(&p->lock);
        slot->rv = rv;
        slot->ready = true;
        pthread_cond_signal(&p->ready);
        pthread_mutex_unlock(&p->lock);
    }
}

/* Writes the chunks of one group, checking each against the library's own
 * idea of the chunk that comes next. */
static exr_result_t write_group(const write_pipe *p, int64_t g, const group_slot *slot) {
    int part, c0;
    const int n = group_chunks(p, g, &part, &c0);
    exr_result_t rv = slot->rv;
    for (int i = 0; i < n && rv == EXR_ERR_SUCCESS; i++) {
        const exr_chunk_info_t *want = &p->ci[c0 + i];
        exr_chunk_info_t check;
        rv = exr_write_scanline_chunk_info(p->ctx, part, want->start_y, &check);
        if (rv == EXR_ERR_SUCCESS &&
            (check.idx != want->idx || check.start_y != want->start_y ||
             check.height != want->height || check.unpacked_size != want->unpacked_size))
            rv = EXR_ERR_INCORRECT_CHUNK;
        if (rv == EXR_ERR_SUCCESS)
            rv = exr_write_scanline_chunk(p->ctx, part, want->start_y, slot->chunk[i].data,
                                          slot->chunk[i].bytes);
    }
    return rv;
}

/* After the last group or a failure: workers still waiting for room quit,
 * a group in progress is finished and dropped; all `started` are joined. */
static void stop_workers(write_pipe *p, pipe_worker *ws, int started) {
    pthread_mutex_lock(&p->lock);
    p->stop = true;
    pthread_cond_broadcast(&p->room);
    pthread_mutex_unlock(&p->lock);
    for (int i = 0; i < started; i++)
        pthread_join(ws[i].thread, NULL);
}

/* The workers' encoders and halves, the slots' chunks, and both arrays
 * (either may be NULL). */
static void free_pipe(exr_context_t ctx, const btf_allocator *a, pipe_worker *ws, int threads,
                      group_slot *slots, int n_slots) {
    for (int i = 0; ws && i < threads; i++) {
        if (ws[i].enc_part >= 0)
            exr_encoding_destroy(ctx, &ws[i].enc);
        btf__free(a, ws[i].halves);
    }
    for (int i = 0; slots && i < n_slots; i++)
        for (int k = 0; k < MAX_GROUP; k++)
            btf__free(a, slots[i].chunk[k].data);
    btf__free(a, ws);
    btf__free(a, slots);
}

/* Writes the pixel data of every part (views[i] in part i). */
static exr_result_t write_all_chunks(exr_context_t ctx, const btf_material *m, const int *views,
                                     int n_parts, int bytes, uint16_t type, int max_threads) {
    int32_t lines = 1;
    exr_result_t rv = exr_get_scanlines_per_chunk(ctx, 0, &lines);
    if (rv != EXR_ERR_SUCCESS)
        return rv;
    if (m->n_params < 1 || m->n_params > MAX_CODED_PARAMS)
        return EXR_ERR_INVALID_ARGUMENT;
    if (lines < 1)
        lines = 1;
    const int per_part = (m->height + lines - 1) / lines;
    int group = (GROUP_LINES + lines - 1) / lines;
    group = group > MAX_GROUP ? MAX_GROUP : group > per_part ? per_part : group;
    const int groups_per_part = (per_part + group - 1) / group;
    const int64_t n_groups = (int64_t)groups_per_part * n_parts;
    int threads = encode_threads(max_threads);
    if (threads > n_groups)
        threads = (int)n_groups;
    const int n_slots = SLOTS_PER_THREAD * threads;
    const btf_allocator *a = &m->allocator;
    const size_t chunk_values = (size_t)lines * (size_t)m->width * 3 * (size_t)m->n_params;
    exr_chunk_info_t *ci = btf__calloc(a, (size_t)per_part, sizeof *ci);
    group_slot *slots = btf__calloc(a, (size_t)n_slots, sizeof *slots);
    pipe_worker *ws = btf__calloc(a, (size_t)threads, sizeof *ws);
    bool ok = ci && slots && ws;
    for (int i = 0; i < threads && ok; i++) {
        ws[i].enc_part = -1;
        if (type == EXR_PIXEL_HALF) {
            ws[i].halves = btf__alloc(a, chunk_values * sizeof(uint16_t));
            ok = ws[i].halves != NULL;
        }
    }
    /* The chunk infos depend only on the part's definition, so the library
     * hands them out before any chunk is written. */
    for (int c = 0; c < per_part && ok && rv == EXR_ERR_SUCCESS; c++)
        rv = exr_write_scanline_chunk_info(ctx, 0, c * lines, &ci[c]);
    if (!ok)
        rv = EXR_ERR_OUT_OF_MEMORY;

    write_pipe p = {.ctx = ctx,
                    .m = m,
                    .views = views,
                    .chunks_per_part = per_part,
                    .group = group,
                    .groups_per_part = groups_per_part,
                    .n_groups = n_groups,
                    .ci = ci,
                    .bytes = bytes,
                    .type = type,
                    .slots = slots,
                    .n_slots = n_slots};
    int started = 0;
    const bool sync = rv == EXR_ERR_SUCCESS;
    if (sync) {
        pthread_mutex_init(&p.lock, NULL);
        pthread_cond_init(&p.ready, NULL);
        pthread_cond_init(&p.room, NULL);
        for (int i = 0; i < threads; i++) {
            ws[i].pipe = &p;
            if (pthread_create(&ws[i].thread, NULL, pipe_work, &ws[i]) != 0)
                break; /* fewer threads only cost time */
            started++;
        }
    }
    for (int64_t g = 0; g < n_groups && rv == EXR_ERR_SUCCESS; g++) {
        group_slot *slot = &slots[g % n_slots];
        if (started == 0) { /* no thread at all: encode here, one group at a time */
            slot->rv = encode_group(&ws[0], g, slot);
        } else {
            pthread_mutex_lock(&p.lock);
            while (!slot->ready)
                pthread_cond_wait(&p.ready, &p.lock);
            pthread_mutex_unlock(&p.lock);
        }
        rv = write_group(&p, g, slot);
        if (started > 0) {
            pthread_mutex_lock(&p.lock);
            slot->ready = false;
            p.written = g + 1;
            pthread_cond_broadcast(&p.room);
            pthread_mutex_unlock(&p.lock);
        }
    }
    if (started > 0)
        stop_workers(&p, ws, started);
    if (sync) {
        pthread_mutex_destroy(&p.lock);
        pthread_cond_destroy(&p.ready);
        pthread_cond_destroy(&p.room);
    }
    free_pipe(ctx, a, ws, threads, slots, n_slots);
    btf__free(a, ci);
    return rv;
}

/* The buffers btf__material_write_ex owns; all freed in one place. */
typedef struct write_bufs {
    float *view_tab;
    float *light_tab;
    int *part_views;
    unsigned char *wbuf;
    uint32_t *crcs;
    uint32_t *index_crcs; /* compressed: per index map */
} write_bufs;

static void free_write_bufs(const btf_allocator *a, write_bufs *b) {
    btf__free(a, b->view_tab);
    btf__free(a, b->light_tab);
    btf__free(a, b->part_views);
    btf__free(a, b->wbuf);
    btf__free(a, b->crcs);
    btf__free(a, b->index_crcs);
}

/* What every part of one material write shares. */
typedef struct part_writer {
    const btf_material *m; /* for a compressed material, its codebooks as a K x 1 material */
    const btf__material_write_override *ov;
    const write_bufs *b;
    int n_parts;      /* all parts: the views present, then the index maps */
    int n_view_parts; /* views present */
    uint16_t type;
    const btf_material *compressed; /* the compressed material itself, NULL otherwise */
} part_writer;

static exr_compression_t part_compression(const btf__material_write_override *ov) {
    return ov && ov->uncompressed      ? EXR_COMPRESSION_NONE
           : ov && ov->single_line_zip ? EXR_COMPRESSION_ZIPS
                                       : MATERIAL_COMPRESSION;
}

/* Adds the part of view v with its required attributes and its channels. */
static exr_result_t add_view_part(exr_context_t ctx, const part_writer *w, int v, int *part) {
    const btf_material *m = w->m;
    char name[32];
    part_name(name, sizeof name, v);
    exr_result_t rv = exr_add_part(ctx, name, EXR_STORAGE_SCANLINE, part);
    if (rv == EXR_ERR_SUCCESS)
        rv = exr_initialize_required_attr_simple(ctx, *part, m->width, m->height,
                                                 part_compression(w->ov));
    for (int c = 0; c < 3 && rv == EXR_ERR_SUCCESS; c++)
        for (int k = 0; k < m->n_params && rv == EXR_ERR_SUCCESS; k++) {
            char ch[64];
            if (!stored_param(m->model, m->lobe_shape, diffuse_lobe(m), k, c))
                continue;
            channel_name(ch, sizeof ch, m->model, m->lobe_shape, diffuse_lobe(m), k, c);
            rv = exr_add_channel(ctx, *part, ch, (exr_pixel_type_t)w->type,
                                 EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1);
        }
    return rv;
}

/* The oldest version that holds the material (btf_material.h), or the override's. */
static int32_t stamped_version(const part_writer *w) {
    if (w->ov && w->ov->version)
        return w->ov->version;
    if (w->m->diffuse > 0.0)
        return BTF_MATERIAL_FORMAT_VERSION_DIFFUSE;
    return w->compressed ? BTF_MATERIAL_FORMAT_VERSION_COMPRESSED
                         : BTF_MATERIAL_FORMAT_VERSION_UNCOMPRESSED;
}

static part_attrs view_part_attrs(const part_writer *w, int v) {
    const btf_material *m = w->m;
    const btf__material_write_override *ov = w->ov;
    size_t per_view_poly = (size_t)m->n_lights * 3 * (size_t)(m->poly_degree + 1);
    size_t per_view_range = (size_t)m->n_lights * 3 * 2;
    const btf_material *cm = w->compressed;
    part_attrs pa = {
        .version = stamped_version(w),
        .lobes = m->lobes,
        .n_params = m->n_params,
        .width = m->width,
        .height = m->height,
        .n_views = m->n_views,
        .n_lights = m->n_lights,
        .n_parts = w->n_parts + (ov ? ov->n_parts_delta : 0),
        .view = v,
        .poly_degree = m->poly_degree,
        .model = btf_model_name(m->model),
        .sampling = btf_sampling_kind_name(m->sampling),
        .precision = precision_name(m->precision),
        .mapping = btf_mapping_name(m->mapping),
        .lobe_shape = btf_lobe_shape_name(m->lobe_shape),
        .diffuse = ov && ov->no_diffuse_attr ? 0.0f : (float)m->diffuse,
        .settings = m->settings,
        .dataset = m->dataset,
        .view_dir = {m->view_dirs[v].theta_deg, m->view_dirs[v].phi_deg},
        .view_dirs = w->b->view_tab,
        .n_view_dirs = m->n_views * DIR_FLOATS,
        .light_dirs = w->b->light_tab,
        .n_light_dirs = m->n_lights * DIR_FLOATS,
        .poly = m->poly_degree > 0 ? m->poly + (size_t)v * per_view_poly : NULL,
        .n_poly = m->poly_degree > 0 ? (int32_t)per_view_poly : 0,
        .poly_range = m->poly_degree > 0 ? m->poly_range + (size_t)v * per_view_range : NULL,
        .n_poly_range = m->poly_degree > 0 ? (int32_t)per_view_range : 0,
        .params_crc = w->b->crcs[v] ^ (ov ? ov->params_crc_xor : 0u),
        .codebook_size = cm ? cm->codebook_size : 0,
        .index_bits = cm ? cm->index_bits : 0,
        .index_views = cm ? cm->index_views : 0,
        .mat_width = cm ? cm->width : 0,
        .mat_height = cm ? cm->height : 0,
    };
    pa.header_crc = header_crc(&pa);
    return pa;
}

static part_attrs index_part_attrs(const part_writer *w, int map) {
    const btf_material *cm = w->compressed;
    const btf__material_write_override *ov = w->ov;
    part_attrs pa = {
        .version = stamped_version(w),
        .n_parts = w->n_parts + (ov ? ov->n_parts_delta : 0),
        .is_index = true,
        .index_map = map,
        .codebook_size = cm->codebook_size,
        .index_bits = cm->index_bits,
        .index_views = cm->index_views,
        .width = cm->width,
        .height = cm->height,
        .index_crc = w->b->index_crcs[map] ^ (ov ? ov->params_crc_xor : 0u),
    };
    pa.header_crc = index_header_crc(&pa);
    return pa;
}

/* An index part: one UINT channel "index" of the material's size. */
static exr_result_t add_index_part(exr_context_t ctx, const part_writer *w, int map) {
    const btf_material *cm = w->compressed;
    char name[32];
    index_part_name(name, sizeof name, map);
    int part = -1;
    exr_result_t rv = exr_add_part(ctx, name, EXR_STORAGE_SCANLINE, &part);
    if (rv == EXR_ERR_SUCCESS)
        rv = exr_initialize_required_attr_simple(ctx, part, cm->width, cm->height,
                                                 part_compression(w->ov));
    if (rv == EXR_ERR_SUCCESS)
        rv = exr_add_channel(ctx, part, "index", EXR_PIXEL_UINT, EXR_PERCEPTUALLY_LINEAR, 1, 1);
    if (rv == EXR_ERR_SUCCESS)
        rv = exr_set_zip_compression_level(ctx, part, INDEX_ZIP_LEVEL);
    part_attrs a = index_part_attrs(w, map);
#define SET(call)                                                                                  \
    do {                                                                                           \
        if (rv == EXR_ERR_SUCCESS)                                                                 \
            rv = (call);                                                                           \
    } while (0)
    SET(exr_attr_set_int(ctx, part, "btfkit.version", a.version));
    SET(exr_attr_set_int(ctx, part, "btfkit.indexMap", a.index_map));
    SET(exr_attr_set_int(ctx, part, "btfkit.nParts", a.n_parts));
    SET(exr_attr_set_int(ctx, part, "btfkit.codebookSize", a.codebook_size));
    SET(exr_attr_set_int(ctx, part, "btfkit.indexBits", a.index_bits));
    SET(exr_attr_set_int(ctx, part, "btfkit.indexViews", a.index_views));
    SET(exr_attr_set_int(ctx, part, "btfkit.indexCrc32", (int32_t)a.index_crc));
    SET(exr_attr_set_int(ctx, part, "btfkit.headerCrc32", (int32_t)a.header_crc));
#undef SET
    return rv;
}

/* The pixel data of the index parts, after every view part's, in map order. */
static exr_result_t write_index_chunks(exr_context_t ctx, const part_writer *w) {
    const btf_material *cm = w->compressed;
    const btf_allocator *a = &cm->allocator;
    const size_t W = (size_t)cm->width;
    uint32_t *row = NULL;
    int32_t lines = 1;
    exr_result_t rv = exr_get_scanlines_per_chunk(ctx, w->n_view_parts, &lines);
    if (rv != EXR_ERR_SUCCESS)
        return rv;
    if (lines < 1)
        lines = 1;
    row = btf__alloc(a, W * (size_t)lines * sizeof(uint32_t));
    if (!row)
        return EXR_ERR_OUT_OF_MEMORY;
    const int maps = btf_material_index_map_count(cm);
    for (int g = 0; g < maps && rv == EXR_ERR_SUCCESS; g++) {
        const int part = w->n_view_parts + g;
        exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
        btf__exr_compress_guard guard;
        bool have = false;
        for (int y = 0; y < cm->height && rv == EXR_ERR_SUCCESS; y += lines) {
            exr_chunk_info_t ci;
            rv = exr_write_scanline_chunk_info(ctx, part, y, &ci);
            if (rv != EXR_ERR_SUCCESS)
                break;
            rv = have ? exr_encoding_update(ctx, part, &ci, &enc)
                      : exr_encoding_initialize(ctx, part, &ci, &enc);
            if (rv != EXR_ERR_SUCCESS)
                break;
            have = true;
            const uint16_t *src = cm->indices[g] + (size_t)ci.start_y * W;
            for (size_t i = 0; i < (size_t)ci.height * W; i++)
                row[i] = src[i];
            enc.channels[0].user_pixel_stride = 4;
            enc.channels[0].user_line_stride = (int32_t)(4 * W);
            enc.channels[0].user_bytes_per_element = 4;
            enc.channels[0].user_data_type = EXR_PIXEL_UINT;
            enc.channels[0].encode_from_ptr = (const uint8_t *)row;
            rv = exr_encoding_choose_default_routines(ctx, part, &enc);
            if (rv != EXR_ERR_SUCCESS)
                break;
            btf__exr_guard_compression(&enc, &guard);
            rv = exr_encoding_run(ctx, part, &enc);
        }
        if (have)
            exr_encoding_destroy(ctx, &enc);
    }
    btf__free(a, row);
    return rv;
}

/* Parts in ascending view order: the order is part of the format, so a
 * merge of shards reproduces a single run byte for byte. */
static exr_result_t define_parts(exr_context_t ctx, const part_writer *w, const char **stage) {
    exr_result_t rv = EXR_ERR_SUCCESS;
    for (int v = 0; v < w->m->n_views && rv == EXR_ERR_SUCCESS; v++) {
        if (!w->m->params[v])
            continue;
        int part = -1;
        *stage = "define parts";
        rv = add_view_part(ctx, w, v, &part);
        if (rv != EXR_ERR_SUCCESS)
            break;
        part_attrs pa = view_part_attrs(w, v);
        rv = set_part_attrs(ctx, part, &pa);
        w->b->part_views[part] = v;
    }
    for (int g = 0;
         w->compressed && g < btf_material_index_map_count(w->compressed) && rv == EXR_ERR_SUCCESS;
         g++)
        rv = add_index_part(ctx, w, g);
    return rv;
}

/* Writes the whole OpenEXR file through io; *stage names the step a failure
 * happened in. */
static exr_result_t write_material_exr(exr_io *io, const char *tmp, const part_writer *w,
                                       int max_threads, const char **stage) {
    exr_context_t ctx = NULL;
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    init.error_handler_fn = on_exr_write_error;
    init.user_data = io;
    init.write_fn = io_write;
    /* Explicit, so that a process-wide default set by someone else cannot
     * change the bytes of the file. */
    init.zip_level = MATERIAL_ZIP_LEVEL;
    *stage = "start";
    exr_result_t rv = exr_start_write(&ctx, tmp, EXR_WRITE_FILE_DIRECTLY, &init);
    if (rv == EXR_ERR_SUCCESS)
        rv = define_parts(ctx, w, stage);
    if (rv == EXR_ERR_SUCCESS) {
        *stage = "write the header";
        rv = exr_write_header(ctx);
        /* Sent out now, so that a full disk is blamed on the right stage. */
        if (rv == EXR_ERR_SUCCESS && !io_flush(io))
            rv = EXR_ERR_WRITE_IO;
    }
    if (rv == EXR_ERR_SUCCESS) {
        *stage = "write parameter data";
        int bytes = w->m->precision == BTF_PRECISION_HALF ? 2 : 4;
        rv = write_all_chunks(ctx, w->m, w->b->part_views, w->n_view_parts, bytes, w->type,
                              max_threads);
    }
    if (rv == EXR_ERR_SUCCESS && w->compressed) {
        *stage = "write index maps";
        rv = write_index_chunks(ctx, w);
    }
    if (rv == EXR_ERR_SUCCESS)
        *stage = "finish";
    /* exr_finish writes the chunk offset tables, so it is part of the write. */
    exr_result_t frv = ctx ? exr_finish(&ctx) : EXR_ERR_SUCCESS;
    if (rv == EXR_ERR_SUCCESS)
        rv = frv;
    if (rv == EXR_ERR_SUCCESS && !io_flush(io))
        rv = EXR_ERR_WRITE_IO;
    return rv;
}

/* Writes the file into the temporary file tmp, then puts it in place. */
static btf_result write_via_temp(const char *path, const char *tmp, const part_writer *w,
                                 int max_threads, btf_error *err) {
    exr_io io = {
        .fd = open(tmp, O_WRONLY | O_TRUNC), .size = -1, .wbuf = w->b->wbuf, .wcap = WRITE_BUFFER};
    if (io.fd < 0)
        return btf__fail(err, BTF_ERROR_IO, "%s: cannot open %s: %s", path, tmp, strerror(errno));
    const char *stage = "open";
    exr_result_t rv = write_material_exr(&io, tmp, w, max_threads, &stage);
    if (rv != EXR_ERR_SUCCESS) {
        btf_result r =
            btf__fail(err, rv == EXR_ERR_OUT_OF_MEMORY ? BTF_ERROR_OUT_OF_MEMORY : BTF_ERROR_IO,
                      "%s: OpenEXR failed to %s: %s", path, stage, exr_message(&io, rv));
        close(io.fd);
        return r;
    }
    if (close(io.fd) != 0)
        return btf__fail(err, BTF_ERROR_IO, "%s: cannot finish writing: %s", path, strerror(errno));
    return btf_temp_file_commit(tmp, path, err);
}

btf_result btf__material_write_ex(const char *path, const btf_material *m,
                                  const btf__material_write_override *ov, btf_error *err) {
    if (!path || !m)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_material_write: path and material are required");
    int n_parts = 0;
    write_bufs b = {0};
    const int max_threads = ov ? ov->threads : 0;
    /* A compressed material's codebooks go through the views' path as a
     * material of K x 1 texels; its index maps follow as parts of their own. */
    const btf_material *compressed = NULL;
    btf_material proxy;
    if (btf_material_is_compressed(m)) {
        btf_result rc = btf_material_validate(m, BTF_MATERIAL_TABLES, path, err);
        if (rc != BTF_OK)
            return rc;
        compressed = m;
        proxy = *m;
        proxy.width = m->codebook_size;
        proxy.height = 1;
        proxy.params = m->codebook;
        proxy.codebook_size = 0;
        proxy.codebook = NULL;
        proxy.indices = NULL;
        m = &proxy;
    }
    btf_result r =
        check_for_write(path, m, compressed != NULL, max_threads, &n_parts, &b.crcs, err);
    if (r != BTF_OK)
        return r;
    const int n_view_parts = n_parts;
    if (compressed) {
        const int maps = btf_material_index_map_count(compressed);
        const size_t texels = (size_t)compressed->width * (size_t)compressed->height;
        b.index_crcs = btf__calloc(&m->allocator, (size_t)maps, sizeof(uint32_t));
        if (!b.index_crcs) {
            free_write_bufs(&m->allocator, &b);
            return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory while writing", path);
        }
        for (int g = 0; g < maps; g++) {
            uint32_t crc = (uint32_t)crc32(0L, Z_NULL, 0);
            for (size_t i0 = 0; i0 < texels; i0 += SCAN_BLOCK)
                crc = crc_le16(crc, compressed->indices[g] + i0,
                               texels - i0 < SCAN_BLOCK ? texels - i0 : SCAN_BLOCK);
            b.index_crcs[g] = crc;
        }
        n_parts += maps;
    }

    const btf_allocator *a = &m->allocator;
    b.view_tab = dir_table(a, m->view_dirs, m->n_views);
    b.light_tab = dir_table(a, m->light_dirs, m->n_lights);
    b.part_views = btf__alloc(a, (size_t)n_parts * sizeof(int));
    b.wbuf = btf__alloc(a, WRITE_BUFFER);
    if (!b.view_tab || !b.light_tab || !b.part_views || !b.wbuf) {
        free_write_bufs(a, &b);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory while writing", path);
    }
    char tmp[4096];
    r = btf_temp_file_create(path, tmp, sizeof tmp, err);
    if (r == BTF_OK) {
        part_writer w = {
            .m = m,
            .ov = ov,
            .b = &b,
            .n_parts = n_parts,
            .n_view_parts = n_view_parts,
            .type = m->precision == BTF_PRECISION_HALF ? EXR_PIXEL_HALF : EXR_PIXEL_FLOAT,
            .compressed = compressed,
        };
        r = write_via_temp(path, tmp, &w, max_threads, err);
        if (r != BTF_OK)
            btf_temp_file_discard(tmp);
    }
    free_write_bufs(a, &b);
    return r;
}

btf_result btf_material_write(const char *path, const btf_material *material, btf_error *err) {
    return btf__material_write_ex(path, material, NULL, err);
}

/* ---- reading ---------------------------------------------------------------- */

typedef struct material_file {
    const char *path;
    exr_io io;
    exr_context_t ctx;
    int n_parts;
    part_attrs *parts;
    int *part_of_view; /* n_views entries, -1 where the file has no part */
    int *part_of_map;  /* compressed: index map count entries */
    int n_maps;
    const btf_allocator *allocator;
} material_file;

static void close_file(material_file *f) {
    if (f->ctx)
        exr_finish(&f->ctx);
    if (f->io.fd >= 0)
        close(f->io.fd);
    btf__free(f->allocator, f->parts);
    btf__free(f->allocator, f->part_of_view);
    btf__free(f->allocator, f->part_of_map);
    f->parts = NULL;
    f->part_of_view = NULL;
    f->part_of_map = NULL;
    f->io.fd = -1;
}

static btf_result part_fail(material_file *f, int part, btf_result r, const char *what,
                            btf_error *err) {
    const char *name = NULL;
    if (exr_get_name(f->ctx, part, &name) != EXR_ERR_SUCCESS || !name)
        name = "(unnamed)";
    return btf__fail(err, r, "%s: part %d \"%s\": %s", f->path, part, name, what);
}

static btf_result get_int(material_file *f, int part, const char *attr, int32_t *out,
                          btf_error *err) {
    exr_result_t rv = exr_attr_get_int(f->ctx, part, attr, out);
    if (rv == EXR_ERR_SUCCESS)
        return BTF_OK;
    char msg[160];
    snprintf(msg, sizeof msg, "attribute %s is %s", attr,
             rv == EXR_ERR_NO_ATTR_BY_NAME ? "missing" : "not an int");
    return part_fail(f, part, BTF_ERROR_FORMAT, msg, err);
}

static btf_result get_string(material_file *f, int part, const char *attr, const char **out,
                             btf_error *err) {
    int32_t len = 0;
    exr_result_t rv = exr_attr_get_string(f->ctx, part, attr, &len, out);
    if (rv == EXR_ERR_SUCCESS && *out && (int32_t)strlen(*out) == len)
        return BTF_OK;
    char msg[160];
    snprintf(msg, sizeof msg, "attribute %s is %s", attr,
             rv == EXR_ERR_NO_ATTR_BY_NAME ? "missing" : "not a plain string");
    return part_fail(f, part, BTF_ERROR_FORMAT, msg, err);
}

/* An attribute newer files carry: "" when absent. */
static btf_result get_optional_string(material_file *f, int part, const char *attr,
                                      const char **out, btf_error *err) {
    int32_t len = 0;
    exr_result_t rv = exr_attr_get_string(f->ctx, part, attr, &len, out);
    if (rv == EXR_ERR_NO_ATTR_BY_NAME) {
        *out = "";
        return BTF_OK;
    }
    return get_string(f, part, attr, out, err);
}

static btf_result get_floats(material_file *f, int part, const char *attr, int32_t want,
                             const float **out, int32_t *count, btf_error *err) {
    int32_t sz = 0;
    exr_result_t rv = exr_attr_get_float_vector(f->ctx, part, attr, &sz, out);
    char msg[200];
    if (rv != EXR_ERR_SUCCESS) {
        snprintf(msg, sizeof msg, "attribute %s is %s", attr,
                 rv == EXR_ERR_NO_ATTR_BY_NAME ? "missing" : "not a floatvector");
        return part_fail(f, part, BTF_ERROR_FORMAT, msg, err);
    }
    if (sz != want) {
        snprintf(msg, sizeof msg, "attribute %s holds %d floats, the header's counts need %d", attr,
                 (int)sz, (int)want);
        return part_fail(f, part, BTF_ERROR_MISMATCH, msg, err);
    }
    for (int32_t i = 0; i < sz; i++)
        if (!isfinite((*out)[i])) {
            snprintf(msg, sizeof msg, "attribute %s: value %d is not finite", attr, (int)i);
            return part_fail(f, part, BTF_ERROR_BAD_VALUE, msg, err);
        }
    *count = sz;
    return BTF_OK;
}

/* a->width and a->height from the part's dataWindow, which must start at
 * (0, 0) and be at most BTF_MAX_SIDE on a side. */
static btf_result read_data_window(material_file *f, int part, part_attrs *a, btf_error *err) {
    exr_attr_box2i_t dw;
    if (exr_get_data_window(f->ctx, part, &dw) != EXR_ERR_SUCCESS)
        return part_fail(f, part, BTF_ERROR_FORMAT, "no dataWindow", err);
    if (dw.min.x != 0 || dw.min.y != 0 || dw.max.x < 0 || dw.max.y < 0 ||
        dw.max.x >= BTF_MAX_SIDE || dw.max.y >= BTF_MAX_SIDE)
        return part_fail(f, part, BTF_ERROR_FORMAT,
                         "dataWindow must start at (0, 0) and be at most 65536 on a side", err);
    a->width = dw.max.x + 1;
    a->height = dw.max.y + 1;
    return BTF_OK;
}

/* The header checksum stored in the part against the one its attributes give. */
static btf_result check_header_crc(material_file *f, int part, uint32_t stored, uint32_t computed,
                                   btf_error *err) {
    if (computed == stored)
        return BTF_OK;
    char msg[200];
    snprintf(msg, sizeof msg,
             "header checksum mismatch (stored 0x%08x, computed 0x%08x): the file is corrupted",
             (unsigned)stored, (unsigned)computed);
    return part_fail(f, part, BTF_ERROR_CHECKSUM, msg, err);
}

/* The attributes of an index part (version 3); a->version is read. */
static btf_result read_index_attrs(material_file *f, int part, part_attrs *a, btf_error *err) {
    btf_result r;
    int32_t crc, hcrc;
    a->is_index = true;
    if ((r = get_int(f, part, "btfkit.indexMap", &a->index_map, err)) ||
        (r = get_int(f, part, "btfkit.nParts", &a->n_parts, err)) ||
        (r = get_int(f, part, "btfkit.codebookSize", &a->codebook_size, err)) ||
        (r = get_int(f, part, "btfkit.indexBits", &a->index_bits, err)) ||
        (r = get_int(f, part, "btfkit.indexViews", &a->index_views, err)) ||
        (r = get_int(f, part, "btfkit.indexCrc32", &crc, err)) ||
        (r = get_int(f, part, "btfkit.headerCrc32", &hcrc, err)))
        return r;
    a->index_crc = (uint32_t)crc;
    a->header_crc = (uint32_t)hcrc;
    if ((r = read_data_window(f, part, a, err)))
        return r;
    return check_header_crc(f, part, a->header_crc, index_header_crc(a), err);
}

/* btfkit.diffuse into a->diffuse (0 when absent): version 4 on, a finite
 * exponent in (0, BTF_MATERIAL_DIFFUSE_MAX]. */
static btf_result read_diffuse_attr(material_file *f, int part, part_attrs *a, btf_error *err) {
    float e = 0.0f;
    exr_result_t rv = exr_attr_get_float(f->ctx, part, "btfkit.diffuse", &e);
    if (rv == EXR_ERR_NO_ATTR_BY_NAME)
        return BTF_OK;
    char msg[200];
    if (rv != EXR_ERR_SUCCESS)
        return part_fail(f, part, BTF_ERROR_FORMAT, "attribute btfkit.diffuse is not a float", err);
    if (a->version < BTF_MATERIAL_FORMAT_VERSION_DIFFUSE) {
        snprintf(msg, sizeof msg,
                 "attribute btfkit.diffuse in a version %d file (the diffuse term is version %d)",
                 (int)a->version, BTF_MATERIAL_FORMAT_VERSION_DIFFUSE);
        return part_fail(f, part, BTF_ERROR_FORMAT, msg, err);
    }
    if (!(e > 0.0f && e <= (float)BTF_MATERIAL_DIFFUSE_MAX)) {
        snprintf(msg, sizeof msg, "btfkit.diffuse is %g, expected an exponent in (0, %g]",
                 (double)e, BTF_MATERIAL_DIFFUSE_MAX);
        return part_fail(f, part, BTF_ERROR_FORMAT, msg, err);
    }
    a->diffuse = e;
    return BTF_OK;
}

static btf_result read_part_attrs(material_file *f, int part, part_attrs *a, btf_error *err) {
    btf_result r;
    memset(a, 0, sizeof *a);
    int32_t ver;
    exr_result_t rv = exr_attr_get_int(f->ctx, part, "btfkit.version", &ver);
    if (rv == EXR_ERR_NO_ATTR_BY_NAME)
        return part_fail(f, part, BTF_ERROR_FORMAT,
                         "not a btfkit material (no btfkit.version attribute: an ordinary EXR "
                         "image?)",
                         err);
    if ((r = get_int(f, part, "btfkit.version", &ver, err)) != BTF_OK)
        return r;
    if (ver < 1 || ver > BTF_MATERIAL_FORMAT_VERSION) {
        char msg[160];
        snprintf(msg, sizeof msg,
                 "material format version %d, this build reads versions 1 to %d (%s)", (int)ver,
                 BTF_MATERIAL_FORMAT_VERSION,
                 ver > BTF_MATERIAL_FORMAT_VERSION ? "written by a newer btfkit" : "not a version");
        return part_fail(f, part, BTF_ERROR_VERSION, msg, err);
    }
    a->version = ver;
    int32_t crc;
    int32_t probe;
    if (ver >= 3 &&
        exr_attr_get_int(f->ctx, part, "btfkit.indexMap", &probe) != EXR_ERR_NO_ATTR_BY_NAME)
        return read_index_attrs(f, part, a, err);
    if ((r = get_string(f, part, "btfkit.model", &a->model, err)) ||
        (r = get_int(f, part, "btfkit.lobes", &a->lobes, err)) ||
        (r = get_int(f, part, "btfkit.nParams", &a->n_params, err)) ||
        (r = get_int(f, part, "btfkit.nViews", &a->n_views, err)) ||
        (r = get_int(f, part, "btfkit.nLights", &a->n_lights, err)) ||
        (r = get_int(f, part, "btfkit.nParts", &a->n_parts, err)) ||
        (r = get_string(f, part, "btfkit.sampling", &a->sampling, err)) ||
        (r = get_int(f, part, "btfkit.view", &a->view, err)) ||
        (r = get_string(f, part, "btfkit.precision", &a->precision, err)) ||
        (r = get_int(f, part, "btfkit.polyDegree", &a->poly_degree, err)) ||
        (r = get_string(f, part, "btfkit.mapping", &a->mapping, err)) ||
        (ver >= 2 && (r = get_string(f, part, "btfkit.lobeShape", &a->lobe_shape, err))) ||
        (r = get_string(f, part, "btfkit.settings", &a->settings, err)) ||
        (r = get_optional_string(f, part, "btfkit.dataset", &a->dataset, err)) ||
        (r = get_int(f, part, "btfkit.paramsCrc32", &crc, err)))
        return r;
    a->params_crc = (uint32_t)crc;
    if (ver < 2)
        a->lobe_shape = "per-channel";
    if ((r = read_diffuse_attr(f, part, a, err)))
        return r;
    if ((r = get_int(f, part, "btfkit.headerCrc32", &crc, err)))
        return r;
    a->header_crc = (uint32_t)crc;
    if (ver >= 3 &&
        exr_attr_get_int(f->ctx, part, "btfkit.codebookSize", &probe) != EXR_ERR_NO_ATTR_BY_NAME) {
        if ((r = get_int(f, part, "btfkit.codebookSize", &a->codebook_size, err)) ||
            (r = get_int(f, part, "btfkit.indexBits", &a->index_bits, err)) ||
            (r = get_int(f, part, "btfkit.indexViews", &a->index_views, err)) ||
            (r = get_int(f, part, "btfkit.width", &a->mat_width, err)) ||
            (r = get_int(f, part, "btfkit.height", &a->mat_height, err)))
            return r;
        if (a->codebook_size < 1)
            return part_fail(f, part, BTF_ERROR_FORMAT, "btfkit.codebookSize is below 1", err);
    }
    exr_attr_v2f_t vd;
    if (exr_attr_get_v2f(f->ctx, part, "btfkit.viewDir", &vd) != EXR_ERR_SUCCESS)
        return part_fail(f, part, BTF_ERROR_FORMAT, "attribute btfkit.viewDir is missing", err);
    a->view_dir[0] = vd.x;
    a->view_dir[1] = vd.y;
    if ((r = read_data_window(f, part, a, err)))
        return r;
    /* The counts bound the float vectors; refuse absurd ones before reading those. */
    if (a->n_views < 1 || a->n_views > BTF_MAX_DIRECTIONS || a->n_lights < 1 ||
        a->n_lights > BTF_MAX_DIRECTIONS || a->poly_degree < 0 ||
        a->poly_degree > BTF_REMAP_MAX_DEGREE) {
        char msg[160];
        snprintf(msg, sizeof msg,
                 "btfkit.nViews %d, btfkit.nLights %d or btfkit.polyDegree %d out of range "
                 "(1 to %d, 1 to %d, 0 to %d)",
                 (int)a->n_views, (int)a->n_lights, (int)a->poly_degree, BTF_MAX_DIRECTIONS,
                 BTF_MAX_DIRECTIONS, BTF_REMAP_MAX_DEGREE);
        return part_fail(f, part, BTF_ERROR_FORMAT, msg, err);
    }
    if ((r = get_floats(f, part, "btfkit.viewDirs", a->n_views * DIR_FLOATS, &a->view_dirs,
                        &a->n_view_dirs, err)) ||
        (r = get_floats(f, part, "btfkit.lightDirs", a->n_lights * DIR_FLOATS, &a->light_dirs,
                        &a->n_light_dirs, err)))
        return r;
    if (a->poly_degree > 0) {
        int32_t images = a->n_lights * 3;
        if ((r = get_floats(f, part, "btfkit.poly", images * (a->poly_degree + 1), &a->poly,
                            &a->n_poly, err)) ||
            (r = get_floats(f, part, "btfkit.polyRange", images * 2, &a->poly_range,
                            &a->n_poly_range, err)))
            return r;
    }
    return check_header_crc(f, part, a->header_crc, header_crc(a), err);
}

static bool floats_equal(const float *x, const float *y, int32_t n) {
    return n == 0 || memcmp(x, y, (size_t)n * sizeof(float)) == 0;
}

/* Fields every part must share with the first. */
static const char *shared_mismatch(const part_attrs *p, const part_attrs *q) {
    if (strcmp(p->model, q->model) || p->lobes != q->lobes || p->n_params != q->n_params)
        return "its model differs from the first part's";
    if (p->width != q->width || p->height != q->height)
        return "its size differs from the first part's";
    if (p->n_views != q->n_views || p->n_lights != q->n_lights || p->n_parts != q->n_parts)
        return "its view, light or part count differs from the first part's";
    if (strcmp(p->sampling, q->sampling) ||
        !floats_equal(p->view_dirs, q->view_dirs, p->n_view_dirs) ||
        !floats_equal(p->light_dirs, q->light_dirs, p->n_light_dirs))
        return "its sampling differs from the first part's";
    if (strcmp(p->precision, q->precision) || p->poly_degree != q->poly_degree ||
        strcmp(p->mapping, q->mapping) || strcmp(p->settings, q->settings) ||
        strcmp(p->lobe_shape, q->lobe_shape) || memcmp(&p->diffuse, &q->diffuse, sizeof p->diffuse))
        return "its precision, polynomial, lobe shape, diffuse term or fit settings differ "
               "from the first part's";
    if (p->codebook_size != q->codebook_size || p->index_bits != q->index_bits ||
        p->index_views != q->index_views || p->mat_width != q->mat_width ||
        p->mat_height != q->mat_height)
        return "its codebook size, index width, index views or texel size differ from the first "
               "part's";
    return NULL;
}

static btf_result check_channels(material_file *f, int part, const btf_material *m,
                                 btf_error *err) {
    const exr_attr_chlist_t *cl = NULL;
    exr_storage_t storage;
    if (exr_get_storage(f->ctx, part, &storage) != EXR_ERR_SUCCESS ||
        storage != EXR_STORAGE_SCANLINE)
        return part_fail(f, part, BTF_ERROR_FORMAT, "not a flat scanline part", err);
    if (exr_get_channels(f->ctx, part, &cl) != EXR_ERR_SUCCESS || !cl)
        return part_fail(f, part, BTF_ERROR_FORMAT, "no channel list", err);
    char msg[200];
    const int dl = diffuse_lobe(m);
    const int want_channels = stored_channels(m->model, m->lobe_shape, dl, m->n_params);
    if (dl < 0)
        for (int i = 0; i < cl->num_channels; i++)
            if (cl->entries[i].name.str && !strncmp(cl->entries[i].name.str, "diffuse.", 8)) {
                snprintf(msg, sizeof msg,
                         "channel %s of a diffuse term, but the part has no btfkit.diffuse "
                         "attribute (version 4) that gives its exponent",
                         cl->entries[i].name.str);
                return part_fail(f, part, BTF_ERROR_FORMAT, msg, err);
            }
    if (cl->num_channels != want_channels) {
        snprintf(msg, sizeof msg, "%d channels, model %s (%s lobes%s) needs %d", cl->num_channels,
                 btf_model_name(m->model), btf_lobe_shape_name(m->lobe_shape),
                 dl >= 0 ? ", the last the diffuse term" : "", want_channels);
        return part_fail(f, part, BTF_ERROR_FORMAT, msg, err);
    }
    exr_pixel_type_t want = m->precision == BTF_PRECISION_HALF ? EXR_PIXEL_HALF : EXR_PIXEL_FLOAT;
    /* Each expected name exactly once: with the count equal this is a bijection. */
    for (int c = 0; c < 3; c++)
        for (int k = 0; k < m->n_params; k++) {
            char name[64];
            if (!stored_param(m->model, m->lobe_shape, dl, k, c))
                continue;
            channel_name(name, sizeof name, m->model, m->lobe_shape, dl, k, c);
            int found = -1;
            for (int i = 0; i < cl->num_channels; i++)
                if (cl->entries[i].name.str && !strcmp(cl->entries[i].name.str, name))
                    found = i;
            if (found < 0) {
                snprintf(msg, sizeof msg, "channel %s is missing", name);
                return part_fail(f, part, BTF_ERROR_FORMAT, msg, err);
            }
            const exr_attr_chlist_entry_t *e = &cl->entries[found];
            if (e->pixel_type != want || e->x_sampling != 1 || e->y_sampling != 1) {
                snprintf(msg, sizeof msg, "channel %s is not %s at full resolution", name,
                         precision_name(m->precision));
                return part_fail(f, part, BTF_ERROR_FORMAT, msg, err);
            }
        }
    return BTF_OK;
}

/* Every chunk of every part must lie inside the file: this is where a cut
 * tail shows, whichever views the caller asked for. A cut leaves every chunk
 * from some point on unreadable; a damaged table entry or chunk leader leaves
 * readable chunks after it, which is how the two are told apart. */
static btf_result check_chunks(material_file *f, btf_error *err) {
    int bad_part = -1, bad_y = 0, good_after = 0;
    char first[640] = "";
    for (int part = 0; part < f->n_parts; part++) {
        const int height = f->parts[part].height;
        int32_t lines = 0, chunks = 0;
        if (exr_get_scanlines_per_chunk(f->ctx, part, &lines) != EXR_ERR_SUCCESS || lines < 1 ||
            exr_get_chunk_count(f->ctx, part, &chunks) != EXR_ERR_SUCCESS ||
            chunks != (height + lines - 1) / lines)
            return part_fail(f, part, BTF_ERROR_FORMAT, "inconsistent chunk layout", err);
        for (int y = 0; y < height; y += lines) {
            exr_chunk_info_t ci;
            f->io.message[0] = '\0';
            exr_result_t rv = exr_read_scanline_chunk_info(f->ctx, part, y, &ci);
            bool ok = rv == EXR_ERR_SUCCESS && ci.data_offset <= (uint64_t)f->io.size &&
                      ci.packed_size <= (uint64_t)f->io.size - ci.data_offset;
            if (ok) {
                good_after += bad_part >= 0;
                continue;
            }
            if (bad_part >= 0)
                continue;
            bad_part = part;
            bad_y = y;
            if (rv != EXR_ERR_SUCCESS)
                snprintf(first, sizeof first, "%s", exr_message(&f->io, rv));
            else
                snprintf(first, sizeof first, "it ends at byte %llu",
                         (unsigned long long)(ci.data_offset + ci.packed_size));
        }
    }
    if (bad_part < 0)
        return BTF_OK;
    char msg[900];
    if (good_after == 0) {
        snprintf(msg, sizeof msg,
                 "the file is truncated (%lld bytes): the chunk of scanline %d and every one "
                 "after it lie past the end (%s)",
                 (long long)f->io.size, bad_y, first);
        return part_fail(f, bad_part, BTF_ERROR_FORMAT, msg, err);
    }
    snprintf(msg, sizeof msg,
             "the chunk of scanline %d is corrupt, its offset table entry or leader is damaged "
             "(%s)",
             bad_y, first);
    return part_fail(f, bad_part, BTF_ERROR_CHECKSUM, msg, err);
}

/* Opens path and starts reading its OpenEXR header; on failure f is closed. */
static btf_result open_exr(const char *path, material_file *f, btf_error *err) {
    f->io.fd = open(path, O_RDONLY);
    if (f->io.fd < 0) {
        int e = errno;
        return btf__fail(err, e == ENOENT ? BTF_ERROR_NOT_FOUND : BTF_ERROR_IO, "%s: %s", path,
                         strerror(e));
    }
    struct stat st;
    if (fstat(f->io.fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        close_file(f);
        return btf__fail(err, BTF_ERROR_IO, "%s: not a regular file", path);
    }
    f->io.size = (int64_t)st.st_size;
    unsigned char magic[4] = {0};
    ssize_t got = pread(f->io.fd, magic, 4, 0);
    static const unsigned char exr_magic[4] = {0x76, 0x2f, 0x31, 0x01};
    if (got != 4 || memcmp(magic, exr_magic, 4) != 0) {
        close_file(f);
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: not an OpenEXR file (%s)", path,
                         got == 4 ? "wrong magic number" : "shorter than the magic number");
    }

    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    init.error_handler_fn = on_exr_error;
    init.user_data = &f->io;
    init.read_fn = io_read;
    init.size_fn = io_size;
    /* A damaged file is refused, not patched up by guessing chunk positions. */
    init.flags = EXR_CONTEXT_FLAG_DISABLE_CHUNK_RECONSTRUCTION;
    exr_result_t rv = exr_start_read(&f->ctx, path, &init);
    if (rv != EXR_ERR_SUCCESS) {
        btf_result r = btf__fail(
            err, BTF_ERROR_FORMAT, "%s: unreadable OpenEXR header (%s, %lld bytes): %s", path,
            f->io.hit_eof ? "the file is truncated inside the header" : "corrupted header",
            (long long)f->io.size, exr_message(&f->io, rv));
        f->ctx = NULL;
        close_file(f);
        return r;
    }
    return BTF_OK;
}

/* The attributes of every part into f->parts. */
static btf_result read_parts(material_file *f, btf_error *err) {
    if (exr_get_count(f->ctx, &f->n_parts) != EXR_ERR_SUCCESS || f->n_parts < 1)
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: no parts", f->path);
    f->parts = btf__calloc(f->allocator, (size_t)f->n_parts, sizeof *f->parts);
    if (!f->parts)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", f->path);
    btf_result r = BTF_OK;
    for (int p = 0; p < f->n_parts && r == BTF_OK; p++)
        r = read_part_attrs(f, p, &f->parts[p], err);
    return r;
}

/* The first part's counts against the parts the file holds; sets f->n_maps. */
static btf_result check_part_counts(material_file *f, btf_error *err) {
    const char *path = f->path;
    const part_attrs *p0 = &f->parts[0];
    if (p0->n_parts != f->n_parts)
        return btf__fail(err, BTF_ERROR_MISMATCH,
                         "%s: the file has %d parts but its header says %d (a view part is "
                         "missing or extra)",
                         path, f->n_parts, (int)p0->n_parts);
    if (p0->is_index)
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: part 0 is an index map, not a view", path);
    if (p0->codebook_size > 0 &&
        (p0->codebook_size > 65536 || p0->index_views < 1 || p0->index_views > p0->n_views))
        return btf__fail(
            err, BTF_ERROR_FORMAT,
            "%s: codebook size %d or index views %d out of range (1 to 65536, 1 to %d)", path,
            (int)p0->codebook_size, (int)p0->index_views, (int)p0->n_views);
    f->n_maps = p0->codebook_size > 0 ? (p0->n_views + p0->index_views - 1) / p0->index_views : 0;
    int n_index_parts = 0;
    for (int p = 0; p < f->n_parts; p++)
        n_index_parts += f->parts[p].is_index;
    if (f->n_parts - n_index_parts > p0->n_views)
        return btf__fail(err, BTF_ERROR_MISMATCH, "%s: %d view parts for a material of %d views",
                         path, f->n_parts - n_index_parts, (int)p0->n_views);
    if (n_index_parts != f->n_maps)
        return btf__fail(err, BTF_ERROR_MISMATCH,
                         "%s: %d index map parts, the material's %d views at %d a map need %d",
                         path, n_index_parts, (int)p0->n_views, (int)p0->index_views, f->n_maps);
    return BTF_OK;
}

/* f->part_of_map and f->part_of_view, every entry -1. */
static btf_result alloc_part_tables(material_file *f, btf_error *err) {
    int n_views = f->parts[0].n_views;
    if (f->n_maps > 0) {
        f->part_of_map = btf__alloc(f->allocator, (size_t)f->n_maps * sizeof(int));
        if (!f->part_of_map)
            return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", f->path);
        for (int g = 0; g < f->n_maps; g++)
            f->part_of_map[g] = -1;
    }
    f->part_of_view = btf__alloc(f->allocator, (size_t)n_views * sizeof(int));
    if (!f->part_of_view)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", f->path);
    for (int v = 0; v < n_views; v++)
        f->part_of_view[v] = -1;
    return BTF_OK;
}

/* Checks index map part p against part 0 and enters it in f->part_of_map. */
static btf_result place_index_part(material_file *f, int p, btf_error *err) {
    const part_attrs *p0 = &f->parts[0], *q = &f->parts[p];
    char msg[200], want[32];
    const char *name = NULL;
    if (exr_get_name(f->ctx, p, &name) != EXR_ERR_SUCCESS)
        name = NULL;
    index_part_name(want, sizeof want, q->index_map);
    if (q->n_parts != p0->n_parts || q->codebook_size != p0->codebook_size ||
        q->index_bits != p0->index_bits || q->index_views != p0->index_views ||
        q->width != p0->mat_width || q->height != p0->mat_height)
        return part_fail(f, p, BTF_ERROR_MISMATCH,
                         "its part count, codebook size, index width, index views or size "
                         "differ from the first part's",
                         err);
    if (q->index_map < 0 || q->index_map >= f->n_maps) {
        snprintf(msg, sizeof msg, "index map %d outside the material's %d maps", (int)q->index_map,
                 f->n_maps);
        return part_fail(f, p, BTF_ERROR_MISMATCH, msg, err);
    }
    if (f->part_of_map[q->index_map] >= 0) {
        snprintf(msg, sizeof msg, "index map %d also stored in part %d", (int)q->index_map,
                 f->part_of_map[q->index_map]);
        return part_fail(f, p, BTF_ERROR_MISMATCH, msg, err);
    }
    if (!name || strcmp(name, want)) {
        snprintf(msg, sizeof msg, "a part holding index map %d must be named %s", (int)q->index_map,
                 want);
        return part_fail(f, p, BTF_ERROR_FORMAT, msg, err);
    }
    f->part_of_map[q->index_map] = p;
    return BTF_OK;
}

/* Checks view part p against part 0 and enters it in f->part_of_view. */
static btf_result place_view_part(material_file *f, int p, btf_error *err) {
    const part_attrs *p0 = &f->parts[0], *q = &f->parts[p];
    const char *why = p > 0 ? shared_mismatch(q, p0) : NULL;
    char msg[200], want[32];
    const char *name = NULL;
    if (exr_get_name(f->ctx, p, &name) != EXR_ERR_SUCCESS)
        name = NULL;
    part_name(want, sizeof want, q->view);
    if (why)
        return part_fail(f, p, BTF_ERROR_MISMATCH, why, err);
    if (q->view < 0 || q->view >= p0->n_views) {
        snprintf(msg, sizeof msg, "view index %d outside the material's %d views", (int)q->view,
                 (int)p0->n_views);
        return part_fail(f, p, BTF_ERROR_MISMATCH, msg, err);
    }
    if (f->part_of_view[q->view] >= 0) {
        snprintf(msg, sizeof msg, "view %d also stored in part %d", (int)q->view,
                 f->part_of_view[q->view]);
        return part_fail(f, p, BTF_ERROR_MISMATCH, msg, err);
    }
    if (!name || strcmp(name, want)) {
        snprintf(msg, sizeof msg, "a part holding view %d must be named %s", (int)q->view, want);
        return part_fail(f, p, BTF_ERROR_FORMAT, msg, err);
    }
    f->part_of_view[q->view] = p;
    return BTF_OK;
}

static btf_result open_file(const char *path, const btf_allocator *a, material_file *f,
                            btf_error *err) {
    memset(f, 0, sizeof *f);
    f->path = path;
    f->allocator = a;
    btf_result r = open_exr(path, f, err);
    if (r != BTF_OK)
        return r;
    r = read_parts(f, err);
    if (r == BTF_OK)
        r = check_part_counts(f, err);
    if (r == BTF_OK)
        r = alloc_part_tables(f, err);
    for (int p = 0; p < f->n_parts && r == BTF_OK; p++)
        r = f->parts[p].is_index ? place_index_part(f, p, err) : place_view_part(f, p, err);
    if (r != BTF_OK)
        close_file(f);
    return r;
}

/* The shape of the material the first part's header describes, parsed and
 * validated (no tables). */
static btf_result shape_from_header(material_file *f, btf_material *shape, btf_error *err) {
    const part_attrs *p0 = &f->parts[0];
    if (!btf_model_parse(p0->model, &shape->model))
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: unknown model \"%s\"", f->path, p0->model);
    btf_sampling_kind sk;
    if (!strcmp(p0->sampling, "custom"))
        sk = BTF_SAMPLING_CUSTOM;
    else if (!btf_sampling_kind_parse(p0->sampling, &sk) ||
             strcmp(btf_sampling_kind_name(sk), p0->sampling))
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: unknown sampling \"%s\"", f->path,
                         p0->sampling);
    if (!btf_mapping_parse(p0->mapping, &shape->mapping))
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: unknown mapping \"%s\"", f->path, p0->mapping);
    if (!btf_lobe_shape_parse(p0->lobe_shape, &shape->lobe_shape))
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: unknown lobe shape \"%s\"", f->path,
                         p0->lobe_shape);
    if (!strcmp(p0->precision, "half"))
        shape->precision = BTF_PRECISION_HALF;
    else if (!strcmp(p0->precision, "float"))
        shape->precision = BTF_PRECISION_FLOAT;
    else
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: unknown precision \"%s\"", f->path,
                         p0->precision);
    if (strlen(p0->settings) >= sizeof shape->settings)
        return btf__fail(err, BTF_ERROR_FORMAT, "%s: fit settings longer than %zu bytes", f->path,
                         sizeof shape->settings - 1);
    shape->sampling = sk;
    shape->lobes = p0->lobes;
    shape->n_params = p0->n_params;
    const bool compressed = p0->codebook_size > 0;
    shape->width = compressed ? p0->mat_width : p0->width;
    shape->height = compressed ? p0->mat_height : p0->height;
    shape->codebook_size = p0->codebook_size;
    shape->index_bits = p0->index_bits;
    shape->index_views = p0->index_views;
    if (compressed && (p0->width != p0->codebook_size || p0->height != 1))
        return btf__fail(err, BTF_ERROR_FORMAT,
                         "%s: the codebook parts are %d x %d, a codebook of %d entries is %d x 1",
                         f->path, (int)p0->width, (int)p0->height, (int)p0->codebook_size,
                         (int)p0->codebook_size);
    shape->n_views = p0->n_views;
    shape->n_lights = p0->n_lights;
    shape->poly_degree = p0->poly_degree;
    shape->diffuse = (double)p0->diffuse;
    btf_error shape_err = {0};
    if (btf_material_validate(shape, BTF_MATERIAL_SHAPE, f->path, &shape_err) != BTF_OK)
        return btf__fail(err, BTF_ERROR_FORMAT, "%s", shape_err.message);
    return BTF_OK;
}

/* `out` created in the shape, with the header's view and light directions. */
static btf_result create_from_shape(material_file *f, const btf_material *shape, btf_material *out,
                                    btf_error *err) {
    const part_attrs *p0 = &f->parts[0];
    const btf_sampling_kind sk = shape->sampling;
    const btf_allocator *a = f->allocator;
    btf_direction *vd = btf__calloc(a, (size_t)shape->n_views, sizeof *vd);
    btf_direction *ld = btf__calloc(a, (size_t)shape->n_lights, sizeof *ld);
    if (!vd || !ld) {
        btf__free(a, vd);
        btf__free(a, ld);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", f->path);
    }
    for (int i = 0; i < shape->n_views; i++) {
        const float *t = p0->view_dirs + (size_t)i * DIR_FLOATS;
        vd[i] = (btf_direction){t[0], t[1], t[2], t[3], t[4]};
    }
    for (int i = 0; i < shape->n_lights; i++) {
        const float *t = p0->light_dirs + (size_t)i * DIR_FLOATS;
        ld[i] = (btf_direction){t[0], t[1], t[2], t[3], t[4]};
    }
    btf_sampling views = {.kind = sk, .count = shape->n_views, .dirs = vd};
    btf_sampling lights = {.kind = sk, .count = shape->n_lights, .dirs = ld};
    btf_material_create_info ci = {
        .model = shape->model,
        .lobes = shape->lobes,
        .width = shape->width,
        .height = shape->height,
        .poly_degree = shape->poly_degree,
        .mapping = shape->mapping,
        .lobe_shape = shape->lobe_shape,
        .diffuse = shape->diffuse,
        .precision = shape->precision,
        .views = &views,
        .lights = &lights,
        .allocator = a,
    };
    btf_result r = btf_material_create(&ci, out, err);
    btf__free(a, vd);
    btf__free(a, ld);
    return r;
}

/* Builds the in-memory material from the first part's tables. */
static btf_result material_from_file(material_file *f, btf_material *out, btf_error *err) {
    const part_attrs *p0 = &f->parts[0];
    btf_material shape = {0};
    btf_result r = shape_from_header(f, &shape, err);
    if (r == BTF_OK)
        r = create_from_shape(f, &shape, out, err);
    if (r != BTF_OK)
        return r;
    const btf_allocator *a = f->allocator;
    const bool compressed = p0->codebook_size > 0;
    out->sampling = shape.sampling;
    out->format_version = p0->version;
    if (compressed) {
        out->codebook_size = shape.codebook_size;
        out->index_bits = shape.index_bits;
        out->index_views = shape.index_views;
        out->codebook = btf__calloc(a, (size_t)out->n_views, sizeof(float *));
        out->indices = btf__calloc(a, (size_t)f->n_maps, sizeof(uint16_t *));
        if (!out->codebook || !out->indices) {
            btf_material_free(out);
            return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", f->path);
        }
    }
    snprintf(out->settings, sizeof out->settings, "%s", p0->settings);
    snprintf(out->dataset, sizeof out->dataset, "%s", p0->dataset ? p0->dataset : "");

    /* The remap tables of every present view come with the headers. */
    if (shape.poly_degree > 0) {
        size_t per_poly = (size_t)shape.n_lights * 3 * (size_t)(shape.poly_degree + 1);
        size_t per_range = (size_t)shape.n_lights * 3 * 2;
        for (int p = 0; p < f->n_parts; p++) {
            const part_attrs *q = &f->parts[p];
            if (q->is_index)
                continue;
            memcpy(out->poly + (size_t)q->view * per_poly, q->poly, per_poly * sizeof(float));
            memcpy(out->poly_range + (size_t)q->view * per_range, q->poly_range,
                   per_range * sizeof(float));
        }
    }
    return BTF_OK;
}

/* Aims the decoder's channels at the rows of the chunk from start_y on;
 * first: the chunk is the part's first. false stops the decoding. */
typedef bool chunk_aim_fn(void *user, exr_decode_pipeline_t *dec, bool first, int start_y);

/* Decodes rows 0 to height - 1 of `part`, chunk by chunk, where `aim` puts
 * them. The result of the last libOpenEXR call (EXR_ERR_SUCCESS when `aim`
 * stopped it). */
static exr_result_t decode_part(material_file *f, int part, int height, chunk_aim_fn *aim,
                                void *user) {
    int32_t lines = 1;
    exr_result_t rv = exr_get_scanlines_per_chunk(f->ctx, part, &lines);
    exr_decode_pipeline_t dec = EXR_DECODE_PIPELINE_INITIALIZER;
    bool have_dec = false;
    f->io.message[0] = '\0';
    for (int y = 0; y < height && rv == EXR_ERR_SUCCESS; y += lines) {
        exr_chunk_info_t ci;
        rv = exr_read_scanline_chunk_info(f->ctx, part, y, &ci);
        if (rv != EXR_ERR_SUCCESS)
            break;
        rv = have_dec ? exr_decoding_update(f->ctx, part, &ci, &dec)
                      : exr_decoding_initialize(f->ctx, part, &ci, &dec);
        if (rv != EXR_ERR_SUCCESS)
            break;
        const bool first = !have_dec;
        have_dec = true;
        if (!aim(user, &dec, first, ci.start_y))
            break;
        rv = exr_decoding_choose_default_routines(f->ctx, part, &dec);
        if (rv == EXR_ERR_SUCCESS)
            rv = exr_decoding_run(f->ctx, part, &dec);
    }
    if (have_dec)
        exr_decoding_destroy(f->ctx, &dec);
    return rv;
}

/* "`what` cannot be decoded": out of memory, or (any other failure) a
 * corrupted file. */
static btf_result decode_fail(material_file *f, int part, exr_result_t rv, const char *what,
                              btf_error *err) {
    char msg[800];
    snprintf(msg, sizeof msg, "%s cannot be decoded, the file is corrupted (%s)", what,
             exr_message(&f->io, rv));
    return part_fail(f, part,
                     rv == EXR_ERR_OUT_OF_MEMORY ? BTF_ERROR_OUT_OF_MEMORY : BTF_ERROR_CHECKSUM,
                     msg, err);
}

/* read_view's chunk_aim_fn: the channels into the view's parameters (or
 * their halves) at base; stops on a channel it does not know. */
typedef struct view_target {
    const btf_material *m;
    int *map;
    unsigned char *base;
    int bytes;
    uint16_t type;
    bool unknown_channel;
} view_target;

static bool aim_view_channels(void *user, exr_decode_pipeline_t *dec, bool first, int start_y) {
    view_target *t = user;
    const btf_material *m = t->m;
    if (first) {
        map_channels(dec->channels, dec->channel_count, m->model, m->lobe_shape, diffuse_lobe(m),
                     m->n_params, t->map);
        for (int i = 0; i < dec->channel_count; i++)
            t->unknown_channel |= t->map[i] < 0;
    }
    if (t->unknown_channel)
        return false;
    point_channels(dec->channels, dec->channel_count, t->map, t->base, start_y, m->width,
                   m->n_params, t->bytes, t->type);
    return true;
}

/* read_index_map's chunk_aim_fn: the one channel as uint32 into raw. */
typedef struct index_target {
    uint32_t *raw;
    size_t width;
} index_target;

static bool aim_index_channel(void *user, exr_decode_pipeline_t *dec, bool first, int start_y) {
    (void)first;
    const index_target *t = user;
    dec->channels[0].user_pixel_stride = 4;
    dec->channels[0].user_line_stride = (int32_t)(4 * t->width);
    dec->channels[0].user_bytes_per_element = 4;
    dec->channels[0].user_data_type = EXR_PIXEL_UINT;
    dec->channels[0].decode_to_ptr = (uint8_t *)(t->raw + (size_t)start_y * t->width);
    return true;
}

static btf_result read_view(material_file *f, btf_material *m, int view, void *scratch, int *map,
                            btf_error *err) {
    int part = f->part_of_view[view];
    btf_result r = btf_material_alloc_view(m, view, err);
    if (r != BTF_OK)
        return r;
    size_t n = view_values(m);
    bool half = m->precision == BTF_PRECISION_HALF;
    int bytes = half ? 2 : 4;
    uint16_t type = half ? EXR_PIXEL_HALF : EXR_PIXEL_FLOAT;
    unsigned char *base = half ? scratch : (unsigned char *)m->params[view];
    view_target vt = {.m = m, .map = map, .base = base, .bytes = bytes, .type = type};
    exr_result_t rv = decode_part(f, part, m->height, aim_view_channels, &vt);
    if (vt.unknown_channel) /* check_channels has vetted the list; this guards the decoder */
        return part_fail(f, part, BTF_ERROR_FORMAT, "unexpected channel name", err);
    char msg[800];
    if (rv != EXR_ERR_SUCCESS) {
        /* zlib's own Adler-32 usually sees a flipped byte before our CRC does. */
        char what[64];
        snprintf(what, sizeof what, "parameter data of view %d", view);
        return decode_fail(f, part, rv, what, err);
    }
    const int dl = diffuse_lobe(m);
    /* the diffuse term's direction (0, 0, 1) and exponent, in the stored precision */
    float dfix[4] = {0.0f, 0.0f, 1.0f, (float)m->diffuse};
    uint16_t hfix[4];
    btf_floats_to_halves(dfix, hfix, 4);
    const unsigned char *fix = half ? (const unsigned char *)hfix : (const unsigned char *)dfix;
    if (m->lobe_shape == BTF_LOBE_SHAPE_SHARED) {
        /* the shared direction and exponent into channels 1 and 2 */
        const size_t np = (size_t)m->n_params, texels = (size_t)m->width * (size_t)m->height;
        for (size_t t = 0; t < texels; t++)
            for (size_t k = 0; k < np; k++) {
                if (k % 5 == 0)
                    continue;
                if (dl >= 0 && k / 5 == (size_t)dl) {
                    for (size_t c = 0; c < 3; c++)
                        memcpy(base + ((t * 3 + c) * np + k) * (size_t)bytes,
                               fix + (k % 5 - 1) * (size_t)bytes, (size_t)bytes);
                    continue;
                }
                const unsigned char *src = base + (t * 3 * np + k) * (size_t)bytes;
                for (size_t c = 1; c < 3; c++)
                    memcpy(base + ((t * 3 + c) * np + k) * (size_t)bytes, src, (size_t)bytes);
            }
    }
    uint32_t computed = (uint32_t)crc32(0L, Z_NULL, 0);
    /* In blocks: zlib's crc32 takes a length that may be narrower than size_t. */
    for (size_t i0 = 0; i0 < n; i0 += SCAN_BLOCK) {
        const size_t len = n - i0 < SCAN_BLOCK ? n - i0 : SCAN_BLOCK;
        computed = half ? crc_le16(computed, (const uint16_t *)scratch + i0, len)
                        : crc_le32(computed, m->params[view] + i0, len);
    }
    if (computed != f->parts[part].params_crc) {
        snprintf(msg, sizeof msg,
                 "parameter data checksum mismatch for view %d (stored 0x%08x, computed 0x%08x): "
                 "the file is corrupted",
                 view, (unsigned)f->parts[part].params_crc, (unsigned)computed);
        return part_fail(f, part, BTF_ERROR_CHECKSUM, msg, err);
    }
    float *p = m->params[view];
    if (half)
        btf_halves_to_floats(scratch, p, n);
    if (half && dl >= 0) {
        /* the exponent exactly as btfkit.diffuse holds it, not its half */
        const size_t np = (size_t)m->n_params, texels = (size_t)m->width * (size_t)m->height;
        for (size_t i = 0; i < texels * 3; i++)
            memcpy(p + i * np + (size_t)dl * 5 + 1, dfix, sizeof dfix);
    }
    for (size_t i = 0; i < n; i++)
        if (!isfinite(p[i])) {
            char where[128];
            describe_value(where, sizeof where, m, i);
            snprintf(msg, sizeof msg, "view %d, %s is not finite", view, where);
            return part_fail(f, part, BTF_ERROR_BAD_VALUE, msg, err);
        }
    return BTF_OK;
}

static btf_result check_index_channels(material_file *f, int part, btf_error *err) {
    const exr_attr_chlist_t *cl = NULL;
    exr_storage_t storage;
    if (exr_get_storage(f->ctx, part, &storage) != EXR_ERR_SUCCESS ||
        storage != EXR_STORAGE_SCANLINE)
        return part_fail(f, part, BTF_ERROR_FORMAT, "not a flat scanline part", err);
    if (exr_get_channels(f->ctx, part, &cl) != EXR_ERR_SUCCESS || !cl || cl->num_channels != 1 ||
        !cl->entries[0].name.str || strcmp(cl->entries[0].name.str, "index") ||
        cl->entries[0].pixel_type != EXR_PIXEL_UINT || cl->entries[0].x_sampling != 1 ||
        cl->entries[0].y_sampling != 1)
        return part_fail(f, part, BTF_ERROR_FORMAT,
                         "an index part has one channel, \"index\", of type uint at full "
                         "resolution",
                         err);
    return BTF_OK;
}

/* Index map g into m->indices[g]: decoded as uint32, checked against its
 * checksum and against the codebook size. */
static btf_result read_index_map(material_file *f, btf_material *m, int g, btf_error *err) {
    const int part = f->part_of_map[g];
    const size_t W = (size_t)m->width, texels = W * (size_t)m->height;
    const btf_allocator *a = &m->allocator;
    uint32_t *raw = btf__alloc(a, texels * sizeof(uint32_t));
    m->indices[g] = btf__alloc(a, texels * sizeof(uint16_t));
    if (!raw || !m->indices[g]) {
        btf__free(a, raw);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", f->path);
    }
    index_target it = {.raw = raw, .width = W};
    exr_result_t rv = decode_part(f, part, m->height, aim_index_channel, &it);
    char msg[800];
    if (rv != EXR_ERR_SUCCESS) {
        btf__free(a, raw);
        char what[64];
        snprintf(what, sizeof what, "index map %d", g);
        return decode_fail(f, part, rv, what, err);
    }
    size_t bad = SIZE_MAX;
    for (size_t t = 0; t < texels; t++) {
        if (raw[t] >= (uint32_t)m->codebook_size && bad == SIZE_MAX)
            bad = t;
        m->indices[g][t] = (uint16_t)raw[t];
    }
    uint32_t bad_value = bad != SIZE_MAX ? raw[bad] : 0;
    btf__free(a, raw);
    uint32_t computed = (uint32_t)crc32(0L, Z_NULL, 0);
    for (size_t i0 = 0; i0 < texels; i0 += SCAN_BLOCK)
        computed = crc_le16(computed, m->indices[g] + i0,
                            texels - i0 < SCAN_BLOCK ? texels - i0 : SCAN_BLOCK);
    if (bad != SIZE_MAX) {
        snprintf(msg, sizeof msg,
                 "index map %d, texel (%zu, %zu) holds entry %u of a codebook of %d entries", g,
                 bad % W, bad / W, (unsigned)bad_value, m->codebook_size);
        return part_fail(f, part, BTF_ERROR_BAD_VALUE, msg, err);
    }
    if (computed != f->parts[part].index_crc) {
        snprintf(msg, sizeof msg,
                 "index map %d checksum mismatch (stored 0x%08x, computed 0x%08x): the file is "
                 "corrupted",
                 g, (unsigned)f->parts[part].index_crc, (unsigned)computed);
        return part_fail(f, part, BTF_ERROR_CHECKSUM, msg, err);
    }
    return BTF_OK;
}

btf_result btf_material_read(const btf_material_read_info *info, btf_material *out,
                             btf_error *err) {
    if (!out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_material_read: out is NULL");
    memset(out, 0, sizeof *out);
    if (!info || !info->path)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "btf_material_read: no path");
    if (info->n_views < 0 || (!info->views && info->n_views != 0))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "%s: %d views requested without a list of them", info->path,
                         info->n_views);
    material_file f;
    btf_result r = open_file(info->path, info->allocator, &f, err);
    if (r != BTF_OK)
        return r;
    int n_views = f.parts[0].n_views;
    for (int i = 0; i < info->n_views && r == BTF_OK; i++) {
        int v = info->views[i];
        if (v < 0 || v >= n_views)
            r = btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                          "%s: view %d requested, the material has views 0 to %d", info->path, v,
                          n_views - 1);
        else if (f.part_of_view[v] < 0)
            r = btf__fail(err, BTF_ERROR_NOT_FOUND,
                          "%s: view %d requested but not present (the file is a shard of %d of "
                          "%d views)",
                          info->path, v, f.n_parts, n_views);
    }
    if (r == BTF_OK)
        r = material_from_file(&f, out, err);
    if (r == BTF_OK)
        r = check_chunks(&f, err);
    /* a compressed material's codebooks read as a material of K x 1 texels */
    btf_material proxy;
    btf_material *pm = out;
    if (r == BTF_OK && btf_material_is_compressed(out)) {
        proxy = *out;
        proxy.width = out->codebook_size;
        proxy.height = 1;
        proxy.params = out->codebook;
        proxy.codebook_size = 0;
        proxy.codebook = NULL;
        proxy.indices = NULL;
        pm = &proxy;
    }
    for (int p = 0; p < f.n_parts && r == BTF_OK; p++)
        r = f.parts[p].is_index ? check_index_channels(&f, p, err) : check_channels(&f, p, pm, err);
    void *scratch = NULL;
    int *map = NULL;
    if (r == BTF_OK) {
        scratch = out->precision == BTF_PRECISION_HALF
                      ? btf__alloc(info->allocator, view_values(pm) * 2)
                      : NULL;
        map = btf__alloc(info->allocator, (size_t)out->n_params * 3 * sizeof(int));
        if (!map || (out->precision == BTF_PRECISION_HALF && !scratch))
            r = btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", info->path);
    }
    if (r == BTF_OK) {
        if (info->views) {
            for (int i = 0; i < info->n_views && r == BTF_OK; i++)
                if (!pm->params[info->views[i]])
                    r = read_view(&f, pm, info->views[i], scratch, map, err);
        } else {
            for (int v = 0; v < out->n_views && r == BTF_OK; v++)
                if (f.part_of_view[v] >= 0)
                    r = read_view(&f, pm, v, scratch, map, err);
        }
    }
    /* the index maps come with any view (tables only: none) */
    bool want_views = !info->views || info->n_views > 0;
    for (int g = 0; r == BTF_OK && want_views && g < f.n_maps; g++)
        r = read_index_map(&f, out, g, err);
    btf__free(info->allocator, scratch);
    btf__free(info->allocator, map);
    close_file(&f);
    if (r != BTF_OK)
        btf_material_free(out);
    return r;
}

btf_result btf_material_file_views(const char *path, const btf_allocator *allocator, int **views,
                                   int *count, btf_error *err) {
    if (!path || !views || !count)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_material_file_views: path, views and count are required");
    *views = NULL;
    *count = 0;
    material_file f;
    btf_result r = open_file(path, allocator, &f, err);
    if (r != BTF_OK)
        return r;
    int *list = btf__alloc(allocator, (size_t)f.n_parts * sizeof(int));
    if (!list) {
        close_file(&f);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "%s: out of memory", path);
    }
    int n = 0;
    for (int v = 0; v < f.parts[0].n_views; v++)
        if (f.part_of_view[v] >= 0)
            list[n++] = v;
    close_file(&f);
    *views = list;
    *count = n;
    return BTF_OK;
}
