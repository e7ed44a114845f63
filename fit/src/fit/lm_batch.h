/* The batched one-lobe Lafortune fitter (lm_batch.c): the same model, start
 * and Levenberg-Marquardt as model/lafortune_fit.c / lafortune_lm.c, run on 8 texels at once
 * across SIMD lanes in float. Every lane computes only from its own texel's
 * samples, so a fit's result does not depend on which lane, batch or thread
 * it ran in. A shared-shape batch can add a diffuse term to the lobe
 * (btf__lm_batch_set_diffuse). Not installed. */
#ifndef BTF_LM_BATCH_H
#define BTF_LM_BATCH_H

#include "btf/btf_model.h"

/* Lanes of one pass: one AVX-512 register of floats, two AVX2 ones. Sixteen
 * fits in flight also hide the latency of the per-fit double-precision steps
 * between passes. */
#define BTF__LMB_W 16

/* In order of width: `btf bench` relies on it. */
typedef enum btf__lmb_isa {
    BTF__LMB_ISA_AUTO = 0, /* the best of the ones below that the CPU has */
    BTF__LMB_ISA_GENERIC,  /* portable vector code (SSE2 on x86-64) */
    BTF__LMB_ISA_AVX2,     /* refused by create when the CPU lacks AVX2 or FMA */
    BTF__LMB_ISA_AVX512,   /* refused by create when the CPU lacks AVX-512F or FMA */
} btf__lmb_isa;

/* "generic", "avx2" or "avx512". */
const char *btf__lmb_isa_name(btf__lmb_isa isa);
/* The ISA that AUTO resolves to on this CPU. */
btf__lmb_isa btf__lmb_isa_best(void);

/* The public btf_lafortune_batch (btf_model.h, lafortune_batch.c). */
typedef struct btf_lafortune_batch btf__lm_batch;

/* One fitter per thread for one set of light directions, one lobe, per
 * channel (btf__lm_batch_create) or of the shared shape. */
btf_result btf__lm_batch_create(const btf_direction *dirs, int n_dirs,
                                const btf_lm_settings *settings, btf__lmb_isa isa,
                                const btf_allocator *allocator, btf__lm_batch **out,
                                btf_error *err);
btf_result btf__lm_batch_create_shape(const btf_direction *dirs, int n_dirs,
                                      const btf_lm_settings *settings, btf_lobe_shape shape,
                                      btf__lmb_isa isa, const btf_allocator *allocator,
                                      btf__lm_batch **out, btf_error *err);
void btf__lm_batch_destroy(btf__lm_batch *b);
/* Shared-shape batches: adds the diffuse term k_c max(u_z, 0)^exponent
 * (exponent 1: Lambertian, 0: constant) to the lobe, k_c solved in the
 * variable projection with the same bound as rho; the fits are written as
 * two lobes, the second at direction (0, 0, 1) with that exponent. */
btf_result btf__lm_batch_set_diffuse(btf__lm_batch *b, double exponent, btf_error *err);
btf__lmb_isa btf__lm_batch_isa(const btf__lm_batch *b);

/* Per channel: fits count texels, texel i's n_dirs samples at y + i * stride,
 * into out[i] (one lobe). Shared shape: count texels, texel i's three
 * channels at y + i * stride + c * n_dirs, jointly into out[3 * i + c].
 * chi2_start / chi2_end are the float chi-squares the LM saw (per channel).
 * Fails with BTF_ERROR_BAD_VALUE on a non-finite sample, naming it. */
btf_result btf__lm_batch_fit(btf__lm_batch *b, const float *y, size_t stride, size_t count,
                             btf_lafortune_fit *out, btf_error *err);

/* Only the data-driven start of each fit (rho, dx, dy, dz, n into
 * params + 5 * i): what a baseline fitter is started from in `btf bench`.
 * Per-channel batches only. */
btf_result btf__lm_batch_start(btf__lm_batch *b, const float *y, size_t stride, size_t count,
                               float *params, btf_error *err);

