/* An engine's view of btfkit: built against the *installed* headers and
 * libraries only (tests/test_consumer.sh builds it with CMake and with
 * pkg-config). It writes a small material with libbtf_fit and loads it back,
 * creates its own Vulkan instance, device and render pass, hands them to
 * libbtf_vk, renders one frame offscreen and checks the pixels: finite, lit
 * where the patch is, exactly the clear colour elsewhere.
 *
 * usage: btfkit-consumer WORKDIR   (exit 0 pass, 1 fail, 77 no Vulkan device) */
#include <btf/btf_material.h>
#include <btf/btf_sampling.h>
#include <btf_vk.h>

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define SIZE      64 /* framebuffer width and height */
#define TEXELS    4  /* material width and height */
#define EXIT_SKIP 77

typedef struct app {
    VkInstance instance;
    VkDebugUtilsMessengerEXT messenger;
    VkPhysicalDevice physical;
    VkDevice device;
    uint32_t family;
    VkQueue queue;
    VkPhysicalDeviceMemoryProperties memory;
    int validation_messages;

    VkImage color;
    VkDeviceMemory color_memory;
    VkImageView color_view;
    VkRenderPass pass;
    VkFramebuffer framebuffer;
    VkBuffer vertices, readback;
    VkDeviceMemory vertices_memory, readback_memory;
    VkCommandPool pool;
    VkFence fence;

    btf_material material;
    btf_vk_context *ctx;
    btf_vk_material *gpu_material;
} app;

static int fail(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fputs("consumer: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    return 1;
}

static VKAPI_ATTR VkBool32 VKAPI_CALL
on_validation(VkDebugUtilsMessageSeverityFlagBitsEXT severity, VkDebugUtilsMessageTypeFlagsEXT type,
              const VkDebugUtilsMessengerCallbackDataEXT *data, void *user) {
    (void)type;
    if (severity & (VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                    VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT)) {
        ((app *)user)->validation_messages++;
        fprintf(stderr, "consumer: validation: %s\n", data->pMessage);
    }
    return VK_FALSE;
}

static void on_btf_vk(void *user, btf_vk_severity severity, const char *message) {
    (void)user;
    if (severity != BTF_VK_SEVERITY_INFO)
        fprintf(stderr, "consumer: libbtf_vk: %s\n", message);
}

/* The material: one Lafortune lobe along the normal on UBO2003 views and
 * lights, a colour per texel so every channel and texel is exercised. */
static int make_material(const char *dir, btf_material *out) {
    btf_error err = {0};
    btf_sampling dirs;
    if (btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &dirs, &err) != BTF_OK)
        return fail("btf_sampling_create: %s", err.message);
    btf_material m;
    btf_material_create_info ci = {0};
    ci.model = BTF_MODEL_LAFORTUNE;
    ci.lobes = 1;
    ci.width = TEXELS;
    ci.height = TEXELS;
    ci.views = &dirs;
    ci.lights = &dirs;
    btf_result r = btf_material_create(&ci, &m, &err);
    btf_sampling_free(&dirs);
    if (r != BTF_OK)
        return fail("btf_material_create: %s", err.message);
    for (int v = 0; v < m.n_views && r == BTF_OK; v++) {
        r = btf_material_alloc_view(&m, v, &err);
        for (int t = 0; r == BTF_OK && t < TEXELS * TEXELS; t++)
            for (int c = 0; c < 3; c++) {
                float *p = m.params[v] + ((size_t)t * 3 + (size_t)c) * (size_t)m.n_params;
                p[0] = 0.2f + 0.05f * (float)c + 0.02f * (float)t; /* rho */
                p[1] = 0.0f;
                p[2] = 0.0f;
                p[3] = 1.0f;                               /* lobe along the normal */
                p[4] = 2.0f + (float)v / (float)m.n_views; /* exponent */
            }
    }
    char path[4096];
    snprintf(path, sizeof path, "%s/consumer-material.exr", dir);
    if (r == BTF_OK)
        r = btf_material_write(path, &m, &err);
    btf_material_free(&m);
    if (r != BTF_OK)
        return fail("writing %s: %s", path, err.message);

    btf_material_read_info ri = {0};
    ri.path = path;
    if (btf_material_read(&ri, out, &err) != BTF_OK)
        return fail("btf_material_read: %s", err.message);
    if (out->n_views != 81 || out->width != TEXELS || !out->params[80])
        return fail("%s: read back %d views of %dx%d", path, out->n_views, out->width, out->height);
    printf("material: %s, %d views x %d lights, %dx%d texels\n", path, out->n_views, out->n_lights,
           out->width, out->height);
    return 0;
}

