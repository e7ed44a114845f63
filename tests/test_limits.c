/* One set of limits for the fitter, the material file, libbtf_vk and the
 * shaders (btf_limits.h, btf_gpu_layout.h), enforced by one
 * btf_material_validate. This test fails when a part drifts:
 *   - at compile time, where one header restates another's number;
 *   - the fitter, btf_material_create, the writer and the reader accept a
 *     material at the limits and refuse one past them, alike;
 *   - files written before the limits were unified, within them, still read;
 *   - the compiled SPIR-V (embedded in libbtf_vk) carries the bindings, sets,
 *     vertex locations, specialisation ids, array lengths and buffer offsets
 *     of btf_gpu_layout.h, and the shader sources take them from that header
 *     instead of writing numbers of their own. */
#include "btf/btf_gpu_layout.h"
#include "btf/btf_interp.h"
#include "btf/btf_limits.h"
#include "btf/btf_material.h"
#include "btf/btf_model.h"
#include "test_util.h"

#ifdef BTF_TEST_SHADERS
#include "btf_shaders/btf_material_compressed_frag.h"
#include "btf_shaders/btf_material_frag.h"
#include "btf_shaders/btf_vertex_vert.h"
#include "btf_vk.h"
#endif

#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* ---- compile time: every restated number is the same number ---- */

_Static_assert(BTF_INTERP_MAX_DIRECTIONS == BTF_MAX_DIRECTIONS,
               "interpolation and material direction counts");
_Static_assert(BTF_MAX_DIRECTIONS <= 65535, "lookup tables hold direction indices as uint16");
_Static_assert(BTF_GPU_MAX_GROUPS == (3 * BTF_LAFORTUNE_PARAMS * BTF_MAX_LOBES + 3) / 4,
               "parameter groups of the largest material");
_Static_assert(BTF_GPU_GROUPS(1) == 4 && BTF_GPU_GROUPS(4) == 15, "15 floats a lobe, 4 a group");
_Static_assert(BTF_GPU_REMAP_MAX_VEC4S == BTF_GPU_REMAP_VEC4S(BTF_REMAP_MAX_DEGREE),
               "remap record of the highest degree");
_Static_assert(BTF_GPU_REMAP_FLOATS(4) == BTF_GPU_REMAP_COEFFS + 3 * 5,
               "lo[3], inv[3], then D + 1 coefficients of 3 channels");
_Static_assert(BTF_GPU_REMAP_INV == BTF_GPU_REMAP_LO + 3 && BTF_GPU_REMAP_COEFFS == 6,
               "remap record: lo[3], inv[3], a_j[3]");
_Static_assert(BTF_GPU_WALK_TRI == BTF_GPU_WALK_AFFINE_FLOATS + BTF_GPU_WALK_LINKS,
               "a walk triangle is btf_interp_walk's affine[12] then links[8]");
_Static_assert(BTF_GPU_WALK_TRI_LINKS == BTF_GPU_WALK_TRI_AFFINE + BTF_GPU_WALK_AFFINE_FLOATS &&
                   BTF_GPU_WALK_TRI_CORNERS == BTF_GPU_WALK_TRI_LINKS &&
                   BTF_GPU_WALK_TRI_NEIGHBOURS == BTF_GPU_WALK_TRI_LINKS + 4,
               "links: 3 corners, 0, 3 neighbours, 0");
_Static_assert(BTF_GPU_WALK_LIGHT + BTF_GPU_WALK_TRIANGLES < BTF_GPU_WALK_TOTAL &&
                   BTF_GPU_WALK_TOTAL < BTF_GPU_WALK_HEADER,
               "walk header entries fit the header");
#ifdef BTF_TEST_SHADERS
_Static_assert(BTF_VK_MAX_LIGHTS == BTF_GPU_MAX_LIGHTS, "libbtf_vk's lights are the shader's");
#endif

/* ---- the CPU side: fitter, create, writer, reader ---- */

static void make_samplings(int n, btf_sampling *views, btf_sampling *lights) {
    float t[2 * 32];
    assert_true(n <= 32);
    for (int i = 0; i < n; i++) {
        t[2 * i] = (float)(i * 70) / (float)(n - 1);
        t[2 * i + 1] = (float)((i * 47) % 360);
    }
    assert_int_equal(btf_sampling_from_angles(t, n, NULL, views, NULL), BTF_OK);
    assert_int_equal(btf_sampling_from_angles(t, n, NULL, lights, NULL), BTF_OK);
}

