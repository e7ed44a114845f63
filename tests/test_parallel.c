/* btf__parallel_for and btf__thread_count (core/parallel.h): every worker
 * runs exactly once with its own index, the results are OR-ed, the static
 * ranges cover [0, count) in order, and the clamp keeps counts in range. */
#include "test_util.h"

#include "core/parallel.h"

#include <stdatomic.h>
#include <string.h>

typedef struct visits {
    atomic_int runs[BTF__MAX_THREADS];
    atomic_int total;
    int workers_seen;
    int fail_worker; /* returns 2 from this worker, -1: none */
} visits;

static int visit(void *arg, int worker, int workers) {
    visits *v = arg;
    atomic_fetch_add(&v->runs[worker], 1);
    atomic_fetch_add(&v->total, 1);
    if (worker == 0)
        v->workers_seen = workers;
    return worker == v->fail_worker ? 2 : 0;
}

static void test_each_worker_once(void **state) {
    (void)state;
    const int counts[] = {-3, 0, 1, 2, 7, 64, BTF__MAX_THREADS, BTF__MAX_THREADS + 10};
    for (size_t k = 0; k < sizeof counts / sizeof *counts; k++) {
        visits v;
        memset(&v, 0, sizeof v);
        v.fail_worker = -1;
        int n = counts[k] < 1 ? 1 : counts[k] > BTF__MAX_THREADS ? BTF__MAX_THREADS : counts[k];
        assert_int_equal(btf__parallel_for(counts[k], visit, &v), 0);
        assert_int_equal(v.total, n);
        assert_int_equal(v.workers_seen, n);
        for (int w = 0; w < BTF__MAX_THREADS; w++)
            assert_int_equal(v.runs[w], w < n ? 1 : 0);
    }
}

static void test_results_are_ored(void **state) {
    (void)state;
    visits v;
    memset(&v, 0, sizeof v);
    v.fail_worker = 5;
    assert_int_equal(btf__parallel_for(8, visit, &v), 2);
    memset(&v, 0, sizeof v);
    v.fail_worker = 0;
    assert_int_equal(btf__parallel_for(3, visit, &v), 2);
}

static void test_ranges_cover_in_order(void **state) {
    (void)state;
    const size_t counts[] = {0, 1, 5, 64, 1000003};
    for (size_t k = 0; k < sizeof counts / sizeof *counts; k++)
        for (int n = 1; n <= 17; n++) {
            size_t expect = 0, lo = (size_t)-1, hi = 0;
            for (int w = 0; w < n; w++) {
                size_t b, e;
                btf__parallel_range(counts[k], w, n, &b, &e);
                assert_int_equal(b, expect);
                assert_true(e >= b);
                lo = e - b < lo ? e - b : lo;
                hi = e - b > hi ? e - b : hi;
                expect = e;
            }
            assert_int_equal(expect, counts[k]);
            assert_true(hi - lo <= 1);
        }
}

static void test_thread_count(void **state) {
    (void)state;
    assert_int_equal(btf__thread_count(3, 8), 3);
    assert_int_equal(btf__thread_count(30, 8), 8);
    assert_int_equal(btf__thread_count(5, 0), 1);
    assert_int_equal(btf__thread_count(1000, 100000), BTF__MAX_THREADS);
    int all = btf__thread_count(0, BTF__MAX_THREADS);
    assert_true(all >= 1 && all <= BTF__MAX_THREADS);
    assert_int_equal(btf__thread_count(-1, BTF__MAX_THREADS), all);
    assert_int_equal(btf__thread_count(0, 1), 1);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_each_worker_once),
        cmocka_unit_test(test_results_are_ored),
        cmocka_unit_test(test_ranges_cover_in_order),
        cmocka_unit_test(test_thread_count),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
