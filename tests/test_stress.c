/* Randomized stress of the per-texel fit: adversarial texels (clean and noisy
 * lobes, grazing lobes, zeros, constants, spikes, saturation, huge dynamic
 * range, denormals, noise around zero, steps, two lobes) over several light
 * sets (UBO2003, one half-plane, duplicated, sparse). Every fit must return
 * finite parameters in their domain and a chi2 no worse than its start or
 * the zero model. 100k texels here; test_stress_long.c runs 10M (or
 * $BTF_STRESS_TEXELS). */
#include "btf/btf_model.h"
#include "test_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef BTF_STRESS_DEFAULT_COUNT
#define BTF_STRESS_DEFAULT_COUNT 100000
#endif

enum { MAX_DIRS = 162, N_SETS = 4, N_KINDS = 15 };

typedef struct light_set {
    btf_direction dirs[MAX_DIRS];
    int n;
    const char *name;
} light_set;

static void make_sets(light_set *sets) {
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    sets[0].n = 81;
    memcpy(sets[0].dirs, s.dirs, 81 * sizeof(btf_direction));
    sets[0].name = "ubo2003";
    sets[1].n = 0;
    for (int i = 0; i < 81; i++)
        if (s.dirs[i].x + 0.3f * s.dirs[i].y >= 0.0f)
            sets[1].dirs[sets[1].n++] = s.dirs[i];
    sets[1].name = "half-plane";
    sets[2].n = 162;
    for (int i = 0; i < 162; i++)
        sets[2].dirs[i] = s.dirs[i % 81];
    sets[2].name = "duplicated";
    sets[3].n = 9; /* sparse: barely more than two lobes' parameters */
    for (int i = 0; i < 9; i++)
        sets[3].dirs[i] = s.dirs[i * 9];
    sets[3].name = "sparse";
    btf_sampling_free(&s);
}

static void random_lobe(uint64_t *rng, float *p, int grazing) {
    double th = grazing ? 62.0 + 14.0 * rng_uniform(rng) : 85.0 * rng_uniform(rng);
    btf_direction d = btf_direction_from_angles((float)th, (float)(360.0 * rng_uniform(rng)));
    p[0] = (float)(0.01 + 2.0 * rng_uniform(rng));
    p[1] = d.x;
    p[2] = d.y;
    p[3] = d.z;
    p[4] = (float)(grazing ? 30.0 + 20.0 * rng_uniform(rng) : pow(10.0, 3.0 * rng_uniform(rng)));
}

static void make_texel(uint64_t *rng, int kind, const light_set *ls, float *y) {
    const int n = ls->n;
    float p[10];
    switch (kind) {
    case 0: /* clean lobe */
    case 1: /* noisy lobe */
    case 2: /* grazing, noisy */
        random_lobe(rng, p, kind == 2);
        for (int i = 0; i < n; i++) {
            y[i] = btf_lafortune_eval(p, 1, ls->dirs[i].x, ls->dirs[i].y, ls->dirs[i].z);
            if (kind)
                y[i] += (float)(0.03 * p[0] * rng_gauss(rng));
        }
        break;
    case 3:
        memset(y, 0, sizeof(float) * (size_t)n);
        break;
    case 4: {
        float c = (float)pow(10.0, -4.0 + 6.0 * rng_uniform(rng));
        for (int i = 0; i < n; i++)
            y[i] = c;
        break;
    }
    case 5: /* spikes */
        memset(y, 0, sizeof(float) * (size_t)n);
        for (int k = 0, m = 1 + (int)(rng_next(rng) % 3); k < m; k++)
            y[rng_next(rng) % (uint64_t)n] = (float)(0.1 + 10.0 * rng_uniform(rng));
        break;
    case 6: { /* saturated lobe */
        random_lobe(rng, p, 0);
        p[0] *= 5.0f;
        float cap = (float)(0.2 + 0.8 * rng_uniform(rng));
        for (int i = 0; i < n; i++) {
            float v = btf_lafortune_eval(p, 1, ls->dirs[i].x, ls->dirs[i].y, ls->dirs[i].z);
            y[i] = v > cap ? cap : v;
        }
        break;
    }
    case 7: /* 1e-6 .. 1e6 */
        for (int i = 0; i < n; i++)
            y[i] = (float)pow(10.0, -6.0 + 12.0 * rng_uniform(rng));
        break;
    case 8: /* noise around zero, half negative */
        for (int i = 0; i < n; i++)
            y[i] = (float)(0.01 * rng_gauss(rng));
        break;
    case 9: /* two lobes */
        random_lobe(rng, p, 0);
        random_lobe(rng, p + 5, rng_next(rng) & 1);
        for (int i = 0; i < n; i++)
            y[i] = btf_lafortune_eval(p, 2, ls->dirs[i].x, ls->dirs[i].y, ls->dirs[i].z);
        break;
    case 10: /* denormal and tiny values */
        for (int i = 0; i < n; i++)
            y[i] = (float)(1e-40 * rng_uniform(rng) + (i % 5 == 0 ? 1e-30 : 0.0));
        break;
    case 11: /* huge values */
        for (int i = 0; i < n; i++)
            y[i] = (float)(1e30 * rng_uniform(rng));
        break;
    case 12: /* alternating */
        for (int i = 0; i < n; i++)
            y[i] = (float)(i & 1);
        break;
    case 13: /* a step across the hemisphere */
        for (int i = 0; i < n; i++)
            y[i] = ls->dirs[i].x > 0.0f ? 1.0f : 0.0f;
        break;
    default: /* uniform noise */
        for (int i = 0; i < n; i++)
            y[i] = (float)rng_uniform(rng);
        break;
    }
}

