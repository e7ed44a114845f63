/* The compressed material's file parts (format version 3: codebook parts
 * and index map parts) through the writer and the reader as a pair, like
 * fuzz_material_rt: the input gives the sizes, model, precision, codebook
 * size, index width, index views, which views are present, every index
 * (some beyond the codebook) and the raw bits of every codebook value, and
 * one of the writer's test overrides. A write either is refused with a
 * message (a non-finite value, an index beyond the codebook, an index width
 * too narrow for K) or reads back exactly; an override must be refused. */
#include "fuzz_material_input.h"

static float next_float(input *in) {
    uint32_t u = next_u32(in);
    /* mostly tame values, so that most writes succeed and read back; one in
     * 32 keeps its raw bits (NaN, Inf, beyond half) */
    if ((u >> 27) == 0)
        return float_of_bits(u);
    return (float)(u % 20000u) * 1e-3f;
}

static void compare(const btf_material *w, const btf_material *r) {
    if (r->codebook_size != w->codebook_size || r->index_bits != w->index_bits ||
        r->index_views != w->index_views || r->width != w->width || r->height != w->height ||
        r->n_views != w->n_views || r->model != w->model || r->n_params != w->n_params)
        btf_fuzz_fail("material_z", "header read back differently");
    if (r->format_version != BTF_MATERIAL_FORMAT_VERSION)
        btf_fuzz_fail("material_z", "format version read back differently");
    size_t texels = (size_t)w->width * w->height;
    for (int g = 0; g < btf_material_index_map_count(w); g++)
        if (memcmp(w->indices[g], r->indices[g], texels * sizeof(uint16_t)))
            btf_fuzz_fail("material_z", "an index read back differently");
    size_t n = (size_t)w->codebook_size * 3 * (size_t)w->n_params;
    for (int v = 0; v < w->n_views; v++) {
        if (!w->codebook[v] != !r->codebook[v])
            btf_fuzz_fail("material_z", "a view's presence changed");
        if (!w->codebook[v])
            continue;
        if (!btf_material_view_loaded(r, v))
            btf_fuzz_fail("material_z", "a view read back is not loaded");
        for (size_t i = 0; i < n; i++) {
            float x = w->codebook[v][i];
            if (w->precision == BTF_PRECISION_HALF)
                x = btf_half_to_float(btf_float_to_half(x));
            if (r->codebook[v][i] != x)
                btf_fuzz_fail("material_z", "a codebook value read back differently");
        }
        for (size_t t = 0; t < texels; t++)
            for (int c = 0; c < 3; c++)
                if (!isfinite(btf_material_texel_params(r, v, t, c)[0]))
                    btf_fuzz_fail("material_z", "a texel's parameters are not finite");
    }
}

/* What the first five bytes of the input choose. */
typedef struct z_case {
    btf_model_kind model;
    int lobes, width, height, n_views, n_lights, K, iv, bits;
    btf_precision precision;
    btf_lobe_shape shape;
    unsigned present; /* bit v: view v has a codebook */
    bool bad_index;   /* the last index is K */
    btf__material_write_override ov;
    bool refused_expected; /* the override must make the read refuse */
} z_case;

static void decode_case(input *in, z_case *c) {
    uint8_t b0 = next_byte(in), b1 = next_byte(in), b2 = next_byte(in), b3 = next_byte(in),
            b4 = next_byte(in);
    c->model = (btf_model_kind)(b0 % 4);
    c->lobes = 1 + (b0 >> 2) % 2;
    c->precision = b0 & 0x80 ? BTF_PRECISION_FLOAT : BTF_PRECISION_HALF;
    c->shape = (b0 & 0x40) && c->model <= BTF_MODEL_LAFORTUNE_POLY ? BTF_LOBE_SHAPE_SHARED
                                                                   : BTF_LOBE_SHAPE_PER_CHANNEL;
    c->width = 1 + b1 % 5, c->height = 1 + (b1 >> 3) % 5;
    c->n_views = 1 + (b1 >> 6) % 4, c->n_lights = 2;
    c->K = b4 & 1 ? 1 + b2 % 8 : 250 + b2 % 12; /* both sides of 8-bit indices */
    c->iv = 1 + (b2 >> 4) % c->n_views;
    c->bits = c->K <= 256 ? 8 : 16;
    if ((b4 & 6) == 6)
        c->bits = 24 - c->bits; /* 16 for a small K (allowed), 8 for a large one (refused) */
    c->present = (b4 >> 3) & ((1u << c->n_views) - 1);
    c->bad_index = (b4 & 0x80) != 0;
    c->ov = override_of(b3, BTF_MATERIAL_FORMAT_VERSION + 1, &c->refused_expected);
}

