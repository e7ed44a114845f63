/* The SIMD kernels of the batched fitter, written once with GCC/Clang vector
 * extensions and compiled once per ISA: lm_batch.c includes it for the
 * portable build, lm_batch_avx2.c with -mavx2 -mfma, lm_batch_avx512.c with
 * -mavx512f. The includer defines BTF__LMB_KERNELS, the name of the table to
 * define, and BTF__LMB_VW, the floats in one vector (8 or 16): a kernel walks
 * the BTF__LMB_W lanes of a pass in vectors of that width, so the narrower
 * ISAs keep their accumulators in registers.
 *
 * exp and log are Cephes-style single-precision approximations (range
 * reduction plus a minimax polynomial, about 1-2 ulp): a fit spends nearly
 * all of its time in them, and libm's scalar versions cannot be vectorised. */
#include "fit/lm_batch.h"

#include <string.h>

#if BTF__LMB_VW == 16
#define KV(v)                                                                                      \
    { v, v, v, v, v, v, v, v, v, v, v, v, v, v, v, v }
#elif BTF__LMB_VW == 8
#define KV(v)                                                                                      \
    { v, v, v, v, v, v, v, v }
#else
#error "BTF__LMB_VW must be 8 or 16"
#endif
#if BTF__LMB_W % BTF__LMB_VW != 0
#error "the lanes must be a whole number of vectors"
#endif
#define VW BTF__LMB_VW

typedef float vf __attribute__((vector_size(VW * 4)));
typedef int vi __attribute__((vector_size(VW * 4)));

static inline vf splat(float s) {
    return (vf)KV(s);
}
static inline vf vload(const float *p) {
    vf v;
    memcpy(&v, p, sizeof v);
    return v;
}
static inline void vstore(float *p, vf v) {
    memcpy(p, &v, sizeof v);
}
static inline vf vsel(vi m, vf a, vf b) {
    return (vf)((m & (vi)a) | (~m & (vi)b));
}
static inline vf vand(vi m, vf a) {
    return (vf)(m & (vi)a);
}
static inline vf vmax(vf a, vf b) {
    return vsel(a > b, a, b);
}

/* Constants live in memory, where an FMA takes them as an operand: built
 * from immediates they cost an instruction each and crowd the registers. */
static const vf k_sqrth = KV(0.707106781186547524f);
static const vf k_one = KV(1.0f);
static const vf k_log0 = KV(7.0376836292e-2f);
static const vf k_log1 = KV(-1.1514610310e-1f);
static const vf k_log2 = KV(1.1676998740e-1f);
static const vf k_log3 = KV(-1.2420140846e-1f);
static const vf k_log4 = KV(1.4249322787e-1f);
static const vf k_log5 = KV(-1.6668057665e-1f);
static const vf k_log6 = KV(2.0000714765e-1f);
static const vf k_log7 = KV(-2.4999993993e-1f);
static const vf k_log8 = KV(3.3333331174e-1f);
static const vf k_ln2_lo = KV(-2.12194440e-4f);
static const vf k_half = KV(0.5f);
static const vf k_ln2_hi = KV(0.693359375f);
static const vf k_exp_min = KV(-87.0f);
static const vf k_log2e = KV(1.44269504088896341f);
static const vf k_exp0 = KV(1.9875691500e-4f);
static const vf k_exp1 = KV(1.3981999507e-3f);
static const vf k_exp2 = KV(8.3334519073e-3f);
static const vf k_exp3 = KV(4.1665795894e-2f);
static const vf k_exp4 = KV(1.6666665459e-1f);
static const vf k_exp5 = KV(5.0000001201e-1f);
static const vf k_tiny = KV(1e-30f);
static const vf k_base_eps = KV(1e-6f);
static const vf k_zero = KV(0.0f);
static const vf k_round = KV(12582912.0f);

