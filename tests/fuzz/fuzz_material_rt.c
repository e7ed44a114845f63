/* The material writer and reader as a pair. Mutated material files rarely
 * get past the CRC-32 of their header (fuzz_material), so this harness
 * builds the material from the input instead: sizes, model, precision,
 * which views are present, the raw bits of every parameter, coefficient and
 * direction, and one of the writer's test overrides (a wrong version, a part
 * count that disagrees with the parts, flipped checksum bits). The file is
 * written with valid checksums and read back: a clean write must read back
 * exactly (parameters rounded to half where stored as half), an override
 * must be refused with a message. */
#include "fuzz_material_input.h"

/* The next 4 bytes as a float's bits: NaN, Inf, denormals and huge values
 * all occur, as in a buggy fitter's output. */
static float next_float(input *in) {
    return float_of_bits(next_u32(in));
}

static void compare(const btf_material *w, const btf_material *r) {
    if (r->model != w->model || r->lobes != w->lobes || r->n_params != w->n_params ||
        r->width != w->width || r->height != w->height || r->n_views != w->n_views ||
        r->n_lights != w->n_lights || r->poly_degree != w->poly_degree ||
        r->precision != w->precision || (w->poly_degree > 0 && r->mapping != w->mapping))
        btf_fuzz_fail("material_rt", "header read back differently");
    if (strcmp(r->settings, w->settings) != 0)
        btf_fuzz_fail("material_rt", "settings read back differently");
    for (int i = 0; i < w->n_views; i++)
        if (r->view_dirs[i].theta_deg != w->view_dirs[i].theta_deg ||
            r->view_dirs[i].phi_deg != w->view_dirs[i].phi_deg)
            btf_fuzz_fail("material_rt", "view direction read back differently");
    for (int i = 0; i < w->n_lights; i++)
        if (r->light_dirs[i].theta_deg != w->light_dirs[i].theta_deg ||
            r->light_dirs[i].phi_deg != w->light_dirs[i].phi_deg)
            btf_fuzz_fail("material_rt", "light direction read back differently");
    size_t n = (size_t)w->width * w->height * 3 * (size_t)w->n_params;
    size_t np = (size_t)w->n_lights * 3 * (size_t)(w->poly_degree + 1);
    size_t nr = (size_t)w->n_lights * 6;
    for (int v = 0; v < w->n_views; v++) {
        if (!w->params[v] != !r->params[v])
            btf_fuzz_fail("material_rt", "a view's presence changed");
        if (!w->params[v])
            continue;
        for (size_t i = 0; i < n; i++) {
            float x = w->params[v][i];
            if (w->precision == BTF_PRECISION_HALF)
                x = btf_half_to_float(btf_float_to_half(x));
            if (r->params[v][i] != x)
                btf_fuzz_fail("material_rt", "a parameter read back differently");
        }
        if (w->poly_degree > 0) {
            for (size_t i = 0; i < np; i++)
                if (r->poly[v * np + i] != w->poly[v * np + i])
                    btf_fuzz_fail("material_rt", "a remap coefficient read back differently");
            for (size_t i = 0; i < nr; i++)
                if (r->poly_range[v * nr + i] != w->poly_range[v * nr + i])
                    btf_fuzz_fail("material_rt", "a remap range read back differently");
        }
    }
}

