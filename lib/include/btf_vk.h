/* libbtf_vk: renders fitted BTF materials (btf_material.h) inside an engine's
 * Vulkan frame. docs/integration.md walks through the contract with an example.
 *
 * - The engine owns instance, device, queue, command buffers and passes; the
 *   library owns its pipelines, layouts, samplers, descriptor pools, embedded
 *   SPIR-V and the memory of what it uploads.
 * - Every Vulkan function is loaded through the engine's vkGetInstanceProcAddr
 *   (and vkGetDeviceProcAddr when given), so the library works with volk or
 *   with VK_NO_PROTOTYPES; it calls no Vulkan prototype itself.
 * - No global state: any number of contexts, on one device or several.
 * - Core Vulkan 1.2. Dynamic rendering is used only when the engine asks for
 *   it (VK_KHR_dynamic_rendering or Vulkan 1.3 enabled by the engine).
 * - Every create has a destroy. Destroying a material or context while the GPU
 *   may still read it is the engine's error: wait for the frames that used it
 *   (e.g. vkDeviceWaitIdle, or the fences of those frames) first.
 *
 * Threading: a context and its materials are externally synchronised (one
 * thread at a time). btf_vk_material_create submits to the engine's queue and
 * waits on a fence; the engine must not use that queue from another thread
 * during the call (Vulkan's own queue rule). btf_vk_material_record touches
 * no queue: it records into a command buffer the engine submits. */
#ifndef BTF_VK_H
#define BTF_VK_H

#include <stddef.h>
#include <stdint.h>

#include <vulkan/vulkan.h>

#include "btf/btf_gpu_layout.h"
#include "btf/btf_material.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum btf_vk_result {
    BTF_VK_SUCCESS = 0,
    BTF_VK_ERROR_INVALID_ARGUMENT,     /* a parameter of the call is out of its domain */
    BTF_VK_ERROR_OUT_OF_HOST_MEMORY,   /* a host allocation (ours or the driver's) failed */
    BTF_VK_ERROR_OUT_OF_DEVICE_MEMORY, /* device memory exhausted, or over the context's budget */
    BTF_VK_ERROR_UNSUPPORTED,          /* the device lacks a format, feature or limit we need */
    BTF_VK_ERROR_MISMATCH,             /* the material disagrees with the request or itself */
    BTF_VK_ERROR_LIMIT,                /* more draws in one frame than the context was sized for */
    BTF_VK_ERROR_DEVICE_LOST,
    BTF_VK_ERROR_VULKAN, /* another Vulkan error; the message names call and code */
    BTF_VK_RESULT_COUNT
} btf_vk_result;

/* A short static description of a result ("device memory exhausted"). */
const char *btf_vk_strerror(btf_vk_result result);

typedef enum btf_vk_severity {
    BTF_VK_SEVERITY_ERROR = 0, /* the call that reports it fails */
    BTF_VK_SEVERITY_WARNING,   /* a fallback was taken */
    BTF_VK_SEVERITY_INFO,      /* what was created, how big */
} btf_vk_severity;

/* Receives every failure with the detail (which call, which argument, which
 * VkResult), fallbacks and sizes. Called on the thread of the failing call. */
typedef void (*btf_vk_message_fn)(void *user, btf_vk_severity severity, const char *message);

