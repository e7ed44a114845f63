/* Shared setup of the libbtf_vk tests: a device with the Khronos validation
 * layer whose every warning and error is counted (a test fails on any), or a
 * skip (exit 77) saying why when there is no device or no layer. */
#ifndef BTF_TEST_VK_COMMON_H
#define BTF_TEST_VK_COMMON_H

#include "demo_gpu.h"
#include "test_util.h"

#include <stdio.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* Creates `gpu` with validation; exits 77 (skip) when unavailable. */
static inline void vk_test_gpu(demo_gpu *gpu, const char *test) {
    demo_gpu_info gi = {.validation = 1};
    int rc = demo_gpu_create(&gi, gpu);
    if (rc == DEMO_UNAVAILABLE) {
        printf("%s: skipped: %s\n", test, gpu->error);
        demo_gpu_destroy(gpu);
        exit(77);
    }
    if (rc != 0) {
        fprintf(stderr, "%s: %s\n", test, gpu->error);
        demo_gpu_destroy(gpu);
        exit(1);
    }
    printf("%s: device: %s\n", test, gpu->props.deviceName);
}

/* Counts libbtf_vk's error reports; prints all of them. */
typedef struct vk_test_messages {
    int errors, warnings;
    char last[1024];
} vk_test_messages;

static inline void vk_test_on_message(void *user, btf_vk_severity severity, const char *message) {
    vk_test_messages *m = user;
    if (severity == BTF_VK_SEVERITY_ERROR)
        ++m->errors;
    else if (severity == BTF_VK_SEVERITY_WARNING)
        ++m->warnings;
    if (severity != BTF_VK_SEVERITY_INFO) {
        snprintf(m->last, sizeof m->last, "%s", message);
        printf("  btf_vk: %s\n", message);
    }
}

/* A counting VkAllocationCallbacks that can fail on call N: the
 * allocation-failure tests check that every block is freed (live == 0). */

typedef struct counting {
    long calls;   /* pfnAllocation + pfnReallocation */
    long live;    /* blocks not yet freed */
    long fail_at; /* 0: never; else the call number that returns NULL */
} counting;

typedef struct block_header {
    void *raw;
    size_t size;
} block_header;

static inline void *VKAPI_PTR ca_alloc(void *user, size_t size, size_t align,
                                       VkSystemAllocationScope scope) {
    (void)scope;
    counting *c = user;
    ++c->calls;
    if (c->fail_at && c->calls == c->fail_at)
        return NULL;
    if (align < sizeof(void *))
        align = sizeof(void *);
    unsigned char *raw = malloc(size + align + sizeof(block_header));
    if (!raw)
        return NULL;
    uintptr_t p = (uintptr_t)(raw + sizeof(block_header));
    p = (p + align - 1) / align * align;
    block_header *h = (block_header *)p - 1;
    h->raw = raw;
    h->size = size;
    ++c->live;
    return (void *)p;
}

static inline void VKAPI_PTR ca_free(void *user, void *ptr) {
    counting *c = user;
    if (!ptr)
        return;
    block_header *h = (block_header *)ptr - 1;
    free(h->raw);
    --c->live;
}

static inline void *VKAPI_PTR ca_realloc(void *user, void *old, size_t size, size_t align,
                                         VkSystemAllocationScope scope) {
    if (!old)
        return ca_alloc(user, size, align, scope);
    if (size == 0) {
        ca_free(user, old);
        return NULL;
    }
    void *p = ca_alloc(user, size, align, scope);
    if (!p)
        return NULL;
    block_header *h = (block_header *)old - 1;
    memcpy(p, old, h->size < size ? h->size : size);
    ca_free(user, old);
    return p;
}

static inline VkAllocationCallbacks callbacks(counting *c) {
    VkAllocationCallbacks cb = {
        .pUserData = c,
        .pfnAllocation = ca_alloc,
        .pfnReallocation = ca_realloc,
        .pfnFree = ca_free,
    };
    return cb;
}

/* ---- a compressed material from an uncompressed one (issue 15) ----
 * A legitimate decoding fixture, not the compressor (btf_material_compress):
 * the codebook of each view is the parameters of K texels spread over the
 * material, and every texel is indexed to the entry nearest to it in
 * parameters, summed over (a sample of) the views its index map serves.
 * Converts m in place: params are freed, codebook and indices allocated
 * with malloc (m's allocator must be the default one). */
static inline int vk_test_compress(btf_material *m, int k, int index_views) {
    const size_t texels = (size_t)m->width * (size_t)m->height;
    const size_t per = 3 * (size_t)m->n_params;
    if (k < 1 || (size_t)k > texels || index_views < 1 || index_views > m->n_views ||
        m->allocator.alloc)
        return 1;
    int maps = (m->n_views + index_views - 1) / index_views;
    m->codebook = calloc((size_t)m->n_views, sizeof *m->codebook);
    m->indices = calloc((size_t)maps, sizeof *m->indices);
    if (!m->codebook || !m->indices)
        return 1;
    size_t *pick = malloc((size_t)k * sizeof *pick);
    if (!pick)
        return 1;
    for (int e = 0; e < k; e++) /* spread over the rows and columns alike */
        pick[e] = ((size_t)e * texels / (size_t)k + (size_t)e * 7) % texels;
    for (int map = 0; map < maps; map++) {
        uint16_t *idx = malloc(texels * sizeof *idx);
        if (!idx) {
            free(pick);
            return 1;
        }
        m->indices[map] = idx;
        int v0 = map * index_views, v1 = v0 + index_views;
        v1 = v1 < m->n_views ? v1 : m->n_views;
        int step = (v1 - v0) > 9 ? (v1 - v0) / 9 : 1;
        for (size_t t = 0; t < texels; t++) {
            double best = -1.0;
            for (int e = 0; e < k; e++) {
                double d = 0.0;
                for (int v = v0; v < v1; v += step) {
                    const float *a = m->params[v] + t * per, *b = m->params[v] + pick[e] * per;
                    for (size_t f = 0; f < per; f++)
                        d += ((double)a[f] - b[f]) * ((double)a[f] - b[f]);
                }
                if (best < 0.0 || d < best) {
                    best = d;
                    idx[t] = (uint16_t)e;
                }
            }
        }
    }
    for (int v = 0; v < m->n_views; v++) {
        m->codebook[v] = malloc((size_t)k * per * sizeof(float));
        if (!m->codebook[v]) {
            free(pick);
            return 1;
        }
        for (int e = 0; e < k; e++)
            memcpy(m->codebook[v] + (size_t)e * per, m->params[v] + pick[e] * per,
                   per * sizeof(float));
        free(m->params[v]);
        m->params[v] = NULL;
    }
    free(pick);
    m->codebook_size = k;
    m->index_bits = k <= 256 ? 8 : 16;
    m->index_views = index_views;
    return 0;
}

/* Fills the parameter maps of u (an uncompressed material of c's shape)
 * with c's decoded parameters: the same material, uncompressed. */
static inline void vk_test_decode_into(const btf_material *c, btf_material *u) {
    const size_t texels = (size_t)c->width * (size_t)c->height;
    for (int v = 0; v < c->n_views; v++)
        for (size_t t = 0; t < texels; t++)
            for (int ch = 0; ch < 3; ch++)
                memcpy(u->params[v] + btf_material_param_index(u, t, ch),
                       btf_material_texel_params(c, v, t, ch), (size_t)c->n_params * sizeof(float));
}

#endif
