/* Replays every seed and crash-regression input of tests/fuzz through the
 * fuzz harnesses, in the normal suite: a harness aborts on a broken parser
 * promise, and under the ASan pass of CI any memory error fails this test. */
#include "test_util.h"

#include "btf_fuzz.h"

#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static char fuzz_dir[4096];

static size_t replay_dir(btf_fuzz_fn fn, const char *dir, size_t *bytes) {
    DIR *d = opendir(dir);
    if (!d)
        return 0;
    size_t files = 0;
    struct dirent *e;
    while ((e = readdir(d)) != NULL) {
        if (e->d_name[0] == '.')
            continue;
        char path[8192];
        snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
        FILE *f = fopen(path, "rb");
        assert_non_null(f);
        assert_int_equal(fseek(f, 0, SEEK_END), 0);
        long len = ftell(f);
        assert_true(len >= 0);
        rewind(f);
        unsigned char *buf = malloc((size_t)len + 1);
        assert_non_null(buf);
        assert_int_equal(fread(buf, 1, (size_t)len, f), (size_t)len);
        fclose(f);
        assert_int_equal(fn(buf, (size_t)len), 0);
        free(buf);
        files++;
        *bytes += (size_t)len;
    }
    closedir(d);
    return files;
}

static void replay(const char *name, size_t min_seeds) {
    btf_fuzz_fn fn = btf_fuzz_lookup(name);
    assert_non_null(fn);
    char dir[4200];
    size_t bytes = 0;
    snprintf(dir, sizeof dir, "%s/corpus/%s", fuzz_dir, name);
    size_t seeds = replay_dir(fn, dir, &bytes);
    snprintf(dir, sizeof dir, "%s/crashes/%s", fuzz_dir, name);
    size_t crashes = replay_dir(fn, dir, &bytes);
    print_message("%s: %zu seeds + %zu crash inputs, %zu bytes\n", name, seeds, crashes, bytes);
    /* A seed folder that went missing would make this test pass vacuously. */
    assert_true(seeds >= min_seeds);
}

static void test_material(void **state) {
    (void)state;
    replay("material", 4);
}
static void test_lp(void **state) {
    (void)state;
    replay("lp", 4);
}
static void test_names(void **state) {
    (void)state;
    replay("names", 8);
}
static void test_manifest(void **state) {
    (void)state;
    replay("manifest", 2);
}
static void test_image(void **state) {
    (void)state;
    replay("image", 6);
}
static void test_material_rt(void **state) {
    (void)state;
    replay("material_rt", 7);
}
static void test_material_z(void **state) {
    (void)state;
    replay("material_z", 12);
}
static void test_btf14(void **state) {
    (void)state;
    replay("btf14", 8);
}

/* The harness's own checks must fire: an .lp that parses is checked entry by
 * entry, and nothing here may abort. An empty input is the smallest case of
 * every parser. */
static void test_empty_and_tiny_inputs(void **state) {
    (void)state;
    static const uint8_t one = 'x';
    for (int i = 0; btf_fuzz_names_list[i]; i++) {
        btf_fuzz_fn fn = btf_fuzz_lookup(btf_fuzz_names_list[i]);
        assert_non_null(fn);
        assert_int_equal(fn(&one, 0), 0);
        assert_int_equal(fn(&one, 1), 0);
    }
    assert_null(btf_fuzz_lookup("no-such-harness"));
}

int main(void) {
    const char *data = getenv("BTF_TEST_DATA");
    if (!data) {
        fprintf(stderr, "BTF_TEST_DATA is not set\n");
        return 1;
    }
    snprintf(fuzz_dir, sizeof fuzz_dir, "%s/../fuzz", data);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_material),
        cmocka_unit_test(test_lp),
        cmocka_unit_test(test_names),
        cmocka_unit_test(test_manifest),
        cmocka_unit_test(test_image),
        cmocka_unit_test(test_material_rt),
        cmocka_unit_test(test_material_z),
        cmocka_unit_test(test_btf14),
        cmocka_unit_test(test_empty_and_tiny_inputs),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