static void test_fitter_limits(void **state) {
    (void)state;
    btf_sampling views, lights;
    make_samplings(32, &views, &lights);
    btf_error err = {0};
    btf_lafortune_fitter *f = NULL;
    btf_lafortune_fitter_info fi = {
        .dirs = lights.dirs, .n_dirs = lights.count, .lobes = BTF_MAX_LOBES};
    assert_int_equal(btf_lafortune_fitter_create(&fi, &f, &err), BTF_OK);
    btf_lafortune_fitter_destroy(f);
    f = NULL;
    fi.lobes = BTF_MAX_LOBES + 1;
    assert_int_not_equal(btf_lafortune_fitter_create(&fi, &f, &err), BTF_OK);
    assert_null(f);

    float y[64], x[64], coeffs[BTF_REMAP_MAX_DEGREE + 2], range[2];
    for (int i = 0; i < 64; i++) {
        y[i] = (float)i / 63.0f;
        x[i] = y[i] * y[i];
    }
    assert_int_equal(btf_remap_fit(y, 1, x, 1, 64, BTF_REMAP_MAX_DEGREE, BTF_MAPPING_MEAN, coeffs,
                                   range, NULL, &err),
                     BTF_OK);
    assert_int_not_equal(btf_remap_fit(y, 1, x, 1, 64, BTF_REMAP_MAX_DEGREE + 1, BTF_MAPPING_MEAN,
                                       coeffs, range, NULL, &err),
                         BTF_OK);
    btf_sampling_free(&views);
    btf_sampling_free(&lights);
}

static void fill(btf_material *m) {
    for (int v = 0; v < m->n_views; v++) {
        assert_int_equal(btf_material_alloc_view(m, v, NULL), BTF_OK);
        size_t n = (size_t)m->width * (size_t)m->height * 3 * (size_t)m->n_params;
        for (size_t i = 0; i < n; i++)
            m->params[v][i] = (float)((i * 7 + (size_t)v) % 13) / 13.0f;
    }
    size_t images = (size_t)m->n_views * (size_t)m->n_lights * 3;
    for (size_t i = 0; i < images * (size_t)(m->poly_degree + 1); i++)
        m->poly[i] = (float)(i % 5) * 0.25f;
    for (size_t i = 0; i < images; i++) {
        m->poly_range[2 * i] = 0.0f;
        m->poly_range[2 * i + 1] = 1.0f;
    }
}

/* A material at every limit at once is created, validated, written, read
 * back and fitted into; one lobe or one degree more is refused by each. */
