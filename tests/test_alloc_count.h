/* A btf_allocator that counts its live blocks and can fail from its k-th
 * call on: the tests check that every allocation goes through the caller's
 * allocator, that everything is freed, and that each allocation failing in
 * turn is refused without a leak. Header-only; each test program includes it
 * once. */
#ifndef BTF_TEST_ALLOC_COUNT_H
#define BTF_TEST_ALLOC_COUNT_H

#include <stdlib.h>

typedef struct counting {
    int calls, live, fail_at; /* fail_at < 0: never */
} counting;

static void *count_alloc(void *user, size_t size) {
    counting *c = user;
    if (c->fail_at >= 0 && c->calls >= c->fail_at)
        return NULL;
    c->calls++;
    c->live++;
    return malloc(size);
}

static void count_free(void *user, void *p) {
    counting *c = user;
    if (p)
        c->live--;
    free(p);
}

#endif
