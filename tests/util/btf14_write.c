/* The tests' writer of the Bonn `.btf` container; see btf14_write.h. */
#include "btf14_write.h"

#include "core/internal.h"
#include "test_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void grow(btf_test_bytes *b, size_t n) {
    if (b->size + n <= b->cap)
        return;
    size_t cap = b->cap ? b->cap : 4096;
    while (cap < b->size + n)
        cap *= 2;
    b->data = realloc(b->data, cap);
    if (!b->data)
        abort();
    b->cap = cap;
}

static void put(btf_test_bytes *b, const void *p, size_t n) {
    grow(b, n);
    memcpy(b->data + b->size, p, n);
    b->size += n;
}

static void put_u8(btf_test_bytes *b, uint32_t v) {
    uint8_t c = (uint8_t)v;
    put(b, &c, 1);
}

static void put_u32(btf_test_bytes *b, uint32_t v) {
    uint8_t c[4] = {(uint8_t)v, (uint8_t)(v >> 8), (uint8_t)(v >> 16), (uint8_t)(v >> 24)};
    put(b, c, 4);
}

static void put_f32(btf_test_bytes *b, float f) {
    uint32_t u;
    memcpy(&u, &f, 4);
    put_u32(b, u);
}

static void mark(btf_test_bytes *b, const char *name) {
    if (b->n_marks >= BTF_TEST_BTF14_MARKS)
        abort();
    b->mark[b->n_marks] = b->size;
    snprintf(b->mark_name[b->n_marks], sizeof b->mark_name[0], "%s", name);
    b->n_marks++;
}

void btf_test_bytes_put_u32(btf_test_bytes *b, size_t off, uint32_t v) {
    uint8_t c[4] = {(uint8_t)v, (uint8_t)(v >> 8), (uint8_t)(v >> 16), (uint8_t)(v >> 24)};
    memcpy(b->data + off, c, 4);
}

size_t btf_test_bytes_mark(const btf_test_bytes *b, const char *name) {
    for (int i = 0; i < b->n_marks; i++)
        if (!strcmp(b->mark_name[i], name))
            return b->mark[i];
    return (size_t)-1;
}

void btf_test_bytes_free(btf_test_bytes *b) {
    free(b->data);
    memset(b, 0, sizeof *b);
}

/* Writes n scalars, rounding each to the type and storing the rounding back. */
static void put_scalars(btf_test_bytes *b, int size, double *v, size_t n) {
    for (size_t i = 0; i < n; i++) {
        if (size == 2) {
            uint16_t h = btf_float_to_half((float)v[i]);
            uint8_t c[2] = {(uint8_t)h, (uint8_t)(h >> 8)};
            put(b, c, 2);
            v[i] = btf_half_to_float(h);
        } else if (size == 4) {
            put_f32(b, (float)v[i]);
            v[i] = (float)v[i];
        } else {
            uint64_t u;
            memcpy(&u, &v[i], 8);
            put_u32(b, (uint32_t)u);
            put_u32(b, (uint32_t)(u >> 32));
        }
    }
}

static void put_singular(btf_test_bytes *b, int size, int k) {
    double *s = malloc((size_t)k * sizeof *s);
    for (int i = 0; i < k; i++)
        s[i] = 1.0 / (1 + i);
    put_scalars(b, size, s, (size_t)k);
    free(s);
}

static void put_fixed_string(btf_test_bytes *b, const char *s) {
    char f[80] = {0};
    snprintf(f, sizeof f, "%s", s);
    put(b, f, 80);
}

