/* libbtf_vk context: function loading, device checks, layouts, samplers,
 * the per-draw uniform ring and the per-variant pipelines. */
#include "vk_internal.h"

#include "btf_shaders/btf_material_compressed_frag.h"
#include "btf_shaders/btf_material_frag.h"
#include "btf_shaders/btf_vertex_vert.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const char *btf_vk_strerror(btf_vk_result result) {
    switch (result) {
    case BTF_VK_SUCCESS:
        return "success";
    case BTF_VK_ERROR_INVALID_ARGUMENT:
        return "invalid argument";
    case BTF_VK_ERROR_OUT_OF_HOST_MEMORY:
        return "host memory exhausted";
    case BTF_VK_ERROR_OUT_OF_DEVICE_MEMORY:
        return "device memory exhausted";
    case BTF_VK_ERROR_UNSUPPORTED:
        return "not supported by the device";
    case BTF_VK_ERROR_MISMATCH:
        return "material does not match the request";
    case BTF_VK_ERROR_LIMIT:
        return "per-frame draw limit reached";
    case BTF_VK_ERROR_DEVICE_LOST:
        return "device lost";
    case BTF_VK_ERROR_VULKAN:
        return "Vulkan error";
    case BTF_VK_RESULT_COUNT:
        break;
    }
    return "unknown result";
}

const char *btf_vk_param_format_name(btf_vk_param_format format) {
    switch (format) {
    case BTF_VK_PARAM_FLOAT32:
        return "float32";
    case BTF_VK_PARAM_FLOAT16:
        return "float16";
    case BTF_VK_PARAM_UNORM8:
        return "unorm8";
    }
    return "unknown";
}

const char *btf_vk__vkresult_name(VkResult vr) {
    switch (vr) {
#define BTF_VK_CASE(x)                                                                             \
    case x:                                                                                        \
        return #x;
        BTF_VK_CASE(VK_SUCCESS)
        BTF_VK_CASE(VK_NOT_READY)
        BTF_VK_CASE(VK_TIMEOUT)
        BTF_VK_CASE(VK_INCOMPLETE)
        BTF_VK_CASE(VK_ERROR_OUT_OF_HOST_MEMORY)
        BTF_VK_CASE(VK_ERROR_OUT_OF_DEVICE_MEMORY)
        BTF_VK_CASE(VK_ERROR_INITIALIZATION_FAILED)
        BTF_VK_CASE(VK_ERROR_DEVICE_LOST)
        BTF_VK_CASE(VK_ERROR_MEMORY_MAP_FAILED)
        BTF_VK_CASE(VK_ERROR_FEATURE_NOT_PRESENT)
        BTF_VK_CASE(VK_ERROR_FORMAT_NOT_SUPPORTED)
        BTF_VK_CASE(VK_ERROR_TOO_MANY_OBJECTS)
        BTF_VK_CASE(VK_ERROR_FRAGMENTED_POOL)
        BTF_VK_CASE(VK_ERROR_OUT_OF_POOL_MEMORY)
        BTF_VK_CASE(VK_ERROR_INVALID_SHADER_NV)
#undef BTF_VK_CASE
    default:
        break;
    }
    return "VkResult (other)";
}

static void emit(const btf_vk_context *ctx, btf_vk_severity severity, const char *fmt, va_list ap) {
    if (!ctx || !ctx->info.message)
        return;
    char text[1024];
    vsnprintf(text, sizeof text, fmt, ap);
    ctx->info.message(ctx->info.message_user, severity, text);
}

btf_vk_result btf_vk__fail(const btf_vk_context *ctx, btf_vk_result result, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    emit(ctx, BTF_VK_SEVERITY_ERROR, fmt, ap);
    va_end(ap);
    return result;
}

void btf_vk__message(const btf_vk_context *ctx, btf_vk_severity severity, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    emit(ctx, severity, fmt, ap);
    va_end(ap);
}

btf_vk_result btf_vk__check(const btf_vk_context *ctx, VkResult vr, const char *what) {
    btf_vk_result r;
    switch (vr) {
    case VK_SUCCESS:
        return BTF_VK_SUCCESS;
    case VK_ERROR_OUT_OF_HOST_MEMORY:
        r = BTF_VK_ERROR_OUT_OF_HOST_MEMORY;
        break;
    case VK_ERROR_OUT_OF_DEVICE_MEMORY:
        r = BTF_VK_ERROR_OUT_OF_DEVICE_MEMORY;
        break;
    case VK_ERROR_DEVICE_LOST:
        r = BTF_VK_ERROR_DEVICE_LOST;
        break;
    case VK_ERROR_FORMAT_NOT_SUPPORTED:
    case VK_ERROR_FEATURE_NOT_PRESENT:
        r = BTF_VK_ERROR_UNSUPPORTED;
        break;
    default:
        r = BTF_VK_ERROR_VULKAN;
        break;
    }
    return btf_vk__fail(ctx, r, "%s failed: %s (%d)", what, btf_vk__vkresult_name(vr), (int)vr);
}

/* ---- host memory ---- */

/* Alignment for everything we allocate: any scalar or SIMD type. */
#define HOST_ALIGN 16

static void *host_alloc(const VkAllocationCallbacks *cb, size_t size) {
    if (size == 0)
        size = 1;
    if (cb)
        return cb->pfnAllocation(cb->pUserData, size, HOST_ALIGN,
                                 VK_SYSTEM_ALLOCATION_SCOPE_OBJECT);
    return malloc(size);
}

static void host_free(const VkAllocationCallbacks *cb, void *ptr) {
    if (!ptr)
        return;
    if (cb)
        cb->pfnFree(cb->pUserData, ptr);
    else
        free(ptr);
}

