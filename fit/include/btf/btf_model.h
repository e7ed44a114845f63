/* btfkit: the reflectance models and their fit (see docs/model.md).
 *
 * - Lafortune lobes, evaluated as sum_j rho_j * max(d_j . u, 0)^n_j with the
 *   per-lobe parameter layout of btf_material.h (rho, dx, dy, dz, n), fitted
 *   per texel and channel by a Levenberg-Marquardt written for this model.
 * - The per-image polynomial remap M(Y) on s = clamp((Y - lo) / (hi - lo), 0, 1).
 * - The linear baselines: polynomial texture maps (6 coefficients) and
 *   order-2 hemispherical harmonics (9 coefficients).
 * - btf_fit_view: one view of a dataset into a material, threaded over texels.
 *
 * Directions are unit vectors in the surface frame (z = normal). Nothing here
 * does I/O. */
#ifndef BTF_MODEL_H
#define BTF_MODEL_H

#include "btf_common.h"
#include "btf_dataset.h"
#include "btf_limits.h"
#include "btf_material.h"
#include "btf_sampling.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- evaluation (the CPU side of what the shader computes) ---- */

/* sum over lobes of rho * max(d . u, 0)^n; params holds 5*lobes floats. */
float btf_lafortune_eval(const float *params, int lobes, float ux, float uy, float uz);
/* sum_j coeffs[j] * s^j with s = clamp((y - lo) / (hi - lo), 0, 1), s = 0 where hi <= lo. */
float btf_remap_eval(const float *coeffs, int degree, float lo, float hi, float y);
/* a0 lu^2 + a1 lv^2 + a2 lu lv + a3 lu + a4 lv + a5, with (lu, lv) = (ux, uy). */
float btf_ptm_eval(const float *a, float ux, float uy, float uz);
/* sum_k h[k] * H_k(u), the 9 order-2 hemispherical harmonics of docs/model.md. */
float btf_hsh_eval(const float *h, float ux, float uy, float uz);

/* ---- Levenberg-Marquardt settings and outcome ---- */

/* BTF_MAX_LOBES and BTF_LAFORTUNE_PARAMS: btf_limits.h */

typedef enum btf_lm_stop {
    BTF_LM_STOP_NONE = 0,  /* not fitted */
    BTF_LM_STOP_TRIVIAL,   /* no positive sample: the zero lobe is the least-squares optimum */
    BTF_LM_STOP_EXACT,     /* residual at the float precision of the data */
    BTF_LM_STOP_CONVERGED, /* relative chi-square change and step both below tolerance */
    BTF_LM_STOP_LAMBDA,    /* no step reduced chi-square before lambda reached lambda_max */
    BTF_LM_STOP_MAX_ITER,  /* iteration cap */
    BTF_LM_STOP_COUNT
} btf_lm_stop;

/* "none", "trivial", "exact", "converged", "lambda", "max-iter". */
const char *btf_lm_stop_name(btf_lm_stop stop);

/* Zero (or negative) members mean the default. */
typedef struct btf_lm_settings {
    int max_iterations;  /* LM trials per lobe stage; default 100 */
    double ftol;         /* relative chi-square change; default 1e-6 */
    double xtol;         /* step in radians of the lobe direction and in ln n; default 1e-5 */
    double lambda_start; /* default 1e-3 */
    double lambda_max;   /* default 1e10 */
    double n_min;        /* lowest exponent; default 0.5 */
    double n_max;        /* highest exponent; default 500 */
    /* The bound of every lobe: its value anywhere on the upper hemisphere is
     * at most rho_bound times the brightest sample of its texel and channel
     * (docs/model.md, "Bounded lobes"); default 2 */
    double rho_bound;
    /* An absolute cap of rho on top of that (0: none). btf_fit_view sets it
     * to the largest half float (65504) for a material stored at half
     * precision, so that no fitted lobe can overflow it. */
    double rho_max;
} btf_lm_settings;

#define BTF_LM_DEFAULT_MAX_ITERATIONS 100
#define BTF_LM_DEFAULT_FTOL           1e-6
#define BTF_LM_DEFAULT_XTOL           1e-5
#define BTF_LM_DEFAULT_LAMBDA_START   1e-3
#define BTF_LM_DEFAULT_LAMBDA_MAX     1e10
#define BTF_LM_DEFAULT_N_MIN          0.5
#define BTF_LM_DEFAULT_N_MAX          500.0
#define BTF_LM_DEFAULT_RHO_BOUND      2.0
/* The exponent of the diffuse term of `btf fit` (its default, and --diffuse;
 * btf_fit_view_info.diffuse) */
#define BTF_DIFFUSE_DEFAULT_EXPONENT 2.0

