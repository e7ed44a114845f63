/* The RTI .lp light-position parser on raw bytes. */
#include "btf_fuzz.h"
#include "dataset/dataset_internal.h"

#include <math.h>
#include <string.h>

int btf_fuzz_lp(const uint8_t *data, size_t size) {
    btf__lp lp;
    btf_error err;
    err.message[0] = '\0';
    btf_result r = btf__lp_parse((const char *)data, size, "fuzz.lp", NULL, &lp, &err);
    if (r != BTF_OK) {
        if (!err.message[0])
            btf_fuzz_fail("lp", "error without a message");
        if (lp.entries != NULL || lp.count != 0)
            btf_fuzz_fail("lp", "failed parse left entries behind");
        return 0;
    }
    if (lp.count <= 0 || !lp.entries)
        btf_fuzz_fail("lp", "success with no entries");
    if (lp.declared < -1)
        btf_fuzz_fail("lp", "negative declared count");
    int prev_line = 0;
    for (int i = 0; i < lp.count; i++) {
        const btf__lp_entry *e = &lp.entries[i];
        if (!e->file || !e->file[0])
            btf_fuzz_fail("lp", "entry without a file name");
        if (!isfinite(e->x) || !isfinite(e->y) || !isfinite(e->z))
            btf_fuzz_fail("lp", "non-finite light vector accepted");
        if (e->x == 0.0f && e->y == 0.0f && e->z == 0.0f)
            btf_fuzz_fail("lp", "zero light vector accepted");
        if (e->line <= prev_line)
            btf_fuzz_fail("lp", "line numbers not increasing");
        prev_line = e->line;
        /* The file name is a copy of bytes of the input. */
        if (strlen(e->file) > size)
            btf_fuzz_fail("lp", "file name longer than the input");
    }
    btf__lp_free(&lp, NULL);
    return 0;
}
