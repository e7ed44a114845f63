/* demo_mesh_import (demo/src/demo_mesh_import.c) on the project's own meshes
 * (tests/data/meshes, made by make_meshes.py): OBJ, PLY and glTF give the same
 * surface and the same UVs in btf_vk's convention; generated tangents follow
 * the file's (MikkTSpace's convention: +u, w sign); a mirrored-UV twin has
 * w = -1; a node transform with non-uniform scale is applied to positions,
 * normals (inverse transpose) and tangents; mirrored and unmirrored UV
 * islands sharing a vertex are split; bad files give an error naming the
 * file. No GPU. */
#include "demo_mesh_import.h"
#include "test_util.h"

#include <math.h>

#ifndef BTF_DEMO_EXE
#error "BTF_DEMO_EXE must name the btf-demo program"
#endif
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static char mesh_dir[4096];

static const char *mesh_path(const char *name) {
    static char buf[4200];
    snprintf(buf, sizeof buf, "%s/%s", mesh_dir, name);
    return buf;
}

static void load(const char *name, const demo_mesh_import_info *info, demo_mesh *m) {
    char err[1024];
    int rc = demo_mesh_import(mesh_path(name), info, m, err, sizeof err);
    if (rc != 0)
        printf("%s\n", err);
    assert_int_equal(rc, 0);
    assert_true(m->n_vertices > 0);
    assert_true(m->n_indices > 0 && m->n_indices % 3 == 0);
    for (uint32_t k = 0; k < m->n_indices; k++)
        assert_true(m->indices[k] < m->n_vertices);
}

static float dot3(const float a[3], const float b[3]) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void cross3(const float a[3], const float b[3], float out[3]) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

