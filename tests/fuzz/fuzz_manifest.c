/* The btfkit dataset manifest (btfkit-dataset.txt) parser on raw bytes. */
#include "btf_fuzz.h"
#include "dataset/dataset_internal.h"

#include <math.h>
#include <string.h>

static void check_dirs(const float *angles, int n) {
    for (int i = 0; i < n; i++) {
        float theta = angles[2 * i], phi = angles[2 * i + 1];
        if (!isfinite(theta) || !isfinite(phi))
            btf_fuzz_fail("manifest", "non-finite angle accepted");
        if (theta < 0.0f || theta > 90.0f)
            btf_fuzz_fail("manifest", "theta outside [0, 90] accepted");
        if (phi < 0.0f || phi >= 360.0f)
            btf_fuzz_fail("manifest", "phi not normalised to [0, 360)");
    }
}

int btf_fuzz_manifest(const uint8_t *data, size_t size) {
    btf__manifest m;
    btf_error err;
    err.message[0] = '\0';
    btf_result r =
        btf__manifest_parse((const char *)data, size, "fuzz-manifest.txt", NULL, &m, &err);
    if (r != BTF_OK) {
        if (!err.message[0])
            btf_fuzz_fail("manifest", "error without a message");
        if (m.view_angles || m.light_angles)
            btf_fuzz_fail("manifest", "failed parse left tables behind");
        return 0;
    }
    if (m.version != 1)
        btf_fuzz_fail("manifest", "accepted a version other than 1");
    if (m.width <= 0 || m.height <= 0 || m.n_views <= 0 || m.n_lights <= 0)
        btf_fuzz_fail("manifest", "accepted a non-positive size or count");
    if (!m.view_angles || !m.light_angles)
        btf_fuzz_fail("manifest", "success without direction tables");
    check_dirs(m.view_angles, m.n_views);
    check_dirs(m.light_angles, m.n_lights);
    if (!memchr(m.material, '\0', sizeof m.material))
        btf_fuzz_fail("manifest", "material name not terminated");
    btf__manifest_free(&m, NULL);
    return 0;
}
