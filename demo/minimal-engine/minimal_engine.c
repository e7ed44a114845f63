/* minimal-engine: the smallest complete program that draws a BTF material
 * the way an engine does, written against the *installed* btfkit only
 * (find_package(btfkit), see CMakeLists.txt beside it). docs/integration.md
 * walks through it section by section.
 *
 *   1. instance and device            5. the material: read, upload
 *   2. offscreen target (colour+depth)   6. the frame loop (2 frames in flight)
 *   3. one mesh: a UV sphere with tangents  7. read back, write a PNG
 *   4. the libbtf_vk context          8. teardown
 *
 * usage: minimal-engine MATERIAL.exr OUT.png [--frames N] [--validate]
 * Exit: 0 success, 1 error, 77 no Vulkan device (or --validate without the
 * validation layer). With --validate any validation message fails the run. */
#include <btf/btf_image.h>
#include <btf/btf_material.h>
#include <btf_vk.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define WIDTH            256
#define HEIGHT           256
#define FRAMES_IN_FLIGHT 2
#define COLOR_FORMAT     VK_FORMAT_R32G32B32A32_SFLOAT /* linear radiance, read back as is */
#define DEPTH_FORMAT     VK_FORMAT_D32_SFLOAT
#define SPHERE_SLICES    96
#define SPHERE_STACKS    48
#define EXIT_UNAVAILABLE 77
#define CHECK(expr, what)                                                                          \
    do {                                                                                           \
        if ((expr) != VK_SUCCESS) {                                                                \
            fprintf(stderr, "minimal-engine: %s failed\n", what);                                  \
            return 1;                                                                              \
        }                                                                                          \
    } while (0)

typedef struct engine {
    /* 1 */
    VkInstance instance;
    VkDebugUtilsMessengerEXT messenger;
    VkPhysicalDevice physical;
    VkPhysicalDeviceMemoryProperties memory;
    VkDevice device;
    uint32_t family;
    VkQueue queue;
    int validation_messages;
    /* 2 */
    VkImage color, depth;
    VkDeviceMemory color_memory, depth_memory;
    VkImageView color_view, depth_view;
    VkRenderPass pass;
    VkFramebuffer framebuffer;
    VkBuffer readback;
    VkDeviceMemory readback_memory;
    VkCommandPool pool;
    VkCommandBuffer cmd[FRAMES_IN_FLIGHT];
    VkFence fence[FRAMES_IN_FLIGHT];
    /* 3 */
    VkBuffer vertices, indices;
    VkDeviceMemory vertices_memory, indices_memory;
    uint32_t index_count;
    /* 4, 5 */
    btf_vk_context *ctx;
    btf_material material;
    int have_material;
    btf_vk_material *gpu_material;
} engine;

/* ---- 1. instance and device ---- */

static VKAPI_ATTR VkBool32 VKAPI_CALL
on_validation(VkDebugUtilsMessageSeverityFlagBitsEXT severity, VkDebugUtilsMessageTypeFlagsEXT type,
              const VkDebugUtilsMessengerCallbackDataEXT *data, void *user) {
    (void)severity;
    (void)type;
    ((engine *)user)->validation_messages++;
    fprintf(stderr, "minimal-engine: validation: %s\n", data->pMessage);
    return VK_FALSE;
}

static int has_validation_layer(void) {
    uint32_t n = 0;
    vkEnumerateInstanceLayerProperties(&n, NULL);
    VkLayerProperties *layers = calloc(n ? n : 1, sizeof *layers);
    int found = 0;
    if (layers && vkEnumerateInstanceLayerProperties(&n, layers) == VK_SUCCESS)
        for (uint32_t i = 0; i < n; i++)
            found |= !strcmp(layers[i].layerName, "VK_LAYER_KHRONOS_validation");
    free(layers);
    return found;
}

