/* btf-demo's Lambert floor and raw-data pipelines (demo_pipe.h). */
#include "demo_pipe.h"

#include "btf/btf_dataset.h"
#include "btf/btf_util.h"

#include "demo_shaders/demo_lambert_frag.h"
#include "demo_shaders/demo_plain_vert.h"
#include "demo_shaders/demo_raw_frag.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define DEMO_MAX_LIGHTS 8

/* std140 mirror of demo_draw_block (demo/shaders/demo_interface.glsl). */
typedef struct demo_ubo {
    float clip_from_object[16], world_from_object[16], normal_from_object[16];
    float camera_position[4], uv_transform[4];
    int32_t counts[4];
    float light_position[DEMO_MAX_LIGHTS][4];
    float light_intensity[DEMO_MAX_LIGHTS][4];
} demo_ubo;

static int fail(demo_gpu *gpu, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(gpu->error, sizeof gpu->error, fmt, ap);
    va_end(ap);
    return 1;
}

/* Set layout, pipeline layout, pool and the written set for binding 0
 * (uniforms), 1 (a combined image sampler) and, when `storage`, 2 (a storage
 * buffer). */
static int create_descriptors(demo_gpu *gpu, int storage, demo_pipe *p) {
    VkDescriptorSetLayoutBinding b[3] = {
        {0, VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, 1,
         VK_SHADER_STAGE_VERTEX_BIT | VK_SHADER_STAGE_FRAGMENT_BIT, NULL},
        {1, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, 1, VK_SHADER_STAGE_FRAGMENT_BIT, NULL},
        {2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1, VK_SHADER_STAGE_FRAGMENT_BIT, NULL},
    };
    uint32_t nb = storage ? 3u : 2u;
    VkDescriptorSetLayoutCreateInfo li = {
        .sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO,
        .bindingCount = nb,
        .pBindings = b,
    };
    if (vkCreateDescriptorSetLayout(gpu->device, &li, gpu->allocator, &p->set_layout) != VK_SUCCESS)
        return fail(gpu, "vkCreateDescriptorSetLayout failed");
    VkPipelineLayoutCreateInfo pli = {
        .sType = VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO,
        .setLayoutCount = 1,
        .pSetLayouts = &p->set_layout,
    };
    if (vkCreatePipelineLayout(gpu->device, &pli, gpu->allocator, &p->layout) != VK_SUCCESS)
        return fail(gpu, "vkCreatePipelineLayout failed");
    VkDescriptorPoolSize sizes[3] = {
        {VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, 1},
        {VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, 1},
        {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1},
    };
    VkDescriptorPoolCreateInfo dpi = {
        .sType = VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO,
        .maxSets = 1,
        .poolSizeCount = nb,
        .pPoolSizes = sizes,
    };
    if (vkCreateDescriptorPool(gpu->device, &dpi, gpu->allocator, &p->pool) != VK_SUCCESS)
        return fail(gpu, "vkCreateDescriptorPool failed");
    VkDescriptorSetAllocateInfo dai = {
        .sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO,
        .descriptorPool = p->pool,
        .descriptorSetCount = 1,
        .pSetLayouts = &p->set_layout,
    };
    if (vkAllocateDescriptorSets(gpu->device, &dai, &p->set) != VK_SUCCESS)
        return fail(gpu, "vkAllocateDescriptorSets failed");
    VkDescriptorBufferInfo ubi = {p->ubo.buffer, 0, sizeof(demo_ubo)};
    VkDescriptorImageInfo ii = {p->sampler, p->view, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkDescriptorBufferInfo sbi = {p->tables.buffer, 0, VK_WHOLE_SIZE};
    VkWriteDescriptorSet w[3] = {
        {.sType = VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET,
         .dstSet = p->set,
         .dstBinding = 0,
         .descriptorCount = 1,
         .descriptorType = VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER,
         .pBufferInfo = &ubi},
        {.sType = VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET,
         .dstSet = p->set,
         .dstBinding = 1,
         .descriptorCount = 1,
         .descriptorType = VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
         .pImageInfo = &ii},
        {.sType = VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET,
         .dstSet = p->set,
         .dstBinding = 2,
         .descriptorCount = 1,
         .descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
         .pBufferInfo = &sbi},
    };
    vkUpdateDescriptorSets(gpu->device, nb, w, 0, NULL);
    return 0;
}

/* The graphics pipeline: demo_plain.vert and `frag`, in p->layout. */
static int create_graphics_pipeline(demo_gpu *gpu, VkRenderPass pass, const uint32_t *frag,
                                    size_t frag_bytes, const VkSpecializationInfo *spec,
                                    demo_pipe *p) {
    VkShaderModule vs = demo_shader_module(gpu, demo_plain_vert_spv, sizeof demo_plain_vert_spv);
    VkShaderModule fs = demo_shader_module(gpu, frag, frag_bytes);
    int rc = 0;
    if (!vs || !fs) {
        rc = fail(gpu, "vkCreateShaderModule failed");
        goto out;
    }
    VkPipelineShaderStageCreateInfo st[2] = {
        {.sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO,
         .stage = VK_SHADER_STAGE_VERTEX_BIT,
         .module = vs,
         .pName = "main"},
        {.sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO,
         .stage = VK_SHADER_STAGE_FRAGMENT_BIT,
         .module = fs,
         .pName = "main",
         .pSpecializationInfo = spec},
    };
    VkVertexInputBindingDescription vb = {0, sizeof(btf_vk_vertex), VK_VERTEX_INPUT_RATE_VERTEX};
    VkVertexInputAttributeDescription va[4] = {
        {0, 0, VK_FORMAT_R32G32B32_SFLOAT, 0},
        {1, 0, VK_FORMAT_R32G32B32_SFLOAT, 12},
        {2, 0, VK_FORMAT_R32G32B32A32_SFLOAT, 24},
        {3, 0, VK_FORMAT_R32G32_SFLOAT, 40},
    };
    VkPipelineVertexInputStateCreateInfo vi = {
        .sType = VK_STRUCTURE_TYPE_PIPELINE_VERTEX_INPUT_STATE_CREATE_INFO,
        .vertexBindingDescriptionCount = 1,
        .pVertexBindingDescriptions = &vb,
        .vertexAttributeDescriptionCount = 4,
        .pVertexAttributeDescriptions = va,
    };
    VkPipelineDepthStencilStateCreateInfo ds = {
        .sType = VK_STRUCTURE_TYPE_PIPELINE_DEPTH_STENCIL_STATE_CREATE_INFO,
        .depthTestEnable = VK_TRUE,
        .depthWriteEnable = VK_TRUE,
        .depthCompareOp = VK_COMPARE_OP_LESS_OR_EQUAL,
    };
    demo_pipeline_state state;
    VkGraphicsPipelineCreateInfo gi = demo_pipeline_info(&state, st, &vi, p->layout, pass, 0);
    gi.pDepthStencilState = &ds;
    if (vkCreateGraphicsPipelines(gpu->device, VK_NULL_HANDLE, 1, &gi, gpu->allocator,
                                  &p->pipeline) != VK_SUCCESS) {
        p->pipeline = VK_NULL_HANDLE;
        rc = fail(gpu, "vkCreateGraphicsPipelines failed");
    }
out:
    if (vs)
        vkDestroyShaderModule(gpu->device, vs, gpu->allocator);
    if (fs)
        vkDestroyShaderModule(gpu->device, fs, gpu->allocator);
    return rc;
}

/* Descriptors and pipeline (create_descriptors, create_graphics_pipeline). */
static int build_pipeline(demo_gpu *gpu, VkRenderPass pass, const uint32_t *frag, size_t frag_bytes,
                          int storage, const VkSpecializationInfo *spec, demo_pipe *p) {
    if (create_descriptors(gpu, storage, p) != 0)
        return 1;
    return create_graphics_pipeline(gpu, pass, frag, frag_bytes, spec, p);
}

/* A sampled 2D array image filled from `staging` (tight rows, layer after
 * layer) through one submit and fence. */
static int upload_image(demo_gpu *gpu, VkFormat format, int w, int h, int layers,
                        const demo_buffer *staging, demo_pipe *p) {
    VkImageCreateInfo ci = demo_image_info(
        format, w, h, layers, VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT);
    if (vkCreateImage(gpu->device, &ci, gpu->allocator, &p->image) != VK_SUCCESS) {
        p->image = VK_NULL_HANDLE;
        return fail(gpu, "vkCreateImage (%dx%d, %d layers) failed", w, h, layers);
    }
    VkMemoryRequirements req;
    vkGetImageMemoryRequirements(gpu->device, p->image, &req);
    int type = demo_memory_type(gpu, req.memoryTypeBits, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT);
    VkMemoryAllocateInfo ai = {
        .sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
        .allocationSize = req.size,
        .memoryTypeIndex = (uint32_t)type,
    };
    if (type < 0 ||
        vkAllocateMemory(gpu->device, &ai, gpu->allocator, &p->image_memory) != VK_SUCCESS) {
        p->image_memory = VK_NULL_HANDLE;
        return fail(gpu, "device memory for a %llu-byte image: allocation failed",
                    (unsigned long long)req.size);
    }
    p->device_bytes += req.size;
    if (vkBindImageMemory(gpu->device, p->image, p->image_memory, 0) != VK_SUCCESS)
        return fail(gpu, "vkBindImageMemory failed");
    VkImageViewCreateInfo vi = {
        .sType = VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO,
        .image = p->image,
        .viewType = layers > 1 ? VK_IMAGE_VIEW_TYPE_2D_ARRAY : VK_IMAGE_VIEW_TYPE_2D,
        .format = format,
        .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, (uint32_t)layers},
    };
    if (vkCreateImageView(gpu->device, &vi, gpu->allocator, &p->view) != VK_SUCCESS) {
        p->view = VK_NULL_HANDLE;
        return fail(gpu, "vkCreateImageView failed");
    }
    VkCommandPoolCreateInfo pi = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
        .flags = VK_COMMAND_POOL_CREATE_TRANSIENT_BIT,
        .queueFamilyIndex = gpu->family,
    };
    VkCommandPool pool = VK_NULL_HANDLE;
    VkFence fence = VK_NULL_HANDLE;
    VkCommandBuffer cmd = VK_NULL_HANDLE;
    int rc = 0;
    VkFenceCreateInfo fci = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
    if (vkCreateCommandPool(gpu->device, &pi, gpu->allocator, &pool) != VK_SUCCESS ||
        vkCreateFence(gpu->device, &fci, gpu->allocator, &fence) != VK_SUCCESS) {
        rc = fail(gpu, "command pool or fence for the upload failed");
        goto out;
    }
    VkCommandBufferAllocateInfo cai = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
        .commandPool = pool,
        .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY,
        .commandBufferCount = 1,
    };
    VkCommandBufferBeginInfo bi = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
        .flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT,
    };
    if (vkAllocateCommandBuffers(gpu->device, &cai, &cmd) != VK_SUCCESS ||
        vkBeginCommandBuffer(cmd, &bi) != VK_SUCCESS) {
        rc = fail(gpu, "command buffer for the upload failed");
        goto out;
    }
    VkImageMemoryBarrier to_dst = {
        .sType = VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER,
        .dstAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT,
        .oldLayout = VK_IMAGE_LAYOUT_UNDEFINED,
        .newLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
        .srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
        .dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
        .image = p->image,
        .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, (uint32_t)layers},
    };
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT, 0,
                         0, NULL, 0, NULL, 1, &to_dst);
    VkBufferImageCopy region = {
        .imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, (uint32_t)layers},
        .imageExtent = {(uint32_t)w, (uint32_t)h, 1},
    };
    vkCmdCopyBufferToImage(cmd, staging->buffer, p->image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1,
                           &region);
    VkImageMemoryBarrier to_read = to_dst;
    to_read.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
    to_read.dstAccessMask = VK_ACCESS_SHADER_READ_BIT;
    to_read.oldLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
    to_read.newLayout = VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL;
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_FRAGMENT_SHADER_BIT,
                         0, 0, NULL, 0, NULL, 1, &to_read);
    VkSubmitInfo si = {
        .sType = VK_STRUCTURE_TYPE_SUBMIT_INFO,
        .commandBufferCount = 1,
        .pCommandBuffers = &cmd,
    };
    if (vkEndCommandBuffer(cmd) != VK_SUCCESS ||
        vkQueueSubmit(gpu->queue, 1, &si, fence) != VK_SUCCESS ||
        vkWaitForFences(gpu->device, 1, &fence, VK_TRUE, UINT64_MAX) != VK_SUCCESS)
        rc = fail(gpu, "submitting the image upload failed");