/* ln x for positive normal x. */
static inline vf vlog(vf x) {
    vi bits = (vi)x;
    vi e = ((bits >> 23) & 0xff) - 126;
    vf m = (vf)((bits & 0x007fffff) | 0x3f000000); /* [0.5, 1) */
    vi small = m < k_sqrth;
    e = e + small; /* -1 where the mantissa is doubled */
    vf xm = m - k_one + vand(small, m);
    vf z = xm * xm;
    vf p = k_log0;
    p = p * xm + k_log1;
    p = p * xm + k_log2;
    p = p * xm + k_log3;
    p = p * xm + k_log4;
    p = p * xm + k_log5;
    p = p * xm + k_log6;
    p = p * xm + k_log7;
    p = p * xm + k_log8;
    vf fe = __builtin_convertvector(e, vf);
    vf y = p * xm * z;
    y = y + fe * k_ln2_lo;
    y = y - k_half * z;
    return xm + y + fe * k_ln2_hi;
}

/* e^x for x <= 88; 0 below -87 (no denormals). The integer part is rounded
 * by the 1.5 * 2^23 trick: adding it leaves round(x log2 e) in the low
 * mantissa bits, in two instructions instead of a floor. */
static inline vf vexp(vf x0) {
    vf x = vmax(x0, k_exp_min);
    vf t = x * k_log2e + k_round;
    vf tf = t - k_round;
    vi ti = (vi)t - 0x4b400000;
    x = x - tf * k_ln2_hi;
    x = x - tf * k_ln2_lo;
    vf z = x * x;
    vf p = k_exp0;
    p = p * x + k_exp1;
    p = p * x + k_exp2;
    p = p * x + k_exp3;
    p = p * x + k_exp4;
    p = p * x + k_exp5;
    vf r = p * z + x + k_one;
    vf scale = (vf)((ti + 127) << 23);
    return vand(x0 >= k_exp_min, r * scale);
}

/* The lobe of one vector of lanes, from lane h on, as an evaluation pass sees
 * it: direction, tangent frame and exponent, and where ln c comes from: lcp
 * (the start's values for both candidate directions, n rows of W lanes each,
 * pick choosing the second per lane) or, where lcp is NULL, computed. */
typedef struct {
    vf dx, dy, dz, e1x, e1y, e1z, e2x, e2y, e2z, ne;
    vi pick1;
    const float *lcp, *lcp1;
    int h;
} lobe_lanes;

static inline lobe_lanes lobe_load(int n, const btf__lmb_lanes *in, const float *lcp,
                                   const int *pick, int h) {
    lobe_lanes L;
    L.pick1 = (vi){0};
    if (lcp)
        memcpy(&L.pick1, pick + h, sizeof L.pick1);
    L.lcp = lcp;
    L.lcp1 = lcp ? lcp + (size_t)n * BTF__LMB_W : NULL;
    L.h = h;
    L.dx = vload(in->dx + h), L.dy = vload(in->dy + h), L.dz = vload(in->dz + h);
    L.e1x = vload(in->e1x + h), L.e1y = vload(in->e1y + h), L.e1z = vload(in->e1z + h);
    L.e2x = vload(in->e2x + h), L.e2y = vload(in->e2y + h), L.e2z = vload(in->e2z + h);
    L.ne = vexp(vload(in->m + h));
    return L;
}

/* The lobe value g at sample i (light direction U, V, Z) and its derivatives
 * D = (dg/da, dg/db, dg/dln n). */
typedef struct {
    vf g, da, db, dm;
} lobe_sample;

static inline lobe_sample lobe_at(const lobe_lanes *L, int i, vf U, vf V, vf Z) {
    const size_t row = (size_t)i * BTF__LMB_W + (size_t)L->h;
    vf c = L->dx * U + L->dy * V + L->dz * Z;
    vi pos = c > k_zero;
    /* lcp: BTF__LMB_LC_OFF where c <= 0, where g and dm are 0 either way */
    vf lc =
        L->lcp ? vsel(L->pick1, vload(L->lcp1 + row), vload(L->lcp + row)) : vlog(vmax(c, k_tiny));
    lobe_sample s;
    s.g = vand(pos, vexp(L->ne * lc));
    /* c^(n-1) is unbounded at the terminator for n < 1: clamp the base */
    vf vn = s.g * L->ne / vmax(c, k_base_eps);
    s.da = vn * (L->e1x * U + L->e1y * V + L->e1z * Z);
    s.db = vn * (L->e2x * U + L->e2y * V + L->e2z * Z);
    s.dm = s.g * lc * L->ne;
    return s;
}