static int create_device(engine *e, int validate) {
    const char *layer = "VK_LAYER_KHRONOS_validation";
    const char *extension = VK_EXT_DEBUG_UTILS_EXTENSION_NAME;
    if (validate && !has_validation_layer()) {
        fprintf(stderr, "minimal-engine: --validate: VK_LAYER_KHRONOS_validation not installed\n");
        return EXIT_UNAVAILABLE;
    }
    VkApplicationInfo app = {.sType = VK_STRUCTURE_TYPE_APPLICATION_INFO,
                             .pApplicationName = "minimal-engine",
                             .apiVersion = VK_API_VERSION_1_2}; /* what libbtf_vk needs */
    VkInstanceCreateInfo ici = {.sType = VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO,
                                .pApplicationInfo = &app,
                                .enabledLayerCount = validate ? 1u : 0u,
                                .ppEnabledLayerNames = &layer,
                                .enabledExtensionCount = validate ? 1u : 0u,
                                .ppEnabledExtensionNames = &extension};
    if (vkCreateInstance(&ici, NULL, &e->instance) != VK_SUCCESS) {
        fprintf(stderr, "minimal-engine: no Vulkan instance\n");
        return EXIT_UNAVAILABLE;
    }
    if (validate) {
        PFN_vkCreateDebugUtilsMessengerEXT create_messenger =
            (PFN_vkCreateDebugUtilsMessengerEXT)vkGetInstanceProcAddr(
                e->instance, "vkCreateDebugUtilsMessengerEXT");
        VkDebugUtilsMessengerCreateInfoEXT mci = {
            .sType = VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT,
            .messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                               VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT,
            .messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
                           VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                           VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT,
            .pfnUserCallback = on_validation,
            .pUserData = e};
        if (!create_messenger)
            return 1;
        CHECK(create_messenger(e->instance, &mci, NULL, &e->messenger),
              "vkCreateDebugUtilsMessengerEXT");
    }
    /* The first Vulkan 1.2 device with a graphics queue. */
    uint32_t n = 0;
    vkEnumeratePhysicalDevices(e->instance, &n, NULL);
    VkPhysicalDevice devices[16];
    n = n > 16 ? 16 : n;
    if (n)
        vkEnumeratePhysicalDevices(e->instance, &n, devices);
    for (uint32_t d = 0; d < n && !e->physical; d++) {
        VkPhysicalDeviceProperties props;
        vkGetPhysicalDeviceProperties(devices[d], &props);
        uint32_t nq = 0;
        vkGetPhysicalDeviceQueueFamilyProperties(devices[d], &nq, NULL);
        VkQueueFamilyProperties q[16];
        nq = nq > 16 ? 16 : nq;
        vkGetPhysicalDeviceQueueFamilyProperties(devices[d], &nq, q);
        for (uint32_t f = 0; f < nq && props.apiVersion >= VK_API_VERSION_1_2; f++)
            if (q[f].queueFlags & VK_QUEUE_GRAPHICS_BIT) {
                e->physical = devices[d];
                e->family = f;
                printf("device: %s\n", props.deviceName);
                break;
            }
    }
    if (!e->physical) {
        fprintf(stderr, "minimal-engine: no Vulkan 1.2 device with a graphics queue\n");
        return EXIT_UNAVAILABLE;
    }
    vkGetPhysicalDeviceMemoryProperties(e->physical, &e->memory);
    float priority = 1.0f;
    VkDeviceQueueCreateInfo qci = {.sType = VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO,
                                   .queueFamilyIndex = e->family,
                                   .queueCount = 1,
                                   .pQueuePriorities = &priority};
    /* libbtf_vk needs no device feature or extension. */
    VkDeviceCreateInfo dci = {.sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO,
                              .queueCreateInfoCount = 1,
                              .pQueueCreateInfos = &qci};
    CHECK(vkCreateDevice(e->physical, &dci, NULL, &e->device), "vkCreateDevice");
    vkGetDeviceQueue(e->device, e->family, 0, &e->queue);
    return 0;
}

/* A memory type of `bits` with all of `flags`. */
static int memory_type(const engine *e, uint32_t bits, VkMemoryPropertyFlags flags, uint32_t *out) {
    for (uint32_t i = 0; i < e->memory.memoryTypeCount; i++)
        if ((bits & (1u << i)) && (e->memory.memoryTypes[i].propertyFlags & flags) == flags) {
            *out = i;
            return 1;
        }
    return 0;
}

static int allocate(engine *e, VkMemoryRequirements req, VkMemoryPropertyFlags flags,
                    VkDeviceMemory *out) {
    VkMemoryAllocateInfo mai = {.sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
                                .allocationSize = req.size};
    if (!memory_type(e, req.memoryTypeBits, flags, &mai.memoryTypeIndex))
        return 1;
    return vkAllocateMemory(e->device, &mai, NULL, out) != VK_SUCCESS;
}

