/* libbtf_vk: the parts of a material upload proper to compressed materials
 * (btf_material.h "compressed materials", btf_gpu_layout.h): validation,
 * the codebook and index-map shape, the index maps and their mip chain in
 * the staging buffer, the view layer -> index map table. material.c does the
 * rest as for any material: the codebooks go up through its parameter-group
 * path, entries in place of texels. */
#include "material_shape.h"

#include <math.h>
#include <string.h>

int btf_vk__view_of_layer(const btf_vk_material_info *info, int layer) {
    return info->views ? info->views[layer] : layer;
}

static int map_of_layer(const btf_vk_material_info *info, int layer) {
    return btf_vk__view_of_layer(info, layer) / info->material->index_views;
}

/* Whether an earlier layer uses the same index map as `layer`. */
static bool map_seen_before(const btf_vk_material_info *info, int layer) {
    int map = map_of_layer(info, layer);
    for (int i = 0; i < layer; i++)
        if (map_of_layer(info, i) == map)
            return true;
    return false;
}

int btf_vk__compressed_map_layer(const btf_vk_material_info *info, int layer, int *map) {
    int want = map_of_layer(info, layer), count = 0;
    for (int i = 0; i < layer; i++) {
        if (map_seen_before(info, i))
            continue;
        if (map_of_layer(info, i) == want)
            break;
        ++count;
    }
    if (map)
        *map = want;
    return count;
}

static btf_vk_result check_entries(btf_vk_context *ctx, const btf_material *m, int v) {
    const size_t np = (size_t)m->n_params, per = 3 * np, k = (size_t)m->codebook_size;
    const float *cb = m->codebook[v];
    for (size_t i = 0; i < k * per; i++) {
        if (!isfinite(cb[i]))
            return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                                "material: view %d codebook entry %zu channel %zu parameter %zu "
                                "is not finite",
                                v, i / per, i % per / np, i % np);
    }
    if (m->lobe_shape != BTF_LOBE_SHAPE_SHARED)
        return BTF_VK_SUCCESS;
    for (size_t e = 0; e < k; e++)
        for (size_t p = 0; p < np; p++)
            if (p % BTF_LAFORTUNE_PARAMS != 0 && (cb[e * per + np + p] != cb[e * per + p] ||
                                                  cb[e * per + 2 * np + p] != cb[e * per + p]))
                return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                                    "material: view %d codebook entry %zu parameter %zu differs "
                                    "between the colour channels of a shared lobe shape",
                                    v, e, p);
    return BTF_VK_SUCCESS;
}

static btf_vk_result check_indices(btf_vk_context *ctx, const btf_material *m, int map) {
    const uint16_t *idx = m->indices[map];
    size_t texels = (size_t)m->width * (size_t)m->height;
    for (size_t t = 0; t < texels; t++)
        if (idx[t] >= (unsigned)m->codebook_size)
            return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                                "material: index map %d texel %zu holds entry %u of a %d-entry "
                                "codebook",
                                map, t, (unsigned)idx[t], m->codebook_size);
    return BTF_VK_SUCCESS;
}

btf_vk_result btf_vk__compressed_validate(btf_vk_context *ctx, const btf_vk_material_info *info,
                                          int layers) {
    const btf_material *m = info->material;
    int k = m->codebook_size;
    if (k < 1 || k > BTF_GPU_MAX_CODEBOOK)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "material: codebook of %d entries, expected 1..%d", k,
                            BTF_GPU_MAX_CODEBOOK);
    if (!(m->index_bits == 8 && k <= 256) && m->index_bits != 16)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "material: %d-bit indices for a %d-entry codebook (8 bits up to 256 "
                            "entries, else 16)",
                            m->index_bits, k);
    if (m->index_views < 1 || m->index_views > m->n_views)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "material: index_views %d out of 1..%d", m->index_views, m->n_views);
    if (!m->codebook || !m->indices)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "material: compressed, but without codebook or index map tables");
    for (int i = 0; i < layers; i++) {
        int v = btf_vk__view_of_layer(info, i);
        if (v < 0 || v >= m->n_views)
            return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                                "material info: view index %d out of 0..%d", v, m->n_views - 1);
        for (int j = 0; j < i; j++)
            if (btf_vk__view_of_layer(info, j) == v)
                return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                                    "material info: view %d requested twice", v);
        if (!btf_material_view_loaded(m, v))
            return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                                "material: codebook or index map of view %d is not loaded", v);
        btf_vk_result r = check_entries(ctx, m, v);
        if (r == BTF_VK_SUCCESS && !map_seen_before(info, i))
            r = check_indices(ctx, m, map_of_layer(info, i));
        if (r != BTF_VK_SUCCESS)
            return r;
    }
    return BTF_VK_SUCCESS;
}

