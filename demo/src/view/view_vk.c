/* btf-view's Vulkan objects: instance and device for a window, the
 * swapchain and its recreation, the two-subpass render pass (scene into an
 * HDR attachment, then tone map + panel into the swapchain image), frames in
 * flight, and the screenshot readback. */
#include "view.h"

#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>

#include "view_shaders/view_tonemap_frag.h"
#include "view_shaders/view_tonemap_vert.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int fail(view_vk *vk, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(vk->gpu.error, sizeof vk->gpu.error, fmt, ap);
    va_end(ap);
    return 1;
}

const char *view_present_mode_name(VkPresentModeKHR mode) {
    switch (mode) {
    case VK_PRESENT_MODE_FIFO_KHR:
        return "fifo (vsync)";
    case VK_PRESENT_MODE_MAILBOX_KHR:
        return "mailbox";
    case VK_PRESENT_MODE_IMMEDIATE_KHR:
        return "immediate";
    case VK_PRESENT_MODE_FIFO_RELAXED_KHR:
        return "fifo relaxed";
    default:
        return "?";
    }
}

/* The instance with GLFW's surface extensions (and the layer when asked). */
static int create_instance(const view_vk_info *info, view_vk *vk) {
    uint32_t n_glfw = 0;
    const char **glfw_ext = glfwGetRequiredInstanceExtensions(&n_glfw);
    if (!glfw_ext)
        return fail(vk, "GLFW finds no Vulkan surface extensions for this display");
    const char *ext[16];
    uint32_t n = 0;
    for (uint32_t i = 0; i < n_glfw && n < 15; ++i)
        ext[n++] = glfw_ext[i];
    if (info->validation)
        ext[n++] = VK_EXT_DEBUG_UTILS_EXTENSION_NAME;
    /* warnings and errors (vk->gpu.verbose is 0), counted in vk->gpu.messages */
    VkDebugUtilsMessengerCreateInfoEXT mi = demo_messenger_info(&vk->gpu);
    VkApplicationInfo app = {
        .sType = VK_STRUCTURE_TYPE_APPLICATION_INFO,
        .pApplicationName = "btf-view",
        .apiVersion = VK_API_VERSION_1_2,
    };
    VkInstanceCreateInfo ii = demo_instance_info(info->validation, &mi, &app, ext, n);
    VkResult vr = vkCreateInstance(&ii, NULL, &vk->gpu.instance);
    if (vr != VK_SUCCESS) {
        vk->gpu.instance = VK_NULL_HANDLE;
        return fail(vk, "vkCreateInstance failed (%d)%s", (int)vr,
                    info->validation ? " (is VK_LAYER_KHRONOS_validation installed?)" : "");
    }
    return demo_gpu_create_messenger(&vk->gpu, info->validation, &mi);
}

static int pick_device(const view_vk_info *info, view_vk *vk) {
    uint32_t n = 0;
    VkPhysicalDevice devs[16];
    if (vkEnumeratePhysicalDevices(vk->gpu.instance, &n, NULL) != VK_SUCCESS || n == 0)
        return fail(vk, "no Vulkan device");
    if (n > 16)
        n = 16;
    VkResult vr = vkEnumeratePhysicalDevices(vk->gpu.instance, &n, devs);
    if (vr != VK_SUCCESS && vr != VK_INCOMPLETE)
        return fail(vk, "vkEnumeratePhysicalDevices failed (%d)", (int)vr);
    if (demo_gpu_choose_device(&vk->gpu, info->device_name, vk->surface, devs, n) == 0)
        return 0;
    return fail(vk, "no Vulkan 1.2 device that can present to the window%s%s%s",
                info->device_name ? " whose name contains '" : "",
                info->device_name ? info->device_name : "", info->device_name ? "'" : "");
}

static int create_device(view_vk *vk) {
    float priority = 1.0f;
    VkDeviceQueueCreateInfo qi = {
        .sType = VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO,
        .queueFamilyIndex = vk->gpu.family,
        .queueCount = 1,
        .pQueuePriorities = &priority,
    };
    const char *ext = VK_KHR_SWAPCHAIN_EXTENSION_NAME;
    VkDeviceCreateInfo di = {
        .sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO,
        .queueCreateInfoCount = 1,
        .pQueueCreateInfos = &qi,
        .enabledExtensionCount = 1,
        .ppEnabledExtensionNames = &ext,
    };
    VkResult vr = vkCreateDevice(vk->gpu.physical, &di, NULL, &vk->gpu.device);
    if (vr != VK_SUCCESS) {
        vk->gpu.device = VK_NULL_HANDLE;
        return fail(vk, "vkCreateDevice failed (%d)", (int)vr);
    }
    vkGetDeviceQueue(vk->gpu.device, vk->gpu.family, 0, &vk->gpu.queue);
    return 0;
}

