/* libbtf_vk materials: validation, lookup tables, one sub-allocated
 * device-local block, one staging block, and the upload: submitted and
 * waited for here (btf_vk_material_create), or recorded into the engine's
 * command buffer (btf_vk_material_record). */
#include "material_shape.h"
#include "vk_internal.h"

#include "btf/btf_interp.h"
#include "btf/btf_sampling.h"
#include "btf/btf_util.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

/* What the GPU side of a material looks like, before anything is created
 * (material_shape.h, shared with material_compressed.c). */
typedef btf_vk__shape shape;

/* The uints of one walk in the walk buffer: start grid, then triangles. */
static size_t walk_uints(const btf_interp_walk *w) {
    return (size_t)w->size * (size_t)w->size + (size_t)w->n_triangles * BTF_GPU_WALK_TRI;
}

/* Compressed materials add the view layer -> index map table and the mip
 * level table after the walks (btf_gpu_layout.h). */
static void set_walk_bytes(shape *sh, const btf_interp_tables *t) {
    sh->walk_bytes =
        (VkDeviceSize)(BTF_GPU_WALK_HEADER + walk_uints(&t->view_walk) +
                       walk_uints(&t->light_walk) +
                       (sh->compressed ? (size_t)sh->layers + BTF_GPU_MIP_LEVELS : 0)) *
        4;
}

static int mip_count(int w, int h) {
    int m = 1;
    while ((w >> m) > 0 || (h >> m) > 0)
        ++m;
    return m;
}

static int level_dim(int d, int m) {
    int v = d >> m;
    return v > 0 ? v : 1;
}

static bool finite_array(const float *v, size_t n, size_t *bad) {
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(v[i])) {
            *bad = i;
            return false;
        }
    }
    return true;
}

/* Every direction of `dirs` within 0.5 degrees of the sampling's. */
static btf_vk_result check_directions(btf_vk_context *ctx, const char *what,
                                      const btf_direction *dirs, int count,
                                      btf_sampling_kind kind) {
    btf_sampling s;
    btf_error err;
    btf_result br = btf_sampling_create(kind, &ctx->fit_allocator, &s, &err);
    if (br == BTF_ERROR_OUT_OF_MEMORY)
        return btf_vk__fail(ctx, BTF_VK_ERROR_OUT_OF_HOST_MEMORY, "%s", err.message);
    if (br != BTF_OK)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT, "material: %s", err.message);
    btf_vk_result r = BTF_VK_SUCCESS;
    if (s.count != count) {
        r = btf_vk__fail(ctx, BTF_VK_ERROR_MISMATCH,
                         "material: declares sampling %s (%d directions) but has %d %s",
                         btf_sampling_kind_name(kind), s.count, count, what);
    } else {
        const float tol = cosf(0.5f * 3.14159265f / 180.0f);
        for (int i = 0; i < count; i++) {
            float d = dirs[i].x * s.dirs[i].x + dirs[i].y * s.dirs[i].y + dirs[i].z * s.dirs[i].z;
            if (!(d >= tol)) {
                r = btf_vk__fail(ctx, BTF_VK_ERROR_MISMATCH,
                                 "material: %s %d is (theta %.2f, phi %.2f) but sampling %s has "
                                 "(theta %.2f, phi %.2f) there",
                                 what, i, (double)dirs[i].theta_deg, (double)dirs[i].phi_deg,
                                 btf_sampling_kind_name(kind), (double)s.dirs[i].theta_deg,
                                 (double)s.dirs[i].phi_deg);
                break;
            }
        }
    }
    btf_sampling_free(&s);
    return r;
}

/* Remap record of one (view, light) image in the remap buffer: lo[3],
 * inv[3], then the coefficients a_j[3], packed in whole vec4s
 * (btf_gpu_layout.h, BTF_GPU_REMAP_VEC4S). */
static size_t remap_vec4s(int degree) {
    return (size_t)BTF_GPU_REMAP_VEC4S(degree);
}

/* 1 / (hi - lo) for the shader's s = (y - lo) * inv. An empty range gives 0,
 * hence the CPU's s = 0; a span so small that the inverse overflows gets
 * FLT_MAX, which still sends every y off lo to 0 or 1 as the CPU's division
 * does, and keeps infinities out of the buffer. */
static float remap_inverse_span(float lo, float hi) {
    if (!(hi > lo))
        return 0.0f;
    float span = hi - lo; /* the CPU's float span */
    double inv = span > 0.0f ? 1.0 / (double)span : (double)FLT_MAX;
    return inv < (double)FLT_MAX ? (float)inv : FLT_MAX;
}

/* The material and the request before anything is sized: the model, the
 * shared limits, filter and format, the caller's expectations and the
 * directions of the material's own sampling. */
static btf_vk_result validate_request(btf_vk_context *ctx, const btf_vk_material_info *info) {
    const btf_material *m = info->material;
    if (!m)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT, "material info: no material");
    if (m->model != BTF_MODEL_LAFORTUNE && m->model != BTF_MODEL_LAFORTUNE_POLY)
        return btf_vk__fail(ctx, BTF_VK_ERROR_UNSUPPORTED,
                            "material: model %s is not rendered by libbtf_vk (Lafortune models "
                            "only)",
                            btf_model_name(m->model));
    /* The limits every part of btfkit shares (btf_limits.h): lobes, remap
     * degree, sizes, direction counts, the tables present. */
    btf_error verr = {0};
    if (btf_material_validate(m, BTF_MATERIAL_TABLES, "material", &verr) != BTF_OK)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT, "%s", verr.message);
    if (info->filter != BTF_VK_FILTER_TRILINEAR && info->filter != BTF_VK_FILTER_NEAREST)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT, "material info: filter %d",
                            (int)info->filter);
    if (info->format != BTF_VK_PARAM_FLOAT32 && info->format != BTF_VK_PARAM_FLOAT16 &&
        info->format != BTF_VK_PARAM_UNORM8)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT, "material info: format %d",
                            (int)info->format);

    /* Expectations of the caller, then the material against its own claim. */
    if (info->expect_sampling != BTF_SAMPLING_CUSTOM && info->expect_sampling != m->sampling)
        return btf_vk__fail(
            ctx, BTF_VK_ERROR_MISMATCH, "material: sampling %s where %s was asked for",
            btf_sampling_kind_name(m->sampling), btf_sampling_kind_name(info->expect_sampling));
    if (info->expect_views > 0 && info->expect_views != m->n_views)
        return btf_vk__fail(ctx, BTF_VK_ERROR_MISMATCH,
                            "material: %d views where %d were asked for", m->n_views,
                            info->expect_views);
    if (info->expect_lights > 0 && info->expect_lights != m->n_lights)
        return btf_vk__fail(ctx, BTF_VK_ERROR_MISMATCH,
                            "material: %d lights where %d were asked for", m->n_lights,
                            info->expect_lights);
    if (m->sampling != BTF_SAMPLING_CUSTOM) {
        btf_vk_result r = check_directions(ctx, "view", m->view_dirs, m->n_views, m->sampling);
        if (r == BTF_VK_SUCCESS)
            r = check_directions(ctx, "light", m->light_dirs, m->n_lights, m->sampling);
        if (r != BTF_VK_SUCCESS)
            return r;
    }
    return BTF_VK_SUCCESS;
}

/* The shared shape goes up once, from channel R: G and B must repeat it.
 * count is the floats of one view, texel_params those of one texel. */
static btf_vk_result check_shared_channels(btf_vk_context *ctx, const btf_material *m, int v,
                                           size_t count, size_t texel_params) {
    const float *p = m->params[v];
    const size_t np = (size_t)m->n_params;
    for (size_t t = 0; t < count / texel_params; t++)
        for (size_t k = 0; k < np; k++)
            if (k % BTF_LAFORTUNE_PARAMS != 0 &&
                (p[t * texel_params + np + k] != p[t * texel_params + k] ||
                 p[t * texel_params + 2 * np + k] != p[t * texel_params + k]))
                return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                                    "material: view %d texel %zu parameter %zu differs "
                                    "between the colour channels of a shared lobe shape",
                                    v, t, k);
    return BTF_VK_SUCCESS;
}

/* Each requested view: in range, asked for once, loaded, finite, and (for a
 * shared lobe shape) equal across the colour channels. */
static btf_vk_result validate_views(btf_vk_context *ctx, const btf_vk_material_info *info,
                                    int layers, size_t count, size_t texel_params) {
    const btf_material *m = info->material;
    for (int i = 0; i < layers; i++) {
        int v = info->views ? info->views[i] : i;
        if (v < 0 || v >= m->n_views)
            return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                                "material info: view index %d out of 0..%d", v, m->n_views - 1);
        for (int j = 0; j < i; j++) {
            if ((info->views ? info->views[j] : j) == v)
                return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                                    "material info: view %d requested twice", v);
        }
        if (!m->params[v])
            return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                                "material: parameters of view %d are not loaded", v);
        size_t bad;
        if (!finite_array(m->params[v], count, &bad))
            return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                                "material: view %d texel %zu channel %zu parameter %zu is not "
                                "finite",
                                v, bad / texel_params, bad % texel_params / (size_t)m->n_params,
                                bad % (size_t)m->n_params);
        if (m->lobe_shape == BTF_LOBE_SHAPE_SHARED) {
            btf_vk_result r = check_shared_channels(ctx, m, v, count, texel_params);
            if (r != BTF_VK_SUCCESS)
                return r;
        }
    }
    return BTF_VK_SUCCESS;
}

