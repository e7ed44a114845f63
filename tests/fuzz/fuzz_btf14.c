/* The Bonn BTF database `.btf` reader (dataset_ubo2014.c) through
 * btf_dataset_open and btf_dataset_load_view: whatever the bytes, the open
 * either fails with a message or gives a dataset whose sizes, directions and
 * decoded views keep the promises of btf_dataset.h (sorted directions above
 * the surface, finite non-negative samples). */
#include "btf_fuzz.h"

#include "btf/btf_dataset.h"

#include <math.h>
#include <stdio.h>

/* A fuzzer's inputs are small, so are the views they can describe; the
 * budget check is exercised all the same. */
#define FUZZ_BUDGET ((size_t)64 << 20)
#define FUZZ_VIEWS  4

int btf_fuzz_btf14(const uint8_t *data, size_t size) {
    char path[512];
    if (!btf_fuzz_write_temp("btf14", ".btf", data, size, path, sizeof path))
        return 0;
    btf_dataset_open_info oi = {.path = path, .memory_budget = FUZZ_BUDGET, .threads = 1};
    btf_dataset *ds = NULL;
    btf_error err;
    err.message[0] = '\0';
    btf_result r = btf_dataset_open(&oi, &ds, &err);
    if (r != BTF_OK) {
        if (!err.message[0])
            btf_fuzz_fail("btf14", "error without a message");
        if (ds)
            btf_fuzz_fail("btf14", "failed open returned a dataset");
        remove(path);
        return 0;
    }
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    if (d.layout != BTF_LAYOUT_UBO2014 || !btf_dataset_container(ds))
        btf_fuzz_fail("btf14", "a .btf opened as another layout");
    if (d.width < 1 || d.height < 1 || d.n_views < 1 || d.n_lights < 1)
        btf_fuzz_fail("btf14", "success with a non-positive size or count");
    if ((long long)d.n_images != (long long)d.n_views * d.n_lights || d.n_missing != 0)
        btf_fuzz_fail("btf14", "images are not views x lights");
    for (int v = 0; v < d.n_views; v++) {
        const btf_direction *vd = btf_dataset_view_dir(ds, v);
        if (!vd || !(vd->theta_deg >= 0.0f && vd->theta_deg <= 90.0f) || !isfinite(vd->phi_deg))
            btf_fuzz_fail("btf14", "view direction out of range");
        if (v > 0) {
            const btf_direction *p = btf_dataset_view_dir(ds, v - 1);
            if (p->theta_deg > vd->theta_deg ||
                (p->theta_deg == vd->theta_deg && p->phi_deg >= vd->phi_deg))
                btf_fuzz_fail("btf14", "views not sorted by (theta, phi) or repeated");
        }
        if (btf_dataset_light_count(ds, v) != d.n_lights)
            btf_fuzz_fail("btf14", "a view with another light count");
    }
    for (int v = 0; v < d.n_views && v < FUZZ_VIEWS; v++) {
        btf_view_data vw = {0};
        err.message[0] = '\0';
        r = btf_dataset_load_view(ds, v, &vw, &err);
        if (r != BTF_OK) {
            if (!err.message[0])
                btf_fuzz_fail("btf14", "view error without a message");
            if (vw.samples)
                btf_fuzz_fail("btf14", "failed view left samples");
            continue;
        }
        if (vw.width != d.width || vw.height != d.height || vw.n_lights != d.n_lights)
            btf_fuzz_fail("btf14", "view of another size");
        size_t n = (size_t)vw.width * (size_t)vw.height * 3 * (size_t)vw.n_lights;
        for (size_t i = 0; i < n; i++)
            if (!isfinite(vw.samples[i]) || vw.samples[i] < 0.0f)
                btf_fuzz_fail("btf14", "NaN, Inf or negative sample accepted");
        btf_view_data_free(&vw);
    }
    btf_dataset_close(ds);
    remove(path);
    return 0;
}