/* A host-visible buffer, filled with `data` when given. */
static int create_buffer(engine *e, VkBufferUsageFlags usage, VkDeviceSize size, const void *data,
                         VkBuffer *buffer, VkDeviceMemory *memory) {
    VkBufferCreateInfo bci = {.sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO,
                              .size = size,
                              .usage = usage,
                              .sharingMode = VK_SHARING_MODE_EXCLUSIVE};
    CHECK(vkCreateBuffer(e->device, &bci, NULL, buffer), "vkCreateBuffer");
    VkMemoryRequirements req;
    vkGetBufferMemoryRequirements(e->device, *buffer, &req);
    if (allocate(e, req, VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT,
                 memory) != 0)
        return 1;
    CHECK(vkBindBufferMemory(e->device, *buffer, *memory, 0), "vkBindBufferMemory");
    if (data) {
        void *p;
        CHECK(vkMapMemory(e->device, *memory, 0, size, 0, &p), "vkMapMemory");
        memcpy(p, data, (size_t)size);
        vkUnmapMemory(e->device, *memory);
    }
    return 0;
}

/* ---- 2. offscreen target: colour + depth, one render pass ---- */

static int create_attachment(engine *e, VkFormat format, VkImageUsageFlags usage,
                             VkImageAspectFlags aspect, VkImage *image, VkDeviceMemory *memory,
                             VkImageView *view) {
    VkImageCreateInfo ici = {.sType = VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO,
                             .imageType = VK_IMAGE_TYPE_2D,
                             .format = format,
                             .extent = {WIDTH, HEIGHT, 1},
                             .mipLevels = 1,
                             .arrayLayers = 1,
                             .samples = VK_SAMPLE_COUNT_1_BIT,
                             .tiling = VK_IMAGE_TILING_OPTIMAL,
                             .usage = usage,
                             .initialLayout = VK_IMAGE_LAYOUT_UNDEFINED};
    CHECK(vkCreateImage(e->device, &ici, NULL, image), "vkCreateImage");
    VkMemoryRequirements req;
    vkGetImageMemoryRequirements(e->device, *image, &req);
    if (allocate(e, req, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT, memory) != 0)
        return 1;
    CHECK(vkBindImageMemory(e->device, *image, *memory, 0), "vkBindImageMemory");
    VkImageViewCreateInfo vci = {.sType = VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO,
                                 .image = *image,
                                 .viewType = VK_IMAGE_VIEW_TYPE_2D,
                                 .format = format,
                                 .subresourceRange = {aspect, 0, 1, 0, 1}};
    CHECK(vkCreateImageView(e->device, &vci, NULL, view), "vkCreateImageView");
    return 0;
}

