/* btfkit: how a material sits on the GPU, shared by libbtf_vk (lib/src) and
 * the shaders (shaders/btf_interface.glsl, shaders/btf_eval.glsl), which both
 * include this file. An engine that builds its own pipelines from the
 * installed SPIR-V (share/btfkit/shaders) binds its resources by these
 * numbers; docs/integration.md describes the buffers they index.
 *
 * #defines and comments, valid C and valid GLSL (glslang's
 * GL_GOOGLE_include_directive), then for C only (GLSL stops before it) the
 * inline byte formulas at the end. Offsets are counted in the buffer's own
 * element (uints for the walk, floats or vec4s for the remap). */
#ifndef BTF_GPU_LAYOUT_H
#define BTF_GPU_LAYOUT_H

#include "btf_limits.h"

/* ---- descriptor sets and bindings ---- */

#define BTF_GPU_SET_MATERIAL 0 /* one per material (btf_vk_material) */
#define BTF_GPU_SET_DRAW     1 /* one dynamic uniform buffer offset per draw */

/* Set BTF_GPU_SET_MATERIAL. */
#define BTF_GPU_BINDING_PARAMS       0 /* sampler2DArray[BTF_GPU_MAX_GROUPS] */
#define BTF_GPU_BINDING_VIEW_INDEX   1 /* usampler2D, N x N */
#define BTF_GPU_BINDING_VIEW_WEIGHT  2 /* sampler2D, N x N */
#define BTF_GPU_BINDING_LIGHT_INDEX  3 /* usampler2D, N x N */
#define BTF_GPU_BINDING_LIGHT_WEIGHT 4 /* sampler2D, N x N */
#define BTF_GPU_BINDING_REMAP        5 /* storage buffer, the remap block below */
#define BTF_GPU_BINDING_WALK         6 /* storage buffer, the walk block below */
#define BTF_GPU_BINDING_INDEX_MAPS   7 /* usampler2DArray, compressed materials only */
#define BTF_GPU_MATERIAL_BINDINGS    8

/* Set BTF_GPU_SET_DRAW. */
#define BTF_GPU_BINDING_DRAW 0 /* std140 btf_draw_block (btf_interface.glsl) */

/* Vertex attributes (btf_vk_vertex), all from vertex buffer binding 0. */
#define BTF_GPU_LOCATION_POSITION 0 /* vec3 */
#define BTF_GPU_LOCATION_NORMAL   1 /* vec3 */
#define BTF_GPU_LOCATION_TANGENT  2 /* vec4, w = handedness */
#define BTF_GPU_LOCATION_UV       3 /* vec2 */

/* Specialisation constants of the fragment stage. */
#define BTF_GPU_SPEC_LOBES        0 /* int, 1..BTF_MAX_LOBES */
#define BTF_GPU_SPEC_POLY_DEGREE  1 /* int, 0 (no remap)..BTF_REMAP_MAX_DEGREE */
#define BTF_GPU_SPEC_LIGHT_INTERP 2 /* bool, false: nearest light image only */
#define BTF_GPU_SPEC_VIEW_INTERP  3 /* bool, false: nearest view only */
#define BTF_GPU_SPEC_EXACT        4 /* bool, true: triangle walk, not the table */
#define BTF_GPU_SPEC_PARAM_CODED  5 /* bool, true: 8-bit maps decoded with scale/offset */
#define BTF_GPU_SPEC_SHARED       6 /* bool, true: the shared lobe shape's compact groups */
#define BTF_GPU_SPEC_NEAREST      7 /* bool, true: nearest texel; false: lobes per texel, blended */
#define BTF_GPU_SPEC_HALF         8 /* bool, compressed module: float16 codebook words */
#define BTF_GPU_SPEC_COUNT        9

/* ---- limits of a draw and of a material ---- */

/* Lights of one draw. */
#define BTF_GPU_MAX_LIGHTS 8

/* Parameter groups: the 3 x BTF_LAFORTUNE_PARAMS x lobes floats of a texel
 * in whole RGBA texels, one 2D array image per group (4 lobes: 60 floats,
 * 15 groups). */
