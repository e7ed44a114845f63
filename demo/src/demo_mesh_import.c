/* Meshes from files through assimp's C API (demo_mesh_import.h).
 *
 * UV convention. btf_vk samples the material with v = 0 at the image's top
 * row (row 0 of the material file), like Vulkan images. assimp hands every
 * format over in OpenGL's convention instead, v = 0 at the bottom row: OBJ,
 * PLY and most formats store it that way and assimp passes it through, and
 * glTF 2.0, whose UV origin is the top-left corner like ours, is flipped to
 * v' = 1 - v by assimp's glTF importer on the way in. So one flip here,
 * v = 1 - v', gives the file's own glTF UVs back and turns OBJ's bottom-up v
 * into the top-down v btf_vk wants, for every format alike. (We do not use
 * aiProcess_FlipUVs, which does the same, so that the reason sits here.)
 *
 * Tangent convention. btf_vk_vertex's tangent points along +u and its
 * w * (normal x tangent) points towards decreasing v, the image's up. That is
 * glTF's convention (bitangent = cross(normal, tangent.xyz) * tangent.w along
 * the normal map's +Y, the image's up) and MikkTSpace's in OpenGL's v-up
 * terms, so a glTF file's tangents are used as they are. assimp gives them
 * as mTangents plus a bitangent mBitangents = w * (normal x tangent) (glTF)
 * or the file's own bitangent along the image's up (formats that store one);
 * the sign of w is read back from that bitangent. */
#include "demo_mesh_import.h"

#include <assimp/cimport.h>
#include <assimp/config.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void set_err(char *err, size_t err_size, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

static void set_err(char *err, size_t err_size, const char *fmt, ...) {
    if (!err || err_size == 0)
        return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, err_size, fmt, ap);
    va_end(ap);
}

/* ---- small vector helpers ---- */

