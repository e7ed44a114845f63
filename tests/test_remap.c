/* The polynomial remap: exact recovery of known polynomials (both mappings),
 * the clamp rule, degenerate images and the errors. */
#include "btf/btf_model.h"
#include "test_util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static double poly(const double *c, int degree, double s) {
    double v = c[degree];
    for (int j = degree - 1; j >= 0; j--)
        v = v * s + c[j];
    return v;
}

/* Y exactly on the 256 levels of [lo, hi], X = P(s), interleaved with stride 3. */
static void make_image(float *y, float *x, size_t count, float lo, float hi, const double *c,
                       int degree) {
    for (size_t i = 0; i < count; i++) {
        double s = (double)((i * 37) % 256) / 255.0;
        y[3 * i] = (float)(lo + s * (hi - lo));
        double sf = ((double)y[3 * i] - lo) / ((double)hi - lo);
        x[3 * i] = (float)poly(c, degree, sf);
    }
}

static double max_err(const float *y, const float *x, size_t count, const float *coeffs, int degree,
                      const float *range) {
    double m = 0.0;
    for (size_t i = 0; i < count; i++) {
        double e =
            fabs((double)btf_remap_eval(coeffs, degree, range[0], range[1], y[3 * i]) - x[3 * i]);
        if (e > m)
            m = e;
    }
    return m;
}

static void test_known_polynomial(void **state) {
    (void)state;
    const size_t count = 4096;
    float *y = calloc(3 * count, sizeof(float)), *x = calloc(3 * count, sizeof(float));
    /* increasing on [0, 1], so histogram matching sees the same ordering */
    const double c4[5] = {0.05, 0.7, -0.3, 0.4, -0.2};
    make_image(y, x, count, 0.1f, 0.9f, c4, 4);
    float coeffs[9], range[2];
    btf_remap_report rep;
    assert_int_equal(
        btf_remap_fit(y, 3, x, 3, count, 4, BTF_MAPPING_MEAN, coeffs, range, &rep, NULL), BTF_OK);
    assert_float_equal(range[0], 0.1f, 0.0f);
    assert_float_equal(range[1], 0.9f, 0.0f);
    assert_int_equal(rep.levels_used, 256);
    assert_int_equal(rep.identity, 0);
    for (int j = 0; j <= 4; j++)
        assert_float_equal(coeffs[j], c4[j], 1e-4);
    assert_true(max_err(y, x, count, coeffs, 4, range) < 1e-5);

    assert_int_equal(
        btf_remap_fit(y, 3, x, 3, count, 4, BTF_MAPPING_HISTOGRAM, coeffs, range, &rep, NULL),
        BTF_OK);
    /* X quantised to its own 256 levels: exact up to that quantisation */
    double xspan = poly(c4, 4, 1.0) - poly(c4, 4, 0.0);
    assert_true(max_err(y, x, count, coeffs, 4, range) < xspan / 255.0);
    assert_true(rep.sse_remap < 1e-3 * rep.sse_identity);

    /* degree 8: the normal equations stay conditioned in double */
    double c8[9];
    uint64_t rng = 4;
    for (int j = 0; j <= 8; j++)
        c8[j] = 2.0 * rng_uniform(&rng) - 1.0;
    make_image(y, x, count, -2.0f, 3.0f, c8, 8);
    assert_int_equal(
        btf_remap_fit(y, 3, x, 3, count, 8, BTF_MAPPING_MEAN, coeffs, range, &rep, NULL), BTF_OK);
    double xmax = 0;
    for (size_t i = 0; i < count; i++)
        xmax = fmax(xmax, fabs(x[3 * i]));
    assert_true(max_err(y, x, count, coeffs, 8, range) < 1e-4 * (1.0 + xmax));
    /* a lower degree than the data is a least-squares approximation, still finite */
    for (int d = 0; d <= 8; d++) {
        assert_int_equal(
            btf_remap_fit(y, 3, x, 3, count, d, BTF_MAPPING_HISTOGRAM, coeffs, range, &rep, NULL),
            BTF_OK);
        for (int j = 0; j <= d; j++)
            assert_true(isfinite(coeffs[j]));
        assert_true(rep.sse_remap <= rep.sse_identity);
    }
    free(y);
    free(x);
}

static void test_clamp_rule(void **state) {
    (void)state;
    const float c[3] = {0.5f, 1.0f, -2.0f};
    assert_float_equal(btf_remap_eval(c, 2, 1.0f, 3.0f, 2.0f), 0.5f + 0.5f - 0.5f, 1e-6f);
    assert_float_equal(btf_remap_eval(c, 2, 1.0f, 3.0f, 10.0f), btf_remap_eval(c, 2, 1, 3, 3),
                       0.0f);
    assert_float_equal(btf_remap_eval(c, 2, 1.0f, 3.0f, -10.0f), 0.5f, 0.0f);
    assert_float_equal(btf_remap_eval(c, 2, 2.0f, 2.0f, 7.0f), 0.5f, 0.0f);
    assert_float_equal(btf_remap_eval(c, 2, 1.0f, 3.0f, NAN), 0.5f, 0.0f);
    assert_float_equal(btf_remap_eval(c, 0, 1.0f, 3.0f, 2.0f), 0.5f, 0.0f);
}

