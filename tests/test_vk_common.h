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

#endif