out:
    if (fence)
        vkDestroyFence(gpu->device, fence, gpu->allocator);
    if (pool)
        vkDestroyCommandPool(gpu->device, pool, gpu->allocator);
    return rc;
}

static int create_sampler(demo_gpu *gpu, VkFilter filter, demo_pipe *p) {
    VkSamplerCreateInfo si = {
        .sType = VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO,
        .magFilter = filter,
        .minFilter = filter,
        .mipmapMode = VK_SAMPLER_MIPMAP_MODE_NEAREST,
        .addressModeU = VK_SAMPLER_ADDRESS_MODE_REPEAT,
        .addressModeV = VK_SAMPLER_ADDRESS_MODE_REPEAT,
        .addressModeW = VK_SAMPLER_ADDRESS_MODE_REPEAT,
        .maxLod = 0.0f,
    };
    if (vkCreateSampler(gpu->device, &si, gpu->allocator, &p->sampler) != VK_SUCCESS) {
        p->sampler = VK_NULL_HANDLE;
        return fail(gpu, "vkCreateSampler failed");
    }
    return 0;
}

static int create_ubo(demo_gpu *gpu, demo_pipe *p) {
    demo_ubo zero;
    memset(&zero, 0, sizeof zero);
    if (demo_buffer_create(gpu, VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT, &zero, sizeof zero, &p->ubo))
        return 1;
    p->device_bytes += p->ubo.size;
    return 0;
}