#define BTF_GPU_GROUPS(lobes) ((3 * BTF_LAFORTUNE_PARAMS * (lobes) + 3) / 4)
#define BTF_GPU_MAX_GROUPS    BTF_GPU_GROUPS(BTF_MAX_LOBES)
/* A material of the shared lobe shape (btf_material.lobe_shape) goes up with
 * BTF_GPU_SHARED_PARAMS floats per lobe, f = 7 j + q: q = 0..2 rho of R, G,
 * B, q = 3..5 the direction, q = 6 the exponent (1 lobe: 2 groups, not 4). */
#define BTF_GPU_SHARED_PARAMS        7
#define BTF_GPU_GROUPS_SHARED(lobes) ((BTF_GPU_SHARED_PARAMS * (lobes) + 3) / 4)

/* ---- the remap buffer (binding BTF_GPU_BINDING_REMAP) ----
 * Header: BTF_GPU_REMAP_HEADER_UINTS uints (n_views, n_lights, stride in
 * vec4s, table_size), then vec4 scale[BTF_GPU_MAX_GROUPS] and vec4
 * offset[BTF_GPU_MAX_GROUPS] (8-bit maps: decoded = stored * scale +
 * offset), then the records. The record of image (view layer L, light l) is
 * BTF_GPU_REMAP_VEC4S(D) vec4s at vec4 (l * n_views + L) * stride of the
 * records, its floats packed without padding: lo[3], inv[3], a_j[3] for
 * j = 0..D (the 3 channels side by side). */
#define BTF_GPU_REMAP_HEADER_UINTS   4
#define BTF_GPU_REMAP_HEADER_FLOATS  (BTF_GPU_REMAP_HEADER_UINTS + 2 * 4 * BTF_GPU_MAX_GROUPS)
#define BTF_GPU_REMAP_LO             0 /* lo[3] */
#define BTF_GPU_REMAP_INV            3 /* inv[3] = 1 / (hi - lo), 0 where hi <= lo */
#define BTF_GPU_REMAP_COEFFS         6 /* a_j[3] at BTF_GPU_REMAP_COEFFS + 3 j */
#define BTF_GPU_REMAP_FLOATS(degree) (3 * ((degree) + 3)) /* lo, inv, D + 1 coefficients */
#define BTF_GPU_REMAP_VEC4S(degree)  ((BTF_GPU_REMAP_FLOATS(degree) + 3) / 4)
#define BTF_GPU_REMAP_MAX_VEC4S      BTF_GPU_REMAP_VEC4S(BTF_REMAP_MAX_DEGREE)

/* ---- the walk buffer (binding BTF_GPU_BINDING_WALK) ----
 * The two triangle walks of btf_interp.h (btf_interp_walk), views then
 * lights. Header of BTF_GPU_WALK_HEADER uints: at BTF_GPU_WALK_VIEW and at
 * BTF_GPU_WALK_LIGHT the walk's [N, start, triangles] (N of its start grid,
 * then the uint offsets of its start grid and of its first triangle), then
 * the uints of the two walks after the header, then (compressed materials,
 * below) the offset of the index-map table that follows the walks, 0
 * otherwise. A start grid is N*N triangle
 * ids (entry j*N + i); a triangle is BTF_GPU_WALK_TRI uints: the affine
 * rows (a_k, b_k, c_k, 0) k = 0..2 as float bits, lambda_k = a_k p.x + b_k
 * p.y + c_k, then btf_interp_walk's 8 links: the 3 corners (the index of a
 * measured direction, -1 for a horizon vertex), 0, the neighbour across the
 * edge opposite each corner (-1: outside the hull), 0. */
#define BTF_GPU_WALK_HEADER    8
#define BTF_GPU_WALK_VIEW      0 /* header offset of the view walk's entries */
#define BTF_GPU_WALK_LIGHT     3 /* header offset of the light walk's entries */
#define BTF_GPU_WALK_N         0 /* entry: N of the start grid */
#define BTF_GPU_WALK_START     1 /* entry: offset of the start grid */
#define BTF_GPU_WALK_TRIANGLES 2 /* entry: offset of triangle 0 */
#define BTF_GPU_WALK_TOTAL     6 /* header: uints of the two walks after the header */
#define BTF_GPU_WALK_MAPS      7 /* header: offset of the index-map table (compressed), else 0 */