static float dist3(const float a[3], const float b[3]) {
    float d[3] = {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
    return sqrtf(dot3(d, d));
}

/* Every vertex is a unit normal with a unit tangent perpendicular to it and w = +-1. */
static void check_frames(const demo_mesh *m) {
    for (uint32_t k = 0; k < m->n_vertices; k++) {
        const btf_vk_vertex *p = &m->vertices[k];
        for (int i = 0; i < 3; i++)
            assert_true(isfinite(p->position[i]) && isfinite(p->normal[i]) &&
                        isfinite(p->tangent[i]));
        assert_true(fabsf(dot3(p->normal, p->normal) - 1.0f) < 1e-4f);
        assert_true(fabsf(dot3(p->tangent, p->tangent) - 1.0f) < 1e-4f);
        assert_true(fabsf(dot3(p->normal, p->tangent)) < 1e-4f);
        assert_true(p->tangent[3] == 1.0f || p->tangent[3] == -1.0f);
    }
}

/* The vertex of b at a's position and UV (brute force: the meshes are small). */
static const btf_vk_vertex *match(const demo_mesh *b, const btf_vk_vertex *a, float tol) {
    for (uint32_t k = 0; k < b->n_vertices; k++) {
        const btf_vk_vertex *q = &b->vertices[k];
        /* (the cushion's seam has a top and a bottom vertex at one point,
         * apart where their normals tilt) */
        if (dist3(q->position, a->position) < tol && fabsf(q->uv[0] - a->uv[0]) < 1e-4f &&
            fabsf(q->uv[1] - a->uv[1]) < 1e-4f && q->normal[2] * a->normal[2] >= 0.0f)
            return q;
    }
    return NULL;
}

/* The cushion's top face is at +z with u along +x and v = 0 at +y (the
 * image's top row at the top): the UV convention of btf_vk, from both OBJ
 * (v up in the file) and glTF (v down in the file). */
static void check_cushion_uvs(const demo_mesh *m) {
    int seen = 0;
    for (uint32_t k = 0; k < m->n_vertices; k++) {
        const btf_vk_vertex *p = &m->vertices[k];
        if (p->normal[2] < 0.9f)
            continue;
        seen++;
        /* Top face: x = 2u - 1 and y = 1 - 2v before the pinch, which only shrinks. */
        assert_true((p->position[0] > 0.0f) == (p->uv[0] > 0.5f) || fabsf(p->uv[0] - 0.5f) < 1e-3f);
        assert_true((p->position[1] > 0.0f) == (p->uv[1] < 0.5f) || fabsf(p->uv[1] - 0.5f) < 1e-3f);
        /* Tangent along +x (+u), w * (n x t) along +y (decreasing v): w = +1. */
        assert_true(p->tangent[0] > 0.9f);
        assert_float_equal(p->tangent[3], 1.0f, 0.0f);
    }
    assert_true(seen > 20);
}

static void test_obj_and_gltf_agree(void **state) {
    (void)state;
    demo_mesh obj, gltf, gen;
    load("cushion.obj", NULL, &obj);
    load("cushion.gltf", NULL, &gltf);
    load("cushion_notangents.gltf", NULL, &gen);
    check_frames(&obj);
    check_frames(&gltf);
    check_frames(&gen);
    check_cushion_uvs(&obj);
    check_cushion_uvs(&gltf);
    check_cushion_uvs(&gen);
    assert_int_equal(obj.n_indices, gltf.n_indices);
    /* Same surface, same UVs; generated tangents (OBJ, glTF without) follow
     * the file's analytic ones closely, with the same sign. */
    double worst_t = 1.0, mean_t = 0.0;
    for (uint32_t k = 0; k < gltf.n_vertices; k++) {
        const btf_vk_vertex *a = &gltf.vertices[k];
        const btf_vk_vertex *o = match(&obj, a, 1e-5f), *g = match(&gen, a, 1e-5f);
        assert_non_null(o);
        assert_non_null(g);
        assert_true(dot3(o->normal, a->normal) > 0.9999f);
        assert_float_equal(o->tangent[3], a->tangent[3], 0.0f);
        assert_float_equal(g->tangent[3], a->tangent[3], 0.0f);
        double c = dot3(o->tangent, a->tangent);
        worst_t = c < worst_t ? c : worst_t;
        mean_t += c / gltf.n_vertices;
        assert_true(fabsf(dot3(o->tangent, g->tangent) - 1.0f) < 1e-5f);
    }
    printf("generated vs file tangents: worst cos %.5f, mean %.6f\n", worst_t, mean_t);
    /* The worst (16 degrees) are at the corners, where the seam's four
     * triangles meet at right angles; elsewhere the two agree closely. */
    assert_true(worst_t > 0.95);
    assert_true(mean_t > 0.998);
    demo_mesh_free(&obj);
    demo_mesh_free(&gltf);
    demo_mesh_free(&gen);
}

/* The twin is the cushion mirrored in x with the same UVs: w = -1 everywhere,
 * from the file's tangents (glTF) and generated (OBJ) alike, and its frame
 * is the mirror image of the original's. */
/* PLY (s, t with v up, like OBJ) gives the OBJ's mesh. */
static void test_ply(void **state) {
    (void)state;
    demo_mesh obj, ply;
    load("cushion.obj", NULL, &obj);
    load("cushion.ply", NULL, &ply);
    check_frames(&ply);
    check_cushion_uvs(&ply);
    assert_int_equal(ply.n_indices, obj.n_indices);
    for (uint32_t k = 0; k < ply.n_vertices; k++) {
        const btf_vk_vertex *o = match(&obj, &ply.vertices[k], 1e-5f);
        assert_non_null(o);
        assert_true(dot3(o->normal, ply.vertices[k].normal) > 0.9999f);
        assert_true(dot3(o->tangent, ply.vertices[k].tangent) > 0.9999f);
    }
    demo_mesh_free(&obj);
    demo_mesh_free(&ply);
}

static void test_mirrored_twin(void **state) {
    (void)state;
    demo_mesh a_obj, a_gltf, obj, gltf;
    load("cushion.obj", NULL, &a_obj);
    load("cushion.gltf", NULL, &a_gltf);
    load("cushion_mirrored.obj", NULL, &obj);
    load("cushion_mirrored.gltf", NULL, &gltf);
    check_frames(&obj);
    check_frames(&gltf);
    const demo_mesh *twins[2] = {&obj, &gltf}, *originals[2] = {&a_obj, &a_gltf};
    for (int t = 0; t < 2; t++) {
        const demo_mesh a = *originals[t];
        assert_int_equal(twins[t]->n_vertices, a.n_vertices);
        for (uint32_t k = 0; k < a.n_vertices; k++) {
            btf_vk_vertex m = a.vertices[k];
            m.position[0] = -m.position[0];
            const btf_vk_vertex *q = match(twins[t], &m, 1e-5f);
            assert_non_null(q);
            assert_float_equal(q->tangent[3], -1.0f, 0.0f);
            float mn[3] = {-a.vertices[k].normal[0], a.vertices[k].normal[1],
                           a.vertices[k].normal[2]};
            float mt[3] = {-a.vertices[k].tangent[0], a.vertices[k].tangent[1],
                           a.vertices[k].tangent[2]};
            assert_true(dot3(q->normal, mn) > 0.9999f);
            assert_true(dot3(q->tangent, mt) > 0.97f);
        }
    }
    demo_mesh_free(&a_obj);
    demo_mesh_free(&a_gltf);
    demo_mesh_free(&obj);
    demo_mesh_free(&gltf);
}

/* cushion_node.gltf stores the cushion under M = T Rz(30) S(2, 0.5, 1.25):
 * applying M to positions, M^-T to normals and M to tangents gives back
 * cushion.gltf. A normal transformed by M itself would be off by up to
 * tens of degrees here. */
static void test_node_transform(void **state) {
    (void)state;
    demo_mesh a, b;
    load("cushion.gltf", NULL, &a);
    load("cushion_node.gltf", NULL, &b);
    check_frames(&b);
    assert_int_equal(a.n_vertices, b.n_vertices);
    for (uint32_t k = 0; k < a.n_vertices; k++) {
        const btf_vk_vertex *q = match(&b, &a.vertices[k], 1e-4f);
        assert_non_null(q);
        assert_true(dot3(q->normal, a.vertices[k].normal) > 0.9999f);
        assert_true(dot3(q->tangent, a.vertices[k].tangent) > 0.9999f);
        assert_float_equal(q->tangent[3], a.vertices[k].tangent[3], 0.0f);
    }
    demo_mesh_free(&a);
    demo_mesh_free(&b);
}

static void test_uv_scale_and_normalise(void **state) {
    (void)state;
    demo_mesh a, b;
    load("cushion.obj", NULL, &a);
    demo_mesh_import_info info = {.uv_scale = {3.0f, 2.0f}, .normalise = 1};
    load("cushion.obj", &info, &b);
    assert_int_equal(a.n_vertices, b.n_vertices);
    float r = 0.0f, lo[3] = {1e9f, 1e9f, 1e9f}, hi[3] = {-1e9f, -1e9f, -1e9f};
    for (uint32_t k = 0; k < b.n_vertices; k++) {
        assert_float_equal(b.vertices[k].uv[0], 3.0f * a.vertices[k].uv[0], 1e-5f);
        assert_float_equal(b.vertices[k].uv[1], 2.0f * a.vertices[k].uv[1], 1e-5f);
        const float *p = b.vertices[k].position;
        r = fmaxf(r, sqrtf(dot3(p, p)));
        for (int i = 0; i < 3; i++) {
            lo[i] = fminf(lo[i], p[i]);
            hi[i] = fmaxf(hi[i], p[i]);
        }
    }
    assert_float_equal(r, 1.0f, 1e-5f);
    for (int i = 0; i < 3; i++)
        assert_float_equal(lo[i] + hi[i], 0.0f, 1e-5f);
    demo_mesh_free(&a);
    demo_mesh_free(&b);
}

/* On the demo's meshes, whose tangents are analytic: generation reproduces them. */
static void test_generate_matches_analytic(void **state) {
    (void)state;
    demo_mesh s, g;
    assert_int_equal(demo_mesh_sphere(64, 32, &s), 0);
    assert_int_equal(demo_mesh_sphere(64, 32, &g), 0);
    assert_int_equal(demo_mesh_generate_tangents(&g), 0);
    assert_int_equal(g.n_vertices, s.n_vertices);
    int checked = 0;
    for (uint32_t k = 0; k < s.n_vertices; k++) {
        if (fabsf(s.vertices[k].normal[1]) > 0.95f)
            continue; /* near the poles the analytic tangent is a convention */
        assert_float_equal(g.vertices[k].tangent[3], 1.0f, 0.0f);
        float c = dot3(g.vertices[k].tangent, s.vertices[k].tangent);
        /* Inside, the two chords of a ring average to the exact tangent; on
         * the u seam one side is missing: off by half a slice, 2.8 degrees. */
        int seam = k % 65 == 0 || k % 65 == 64;
        assert_true(c > (seam ? 0.998f : 0.9999f));
        checked++;
    }
    assert_true(checked > 1000);
    demo_mesh_free(&s);
    demo_mesh_free(&g);
    demo_mesh p;
    assert_int_equal(demo_mesh_patch(&p), 0);
    assert_int_equal(demo_mesh_generate_tangents(&p), 0);
    for (uint32_t k = 0; k < 4; k++) {
        assert_float_equal(p.vertices[k].tangent[0], 1.0f, 1e-6f);
        assert_float_equal(p.vertices[k].tangent[3], 1.0f, 0.0f);
    }
    demo_mesh_free(&p);
}

/* Two quads sharing the edge x = 0, the left one's UVs the mirror image of
 * the right one's (u = |x|, as artists lay out symmetric models): the
 * shared vertices are split, the right side gets w = +1 and tangent +x, the
 * left w = -1 and tangent -x, and nothing is averaged across the seam. */
static void test_mirrored_islands_not_averaged(void **state) {
    (void)state;
    demo_mesh m;
    memset(&m, 0, sizeof m);
    m.n_vertices = 6;
    m.n_indices = 12;
    m.vertices = calloc(6, sizeof *m.vertices);
    m.indices = calloc(12, sizeof *m.indices);
    assert_non_null(m.vertices);
    assert_non_null(m.indices);
    /* columns x = -1, 0, 1; rows y = 1 (v = 0), y = -1 (v = 1) */
    for (int k = 0; k < 6; k++) {
        btf_vk_vertex *p = &m.vertices[k];
        int col = k % 3, row = k / 3;
        p->position[0] = (float)(col - 1);
        p->position[1] = row ? -1.0f : 1.0f;
        p->normal[2] = 1.0f;
        p->uv[0] = fabsf((float)(col - 1));
        p->uv[1] = (float)row;
    }
    const uint32_t idx[12] = {0, 3, 1, 1, 3, 4, 1, 4, 2, 2, 4, 5};
    memcpy(m.indices, idx, sizeof idx);
    assert_int_equal(demo_mesh_generate_tangents(&m), 0);
    assert_int_equal(m.n_vertices, 8); /* the two seam vertices got twins */
    for (uint32_t t = 0; t < 4; t++) {
        int left = t < 2;
        for (int c = 0; c < 3; c++) {
            const btf_vk_vertex *p = &m.vertices[m.indices[3 * t + (uint32_t)c]];
            assert_float_equal(p->tangent[3], left ? -1.0f : 1.0f, 0.0f);
            assert_float_equal(p->tangent[0], left ? -1.0f : 1.0f, 1e-6f);
            /* w (n x t) points towards decreasing v, +y, on both sides. */
            float b[3];
            cross3(p->normal, p->tangent, b);
            assert_true(p->tangent[3] * b[1] > 0.99f);
        }
    }
    demo_mesh_free(&m);
}

static void expect_error(const char *path, const char *what) {
    char err[1024];
    demo_mesh m;
    memset(&m, 0x5a, sizeof m);
    int rc = demo_mesh_import(path, NULL, &m, err, sizeof err);
    printf("%s -> %s\n", path, err);
    assert_int_equal(rc, 1);
    assert_non_null(strstr(err, path));
    assert_non_null(strstr(err, what));
    assert_null(m.vertices);
    assert_null(m.indices);
    assert_int_equal(m.n_vertices, 0);
    demo_mesh_free(&m);
}

static void test_bad_files(void **state) {
    (void)state;
    char missing[4200];
    snprintf(missing, sizeof missing, "%s/no_such_mesh.obj", mesh_dir);
    expect_error(missing, "cannot open");
    char truncated[4200], no_uvs[4200], no_tris[4200], nan[4200];
    snprintf(truncated, sizeof truncated, "%s", mesh_path("bad_truncated.glb"));
    snprintf(no_uvs, sizeof no_uvs, "%s", mesh_path("bad_no_uvs.obj"));
    snprintf(no_tris, sizeof no_tris, "%s", mesh_path("bad_no_triangles.obj"));
    snprintf(nan, sizeof nan, "%s", mesh_path("bad_nan.obj"));
    expect_error(truncated, "cannot read");
    expect_error(no_uvs, "no texture coordinates");
    expect_error(no_tris, "no triangles");
    expect_error(nan, "non-finite position");
    char *tmp = btf_test_dir("mesh_import");
    char *empty = btf_test_path(tmp, "empty.obj");
    FILE *f = fopen(empty, "wb");
    assert_non_null(f);
    fclose(f);
    expect_error(empty, "empty");
    char *garbage = btf_test_path(tmp, "garbage.gltf");
    f = fopen(garbage, "wb");
    assert_non_null(f);
    fputs("{\"asset\": {\"version\": \"2.0\"}, \"meshes\": [{\"primitives\": [{\"attributes\": "
          "{\"POSITION\": 7}}]}]}",
          f);
    fclose(f);
    expect_error(garbage, garbage);
    free(empty);
    free(garbage);
    free(tmp);
}

/* btf-demo --mesh on each bad file: exit 1, one line on stderr that names
 * the file and says what is wrong, no PNG written (the mesh is read before
 * the material and the device). */
static void test_btf_demo_bad_meshes(void **state) {
    (void)state;
    static const char *const cases[][2] = {
        {"no_such_mesh.obj", "cannot open"},          {"bad_truncated.glb", "cannot read"},
        {"bad_no_uvs.obj", "no texture coordinates"}, {"bad_no_triangles.obj", "no triangles"},
        {"bad_nan.obj", "non-finite position"},
    };
    char *tmp = btf_test_dir("mesh_import_cli");
    char *png = btf_test_path(tmp, "out.png");
    char *log = btf_test_path(tmp, "stderr.txt");
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        remove(png);
        char path[4200];
        snprintf(path, sizeof path, "%s", mesh_path(cases[k][0]));
        int rc = btf_test_system("'%s' --material procedural --mesh '%s' --out '%s' 2> '%s'",
                                 BTF_DEMO_EXE, path, png, log);
        char *text = btf_test_read_file(log, NULL);
        assert_non_null(text);
        printf("exit %d: %s", rc, text);
        assert_int_equal(rc, 1);
        assert_non_null(strstr(text, path));
        assert_non_null(strstr(text, cases[k][1]));
        int lines = 0;
        for (const char *c = text; *c; c++)
            lines += *c == '\n';
        assert_int_equal(lines, 1);
        FILE *f = fopen(png, "rb");
        assert_null(f);
        free(text);
    }
    /* And the usage errors of the new options: exit 2. */
    assert_int_equal(btf_test_system("'%s' --uv-scale 3 2> /dev/null", BTF_DEMO_EXE), 2);
    assert_int_equal(btf_test_system("'%s' --mesh x.obj --uv-scale 0,1 2> /dev/null", BTF_DEMO_EXE),
                     2);
    assert_int_equal(btf_test_system("'%s' --mesh x.obj --patch 2> /dev/null", BTF_DEMO_EXE), 2);
    free(png);
    free(log);
    free(tmp);
}

int main(void) {
    const char *data = getenv("BTF_TEST_DATA");
    snprintf(mesh_dir, sizeof mesh_dir, "%s/meshes", data ? data : "tests/data");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_obj_and_gltf_agree),
        cmocka_unit_test(test_ply),
        cmocka_unit_test(test_mirrored_twin),
        cmocka_unit_test(test_node_transform),
        cmocka_unit_test(test_uv_scale_and_normalise),
        cmocka_unit_test(test_generate_matches_analytic),
        cmocka_unit_test(test_mirrored_islands_not_averaged),
        cmocka_unit_test(test_bad_files),
        cmocka_unit_test(test_btf_demo_bad_meshes),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