int btf_fuzz_material_rt(const uint8_t *data, size_t size) {
    if (size < 8)
        return 0;
    input in = {.p = data, .n = size};
    uint8_t b0 = next_byte(&in), b1 = next_byte(&in), b2 = next_byte(&in), b3 = next_byte(&in);
    btf_model_kind model = (btf_model_kind)(b0 % 4);
    int lobes = 1 + (b0 >> 2) % 3;
    int degree = model == BTF_MODEL_LAFORTUNE_POLY ? 1 + (b0 >> 4) % BTF_REMAP_MAX_DEGREE : 0;
    btf_precision precision = b0 & 0x80 ? BTF_PRECISION_FLOAT : BTF_PRECISION_HALF;
    int width = 1 + b1 % 4, height = 1 + (b1 >> 2) % 4;
    int n_views = 1 + (b1 >> 4) % 3, n_lights = 1 + (b1 >> 6) % 4;
    unsigned present = b2 & ((1u << n_views) - 1);
    /* One case in four carries an override the reader must catch (b3 >> 3 == 0
     * in case 0 writes the current version: no override). */
    bool refused_expected;
    btf__material_write_override ov =
        override_of(b3, BTF_MATERIAL_FORMAT_VERSION, &refused_expected);

    btf_direction vd[3], ld[4];
    for (int i = 0; i < n_views; i++)
        vd[i] = btf_direction_from_angles((float)(next_byte(&in) % 91),
                                          (float)(next_byte(&in) * 359 / 255));
    for (int i = 0; i < n_lights; i++)
        ld[i] = btf_direction_from_angles((float)(next_byte(&in) % 91),
                                          (float)(next_byte(&in) * 359 / 255));
    btf_sampling vs = {.kind = BTF_SAMPLING_CUSTOM, .count = n_views, .dirs = vd};
    btf_sampling ls = {.kind = BTF_SAMPLING_CUSTOM, .count = n_lights, .dirs = ld};
    btf_material_create_info ci = {.model = model,
                                   .lobes = model <= BTF_MODEL_LAFORTUNE_POLY ? lobes : 0,
                                   .width = width,
                                   .height = height,
                                   .poly_degree = degree,
                                   .mapping = (btf_mapping_kind)(b2 >> 7),
                                   .precision = precision,
                                   .views = &vs,
                                   .lights = &ls};
    btf_material m;
    btf_error err;
    if (btf_material_create(&ci, &m, &err) != BTF_OK)
        btf_fuzz_fail("material_rt", "create refused a valid description");
    snprintf(m.settings, sizeof m.settings, "fuzz=%02x%02x%02x%02x", b0, b1, b2, b3);
    size_t n = (size_t)width * height * 3 * (size_t)m.n_params;
    for (int v = 0; v < n_views; v++) {
        if (!(present >> v & 1))
            continue;
        if (btf_material_alloc_view(&m, v, &err) != BTF_OK)
            btf_fuzz_fail("material_rt", "alloc_view failed on a tiny view");
        for (size_t i = 0; i < n; i++)
            m.params[v][i] = next_float(&in);
    }
    if (degree > 0) {
        size_t np = (size_t)n_views * n_lights * 3 * (size_t)(degree + 1);
        for (size_t i = 0; i < np; i++)
            m.poly[i] = next_float(&in);
        for (size_t i = 0; i < (size_t)n_views * n_lights * 6; i++)
            m.poly_range[i] = next_float(&in);
    }

    char path[512];
    if (!btf_fuzz_write_temp("material_rt", ".exr", NULL, 0, path, sizeof path)) {
        btf_material_free(&m);
        return 0;
    }
    err.message[0] = '\0';
    btf_result wr = btf__material_write_ex(path, &m, &ov, &err);
    if (wr != BTF_OK) {
        /* Refused values (NaN, Inf, beyond half) or no view present: a
         * message, and the earlier (empty) file left as it was. */
        if (!err.message[0])
            btf_fuzz_fail("material_rt", "write error without a message");
        if (wr != BTF_ERROR_BAD_VALUE && wr != BTF_ERROR_INVALID_ARGUMENT) {
            fprintf(stderr, "material_rt: %s\n", err.message);
            btf_fuzz_fail("material_rt", "unexpected write error");
        }
        btf_material_free(&m);
        remove(path);
        return 0;
    }
    btf_material back;
    btf_material_read_info ri = {.path = path};
    err.message[0] = '\0';
    btf_result rr = btf_material_read(&ri, &back, &err);
    if (refused_expected) {
        if (rr == BTF_OK)
            btf_fuzz_fail("material_rt", "a wrong version, part count or checksum was accepted");
        if (!err.message[0])
            btf_fuzz_fail("material_rt", "refusal without a message");
    } else {
        if (rr != BTF_OK) {
            fprintf(stderr, "material_rt: %s\n", err.message);
            btf_fuzz_fail("material_rt", "a clean write did not read back");
        }
        compare(&m, &back);
        btf_material_free(&back);
    }
    btf_material_free(&m);
    remove(path);
    return 0;
}