int btf_test_btf14_build(btf_test_btf14 *s, btf_test_bytes *out) {
    memset(out, 0, sizeof *out);
    const size_t V = (size_t)s->n_views, L = (size_t)s->n_lights;
    const size_t T = (size_t)s->width * (size_t)s->height;
    mark(out, "signature");
    static const char *const sig[] = {"!DFMF08FC", "!FMF12FCE", "!FMF06FC"};
    put(out, sig[s->kind], strlen(sig[s->kind]));
    if (s->rotations >= 0)
        put(out, "R", 1);
    mark(out, "header");
    static const char xml[] = "<btf sample=\"test\"/>";
    const char *names = s->color_model == 11 ? "YUV" : "RGB";
    uint32_t hsize = 264;
    if (s->version > 1)
        hsize += 4;
    if (s->version > 2)
        hsize += 4 + (uint32_t)strlen(xml);
    if (s->version > 3)
        hsize += 4 + 3 * (4 + 1);
    put_u32(out, hsize);
    put_u32(out, (uint32_t)s->version);
    put_fixed_string(out, "btfkit test");
    put_fixed_string(out, "none");
    put_fixed_string(out, "none");
    put_f32(out, 10.0f);
    put_f32(out, 1.0f);
    put_f32(out, 1.0f);
    put_f32(out, 1.0f);
    if (s->version > 1) {
        mark(out, "cosine flag");
        put_u32(out, 0);
    }
    if (s->version > 2) {
        mark(out, "xml");
        put_u32(out, (uint32_t)strlen(xml));
        put(out, xml, strlen(xml));
    }
    if (s->version > 3) {
        mark(out, "channels");
        put_u32(out, 3);
        for (int c = 0; c < 3; c++) {
            put_u32(out, 1);
            put(out, names + c, 1);
        }
    }
    mark(out, "view count");
    put_u32(out, (uint32_t)V);
    for (size_t v = 0; v < V; v++) {
        if (v == 0)
            mark(out, "view 0");
        if (v == 1)
            mark(out, "view 1");
        put_f32(out, s->view_angles[2 * v]);
        put_f32(out, s->view_angles[2 * v + 1]);
        if (v == 0)
            mark(out, "light count");
        put_u32(out, (uint32_t)L);
        if (v == 0)
            mark(out, "lights");
        for (size_t l = 0; l < L; l++) {
            put_f32(out, s->light_angles[2 * l]);
            put_f32(out, s->light_angles[2 * l + 1]);
        }
    }
    mark(out, "width");
    put_u32(out, (uint32_t)s->width);
    mark(out, "height");
    put_u32(out, (uint32_t)s->height);
    if (s->rotations >= 0) {
        mark(out, "rotation count");
        put_u32(out, (uint32_t)s->rotations);
        for (int r = 0; r < s->rotations; r++)
            for (int i = 0; i < 9; i++)
                put_f32(out, i % 4 == 0 ? 1.0f : 0.0f);
    }
    if (s->kind == BTF_TEST_DFMF) {
        mark(out, "dfmf components");
        put_u32(out, (uint32_t)s->components[0]);
        mark(out, "colour model");
        put_u32(out, (uint32_t)s->color_model);
        for (int i = 0; i < 12; i++) /* mean, transform */
            put_f32(out, i >= 3 && (i - 3) % 4 == 0 ? 1.0f : 0.0f);
        for (int c = 0; c < 3; c++) {
            char name[40];
            const size_t k = (size_t)s->components[c];
            snprintf(name, sizeof name, "channel %d scalar size", c);
            mark(out, name);
            put_u8(out, (uint32_t)s->scalar_size);
            snprintf(name, sizeof name, "channel %d components", c);
            mark(out, name);
            put_u32(out, (uint32_t)k);
            snprintf(name, sizeof name, "channel %d rows", c);
            mark(out, name);
            put_u32(out, (uint32_t)(V * L));
            snprintf(name, sizeof name, "channel %d columns", c);
            mark(out, name);
            put_u32(out, (uint32_t)T);
            snprintf(name, sizeof name, "channel %d singular", c);
            mark(out, name);
            put_singular(out, s->scalar_size, (int)k);
            snprintf(name, sizeof name, "channel %d U", c);
            mark(out, name);
            put_scalars(out, s->scalar_size, s->u[c], V * L * k);
            snprintf(name, sizeof name, "channel %d SxV", c);
            mark(out, name);
            put_scalars(out, s->scalar_size, s->sxv[c], T * k);
        }
    } else {
        if (s->kind == BTF_TEST_FMF1) {
            mark(out, "ext version");
            put_u8(out, (uint32_t)s->ext_version);
            if (s->ext_version >= 1) {
                mark(out, "drr");
                put_u32(out, (uint32_t)s->drr);
            }
            if (s->ext_version >= 2) {
                mark(out, "height map");
                put_u32(out, 2);
                put_u32(out, 1);
                put_u32(out, 0x3c003c00u); /* two uint16 heights */
            }
        }
        const size_t k = (size_t)s->components[0];
        mark(out, "components");
        put_u32(out, (uint32_t)k);
        mark(out, "scalar size");
        put_u8(out, (uint32_t)s->scalar_size);
        mark(out, "components 2");
        put_u32(out, (uint32_t)k);
        mark(out, "rows");
        put_u32(out, (uint32_t)(V * L * 3));
        mark(out, "columns");
        put_u32(out, (uint32_t)T);
        mark(out, "singular");
        put_singular(out, s->scalar_size, (int)k);
        mark(out, "U");
        put_scalars(out, s->scalar_size, s->u[0], V * L * 3 * k);
        mark(out, "SxV");
        put_scalars(out, s->scalar_size, s->sxv[0], T * k);
    }
    mark(out, "end");
    return 0;
}