void btf_vk__compressed_shape(const btf_vk_material_info *info, btf_vk__shape *sh) {
    const btf_material *m = info->material;
    sh->compressed = 1;
    sh->codebook_size = m->codebook_size;
    sh->map_width = sh->width;
    sh->map_height = sh->height;
    sh->map_mips = sh->mips;
    sh->maps = 0;
    for (int i = 0; i < sh->layers; i++)
        sh->maps += !map_seen_before(info, i);
    sh->index_format = m->index_bits == 8 ? VK_FORMAT_R8_UINT : VK_FORMAT_R16_UINT;
    sh->index_bytes = m->index_bits == 8 ? 1 : 2;
    /* The parameter groups become the codebooks: entries row by row in a
     * near-square image, one level, each entry's groups packed as they are
     * coded into 32-bit words, 4 words a texel (btf_gpu_layout.h): one fetch
     * reads 1 group of float32, 2 of float16 or 4 of unorm8. */
    sh->entry_groups = sh->groups;
    sh->group_bytes = sh->texel_bytes;
    int words = sh->groups * (int)sh->texel_bytes / 4;
    sh->groups = (words + 3) / 4;
    sh->vk_format = VK_FORMAT_R32G32B32A32_UINT;
    sh->texel_bytes = 16;
    int rest = words % 4;
    sh->last_format = rest == 1   ? VK_FORMAT_R32_UINT
                      : rest == 2 ? VK_FORMAT_R32G32_UINT
                                  : VK_FORMAT_R32G32B32A32_UINT;
    sh->last_bytes = rest == 1 ? 4 : rest == 2 ? 8 : 16;
    /* Each mip level's entries after the K base entries (rows K.. of the
     * same image, which grows in height). */
    sh->entries = sh->map_mips > 1 ? btf_gpu_mip_base(m->codebook_size, sh->map_width,
                                                      sh->map_height, sh->map_mips)
                                   : m->codebook_size;
    for (int l = 0; l < BTF_GPU_MIP_LEVELS; l++)
        sh->mip_base[l] =
            l < sh->map_mips
                ? (uint32_t)btf_gpu_mip_base(m->codebook_size, sh->map_width, sh->map_height, l)
                : 0u;
    sh->width = btf_gpu_codebook_width(m->codebook_size);
    sh->height = (sh->entries + sh->width - 1) / sh->width;
    sh->mips = 1;
}

static void put_indices(const uint16_t *src, size_t n, VkDeviceSize bytes, unsigned char *dst) {
    if (bytes == 2) {
        memcpy(dst, src, n * 2);
        return;
    }
    for (size_t t = 0; t < n; t++)
        dst[t] = (unsigned char)src[t];
}

/* Level l >= 1 of map `src` (map layer `layer`): its indices into the
 * staging buffer, its entries into mip for every view layer of the map. */