#define BTF_GPU_WALK_TRI            20 /* uints per triangle */
#define BTF_GPU_WALK_TRI_AFFINE     0  /* row k at BTF_GPU_WALK_TRI_AFFINE + 4 k */
#define BTF_GPU_WALK_AFFINE_FLOATS  12
#define BTF_GPU_WALK_TRI_LINKS      12 /* btf_interp_walk.links, 8 uints */
#define BTF_GPU_WALK_LINKS          8
#define BTF_GPU_WALK_TRI_CORNERS    12 /* corner k at BTF_GPU_WALK_TRI_CORNERS + k */
#define BTF_GPU_WALK_TRI_NEIGHBOURS 16 /* neighbour across the edge opposite corner k */

/* ---- compressed materials (btf_material.codebook_size K > 0) ----
 * The parameters of a compressed material go up as per-view codebooks and
 * index maps (btf_material.h, "compressed materials"); lookup tables, the
 * walk and the remap buffer are as above.
 *
 * Codebooks: the images of binding BTF_GPU_BINDING_PARAMS, coded as the
 * uncompressed parameter maps (the same groups, the same flattened floats
 * f = 4g..4g+3 or the shared shape's 7 j + q, float32, float16 or unorm8
 * with, for 8-bit, the remap header's scale and offset per float), but as
 * 32-bit words: an entry's groups, each as the bytes of one texel of its
 * format (16, 8 or 4), one after the other in W = groups x bytes / 4 words,
 * 4 words a texel of image i (words 4i..4i+3) in R32G32B32A32_UINT images,
 * the last image R32_UINT or R32G32_UINT where 1 or 2 words are left (3: a
 * zero word pads it). One fetch reads 1 group of float32, 2 of float16
 * (BTF_GPU_SPEC_HALF) or 4 of unorm8 (BTF_GPU_SPEC_PARAM_CODED): fewer
 * fetches than a texel a group, the same bytes. One layer per uploaded view,
 * with codebook entry e of that view in place of a texel: at texel
 * (e % cw, e / cw) of an image cw x ceil(E / cw), one mip level, read with
 * texelFetch. The E entries are the K base entries (0 .. K - 1), then, where
 * the index maps have a mip chain of L levels, each level l >= 1's own
 * entries from entry btf_gpu_mip_base(K, width, height, l) = K + K_1 + ...
 * + K_(l-1), K_l = btf_gpu_mip_entries (min(level texels, K / 4^l), at
 * least 1): E = btf_gpu_mip_base(K, width, height, L) <= 4K / 3 + L.
 * cw = btf_gpu_codebook_width(K), the smallest power of two >= sqrt(K):
 * a near-square image for the base entries (drivers pad thin images:
 * lavapipe rounds heights up to 4 rows), at most 256 x 342 for K = 65536
 * and 16384 x 16384 index maps, within the 4096 every device allows as
 * maxImageDimension2D. The shader reads cw as the image's width
 * (textureSize).
 *
 * Index maps: one 2D array image at BTF_GPU_BINDING_INDEX_MAPS, format
 * R8_UINT (index_bits 8) or R16_UINT (16), width x height with the full mip
 * chain (btf_vk_material_info.mip_levels as for parameter maps), one layer
 * per index map of the material that an uploaded view uses, in the order of
 * the first view layer that uses it (so one map per view makes map = layer).
 * Level 0 is btf_material.indices[map]; level l >= 1 holds, per texel,
 * an entry of that level, 0 .. K_l - 1 (relative to its base, so 8-bit maps
 * hold them), from btf_material_mip_entries(material, {map, l, K_l}), whose
 * entries (per view of the map) are that view's codebook entries from
 * btf_gpu_mip_base(l): clusters of the level's averaged decoded
 * parameters, never averaged indices. Read with texelFetch (unfiltered): the
 * shader decodes the 2 x 2 texels around the sample point (entry base(l) +
 * index), blends their parameters bilinearly and, between the two nearest
 * levels, linearly (docs/rendering.md).
 *
 * The index map of view layer L is layer L where there are as many maps as
 * view layers, layer 0 where there is one, and otherwise layer maps[L], with
 * maps = the walk buffer at uint offset walk.header[BTF_GPU_WALK_MAPS] (one
 * uint per uploaded view layer, after the two walks; written for every
 * compressed material). After it, BTF_GPU_MIP_LEVELS uints: the level
 * table, btf_gpu_mip_base(K, width, height, l) for the levels l of the
 * index maps' chain (0 for level 0), 0 beyond. */
