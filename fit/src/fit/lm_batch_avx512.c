/* The batched fitter's kernels for AVX-512F + FMA, one 16-float register per
 * pass (this file is compiled with -mavx512f -mfma -ffp-contract=fast;
 * lm_batch.c picks it at run time only on a CPU that has both). */
#include "fit/lm_batch.h"

#if defined(BTF__LMB_HAVE_AVX2)
#if !defined(__AVX512F__) || !defined(__FMA__)
#error "lm_batch_avx512.c must be compiled with -mavx512f -mfma"
#endif
#define BTF__LMB_KERNELS btf__lmb_kernels_avx512
#define BTF__LMB_VW      16
#include "fit/lm_batch_kernel.h"
#endif
#if !defined(BTF__LMB_HAVE_AVX2)
/* ISO C wants a declaration in every translation unit. */
typedef int btf__lmb_no_avx512;
#endif