static int create_target(engine *e) {
    if (create_attachment(
            e, COLOR_FORMAT, VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT | VK_IMAGE_USAGE_TRANSFER_SRC_BIT,
            VK_IMAGE_ASPECT_COLOR_BIT, &e->color, &e->color_memory, &e->color_view) != 0 ||
        create_attachment(e, DEPTH_FORMAT, VK_IMAGE_USAGE_DEPTH_STENCIL_ATTACHMENT_BIT,
                          VK_IMAGE_ASPECT_DEPTH_BIT, &e->depth, &e->depth_memory,
                          &e->depth_view) != 0)
        return 1;
    VkAttachmentDescription att[2] = {
        {.format = COLOR_FORMAT,
         .samples = VK_SAMPLE_COUNT_1_BIT,
         .loadOp = VK_ATTACHMENT_LOAD_OP_CLEAR,
         .storeOp = VK_ATTACHMENT_STORE_OP_STORE,
         .stencilLoadOp = VK_ATTACHMENT_LOAD_OP_DONT_CARE,
         .stencilStoreOp = VK_ATTACHMENT_STORE_OP_DONT_CARE,
         .initialLayout = VK_IMAGE_LAYOUT_UNDEFINED,
         .finalLayout = VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL}, /* ready for the readback */
        {.format = DEPTH_FORMAT,
         .samples = VK_SAMPLE_COUNT_1_BIT,
         .loadOp = VK_ATTACHMENT_LOAD_OP_CLEAR,
         .storeOp = VK_ATTACHMENT_STORE_OP_DONT_CARE,
         .stencilLoadOp = VK_ATTACHMENT_LOAD_OP_DONT_CARE,
         .stencilStoreOp = VK_ATTACHMENT_STORE_OP_DONT_CARE,
         .initialLayout = VK_IMAGE_LAYOUT_UNDEFINED,
         .finalLayout = VK_IMAGE_LAYOUT_DEPTH_STENCIL_ATTACHMENT_OPTIMAL}};
    VkAttachmentReference color_ref = {0, VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL};
    VkAttachmentReference depth_ref = {1, VK_IMAGE_LAYOUT_DEPTH_STENCIL_ATTACHMENT_OPTIMAL};
    VkSubpassDescription sub = {.pipelineBindPoint = VK_PIPELINE_BIND_POINT_GRAPHICS,
                                .colorAttachmentCount = 1,
                                .pColorAttachments = &color_ref,
                                .pDepthStencilAttachment = &depth_ref};
    /* Frame N's clear waits for frame N-1's writes and copy (one target for all frames). */
    VkSubpassDependency deps[2] = {{.srcSubpass = VK_SUBPASS_EXTERNAL,
                                    .dstSubpass = 0,
                                    .srcStageMask = VK_PIPELINE_STAGE_TRANSFER_BIT |
                                                    VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT |
                                                    VK_PIPELINE_STAGE_LATE_FRAGMENT_TESTS_BIT,
                                    .dstStageMask = VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT |
                                                    VK_PIPELINE_STAGE_EARLY_FRAGMENT_TESTS_BIT,
                                    .srcAccessMask = VK_ACCESS_TRANSFER_READ_BIT |
                                                     VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT |
                                                     VK_ACCESS_DEPTH_STENCIL_ATTACHMENT_WRITE_BIT,
                                    .dstAccessMask = VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT |
                                                     VK_ACCESS_DEPTH_STENCIL_ATTACHMENT_WRITE_BIT |
                                                     VK_ACCESS_DEPTH_STENCIL_ATTACHMENT_READ_BIT},
                                   {.srcSubpass = 0,
                                    .dstSubpass = VK_SUBPASS_EXTERNAL,
                                    .srcStageMask = VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT,
                                    .dstStageMask = VK_PIPELINE_STAGE_TRANSFER_BIT,
                                    .srcAccessMask = VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT,
                                    .dstAccessMask = VK_ACCESS_TRANSFER_READ_BIT}};
    VkRenderPassCreateInfo rpci = {.sType = VK_STRUCTURE_TYPE_RENDER_PASS_CREATE_INFO,
                                   .attachmentCount = 2,
                                   .pAttachments = att,
                                   .subpassCount = 1,
                                   .pSubpasses = &sub,
                                   .dependencyCount = 2,
                                   .pDependencies = deps};
    CHECK(vkCreateRenderPass(e->device, &rpci, NULL, &e->pass), "vkCreateRenderPass");
    VkImageView views[2] = {e->color_view, e->depth_view};
    VkFramebufferCreateInfo fci = {.sType = VK_STRUCTURE_TYPE_FRAMEBUFFER_CREATE_INFO,
                                   .renderPass = e->pass,
                                   .attachmentCount = 2,
                                   .pAttachments = views,
                                   .width = WIDTH,
                                   .height = HEIGHT,
                                   .layers = 1};
    CHECK(vkCreateFramebuffer(e->device, &fci, NULL, &e->framebuffer), "vkCreateFramebuffer");
    if (create_buffer(e, VK_BUFFER_USAGE_TRANSFER_DST_BIT, (VkDeviceSize)WIDTH * HEIGHT * 16, NULL,
                      &e->readback, &e->readback_memory) != 0)
        return 1;
    /* One command buffer and one fence per frame in flight. */
    VkCommandPoolCreateInfo pci = {.sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
                                   .flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT,
                                   .queueFamilyIndex = e->family};
    CHECK(vkCreateCommandPool(e->device, &pci, NULL, &e->pool), "vkCreateCommandPool");
    VkCommandBufferAllocateInfo cai = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
                                       .commandPool = e->pool,
                                       .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY,
                                       .commandBufferCount = FRAMES_IN_FLIGHT};
    CHECK(vkAllocateCommandBuffers(e->device, &cai, e->cmd), "vkAllocateCommandBuffers");
    VkFenceCreateInfo fci2 = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO,
                              .flags = VK_FENCE_CREATE_SIGNALED_BIT};
    for (int f = 0; f < FRAMES_IN_FLIGHT; f++)
        CHECK(vkCreateFence(e->device, &fci2, NULL, &e->fence[f]), "vkCreateFence");
    return 0;
}

/* ---- 3. one mesh: a UV sphere in btf_vk_vertex records ---- */