static void test_material_limits(void **state) {
    (void)state;
    btf_sampling views, lights;
    make_samplings(4, &views, &lights);
    btf_material_create_info ci = {.model = BTF_MODEL_LAFORTUNE_POLY,
                                   .lobes = BTF_MAX_LOBES,
                                   .width = 3,
                                   .height = 2,
                                   .poly_degree = BTF_REMAP_MAX_DEGREE,
                                   .views = &views,
                                   .lights = &lights};
    btf_material m;
    btf_error err = {0};
    assert_int_equal(btf_material_create(&ci, &m, &err), BTF_OK);
    assert_int_equal(m.n_params, BTF_LAFORTUNE_PARAMS * BTF_MAX_LOBES);
    assert_int_equal(btf_material_validate(&m, BTF_MATERIAL_TABLES, NULL, &err), BTF_OK);
    fill(&m);
    char *dir = btf_test_dir("limits");
    char *path = btf_test_path(dir, "limits.exr");
    assert_int_equal(btf_material_write(path, &m, &err), BTF_OK);
    btf_material r;
    btf_material_read_info ri = {.path = path};
    assert_int_equal(btf_material_read(&ri, &r, &err), BTF_OK);
    assert_int_equal(r.lobes, BTF_MAX_LOBES);
    assert_int_equal(r.poly_degree, BTF_REMAP_MAX_DEGREE);
    assert_int_equal(btf_material_validate(&r, BTF_MATERIAL_TABLES, path, &err), BTF_OK);
    btf_material_free(&r);

    /* Past the limits: create refuses, and so does the writer when handed
     * a material edited past them (what it would write, nothing could read). */
    ci.lobes = BTF_MAX_LOBES + 1;
    assert_int_equal(btf_material_create(&ci, &r, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "lobes, expected 1 to"));
    ci.lobes = BTF_MAX_LOBES;
    ci.poly_degree = BTF_REMAP_MAX_DEGREE + 1;
    assert_int_equal(btf_material_create(&ci, &r, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "polynomial degree"));

    btf_material bad = m;
    bad.lobes = BTF_MAX_LOBES + 1;
    bad.n_params = BTF_LAFORTUNE_PARAMS * bad.lobes;
    assert_int_equal(btf_model_param_count(bad.model, bad.lobes), 0);
    assert_int_not_equal(btf_material_validate(&bad, BTF_MATERIAL_SHAPE, NULL, &err), BTF_OK);
    free(path);
    path = btf_test_path(dir, "limits-bad.exr");
    assert_int_not_equal(btf_material_write(path, &bad, &err), BTF_OK);
    bad = m;
    bad.poly_degree = BTF_REMAP_MAX_DEGREE + 1;
    assert_int_equal(btf_material_validate(&bad, BTF_MATERIAL_SHAPE, NULL, &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_int_not_equal(btf_material_write(path, &bad, &err), BTF_OK);
    assert_int_equal(access(path, F_OK), -1); /* nothing half-written */

    /* The fitter takes the same material through the same check. */
    btf_fit_view_info fi = {.material = &bad, .view = 0, .model = bad.model};
    btf_view_data d = {0};
    float *samples = calloc((size_t)m.width * (size_t)m.height * 3 * (size_t)m.n_lights, 4);
    assert_non_null(samples);
    d.samples = samples;
    d.width = m.width;
    d.height = m.height;
    d.n_lights = m.n_lights;
    d.light_dirs = m.light_dirs;
    fi.data = &d;
    fi.poly_degree = bad.poly_degree;
    fi.mapping = bad.mapping;
    assert_int_equal(btf_fit_view(&fi, NULL, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "fit view 0"));
    assert_non_null(strstr(err.message, "polynomial degree"));
    free(samples);

    /* Tables: a created material's, not a header's. */
    bad = m;
    bad.light_dirs = NULL;
    assert_int_equal(btf_material_validate(&bad, BTF_MATERIAL_SHAPE, NULL, &err), BTF_OK);
    assert_int_equal(btf_material_validate(&bad, BTF_MATERIAL_TABLES, "x.exr", &err),
                     BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "x.exr"));
    bad = m;
    btf_direction dirs[4];
    memcpy(dirs, m.view_dirs, sizeof dirs);
    dirs[2].z = NAN;
    bad.view_dirs = dirs;
    assert_int_equal(btf_material_validate(&bad, BTF_MATERIAL_TABLES, NULL, &err),
                     BTF_ERROR_BAD_VALUE);
    assert_non_null(strstr(err.message, "view direction 2"));
    bad = m;
    bad.width = BTF_MAX_SIDE + 1;
    assert_int_not_equal(btf_material_validate(&bad, BTF_MATERIAL_SHAPE, NULL, &err), BTF_OK);
    bad = m;
    bad.n_lights = BTF_MAX_DIRECTIONS + 1;
    assert_int_not_equal(btf_material_validate(&bad, BTF_MATERIAL_SHAPE, NULL, &err), BTF_OK);
    assert_int_not_equal(btf_material_validate(NULL, BTF_MATERIAL_SHAPE, NULL, &err), BTF_OK);

    free(path);
    free(dir);
    btf_material_free(&m);
    btf_sampling_free(&views);
    btf_sampling_free(&lights);
}

/* Files written before the limits were one set (the fuzz seeds, committed
 * with the format), all within them, still read and validate. */
static void test_older_files_read(void **state) {
    (void)state;
    const char *names[] = {"laf2-float.exr", "laf-poly-half.exr", "hsh-float.exr", "ptm-shard.exr"};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
        char path[1024];
        snprintf(path, sizeof path, "%s/%s", BTF_TEST_MATERIAL_CORPUS, names[i]);
        btf_material m;
        btf_error err = {0};
        btf_material_read_info ri = {.path = path};
        if (btf_material_read(&ri, &m, &err) != BTF_OK)
            fail_msg("%s: %s", path, err.message);
        assert_int_equal(btf_material_validate(&m, BTF_MATERIAL_TABLES, path, &err), BTF_OK);
        assert_true(m.lobes <= BTF_MAX_LOBES && m.poly_degree <= BTF_REMAP_MAX_DEGREE);
        btf_material_free(&m);
    }
}