/* The table size asked for, and the image sizes against the device. */
static btf_vk_result validate_sizes(btf_vk_context *ctx, const btf_vk_material_info *info,
                                    int layers, int *table_size) {
    const btf_material *m = info->material;
    int n = info->table_size ? info->table_size : BTF_INTERP_DEFAULT_TABLE;
    if (n < 2 || n > BTF_INTERP_MAX_TABLE)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "material info: table_size %d out of 2..%d", n, BTF_INTERP_MAX_TABLE);
    const VkPhysicalDeviceLimits *lim = &ctx->properties.limits;
    if ((uint32_t)m->width > lim->maxImageDimension2D ||
        (uint32_t)m->height > lim->maxImageDimension2D || (uint32_t)n > lim->maxImageDimension2D)
        return btf_vk__fail(ctx, BTF_VK_ERROR_UNSUPPORTED,
                            "%s: %dx%d parameter maps or %d table exceed maxImageDimension2D %u",
                            ctx->properties.deviceName, m->width, m->height, n,
                            lim->maxImageDimension2D);
    if ((uint32_t)layers > lim->maxImageArrayLayers)
        return btf_vk__fail(ctx, BTF_VK_ERROR_UNSUPPORTED,
                            "%s: %d views exceed maxImageArrayLayers %u (upload a subset)",
                            ctx->properties.deviceName, layers, lim->maxImageArrayLayers);
    *table_size = n;
    return BTF_VK_SUCCESS;
}

/* The parameter format that goes up: float32 falls back to float16 where the
 * device cannot filter it. */
static void choose_format(btf_vk_context *ctx, btf_vk_param_format asked, shape *sh) {
    sh->format = asked;
    if (sh->format == BTF_VK_PARAM_FLOAT32 && !ctx->float32_linear) {
        btf_vk__message(ctx, BTF_VK_SEVERITY_WARNING,
                        "%s: R32G32B32A32_SFLOAT is not filterable, parameters go up as float16",
                        ctx->properties.deviceName);
        sh->format = BTF_VK_PARAM_FLOAT16;
    }
    switch (sh->format) {
    case BTF_VK_PARAM_FLOAT32:
        sh->vk_format = VK_FORMAT_R32G32B32A32_SFLOAT;
        sh->texel_bytes = 16;
        break;
    case BTF_VK_PARAM_FLOAT16:
        sh->vk_format = VK_FORMAT_R16G16B16A16_SFLOAT;
        sh->texel_bytes = 8;
        break;
    case BTF_VK_PARAM_UNORM8:
        sh->vk_format = VK_FORMAT_R8G8B8A8_UNORM;
        sh->texel_bytes = 4;
        break;
    }
}

/* The GPU shape of a validated material and request. */
static void fill_shape(btf_vk_context *ctx, const btf_vk_material_info *info, int layers,
                       int table_size, shape *sh) {
    const btf_material *m = info->material;
    int degree = m->model == BTF_MODEL_LAFORTUNE_POLY ? m->poly_degree : 0;
    size_t texel_params = (size_t)3 * (size_t)m->n_params;
    memset(sh, 0, sizeof *sh);
    sh->lobes = m->lobes;
    sh->degree = degree;
    sh->n_params = m->n_params;
    sh->shared = m->lobe_shape == BTF_LOBE_SHAPE_SHARED;
    sh->groups = sh->shared ? BTF_GPU_GROUPS_SHARED(m->lobes) : (int)((texel_params + 3) / 4);
    sh->width = m->width;
    sh->height = m->height;
    int full = mip_count(m->width, m->height);
    if (full > 16) /* beyond any device's maxImageDimension2D */
        full = 16;
    sh->mips = info->mip_levels <= 0 || info->mip_levels > full ? full : info->mip_levels;
    sh->layers = layers;
    sh->n_lights = m->n_lights;
    sh->table_size = table_size;
    sh->filter = info->filter;
    choose_format(ctx, info->format, sh);
    size_t floats = (size_t)layers * (size_t)m->n_lights * 4 * remap_vec4s(degree);
    sh->remap_bytes = (VkDeviceSize)(BTF_GPU_REMAP_HEADER_FLOATS + (degree > 0 ? floats : 4)) * 4;
    if (btf_material_is_compressed(m))
        btf_vk__compressed_shape(info, sh);
}

static btf_vk_result validate(btf_vk_context *ctx, const btf_vk_material_info *info, shape *sh) {
    btf_vk_result r = validate_request(ctx, info);
    if (r != BTF_VK_SUCCESS)
        return r;
    const btf_material *m = info->material;
    int degree = m->model == BTF_MODEL_LAFORTUNE_POLY ? m->poly_degree : 0;

    int layers = info->views ? info->n_views : m->n_views;
    if (layers < 1 || layers > m->n_views)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "material info: %d views requested of %d", layers, m->n_views);
    size_t texel_params = (size_t)3 * (size_t)m->n_params;
    size_t count = 0;
    if (__builtin_mul_overflow((size_t)m->width, (size_t)m->height, &count) ||
        __builtin_mul_overflow(count, texel_params, &count))
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT, "material: %dx%d too large",
                            m->width, m->height);
    r = btf_material_is_compressed(m) ? btf_vk__compressed_validate(ctx, info, layers)
                                      : validate_views(ctx, info, layers, count, texel_params);
    if (r != BTF_VK_SUCCESS)
        return r;
    if (degree > 0) {
        size_t n = (size_t)m->n_views * (size_t)m->n_lights * 3, bad;
        if (!finite_array(m->poly, n * (size_t)(degree + 1), &bad) ||
            !finite_array(m->poly_range, n * 2, &bad))
            return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                                "material: remap coefficient or range %zu is not finite", bad);
    }

    int table_size = 0;
    r = validate_sizes(ctx, info, layers, &table_size);
    if (r != BTF_VK_SUCCESS)
        return r;
    fill_shape(ctx, info, layers, table_size, sh);
    return BTF_VK_SUCCESS;
}

/* ---- resources and their memory ---- */

static void material_free(btf_vk_context *ctx, btf_vk_material *m) {
    VkDevice dev = ctx->info.device;
    const VkAllocationCallbacks *cb = btf_vk__callbacks(ctx);
    if (m->pool)
        ctx->vk.vkDestroyDescriptorPool(dev, m->pool, cb);
    for (int i = 0; i < BTF_GPU_MAX_GROUPS; i++) {
        if (m->param_views[i])
            ctx->vk.vkDestroyImageView(dev, m->param_views[i], cb);
        if (m->params[i])
            ctx->vk.vkDestroyImage(dev, m->params[i], cb);
    }
    for (int i = 0; i < 4; i++) {
        if (m->table_views[i])
            ctx->vk.vkDestroyImageView(dev, m->table_views[i], cb);
        if (m->tables[i])
            ctx->vk.vkDestroyImage(dev, m->tables[i], cb);
    }
    if (m->index_maps_view)
        ctx->vk.vkDestroyImageView(dev, m->index_maps_view, cb);
    if (m->index_maps)
        ctx->vk.vkDestroyImage(dev, m->index_maps, cb);
    if (m->remap)
        ctx->vk.vkDestroyBuffer(dev, m->remap, cb);
    if (m->walk)
        ctx->vk.vkDestroyBuffer(dev, m->walk, cb);
    for (uint32_t i = 0; i < m->block_count; i++)
        btf_vk__release(ctx, m->blocks[i].memory, m->blocks[i].size);
    btf_vk__free(ctx, m);
}

static btf_vk_result create_image(btf_vk_context *ctx, VkFormat format, int w, int h, int mips,
                                  int layers, const char *what, VkImage *out) {
    VkImageCreateInfo ii = {
        .sType = VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO,
        .imageType = VK_IMAGE_TYPE_2D,
        .format = format,
        .extent = {(uint32_t)w, (uint32_t)h, 1},
        .mipLevels = (uint32_t)mips,
        .arrayLayers = (uint32_t)layers,
        .samples = VK_SAMPLE_COUNT_1_BIT,
        .tiling = VK_IMAGE_TILING_OPTIMAL,
        .usage = VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT,
        .sharingMode = VK_SHARING_MODE_EXCLUSIVE,
        .initialLayout = VK_IMAGE_LAYOUT_UNDEFINED,
    };
    VkResult vr = ctx->vk.vkCreateImage(ctx->info.device, &ii, btf_vk__callbacks(ctx), out);
    if (vr != VK_SUCCESS) {
        *out = VK_NULL_HANDLE;
        return btf_vk__check(ctx, vr, what);
    }
    return BTF_VK_SUCCESS;
}

static const VkFormat table_formats[4] = {
    VK_FORMAT_R16G16B16A16_UINT, VK_FORMAT_R32G32B32A32_SFLOAT, VK_FORMAT_R16G16B16A16_UINT,
    VK_FORMAT_R32G32B32A32_SFLOAT};