static int create_mesh(engine *e) {
    const float pi = 3.14159265f;
    uint32_t nv = (SPHERE_SLICES + 1) * (SPHERE_STACKS + 1);
    uint32_t ni = SPHERE_SLICES * SPHERE_STACKS * 6;
    btf_vk_vertex *v = calloc(nv, sizeof *v);
    uint32_t *idx = calloc(ni, sizeof *idx);
    int rc = 1;
    if (!v || !idx)
        goto done;
    for (uint32_t j = 0; j <= SPHERE_STACKS; j++) {
        for (uint32_t i = 0; i <= SPHERE_SLICES; i++) {
            float s = (float)i / SPHERE_SLICES, t = (float)j / SPHERE_STACKS;
            float phi = 2.0f * pi * s, theta = pi * t;
            btf_vk_vertex *p = &v[j * (SPHERE_SLICES + 1) + i];
            /* Poles on +-y; u runs from +x towards -z, so that seen from
             * outside +u is to the right when v (from the north pole down)
             * is down, as in the image: an unmirrored layout. */
            p->normal[0] = sinf(theta) * cosf(phi);
            p->normal[1] = cosf(theta);
            p->normal[2] = -sinf(theta) * sinf(phi);
            memcpy(p->position, p->normal, sizeof p->normal);
            /* The tangent points along +u; w = +1: w * (n x t) points
             * towards decreasing v (btf_vk_vertex's convention). */
            p->tangent[0] = -sinf(phi);
            p->tangent[2] = -cosf(phi);
            p->tangent[3] = 1.0f;
            p->uv[0] = s;
            p->uv[1] = t;
        }
    }
    uint32_t k = 0;
    for (uint32_t j = 0; j < SPHERE_STACKS; j++)
        for (uint32_t i = 0; i < SPHERE_SLICES; i++) {
            uint32_t a = j * (SPHERE_SLICES + 1) + i, b = a + 1, c = a + SPHERE_SLICES + 1,
                     d = c + 1;
            uint32_t quad[6] = {a, c, b, b, c, d};
            memcpy(idx + k, quad, sizeof quad);
            k += 6;
        }
    e->index_count = ni;
    rc = create_buffer(e, VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, nv * sizeof *v, v, &e->vertices,
                       &e->vertices_memory) ||
         create_buffer(e, VK_BUFFER_USAGE_INDEX_BUFFER_BIT, ni * sizeof *idx, idx, &e->indices,
                       &e->indices_memory);
done:
    free(v);
    free(idx);
    return rc;
}

/* ---- 4. the libbtf_vk context ---- */

static void on_btf_vk(void *user, btf_vk_severity severity, const char *message) {
    (void)user;
    if (severity != BTF_VK_SEVERITY_INFO)
        fprintf(stderr, "minimal-engine: libbtf_vk: %s\n", message);
}

static int create_context(engine *e) {
    btf_vk_init_info ii = {0}; /* zero means "default" everywhere */
    ii.instance = e->instance;
    ii.physical_device = e->physical;
    ii.device = e->device;
    ii.queue_family = e->family;
    ii.queue = e->queue; /* uploads are submitted here */
    ii.get_instance_proc_addr = vkGetInstanceProcAddr;
    ii.render_pass = e->pass; /* the pass the draws are recorded in */
    ii.subpass = 0;
    ii.samples = VK_SAMPLE_COUNT_1_BIT;
    ii.frames_in_flight = FRAMES_IN_FLIGHT;
    ii.max_draws_per_frame = 4;
    ii.message = on_btf_vk;
    btf_vk_result r = btf_vk_context_create(&ii, &e->ctx);
    if (r != BTF_VK_SUCCESS) {
        fprintf(stderr, "minimal-engine: btf_vk_context_create: %s\n", btf_vk_strerror(r));
        return 1;
    }
    return 0;
}

/* ---- 5. the material: read the file, upload it ---- */

static int load_material(engine *e, const char *path) {
    btf_error err = {0};
    btf_material_read_info ri = {0};
    ri.path = path;
    if (btf_material_read(&ri, &e->material, &err) != BTF_OK) {
        fprintf(stderr, "minimal-engine: %s\n", err.message); /* names the file and why */
        return 1;
    }
    e->have_material = 1;
    btf_vk_material_info mi = {0};
    mi.material = &e->material;
    mi.format = BTF_VK_PARAM_FLOAT16; /* half the bytes of float32, visually the same */
    btf_vk_result r = btf_vk_material_create(e->ctx, &mi, &e->gpu_material);
    if (r != BTF_VK_SUCCESS) {
        fprintf(stderr, "minimal-engine: btf_vk_material_create: %s\n", btf_vk_strerror(r));
        return 1;
    }
    printf("material: %s, %dx%d texels, %.1f MiB on the device\n", path, e->material.width,
           e->material.height,
           (double)btf_vk_material_device_bytes(e->gpu_material) / (1024.0 * 1024.0));
    return 0;
}