/* sRGB formats first (the hardware encodes), else any 8-bit UNORM (the shader does). */
static int choose_surface_format(view_vk *vk) {
    uint32_t n = 0;
    VkSurfaceFormatKHR fmts[64];
    vkGetPhysicalDeviceSurfaceFormatsKHR(vk->gpu.physical, vk->surface, &n, NULL);
    if (n > 64)
        n = 64;
    if (n == 0 ||
        vkGetPhysicalDeviceSurfaceFormatsKHR(vk->gpu.physical, vk->surface, &n, fmts) < VK_SUCCESS)
        return fail(vk, "the surface reports no formats");
    const VkFormat srgb[] = {VK_FORMAT_B8G8R8A8_SRGB, VK_FORMAT_R8G8B8A8_SRGB};
    const VkFormat unorm[] = {VK_FORMAT_B8G8R8A8_UNORM, VK_FORMAT_R8G8B8A8_UNORM};
    for (int pass = 0; pass < 2; ++pass)
        for (int k = 0; k < 2; ++k)
            for (uint32_t i = 0; i < n; ++i)
                if (fmts[i].format == (pass ? unorm : srgb)[k] &&
                    fmts[i].colorSpace == VK_COLOR_SPACE_SRGB_NONLINEAR_KHR) {
                    vk->surface_format = fmts[i];
                    vk->manual_srgb = pass;
                    return 0;
                }
    return fail(vk, "the surface offers no 8-bit RGBA format (first: %d)", (int)fmts[0].format);
}

static void choose_present_mode(const view_vk_info *info, view_vk *vk) {
    vk->present_mode = VK_PRESENT_MODE_FIFO_KHR; /* always there */
    if (info->vsync)
        return;
    uint32_t n = 0;
    VkPresentModeKHR modes[16];
    vkGetPhysicalDeviceSurfacePresentModesKHR(vk->gpu.physical, vk->surface, &n, NULL);
    if (n > 16)
        n = 16;
    vkGetPhysicalDeviceSurfacePresentModesKHR(vk->gpu.physical, vk->surface, &n, modes);
    int mailbox = 0, immediate = 0;
    for (uint32_t i = 0; i < n; ++i) {
        mailbox |= modes[i] == VK_PRESENT_MODE_MAILBOX_KHR;
        immediate |= modes[i] == VK_PRESENT_MODE_IMMEDIATE_KHR;
    }
    if (mailbox)
        vk->present_mode = VK_PRESENT_MODE_MAILBOX_KHR;
    else if (immediate)
        vk->present_mode = VK_PRESENT_MODE_IMMEDIATE_KHR;
    else
        printf("--no-vsync: the surface offers neither MAILBOX nor IMMEDIATE (%u mode%s): FIFO\n",
               n, n == 1 ? "" : "s");
}

/* Subpass 0: HDR colour + depth (libbtf_vk's pass and subpass); subpass 1:
 * the HDR attachment as input, the swapchain image as colour (tone map,
 * then ImGui). */