/* Zero-initialise, then fill. Members marked optional mean "default" at 0. */
typedef struct btf_vk_init_info {
    VkInstance instance;
    VkPhysicalDevice physical_device;
    VkDevice device;
    uint32_t queue_family; /* family of `queue`: graphics (or transfer-capable) */
    VkQueue queue;         /* uploads are submitted here */
    /* Required: the engine's loader entry point. */
    PFN_vkGetInstanceProcAddr get_instance_proc_addr;
    /* Optional: device-level functions are then loaded through it (faster
     * dispatch); otherwise through vkGetDeviceProcAddr from the above. */
    PFN_vkGetDeviceProcAddr get_device_proc_addr;
    VkPipelineCache pipeline_cache; /* optional */
    /* Optional: every host allocation of the library and of the objects it
     * creates goes here, except the transient command pool of an upload (see
     * btf_vk_material_create). */
    const VkAllocationCallbacks *allocator;

    /* Where the draws are recorded. Either a render pass and subpass (the
     * pipelines work with any render pass compatible with it) ... */
    VkRenderPass render_pass;
    uint32_t subpass;
    /* ... or, with render_pass == VK_NULL_HANDLE, dynamic rendering with one
     * colour attachment of color_format and an optional depth attachment
     * (VK_FORMAT_UNDEFINED: none). */
    VkFormat color_format;
    VkFormat depth_format;
    VkSampleCountFlagBits samples; /* optional: VK_SAMPLE_COUNT_1_BIT */

    /* Sizing of the per-draw uniform ring: frames_in_flight x
     * max_draws_per_frame slots of BTF_VK_DRAW_UNIFORM_BYTES (or the device's
     * uniform alignment, if larger). Optional: 2 and 64. */
    uint32_t frames_in_flight;
    uint32_t max_draws_per_frame;

    /* Optional: refuse device allocations that would take the context's total
     * above this many bytes (0: no budget beyond the device's own). */
    VkDeviceSize device_memory_budget;

    btf_vk_message_fn message; /* optional */
    void *message_user;
} btf_vk_init_info;

typedef struct btf_vk_context btf_vk_context;

/* Loads the functions, checks the device (formats, limits), creates the
 * descriptor layouts, pipeline layout, samplers, the uniform ring and its
 * descriptor set. Pipelines are created per variant on demand (see
 * btf_vk_prepare). *out is NULL on failure. */
btf_vk_result btf_vk_context_create(const btf_vk_init_info *info, btf_vk_context **out);
/* Destroys everything the context created. Materials must be destroyed first
 * (a live material makes this report an error and leak nothing it owns). */
void btf_vk_context_destroy(btf_vk_context *ctx);
/* VkPhysicalDeviceProperties::deviceName of the context's device. */
const char *btf_vk_context_device_name(const btf_vk_context *ctx);
/* Device bytes the context itself holds (the uniform ring). */
VkDeviceSize btf_vk_context_device_bytes(const btf_vk_context *ctx);

/* ---- materials ---- */

typedef enum btf_vk_param_format {
    BTF_VK_PARAM_FLOAT32 = 0, /* VK_FORMAT_R32G32B32A32_SFLOAT: exact */
    BTF_VK_PARAM_FLOAT16,     /* VK_FORMAT_R16G16B16A16_SFLOAT: half the bytes */
    BTF_VK_PARAM_UNORM8,      /* VK_FORMAT_R8G8B8A8_UNORM + per-parameter scale and offset */
} btf_vk_param_format;

const char *
btf_vk_param_format_name(btf_vk_param_format format); /* "float32", "float16", "unorm8" */

/* How the parameter maps lie on the GPU (for engines building their own
 * pipelines from the installed .spv; the shaders read exactly this):
 *
 *   groups = ceil(3 * 5 * lobes / 4) 2D array images ("parameter groups"),
 *   each width x height, one layer per uploaded view, full mip chain.
 *   Texel (x, y) of layer L of group g holds, for view views[L] of the
 *   material, the per-texel parameters f = 4g .. 4g+3 of the flattened
 *   material layout f = c * n_params + k (channel c, parameter k: rho, dx,
 *   dy, dz, n per lobe); slots past 3 * n_params are 0.
 *   The decoded value is stored * scale[f] + offset[f] (scale 1, offset 0
 *   for the float formats; the 8-bit format maps each parameter's range over
 *   the whole material onto 0..255).
 *
 * The lookup tables of btf_interp.h (for all of the material's views, even
 * when a subset is uploaded) are four N x N images, and the triangle walks
 * (BTF_VK_VARIANT_EXACT) one storage buffer; the remap coefficients and
 * ranges another (docs/integration.md has their layouts).
 *
 * Minification: every level of the chain is the 2x2 box average of the
 * level above, of the parameters themselves (lobe directions are
 * renormalised by the shader). That is not the average of the reflectance
 * (the model is non-linear in n and d): docs/integration.md gives the cost. */