void btf_test_btf14_value(const btf_test_btf14 *s, int fv, int fl, int x, int y, double rgb[3]) {
    const size_t L = (size_t)s->n_lights;
    const size_t col = (size_t)(s->height - 1 - y) * (size_t)s->width + (size_t)x;
    const size_t row = (size_t)fv * L + (size_t)fl;
    double c[3];
    for (int ch = 0; ch < 3; ch++) {
        double sum = 0.0;
        if (s->kind == BTF_TEST_DFMF) {
            size_t k = (size_t)s->components[ch];
            for (size_t i = 0; i < k; i++)
                sum += s->u[ch][row * k + i] * s->sxv[ch][col * k + i];
        } else {
            size_t k = (size_t)s->components[0];
            for (size_t i = 0; i < k; i++)
                sum += s->u[0][(row * 3 + (size_t)ch) * k + i] * s->sxv[0][col * k + i];
        }
        c[ch] = sum;
    }
    if (s->kind == BTF_TEST_DFMF && s->color_model == 11) {
        double Y = exp(c[0]) - 1e-5, U = c[1] * Y + 1e-5, W = c[2] * Y + 1e-5;
        c[0] = Y + 1.13983 * W;
        c[1] = Y - 0.39465 * U - 0.5806 * W;
        c[2] = Y + 2.03211 * U;
    }
    for (int ch = 0; ch < 3; ch++) {
        double v =
            s->kind == BTF_TEST_FMF1 && s->ext_version >= 1 && s->drr ? exp(c[ch]) - 1e-5 : c[ch];
        rgb[ch] = v > 0.0 ? v : 0.0;
    }
}

void btf_test_btf14_random(btf_test_btf14 *s, uint64_t seed, double lo, double hi) {
    const size_t V = (size_t)s->n_views, L = (size_t)s->n_lights;
    const size_t T = (size_t)s->width * (size_t)s->height;
    int planes = s->kind == BTF_TEST_DFMF ? 3 : 1;
    for (int c = 0; c < planes; c++) {
        size_t k = (size_t)s->components[c];
        size_t nu = V * L * k * (s->kind == BTF_TEST_DFMF ? 1 : 3), ns = T * k;
        s->u[c] = malloc(nu * sizeof(double));
        s->sxv[c] = malloc(ns * sizeof(double));
        /* multiples of 1/64: exact in half for |v| < 32 */
        for (size_t i = 0; i < nu; i++)
            s->u[c][i] = floor((lo + (hi - lo) * rng_uniform(&seed)) * 64.0) / 64.0;
        for (size_t i = 0; i < ns; i++)
            s->sxv[c][i] = floor((lo + (hi - lo) * rng_uniform(&seed)) * 64.0) / 64.0;
    }
}

void btf_test_btf14_free(btf_test_btf14 *s) {
    for (int c = 0; c < 3; c++) {
        free(s->u[c]);
        free(s->sxv[c]);
        s->u[c] = s->sxv[c] = NULL;
    }
}