/* ---- 6. the frame loop ---- */

/* Column-major matrices in Vulkan's clip space (y down, z in [0, 1]). */
static void look_at(const float eye[3], float out[16]) {
    /* Looking at the origin with +y up. */
    float f[3] = {-eye[0], -eye[1], -eye[2]}, up[3] = {0, 1, 0}, s[3], u[3];
    float lf = sqrtf(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
    for (int i = 0; i < 3; i++)
        f[i] /= lf;
    s[0] = f[1] * up[2] - f[2] * up[1];
    s[1] = f[2] * up[0] - f[0] * up[2];
    s[2] = f[0] * up[1] - f[1] * up[0];
    float ls = sqrtf(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
    for (int i = 0; i < 3; i++)
        s[i] /= ls;
    u[0] = s[1] * f[2] - s[2] * f[1];
    u[1] = s[2] * f[0] - s[0] * f[2];
    u[2] = s[0] * f[1] - s[1] * f[0];
    memset(out, 0, 16 * sizeof *out);
    for (int i = 0; i < 3; i++) {
        out[4 * i + 0] = s[i];
        out[4 * i + 1] = u[i];
        out[4 * i + 2] = -f[i];
    }
    out[12] = -(s[0] * eye[0] + s[1] * eye[1] + s[2] * eye[2]);
    out[13] = -(u[0] * eye[0] + u[1] * eye[1] + u[2] * eye[2]);
    out[14] = f[0] * eye[0] + f[1] * eye[1] + f[2] * eye[2];
    out[15] = 1.0f;
}

static void perspective(float fov_y_deg, float aspect, float znear, float zfar, float out[16]) {
    float f = 1.0f / tanf(0.5f * fov_y_deg * 3.14159265f / 180.0f);
    memset(out, 0, 16 * sizeof *out);
    out[0] = f / aspect;
    out[5] = -f; /* Vulkan's clip y points down */
    out[10] = zfar / (znear - zfar);
    out[11] = -1.0f;
    out[14] = znear * zfar / (znear - zfar);
}

static void multiply(const float a[16], const float b[16], float out[16]) {
    for (int c = 0; c < 4; c++)
        for (int r = 0; r < 4; r++) {
            float s = 0.0f;
            for (int k = 0; k < 4; k++)
                s += a[4 * k + r] * b[4 * c + k];
            out[4 * c + r] = s;
        }
}

/* Records frame `frame` into cmd: the pass, one material draw, and on the
 * last frame the copy of the colour image into the readback buffer. */
static int record_frame(engine *e, VkCommandBuffer cmd, int frame, int last) {
    VkCommandBufferBeginInfo bi = {.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
                                   .flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT};
    CHECK(vkBeginCommandBuffer(cmd, &bi), "vkBeginCommandBuffer");
    VkClearValue clear[2] = {{.color = {{0.0f, 0.0f, 0.0f, 1.0f}}}, {.depthStencil = {1.0f, 0}}};
    VkRenderPassBeginInfo rbi = {.sType = VK_STRUCTURE_TYPE_RENDER_PASS_BEGIN_INFO,
                                 .renderPass = e->pass,
                                 .framebuffer = e->framebuffer,
                                 .renderArea = {{0, 0}, {WIDTH, HEIGHT}},
                                 .clearValueCount = 2,
                                 .pClearValues = clear};
    vkCmdBeginRenderPass(cmd, &rbi, VK_SUBPASS_CONTENTS_INLINE);
    /* The two dynamic states libbtf_vk's pipelines declare: the engine sets them. */
    VkViewport vp = {0.0f, 0.0f, (float)WIDTH, (float)HEIGHT, 0.0f, 1.0f};
    VkRect2D scissor = {{0, 0}, {WIDTH, HEIGHT}};
    vkCmdSetViewport(cmd, 0, 1, &vp);
    vkCmdSetScissor(cmd, 0, 1, &scissor);

    /* The camera a little above the equator, the sphere turning a few
     * degrees per frame, a light from the upper left. */
    float eye[3] = {0.0f, 1.0f, 3.2f}, view[16], proj[16], clip_from_world[16], model[16];
    look_at(eye, view);
    perspective(40.0f, (float)WIDTH / (float)HEIGHT, 0.5f, 10.0f, proj);
    multiply(proj, view, clip_from_world);
    float angle = 0.1f * (float)frame, c = cosf(angle), s = sinf(angle);
    const float rotate_y[16] = {c, 0, -s, 0, 0, 1, 0, 0, s, 0, c, 0, 0, 0, 0, 1};
    memcpy(model, rotate_y, sizeof model);
    btf_vk_light sun = {.type = BTF_VK_LIGHT_DIRECTIONAL,
                        .position = {-0.5f, 0.7f, 0.6f}, /* towards the light */
                        .intensity = {2.5f, 2.5f, 2.5f}};
    btf_vk_draw_info d = {0};
    d.vertex_buffer = e->vertices;
    d.index_buffer = e->indices;
    d.index_type = VK_INDEX_TYPE_UINT32;
    d.count = e->index_count;
    multiply(clip_from_world, model, d.clip_from_object);
    memcpy(d.world_from_object, model, sizeof model);
    memcpy(d.camera_position, eye, sizeof eye);
    d.uv_scale[0] = 8.0f; /* u runs around 2 pi, v over pi: (2k, k) keeps texels square */
    d.uv_scale[1] = 4.0f;
    d.lights = &sun;
    d.light_count = 1;
    d.variant = BTF_VK_VARIANT_FULL;
    btf_vk_result r = btf_vk_cmd_draw(e->ctx, cmd, e->gpu_material, &d);
    if (r != BTF_VK_SUCCESS) {
        fprintf(stderr, "minimal-engine: btf_vk_cmd_draw: %s\n", btf_vk_strerror(r));
        return 1;
    }
    /* An engine would rebind its own pipeline and descriptor sets here. */
    vkCmdEndRenderPass(cmd);
    if (last) {
        VkBufferImageCopy copy = {.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1},
                                  .imageExtent = {WIDTH, HEIGHT, 1}};
        vkCmdCopyImageToBuffer(cmd, e->color, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, e->readback, 1,
                               &copy);
        VkMemoryBarrier to_host = {.sType = VK_STRUCTURE_TYPE_MEMORY_BARRIER,
                                   .srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT,
                                   .dstAccessMask = VK_ACCESS_HOST_READ_BIT};
        vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_HOST_BIT, 0, 1,
                             &to_host, 0, NULL, 0, NULL);
    }
    CHECK(vkEndCommandBuffer(cmd), "vkEndCommandBuffer");
    return 0;
}