/* Fills the defaults into the zero members of a copy of `in` (NULL: all defaults). */
btf_lm_settings btf_lm_settings_resolve(const btf_lm_settings *in);

typedef struct btf_lafortune_fit {
    float params[BTF_LAFORTUNE_PARAMS * BTF_MAX_LOBES]; /* rho, dx, dy, dz, n per lobe */
    int lobes;
    int iterations;    /* LM trials over all lobe stages */
    double chi2_start; /* sum of squared residuals at the data-driven start */
    double chi2_end;   /* ... of the returned parameters (never above chi2_start) */
    btf_lm_stop stop;  /* why the last stage stopped */
} btf_lafortune_fit;

/* A per-thread fitting context for one set of light directions (its
 * workspace is reused from texel to texel; not shareable between threads). */
typedef struct btf_lafortune_fitter btf_lafortune_fitter;

typedef struct btf_lafortune_fitter_info {
    const btf_direction *dirs; /* n_dirs light directions (unit vectors) */
    int n_dirs;
    int lobes;                       /* 1..BTF_MAX_LOBES; 0 means 1 */
    const btf_lm_settings *settings; /* NULL: defaults */
    const btf_allocator *allocator;
    /* BTF_LOBE_SHAPE_SHARED: the fitter fits the three colour channels of a
     * texel jointly with btf_lafortune_fitter_fit_rgb (one direction and
     * exponent per lobe, a reflectance per channel) */
    btf_lobe_shape shape;
} btf_lafortune_fitter_info;

/* Fails with BTF_ERROR_INVALID_ARGUMENT when there are fewer directions than
 * free parameters (4 per lobe: rho, two for the direction, n) or a direction
 * is not finite. */
btf_result btf_lafortune_fitter_create(const btf_lafortune_fitter_info *info,
                                       btf_lafortune_fitter **out, btf_error *err);
void btf_lafortune_fitter_destroy(btf_lafortune_fitter *fitter);
/* Fits the n_dirs samples y (one per direction). Fails with BTF_ERROR_BAD_VALUE
 * on a NaN or infinite sample (naming its index); otherwise always succeeds
 * with finite parameters no worse than the start. */
btf_result btf_lafortune_fitter_fit(btf_lafortune_fitter *fitter, const float *y,
                                    btf_lafortune_fit *out, btf_error *err);

/* The shared-shape fit (a fitter created with BTF_LOBE_SHAPE_SHARED): the
 * 3 * n_dirs samples y (channel c at y + c * n_dirs) fitted jointly, the
 * chi-square summed over the channels. out[c] holds channel c's parameters
 * (the same directions and exponents in all three, rho per channel) and its
 * own chi2_start / chi2_end; iterations and stop are the joint fit's. Fails
 * like btf_lafortune_fitter_fit, and with BTF_ERROR_INVALID_ARGUMENT on a
 * fitter of the other shape (either way). */
btf_result btf_lafortune_fitter_fit_rgb(btf_lafortune_fitter *fitter, const float *y,
                                        btf_lafortune_fit out[3], btf_error *err);

/* One-shot convenience around the fitter. */
btf_result btf_lafortune_fit_samples(const float *y, const btf_direction *dirs, int n_dirs,
                                     int lobes, const btf_lm_settings *settings,
                                     btf_lafortune_fit *out, btf_error *err);

/* ---- the batched one-lobe fitter ----
 * The fitter btf_fit_view runs for one-lobe Lafortune models: the same
 * model, start and Levenberg-Marquardt as btf_lafortune_fitter, run on 16
 * texels at once across SIMD lanes in float. Every lane computes only from
 * its own texel's samples, so a fit's result does not depend on which lane,
 * batch or thread it ran in. Exposed for benchmarks (`btf bench`) and for
 * callers that fit many texels under one set of lights. */

/* The kernels, in order of width. */
typedef enum btf_lafortune_isa {
    BTF_LAFORTUNE_ISA_AUTO = 0, /* the widest of the ones below that the CPU has */
    BTF_LAFORTUNE_ISA_GENERIC,  /* portable vector code (SSE2 on x86-64) */
    BTF_LAFORTUNE_ISA_AVX2,     /* refused by create when the CPU lacks AVX2 or FMA */
    BTF_LAFORTUNE_ISA_AVX512,   /* refused by create when the CPU lacks AVX-512F or FMA */
} btf_lafortune_isa;

/* "generic", "avx2" or "avx512". */
const char *btf_lafortune_isa_name(btf_lafortune_isa isa);
/* What AUTO resolves to on this CPU. */
btf_lafortune_isa btf_lafortune_isa_best(void);

/* One per thread, for one set of light directions. */
typedef struct btf_lafortune_batch btf_lafortune_batch;

