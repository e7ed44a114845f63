/* The batched fitter's kernels for AVX2 + FMA (this file is compiled with
 * -mavx2 -mfma -ffp-contract=fast; lm_batch.c picks it at run time only on a
 * CPU that has both). */
#include "fit/lm_batch.h"

#if defined(BTF__LMB_HAVE_AVX2)
#if !defined(__AVX2__) || !defined(__FMA__)
#error "lm_batch_avx2.c must be compiled with -mavx2 -mfma"
#endif
#define BTF__LMB_KERNELS btf__lmb_kernels_avx2
#define BTF__LMB_VW      8
#include "fit/lm_batch_kernel.h"
#endif
#if !defined(BTF__LMB_HAVE_AVX2)
/* ISO C wants a declaration in every translation unit. */
typedef int btf__lmb_no_avx2;
#endif
