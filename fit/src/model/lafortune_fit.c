/* The per-texel Lafortune fit: the data-driven start and the greedy lobe
 * stages around the LM of lafortune_lm.c. */
#include "core/internal.h"
#include "model/lm_tuning.h"
#include "model/model_internal.h"

#include <float.h>
#include <math.h>
#include <string.h>

btf_result btf_lafortune_fitter_create(const btf_lafortune_fitter_info *info,
                                       btf_lafortune_fitter **out, btf_error *err) {
    if (!info || !out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "lafortune fitter: NULL argument");
    *out = NULL;
    int lobes = info->lobes == 0 ? 1 : info->lobes;
    if (lobes < 1 || lobes > BTF_MAX_LOBES)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "lafortune fitter: lobes = %d, must be 1..%d", info->lobes, BTF_MAX_LOBES);
    if (!info->dirs || info->n_dirs < 4 * lobes)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "lafortune fitter: %d light directions for %d lobe(s): at least %d "
                         "needed (4 free parameters per lobe)",
                         info->dirs ? info->n_dirs : 0, lobes, 4 * lobes);
    for (int i = 0; i < info->n_dirs; i++) {
        const btf_direction *d = &info->dirs[i];
        if (!isfinite(d->x) || !isfinite(d->y) || !isfinite(d->z))
            return btf__fail(err, BTF_ERROR_BAD_VALUE,
                             "lafortune fitter: light direction %d is not finite", i);
    }
    const size_t n = (size_t)info->n_dirs;
    /* ux, uy, uz, y, r, and per evaluation g (lobes) + dg (3 lobes) */
    size_t per = 5 + 2 * (size_t)lobes * 4, total;
    if (!btf__mul3_size(per, n, sizeof(double), &total))
        return btf__fail(err, BTF_ERROR_LIMIT, "lafortune fitter: %zu directions overflow", n);
    btf_lafortune_fitter *f = btf__calloc(info->allocator, 1, sizeof *f);
    double *block = f ? btf__alloc(info->allocator, total) : NULL;
    if (!block) {
        btf__free(info->allocator, f);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "lafortune fitter: out of memory");
    }
    f->block = block;
    f->allocator = btf__allocator_copy(info->allocator);
    f->n = info->n_dirs;
    f->lobes = lobes;
    f->s = btf_lm_settings_resolve(info->settings);
    f->m_lo = log(f->s.n_min);
    f->m_hi = log(f->s.n_max);
    f->ux = block;
    f->uy = block + n;
    f->uz = block + 2 * n;
    f->y = block + 3 * n;
    f->r = block + 4 * n;
    double *p = block + 5 * n;
    for (int e = 0; e < 2; e++) {
        f->ev[e].g = p;
        p += (size_t)lobes * n;
        f->ev[e].dg = p;
        p += (size_t)lobes * 3 * n;
    }
    for (size_t i = 0; i < n; i++) {
        f->ux[i] = info->dirs[i].x;
        f->uy[i] = info->dirs[i].y;
        f->uz[i] = info->dirs[i].z;
    }
    *out = f;
    return BTF_OK;
}

void btf_lafortune_fitter_destroy(btf_lafortune_fitter *f) {
    if (!f)
        return;
    btf_allocator a = f->allocator; /* outlives f */
    btf__free(&a, f->block);
    btf__free(&a, f);
}

/* Weighted least squares of ln t = ln rho + n ln(d.u) over the samples that
 * are bright enough for their logarithm to mean something; weights t^2 make
 * it approximate the least squares in t itself. Returns the clamped n. */
static double start_exponent(const btf_lafortune_fitter *f, const double *t, double tmax,
                             const double d[3]) {
    double sw = 0, sx = 0, sxx = 0, sy = 0, sxy = 0;
    int used = 0;
    for (int i = 0; i < f->n; i++) {
        if (!(t[i] > START_REL_FLOOR * tmax))
            continue;
        double c = d[0] * f->ux[i] + d[1] * f->uy[i] + d[2] * f->uz[i];
        if (!(c > LAF_BASE_EPS))
            continue;
        double x = log(c), ly = log(t[i]), w = t[i] * t[i];
        sw += w;
        sx += w * x;
        sxx += w * x * x;
        sy += w * ly;
        sxy += w * x * ly;
        used++;
    }
    double nexp = START_N_DEFAULT;
    double det = sw * sxx - sx * sx;
    if (used >= 2 && det > 1e-12 * sw * sxx && det > 0.0) {
        double slope = (sw * sxy - sx * sy) / det;
        if (isfinite(slope))
            nexp = slope;
    }
    if (!(nexp >= f->s.n_min))
        nexp = f->s.n_min;
    if (nexp > f->s.n_max)
        nexp = f->s.n_max;
    return nexp;
}