/* A linear value as its 8-bit sRGB code (clamped to 0..1 first). */
static uint8_t srgb8(float v) {
    v = v > 0.0f ? (v < 1.0f ? v : 1.0f) : 0.0f;
    return (uint8_t)lrintf(255.0f * btf_linear_to_srgb(v));
}

static void *map_buffer(demo_gpu *gpu, demo_buffer *b) {
    void *map = NULL;
    if (vkMapMemory(gpu->device, b->memory, 0, VK_WHOLE_SIZE, 0, &map) != VK_SUCCESS)
        return NULL;
    return map;
}

int demo_lambert_create(demo_gpu *gpu, VkRenderPass pass, int width, int height,
                        const float *albedo_rgb, demo_pipe *out) {
    memset(out, 0, sizeof *out);
    if (width < 1 || height < 1 || width > 8192 || height > 8192 || !albedo_rgb)
        return fail(gpu, "lambert: albedo %dx%d out of 1..8192", width, height);
    size_t n = (size_t)width * (size_t)height;
    demo_buffer staging;
    if (demo_buffer_create(gpu, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, NULL, n * 4, &staging) != 0)
        return 1;
    uint8_t *map = map_buffer(gpu, &staging);
    if (!map) {
        demo_buffer_destroy(gpu, &staging);
        return fail(gpu, "vkMapMemory (staging) failed");
    }
    for (size_t i = 0; i < n; i++) {
        for (int c = 0; c < 3; c++)
            map[4 * i + (size_t)c] = srgb8(albedo_rgb[3 * i + (size_t)c]);
        map[4 * i + 3] = 255;
    }
    vkUnmapMemory(gpu->device, staging.memory);
    int rc = create_ubo(gpu, out);
    if (rc == 0)
        rc = upload_image(gpu, VK_FORMAT_R8G8B8A8_SRGB, width, height, 1, &staging, out);
    demo_buffer_destroy(gpu, &staging);
    if (rc == 0)
        rc = create_sampler(gpu, VK_FILTER_LINEAR, out);
    if (rc == 0)
        rc = build_pipeline(gpu, pass, demo_lambert_frag_spv, sizeof demo_lambert_frag_spv, 0, NULL,
                            out);
    if (rc != 0)
        demo_pipe_destroy(gpu, out);
    return rc;
}

