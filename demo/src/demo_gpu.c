/* Headless Vulkan for btf-demo and the tests: instance, device, offscreen
 * target with readback, buffers. */
#include "demo_gpu.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int fail(demo_gpu *gpu, int code, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(gpu->error, sizeof gpu->error, fmt, ap);
    va_end(ap);
    return code;
}

static VKAPI_ATTR VkBool32 VKAPI_CALL on_message(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                                 VkDebugUtilsMessageTypeFlagsEXT types,
                                                 const VkDebugUtilsMessengerCallbackDataEXT *data,
                                                 void *user) {
    (void)types;
    demo_gpu *gpu = user;
    const char *text = data && data->pMessage ? data->pMessage : "(no text)";
    if (severity & (VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                    VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT)) {
        /* The layer reports every out-of-memory return as an error; while a
         * test makes allocations fail on purpose, those are expected. */
        if (gpu->expect_oom && (!strcmp(text, "VK_ERROR_OUT_OF_HOST_MEMORY") ||
                                !strcmp(text, "VK_ERROR_OUT_OF_DEVICE_MEMORY"))) {
            ++gpu->oom_reports;
            return VK_FALSE;
        }
        ++gpu->messages;
        fprintf(stderr, "validation %s: [%s] %s\n",
                (severity & VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT) ? "error" : "warning",
                data && data->pMessageIdName ? data->pMessageIdName : "-", text);
    } else if (gpu->verbose) {
        fprintf(stderr, "validation: %s\n", data && data->pMessage ? data->pMessage : "");
    }
    return VK_FALSE;
}

static int has_layer(const char *name) {
    uint32_t n = 0;
    if (vkEnumerateInstanceLayerProperties(&n, NULL) != VK_SUCCESS || n == 0)
        return 0;
    VkLayerProperties *props = calloc(n, sizeof *props);
    if (!props)
        return 0;
    int found = 0;
    if (vkEnumerateInstanceLayerProperties(&n, props) == VK_SUCCESS) {
        for (uint32_t i = 0; i < n; ++i)
            found |= strcmp(props[i].layerName, name) == 0;
    }
    free(props);
    return found;
}

static int has_instance_extension(const char *name) {
    uint32_t n = 0;
    if (vkEnumerateInstanceExtensionProperties(NULL, &n, NULL) != VK_SUCCESS || n == 0)
        return 0;
    VkExtensionProperties *props = calloc(n, sizeof *props);
    if (!props)
        return 0;
    int found = 0;
    if (vkEnumerateInstanceExtensionProperties(NULL, &n, props) == VK_SUCCESS) {
        for (uint32_t i = 0; i < n; ++i)
            found |= strcmp(props[i].extensionName, name) == 0;
    }
    free(props);
    return found;
}

/* The validation messenger: warnings and errors, and with --verbose the rest. */
VkDebugUtilsMessengerCreateInfoEXT demo_messenger_info(demo_gpu *gpu) {
    VkDebugUtilsMessengerCreateInfoEXT mi = {
        .sType = VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT,
        .messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_VERBOSE_BIT_EXT |
                           VK_DEBUG_UTILS_MESSAGE_SEVERITY_INFO_BIT_EXT |
                           VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                           VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT,
        .messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
                       VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                       VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT,
        .pfnUserCallback = on_message,
        .pUserData = gpu,
    };
    if (!gpu->verbose)
        mi.messageSeverity &=
            ~(VkDebugUtilsMessageSeverityFlagsEXT)(VK_DEBUG_UTILS_MESSAGE_SEVERITY_VERBOSE_BIT_EXT |
                                                   VK_DEBUG_UTILS_MESSAGE_SEVERITY_INFO_BIT_EXT);
    return mi;
}

/* Whether the loader can give Vulkan 1.3 (for dynamic rendering). */
static int loader_has_13(void) {
    uint32_t loader_version = VK_API_VERSION_1_0;
    PFN_vkEnumerateInstanceVersion eiv =
        (PFN_vkEnumerateInstanceVersion)vkGetInstanceProcAddr(NULL, "vkEnumerateInstanceVersion");
    if (eiv && eiv(&loader_version) != VK_SUCCESS)
        loader_version = VK_API_VERSION_1_0;
    return loader_version >= VK_API_VERSION_1_3;
}

/* The instance, with the validation layer and its messenger when asked for. */
static int create_instance(const demo_gpu_info *info, int want13, demo_gpu *gpu) {
    VkApplicationInfo app = {
        .sType = VK_STRUCTURE_TYPE_APPLICATION_INFO,
        .pApplicationName = "btfkit",
        .apiVersion = want13 ? VK_API_VERSION_1_3 : VK_API_VERSION_1_2,
    };
    VkDebugUtilsMessengerCreateInfoEXT mi = demo_messenger_info(gpu);
    const char *ext = VK_EXT_DEBUG_UTILS_EXTENSION_NAME;
    VkInstanceCreateInfo ii =
        demo_instance_info(info->validation, &mi, &app, &ext, info->validation ? 1u : 0u);
    VkResult vr = vkCreateInstance(&ii, gpu->allocator, &gpu->instance);
    if (vr != VK_SUCCESS) {
        gpu->instance = VK_NULL_HANDLE;
        return fail(gpu, vr == VK_ERROR_INCOMPATIBLE_DRIVER ? DEMO_UNAVAILABLE : 1,
                    "vkCreateInstance failed (%d)", (int)vr);
    }
    return demo_gpu_create_messenger(gpu, info->validation, &mi);
}

