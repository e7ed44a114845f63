/* Hostile sizes and degenerate data: files whose headers claim images or
 * materials far beyond any memory are refused before the pixel or parameter
 * memory is allocated, sizes whose products overflow are refused, and the
 * polynomial remap of degenerate images stays finite and no worse than the
 * identity (issue 7's list, checked here against an independent error sum). */
#include "test_util.h"

#include "btf/btf_image.h"
#include "btf/btf_material.h"
#include "btf/btf_model.h"

#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

/* An allocator that records the largest single request. */
typedef struct counting {
    size_t largest, calls;
} counting;

static void *count_alloc(void *user, size_t size) {
    counting *c = user;
    c->calls++;
    if (size > c->largest)
        c->largest = size;
    return malloc(size);
}

static void count_free(void *user, void *ptr) {
    (void)user;
    free(ptr);
}

/* Nothing a refused file does may ask for more than this in one piece. */
#define SMALL_ALLOCATION ((size_t)1 << 20)

static char *dir;

static void put_be32(unsigned char *p, uint32_t v) {
    p[0] = (unsigned char)(v >> 24);
    p[1] = (unsigned char)(v >> 16);
    p[2] = (unsigned char)(v >> 8);
    p[3] = (unsigned char)v;
}

static void put_le32(unsigned char *p, int32_t v) {
    uint32_t u = (uint32_t)v;
    for (int i = 0; i < 4; i++)
        p[i] = (unsigned char)(u >> (8 * i));
}

static unsigned char *find(unsigned char *hay, size_t n, const void *needle, size_t m) {
    for (size_t i = 0; i + m <= n; i++)
        if (!memcmp(hay + i, needle, m))
            return hay + i;
    return NULL;
}

static void write_small_image(const char *path) {
    float px[2 * 2 * 3] = {0.1f, 0.2f, 0.3f, 0.4f, 0.5f, 0.6f, 0.7f, 0.8f, 0.9f, 1.0f, 0.5f, 0.0f};
    btf_image_write_info wi = {.path = path, .width = 2, .height = 2, .channels = 3, .pixels = px};
    btf_error err;
    assert_int_equal(btf_image_write(&wi, &err), BTF_OK);
}

/* Loads `path` with the default max_pixels and a counting allocator; the
 * load must fail with `expect` and allocate nothing large. */
static void expect_refused(const char *path, btf_result expect, const char *what) {
    counting c = {0};
    btf_allocator a = {.alloc = count_alloc, .free = count_free, .user = &c};
    btf_image_load_info li = {.path = path, .allocator = &a};
    btf_image img;
    btf_error err = {0};
    btf_result r = btf_image_load(&li, &img, &err);
    print_message("%s: %s (largest allocation %zu bytes)\n", what, err.message, c.largest);
    if (r == BTF_OK)
        btf_image_free(&img);
    assert_int_equal(r, expect);
    assert_non_null(strstr(err.message, path));
    assert_true(c.largest < SMALL_ALLOCATION);
}

static void test_png_header_claims_huge_size(void **state) {
    (void)state;
    char *path = btf_test_path(dir, "huge.png");
    write_small_image(path);
    size_t n;
    unsigned char *b = btf_test_read_file(path, &n);
    assert_non_null(b);
    /* IHDR follows the 8-byte signature: length, "IHDR", width, height, ...,
     * then the CRC of type and data. 60000 x 60000 is 3.6e9 pixels, over the
     * default 2^28 and below libpng's own 1e6 x 1e6 limit. */
    assert_memory_equal(b + 12, "IHDR", 4);
    put_be32(b + 16, 60000);
    put_be32(b + 20, 60000);
    put_be32(b + 29, (uint32_t)crc32(0, b + 12, 17));
    assert_int_equal(btf_test_write_file(path, b, n), 0);
    expect_refused(path, BTF_ERROR_LIMIT, "PNG 60000x60000");
    free(b);
    free(path);
}

static void test_jpeg_header_claims_huge_size(void **state) {
    (void)state;
    char *seed = btf_test_path(getenv("BTF_TEST_DATA"), "../fuzz/corpus/image/rgb.jpg");
    size_t n;
    unsigned char *b = btf_test_read_file(seed, &n);
    assert_non_null(b);
    /* SOF0: FF C0, length, precision, height, width (16-bit big endian). */
    unsigned char *sof = find(b, n, "\xff\xc0", 2);
    assert_non_null(sof);
    sof[5] = 0xea, sof[6] = 0x60; /* 60000 */
    sof[7] = 0xea, sof[8] = 0x60;
    char *path = btf_test_path(dir, "huge.jpg");
    assert_int_equal(btf_test_write_file(path, b, n), 0);
    expect_refused(path, BTF_ERROR_LIMIT, "JPEG 60000x60000");
    free(b);
    free(seed);
    free(path);
}