/* Creates the images and the buffer (no memory yet). */
static btf_vk_result create_resources(btf_vk_context *ctx, const shape *sh, btf_vk_material *m) {
    btf_vk_result r;
    for (int g = 0; g < sh->groups; g++) {
        r = create_image(ctx, btf_vk__group_format(sh, g), sh->width, sh->height, sh->mips,
                         sh->layers, "vkCreateImage (parameter group)", &m->params[g]);
        if (r != BTF_VK_SUCCESS)
            return r;
    }
    for (int i = 0; i < 4; i++) {
        r = create_image(ctx, table_formats[i], sh->table_size, sh->table_size, 1, 1,
                         "vkCreateImage (lookup table)", &m->tables[i]);
        if (r != BTF_VK_SUCCESS)
            return r;
    }
    if (sh->compressed) {
        r = create_image(ctx, sh->index_format, sh->map_width, sh->map_height, sh->map_mips,
                         sh->maps, "vkCreateImage (index maps)", &m->index_maps);
        if (r != BTF_VK_SUCCESS)
            return r;
    }
    VkBufferCreateInfo bi = {
        .sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO,
        .size = sh->remap_bytes,
        .usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT,
        .sharingMode = VK_SHARING_MODE_EXCLUSIVE,
    };
    VkResult vr = ctx->vk.vkCreateBuffer(ctx->info.device, &bi, btf_vk__callbacks(ctx), &m->remap);
    if (vr != VK_SUCCESS) {
        m->remap = VK_NULL_HANDLE;
        return btf_vk__check(ctx, vr, "vkCreateBuffer (remap)");
    }
    m->remap_bytes = sh->remap_bytes;
    bi.size = sh->walk_bytes;
    vr = ctx->vk.vkCreateBuffer(ctx->info.device, &bi, btf_vk__callbacks(ctx), &m->walk);
    if (vr != VK_SUCCESS) {
        m->walk = VK_NULL_HANDLE;
        return btf_vk__check(ctx, vr, "vkCreateBuffer (walk)");
    }
    m->walk_bytes = sh->walk_bytes;
    return BTF_VK_SUCCESS;
}

/* Where each resource goes: block index and offset. */
typedef struct placement {
    uint32_t block[BTF_GPU_MAX_GROUPS + 7];
    VkDeviceSize offset[BTF_GPU_MAX_GROUPS + 7];
    int count;
} placement;

/* Groups the resources by memory type (one block per type; on most devices
 * a single one) and lays them out with the device's alignments. */
static btf_vk_result plan_memory(btf_vk_context *ctx, const shape *sh, btf_vk_material *m,
                                 placement *pl) {
    VkDevice dev = ctx->info.device;
    VkDeviceSize gran = ctx->properties.limits.bufferImageGranularity;
    if (gran == 0)
        gran = 1;
    pl->count = 0;
    m->block_count = 0;
    /* groups parameter images, 4 tables, remap, walk, then the index maps */
    int n = sh->groups + 6 + (sh->compressed ? 1 : 0);
    for (int i = 0; i < n; i++) {
        VkMemoryRequirements req;
        if (i == sh->groups + 6)
            ctx->vk.vkGetImageMemoryRequirements(dev, m->index_maps, &req);
        else if (i < sh->groups)
            ctx->vk.vkGetImageMemoryRequirements(dev, m->params[i], &req);
        else if (i < sh->groups + 4)
            ctx->vk.vkGetImageMemoryRequirements(dev, m->tables[i - sh->groups], &req);
        else
            ctx->vk.vkGetBufferMemoryRequirements(dev, i == sh->groups + 4 ? m->remap : m->walk,
                                                  &req);
        uint32_t type =
            btf_vk__memory_type(ctx, req.memoryTypeBits, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT);
        if (type == UINT32_MAX)
            type = btf_vk__memory_type(ctx, req.memoryTypeBits, 0);
        if (type == UINT32_MAX)
            return btf_vk__fail(ctx, BTF_VK_ERROR_UNSUPPORTED,
                                "%s: no memory type for a material resource",
                                ctx->properties.deviceName);
        uint32_t b = 0;
        while (b < m->block_count && m->blocks[b].type != type)
            ++b;
        if (b == m->block_count) {
            m->blocks[b].type = type;
            m->blocks[b].size = 0;
            m->blocks[b].memory = VK_NULL_HANDLE;
            ++m->block_count;
        }
        /* Images and the buffer share blocks: keep them a granularity apart. */
        VkDeviceSize align = req.alignment > gran ? req.alignment : gran;
        VkDeviceSize off = (m->blocks[b].size + align - 1) / align * align;
        pl->block[i] = b;
        pl->offset[i] = off;
        m->blocks[b].size = off + req.size;
        ++pl->count;
    }
    return BTF_VK_SUCCESS;
}

static btf_vk_result bind_memory(btf_vk_context *ctx, const shape *sh, btf_vk_material *m,
                                 const placement *pl) {
    VkDevice dev = ctx->info.device;
    for (uint32_t b = 0; b < m->block_count; b++) {
        VkDeviceSize size = m->blocks[b].size;
        m->blocks[b].size = 0; /* counts as allocated only once it is */
        btf_vk_result r =
            btf_vk__allocate(ctx, size, m->blocks[b].type, "vkAllocateMemory (material block)",
                             &m->blocks[b].memory);
        if (r != BTF_VK_SUCCESS)
            return r;
        m->blocks[b].size = size;
        m->device_bytes += size;
    }
    for (int i = 0; i < pl->count; i++) {
        VkDeviceMemory mem = m->blocks[pl->block[i]].memory;
        VkResult vr;
        if (i == sh->groups + 6)
            vr = ctx->vk.vkBindImageMemory(dev, m->index_maps, mem, pl->offset[i]);
        else if (i < sh->groups)
            vr = ctx->vk.vkBindImageMemory(dev, m->params[i], mem, pl->offset[i]);
        else if (i < sh->groups + 4)
            vr = ctx->vk.vkBindImageMemory(dev, m->tables[i - sh->groups], mem, pl->offset[i]);
        else
            vr = ctx->vk.vkBindBufferMemory(dev, i == sh->groups + 4 ? m->remap : m->walk, mem,
                                            pl->offset[i]);
        if (vr != VK_SUCCESS)
            return btf_vk__check(ctx, vr, "vkBind*Memory (material)");
    }
    return BTF_VK_SUCCESS;
}

static btf_vk_result create_views(btf_vk_context *ctx, const shape *sh, btf_vk_material *m) {
    VkImageViewCreateInfo vi = {
        .sType = VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO,
        .viewType = VK_IMAGE_VIEW_TYPE_2D_ARRAY,
        .format = sh->vk_format,
        .subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, (uint32_t)sh->mips, 0,
                             (uint32_t)sh->layers},
    };
    VkDevice dev = ctx->info.device;
    const VkAllocationCallbacks *cb = btf_vk__callbacks(ctx);
    for (int g = 0; g < sh->groups; g++) {
        vi.image = m->params[g];
        vi.format = btf_vk__group_format(sh, g);
        VkResult vr = ctx->vk.vkCreateImageView(dev, &vi, cb, &m->param_views[g]);
        if (vr != VK_SUCCESS) {
            m->param_views[g] = VK_NULL_HANDLE;
            return btf_vk__check(ctx, vr, "vkCreateImageView (parameter group)");
        }
    }
    vi.viewType = VK_IMAGE_VIEW_TYPE_2D;
    vi.subresourceRange.levelCount = 1;
    vi.subresourceRange.layerCount = 1;
    for (int i = 0; i < 4; i++) {
        vi.image = m->tables[i];
        vi.format = table_formats[i];
        VkResult vr = ctx->vk.vkCreateImageView(dev, &vi, cb, &m->table_views[i]);
        if (vr != VK_SUCCESS) {
            m->table_views[i] = VK_NULL_HANDLE;
            return btf_vk__check(ctx, vr, "vkCreateImageView (lookup table)");
        }
    }
    if (sh->compressed) {
        vi.image = m->index_maps;
        vi.viewType = VK_IMAGE_VIEW_TYPE_2D_ARRAY;
        vi.format = sh->index_format;
        vi.subresourceRange.levelCount = (uint32_t)sh->map_mips;
        vi.subresourceRange.layerCount = (uint32_t)sh->maps;
        VkResult vr = ctx->vk.vkCreateImageView(dev, &vi, cb, &m->index_maps_view);
        if (vr != VK_SUCCESS) {
            m->index_maps_view = VK_NULL_HANDLE;
            return btf_vk__check(ctx, vr, "vkCreateImageView (index maps)");
        }
    }
    return BTF_VK_SUCCESS;
}

/* ---- staging contents ---- */

typedef struct staging_layout {
    VkDeviceSize param_offset[BTF_GPU_MAX_GROUPS][16]; /* per group and level: all layers */
    VkDeviceSize table_offset[4];
    VkDeviceSize index_offset[16]; /* compressed: per level, all index-map layers */
    VkDeviceSize remap_offset;
    VkDeviceSize walk_offset;
    VkDeviceSize total;
} staging_layout;

static void layout_staging(const shape *sh, staging_layout *sl) {
    VkDeviceSize off = 0;
    for (int g = 0; g < sh->groups; g++) {
        for (int l = 0; l < sh->mips; l++) {
            sl->param_offset[g][l] = off;
            off += (VkDeviceSize)level_dim(sh->width, l) * (VkDeviceSize)level_dim(sh->height, l) *
                   (VkDeviceSize)sh->layers * btf_vk__group_texel_bytes(sh, g);
        }
    }
    /* Each copy's bufferOffset must be a multiple of its texel size (up to 16). */
    off = (off + 15) / 16 * 16;
    VkDeviceSize table = (VkDeviceSize)sh->table_size * (VkDeviceSize)sh->table_size;
    for (int i = 0; i < 4; i++) {
        sl->table_offset[i] = off;
        off += table * (i % 2 == 0 ? 8u : 16u);
    }
    for (int l = 0; sh->compressed && l < sh->map_mips; l++) {
        sl->index_offset[l] = off;
        off += (VkDeviceSize)level_dim(sh->map_width, l) *
               (VkDeviceSize)level_dim(sh->map_height, l) * (VkDeviceSize)sh->maps *
               sh->index_bytes;
        off = (off + 3) / 4 * 4; /* bufferOffset: a multiple of the texel size and of 4 */
    }
    sl->remap_offset = off;
    off += sh->remap_bytes;
    off = (off + 3) / 4 * 4;
    sl->walk_offset = off;
    off += sh->walk_bytes;
    sl->total = off;
}