static const char *const validation_layer = "VK_LAYER_KHRONOS_validation";

VkInstanceCreateInfo demo_instance_info(int validation,
                                        const VkDebugUtilsMessengerCreateInfoEXT *mi,
                                        const VkApplicationInfo *app, const char *const *extensions,
                                        uint32_t n_extensions) {
    VkInstanceCreateInfo ii = {
        .sType = VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO,
        .pNext = validation ? mi : NULL,
        .pApplicationInfo = app,
        .enabledLayerCount = validation ? 1u : 0u,
        .ppEnabledLayerNames = &validation_layer,
        .enabledExtensionCount = n_extensions,
        .ppEnabledExtensionNames = extensions,
    };
    return ii;
}

int demo_gpu_create_messenger(demo_gpu *gpu, int validation,
                              const VkDebugUtilsMessengerCreateInfoEXT *mi) {
    gpu->validation = validation;
    if (validation) {
        PFN_vkCreateDebugUtilsMessengerEXT create =
            (PFN_vkCreateDebugUtilsMessengerEXT)vkGetInstanceProcAddr(
                gpu->instance, "vkCreateDebugUtilsMessengerEXT");
        if (!create || create(gpu->instance, mi, gpu->allocator, &gpu->messenger) != VK_SUCCESS)
            return fail(gpu, 1, "vkCreateDebugUtilsMessengerEXT failed");
    }
    return 0;
}

int demo_graphics_family(VkPhysicalDevice dev, VkSurfaceKHR surface) {
    uint32_t nf = 0;
    vkGetPhysicalDeviceQueueFamilyProperties(dev, &nf, NULL);
    VkQueueFamilyProperties fams[16];
    if (nf > 16)
        nf = 16;
    vkGetPhysicalDeviceQueueFamilyProperties(dev, &nf, fams);
    for (uint32_t f = 0; f < nf; ++f) {
        if (!(fams[f].queueFlags & VK_QUEUE_GRAPHICS_BIT))
            continue;
        if (surface == VK_NULL_HANDLE)
            return (int)f;
        VkBool32 present = VK_FALSE;
        if (vkGetPhysicalDeviceSurfaceSupportKHR(dev, f, surface, &present) == VK_SUCCESS &&
            present)
            return (int)f;
    }
    return -1;
}

int demo_gpu_choose_device(demo_gpu *gpu, const char *device_name, VkSurfaceKHR surface,
                           const VkPhysicalDevice *devs, uint32_t n) {
    for (uint32_t i = 0; i < n; ++i) {
        VkPhysicalDeviceProperties p;
        vkGetPhysicalDeviceProperties(devs[i], &p);
        if (p.apiVersion < VK_API_VERSION_1_2)
            continue;
        if (device_name && !strstr(p.deviceName, device_name))
            continue;
        int f = demo_graphics_family(devs[i], surface);
        if (f < 0)
            continue;
        gpu->physical = devs[i];
        gpu->family = (uint32_t)f;
        gpu->props = p;
        vkGetPhysicalDeviceMemoryProperties(devs[i], &gpu->memory);
        return 0;
    }
    return -1;
}

/* No device fits: name what there is, so that --device can be given one. */
static int no_device(const demo_gpu_info *info, demo_gpu *gpu, const VkPhysicalDevice *devs,
                     uint32_t n) {
    char found[1024] = "";
    size_t len = 0;
    for (uint32_t i = 0; i < n && len < sizeof found; ++i) {
        VkPhysicalDeviceProperties p;
        vkGetPhysicalDeviceProperties(devs[i], &p);
        int w = snprintf(found + len, sizeof found - len, "%s'%s' (Vulkan %u.%u)", i ? ", " : "",
                         p.deviceName, VK_API_VERSION_MAJOR(p.apiVersion),
                         VK_API_VERSION_MINOR(p.apiVersion));
        if (w < 0)
            break;
        len += (size_t)w;
    }
    return fail(gpu, info->device_name ? 1 : DEMO_UNAVAILABLE,
                "no Vulkan 1.2 device with a graphics queue%s%s%s; found %u: %s",
                info->device_name ? " whose name contains '" : "",
                info->device_name ? info->device_name : "", info->device_name ? "'" : "", n, found);
}

/* The first Vulkan 1.2 device with a graphics queue (and the name asked for). */
static int pick_device(const demo_gpu_info *info, demo_gpu *gpu) {
    uint32_t n = 0;
    VkResult vr = vkEnumeratePhysicalDevices(gpu->instance, &n, NULL);
    if (vr != VK_SUCCESS || n == 0)
        return fail(gpu, DEMO_UNAVAILABLE, "no Vulkan device (vkEnumeratePhysicalDevices: %d)",
                    (int)vr);
    VkPhysicalDevice devs[16];
    if (n > 16)
        n = 16;
    vr = vkEnumeratePhysicalDevices(gpu->instance, &n, devs);
    if (vr != VK_SUCCESS && vr != VK_INCOMPLETE)
        return fail(gpu, 1, "vkEnumeratePhysicalDevices failed (%d)", (int)vr);
    if (demo_gpu_choose_device(gpu, info->device_name, VK_NULL_HANDLE, devs, n) != 0)
        return no_device(info, gpu, devs, n);
    return 0;
}