static int has_layer(const char *name) {
    uint32_t n = 0;
    if (vkEnumerateInstanceLayerProperties(&n, NULL) != VK_SUCCESS || n == 0)
        return 0;
    VkLayerProperties *layers = calloc(n, sizeof *layers);
    int found = 0;
    if (layers && vkEnumerateInstanceLayerProperties(&n, layers) == VK_SUCCESS)
        for (uint32_t i = 0; i < n; i++)
            found |= !strcmp(layers[i].layerName, name);
    free(layers);
    return found;
}

/* Instance (validation when the layer is installed), the first device with a
 * graphics queue and Vulkan 1.2. Returns EXIT_SKIP without one. */
static int create_device(app *a) {
    const char *layer = "VK_LAYER_KHRONOS_validation";
    const char *ext = VK_EXT_DEBUG_UTILS_EXTENSION_NAME;
    const char *off = getenv("CONSUMER_NO_VALIDATION");
    int validate = !(off && off[0]) && has_layer(layer);
    VkApplicationInfo ai = {.sType = VK_STRUCTURE_TYPE_APPLICATION_INFO,
                            .pApplicationName = "btfkit-consumer",
                            .apiVersion = VK_API_VERSION_1_2};
    VkInstanceCreateInfo ici = {.sType = VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO,
                                .pApplicationInfo = &ai,
                                .enabledLayerCount = validate ? 1u : 0u,
                                .ppEnabledLayerNames = &layer,
                                .enabledExtensionCount = validate ? 1u : 0u,
                                .ppEnabledExtensionNames = &ext};
    VkResult vr = vkCreateInstance(&ici, NULL, &a->instance);
    if (vr != VK_SUCCESS) {
        fprintf(stderr, "consumer: skip: vkCreateInstance: %d\n", (int)vr);
        return EXIT_SKIP;
    }
    if (validate) {
        PFN_vkCreateDebugUtilsMessengerEXT create =
            (PFN_vkCreateDebugUtilsMessengerEXT)vkGetInstanceProcAddr(
                a->instance, "vkCreateDebugUtilsMessengerEXT");
        VkDebugUtilsMessengerCreateInfoEXT mi = {
            .sType = VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT,
            .messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                               VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT,
            .messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
                           VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                           VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT,
            .pfnUserCallback = on_validation,
            .pUserData = a};
        if (!create || create(a->instance, &mi, NULL, &a->messenger) != VK_SUCCESS)
            return fail("vkCreateDebugUtilsMessengerEXT failed");
    }

    uint32_t n = 0;
    vkEnumeratePhysicalDevices(a->instance, &n, NULL);
    VkPhysicalDevice devices[16];
    if (n > 16)
        n = 16;
    if (n == 0 || vkEnumeratePhysicalDevices(a->instance, &n, devices) < 0) {
        fprintf(stderr, "consumer: skip: no Vulkan device\n");
        return EXIT_SKIP;
    }
    for (uint32_t d = 0; d < n && !a->physical; d++) {
        VkPhysicalDeviceProperties props;
        vkGetPhysicalDeviceProperties(devices[d], &props);
        if (props.apiVersion < VK_API_VERSION_1_2)
            continue;
        uint32_t nq = 0;
        vkGetPhysicalDeviceQueueFamilyProperties(devices[d], &nq, NULL);
        VkQueueFamilyProperties q[16];
        if (nq > 16)
            nq = 16;
        vkGetPhysicalDeviceQueueFamilyProperties(devices[d], &nq, q);
        for (uint32_t f = 0; f < nq; f++)
            if (q[f].queueFlags & VK_QUEUE_GRAPHICS_BIT) {
                a->physical = devices[d];
                a->family = f;
                printf("device: %s (validation %s)\n", props.deviceName, validate ? "on" : "off");
                break;
            }
    }
    if (!a->physical) {
        fprintf(stderr, "consumer: skip: no Vulkan 1.2 device with a graphics queue\n");
        return EXIT_SKIP;
    }
    vkGetPhysicalDeviceMemoryProperties(a->physical, &a->memory);
    float priority = 1.0f;
    VkDeviceQueueCreateInfo qi = {.sType = VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO,
                                  .queueFamilyIndex = a->family,
                                  .queueCount = 1,
                                  .pQueuePriorities = &priority};
    VkDeviceCreateInfo di = {.sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO,
                             .queueCreateInfoCount = 1,
                             .pQueueCreateInfos = &qi};
    if ((vr = vkCreateDevice(a->physical, &di, NULL, &a->device)) != VK_SUCCESS)
        return fail("vkCreateDevice: %d", (int)vr);
    vkGetDeviceQueue(a->device, a->family, 0, &a->queue);
    return 0;
}