/* The sums of a pass that depend on the lobe only: G, S (6) and P (3). */
typedef struct {
    vf G, S00, S01, S02, S11, S12, S22, P0, P1, P2;
} lobe_sums;

static inline void lobe_sums_add(lobe_sums *a, const lobe_sample *s) {
    a->G = a->G + s->g * s->g;
    a->S00 = a->S00 + s->da * s->da;
    a->S01 = a->S01 + s->da * s->db;
    a->S02 = a->S02 + s->da * s->dm;
    a->S11 = a->S11 + s->db * s->db;
    a->S12 = a->S12 + s->db * s->dm;
    a->S22 = a->S22 + s->dm * s->dm;
    a->P0 = a->P0 + s->g * s->da;
    a->P1 = a->P1 + s->g * s->db;
    a->P2 = a->P2 + s->g * s->dm;
}

/* Into sums[g], sums[s..s+5] and sums[p..p+2], lanes h on. */
static inline void lobe_sums_store(const lobe_sums *a, float (*sums)[BTF__LMB_W], int g, int s,
                                   int p, int h) {
    vstore(sums[g] + h, a->G);
    vstore(sums[s + 0] + h, a->S00);
    vstore(sums[s + 1] + h, a->S01);
    vstore(sums[s + 2] + h, a->S02);
    vstore(sums[s + 3] + h, a->S11);
    vstore(sums[s + 4] + h, a->S12);
    vstore(sums[s + 5] + h, a->S22);
    vstore(sums[p + 0] + h, a->P0);
    vstore(sums[p + 1] + h, a->P1);
    vstore(sums[p + 2] + h, a->P2);
}

/* The sums of one channel's residual r0 = y - rho0 g: A, B and T (3). */
typedef struct {
    vf A, B, T0, T1, T2;
} resid_sums;

static inline void resid_sums_add(resid_sums *a, vf r0, const lobe_sample *s) {
    a->A = a->A + r0 * r0;
    a->B = a->B + r0 * s->g;
    a->T0 = a->T0 + r0 * s->da;
    a->T1 = a->T1 + r0 * s->db;
    a->T2 = a->T2 + r0 * s->dm;
}

/* Into sums[a], sums[b] and sums[t..t+2], lanes h on. */
static inline void resid_sums_store(const resid_sums *r, float (*sums)[BTF__LMB_W], int a, int b,
                                    int t, int h) {
    vstore(sums[a] + h, r->A);
    vstore(sums[b] + h, r->B);
    vstore(sums[t + 0] + h, r->T0);
    vstore(sums[t + 1] + h, r->T1);
    vstore(sums[t + 2] + h, r->T2);
}

/* One vector of lanes, from lane h on, of kernel_eval. */
static inline void eval_part(int n, const float *ux, const float *uy, const float *uz,
                             const float *y, const btf__lmb_lanes *in, const float *lcp,
                             const int *pick, float (*sums)[BTF__LMB_W], int h) {
    const lobe_lanes L = lobe_load(n, in, lcp, pick, h);
    const vf rho0 = vload(in->rho0 + h);
    lobe_sums ls = {0};
    resid_sums rs = {0};
    for (int i = 0; i < n; i++) {
        const vf U = splat(ux[i]), V = splat(uy[i]), Z = splat(uz[i]);
        const lobe_sample s = lobe_at(&L, i, U, V, Z);
        vf yv = vload(y + (size_t)i * BTF__LMB_W + h);
        lobe_sums_add(&ls, &s);
        resid_sums_add(&rs, yv - rho0 * s.g, &s);
    }
    lobe_sums_store(&ls, sums, BTF__LMB_G, BTF__LMB_S, BTF__LMB_P, h);
    resid_sums_store(&rs, sums, BTF__LMB_A, BTF__LMB_B, BTF__LMB_T, h);
}

/* One vector of lanes, from lane h on, of kernel_eval3: the shared-shape
 * pass. One lobe value and derivative per sample and lane, the residual
 * sums per channel (y: 3 blocks of n rows of W lanes). */