const VkAllocationCallbacks *btf_vk__callbacks(const btf_vk_context *ctx) {
    return ctx->has_host_allocator ? &ctx->host_allocator : NULL;
}

void *btf_vk__alloc(const btf_vk_context *ctx, size_t size) {
    return host_alloc(btf_vk__callbacks(ctx), size);
}

void *btf_vk__calloc(const btf_vk_context *ctx, size_t count, size_t size) {
    if (size != 0 && count > SIZE_MAX / size)
        return NULL;
    void *p = btf_vk__alloc(ctx, count * size);
    if (p)
        memset(p, 0, count * size);
    return p;
}

void btf_vk__free(const btf_vk_context *ctx, void *ptr) {
    host_free(btf_vk__callbacks(ctx), ptr);
}

static void *fit_alloc(void *user, size_t size) {
    return btf_vk__alloc(user, size);
}

static void fit_free(void *user, void *ptr) {
    btf_vk__free(user, ptr);
}

/* ---- device memory ---- */

uint32_t btf_vk__memory_type(const btf_vk_context *ctx, uint32_t type_bits,
                             VkMemoryPropertyFlags flags) {
    for (uint32_t i = 0; i < ctx->memory.memoryTypeCount; i++) {
        if ((type_bits & (1u << i)) && (ctx->memory.memoryTypes[i].propertyFlags & flags) == flags)
            return i;
    }
    return UINT32_MAX;
}

btf_vk_result btf_vk__allocate(btf_vk_context *ctx, VkDeviceSize size, uint32_t type,
                               const char *what, VkDeviceMemory *out) {
    *out = VK_NULL_HANDLE;
    VkDeviceSize budget = ctx->info.device_memory_budget;
    if (budget != 0 && (size > budget || ctx->device_bytes > budget - size))
        return btf_vk__fail(ctx, BTF_VK_ERROR_OUT_OF_DEVICE_MEMORY,
                            "%s: %llu bytes would exceed the context's device budget "
                            "(%llu of %llu bytes in use)",
                            what, (unsigned long long)size, (unsigned long long)ctx->device_bytes,
                            (unsigned long long)budget);
    VkMemoryAllocateInfo ai = {
        .sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
        .allocationSize = size,
        .memoryTypeIndex = type,
    };
    VkResult vr = ctx->vk.vkAllocateMemory(ctx->info.device, &ai, btf_vk__callbacks(ctx), out);
    if (vr != VK_SUCCESS) {
        *out = VK_NULL_HANDLE;
        return btf_vk__check(ctx, vr, what);
    }
    ctx->device_bytes += size;
    return BTF_VK_SUCCESS;
}

void btf_vk__release(btf_vk_context *ctx, VkDeviceMemory memory, VkDeviceSize size) {
    if (memory == VK_NULL_HANDLE)
        return;
    ctx->vk.vkFreeMemory(ctx->info.device, memory, btf_vk__callbacks(ctx));
    ctx->device_bytes -= size;
}

/* ---- creation ---- */

