/* OpenEXRCore helpers shared by the image and material writers. */
#include "core/exr_util.h"

#include <string.h>

static exr_result_t compress_exact_size_safe(exr_encode_pipeline_t *enc) {
    const btf__exr_compress_guard *guard = enc->encoding_user_data;
    exr_result_t rv = guard->inner(enc);
    if (rv == EXR_ERR_SUCCESS && enc->compressed_bytes == enc->packed_bytes &&
        enc->compressed_buffer != enc->packed_buffer && enc->packed_bytes > 0)
        memcpy(enc->compressed_buffer, enc->packed_buffer, enc->packed_bytes);
    return rv;
}

void btf__exr_guard_compression(exr_encode_pipeline_t *enc, btf__exr_compress_guard *guard) {
    if (!enc->compress_fn || enc->compress_fn == compress_exact_size_safe)
        return;
    guard->inner = enc->compress_fn;
    enc->encoding_user_data = guard;
    enc->compress_fn = compress_exact_size_safe;
}