static inline void eval3_part(int n, const float *ux, const float *uy, const float *uz,
                              const float *y, const btf__lmb_lanes *in, const float *lcp,
                              const int *pick, float (*sums)[BTF__LMB_W], int h) {
    const lobe_lanes L = lobe_load(n, in, lcp, pick, h);
    const size_t cs = (size_t)n * BTF__LMB_W;
    const vf rr0 = vload(in->rho0 + h), rr1 = vload(in->rho0x[0] + h),
             rr2 = vload(in->rho0x[1] + h);
    lobe_sums ls = {0};
    resid_sums r0 = {0}, r1 = {0}, r2 = {0};
    for (int i = 0; i < n; i++) {
        const vf U = splat(ux[i]), V = splat(uy[i]), Z = splat(uz[i]);
        const lobe_sample s = lobe_at(&L, i, U, V, Z);
        lobe_sums_add(&ls, &s);
        const float *yi = y + (size_t)i * BTF__LMB_W + h;
        resid_sums_add(&r0, vload(yi) - rr0 * s.g, &s);
        resid_sums_add(&r1, vload(yi + cs) - rr1 * s.g, &s);
        resid_sums_add(&r2, vload(yi + 2 * cs) - rr2 * s.g, &s);
    }
    lobe_sums_store(&ls, sums, BTF__LMB3_G, BTF__LMB3_S, BTF__LMB3_P, h);
    resid_sums_store(&r0, sums, BTF__LMB3_CH(0), BTF__LMB3_CH(0) + 1, BTF__LMB3_CH(0) + 2, h);
    resid_sums_store(&r1, sums, BTF__LMB3_CH(1), BTF__LMB3_CH(1) + 1, BTF__LMB3_CH(1) + 2, h);
    resid_sums_store(&r2, sums, BTF__LMB3_CH(2), BTF__LMB3_CH(2) + 1, BTF__LMB3_CH(2) + 2, h);
}

/* One vector of lanes, from lane h on, of kernel_eval3d: eval3_part with the
 * diffuse term z in every residual and its sums H, Q and C. */
static inline void eval3d_part(int n, const float *ux, const float *uy, const float *uz,
                               const float *z, const float *y, const btf__lmb_lanes *in,
                               const float *lcp, const int *pick, float (*sums)[BTF__LMB_W],
                               int h) {
    const lobe_lanes L = lobe_load(n, in, lcp, pick, h);
    const size_t cs = (size_t)n * BTF__LMB_W;
    const vf rr0 = vload(in->rho0 + h), rr1 = vload(in->rho0x[0] + h),
             rr2 = vload(in->rho0x[1] + h);
    const vf k0 = vload(in->kd0[0] + h), k1 = vload(in->kd0[1] + h), k2 = vload(in->kd0[2] + h);
    lobe_sums ls = {0};
    resid_sums r0 = {0}, r1 = {0}, r2 = {0};
    vf H = k_zero, Q0 = k_zero, Q1 = k_zero, Q2 = k_zero, C0 = k_zero, C1 = k_zero, C2 = k_zero;
    for (int i = 0; i < n; i++) {
        const vf U = splat(ux[i]), V = splat(uy[i]), Z = splat(uz[i]), zb = splat(z[i]);
        const lobe_sample s = lobe_at(&L, i, U, V, Z);
        lobe_sums_add(&ls, &s);
        H = H + s.g * zb;
        Q0 = Q0 + s.da * zb;
        Q1 = Q1 + s.db * zb;
        Q2 = Q2 + s.dm * zb;
        const float *yi = y + (size_t)i * BTF__LMB_W + h;
        const vf e0 = vload(yi) - rr0 * s.g - k0 * zb;
        const vf e1 = vload(yi + cs) - rr1 * s.g - k1 * zb;
        const vf e2 = vload(yi + 2 * cs) - rr2 * s.g - k2 * zb;
        resid_sums_add(&r0, e0, &s);
        resid_sums_add(&r1, e1, &s);
        resid_sums_add(&r2, e2, &s);
        C0 = C0 + e0 * zb;
        C1 = C1 + e1 * zb;
        C2 = C2 + e2 * zb;
    }
    lobe_sums_store(&ls, sums, BTF__LMBD_G, BTF__LMBD_S, BTF__LMBD_P, h);
    vstore(sums[BTF__LMBD_H] + h, H);
    vstore(sums[BTF__LMBD_Q + 0] + h, Q0);
    vstore(sums[BTF__LMBD_Q + 1] + h, Q1);
    vstore(sums[BTF__LMBD_Q + 2] + h, Q2);
    const resid_sums *rs[3] = {&r0, &r1, &r2};
    const vf Cs[3] = {C0, C1, C2};
    for (int c = 0; c < 3; c++) {
        const int o = BTF__LMBD_CH(c);
        vstore(sums[o] + h, rs[c]->A);
        vstore(sums[o + 1] + h, rs[c]->B);
        vstore(sums[o + 2] + h, Cs[c]);
        vstore(sums[o + 3] + h, rs[c]->T0);
        vstore(sums[o + 4] + h, rs[c]->T1);
        vstore(sums[o + 5] + h, rs[c]->T2);
    }
}