static int run_frames(engine *e, int frames) {
    for (int frame = 0; frame < frames; frame++) {
        int slot = frame % FRAMES_IN_FLIGHT;
        /* Wait for the frame that used this slot FRAMES_IN_FLIGHT frames ago:
         * then its command buffer and libbtf_vk's uniform slot are free. */
        CHECK(vkWaitForFences(e->device, 1, &e->fence[slot], VK_TRUE, UINT64_MAX),
              "vkWaitForFences");
        CHECK(vkResetFences(e->device, 1, &e->fence[slot]), "vkResetFences");
        btf_vk_frame_begin(e->ctx);
        CHECK(vkResetCommandBuffer(e->cmd[slot], 0), "vkResetCommandBuffer");
        if (record_frame(e, e->cmd[slot], frame, frame == frames - 1) != 0)
            return 1;
        VkSubmitInfo si = {.sType = VK_STRUCTURE_TYPE_SUBMIT_INFO,
                           .commandBufferCount = 1,
                           .pCommandBuffers = &e->cmd[slot]};
        CHECK(vkQueueSubmit(e->queue, 1, &si, e->fence[slot]), "vkQueueSubmit");
    }
    CHECK(vkWaitForFences(e->device, FRAMES_IN_FLIGHT, e->fence, VK_TRUE, UINT64_MAX),
          "vkWaitForFences");
    printf("rendered %d frames of %dx%d\n", frames, WIDTH, HEIGHT);
    return 0;
}

/* ---- 7. read back, tone-map, write a PNG ---- */