/* The raw pipeline's storage buffer: header, view slots, both tables. */
static int raw_tables(demo_gpu *gpu, const btf_interp_tables *t, const int *slot, int n_views,
                      int n_lights, int cols, int w, int h, demo_pipe *p) {
    size_t nn = (size_t)t->size * (size_t)t->size;
    size_t words = 8 + (size_t)n_views + 16 * nn;
    uint32_t *d = calloc(words, sizeof *d);
    if (!d)
        return fail(gpu, "out of memory for the raw lookup tables");
    uint32_t head[8] = {(uint32_t)t->size,
                        (uint32_t)n_views,
                        (uint32_t)n_lights,
                        (uint32_t)cols,
                        (uint32_t)w,
                        (uint32_t)h,
                        0,
                        0};
    memcpy(d, head, sizeof head);
    for (int v = 0; v < n_views; v++)
        d[8 + v] = slot[v] >= 0 ? (uint32_t)slot[v] : 0xffffffffu;
    const btf_interp_table *tabs[2] = {&t->view, &t->light};
    uint32_t *o = d + 8 + n_views;
    for (int k = 0; k < 2; k++) {
        for (size_t i = 0; i < 4 * nn; i++)
            o[i] = tabs[k]->index[i];
        memcpy(o + 4 * nn, tabs[k]->weight, 4 * nn * sizeof(float));
        o += 8 * nn;
    }
    int rc = demo_buffer_create(gpu, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, d, words * sizeof *d,
                                &p->tables);
    free(d);
    if (rc == 0)
        p->device_bytes += p->tables.size;
    return rc;
}