static btf_vk_result load_functions(btf_vk_context *ctx) {
    const btf_vk_init_info *in = &ctx->info;
#define BTF_VK_LOAD_INSTANCE(name)                                                                 \
    ctx->vk.name = (PFN_##name)in->get_instance_proc_addr(in->instance, #name);                    \
    if (!ctx->vk.name)                                                                             \
        return btf_vk__fail(ctx, BTF_VK_ERROR_UNSUPPORTED, "vkGetInstanceProcAddr: no %s", #name);
    BTF_VK_INSTANCE_FUNCTIONS(BTF_VK_LOAD_INSTANCE)
#undef BTF_VK_LOAD_INSTANCE
    PFN_vkGetDeviceProcAddr gdpa =
        in->get_device_proc_addr ? in->get_device_proc_addr : ctx->vk.vkGetDeviceProcAddr;
#define BTF_VK_LOAD_DEVICE(name)                                                                   \
    ctx->vk.name = (PFN_##name)gdpa(in->device, #name);                                            \
    if (!ctx->vk.name)                                                                             \
        return btf_vk__fail(ctx, BTF_VK_ERROR_UNSUPPORTED, "vkGetDeviceProcAddr: no %s", #name);
    BTF_VK_DEVICE_FUNCTIONS(BTF_VK_LOAD_DEVICE)
#undef BTF_VK_LOAD_DEVICE
    return BTF_VK_SUCCESS;
}

static btf_vk_result check_device(btf_vk_context *ctx) {
    const btf_vk_init_info *in = &ctx->info;
    ctx->vk.vkGetPhysicalDeviceProperties(in->physical_device, &ctx->properties);
    ctx->vk.vkGetPhysicalDeviceMemoryProperties(in->physical_device, &ctx->memory);
    if (VK_API_VERSION_MAJOR(ctx->properties.apiVersion) == 1 &&
        VK_API_VERSION_MINOR(ctx->properties.apiVersion) < 2)
        return btf_vk__fail(
            ctx, BTF_VK_ERROR_UNSUPPORTED, "%s: Vulkan 1.2 is required, the device offers %u.%u",
            ctx->properties.deviceName, VK_API_VERSION_MAJOR(ctx->properties.apiVersion),
            VK_API_VERSION_MINOR(ctx->properties.apiVersion));

    uint32_t families = 0;
    ctx->vk.vkGetPhysicalDeviceQueueFamilyProperties(in->physical_device, &families, NULL);
    VkQueueFamilyProperties props[32];
    if (families > 32)
        families = 32;
    ctx->vk.vkGetPhysicalDeviceQueueFamilyProperties(in->physical_device, &families, props);
    if (in->queue_family >= families ||
        !(props[in->queue_family].queueFlags & VK_QUEUE_GRAPHICS_BIT))
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "init info: queue family %u is not a graphics family of %s",
                            in->queue_family, ctx->properties.deviceName);

    /* Formats the uploads use; all but float32 filtering are required by the spec,
     * but a broken driver is better reported than sampled. */
    static const struct {
        VkFormat format;
        VkFormatFeatureFlags need;
        const char *name;
    } formats[] = {
        {VK_FORMAT_R16G16B16A16_SFLOAT,
         VK_FORMAT_FEATURE_SAMPLED_IMAGE_BIT | VK_FORMAT_FEATURE_SAMPLED_IMAGE_FILTER_LINEAR_BIT |
             VK_FORMAT_FEATURE_TRANSFER_DST_BIT,
         "R16G16B16A16_SFLOAT"},
        {VK_FORMAT_R8G8B8A8_UNORM,
         VK_FORMAT_FEATURE_SAMPLED_IMAGE_BIT | VK_FORMAT_FEATURE_SAMPLED_IMAGE_FILTER_LINEAR_BIT |
             VK_FORMAT_FEATURE_TRANSFER_DST_BIT,
         "R8G8B8A8_UNORM"},
        {VK_FORMAT_R16G16B16A16_UINT,
         VK_FORMAT_FEATURE_SAMPLED_IMAGE_BIT | VK_FORMAT_FEATURE_TRANSFER_DST_BIT,
         "R16G16B16A16_UINT"},
        {VK_FORMAT_R32G32B32A32_SFLOAT,
         VK_FORMAT_FEATURE_SAMPLED_IMAGE_BIT | VK_FORMAT_FEATURE_TRANSFER_DST_BIT,
         "R32G32B32A32_SFLOAT"},
    };
    for (size_t i = 0; i < sizeof formats / sizeof formats[0]; i++) {
        VkFormatProperties fp;
        ctx->vk.vkGetPhysicalDeviceFormatProperties(in->physical_device, formats[i].format, &fp);
        if ((fp.optimalTilingFeatures & formats[i].need) != formats[i].need)
            return btf_vk__fail(ctx, BTF_VK_ERROR_UNSUPPORTED,
                                "%s: format %s lacks sampling or transfer support",
                                ctx->properties.deviceName, formats[i].name);
    }
    VkFormatProperties fp;
    ctx->vk.vkGetPhysicalDeviceFormatProperties(in->physical_device, VK_FORMAT_R32G32B32A32_SFLOAT,
                                                &fp);
    ctx->float32_linear =
        (fp.optimalTilingFeatures & VK_FORMAT_FEATURE_SAMPLED_IMAGE_FILTER_LINEAR_BIT) != 0;

    /* The pipeline's sample count and dynamic-rendering formats go straight
     * into vkCreateGraphicsPipelines: refuse what the device cannot render
     * here, with a message, rather than let the driver fail (lavapipe
     * crashes on 64 samples). */
    uint32_t samples = (uint32_t)in->samples;
    VkSampleCountFlags counts = ctx->properties.limits.framebufferColorSampleCounts;
    if (in->render_pass == VK_NULL_HANDLE && in->depth_format != VK_FORMAT_UNDEFINED)
        counts &= ctx->properties.limits.framebufferDepthSampleCounts;
    if ((samples & (samples - 1)) != 0 || !(counts & samples))
        return btf_vk__fail(ctx, BTF_VK_ERROR_UNSUPPORTED,
                            "init info: samples 0x%x is not one sample count %s can render "
                            "(supported: 0x%x)",
                            samples, ctx->properties.deviceName, (unsigned)counts);
    if (in->render_pass == VK_NULL_HANDLE) {
        ctx->vk.vkGetPhysicalDeviceFormatProperties(in->physical_device, in->color_format, &fp);
        if (!(fp.optimalTilingFeatures & VK_FORMAT_FEATURE_COLOR_ATTACHMENT_BIT))
            return btf_vk__fail(ctx, BTF_VK_ERROR_UNSUPPORTED,
                                "init info: color_format %d cannot be a colour attachment on %s",
                                (int)in->color_format, ctx->properties.deviceName);
        if (in->depth_format != VK_FORMAT_UNDEFINED) {
            ctx->vk.vkGetPhysicalDeviceFormatProperties(in->physical_device, in->depth_format, &fp);
            if (!(fp.optimalTilingFeatures & VK_FORMAT_FEATURE_DEPTH_STENCIL_ATTACHMENT_BIT))
                return btf_vk__fail(ctx, BTF_VK_ERROR_UNSUPPORTED,
                                    "init info: depth_format %d cannot be a depth attachment on %s",
                                    (int)in->depth_format, ctx->properties.deviceName);
        }
    }
    return BTF_VK_SUCCESS;
}

static btf_vk_result create_layouts(btf_vk_context *ctx) {
    VkDevice dev = ctx->info.device;
    const VkAllocationCallbacks *cb = btf_vk__callbacks(ctx);
    VkResult vr;

    VkSamplerCreateInfo si = {
        .sType = VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO,
        .magFilter = VK_FILTER_LINEAR,
        .minFilter = VK_FILTER_LINEAR,
        .mipmapMode = VK_SAMPLER_MIPMAP_MODE_LINEAR,
        .addressModeU = VK_SAMPLER_ADDRESS_MODE_REPEAT,
        .addressModeV = VK_SAMPLER_ADDRESS_MODE_REPEAT,
        .addressModeW = VK_SAMPLER_ADDRESS_MODE_REPEAT,
        .maxLod = VK_LOD_CLAMP_NONE,
    };
    vr = ctx->vk.vkCreateSampler(dev, &si, cb, &ctx->param_sampler);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkCreateSampler (parameters)");
    si.magFilter = si.minFilter = VK_FILTER_NEAREST;
    si.mipmapMode = VK_SAMPLER_MIPMAP_MODE_NEAREST;
    vr = ctx->vk.vkCreateSampler(dev, &si, cb, &ctx->nearest_sampler);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkCreateSampler (nearest parameters)");
    /* The tables are read with texelFetch; the sampler only has to be valid. */
    si.addressModeU = si.addressModeV = si.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
    si.maxLod = 0.0f;
    vr = ctx->vk.vkCreateSampler(dev, &si, cb, &ctx->table_sampler);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkCreateSampler (tables)");

    VkDescriptorSetLayoutBinding mb[BTF_GPU_MATERIAL_BINDINGS];
    memset(mb, 0, sizeof mb);
    for (uint32_t i = 0; i < BTF_GPU_MATERIAL_BINDINGS; i++) {
        mb[i].binding = i;
        mb[i].descriptorType = VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER;
        mb[i].descriptorCount = 1;
        mb[i].stageFlags = VK_SHADER_STAGE_FRAGMENT_BIT;
    }
    mb[BTF_GPU_BINDING_PARAMS].descriptorCount = BTF_GPU_MAX_GROUPS;
    mb[BTF_GPU_BINDING_REMAP].descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
    mb[BTF_GPU_BINDING_WALK].descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
    /* Uncompressed materials: every binding but the index maps (the last). */
    VkDescriptorSetLayoutCreateInfo li = {
        .sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO,
        .bindingCount = BTF_GPU_BINDING_INDEX_MAPS,
        .pBindings = mb,
    };
    vr = ctx->vk.vkCreateDescriptorSetLayout(dev, &li, cb, &ctx->material_layout);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkCreateDescriptorSetLayout (material)");
    /* Compressed materials: all of them, the index maps last. */
    li.bindingCount = BTF_GPU_MATERIAL_BINDINGS;
    vr = ctx->vk.vkCreateDescriptorSetLayout(dev, &li, cb, &ctx->compressed_material_layout);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkCreateDescriptorSetLayout (compressed material)");

    VkDescriptorSetLayoutBinding db = {
        .binding = BTF_GPU_BINDING_DRAW,
        .descriptorType = VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER_DYNAMIC,
        .descriptorCount = 1,
        .stageFlags = VK_SHADER_STAGE_VERTEX_BIT | VK_SHADER_STAGE_FRAGMENT_BIT,
    };
    li.bindingCount = 1;
    li.pBindings = &db;
    vr = ctx->vk.vkCreateDescriptorSetLayout(dev, &li, cb, &ctx->draw_layout);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkCreateDescriptorSetLayout (draw)");

    VkDescriptorSetLayout sets[2];
    sets[BTF_GPU_SET_MATERIAL] = ctx->material_layout;
    sets[BTF_GPU_SET_DRAW] = ctx->draw_layout;
    VkPipelineLayoutCreateInfo pli = {
        .sType = VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO,
        .setLayoutCount = 2,
        .pSetLayouts = sets,
    };
    vr = ctx->vk.vkCreatePipelineLayout(dev, &pli, cb, &ctx->pipeline_layout);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkCreatePipelineLayout");
    sets[BTF_GPU_SET_MATERIAL] = ctx->compressed_material_layout;
    vr = ctx->vk.vkCreatePipelineLayout(dev, &pli, cb, &ctx->compressed_pipeline_layout);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkCreatePipelineLayout (compressed)");

    VkShaderModuleCreateInfo smi = {
        .sType = VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO,
        .codeSize = sizeof btf_vertex_vert_spv,
        .pCode = btf_vertex_vert_spv,
    };
    vr = ctx->vk.vkCreateShaderModule(dev, &smi, cb, &ctx->vertex_module);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkCreateShaderModule (vertex)");
    smi.codeSize = sizeof btf_material_frag_spv;
    smi.pCode = btf_material_frag_spv;
    vr = ctx->vk.vkCreateShaderModule(dev, &smi, cb, &ctx->fragment_module);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkCreateShaderModule (fragment)");
    smi.codeSize = sizeof btf_material_compressed_frag_spv;
    smi.pCode = btf_material_compressed_frag_spv;
    vr = ctx->vk.vkCreateShaderModule(dev, &smi, cb, &ctx->compressed_fragment_module);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkCreateShaderModule (compressed fragment)");
    return BTF_VK_SUCCESS;
}

static btf_vk_result create_ring(btf_vk_context *ctx) {
    VkDevice dev = ctx->info.device;
    const VkAllocationCallbacks *cb = btf_vk__callbacks(ctx);
    VkDeviceSize align = ctx->properties.limits.minUniformBufferOffsetAlignment;
    if (align == 0)
        align = 1;
    _Static_assert(sizeof(btf_vk__draw_ubo) <= BTF_VK_DRAW_UNIFORM_BYTES,
                   "the draw uniforms outgrew their documented slot");
    VkDeviceSize slot = BTF_VK_DRAW_UNIFORM_BYTES;
    slot = (slot + align - 1) / align * align;
    ctx->ring_slot_bytes = slot;
    VkDeviceSize slots = (VkDeviceSize)ctx->info.frames_in_flight * ctx->info.max_draws_per_frame;
    VkBufferCreateInfo bi = {
        .sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO,
        .size = slot * slots,
        .usage = VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT,
        .sharingMode = VK_SHARING_MODE_EXCLUSIVE,
    };
    VkResult vr = ctx->vk.vkCreateBuffer(dev, &bi, cb, &ctx->ring_buffer);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkCreateBuffer (draw uniforms)");
    VkMemoryRequirements req;
    ctx->vk.vkGetBufferMemoryRequirements(dev, ctx->ring_buffer, &req);
    /* Host-visible and coherent: written per draw, never flushed. Device-local
     * where the device offers such a type (resizable BAR, integrated GPUs). */
    const VkMemoryPropertyFlags host =
        VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
    uint32_t type =
        btf_vk__memory_type(ctx, req.memoryTypeBits, host | VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT);
    if (type == UINT32_MAX)
        type = btf_vk__memory_type(ctx, req.memoryTypeBits, host);
    if (type == UINT32_MAX)
        return btf_vk__fail(ctx, BTF_VK_ERROR_UNSUPPORTED,
                            "%s: no host-visible coherent memory for uniform buffers",
                            ctx->properties.deviceName);
    btf_vk_result r = btf_vk__allocate(ctx, req.size, type, "vkAllocateMemory (draw uniforms)",
                                       &ctx->ring_memory);
    if (r != BTF_VK_SUCCESS)
        return r;
    ctx->ring_bytes = req.size;
    vr = ctx->vk.vkBindBufferMemory(dev, ctx->ring_buffer, ctx->ring_memory, 0);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkBindBufferMemory (draw uniforms)");
    void *mapped = NULL;
    vr = ctx->vk.vkMapMemory(dev, ctx->ring_memory, 0, VK_WHOLE_SIZE, 0, &mapped);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkMapMemory (draw uniforms)");
    ctx->ring_mapped = mapped;

    VkDescriptorPoolSize ps = {VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER_DYNAMIC, 1};
    VkDescriptorPoolCreateInfo pi = {
        .sType = VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO,
        .maxSets = 1,
        .poolSizeCount = 1,
        .pPoolSizes = &ps,
    };
    vr = ctx->vk.vkCreateDescriptorPool(dev, &pi, cb, &ctx->draw_pool);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkCreateDescriptorPool (draw)");
    VkDescriptorSetAllocateInfo ai = {
        .sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO,
        .descriptorPool = ctx->draw_pool,
        .descriptorSetCount = 1,
        .pSetLayouts = &ctx->draw_layout,
    };
    vr = ctx->vk.vkAllocateDescriptorSets(dev, &ai, &ctx->draw_set);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkAllocateDescriptorSets (draw)");
    VkDescriptorBufferInfo dbi = {ctx->ring_buffer, 0, sizeof(btf_vk__draw_ubo)};
    VkWriteDescriptorSet w = {
        .sType = VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET,
        .dstSet = ctx->draw_set,
        .dstBinding = 0,
        .descriptorCount = 1,
        .descriptorType = VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER_DYNAMIC,
        .pBufferInfo = &dbi,
    };
    ctx->vk.vkUpdateDescriptorSets(dev, 1, &w, 0, NULL);
    return BTF_VK_SUCCESS;
}

btf_vk_result btf_vk_context_create(const btf_vk_init_info *info, btf_vk_context **out) {
    if (!out)
        return BTF_VK_ERROR_INVALID_ARGUMENT;
    *out = NULL;
    if (!info)
        return BTF_VK_ERROR_INVALID_ARGUMENT;
    /* Failures before the context exists still reach the engine's callback. */
    btf_vk_context probe;
    memset(&probe, 0, sizeof probe);
    probe.info.message = info->message;
    probe.info.message_user = info->message_user;
    if (!info->instance || !info->physical_device || !info->device || !info->queue ||
        !info->get_instance_proc_addr)
        return btf_vk__fail(&probe, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "init info: instance, physical_device, device, queue and "
                            "get_instance_proc_addr are required");
    if (info->render_pass == VK_NULL_HANDLE && info->color_format == VK_FORMAT_UNDEFINED)
        return btf_vk__fail(&probe, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "init info: give a render pass or a dynamic-rendering color_format");
    if (info->allocator && (!info->allocator->pfnAllocation || !info->allocator->pfnFree))
        return btf_vk__fail(&probe, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "init info: allocator without pfnAllocation or pfnFree");
    if (info->frames_in_flight > 16 || info->max_draws_per_frame > 65536)
        return btf_vk__fail(&probe, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "init info: frames_in_flight %u (at most 16) or "
                            "max_draws_per_frame %u (at most 65536) too large",
                            info->frames_in_flight, info->max_draws_per_frame);

    btf_vk_context *ctx = host_alloc(info->allocator, sizeof *ctx);
    if (!ctx)
        return btf_vk__fail(&probe, BTF_VK_ERROR_OUT_OF_HOST_MEMORY,
                            "btf_vk_context_create: %zu bytes", sizeof *ctx);
    memset(ctx, 0, sizeof *ctx);
    ctx->info = *info;
    if (info->allocator) {
        ctx->host_allocator = *info->allocator;
        ctx->has_host_allocator = true;
        ctx->info.allocator = &ctx->host_allocator;
    }
    if (ctx->info.samples == 0)
        ctx->info.samples = VK_SAMPLE_COUNT_1_BIT;
    if (ctx->info.frames_in_flight == 0)
        ctx->info.frames_in_flight = 2;
    if (ctx->info.max_draws_per_frame == 0)
        ctx->info.max_draws_per_frame = 64;
    ctx->fit_allocator.alloc = fit_alloc;
    ctx->fit_allocator.free = fit_free;
    ctx->fit_allocator.user = ctx;

    btf_vk_result r = load_functions(ctx);
    if (r == BTF_VK_SUCCESS)
        r = check_device(ctx);
    if (r == BTF_VK_SUCCESS)
        r = create_layouts(ctx);
    if (r == BTF_VK_SUCCESS)
        r = create_ring(ctx);
    if (r != BTF_VK_SUCCESS) {
        btf_vk_context_destroy(ctx);
        return r;
    }
    btf_vk__message(ctx, BTF_VK_SEVERITY_INFO, "btf_vk context on %s (%llu bytes of uniforms)",
                    ctx->properties.deviceName, (unsigned long long)ctx->device_bytes);
    *out = ctx;
    return BTF_VK_SUCCESS;
}

void btf_vk_context_destroy(btf_vk_context *ctx) {
    if (!ctx)
        return;
    if (ctx->live_materials != 0)
        btf_vk__message(ctx, BTF_VK_SEVERITY_ERROR,
                        "btf_vk_context_destroy: %u materials still alive (destroy them first)",
                        ctx->live_materials);
    if (ctx->live_uploads != 0)
        btf_vk__message(ctx, BTF_VK_SEVERITY_ERROR,
                        "btf_vk_context_destroy: %u recorded uploads not released (call "
                        "btf_vk_upload_release first)",
                        ctx->live_uploads);
    VkDevice dev = ctx->info.device;
    const VkAllocationCallbacks *cb = btf_vk__callbacks(ctx);
    /* vkDestroy* are only called when loading got that far. */
    if (ctx->vk.vkDestroyPipeline) {
        for (uint32_t i = 0; i < ctx->pipeline_count; i++)
            ctx->vk.vkDestroyPipeline(dev, ctx->pipelines[i].pipeline, cb);
    }
    btf_vk__free(ctx, ctx->pipelines);
    if (ctx->vk.vkDestroyDescriptorPool) {
        if (ctx->draw_pool)
            ctx->vk.vkDestroyDescriptorPool(dev, ctx->draw_pool, cb);
        if (ctx->ring_mapped)
            ctx->vk.vkUnmapMemory(dev, ctx->ring_memory);
        if (ctx->ring_buffer)
            ctx->vk.vkDestroyBuffer(dev, ctx->ring_buffer, cb);
        btf_vk__release(ctx, ctx->ring_memory, ctx->ring_bytes);
        if (ctx->vertex_module)
            ctx->vk.vkDestroyShaderModule(dev, ctx->vertex_module, cb);
        if (ctx->fragment_module)
            ctx->vk.vkDestroyShaderModule(dev, ctx->fragment_module, cb);
        if (ctx->compressed_fragment_module)
            ctx->vk.vkDestroyShaderModule(dev, ctx->compressed_fragment_module, cb);
        if (ctx->pipeline_layout)
            ctx->vk.vkDestroyPipelineLayout(dev, ctx->pipeline_layout, cb);
        if (ctx->compressed_pipeline_layout)
            ctx->vk.vkDestroyPipelineLayout(dev, ctx->compressed_pipeline_layout, cb);
        if (ctx->compressed_material_layout)
            ctx->vk.vkDestroyDescriptorSetLayout(dev, ctx->compressed_material_layout, cb);
        if (ctx->draw_layout)
            ctx->vk.vkDestroyDescriptorSetLayout(dev, ctx->draw_layout, cb);
        if (ctx->material_layout)
            ctx->vk.vkDestroyDescriptorSetLayout(dev, ctx->material_layout, cb);
        if (ctx->table_sampler)
            ctx->vk.vkDestroySampler(dev, ctx->table_sampler, cb);
        if (ctx->nearest_sampler)
            ctx->vk.vkDestroySampler(dev, ctx->nearest_sampler, cb);
        if (ctx->param_sampler)
            ctx->vk.vkDestroySampler(dev, ctx->param_sampler, cb);
    }
    host_free(btf_vk__callbacks(ctx), ctx);
}

const char *btf_vk_context_device_name(const btf_vk_context *ctx) {
    return ctx ? ctx->properties.deviceName : "";
}

VkDeviceSize btf_vk_context_device_bytes(const btf_vk_context *ctx) {
    return ctx ? ctx->device_bytes : 0;
}

const uint32_t *btf_vk_shader_code(btf_vk_shader shader, size_t *size_bytes) {
    switch (shader) {
    case BTF_VK_SHADER_VERTEX:
        if (size_bytes)
            *size_bytes = sizeof btf_vertex_vert_spv;
        return btf_vertex_vert_spv;
    case BTF_VK_SHADER_FRAGMENT:
        if (size_bytes)
            *size_bytes = sizeof btf_material_frag_spv;
        return btf_material_frag_spv;
    case BTF_VK_SHADER_FRAGMENT_COMPRESSED:
        if (size_bytes)
            *size_bytes = sizeof btf_material_compressed_frag_spv;
        return btf_material_compressed_frag_spv;
    }
    if (size_bytes)
        *size_bytes = 0;
    return NULL;
}

/* ---- pipelines ---- */

/* The fragment shader's specialisation constants, in BTF_GPU_SPEC_* order. */
typedef struct spec_constants {
    int32_t lobes, degree;
    VkBool32 light_interp, view_interp, exact, coded, shared, nearest, half;
} spec_constants;

static const VkSpecializationMapEntry spec_entries[BTF_GPU_SPEC_COUNT] = {
    {BTF_GPU_SPEC_LOBES, 0, sizeof(int32_t)},
    {BTF_GPU_SPEC_POLY_DEGREE, 4, sizeof(int32_t)},
    {BTF_GPU_SPEC_LIGHT_INTERP, 8, sizeof(VkBool32)},
    {BTF_GPU_SPEC_VIEW_INTERP, 12, sizeof(VkBool32)},
    {BTF_GPU_SPEC_EXACT, 16, sizeof(VkBool32)},
    {BTF_GPU_SPEC_PARAM_CODED, 20, sizeof(VkBool32)},
    {BTF_GPU_SPEC_SHARED, 24, sizeof(VkBool32)},
    {BTF_GPU_SPEC_NEAREST, 28, sizeof(VkBool32)},
    {BTF_GPU_SPEC_HALF, 32, sizeof(VkBool32)},
};

static const VkVertexInputBindingDescription vertex_binding = {0, sizeof(btf_vk_vertex),
                                                               VK_VERTEX_INPUT_RATE_VERTEX};
static const VkVertexInputAttributeDescription vertex_attributes[4] = {
    {BTF_GPU_LOCATION_POSITION, 0, VK_FORMAT_R32G32B32_SFLOAT, offsetof(btf_vk_vertex, position)},
    {BTF_GPU_LOCATION_NORMAL, 0, VK_FORMAT_R32G32B32_SFLOAT, offsetof(btf_vk_vertex, normal)},
    {BTF_GPU_LOCATION_TANGENT, 0, VK_FORMAT_R32G32B32A32_SFLOAT, offsetof(btf_vk_vertex, tangent)},
    {BTF_GPU_LOCATION_UV, 0, VK_FORMAT_R32G32_SFLOAT, offsetof(btf_vk_vertex, uv)},
};
static const VkPipelineColorBlendAttachmentState color_blend_attachment = {
    .colorWriteMask = VK_COLOR_COMPONENT_R_BIT | VK_COLOR_COMPONENT_G_BIT |
                      VK_COLOR_COMPONENT_B_BIT | VK_COLOR_COMPONENT_A_BIT,
};
static const VkDynamicState dynamic_states[2] = {VK_DYNAMIC_STATE_VIEWPORT,
                                                 VK_DYNAMIC_STATE_SCISSOR};

/* The fixed-function state every material pipeline shares; filled in place
 * (it points into itself) and kept alive until the pipeline is created. */
typedef struct fixed_state {
    VkPipelineVertexInputStateCreateInfo vi;
    VkPipelineInputAssemblyStateCreateInfo ia;
    VkPipelineViewportStateCreateInfo vps;
    VkPipelineRasterizationStateCreateInfo rs;
    VkPipelineMultisampleStateCreateInfo ms;
    VkPipelineDepthStencilStateCreateInfo ds;
    VkPipelineColorBlendStateCreateInfo cb;
    VkPipelineDynamicStateCreateInfo dy;
    VkPipelineRenderingCreateInfo ri;
} fixed_state;

static void fixed_state_init(const btf_vk_context *ctx, fixed_state *f) {
    f->vi = (VkPipelineVertexInputStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_VERTEX_INPUT_STATE_CREATE_INFO,
        .vertexBindingDescriptionCount = 1,
        .pVertexBindingDescriptions = &vertex_binding,
        .vertexAttributeDescriptionCount = 4,
        .pVertexAttributeDescriptions = vertex_attributes,
    };
    f->ia = (VkPipelineInputAssemblyStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_INPUT_ASSEMBLY_STATE_CREATE_INFO,
        .topology = VK_PRIMITIVE_TOPOLOGY_TRIANGLE_LIST,
    };
    f->vps = (VkPipelineViewportStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_VIEWPORT_STATE_CREATE_INFO,
        .viewportCount = 1,
        .scissorCount = 1,
    };
    f->rs = (VkPipelineRasterizationStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_RASTERIZATION_STATE_CREATE_INFO,
        .polygonMode = VK_POLYGON_MODE_FILL,
        .cullMode = VK_CULL_MODE_NONE,
        .frontFace = VK_FRONT_FACE_COUNTER_CLOCKWISE,
        .lineWidth = 1.0f,
    };
    f->ms = (VkPipelineMultisampleStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_MULTISAMPLE_STATE_CREATE_INFO,
        .rasterizationSamples = ctx->info.samples,
    };
    f->ds = (VkPipelineDepthStencilStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_DEPTH_STENCIL_STATE_CREATE_INFO,
        .depthTestEnable = VK_TRUE,
        .depthWriteEnable = VK_TRUE,
        .depthCompareOp = VK_COMPARE_OP_LESS_OR_EQUAL,
        .maxDepthBounds = 1.0f,
    };
    f->cb = (VkPipelineColorBlendStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_COLOR_BLEND_STATE_CREATE_INFO,
        .attachmentCount = 1,
        .pAttachments = &color_blend_attachment,
    };
    f->dy = (VkPipelineDynamicStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_DYNAMIC_STATE_CREATE_INFO,
        .dynamicStateCount = 2,
        .pDynamicStates = dynamic_states,
    };
    f->ri = (VkPipelineRenderingCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_RENDERING_CREATE_INFO,
        .colorAttachmentCount = 1,
        .pColorAttachmentFormats = &ctx->info.color_format,
        .depthAttachmentFormat = ctx->info.depth_format,
    };
}

/* What selects a pipeline besides the variant: the material's shape. */
typedef struct pipeline_shape {
    int lobes, degree;
    bool coded, shared, compressed, nearest, half;
} pipeline_shape;

static btf_vk_result create_pipeline(btf_vk_context *ctx, const pipeline_shape *ps,
                                     uint32_t variant, VkPipeline *out) {
    int lobes = ps->lobes, degree = ps->degree;
    bool coded = ps->coded, shared = ps->shared;
    spec_constants spec = {
        lobes,
        degree,
        (variant & BTF_VK_VARIANT_NEAREST_LIGHT) ? VK_FALSE : VK_TRUE,
        (variant & BTF_VK_VARIANT_NEAREST_VIEW) ? VK_FALSE : VK_TRUE,
        (variant & BTF_VK_VARIANT_EXACT) ? VK_TRUE : VK_FALSE,
        coded ? VK_TRUE : VK_FALSE,
        shared ? VK_TRUE : VK_FALSE,
        ps->nearest ? VK_TRUE : VK_FALSE,
        ps->half ? VK_TRUE : VK_FALSE,
    };
    VkSpecializationInfo spi = {BTF_GPU_SPEC_COUNT, spec_entries, sizeof spec, &spec};
    VkPipelineShaderStageCreateInfo stages[2] = {
        {
            .sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO,
            .stage = VK_SHADER_STAGE_VERTEX_BIT,
            .module = ctx->vertex_module,
            .pName = "main",
        },
        {
            .sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO,
            .stage = VK_SHADER_STAGE_FRAGMENT_BIT,
            .module = ps->compressed ? ctx->compressed_fragment_module : ctx->fragment_module,
            .pName = "main",
            .pSpecializationInfo = &spi,
        },
    };
    fixed_state f;
    fixed_state_init(ctx, &f);
    bool dynamic = ctx->info.render_pass == VK_NULL_HANDLE;
    bool depth = !dynamic || ctx->info.depth_format != VK_FORMAT_UNDEFINED;
    VkGraphicsPipelineCreateInfo gi = {
        .sType = VK_STRUCTURE_TYPE_GRAPHICS_PIPELINE_CREATE_INFO,
        .pNext = dynamic ? &f.ri : NULL,
        .stageCount = 2,
        .pStages = stages,
        .pVertexInputState = &f.vi,
        .pInputAssemblyState = &f.ia,
        .pViewportState = &f.vps,
        .pRasterizationState = &f.rs,
        .pMultisampleState = &f.ms,
        .pDepthStencilState = depth ? &f.ds : NULL,
        .pColorBlendState = &f.cb,
        .pDynamicState = &f.dy,
        .layout = ps->compressed ? ctx->compressed_pipeline_layout : ctx->pipeline_layout,
        .renderPass = ctx->info.render_pass,
        .subpass = ctx->info.subpass,
    };
    VkResult vr = ctx->vk.vkCreateGraphicsPipelines(ctx->info.device, ctx->info.pipeline_cache, 1,
                                                    &gi, btf_vk__callbacks(ctx), out);
    if (vr != VK_SUCCESS) {
        *out = VK_NULL_HANDLE;
        return btf_vk__check(ctx, vr, "vkCreateGraphicsPipelines");
    }
    return BTF_VK_SUCCESS;
}

static uint32_t effective_degree(const btf_vk_material *m, uint32_t variant) {
    return (variant & BTF_VK_VARIANT_NO_REMAP) ? 0u : (uint32_t)m->poly_degree;
}

btf_vk_result btf_vk__pipeline_get(btf_vk_context *ctx, const btf_vk_material *material,
                                   uint32_t variant, VkPipeline *out) {
    uint32_t degree = effective_degree(material, variant);
    /* Only 8-bit maps carry a scale and offset; float maps skip those reads. */
    bool coded = material->format == BTF_VK_PARAM_UNORM8;
    bool shared = material->shared != 0;
    /* The filter: both modules evaluate the lobes of the footprint's texels,
     * then blend (trilinear), or read the nearest texel (nearest: the
     * uncompressed module through its nearest sampler). */
    bool compressed = material->compressed != 0;
    bool nearest = material->filter == BTF_VK_FILTER_NEAREST;
    /* ... and how its codebook words are coded (float32 or float16; coded: unorm8). */
    bool half = compressed && material->format == BTF_VK_PARAM_FLOAT16;
    uint32_t key = (uint32_t)material->lobes | degree << 8 | (uint32_t)coded << 12 |
                   (uint32_t)shared << 13 | variant << 16 | (uint32_t)compressed << 24 |
                   (uint32_t)nearest << 25 | (uint32_t)half << 26;
    for (uint32_t i = 0; i < ctx->pipeline_count; i++) {
        if (ctx->pipelines[i].key == key) {
            *out = ctx->pipelines[i].pipeline;
            return BTF_VK_SUCCESS;
        }
    }
    if (ctx->pipeline_count == ctx->pipeline_capacity) {
        uint32_t cap = ctx->pipeline_capacity ? 2 * ctx->pipeline_capacity : 8;
        btf_vk__pipeline *grown = btf_vk__calloc(ctx, cap, sizeof *grown);
        if (!grown)
            return btf_vk__fail(ctx, BTF_VK_ERROR_OUT_OF_HOST_MEMORY, "pipeline list of %u", cap);
        if (ctx->pipeline_count)
            memcpy(grown, ctx->pipelines, ctx->pipeline_count * sizeof *grown);
        btf_vk__free(ctx, ctx->pipelines);
        ctx->pipelines = grown;
        ctx->pipeline_capacity = cap;
    }
    VkPipeline p;
    pipeline_shape ps = {material->lobes, (int)degree, coded, shared, compressed, nearest, half};
    btf_vk_result r = create_pipeline(ctx, &ps, variant, &p);
    if (r != BTF_VK_SUCCESS)
        return r;
    ctx->pipelines[ctx->pipeline_count].key = key;
    ctx->pipelines[ctx->pipeline_count].pipeline = p;
    ++ctx->pipeline_count;
    *out = p;
    return BTF_VK_SUCCESS;
}

VkPipelineLayout btf_vk__pipeline_layout(const btf_vk_context *ctx,
                                         const btf_vk_material *material) {
    return material->compressed ? ctx->compressed_pipeline_layout : ctx->pipeline_layout;
}

btf_vk_result btf_vk_prepare(btf_vk_context *ctx, const btf_vk_material *material,
                             uint32_t variant) {
    if (!ctx || !material)
        return BTF_VK_ERROR_INVALID_ARGUMENT;
    if (variant & ~(uint32_t)BTF_VK_VARIANT_ALL)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "btf_vk_prepare: unknown variant flags 0x%x", variant);
    VkPipeline p;
    return btf_vk__pipeline_get(ctx, material, variant, &p);
}