/* Sets every dataWindow of an EXR (one per part) to (x0,y0)-(x1,y1). */
static int patch_data_windows(unsigned char *b, size_t n, int32_t x0, int32_t y0, int32_t x1,
                              int32_t y1) {
    static const char key[] = "dataWindow\0box2i\0\x10\0\0\0";
    int patched = 0;
    unsigned char *p = b;
    while ((p = find(p, n - (size_t)(p - b), key, sizeof key - 1)) != NULL) {
        p += sizeof key - 1;
        put_le32(p, x0);
        put_le32(p + 4, y0);
        put_le32(p + 8, x1);
        put_le32(p + 12, y1);
        patched++;
    }
    return patched;
}

static void test_exr_header_claims_huge_size(void **state) {
    (void)state;
    char *path = btf_test_path(dir, "huge.exr");
    write_small_image(path);
    size_t n;
    unsigned char *orig = btf_test_read_file(path, &n);
    assert_non_null(orig);
    unsigned char *b = malloc(n);
    assert_non_null(b);

    memcpy(b, orig, n);
    assert_int_equal(patch_data_windows(b, n, 0, 0, 59999, 59999), 1);
    assert_int_equal(btf_test_write_file(path, b, n), 0);
    expect_refused(path, BTF_ERROR_LIMIT, "EXR 60000x60000");

    /* Width and height that overflow 32 bits: refused by OpenEXRCore's
     * header validation or by the size check, never wrapped around. */
    memcpy(b, orig, n);
    assert_int_equal(
        patch_data_windows(b, n, INT32_MIN + 1, INT32_MIN + 1, INT32_MAX - 1, INT32_MAX - 1), 1);
    assert_int_equal(btf_test_write_file(path, b, n), 0);
    counting c = {0};
    btf_allocator a = {.alloc = count_alloc, .free = count_free, .user = &c};
    btf_image_load_info li = {.path = path, .allocator = &a};
    btf_image img;
    btf_error err = {0};
    btf_result r = btf_image_load(&li, &img, &err);
    print_message("EXR with a 2^32-wide data window: %s\n", err.message);
    assert_true(r == BTF_ERROR_LIMIT || r == BTF_ERROR_FORMAT);
    assert_true(c.largest < SMALL_ALLOCATION);
    free(b);
    free(orig);
    free(path);
}

static void test_material_header_claims_huge_size(void **state) {
    (void)state;
    char *seed =
        btf_test_path(getenv("BTF_TEST_DATA"), "../fuzz/corpus/material/laf-poly-half.exr");
    size_t n;
    unsigned char *b = btf_test_read_file(seed, &n);
    assert_non_null(b);
    /* Every view part claims 60000 x 60000 texels: 3.6e9 x 15 parameters. */
    assert_true(patch_data_windows(b, n, 0, 0, 59999, 59999) >= 2);
    char *path = btf_test_path(dir, "huge-material.exr");
    assert_int_equal(btf_test_write_file(path, b, n), 0);
    counting c = {0};
    btf_allocator a = {.alloc = count_alloc, .free = count_free, .user = &c};
    btf_material_read_info ri = {.path = path, .allocator = &a};
    btf_material m;
    btf_error err = {0};
    btf_result r = btf_material_read(&ri, &m, &err);
    print_message("material of 60000x60000 texels: %s (largest allocation %zu)\n", err.message,
                  c.largest);
    if (r == BTF_OK)
        btf_material_free(&m);
    assert_int_not_equal(r, BTF_OK);
    assert_non_null(strstr(err.message, path));
    assert_true(c.largest < SMALL_ALLOCATION);
    free(b);
    free(seed);
    free(path);
}

/* An allocator that refuses anything over 1 GiB, as a machine without the
 * memory would. */
static void *limited_alloc(void *user, size_t size) {
    return size > ((size_t)1 << 30) ? NULL : count_alloc(user, size);
}

