/* btf_material_compress and btf_material_index_mip on hand-built laf-poly
 * materials: a mixture of a few distinct texel kinds, which a codebook of as
 * many entries must reproduce; the same bytes for any thread count; K = 1,
 * K >= texels (lossless), a constant material, shared index maps, the error
 * budget, the refusals, the mip levels of index maps and their own entries
 * (btf_material_mip_entries); the compressor's
 * fast colour score (btf__colour_score_add_cut) against btf_colour_score_add. */
#include "btf/btf_compress.h"
#include "btf/btf_reference.h"
#include "btf/btf_util.h"
#include "reference/colour_internal.h"
#include "test_util.h"
#include "test_alloc_count.h"

#include <math.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#define W     16
#define H     12
#define VIEWS 6
#define KINDS 5

typedef struct fixture {
    btf_sampling views, lights;
    btf_material m;
} fixture;

/* texel kind of t: blocks of 4 x 4, so that level-2 mips are uniform */
static int kind_of(size_t t) {
    int x = (int)(t % W), y = (int)(t / W);
    return ((x / 4) + 2 * (y / 4)) % KINDS;
}

/* diffuse > 0: 2 lobes of the shared shape, the second the diffuse term
 * (0, 0, 1, diffuse) with an albedo that varies a little within a kind */
static void build_ex(fixture *f, bool constant, btf_lobe_shape shape, double diffuse,
                     btf_precision precision) {
    btf_error err = {0};
    float va[VIEWS * 2];
    for (int v = 0; v < VIEWS; v++) {
        va[2 * v] = (float)(15 * v);
        va[2 * v + 1] = (float)(60 * v);
    }
    assert_int_equal(btf_sampling_from_angles(va, VIEWS, NULL, &f->views, &err), BTF_OK);
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &f->lights, &err), BTF_OK);
    btf_material_create_info info = {.model = BTF_MODEL_LAFORTUNE_POLY,
                                     .lobes = diffuse > 0.0 ? 2 : 1,
                                     .width = W,
                                     .height = H,
                                     .poly_degree = 2,
                                     .lobe_shape = shape,
                                     .diffuse = diffuse,
                                     .precision = precision,
                                     .views = &f->views,
                                     .lights = &f->lights};
    if (btf_material_create(&info, &f->m, &err) != BTF_OK)
        fail_msg("material: %s", err.message);
    btf_material *m = &f->m;
    for (int v = 0; v < VIEWS; v++) {
        assert_int_equal(btf_material_alloc_view(m, v, &err), BTF_OK);
        for (size_t t = 0; t < (size_t)W * H; t++) {
            int k = constant ? 0 : kind_of(t);
            double dx = 0.3 * (k - 2) + 0.02 * v, dy = 0.1 * k, dz = 1.0;
            double len = sqrt(dx * dx + dy * dy + dz * dz);
            for (int c = 0; c < 3; c++) {
                float *p = m->params[v] + (t * 3 + (size_t)c) * m->n_params;
                p[0] = (float)(0.2 + 0.15 * k + 0.05 * c);
                p[1] = (float)(dx / len);
                p[2] = (float)(dy / len);
                p[3] = (float)(dz / len);
                p[4] = (float)(1.0 + 4.0 * k);
                if (diffuse > 0.0) {
                    p[5] = (float)(0.1 + 0.05 * k + 0.03 * c + 0.01 * (double)(t % 3));
                    p[6] = 0.0f;
                    p[7] = 0.0f;
                    p[8] = 1.0f;
                    p[9] = (float)diffuse;
                }
            }
        }
        for (int l = 0; l < m->n_lights; l++)
            for (int c = 0; c < 3; c++) {
                size_t i = btf_material_image_index(m, v, l, c);
                m->poly_range[2 * i] = 0.0f;
                m->poly_range[2 * i + 1] = 1.0f;
                m->poly[3 * i] = 0.01f;
                m->poly[3 * i + 1] = 0.9f;
                m->poly[3 * i + 2] = 0.1f;
            }
    }
}

static void build(fixture *f, bool constant, btf_lobe_shape shape) {
    build_ex(f, constant, shape, 0.0, BTF_PRECISION_FLOAT);
}

static void teardown_fixture(fixture *f) {
    btf_material_free(&f->m);
    btf_sampling_free(&f->views);
    btf_sampling_free(&f->lights);
}

/* every index below K, every codebook value and remap coefficient finite */
static void check_sane(const btf_material *c) {
    assert_true(btf_material_is_compressed(c));
    assert_true(c->codebook_size >= 1 && c->codebook_size <= BTF_COMPRESS_MAX_CODEBOOK);
    assert_int_equal(c->index_bits, c->codebook_size <= 256 ? 8 : 16);
    assert_non_null(c->params);
    size_t N = (size_t)c->width * c->height;
    for (int g = 0; g < btf_material_index_map_count(c); g++)
        for (size_t t = 0; t < N; t++)
            assert_true(c->indices[g][t] < c->codebook_size);
    for (int v = 0; v < c->n_views; v++) {
        assert_true(btf_material_view_loaded(c, v));
        assert_null(c->params[v]);
        for (size_t i = 0; i < (size_t)c->codebook_size * 3 * c->n_params; i++)
            assert_true(isfinite(c->codebook[v][i]));
    }
    size_t images = (size_t)c->n_views * c->n_lights * 3;
    for (size_t i = 0; i < images * (size_t)(c->poly_degree + 1); i++)
        assert_true(isfinite(c->poly[i]));
    for (size_t i = 0; i < images * 2; i++)
        assert_true(isfinite(c->poly_range[i]));
}