/* The raw atlas: one layer a view, its nl lights as cols x rows cells of w x h. */
typedef struct raw_atlas {
    int nv, nl, w, h, cols, aw, ah, layers;
} raw_atlas;

/* The view and light directions (vxyz, lxyz: 3 floats each) and each view's
 * layer (slot: -1 when not uploaded); 1 (in gpu->error) when the dataset
 * or the view list does not suit raw mode. */
static int raw_directions(demo_gpu *gpu, btf_dataset *ds, const demo_raw_info *info,
                          const raw_atlas *at, float *vxyz, float *lxyz, int *slot) {
    for (int v = 0; v < at->nv; v++) {
        const btf_direction *d = btf_dataset_view_dir(ds, v);
        vxyz[3 * v] = d->x;
        vxyz[3 * v + 1] = d->y;
        vxyz[3 * v + 2] = d->z;
        slot[v] = info->views ? -1 : v;
        if (btf_dataset_light_count(ds, v) != at->nl)
            return fail(gpu, "%s: view %d has %d lights, view 0 %d: raw mode needs one light set",
                        info->dataset, v, btf_dataset_light_count(ds, v), at->nl);
    }
    for (int l = 0; l < at->nl; l++) {
        const btf_direction *d = btf_dataset_light_dir(ds, 0, l);
        lxyz[3 * l] = d->x;
        lxyz[3 * l + 1] = d->y;
        lxyz[3 * l + 2] = d->z;
    }
    for (int i = 0; info->views && i < at->layers; i++) {
        if (info->views[i] < 0 || info->views[i] >= at->nv)
            return fail(gpu, "raw mode: view %d out of 0..%d", info->views[i], at->nv - 1);
        slot[info->views[i]] = i;
    }
    return 0;
}

/* Decodes the uploaded views one at a time into the mapped staging memory
 * (the host never holds more than one decoded view). */
static int raw_fill(demo_gpu *gpu, btf_dataset *ds, const demo_raw_info *info, const raw_atlas *at,
                    uint8_t *map) {
    size_t layer_bytes = (size_t)at->aw * (size_t)at->ah * 4;
    memset(map, 0, layer_bytes * (size_t)at->layers);
    const int nl = at->nl, w = at->w, h = at->h;
    for (int i = 0; i < at->layers; i++) {
        int v = info->views ? info->views[i] : i;
        btf_view_data vd;
        btf_error err;
        memset(&err, 0, sizeof err);
        if (btf_dataset_load_view(ds, v, &vd, &err) != BTF_OK)
            return fail(gpu, "%s", err.message);
        uint8_t *layer = map + layer_bytes * (size_t)i;
        for (int l = 0; l < nl; l++) {
            int cx = (l % at->cols) * w, cy = (l / at->cols) * h;
            for (int y = 0; y < h; y++) {
                for (int x = 0; x < w; x++) {
                    size_t t = (size_t)y * (size_t)w + (size_t)x;
                    uint8_t *px =
                        layer + (((size_t)(cy + y) * (size_t)at->aw) + (size_t)(cx + x)) * 4;
                    for (int c = 0; c < 3; c++)
                        px[c] = srgb8(vd.samples[(t * 3 + (size_t)c) * (size_t)nl + (size_t)l]);
                    px[3] = 255;
                }
            }
        }
        btf_view_data_free(&vd);
    }
    return 0;
}