static void test_material_sizes_overflow(void **state) {
    (void)state;
    btf_direction d[1] = {btf_direction_from_angles(0, 0)};
    btf_sampling one = {.kind = BTF_SAMPLING_CUSTOM, .count = 1, .dirs = d};
    counting c = {0};
    btf_allocator a = {.alloc = limited_alloc, .free = count_free, .user = &c};
    /* 2^31-1 squared texels: refused by the size check, never wrapped. */
    btf_material_create_info ci = {.model = BTF_MODEL_LAFORTUNE,
                                   .lobes = 4,
                                   .width = 2147483647,
                                   .height = 2147483647,
                                   .views = &one,
                                   .lights = &one,
                                   .allocator = &a};
    btf_material m;
    btf_error err = {0};
    btf_result r = btf_material_create(&ci, &m, &err);
    print_message("2^31-1 squared texels: %s\n", err.message);
    assert_true(r == BTF_ERROR_INVALID_ARGUMENT || r == BTF_ERROR_LIMIT);
    assert_true(c.largest < SMALL_ALLOCATION);

    /* The largest size allowed, 65536^2 texels of 4 lobes (1 TB a view):
     * the view's allocation fails cleanly with an error, not a crash. */
    ci.width = ci.height = 65536;
    assert_int_equal(btf_material_create(&ci, &m, &err), BTF_OK);
    r = btf_material_alloc_view(&m, 0, &err);
    print_message("65536^2 texels, 4 lobes: %s\n", err.message);
    assert_true(r == BTF_ERROR_OUT_OF_MEMORY || r == BTF_ERROR_LIMIT);
    assert_null(m.params[0]);
    btf_material_free(&m);
}

/* ---- full disks ------------------------------------------------------------ */

/* Runs a writer in a child whose files may not grow past `limit` bytes, as
 * on a full disk; the writer must return BTF_ERROR_IO with a message naming
 * the file within seconds (OpenEXRCore's error path once deadlocked here),
 * and leave neither the file nor a temporary. Exit codes: 0 as expected,
 * 1 a wrong result, SIGALRM a hang. */
static void expect_write_fails(const char *path, int which, long limit) {
    fflush(NULL);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        struct rlimit rl = {.rlim_cur = (rlim_t)limit, .rlim_max = (rlim_t)limit};
        signal(SIGXFSZ, SIG_IGN);
        setrlimit(RLIMIT_FSIZE, &rl);
        alarm(30);
        btf_error err = {0};
        btf_result r;
        if (which == 0) {
            enum { W = 128 };
            float *px = malloc(W * W * 3 * sizeof *px);
            for (int i = 0; px && i < W * W * 3; i++)
                px[i] = (float)((i * 7919) % 1000) / 999.0f;
            btf_image_write_info wi = {
                .path = path, .width = W, .height = W, .channels = 3, .pixels = px, .bits = 16};
            r = btf_image_write(&wi, &err);
            free(px);
        } else {
            btf_direction d[2] = {btf_direction_from_angles(0, 0),
                                  btf_direction_from_angles(30, 0)};
            btf_sampling two = {.kind = BTF_SAMPLING_CUSTOM, .count = 2, .dirs = d};
            btf_material_create_info ci = {.model = BTF_MODEL_LAFORTUNE,
                                           .lobes = 1,
                                           .width = 64,
                                           .height = 64,
                                           .precision = BTF_PRECISION_FLOAT,
                                           .views = &two,
                                           .lights = &two};
            btf_material m;
            if (btf_material_create(&ci, &m, &err) != BTF_OK ||
                btf_material_alloc_view(&m, 0, &err) != BTF_OK)
                _exit(2);
            for (size_t i = 0; i < (size_t)64 * 64 * 3 * 5; i++)
                m.params[0][i] = (float)((i * 7919) % 1000) / 999.0f;
            r = btf_material_write(path, &m, &err);
            btf_material_free(&m);
        }
        fprintf(stderr, "%s\n", err.message);
        _exit(r == BTF_ERROR_IO && strstr(err.message, path) ? 0 : 1);
    }
    int st;
    assert_int_equal(waitpid(pid, &st, 0), pid);
    if (WIFSIGNALED(st))
        fail_msg("%s: the writer was killed by signal %d (a hang if 14)", path, WTERMSIG(st));
    assert_true(WIFEXITED(st));
    assert_int_equal(WEXITSTATUS(st), 0);
    assert_int_equal(access(path, F_OK), -1);
    assert_int_equal(btf_test_system("ls '%s' | grep -q '\\.tmp\\.'", dir), 1);
}

static void test_writers_report_full_disk(void **state) {
    (void)state;
    char *exr = btf_test_path(dir, "full.exr");
    char *png = btf_test_path(dir, "full.png");
    char *mat = btf_test_path(dir, "full-material.exr");
    /* Small limits fail inside the header (where OpenEXRCore holds its lock
     * and the old error handler hung), larger ones in the pixel data. */
    expect_write_fails(exr, 0, 100);
    expect_write_fails(exr, 0, 4096);
    expect_write_fails(png, 0, 256);
    expect_write_fails(mat, 1, 200);
    expect_write_fails(mat, 1, 8192);
    free(exr);
    free(png);
    free(mat);
}