/* The device with one graphics queue, and dynamic rendering where there is. */
static int create_device(int want13, demo_gpu *gpu) {
    float priority = 1.0f;
    VkDeviceQueueCreateInfo qi = {
        .sType = VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO,
        .queueFamilyIndex = gpu->family,
        .queueCount = 1,
        .pQueuePriorities = &priority,
    };
    VkPhysicalDeviceVulkan13Features f13 = {
        .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_3_FEATURES,
    };
    if (want13 && gpu->props.apiVersion >= VK_API_VERSION_1_3) {
        VkPhysicalDeviceFeatures2 f2 = {
            .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2,
            .pNext = &f13,
        };
        vkGetPhysicalDeviceFeatures2(gpu->physical, &f2);
        gpu->dynamic_rendering = f13.dynamicRendering == VK_TRUE;
    }
    /* Only the one feature asked for. */
    memset(&f13, 0, sizeof f13);
    f13.sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_3_FEATURES;
    f13.dynamicRendering = VK_TRUE;
    VkDeviceCreateInfo di = {
        .sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO,
        .pNext = gpu->dynamic_rendering ? &f13 : NULL,
        .queueCreateInfoCount = 1,
        .pQueueCreateInfos = &qi,
    };
    VkResult vr = vkCreateDevice(gpu->physical, &di, gpu->allocator, &gpu->device);
    if (vr != VK_SUCCESS) {
        gpu->device = VK_NULL_HANDLE;
        return fail(gpu, 1, "vkCreateDevice failed (%d)", (int)vr);
    }
    vkGetDeviceQueue(gpu->device, gpu->family, 0, &gpu->queue);
    return 0;
}