static int memory_type(const app *a, uint32_t bits, VkMemoryPropertyFlags want) {
    for (uint32_t i = 0; i < a->memory.memoryTypeCount; i++)
        if ((bits & (1u << i)) && (a->memory.memoryTypes[i].propertyFlags & want) == want)
            return (int)i;
    return -1;
}

static int create_buffer(app *a, VkDeviceSize size, VkBufferUsageFlags usage, VkBuffer *buffer,
                         VkDeviceMemory *memory) {
    VkBufferCreateInfo bi = {.sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO,
                             .size = size,
                             .usage = usage,
                             .sharingMode = VK_SHARING_MODE_EXCLUSIVE};
    if (vkCreateBuffer(a->device, &bi, NULL, buffer) != VK_SUCCESS)
        return fail("vkCreateBuffer failed");
    VkMemoryRequirements req;
    vkGetBufferMemoryRequirements(a->device, *buffer, &req);
    int type =
        memory_type(a, req.memoryTypeBits,
                    VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT);
    if (type < 0)
        return fail("no host-visible coherent memory for a buffer");
    VkMemoryAllocateInfo mi = {.sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
                               .allocationSize = req.size,
                               .memoryTypeIndex = (uint32_t)type};
    if (vkAllocateMemory(a->device, &mi, NULL, memory) != VK_SUCCESS ||
        vkBindBufferMemory(a->device, *buffer, *memory, 0) != VK_SUCCESS)
        return fail("buffer memory allocation failed");
    return 0;
}

