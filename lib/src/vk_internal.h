/* Internal declarations of libbtf_vk, shared by its source files. Not installed. */
#ifndef BTF_VK_INTERNAL_H
#define BTF_VK_INTERNAL_H

#ifndef VK_NO_PROTOTYPES
#error "libbtf_vk is compiled with VK_NO_PROTOTYPES: every call goes through the loaded table"
#endif

#include "btf_vk.h"

#include "btf/btf_common.h"

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#if defined(__GNUC__)
#define BTF_VK_PRINTF(fmt, args) __attribute__((format(printf, fmt, args)))
#else
#define BTF_VK_PRINTF(fmt, args)
#endif

/* Instance-level functions, loaded through vkGetInstanceProcAddr. */
#define BTF_VK_INSTANCE_FUNCTIONS(X)                                                               \
    X(vkGetPhysicalDeviceProperties)                                                               \
    X(vkGetPhysicalDeviceMemoryProperties)                                                         \
    X(vkGetPhysicalDeviceFormatProperties)                                                         \
    X(vkGetPhysicalDeviceQueueFamilyProperties)                                                    \
    X(vkGetDeviceProcAddr)

/* Device-level functions, loaded through vkGetDeviceProcAddr. */
#define BTF_VK_DEVICE_FUNCTIONS(X)                                                                 \
    X(vkCreateBuffer)                                                                              \
    X(vkDestroyBuffer)                                                                             \
    X(vkCreateImage)                                                                               \
    X(vkDestroyImage)                                                                              \
    X(vkCreateImageView)                                                                           \
    X(vkDestroyImageView)                                                                          \
    X(vkGetBufferMemoryRequirements)                                                               \
    X(vkGetImageMemoryRequirements)                                                                \
    X(vkAllocateMemory)                                                                            \
    X(vkFreeMemory)                                                                                \
    X(vkBindBufferMemory)                                                                          \
    X(vkBindImageMemory)                                                                           \
    X(vkMapMemory)                                                                                 \
    X(vkUnmapMemory)                                                                               \
    X(vkCreateSampler)                                                                             \
    X(vkDestroySampler)                                                                            \
    X(vkCreateDescriptorSetLayout)                                                                 \
    X(vkDestroyDescriptorSetLayout)                                                                \
    X(vkCreatePipelineLayout)                                                                      \
    X(vkDestroyPipelineLayout)                                                                     \
    X(vkCreateShaderModule)                                                                        \
    X(vkDestroyShaderModule)                                                                       \
    X(vkCreateGraphicsPipelines)                                                                   \
    X(vkDestroyPipeline)                                                                           \
    X(vkCreateDescriptorPool)                                                                      \
    X(vkDestroyDescriptorPool)                                                                     \
    X(vkAllocateDescriptorSets)                                                                    \
    X(vkUpdateDescriptorSets)                                                                      \
    X(vkCreateCommandPool)                                                                         \
    X(vkDestroyCommandPool)                                                                        \
    X(vkAllocateCommandBuffers)                                                                    \
    X(vkBeginCommandBuffer)                                                                        \
    X(vkEndCommandBuffer)                                                                          \
    X(vkCmdPipelineBarrier)                                                                        \
    X(vkCmdCopyBufferToImage)                                                                      \
    X(vkCmdCopyBuffer)                                                                             \
    X(vkCreateFence)                                                                               \
    X(vkDestroyFence)                                                                              \
    X(vkWaitForFences)                                                                             \
    X(vkQueueSubmit)                                                                               \
    X(vkCmdBindPipeline)                                                                           \
    X(vkCmdBindDescriptorSets)                                                                     \
    X(vkCmdBindVertexBuffers)                                                                      \
    X(vkCmdBindIndexBuffer)                                                                        \
    X(vkCmdDraw)                                                                                   \
    X(vkCmdDrawIndexed)

typedef struct btf_vk__functions {
#define BTF_VK_DECLARE(name) PFN_##name name;
    BTF_VK_INSTANCE_FUNCTIONS(BTF_VK_DECLARE)
    BTF_VK_DEVICE_FUNCTIONS(BTF_VK_DECLARE)
#undef BTF_VK_DECLARE
} btf_vk__functions;

/* Bindings, parameter groups, the walk and remap buffers: BTF_GPU_* of
 * btf/btf_gpu_layout.h (through btf_vk.h), which the shaders include too. */

/* The draw uniform block, std140 as in shaders/btf_interface.glsl. */
typedef struct btf_vk__draw_ubo {
    float clip_from_object[16];
    float world_from_object[16];
    float normal_from_object[16];
    float camera_position[4];
    float uv_transform[4];
    int32_t counts[4];
    struct {
        float position[4];
        float intensity[4];
    } lights[BTF_VK_MAX_LIGHTS];
} btf_vk__draw_ubo;

