/* The UBO2003/UTIA file and folder name parser on arbitrary strings. */
#include "btf_fuzz.h"
#include "dataset/dataset_internal.h"

#include <math.h>
#include <string.h>

static void check_angles(float theta, float phi) {
    if (!isfinite(theta) || !isfinite(phi))
        btf_fuzz_fail("names", "accepted a non-finite angle");
    if (theta < 0.0f || theta > 90.0f)
        btf_fuzz_fail("names", "accepted theta outside [0, 90]");
    if (phi < 0.0f || phi >= 360.0f)
        btf_fuzz_fail("names", "phi not normalised to [0, 360)");
}

int btf_fuzz_names(const uint8_t *data, size_t size) {
    /* File names are short; a NUL ends one, as it would in a directory entry. */
    char name[512];
    size_t n = size < sizeof name - 1 ? size : sizeof name - 1;
    memcpy(name, data, n);
    name[n] = '\0';

    char why[256];
    btf__ubo_name u;
    memset(why, 0, sizeof why);
    btf__name_status st = btf__parse_ubo_name(name, &u, why, sizeof why);
    if (st == BTF__NAME_OK) {
        check_angles(u.tl, u.pl);
        check_angles(u.tv, u.pv);
        if (u.format == BTF_IMAGE_FORMAT_UNKNOWN)
            btf_fuzz_fail("names", "accepted a name without an image extension");
        if (u.index < -1)
            btf_fuzz_fail("names", "negative index prefix");
    } else if (st == BTF__NAME_BAD) {
        if (!why[0] || !memchr(why, '\0', sizeof why))
            btf_fuzz_fail("names", "BAD without a reason");
    } else if (st != BTF__NAME_NO_MATCH) {
        btf_fuzz_fail("names", "unknown status");
    }

    /* A tiny buffer for the reason must be honoured, not overrun. */
    char tiny[4] = {'x', 'x', 'x', 'x'};
    (void)btf__parse_ubo_name(name, &u, tiny, 1);
    if (tiny[1] != 'x' || tiny[2] != 'x' || tiny[3] != 'x')
        btf_fuzz_fail("names", "wrote past the reason buffer");

    float tv, pv;
    memset(why, 0, sizeof why);
    st = btf__parse_view_folder(name, &tv, &pv, why, sizeof why);
    if (st == BTF__NAME_OK)
        check_angles(tv, pv);
    else if (st == BTF__NAME_BAD && !why[0])
        btf_fuzz_fail("names", "folder BAD without a reason");
    return 0;
}