/* mean |difference| of the two materials at every measured pair */
static double mean_diff(const btf_material *a, const btf_material *b) {
    double s = 0.0, n = 0.0;
    for (int v = 0; v < a->n_views; v++)
        for (int l = 0; l < a->n_lights; l++)
            for (int t = 0; t < a->width * a->height; t++)
                for (int c = 0; c < 3; c++) {
                    float x = btf_reference_eval_measured(a, v, l, t, c);
                    float y = btf_reference_eval_measured(b, v, l, t, c);
                    assert_true(isfinite(y));
                    s += fabs((double)x - y);
                    n += 1.0;
                }
    return s / n;
}

static btf_material compress(const btf_material *in, int K, int iv, int threads,
                             btf_compress_stats *st) {
    btf_error err = {0};
    btf_compress_info info = {
        .codebook_size = K, .index_views = iv, .seed = 7, .threads = threads, .stats = st};
    btf_material out;
    if (btf_material_compress(in, &info, &out, &err) != BTF_OK)
        fail_msg("compress K=%d: %s", K, err.message);
    return out;
}

static void test_kinds_recovered(void **state) {
    (void)state;
    fixture f = {0};
    build(&f, false, BTF_LOBE_SHAPE_PER_CHANNEL);
    btf_compress_stats st;
    btf_material c = compress(&f.m, KINDS, 1, 1, &st);
    check_sane(&c);
    assert_int_equal(c.codebook_size, KINDS);
    assert_int_equal(c.index_bits, 8);
    /* five kinds, five entries: the look is reproduced */
    double d = mean_diff(&f.m, &c);
    assert_true(d < 1e-4);
    assert_true(st.mae < 1e-4);
    /* texels of one kind share an entry, different kinds do not */
    for (size_t t = 0; t < (size_t)W * H; t++)
        for (size_t u = 0; u < (size_t)W * H; u += 7)
            assert_int_equal(kind_of(t) == kind_of(u), c.indices[0][t] == c.indices[0][u]);
    /* fewer entries than kinds: worse, still sane */
    btf_material c2 = compress(&f.m, 2, 1, 1, &st);
    check_sane(&c2);
    assert_true(mean_diff(&f.m, &c2) > 10.0 * d);
    btf_material_free(&c);
    btf_material_free(&c2);
    teardown_fixture(&f);
}

static void same_material(const btf_material *a, const btf_material *b) {
    assert_int_equal(a->codebook_size, b->codebook_size);
    assert_int_equal(a->index_views, b->index_views);
    size_t N = (size_t)a->width * a->height;
    for (int g = 0; g < btf_material_index_map_count(a); g++)
        assert_memory_equal(a->indices[g], b->indices[g], N * sizeof(uint16_t));
    for (int v = 0; v < a->n_views; v++)
        assert_memory_equal(a->codebook[v], b->codebook[v],
                            (size_t)a->codebook_size * 3 * a->n_params * sizeof(float));
    size_t images = (size_t)a->n_views * a->n_lights * 3;
    assert_memory_equal(a->poly, b->poly, images * (size_t)(a->poly_degree + 1) * sizeof(float));
    assert_memory_equal(a->poly_range, b->poly_range, images * 2 * sizeof(float));
}

static void test_threads_same_bytes(void **state) {
    (void)state;
    fixture f = {0};
    build(&f, false, BTF_LOBE_SHAPE_SHARED);
    /* a little noise so that the splitting and the Lloyd passes have work */
    uint64_t s = 3;
    for (int v = 0; v < VIEWS; v++)
        for (size_t i = 0; i < (size_t)W * H * 3; i += 3) {
            float r = (float)(0.05 * rng_uniform(&s));
            for (int c = 0; c < 3; c++)
                f.m.params[v][(i + (size_t)c) * 5] += r;
        }
    for (int iv = 1; iv <= VIEWS; iv += VIEWS - 1) {
        btf_material a = compress(&f.m, 12, iv, 1, NULL);
        btf_material b = compress(&f.m, 12, iv, 3, NULL);
        btf_material c = compress(&f.m, 12, iv, 8, NULL);
        check_sane(&a);
        same_material(&a, &b);
        same_material(&a, &c);
        /* the shared shape survives: one direction and exponent per entry */
        for (int e = 0; e < a.codebook_size; e++)
            for (int k = 1; k < 5; k++)
                assert_true(a.codebook[0][(e * 3 + 1) * 5 + k] == a.codebook[0][(e * 3) * 5 + k]);
        btf_material_free(&a);
        btf_material_free(&b);
        btf_material_free(&c);
    }
    teardown_fixture(&f);
}