int demo_gpu_create(const demo_gpu_info *info, demo_gpu *gpu) {
    memset(gpu, 0, sizeof *gpu);
    gpu->allocator = info->allocator;
    gpu->verbose = info->verbose;
    const char *layer = "VK_LAYER_KHRONOS_validation";
    if (info->validation && !has_layer(layer))
        return fail(gpu, DEMO_UNAVAILABLE, "%s is not installed", layer);
    int debug_utils = has_instance_extension(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
    if (info->validation && !debug_utils)
        return fail(gpu, DEMO_UNAVAILABLE, "%s is not available",
                    VK_EXT_DEBUG_UTILS_EXTENSION_NAME);

    int loader13 = loader_has_13();
    int want13 = info->dynamic_rendering && loader13;
    int rc = create_instance(info, want13, gpu);
    if (rc == 0)
        rc = pick_device(info, gpu);
    if (rc == 0)
        rc = create_device(want13, gpu);
    return rc;
}

void demo_gpu_destroy(demo_gpu *gpu) {
    if (gpu->device)
        vkDestroyDevice(gpu->device, gpu->allocator);
    gpu->device = VK_NULL_HANDLE;
    if (gpu->messenger) {
        PFN_vkDestroyDebugUtilsMessengerEXT destroy =
            (PFN_vkDestroyDebugUtilsMessengerEXT)vkGetInstanceProcAddr(
                gpu->instance, "vkDestroyDebugUtilsMessengerEXT");
        if (destroy)
            destroy(gpu->instance, gpu->messenger, gpu->allocator);
        gpu->messenger = VK_NULL_HANDLE;
    }
    if (gpu->instance)
        vkDestroyInstance(gpu->instance, gpu->allocator);
    gpu->instance = VK_NULL_HANDLE;
}

btf_vk_init_info demo_gpu_init_info(const demo_gpu *gpu) {
    btf_vk_init_info in;
    memset(&in, 0, sizeof in);
    in.instance = gpu->instance;
    in.physical_device = gpu->physical;
    in.device = gpu->device;
    in.queue_family = gpu->family;
    in.queue = gpu->queue;
    in.get_instance_proc_addr = vkGetInstanceProcAddr;
    in.get_device_proc_addr = vkGetDeviceProcAddr;
    return in;
}

/* ---- memory ---- */

int demo_memory_type(const demo_gpu *gpu, uint32_t bits, VkMemoryPropertyFlags flags) {
    for (uint32_t i = 0; i < gpu->memory.memoryTypeCount; ++i) {
        if ((bits & (1u << i)) && (gpu->memory.memoryTypes[i].propertyFlags & flags) == flags)
            return (int)i;
    }
    return -1;
}

VkShaderModule demo_shader_module(demo_gpu *gpu, const uint32_t *code, size_t bytes) {
    VkShaderModuleCreateInfo ci = {
        .sType = VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO,
        .codeSize = bytes,
        .pCode = code,
    };
    VkShaderModule m = VK_NULL_HANDLE;
    if (vkCreateShaderModule(gpu->device, &ci, gpu->allocator, &m) != VK_SUCCESS)
        return VK_NULL_HANDLE;
    return m;
}

VkImageViewCreateInfo demo_image_view_info(VkImage image, VkFormat format,
                                           VkImageAspectFlags aspect) {
    VkImageViewCreateInfo vi = {
        .sType = VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO,
        .image = image,
        .viewType = VK_IMAGE_VIEW_TYPE_2D,
        .format = format,
        .subresourceRange = {aspect, 0, 1, 0, 1},
    };
    return vi;
}

VkBufferMemoryBarrier demo_host_read_barrier(VkBuffer buffer) {
    VkBufferMemoryBarrier hb = {
        .sType = VK_STRUCTURE_TYPE_BUFFER_MEMORY_BARRIER,
        .srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT,
        .dstAccessMask = VK_ACCESS_HOST_READ_BIT,
        .srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
        .dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
        .buffer = buffer,
        .size = VK_WHOLE_SIZE,
    };
    return hb;
}

VkGraphicsPipelineCreateInfo demo_pipeline_info(demo_pipeline_state *s,
                                                const VkPipelineShaderStageCreateInfo stages[2],
                                                const VkPipelineVertexInputStateCreateInfo *vi,
                                                VkPipelineLayout layout, VkRenderPass pass,
                                                uint32_t subpass) {
    memset(s, 0, sizeof *s);
    s->ia = (VkPipelineInputAssemblyStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_INPUT_ASSEMBLY_STATE_CREATE_INFO,
        .topology = VK_PRIMITIVE_TOPOLOGY_TRIANGLE_LIST,
    };
    s->vps = (VkPipelineViewportStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_VIEWPORT_STATE_CREATE_INFO,
        .viewportCount = 1,
        .scissorCount = 1,
    };
    s->rs = (VkPipelineRasterizationStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_RASTERIZATION_STATE_CREATE_INFO,
        .polygonMode = VK_POLYGON_MODE_FILL,
        .cullMode = VK_CULL_MODE_NONE,
        .frontFace = VK_FRONT_FACE_COUNTER_CLOCKWISE,
        .lineWidth = 1.0f,
    };
    s->ms = (VkPipelineMultisampleStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_MULTISAMPLE_STATE_CREATE_INFO,
        .rasterizationSamples = VK_SAMPLE_COUNT_1_BIT,
    };
    s->cba = (VkPipelineColorBlendAttachmentState){
        .colorWriteMask = VK_COLOR_COMPONENT_R_BIT | VK_COLOR_COMPONENT_G_BIT |
                          VK_COLOR_COMPONENT_B_BIT | VK_COLOR_COMPONENT_A_BIT,
    };
    s->cb = (VkPipelineColorBlendStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_COLOR_BLEND_STATE_CREATE_INFO,
        .attachmentCount = 1,
        .pAttachments = &s->cba,
    };
    s->dyn[0] = VK_DYNAMIC_STATE_VIEWPORT;
    s->dyn[1] = VK_DYNAMIC_STATE_SCISSOR;
    s->dy = (VkPipelineDynamicStateCreateInfo){
        .sType = VK_STRUCTURE_TYPE_PIPELINE_DYNAMIC_STATE_CREATE_INFO,
        .dynamicStateCount = 2,
        .pDynamicStates = s->dyn,
    };
    VkGraphicsPipelineCreateInfo gi = {
        .sType = VK_STRUCTURE_TYPE_GRAPHICS_PIPELINE_CREATE_INFO,
        .stageCount = 2,
        .pStages = stages,
        .pVertexInputState = vi,
        .pInputAssemblyState = &s->ia,
        .pViewportState = &s->vps,
        .pRasterizationState = &s->rs,
        .pMultisampleState = &s->ms,
        .pColorBlendState = &s->cb,
        .pDynamicState = &s->dy,
        .layout = layout,
        .renderPass = pass,
        .subpass = subpass,
    };
    return gi;
}

static int allocate(demo_gpu *gpu, VkMemoryRequirements req, VkMemoryPropertyFlags flags,
                    VkDeviceMemory *out) {
    int type = demo_memory_type(gpu, req.memoryTypeBits, flags);
    if (type < 0)
        return fail(gpu, 1, "no memory type with flags 0x%x", (unsigned)flags);
    VkMemoryAllocateInfo ai = {
        .sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
        .allocationSize = req.size,
        .memoryTypeIndex = (uint32_t)type,
    };
    VkResult vr = vkAllocateMemory(gpu->device, &ai, gpu->allocator, out);
    if (vr != VK_SUCCESS) {
        *out = VK_NULL_HANDLE;
        return fail(gpu, 1, "vkAllocateMemory of %llu bytes failed (%d)",
                    (unsigned long long)req.size, (int)vr);
    }
    return 0;
}

int demo_buffer_create(demo_gpu *gpu, VkBufferUsageFlags usage, const void *data, size_t size,
                       demo_buffer *out) {
    memset(out, 0, sizeof *out);
    VkBufferCreateInfo bi = {
        .sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO,
        .size = size,
        .usage = usage,
        .sharingMode = VK_SHARING_MODE_EXCLUSIVE,
    };
    VkResult vr = vkCreateBuffer(gpu->device, &bi, gpu->allocator, &out->buffer);
    if (vr != VK_SUCCESS) {
        out->buffer = VK_NULL_HANDLE;
        return fail(gpu, 1, "vkCreateBuffer failed (%d)", (int)vr);
    }
    VkMemoryRequirements req;
    vkGetBufferMemoryRequirements(gpu->device, out->buffer, &req);
    if (allocate(gpu, req,
                 VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT,
                 &out->memory) != 0) {
        demo_buffer_destroy(gpu, out);
        return 1;
    }
    out->size = size;
    vr = vkBindBufferMemory(gpu->device, out->buffer, out->memory, 0);
    void *map = NULL;
    if (vr == VK_SUCCESS && data)
        vr = vkMapMemory(gpu->device, out->memory, 0, VK_WHOLE_SIZE, 0, &map);
    if (vr != VK_SUCCESS) {
        demo_buffer_destroy(gpu, out);
        return fail(gpu, 1, "binding or mapping a buffer failed (%d)", (int)vr);
    }
    if (data) {
        memcpy(map, data, size);
        vkUnmapMemory(gpu->device, out->memory);
    }
    return 0;
}

void demo_buffer_destroy(demo_gpu *gpu, demo_buffer *buffer) {
    if (buffer->buffer)
        vkDestroyBuffer(gpu->device, buffer->buffer, gpu->allocator);
    if (buffer->memory)
        vkFreeMemory(gpu->device, buffer->memory, gpu->allocator);
    memset(buffer, 0, sizeof *buffer);
}

/* ---- offscreen target ---- */

VkImageCreateInfo demo_image_info(VkFormat format, int w, int h, int layers,
                                  VkImageUsageFlags usage) {
    VkImageCreateInfo ii = {
        .sType = VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO,
        .imageType = VK_IMAGE_TYPE_2D,
        .format = format,
        .extent = {(uint32_t)w, (uint32_t)h, 1},
        .mipLevels = 1,
        .arrayLayers = (uint32_t)layers,
        .samples = VK_SAMPLE_COUNT_1_BIT,
        .tiling = VK_IMAGE_TILING_OPTIMAL,
        .usage = usage,
        .sharingMode = VK_SHARING_MODE_EXCLUSIVE,
        .initialLayout = VK_IMAGE_LAYOUT_UNDEFINED,
    };
    return ii;
}

static int create_attachment(demo_gpu *gpu, int w, int h, VkFormat format, VkImageUsageFlags usage,
                             VkImageAspectFlags aspect, VkImage *image, VkDeviceMemory *memory,
                             VkImageView *view) {
    VkImageCreateInfo ii = demo_image_info(format, w, h, 1, usage);
    VkResult vr = vkCreateImage(gpu->device, &ii, gpu->allocator, image);
    if (vr != VK_SUCCESS) {
        *image = VK_NULL_HANDLE;
        return fail(gpu, 1, "vkCreateImage (attachment) failed (%d)", (int)vr);
    }
    VkMemoryRequirements req;
    vkGetImageMemoryRequirements(gpu->device, *image, &req);
    if (allocate(gpu, req, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT, memory) != 0)
        return 1;
    vr = vkBindImageMemory(gpu->device, *image, *memory, 0);
    if (vr != VK_SUCCESS)
        return fail(gpu, 1, "vkBindImageMemory failed (%d)", (int)vr);
    VkImageViewCreateInfo vi = demo_image_view_info(*image, format, aspect);
    vr = vkCreateImageView(gpu->device, &vi, gpu->allocator, view);
    if (vr != VK_SUCCESS) {
        *view = VK_NULL_HANDLE;
        return fail(gpu, 1, "vkCreateImageView (attachment) failed (%d)", (int)vr);
    }
    return 0;
}

/* The render pass for the fallback path: clear both, keep colour for the
 * copy. */
static int create_render_pass(demo_gpu *gpu, demo_target *t) {
    VkAttachmentDescription att[2] = {
        {
            .format = VK_FORMAT_R32G32B32A32_SFLOAT,
            .samples = VK_SAMPLE_COUNT_1_BIT,
            .loadOp = VK_ATTACHMENT_LOAD_OP_CLEAR,
            .storeOp = VK_ATTACHMENT_STORE_OP_STORE,
            .stencilLoadOp = VK_ATTACHMENT_LOAD_OP_DONT_CARE,
            .stencilStoreOp = VK_ATTACHMENT_STORE_OP_DONT_CARE,
            .initialLayout = VK_IMAGE_LAYOUT_UNDEFINED,
            .finalLayout = VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL,
        },
        {
            .format = VK_FORMAT_D32_SFLOAT,
            .samples = VK_SAMPLE_COUNT_1_BIT,
            .loadOp = VK_ATTACHMENT_LOAD_OP_CLEAR,
            .storeOp = VK_ATTACHMENT_STORE_OP_DONT_CARE,
            .stencilLoadOp = VK_ATTACHMENT_LOAD_OP_DONT_CARE,
            .stencilStoreOp = VK_ATTACHMENT_STORE_OP_DONT_CARE,
            .initialLayout = VK_IMAGE_LAYOUT_UNDEFINED,
            .finalLayout = VK_IMAGE_LAYOUT_DEPTH_STENCIL_ATTACHMENT_OPTIMAL,
        },
    };
    VkAttachmentReference cref = {0, VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL};
    VkAttachmentReference dref = {1, VK_IMAGE_LAYOUT_DEPTH_STENCIL_ATTACHMENT_OPTIMAL};
    VkSubpassDescription sub = {
        .pipelineBindPoint = VK_PIPELINE_BIND_POINT_GRAPHICS,
        .colorAttachmentCount = 1,
        .pColorAttachments = &cref,
        .pDepthStencilAttachment = &dref,
    };
    /* The copy after the pass reads what the pass wrote. */
    VkSubpassDependency dep = {
        .srcSubpass = 0,
        .dstSubpass = VK_SUBPASS_EXTERNAL,
        .srcStageMask = VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT,
        .dstStageMask = VK_PIPELINE_STAGE_TRANSFER_BIT,
        .srcAccessMask = VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT,
        .dstAccessMask = VK_ACCESS_TRANSFER_READ_BIT,
    };
    VkRenderPassCreateInfo rpi = {
        .sType = VK_STRUCTURE_TYPE_RENDER_PASS_CREATE_INFO,
        .attachmentCount = 2,
        .pAttachments = att,
        .subpassCount = 1,
        .pSubpasses = &sub,
        .dependencyCount = 1,
        .pDependencies = &dep,
    };
    VkResult vr = vkCreateRenderPass(gpu->device, &rpi, gpu->allocator, &t->pass);
    if (vr != VK_SUCCESS) {
        t->pass = VK_NULL_HANDLE;
        return fail(gpu, 1, "vkCreateRenderPass failed (%d)", (int)vr);
    }
    return 0;
}

static int create_framebuffer(demo_gpu *gpu, demo_target *t) {
    VkImageView views[2] = {t->color_view, t->depth_view};
    VkFramebufferCreateInfo fi = {
        .sType = VK_STRUCTURE_TYPE_FRAMEBUFFER_CREATE_INFO,
        .renderPass = t->pass,
        .attachmentCount = 2,
        .pAttachments = views,
        .width = (uint32_t)t->width,
        .height = (uint32_t)t->height,
        .layers = 1,
    };
    VkResult vr = vkCreateFramebuffer(gpu->device, &fi, gpu->allocator, &t->framebuffer);
    if (vr != VK_SUCCESS) {
        t->framebuffer = VK_NULL_HANDLE;
        return fail(gpu, 1, "vkCreateFramebuffer failed (%d)", (int)vr);
    }
    return 0;
}

/* The command pool, its one command buffer and the frame fence. */
static int create_commands(demo_gpu *gpu, demo_target *t) {
    VkCommandPoolCreateInfo pi = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
        .flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT,
        .queueFamilyIndex = gpu->family,
    };
    VkResult vr = vkCreateCommandPool(gpu->device, &pi, gpu->allocator, &t->pool);
    if (vr != VK_SUCCESS) {
        t->pool = VK_NULL_HANDLE;
        return fail(gpu, 1, "vkCreateCommandPool failed (%d)", (int)vr);
    }
    VkCommandBufferAllocateInfo ai = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
        .commandPool = t->pool,
        .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY,
        .commandBufferCount = 1,
    };
    VkFenceCreateInfo fci = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
    vr = vkAllocateCommandBuffers(gpu->device, &ai, &t->cmd);
    if (vr == VK_SUCCESS)
        vr = vkCreateFence(gpu->device, &fci, gpu->allocator, &t->fence);
    if (vr != VK_SUCCESS)
        return fail(gpu, 1, "command buffer or fence creation failed (%d)", (int)vr);
    return 0;
}