static btf_vk_result fill_level(btf_vk_context *ctx, const btf_vk_material_info *info,
                                const btf_vk__shape *sh, int src, int l, uint16_t *indices,
                                float *params, unsigned char *dst, float *mip) {
    const btf_material *m = info->material;
    size_t nf = 3 * (size_t)m->n_params;
    size_t n =
        (size_t)btf_vk__level_dim(sh->map_width, l) * (size_t)btf_vk__level_dim(sh->map_height, l);
    int kl = btf_gpu_mip_entries(m->codebook_size, sh->map_width, sh->map_height, l);
    btf_mip_entries_info mi = {
        .map = src, .level = l, .entries = kl, .allocator = &ctx->fit_allocator};
    btf_error err = {0};
    btf_result br = btf_material_mip_entries(m, &mi, indices, params, &err);
    if (br != BTF_OK)
        return btf_vk__fail(ctx,
                            br == BTF_ERROR_OUT_OF_MEMORY ? BTF_VK_ERROR_OUT_OF_HOST_MEMORY
                                                          : BTF_VK_ERROR_INVALID_ARGUMENT,
                            "index map %d level %d: %s", src, l, err.message);
    put_indices(indices, n, sh->index_bytes, dst);
    size_t row = (size_t)(sh->entries - m->codebook_size) * nf;
    size_t at = (size_t)(sh->mip_base[l] - (uint32_t)m->codebook_size) * nf;
    for (int i = 0; i < sh->layers; i++) {
        if (map_of_layer(info, i) != src)
            continue;
        int j = btf_vk__view_of_layer(info, i) - src * m->index_views;
        memcpy(mip + (size_t)i * row + at, params + (size_t)j * (size_t)kl * nf,
               (size_t)kl * nf * sizeof *mip);
    }
    return BTF_VK_SUCCESS;
}

btf_vk_result btf_vk__compressed_fill_maps(btf_vk_context *ctx, const btf_vk_material_info *info,
                                           const btf_vk__shape *sh,
                                           const VkDeviceSize level_offset[16], unsigned char *map,
                                           float *mip) {
    const btf_material *m = info->material;
    size_t l1 =
        (size_t)btf_vk__level_dim(sh->map_width, 1) * (size_t)btf_vk__level_dim(sh->map_height, 1);
    uint16_t *scratch = NULL;
    float *params = NULL;
    if (sh->map_mips > 1) {
        /* the largest level's entries for every view of a map */
        int kmax = 1;
        for (int l = 1; l < sh->map_mips; l++) {
            int kl = btf_gpu_mip_entries(m->codebook_size, sh->map_width, sh->map_height, l);
            kmax = kl > kmax ? kl : kmax;
        }
        size_t pf = (size_t)m->index_views * (size_t)kmax * 3 * (size_t)m->n_params;
        scratch = btf_vk__calloc(ctx, l1, sizeof *scratch);
        params = btf_vk__calloc(ctx, pf, sizeof *params);
        if (!scratch || !params) {
            btf_vk__free(ctx, scratch);
            btf_vk__free(ctx, params);
            return btf_vk__fail(ctx, BTF_VK_ERROR_OUT_OF_HOST_MEMORY,
                                "material upload: %zu bytes of index mip scratch", 2 * l1 + 4 * pf);
        }
    }
    btf_vk_result r = BTF_VK_SUCCESS;
    for (int i = 0; i < sh->layers && r == BTF_VK_SUCCESS; i++) {
        if (map_seen_before(info, i))
            continue;
        int src;
        int layer = btf_vk__compressed_map_layer(info, i, &src);
        for (int l = 0; l < sh->map_mips && r == BTF_VK_SUCCESS; l++) {
            size_t n = (size_t)btf_vk__level_dim(sh->map_width, l) *
                       (size_t)btf_vk__level_dim(sh->map_height, l);
            unsigned char *dst =
                map + level_offset[l] + (VkDeviceSize)layer * (VkDeviceSize)n * sh->index_bytes;
            if (l == 0)
                put_indices(m->indices[src], n, sh->index_bytes, dst);
            else
                r = fill_level(ctx, info, sh, src, l, scratch, params, dst, mip);
        }
    }
    btf_vk__free(ctx, scratch);
    btf_vk__free(ctx, params);
    return r;
}

void btf_vk__compressed_map_table(const btf_vk_material_info *info, const btf_vk__shape *sh,
                                  uint32_t *out) {
    for (int i = 0; i < sh->layers; i++)
        out[i] = (uint32_t)btf_vk__compressed_map_layer(info, i, NULL);
    memcpy(out + sh->layers, sh->mip_base, sizeof sh->mip_base);
}