/* Starts lobe j of st from the target t (the data, or the residual of the
 * lobes before it): the brightest direction or the weighted mean of the three
 * brightest, whichever gives the lower chi2 once n and rho are solved. */
static void start_lobe(btf_lafortune_fitter *f, btf__laf_state *st, int j, const double *t) {
    int top[3] = {-1, -1, -1};
    for (int i = 0; i < f->n; i++) {
        if (!(t[i] > 0.0))
            continue;
        for (int k = 0; k < 3; k++) {
            if (top[k] < 0 || t[i] > t[top[k]]) {
                for (int q = 2; q > k; q--)
                    top[q] = top[q - 1];
                top[k] = i;
                break;
            }
        }
    }
    btf__laf_state best = *st;
    best.chi2 = HUGE_VAL;
    if (top[0] < 0) {
        best.d[j][0] = 0;
        best.d[j][1] = 0;
        best.d[j][2] = 1;
        best.m[j] = log(START_N_DEFAULT);
        btf__laf_evaluate(f, &best, &f->ev[0]);
        *st = best;
        return;
    }
    const double tmax = t[top[0]];
    for (int cand = 0; cand < 2; cand++) {
        double d[3] = {0, 0, 0};
        if (cand == 0) {
            d[0] = f->ux[top[0]];
            d[1] = f->uy[top[0]];
            d[2] = f->uz[top[0]];
        } else {
            if (top[1] < 0)
                break;
            for (int k = 0; k < 3 && top[k] >= 0; k++) {
                double w = t[top[k]];
                d[0] += w * f->ux[top[k]];
                d[1] += w * f->uy[top[k]];
                d[2] += w * f->uz[top[k]];
            }
        }
        double len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        if (!(len > 1e-12) || !isfinite(len))
            continue;
        btf__laf_state trial = *st;
        for (int k = 0; k < 3; k++)
            trial.d[j][k] = d[k] / len;
        trial.m[j] = log(start_exponent(f, t, tmax, trial.d[j]));
        btf__laf_evaluate(f, &trial, &f->ev[1]);
        if (trial.chi2 < best.chi2)
            best = trial;
    }
    if (!(best.chi2 < HUGE_VAL)) {
        best.d[j][0] = 0;
        best.d[j][1] = 0;
        best.d[j][2] = 1;
        best.m[j] = log(START_N_DEFAULT);
    }
    /* leave the chosen state evaluated in ev[0], where the LM expects it */
    btf__laf_evaluate(f, &best, &f->ev[0]);
    *st = best;
}

static void state_to_params(const btf__laf_state *st, int lobes, float *params) {
    for (int j = 0; j < lobes; j++) {
        float *p = params + BTF_LAFORTUNE_PARAMS * j;
        if (j < st->lobes && st->rho[j] > 0.0) {
            p[0] = (float)st->rho[j];
            p[1] = (float)st->d[j][0];
            p[2] = (float)st->d[j][1];
            p[3] = (float)st->d[j][2];
            p[4] = (float)exp(st->m[j]);
        } else {
            /* an unused lobe: zero albedo, a canonical direction */
            p[0] = 0.0f;
            p[1] = 0.0f;
            p[2] = 0.0f;
            p[3] = 1.0f;
            p[4] = j < st->lobes ? (float)exp(st->m[j]) : (float)START_N_DEFAULT;
        }
        if (!isfinite(p[0]) || p[0] > FLT_MAX)
            p[0] = 0.0f;
    }
}

/* chi2 of stored float parameters, evaluated the way btf_lafortune_eval does
 * but accumulated in double. */
static double params_chi2(const btf_lafortune_fitter *f, const float *params, int lobes) {
    double chi2 = 0.0;
    for (int i = 0; i < f->n; i++) {
        double model = 0.0;
        for (int j = 0; j < lobes; j++) {
            const float *p = params + BTF_LAFORTUNE_PARAMS * j;
            double c = (double)p[1] * f->ux[i] + (double)p[2] * f->uy[i] + (double)p[3] * f->uz[i];
            if (c > 0.0 && p[0] != 0.0f)
                model += p[0] * exp(p[4] * log(c));
        }
        double r = f->y[i] - model;
        chi2 += r * r;
    }
    return isfinite(chi2) ? chi2 : HUGE_VAL;
}