int demo_target_create(demo_gpu *gpu, int width, int height, demo_target *t) {
    memset(t, 0, sizeof *t);
    if (width < 1 || height < 1 || width > 8192 || height > 8192)
        return fail(gpu, 1, "target size %dx%d out of 1..8192", width, height);
    t->width = width;
    t->height = height;
    int rc =
        create_attachment(gpu, width, height, VK_FORMAT_R32G32B32A32_SFLOAT,
                          VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT | VK_IMAGE_USAGE_TRANSFER_SRC_BIT,
                          VK_IMAGE_ASPECT_COLOR_BIT, &t->color, &t->color_memory, &t->color_view);
    if (rc == 0)
        rc = create_attachment(
            gpu, width, height, VK_FORMAT_D32_SFLOAT, VK_IMAGE_USAGE_DEPTH_STENCIL_ATTACHMENT_BIT,
            VK_IMAGE_ASPECT_DEPTH_BIT, &t->depth, &t->depth_memory, &t->depth_view);
    if (rc == 0)
        rc = create_render_pass(gpu, t);
    if (rc == 0)
        rc = create_framebuffer(gpu, t);
    /* Rows padded to 256 bytes, as engines do for copy alignment: the reader
     * must honour the pitch rather than assume tight rows. */
    if (rc == 0) {
        t->row_pitch = ((VkDeviceSize)width * 16 + 255) / 256 * 256;
        rc = demo_buffer_create(gpu, VK_BUFFER_USAGE_TRANSFER_DST_BIT, NULL,
                                (size_t)(t->row_pitch * (VkDeviceSize)height), &t->readback) != 0;
    }
    if (rc == 0)
        rc = create_commands(gpu, t);
    if (rc != 0) {
        demo_target_destroy(gpu, t);
        return rc;
    }
    return 0;
}