#define BTF_GPU_MAX_CODEBOOK 65536 /* K of 16-bit indices */
/* The most entries of mip level l >= 1 (btf_gpu_mip_entries): K / 4^l (at
 * least 1), the codebook's own mip chain: every level has as many texels per
 * entry as level 0, and all levels together at most K / 3 entries. */
#define BTF_GPU_MIP_ENTRIES(k, l) ((k) >> (2 * (l)) > 0 ? (k) >> (2 * (l)) : 1)
/* The level table (walk buffer, above): one uint per level of the chain. */
#define BTF_GPU_MIP_LEVELS         16
#define BTF_GPU_MAX_CODEBOOK_WIDTH 256 /* btf_gpu_codebook_width(BTF_GPU_MAX_CODEBOOK) */

/* Bytes of one RGBA texel of the parameter (or codebook) formats:
 * R32G32B32A32_SFLOAT, R16G16B16A16_SFLOAT, R8G8B8A8_UNORM. */
#define BTF_GPU_TEXEL_BYTES_FLOAT32 16
#define BTF_GPU_TEXEL_BYTES_FLOAT16 8
#define BTF_GPU_TEXEL_BYTES_UNORM8  4

/* ---- bytes on the device (C only: GLSL stops here) ----
 * The images and buffers a material takes when all its views are uploaded,
 * from the layout above: what btf_vk_material_device_bytes reports less the
 * walk buffer (a few KiB: the sampling's triangulations) and the device's
 * alignment padding (tests/test_vk_compressed.c holds the two together).
 * texel_bytes is BTF_GPU_TEXEL_BYTES_* of the format, mip_levels as
 * btf_vk_material_info.mip_levels (0: the full chain), table_size as its
 * table_size (0: BTF_INTERP_DEFAULT_TABLE). */
#if !defined(VULKAN) && !defined(GL_SPIRV) && !defined(GL_core_profile) && !defined(GL_ES)
#include "btf_interp.h"
#include "btf_material.h"

#include <stddef.h>

/* Levels of the chain a width x height image gets for mip_levels (0: full). */
static inline int btf_gpu_mip_levels(int width, int height, int mip_levels) {
    int full = 1;
    while ((width >> full) > 0 || (height >> full) > 0)
        ++full;
    if (full > 16)
        full = 16;
    return mip_levels <= 0 || mip_levels > full ? full : mip_levels;
}

/* Texels of a width x height image's first `levels` levels. */
static inline size_t btf_gpu_chain_texels(int width, int height, int levels) {
    size_t n = 0;
    for (int l = 0; l < levels; l++) {
        size_t w = (size_t)(width >> l > 0 ? width >> l : 1);
        size_t h = (size_t)(height >> l > 0 ? height >> l : 1);
        n += w * h;
    }
    return n;
}

/* Width of a K-entry codebook image: the smallest power of two >= sqrt(K);
 * its height is ceil(K / width). */
static inline int btf_gpu_codebook_width(int k) {
    int w = 1;
    while (w < BTF_GPU_MAX_CODEBOOK_WIDTH && w * w < k)
        w *= 2;
    return w;
}

static inline int btf_gpu_codebook_height(int k) {
    int w = btf_gpu_codebook_width(k);
    return (k + w - 1) / w;
}

/* Entries K_l of mip level l >= 1 of a K-entry material whose index maps are
 * width x height (the levels' entries follow the K base entries): the
 * level's texels, at most BTF_GPU_MIP_ENTRIES(K, l). */
static inline int btf_gpu_mip_entries(int k, int width, int height, int level) {
    size_t w = (size_t)(width >> level > 0 ? width >> level : 1);
    size_t h = (size_t)(height >> level > 0 ? height >> level : 1);
    int cap = BTF_GPU_MIP_ENTRIES(k, level);
    return w * h < (size_t)cap ? (int)(w * h) : cap;
}

/* Entry of level 0 .. levels - 1 that level l's entry 0 is (0 for level 0):
 * what the walk buffer's level table holds. */