#ifdef BTF_TEST_SHADERS
/* ---- the shaders: the compiled SPIR-V against btf_gpu_layout.h ---- */

enum {
    OP_NAME = 5,
    OP_MEMBER_NAME = 6,
    OP_TYPE_STRUCT = 30,
    OP_TYPE_ARRAY = 28,
    OP_TYPE_POINTER = 32,
    OP_CONSTANT = 43,
    OP_VARIABLE = 59,
    OP_DECORATE = 71,
    OP_MEMBER_DECORATE = 72,
    DEC_SPEC_ID = 1,
    DEC_LOCATION = 30,
    DEC_BINDING = 33,
    DEC_SET = 34,
    DEC_OFFSET = 35,
};

typedef struct spirv {
    const uint32_t *w;
    size_t n;
} spirv;

/* One instruction: opcode and operands. */
typedef struct spirv_op {
    uint32_t code, count;
    const uint32_t *ops;
} spirv_op;

/* The instruction at *at (past the 5-word header at first); false at the end. */
static bool next_op(const spirv *s, size_t *at, spirv_op *o) {
    if (*at >= s->n)
        return false;
    uint32_t len = s->w[*at] >> 16;
    if (len == 0 || *at + len > s->n)
        fail_msg("SPIR-V: malformed instruction at word %zu", *at);
    o->code = s->w[*at] & 0xffffu;
    o->count = len - 1;
    o->ops = s->w + *at + 1;
    *at += len;
    return true;
}

/* The id OpName gives `name`. */
static uint32_t named(const spirv *s, const char *name) {
    spirv_op o;
    for (size_t at = 5; next_op(s, &at, &o);)
        if (o.code == OP_NAME && o.count >= 2 && !strcmp((const char *)(o.ops + 1), name))
            return o.ops[0];
    fail_msg("SPIR-V: no OpName %s", name);
    return 0;
}

/* The literal of decoration `dec` on id, or -1. */
static long decoration(const spirv *s, uint32_t id, uint32_t dec) {
    spirv_op o;
    for (size_t at = 5; next_op(s, &at, &o);)
        if (o.code == OP_DECORATE && o.count >= 3 && o.ops[0] == id && o.ops[1] == dec)
            return (long)o.ops[2];
    return -1;
}

static long member_decoration(const spirv *s, uint32_t type, uint32_t member, uint32_t dec) {
    spirv_op o;
    for (size_t at = 5; next_op(s, &at, &o);)
        if (o.code == OP_MEMBER_DECORATE && o.count >= 4 && o.ops[0] == type &&
            o.ops[1] == member && o.ops[2] == dec)
            return (long)o.ops[3];
    return -1;
}

static uint32_t member_index(const spirv *s, uint32_t type, const char *name) {
    spirv_op o;
    for (size_t at = 5; next_op(s, &at, &o);)
        if (o.code == OP_MEMBER_NAME && o.count >= 3 && o.ops[0] == type &&
            !strcmp((const char *)(o.ops + 2), name))
            return o.ops[1];
    fail_msg("SPIR-V: no member %s", name);
    return 0;
}

/* The operands of the instruction `code` whose operand `at_op` is id. */
static const uint32_t *defining(const spirv *s, uint32_t id, uint32_t code, uint32_t at_op) {
    spirv_op o;
    for (size_t at = 5; next_op(s, &at, &o);)
        if (o.code == code && at_op < o.count && o.ops[at_op] == id)
            return o.ops;
    return NULL;
}

/* Length of the array type `type` (an OpConstant). */
static long array_length(const spirv *s, uint32_t type) {
    const uint32_t *a = defining(s, type, OP_TYPE_ARRAY, 0);
    assert_non_null(a);
    const uint32_t *c = defining(s, a[2], OP_CONSTANT, 1);
    assert_non_null(c);
    return (long)c[2];
}