/* The one-lobe model values of count parameter sets (5 floats each, at
 * params + i * param_stride) at every direction, into out + i * out_stride
 * (n_dirs floats): the vectorised btf_lafortune_eval, within a few float
 * ulps of it. */
void btf__lm_batch_eval(btf__lm_batch *b, const float *params, size_t param_stride, size_t count,
                        float *out, size_t out_stride);

/* ---- the SIMD kernels, one copy per ISA (lm_batch_kernel.h) ---- */

/* Per-lane inputs of an evaluation pass. */
typedef struct btf__lmb_lanes {
    float dx[BTF__LMB_W], dy[BTF__LMB_W], dz[BTF__LMB_W];
    float e1x[BTF__LMB_W], e1y[BTF__LMB_W], e1z[BTF__LMB_W];
    float e2x[BTF__LMB_W], e2y[BTF__LMB_W], e2z[BTF__LMB_W];
    float m[BTF__LMB_W];        /* ln of the exponent: the kernel takes its exp, vectorised */
    float rho0[BTF__LMB_W];     /* albedo the residual is taken against */
    float rho0x[2][BTF__LMB_W]; /* eval3: those of channels 1 and 2 (rho0: channel 0) */
    float kd0[3][BTF__LMB_W];   /* eval3d: the diffuse albedos the residual is taken against */
} btf__lmb_lanes;

/* Sums of an evaluation pass, per lane, with r0 = y - rho0 g and
 * D = (dg/da, dg/db, dg/dln n). */
enum {
    BTF__LMB_A = 0,  /* sum r0^2 */
    BTF__LMB_B = 1,  /* sum r0 g */
    BTF__LMB_G = 2,  /* sum g^2 */
    BTF__LMB_S = 3,  /* 6: D_k D_l, (00 01 02 11 12 22) */
    BTF__LMB_P = 9,  /* 3: g D_k */
    BTF__LMB_T = 12, /* 3: r0 D_k */
    BTF__LMB_NSUMS = 15
};

/* Sums of a shared-shape evaluation pass (eval3), per lane: the lobe's G, S
 * and P as above, and per channel c at BTF__LMB3_CH(c): A, B and T (3) of
 * that channel's residual r0 = y_c - rho0_c g. */
enum {
    BTF__LMB3_G = 0,
    BTF__LMB3_S = 1,   /* 6 */
    BTF__LMB3_P = 7,   /* 3 */
    BTF__LMB3_C0 = 10, /* 5 per channel: A, B, T0, T1, T2 */
    BTF__LMB3_NSUMS = 25
};
#define BTF__LMB3_CH(c) (BTF__LMB3_C0 + 5 * (c))

/* Sums of a shared-shape pass with the diffuse term z (eval3d), per lane:
 * the lobe's G, S, P as above, H = sum g z, Q (3) = sum z D, and per
 * channel c at BTF__LMBD_CH(c): A, B, C = sum r0 z, T (3) of that channel's
 * residual r0 = y_c - rho0_c g - kd0_c z. */
enum {
    BTF__LMBD_G = 0,
    BTF__LMBD_S = 1,   /* 6 */
    BTF__LMBD_P = 7,   /* 3 */
    BTF__LMBD_H = 10,  /* 1 */
    BTF__LMBD_Q = 11,  /* 3 */
    BTF__LMBD_C0 = 14, /* 6 per channel: A, B, C, T0, T1, T2 */
    BTF__LMBD_NSUMS = 32
};
#define BTF__LMBD_CH(c) (BTF__LMBD_C0 + 6 * (c))

/* Sums of the start pass per lane for two candidate directions (6 each):
 * weighted least squares of ln y = ln rho + n ln c with weights y^2. */
enum {
    BTF__LMR_SW = 0,
    BTF__LMR_SX,
    BTF__LMR_SXX,
    BTF__LMR_SY,
    BTF__LMR_SXY,
    BTF__LMR_CNT,
    BTF__LMR_NSUMS
};