static int create_render_pass(view_vk *vk) {
    VkAttachmentDescription att[3] = {
        {0, VIEW_HDR_FORMAT, VK_SAMPLE_COUNT_1_BIT, VK_ATTACHMENT_LOAD_OP_CLEAR,
         VK_ATTACHMENT_STORE_OP_DONT_CARE, VK_ATTACHMENT_LOAD_OP_DONT_CARE,
         VK_ATTACHMENT_STORE_OP_DONT_CARE, VK_IMAGE_LAYOUT_UNDEFINED,
         VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL},
        {0, VIEW_DEPTH_FORMAT, VK_SAMPLE_COUNT_1_BIT, VK_ATTACHMENT_LOAD_OP_CLEAR,
         VK_ATTACHMENT_STORE_OP_DONT_CARE, VK_ATTACHMENT_LOAD_OP_DONT_CARE,
         VK_ATTACHMENT_STORE_OP_DONT_CARE, VK_IMAGE_LAYOUT_UNDEFINED,
         VK_IMAGE_LAYOUT_DEPTH_STENCIL_ATTACHMENT_OPTIMAL},
        {0, vk->surface_format.format, VK_SAMPLE_COUNT_1_BIT, VK_ATTACHMENT_LOAD_OP_DONT_CARE,
         VK_ATTACHMENT_STORE_OP_STORE, VK_ATTACHMENT_LOAD_OP_DONT_CARE,
         VK_ATTACHMENT_STORE_OP_DONT_CARE, VK_IMAGE_LAYOUT_UNDEFINED,
         VK_IMAGE_LAYOUT_PRESENT_SRC_KHR},
    };
    VkAttachmentReference hdr_out = {0, VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL};
    VkAttachmentReference depth = {1, VK_IMAGE_LAYOUT_DEPTH_STENCIL_ATTACHMENT_OPTIMAL};
    VkAttachmentReference hdr_in = {0, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkAttachmentReference swap = {2, VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL};
    VkSubpassDescription sub[2] = {
        {.pipelineBindPoint = VK_PIPELINE_BIND_POINT_GRAPHICS,
         .colorAttachmentCount = 1,
         .pColorAttachments = &hdr_out,
         .pDepthStencilAttachment = &depth},
        {.pipelineBindPoint = VK_PIPELINE_BIND_POINT_GRAPHICS,
         .inputAttachmentCount = 1,
         .pInputAttachments = &hdr_in,
         .colorAttachmentCount = 1,
         .pColorAttachments = &swap},
    };
    const VkPipelineStageFlags attach = VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT |
                                        VK_PIPELINE_STAGE_EARLY_FRAGMENT_TESTS_BIT |
                                        VK_PIPELINE_STAGE_LATE_FRAGMENT_TESTS_BIT;
    VkSubpassDependency dep[4] = {
        /* The previous frame's use of the shared HDR and depth images (and
         * its tone-map read) before this frame's clears. */
        {VK_SUBPASS_EXTERNAL, 0, attach | VK_PIPELINE_STAGE_FRAGMENT_SHADER_BIT, attach,
         VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT | VK_ACCESS_DEPTH_STENCIL_ATTACHMENT_WRITE_BIT,
         VK_ACCESS_COLOR_ATTACHMENT_READ_BIT | VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT |
             VK_ACCESS_DEPTH_STENCIL_ATTACHMENT_READ_BIT |
             VK_ACCESS_DEPTH_STENCIL_ATTACHMENT_WRITE_BIT,
         0},
        /* The scene's colour, read by the tone map. */
        {0, 1, VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT, VK_PIPELINE_STAGE_FRAGMENT_SHADER_BIT,
         VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT, VK_ACCESS_INPUT_ATTACHMENT_READ_BIT,
         VK_DEPENDENCY_BY_REGION_BIT},
        /* The acquired image (the acquire semaphore waits at colour output). */
        {VK_SUBPASS_EXTERNAL, 1, VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT,
         VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT, 0, VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT, 0},
        /* A screenshot copies the presented image after the pass. */
        {1, VK_SUBPASS_EXTERNAL, VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT,
         VK_PIPELINE_STAGE_TRANSFER_BIT, VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT,
         VK_ACCESS_TRANSFER_READ_BIT, 0},
    };
    VkRenderPassCreateInfo rpi = {
        .sType = VK_STRUCTURE_TYPE_RENDER_PASS_CREATE_INFO,
        .attachmentCount = 3,
        .pAttachments = att,
        .subpassCount = 2,
        .pSubpasses = sub,
        .dependencyCount = 4,
        .pDependencies = dep,
    };
    if (vkCreateRenderPass(vk->gpu.device, &rpi, NULL, &vk->pass) != VK_SUCCESS) {
        vk->pass = VK_NULL_HANDLE;
        return fail(vk, "vkCreateRenderPass failed");
    }
    return 0;
}

/* The tone map of subpass 1: a full-screen triangle reading the HDR input. */
static int create_tone_map(view_vk *vk) {
    VkDevice d = vk->gpu.device;
    VkDescriptorSetLayoutBinding b = {0, VK_DESCRIPTOR_TYPE_INPUT_ATTACHMENT, 1,
                                      VK_SHADER_STAGE_FRAGMENT_BIT, NULL};
    VkDescriptorSetLayoutCreateInfo li = {
        .sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO,
        .bindingCount = 1,
        .pBindings = &b,
    };
    VkPushConstantRange pc = {VK_SHADER_STAGE_FRAGMENT_BIT, 0, sizeof(int32_t)};
    VkPipelineLayoutCreateInfo pli = {
        .sType = VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO,
        .setLayoutCount = 1,
        .pSetLayouts = &vk->tone_set_layout,
        .pushConstantRangeCount = 1,
        .pPushConstantRanges = &pc,
    };
    VkDescriptorPoolSize ps = {VK_DESCRIPTOR_TYPE_INPUT_ATTACHMENT, 1};
    VkDescriptorPoolCreateInfo pi = {
        .sType = VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO,
        .maxSets = 1,
        .poolSizeCount = 1,
        .pPoolSizes = &ps,
    };
    if (vkCreateDescriptorSetLayout(d, &li, NULL, &vk->tone_set_layout) != VK_SUCCESS ||
        vkCreatePipelineLayout(d, &pli, NULL, &vk->tone_layout) != VK_SUCCESS ||
        vkCreateDescriptorPool(d, &pi, NULL, &vk->tone_pool) != VK_SUCCESS)
        return fail(vk, "tone map: layouts or pool failed");
    VkDescriptorSetAllocateInfo ai = {
        .sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO,
        .descriptorPool = vk->tone_pool,
        .descriptorSetCount = 1,
        .pSetLayouts = &vk->tone_set_layout,
    };
    if (vkAllocateDescriptorSets(d, &ai, &vk->tone_set) != VK_SUCCESS)
        return fail(vk, "tone map: vkAllocateDescriptorSets failed");
    VkShaderModule vs =
        demo_shader_module(&vk->gpu, view_tonemap_vert_spv, sizeof view_tonemap_vert_spv);
    VkShaderModule fs =
        demo_shader_module(&vk->gpu, view_tonemap_frag_spv, sizeof view_tonemap_frag_spv);
    VkPipelineShaderStageCreateInfo st[2] = {
        {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO, NULL, 0, VK_SHADER_STAGE_VERTEX_BIT,
         vs, "main", NULL},
        {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO, NULL, 0, VK_SHADER_STAGE_FRAGMENT_BIT,
         fs, "main", NULL},
    };
    VkPipelineVertexInputStateCreateInfo vi = {
        .sType = VK_STRUCTURE_TYPE_PIPELINE_VERTEX_INPUT_STATE_CREATE_INFO};
    demo_pipeline_state state;
    VkGraphicsPipelineCreateInfo gi =
        demo_pipeline_info(&state, st, &vi, vk->tone_layout, vk->pass, 1);
    VkResult vr =
        vs && fs ? vkCreateGraphicsPipelines(d, VK_NULL_HANDLE, 1, &gi, NULL, &vk->tone_pipeline)
                 : VK_ERROR_INITIALIZATION_FAILED;
    if (vs)
        vkDestroyShaderModule(d, vs, NULL);
    if (fs)
        vkDestroyShaderModule(d, fs, NULL);
    if (vr != VK_SUCCESS) {
        vk->tone_pipeline = VK_NULL_HANDLE;
        return fail(vk, "tone map: vkCreateGraphicsPipelines failed (%d)", (int)vr);
    }
    return 0;
}

static int create_commands(view_vk *vk) {
    VkDevice d = vk->gpu.device;
    VkCommandPoolCreateInfo pi = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
        .flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT,
        .queueFamilyIndex = vk->gpu.family,
    };
    if (vkCreateCommandPool(d, &pi, NULL, &vk->pool) != VK_SUCCESS) {
        vk->pool = VK_NULL_HANDLE;
        return fail(vk, "vkCreateCommandPool failed");
    }
    for (int i = 0; i < VIEW_FRAMES_IN_FLIGHT; ++i) {
        view_frame *f = &vk->frames[i];
        VkCommandBufferAllocateInfo ai = {
            .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
            .commandPool = vk->pool,
            .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY,
            .commandBufferCount = 1,
        };
        /* Signalled: the first wait on a slot returns at once. */
        VkFenceCreateInfo fi = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO,
                                .flags = VK_FENCE_CREATE_SIGNALED_BIT};
        VkSemaphoreCreateInfo si = {.sType = VK_STRUCTURE_TYPE_SEMAPHORE_CREATE_INFO};
        if (vkAllocateCommandBuffers(d, &ai, &f->cmd) != VK_SUCCESS ||
            vkCreateFence(d, &fi, NULL, &f->fence) != VK_SUCCESS ||
            vkCreateSemaphore(d, &si, NULL, &f->acquired) != VK_SUCCESS)
            return fail(vk, "frame %d: command buffer, fence or semaphore failed", i);
    }
    return 0;
}