/* The pointee type of variable `var`. */
static uint32_t variable_type(const spirv *s, uint32_t var) {
    const uint32_t *v = defining(s, var, OP_VARIABLE, 1);
    assert_non_null(v);
    const uint32_t *p = defining(s, v[0], OP_TYPE_POINTER, 0);
    assert_non_null(p);
    return p[2];
}

static void expect_binding(const spirv *s, const char *var, long set, long binding) {
    uint32_t id = named(s, var);
    if (decoration(s, id, DEC_SET) != set || decoration(s, id, DEC_BINDING) != binding)
        fail_msg("%s: set %ld binding %ld in the SPIR-V, btf_gpu_layout.h says %ld, %ld", var,
                 decoration(s, id, DEC_SET), decoration(s, id, DEC_BINDING), set, binding);
}

/* One fragment module: the uncompressed one, or the compressed one with the
 * index maps and its filter constant. */
static void check_fragment(const spirv *fs, int compressed) {
    spirv frag = *fs;
    spirv vert = {btf_vertex_vert_spv, sizeof btf_vertex_vert_spv / 4};
    assert_true(frag.w[0] == 0x07230203u && vert.w[0] == 0x07230203u);
    if (compressed)
        expect_binding(&frag, "btf_index_maps", BTF_GPU_SET_MATERIAL, BTF_GPU_BINDING_INDEX_MAPS);

    expect_binding(&frag, "btf_params", BTF_GPU_SET_MATERIAL, BTF_GPU_BINDING_PARAMS);
    expect_binding(&frag, "btf_view_index", BTF_GPU_SET_MATERIAL, BTF_GPU_BINDING_VIEW_INDEX);
    expect_binding(&frag, "btf_view_weight", BTF_GPU_SET_MATERIAL, BTF_GPU_BINDING_VIEW_WEIGHT);
    expect_binding(&frag, "btf_light_index", BTF_GPU_SET_MATERIAL, BTF_GPU_BINDING_LIGHT_INDEX);
    expect_binding(&frag, "btf_light_weight", BTF_GPU_SET_MATERIAL, BTF_GPU_BINDING_LIGHT_WEIGHT);
    expect_binding(&frag, "btf_remap", BTF_GPU_SET_MATERIAL, BTF_GPU_BINDING_REMAP);
    expect_binding(&frag, "btf_walk", BTF_GPU_SET_MATERIAL, BTF_GPU_BINDING_WALK);
    expect_binding(&frag, "draw", BTF_GPU_SET_DRAW, BTF_GPU_BINDING_DRAW);
    expect_binding(&vert, "draw", BTF_GPU_SET_DRAW, BTF_GPU_BINDING_DRAW);

    assert_int_equal(array_length(&frag, variable_type(&frag, named(&frag, "btf_params"))),
                     BTF_GPU_MAX_GROUPS);
    /* The remap block: its records start after the header floats. */
    uint32_t remap = named(&frag, "btf_remap_block");
    assert_int_equal(
        member_decoration(&frag, remap, member_index(&frag, remap, "data"), DEC_OFFSET),
        4 * BTF_GPU_REMAP_HEADER_FLOATS);
    assert_int_equal(
        member_decoration(&frag, remap, member_index(&frag, remap, "param_scale"), DEC_OFFSET),
        4 * BTF_GPU_REMAP_HEADER_UINTS);
    /* The draw block's lights. */
    uint32_t block = named(&vert, "btf_draw_block");
    uint32_t lights = member_index(&vert, block, "lights");
    const uint32_t *st = defining(&vert, block, OP_TYPE_STRUCT, 0);
    assert_non_null(st);
    assert_int_equal(array_length(&vert, st[1 + lights]), BTF_GPU_MAX_LIGHTS);

    const struct {
        const char *name;
        long id;
    } spec[] = {
        {"BTF_LOBES", BTF_GPU_SPEC_LOBES},
        {"BTF_POLY_DEGREE", BTF_GPU_SPEC_POLY_DEGREE},
        {"BTF_LIGHT_INTERP", BTF_GPU_SPEC_LIGHT_INTERP},
        {"BTF_VIEW_INTERP", BTF_GPU_SPEC_VIEW_INTERP},
        {"BTF_EXACT", BTF_GPU_SPEC_EXACT},
        {"BTF_PARAM_CODED", BTF_GPU_SPEC_PARAM_CODED},
        {"BTF_SHARED", BTF_GPU_SPEC_SHARED},
        {"BTF_NEAREST", BTF_GPU_SPEC_NEAREST},
        {"BTF_HALF", BTF_GPU_SPEC_HALF}, /* compressed module only */
    };
    assert_int_equal(sizeof spec / sizeof spec[0], BTF_GPU_SPEC_COUNT);
    for (size_t i = 0; i < sizeof spec / sizeof spec[0] - (compressed ? 0 : 1); i++)
        assert_int_equal(decoration(&frag, named(&frag, spec[i].name), DEC_SPEC_ID), spec[i].id);

    const struct {
        const char *name;
        long location;
    } in[] = {
        {"in_position", BTF_GPU_LOCATION_POSITION},
        {"in_normal", BTF_GPU_LOCATION_NORMAL},
        {"in_tangent", BTF_GPU_LOCATION_TANGENT},
        {"in_uv", BTF_GPU_LOCATION_UV},
    };
    for (size_t i = 0; i < sizeof in / sizeof in[0]; i++)
        assert_int_equal(decoration(&vert, named(&vert, in[i].name), DEC_LOCATION), in[i].location);
}

