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
    if ((int)info->shape < 0 || info->shape > BTF_LOBE_SHAPE_SHARED)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "lafortune fitter: unknown lobe shape %d",
                         (int)info->shape);
    const size_t n = (size_t)info->n_dirs;
    const int nc = info->shape == BTF_LOBE_SHAPE_SHARED ? 3 : 1;
    /* ux, uy, uz, tsum, y and r (nc each), and per evaluation g (lobes) + dg (3 lobes) */
    size_t per = 4 + 2 * (size_t)nc + 2 * (size_t)lobes * 4, total;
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
    f->nc = nc;
    f->s = btf_lm_settings_resolve(info->settings);
    f->m_lo = log(f->s.n_min);
    f->m_hi = log(f->s.n_max);
    f->ux = block;
    f->uy = block + n;
    f->uz = block + 2 * n;
    f->tsum = block + 3 * n;
    f->y = block + 4 * n;
    f->r = f->y + (size_t)nc * n;
    double *p = f->r + (size_t)nc * n;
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

/* Starts lobe j of st from the target t (nc * n values: the data, or the
 * residual of the lobes before it), by the sum of its channels: the
 * brightest direction or the weighted mean of the three brightest, whichever
 * gives the lower chi2 once n and rho are solved. */
static void start_lobe(btf_lafortune_fitter *f, btf__laf_state *st, int j, const double *tc) {
    double *t = f->tsum;
    for (int i = 0; i < f->n; i++) {
        double v = 0.0;
        for (int c = 0; c < f->nc; c++)
            v += tc[(size_t)c * f->n + i];
        t[i] = v;
    }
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
        if (!btf__laf_upper(trial.d[j]))
            continue;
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

/* Channel c of st (nc channels) as stored parameters. A lobe of a shared
 * fit keeps its direction and exponent in every channel while any channel
 * uses it, so that the three channels hold one shape. */
static void state_to_params(const btf__laf_state *st, int lobes, int nc, int c, float *params) {
    for (int j = 0; j < lobes; j++) {
        float *p = params + BTF_LAFORTUNE_PARAMS * j;
        int used = 0;
        for (int k = 0; k < nc && j < st->lobes; k++)
            used |= st->rho[j][k] > 0.0;
        if (used) {
            p[0] = (float)st->rho[j][c];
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

/* chi2 of stored float parameters against channel c, evaluated the way
 * btf_lafortune_eval does but accumulated in double. */
static double params_chi2(const btf_lafortune_fitter *f, const float *params, int lobes, int c) {
    const double *y = f->y + (size_t)c * f->n;
    double chi2 = 0.0;
    for (int i = 0; i < f->n; i++) {
        double model = 0.0;
        for (int j = 0; j < lobes; j++) {
            const float *p = params + BTF_LAFORTUNE_PARAMS * j;
            double cs = (double)p[1] * f->ux[i] + (double)p[2] * f->uy[i] + (double)p[3] * f->uz[i];
            if (cs > 0.0 && p[0] != 0.0f)
                model += p[0] * exp(p[4] * log(cs));
        }
        double r = y[i] - model;
        chi2 += r * r;
    }
    return isfinite(chi2) ? chi2 : HUGE_VAL;
}

/* The fit of the nc channels of y (nc * n samples) into out[0 .. nc). */
static btf_result fit_channels(btf_lafortune_fitter *f, const float *y, btf_lafortune_fit *out,
                               btf_error *err) {
    const int nc = f->nc, n = f->n;
    double yy = 0.0;
    int positive = 0;
    for (int c = 0; c < nc; c++) {
        memset(&out[c], 0, sizeof out[c]);
        out[c].lobes = f->lobes;
        double ymax = 0.0;
        for (int i = 0; i < n; i++) {
            const float v = y[(size_t)c * n + i];
            if (!isfinite(v)) {
                if (nc == 1)
                    return btf__fail(err, BTF_ERROR_BAD_VALUE, "lafortune fit: sample %d is %s", i,
                                     isnan(v) ? "NaN" : "infinite");
                return btf__fail(err, BTF_ERROR_BAD_VALUE,
                                 "lafortune fit: channel %c sample %d is %s", "RGB"[c], i,
                                 isnan(v) ? "NaN" : "infinite");
            }
            f->y[(size_t)c * n + i] = v;
            yy += (double)v * v;
            positive += v > 0.0f;
            if (v > ymax)
                ymax = v;
        }
        f->rmax[c] = f->s.rho_bound * ymax;
        if (f->rmax[c] > f->s.rho_max)
            f->rmax[c] = f->s.rho_max;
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
        for (int c = 0; c < nc; c++) {
            state_to_params(&st, f->lobes, nc, c, out[c].params);
            out[c].chi2_start = out[c].chi2_end = params_chi2(f, out[c].params, f->lobes, c);
            out[c].stop = BTF_LM_STOP_TRIVIAL;
        }
        return BTF_OK;
    }

    st.lobes = 1;
    start_lobe(f, &st, 0, f->y);
    float start_params[BTF__LAF_MAX_CH][BTF_LAFORTUNE_PARAMS * BTF_MAX_LOBES];
    double start_total = 0.0;
    for (int c = 0; c < nc; c++) {
        state_to_params(&st, f->lobes, nc, c, start_params[c]);
        out[c].chi2_start = params_chi2(f, start_params[c], f->lobes, c);
        start_total += out[c].chi2_start;
    }

    int iters = 0, total_iters = 0;
    btf_lm_stop stop = BTF_LM_STOP_NONE;
    btf__laf_lm(f, &st, &iters, &stop);
    total_iters = iters;

    for (int k = 1; k < f->lobes; k++) {
        /* the next lobe starts where the lobes so far leave light unexplained */
        for (int c = 0; c < nc; c++)
            for (int i = 0; i < n; i++) {
                double model = 0.0;
                for (int j = 0; j < st.lobes; j++)
                    model += st.rho[j][c] * f->ev[0].g[(size_t)j * n + i];
                f->r[(size_t)c * n + i] = f->y[(size_t)c * n + i] - model;
            }
        btf__laf_state prev = st;
        st.lobes = k + 1;
        for (int c = 0; c < nc; c++)
            st.rho[k][c] = 0.0;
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
                for (int c = 0; c < nc; c++) {
                    for (int j = 0; j < k; j++)
                        st.rho[j][c] = prev.rho[j][c];
                    st.rho[k][c] = 0.0;
                }
                st.chi2 = prev.chi2;
            }
            continue;
        }
        btf__laf_lm(f, &st, &iters, &stop);
        total_iters += iters;
    }
    st.lobes = f->lobes;
    double end_total = 0.0;
    for (int c = 0; c < nc; c++) {
        state_to_params(&st, f->lobes, nc, c, out[c].params);
        out[c].chi2_end = params_chi2(f, out[c].params, f->lobes, c);
        end_total += out[c].chi2_end;
    }
    if (!(end_total <= start_total)) {
        /* rounding to float can only lose against an already optimal start */
        for (int c = 0; c < nc; c++) {
            memcpy(out[c].params, start_params[c], sizeof start_params[c]);
            out[c].chi2_end = out[c].chi2_start;
        }
    }
    for (int c = 0; c < nc; c++) {
        out[c].iterations = total_iters;
        out[c].stop = stop;
    }
    return BTF_OK;
}

btf_result btf_lafortune_fitter_fit(btf_lafortune_fitter *f, const float *y, btf_lafortune_fit *out,
                                    btf_error *err) {
    if (!f || !y || !out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "lafortune fit: NULL argument");
    if (f->nc != 1)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "lafortune fit: a fitter of the shared lobe shape fits three channels "
                         "(btf_lafortune_fitter_fit_rgb)");
    return fit_channels(f, y, out, err);
}

btf_result btf_lafortune_fitter_fit_rgb(btf_lafortune_fitter *f, const float *y,
                                        btf_lafortune_fit out[3], btf_error *err) {
    if (!f || !y || !out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "lafortune fit: NULL argument");
    if (f->nc != 3)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "lafortune fit: a per-channel fitter fits one channel "
                         "(btf_lafortune_fitter_fit)");
    return fit_channels(f, y, out, err);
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
