/* btf__parallel_for and the thread-count clamp (core/parallel.h). */
#define _POSIX_C_SOURCE 200809L
#include "core/parallel.h"

#include <pthread.h>
#include <unistd.h>

int btf__thread_count(int requested, int max) {
    if (max > BTF__MAX_THREADS)
        max = BTF__MAX_THREADS;
    if (max < 1)
        max = 1;
    long n = requested;
    if (n <= 0) {
        n = sysconf(_SC_NPROCESSORS_ONLN);
        if (n < 1)
            n = 1;
    }
    return n > max ? max : (int)n;
}

typedef struct worker_run {
    btf__worker_fn fn;
    void *ctx;
    int worker, workers, result;
    pthread_t thread;
    int started;
} worker_run;

static void *run_worker(void *arg) {
    worker_run *w = arg;
    w->result = w->fn(w->ctx, w->worker, w->workers);
    return NULL;
}

int btf__parallel_for(int workers, btf__worker_fn fn, void *ctx) {
    if (workers < 1)
        workers = 1;
    if (workers > BTF__MAX_THREADS)
        workers = BTF__MAX_THREADS;
    worker_run ws[BTF__MAX_THREADS];
    for (int i = 0; i < workers; i++)
        ws[i] = (worker_run){.fn = fn, .ctx = ctx, .worker = i, .workers = workers};
    for (int i = 1; i < workers; i++)
        ws[i].started = pthread_create(&ws[i].thread, NULL, run_worker, &ws[i]) == 0;
    run_worker(&ws[0]);
    int result = ws[0].result;
    for (int i = 1; i < workers; i++) {
        if (ws[i].started)
            pthread_join(ws[i].thread, NULL);
        else
            run_worker(&ws[i]);
        result |= ws[i].result;
    }
    return result;
}

void btf__parallel_range(size_t count, int w, int n, size_t *begin, size_t *end) {
    *begin = count * (size_t)w / (size_t)n;
    *end = count * (size_t)(w + 1) / (size_t)n;
}