/* 2D_ARRAY view even for one layer: the shader declares sampler2DArray. */
static int raw_array_view(demo_gpu *gpu, demo_pipe *out) {
    vkDestroyImageView(gpu->device, out->view, gpu->allocator);
    VkImageViewCreateInfo vi = {
        .sType = VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO,
        .image = out->image,
        .viewType = VK_IMAGE_VIEW_TYPE_2D_ARRAY,
        .format = VK_FORMAT_R8G8B8A8_SRGB,
        .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1},
    };
    if (vkCreateImageView(gpu->device, &vi, gpu->allocator, &out->view) != VK_SUCCESS) {
        out->view = VK_NULL_HANDLE;
        return fail(gpu, "vkCreateImageView failed");
    }
    return 0;
}

/* The atlas geometry, checked against raw mode's needs and the device's limits. */
static int raw_geometry(demo_gpu *gpu, const demo_raw_info *info, const btf_dataset_desc *desc,
                        raw_atlas *at) {
    at->nv = desc->n_views;
    at->nl = desc->n_lights;
    at->w = desc->width;
    at->h = desc->height;
    at->cols = (int)ceil(sqrt((double)at->nl));
    int rows = (at->nl + at->cols - 1) / at->cols;
    at->aw = at->cols * at->w;
    at->ah = rows * at->h;
    at->layers = info->views ? info->n_views : at->nv;
    if (at->nv < 1 || at->nl < 3 || at->layers < 1 || at->layers > at->nv)
        return fail(gpu, "%s: %d views, %d lights: raw mode needs views and at least 3 lights",
                    info->dataset, at->nv, at->nl);
    if ((uint32_t)at->aw > gpu->props.limits.maxImageDimension2D ||
        (uint32_t)at->ah > gpu->props.limits.maxImageDimension2D ||
        (uint32_t)at->layers > gpu->props.limits.maxImageArrayLayers)
        return fail(gpu,
                    "%s: an atlas of %dx%d x %d layers exceeds the device's image limits (%u, %u)",
                    info->dataset, at->aw, at->ah, at->layers,
                    gpu->props.limits.maxImageDimension2D, gpu->props.limits.maxImageArrayLayers);
    return 0;
}

/* The raw pipeline, its view and light interpolation chosen by specialisation. */
static int raw_pipeline(demo_gpu *gpu, VkRenderPass pass, const demo_raw_info *info,
                        demo_pipe *out) {
    VkBool32 spec_data[2] = {info->view_interp ? VK_TRUE : VK_FALSE,
                             info->light_interp ? VK_TRUE : VK_FALSE};
    VkSpecializationMapEntry entries[2] = {{0, 0, sizeof(VkBool32)},
                                           {1, sizeof(VkBool32), sizeof(VkBool32)}};
    VkSpecializationInfo spec = {2, entries, sizeof spec_data, spec_data};
    return build_pipeline(gpu, pass, demo_raw_frag_spv, sizeof demo_raw_frag_spv, 1, &spec, out);
}