typedef struct btf_vk__pipeline {
    uint32_t key; /* lobes | degree << 8 | variant << 16 */
    VkPipeline pipeline;
} btf_vk__pipeline;

struct btf_vk_context {
    btf_vk_init_info info; /* copy; info.allocator points at `host_allocator` when set */
    VkAllocationCallbacks host_allocator;
    bool has_host_allocator;
    btf_allocator fit_allocator; /* routes libbtf_fit's allocations to the same callbacks */
    btf_vk__functions vk;
    VkPhysicalDeviceProperties properties;
    VkPhysicalDeviceMemoryProperties memory;
    bool float32_linear; /* R32G32B32A32_SFLOAT filterable */

    VkShaderModule vertex_module, fragment_module;
    VkSampler param_sampler, nearest_sampler, table_sampler;
    VkDescriptorSetLayout material_layout, draw_layout;
    VkPipelineLayout pipeline_layout;

    btf_vk__pipeline *pipelines;
    uint32_t pipeline_count, pipeline_capacity;

    /* Per-draw uniform ring. */
    VkBuffer ring_buffer;
    VkDeviceMemory ring_memory;
    VkDeviceSize ring_bytes;
    VkDeviceSize ring_slot_bytes;
    unsigned char *ring_mapped;
    uint32_t ring_frame; /* current frame slot */
    uint32_t ring_draws; /* draws recorded in the current frame slot */
    VkDescriptorPool draw_pool;
    VkDescriptorSet draw_set;

    VkDeviceSize device_bytes; /* everything allocated by the context and its materials */
    uint32_t live_materials;
    uint32_t live_uploads; /* recorded uploads not yet released */
};

/* A sub-allocated device-local block. */
typedef struct btf_vk__block {
    VkDeviceMemory memory;
    VkDeviceSize size;
    uint32_t type;
} btf_vk__block;

#define BTF_VK__MAX_BLOCKS VK_MAX_MEMORY_TYPES

struct btf_vk_material {
    int lobes, poly_degree, n_params, groups;
    int shared; /* the shared lobe shape: BTF_GPU_SHARED_PARAMS floats a lobe */
    int width, height, mip_levels;
    int n_views, n_lights, table_size;
    btf_vk_param_format format;
    btf_vk_filter filter;
    VkImage params[BTF_GPU_MAX_GROUPS];
    VkImageView param_views[BTF_GPU_MAX_GROUPS];
    VkImage tables[4]; /* view index, view weight, light index, light weight */
    VkImageView table_views[4];
    VkBuffer remap, walk;
    VkDeviceSize remap_bytes, walk_bytes;
    btf_vk__block blocks[BTF_VK__MAX_BLOCKS];
    uint32_t block_count;
    VkDeviceSize device_bytes;
    VkDescriptorPool pool;
    VkDescriptorSet set;
};

/* Reports through the message callback and returns `result`. */
btf_vk_result btf_vk__fail(const btf_vk_context *ctx, btf_vk_result result, const char *fmt, ...)
    BTF_VK_PRINTF(3, 4);
void btf_vk__message(const btf_vk_context *ctx, btf_vk_severity severity, const char *fmt, ...)
    BTF_VK_PRINTF(3, 4);
/* Maps a failed VkResult to ours, reporting "what: VK_ERROR_...". */
btf_vk_result btf_vk__check(const btf_vk_context *ctx, VkResult vr, const char *what);
const char *btf_vk__vkresult_name(VkResult vr);

/* Host memory through the engine's callbacks (or malloc). */
void *btf_vk__alloc(const btf_vk_context *ctx, size_t size);
void *btf_vk__calloc(const btf_vk_context *ctx, size_t count, size_t size);
void btf_vk__free(const btf_vk_context *ctx, void *ptr);
const VkAllocationCallbacks *btf_vk__callbacks(const btf_vk_context *ctx);

/* First memory type in `type_bits` with all of `flags`, or UINT32_MAX. */
uint32_t btf_vk__memory_type(const btf_vk_context *ctx, uint32_t type_bits,
                             VkMemoryPropertyFlags flags);
/* vkAllocateMemory honouring the context's budget; counts the bytes. */
btf_vk_result btf_vk__allocate(btf_vk_context *ctx, VkDeviceSize size, uint32_t type,
                               const char *what, VkDeviceMemory *out);
void btf_vk__release(btf_vk_context *ctx, VkDeviceMemory memory, VkDeviceSize size);

/* The pipeline of (material shape, variant), created on first use. */
btf_vk_result btf_vk__pipeline_get(btf_vk_context *ctx, const btf_vk_material *material,
                                   uint32_t variant, VkPipeline *out);

#endif /* BTF_VK_INTERNAL_H */