void demo_target_destroy(demo_gpu *gpu, demo_target *t) {
    VkDevice d = gpu->device;
    const VkAllocationCallbacks *a = gpu->allocator;
    if (t->fence)
        vkDestroyFence(d, t->fence, a);
    if (t->pool)
        vkDestroyCommandPool(d, t->pool, a);
    demo_buffer_destroy(gpu, &t->readback);
    if (t->framebuffer)
        vkDestroyFramebuffer(d, t->framebuffer, a);
    if (t->pass)
        vkDestroyRenderPass(d, t->pass, a);
    if (t->color_view)
        vkDestroyImageView(d, t->color_view, a);
    if (t->depth_view)
        vkDestroyImageView(d, t->depth_view, a);
    if (t->color)
        vkDestroyImage(d, t->color, a);
    if (t->depth)
        vkDestroyImage(d, t->depth, a);
    if (t->color_memory)
        vkFreeMemory(d, t->color_memory, a);
    if (t->depth_memory)
        vkFreeMemory(d, t->depth_memory, a);
    memset(t, 0, sizeof *t);
}

static int begin_commands(demo_gpu *gpu, demo_target *t) {
    VkResult vr = vkResetCommandBuffer(t->cmd, 0);
    VkCommandBufferBeginInfo bi = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
        .flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT,
    };
    if (vr == VK_SUCCESS)
        vr = vkBeginCommandBuffer(t->cmd, &bi);
    if (vr != VK_SUCCESS)
        return fail(gpu, 1, "vkBeginCommandBuffer failed (%d)", (int)vr);
    return 0;
}

