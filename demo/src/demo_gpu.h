/* btf-demo's Vulkan plumbing, shared with the tests: a headless instance and
 * device (optionally with the Khronos validation layer counting every warning
 * and error), an offscreen render target with readback, meshes with
 * consistent tangents, camera matrices, and the demo's procedural material. */
#ifndef BTF_DEMO_GPU_H
#define BTF_DEMO_GPU_H

#include "btf_vk.h"

#include <stddef.h>
#include <stdint.h>

#define DEMO_UNAVAILABLE 77 /* no Vulkan device or no validation layer: tests skip */

typedef struct demo_gpu_info {
    int validation;                         /* enable VK_LAYER_KHRONOS_validation */
    const char *device_name;                /* substring of the device to use, NULL: first */
    const VkAllocationCallbacks *allocator; /* for instance and device (optional) */
    int verbose;                            /* print validation messages as they come */
    /* Enable Vulkan 1.3 dynamic rendering when the device has it
     * (gpu->dynamic_rendering says whether it was). */
    int dynamic_rendering;
} demo_gpu_info;

typedef struct demo_gpu {
    VkInstance instance;
    VkDebugUtilsMessengerEXT messenger;
    VkPhysicalDevice physical;
    VkDevice device;
    uint32_t family;
    VkQueue queue;
    VkPhysicalDeviceProperties props;
    VkPhysicalDeviceMemoryProperties memory;
    const VkAllocationCallbacks *allocator;
    int validation;
    int verbose;
    int dynamic_rendering;
    int messages; /* validation warnings and errors seen so far */
    /* Set by tests that make allocations fail on purpose: the layer's reports
     * of exactly "VK_ERROR_OUT_OF_HOST/DEVICE_MEMORY" are then counted in
     * oom_reports instead of messages. */
    int expect_oom;
    int oom_reports;
    char error[512];
} demo_gpu;

/* 0 on success; DEMO_UNAVAILABLE when Vulkan, a device or the requested layer
 * is missing; 1 on another failure (gpu->error says why). The struct must not
 * move while it lives (the messenger points at it). */
int demo_gpu_create(const demo_gpu_info *info, demo_gpu *gpu);
void demo_gpu_destroy(demo_gpu *gpu);
/* Init info for btf_vk_context_create on this device (render pass left for the caller). */
btf_vk_init_info demo_gpu_init_info(const demo_gpu *gpu);

/* ---- pieces btf-view's own device (demo/src/view/view_vk.c) shares ---- */

/* The validation messenger of `gpu`: warnings and errors counted in
 * gpu->messages and printed (gpu->verbose: every message printed). */
VkDebugUtilsMessengerCreateInfoEXT demo_messenger_info(demo_gpu *gpu);
/* The instance create info: `app`, the extensions, and with `validation`
 * the Khronos layer and `mi` (chained, for the instance's own messages). */
VkInstanceCreateInfo demo_instance_info(int validation,
                                        const VkDebugUtilsMessengerCreateInfoEXT *mi,
                                        const VkApplicationInfo *app, const char *const *extensions,
                                        uint32_t n_extensions);
/* Sets gpu->validation and, with it, creates the messenger `mi` on
 * gpu->instance: 0, or 1 with gpu->error. */
int demo_gpu_create_messenger(demo_gpu *gpu, int validation,
                              const VkDebugUtilsMessengerCreateInfoEXT *mi);
/* The first queue family of dev with graphics (and, unless surface is
 * VK_NULL_HANDLE, that can present to it), or -1. */
int demo_graphics_family(VkPhysicalDevice dev, VkSurfaceKHR surface);
/* The first of devs that has Vulkan 1.2, a name containing device_name
 * (NULL: any) and a family as demo_graphics_family finds: its handle,
 * family, properties and memory properties into gpu; 0, or -1 when none. */
int demo_gpu_choose_device(demo_gpu *gpu, const char *device_name, VkSurfaceKHR surface,
                           const VkPhysicalDevice *devs, uint32_t n);
/* Index of the first memory type in `bits` with all of `flags`, or -1. */
int demo_memory_type(const demo_gpu *gpu, uint32_t bits, VkMemoryPropertyFlags flags);
/* VK_NULL_HANDLE on failure. */
VkShaderModule demo_shader_module(demo_gpu *gpu, const uint32_t *code, size_t bytes);
/* A 2D view of one mip level and layer of `image`. */
VkImageViewCreateInfo demo_image_view_info(VkImage image, VkFormat format,
                                           VkImageAspectFlags aspect);
/* Makes the transfer writes into `buffer` visible to the host. */
VkBufferMemoryBarrier demo_host_read_barrier(VkBuffer buffer);

/* The fixed-function state of the demo's and the viewer's pipelines:
 * triangle lists, no culling, counter-clockwise front faces, one sample,
 * one colour attachment written in full, viewport and scissor dynamic. */
typedef struct demo_pipeline_state {
    VkPipelineInputAssemblyStateCreateInfo ia;
    VkPipelineViewportStateCreateInfo vps;
    VkPipelineRasterizationStateCreateInfo rs;
    VkPipelineMultisampleStateCreateInfo ms;
    VkPipelineColorBlendAttachmentState cba;
    VkPipelineColorBlendStateCreateInfo cb;
    VkDynamicState dyn[2];
    VkPipelineDynamicStateCreateInfo dy;
} demo_pipeline_state;

