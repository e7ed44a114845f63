/* The batched one-lobe fitter (lm_batch.c) against the scalar reference
 * (lafortune.c / lm.c): the same fits within 1% of chi-square on ordinary and
 * grazing lobes, for every kernel this CPU can run; results independent of
 * the batch a texel lands in; the trivial and invalid inputs; the vectorised
 * model evaluation against btf_lafortune_eval. */
#include "test_util.h"

#include "btf/btf_model.h"
#include "btf/btf_sampling.h"
#include "fit/lm_batch.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

static double urand(uint64_t *s) {
    *s = *s * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(*s >> 11) * (1.0 / 9007199254740992.0);
}

static double gauss(uint64_t *s) {
    double a = urand(s) + 1e-300, b = urand(s);
    return sqrt(-2.0 * log(a)) * cos(2.0 * PI * b);
}

/* n fits over the UBO2003 lights: ordinary lobes (peak within 60 deg, n 0.7 to
 * 100) or grazing ones (peak 65-75 deg, n 30-50), noise relative to rho. */
static float *make_fits(const btf_sampling *s, size_t n, int grazing, double noise, uint64_t seed) {
    float *y = malloc(n * (size_t)s->count * sizeof(float));
    assert_non_null(y);
    for (size_t t = 0; t < n; t++) {
        double th, ne;
        if (grazing) {
            th = (65.0 + 10.0 * urand(&seed)) * PI / 180.0;
            ne = 30.0 + 20.0 * urand(&seed);
        } else {
            th = 60.0 * urand(&seed) * PI / 180.0;
            ne = 0.7 + pow(10.0, 2.0 * urand(&seed));
        }
        double ph = 2.0 * PI * urand(&seed), rho = 0.2 + urand(&seed);
        double d[3] = {sin(th) * cos(ph), sin(th) * sin(ph), cos(th)};
        for (int i = 0; i < s->count; i++) {
            const btf_direction *u = &s->dirs[i];
            double c = d[0] * u->x + d[1] * u->y + d[2] * u->z;
            double v = c > 0.0 ? rho * pow(c, ne) : 0.0;
            y[t * (size_t)s->count + (size_t)i] = (float)(v + noise * rho * gauss(&seed));
        }
    }
    return y;
}

