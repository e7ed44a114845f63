/* Shared setup of the libbtf_vk tests: a device with the Khronos validation
 * layer whose every warning and error is counted (a test fails on any), or a
 * skip (exit 77) saying why when there is no device or no layer. */
#ifndef BTF_TEST_VK_COMMON_H
#define BTF_TEST_VK_COMMON_H

#include "demo_gpu.h"
#include "test_util.h"

#include <stdio.h>
#include <stdlib.h>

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

#endif
