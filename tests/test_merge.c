/* `btf merge`: shards of `btf fit --views` join into the very bytes a single
 * run writes, in any order of the shards; shards that overlap or disagree
 * are refused with both file names. */
#include "test_util.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct fixture {
    char *dir, *data;
} fixture;

static int setup(void **state) {
    fixture *fx = calloc(1, sizeof *fx);
    fx->dir = btf_test_dir("merge");
    fx->data = btf_test_path(fx->dir, "wool8");
    if (btf_test_system("'%s' synth --material wool --size 8 --out '%s' --quiet --threads 2",
                        btf_test_cli(), fx->data) != 0)
        return -1;
    *state = fx;
    return 0;
}

static int teardown(void **state) {
    fixture *fx = *state;
    free(fx->dir);
    free(fx->data);
    free(fx);
    return 0;
}

static void fit(const fixture *fx, const char *out, const char *extra) {
    assert_int_equal(btf_test_system("'%s' fit '%s' -o '%s/%s' -q --threads 2 %s > /dev/null",
                                     btf_test_cli(), fx->data, fx->dir, out, extra),
                     0);
}

static void assert_same_file(const char *a, const char *b) {
    size_t na = 0, nb = 0;
    void *pa = btf_test_read_file(a, &na), *pb = btf_test_read_file(b, &nb);
    assert_non_null(pa);
    assert_non_null(pb);
    assert_int_equal(na, nb);
    assert_memory_equal(pa, pb, na);
    free(pa);
    free(pb);
}

/* One run over `views` (NULL: all) and three shards that cover the same views
 * merge into the same bytes, in any order of the shards. */
static void check_model(const fixture *fx, const char *flags, const char *views,
                        const char *const shards[3]) {
    char full[4096], merged[4096], extra[512];
    if (views)
        snprintf(extra, sizeof extra, "%s --views %s", flags, views);
    else
        snprintf(extra, sizeof extra, "%s", flags);
    fit(fx, "full.exr", extra);
    for (int k = 0; k < 3; k++) {
        char name[16];
        snprintf(name, sizeof name, "s%d.exr", k);
        snprintf(extra, sizeof extra, "%s --views %s", flags, shards[k]);
        fit(fx, name, extra);
    }
    snprintf(full, sizeof full, "%s/full.exr", fx->dir);
    snprintf(merged, sizeof merged, "%s/merged.exr", fx->dir);
    assert_int_equal(btf_test_system("cd '%s' && '%s' merge s2.exr s0.exr s1.exr -o merged.exr -q",
                                     fx->dir, btf_test_cli()),
                     0);
    assert_same_file(full, merged);
    assert_int_equal(
        btf_test_system("cd '%s' && '%s' merge s0.exr s1.exr s2.exr --out merged.exr -q", fx->dir,
                        btf_test_cli()),
        0);
    assert_same_file(full, merged);
}

static void test_merge_laf_poly(void **state) {
    static const char *const shards[3] = {"0-30", "31-59,70-80", "60-69"};
    check_model(*state, "", NULL, shards);
}

static void test_merge_float_laf(void **state) {
    static const char *const shards[3] = {"2", "3-5,8", "6-7"};
    check_model(*state, "--model laf --precision float", "2-8", shards);
}

/* Shards of a diffuse material (format version 4) merge into the single run's bytes. */
static void test_merge_diffuse(void **state) {
    static const char *const shards[3] = {"0-3", "4,9", "5-8"};
    check_model(*state, "--diffuse", "0-9", shards);
    const fixture *fx = *state;
    assert_int_equal(btf_test_system("'%s' info '%s/merged.exr' | grep -q 'format version 4'",
                                     btf_test_cli(), fx->dir),
                     0);
}

static void test_merge_refusals(void **state) {
    fixture *fx = *state;
    fit(fx, "a.exr", "--views 0-30,32");
    fit(fx, "b.exr", "--views 30-31");
    fit(fx, "c.exr", "--views 41-42 --poly-degree 3");
    char *log = btf_test_path(fx->dir, "merge.log");
    /* overlap: views 30-40 in both, and both files named */
    assert_int_equal(btf_test_system("cd '%s' && '%s' merge a.exr b.exr -o x.exr 2> '%s'", fx->dir,
                                     btf_test_cli(), log),
                     1);
    size_t n = 0;
    char *msg = btf_test_read_file(log, &n);
    assert_non_null(msg);
    msg = realloc(msg, n + 1);
    msg[n] = '\0';
    assert_non_null(strstr(msg, "view 30 is in both a.exr and b.exr"));
    free(msg);
    /* disagreeing settings */
    assert_int_equal(btf_test_system("cd '%s' && '%s' merge a.exr c.exr -o x.exr 2> '%s'", fx->dir,
                                     btf_test_cli(), log),
                     1);
    msg = btf_test_read_file(log, &n);
    assert_non_null(msg);
    msg = realloc(msg, n + 1);
    msg[n] = '\0';
    assert_non_null(strstr(msg, "c.exr does not belong with a.exr"));
    assert_non_null(strstr(msg, "remap degree 3"));
    free(msg);
    /* nothing was written by the refused merges */
    assert_int_equal(btf_test_system("test -e '%s/x.exr'", fx->dir), 1);
    /* a file that is not a material */
    assert_int_equal(btf_test_system("cd '%s' && '%s' merge a.exr merge.log -o x.exr 2> /dev/null",
                                     fx->dir, btf_test_cli()),
                     1);
    /* usage */
    assert_int_equal(btf_test_system("'%s' merge -o x.exr 2> /dev/null", btf_test_cli()), 2);
    assert_int_equal(
        btf_test_system("cd '%s' && '%s' merge a.exr 2> /dev/null", fx->dir, btf_test_cli()), 2);
    /* a partial merge is itself a shard, and says what is missing */
    assert_int_equal(btf_test_system("cd '%s' && '%s' merge a.exr -o part.exr | grep -q "
                                     "'missing views: 31 33 34'",
                                     fx->dir, btf_test_cli()),
                     0);
    free(log);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_merge_laf_poly),
        cmocka_unit_test(test_merge_float_laf),
        cmocka_unit_test(test_merge_diffuse),
        cmocka_unit_test(test_merge_refusals),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