/* Dynamic rendering: move both attachments into their layouts, then begin
 * rendering that clears them. */
static void begin_dynamic_rendering(demo_target *t, const VkClearValue cv[2],
                                    VkRect2D render_area) {
    VkImageMemoryBarrier to_att[2] = {
        {
            .sType = VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER,
            .dstAccessMask = VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT,
            .oldLayout = VK_IMAGE_LAYOUT_UNDEFINED,
            .newLayout = VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL,
            .srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
            .dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
            .image = t->color,
            .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1},
        },
        {
            .sType = VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER,
            .dstAccessMask = VK_ACCESS_DEPTH_STENCIL_ATTACHMENT_WRITE_BIT |
                             VK_ACCESS_DEPTH_STENCIL_ATTACHMENT_READ_BIT,
            .oldLayout = VK_IMAGE_LAYOUT_UNDEFINED,
            .newLayout = VK_IMAGE_LAYOUT_DEPTH_ATTACHMENT_OPTIMAL,
            .srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
            .dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
            .image = t->depth,
            .subresourceRange = {VK_IMAGE_ASPECT_DEPTH_BIT, 0, 1, 0, 1},
        },
    };
    vkCmdPipelineBarrier(t->cmd, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT,
                         VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT |
                             VK_PIPELINE_STAGE_EARLY_FRAGMENT_TESTS_BIT |
                             VK_PIPELINE_STAGE_LATE_FRAGMENT_TESTS_BIT,
                         0, 0, NULL, 0, NULL, 2, to_att);
    VkRenderingAttachmentInfo ca = {
        .sType = VK_STRUCTURE_TYPE_RENDERING_ATTACHMENT_INFO,
        .imageView = t->color_view,
        .imageLayout = VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL,
        .loadOp = VK_ATTACHMENT_LOAD_OP_CLEAR,
        .storeOp = VK_ATTACHMENT_STORE_OP_STORE,
        .clearValue = cv[0],
    };
    VkRenderingAttachmentInfo da = {
        .sType = VK_STRUCTURE_TYPE_RENDERING_ATTACHMENT_INFO,
        .imageView = t->depth_view,
        .imageLayout = VK_IMAGE_LAYOUT_DEPTH_ATTACHMENT_OPTIMAL,
        .loadOp = VK_ATTACHMENT_LOAD_OP_CLEAR,
        .storeOp = VK_ATTACHMENT_STORE_OP_DONT_CARE,
        .clearValue = cv[1],
    };
    VkRenderingInfo ri = {
        .sType = VK_STRUCTURE_TYPE_RENDERING_INFO,
        .renderArea = render_area,
        .layerCount = 1,
        .colorAttachmentCount = 1,
        .pColorAttachments = &ca,
        .pDepthAttachment = &da,
    };
    vkCmdBeginRendering(t->cmd, &ri);
}

/* Begin the pass (or dynamic rendering) that clears the target to clear and
 * depth 1. */