static void test_k1_and_lossless(void **state) {
    (void)state;
    fixture f = {0};
    build(&f, false, BTF_LOBE_SHAPE_PER_CHANNEL);
    btf_material one = compress(&f.m, 1, 1, 2, NULL);
    check_sane(&one);
    assert_int_equal(one.codebook_size, 1);
    for (size_t t = 0; t < (size_t)W * H; t++)
        assert_int_equal(one.indices[0][t], 0);
    btf_material_free(&one);

    btf_material all = compress(&f.m, W * H + 5, 2, 2, NULL);
    check_sane(&all);
    assert_int_equal(all.codebook_size, W * H);
    assert_int_equal(all.index_bits, 8);
    assert_int_equal(btf_material_index_map_count(&all), VIEWS / 2);
    for (int v = 0; v < VIEWS; v++)
        for (size_t t = 0; t < (size_t)W * H; t++)
            for (int c = 0; c < 3; c++)
                assert_memory_equal(btf_material_texel_params(&all, v, t, c),
                                    btf_material_texel_params(&f.m, v, t, c), 5 * sizeof(float));
    assert_true(mean_diff(&f.m, &all) == 0.0);
    btf_material_free(&all);
    teardown_fixture(&f);
}

static void test_constant(void **state) {
    (void)state;
    fixture f = {0};
    build(&f, true, BTF_LOBE_SHAPE_SHARED);
    btf_compress_stats st;
    btf_material c = compress(&f.m, 64, 3, 2, &st);
    check_sane(&c);
    /* one look, one entry, whatever K asked for */
    assert_int_equal(c.codebook_size, 1);
    assert_true(mean_diff(&f.m, &c) < 1e-6);
    btf_material_free(&c);
    teardown_fixture(&f);
}

static void test_budget(void **state) {
    (void)state;
    fixture f = {0};
    build(&f, false, BTF_LOBE_SHAPE_PER_CHANNEL);
    btf_error err = {0};
    btf_compress_stats st;
    btf_compress_info info = {.max_mae = 1e-3, .seed = 1, .stats = &st};
    btf_material c;
    assert_int_equal(btf_material_compress(&f.m, &info, &c, &err), BTF_OK);
    check_sane(&c);
    assert_true(st.mae <= 1e-3);
    assert_true(st.trials >= 1);
    assert_true(mean_diff(&f.m, &c) <= 1e-3);
    /* the smallest K: the five kinds need five entries, and the search
     * starts at 8 and bisects down */
    assert_true(c.codebook_size >= KINDS && c.codebook_size <= 8);
    btf_material_free(&c);
    teardown_fixture(&f);
}

static void test_refusals(void **state) {
    (void)state;
    fixture f = {0};
    build(&f, false, BTF_LOBE_SHAPE_PER_CHANNEL);
    btf_error err = {0};
    btf_material out;
    btf_compress_info info = {.codebook_size = -1};
    assert_int_equal(btf_material_compress(&f.m, &info, &out, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "codebook size"));
    assert_null(out.codebook);
    info.codebook_size = BTF_COMPRESS_MAX_CODEBOOK + 1;
    assert_int_equal(btf_material_compress(&f.m, &info, &out, &err), BTF_ERROR_INVALID_ARGUMENT);
    info.codebook_size = 0;
    assert_int_equal(btf_material_compress(&f.m, &info, &out, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "budget"));
    info.codebook_size = 4;
    info.index_views = VIEWS + 1;
    assert_int_equal(btf_material_compress(&f.m, &info, &out, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "index views"));
    info.index_views = 1;
    assert_int_equal(btf_material_compress(&f.m, NULL, &out, &err), BTF_ERROR_INVALID_ARGUMENT);
    /* a compressed input */
    btf_material c = compress(&f.m, 4, 1, 1, NULL);
    assert_int_equal(btf_material_compress(&c, &info, &out, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "compressed already"));
    btf_material_free(&c);
    /* a NaN parameter */
    f.m.params[3][17] = NAN;
    assert_int_equal(btf_material_compress(&f.m, &info, &out, &err), BTF_ERROR_BAD_VALUE);
    assert_non_null(strstr(err.message, "not finite"));
    assert_null(out.codebook);
    /* a view not loaded */
    f.m.params[3][17] = 0.5f;
    float *keep = f.m.params[2];
    f.m.params[2] = NULL;
    assert_int_equal(btf_material_compress(&f.m, &info, &out, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "view 2"));
    f.m.params[2] = keep;
    teardown_fixture(&f);
}