static int create_attachment(view_vk *vk, VkFormat format, VkImageUsageFlags usage,
                             VkImageAspectFlags aspect, VkImage *image, VkDeviceMemory *memory,
                             VkImageView *view) {
    VkDevice d = vk->gpu.device;
    VkImageCreateInfo ii = {
        .sType = VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO,
        .imageType = VK_IMAGE_TYPE_2D,
        .format = format,
        .extent = {vk->extent.width, vk->extent.height, 1},
        .mipLevels = 1,
        .arrayLayers = 1,
        .samples = VK_SAMPLE_COUNT_1_BIT,
        .tiling = VK_IMAGE_TILING_OPTIMAL,
        .usage = usage,
        .initialLayout = VK_IMAGE_LAYOUT_UNDEFINED,
    };
    if (vkCreateImage(d, &ii, NULL, image) != VK_SUCCESS) {
        *image = VK_NULL_HANDLE;
        return fail(vk, "vkCreateImage (attachment) failed");
    }
    VkMemoryRequirements req;
    vkGetImageMemoryRequirements(d, *image, &req);
    int type = demo_memory_type(&vk->gpu, req.memoryTypeBits, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT);
    if (type < 0)
        type = demo_memory_type(&vk->gpu, req.memoryTypeBits, 0);
    VkMemoryAllocateInfo ai = {
        .sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
        .allocationSize = req.size,
        .memoryTypeIndex = (uint32_t)type,
    };
    if (type < 0 || vkAllocateMemory(d, &ai, NULL, memory) != VK_SUCCESS) {
        *memory = VK_NULL_HANDLE;
        return fail(vk, "attachment memory (%llu bytes) failed", (unsigned long long)req.size);
    }
    VkImageViewCreateInfo vi = demo_image_view_info(*image, format, aspect);
    if (vkBindImageMemory(d, *image, *memory, 0) != VK_SUCCESS ||
        vkCreateImageView(d, &vi, NULL, view) != VK_SUCCESS) {
        *view = VK_NULL_HANDLE;
        return fail(vk, "attachment view failed");
    }
    return 0;
}

/* What depends on the swapchain: image views, framebuffers, the HDR and
 * depth attachments, the tone map's input descriptor, the semaphores. */