typedef struct btf_lafortune_batch_info {
    const btf_direction *dirs; /* n_dirs light directions (unit vectors) */
    int n_dirs;
    const btf_lm_settings *settings; /* NULL: defaults */
    btf_lafortune_isa isa;
    const btf_allocator *allocator;
    /* BTF_LOBE_SHAPE_SHARED: one joint fit of a texel's three channels */
    btf_lobe_shape shape;
    /* > 0 (shared shape only): one lobe plus the diffuse term
     * k_c max(u_z, 0)^diffuse per channel, the fit of `btf fit --diffuse`
     * (btf_fit_view_info.diffuse; at most 500): each out[3 * i + c] then has
     * 2 lobes, the second (k_c, 0, 0, 1, diffuse); its LM runs with 100
     * times the settings' ftol and lambda_start (docs/model.md, "One lobe
     * and a diffuse term"). 0: the lobe alone. */
    double diffuse;
} btf_lafortune_batch_info;

/* Fails with BTF_ERROR_INVALID_ARGUMENT on fewer than 4 directions or a
 * non-finite one, BTF_ERROR_UNSUPPORTED when the CPU lacks the ISA asked for. */
btf_result btf_lafortune_batch_create(const btf_lafortune_batch_info *info,
                                      btf_lafortune_batch **out, btf_error *err);
void btf_lafortune_batch_destroy(btf_lafortune_batch *batch);
/* Per-channel: fits count texels, texel i's n_dirs samples at y + i * stride,
 * into out[i] (one lobe). Shared shape: count texels, texel i's three
 * channels at y + i * stride + c * n_dirs, jointly into out[3 * i + c].
 * Fails with BTF_ERROR_BAD_VALUE on a non-finite sample, naming it. */
btf_result btf_lafortune_batch_fit(btf_lafortune_batch *batch, const float *y, size_t stride,
                                   size_t count, btf_lafortune_fit *out, btf_error *err);
/* Only the data-driven start of each fit (rho, dx, dy, dz, n into
 * params + 5 * i): what a baseline fitter is started from. Per-channel
 * batches only. */
btf_result btf_lafortune_batch_start(btf_lafortune_batch *batch, const float *y, size_t stride,
                                     size_t count, float *params, btf_error *err);

/* ---- polynomial remap ---- */

#define BTF_REMAP_LEVELS 256 /* BTF_REMAP_MAX_DEGREE: btf_limits.h */

typedef struct btf_remap_report {
    double sse_identity; /* sum over texels of (X - Y)^2 */
    double sse_remap;    /* sum over texels of (X - M(Y))^2 with the stored coefficients */
    int levels_used;     /* occupied levels of Y */
    int identity;        /* 1 when the fit was worse and the identity line was stored */
} btf_remap_report;

/* Fits the remap of one image and channel: model[i * model_stride] is the
 * Lafortune reconstruction Y and measured[i * measured_stride] the measured X
 * of texel i < count. Writes degree+1 monomial coefficients in s and the range
 * (range[0] = lo, range[1] = hi = min and max of Y) such that
 * btf_remap_eval(coeffs, degree, lo, hi, Y) approximates X. Non-finite input
 * is refused with BTF_ERROR_BAD_VALUE. report may be NULL. */
btf_result btf_remap_fit(const float *model, size_t model_stride, const float *measured,
                         size_t measured_stride, size_t count, int degree, btf_mapping_kind mapping,
                         float *coeffs, float range[2], btf_remap_report *report, btf_error *err);

/* ---- linear baselines (PTM, HSH) ---- */

#define BTF_PTM_COEFFS 6
#define BTF_HSH_COEFFS 9

/* Writes the basis functions of model (PTM or HSH) at u into out; returns
 * their count, or 0 for a model that is not linear. */
int btf_linear_basis(btf_model_kind model, float ux, float uy, float uz, double *out);

typedef struct btf_linear_fitter btf_linear_fitter;

/* Precomputes the least-squares solve for one set of directions. Fails when
 * there are fewer directions than coefficients. Rank-deficient direction sets
 * (duplicates, one plane) are solved with a small ridge. */
btf_result btf_linear_fitter_create(btf_model_kind model, const btf_direction *dirs, int n_dirs,
                                    const btf_allocator *allocator, btf_linear_fitter **out,
                                    btf_error *err);
/* Coefficients of the n_dirs samples y; thread-safe on a shared fitter. */
void btf_linear_fitter_fit(const btf_linear_fitter *fitter, const float *y, float *coeffs);
void btf_linear_fitter_destroy(btf_linear_fitter *fitter);

/* ---- one view of a dataset into a material ---- */