static void test_index_mip(void **state) {
    (void)state;
    fixture f = {0};
    build(&f, false, BTF_LOBE_SHAPE_PER_CHANNEL);
    btf_error err = {0};
    btf_material c = compress(&f.m, KINDS, 2, 1, NULL);
    uint16_t lvl[(W / 2) * (H / 2)];
    /* level 2: every 4 x 4 block is one kind, so its entry */
    assert_int_equal(btf_material_index_mip(&c, 1, 2, lvl, &err), BTF_OK);
    for (int y = 0; y < H / 4; y++)
        for (int x = 0; x < W / 4; x++)
            assert_int_equal(lvl[y * (W / 4) + x], c.indices[1][(size_t)(4 * y) * W + 4 * x]);
    /* level 1 likewise (blocks of 2 inside the kinds' 4 x 4 blocks) */
    assert_int_equal(btf_material_index_mip(&c, 0, 1, lvl, &err), BTF_OK);
    for (int y = 0; y < H / 2; y++)
        for (int x = 0; x < W / 2; x++)
            assert_int_equal(lvl[y * (W / 2) + x], c.indices[0][(size_t)(2 * y) * W + 2 * x]);
    /* the top level (1 x 1) holds an entry used by the map */
    uint16_t top;
    assert_int_equal(btf_material_index_mip(&c, 2, 5, &top, &err), BTF_OK);
    assert_true(top < c.codebook_size);
    assert_int_equal(btf_material_index_mip(&c, 3, 1, lvl, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_material_index_mip(&c, 0, 0, lvl, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_material_index_mip(&f.m, 0, 1, lvl, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "not compressed"));
    btf_material_free(&c);
    teardown_fixture(&f);
}

/* ---- btf_material_mip_entries ---- */

/* Level l of view v's decoded parameters as libbtf_vk's parameter mipmaps
 * make it (out: level texels x 3 n_params floats): level 0 decoded, then
 * 0.25 (a + b + c + d) of the level below, an odd size's last row or column
 * left out, a size of 1 repeated. */
static float *decoded_level(const btf_material *c, int v, int level) {
    size_t nf = 3 * (size_t)c->n_params, w = (size_t)c->width, h = (size_t)c->height;
    float *cur = malloc(w * h * nf * sizeof *cur);
    assert_non_null(cur);
    for (size_t t = 0; t < w * h; t++)
        memcpy(cur + t * nf, btf_material_texel_params(c, v, t, 0), nf * sizeof *cur);
    for (int l = 1; l <= level; l++) {
        size_t dw = w / 2 > 0 ? w / 2 : 1, dh = h / 2 > 0 ? h / 2 : 1;
        float *next = malloc(dw * dh * nf * sizeof *next);
        assert_non_null(next);
        for (size_t y = 0; y < dh; y++)
            for (size_t x = 0; x < dw; x++) {
                size_t x0 = 2 * x < w ? 2 * x : w - 1, x1 = 2 * x + 1 < w ? 2 * x + 1 : x0;
                size_t y0 = 2 * y < h ? 2 * y : h - 1, y1 = 2 * y + 1 < h ? 2 * y + 1 : y0;
                for (size_t f = 0; f < nf; f++)
                    next[(y * dw + x) * nf + f] =
                        0.25f * (cur[(y0 * w + x0) * nf + f] + cur[(y0 * w + x1) * nf + f] +
                                 cur[(y1 * w + x0) * nf + f] + cur[(y1 * w + x1) * nf + f]);
            }
        free(cur);
        cur = next;
        w = dw;
        h = dh;
    }
    return cur;
}

/* Entries of level `level` of map `map` (views 2 map .. 2 map + 1). */
static void mip_entries(const btf_material *c, int map, int level, int entries, int threads,
                        uint16_t *idx, float *params) {
    btf_error err = {0};
    btf_mip_entries_info mi = {.map = map, .level = level, .entries = entries, .threads = threads};
    if (btf_material_mip_entries(c, &mi, idx, params, &err) != BTF_OK)
        fail_msg("mip entries of map %d level %d: %s", map, level, err.message);
}

/* The per-channel fixture compressed to KINDS entries (3 index maps of 2
 * views) and two parameter buffers of 2 views x 64 entries. */
static void mip_setup(fixture *f, btf_material *c, float **params, float **params2) {
    build(f, false, BTF_LOBE_SHAPE_PER_CHANNEL);
    *c = compress(&f->m, KINDS, 2, 1, NULL);
    size_t nf = 3 * (size_t)c->n_params;
    *params = calloc(2 * 64 * nf, sizeof(float));
    *params2 = calloc(2 * 64 * nf, sizeof(float));
    assert_non_null(*params);
    assert_non_null(*params2);
}

static void mip_teardown(fixture *f, btf_material *c, float *params, float *params2) {
    free(params);
    free(params2);
    btf_material_free(c);
    teardown_fixture(f);
}

/* btf_material_mip_entries: exact mipmap texels, the top level, exact clusters, member means */
static void test_mip_entries_exact(void **state) {
    (void)state;
    fixture f = {0};
    btf_material c;
    float *params, *params2;
    mip_setup(&f, &c, &params, &params2);
    size_t nf = 3 * (size_t)c.n_params, n1 = (W / 2) * (H / 2);
    uint16_t idx[(W / 2) * (H / 2)];
    /* as many entries as texels or more: every texel its own, the exact
     * mipmap texel (level 2: 4 x 3; 20 entries, the last 8 repeat 0..7) */
    mip_entries(&c, 1, 2, 20, 1, idx, params);
    for (int j = 0; j < 2; j++) {
        float *want = decoded_level(&c, 2 + j, 2);
        for (size_t t = 0; t < 12; t++) {
            assert_int_equal(idx[t], t);
            assert_memory_equal(params + ((size_t)j * 20 + t) * nf, want + t * nf,
                                nf * sizeof(float));
        }
        for (size_t e = 12; e < 20; e++)
            assert_memory_equal(params + ((size_t)j * 20 + e) * nf, want + (e - 12) * nf,
                                nf * sizeof(float));
        /* 16 x 12 in 4 x 3 blocks of 4 x 4: the exact means of the blocks */
        for (size_t t = 0; t < 12; t++)
            for (size_t q = 0; q < nf; q++) {
                double m = 0.0;
                for (size_t y = 0; y < 4; y++)
                    for (size_t x = 0; x < 4; x++)
                        m += btf_material_texel_params(
                            &c, 2 + j, ((t / 4) * 4 + y) * W + (t % 4) * 4 + x, 0)[q];
                assert_float_equal(want[t * nf + q], m / 16.0, 1e-6);
            }
        free(want);
    }
    /* the top level (1 x 1 of 16 x 12: level 4) with one entry: the chain's texel */
    uint16_t top = 7;
    mip_entries(&c, 0, 4, 1, 1, &top, params);
    assert_int_equal(top, 0);
    float *want = decoded_level(&c, 1, 4);
    assert_memory_equal(params + nf, want, nf * sizeof(float));
    free(want);

    /* level 1 (8 x 6): each texel lies inside one kind's 4 x 4 block, so
     * KINDS clusters reproduce the averaged texels exactly */
    mip_entries(&c, 2, 1, KINDS, 1, idx, params);
    for (int j = 0; j < 2; j++) {
        want = decoded_level(&c, 4 + j, 1);
        for (size_t t = 0; t < n1; t++) {
            assert_true(idx[t] < KINDS);
            assert_memory_equal(params + ((size_t)j * KINDS + idx[t]) * nf, want + t * nf,
                                nf * sizeof(float));
        }
        free(want);
    }
    /* fewer entries than looks: each entry the mean of its members', members
     * grouped by look (the brightest kinds apart from the darkest) */
    mip_entries(&c, 0, 1, 2, 1, idx, params);
    want = decoded_level(&c, 0, 1);
    int used[2] = {0, 0};
    for (int e = 0; e < 2; e++)
        for (size_t q = 0; q < nf; q++) {
            double m = 0.0;
            int count = 0;
            for (size_t t = 0; t < n1; t++)
                if (idx[t] == e) {
                    m += want[t * nf + q];
                    count++;
                }
            used[e] = count;
            assert_true(count > 0);
            assert_float_equal(params[(size_t)e * nf + q], m / count, 1e-6);
        }
    assert_int_equal(used[0] + used[1], (int)n1);
    free(want);

    mip_teardown(&f, &c, params, params2);
}

/* btf_material_mip_entries: the same for any run and thread count; the allocator */
static void test_mip_entries_deterministic(void **state) {
    (void)state;
    fixture f = {0};
    btf_material c;
    float *params, *params2;
    mip_setup(&f, &c, &params, &params2);
    size_t nf = 3 * (size_t)c.n_params;
    uint16_t idx[(W / 2) * (H / 2)], idx2[(W / 2) * (H / 2)];
    /* deterministic, and the same for any thread count */
    mip_entries(&c, 1, 1, 3, 1, idx, params);
    mip_entries(&c, 1, 1, 3, 1, idx2, params2);
    assert_memory_equal(idx, idx2, sizeof idx);
    assert_memory_equal(params, params2, 2 * 3 * nf * sizeof(float));
    mip_entries(&c, 1, 1, 3, 3, idx2, params2);
    assert_memory_equal(idx, idx2, sizeof idx);
    assert_memory_equal(params, params2, 2 * 3 * nf * sizeof(float));

    /* the allocator: every scratch allocation through it, freed; each one
     * failing in turn is refused without a leak */
    counting ct = {0, 0, -1};
    btf_allocator al = {count_alloc, count_free, &ct};
    btf_error err = {0};
    btf_mip_entries_info mi = {.map = 1, .level = 1, .entries = 3, .threads = 2, .allocator = &al};
    assert_int_equal(btf_material_mip_entries(&c, &mi, idx2, params2, &err), BTF_OK);
    assert_true(ct.calls > 0);
    assert_int_equal(ct.live, 0);
    assert_memory_equal(idx, idx2, sizeof idx);
    int total = ct.calls;
    for (int k = 0; k < total; k++) {
        ct = (counting){0, 0, k};
        assert_int_equal(btf_material_mip_entries(&c, &mi, idx2, params2, &err),
                         BTF_ERROR_OUT_OF_MEMORY);
        assert_int_equal(ct.live, 0);
    }

    mip_teardown(&f, &c, params, params2);
}

/* btf_material_mip_entries: bad arguments and unloaded parts */
static void test_mip_entries_refusals(void **state) {
    (void)state;
    fixture f = {0};
    btf_material c;
    float *params, *params2;
    mip_setup(&f, &c, &params, &params2);
    uint16_t idx[(W / 2) * (H / 2)];
    /* refusals */
    btf_error err = {0};
    btf_mip_entries_info mi = {.map = 0, .level = 1, .entries = 4};
    assert_int_equal(btf_material_mip_entries(NULL, &mi, idx, params, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_material_mip_entries(&c, NULL, idx, params, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_material_mip_entries(&c, &mi, NULL, params, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_material_mip_entries(&c, &mi, idx, NULL, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_material_mip_entries(&f.m, &mi, idx, params, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "not compressed"));
    mi.map = 3;
    assert_int_equal(btf_material_mip_entries(&c, &mi, idx, params, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "index map 3"));
    mi.map = 0;
    mi.level = 0;
    assert_int_equal(btf_material_mip_entries(&c, &mi, idx, params, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    mi.level = 5; /* beyond the chain of 16 x 12 (levels 1 to 4) */
    assert_int_equal(btf_material_mip_entries(&c, &mi, idx, params, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "outside the chain"));
    mi.level = 1;
    mi.entries = 0;
    assert_int_equal(btf_material_mip_entries(&c, &mi, idx, params, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    mi.entries = 65537;
    assert_int_equal(btf_material_mip_entries(&c, &mi, idx, params, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    mi.entries = 4;
    float *keep = c.codebook[1];
    c.codebook[1] = NULL;
    assert_int_equal(btf_material_mip_entries(&c, &mi, idx, params, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "view 1 is not loaded"));
    c.codebook[1] = keep;
    uint16_t *keep_idx = c.indices[0];
    c.indices[0] = NULL;
    assert_int_equal(btf_material_mip_entries(&c, &mi, idx, params, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "not loaded"));
    c.indices[0] = keep_idx;
    keep_idx[5] = (uint16_t)c.codebook_size;
    assert_int_equal(btf_material_mip_entries(&c, &mi, idx, params, &err), BTF_ERROR_BAD_VALUE);
    keep_idx[5] = 0;
    mip_teardown(&f, &c, params, params2);
}

static void test_file_roundtrip(void **state) {
    (void)state;
    fixture f = {0};
    build(&f, false, BTF_LOBE_SHAPE_SHARED);
    btf_error err = {0};
    char *dir = btf_test_dir("compress_file");
    char *path = btf_test_path(dir, "z.exr");
    for (int iv = 1; iv <= VIEWS; iv *= VIEWS) {
        for (int K = 3; K <= 300; K += 297) {
            btf_material c = compress(&f.m, K, iv, 2, NULL);
            if (K == 300) { /* lossless at 192 texels; stored with 16-bit indices */
                assert_int_equal(c.codebook_size, W * H);
                assert_int_equal(c.index_bits, 8);
                c.index_bits = 16;
            }
            assert_int_equal(btf_material_write(path, &c, &err), BTF_OK);
            btf_material r;
            btf_material_read_info ri = {.path = path};
            if (btf_material_read(&ri, &r, &err) != BTF_OK)
                fail_msg("read: %s", err.message);
            assert_int_equal(r.format_version, BTF_MATERIAL_FORMAT_VERSION_COMPRESSED);
            same_material(&c, &r);
            assert_int_equal(r.index_bits, c.index_bits);
            assert_true(mean_diff(&c, &r) == 0.0);
            btf_material_free(&r);
            /* one view: its codebook and every index map */
            int one = VIEWS - 1;
            ri.views = &one;
            ri.n_views = 1;
            assert_int_equal(btf_material_read(&ri, &r, &err), BTF_OK);
            assert_true(btf_material_view_loaded(&r, one));
            assert_false(btf_material_view_loaded(&r, 0));
            btf_material_free(&r);
            /* an index beyond the codebook is refused by the writer */
            c.indices[0][5] = (uint16_t)c.codebook_size;
            assert_int_equal(btf_material_write(path, &c, &err), BTF_ERROR_BAD_VALUE);
            assert_non_null(strstr(err.message, "index map 0"));
            c.indices[0][5] = 0;
            c.index_views = VIEWS + 1;
            assert_int_equal(btf_material_validate(&c, BTF_MATERIAL_SHAPE, "m", &err),
                             BTF_ERROR_INVALID_ARGUMENT);
            c.index_views = iv;
            int k_kept = c.codebook_size, bits_kept = c.index_bits;
            c.index_bits = 8;
            c.codebook_size = 300;
            assert_int_equal(btf_material_validate(&c, BTF_MATERIAL_SHAPE, "m", &err),
                             BTF_ERROR_INVALID_ARGUMENT);
            assert_non_null(strstr(err.message, "8-bit"));
            c.codebook_size = k_kept;
            c.index_bits = bits_kept;
            btf_material_free(&c);
        }
    }
    free(path);
    free(dir);
    teardown_fixture(&f);
}

/* One of the scores' fields differs: name it. */
static bool contains(const unsigned char *bytes, size_t n, const char *str) {
    const size_t len = strlen(str);
    for (size_t i = 0; i + len <= n; i++)
        if (!memcmp(bytes + i, str, len))
            return true;
    return false;
}

/* A diffuse material (format version 4) compresses into a diffuse material:
 * every codebook entry's last lobe stays exactly (0, 0, 1, E) (the entries'
 * refit moves only the albedos), the file holds 10 channels an entry and
 * round-trips, and the payload counts 10 values an entry. */
static void test_diffuse(void **state) {
    (void)state;
    char *dir = btf_test_dir("compress_diffuse");
    char *path = btf_test_path(dir, "z.exr");
    for (int half = 0; half < 2; half++) {
        fixture f = {0};
        build_ex(&f, false, BTF_LOBE_SHAPE_SHARED, 2.0,
                 half ? BTF_PRECISION_HALF : BTF_PRECISION_FLOAT);
        double err_k[3];
        const int ks[3] = {1, 3, KINDS};
        for (int ki = 0; ki < 3; ki++) {
            btf_material c = compress(&f.m, ks[ki], 1, 2, NULL);
            check_sane(&c);
            assert_true(c.diffuse == 2.0);
            const size_t P = (size_t)c.n_params;
            for (int v = 0; v < c.n_views; v++)
                for (size_t e = 0; e < (size_t)c.codebook_size * 3; e++) {
                    const float *q = c.codebook[v] + e * P + 5;
                    assert_true(q[0] >= 0.0f);
                    assert_true(q[1] == 0.0f && q[2] == 0.0f && q[3] == 1.0f && q[4] == 2.0f);
                    assert_false(signbit(q[1]) || signbit(q[2]));
                }
            err_k[ki] = mean_diff(&f.m, &c);
            /* the file: version 4, the albedos as diffuse.R/G/B, nothing else of lobe 1 */
            btf_error err = {0};
            assert_int_equal(btf_material_write(path, &c, &err), BTF_OK);
            size_t n;
            unsigned char *bytes = btf_test_read_file(path, &n);
            assert_true(contains(bytes, n, "diffuse.G"));
            assert_false(contains(bytes, n, "lobe1."));
            free(bytes);
            btf_material r;
            btf_material_read_info ri = {.path = path};
            if (btf_material_read(&ri, &r, &err) != BTF_OK)
                fail_msg("read: %s", err.message);
            assert_int_equal(r.format_version, BTF_MATERIAL_FORMAT_VERSION_DIFFUSE);
            assert_true(r.diffuse == 2.0);
            if (!half)
                same_material(&c, &r);
            for (int g = 0; g < btf_material_index_map_count(&c); g++)
                assert_memory_equal(c.indices[g], r.indices[g], (size_t)W * H * sizeof(uint16_t));
            for (int v = 0; v < c.n_views; v++)
                for (size_t i = 0; i < (size_t)c.codebook_size * 3 * P; i++) {
                    const float a = c.codebook[v][i], b = r.codebook[v][i];
                    const float want =
                        half && i % P < 6 ? btf_half_to_float(btf_float_to_half(a)) : a;
                    assert_memory_equal(&b, &want, sizeof b);
                }
            const double prec = half ? 2.0 : 4.0;
            const double remap = (double)c.n_views * c.n_lights * 3.0 * (c.poly_degree + 3) * 4.0;
            assert_true(btf_material_payload_bytes(&c) ==
                        (double)VIEWS * W * H * 1.0 +
                            (double)c.n_views * c.codebook_size * 10.0 * prec + remap);
            btf_material_free(&r);
            btf_material_free(&c);
        }
        /* more entries, less error: the refit albedos follow the texels */
        assert_true(err_k[2] < err_k[1] && err_k[1] < err_k[0]);
        assert_true(err_k[2] < 0.02);
        /* lossless: every texel its own entry, the term as it was */
        btf_material c = compress(&f.m, W * H, 1, 2, NULL);
        assert_true(c.diffuse == 2.0);
        assert_true(mean_diff(&f.m, &c) == 0.0);
        btf_error err = {0};
        assert_int_equal(btf_material_write(path, &c, &err), BTF_OK);
        btf_material_free(&c);
        teardown_fixture(&f);
    }
    free(path);
    free(dir);
}

static void same_score(const btf_colour_score *a, const btf_colour_score *b) {
    assert_int_equal(a->samples, b->samples);
    assert_int_equal(a->lit, b->lit);
    assert_int_equal(a->off_colour, b->off_colour);
    assert_int_equal(a->values, b->values);
    assert_int_equal(a->large_error, b->large_error);
    assert_int_equal(a->non_finite, b->non_finite);
    assert_true(a->max_modelled == b->max_modelled);
    assert_true(a->max_measured == b->max_measured);
}

#define SAMPLES 200000

/* Samples spread over all angles, many within float rounding of the
 * threshold, zero and non-finite modelled vectors, unlit ones: the cut (one
 * sample at a time and on planes) gives the same counts as the angle for
 * several thresholds. */
static void test_colour_cut_same_score(void **state) {
    (void)state;
    const float thresholds[] = {0.0f /* default, 20 */, 1.0f, 20.0f, 45.5f, 90.0f, 179.9f, 180.0f};
    const float inf = INFINITY;
    float *pm = malloc(3 * SAMPLES * sizeof(float)), *py = malloc(3 * SAMPLES * sizeof(float));
    assert_non_null(pm);
    assert_non_null(py);
    for (size_t k = 0; k < sizeof thresholds / sizeof *thresholds; k++) {
        btf_colour_score a, b;
        btf_colour_score_init(&a, 0, thresholds[k], 0);
        btf_colour_score_init(&b, 0, thresholds[k], 0);
        btf__colour_cut cut;
        btf__colour_cut_init(&cut, &b);
        uint64_t s = 11 + k;
        uint64_t near = 0;
        for (int i = 0; i < SAMPLES; i++) {
            float meas[3], mod[3];
            for (int c = 0; c < 3; c++)
                meas[c] = (float)(0.02 + 0.5 * (rng_uniform(&s) + 1.0));
            double u = rng_uniform(&s);
            if (i % 4 == 0) {
                /* the measured vector turned by the threshold angle, give or take
                 * a few ulps of it, in a random plane */
                double ang = (double)a.angle_deg * (3.14159265358979323846 / 180.0) *
                             (1.0 + 1e-7 * (double)(i % 41 - 20));
                double r[3] = {rng_uniform(&s), rng_uniform(&s), rng_uniform(&s)};
                double mm = 0, mr = 0;
                for (int c = 0; c < 3; c++) {
                    mm += (double)meas[c] * meas[c];
                    mr += (double)meas[c] * r[c];
                }
                double p[3], pp = 0;
                for (int c = 0; c < 3; c++) {
                    p[c] = r[c] - mr / mm * meas[c];
                    pp += p[c] * p[c];
                }
                for (int c = 0; c < 3; c++)
                    mod[c] = (float)(cos(ang) * meas[c] + sin(ang) * sqrt(mm / pp) * p[c]);
                near++;
            } else {
                for (int c = 0; c < 3; c++)
                    mod[c] = (float)(meas[c] * (1.0 + 4.0 * u * (rng_uniform(&s) - 0.5)));
            }
            if (i % 97 == 0)
                mod[i % 3] = i % 2 ? inf : NAN;
            if (i % 89 == 0)
                mod[0] = mod[1] = mod[2] = 0.0f;
            if (i % 7 == 0)
                meas[0] = meas[1] = meas[2] = 0.01f; /* unlit */
            btf_colour_score_add(&a, meas, mod);
            btf__colour_score_add_cut(&b, &cut, meas, mod);
            for (int c = 0; c < 3; c++) {
                pm[c * SAMPLES + i] = meas[c];
                py[c * SAMPLES + i] = mod[c];
            }
        }
        same_score(&a, &b);
        /* the planes, in pieces: the first sample alone, then across chunks */
        btf_colour_score p;
        btf_colour_score_init(&p, 0, thresholds[k], 0);
        const size_t cuts[] = {0, 1, 1500, 77777, SAMPLES};
        for (int q = 0; q + 1 < 5; q++) {
            const float *const m3[3] = {pm + cuts[q], pm + SAMPLES + cuts[q],
                                        pm + 2 * SAMPLES + cuts[q]};
            const float *const y3[3] = {py + cuts[q], py + SAMPLES + cuts[q],
                                        py + 2 * SAMPLES + cuts[q]};
            btf__colour_score_add_planes(&p, &cut, m3, y3, cuts[q + 1] - cuts[q]);
        }
        same_score(&a, &p);
        /* the test covers both sides of the threshold */
        assert_true(a.off_colour > 0 || a.angle_deg >= 180.0f);
        assert_true(a.off_colour < a.lit);
        assert_true(near > 0);
    }
    free(pm);
    free(py);
}

/* Maxima of zeros of both signs and negative values on planes: the first
 * zero in order is kept, as a strict > keeps it. */
static void test_colour_planes_zero_maxima(void **state) {
    (void)state;
    for (int sign = 0; sign < 2; sign++) {
        float zm[3][40], zy[3][40];
        for (int i = 0; i < 40; i++)
            for (int c = 0; c < 3; c++) {
                zm[c][i] = i % 5 == 0 && i > 0 ? (sign ? -0.0f : 0.0f) : -0.5f;
                zy[c][i] = i == 10 + c ? (sign ? 0.0f : -0.0f)
                           : i > 20    ? (sign ? -0.0f : 0.0f)
                           : i == 0    ? -1.0f
                                       : -(float)i;
            }
        btf_colour_score a, p;
        btf_colour_score_init(&a, 0, 0, 0);
        btf_colour_score_init(&p, 0, 0, 0);
        btf__colour_cut cut;
        btf__colour_cut_init(&cut, &p);
        for (int i = 0; i < 40; i++) {
            const float m[3] = {zm[0][i], zm[1][i], zm[2][i]},
                        y[3] = {zy[0][i], zy[1][i], zy[2][i]};
            btf_colour_score_add(&a, m, y);
        }
        const float *const m3[3] = {zm[0], zm[1], zm[2]}, *const y3[3] = {zy[0], zy[1], zy[2]};
        btf__colour_score_add_planes(&p, &cut, m3, y3, 40);
        same_score(&a, &p);
        assert_true(a.max_modelled == 0.0 && (signbit(a.max_modelled) != 0) == !sign);
        assert_int_equal(signbit(a.max_modelled) != 0, signbit(p.max_modelled) != 0);
        assert_int_equal(signbit(a.max_measured) != 0, signbit(p.max_measured) != 0);
    }
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_kinds_recovered),
        cmocka_unit_test(test_threads_same_bytes),
        cmocka_unit_test(test_k1_and_lossless),
        cmocka_unit_test(test_constant),
        cmocka_unit_test(test_budget),
        cmocka_unit_test(test_refusals),
        cmocka_unit_test(test_index_mip),
        cmocka_unit_test(test_mip_entries_exact),
        cmocka_unit_test(test_mip_entries_deterministic),
        cmocka_unit_test(test_mip_entries_refusals),
        cmocka_unit_test(test_file_roundtrip),
        cmocka_unit_test(test_diffuse),
        cmocka_unit_test(test_colour_cut_same_score),
        cmocka_unit_test(test_colour_planes_zero_maxima),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
