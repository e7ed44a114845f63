/* btfkit: how a material sits on the GPU, shared by libbtf_vk (lib/src) and
 * the shaders (shaders/btf_interface.glsl, shaders/btf_eval.glsl), which both
 * include this file. An engine that builds its own pipelines from the
 * installed SPIR-V (share/btfkit/shaders) binds its resources by these
 * numbers; docs/integration.md describes the buffers they index.
 *
 * Only #defines and comments: valid C and valid GLSL (glslang's
 * GL_GOOGLE_include_directive). Offsets are counted in the buffer's own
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
#define BTF_GPU_MATERIAL_BINDINGS    7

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
#define BTF_GPU_SPEC_COUNT        7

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
 * the total uints after the header and one 0. A start grid is N*N triangle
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
#define BTF_GPU_WALK_TOTAL     6 /* header: uints after the header */

#define BTF_GPU_WALK_TRI            20 /* uints per triangle */
#define BTF_GPU_WALK_TRI_AFFINE     0  /* row k at BTF_GPU_WALK_TRI_AFFINE + 4 k */
#define BTF_GPU_WALK_AFFINE_FLOATS  12
#define BTF_GPU_WALK_TRI_LINKS      12 /* btf_interp_walk.links, 8 uints */
#define BTF_GPU_WALK_LINKS          8
#define BTF_GPU_WALK_TRI_CORNERS    12 /* corner k at BTF_GPU_WALK_TRI_CORNERS + k */
#define BTF_GPU_WALK_TRI_NEIGHBOURS 16 /* neighbour across the edge opposite corner k */

#endif /* BTF_GPU_LAYOUT_H */