/* The engine's side of a frame: colour target, render pass, framebuffer. */
static int create_target(app *a) {
    VkImageCreateInfo ii = {.sType = VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO,
                            .imageType = VK_IMAGE_TYPE_2D,
                            .format = VK_FORMAT_R32G32B32A32_SFLOAT,
                            .extent = {SIZE, SIZE, 1},
                            .mipLevels = 1,
                            .arrayLayers = 1,
                            .samples = VK_SAMPLE_COUNT_1_BIT,
                            .tiling = VK_IMAGE_TILING_OPTIMAL,
                            .usage = VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT |
                                     VK_IMAGE_USAGE_TRANSFER_SRC_BIT,
                            .sharingMode = VK_SHARING_MODE_EXCLUSIVE,
                            .initialLayout = VK_IMAGE_LAYOUT_UNDEFINED};
    if (vkCreateImage(a->device, &ii, NULL, &a->color) != VK_SUCCESS)
        return fail("vkCreateImage failed");
    VkMemoryRequirements req;
    vkGetImageMemoryRequirements(a->device, a->color, &req);
    int type = memory_type(a, req.memoryTypeBits, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT);
    if (type < 0)
        type = memory_type(a, req.memoryTypeBits, 0);
    VkMemoryAllocateInfo mi = {.sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
                               .allocationSize = req.size,
                               .memoryTypeIndex = (uint32_t)type};
    if (type < 0 || vkAllocateMemory(a->device, &mi, NULL, &a->color_memory) != VK_SUCCESS ||
        vkBindImageMemory(a->device, a->color, a->color_memory, 0) != VK_SUCCESS)
        return fail("image memory allocation failed");
    VkImageViewCreateInfo vi = {.sType = VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO,
                                .image = a->color,
                                .viewType = VK_IMAGE_VIEW_TYPE_2D,
                                .format = ii.format,
                                .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1}};
    if (vkCreateImageView(a->device, &vi, NULL, &a->color_view) != VK_SUCCESS)
        return fail("vkCreateImageView failed");

    VkAttachmentDescription att = {.format = ii.format,
                                   .samples = VK_SAMPLE_COUNT_1_BIT,
                                   .loadOp = VK_ATTACHMENT_LOAD_OP_CLEAR,
                                   .storeOp = VK_ATTACHMENT_STORE_OP_STORE,
                                   .stencilLoadOp = VK_ATTACHMENT_LOAD_OP_DONT_CARE,
                                   .stencilStoreOp = VK_ATTACHMENT_STORE_OP_DONT_CARE,
                                   .initialLayout = VK_IMAGE_LAYOUT_UNDEFINED,
                                   .finalLayout = VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL};
    VkAttachmentReference ref = {0, VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL};
    VkSubpassDescription sub = {.pipelineBindPoint = VK_PIPELINE_BIND_POINT_GRAPHICS,
                                .colorAttachmentCount = 1,
                                .pColorAttachments = &ref};
    /* The copy after the pass reads what the subpass wrote. */
    VkSubpassDependency dep = {.srcSubpass = 0,
                               .dstSubpass = VK_SUBPASS_EXTERNAL,
                               .srcStageMask = VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT,
                               .dstStageMask = VK_PIPELINE_STAGE_TRANSFER_BIT,
                               .srcAccessMask = VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT,
                               .dstAccessMask = VK_ACCESS_TRANSFER_READ_BIT};
    VkRenderPassCreateInfo pi = {.sType = VK_STRUCTURE_TYPE_RENDER_PASS_CREATE_INFO,
                                 .attachmentCount = 1,
                                 .pAttachments = &att,
                                 .subpassCount = 1,
                                 .pSubpasses = &sub,
                                 .dependencyCount = 1,
                                 .pDependencies = &dep};
    if (vkCreateRenderPass(a->device, &pi, NULL, &a->pass) != VK_SUCCESS)
        return fail("vkCreateRenderPass failed");
    VkFramebufferCreateInfo fi = {.sType = VK_STRUCTURE_TYPE_FRAMEBUFFER_CREATE_INFO,
                                  .renderPass = a->pass,
                                  .attachmentCount = 1,
                                  .pAttachments = &a->color_view,
                                  .width = SIZE,
                                  .height = SIZE,
                                  .layers = 1};
    if (vkCreateFramebuffer(a->device, &fi, NULL, &a->framebuffer) != VK_SUCCESS)
        return fail("vkCreateFramebuffer failed");

    VkCommandPoolCreateInfo ci = {.sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
                                  .queueFamilyIndex = a->family};
    VkFenceCreateInfo fci = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
    if (vkCreateCommandPool(a->device, &ci, NULL, &a->pool) != VK_SUCCESS ||
        vkCreateFence(a->device, &fci, NULL, &a->fence) != VK_SUCCESS)
        return fail("command pool or fence creation failed");
    return create_buffer(a, (VkDeviceSize)SIZE * SIZE * 16, VK_BUFFER_USAGE_TRANSFER_DST_BIT,
                         &a->readback, &a->readback_memory);
}