/* Floats a texel takes on the GPU: the material layout's 3 * n_params, or
 * BTF_GPU_SHARED_PARAMS per lobe for the shared shape. */
static int gpu_floats(const shape *sh) {
    return sh->shared ? BTF_GPU_SHARED_PARAMS * sh->lobes : 3 * sh->n_params;
}

/* The material-layout index (c * n_params + k) of GPU float f: the shared
 * shape's rho of channel q, or its direction and exponent from channel R
 * (which G and B repeat). */
static int gpu_source(const shape *sh, int f) {
    if (!sh->shared)
        return f;
    int j = f / BTF_GPU_SHARED_PARAMS, q = f % BTF_GPU_SHARED_PARAMS;
    int base = BTF_LAFORTUNE_PARAMS * j;
    return q < 3 ? q * sh->n_params + base : base + (q - 2);
}

/* Per flattened parameter: decoded = stored * scale + offset. */
typedef struct param_coding {
    float scale[4 * BTF_GPU_MAX_GROUPS];
    float offset[4 * BTF_GPU_MAX_GROUPS];
} param_coding;

/* Level 0 of layer i's parameter images: the view's parameter map, or its
 * codebook (entries in place of texels). */
static const float *layer_source(const btf_vk_material_info *info, const shape *sh, int i) {
    int v = btf_vk__view_of_layer(info, i);
    return sh->compressed ? info->material->codebook[v] : info->material->params[v];
}

static void choose_coding(const btf_vk_material_info *info, const shape *sh, param_coding *pc) {
    int nf = gpu_floats(sh), stride = 3 * sh->n_params;
    for (int f = 0; f < 4 * BTF_GPU_MAX_GROUPS; f++) {
        pc->scale[f] = 1.0f;
        pc->offset[f] = 0.0f;
    }
    if (sh->format != BTF_VK_PARAM_UNORM8)
        return;
    size_t texels =
        sh->compressed ? (size_t)sh->codebook_size : (size_t)sh->width * (size_t)sh->height;
    for (int f = 0; f < nf; f++) {
        float lo = INFINITY, hi = -INFINITY;
        for (int i = 0; i < sh->layers; i++) {
            const float *p = layer_source(info, sh, i);
            for (size_t t = 0; t < texels; t++) {
                float v = p[t * (size_t)stride + (size_t)gpu_source(sh, f)];
                lo = v < lo ? v : lo;
                hi = v > hi ? v : hi;
            }
        }
        pc->offset[f] = lo;
        pc->scale[f] = hi - lo;
    }
}

static void store_texel(const shape *sh, const param_coding *pc, const float *src, int g,
                        unsigned char *dst) {
    int nf = gpu_floats(sh);
    for (int k = 0; k < 4; k++) {
        int f = 4 * g + k;
        float v = f < nf ? src[gpu_source(sh, f)] : 0.0f;
        switch (sh->format) {
        case BTF_VK_PARAM_FLOAT32:
            memcpy(dst + 4 * k, &v, 4);
            break;
        case BTF_VK_PARAM_FLOAT16: {
            uint16_t h = btf_float_to_half(v);
            memcpy(dst + 2 * k, &h, 2);
            break;
        }
        case BTF_VK_PARAM_UNORM8: {
            float s = f < nf && pc->scale[f] > 0.0f ? (v - pc->offset[f]) / pc->scale[f] : 0.0f;
            s = s < 0.0f ? 0.0f : (s > 1.0f ? 1.0f : s);
            dst[k] = (unsigned char)lrintf(s * 255.0f);
            break;
        }
        }
    }
}

/* Texel t of codebook image `image`: the coded groups it packs (group_bytes
 * each, consecutive), zero past the entry's groups. */
static void store_entry(const shape *sh, const param_coding *pc, const float *src, int image,
                        unsigned char *dst) {
    VkDeviceSize tb = btf_vk__group_texel_bytes(sh, image);
    int per = (int)(16 / sh->group_bytes);
    for (int j = 0; j < (int)(tb / sh->group_bytes); j++) {
        int g = image * per + j;
        if (g < sh->entry_groups)
            store_texel(sh, pc, src, g, dst + (VkDeviceSize)j * sh->group_bytes);
        else
            memset(dst + (VkDeviceSize)j * sh->group_bytes, 0, sh->group_bytes);
    }
}

/* 2x2 box average of the parameters of one level into the next. */
static void downsample(const float *src, int sw, int sh_, float *dst, int dw, int dh, int nf) {
    for (int y = 0; y < dh; y++) {
        for (int x = 0; x < dw; x++) {
            int x0 = 2 * x < sw ? 2 * x : sw - 1, x1 = 2 * x + 1 < sw ? 2 * x + 1 : x0;
            int y0 = 2 * y < sh_ ? 2 * y : sh_ - 1, y1 = 2 * y + 1 < sh_ ? 2 * y + 1 : y0;
            const float *a = src + ((size_t)y0 * (size_t)sw + (size_t)x0) * (size_t)nf;
            const float *b = src + ((size_t)y0 * (size_t)sw + (size_t)x1) * (size_t)nf;
            const float *c = src + ((size_t)y1 * (size_t)sw + (size_t)x0) * (size_t)nf;
            const float *d = src + ((size_t)y1 * (size_t)sw + (size_t)x1) * (size_t)nf;
            float *o = dst + ((size_t)y * (size_t)dw + (size_t)x) * (size_t)nf;
            for (int f = 0; f < nf; f++)
                o[f] = 0.25f * (a[f] + b[f] + c[f] + d[f]);
        }
    }
}

/* One walk: start grid, then per triangle the affine rows and the links;
 * corners are turned into layers (views) through layer_of (NULL: identity),
 * -1 where the direction carries no data here. Returns the uints written. */
static size_t put_walk(const btf_interp_walk *w, const int *layer_of, int n_dirs, uint32_t *out) {
    size_t o = 0;
    for (size_t e = 0; e < (size_t)w->size * (size_t)w->size; e++)
        out[o++] = w->start[e];
    for (int t = 0; t < w->n_triangles; t++) {
        memcpy(out + o + BTF_GPU_WALK_TRI_AFFINE,
               w->affine + BTF_GPU_WALK_AFFINE_FLOATS * (size_t)t,
               BTF_GPU_WALK_AFFINE_FLOATS * sizeof(float));
        const int32_t *links = w->links + BTF_GPU_WALK_LINKS * (size_t)t;
        for (int k = 0; k < BTF_GPU_WALK_LINKS; k++) {
            int32_t v = links[k];
            if (k < 3 && v >= 0) /* a corner (BTF_GPU_WALK_TRI_CORNERS) */
                v = v < n_dirs ? (layer_of ? layer_of[v] : v) : -1;
            out[o + BTF_GPU_WALK_TRI_LINKS + (size_t)k] = (uint32_t)v;
        }
        o += BTF_GPU_WALK_TRI;
    }
    return o;
}

static btf_vk_result fill_walk(btf_vk_context *ctx, const btf_vk_material_info *info,
                               const btf_interp_tables *tables, uint32_t *out) {
    const btf_material *m = info->material;
    int *layer_of = NULL;
    if (info->views) {
        layer_of = btf_vk__calloc(ctx, (size_t)m->n_views, sizeof *layer_of);
        if (!layer_of)
            return btf_vk__fail(ctx, BTF_VK_ERROR_OUT_OF_HOST_MEMORY, "walk layer map");
        for (int v = 0; v < m->n_views; v++)
            layer_of[v] = -1;
        for (int layer = 0; layer < info->n_views; layer++)
            layer_of[info->views[layer]] = layer;
    }
    uint32_t *body = out + BTF_GPU_WALK_HEADER;
    size_t nv = put_walk(&tables->view_walk, layer_of, m->n_views, body);
    size_t nl = put_walk(&tables->light_walk, NULL, m->n_lights, body + nv);
    btf_vk__free(ctx, layer_of);
    const btf_interp_walk *vw = &tables->view_walk, *lw = &tables->light_walk;
    uint32_t header[BTF_GPU_WALK_HEADER] = {0};
    uint32_t *hv = header + BTF_GPU_WALK_VIEW, *hl = header + BTF_GPU_WALK_LIGHT;
    hv[BTF_GPU_WALK_N] = (uint32_t)vw->size;
    hv[BTF_GPU_WALK_START] = BTF_GPU_WALK_HEADER;
    hv[BTF_GPU_WALK_TRIANGLES] =
        (uint32_t)(BTF_GPU_WALK_HEADER + (size_t)vw->size * (size_t)vw->size);
    hl[BTF_GPU_WALK_N] = (uint32_t)lw->size;
    hl[BTF_GPU_WALK_START] = (uint32_t)(BTF_GPU_WALK_HEADER + nv);
    hl[BTF_GPU_WALK_TRIANGLES] =
        (uint32_t)(BTF_GPU_WALK_HEADER + nv + (size_t)lw->size * (size_t)lw->size);
    header[BTF_GPU_WALK_TOTAL] = (uint32_t)(nv + nl);
    memcpy(out, header, sizeof header);
    return BTF_VK_SUCCESS;
}