static void destroy_sized(view_vk *vk) {
    VkDevice d = vk->gpu.device;
    for (uint32_t i = 0; i < VIEW_MAX_IMAGES; ++i) {
        if (vk->framebuffers[i])
            vkDestroyFramebuffer(d, vk->framebuffers[i], NULL);
        if (vk->views[i])
            vkDestroyImageView(d, vk->views[i], NULL);
        if (vk->rendered[i])
            vkDestroySemaphore(d, vk->rendered[i], NULL);
        vk->framebuffers[i] = VK_NULL_HANDLE;
        vk->views[i] = VK_NULL_HANDLE;
        vk->rendered[i] = VK_NULL_HANDLE;
    }
    if (vk->hdr_view)
        vkDestroyImageView(d, vk->hdr_view, NULL);
    if (vk->depth_view)
        vkDestroyImageView(d, vk->depth_view, NULL);
    if (vk->hdr)
        vkDestroyImage(d, vk->hdr, NULL);
    if (vk->depth)
        vkDestroyImage(d, vk->depth, NULL);
    if (vk->hdr_memory)
        vkFreeMemory(d, vk->hdr_memory, NULL);
    if (vk->depth_memory)
        vkFreeMemory(d, vk->depth_memory, NULL);
    vk->hdr_view = vk->depth_view = VK_NULL_HANDLE;
    vk->hdr = vk->depth = VK_NULL_HANDLE;
    vk->hdr_memory = vk->depth_memory = VK_NULL_HANDLE;
    demo_buffer_destroy(&vk->gpu, &vk->readback);
}

static int create_swapchain(view_vk *vk, int width, int height) {
    VkSurfaceCapabilitiesKHR caps;
    if (vkGetPhysicalDeviceSurfaceCapabilitiesKHR(vk->gpu.physical, vk->surface, &caps) !=
        VK_SUCCESS)
        return fail(vk, "vkGetPhysicalDeviceSurfaceCapabilitiesKHR failed");
    VkExtent2D e = caps.currentExtent;
    if (e.width == UINT32_MAX) {
        e.width = (uint32_t)width;
        e.height = (uint32_t)height;
    }
    if (e.width < caps.minImageExtent.width)
        e.width = caps.minImageExtent.width;
    if (e.height < caps.minImageExtent.height)
        e.height = caps.minImageExtent.height;
    if (e.width > caps.maxImageExtent.width)
        e.width = caps.maxImageExtent.width;
    if (e.height > caps.maxImageExtent.height)
        e.height = caps.maxImageExtent.height;
    if (e.width == 0 || e.height == 0)
        return fail(vk, "the window has no area");
    vk->extent = e;
    uint32_t want = caps.minImageCount + 1;
    if (caps.maxImageCount && want > caps.maxImageCount)
        want = caps.maxImageCount;
    if (want > VIEW_MAX_IMAGES)
        want = VIEW_MAX_IMAGES;
    vk->min_images = caps.minImageCount < 2 ? 2 : caps.minImageCount;
    vk->can_copy = (caps.supportedUsageFlags & VK_IMAGE_USAGE_TRANSFER_SRC_BIT) != 0;
    VkSwapchainKHR old = vk->swapchain;
    VkSwapchainCreateInfoKHR si = {
        .sType = VK_STRUCTURE_TYPE_SWAPCHAIN_CREATE_INFO_KHR,
        .surface = vk->surface,
        .minImageCount = want,
        .imageFormat = vk->surface_format.format,
        .imageColorSpace = vk->surface_format.colorSpace,
        .imageExtent = e,
        .imageArrayLayers = 1,
        .imageUsage = VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT |
                      (vk->can_copy ? VK_IMAGE_USAGE_TRANSFER_SRC_BIT : 0u),
        .imageSharingMode = VK_SHARING_MODE_EXCLUSIVE,
        .preTransform = caps.currentTransform,
        .compositeAlpha = (caps.supportedCompositeAlpha & VK_COMPOSITE_ALPHA_OPAQUE_BIT_KHR)
                              ? VK_COMPOSITE_ALPHA_OPAQUE_BIT_KHR
                              : (VkCompositeAlphaFlagBitsKHR)(caps.supportedCompositeAlpha &
                                                              -caps.supportedCompositeAlpha),
        .presentMode = vk->present_mode,
        .clipped = VK_TRUE,
        .oldSwapchain = old,
    };
    VkResult vr = vkCreateSwapchainKHR(vk->gpu.device, &si, NULL, &vk->swapchain);
    if (old)
        vkDestroySwapchainKHR(vk->gpu.device, old, NULL);
    if (vr != VK_SUCCESS) {
        vk->swapchain = VK_NULL_HANDLE;
        return fail(vk, "vkCreateSwapchainKHR failed (%d)", (int)vr);
    }
    uint32_t n = 0;
    vkGetSwapchainImagesKHR(vk->gpu.device, vk->swapchain, &n, NULL);
    if (n > VIEW_MAX_IMAGES)
        return fail(vk, "the swapchain has %u images (at most %d)", n, VIEW_MAX_IMAGES);
    vkGetSwapchainImagesKHR(vk->gpu.device, vk->swapchain, &n, vk->images);
    vk->n_images = n;
    return 0;
}

