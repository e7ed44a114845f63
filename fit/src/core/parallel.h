/* The library's one thread pool: a call runs its workers, the calling
 * thread among them, and joins them before it returns. Not installed. */
#ifndef BTF_PARALLEL_H
#define BTF_PARALLEL_H

#include <stddef.h>

/* The most workers btf__parallel_for runs at once. */
#define BTF__MAX_THREADS 256

/* A thread count asked for, clamped to [1, max] (max <= BTF__MAX_THREADS);
 * 0 or less means one per online CPU, also at most max. */
int btf__thread_count(int requested, int max);

/* One worker's share of a parallel loop: worker is in [0, workers). Returns
 * nonzero on failure. */
typedef int (*btf__worker_fn)(void *ctx, int worker, int workers);

/* Runs fn(ctx, w, workers) once for every w in [0, workers) (clamped to
 * [1, BTF__MAX_THREADS]) at the same time: worker 0 on the calling thread,
 * the others on threads of their own. A worker whose thread cannot be
 * started runs on the calling thread after worker 0, so every worker runs
 * exactly once whatever the system grants and a static split of the work
 * stays complete; only the time changes. Returns the bitwise OR of the
 * workers' results. What a worker computes must not depend on which thread
 * runs it (the callers' results are the same bytes for any thread count). */
int btf__parallel_for(int workers, btf__worker_fn fn, void *ctx);

/* The range [begin, end) of `count` items that worker w of n takes in a
 * static split: contiguous, in order, sizes differing by at most one. */
void btf__parallel_range(size_t count, int w, int n, size_t *begin, size_t *end);

#endif /* BTF_PARALLEL_H */