static float dot3(const float a[3], const float b[3]) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void cross3(const float a[3], const float b[3], float out[3]) {
    float r[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    memcpy(out, r, sizeof r);
}

/* Normalises v; 0 when it is too short (or not finite) to have a direction. */
static int normalize3(float v[3]) {
    float l = sqrtf(dot3(v, v));
    if (!(l > 1e-20f) || !isfinite(l))
        return 0;
    v[0] /= l;
    v[1] /= l;
    v[2] /= l;
    return 1;
}

/* Some unit vector perpendicular to the unit vector n. */
static void any_perpendicular(const float n[3], float out[3]) {
    float a[3] = {1.0f, 0.0f, 0.0f};
    if (fabsf(n[0]) > 0.9f) {
        a[0] = 0.0f;
        a[1] = 1.0f;
    }
    float d = dot3(a, n);
    for (int i = 0; i < 3; i++)
        out[i] = a[i] - d * n[i];
    normalize3(out);
}

/* t minus its component along the unit vector n, normalised; 0 when nothing is left. */
static int orthonormalize(const float n[3], float t[3]) {
    float d = dot3(t, n);
    for (int i = 0; i < 3; i++)
        t[i] -= d * n[i];
    return normalize3(t);
}

/* ---- tangent generation ---- */

/* The angle at corner a of triangle (a, b, c). */
static float corner_angle(const float a[3], const float b[3], const float c[3]) {
    float e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    float e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    if (!normalize3(e1) || !normalize3(e2))
        return 0.0f;
    float d = dot3(e1, e2);
    d = d > 1.0f ? 1.0f : d < -1.0f ? -1.0f : d;
    return acosf(d);
}

/* demo_mesh_generate_tangents' scratch. Two tangent sums per vertex k:
 * acc[3 * (2k)] for w = +1 triangles, acc[3 * (2k + 1)] for w = -1, and
 * used[] flags which of the two any triangle touched. twin[k] is the vertex
 * that carries k's w = -1 side when k is used by both signs. */
typedef struct tangent_work {
    float *acc;
    unsigned char *used;
    signed char *face_sign;
    uint32_t *twin;
} tangent_work;

static void tangent_work_free(tangent_work *w) {
    free(w->twin);
    free(w->acc);
    free(w->used);
    free(w->face_sign);
}

/* The triangle's dP/du in sdir (not normalised) and its sign w, 0 when it has
 * none (no UV area, a sliver, or vertex normals in its own plane). */
static signed char face_tangent(const btf_vk_vertex *p0, const btf_vk_vertex *p1,
                                const btf_vk_vertex *p2, float sdir[3]) {
    float e1[3], e2[3];
    for (int i = 0; i < 3; i++) {
        e1[i] = p1->position[i] - p0->position[i];
        e2[i] = p2->position[i] - p0->position[i];
    }
    float du1 = p1->uv[0] - p0->uv[0], dv1 = p1->uv[1] - p0->uv[1];
    float du2 = p2->uv[0] - p0->uv[0], dv2 = p2->uv[1] - p0->uv[1];
    float det = du1 * dv2 - du2 * dv1;
    if (!(fabsf(det) > 1e-20f))
        return 0; /* no UV area: no direction of +u to contribute */
    float area[3];
    cross3(e1, e2, area);
    float longest = fmaxf(dot3(e1, e1), dot3(e2, e2));
    if (!(sqrtf(dot3(area, area)) > 1e-5f * longest))
        return 0; /* a sliver (a pole, a collapsed edge): its +u is rounding noise */
    /* dP/du and dP/dv of the triangle's affine parameterisation. */
    float tdir[3];
    for (int i = 0; i < 3; i++) {
        sdir[i] = (e1[i] * dv2 - e2[i] * dv1) / det;
        tdir[i] = (e2[i] * du1 - e1[i] * du2) / det;
    }
    /* One sign per triangle, against the mean of its vertex normals:
     * w * (n x t) must point along -dP/dv (decreasing v), so
     * w = -sign(n . (dP/du x dP/dv)). A triangle whose vertex normals lie
     * in its own plane (a fold, a seam seen edge-on) has no sign: it
     * votes for neither side and splits no vertex; it draws with
     * whichever frame its vertices get. */
    float n[3], uvn[3];
    for (int i = 0; i < 3; i++)
        n[i] = p0->normal[i] + p1->normal[i] + p2->normal[i];
    cross3(sdir, tdir, uvn);
    float along = dot3(n, uvn);
    float scale = sqrtf(dot3(n, n) * dot3(uvn, uvn));
    if (!(fabsf(along) > 0.02f * scale))
        return 0;
    return along > 0.0f ? -1 : 1;
}

/* Every triangle's sign into w->face_sign, its +u into its corners' sums of that sign. */
static void accumulate_tangents(const demo_mesh *mesh, tangent_work *w) {
    const btf_vk_vertex *v = mesh->vertices;
    for (uint32_t f = 0; f < mesh->n_indices / 3; f++) {
        const uint32_t *tri = mesh->indices + 3 * f;
        float sdir[3];
        signed char sign = face_tangent(&v[tri[0]], &v[tri[1]], &v[tri[2]], sdir);
        w->face_sign[f] = sign;
        if (sign == 0 || !normalize3(sdir))
            continue;
        const float *corner[3] = {v[tri[0]].position, v[tri[1]].position, v[tri[2]].position};
        for (int c = 0; c < 3; c++) {
            float angle = corner_angle(corner[c], corner[(c + 1) % 3], corner[(c + 2) % 3]);
            size_t slot = 2 * (size_t)tri[c] + (sign < 0);
            /* The face's +u in the vertex's tangent plane, weighted by the corner angle. */
            float t[3] = {sdir[0], sdir[1], sdir[2]};
            if (!orthonormalize(v[tri[c]].normal, t))
                continue;
            for (int i = 0; i < 3; i++)
                w->acc[3 * slot + (size_t)i] += angle * t[i];
        }
    }
}

/* Flags the sides of each vertex that signed triangles use; returns how many
 * vertices are used by both signs. */
static uint64_t mark_used_sides(const demo_mesh *mesh, tangent_work *w) {
    uint32_t nv = mesh->n_vertices, nt = mesh->n_indices / 3;
    for (uint32_t f = 0; f < nt; f++)
        if (w->face_sign[f] != 0)
            for (int c = 0; c < 3; c++)
                w->used[2 * (size_t)mesh->indices[3 * f + (uint32_t)c] + (w->face_sign[f] < 0)] = 1;
    uint64_t both = 0;
    for (uint32_t k = 0; k < nv; k++)
        both += w->used[2 * (size_t)k] && w->used[2 * (size_t)k + 1];
    return both;
}

/* Vertices used by both signs get a twin (appended after the mesh's nv
 * vertices) that carries the w = -1 side; w = -1 triangles are re-indexed to
 * the twins. */
static int add_twin_vertices(demo_mesh *mesh, uint32_t extra, tangent_work *w) {
    uint32_t nv = mesh->n_vertices, nt = mesh->n_indices / 3;
    btf_vk_vertex *grown =
        realloc(mesh->vertices, ((size_t)nv + (size_t)extra) * sizeof *mesh->vertices);
    if (grown)
        mesh->vertices = grown;
    w->twin = malloc((size_t)nv * sizeof *w->twin);
    if (!grown || !w->twin)
        return 1;
    uint32_t next = nv;
    for (uint32_t k = 0; k < nv; k++) {
        w->twin[k] = UINT32_MAX;
        if (w->used[2 * (size_t)k] && w->used[2 * (size_t)k + 1]) {
            mesh->vertices[next] = mesh->vertices[k];
            w->twin[k] = next++;
        }
    }
    for (uint32_t f = 0; f < nt; f++)
        if (w->face_sign[f] < 0)
            for (int c = 0; c < 3; c++) {
                uint32_t *idx = &mesh->indices[3 * f + (uint32_t)c];
                if (w->twin[*idx] != UINT32_MAX)
                    *idx = w->twin[*idx];
            }
    return 0;
}

/* The summed tangents, orthonormalised, into the first nv vertices and their twins. */
static void store_tangents(demo_mesh *mesh, uint32_t nv, const tangent_work *w) {
    for (uint32_t k = 0; k < nv; k++) {
        int plus = w->used[2 * (size_t)k], minus = w->used[2 * (size_t)k + 1];
        for (int s = 0; s < 2; s++) {
            /* A vertex of no signed triangle gets s = 0: any tangent, w = +1. */
            if (s == 0 && !plus && minus)
                continue; /* the vertex itself carries the w = -1 side below */
            if (s == 1 && !minus)
                continue;
            uint32_t dst = (s == 1 && plus) ? w->twin[k] : k;
            btf_vk_vertex *p = &mesh->vertices[dst];
            float t[3];
            memcpy(t, w->acc + 3 * (2 * (size_t)k + (size_t)s), sizeof t);
            if (!orthonormalize(p->normal, t))
                any_perpendicular(p->normal, t); /* degenerate UVs: any tangent will do */
            memcpy(p->tangent, t, sizeof t);
            p->tangent[3] = s ? -1.0f : 1.0f;
        }
    }
}

int demo_mesh_generate_tangents(demo_mesh *mesh) {
    uint32_t nv = mesh->n_vertices, nt = mesh->n_indices / 3;
    tangent_work w = {0};
    w.acc = calloc((size_t)nv * 2, 3 * sizeof *w.acc);
    w.used = calloc((size_t)nv * 2, 1);
    w.face_sign = malloc(nt ? nt : 1);
    int rc = 1;
    if (w.acc && w.used && w.face_sign) {
        accumulate_tangents(mesh, &w);
        uint64_t extra = mark_used_sides(mesh, &w);
        if ((uint64_t)nv + extra <= UINT32_MAX &&
            (extra == 0 || add_twin_vertices(mesh, (uint32_t)extra, &w) == 0)) {
            store_tangents(mesh, nv, &w);
            mesh->n_vertices = nv + (uint32_t)extra;
            rc = 0;
        }
    }
    tangent_work_free(&w);
    return rc;
}

/* ---- import ---- */

typedef struct import_ctx {
    const char *path;
    const demo_mesh_import_info *info;
    const struct aiScene *scene;
    demo_mesh *out;
    char *err;
    size_t err_size;
} import_ctx;

static const char *mesh_name(const struct aiMesh *m) {
    return m->mName.length ? m->mName.data : "(unnamed)";
}

/* assimp's row-major 4x4 as a column-major float[16] (demo_mat4_* and
 * btf_vk's layout): element (row r, column c) at [4 c + r]. */
static void mat_from_ai(const struct aiMatrix4x4 *m, float out[16]) {
    const float r[16] = {m->a1, m->b1, m->c1, m->d1, m->a2, m->b2, m->c2, m->d2,
                         m->a3, m->b3, m->c3, m->d3, m->a4, m->b4, m->c4, m->d4};
    memcpy(out, r, sizeof r);
}

/* The inverse transpose of m's upper 3x3 into n (row-major 3x3); 0 if singular. */
static int normal_matrix(const float m[16], float n[9]) {
#define E(r, c) m[4 * (c) + (r)]
    float a = E(0, 0), b = E(0, 1), c = E(0, 2), d = E(1, 0), e = E(1, 1), f = E(1, 2), g = E(2, 0),
          h = E(2, 1), i = E(2, 2);
#undef E
    float A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
    float det = a * A + b * B + c * C;
    if (!(fabsf(det) > 1e-30f) || !isfinite(det))
        return 0;
    /* inverse = adj / det with adj = cofactor^T, so inverse^T = cofactor / det. */
    float cof[9] = {A,
                    B,
                    C,
                    -(b * i - c * h),
                    a * i - c * g,
                    -(a * h - b * g),
                    b * f - c * e,
                    -(a * f - c * d),
                    a * e - b * d};
    for (int k = 0; k < 9; k++)
        n[k] = cof[k] / det;
    return 1;
}

static void xform_point(const float m[16], const struct aiVector3D *p, float out[3]) {
    for (int r = 0; r < 3; r++)
        out[r] = m[r] * p->x + m[4 + r] * p->y + m[8 + r] * p->z + m[12 + r];
}

static void xform_dir(const float m[16], const float d[3], float out[3]) {
    float r[3];
    for (int k = 0; k < 3; k++)
        r[k] = m[k] * d[0] + m[4 + k] * d[1] + m[8 + k] * d[2];
    memcpy(out, r, sizeof r);
}

static void xform_normal(const float n3[9], const float d[3], float out[3]) {
    float r[3];
    for (int k = 0; k < 3; k++)
        r[k] = n3[3 * k] * d[0] + n3[3 * k + 1] * d[1] + n3[3 * k + 2] * d[2];
    memcpy(out, r, sizeof r);
}

/* Appends mesh m (its indices local) to c->out. 0 on success. */
static int append(import_ctx *c, const demo_mesh *m) {
    demo_mesh *o = c->out;
    uint64_t nv = (uint64_t)o->n_vertices + m->n_vertices;
    uint64_t ni = (uint64_t)o->n_indices + m->n_indices;
    if (nv > UINT32_MAX || ni > UINT32_MAX) {
        set_err(c->err, c->err_size,
                "%s: too large for 32-bit indices (%llu vertices, %llu indices)", c->path,
                (unsigned long long)nv, (unsigned long long)ni);
        return 1;
    }
    btf_vk_vertex *pv = realloc(o->vertices, (size_t)nv * sizeof *pv);
    if (pv)
        o->vertices = pv;
    uint32_t *pi = pv ? realloc(o->indices, (size_t)ni * sizeof *pi) : NULL;
    if (pi)
        o->indices = pi;
    if (!pv || !pi) {
        set_err(c->err, c->err_size, "%s: out of memory for %llu vertices", c->path,
                (unsigned long long)nv);
        return 1;
    }
    memcpy(o->vertices + o->n_vertices, m->vertices, (size_t)m->n_vertices * sizeof *pv);
    for (uint32_t k = 0; k < m->n_indices; k++)
        o->indices[o->n_indices + k] = o->n_vertices + m->indices[k];
    o->n_vertices = (uint32_t)nv;
    o->n_indices = (uint32_t)ni;
    return 0;
}

/* Vertices whose normal is zero (missing or degenerate in the file) get the
 * area-weighted mean of their faces' normals, or +z when that is zero too. */
static int repair_normals(demo_mesh *m) {
    int any = 0;
    for (uint32_t k = 0; k < m->n_vertices && !any; k++)
        any = dot3(m->vertices[k].normal, m->vertices[k].normal) == 0.0f;
    if (!any)
        return 0;
    float *acc = calloc(m->n_vertices, 3 * sizeof *acc);
    if (!acc)
        return 1;
    for (uint32_t t = 0; t + 2 < m->n_indices; t += 3) {
        const float *a = m->vertices[m->indices[t]].position;
        const float *b = m->vertices[m->indices[t + 1]].position;
        const float *d = m->vertices[m->indices[t + 2]].position;
        float e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        float e2[3] = {d[0] - a[0], d[1] - a[1], d[2] - a[2]};
        float fn[3];
        cross3(e1, e2, fn);
        for (int j = 0; j < 3; j++)
            for (int i = 0; i < 3; i++)
                acc[3 * (size_t)m->indices[t + (uint32_t)j] + (size_t)i] += fn[i];
    }
    for (uint32_t k = 0; k < m->n_vertices; k++) {
        float *n = m->vertices[k].normal;
        if (dot3(n, n) != 0.0f)
            continue;
        memcpy(n, acc + 3 * (size_t)k, 3 * sizeof *n);
        if (!normalize3(n)) {
            n[0] = n[1] = 0.0f;
            n[2] = 1.0f;
        }
    }
    free(acc);
    return 0;
}

/* Converts one instance of assimp mesh am under the world transform into m
 * (indices local to it). 0 on success, -1 when it has no triangles. */
static int convert_mesh(import_ctx *c, const struct aiMesh *am, const float world[16],
                        demo_mesh *m) {
    memset(m, 0, sizeof *m);
    uint32_t tris = 0;
    for (unsigned f = 0; f < am->mNumFaces; f++)
        tris += am->mFaces[f].mNumIndices == 3;
    if (!tris || !am->mNumVertices)
        return -1; /* points or lines only: nothing to draw */
    if (!am->mTextureCoords[0] || am->mNumUVComponents[0] < 2) {
        set_err(c->err, c->err_size,
                "%s: mesh '%s' has no texture coordinates (UVs); a BTF material needs them",
                c->path, mesh_name(am));
        return 1;
    }
    if ((uint64_t)tris * 3 > UINT32_MAX) {
        set_err(c->err, c->err_size, "%s: mesh '%s' is too large for 32-bit indices", c->path,
                mesh_name(am));
        return 1;
    }
    float nrm3[9];
    if (!normal_matrix(world, nrm3)) {
        set_err(c->err, c->err_size, "%s: mesh '%s' sits under a singular node transform", c->path,
                mesh_name(am));
        return 1;
    }
    m->vertices = calloc(am->mNumVertices, sizeof *m->vertices);
    m->indices = malloc((size_t)tris * 3 * sizeof *m->indices);
    if (!m->vertices || !m->indices) {
        set_err(c->err, c->err_size, "%s: out of memory for mesh '%s' (%u vertices)", c->path,
                mesh_name(am), am->mNumVertices);
        return 1;
    }
    m->n_vertices = am->mNumVertices;
    m->n_indices = tris * 3;
    float su = 1.0f, sv = 1.0f;
    if (c->info && (c->info->uv_scale[0] != 0.0f || c->info->uv_scale[1] != 0.0f)) {
        su = c->info->uv_scale[0];
        sv = c->info->uv_scale[1];
    }
    int file_tangents = am->mTangents && am->mBitangents;
    for (unsigned k = 0; k < am->mNumVertices; k++) {
        btf_vk_vertex *p = &m->vertices[k];
        const struct aiVector3D *pos = &am->mVertices[k];
        if (!isfinite(pos->x) || !isfinite(pos->y) || !isfinite(pos->z)) {
            set_err(c->err, c->err_size, "%s: mesh '%s': vertex %u has a non-finite position",
                    c->path, mesh_name(am), k);
            return 1;
        }
        xform_point(world, pos, p->position);
        if (!isfinite(p->position[0]) || !isfinite(p->position[1]) || !isfinite(p->position[2])) {
            set_err(c->err, c->err_size,
                    "%s: mesh '%s': vertex %u overflows under its node transform", c->path,
                    mesh_name(am), k);
            return 1;
        }
        const struct aiVector3D *uv = &am->mTextureCoords[0][k];
        if (!isfinite(uv->x) || !isfinite(uv->y)) {
            set_err(c->err, c->err_size, "%s: mesh '%s': vertex %u has non-finite UVs", c->path,
                    mesh_name(am), k);
            return 1;
        }
        /* assimp's v is up (OpenGL's); btf_vk's is down: see the top of the file. */
        p->uv[0] = uv->x * su;
        p->uv[1] = (1.0f - uv->y) * sv;
        float n[3] = {0.0f, 0.0f, 0.0f};
        if (am->mNormals) {
            n[0] = am->mNormals[k].x;
            n[1] = am->mNormals[k].y;
            n[2] = am->mNormals[k].z;
        }
        /* Normals by the inverse transpose: still perpendicular to the
         * surface under non-uniform scaling. */
        xform_normal(nrm3, n, p->normal);
        if (!normalize3(p->normal))
            memset(p->normal, 0, sizeof p->normal); /* repaired from the faces below */
        if (file_tangents) {
            float t[3] = {am->mTangents[k].x, am->mTangents[k].y, am->mTangents[k].z};
            float b[3] = {am->mBitangents[k].x, am->mBitangents[k].y, am->mBitangents[k].z};
            /* Tangents and bitangents are surface directions: they go by M
             * itself, then t is made orthonormal to the new normal again; w
             * is read from where the transformed bitangent points, which also
             * keeps it right under mirroring transforms. */
            xform_dir(world, t, t);
            xform_dir(world, b, b);
            float nxt[3];
            if (dot3(p->normal, p->normal) == 0.0f || !orthonormalize(p->normal, t)) {
                file_tangents = 0; /* unusable: generate them all instead */
                continue;
            }
            cross3(p->normal, t, nxt);
            memcpy(p->tangent, t, sizeof t);
            p->tangent[3] = dot3(nxt, b) < 0.0f ? -1.0f : 1.0f;
        }
    }
    uint32_t w = 0;
    for (unsigned f = 0; f < am->mNumFaces; f++) {
        const struct aiFace *face = &am->mFaces[f];
        if (face->mNumIndices != 3)
            continue;
        for (int j = 0; j < 3; j++) {
            if (face->mIndices[j] >= am->mNumVertices) {
                set_err(c->err, c->err_size, "%s: mesh '%s': face %u indexes vertex %u of %u",
                        c->path, mesh_name(am), f, face->mIndices[j], am->mNumVertices);
                return 1;
            }
            m->indices[w++] = face->mIndices[j];
        }
    }
    if (repair_normals(m) != 0 || (!file_tangents && demo_mesh_generate_tangents(m) != 0)) {
        set_err(c->err, c->err_size, "%s: out of memory for the tangents of mesh '%s'", c->path,
                mesh_name(am));
        return 1;
    }
    return 0;
}

/* Adds every mesh under node (world: its parent's transform), depth first. */
static int add_node(import_ctx *c, const struct aiNode *node, const float parent[16],
                    unsigned depth) {
    if (depth > 256) {
        set_err(c->err, c->err_size, "%s: node hierarchy deeper than 256 levels", c->path);
        return 1;
    }
    float local[16], world[16];
    mat_from_ai(&node->mTransformation, local);
    demo_mat4_mul(parent, local, world);
    for (unsigned i = 0; i < node->mNumMeshes; i++) {
        unsigned mi = node->mMeshes[i];
        if (mi >= c->scene->mNumMeshes) {
            set_err(c->err, c->err_size, "%s: node refers to mesh %u of %u", c->path, mi,
                    c->scene->mNumMeshes);
            return 1;
        }
        demo_mesh m;
        int rc = convert_mesh(c, c->scene->mMeshes[mi], world, &m);
        if (rc == 0)
            rc = append(c, &m);
        demo_mesh_free(&m);
        if (rc > 0)
            return 1;
    }
    for (unsigned i = 0; i < node->mNumChildren; i++)
        if (add_node(c, node->mChildren[i], world, depth + 1) != 0)
            return 1;
    return 0;
}

/* Centres the mesh on its bounding box and scales it into the unit sphere. */
static int normalise_mesh(demo_mesh *m) {
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (uint32_t k = 0; k < m->n_vertices; k++)
        for (int i = 0; i < 3; i++) {
            lo[i] = fminf(lo[i], m->vertices[k].position[i]);
            hi[i] = fmaxf(hi[i], m->vertices[k].position[i]);
        }
    float centre[3];
    for (int i = 0; i < 3; i++)
        centre[i] = 0.5f * (lo[i] + hi[i]);
    double r2 = 0.0;
    for (uint32_t k = 0; k < m->n_vertices; k++) {
        double d2 = 0.0;
        for (int i = 0; i < 3; i++) {
            double d = (double)m->vertices[k].position[i] - (double)centre[i];
            d2 += d * d;
        }
        r2 = d2 > r2 ? d2 : r2;
    }
    double r = sqrt(r2);
    if (!(r > 0.0) || !isfinite(r))
        return 1;
    for (uint32_t k = 0; k < m->n_vertices; k++)
        for (int i = 0; i < 3; i++)
            m->vertices[k].position[i] =
                (float)(((double)m->vertices[k].position[i] - (double)centre[i]) / r);
    return 0;
}

int demo_mesh_import(const char *path, const demo_mesh_import_info *info, demo_mesh *out, char *err,
                     size_t err_size) {
    memset(out, 0, sizeof *out);
    if (err && err_size)
        err[0] = '\0';
    if (!path || !*path) {
        set_err(err, err_size, "mesh: no file name given");
        return 1;
    }
    /* Say "missing" in plain words rather than through assimp's message. */
    FILE *f = fopen(path, "rb");
    if (!f) {
        set_err(err, err_size, "%s: cannot open: %s", path, strerror(errno));
        return 1;
    }
    int ch = fgetc(f);
    fclose(f);
    if (ch == EOF) {
        set_err(err, err_size, "%s: empty or unreadable file", path);
        return 1;
    }
    struct aiPropertyStore *props = aiCreatePropertyStore();
    if (!props) {
        set_err(err, err_size, "%s: out of memory", path);
        return 1;
    }
    /* Points and lines are dropped; only triangles are drawn. */
    aiSetImportPropertyInteger(props, AI_CONFIG_PP_SBP_REMOVE,
                               aiPrimitiveType_POINT | aiPrimitiveType_LINE);
    unsigned flags = aiProcess_Triangulate | aiProcess_JoinIdenticalVertices |
                     aiProcess_SortByPType | aiProcess_GenSmoothNormals |
                     aiProcess_ValidateDataStructure;
    const struct aiScene *scene = aiImportFileExWithProperties(path, flags, NULL, props);
    aiReleasePropertyStore(props);
    if (!scene) {
        const char *why = aiGetErrorString();
        if (why && strstr(why, "No meshes remaining")) {
            /* what aiProcess_SortByPType says after dropping points and lines */
            set_err(err, err_size, "%s: no triangles in the file (only points or lines)", path);
            return 1;
        }
        set_err(err, err_size,
                "%s: cannot read the mesh (truncated or not a mesh format assimp "
                "reads): %s",
                path, why && *why ? why : "unknown error");
        return 1;
    }
    int rc = 0;
    if (!scene->mRootNode || !scene->mNumMeshes) {
        set_err(err, err_size, "%s: no triangles in the file", path);
        rc = 1;
    }
    import_ctx c = {
        .path = path, .info = info, .scene = scene, .out = out, .err = err, .err_size = err_size};
    float identity[16];
    demo_mat4_identity(identity);
    if (rc == 0)
        rc = add_node(&c, scene->mRootNode, identity, 0);
    if (rc == 0 && out->n_indices == 0) {
        set_err(err, err_size, "%s: no triangles in the file", path);
        rc = 1;
    }
    if (rc == 0 && info && info->normalise && normalise_mesh(out) != 0) {
        set_err(err, err_size, "%s: all vertices lie at one point", path);
        rc = 1;
    }
    aiReleaseImport(scene);
    if (rc != 0)
        demo_mesh_free(out);
    return rc;
}

#ifndef BTF_DEMO_MESH_DIR
#define BTF_DEMO_MESH_DIR "tests/data/meshes"
#endif
#ifndef BTF_DEMO_MESH_INSTALL_DIR
#define BTF_DEMO_MESH_INSTALL_DIR "/usr/local/share/btfkit/meshes"
#endif

const char *demo_mesh_default_path(void) {
    static const char tree[] = BTF_DEMO_MESH_DIR "/cushion.gltf";
    static const char installed[] = BTF_DEMO_MESH_INSTALL_DIR "/cushion.gltf";
    FILE *f = fopen(tree, "rb");
    if (f) {
        fclose(f);
        return tree;
    }
    return installed;
}