/* ---- the remap on degenerate images ---------------------------------------- */

/* Fits every degree and both mappings; the stored remap must be finite and
 * its squared error, summed here from btf_remap_eval, no worse than the
 * identity's. */
static void check_remap(const float *y, const float *x, size_t count, const char *what) {
    double sse_id = 0.0;
    for (size_t i = 0; i < count; i++)
        sse_id += ((double)x[i] - y[i]) * ((double)x[i] - y[i]);
    for (int m = 0; m < 2; m++)
        for (int d = 1; d <= BTF_REMAP_MAX_DEGREE; d++) {
            float coeffs[BTF_REMAP_MAX_DEGREE + 1], range[2];
            btf_error err = {0};
            btf_result r =
                btf_remap_fit(y, 1, x, 1, count, d, (btf_mapping_kind)m, coeffs, range, NULL, &err);
            if (r != BTF_OK)
                fail_msg("%s: %s", what, err.message);
            for (int j = 0; j <= d; j++)
                if (!isfinite(coeffs[j]))
                    fail_msg("%s, degree %d: coefficient %d is %g", what, d, j, coeffs[j]);
            double sse = 0.0;
            for (size_t i = 0; i < count; i++) {
                float v = btf_remap_eval(coeffs, d, range[0], range[1], y[i]);
                if (!isfinite(v))
                    fail_msg("%s, degree %d: remap of %g is %g", what, d, y[i], v);
                sse += ((double)x[i] - v) * ((double)x[i] - v);
            }
            if (!(sse <= sse_id * (1.0 + 1e-5) + 1e-9))
                fail_msg("%s, degree %d, %s: remap error %g > identity %g", what, d,
                         btf_mapping_name((btf_mapping_kind)m), sse, sse_id);
        }
}

static void test_remap_degenerate_images(void **state) {
    (void)state;
    enum { N = 4096 };
    float *y = malloc(N * sizeof *y), *x = malloc(N * sizeof *x);
    assert_non_null(y);
    assert_non_null(x);
    uint32_t s = 12345;
    for (int i = 0; i < N; i++) {
        s = s * 1664525u + 1013904223u;
        float u = (float)(s >> 8) / 16777216.0f;
        /* near-constant model: a spread of a few ulps around 0.5 */
        y[i] = 0.5f + (float)(i % 5) * 6e-8f;
        x[i] = 0.3f + 0.4f * u;
    }
    check_remap(y, x, N, "near-constant model");
    for (int i = 0; i < N; i++)
        x[i] = 0.5f + (float)(i % 3) * 1e-7f;
    check_remap(y, x, N, "near-constant model and measurement");
    for (int i = 0; i < N; i++) {
        y[i] = (float)(i % 256) / 255.0f;
        x[i] = 0.0f;
    }
    check_remap(y, x, N, "all-black measurement");
    for (int i = 0; i < N; i++) {
        y[i] = 0.0f;
        x[i] = (float)(i % 256) / 255.0f;
    }
    check_remap(y, x, N, "all-black model");
    for (int i = 0; i < N; i++) {
        y[i] = i % 7 ? 1.0f : 0.2f + 0.1f * (float)(i % 5);
        x[i] = i % 7 ? 1.0f : 0.25f;
    }
    check_remap(y, x, N, "mostly saturated");
    for (int i = 0; i < N; i++) {
        y[i] = 1.0f + 1e3f * (float)(i % 11);
        x[i] = 1.0f;
    }
    check_remap(y, x, N, "saturated measurement, model far above 1");
    for (int i = 0; i < N; i++) {
        y[i] = i % 2 ? 0.001f : 0.999f;
        x[i] = i % 2 ? 0.7f : 0.1f;
    }
    check_remap(y, x, N, "two levels, inverted");
    for (int i = 0; i < N; i++) {
        y[i] = i < N - 1 ? 0.3f : 0.9f;
        x[i] = i < N - 1 ? 0.3f : 0.0f;
    }
    check_remap(y, x, N, "one outlier level");
    free(y);
    free(x);
}

static int setup(void **state) {
    (void)state;
    dir = btf_test_dir("robustness");
    return getenv("BTF_TEST_DATA") ? 0 : -1;
}

static int teardown(void **state) {
    (void)state;
    free(dir);
    return 0;
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_png_header_claims_huge_size),
        cmocka_unit_test(test_jpeg_header_claims_huge_size),
        cmocka_unit_test(test_exr_header_claims_huge_size),
        cmocka_unit_test(test_material_header_claims_huge_size),
        cmocka_unit_test(test_material_sizes_overflow),
        cmocka_unit_test(test_writers_report_full_disk),
        cmocka_unit_test(test_remap_degenerate_images),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