typedef enum btf_vk_filter {
    /* bilinear within a level, linear between mip levels, of the model's output: the
     * lobes of each footprint texel are evaluated, then their values blended */
    BTF_VK_FILTER_TRILINEAR = 0,
    BTF_VK_FILTER_NEAREST, /* nearest texel and level: the CPU reference's addressing */
} btf_vk_filter;

typedef struct btf_vk_material_info {
    const btf_material *material; /* in memory; every uploaded view's params loaded */
    btf_vk_param_format format;
    btf_vk_filter filter; /* of the parameter maps (tables are always read unfiltered) */

    /* Optional subset of the material's views to upload (indices into the
     * material), NULL: all views. The lookup tables stay those of all views
     * (corners on views not uploaded lose their weight), so where the subset
     * covers the directions (btf_vk_views_for_cone) the picture is exactly the
     * full upload's, for the bytes of the subset only. */
    const int *views;
    int n_views;

    /* Optional expectations: a material whose sampling kind, view count or
     * light count disagrees is refused with BTF_VK_ERROR_MISMATCH. The
     * material's own directions are always checked against its declared
     * sampling kind. 0 / BTF_SAMPLING_CUSTOM: no expectation. */
    btf_sampling_kind expect_sampling;
    int expect_views;
    int expect_lights;

    int table_size; /* N of the N x N lookup tables; 0: BTF_INTERP_DEFAULT_TABLE */
    int mip_levels; /* 0: full chain; 1: none */
} btf_vk_material_info;

typedef struct btf_vk_material btf_vk_material;

/* Which of a material's views any fragment can use when every view direction,
 * in the surface frame of every fragment, lies within half_angle_deg of
 * `axis` (a conservative bound the engine derives from its cameras and
 * meshes: a flat wall seen from a region of the room, a terrain seen from
 * above; a sphere needs the whole hemisphere, axis (0,0,1) and 90).
 * Exact for the lookup table the upload will use (pass the same table_size):
 * every table texel that the cone touches contributes its corners. Writes the
 * view indices in ascending order into out_views (capacity n_views) and their
 * count into *out_count; pass them as btf_vk_material_info.views. */
btf_vk_result btf_vk_views_for_cone(btf_vk_context *ctx, const btf_material *material,
                                    const float axis[3], float half_angle_deg, int table_size,
                                    int *out_views, int *out_count);

/* Validates the material (Lafortune models; btf_material_validate: lobes
 * 1..BTF_MAX_LOBES, remap degree 0..BTF_REMAP_MAX_DEGREE; finite values, sampling),
 * builds the lookup tables, sub-allocates one device-local block for all its
 * images and buffers (more only where the device needs different memory
 * types) and one staging block, uploads on the engine's queue and waits on a
 * fence. On failure nothing is left allocated and *out is NULL. The upload's
 * command pool, which lives only during this call, uses the driver's own
 * allocator rather than the engine's: Mesa's command recording crashes after
 * a failed host allocation instead of reporting it at vkEndCommandBuffer. */
btf_vk_result btf_vk_material_create(btf_vk_context *ctx, const btf_vk_material_info *info,
                                     btf_vk_material **out);
void btf_vk_material_destroy(btf_vk_context *ctx, btf_vk_material *material);

/* ---- recorded uploads (the engine submits and synchronises) ---- */

/* Where a recorded upload goes. Zero-initialise, then fill. */
typedef struct btf_vk_upload_info {
    /* Required: a primary command buffer in the recording state, outside any
     * render pass, to be submitted to a queue of init_info.queue_family (the
     * images are VK_SHARING_MODE_EXCLUSIVE; no queue family ownership
     * transfer is recorded). */
    VkCommandBuffer command_buffer;
} btf_vk_upload_info;

/* The staging memory of a recorded upload, held until the engine says the
 * GPU has consumed it. */
typedef struct btf_vk_upload btf_vk_upload;

