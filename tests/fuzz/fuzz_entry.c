/* libFuzzer's entry point for one harness, chosen at compile time with
 * -DBTF_FUZZ_TARGET=btf_fuzz_NAME (one executable a harness). */
#include "btf_fuzz.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    return BTF_FUZZ_TARGET(data, size);
}
