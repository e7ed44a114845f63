/* The tuning constants of the Levenberg-Marquardt for Lafortune lobes, in one
 * place: the scalar fitter (model/) and the batched one (fit/lm_batch.c) must
 * step alike, or their results drift apart. Not installed. */
#ifndef BTF_MODEL_LM_TUNING_H
#define BTF_MODEL_LM_TUNING_H

/* The derivative of c^n has a factor c^(n-1) that grows without bound at the
 * terminator for n < 1: the base is clamped to this below in derivatives. */
#define LAF_BASE_EPS 1e-6
/* Samples below this fraction of the brightest do not enter the log-linear
 * start: their logarithm is dominated by noise. */
#define START_REL_FLOOR 1e-3
/* The exponent of a lobe whose start could not be estimated. */
#define START_N_DEFAULT 1.0
/* lambda is not driven below this: a pure Gauss-Newton step on the
 * near-singular alpha of a barely active lobe is never useful. */
#define LAMBDA_MIN 1e-12
/* The largest tangent offset a step may take: past ~1 rad the tangent
 * parameterisation no longer follows the sphere. */
#define MAX_TURN 0.5
/* Accepted steps in a row, each gaining less than ftol, that end the fit. */
#define SMALL_GAINS 3

#endif