/* As btf_vk_material_create, except for the upload: validates, builds the
 * tables, allocates and binds the device block, fills one staging buffer and
 * writes the descriptor set, then records into upload->command_buffer the
 * layout transitions, the buffer-to-image and buffer copies (every mip level
 * is computed on the host: no blits) and a final barrier making them visible
 * to fragment shaders (TRANSFER -> FRAGMENT_SHADER, SHADER_READ_ONLY_OPTIMAL).
 * It submits nothing and waits for nothing.
 *
 * The engine then submits the command buffer. Draws of the material may be
 * recorded at once and submitted after it on the same queue (the barrier
 * orders them); from another queue the engine adds its own semaphore. Once
 * the submission has completed (its fence signalled, or a wait idle) the
 * engine calls btf_vk_upload_release to free the staging memory. If the
 * command buffer is never submitted, release the upload and destroy the
 * material.
 *
 * Nothing is recorded unless the call succeeds: on failure the command
 * buffer is untouched, nothing is left allocated, *out and *out_upload are
 * NULL. The staging bytes count towards device_memory_budget until released.
 * Unlike btf_vk_material_create no command pool is created: every host
 * allocation of the library goes through the engine's allocator (command
 * recording allocates from the engine's own pool). */
btf_vk_result btf_vk_material_record(btf_vk_context *ctx, const btf_vk_material_info *info,
                                     const btf_vk_upload_info *upload, btf_vk_material **out,
                                     btf_vk_upload **out_upload);
/* Frees a recorded upload's staging buffer and memory: call after the
 * submission of its command buffer has completed (or when it will never be
 * submitted). NULL is ignored. Every upload must be released before
 * btf_vk_context_destroy. */
void btf_vk_upload_release(btf_vk_context *ctx, btf_vk_upload *upload);
/* Bytes of host-visible staging memory the upload holds. */
VkDeviceSize btf_vk_upload_staging_bytes(const btf_vk_upload *upload);

/* Bytes of device memory the material holds (all its blocks). */
VkDeviceSize btf_vk_material_device_bytes(const btf_vk_material *material);

/* Bytes a material would take on the device with this info, without uploading
 * (computed from the same image and buffer requirements). */
btf_vk_result btf_vk_material_query_device_bytes(btf_vk_context *ctx,
                                                 const btf_vk_material_info *info,
                                                 VkDeviceSize *out_bytes);

/* ---- drawing ---- */

#define BTF_VK_MAX_LIGHTS         BTF_GPU_MAX_LIGHTS /* 8 */
#define BTF_VK_DRAW_UNIFORM_BYTES 512

typedef enum btf_vk_light_type {
    BTF_VK_LIGHT_DIRECTIONAL = 0, /* position = direction towards the light (world) */
    BTF_VK_LIGHT_POINT,           /* position = world position; intensity falls off as 1/d^2 */
} btf_vk_light_type;

typedef struct btf_vk_light {
    btf_vk_light_type type;
    float position[3];
    float intensity[3]; /* linear RGB */
} btf_vk_light;

/* Specialisation variants: each flag compiles a part of the model out. */
typedef enum btf_vk_variant_flags {
    BTF_VK_VARIANT_FULL = 0,
    BTF_VK_VARIANT_NO_REMAP = 1u << 0,      /* Lafortune only (also what degree-0 materials get) */
    BTF_VK_VARIANT_NEAREST_LIGHT = 1u << 1, /* one light image per view: the nearest */
    BTF_VK_VARIANT_NEAREST_VIEW = 1u << 2,  /* the nearest measured view only */
    /* Exact barycentrics by the triangle walk of btf_interp.h instead of the
     * nearest lookup-table texel (whose weights are off by 0.055 L1 on average
     * at N = 128 on UBO2003): a few more buffer reads per lookup. */
    BTF_VK_VARIANT_EXACT = 1u << 3,
    BTF_VK_VARIANT_ALL = 15u,
} btf_vk_variant_flags;