static double chi2_of(const float *p, const float *y, const btf_sampling *s) {
    double chi2 = 0.0;
    for (int i = 0; i < s->count; i++) {
        const btf_direction *u = &s->dirs[i];
        double c = (double)p[1] * u->x + (double)p[2] * u->y + (double)p[3] * u->z;
        double m = c > 0.0 && p[0] != 0.0f ? p[0] * exp(p[4] * log(c)) : 0.0;
        chi2 += (y[i] - m) * (y[i] - m);
    }
    return chi2;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static void compare_with_scalar(btf__lmb_isa isa, int grazing, double noise) {
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    const size_t n = 3000;
    float *y = make_fits(&s, n, grazing, noise, 77 + (uint64_t)grazing);
    btf_lafortune_fit *a = calloc(n, sizeof *a), *b = calloc(n, sizeof *b);
    double *ca = calloc(n, sizeof *ca), *cb = calloc(n, sizeof *cb);
    assert_true(a && b && ca && cb);
    btf_lafortune_fitter *f;
    btf_lafortune_fitter_info fi = {.dirs = s.dirs, .n_dirs = s.count, .lobes = 1};
    assert_int_equal(btf_lafortune_fitter_create(&fi, &f, NULL), BTF_OK);
    for (size_t t = 0; t < n; t++)
        assert_int_equal(btf_lafortune_fitter_fit(f, y + t * (size_t)s.count, &a[t], NULL), BTF_OK);
    btf_lafortune_fitter_destroy(f);
    btf__lm_batch *bf;
    btf_error err = {0};
    assert_int_equal(btf__lm_batch_create(s.dirs, s.count, NULL, isa, NULL, &bf, &err), BTF_OK);
    assert_int_equal(btf__lm_batch_isa(bf), isa);
    assert_int_equal(btf__lm_batch_fit(bf, y, (size_t)s.count, n, b, &err), BTF_OK);
    btf__lm_batch_destroy(bf);
    size_t worse = 0;
    double it_a = 0.0, it_b = 0.0;
    for (size_t t = 0; t < n; t++) {
        const float *p = b[t].params;
        assert_true(isfinite(p[0]) && isfinite(p[1]) && isfinite(p[2]) && isfinite(p[3]) &&
                    isfinite(p[4]));
        assert_true(p[0] >= 0.0f && p[4] >= 0.5f && p[4] <= 500.0f);
        assert_float_equal(p[1] * p[1] + p[2] * p[2] + p[3] * p[3], 1.0, 1e-5);
        assert_int_equal(b[t].lobes, 1);
        assert_true(b[t].chi2_end <= b[t].chi2_start);
        assert_true(b[t].stop == BTF_LM_STOP_CONVERGED || b[t].stop == BTF_LM_STOP_EXACT ||
                    b[t].stop == BTF_LM_STOP_MAX_ITER || b[t].stop == BTF_LM_STOP_LAMBDA);
        ca[t] = chi2_of(a[t].params, y + t * (size_t)s.count, &s);
        cb[t] = chi2_of(p, y + t * (size_t)s.count, &s);
        if (cb[t] > 1.01 * ca[t] + 1e-12)
            worse++;
        it_a += a[t].iterations;
        it_b += b[t].iterations;
    }
    /* the bar: at most 0.1% of fits more than 1% above the reference */
    assert_true(worse <= n / 1000);
    qsort(ca, n, sizeof *ca, cmp_double);
    qsort(cb, n, sizeof *cb, cmp_double);
    assert_true(cb[n / 2] <= ca[n / 2] * 1.0001);
    /* the float fitter must not buy its accuracy with many more trials */
    assert_true(it_b <= 1.2 * it_a);
    free(a);
    free(b);
    free(ca);
    free(cb);
    free(y);
    btf_sampling_free(&s);
}

static void test_generic_ordinary(void **state) {
    (void)state;
    compare_with_scalar(BTF__LMB_ISA_GENERIC, 0, 0.01);
}

static void test_generic_grazing(void **state) {
    (void)state;
    compare_with_scalar(BTF__LMB_ISA_GENERIC, 1, 0.01);
    compare_with_scalar(BTF__LMB_ISA_GENERIC, 1, 0.03);
}

/* Every SIMD kernel this CPU runs against the scalar fitter; the ones it
 * cannot run must be refused, not crash. */
static void test_simd_ordinary_and_grazing(void **state) {
    (void)state;
    static const btf__lmb_isa isas[] = {BTF__LMB_ISA_AVX2, BTF__LMB_ISA_AVX512};
    int ran = 0;
    for (size_t k = 0; k < sizeof isas / sizeof isas[0]; k++) {
        btf_sampling s;
        btf__lm_batch *bf = NULL;
        btf_error err = {0};
        assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
        btf_result r = btf__lm_batch_create(s.dirs, s.count, NULL, isas[k], NULL, &bf, &err);
        btf__lm_batch_destroy(bf);
        btf_sampling_free(&s);
        if (r != BTF_OK) {
            assert_int_equal(r, BTF_ERROR_UNSUPPORTED);
            assert_non_null(strstr(err.message, "lacks"));
            /* the best ISA is one this CPU runs */
            assert_true(btf__lmb_isa_best() != isas[k]);
            continue;
        }
        compare_with_scalar(isas[k], 0, 0.01);
        compare_with_scalar(isas[k], 1, 0.01);
        compare_with_scalar(isas[k], 1, 0.03);
        compare_with_scalar(isas[k], 0, 0.002);
        ran++;
    }
    if (!ran)
        skip();
}

/* A texel's result depends on its samples only: not on the batch, the lane,
 * its neighbours or how a caller splits the work. */
static void test_independent_of_batching(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    const size_t n = 2500; /* more than one internal block of 1024 */
    float *y = make_fits(&s, n, 0, 0.02, 5);
    /* a few black and negative texels among them */
    for (int i = 0; i < s.count; i++) {
        y[17 * (size_t)s.count + (size_t)i] = 0.0f;
        y[1500 * (size_t)s.count + (size_t)i] = -0.01f;
    }
    btf_lafortune_fit *a = calloc(n, sizeof *a), *b = calloc(n, sizeof *b);
    assert_true(a && b);
    btf__lm_batch *bf;
    assert_int_equal(
        btf__lm_batch_create(s.dirs, s.count, NULL, BTF__LMB_ISA_AUTO, NULL, &bf, NULL), BTF_OK);
    assert_int_equal(btf__lm_batch_fit(bf, y, (size_t)s.count, n, a, NULL), BTF_OK);
    size_t at = 0, step = 1;
    while (at < n) {
        size_t k = step < n - at ? step : n - at;
        assert_int_equal(
            btf__lm_batch_fit(bf, y + at * (size_t)s.count, (size_t)s.count, k, b + at, NULL),
            BTF_OK);
        at += k;
        step = step * 3 + 1;
    }
    /* and the same texels in reverse order */
    float *yr = malloc(n * (size_t)s.count * sizeof(float));
    btf_lafortune_fit *c = calloc(n, sizeof *c);
    assert_true(yr && c);
    for (size_t t = 0; t < n; t++)
        memcpy(yr + t * (size_t)s.count, y + (n - 1 - t) * (size_t)s.count,
               sizeof(float) * (size_t)s.count);
    assert_int_equal(btf__lm_batch_fit(bf, yr, (size_t)s.count, n, c, NULL), BTF_OK);
    for (size_t t = 0; t < n; t++) {
        assert_memory_equal(a[t].params, b[t].params, sizeof a[t].params);
        assert_memory_equal(a[t].params, c[n - 1 - t].params, sizeof a[t].params);
        assert_int_equal(a[t].iterations, b[t].iterations);
        assert_int_equal(a[t].stop, c[n - 1 - t].stop);
    }
    assert_int_equal(a[17].stop, BTF_LM_STOP_TRIVIAL);
    assert_int_equal(a[1500].stop, BTF_LM_STOP_TRIVIAL);
    assert_true(a[17].params[0] == 0.0f && a[17].params[3] == 1.0f);
    btf__lm_batch_destroy(bf);
    free(a);
    free(b);
    free(c);
    free(y);
    free(yr);
    btf_sampling_free(&s);
}

static void test_exact_data(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    const size_t n = 400;
    float *y = make_fits(&s, n, 0, 0.0, 9);
    btf_lafortune_fit *a = calloc(n, sizeof *a);
    assert_non_null(a);
    btf__lm_batch *bf;
    assert_int_equal(
        btf__lm_batch_create(s.dirs, s.count, NULL, BTF__LMB_ISA_AUTO, NULL, &bf, NULL), BTF_OK);
    assert_int_equal(btf__lm_batch_fit(bf, y, (size_t)s.count, n, a, NULL), BTF_OK);
    size_t good = 0;
    for (size_t t = 0; t < n; t++) {
        const float *yt = y + t * (size_t)s.count;
        double yy = 0.0;
        for (int i = 0; i < s.count; i++)
            yy += (double)yt[i] * yt[i];
        /* noiseless: the residual is at float precision of the data */
        good += chi2_of(a[t].params, yt, &s) <= 1e-8 * yy;
    }
    assert_true(good >= n * 99 / 100);
    btf__lm_batch_destroy(bf);
    free(a);
    free(y);
    btf_sampling_free(&s);
}

static void test_bad_input(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    float *y = make_fits(&s, 20, 0, 0.01, 3);
    y[13 * (size_t)s.count + 5] = NAN;
    btf_lafortune_fit out[20];
    btf__lm_batch *bf;
    btf_error err = {0};
    assert_int_equal(
        btf__lm_batch_create(s.dirs, s.count, NULL, BTF__LMB_ISA_AUTO, NULL, &bf, &err), BTF_OK);
    assert_int_equal(btf__lm_batch_fit(bf, y, (size_t)s.count, 20, out, &err), BTF_ERROR_BAD_VALUE);
    assert_non_null(strstr(err.message, "sample 5 is NaN"));
    y[13 * (size_t)s.count + 5] = -INFINITY;
    assert_int_equal(btf__lm_batch_fit(bf, y, (size_t)s.count, 20, out, &err), BTF_ERROR_BAD_VALUE);
    assert_non_null(strstr(err.message, "infinite"));
    assert_int_equal(btf__lm_batch_fit(bf, y, (size_t)s.count, 0, out, &err), BTF_OK);
    btf__lm_batch_destroy(bf);
    /* fewer directions than the 4 free parameters of a lobe */
    bf = NULL;
    assert_int_equal(btf__lm_batch_create(s.dirs, 3, NULL, BTF__LMB_ISA_AUTO, NULL, &bf, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_null(bf);
    free(y);
    btf_sampling_free(&s);
}

static void test_eval_matches_reference(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2014, NULL, &s, NULL), BTF_OK);
    uint64_t seed = 11;
    /* every kernel this CPU runs */
    const int isas[3] = {BTF__LMB_ISA_GENERIC, BTF__LMB_ISA_AVX2, BTF__LMB_ISA_AVX512};
    for (int k = 0; k < 3; k++) {
        btf__lm_batch *bf;
        btf_result r =
            btf__lm_batch_create(s.dirs, s.count, NULL, (btf__lmb_isa)isas[k], NULL, &bf, NULL);
        if (r != BTF_OK) { /* a kernel this CPU lacks; the portable one always runs */
            assert_int_equal(r, BTF_ERROR_UNSUPPORTED);
            assert_int_not_equal(isas[k], BTF__LMB_ISA_GENERIC);
            continue;
        }
        float p[5 * 50], out[151 * 50];
        for (int t = 0; t < 50; t++) {
            double th = 80.0 * urand(&seed) * PI / 180.0, ph = 2.0 * PI * urand(&seed);
            float *q = p + 5 * t;
            q[0] = (float)(0.1 + urand(&seed));
            q[1] = (float)(sin(th) * cos(ph));
            q[2] = (float)(sin(th) * sin(ph));
            q[3] = (float)cos(th);
            q[4] = (float)(0.5 + 300.0 * urand(&seed) * urand(&seed));
        }
        btf__lm_batch_eval(bf, p, 5, 50, out, (size_t)s.count);
        for (int t = 0; t < 50; t++)
            for (int i = 0; i < s.count; i++) {
                const btf_direction *u = &s.dirs[i];
                float want = btf_lafortune_eval(p + 5 * t, 1, u->x, u->y, u->z);
                float got = out[t * s.count + i];
                /* an error e in ln c is one of n ln c e in the value, and a
                 * rounding of the dot product c (FMA or not, about 2^-24 of
                 * its unit-sized terms) one of n 2^-24 / c */
                double c = (double)p[5 * t + 1] * u->x + (double)p[5 * t + 2] * u->y +
                           (double)p[5 * t + 3] * u->z;
                if (fabs(c) < 1e-6)
                    continue; /* the terminator: the sign of c is within rounding */
                double arg = c > 0.0 ? fabs(p[5 * t + 4] * log(c)) : 0.0;
                double tol = 1e-6 + 2e-7 * arg + 1.2e-7 * p[5 * t + 4] / fabs(c);
                assert_true(fabs((double)got - want) <= tol * fabs(want) + 1e-37);
            }
        btf__lm_batch_destroy(bf);
    }
    btf_sampling_free(&s);
}

/* n texels of three channels, one lobe shape and a colour each (rho per
 * channel 0.05 to 1.05, one channel of every eighth texel black), noise
 * relative to the channel's rho: y[(t * 3 + c) * count + i]. */
static float *make_rgb_fits(const btf_sampling *s, size_t n, int grazing, double noise,
                            uint64_t seed) {
    float *y = malloc(n * 3 * (size_t)s->count * sizeof(float));
    assert_non_null(y);
    for (size_t t = 0; t < n; t++) {
        double th, ne;
        if (grazing) {
            th = (65.0 + 10.0 * urand(&seed)) * PI / 180.0;
            ne = 30.0 + 20.0 * urand(&seed);
        } else {
            th = 60.0 * urand(&seed) * PI / 180.0;
            ne = 0.7 + pow(10.0, 2.0 * urand(&seed));
        }
        double ph = 2.0 * PI * urand(&seed);
        double d[3] = {sin(th) * cos(ph), sin(th) * sin(ph), cos(th)};
        for (int c = 0; c < 3; c++) {
            double rho = (t % 8 == 3 && c == 2) ? 0.0 : 0.05 + urand(&seed);
            for (int i = 0; i < s->count; i++) {
                const btf_direction *u = &s->dirs[i];
                double cs = d[0] * u->x + d[1] * u->y + d[2] * u->z;
                double v = cs > 0.0 ? rho * pow(cs, ne) : 0.0;
                y[(t * 3 + (size_t)c) * (size_t)s->count + (size_t)i] =
                    (float)(v + noise * (rho + 0.05) * gauss(&seed));
            }
        }
    }
    return y;
}

/* Every channel of fit o (one lobe) on a dense grid of the upper hemisphere
 * (and at the lobe's own direction, its peak): at most rho_bound times the
 * channel's brightest sample. */
static void assert_lobe_bounded(const float *p, const float *y, int count, double rho_bound) {
    double ymax = 0.0;
    for (int i = 0; i < count; i++)
        ymax = y[i] > ymax ? y[i] : ymax;
    assert_true(p[3] >= 0.0f);
    double peak = btf_lafortune_eval(p, 1, p[1], p[2], p[3]);
    for (int a = 0; a <= 45; a++)
        for (int b = 0; b < 90; b++) {
            double th = 0.5 * PI * a / 45.0, ph = 2.0 * PI * b / 90.0;
            double v = btf_lafortune_eval(p, 1, (float)(sin(th) * cos(ph)),
                                          (float)(sin(th) * sin(ph)), (float)cos(th));
            peak = v > peak ? v : peak;
        }
    /* to float rounding: a unit direction in float is 1 within a few 2^-24,
     * which the exponent raises to n times that at the peak */
    if (!(peak <= rho_bound * ymax * (1.0 + 1e-6 + 5e-7 * p[4]) + 1e-30))
        fail_msg("peak %g, bound %g x brightest %g; lobe %g (%g %g %g) n %g", peak, rho_bound, ymax,
                 p[0], p[1], p[2], p[3], p[4]);
}

static void assert_bounded(const btf_lafortune_fit *o, const float *y, int count,
                           double rho_bound) {
    assert_lobe_bounded(o->params, y, count, rho_bound);
}

/* The shared lobe shape: the batched fitter against the scalar one on the
 * same coloured texels (joint chi-square within 1% for all but 0.1%), one
 * direction and exponent in all three channels, every lobe bounded. */
static void compare_shared_with_scalar(btf__lmb_isa isa, int grazing, double noise) {
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    const size_t n = 1000, nl = (size_t)s.count;
    float *y = make_rgb_fits(&s, n, grazing, noise, 91 + (uint64_t)grazing);
    btf_lafortune_fit *a = calloc(3 * n, sizeof *a), *b = calloc(3 * n, sizeof *b);
    assert_true(a && b);
    btf_lafortune_fitter *f;
    btf_lafortune_fitter_info fi = {
        .dirs = s.dirs, .n_dirs = s.count, .lobes = 1, .shape = BTF_LOBE_SHAPE_SHARED};
    assert_int_equal(btf_lafortune_fitter_create(&fi, &f, NULL), BTF_OK);
    /* the per-channel entry point refuses a shared fitter */
    btf_error err = {0};
    assert_int_equal(btf_lafortune_fitter_fit(f, y, a, &err), BTF_ERROR_INVALID_ARGUMENT);
    for (size_t t = 0; t < n; t++)
        assert_int_equal(btf_lafortune_fitter_fit_rgb(f, y + t * 3 * nl, &a[3 * t], NULL), BTF_OK);
    btf_lafortune_fitter_destroy(f);
    btf__lm_batch *bf;
    assert_int_equal(btf__lm_batch_create_shape(s.dirs, s.count, NULL, BTF_LOBE_SHAPE_SHARED, isa,
                                                NULL, &bf, &err),
                     BTF_OK);
    assert_int_equal(btf__lm_batch_fit(bf, y, 3 * nl, n, b, &err), BTF_OK);
    btf__lm_batch_destroy(bf);
    size_t worse = 0;
    for (size_t t = 0; t < n; t++) {
        double ca = 0.0, cb = 0.0;
        for (int c = 0; c < 3; c++) {
            const btf_lafortune_fit *o = &b[3 * t + (size_t)c];
            const float *p = o->params, *p0 = b[3 * t].params;
            const float *yc = y + (t * 3 + (size_t)c) * nl;
            assert_true(isfinite(p[0]) && p[0] >= 0.0f);
            assert_float_equal(p[1] * p[1] + p[2] * p[2] + p[3] * p[3], 1.0, 1e-5);
            /* one shape: the same direction and exponent bits in every channel */
            assert_true(p[1] == p0[1] && p[2] == p0[2] && p[3] == p0[3] && p[4] == p0[4]);
            assert_true(a[3 * t + (size_t)c].params[1] == a[3 * t].params[1] &&
                        a[3 * t + (size_t)c].params[4] == a[3 * t].params[4]);
            assert_int_equal(o->iterations, b[3 * t].iterations);
            assert_bounded(o, yc, s.count, BTF_LM_DEFAULT_RHO_BOUND);
            assert_bounded(&a[3 * t + (size_t)c], yc, s.count, BTF_LM_DEFAULT_RHO_BOUND);
            ca += chi2_of(a[3 * t + (size_t)c].params, yc, &s);
            cb += chi2_of(p, yc, &s);
        }
        if (cb > 1.01 * ca + 1e-12)
            worse++;
    }
    assert_true(worse <= n / 1000);
    free(a);
    free(b);
    free(y);
    btf_sampling_free(&s);
}

static void test_shared_shape(void **state) {
    (void)state;
    static const btf__lmb_isa isas[] = {BTF__LMB_ISA_GENERIC, BTF__LMB_ISA_AVX2,
                                        BTF__LMB_ISA_AVX512};
    for (size_t k = 0; k < sizeof isas / sizeof isas[0]; k++) {
        btf__lm_batch *bf = NULL;
        btf_sampling s;
        assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
        btf_result r = btf__lm_batch_create_shape(s.dirs, s.count, NULL, BTF_LOBE_SHAPE_SHARED,
                                                  isas[k], NULL, &bf, NULL);
        btf__lm_batch_destroy(bf);
        btf_sampling_free(&s);
        if (r != BTF_OK)
            continue; /* refused on this CPU: test_simd_ordinary_and_grazing checks how */
        compare_shared_with_scalar(isas[k], 0, 0.01);
        if (isas[k] == BTF__LMB_ISA_GENERIC || isas[k] == btf__lmb_isa_best())
            compare_shared_with_scalar(isas[k], 1, 0.03);
    }
}

/* n texels (3 channels) of narrow lobes between two neighbouring lights, or
 * below the horizon, plus floor * max(u_z, 0)^2 in every other texel. */
static float *make_hidden_peaks(const btf_sampling *s, size_t n, uint64_t seed, double floor) {
    const size_t nl = (size_t)s->count;
    float *y = malloc(n * 3 * nl * sizeof(float));
    assert_non_null(y);
    for (size_t t = 0; t < n; t++) {
        int i = (int)(urand(&seed) * (double)(s->count - 1));
        const btf_direction *u = &s->dirs[i], *w = &s->dirs[(i + 1) % s->count];
        double d[3] = {u->x + w->x, u->y + w->y, u->z + w->z - (t % 4 == 0 ? 0.8 : 0.0)};
        double len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        double ne = 200.0 + 300.0 * urand(&seed);
        for (int c = 0; c < 3; c++)
            for (int k = 0; k < s->count; k++) {
                const btf_direction *v = &s->dirs[k];
                double cs = (d[0] * v->x + d[1] * v->y + d[2] * v->z) / len;
                double val = cs > 0.0 ? 1e4 * (1 + c) * pow(cs, ne) : 0.0;
                if (t % 2 && v->z > 0.0)
                    val += floor * v->z * v->z;
                y[(t * 3 + (size_t)c) * nl + (size_t)k] = (float)(val + 1e-3 * gauss(&seed));
            }
    }
    return y;
}

/* Lobes whose peak lies between the lights: narrow lobes pointing half-way
 * between measured directions, seen only on their flanks. Unbounded, the
 * least squares can put any height on the unseen peak; bounded, no fitted
 * lobe of either shape or fitter exceeds rho_bound times the brightest
 * sample anywhere on the hemisphere, on a dense grid of directions. */
static void test_hidden_peaks_bounded(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    const size_t n = 400, nl = (size_t)s.count;
    float *y = make_hidden_peaks(&s, n, 1234, 0.0);
    btf_lafortune_fit *o = calloc(3 * n, sizeof *o);
    assert_non_null(o);
    for (int shape = 0; shape < 2; shape++) {
        btf__lm_batch *bf;
        assert_int_equal(btf__lm_batch_create_shape(s.dirs, s.count, NULL, (btf_lobe_shape)shape,
                                                    BTF__LMB_ISA_AUTO, NULL, &bf, NULL),
                         BTF_OK);
        if (shape == BTF_LOBE_SHAPE_SHARED)
            assert_int_equal(btf__lm_batch_fit(bf, y, 3 * nl, n, o, NULL), BTF_OK);
        else
            assert_int_equal(btf__lm_batch_fit(bf, y, nl, 3 * n, o, NULL), BTF_OK);
        btf__lm_batch_destroy(bf);
        for (size_t k = 0; k < 3 * n; k++)
            assert_bounded(&o[k], y + k * nl, s.count, BTF_LM_DEFAULT_RHO_BOUND);
        /* the scalar fitters, with a bound of 1 */
        btf_lm_settings lm = {.rho_bound = 1.0};
        btf_lafortune_fitter_info fi = {.dirs = s.dirs,
                                        .n_dirs = s.count,
                                        .lobes = 1,
                                        .settings = &lm,
                                        .shape = (btf_lobe_shape)shape};
        btf_lafortune_fitter *f;
        assert_int_equal(btf_lafortune_fitter_create(&fi, &f, NULL), BTF_OK);
        for (size_t t = 0; t < n; t++) {
            if (shape == BTF_LOBE_SHAPE_SHARED)
                assert_int_equal(btf_lafortune_fitter_fit_rgb(f, y + t * 3 * nl, &o[3 * t], NULL),
                                 BTF_OK);
            else
                for (int c = 0; c < 3; c++)
                    assert_int_equal(btf_lafortune_fitter_fit(f, y + (t * 3 + (size_t)c) * nl,
                                                              &o[3 * t + (size_t)c], NULL),
                                     BTF_OK);
        }
        btf_lafortune_fitter_destroy(f);
        for (size_t k = 0; k < 3 * n; k++)
            assert_bounded(&o[k], y + k * nl, s.count, 1.0);
    }
    free(o);
    free(y);
    btf_sampling_free(&s);
}

/* ---- one shared lobe + the diffuse term k_c max(u_z, 0)^E (btf__lm_batch_set_diffuse) ---- */

#define DIFF_E 2.0

/* n texels of y_c = rho_c max(d . u, 0)^n + k_c max(u_z, 0)^E over the
 * UBO2003 lights, the lobe narrow enough (n 8 to 100) to be told from the
 * diffuse term; kind 0 both terms, 1 the diffuse term alone, 2 the lobe
 * alone. The true parameters (2 lobes per channel) into truth. */
static float *make_diffuse_fits(const btf_sampling *s, size_t n, int kind, uint64_t seed,
                                float *truth) {
    const size_t nl = (size_t)s->count;
    float *y = malloc(n * 3 * nl * sizeof(float));
    assert_non_null(y);
    for (size_t t = 0; t < n; t++) {
        double th = 50.0 * urand(&seed) * PI / 180.0, ph = 2.0 * PI * urand(&seed);
        double ne = 8.0 + 92.0 * urand(&seed);
        double d[3] = {sin(th) * cos(ph), sin(th) * sin(ph), cos(th)};
        for (int c = 0; c < 3; c++) {
            double rho = kind == 1 ? 0.0 : 0.2 + urand(&seed);
            double k = kind == 2 ? 0.0 : 0.05 + 0.5 * urand(&seed);
            float *p = truth + (t * 3 + (size_t)c) * 10;
            const float pt[10] = {(float)rho, (float)d[0], (float)d[1], (float)d[2], (float)ne,
                                  (float)k,   0.0f,        0.0f,        1.0f,        (float)DIFF_E};
            memcpy(p, pt, sizeof pt);
            for (size_t i = 0; i < nl; i++) {
                const btf_direction *u = &s->dirs[i];
                y[(t * 3 + (size_t)c) * nl + i] = btf_lafortune_eval(p, 2, u->x, u->y, u->z);
            }
        }
    }
    return y;
}

static btf__lm_batch *diffuse_batch(const btf_sampling *s, btf__lmb_isa isa) {
    btf__lm_batch *bf = NULL;
    btf_error err = {0};
    if (btf__lm_batch_create_shape(s->dirs, s->count, NULL, BTF_LOBE_SHAPE_SHARED, isa, NULL, &bf,
                                   &err) != BTF_OK)
        return NULL;
    assert_int_equal(btf__lm_batch_set_diffuse(bf, DIFF_E, &err), BTF_OK);
    return bf;
}

static double chi2_of2(const float *p, const float *y, const btf_sampling *s) {
    double chi2 = 0.0;
    for (int i = 0; i < s->count; i++) {
        const btf_direction *u = &s->dirs[i];
        double e = (double)btf_lafortune_eval(p, 2, u->x, u->y, u->z) - y[i];
        chi2 += e * e;
    }
    return chi2;
}

/* The stored layout of a diffuse fit: 2 lobes, the second (k, 0, 0, 1, E),
 * k in the bound, one shape in all three channels. */
static void assert_diffuse_layout(const btf_lafortune_fit *o, const float *y, int count) {
    /* the joint fit lowers the chi-square summed over the channels */
    assert_true(o[0].chi2_end + o[1].chi2_end + o[2].chi2_end <=
                (o[0].chi2_start + o[1].chi2_start + o[2].chi2_start) * (1.0 + 1e-6) + 1e-12);
    for (int c = 0; c < 3; c++) {
        const float *p = o[c].params;
        assert_int_equal(o[c].lobes, 2);
        assert_true(isfinite(p[0]) && p[0] >= 0.0f && isfinite(p[5]) && p[5] >= 0.0f);
        assert_true(p[6] == 0.0f && p[7] == 0.0f && p[8] == 1.0f && p[9] == (float)DIFF_E);
        assert_true(p[1] == o[0].params[1] && p[2] == o[0].params[2] && p[3] == o[0].params[3] &&
                    p[4] == o[0].params[4]);
        /* both terms within the bound, on the dense grid */
        assert_lobe_bounded(p, y + (size_t)c * (size_t)count, count, BTF_LM_DEFAULT_RHO_BOUND);
        assert_lobe_bounded(p + 5, y + (size_t)c * (size_t)count, count, BTF_LM_DEFAULT_RHO_BOUND);
    }
}

/* Noise-free lobe + diffuse texels: the fit recovers them (chi-square at the
 * noise floor of float for nearly all, the diffuse albedos within 2% of the
 * texel's albedo scale) with the generic kernels and the best ones. */
static void test_diffuse_recovers(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    const size_t n = 600, nl = (size_t)s.count;
    float *truth = malloc(n * 3 * 10 * sizeof(float));
    assert_non_null(truth);
    float *y = make_diffuse_fits(&s, n, 0, 4321, truth);
    btf_lafortune_fit *o = calloc(3 * n, sizeof *o);
    assert_non_null(o);
    const btf__lmb_isa isas[] = {BTF__LMB_ISA_GENERIC, btf__lmb_isa_best()};
    for (int k = 0; k < 2; k++) {
        btf__lm_batch *bf = diffuse_batch(&s, isas[k]);
        assert_non_null(bf);
        assert_int_equal(btf__lm_batch_fit(bf, y, 3 * nl, n, o, NULL), BTF_OK);
        /* the evaluation adds the diffuse term */
        float v[3 * 200], packed[30];
        assert_true(nl <= 200);
        for (int c = 0; c < 3; c++)
            memcpy(packed + 10 * c, o[c].params, 10 * sizeof(float));
        btf__lm_batch_eval(bf, packed, 10, 3, v, nl);
        for (int c = 0; c < 3; c++)
            for (size_t i = 0; i < nl; i++) {
                const btf_direction *u = &s.dirs[i];
                double ref = btf_lafortune_eval(o[c].params, 2, u->x, u->y, u->z);
                assert_float_equal(v[(size_t)c * nl + i], ref, 1e-5 * (1.0 + fabs(ref)));
            }
        btf__lm_batch_destroy(bf);
        size_t good = 0;
        for (size_t t = 0; t < n; t++) {
            assert_diffuse_layout(&o[3 * t], y + t * 3 * nl, s.count);
            int ok = 1;
            for (int c = 0; c < 3; c++) {
                const float *p = o[3 * t + (size_t)c].params;
                const float *pt = truth + (t * 3 + (size_t)c) * 10;
                const float *yc = y + (t * 3 + (size_t)c) * nl;
                double yy = 0.0;
                for (size_t i = 0; i < nl; i++)
                    yy += (double)yc[i] * yc[i];
                ok &= chi2_of2(p, yc, &s) <= 1e-6 * yy;
                ok &= fabs(p[5] - pt[5]) <= 0.02 * (pt[0] + pt[5]);
                ok &= fabs(p[0] - pt[0]) <= 0.02 * (pt[0] + pt[5]);
            }
            good += ok;
        }
        if (good < n * 97 / 100)
            fail_msg("%s: %zu of %zu texels recovered", btf__lmb_isa_name(isas[k]), good, n);
    }
    free(o);
    free(y);
    free(truth);
    btf_sampling_free(&s);
}

/* The public face: btf_lafortune_batch_info.diffuse gives the same fits as
 * btf__lm_batch_set_diffuse, bit for bit; 0 the lobe alone; a per-channel
 * shape or an exponent outside [0, 500] is refused, naming the term. */
static void test_diffuse_public_api(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    const size_t n = 40, nl = (size_t)s.count;
    float *truth = malloc(n * 3 * 10 * sizeof(float));
    assert_non_null(truth);
    float *y = make_diffuse_fits(&s, n, 0, 777, truth);
    btf_lafortune_fit *o = calloc(3 * n, sizeof *o), *ref = calloc(3 * n, sizeof *ref);
    assert_non_null(o);
    assert_non_null(ref);
    btf__lm_batch *bf = diffuse_batch(&s, BTF__LMB_ISA_AUTO);
    assert_non_null(bf);
    assert_int_equal(btf__lm_batch_fit(bf, y, 3 * nl, n, ref, NULL), BTF_OK);
    btf__lm_batch_destroy(bf);
    btf_lafortune_batch_info bi = {
        .dirs = s.dirs, .n_dirs = s.count, .shape = BTF_LOBE_SHAPE_SHARED, .diffuse = DIFF_E};
    btf_lafortune_batch *b = NULL;
    btf_error err = {0};
    assert_int_equal(btf_lafortune_batch_create(&bi, &b, &err), BTF_OK);
    assert_int_equal(btf_lafortune_batch_fit(b, y, 3 * nl, n, o, &err), BTF_OK);
    btf_lafortune_batch_destroy(b);
    for (size_t t = 0; t < 3 * n; t++) {
        assert_int_equal(o[t].lobes, 2);
        assert_memory_equal(o[t].params, ref[t].params, 10 * sizeof(float));
        assert_int_equal(o[t].iterations, ref[t].iterations);
    }
    /* 0: the shared lobe alone */
    bi.diffuse = 0.0;
    assert_int_equal(btf_lafortune_batch_create(&bi, &b, &err), BTF_OK);
    assert_int_equal(btf_lafortune_batch_fit(b, y, 3 * nl, n, o, &err), BTF_OK);
    btf_lafortune_batch_destroy(b);
    for (size_t t = 0; t < 3 * n; t++)
        assert_int_equal(o[t].lobes, 1);
    const double bad[] = {-1.0, NAN, 501.0};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        bi.diffuse = bad[k];
        b = (btf_lafortune_batch *)&bi; /* must be reset to NULL */
        assert_int_equal(btf_lafortune_batch_create(&bi, &b, &err), BTF_ERROR_INVALID_ARGUMENT);
        assert_null(b);
        assert_non_null(strstr(err.message, "diffuse"));
    }
    bi.diffuse = DIFF_E;
    bi.shape = BTF_LOBE_SHAPE_PER_CHANNEL;
    assert_int_equal(btf_lafortune_batch_create(&bi, &b, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_null(b);
    assert_non_null(strstr(err.message, "diffuse"));
    free(ref);
    free(o);
    free(y);
    free(truth);
    btf_sampling_free(&s);
}

/* The edges: zero texels (trivial, all albedos 0), constant texels, a diffuse
 * term alone (recovered with the lobe's albedos at 0 or negligible), a lobe
 * alone (k at 0 or negligible); every result finite and bounded. */
static void test_diffuse_edges(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    const size_t n = 64, nl = (size_t)s.count;
    btf_lafortune_fit *o = calloc(3 * n, sizeof *o);
    float *truth = malloc(n * 3 * 10 * sizeof(float));
    assert_true(o && truth);
    btf__lm_batch *bf = diffuse_batch(&s, BTF__LMB_ISA_AUTO);
    assert_non_null(bf);

    /* zero and constant texels */
    float *y = calloc(n * 3 * nl, sizeof(float));
    assert_non_null(y);
    for (size_t t = n / 2; t < n; t++)
        for (size_t i = 0; i < 3 * nl; i++)
            y[t * 3 * nl + i] = 0.25f * (float)(1 + t % 3);
    assert_int_equal(btf__lm_batch_fit(bf, y, 3 * nl, n, o, NULL), BTF_OK);
    for (size_t t = 0; t < n; t++) {
        assert_diffuse_layout(&o[3 * t], y + t * 3 * nl, s.count);
        if (t < n / 2) {
            for (int c = 0; c < 3; c++) {
                assert_int_equal(o[3 * t + (size_t)c].stop, BTF_LM_STOP_TRIVIAL);
                assert_true(o[3 * t + (size_t)c].params[0] == 0.0f &&
                            o[3 * t + (size_t)c].params[5] == 0.0f);
            }
        } else {
            /* a constant is no lobe + diffuse term (the flattest lobe, n = 0.5,
             * falls to a third at the lowest lights), but the fit explains
             * 90% of it */
            for (int c = 0; c < 3; c++) {
                const double v = y[t * 3 * nl], e2 = o[3 * t + (size_t)c].chi2_end;
                assert_true(e2 <= 0.1 * (double)nl * v * v);
            }
        }
    }
    free(y);

    for (int kind = 1; kind <= 2; kind++) {
        y = make_diffuse_fits(&s, n, kind, 99 + (uint64_t)kind, truth);
        assert_int_equal(btf__lm_batch_fit(bf, y, 3 * nl, n, o, NULL), BTF_OK);
        size_t exact = 0;
        for (size_t t = 0; t < n; t++) {
            assert_diffuse_layout(&o[3 * t], y + t * 3 * nl, s.count);
            for (int c = 0; c < 3; c++) {
                const float *p = o[3 * t + (size_t)c].params;
                const float *pt = truth + (t * 3 + (size_t)c) * 10;
                const float *yc = y + (t * 3 + (size_t)c) * nl;
                double yy = 0.0;
                for (size_t i = 0; i < nl; i++)
                    yy += (double)yc[i] * yc[i];
                const double chi2 = chi2_of2(p, yc, &s);
                /* narrow lobes seen between the lights converge a few times
                 * in 64 short of exact (as the lobe alone does) */
                if (!(chi2 <= 1e-3 * yy))
                    fail_msg("kind %d texel %zu channel %d: chi2 %g of %g", kind, t, c, chi2, yy);
                exact += chi2 <= 1e-6 * yy;
                if (kind == 1) /* the diffuse term alone: k recovered */
                    assert_float_equal(p[5], pt[5], 0.01 * pt[5]);
                else /* the lobe alone: no diffuse term to speak of */
                    assert_true(p[5] <= 0.01 * pt[0]);
            }
        }
        assert_true(exact >= 3 * n * 9 / 10);
        free(y);
    }
    btf__lm_batch_destroy(bf);

    /* the term needs the shared shape and a sane exponent */
    btf_error err = {0};
    assert_int_equal(
        btf__lm_batch_create(s.dirs, s.count, NULL, BTF__LMB_ISA_AUTO, NULL, &bf, &err), BTF_OK);
    assert_int_equal(btf__lm_batch_set_diffuse(bf, DIFF_E, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "shared"));
    btf__lm_batch_destroy(bf);
    bf = diffuse_batch(&s, BTF__LMB_ISA_AUTO);
    assert_int_equal(btf__lm_batch_set_diffuse(bf, -1.0, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_int_equal(btf__lm_batch_set_diffuse(bf, NAN, &err), BTF_ERROR_INVALID_ARGUMENT);
    btf__lm_batch_destroy(bf);
    free(truth);
    free(o);
    btf_sampling_free(&s);
}

/* The hidden peaks of test_hidden_peaks_bounded with the diffuse term: the
 * lobe and the term each stay within rho_bound times the brightest sample on
 * the dense grid of the hemisphere. */
static void test_diffuse_bounded(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    const size_t n = 200, nl = (size_t)s.count;
    /* and a faint diffuse floor in half of them */
    float *y = make_hidden_peaks(&s, n, 777, 0.1);
    btf_lafortune_fit *o = calloc(3 * n, sizeof *o);
    assert_non_null(o);
    btf__lm_batch *bf = diffuse_batch(&s, BTF__LMB_ISA_AUTO);
    assert_non_null(bf);
    assert_int_equal(btf__lm_batch_fit(bf, y, 3 * nl, n, o, NULL), BTF_OK);
    btf__lm_batch_destroy(bf);
    for (size_t t = 0; t < n; t++)
        assert_diffuse_layout(&o[3 * t], y + t * 3 * nl, s.count);
    free(o);
    free(y);
    btf_sampling_free(&s);
}

static void fit_view_material(const btf_sampling *views, int lobes, btf_model_kind model,
                              btf_material *m) {
    btf_material_create_info ci = {.model = model,
                                   .lobes = lobes,
                                   .width = 16,
                                   .height = 16,
                                   .lobe_shape = BTF_LOBE_SHAPE_SHARED,
                                   .views = views,
                                   .lights = views};
    assert_int_equal(btf_material_create(&ci, m, NULL), BTF_OK);
}

/* btf_fit_view with the diffuse term: a 2-lobe shared material fitted as one
 * lobe + the term (the second lobe of every texel and channel (k, 0, 0, 1,
 * E)), no worse than the lobe alone, the same for any thread count; refused
 * on a material it does not fit. */
static void test_diffuse_fit_view(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    btf_view_data d;
    btf_test_lobe_view(&d, &s, 5, 16, 16, 4242, 0);
    d.view_dir = s.dirs[5];
    btf_material one, two[2];
    fit_view_material(&s, 1, BTF_MODEL_LAFORTUNE, &one);
    btf_fit_view_info fi = {
        .data = &d, .material = &one, .view = 5, .model = BTF_MODEL_LAFORTUNE, .lobes = 1};
    btf_fit_view_stats st1, st2[2];
    btf_error err = {0};
    assert_int_equal(btf_fit_view(&fi, &st1, &err), BTF_OK);
    for (int k = 0; k < 2; k++) {
        fit_view_material(&s, 2, BTF_MODEL_LAFORTUNE, &two[k]);
        fi.material = &two[k];
        fi.lobes = 2;
        fi.diffuse = DIFF_E;
        fi.threads = 1 + 2 * k;
        if (btf_fit_view(&fi, &st2[k], &err) != BTF_OK)
            fail_msg("%s", err.message);
    }
    const size_t np = (size_t)16 * 16 * 3 * 10;
    assert_memory_equal(two[0].params[5], two[1].params[5], np * sizeof(float));
    for (size_t i = 0; i < np; i += 10) {
        const float *p = two[0].params[5] + i;
        assert_true(p[5] >= 0.0f && p[6] == 0.0f && p[7] == 0.0f && p[8] == 1.0f &&
                    p[9] == (float)DIFF_E);
    }
    /* in the least-squares sense the fit minimises (its MAE may be higher:
     * these texels have a lobe direction per channel) */
    assert_true(st2[0].rmse <= st1.rmse * 1.001);
    assert_true(st2[0].fits == st1.fits);

    /* refused: a 1-lobe material, a bad exponent, a linear model */
    fi.material = &one;
    fi.lobes = 1;
    assert_int_equal(btf_fit_view(&fi, NULL, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "diffuse"));
    fi.material = &two[0];
    fi.lobes = 2;
    fi.diffuse = -1.0;
    assert_int_equal(btf_fit_view(&fi, NULL, &err), BTF_ERROR_INVALID_ARGUMENT);
    fi.diffuse = 1e9;
    assert_int_equal(btf_fit_view(&fi, NULL, &err), BTF_ERROR_INVALID_ARGUMENT);
    btf_material ptm;
    fit_view_material(&s, 0, BTF_MODEL_PTM, &ptm);
    fi.material = &ptm;
    fi.model = BTF_MODEL_PTM;
    fi.lobes = 0;
    fi.diffuse = DIFF_E;
    assert_int_equal(btf_fit_view(&fi, NULL, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "diffuse"));
    btf_material_free(&ptm);
    btf_material_free(&one);
    btf_material_free(&two[0]);
    btf_material_free(&two[1]);
    free(d.light_dirs);
    free(d.samples);
    btf_sampling_free(&s);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_generic_ordinary),
        cmocka_unit_test(test_generic_grazing),
        cmocka_unit_test(test_simd_ordinary_and_grazing),
        cmocka_unit_test(test_independent_of_batching),
        cmocka_unit_test(test_exact_data),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_eval_matches_reference),
        cmocka_unit_test(test_shared_shape),
        cmocka_unit_test(test_hidden_peaks_bounded),
        cmocka_unit_test(test_diffuse_recovers),
        cmocka_unit_test(test_diffuse_public_api),
        cmocka_unit_test(test_diffuse_edges),
        cmocka_unit_test(test_diffuse_bounded),
        cmocka_unit_test(test_diffuse_fit_view),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