/* The parameter images (or codebooks), every level of every layer. */
static btf_vk_result fill_params(btf_vk_context *ctx, const btf_vk_material_info *info,
                                 const shape *sh, const staging_layout *sl, const param_coding *pc,
                                 const float *mip, unsigned char *map) {
    int nf = 3 * sh->n_params;
    /* Scratch for levels 1.. of one view: two levels at a time. */
    size_t l1 = (size_t)level_dim(sh->width, 1) * (size_t)level_dim(sh->height, 1) * (size_t)nf;
    float *scratch = NULL;
    if (sh->mips > 1) {
        scratch = btf_vk__calloc(ctx, 2 * l1, sizeof(float));
        if (!scratch)
            return btf_vk__fail(ctx, BTF_VK_ERROR_OUT_OF_HOST_MEMORY,
                                "material upload: %zu bytes of mipmap scratch", 2 * l1 * 4);
    }
    /* A codebook fills its image's rows with its K entries, then the mip
     * levels' entries (mip, the layer's at layer * (entries - K)); the rest
     * of the last row is 0. */
    size_t filled = sh->compressed ? (size_t)sh->entries : SIZE_MAX;
    size_t base = sh->compressed ? (size_t)sh->codebook_size : SIZE_MAX;
    for (int layer = 0; layer < sh->layers; layer++) {
        const float *level = layer_source(info, sh, layer);
        const float *extra = mip ? mip + (size_t)layer * (filled - base) * (size_t)nf : NULL;
        for (int l = 0; l < sh->mips; l++) {
            int w = level_dim(sh->width, l), h = level_dim(sh->height, l);
            if (l > 0) {
                float *next = scratch + (l % 2) * l1;
                downsample(level, level_dim(sh->width, l - 1), level_dim(sh->height, l - 1), next,
                           w, h, nf);
                level = next;
            }
            size_t texels = (size_t)w * (size_t)h;
            for (int g = 0; g < sh->groups; g++) {
                VkDeviceSize tb = btf_vk__group_texel_bytes(sh, g);
                unsigned char *dst =
                    map + sl->param_offset[g][l] + (VkDeviceSize)layer * texels * tb;
                for (size_t t = 0; t < texels; t++) {
                    if (t >= filled)
                        memset(dst + t * tb, 0, tb);
                    else if (sh->compressed)
                        store_entry(sh, pc,
                                    t < base ? level + t * (size_t)nf
                                             : extra + (t - base) * (size_t)nf,
                                    g, dst + t * tb);
                    else
                        store_texel(sh, pc, level + t * (size_t)nf, g, dst + t * tb);
                }
            }
        }
    }
    btf_vk__free(ctx, scratch);

    return BTF_VK_SUCCESS;
}

/* The view and light interpolation tables; with a view subset, view indices
 * become layers. */
static btf_vk_result fill_tables(btf_vk_context *ctx, const btf_vk_material_info *info,
                                 const shape *sh, const staging_layout *sl,
                                 const btf_interp_tables *tables, unsigned char *map) {
    const btf_material *m = info->material;
    size_t entries = (size_t)sh->table_size * (size_t)sh->table_size;
    if (!info->views) {
        memcpy(map + sl->table_offset[0], tables->view.index, entries * 8);
        memcpy(map + sl->table_offset[1], tables->view.weight, entries * 16);
    } else {
        /* View indices become layers; a corner on a view that was not
         * uploaded loses its weight (outside the region the subset covers). */
        int *layer_of = btf_vk__calloc(ctx, (size_t)m->n_views, sizeof *layer_of);
        if (!layer_of)
            return btf_vk__fail(ctx, BTF_VK_ERROR_OUT_OF_HOST_MEMORY, "view layer map");
        for (int v = 0; v < m->n_views; v++)
            layer_of[v] = -1;
        for (int layer = 0; layer < sh->layers; layer++)
            layer_of[info->views[layer]] = layer;
        uint16_t *index = (uint16_t *)(void *)(map + sl->table_offset[0]);
        float *weight = (float *)(void *)(map + sl->table_offset[1]);
        for (size_t e = 0; e < entries; e++) {
            uint16_t ci[4] = {0, 0, 0, 0};
            float cw[4] = {0, 0, 0, 0};
            int n = 0;
            /* Keep the surviving corners in their order (by decreasing weight,
             * as the nearest variants expect), dropped ones last. */
            for (int k = 0; k < 3; k++) {
                int v = tables->view.index[4 * e + (size_t)k];
                float w = tables->view.weight[4 * e + (size_t)k];
                int layer = v < m->n_views ? layer_of[v] : -1;
                if (layer >= 0 && w > 0.0f) {
                    ci[n] = (uint16_t)layer;
                    cw[n] = w;
                    ++n;
                }
            }
            memcpy(index + 4 * e, ci, sizeof ci);
            memcpy(weight + 4 * e, cw, sizeof cw);
        }
        btf_vk__free(ctx, layer_of);
    }
    memcpy(map + sl->table_offset[2], tables->light.index, entries * 8);
    memcpy(map + sl->table_offset[3], tables->light.weight, entries * 16);

    return BTF_VK_SUCCESS;
}

/* The remap buffer: header, parameter coding, one record per light and layer. */
static void fill_remap(const btf_vk_material_info *info, const shape *sh, const staging_layout *sl,
                       const param_coding *pc, unsigned char *map) {
    const btf_material *m = info->material;
    unsigned char *rb = map + sl->remap_offset;
    uint32_t header[BTF_GPU_REMAP_HEADER_UINTS] = {(uint32_t)sh->layers, (uint32_t)sh->n_lights, 0,
                                                   (uint32_t)sh->table_size};
    header[2] = sh->degree > 0 ? (uint32_t)remap_vec4s(sh->degree) : 0;
    memcpy(rb, header, sizeof header);
    memcpy(rb + 16, pc->scale, sizeof pc->scale);
    memcpy(rb + 16 + sizeof pc->scale, pc->offset, sizeof pc->offset);
    float *data = (float *)(void *)(rb + 4 * BTF_GPU_REMAP_HEADER_FLOATS);
    if (sh->degree > 0) {
        size_t nc = (size_t)(sh->degree + 1);
        size_t stride = 4 * remap_vec4s(sh->degree);
        for (int layer = 0; layer < sh->layers; layer++) {
            size_t v = (size_t)(info->views ? info->views[layer] : layer);
            for (int l = 0; l < sh->n_lights; l++) {
                float *rec = data + ((size_t)l * (size_t)sh->layers + (size_t)layer) * stride;
                memset(rec, 0, stride * sizeof *rec);
                for (int c = 0; c < 3; c++) {
                    size_t img = btf_material_image_index(m, (int)v, l, c);
                    const float *range = m->poly_range + 2 * img;
                    rec[BTF_GPU_REMAP_LO + c] = range[0];
                    rec[BTF_GPU_REMAP_INV + c] = remap_inverse_span(range[0], range[1]);
                    for (size_t j = 0; j < nc; j++)
                        rec[BTF_GPU_REMAP_COEFFS + 3 * j + (size_t)c] = m->poly[img * nc + j];
                }
            }
        }
    } else {
        memset(data, 0, 4 * sizeof *data);
    }
}

static btf_vk_result fill_staging(btf_vk_context *ctx, const btf_vk_material_info *info,
                                  const shape *sh, const staging_layout *sl, const param_coding *pc,
                                  const btf_interp_tables *tables, unsigned char *map) {
    /* A compressed material's index maps first: their mip levels make the
     * entries that follow the K base entries of each codebook. */
    float *mip = NULL;
    btf_vk_result r = BTF_VK_SUCCESS;
    if (sh->compressed && sh->entries > sh->codebook_size) {
        size_t n = (size_t)sh->layers * (size_t)(sh->entries - sh->codebook_size) * 3 *
                   (size_t)sh->n_params;
        mip = btf_vk__calloc(ctx, n, sizeof *mip);
        if (!mip)
            return btf_vk__fail(ctx, BTF_VK_ERROR_OUT_OF_HOST_MEMORY,
                                "material upload: %zu bytes of mip-level entries", 4 * n);
    }
    if (sh->compressed)
        r = btf_vk__compressed_fill_maps(ctx, info, sh, sl->index_offset, map, mip);
    if (r == BTF_VK_SUCCESS)
        r = fill_params(ctx, info, sh, sl, pc, mip, map);
    btf_vk__free(ctx, mip);
    if (r == BTF_VK_SUCCESS)
        r = fill_tables(ctx, info, sh, sl, tables, map);
    if (r != BTF_VK_SUCCESS)
        return r;
    fill_remap(info, sh, sl, pc, map);
    uint32_t *walk = (uint32_t *)(void *)(map + sl->walk_offset);
    r = fill_walk(ctx, info, tables, walk);
    if (r != BTF_VK_SUCCESS || !sh->compressed)
        return r;
    uint32_t at = BTF_GPU_WALK_HEADER + walk[BTF_GPU_WALK_TOTAL];
    walk[BTF_GPU_WALK_MAPS] = at;
    btf_vk__compressed_map_table(info, sh, walk + at);
    return BTF_VK_SUCCESS;
}

/* ---- the upload ---- */

static void image_barrier(VkImageMemoryBarrier *b, VkImage image, uint32_t mips, uint32_t layers,
                          VkImageLayout from, VkImageLayout to, VkAccessFlags src,
                          VkAccessFlags dst) {
    memset(b, 0, sizeof *b);
    b->sType = VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER;
    b->srcAccessMask = src;
    b->dstAccessMask = dst;
    b->oldLayout = from;
    b->newLayout = to;
    b->srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
    b->dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
    b->image = image;
    b->subresourceRange.aspectMask = VK_IMAGE_ASPECT_COLOR_BIT;
    b->subresourceRange.levelCount = mips;
    b->subresourceRange.layerCount = layers;
}