/* A flat patch in z = 0 covering the middle half of clip space: pixels
 * [SIZE/4, 3*SIZE/4) in x and y. */
static int create_patch(app *a) {
    static const btf_vk_vertex quad[6] = {
        {{-0.5f, -0.5f, 0}, {0, 0, 1}, {1, 0, 0, 1}, {0, 0}},
        {{0.5f, -0.5f, 0}, {0, 0, 1}, {1, 0, 0, 1}, {1, 0}},
        {{0.5f, 0.5f, 0}, {0, 0, 1}, {1, 0, 0, 1}, {1, 1}},
        {{-0.5f, -0.5f, 0}, {0, 0, 1}, {1, 0, 0, 1}, {0, 0}},
        {{0.5f, 0.5f, 0}, {0, 0, 1}, {1, 0, 0, 1}, {1, 1}},
        {{-0.5f, 0.5f, 0}, {0, 0, 1}, {1, 0, 0, 1}, {0, 1}},
    };
    if (create_buffer(a, sizeof quad, VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, &a->vertices,
                      &a->vertices_memory))
        return 1;
    void *p = NULL;
    if (vkMapMemory(a->device, a->vertices_memory, 0, sizeof quad, 0, &p) != VK_SUCCESS)
        return fail("vkMapMemory failed");
    memcpy(p, quad, sizeof quad);
    vkUnmapMemory(a->device, a->vertices_memory);
    return 0;
}