/* The uncompressed material the case describes, no codebook yet. */
static void create_material(const z_case *c, btf_material *m) {
    btf_direction vd[4], ld[2];
    for (int i = 0; i < c->n_views; i++)
        vd[i] = btf_direction_from_angles((float)(15 * i), (float)(40 * i));
    for (int i = 0; i < c->n_lights; i++)
        ld[i] = btf_direction_from_angles((float)(10 + 30 * i), (float)(90 * i));
    btf_sampling vs = {.kind = BTF_SAMPLING_CUSTOM, .count = c->n_views, .dirs = vd};
    btf_sampling ls = {.kind = BTF_SAMPLING_CUSTOM, .count = c->n_lights, .dirs = ld};
    btf_material_create_info ci = {.model = c->model,
                                   .lobes = c->model <= BTF_MODEL_LAFORTUNE_POLY ? c->lobes : 0,
                                   .width = c->width,
                                   .height = c->height,
                                   .poly_degree = c->model == BTF_MODEL_LAFORTUNE_POLY ? 1 : 0,
                                   .lobe_shape = c->shape,
                                   .precision = c->precision,
                                   .views = &vs,
                                   .lights = &ls};
    btf_error err;
    if (btf_material_create(&ci, m, &err) != BTF_OK)
        btf_fuzz_fail("material_z", "create refused a valid description");
}

/* m's index maps and the codebooks of the present views, from the input. */
static void fill_compressed(input *in, const z_case *c, btf_material *m) {
    int K = c->K;
    m->codebook_size = K;
    m->index_bits = c->bits;
    m->index_views = c->iv;
    int maps = btf_material_index_map_count(m);
    size_t texels = (size_t)c->width * c->height, n = (size_t)K * 3 * (size_t)m->n_params;
    m->codebook = btf__calloc(&m->allocator, (size_t)c->n_views, sizeof(float *));
    m->indices = btf__calloc(&m->allocator, (size_t)maps, sizeof(uint16_t *));
    if (!m->codebook || !m->indices)
        btf_fuzz_fail("material_z", "out of memory");
    for (int g = 0; g < maps; g++) {
        m->indices[g] = btf__calloc(&m->allocator, texels, sizeof(uint16_t));
        if (!m->indices[g])
            btf_fuzz_fail("material_z", "out of memory");
        for (size_t t = 0; t < texels; t++)
            m->indices[g][t] = (uint16_t)((next_byte(in) | next_byte(in) << 8) % K);
    }
    if (c->bad_index)
        m->indices[maps - 1][texels - 1] = (uint16_t)K;
    for (int v = 0; v < c->n_views; v++) {
        if (!(c->present >> v & 1))
            continue;
        m->codebook[v] = btf__calloc(&m->allocator, n, sizeof(float));
        if (!m->codebook[v])
            btf_fuzz_fail("material_z", "out of memory");
        for (size_t e = 0; e < (size_t)K; e++)
            for (int ch = 0; ch < 3; ch++)
                for (int k = 0; k < m->n_params; k++) {
                    float *p = m->codebook[v] + (e * 3 + (size_t)ch) * m->n_params;
                    /* a shared shape repeats channel R's direction and exponent */
                    p[k] = c->shape == BTF_LOBE_SHAPE_SHARED && ch > 0 && k % 5 != 0
                               ? m->codebook[v][e * 3 * m->n_params + (size_t)k]
                               : next_float(in);
                }
    }
    if (m->poly_degree > 0) {
        size_t np = (size_t)c->n_views * c->n_lights * 3 * 2;
        for (size_t i = 0; i < np; i++) {
            m->poly[i] = (float)(i % 3) * 0.5f;
            m->poly_range[i] = (float)(i % 2);
        }
    }
}

/* Writes m to path with the case's override; a refused write must be one it expects. */
static void write_and_read_back(const z_case *c, btf_material *m, const char *path) {
    btf_error err;
    err.message[0] = '\0';
    btf_result wr = btf__material_write_ex(path, m, &c->ov, &err);
    bool refusable = c->bad_index || (c->bits == 8 && c->K > 256);
    if (wr != BTF_OK) {
        if (!err.message[0])
            btf_fuzz_fail("material_z", "write error without a message");
        if (wr != BTF_ERROR_BAD_VALUE && wr != BTF_ERROR_INVALID_ARGUMENT) {
            fprintf(stderr, "material_z: %s\n", err.message);
            btf_fuzz_fail("material_z", "unexpected write error");
        }
        return;
    }
    if (refusable)
        btf_fuzz_fail("material_z", "an index beyond the codebook or too narrow was written");
    btf_material back;
    btf_material_read_info ri = {.path = path};
    err.message[0] = '\0';
    btf_result rr = btf_material_read(&ri, &back, &err);
    if (c->refused_expected) {
        if (rr == BTF_OK)
            btf_fuzz_fail("material_z", "a wrong version, part count or checksum was accepted");
        if (!err.message[0])
            btf_fuzz_fail("material_z", "refusal without a message");
    } else {
        if (rr != BTF_OK) {
            fprintf(stderr, "material_z: %s\n", err.message);
            btf_fuzz_fail("material_z", "a clean write did not read back");
        }
        compare(m, &back);
        btf_material_free(&back);
    }
}

int btf_fuzz_material_z(const uint8_t *data, size_t size) {
    if (size < 8)
        return 0;
    input in = {.p = data, .n = size};
    z_case c;
    decode_case(&in, &c);
    btf_material m;
    create_material(&c, &m);
    fill_compressed(&in, &c, &m);
    char path[512];
    if (!btf_fuzz_write_temp("material_z", ".exr", NULL, 0, path, sizeof path)) {
        btf_material_free(&m);
        return 0;
    }
    write_and_read_back(&c, &m, path);
    btf_material_free(&m);
    remove(path);
    return 0;
}