static int create_sized(view_vk *vk) {
    VkDevice d = vk->gpu.device;
    if (create_attachment(vk, VIEW_HDR_FORMAT,
                          VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT | VK_IMAGE_USAGE_INPUT_ATTACHMENT_BIT,
                          VK_IMAGE_ASPECT_COLOR_BIT, &vk->hdr, &vk->hdr_memory,
                          &vk->hdr_view) != 0 ||
        create_attachment(vk, VIEW_DEPTH_FORMAT, VK_IMAGE_USAGE_DEPTH_STENCIL_ATTACHMENT_BIT,
                          VK_IMAGE_ASPECT_DEPTH_BIT, &vk->depth, &vk->depth_memory,
                          &vk->depth_view) != 0)
        return 1;
    for (uint32_t i = 0; i < vk->n_images; ++i) {
        VkImageViewCreateInfo vi = {
            .sType = VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO,
            .image = vk->images[i],
            .viewType = VK_IMAGE_VIEW_TYPE_2D,
            .format = vk->surface_format.format,
            .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1},
        };
        if (vkCreateImageView(d, &vi, NULL, &vk->views[i]) != VK_SUCCESS) {
            vk->views[i] = VK_NULL_HANDLE;
            return fail(vk, "swapchain image view failed");
        }
        VkImageView att[3] = {vk->hdr_view, vk->depth_view, vk->views[i]};
        VkFramebufferCreateInfo fi = {
            .sType = VK_STRUCTURE_TYPE_FRAMEBUFFER_CREATE_INFO,
            .renderPass = vk->pass,
            .attachmentCount = 3,
            .pAttachments = att,
            .width = vk->extent.width,
            .height = vk->extent.height,
            .layers = 1,
        };
        VkSemaphoreCreateInfo si = {.sType = VK_STRUCTURE_TYPE_SEMAPHORE_CREATE_INFO};
        if (vkCreateFramebuffer(d, &fi, NULL, &vk->framebuffers[i]) != VK_SUCCESS) {
            vk->framebuffers[i] = VK_NULL_HANDLE;
            return fail(vk, "vkCreateFramebuffer failed");
        }
        if (vkCreateSemaphore(d, &si, NULL, &vk->rendered[i]) != VK_SUCCESS) {
            vk->rendered[i] = VK_NULL_HANDLE;
            return fail(vk, "vkCreateSemaphore failed");
        }
    }
    VkDescriptorImageInfo ii = {VK_NULL_HANDLE, vk->hdr_view,
                                VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkWriteDescriptorSet w = {
        .sType = VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET,
        .dstSet = vk->tone_set,
        .descriptorCount = 1,
        .descriptorType = VK_DESCRIPTOR_TYPE_INPUT_ATTACHMENT,
        .pImageInfo = &ii,
    };
    vkUpdateDescriptorSets(d, 1, &w, 0, NULL);
    if (vk->can_copy &&
        demo_buffer_create(&vk->gpu, VK_BUFFER_USAGE_TRANSFER_DST_BIT, NULL,
                           (size_t)vk->extent.width * vk->extent.height * 4, &vk->readback) != 0)
        return 1;
    return 0;
}

int view_vk_recreate(view_vk *vk, int width, int height) {
    vkDeviceWaitIdle(vk->gpu.device);
    destroy_sized(vk);
    if (create_swapchain(vk, width, height) != 0 || create_sized(vk) != 0)
        return 1;
    ++vk->recreations;
    return 0;
}

static int create_ui_pool(view_vk *vk) {
    VkDescriptorPoolSize ps = {VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, 8};
    VkDescriptorPoolCreateInfo pi = {
        .sType = VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO,
        .flags = VK_DESCRIPTOR_POOL_CREATE_FREE_DESCRIPTOR_SET_BIT,
        .maxSets = 8,
        .poolSizeCount = 1,
        .pPoolSizes = &ps,
    };
    if (vkCreateDescriptorPool(vk->gpu.device, &pi, NULL, &vk->ui_pool) != VK_SUCCESS) {
        vk->ui_pool = VK_NULL_HANDLE;
        return fail(vk, "vkCreateDescriptorPool (ImGui) failed");
    }
    return 0;
}

int view_vk_create(const view_vk_info *info, view_vk *vk) {
    memset(vk, 0, sizeof *vk);
    if (create_instance(info, vk) != 0)
        return 1;
    VkResult vr = glfwCreateWindowSurface(vk->gpu.instance, info->window, NULL, &vk->surface);
    if (vr != VK_SUCCESS) {
        vk->surface = VK_NULL_HANDLE;
        return fail(vk, "glfwCreateWindowSurface failed (%d)", (int)vr);
    }
    if (pick_device(info, vk) != 0 || create_device(vk) != 0 || choose_surface_format(vk) != 0)
        return 1;
    choose_present_mode(info, vk);
    int w = 0, h = 0;
    glfwGetFramebufferSize(info->window, &w, &h);
    if (create_render_pass(vk) != 0 || create_tone_map(vk) != 0 || create_commands(vk) != 0 ||
        create_ui_pool(vk) != 0 || create_swapchain(vk, w, h) != 0 || create_sized(vk) != 0)
        return 1;
    return 0;
}

