/* Internal to libbtf_vk's material upload (material.c, material_compressed.c):
 * what the GPU side of a material looks like before anything is created. */
#ifndef BTF_VK_MATERIAL_SHAPE_H
#define BTF_VK_MATERIAL_SHAPE_H

#include "vk_internal.h"

typedef struct btf_vk__shape {
    int lobes, degree, n_params, groups;
    int shared; /* the shared lobe shape: the compact GPU layout */
    /* The parameter group images: the material's maps, or for a compressed
     * material its codebooks (btf_gpu_codebook_width x height, one level). */
    int width, height, mips, layers;
    int n_lights, table_size;
    btf_vk_param_format format;
    btf_vk_filter filter;
    VkFormat vk_format;
    VkDeviceSize texel_bytes;
    VkDeviceSize remap_bytes;
    VkDeviceSize walk_bytes; /* set once the tables exist (set_walk_bytes) */

    /* Compressed materials (btf_gpu_layout.h); 0 otherwise. The codebook
     * images are words (R32/R32G32/R32G32B32A32_UINT): `groups` above counts
     * the images, entry_groups the parameter groups an entry packs, each in
     * group_bytes (the format's RGBA texel: 16, 8 or 4 bytes); all images but
     * the last are vk_format, the last last_format of last_bytes a texel. */
    int compressed;
    int codebook_size;
    int entry_groups;
    VkDeviceSize group_bytes;
    VkFormat last_format;
    VkDeviceSize last_bytes;
    int map_width, map_height, map_mips; /* the index maps' image */
    int maps;                            /* its layers: index maps the uploaded views use */
    VkFormat index_format;               /* R8_UINT or R16_UINT */
    VkDeviceSize index_bytes;            /* 1 or 2 */
    /* Entries of each codebook image: the K base entries, then each mip
     * level's own (level l >= 1 from entry mip_base[l], mip_base[0] = 0). */
    int entries;
    uint32_t mip_base[BTF_GPU_MIP_LEVELS];
} btf_vk__shape;

/* Format and texel bytes of parameter-group (or codebook) image g. */
static inline VkFormat btf_vk__group_format(const btf_vk__shape *sh, int g) {
    return sh->compressed && g == sh->groups - 1 ? sh->last_format : sh->vk_format;
}

static inline VkDeviceSize btf_vk__group_texel_bytes(const btf_vk__shape *sh, int g) {
    return sh->compressed && g == sh->groups - 1 ? sh->last_bytes : sh->texel_bytes;
}

/* Level m of a dimension d: max(d >> m, 1). */
static inline int btf_vk__level_dim(int d, int m) {
    int v = d >> m;
    return v > 0 ? v : 1;
}

/* Every requested view of a compressed material: codebook and index map
 * loaded, entries finite (and equal across the channels of a shared lobe
 * shape), indices below K; K, index_bits and index_views in range. */
btf_vk_result btf_vk__compressed_validate(btf_vk_context *ctx, const btf_vk_material_info *info,
                                          int layers);
/* Turns the shape of a validated compressed material (filled as for an
 * uncompressed one) into its codebook and index-map shape. */
void btf_vk__compressed_shape(const btf_vk_material_info *info, btf_vk__shape *sh);
/* The material's view of uploaded layer `layer`. */
int btf_vk__view_of_layer(const btf_vk_material_info *info, int layer);
/* The index-map layer of view layer `layer` (first-use order), and in *map
 * the material's index map it holds. */
int btf_vk__compressed_map_layer(const btf_vk_material_info *info, int layer, int *map);
/* The index maps into the staging buffer: level l of every map layer at
 * level_offset[l], layers consecutive, 1 or 2 bytes per texel; levels >= 1
 * from btf_material_mip_entries, whose entries go to mip (per view layer,
 * entries - K entries of 3 n_params floats: the codebook rows after K). */
btf_vk_result btf_vk__compressed_fill_maps(btf_vk_context *ctx, const btf_vk_material_info *info,
                                           const btf_vk__shape *sh,
                                           const VkDeviceSize level_offset[16], unsigned char *map,
                                           float *mip);
/* The view layer -> index-map layer table after the walks, then the
 * BTF_GPU_MIP_LEVELS level bases. */
void btf_vk__compressed_map_table(const btf_vk_material_info *info, const btf_vk__shape *sh,
                                  uint32_t *out);

#endif /* BTF_VK_MATERIAL_SHAPE_H */