btf_result btf_lafortune_fitter_fit(btf_lafortune_fitter *f, const float *y, btf_lafortune_fit *out,
                                    btf_error *err) {
    if (!f || !y || !out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "lafortune fit: NULL argument");
    memset(out, 0, sizeof *out);
    out->lobes = f->lobes;
    double yy = 0.0;
    int positive = 0;
    for (int i = 0; i < f->n; i++) {
        if (!isfinite(y[i]))
            return btf__fail(err, BTF_ERROR_BAD_VALUE, "lafortune fit: sample %d is %s", i,
                             isnan(y[i]) ? "NaN" : "infinite");
        f->y[i] = y[i];
        yy += f->y[i] * f->y[i];
        positive += y[i] > 0.0f;
    }
    btf__laf_state st;
    memset(&st, 0, sizeof st);
    for (int j = 0; j < BTF_MAX_LOBES; j++) {
        st.d[j][2] = 1.0;
        st.m[j] = log(START_N_DEFAULT);
    }
    if (positive == 0) {
        /* every model value is >= 0, so rho = 0 is the least-squares optimum */
        st.lobes = f->lobes;
        state_to_params(&st, f->lobes, out->params);
        out->chi2_start = out->chi2_end = yy;
        out->stop = BTF_LM_STOP_TRIVIAL;
        return BTF_OK;
    }

    st.lobes = 1;
    start_lobe(f, &st, 0, f->y);
    float start_params[BTF_LAFORTUNE_PARAMS * BTF_MAX_LOBES];
    state_to_params(&st, f->lobes, start_params);
    out->chi2_start = params_chi2(f, start_params, f->lobes);

    int iters = 0;
    btf_lm_stop stop = BTF_LM_STOP_NONE;
    btf__laf_lm(f, &st, &iters, &stop);
    out->iterations = iters;

    for (int k = 1; k < f->lobes; k++) {
        /* the next lobe starts where the lobes so far leave light unexplained */
        for (int i = 0; i < f->n; i++) {
            double model = 0.0;
            for (int j = 0; j < st.lobes; j++)
                model += st.rho[j] * f->ev[0].g[(size_t)j * f->n + i];
            f->r[i] = f->y[i] - model;
        }
        btf__laf_state prev = st;
        st.lobes = k + 1;
        st.rho[k] = 0.0;
        start_lobe(f, &st, k, f->r);
        if (!(st.chi2 <= prev.chi2)) {
            /* keep the k-lobe fit, the extra lobe unused */
            st = prev;
            st.lobes = k + 1;
            st.d[k][0] = st.d[k][1] = 0.0;
            st.d[k][2] = 1.0;
            st.m[k] = log(START_N_DEFAULT);
            btf__laf_evaluate(f, &st, &f->ev[0]);
            if (!(st.chi2 <= prev.chi2)) {
                /* the previous albedos with the new one at zero are the same
                 * model as before, consistent with the values in ev[0] */
                for (int j = 0; j < k; j++)
                    st.rho[j] = prev.rho[j];
                st.rho[k] = 0.0;
                st.chi2 = prev.chi2;
            }
            continue;
        }
        btf__laf_lm(f, &st, &iters, &stop);
        out->iterations += iters;
    }
    st.lobes = f->lobes;
    state_to_params(&st, f->lobes, out->params);
    out->chi2_end = params_chi2(f, out->params, f->lobes);
    if (!(out->chi2_end <= out->chi2_start)) {
        /* rounding to float can only lose against an already optimal start */
        memcpy(out->params, start_params, sizeof start_params);
        out->chi2_end = out->chi2_start;
    }
    out->stop = stop;
    return BTF_OK;
}

btf_result btf_lafortune_fit_samples(const float *y, const btf_direction *dirs, int n_dirs,
                                     int lobes, const btf_lm_settings *settings,
                                     btf_lafortune_fit *out, btf_error *err) {
    btf_lafortune_fitter_info info = {
        .dirs = dirs, .n_dirs = n_dirs, .lobes = lobes, .settings = settings};
    btf_lafortune_fitter *f;
    btf_result r = btf_lafortune_fitter_create(&info, &f, err);
    if (r != BTF_OK)
        return r;
    r = btf_lafortune_fitter_fit(f, y, out, err);
    btf_lafortune_fitter_destroy(f);
    return r;
}
