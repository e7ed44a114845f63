/* Meshes with consistent tangents and camera matrices for btf-demo and the tests. */
#include "demo_gpu.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static const float demo_pi = 3.14159265358979f;

int demo_mesh_sphere(int slices, int stacks, demo_mesh *out) {
    memset(out, 0, sizeof *out);
    if (slices < 3 || stacks < 2 || slices > 4096 || stacks > 4096)
        return 1;
    uint32_t nv = (uint32_t)((slices + 1) * (stacks + 1));
    uint32_t ni = (uint32_t)(slices * stacks * 6);
    out->vertices = calloc(nv, sizeof *out->vertices);
    out->indices = calloc(ni, sizeof *out->indices);
    if (!out->vertices || !out->indices) {
        demo_mesh_free(out);
        return 1;
    }
    for (int j = 0; j <= stacks; j++) {
        float v = (float)j / (float)stacks, theta = v * demo_pi;
        for (int i = 0; i <= slices; i++) {
            float u = (float)i / (float)slices, phi = u * 2.0f * demo_pi;
            btf_vk_vertex *p = &out->vertices[j * (slices + 1) + i];
            /* u runs from +x towards -z: seen from outside, +u is to the
             * right when +v (towards the south pole) is down, as in the image. */
            float n[3] = {sinf(theta) * cosf(phi), cosf(theta), -sinf(theta) * sinf(phi)};
            memcpy(p->position, n, sizeof n);
            memcpy(p->normal, n, sizeof n);
            /* d position / d phi, without the sin(theta) factor so the poles keep one. */
            p->tangent[0] = -sinf(phi);
            p->tangent[1] = 0.0f;
            p->tangent[2] = -cosf(phi);
            p->tangent[3] = 1.0f;
            p->uv[0] = u;
            p->uv[1] = v;
        }
    }
    uint32_t k = 0;
    for (int j = 0; j < stacks; j++) {
        for (int i = 0; i < slices; i++) {
            uint32_t a = (uint32_t)(j * (slices + 1) + i), b = a + 1;
            uint32_t c = a + (uint32_t)(slices + 1), d = c + 1;
            uint32_t tri[6] = {a, c, b, b, c, d};
            memcpy(out->indices + k, tri, sizeof tri);
            k += 6;
        }
    }
    out->n_vertices = nv;
    out->n_indices = ni;
    return 0;
}

int demo_mesh_patch(demo_mesh *out) {
    memset(out, 0, sizeof *out);
    out->vertices = calloc(4, sizeof *out->vertices);
    out->indices = calloc(6, sizeof *out->indices);
    if (!out->vertices || !out->indices) {
        demo_mesh_free(out);
        return 1;
    }
    for (int i = 0; i < 4; i++) {
        btf_vk_vertex *p = &out->vertices[i];
        float u = (float)(i % 2), v = (float)(i / 2);
        p->position[0] = 2.0f * u - 1.0f;
        p->position[1] = 1.0f - 2.0f * v;
        p->normal[2] = 1.0f;
        p->tangent[0] = 1.0f;
        p->tangent[3] = 1.0f;
        p->uv[0] = u;
        p->uv[1] = v;
    }
    uint32_t idx[6] = {0, 2, 1, 1, 2, 3};
    memcpy(out->indices, idx, sizeof idx);
    out->n_vertices = 4;
    out->n_indices = 6;
    return 0;
}

void demo_mesh_free(demo_mesh *mesh) {
    free(mesh->vertices);
    free(mesh->indices);
    memset(mesh, 0, sizeof *mesh);
}

void demo_mat4_identity(float m[16]) {
    memset(m, 0, 16 * sizeof *m);
    m[0] = m[5] = m[10] = m[15] = 1.0f;
}

void demo_mat4_mul(const float a[16], const float b[16], float out[16]) {
    float r[16];
    for (int c = 0; c < 4; c++) {
        for (int row = 0; row < 4; row++) {
            float s = 0.0f;
            for (int k = 0; k < 4; k++)
                s += a[4 * k + row] * b[4 * c + k];
            r[4 * c + row] = s;
        }
    }
    memcpy(out, r, sizeof r);
}

void demo_normalize3(float v[3]) {
    float l = sqrtf(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (l > 0.0f) {
        v[0] /= l;
        v[1] /= l;
        v[2] /= l;
    }
}

static void cross3(const float a[3], const float b[3], float out[3]) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

void demo_mat4_look_at(const float eye[3], const float target[3], const float up[3],
                       float out[16]) {
    float f[3] = {target[0] - eye[0], target[1] - eye[1], target[2] - eye[2]};
    demo_normalize3(f);
    float s[3], u[3];
    cross3(f, up, s);
    demo_normalize3(s);
    cross3(s, f, u);
    demo_mat4_identity(out);
    for (int i = 0; i < 3; i++) {
        out[4 * i + 0] = s[i];
        out[4 * i + 1] = u[i];
        out[4 * i + 2] = -f[i];
    }
    out[12] = -(s[0] * eye[0] + s[1] * eye[1] + s[2] * eye[2]);
    out[13] = -(u[0] * eye[0] + u[1] * eye[1] + u[2] * eye[2]);
    out[14] = f[0] * eye[0] + f[1] * eye[1] + f[2] * eye[2];
}

void demo_mat4_perspective(float fov_y_deg, float aspect, float znear, float zfar, float out[16]) {
    float f = 1.0f / tanf(0.5f * fov_y_deg * demo_pi / 180.0f);
    memset(out, 0, 16 * sizeof *out);
    out[0] = f / aspect;
    out[5] = -f; /* Vulkan's clip y points down */
    out[10] = zfar / (znear - zfar);
    out[11] = -1.0f;
    out[14] = znear * zfar / (znear - zfar);
}

void demo_mat4_ortho(float half_w, float half_h, float znear, float zfar, float out[16]) {
    memset(out, 0, 16 * sizeof *out);
    out[0] = 1.0f / half_w;
    out[5] = -1.0f / half_h;
    out[10] = -1.0f / (zfar - znear);
    out[14] = -znear / (zfar - znear);
    out[15] = 1.0f;
}

void demo_direction(float theta_deg, float phi_deg, float out[3]) {
    float t = theta_deg * demo_pi / 180.0f, p = phi_deg * demo_pi / 180.0f;
    out[0] = sinf(t) * cosf(p);
    out[1] = sinf(t) * sinf(p);
    out[2] = cosf(t);
}