static int render_and_check(app *a) {
    btf_vk_init_info ii = {0};
    ii.instance = a->instance;
    ii.physical_device = a->physical;
    ii.device = a->device;
    ii.queue_family = a->family;
    ii.queue = a->queue;
    ii.get_instance_proc_addr = vkGetInstanceProcAddr;
    ii.get_device_proc_addr = vkGetDeviceProcAddr;
    ii.render_pass = a->pass;
    ii.subpass = 0;
    ii.frames_in_flight = 1;
    ii.max_draws_per_frame = 1;
    ii.message = on_btf_vk;
    btf_vk_result r = btf_vk_context_create(&ii, &a->ctx);
    if (r != BTF_VK_SUCCESS)
        return fail("btf_vk_context_create: %s", btf_vk_strerror(r));
    btf_vk_material_info mi = {0};
    mi.material = &a->material;
    mi.format = BTF_VK_PARAM_FLOAT32;
    mi.filter = BTF_VK_FILTER_NEAREST;
    mi.expect_sampling = BTF_SAMPLING_UBO2003;
    if ((r = btf_vk_material_create(a->ctx, &mi, &a->gpu_material)) != BTF_VK_SUCCESS)
        return fail("btf_vk_material_create: %s", btf_vk_strerror(r));
    printf("uploaded: %llu device bytes on %s\n",
           (unsigned long long)btf_vk_material_device_bytes(a->gpu_material),
           btf_vk_context_device_name(a->ctx));

    VkCommandBufferAllocateInfo ai = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
                                      .commandPool = a->pool,
                                      .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY,
                                      .commandBufferCount = 1};
    VkCommandBuffer cmd;
    if (vkAllocateCommandBuffers(a->device, &ai, &cmd) != VK_SUCCESS)
        return fail("vkAllocateCommandBuffers failed");
    VkCommandBufferBeginInfo bi = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
                                   .flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT};
    vkBeginCommandBuffer(cmd, &bi);
    VkClearValue clear = {.color = {{0.0f, 0.0f, 0.0f, 0.0f}}};
    VkRenderPassBeginInfo rp = {.sType = VK_STRUCTURE_TYPE_RENDER_PASS_BEGIN_INFO,
                                .renderPass = a->pass,
                                .framebuffer = a->framebuffer,
                                .renderArea = {{0, 0}, {SIZE, SIZE}},
                                .clearValueCount = 1,
                                .pClearValues = &clear};
    btf_vk_frame_begin(a->ctx);
    vkCmdBeginRenderPass(cmd, &rp, VK_SUBPASS_CONTENTS_INLINE);
    VkViewport vp = {0, 0, SIZE, SIZE, 0, 1};
    VkRect2D sc = {{0, 0}, {SIZE, SIZE}};
    vkCmdSetViewport(cmd, 0, 1, &vp);
    vkCmdSetScissor(cmd, 0, 1, &sc);

    btf_vk_light sun = {BTF_VK_LIGHT_DIRECTIONAL, {0.3f, 0.2f, 1.0f}, {2.0f, 2.0f, 2.0f}};
    btf_vk_draw_info d = {0};
    d.vertex_buffer = a->vertices;
    d.count = 6;
    /* Object = world = clip: the patch faces +z, the camera looks down -z. */
    for (int i = 0; i < 4; i++)
        d.clip_from_object[i * 5] = d.world_from_object[i * 5] = 1.0f;
    d.camera_position[2] = 3.0f;
    d.lights = &sun;
    d.light_count = 1;
    d.variant = BTF_VK_VARIANT_FULL;
    r = btf_vk_cmd_draw(a->ctx, cmd, a->gpu_material, &d);
    vkCmdEndRenderPass(cmd);
    VkBufferImageCopy copy = {.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1},
                              .imageExtent = {SIZE, SIZE, 1}};
    vkCmdCopyImageToBuffer(cmd, a->color, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, a->readback, 1,
                           &copy);
    VkBufferMemoryBarrier host = {.sType = VK_STRUCTURE_TYPE_BUFFER_MEMORY_BARRIER,
                                  .srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT,
                                  .dstAccessMask = VK_ACCESS_HOST_READ_BIT,
                                  .srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
                                  .dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
                                  .buffer = a->readback,
                                  .size = VK_WHOLE_SIZE};
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_HOST_BIT, 0, 0,
                         NULL, 1, &host, 0, NULL);
    if (vkEndCommandBuffer(cmd) != VK_SUCCESS)
        return fail("vkEndCommandBuffer failed");
    if (r != BTF_VK_SUCCESS)
        return fail("btf_vk_cmd_draw: %s", btf_vk_strerror(r));
    VkSubmitInfo si = {
        .sType = VK_STRUCTURE_TYPE_SUBMIT_INFO, .commandBufferCount = 1, .pCommandBuffers = &cmd};
    if (vkQueueSubmit(a->queue, 1, &si, a->fence) != VK_SUCCESS ||
        vkWaitForFences(a->device, 1, &a->fence, VK_TRUE, UINT64_MAX) != VK_SUCCESS)
        return fail("submit or fence wait failed");

    const float *px = NULL;
    if (vkMapMemory(a->device, a->readback_memory, 0, VK_WHOLE_SIZE, 0, (void **)&px) != VK_SUCCESS)
        return fail("vkMapMemory of the readback failed");
    int lit = 0, bad = 0;
    double sum = 0.0;
    for (int y = 0; y < SIZE; y++)
        for (int x = 0; x < SIZE; x++) {
            const float *p = px + ((size_t)y * SIZE + (size_t)x) * 4;
            int inside = x >= SIZE / 4 && x < 3 * SIZE / 4 && y >= SIZE / 4 && y < 3 * SIZE / 4;
            /* The patch's edge pixels are left to the rasteriser's rules. */
            int edge = (x >= SIZE / 4 - 1 && x <= SIZE / 4) ||
                       (x >= 3 * SIZE / 4 - 1 && x <= 3 * SIZE / 4) ||
                       (y >= SIZE / 4 - 1 && y <= SIZE / 4) ||
                       (y >= 3 * SIZE / 4 - 1 && y <= 3 * SIZE / 4);
            int ok = 1;
            for (int c = 0; c < 4; c++)
                ok &= isfinite(p[c]);
            if (ok && inside && !edge)
                ok = p[0] > 0.0f && p[1] > 0.0f && p[2] > 0.0f && p[0] < 100.0f && p[1] < 100.0f &&
                     p[2] < 100.0f && p[3] == 1.0f;
            else if (ok && !inside && !edge)
                ok = p[0] == 0.0f && p[1] == 0.0f && p[2] == 0.0f && p[3] == 0.0f;
            if (!ok && bad++ < 5)
                fprintf(stderr, "consumer: pixel (%d, %d) = %g %g %g %g (%s the patch)\n", x, y,
                        (double)p[0], (double)p[1], (double)p[2], (double)p[3],
                        inside ? "inside" : "outside");
            if (inside && !edge && ok) {
                lit++;
                sum += (double)p[0] + (double)p[1] + (double)p[2];
            }
        }
    vkUnmapMemory(a->device, a->readback_memory);
    if (bad)
        return fail("%d pixels wrong", bad);
    printf("frame: %d lit pixels inside the patch, mean RGB sum %.4f, background zero\n", lit,
           sum / (lit ? lit : 1));
    return 0;
}