static void record_upload(btf_vk_context *ctx, VkCommandBuffer cmd, const shape *sh,
                          const staging_layout *sl, VkBuffer staging, btf_vk_material *m) {
    VkImageMemoryBarrier bars[BTF_GPU_MAX_GROUPS + 5];
    int nb = 0;
    for (int g = 0; g < sh->groups; g++)
        image_barrier(&bars[nb++], m->params[g], (uint32_t)sh->mips, (uint32_t)sh->layers,
                      VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 0,
                      VK_ACCESS_TRANSFER_WRITE_BIT);
    for (int i = 0; i < 4; i++)
        image_barrier(&bars[nb++], m->tables[i], 1, 1, VK_IMAGE_LAYOUT_UNDEFINED,
                      VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 0, VK_ACCESS_TRANSFER_WRITE_BIT);
    if (sh->compressed)
        image_barrier(&bars[nb++], m->index_maps, (uint32_t)sh->map_mips, (uint32_t)sh->maps,
                      VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 0,
                      VK_ACCESS_TRANSFER_WRITE_BIT);
    ctx->vk.vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT,
                                 VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 0, NULL, 0, NULL, (uint32_t)nb,
                                 bars);

    for (int g = 0; g < sh->groups; g++) {
        VkBufferImageCopy regions[16];
        for (int l = 0; l < sh->mips; l++) {
            VkBufferImageCopy r = {
                .bufferOffset = sl->param_offset[g][l],
                .imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, (uint32_t)l, 0,
                                     (uint32_t)sh->layers},
                .imageExtent = {(uint32_t)level_dim(sh->width, l),
                                (uint32_t)level_dim(sh->height, l), 1},
            };
            regions[l] = r;
        }
        ctx->vk.vkCmdCopyBufferToImage(cmd, staging, m->params[g],
                                       VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, (uint32_t)sh->mips,
                                       regions);
    }
    for (int i = 0; i < 4; i++) {
        VkBufferImageCopy r = {
            .bufferOffset = sl->table_offset[i],
            .imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1},
            .imageExtent = {(uint32_t)sh->table_size, (uint32_t)sh->table_size, 1},
        };
        ctx->vk.vkCmdCopyBufferToImage(cmd, staging, m->tables[i],
                                       VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &r);
    }
    if (sh->compressed) {
        VkBufferImageCopy regions[16];
        for (int l = 0; l < sh->map_mips; l++) {
            VkBufferImageCopy r = {
                .bufferOffset = sl->index_offset[l],
                .imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, (uint32_t)l, 0, (uint32_t)sh->maps},
                .imageExtent = {(uint32_t)level_dim(sh->map_width, l),
                                (uint32_t)level_dim(sh->map_height, l), 1},
            };
            regions[l] = r;
        }
        ctx->vk.vkCmdCopyBufferToImage(cmd, staging, m->index_maps,
                                       VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, (uint32_t)sh->map_mips,
                                       regions);
    }
    VkBufferCopy bc = {sl->remap_offset, 0, sh->remap_bytes};
    ctx->vk.vkCmdCopyBuffer(cmd, staging, m->remap, 1, &bc);
    VkBufferCopy wc = {sl->walk_offset, 0, sh->walk_bytes};
    ctx->vk.vkCmdCopyBuffer(cmd, staging, m->walk, 1, &wc);

    nb = 0;
    for (int g = 0; g < sh->groups; g++)
        image_barrier(&bars[nb++], m->params[g], (uint32_t)sh->mips, (uint32_t)sh->layers,
                      VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                      VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL, VK_ACCESS_TRANSFER_WRITE_BIT,
                      VK_ACCESS_SHADER_READ_BIT);
    for (int i = 0; i < 4; i++)
        image_barrier(&bars[nb++], m->tables[i], 1, 1, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                      VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL, VK_ACCESS_TRANSFER_WRITE_BIT,
                      VK_ACCESS_SHADER_READ_BIT);
    if (sh->compressed)
        image_barrier(&bars[nb++], m->index_maps, (uint32_t)sh->map_mips, (uint32_t)sh->maps,
                      VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                      VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL, VK_ACCESS_TRANSFER_WRITE_BIT,
                      VK_ACCESS_SHADER_READ_BIT);
    VkBufferMemoryBarrier bb[2] = {
        {
            .sType = VK_STRUCTURE_TYPE_BUFFER_MEMORY_BARRIER,
            .srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT,
            .dstAccessMask = VK_ACCESS_SHADER_READ_BIT,
            .srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
            .dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
            .buffer = m->remap,
            .size = VK_WHOLE_SIZE,
        },
        {
            .sType = VK_STRUCTURE_TYPE_BUFFER_MEMORY_BARRIER,
            .srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT,
            .dstAccessMask = VK_ACCESS_SHADER_READ_BIT,
            .srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
            .dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
            .buffer = m->walk,
            .size = VK_WHOLE_SIZE,
        },
    };
    ctx->vk.vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT,
                                 VK_PIPELINE_STAGE_FRAGMENT_SHADER_BIT, 0, 0, NULL, 2, bb,
                                 (uint32_t)nb, bars);
}

typedef struct upload_objects {
    VkBuffer staging;
    VkDeviceMemory staging_memory;
    VkDeviceSize staging_bytes;
    VkCommandPool pool;
    VkFence fence;
} upload_objects;

static void upload_release(btf_vk_context *ctx, upload_objects *u) {
    VkDevice dev = ctx->info.device;
    const VkAllocationCallbacks *cb = btf_vk__callbacks(ctx);
    if (u->fence)
        ctx->vk.vkDestroyFence(dev, u->fence, cb);
    if (u->pool)
        ctx->vk.vkDestroyCommandPool(dev, u->pool, NULL);
    if (u->staging)
        ctx->vk.vkDestroyBuffer(dev, u->staging, cb);
    btf_vk__release(ctx, u->staging_memory, u->staging_bytes);
}

/* The staging buffer of an upload, filled: every byte the copies read. */
static btf_vk_result stage(btf_vk_context *ctx, const btf_vk_material_info *info, const shape *sh,
                           const btf_interp_tables *tables, const staging_layout *sl,
                           upload_objects *u) {
    VkDevice dev = ctx->info.device;
    const VkAllocationCallbacks *cb = btf_vk__callbacks(ctx);
    VkBufferCreateInfo bi = {
        .sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO,
        .size = sl->total,
        .usage = VK_BUFFER_USAGE_TRANSFER_SRC_BIT,
        .sharingMode = VK_SHARING_MODE_EXCLUSIVE,
    };
    VkResult vr = ctx->vk.vkCreateBuffer(dev, &bi, cb, &u->staging);
    if (vr != VK_SUCCESS) {
        u->staging = VK_NULL_HANDLE;
        return btf_vk__check(ctx, vr, "vkCreateBuffer (staging)");
    }
    VkMemoryRequirements req;
    ctx->vk.vkGetBufferMemoryRequirements(dev, u->staging, &req);
    uint32_t type = btf_vk__memory_type(ctx, req.memoryTypeBits,
                                        VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT |
                                            VK_MEMORY_PROPERTY_HOST_COHERENT_BIT);
    if (type == UINT32_MAX)
        return btf_vk__fail(ctx, BTF_VK_ERROR_UNSUPPORTED, "%s: no host-visible staging memory",
                            ctx->properties.deviceName);
    btf_vk_result r =
        btf_vk__allocate(ctx, req.size, type, "vkAllocateMemory (staging)", &u->staging_memory);
    if (r != BTF_VK_SUCCESS)
        return r;
    u->staging_bytes = req.size;
    vr = ctx->vk.vkBindBufferMemory(dev, u->staging, u->staging_memory, 0);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkBindBufferMemory (staging)");
    void *map = NULL;
    vr = ctx->vk.vkMapMemory(dev, u->staging_memory, 0, VK_WHOLE_SIZE, 0, &map);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkMapMemory (staging)");
    param_coding pc;
    choose_coding(info, sh, &pc);
    r = fill_staging(ctx, info, sh, sl, &pc, tables, map);
    ctx->vk.vkUnmapMemory(dev, u->staging_memory);
    return r;
}

/* The simple path: records the copies into a transient command buffer,
 * submits it to the engine's queue and waits on a fence. */
static btf_vk_result submit_and_wait(btf_vk_context *ctx, const shape *sh, const staging_layout *sl,
                                     btf_vk_material *m, upload_objects *u) {
    VkDevice dev = ctx->info.device;
    const VkAllocationCallbacks *cb = btf_vk__callbacks(ctx);
    VkCommandPoolCreateInfo pi = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
        .flags = VK_COMMAND_POOL_CREATE_TRANSIENT_BIT,
        .queueFamilyIndex = ctx->info.queue_family,
    };
    /* The one object not on the engine's callbacks: Mesa's command recording
     * (lavapipe 22.3) crashes in the vkCmd* that follows a failed allocation,
     * so a host-memory failure while recording the upload would take the
     * process down instead of returning an error. The pool lives only for
     * this call. */
    VkResult vr = ctx->vk.vkCreateCommandPool(dev, &pi, NULL, &u->pool);
    if (vr != VK_SUCCESS) {
        u->pool = VK_NULL_HANDLE;
        return btf_vk__check(ctx, vr, "vkCreateCommandPool (upload)");
    }
    VkCommandBufferAllocateInfo ai = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
        .commandPool = u->pool,
        .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY,
        .commandBufferCount = 1,
    };
    VkCommandBuffer cmd;
    vr = ctx->vk.vkAllocateCommandBuffers(dev, &ai, &cmd);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkAllocateCommandBuffers (upload)");
    VkCommandBufferBeginInfo cbi = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
        .flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT,
    };
    vr = ctx->vk.vkBeginCommandBuffer(cmd, &cbi);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkBeginCommandBuffer (upload)");
    record_upload(ctx, cmd, sh, sl, u->staging, m);
    vr = ctx->vk.vkEndCommandBuffer(cmd);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkEndCommandBuffer (upload)");
    VkFenceCreateInfo fi = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
    vr = ctx->vk.vkCreateFence(dev, &fi, cb, &u->fence);
    if (vr != VK_SUCCESS) {
        u->fence = VK_NULL_HANDLE;
        return btf_vk__check(ctx, vr, "vkCreateFence (upload)");
    }
    VkSubmitInfo si = {
        .sType = VK_STRUCTURE_TYPE_SUBMIT_INFO,
        .commandBufferCount = 1,
        .pCommandBuffers = &cmd,
    };
    vr = ctx->vk.vkQueueSubmit(ctx->info.queue, 1, &si, u->fence);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkQueueSubmit (upload)");
    vr = ctx->vk.vkWaitForFences(dev, 1, &u->fence, VK_TRUE, UINT64_MAX);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkWaitForFences (upload)");
    return BTF_VK_SUCCESS;
}