void view_vk_destroy(view_vk *vk) {
    VkDevice d = vk->gpu.device;
    if (d) {
        vkDeviceWaitIdle(d);
        destroy_sized(vk);
        for (int i = 0; i < VIEW_FRAMES_IN_FLIGHT; ++i) {
            if (vk->frames[i].fence)
                vkDestroyFence(d, vk->frames[i].fence, NULL);
            if (vk->frames[i].acquired)
                vkDestroySemaphore(d, vk->frames[i].acquired, NULL);
        }
        if (vk->pool)
            vkDestroyCommandPool(d, vk->pool, NULL);
        if (vk->ui_pool)
            vkDestroyDescriptorPool(d, vk->ui_pool, NULL);
        if (vk->tone_pipeline)
            vkDestroyPipeline(d, vk->tone_pipeline, NULL);
        if (vk->tone_pool)
            vkDestroyDescriptorPool(d, vk->tone_pool, NULL);
        if (vk->tone_layout)
            vkDestroyPipelineLayout(d, vk->tone_layout, NULL);
        if (vk->tone_set_layout)
            vkDestroyDescriptorSetLayout(d, vk->tone_set_layout, NULL);
        if (vk->pass)
            vkDestroyRenderPass(d, vk->pass, NULL);
        if (vk->swapchain)
            vkDestroySwapchainKHR(d, vk->swapchain, NULL);
    }
    if (vk->surface)
        vkDestroySurfaceKHR(vk->gpu.instance, vk->surface, NULL);
    vk->surface = VK_NULL_HANDLE;
    demo_gpu_destroy(&vk->gpu); /* device, messenger, instance */
}

int view_vk_wait_frames(view_vk *vk) {
    VkFence f[VIEW_FRAMES_IN_FLIGHT];
    for (int i = 0; i < VIEW_FRAMES_IN_FLIGHT; ++i)
        f[i] = vk->frames[i].fence;
    if (vkWaitForFences(vk->gpu.device, VIEW_FRAMES_IN_FLIGHT, f, VK_TRUE, UINT64_MAX) !=
        VK_SUCCESS)
        return fail(vk, "vkWaitForFences failed");
    return 0;
}

int view_vk_begin_frame(view_vk *vk, uint32_t *image) {
    view_frame *f = &vk->frames[vk->frame];
    if (vkWaitForFences(vk->gpu.device, 1, &f->fence, VK_TRUE, UINT64_MAX) != VK_SUCCESS)
        return fail(vk, "vkWaitForFences failed"), -1;
    VkResult vr = vkAcquireNextImageKHR(vk->gpu.device, vk->swapchain, UINT64_MAX, f->acquired,
                                        VK_NULL_HANDLE, image);
    if (vr == VK_ERROR_OUT_OF_DATE_KHR)
        return 1; /* nothing signalled: the semaphore stays unsignalled */
    if (vr != VK_SUCCESS && vr != VK_SUBOPTIMAL_KHR)
        return fail(vk, "vkAcquireNextImageKHR failed (%d)", (int)vr), -1;
    return 0;
}

/* After the pass: the presented image to the readback buffer and back. */
static void record_copy(view_vk *vk, VkCommandBuffer cmd, VkImage image) {
    VkImageMemoryBarrier b = {
        .sType = VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER,
        .srcAccessMask = VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT,
        .dstAccessMask = VK_ACCESS_TRANSFER_READ_BIT,
        .oldLayout = VK_IMAGE_LAYOUT_PRESENT_SRC_KHR,
        .newLayout = VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL,
        .srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
        .dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
        .image = image,
        .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1},
    };
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT,
                         VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 0, NULL, 0, NULL, 1, &b);
    VkBufferImageCopy region = {
        .imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1},
        .imageExtent = {vk->extent.width, vk->extent.height, 1},
    };
    vkCmdCopyImageToBuffer(cmd, image, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, vk->readback.buffer, 1,
                           &region);
    b.srcAccessMask = VK_ACCESS_TRANSFER_READ_BIT;
    b.dstAccessMask = 0;
    b.oldLayout = VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL;
    b.newLayout = VK_IMAGE_LAYOUT_PRESENT_SRC_KHR;
    VkBufferMemoryBarrier hb = demo_host_read_barrier(vk->readback.buffer);
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT,
                         VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT | VK_PIPELINE_STAGE_HOST_BIT, 0, 0,
                         NULL, 1, &hb, 1, &b);
}

/* The readback buffer (BGRA or RGBA 8-bit) as RGB, top row first. */
static int read_shot(view_vk *vk, unsigned char *rgb) {
    void *map = NULL;
    if (vkMapMemory(vk->gpu.device, vk->readback.memory, 0, VK_WHOLE_SIZE, 0, &map) != VK_SUCCESS)
        return fail(vk, "vkMapMemory (screenshot) failed");
    const unsigned char *p = map;
    int bgr = vk->surface_format.format == VK_FORMAT_B8G8R8A8_SRGB ||
              vk->surface_format.format == VK_FORMAT_B8G8R8A8_UNORM;
    size_t n = (size_t)vk->extent.width * vk->extent.height;
    for (size_t i = 0; i < n; ++i) {
        rgb[3 * i + 0] = p[4 * i + (bgr ? 2 : 0)];
        rgb[3 * i + 1] = p[4 * i + 1];
        rgb[3 * i + 2] = p[4 * i + (bgr ? 0 : 2)];
    }
    vkUnmapMemory(vk->gpu.device, vk->readback.memory);
    return 0;
}