static void begin_rendering(demo_target *t, const float clear[4]) {
    VkClearValue cv[2];
    memset(cv, 0, sizeof cv);
    memcpy(cv[0].color.float32, clear, 4 * sizeof(float));
    cv[1].depthStencil.depth = 1.0f;
    VkRenderPassBeginInfo rbi = {
        .sType = VK_STRUCTURE_TYPE_RENDER_PASS_BEGIN_INFO,
        .renderPass = t->pass,
        .framebuffer = t->framebuffer,
        .renderArea = {{0, 0}, {(uint32_t)t->width, (uint32_t)t->height}},
        .clearValueCount = 2,
        .pClearValues = cv,
    };
    if (t->dynamic)
        begin_dynamic_rendering(t, cv, rbi.renderArea);
    else
        vkCmdBeginRenderPass(t->cmd, &rbi, VK_SUBPASS_CONTENTS_INLINE);
}

/* End rendering; the colour image is left in TRANSFER_SRC for the copy. */
static void end_rendering(demo_target *t) {
    if (t->dynamic) {
        vkCmdEndRendering(t->cmd);
        VkImageMemoryBarrier to_copy = {
            .sType = VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER,
            .srcAccessMask = VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT,
            .dstAccessMask = VK_ACCESS_TRANSFER_READ_BIT,
            .oldLayout = VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL,
            .newLayout = VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL,
            .srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
            .dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
            .image = t->color,
            .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1},
        };
        vkCmdPipelineBarrier(t->cmd, VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT,
                             VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 0, NULL, 0, NULL, 1, &to_copy);
    } else {
        vkCmdEndRenderPass(t->cmd);
    }
}

/* Copy the colour image into the readback buffer, visible to the host. */
static void record_readback(demo_target *t) {
    VkBufferImageCopy region = {
        .bufferOffset = 0,
        .bufferRowLength = (uint32_t)(t->row_pitch / 16),
        .imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1},
        .imageExtent = {(uint32_t)t->width, (uint32_t)t->height, 1},
    };
    vkCmdCopyImageToBuffer(t->cmd, t->color, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL,
                           t->readback.buffer, 1, &region);
    VkBufferMemoryBarrier hb = demo_host_read_barrier(t->readback.buffer);
    vkCmdPipelineBarrier(t->cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_HOST_BIT, 0, 0,
                         NULL, 1, &hb, 0, NULL);
}

static int submit_and_wait(demo_gpu *gpu, demo_target *t) {
    VkSubmitInfo si = {
        .sType = VK_STRUCTURE_TYPE_SUBMIT_INFO,
        .commandBufferCount = 1,
        .pCommandBuffers = &t->cmd,
    };
    VkResult vr = vkResetFences(gpu->device, 1, &t->fence);
    if (vr == VK_SUCCESS)
        vr = vkQueueSubmit(gpu->queue, 1, &si, t->fence);
    if (vr == VK_SUCCESS)
        vr = vkWaitForFences(gpu->device, 1, &t->fence, VK_TRUE, UINT64_MAX);
    if (vr != VK_SUCCESS)
        return fail(gpu, 1, "submitting the frame failed (%d)", (int)vr);
    return 0;
}

/* The readback buffer into rgba, honouring the row pitch. */
static int read_pixels(demo_gpu *gpu, const demo_target *t, float *rgba) {
    void *map = NULL;
    VkResult vr = vkMapMemory(gpu->device, t->readback.memory, 0, VK_WHOLE_SIZE, 0, &map);
    if (vr != VK_SUCCESS)
        return fail(gpu, 1, "vkMapMemory (readback) failed (%d)", (int)vr);
    for (int y = 0; y < t->height; ++y)
        memcpy(rgba + (size_t)y * (size_t)t->width * 4,
               (const unsigned char *)map + (VkDeviceSize)y * t->row_pitch, (size_t)t->width * 16);
    vkUnmapMemory(gpu->device, t->readback.memory);
    return 0;
}

int demo_target_render(demo_gpu *gpu, demo_target *t, const float clear[4], demo_record_fn record,
                       void *user, float *rgba) {
    if (begin_commands(gpu, t) != 0)
        return 1;
    begin_rendering(t, clear);
    VkViewport vp = {0.0f, 0.0f, (float)t->width, (float)t->height, 0.0f, 1.0f};
    VkRect2D sc = {{0, 0}, {(uint32_t)t->width, (uint32_t)t->height}};
    vkCmdSetViewport(t->cmd, 0, 1, &vp);
    vkCmdSetScissor(t->cmd, 0, 1, &sc);
    int rc = record ? record(user, t->cmd) : 0;
    end_rendering(t);
    /* rgba == NULL: a timed frame, no readback. */
    if (rgba)
        record_readback(t);
    VkResult vr = vkEndCommandBuffer(t->cmd);
    if (vr != VK_SUCCESS)
        return fail(gpu, 1, "vkEndCommandBuffer failed (%d)", (int)vr);
    if (rc != 0)
        return rc; /* recorded, but not worth submitting */
    if (submit_and_wait(gpu, t) != 0)
        return 1;
    if (!rgba)
        return 0;
    return read_pixels(gpu, t, rgba);
}