int demo_raw_create(demo_gpu *gpu, VkRenderPass pass, const demo_raw_info *info, demo_pipe *out) {
    memset(out, 0, sizeof *out);
    btf_error err;
    memset(&err, 0, sizeof err);
    btf_dataset *ds = NULL;
    btf_dataset_open_info oi = {.path = info->dataset, .threads = info->threads};
    if (btf_dataset_open(&oi, &ds, &err) != BTF_OK)
        return fail(gpu, "%s", err.message);
    btf_dataset_desc desc;
    btf_dataset_get_desc(ds, &desc);
    const btf_material *m = info->material;
    if (m && !info->any_dataset) {
        char ident[BTF_DATASET_IDENTITY_MAX], why[200] = "";
        btf_dataset_identity(ds, ident, sizeof ident);
        if (m->n_views != desc.n_views || m->n_lights != desc.n_lights || m->width != desc.width ||
            m->height != desc.height)
            snprintf(why, sizeof why,
                     "it has %d views x %d lights of %dx%d, the material %d x %d of %dx%d",
                     desc.n_views, desc.n_lights, desc.width, desc.height, m->n_views, m->n_lights,
                     m->width, m->height);
        else
            btf_dataset_identity_matches(m->dataset, ident, BTF_DATASET_IDENTITY_FILES, why,
                                         sizeof why);
        if (why[0]) {
            btf_dataset_close(ds);
            return fail(gpu,
                        "%s is not the dataset %s was fitted from: %s; pass --any-dataset to "
                        "draw it anyway",
                        info->dataset, info->material_path ? info->material_path : "the material",
                        why);
        }
    }
    int rc = 1;
    float *vxyz = NULL, *lxyz = NULL;
    int *slot = NULL;
    btf_sampling vs, ls;
    memset(&vs, 0, sizeof vs);
    memset(&ls, 0, sizeof ls);
    btf_interp_tables tables;
    memset(&tables, 0, sizeof tables);
    demo_buffer staging;
    memset(&staging, 0, sizeof staging);
    raw_atlas at;
    if (raw_geometry(gpu, info, &desc, &at) != 0)
        goto done;
    vxyz = malloc((size_t)at.nv * 3 * sizeof *vxyz);
    lxyz = malloc((size_t)at.nl * 3 * sizeof *lxyz);
    slot = malloc((size_t)at.nv * sizeof *slot);
    if (!vxyz || !lxyz || !slot) {
        fail(gpu, "out of memory");
        goto done;
    }
    if (raw_directions(gpu, ds, info, &at, vxyz, lxyz, slot) != 0)
        goto done;
    btf_interp_tables_create_info ti = {.views = &vs, .lights = &ls, .size = info->table_size};
    if (btf_sampling_from_vectors(vxyz, at.nv, NULL, &vs, &err) != BTF_OK ||
        btf_sampling_from_vectors(lxyz, at.nl, NULL, &ls, &err) != BTF_OK ||
        btf_interp_tables_create(&ti, &tables, &err) != BTF_OK) {
        fail(gpu, "%s: %s", info->dataset, err.message);
        goto done;
    }
    size_t layer_bytes = (size_t)at.aw * (size_t)at.ah * 4;
    if (demo_buffer_create(gpu, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, NULL,
                           layer_bytes * (size_t)at.layers, &staging) != 0)
        goto done;
    uint8_t *map = map_buffer(gpu, &staging);
    if (!map) {
        fail(gpu, "vkMapMemory (staging) failed");
        goto done;
    }
    int filled = raw_fill(gpu, ds, info, &at, map);
    vkUnmapMemory(gpu->device, staging.memory);
    if (filled != 0)
        goto done;
    out->layers = at.layers;
    if (create_ubo(gpu, out) != 0 ||
        upload_image(gpu, VK_FORMAT_R8G8B8A8_SRGB, at.aw, at.ah, at.layers, &staging, out) != 0 ||
        create_sampler(gpu, VK_FILTER_NEAREST, out) != 0 ||
        raw_tables(gpu, &tables, slot, at.nv, at.nl, at.cols, at.w, at.h, out) != 0)
        goto done;
    if (at.layers == 1 && raw_array_view(gpu, out) != 0)
        goto done;
    if (raw_pipeline(gpu, pass, info, out) != 0)
        goto done;
    rc = 0;
done:
    demo_buffer_destroy(gpu, &staging);
    btf_interp_tables_free(&tables);
    btf_sampling_free(&vs);
    btf_sampling_free(&ls);
    free(vxyz);
    free(lxyz);
    free(slot);
    btf_dataset_close(ds);
    if (rc != 0)
        demo_pipe_destroy(gpu, out);
    return rc;
}

