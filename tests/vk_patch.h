/* The scene of the libbtf_vk tests that draw the flat patch (test_vk_material,
 * test_vk_faults, test_vk_upload, test_vk_compressed): an offscreen target, the patch mesh in
 * vertex and index buffers, and one directional light's draw of it for
 * demo_target_render. */
#ifndef BTF_TEST_VK_PATCH_H
#define BTF_TEST_VK_PATCH_H

#include "test_vk_common.h"

typedef struct vk_patch {
    demo_target target;
    demo_mesh mesh;
    demo_buffer vb, ib;
} vk_patch;

/* 0, or 1 with gpu->error printed. */
static inline int vk_patch_create(demo_gpu *gpu, int width, int height, vk_patch *p) {
    if (demo_target_create(gpu, width, height, &p->target) != 0 || demo_mesh_patch(&p->mesh) != 0 ||
        demo_buffer_create(gpu, VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, p->mesh.vertices,
                           p->mesh.n_vertices * sizeof *p->mesh.vertices, &p->vb) != 0 ||
        demo_buffer_create(gpu, VK_BUFFER_USAGE_INDEX_BUFFER_BIT, p->mesh.indices,
                           p->mesh.n_indices * sizeof *p->mesh.indices, &p->ib) != 0) {
        fprintf(stderr, "%s\n", gpu->error);
        return 1;
    }
    return 0;
}

/* The tests' procedural materials (demo_procedural_material, UBO2003):
 * `mat` 16x16 with 2 lobes and `small` 8x8 with 1 lobe (either may be
 * NULL), then the scene. 0, or 1 with the reason printed. */
static inline int vk_patch_setup(demo_gpu *gpu, int width, int height, vk_patch *p,
                                 btf_material *mat, btf_material *small) {
    btf_error err;
    if ((mat && demo_procedural_material(16, 16, 2, mat, &err) != BTF_OK) ||
        (small && demo_procedural_material(8, 8, 1, small, &err) != BTF_OK)) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    return vk_patch_create(gpu, width, height, p);
}

/* Destroys the scene and then the device: 0, or 1 when the validation
 * layer reported anything over the whole run. */
static inline int vk_patch_destroy_all(demo_gpu *gpu, vk_patch *p) {
    demo_buffer_destroy(gpu, &p->vb);
    demo_buffer_destroy(gpu, &p->ib);
    demo_mesh_free(&p->mesh);
    demo_target_destroy(gpu, &p->target);
    demo_gpu_destroy(gpu);
    if (gpu->messages != 0) {
        fprintf(stderr, "%d validation messages\n", gpu->messages);
        return 1;
    }
    return 0;
}

/* The group fixture of a test program: main fills vk_patch_group, then
 * runs its tests with vk_patch_group_setup / vk_patch_group_teardown. */
typedef struct vk_patch_fixture {
    demo_gpu *gpu;
    vk_patch *scene;
    btf_material *mat, *small; /* as vk_patch_setup; NULL: not made */
    int width, height;
} vk_patch_fixture;
static vk_patch_fixture vk_patch_group;

static inline int vk_patch_group_setup(void **state) {
    (void)state;
    const vk_patch_fixture *f = &vk_patch_group;
    return vk_patch_setup(f->gpu, f->width, f->height, f->scene, f->mat, f->small);
}

static inline int vk_patch_group_teardown(void **state) {
    (void)state;
    const vk_patch_fixture *f = &vk_patch_group;
    if (f->mat)
        btf_material_free(f->mat);
    if (f->small)
        btf_material_free(f->small);
    return vk_patch_destroy_all(f->gpu, f->scene);
}

/* One draw of the patch: orthographic over [-1, 1]^2, identity world. */
typedef struct vk_patch_draw {
    btf_vk_context *ctx;
    btf_vk_material *m;
    btf_vk_draw_info draw;
    btf_vk_light light;
} vk_patch_draw;

/* The draw with the camera at `camera` (world) and one directional light
 * of intensity 1 from `light`. */
static inline void vk_patch_draw_init(vk_patch_draw *j, btf_vk_context *ctx, btf_vk_material *m,
                                      const vk_patch *p, const float camera[3],
                                      const float light[3]) {
    memset(j, 0, sizeof *j);
    j->ctx = ctx;
    j->m = m;
    const float clip[16] = {1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0.5f, 1};
    memcpy(j->draw.clip_from_object, clip, sizeof clip);
    demo_mat4_identity(j->draw.world_from_object);
    memcpy(j->draw.camera_position, camera, 3 * sizeof *camera);
    j->draw.vertex_buffer = p->vb.buffer;
    j->draw.index_buffer = p->ib.buffer;
    j->draw.index_type = VK_INDEX_TYPE_UINT32;
    j->draw.count = p->mesh.n_indices;
    j->light.type = BTF_VK_LIGHT_DIRECTIONAL;
    memcpy(j->light.position, light, 3 * sizeof *light);
    j->light.intensity[0] = j->light.intensity[1] = j->light.intensity[2] = 1.0f;
    j->draw.lights = &j->light;
    j->draw.light_count = 1;
}

/* demo_record_fn of a vk_patch_draw. Call vk_patch_draw_init again (or fix
 * draw.lights) if the struct was copied: it points into itself. */
static inline int vk_patch_record(void *user, VkCommandBuffer cmd) {
    vk_patch_draw *j = user;
    return btf_vk_cmd_draw(j->ctx, cmd, j->m, &j->draw) == BTF_VK_SUCCESS ? 0 : 1;
}

#endif