/* Fills `s` and returns the pipeline create info pointing into it (so `s`
 * must outlive the vkCreateGraphicsPipelines call): two stages, no depth
 * state (the caller sets pDepthStencilState where it has one). */
VkGraphicsPipelineCreateInfo demo_pipeline_info(demo_pipeline_state *s,
                                                const VkPipelineShaderStageCreateInfo stages[2],
                                                const VkPipelineVertexInputStateCreateInfo *vi,
                                                VkPipelineLayout layout, VkRenderPass pass,
                                                uint32_t subpass);

/* A host-visible buffer holding `data`. */
typedef struct demo_buffer {
    VkBuffer buffer;
    VkDeviceMemory memory;
    VkDeviceSize size;
} demo_buffer;
int demo_buffer_create(demo_gpu *gpu, VkBufferUsageFlags usage, const void *data, size_t size,
                       demo_buffer *out);
void demo_buffer_destroy(demo_gpu *gpu, demo_buffer *buffer);

/* Offscreen target: an optimal-tiled R32G32B32A32_SFLOAT colour image and a
 * D32 depth image in one render pass, read back through a host-visible
 * buffer whose rows are padded to `row_pitch` bytes. */
typedef struct demo_target {
    int width, height;
    VkImage color, depth;
    VkDeviceMemory color_memory, depth_memory;
    VkImageView color_view, depth_view;
    VkRenderPass pass;
    VkFramebuffer framebuffer;
    demo_buffer readback;
    VkDeviceSize row_pitch;
    /* Render with vkCmdBeginRendering instead of the render pass (the
     * device must have been created with dynamic_rendering). */
    int dynamic;
    VkCommandPool pool;
    VkCommandBuffer cmd;
    VkFence fence;
} demo_target;

int demo_target_create(demo_gpu *gpu, int width, int height, demo_target *out);
/* The create info of the demo's images: 2D, one mip level, `layers` layers,
 * optimal tiling, exclusive, initially undefined. */
VkImageCreateInfo demo_image_info(VkFormat format, int w, int h, int layers,
                                  VkImageUsageFlags usage);
void demo_target_destroy(demo_gpu *gpu, demo_target *target);

/* Records draws inside the target's render pass (viewport and scissor are
 * set to the whole target before). Returns 0 on success. */
typedef int (*demo_record_fn)(void *user, VkCommandBuffer cmd);
/* Clears, records, copies to the readback buffer, waits on the fence and
 * writes width*height*4 linear floats (top row first) into rgba; with rgba
 * NULL it only renders and waits (what the benchmark times). */
int demo_target_render(demo_gpu *gpu, demo_target *target, const float clear[4],
                       demo_record_fn record, void *user, float *rgba);

/* ---- meshes (btf_vk_vertex, 32-bit indices) ---- */

typedef struct demo_mesh {
    btf_vk_vertex *vertices;
    uint32_t *indices;
    uint32_t n_vertices, n_indices;
} demo_mesh;

/* Unit UV sphere around the origin, poles on +-y, u around (from +x towards
 * -z, so the mapping is not mirrored seen from outside), v from the north
 * pole (v = 0) to the south pole; tangents along +u, w = +1. */
int demo_mesh_sphere(int slices, int stacks, demo_mesh *out);
/* The square [-1,1]^2 of the z = 0 plane facing +z: uv (0,0) at (-1, 1),
 * (1,1) at (1,-1) (image rows go down), tangent +x, w = +1. */
int demo_mesh_patch(demo_mesh *out);
void demo_mesh_free(demo_mesh *mesh);

/* ---- camera (column-major, Vulkan clip space) ---- */

void demo_mat4_identity(float m[16]);
void demo_mat4_mul(const float a[16], const float b[16], float out[16]);
void demo_mat4_look_at(const float eye[3], const float target[3], const float up[3], float out[16]);
void demo_mat4_perspective(float fov_y_deg, float aspect, float znear, float zfar, float out[16]);
void demo_mat4_ortho(float half_w, float half_h, float znear, float zfar, float out[16]);
/* Unit vector of spherical angles: theta from +z, phi from +x towards +y. */
void demo_direction(float theta_deg, float phi_deg, float out[3]);
/* Scales v to unit length (a zero vector stays zero). */
void demo_normalize3(float v[3]);

/* ---- the demo's built-in material ---- */

/* A real, if procedural, multi-view material: the paper's model (Lafortune
 * lobes + degree-4 remap per image) over the UBO2003 sampling, whose
 * parameters describe a knitted wool-like weave: two thread directions with
 * anisotropic, view-dependent lobes, darker gaps between threads, a remap
 * per image that darkens grazing views and lights (self-shadowing) and
 * compresses the highlights. Deterministic. `lobes` 1..4. */
btf_result demo_procedural_material(int width, int height, int lobes, btf_material *out,
                                    btf_error *err);

/* The default material: the synthetic wool BTF of `size` texels written to
 * dataset_dir (btf_synth_generate) and fitted with the paper's model into
 * material_path (btf_fit_dataset), as `btf synth --material wool --size N`
 * and `btf fit` with their defaults would; the same bytes. The material is
 * written atomically, so an interrupted run leaves none behind. */
btf_result demo_default_material(const char *dataset_dir, const char *material_path, int size,
                                 int threads, btf_error *err);

#endif