/* Inverse transpose of the upper 3x3 (cofactors / determinant). */
static void normal_matrix(const float m[16], float out[16]) {
    float a = m[0], b = m[4], c = m[8], d = m[1], e = m[5], f = m[9], g = m[2], h = m[6], i = m[10];
    float co[9] = {e * i - f * h,    -(d * i - f * g), d * h - e * g,
                   -(b * i - c * h), a * i - c * g,    -(a * h - b * g),
                   b * f - c * e,    -(a * f - c * d), a * e - b * d};
    float det = a * co[0] + b * co[1] + c * co[2];
    float s = det != 0.0f ? 1.0f / det : 1.0f;
    memset(out, 0, 16 * sizeof *out);
    /* (M^-1)^T = cofactor matrix / det; row r, column k of M is m[4k + r]. */
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++)
            out[4 * k + r] = co[3 * r + k] * s;
    out[15] = 1.0f;
}

int demo_pipe_update(demo_gpu *gpu, demo_pipe *p, const btf_vk_draw_info *d) {
    demo_ubo u;
    memset(&u, 0, sizeof u);
    memcpy(u.clip_from_object, d->clip_from_object, sizeof u.clip_from_object);
    memcpy(u.world_from_object, d->world_from_object, sizeof u.world_from_object);
    normal_matrix(d->world_from_object, u.normal_from_object);
    memcpy(u.camera_position, d->camera_position, 3 * sizeof(float));
    int tiled = d->uv_scale[0] != 0.0f || d->uv_scale[1] != 0.0f;
    u.uv_transform[0] = tiled ? d->uv_scale[0] : 1.0f;
    u.uv_transform[1] = tiled ? d->uv_scale[1] : 1.0f;
    u.uv_transform[2] = d->uv_offset[0];
    u.uv_transform[3] = d->uv_offset[1];
    uint32_t n = d->light_count < DEMO_MAX_LIGHTS ? d->light_count : DEMO_MAX_LIGHTS;
    u.counts[0] = (int32_t)n;
    for (uint32_t l = 0; l < n; l++) {
        memcpy(u.light_position[l], d->lights[l].position, 3 * sizeof(float));
        u.light_position[l][3] = d->lights[l].type == BTF_VK_LIGHT_POINT ? 1.0f : 0.0f;
        memcpy(u.light_intensity[l], d->lights[l].intensity, 3 * sizeof(float));
    }
    void *map = map_buffer(gpu, &p->ubo);
    if (!map)
        return fail(gpu, "vkMapMemory (uniforms) failed");
    memcpy(map, &u, sizeof u);
    vkUnmapMemory(gpu->device, p->ubo.memory);
    return 0;
}

void demo_pipe_record(const demo_pipe *p, VkCommandBuffer cmd, const btf_vk_draw_info *d) {
    vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, p->pipeline);
    vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, p->layout, 0, 1, &p->set, 0,
                            NULL);
    VkDeviceSize off = d->vertex_offset;
    vkCmdBindVertexBuffers(cmd, 0, 1, &d->vertex_buffer, &off);
    if (d->index_buffer) {
        vkCmdBindIndexBuffer(cmd, d->index_buffer, d->index_offset, d->index_type);
        vkCmdDrawIndexed(cmd, d->count, 1, d->first_index, d->vertex_base, 0);
    } else {
        vkCmdDraw(cmd, d->count, 1, d->first_index, 0);
    }
}

void demo_pipe_destroy(demo_gpu *gpu, demo_pipe *p) {
    VkDevice dev = gpu->device;
    const VkAllocationCallbacks *a = gpu->allocator;
    if (p->pipeline)
        vkDestroyPipeline(dev, p->pipeline, a);
    if (p->layout)
        vkDestroyPipelineLayout(dev, p->layout, a);
    if (p->pool)
        vkDestroyDescriptorPool(dev, p->pool, a);
    if (p->set_layout)
        vkDestroyDescriptorSetLayout(dev, p->set_layout, a);
    if (p->sampler)
        vkDestroySampler(dev, p->sampler, a);
    if (p->view)
        vkDestroyImageView(dev, p->view, a);
    if (p->image)
        vkDestroyImage(dev, p->image, a);
    if (p->image_memory)
        vkFreeMemory(dev, p->image_memory, a);
    demo_buffer_destroy(gpu, &p->ubo);
    demo_buffer_destroy(gpu, &p->tables);
    memset(p, 0, sizeof *p);
}