typedef void eval_part_fn(int n, const float *ux, const float *uy, const float *uz, const float *y,
                          const btf__lmb_lanes *in, const float *lcp, const int *pick,
                          float (*sums)[BTF__LMB_W], int h);

/* An evaluation pass over all lanes, a vector at a time. Two copies of the
 * loop: the LM's passes compute ln c (lc NULL), the start's first reads it. */
static inline __attribute__((always_inline)) void
eval_all(eval_part_fn *part, int n, const float *ux, const float *uy, const float *uz,
         const float *y, const btf__lmb_lanes *in, const float *lc, const int *pick,
         float (*sums)[BTF__LMB_W]) {
    if (lc)
        for (int h = 0; h < BTF__LMB_W; h += VW)
            part(n, ux, uy, uz, y, in, lc, pick, sums, h);
    else
        for (int h = 0; h < BTF__LMB_W; h += VW)
            part(n, ux, uy, uz, y, in, NULL, NULL, sums, h);
}

static void kernel_eval(int n, const float *ux, const float *uy, const float *uz, const float *y,
                        const btf__lmb_lanes *in, const float *lc, const int *pick,
                        float sums[BTF__LMB_NSUMS][BTF__LMB_W]) {
    eval_all(eval_part, n, ux, uy, uz, y, in, lc, pick, sums);
}

static void kernel_eval3(int n, const float *ux, const float *uy, const float *uz, const float *y,
                         const btf__lmb_lanes *in, const float *lc, const int *pick,
                         float sums[BTF__LMB3_NSUMS][BTF__LMB_W]) {
    eval_all(eval3_part, n, ux, uy, uz, y, in, lc, pick, sums);
}

static void kernel_eval3d(int n, const float *ux, const float *uy, const float *uz, const float *z,
                          const float *y, const btf__lmb_lanes *in, const float *lc,
                          const int *pick, float sums[BTF__LMBD_NSUMS][BTF__LMB_W]) {
    if (lc)
        for (int h = 0; h < BTF__LMB_W; h += VW)
            eval3d_part(n, ux, uy, uz, z, y, in, lc, pick, sums, h);
    else
        for (int h = 0; h < BTF__LMB_W; h += VW)
            eval3d_part(n, ux, uy, uz, z, y, in, NULL, NULL, sums, h);
}