static inline int btf_gpu_mip_base(int k, int width, int height, int level) {
    int base = level > 0 ? k : 0;
    for (int l = 1; l < level; l++)
        base += btf_gpu_mip_entries(k, width, height, l);
    return base;
}

/* Parameter groups (RGBA layers per view) of a material. */
static inline int btf_gpu_material_groups(const btf_material *m) {
    return m->lobe_shape == BTF_LOBE_SHAPE_SHARED ? BTF_GPU_GROUPS_SHARED(m->lobes)
                                                  : (3 * m->n_params + 3) / 4;
}

/* The uncompressed parameter maps: groups x views layers, full chain. */
static inline size_t btf_gpu_param_bytes(const btf_material *m, int texel_bytes, int mip_levels) {
    int levels = btf_gpu_mip_levels(m->width, m->height, mip_levels);
    return (size_t)btf_gpu_material_groups(m) * (size_t)m->n_views * (size_t)texel_bytes *
           btf_gpu_chain_texels(m->width, m->height, levels);
}

/* A compressed material's codebooks (views layers of one level, an entry's
 * groups packed into words, the base entries then the mip levels' own) and
 * index maps (one layer per index map, full chain, 1 or 2 bytes). */
static inline size_t btf_gpu_compressed_bytes(const btf_material *m, int texel_bytes,
                                              int mip_levels) {
    int k = m->codebook_size;
    int levels = btf_gpu_mip_levels(m->width, m->height, mip_levels);
    size_t words = (size_t)btf_gpu_material_groups(m) * (size_t)texel_bytes / 4;
    size_t entry = 16 * (words / 4) + (words % 4 == 3 ? 16 : 4 * (words % 4));
    int cw = btf_gpu_codebook_width(k);
    int entries = levels > 1 ? btf_gpu_mip_base(k, m->width, m->height, levels) : k;
    size_t codebook = (size_t)m->n_views * entry * (size_t)cw * (size_t)((entries + cw - 1) / cw);
    size_t maps = (size_t)btf_material_index_map_count(m) * (size_t)(m->index_bits > 8 ? 2 : 1) *
                  btf_gpu_chain_texels(m->width, m->height, levels);
    return codebook + maps;
}

/* The four lookup tables (view index, view weight, light index, light
 * weight): N x N texels of 8, 16, 8 and 16 bytes. */
static inline size_t btf_gpu_table_bytes(int table_size) {
    size_t n = (size_t)(table_size > 0 ? table_size : BTF_INTERP_DEFAULT_TABLE);
    return 48 * n * n;
}

/* The remap buffer: header, then one record per (view, light) image. */
static inline size_t btf_gpu_remap_bytes(const btf_material *m) {
    int degree = m->model == BTF_MODEL_LAFORTUNE_POLY ? m->poly_degree : 0;
    size_t floats = degree > 0 ? (size_t)m->n_views * (size_t)m->n_lights * 4 *
                                     (size_t)BTF_GPU_REMAP_VEC4S(degree)
                               : 4;
    return 4 * ((size_t)BTF_GPU_REMAP_HEADER_FLOATS + floats);
}

/* All of the above for a material, compressed or not (less walk and padding). */
static inline size_t btf_gpu_material_bytes(const btf_material *m, int texel_bytes, int mip_levels,
                                            int table_size) {
    size_t maps = m->codebook_size > 0 ? btf_gpu_compressed_bytes(m, texel_bytes, mip_levels)
                                       : btf_gpu_param_bytes(m, texel_bytes, mip_levels);
    return maps + btf_gpu_table_bytes(table_size) + btf_gpu_remap_bytes(m);
}

/* The raw BTF the material models, as an RGBA8 texture array of
 * n_views x n_lights layers with the full mip chain: what the ratios
 * "against the raw RGBA8 texture array" divide. */
static inline size_t btf_gpu_raw_rgba8_bytes(const btf_material *m) {
    int levels = btf_gpu_mip_levels(m->width, m->height, 0);
    return 4 * (size_t)m->n_views * (size_t)m->n_lights *
           btf_gpu_chain_texels(m->width, m->height, levels);
}
#endif

#endif /* BTF_GPU_LAYOUT_H */