/* Called on the calling thread with the fraction done in [0, 1]. */
typedef void (*btf_progress_fn)(void *user, double fraction);

/* Buffers btf_fit_view keeps from one call to the next. A view of a
 * LAFORTUNE_POLY material needs two image-major copies of its samples
 * (2 * 3 * width * height * n_lights floats: 128 MiB at 256 x 256 x 81);
 * allocated per call, memory of that size comes fresh from the system and
 * every page of it is faulted in and zeroed again for each view. Passed in
 * btf_fit_view_info, a workspace keeps them: a buffer grows when a view needs
 * more and is otherwise reused, so a loop over views pays for the memory
 * once. The fitted values do not depend on whether, or which, workspace is
 * used. One workspace serves one btf_fit_view call at a time (calls that run
 * at once need one each); it does not tie itself to a material, a size or a
 * model, so consecutive views may differ in all of them. */
typedef struct btf_fit_workspace btf_fit_workspace;

/* Creates an empty workspace (no buffers yet) whose buffers come from
 * allocator (NULL: malloc). Fails with BTF_ERROR_INVALID_ARGUMENT when out is
 * NULL and BTF_ERROR_OUT_OF_MEMORY when the allocator fails. */
btf_result btf_fit_workspace_create(const btf_allocator *allocator, btf_fit_workspace **out,
                                    btf_error *err);
/* Frees the workspace and its buffers; NULL is ignored. */
void btf_fit_workspace_destroy(btf_fit_workspace *workspace);

typedef struct btf_fit_view_info {
    const btf_view_data *data; /* samples[((t*3)+c)*n_lights + l] */
    btf_material *material;    /* params[view] is allocated when NULL */
    int view;                  /* index into the material's views */
    btf_model_kind model;      /* must equal material->model */
    int lobes;                 /* Lafortune models: must equal material->lobes (0: material's) */
    /* > 0: one lobe plus the diffuse term k_c max(u_z, 0)^diffuse per
     * channel, fitted jointly by the batched fitter and stored as two lobes,
     * the second at direction (0, 0, 1) with exponent `diffuse` (at most
     * 500; `btf fit --diffuse`: BTF_DIFFUSE_DEFAULT_EXPONENT; docs/model.md,
     * "One lobe and a diffuse term"); needs a Lafortune material of the
     * shared shape with 2 lobes. 0: none. */
    double diffuse;
    btf_lm_settings lm;       /* zero members: defaults */
    int poly_degree;          /* LAFORTUNE_POLY: must equal material->poly_degree */
    btf_mapping_kind mapping; /* LAFORTUNE_POLY: must equal material->mapping */
    int threads;              /* 0 or 1: the calling thread only */
    btf_progress_fn progress; /* optional */
    void *progress_user;
    /* optional; NULL: the buffers are allocated (from the material's
     * allocator) and freed within the call */
    btf_fit_workspace *workspace;
} btf_fit_view_info;

typedef struct btf_fit_view_stats {
    size_t texels;
    size_t fits;           /* Lafortune models: texels * 3 per-channel, texels shared;
                              0 for PTM/HSH */
    int iterations_median; /* LM trials per fit */
    int iterations_p99;
    double iterations_mean;
    size_t stop_counts[BTF_LM_STOP_COUNT];
    size_t remap_identity; /* images whose remap fell back to the identity */
    double seconds_fit;    /* per-texel fits (LM, or the linear solve) */
    double seconds_poly;   /* polynomial remap */
    double seconds_total;
    double mae, rmse; /* of the stored model against the samples, all channels */
    double mae_channel[3], rmse_channel[3];
} btf_fit_view_stats;

/* Fits every texel and channel of info->data into material->params[view]
 * (in the material's lobe shape: a shared shape is one joint fit per texel,
 * its direction and exponent written to all three channels; at half
 * precision rho is capped at 65504, btf_lm_settings.rho_max) and, for
 * BTF_MODEL_LAFORTUNE_POLY, the remap of every (light, channel) into
 * material->poly / poly_range. The result does not depend on the thread count.
 * Fails with BTF_ERROR_MISMATCH when the material's size, lights or settings
 * disagree with the data, BTF_ERROR_BAD_VALUE on a non-finite sample (naming
 * view, texel, channel and light), BTF_ERROR_INVALID_ARGUMENT on fewer lights
 * than parameters, BTF_ERROR_OUT_OF_MEMORY when a buffer (of the workspace or
 * the call) cannot be allocated. stats may be NULL. */
btf_result btf_fit_view(const btf_fit_view_info *info, btf_fit_view_stats *stats, btf_error *err);

#ifdef __cplusplus
}
#endif

#endif /* BTF_MODEL_H */
