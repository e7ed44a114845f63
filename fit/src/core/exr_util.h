/* OpenEXRCore helpers shared by the image and material writers. */
#ifndef BTF_EXR_INTERNAL_H
#define BTF_EXR_INTERNAL_H

#include <openexr.h>

/* OpenEXRCore 3.1 keeps zlib's output when it is exactly as long as the raw
 * chunk, but every reader takes a chunk of the raw length to be stored raw:
 * such a chunk reads back as garbage (upstream issue #2306, fixed in 3.4;
 * seen here on small half-float images and on one-scanline ZIP chunks).
 * Storing the raw bytes in that case is what the format means. The guard
 * wraps the pipeline's compress_fn after exr_encoding_choose_default_routines;
 * `guard` must outlive every exr_encoding_run of the pipeline. */
typedef struct btf__exr_compress_guard {
    exr_result_t (*inner)(exr_encode_pipeline_t *pipeline);
} btf__exr_compress_guard;

void btf__exr_guard_compression(exr_encode_pipeline_t *enc, btf__exr_compress_guard *guard);

#endif