/* The vertex layout the pipelines read from binding 0 (48 bytes, interleaved). */
typedef struct btf_vk_vertex {
    float position[3]; /* location 0 */
    float normal[3];   /* location 1 */
    /* location 2: along +u of the texture; w = +1 when w * (normal x tangent)
     * points towards decreasing v (the image's up: row 0 is the top row), -1
     * where the UV layout is mirrored (MikkTSpace's sign convention). */
    float tangent[4];
    float uv[2]; /* location 3 */
} btf_vk_vertex;

/* All matrices are column-major (as GLSL reads them), right-handed, and map
 * to Vulkan clip space (y down, z in [0, 1]). */
typedef struct btf_vk_draw_info {
    VkBuffer vertex_buffer; /* btf_vk_vertex records */
    VkDeviceSize vertex_offset;
    VkBuffer index_buffer; /* optional: VK_NULL_HANDLE draws non-indexed */
    VkDeviceSize index_offset;
    VkIndexType index_type;
    uint32_t count;       /* indices (or vertices) */
    uint32_t first_index; /* or first vertex */
    int32_t vertex_base;  /* added to each index */

    float clip_from_object[16];
    float world_from_object[16]; /* must be invertible */
    float camera_position[3];    /* world */
    float uv_scale[2];           /* material tiling; 0,0 means 1,1 */
    float uv_offset[2];

    const btf_vk_light *lights;
    uint32_t light_count; /* 0..BTF_VK_MAX_LIGHTS */
    uint32_t variant;     /* btf_vk_variant_flags */
} btf_vk_draw_info;

/* Creates the pipeline of a variant for a material's shape (lobes, remap
 * degree) ahead of the first draw that needs it. Draws create missing
 * pipelines themselves, which then costs a shader compile inside recording. */
btf_vk_result btf_vk_prepare(btf_vk_context *ctx, const btf_vk_material *material,
                             uint32_t variant);

/* Starts the next frame's slot of the uniform ring. Call once per frame,
 * before its draws, and only when the GPU has finished the frame that used
 * the slot frames_in_flight frames ago (the usual per-frame fence wait). */
void btf_vk_frame_begin(btf_vk_context *ctx);

/* Records one draw into `cmd`, which must be inside the engine's render pass
 * (subpass `subpass`) or dynamic rendering instance matching the init info.
 *
 * State it binds (and leaves bound): the graphics pipeline, descriptor sets 0
 * (material) and 1 (draw uniforms, dynamic offset) of its own layout, vertex
 * buffer binding 0 and, when given, the index buffer. It sets no dynamic state
 * and pushes no constants. Its pipelines declare exactly two dynamic states,
 * VK_DYNAMIC_STATE_VIEWPORT and VK_DYNAMIC_STATE_SCISSOR (one each): the
 * engine sets them before the draw. Fixed state: triangle list, no culling
 * (so any winding works), depth test LESS_OR_EQUAL with write when the pass
 * has depth, no blending, colour writes RGBA (alpha 1).
 * The output is linear radiance; tone mapping is the engine's.
 * After the call the engine rebinds its own pipeline and sets before it
 * draws, as after any pipeline switch. */
btf_vk_result btf_vk_cmd_draw(btf_vk_context *ctx, VkCommandBuffer cmd,
                              const btf_vk_material *material, const btf_vk_draw_info *info);

/* ---- embedded SPIR-V (for engines building their own pipelines) ---- */

typedef enum btf_vk_shader {
    BTF_VK_SHADER_VERTEX = 0,
    BTF_VK_SHADER_FRAGMENT, /* BTF_GPU_SPEC_NEAREST: true for the nearest filter */
    /* Compressed materials (btf_gpu_layout.h): the fragment stage decoding
     * codebooks and index maps, with the index maps at binding
     * BTF_GPU_BINDING_INDEX_MAPS and specialisation constant
     * BTF_GPU_SPEC_NEAREST for the material's nearest filter. */
    BTF_VK_SHADER_FRAGMENT_COMPRESSED,
} btf_vk_shader;

/* The embedded code and its size in bytes (also installed as .spv). */
const uint32_t *btf_vk_shader_code(btf_vk_shader shader, size_t *size_bytes);

#ifdef __cplusplus
}
#endif

#endif /* BTF_VK_H */