static void test_spirv_layout(void **state) {
    (void)state;
    spirv frag = {btf_material_frag_spv, sizeof btf_material_frag_spv / 4};
    check_fragment(&frag, 0);
    spirv cfrag = {btf_material_compressed_frag_spv, sizeof btf_material_compressed_frag_spv / 4};
    check_fragment(&cfrag, 1);
}

static char *slurp(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f)
        fail_msg("%s: cannot open", path);
    char *text = calloc(1, 1 << 20);
    assert_non_null(text);
    size_t n = fread(text, 1, (1 << 20) - 1, f);
    fclose(f);
    text[n] = '\0';
    return text;
}

/* The sources take every layout number from the header: they include it,
 * restate none of its names and write no number in a set, binding or
 * constant_id qualifier (vertex inputs: no number in their location). */
static void test_shader_sources(void **state) {
    (void)state;
    const char *files[] = {"btf_interface.glsl", "btf_eval.glsl", "btf_material.frag",
                           "btf_vertex.vert"};
    bool included = false;
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        char path[1024];
        snprintf(path, sizeof path, "%s/%s", BTF_TEST_SHADER_DIR, files[i]);
        char *text = slurp(path);
        included |= strstr(text, "#include \"btf/btf_gpu_layout.h\"") != NULL;
        const char *banned[] = {"#define BTF_MAX_", "#define BTF_GPU_", "#define BTF_REMAP_MAX",
                                "#define BTF_INTERP_"};
        for (size_t b = 0; b < sizeof banned / sizeof banned[0]; b++)
            if (strstr(text, banned[b]))
                fail_msg("%s restates %s... of btf_limits.h / btf_gpu_layout.h", path, banned[b]);
        const char *quals[] = {"set = ", "binding = ", "constant_id = "};
        for (size_t q = 0; q < sizeof quals / sizeof quals[0]; q++)
            for (const char *p = strstr(text, quals[q]); p; p = strstr(p + 1, quals[q]))
                if (p[strlen(quals[q])] >= '0' && p[strlen(quals[q])] <= '9')
                    fail_msg("%s: a number after \"%s\": use btf_gpu_layout.h", path, quals[q]);
        /* Numbered locations are the varyings between the two stages; the
         * vertex inputs are the layout's. */
        if (!strcmp(files[i], "btf_vertex.vert"))
            for (const char *p = strstr(text, "layout(location = "); p;
                 p = strstr(p + 1, "layout(location = ")) {
                const char *nl = strchr(p, '\n');
                const char *in = strstr(p, ") in ");
                if (in && (!nl || in < nl) && strncmp(p + 18, "BTF_GPU_LOCATION_", 17))
                    fail_msg("%s: a vertex input with a numbered location", path);
            }
        free(text);
    }
    assert_true(included);
}
#endif

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_fitter_limits),    cmocka_unit_test(test_material_limits),
        cmocka_unit_test(test_older_files_read),
#ifdef BTF_TEST_SHADERS
        cmocka_unit_test(test_spirv_layout),     cmocka_unit_test(test_shader_sources),
#endif
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