static void destroy(app *a) {
    if (a->device) {
        vkDeviceWaitIdle(a->device);
        if (a->gpu_material)
            btf_vk_material_destroy(a->ctx, a->gpu_material);
        if (a->ctx)
            btf_vk_context_destroy(a->ctx);
        vkDestroyFence(a->device, a->fence, NULL);
        vkDestroyCommandPool(a->device, a->pool, NULL);
        vkDestroyBuffer(a->device, a->vertices, NULL);
        vkFreeMemory(a->device, a->vertices_memory, NULL);
        vkDestroyBuffer(a->device, a->readback, NULL);
        vkFreeMemory(a->device, a->readback_memory, NULL);
        vkDestroyFramebuffer(a->device, a->framebuffer, NULL);
        vkDestroyRenderPass(a->device, a->pass, NULL);
        vkDestroyImageView(a->device, a->color_view, NULL);
        vkDestroyImage(a->device, a->color, NULL);
        vkFreeMemory(a->device, a->color_memory, NULL);
        vkDestroyDevice(a->device, NULL);
    }
    if (a->messenger) {
        PFN_vkDestroyDebugUtilsMessengerEXT fn =
            (PFN_vkDestroyDebugUtilsMessengerEXT)vkGetInstanceProcAddr(
                a->instance, "vkDestroyDebugUtilsMessengerEXT");
        if (fn)
            fn(a->instance, a->messenger, NULL);
    }
    if (a->instance)
        vkDestroyInstance(a->instance, NULL);
    btf_material_free(&a->material);
}

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s WORKDIR\n", argv[0]);
        return 2;
    }
    printf("btfkit %s (headers %d.%d.%d)\n", BTF_VERSION_STRING, BTF_VERSION_MAJOR,
           BTF_VERSION_MINOR, BTF_VERSION_PATCH);
    app a;
    memset(&a, 0, sizeof a);
    int rc = make_material(argv[1], &a.material);
    if (rc == 0)
        rc = create_device(&a);
    if (rc == 0)
        rc = create_target(&a);
    if (rc == 0)
        rc = create_patch(&a);
    if (rc == 0)
        rc = render_and_check(&a);
    destroy(&a);
    if (rc == 0 && a.validation_messages)
        rc = fail("%d validation messages", a.validation_messages);
    if (rc == 0)
        printf("consumer: pass\n");
    return rc;
}