static void check_degenerate(const float *y, const float *x, size_t count, const char *what) {
    for (int m = 0; m < 2; m++)
        for (int d = 0; d <= 8; d += 2) {
            float coeffs[9], range[2];
            btf_remap_report rep;
            btf_error err = {0};
            btf_result r =
                btf_remap_fit(y, 1, x, 1, count, d, (btf_mapping_kind)m, coeffs, range, &rep, &err);
            if (r != BTF_OK)
                fail_msg("%s: %s", what, err.message);
            for (int j = 0; j <= d; j++)
                if (!isfinite(coeffs[j]))
                    fail_msg("%s, degree %d: coefficient %d not finite", what, d, j);
            assert_true(isfinite(range[0]) && isfinite(range[1]) && range[0] <= range[1]);
            if (d >= 1 && !(rep.sse_remap <= rep.sse_identity))
                fail_msg("%s, degree %d: remap %g worse than identity %g", what, d, rep.sse_remap,
                         rep.sse_identity);
            for (size_t i = 0; i < count; i++)
                assert_true(isfinite(btf_remap_eval(coeffs, d, range[0], range[1], y[i])));
        }
}

static void test_degenerate_images(void **state) {
    (void)state;
    enum { N = 1000 };
    float y[N], x[N];
    uint64_t rng = 8;
    memset(y, 0, sizeof y);
    memset(x, 0, sizeof x);
    check_degenerate(y, x, N, "all black");
    for (int i = 0; i < N; i++) {
        y[i] = 0.4f;
        x[i] = (float)rng_uniform(&rng);
    }
    check_degenerate(y, x, N, "constant model");
    float coeffs[9], range[2];
    btf_remap_report rep;
    assert_int_equal(btf_remap_fit(y, 1, x, 1, N, 4, BTF_MAPPING_MEAN, coeffs, range, &rep, NULL),
                     BTF_OK);
    double mean = 0;
    for (int i = 0; i < N; i++)
        mean += x[i];
    mean /= N;
    assert_float_equal(btf_remap_eval(coeffs, 4, range[0], range[1], 0.4f), mean, 1e-5);
    for (int i = 0; i < N; i++) {
        y[i] = (float)rng_uniform(&rng);
        x[i] = 1.0f;
    }
    check_degenerate(y, x, N, "saturated measurement");
    for (int i = 0; i < N; i++) {
        y[i] = i % 2 ? 0.2f : 0.8f;
        x[i] = i % 2 ? 0.1f : 0.9f;
    }
    check_degenerate(y, x, N, "two levels");
    assert_int_equal(
        btf_remap_fit(y, 1, x, 1, N, 4, BTF_MAPPING_HISTOGRAM, coeffs, range, &rep, NULL), BTF_OK);
    assert_int_equal(rep.levels_used, 2);
    assert_float_equal(btf_remap_eval(coeffs, 4, range[0], range[1], 0.2f), 0.1f, 1e-4);
    assert_float_equal(btf_remap_eval(coeffs, 4, range[0], range[1], 0.8f), 0.9f, 1e-4);
    for (int i = 0; i < N; i++) {
        y[i] = (float)pow(10.0, -6.0 + 12.0 * rng_uniform(&rng));
        x[i] = (float)pow(10.0, -6.0 + 12.0 * rng_uniform(&rng));
    }
    check_degenerate(y, x, N, "1e-6 to 1e6, unrelated");
    y[0] = 1.0f;
    x[0] = 2.0f;
    check_degenerate(y, x, 1, "one texel");
}

static void test_mappings_compared(void **state) {
    (void)state;
    /* a noisy, non-monotone relation: the conditional mean is the
     * least-squares choice per level, histogram matching is not */
    enum { N = 20000 };
    float *y = malloc(N * sizeof(float)), *x = malloc(N * sizeof(float));
    uint64_t rng = 12;
    for (int i = 0; i < N; i++) {
        double s = rng_uniform(&rng);
        y[i] = (float)s;
        x[i] = (float)(0.2 + 0.6 * s - 0.5 * s * s + 0.1 * (rng_uniform(&rng) - 0.5));
    }
    float c[5], r[2];
    btf_remap_report mean, hist;
    assert_int_equal(btf_remap_fit(y, 1, x, 1, N, 4, BTF_MAPPING_MEAN, c, r, &mean, NULL), BTF_OK);
    assert_int_equal(btf_remap_fit(y, 1, x, 1, N, 4, BTF_MAPPING_HISTOGRAM, c, r, &hist, NULL),
                     BTF_OK);
    assert_true(mean.sse_remap < mean.sse_identity);
    assert_true(mean.sse_remap <= hist.sse_remap);
    free(y);
    free(x);
}

static void test_errors(void **state) {
    (void)state;
    float y[4] = {0, 1, 2, 3}, x[4] = {0, 1, 2, 3}, c[10], r[2];
    btf_error err = {0};
    assert_int_equal(btf_remap_fit(y, 1, x, 1, 4, 9, BTF_MAPPING_MEAN, c, r, NULL, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf_remap_fit(y, 1, x, 1, 0, 4, BTF_MAPPING_MEAN, c, r, NULL, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    y[2] = NAN;
    assert_int_equal(btf_remap_fit(y, 1, x, 1, 4, 4, BTF_MAPPING_MEAN, c, r, NULL, &err),
                     BTF_ERROR_BAD_VALUE);
    assert_non_null(strstr(err.message, "texel 2"));
    y[2] = 2;
    x[3] = INFINITY;
    assert_int_equal(btf_remap_fit(y, 1, x, 1, 4, 4, BTF_MAPPING_MEAN, c, r, NULL, &err),
                     BTF_ERROR_BAD_VALUE);
    assert_non_null(strstr(err.message, "measured value of texel 3"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_known_polynomial),
        cmocka_unit_test(test_clamp_rule),
        cmocka_unit_test(test_degenerate_images),
        cmocka_unit_test(test_mappings_compared),
        cmocka_unit_test(test_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