static inline void start_part(int n, const float *ux, const float *uy, const float *uz,
                              const float *y, const float d[2][3][BTF__LMB_W], const float *floor,
                              float sums[2][BTF__LMR_NSUMS][BTF__LMB_W], float *lc_out, int h) {
    const vf off = KV(BTF__LMB_LC_OFF);
    const vf zero = k_zero, one = k_one, tiny = k_tiny, eps = k_base_eps;
    const vf fl = vload(floor + h);
    vf dx[2], dy[2], dz[2], acc[2][BTF__LMR_NSUMS];
    for (int k = 0; k < 2; k++) {
        dx[k] = vload(d[k][0] + h);
        dy[k] = vload(d[k][1] + h);
        dz[k] = vload(d[k][2] + h);
        for (int q = 0; q < BTF__LMR_NSUMS; q++)
            acc[k][q] = zero;
    }
    for (int i = 0; i < n; i++) {
        const vf U = splat(ux[i]), V = splat(uy[i]), Z = splat(uz[i]);
        vf yv = vload(y + (size_t)i * BTF__LMB_W + h);
        vi bright = yv > fl;
        vf ly = vlog(vmax(yv, tiny));
        vf w = yv * yv;
        for (int k = 0; k < 2; k++) {
            vf c = dx[k] * U + dy[k] * V + dz[k] * Z;
            vi use = bright & (c > eps);
            vf lc = vlog(vmax(c, tiny));
            vstore(lc_out + ((size_t)k * (size_t)n + (size_t)i) * BTF__LMB_W + h,
                   vsel(c > zero, lc, off));
            vf wk = vand(use, w);
            vf wx = wk * lc;
            acc[k][BTF__LMR_SW] = acc[k][BTF__LMR_SW] + wk;
            acc[k][BTF__LMR_SX] = acc[k][BTF__LMR_SX] + wx;
            acc[k][BTF__LMR_SXX] = acc[k][BTF__LMR_SXX] + wx * lc;
            acc[k][BTF__LMR_SY] = acc[k][BTF__LMR_SY] + wk * ly;
            acc[k][BTF__LMR_SXY] = acc[k][BTF__LMR_SXY] + wx * ly;
            acc[k][BTF__LMR_CNT] = acc[k][BTF__LMR_CNT] + vand(use, one);
        }
    }
    for (int k = 0; k < 2; k++)
        for (int q = 0; q < BTF__LMR_NSUMS; q++)
            vstore(sums[k][q] + h, acc[k][q]);
}

static void kernel_start(int n, const float *ux, const float *uy, const float *uz, const float *y,
                         const float d[2][3][BTF__LMB_W], const float *floor,
                         float sums[2][BTF__LMR_NSUMS][BTF__LMB_W], float *lc_out) {
    for (int h = 0; h < BTF__LMB_W; h += VW)
        start_part(n, ux, uy, uz, y, d, floor, sums, lc_out, h);
}

static void kernel_model(int n_pad, const float *ux, const float *uy, const float *uz,
                         const float *p, float *out) {
    const vf rho = splat(p[0]), dx = splat(p[1]), dy = splat(p[2]), dz = splat(p[3]);
    const vf ne = splat(p[4]), zero = k_zero, tiny = k_tiny;
    for (int i = 0; i < n_pad; i += VW) {
        vf c = dx * vload(ux + i) + dy * vload(uy + i) + dz * vload(uz + i);
        vf g = vand(c > zero, vexp(ne * vlog(vmax(c, tiny))));
        vstore(out + i, rho * g);
    }
}

static inline void scan_part(int n, const float *y, float *yy, int top_i[3][BTF__LMB_W],
                             float top_v[3][BTF__LMB_W], int *finite, int h) {
    vf t0 = k_zero, t1 = k_zero, t2 = k_zero, acc = k_zero;
    vi i0 = (vi){0} - 1, i1 = i0, i2 = i0, ok = (vi){0} - 1;
    const vf big = KV(3.40282347e38f);
    for (int i = 0; i < n; i++) {
        vf v = vload(y + (size_t)i * BTF__LMB_W + h);
        vi idx = (vi){0} + i;
        acc = acc + v * v;
        /* false for NaN and for both infinities */
        ok = ok & (v <= big) & (v >= -big);
        /* strict comparisons: among equal values the first sample stays on top */
        vi g0 = v > t0, g1 = v > t1, g2 = v > t2;
        t2 = vsel(g1, t1, vsel(g2, v, t2));
        i2 = (g1 & i1) | (~g1 & ((g2 & idx) | (~g2 & i2)));
        t1 = vsel(g0, t0, vsel(g1, v, t1));
        i1 = (g0 & i0) | (~g0 & ((g1 & idx) | (~g1 & i1)));
        t0 = vsel(g0, v, t0);
        i0 = (g0 & idx) | (~g0 & i0);
    }
    vstore(yy + h, acc);
    vstore(top_v[0] + h, t0);
    vstore(top_v[1] + h, t1);
    vstore(top_v[2] + h, t2);
    memcpy(top_i[0] + h, &i0, sizeof i0);
    memcpy(top_i[1] + h, &i1, sizeof i1);
    memcpy(top_i[2] + h, &i2, sizeof i2);
    memcpy(finite + h, &ok, sizeof ok);
}