static btf_vk_result write_descriptors(btf_vk_context *ctx, const shape *sh, btf_vk_material *m) {
    VkDevice dev = ctx->info.device;
    VkDescriptorPoolSize sizes[2] = {
        {VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, BTF_GPU_MAX_GROUPS + 5},
        {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 2},
    };
    VkDescriptorPoolCreateInfo pi = {
        .sType = VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO,
        .maxSets = 1,
        .poolSizeCount = 2,
        .pPoolSizes = sizes,
    };
    VkResult vr = ctx->vk.vkCreateDescriptorPool(dev, &pi, btf_vk__callbacks(ctx), &m->pool);
    if (vr != VK_SUCCESS) {
        m->pool = VK_NULL_HANDLE;
        return btf_vk__check(ctx, vr, "vkCreateDescriptorPool (material)");
    }
    VkDescriptorSetAllocateInfo ai = {
        .sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO,
        .descriptorPool = m->pool,
        .descriptorSetCount = 1,
        .pSetLayouts = sh->compressed ? &ctx->compressed_material_layout : &ctx->material_layout,
    };
    vr = ctx->vk.vkAllocateDescriptorSets(dev, &ai, &m->set);
    if (vr != VK_SUCCESS)
        return btf_vk__check(ctx, vr, "vkAllocateDescriptorSets (material)");

    VkDescriptorImageInfo params[BTF_GPU_MAX_GROUPS], tables[4];
    for (int g = 0; g < BTF_GPU_MAX_GROUPS; g++) {
        /* Slots past the material's groups are never read (the specialisation
         * compiles them out) but must hold a valid view. */
        params[g].sampler = m->filter == BTF_VK_FILTER_NEAREST || sh->compressed
                                ? ctx->nearest_sampler /* codebooks: words, texelFetch */
                                : ctx->param_sampler;
        params[g].imageView = m->param_views[g < sh->groups ? g : 0];
        params[g].imageLayout = VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL;
    }
    for (int i = 0; i < 4; i++) {
        tables[i].sampler = ctx->table_sampler;
        tables[i].imageView = m->table_views[i];
        tables[i].imageLayout = VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL;
    }
    VkDescriptorImageInfo maps = {ctx->nearest_sampler, m->index_maps_view,
                                  VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkDescriptorBufferInfo buf = {m->remap, 0, VK_WHOLE_SIZE};
    VkDescriptorBufferInfo walk = {m->walk, 0, VK_WHOLE_SIZE};
    VkWriteDescriptorSet w[BTF_GPU_MATERIAL_BINDINGS];
    memset(w, 0, sizeof w);
    for (int i = 0; i < BTF_GPU_MATERIAL_BINDINGS; i++) {
        w[i].sType = VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET;
        w[i].dstSet = m->set;
        w[i].dstBinding = (uint32_t)i;
        w[i].descriptorCount = 1;
        w[i].descriptorType = VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER;
    }
    w[BTF_GPU_BINDING_PARAMS].descriptorCount = BTF_GPU_MAX_GROUPS;
    w[BTF_GPU_BINDING_PARAMS].pImageInfo = params;
    /* tables[] (view index, view weight, light index, light weight) bind in that order */
    _Static_assert(BTF_GPU_BINDING_LIGHT_WEIGHT == BTF_GPU_BINDING_VIEW_INDEX + 3,
                   "the four table bindings are consecutive");
    for (int i = 0; i < 4; i++)
        w[BTF_GPU_BINDING_VIEW_INDEX + i].pImageInfo = &tables[i];
    w[BTF_GPU_BINDING_REMAP].descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
    w[BTF_GPU_BINDING_REMAP].pBufferInfo = &buf;
    w[BTF_GPU_BINDING_WALK].descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
    w[BTF_GPU_BINDING_WALK].pBufferInfo = &walk;
    /* The index maps (the last binding) exist for compressed materials only;
     * the uncompressed shader and set layout do not declare them. */
    _Static_assert(BTF_GPU_BINDING_INDEX_MAPS == BTF_GPU_MATERIAL_BINDINGS - 1,
                   "the index maps are the last material binding");
    w[BTF_GPU_BINDING_INDEX_MAPS].pImageInfo = &maps;
    ctx->vk.vkUpdateDescriptorSets(
        dev, sh->compressed ? BTF_GPU_MATERIAL_BINDINGS : BTF_GPU_BINDING_INDEX_MAPS, w, 0, NULL);
    return BTF_VK_SUCCESS;
}

/* Tables over all of the material's views and lights: a subset upload keeps
 * the full triangulation (a Delaunay triangulation of the subset would blend
 * other views inside the region the subset covers); fill_staging maps view
 * indices to layers. */
static btf_vk_result build_tables(btf_vk_context *ctx, const btf_material *m, int size,
                                  btf_interp_tables *out) {
    btf_sampling views = {.kind = BTF_SAMPLING_CUSTOM, .count = m->n_views, .dirs = m->view_dirs};
    btf_sampling lights = {
        .kind = BTF_SAMPLING_CUSTOM, .count = m->n_lights, .dirs = m->light_dirs};
    btf_interp_tables_create_info ti = {
        .views = &views,
        .lights = &lights,
        .size = size,
        .allocator = &ctx->fit_allocator,
    };
    btf_error err;
    btf_result br = btf_interp_tables_create(&ti, out, &err);
    if (br == BTF_ERROR_OUT_OF_MEMORY)
        return btf_vk__fail(ctx, BTF_VK_ERROR_OUT_OF_HOST_MEMORY, "lookup tables: %s", err.message);
    if (br != BTF_OK)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT, "lookup tables: %s", err.message);
    return BTF_VK_SUCCESS;
}

static btf_vk_material *material_alloc(btf_vk_context *ctx, const shape *sh) {
    btf_vk_material *m = btf_vk__calloc(ctx, 1, sizeof *m);
    if (!m)
        return NULL;
    m->lobes = sh->lobes;
    m->poly_degree = sh->degree;
    m->n_params = sh->n_params;
    m->groups = sh->groups;
    m->shared = sh->shared;
    m->width = sh->width;
    m->height = sh->height;
    m->mip_levels = sh->mips;
    m->n_views = sh->layers;
    m->n_lights = sh->n_lights;
    m->table_size = sh->table_size;
    m->format = sh->format;
    m->filter = sh->filter;
    if (sh->compressed) {
        m->compressed = 1;
        m->codebook_size = sh->codebook_size;
        m->index_maps_count = sh->maps;
        m->width = sh->map_width;
        m->height = sh->map_height;
        m->mip_levels = sh->map_mips;
    }
    return m;
}

/* Everything of an upload but the copies: the material with its resources,
 * memory, views and descriptors, and the filled staging buffer in *u (with
 * its layout in *sl). On failure nothing is left and *out is NULL. */
static btf_vk_result build_material(btf_vk_context *ctx, const btf_vk_material_info *info,
                                    shape *sh, staging_layout *sl, upload_objects *u,
                                    btf_vk_material **out) {
    *out = NULL;
    btf_vk_result r = validate(ctx, info, sh);
    if (r != BTF_VK_SUCCESS)
        return r;
    btf_vk_material *m = material_alloc(ctx, sh);
    if (!m)
        return btf_vk__fail(ctx, BTF_VK_ERROR_OUT_OF_HOST_MEMORY, "btf_vk_material_create");
    btf_interp_tables tables;
    memset(&tables, 0, sizeof tables);
    placement pl;

    r = build_tables(ctx, info->material, sh->table_size, &tables);
    bool have_tables = r == BTF_VK_SUCCESS;
    if (have_tables)
        set_walk_bytes(sh, &tables);
    if (r == BTF_VK_SUCCESS)
        r = create_resources(ctx, sh, m);
    if (r == BTF_VK_SUCCESS)
        r = plan_memory(ctx, sh, m, &pl);
    if (r == BTF_VK_SUCCESS)
        r = bind_memory(ctx, sh, m, &pl);
    if (r == BTF_VK_SUCCESS)
        r = create_views(ctx, sh, m);
    if (r == BTF_VK_SUCCESS) {
        layout_staging(sh, sl);
        r = stage(ctx, info, sh, &tables, sl, u);
    }
    if (have_tables)
        btf_interp_tables_free(&tables);
    if (r == BTF_VK_SUCCESS)
        r = write_descriptors(ctx, sh, m);
    if (r != BTF_VK_SUCCESS) {
        upload_release(ctx, u);
        memset(u, 0, sizeof *u);
        material_free(ctx, m);
        return r;
    }
    *out = m;
    return BTF_VK_SUCCESS;
}