int view_vk_end_frame(view_vk *vk, uint32_t image, const view_record *rec, unsigned char *shot) {
    view_frame *f = &vk->frames[vk->frame];
    VkCommandBuffer cmd = f->cmd;
    VkCommandBufferBeginInfo bi = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
        .flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT,
    };
    if (vkResetCommandBuffer(cmd, 0) != VK_SUCCESS || vkBeginCommandBuffer(cmd, &bi) != VK_SUCCESS)
        return fail(vk, "vkBeginCommandBuffer failed"), -1;
    VkClearValue cv[3];
    memset(cv, 0, sizeof cv);
    cv[0].color.float32[0] = 0.02f; /* btf-demo's background */
    cv[0].color.float32[1] = 0.02f;
    cv[0].color.float32[2] = 0.025f;
    cv[0].color.float32[3] = 1.0f;
    cv[1].depthStencil.depth = 1.0f;
    VkRenderPassBeginInfo rbi = {
        .sType = VK_STRUCTURE_TYPE_RENDER_PASS_BEGIN_INFO,
        .renderPass = vk->pass,
        .framebuffer = vk->framebuffers[image],
        .renderArea = {{0, 0}, vk->extent},
        .clearValueCount = 3,
        .pClearValues = cv,
    };
    vkCmdBeginRenderPass(cmd, &rbi, VK_SUBPASS_CONTENTS_INLINE);
    VkViewport vp = {0.0f, 0.0f, (float)vk->extent.width, (float)vk->extent.height, 0.0f, 1.0f};
    VkRect2D sc = {{0, 0}, vk->extent};
    vkCmdSetViewport(cmd, 0, 1, &vp);
    vkCmdSetScissor(cmd, 0, 1, &sc);
    int rc = rec->scene ? rec->scene(rec->user, cmd) : 0;
    vkCmdNextSubpass(cmd, VK_SUBPASS_CONTENTS_INLINE);
    vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, vk->tone_pipeline);
    vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, vk->tone_layout, 0, 1,
                            &vk->tone_set, 0, NULL);
    int32_t manual = vk->manual_srgb;
    vkCmdPushConstants(cmd, vk->tone_layout, VK_SHADER_STAGE_FRAGMENT_BIT, 0, sizeof manual,
                       &manual);
    vkCmdSetViewport(cmd, 0, 1, &vp);
    vkCmdSetScissor(cmd, 0, 1, &sc);
    vkCmdDraw(cmd, 3, 1, 0, 0);
    if (rec->overlay)
        rec->overlay(rec->user, cmd);
    vkCmdEndRenderPass(cmd);
    int copy = shot && vk->can_copy;
    if (copy)
        record_copy(vk, cmd, vk->images[image]);
    if (vkEndCommandBuffer(cmd) != VK_SUCCESS)
        return fail(vk, "vkEndCommandBuffer failed"), -1;
    if (rc != 0)
        return fail(vk, "recording the scene failed"), -1;
    VkPipelineStageFlags wait = VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT;
    VkSubmitInfo si = {
        .sType = VK_STRUCTURE_TYPE_SUBMIT_INFO,
        .waitSemaphoreCount = 1,
        .pWaitSemaphores = &f->acquired,
        .pWaitDstStageMask = &wait,
        .commandBufferCount = 1,
        .pCommandBuffers = &cmd,
        .signalSemaphoreCount = 1,
        .pSignalSemaphores = &vk->rendered[image],
    };
    if (vkResetFences(vk->gpu.device, 1, &f->fence) != VK_SUCCESS ||
        vkQueueSubmit(vk->gpu.queue, 1, &si, f->fence) != VK_SUCCESS)
        return fail(vk, "vkQueueSubmit failed"), -1;
    VkPresentInfoKHR pi = {
        .sType = VK_STRUCTURE_TYPE_PRESENT_INFO_KHR,
        .waitSemaphoreCount = 1,
        .pWaitSemaphores = &vk->rendered[image],
        .swapchainCount = 1,
        .pSwapchains = &vk->swapchain,
        .pImageIndices = &image,
    };
    VkResult vr = vkQueuePresentKHR(vk->gpu.queue, &pi);
    vk->frame = (vk->frame + 1) % VIEW_FRAMES_IN_FLIGHT;
    if (copy) {
        if (vkWaitForFences(vk->gpu.device, 1, &f->fence, VK_TRUE, UINT64_MAX) != VK_SUCCESS ||
            read_shot(vk, shot) != 0)
            return fail(vk, "screenshot readback failed"), -1;
    } else if (shot) {
        return fail(vk, "the swapchain images cannot be copied (no TRANSFER_SRC usage)"), -1;
    }
    if (vr == VK_ERROR_OUT_OF_DATE_KHR || vr == VK_SUBOPTIMAL_KHR)
        return 1;
    if (vr != VK_SUCCESS)
        return fail(vk, "vkQueuePresentKHR failed (%d)", (int)vr), -1;
    return 0;
}
