/* The public face of the batched one-lobe fitter (btf_model.h): the calls
 * of lm_batch.h under their public names. */
#include "fit/lm_batch.h"

#include "core/internal.h"

_Static_assert((int)BTF_LAFORTUNE_ISA_AUTO == (int)BTF__LMB_ISA_AUTO &&
                   (int)BTF_LAFORTUNE_ISA_GENERIC == (int)BTF__LMB_ISA_GENERIC &&
                   (int)BTF_LAFORTUNE_ISA_AVX2 == (int)BTF__LMB_ISA_AVX2 &&
                   (int)BTF_LAFORTUNE_ISA_AVX512 == (int)BTF__LMB_ISA_AVX512,
               "btf_lafortune_isa and btf__lmb_isa number the kernels alike");

const char *btf_lafortune_isa_name(btf_lafortune_isa isa) {
    return btf__lmb_isa_name((btf__lmb_isa)isa);
}

btf_lafortune_isa btf_lafortune_isa_best(void) {
    return (btf_lafortune_isa)btf__lmb_isa_best();
}

btf_result btf_lafortune_batch_create(const btf_lafortune_batch_info *info,
                                      btf_lafortune_batch **out, btf_error *err) {
    if (!info)
        return btf__lm_batch_create(NULL, 0, NULL, BTF__LMB_ISA_AUTO, NULL, out, err);
    if (out)
        *out = NULL;
    if (!(info->diffuse >= 0.0 && info->diffuse <= 500.0))
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "batch fitter: diffuse exponent %g outside [0, 500] (0: none)",
                         info->diffuse);
    if (info->diffuse > 0.0 && info->shape != BTF_LOBE_SHAPE_SHARED)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "batch fitter: the diffuse term needs the shared lobe shape");
    btf_result r = btf__lm_batch_create_shape(info->dirs, info->n_dirs, info->settings, info->shape,
                                              (btf__lmb_isa)info->isa, info->allocator, out, err);
    if (r == BTF_OK && info->diffuse > 0.0) {
        r = btf__lm_batch_set_diffuse(*out, info->diffuse, err);
        if (r != BTF_OK) {
            btf__lm_batch_destroy(*out);
            *out = NULL;
        }
    }
    return r;
}

void btf_lafortune_batch_destroy(btf_lafortune_batch *batch) {
    btf__lm_batch_destroy(batch);
}

btf_result btf_lafortune_batch_fit(btf_lafortune_batch *batch, const float *y, size_t stride,
                                   size_t count, btf_lafortune_fit *out, btf_error *err) {
    return btf__lm_batch_fit(batch, y, stride, count, out, err);
}

btf_result btf_lafortune_batch_start(btf_lafortune_batch *batch, const float *y, size_t stride,
                                     size_t count, float *params, btf_error *err) {
    return btf__lm_batch_start(batch, y, stride, count, params, err);
}