static void report_created(btf_vk_context *ctx, const shape *sh, const btf_vk_material *m,
                           const char *how) {
    char packed[96] = "";
    if (sh->compressed)
        snprintf(packed, sizeof packed, ", compressed: %d entries, %d index map(s) of %d bits",
                 sh->codebook_size, sh->maps, (int)sh->index_bytes * 8);
    btf_vk__message(ctx, BTF_VK_SEVERITY_INFO,
                    "material %dx%d, %d views x %d lights, %d lobes, remap degree %d, %s%s: "
                    "%llu device bytes in %u block(s)%s",
                    m->width, m->height, sh->layers, sh->n_lights, sh->lobes, sh->degree,
                    btf_vk_param_format_name(sh->format), packed,
                    (unsigned long long)m->device_bytes, m->block_count, how);
}

btf_vk_result btf_vk_material_create(btf_vk_context *ctx, const btf_vk_material_info *info,
                                     btf_vk_material **out) {
    if (!out)
        return BTF_VK_ERROR_INVALID_ARGUMENT;
    *out = NULL;
    if (!ctx || !info)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "btf_vk_material_create: no context or info");
    shape sh;
    staging_layout sl;
    upload_objects u;
    memset(&u, 0, sizeof u);
    btf_vk_material *m = NULL;
    btf_vk_result r = build_material(ctx, info, &sh, &sl, &u, &m);
    if (r != BTF_VK_SUCCESS)
        return r;
    r = submit_and_wait(ctx, &sh, &sl, m, &u);
    upload_release(ctx, &u);
    if (r != BTF_VK_SUCCESS) {
        material_free(ctx, m);
        return r;
    }
    ++ctx->live_materials;
    report_created(ctx, &sh, m, "");
    *out = m;
    return BTF_VK_SUCCESS;
}

/* A recorded upload's staging buffer, kept until the engine's submission of
 * the command buffer has completed. */
struct btf_vk_upload {
    upload_objects objects;
};

btf_vk_result btf_vk_material_record(btf_vk_context *ctx, const btf_vk_material_info *info,
                                     const btf_vk_upload_info *upload, btf_vk_material **out,
                                     btf_vk_upload **out_upload) {
    if (out)
        *out = NULL;
    if (out_upload)
        *out_upload = NULL;
    if (!ctx)
        return BTF_VK_ERROR_INVALID_ARGUMENT;
    if (!info || !upload || !out || !out_upload)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "btf_vk_material_record: info, upload info and both outputs are "
                            "required");
    if (upload->command_buffer == VK_NULL_HANDLE)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "btf_vk_material_record: upload info has no command_buffer");
    btf_vk_upload *up = btf_vk__calloc(ctx, 1, sizeof *up);
    if (!up)
        return btf_vk__fail(ctx, BTF_VK_ERROR_OUT_OF_HOST_MEMORY, "btf_vk_material_record");
    shape sh;
    staging_layout sl;
    btf_vk_material *m = NULL;
    btf_vk_result r = build_material(ctx, info, &sh, &sl, &up->objects, &m);
    if (r != BTF_VK_SUCCESS) {
        btf_vk__free(ctx, up);
        return r;
    }
    /* Nothing can fail from here: the command buffer receives the copies and
     * barriers only once everything they refer to exists. */
    record_upload(ctx, upload->command_buffer, &sh, &sl, up->objects.staging, m);
    ++ctx->live_materials;
    ++ctx->live_uploads;
    char how[96];
    snprintf(how, sizeof how, "; recorded, %llu staging bytes until btf_vk_upload_release",
             (unsigned long long)up->objects.staging_bytes);
    report_created(ctx, &sh, m, how);
    *out = m;
    *out_upload = up;
    return BTF_VK_SUCCESS;
}

VkDeviceSize btf_vk_upload_staging_bytes(const btf_vk_upload *upload) {
    return upload ? upload->objects.staging_bytes : 0;
}

void btf_vk_upload_release(btf_vk_context *ctx, btf_vk_upload *upload) {
    if (!ctx || !upload)
        return;
    upload_release(ctx, &upload->objects);
    btf_vk__free(ctx, upload);
    if (ctx->live_uploads > 0)
        --ctx->live_uploads;
}

void btf_vk_material_destroy(btf_vk_context *ctx, btf_vk_material *material) {
    if (!ctx || !material)
        return;
    material_free(ctx, material);
    if (ctx->live_materials > 0)
        --ctx->live_materials;
}

VkDeviceSize btf_vk_material_device_bytes(const btf_vk_material *material) {
    return material ? material->device_bytes : 0;
}

btf_vk_result btf_vk_material_query_device_bytes(btf_vk_context *ctx,
                                                 const btf_vk_material_info *info,
                                                 VkDeviceSize *out_bytes) {
    if (!out_bytes)
        return BTF_VK_ERROR_INVALID_ARGUMENT;
    *out_bytes = 0;
    if (!ctx || !info)
        return BTF_VK_ERROR_INVALID_ARGUMENT;
    shape sh;
    btf_vk_result r = validate(ctx, info, &sh);
    if (r != BTF_VK_SUCCESS)
        return r;
    btf_vk_material *m = material_alloc(ctx, &sh);
    if (!m)
        return btf_vk__fail(ctx, BTF_VK_ERROR_OUT_OF_HOST_MEMORY,
                            "btf_vk_material_query_device_bytes");
    placement pl;
    btf_interp_tables tables;
    memset(&tables, 0, sizeof tables);
    r = build_tables(ctx, info->material, sh.table_size, &tables);
    if (r == BTF_VK_SUCCESS) {
        set_walk_bytes(&sh, &tables);
        btf_interp_tables_free(&tables);
        r = create_resources(ctx, &sh, m);
    }
    if (r == BTF_VK_SUCCESS)
        r = plan_memory(ctx, &sh, m, &pl);
    if (r == BTF_VK_SUCCESS) {
        for (uint32_t b = 0; b < m->block_count; b++)
            *out_bytes += m->blocks[b].size;
    }
    m->block_count = 0; /* planned only: nothing was allocated */
    material_free(ctx, m);
    return r;
}

/* Direction of a point of the parabolic plane (the inverse of (x, y) / (1 + z)). */
static void disc_direction(double px, double py, double out[3]) {
    double r2 = px * px + py * py;
    out[0] = 2.0 * px / (1.0 + r2);
    out[1] = 2.0 * py / (1.0 + r2);
    out[2] = (1.0 - r2) / (1.0 + r2);
}

static double angle_between(const double a[3], const double b[3]) {
    double d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    d = d > 1.0 ? 1.0 : (d < -1.0 ? -1.0 : d);
    return acos(d);
}

btf_vk_result btf_vk_views_for_cone(btf_vk_context *ctx, const btf_material *material,
                                    const float axis[3], float half_angle_deg, int table_size,
                                    int *out_views, int *out_count) {
    if (!ctx)
        return BTF_VK_ERROR_INVALID_ARGUMENT;
    if (out_count)
        *out_count = 0;
    if (!material || !material->view_dirs || material->n_views < 1 || !axis || !out_views ||
        !out_count || !isfinite(half_angle_deg) || half_angle_deg < 0.0f)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "btf_vk_views_for_cone: material, axis, a non-negative angle and "
                            "outputs are required");
    double a[3] = {axis[0], axis[1], axis[2]};
    double len = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    if (!isfinite(len) || !(len > 0.0))
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "btf_vk_views_for_cone: axis is zero or not finite");
    for (int k = 0; k < 3; k++)
        a[k] /= len;
    int n = table_size ? table_size : BTF_INTERP_DEFAULT_TABLE;
    if (n < 2 || n > BTF_INTERP_MAX_TABLE)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "btf_vk_views_for_cone: table_size %d out of 2..%d", n,
                            BTF_INTERP_MAX_TABLE);
    btf_interp_tables tables;
    memset(&tables, 0, sizeof tables);
    btf_vk_result r = build_tables(ctx, material, n, &tables);
    if (r != BTF_VK_SUCCESS)
        return r;
    unsigned char *used = btf_vk__calloc(ctx, (size_t)material->n_views, 1);
    if (!used) {
        btf_interp_tables_free(&tables);
        return btf_vk__fail(ctx, BTF_VK_ERROR_OUT_OF_HOST_MEMORY, "btf_vk_views_for_cone");
    }
    double limit = (double)half_angle_deg * 3.14159265358979 / 180.0;
    double h = 1.0 / n;
    for (int j = 0; j < n; j++) {
        for (int i = 0; i < n; i++) {
            double cx = -1.0 + (2.0 * i + 1.0) / n, cy = -1.0 + (2.0 * j + 1.0) / n;
            double c[3], q[3];
            disc_direction(cx, cy, c);
            /* Angular radius of the texel around its centre: corners and edge
             * midpoints, with a margin for the curvature between them. */
            double radius = 0.0;
            for (int k = 0; k < 8; k++) {
                static const int dx[8] = {-1, 1, -1, 1, 0, 0, -1, 1};
                static const int dy[8] = {-1, -1, 1, 1, -1, 1, 0, 0};
                disc_direction(cx + dx[k] * h, cy + dy[k] * h, q);
                double t = angle_between(c, q);
                radius = t > radius ? t : radius;
            }
            if (angle_between(c, a) - 1.25 * radius > limit)
                continue;
            size_t e = ((size_t)j * (size_t)n + (size_t)i) * 4;
            for (int k = 0; k < 3; k++) {
                if (tables.view.weight[e + (size_t)k] > 0.0f &&
                    tables.view.index[e + (size_t)k] < material->n_views)
                    used[tables.view.index[e + (size_t)k]] = 1;
            }
        }
    }
    int count = 0;
    for (int v = 0; v < material->n_views; v++) {
        if (used[v])
            out_views[count++] = v;
    }
    *out_count = count;
    btf_vk__free(ctx, used);
    btf_interp_tables_free(&tables);
    return BTF_VK_SUCCESS;
}