static void run_stress(size_t count) {
    light_set *sets = malloc(sizeof(light_set) * N_SETS);
    make_sets(sets);
    btf_lafortune_fitter *fit1[N_SETS], *fit2[N_SETS];
    for (int k = 0; k < N_SETS; k++) {
        btf_lafortune_fitter_info fi = {.dirs = sets[k].dirs, .n_dirs = sets[k].n, .lobes = 1};
        assert_int_equal(btf_lafortune_fitter_create(&fi, &fit1[k], NULL), BTF_OK);
        fi.lobes = 2;
        assert_int_equal(btf_lafortune_fitter_create(&fi, &fit2[k], NULL), BTF_OK);
    }
    /* the linear baselines see the same texels */
    btf_linear_fitter *ptm[N_SETS], *hsh[N_SETS];
    for (int k = 0; k < N_SETS; k++) {
        assert_int_equal(
            btf_linear_fitter_create(BTF_MODEL_PTM, sets[k].dirs, sets[k].n, NULL, &ptm[k], NULL),
            BTF_OK);
        assert_int_equal(
            btf_linear_fitter_create(BTF_MODEL_HSH, sets[k].dirs, sets[k].n, NULL, &hsh[k], NULL),
            BTF_OK);
    }
    /* and the remap: "images" of REMAP_TEXELS texels, each texel's fitted
     * lobe at one light against its sample there */
    enum { REMAP_TEXELS = 512 };
    float remap_model[REMAP_TEXELS], remap_meas[REMAP_TEXELS];
    size_t remap_fill = 0, remap_images = 0;
    size_t stops[BTF_LM_STOP_COUNT] = {0}, capped[N_KINDS][N_SETS] = {{0}};
    uint64_t rng = 0x5eed;
    float y[MAX_DIRS];
    for (size_t t = 0; t < count; t++) {
        int set = (int)(rng_next(&rng) % N_SETS);
        int kind = (int)(rng_next(&rng) % N_KINDS);
        /* two lobes on a sixth of the texels: they cost several times one */
        int lobes = (rng_next(&rng) % 6) == 0 ? 2 : 1;
        const light_set *ls = &sets[set];
        make_texel(&rng, kind, ls, y);
        double yy = 0.0;
        for (int i = 0; i < ls->n; i++)
            yy += (double)y[i] * y[i];
        btf_lafortune_fit fit;
        btf_error err = {0};
        btf_result r = btf_lafortune_fitter_fit(lobes == 1 ? fit1[set] : fit2[set], y, &fit, &err);
        if (r != BTF_OK)
            fail_msg("texel %zu (kind %d, %s): %s", t, kind, ls->name, err.message);
        for (int k = 0; k < 5 * lobes; k++)
            if (!isfinite(fit.params[k]))
                fail_msg("texel %zu (kind %d, %s, %d lobes): parameter %d not finite", t, kind,
                         ls->name, lobes, k);
        for (int j = 0; j < lobes; j++) {
            const float *p = fit.params + 5 * j;
            double len = sqrt((double)p[1] * p[1] + (double)p[2] * p[2] + (double)p[3] * p[3]);
            if (!(p[0] >= 0.0f) || !(fabs(len - 1.0) < 1e-5) ||
                !(p[4] >= BTF_LM_DEFAULT_N_MIN * 0.999f && p[4] <= BTF_LM_DEFAULT_N_MAX * 1.001f))
                fail_msg("texel %zu (kind %d, %s): lobe %d out of its domain: rho %g |d| %g n %g",
                         t, kind, ls->name, j, p[0], len, p[4]);
        }
        if (!(isfinite(fit.chi2_end) && fit.chi2_end <= fit.chi2_start))
            fail_msg("texel %zu (kind %d, %s, %d lobes): chi2 %g, start %g", t, kind, ls->name,
                     lobes, fit.chi2_end, fit.chi2_start);
        if (!(fit.chi2_end <= yy * (1.0 + 1e-6) + 1e-300))
            fail_msg("texel %zu (kind %d, %s): chi2 %g worse than the zero model %g", t, kind,
                     ls->name, fit.chi2_end, yy);
        if (fit.stop <= BTF_LM_STOP_NONE || fit.stop >= BTF_LM_STOP_COUNT)
            fail_msg("texel %zu: stop reason %d", t, (int)fit.stop);
        stops[fit.stop]++;
        capped[kind][set] += fit.stop == BTF_LM_STOP_MAX_ITER;

        float coeffs[BTF_HSH_COEFFS];
        btf_linear_fitter_fit(ptm[set], y, coeffs);
        for (int k = 0; k < BTF_PTM_COEFFS; k++)
            if (!isfinite(coeffs[k]))
                fail_msg("texel %zu (kind %d, %s): PTM coefficient %d not finite", t, kind,
                         ls->name, k);
        btf_linear_fitter_fit(hsh[set], y, coeffs);
        for (int k = 0; k < BTF_HSH_COEFFS; k++)
            if (!isfinite(coeffs[k]))
                fail_msg("texel %zu (kind %d, %s): HSH coefficient %d not finite", t, kind,
                         ls->name, k);

        int l = (int)(rng_next(&rng) % (uint64_t)ls->n);
        remap_model[remap_fill] =
            btf_lafortune_eval(fit.params, lobes, ls->dirs[l].x, ls->dirs[l].y, ls->dirs[l].z);
        remap_meas[remap_fill] = y[l];
        if (++remap_fill == REMAP_TEXELS) {
            int degree = (int)(rng_next(&rng) % (BTF_REMAP_MAX_DEGREE + 1));
            btf_mapping_kind mapping =
                (rng_next(&rng) & 1) ? BTF_MAPPING_MEAN : BTF_MAPPING_HISTOGRAM;
            float poly[BTF_REMAP_MAX_DEGREE + 1], range[2];
            btf_remap_report rep;
            r = btf_remap_fit(remap_model, 1, remap_meas, 1, REMAP_TEXELS, degree, mapping, poly,
                              range, &rep, &err);
            if (r != BTF_OK)
                fail_msg("remap image %zu (degree %d, %s): %s", remap_images, degree,
                         btf_mapping_name(mapping), err.message);
            for (int k = 0; k <= degree; k++)
                if (!isfinite(poly[k]))
                    fail_msg("remap image %zu: coefficient %d not finite", remap_images, k);
            if (!(rep.sse_remap <= rep.sse_identity * (1.0 + 1e-6) + 1e-12))
                fail_msg("remap image %zu (degree %d, %s): %g worse than identity %g", remap_images,
                         degree, btf_mapping_name(mapping), rep.sse_remap, rep.sse_identity);
            remap_fill = 0;
            remap_images++;
        }
    }
    printf("PTM and HSH on every texel, %zu remap images: all finite, no remap worse than the "
           "identity\n",
           remap_images);
    for (int k = 0; k < N_SETS; k++) {
        btf_linear_fitter_destroy(ptm[k]);
        btf_linear_fitter_destroy(hsh[k]);
    }
    printf("%zu adversarial texels:", count);
    for (int k = 1; k < BTF_LM_STOP_COUNT; k++)
        printf(" %s %zu", btf_lm_stop_name((btf_lm_stop)k), stops[k]);
    printf("\nat the iteration cap, per kind (light sets:");
    for (int k = 0; k < N_SETS; k++)
        printf(" %s", sets[k].name);
    printf("):");
    for (int k = 0; k < N_KINDS; k++)
        printf(" %d: %zu %zu %zu %zu", k, capped[k][0], capped[k][1], capped[k][2], capped[k][3]);
    printf("\n");
    for (int k = 0; k < N_SETS; k++) {
        btf_lafortune_fitter_destroy(fit1[k]);
        btf_lafortune_fitter_destroy(fit2[k]);
    }
    free(sets);
}

static void test_stress(void **state) {
    (void)state;
    size_t count = BTF_STRESS_DEFAULT_COUNT;
    const char *env = getenv("BTF_STRESS_TEXELS");
    if (env && *env)
        count = (size_t)strtoull(env, NULL, 10);
    run_stress(count);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_stress),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