/* The start passes share ln c: the start kernel stores it per candidate,
 * sample and lane (n rows of W lanes a candidate), as ln max(c, 1e-30) where
 * c > 0 and BTF__LMB_LC_OFF where it is not, so that exp(n lc) is exactly the
 * kernels' c^n for every c; chi2x2 and the first eval read it back instead of
 * taking three more logarithms a sample. */
#define BTF__LMB_LC_OFF (-1e30f)

typedef struct btf__lmb_kernels {
    /* y: n rows of W lanes. lc: NULL, or the start kernel's ln c of both
     * candidates, of which lane l's direction is candidate 1 where pick[l] is
     * -1 and candidate 0 where it is 0. */
    void (*eval)(int n, const float *ux, const float *uy, const float *uz, const float *y,
                 const btf__lmb_lanes *in, const float *lc, const int *pick,
                 float sums[BTF__LMB_NSUMS][BTF__LMB_W]);
    /* d: [candidate][xyz][lane]; floor: per lane, samples at or below it are
     * left out; lc_out: 2 x n rows of W lanes, ln c of each candidate. */
    void (*start)(int n, const float *ux, const float *uy, const float *uz, const float *y,
                  const float d[2][3][BTF__LMB_W], const float *floor,
                  float sums[2][BTF__LMR_NSUMS][BTF__LMB_W], float *lc_out);
    /* values of one lobe p (rho, dx, dy, dz, n) at n_pad directions (a multiple of W,
     * padded with zero directions) into out[n_pad]. */
    void (*model)(int n_pad, const float *ux, const float *uy, const float *uz, const float *p,
                  float *out);
    /* per lane: sum y^2, the three brightest positive samples (index -1: none;
     * the first of equal values wins), and whether every sample is finite (-1) */
    void (*scan)(int n, const float *y, float *yy, int top_i[3][BTF__LMB_W],
                 float top_v[3][BTF__LMB_W], int *finite);
    /* sums A, B, G of two candidate lobes (ln c from the start kernel,
     * exponent, rho0) per lane */
    void (*chi2x2)(int n, const float *y, const float *lc, const float ne[2][BTF__LMB_W],
                   const float rho0[2][BTF__LMB_W], float sums[2][3][BTF__LMB_W]);
    /* chi2x2 of the three channels at once (y: 3 blocks of n rows of W
     * lanes, rho0 per channel): each candidate's lobe value is computed once
     * for all three, the sums are those of three chi2x2 calls bit for bit */
    void (*chi2x2x3)(int n, const float *y, const float *lc, const float ne[2][BTF__LMB_W],
                     const float rho0[3][2][BTF__LMB_W], float sums[3][2][3][BTF__LMB_W]);
    /* the shared-shape pass: y holds 3 blocks (R, G, B) of n rows of W lanes;
     * lc and pick as for eval */
    void (*eval3)(int n, const float *ux, const float *uy, const float *uz, const float *y,
                  const btf__lmb_lanes *in, const float *lc, const int *pick,
                  float sums[BTF__LMB3_NSUMS][BTF__LMB_W]);
    /* the shared-shape pass with the diffuse term: z holds its basis value
     * at each direction (n floats) */
    void (*eval3d)(int n, const float *ux, const float *uy, const float *uz, const float *z,
                   const float *y, const btf__lmb_lanes *in, const float *lc, const int *pick,
                   float sums[BTF__LMBD_NSUMS][BTF__LMB_W]);
} btf__lmb_kernels;

extern const btf__lmb_kernels btf__lmb_kernels_generic;
#if defined(__x86_64__) || defined(__i386__)
#define BTF__LMB_HAVE_AVX2 1
extern const btf__lmb_kernels btf__lmb_kernels_avx2;
extern const btf__lmb_kernels btf__lmb_kernels_avx512;
#endif

#endif