static int write_png(engine *e, const char *path) {
    float *rgba;
    CHECK(vkMapMemory(e->device, e->readback_memory, 0, VK_WHOLE_SIZE, 0, (void **)&rgba),
          "vkMapMemory");
    float *rgb = malloc((size_t)WIDTH * HEIGHT * 3 * sizeof *rgb);
    int rc = 1;
    if (rgb) {
        /* What the frame holds (linear): the sphere in the centre, the
         * clear colour in the corner. */
        const float *centre = rgba + 4 * ((size_t)(HEIGHT / 2) * WIDTH + WIDTH / 2);
        printf("centre pixel: %.4f %.4f %.4f, corner pixel: %.4f %.4f %.4f\n", centre[0], centre[1],
               centre[2], rgba[0], rgba[1], rgba[2]);
        /* libbtf_vk writes linear radiance: tone mapping is the engine's. */
        for (size_t i = 0; i < (size_t)WIDTH * HEIGHT; i++)
            for (int c = 0; c < 3; c++) {
                float x = rgba[4 * i + (size_t)c];
                rgb[3 * i + (size_t)c] = x > 0.0f ? 1.0f - expf(-1.6f * x) : 0.0f;
            }
        btf_error err = {0};
        btf_image_write_info wi = {0};
        wi.path = path;
        wi.width = WIDTH;
        wi.height = HEIGHT;
        wi.channels = 3;
        wi.pixels = rgb;
        wi.bits = 8;
        wi.colorspace = BTF_COLORSPACE_SRGB;
        rc = btf_image_write_png(&wi, &err) == BTF_OK ? 0 : 1;
        if (rc)
            fprintf(stderr, "minimal-engine: %s\n", err.message);
        else
            printf("wrote %s\n", path);
    }
    free(rgb);
    vkUnmapMemory(e->device, e->readback_memory);
    return rc;
}

/* ---- 8. teardown: the GPU is idle, everything in reverse order ---- */

static void destroy(engine *e) {
    if (e->device) {
        vkDeviceWaitIdle(e->device);
        btf_vk_material_destroy(e->ctx, e->gpu_material); /* NULL is fine */
        btf_vk_context_destroy(e->ctx);
        vkDestroyBuffer(e->device, e->vertices, NULL);
        vkFreeMemory(e->device, e->vertices_memory, NULL);
        vkDestroyBuffer(e->device, e->indices, NULL);
        vkFreeMemory(e->device, e->indices_memory, NULL);
        for (int f = 0; f < FRAMES_IN_FLIGHT; f++)
            vkDestroyFence(e->device, e->fence[f], NULL);
        vkDestroyCommandPool(e->device, e->pool, NULL);
        vkDestroyBuffer(e->device, e->readback, NULL);
        vkFreeMemory(e->device, e->readback_memory, NULL);
        vkDestroyFramebuffer(e->device, e->framebuffer, NULL);
        vkDestroyRenderPass(e->device, e->pass, NULL);
        vkDestroyImageView(e->device, e->color_view, NULL);
        vkDestroyImageView(e->device, e->depth_view, NULL);
        vkDestroyImage(e->device, e->color, NULL);
        vkDestroyImage(e->device, e->depth, NULL);
        vkFreeMemory(e->device, e->color_memory, NULL);
        vkFreeMemory(e->device, e->depth_memory, NULL);
        vkDestroyDevice(e->device, NULL);
    }
    if (e->have_material)
        btf_material_free(&e->material); /* the CPU copy: ours until shutdown */
    if (e->messenger) {
        PFN_vkDestroyDebugUtilsMessengerEXT destroy_messenger =
            (PFN_vkDestroyDebugUtilsMessengerEXT)vkGetInstanceProcAddr(
                e->instance, "vkDestroyDebugUtilsMessengerEXT");
        if (destroy_messenger)
            destroy_messenger(e->instance, e->messenger, NULL);
    }
    if (e->instance)
        vkDestroyInstance(e->instance, NULL);
}

int main(int argc, char **argv) {
    const char *material = NULL, *out = NULL;
    int frames = 4, validate = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--validate"))
            validate = 1;
        else if (!strcmp(argv[i], "--frames") && i + 1 < argc)
            frames = atoi(argv[++i]);
        else if (!material)
            material = argv[i];
        else if (!out)
            out = argv[i];
        else
            material = NULL, i = argc;
    }
    if (!material || !out || frames < 1 || frames > 1000) {
        fprintf(stderr, "usage: minimal-engine MATERIAL.exr OUT.png [--frames N (1..1000, "
                        "default 4)] [--validate]\n");
        return 2;
    }
    engine e;
    memset(&e, 0, sizeof e);
    int rc = create_device(&e, validate);
    if (rc == 0)
        rc = create_target(&e) || create_mesh(&e) || create_context(&e) ||
             load_material(&e, material) || run_frames(&e, frames) || write_png(&e, out);
    destroy(&e); /* vkDestroyDevice is where the layer reports leaks */
    if (validate && e.validation_messages) {
        fprintf(stderr, "minimal-engine: %d validation messages\n", e.validation_messages);
        rc = 1;
    }
    return rc;
}