static void kernel_scan(int n, const float *y, float *yy, int top_i[3][BTF__LMB_W],
                        float top_v[3][BTF__LMB_W], int *finite) {
    for (int h = 0; h < BTF__LMB_W; h += VW)
        scan_part(n, y, yy, top_i, top_v, finite, h);
}

static inline void chi2x2_part(int n, const float *y, const float *lc,
                               const float ne[2][BTF__LMB_W], const float rho0[2][BTF__LMB_W],
                               float sums[2][3][BTF__LMB_W], int h) {
    vf nv[2], rv[2], A[2], B[2], G[2];
    for (int k = 0; k < 2; k++) {
        nv[k] = vload(ne[k] + h);
        rv[k] = vload(rho0[k] + h);
        A[k] = B[k] = G[k] = k_zero;
    }
    for (int i = 0; i < n; i++) {
        vf yv = vload(y + (size_t)i * BTF__LMB_W + h);
        for (int k = 0; k < 2; k++) {
            /* BTF__LMB_LC_OFF where c <= 0: exp gives 0 there */
            vf g = vexp(nv[k] * vload(lc + ((size_t)k * (size_t)n + (size_t)i) * BTF__LMB_W + h));
            vf r0 = yv - rv[k] * g;
            A[k] = A[k] + r0 * r0;
            B[k] = B[k] + r0 * g;
            G[k] = G[k] + g * g;
        }
    }
    for (int k = 0; k < 2; k++) {
        vstore(sums[k][0] + h, A[k]);
        vstore(sums[k][1] + h, B[k]);
        vstore(sums[k][2] + h, G[k]);
    }
}

static void kernel_chi2x2(int n, const float *y, const float *lc, const float ne[2][BTF__LMB_W],
                          const float rho0[2][BTF__LMB_W], float sums[2][3][BTF__LMB_W]) {
    for (int h = 0; h < BTF__LMB_W; h += VW)
        chi2x2_part(n, y, lc, ne, rho0, sums, h);
}

/* chi2x2_part for the three channels: the same expressions, the lobe value
 * of each candidate taken once for all of them. */
static inline void chi2x2x3_part(int n, const float *y, const float *lc,
                                 const float ne[2][BTF__LMB_W], const float rho0[3][2][BTF__LMB_W],
                                 float sums[3][2][3][BTF__LMB_W], int h) {
    const size_t cs = (size_t)n * BTF__LMB_W;
    vf nv[2], rv[3][2], A[3][2], B[3][2], G[2];
    for (int k = 0; k < 2; k++) {
        nv[k] = vload(ne[k] + h);
        G[k] = k_zero;
        for (int c = 0; c < 3; c++) {
            rv[c][k] = vload(rho0[c][k] + h);
            A[c][k] = B[c][k] = k_zero;
        }
    }
    for (int i = 0; i < n; i++) {
        const float *yi = y + (size_t)i * BTF__LMB_W + h;
        for (int k = 0; k < 2; k++) {
            vf g = vexp(nv[k] * vload(lc + ((size_t)k * (size_t)n + (size_t)i) * BTF__LMB_W + h));
            for (int c = 0; c < 3; c++) {
                vf r0 = vload(yi + (size_t)c * cs) - rv[c][k] * g;
                A[c][k] = A[c][k] + r0 * r0;
                B[c][k] = B[c][k] + r0 * g;
            }
            G[k] = G[k] + g * g;
        }
    }
    for (int c = 0; c < 3; c++)
        for (int k = 0; k < 2; k++) {
            vstore(sums[c][k][0] + h, A[c][k]);
            vstore(sums[c][k][1] + h, B[c][k]);
            vstore(sums[c][k][2] + h, G[k]);
        }
}

static void kernel_chi2x2x3(int n, const float *y, const float *lc, const float ne[2][BTF__LMB_W],
                            const float rho0[3][2][BTF__LMB_W], float sums[3][2][3][BTF__LMB_W]) {
    for (int h = 0; h < BTF__LMB_W; h += VW)
        chi2x2x3_part(n, y, lc, ne, rho0, sums, h);
}

const btf__lmb_kernels BTF__LMB_KERNELS = {kernel_eval,  kernel_start,  kernel_model,
                                           kernel_scan,  kernel_chi2x2, kernel_chi2x2x3,
                                           kernel_eval3, kernel_eval3d};
