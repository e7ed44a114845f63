// The BTF evaluation shared by every btfkit shader. It mirrors the CPU
// reference evaluator (fit/include/btf/btf_reference.h, fit/src/reference.c)
// step for step, so that tests/test_vk_reference.c can hold the two together:
//   1. view and light directions in the surface frame (z = normal);
//   2. below the horizon: nothing;
//   3. the view table gives 3 measured views + weights, the light table
//      3 measured lights + weights (corners on the 90-degree ring carry
//      weight 0 and cost no fetch, which fades values to the horizon);
//   4. per view: the Lafortune lobes of that view's parameter maps at the
//      exact light direction;
//   5. per view and light: the clamped polynomial remap of that image;
//   6. the weighted blend.
#ifndef BTF_EVAL_GLSL
#define BTF_EVAL_GLSL

#include "btf_interface.glsl"

// The specialisation constants (BTF_GPU_SPEC_* of btf_gpu_layout.h).
// 1..BTF_MAX_LOBES
layout(constant_id = BTF_GPU_SPEC_LOBES) const int BTF_LOBES = 1;
// 0: no remap (identity)..BTF_REMAP_MAX_DEGREE
layout(constant_id = BTF_GPU_SPEC_POLY_DEGREE) const int BTF_POLY_DEGREE = 0;
// false: nearest light image only
layout(constant_id = BTF_GPU_SPEC_LIGHT_INTERP) const bool BTF_LIGHT_INTERP = true;
// false: nearest view only
layout(constant_id = BTF_GPU_SPEC_VIEW_INTERP) const bool BTF_VIEW_INTERP = true;
// true: triangle walk, not the table
layout(constant_id = BTF_GPU_SPEC_EXACT) const bool BTF_EXACT = false;
// true: 8-bit maps, decoded with param_scale/param_offset; float maps skip
// those reads (storage-buffer loads cost a lane-by-lane loop on llvmpipe).
layout(constant_id = BTF_GPU_SPEC_PARAM_CODED) const bool BTF_PARAM_CODED = true;
// true: the shared lobe shape, BTF_GPU_SHARED_PARAMS floats a lobe (one
// direction and exponent, rho per channel): fewer groups to fetch, one pow
// per lobe instead of three
layout(constant_id = BTF_GPU_SPEC_SHARED) const bool BTF_SHARED = false;

// Compressed materials (btf_gpu_layout.h, "compressed materials"): the
// fragment module btf_material_compressed.frag is this file compiled with
// BTF_COMPRESSED 1, so the uncompressed module has not a single instruction
// or binding more. Its parameter groups hold the codebooks, the index maps
// are at BTF_GPU_BINDING_INDEX_MAPS.
#ifndef BTF_COMPRESSED
#define BTF_COMPRESSED 0
#endif
// true: the material's nearest filter: the uncompressed module samples the
// parameter maps with its (nearest) sampler, the compressed one reads one
// index of the nearest level; false: the lobes of the 2 x 2 texels of the
// two nearest levels are evaluated, then their values blended
layout(constant_id = BTF_GPU_SPEC_NEAREST) const bool BTF_NEAREST = false;
#if BTF_COMPRESSED
// true: float16 codebook words (two halves a word), else float32 (a float a
// word) or, with BTF_PARAM_CODED, unorm8 (four bytes a word)
layout(constant_id = BTF_GPU_SPEC_HALF) const bool BTF_HALF = false;
layout(set = BTF_GPU_SET_MATERIAL, binding = BTF_GPU_BINDING_INDEX_MAPS)
uniform usampler2DArray btf_index_maps;
#endif

const int BTF_PARAMS = BTF_LAFORTUNE_PARAMS * BTF_LOBES; // per channel
// Corners each lookup can give weight to. As constants they let the
// nearest-only variants compile the other corners out entirely: a weight
// test alone does not, because drivers that run fragments as SIMD lanes
// (llvmpipe, and GPUs within a warp) execute a branch when any lane takes it.
const int BTF_VIEW_CORNERS = BTF_VIEW_INTERP ? 3 : 1;
const int BTF_LIGHT_CORNERS = BTF_LIGHT_INTERP ? 3 : 1;
// RGBA layers per view
const int BTF_GROUPS = BTF_SHARED ? BTF_GPU_GROUPS_SHARED(BTF_LOBES) : BTF_GPU_GROUPS(BTF_LOBES);

// Layer v of btf_params[g] holds, for view v, the flattened per-texel
// parameters f = 4g..4g+3 with f = c * BTF_PARAMS + k (material layout), or
// for the shared shape f = 7 j + q (BTF_GPU_SHARED_PARAMS). A compressed
// material's codebooks are words instead (btf_gpu_layout.h), the same
// binding and name: group g in words g * BTF_CB_WORDS.. of an entry, 4 words
// a texel of btf_params[i].
#if BTF_COMPRESSED
layout(set = BTF_GPU_SET_MATERIAL, binding = BTF_GPU_BINDING_PARAMS)
uniform usampler2DArray btf_params[BTF_GPU_MAX_GROUPS];
const int BTF_CB_WORDS = BTF_PARAM_CODED ? 1 : (BTF_HALF ? 2 : 4); // a group's words
const int BTF_CB_IMAGES = (BTF_GROUPS * BTF_CB_WORDS + 3) / 4;
#else
layout(set = BTF_GPU_SET_MATERIAL, binding = BTF_GPU_BINDING_PARAMS)
uniform sampler2DArray btf_params[BTF_GPU_MAX_GROUPS];
#endif
// Lookup tables (btf_interp.h): rgb = the 3 corners, sorted by decreasing
// weight; zero-weight corners (horizon ring, outside the disc) last.
layout(set = BTF_GPU_SET_MATERIAL, binding = BTF_GPU_BINDING_VIEW_INDEX)
uniform usampler2D btf_view_index;
layout(set = BTF_GPU_SET_MATERIAL, binding = BTF_GPU_BINDING_VIEW_WEIGHT)
uniform sampler2D btf_view_weight;
layout(set = BTF_GPU_SET_MATERIAL, binding = BTF_GPU_BINDING_LIGHT_INDEX)
uniform usampler2D btf_light_index;
layout(set = BTF_GPU_SET_MATERIAL, binding = BTF_GPU_BINDING_LIGHT_WEIGHT)
uniform sampler2D btf_light_weight;
// The remap of image (view layer, light) for its 3 channels is one record
// of BTF_REMAP_VEC4S vec4s at data[(light * n_views + view) * BTF_REMAP_VEC4S]
// (the remap buffer of btf_gpu_layout.h; n_views = the layers of the parameter maps, read with textureSize: a
// size query costs no memory fetch, a storage-buffer load does),
// floats packed without padding: lo[3], inv[3] (1 / (hi - lo), 0 where
// hi <= lo), then a_j[3] for j = 0..D. One record is a few vector loads
// shared by the 3 channels instead of 3 x (D + 3) scalar gathers, and the
// channels run through the clamp and Horner's rule together as vec3.
layout(std430, set = BTF_GPU_SET_MATERIAL, binding = BTF_GPU_BINDING_REMAP)
readonly restrict buffer btf_remap_block {
    uint n_views;      // the BTF_GPU_REMAP_HEADER_UINTS uints
    uint n_lights;
    uint remap_stride; // vec4s per (view, light) record (BTF_REMAP_VEC4S)
    uint table_size;   // N of the N x N lookup tables
    vec4 param_scale[BTF_GPU_MAX_GROUPS]; // decoded = stored * scale + offset (8-bit maps)
    vec4 param_offset[BTF_GPU_MAX_GROUPS];
    vec4 data[];       // the remap records
} btf_remap;
const int BTF_REMAP_VEC4S = BTF_GPU_REMAP_VEC4S(BTF_POLY_DEGREE);
// The triangle walks of btf_interp.h (btf_interp_walk), views then lights:
// header [view N, view start, view triangles, light N, light start, light
// triangles, ...] (offsets in uints), start grids of N*N triangle ids, and
// BTF_GPU_WALK_TRI uints per triangle: affine[12] (float bits), links[8]
// (corners, -1 for a horizon vertex, then the neighbour across the edge
// opposite each corner); the walk buffer of btf_gpu_layout.h.
layout(std430, set = BTF_GPU_SET_MATERIAL, binding = BTF_GPU_BINDING_WALK)
readonly restrict buffer btf_walk_block {
    uint data[];
} btf_walk;

// Table texel of a direction, as btf_interp_table_lookup() reads it
// (fit/include/btf/btf_interp.h): the parabolic projection (x, y) / (1 + z)
// of the upper hemisphere, nearest texel of the N x N table over [-1, 1]^2.
ivec2 btf_table_texel(vec3 u, int n) {
    vec2 p = u.xy / (1.0 + u.z);
    return clamp(ivec2(floor((p + 1.0) * (0.5 * float(n)))), ivec2(0), ivec2(n - 1));
}

// btf_interp_walk_lookup (fit/src/interp.c): from the triangle stored at the
// direction's start-grid texel, cross the edge opposite the most negative
// barycentric coordinate until none is negative; corners sorted by
// decreasing weight, zero-weight and horizon corners last with weight 0.
float btf_walk_float(uint i) {
    return uintBitsToFloat(btf_walk.data[i]);
}

// Barycentric coordinate k of triangle record b at p: a*p.x + b*p.y + c.
float btf_walk_coord(uint b, uint k, vec2 p) {
    uint r = b + BTF_GPU_WALK_TRI_AFFINE + 4u * k;
    return btf_walk_float(r) * p.x + btf_walk_float(r + 1u) * p.y + btf_walk_float(r + 2u);
}

void btf_walk_lookup(uint header, vec3 u, out uvec4 idx, out vec4 wt) {
    idx = uvec4(0u);
    wt = vec4(0.0);
    int n = int(btf_walk.data[header + BTF_GPU_WALK_N]);
    uint start = btf_walk.data[header + BTF_GPU_WALK_START];
    uint tris = btf_walk.data[header + BTF_GPU_WALK_TRIANGLES];
    vec2 p = u.xy / (1.0 + u.z);
    ivec2 ij = clamp(ivec2(floor((p + 1.0) * (0.5 * float(n)))), ivec2(0), ivec2(n - 1));
    uint t = btf_walk.data[start + uint(ij.y * n + ij.x)];
    float l0 = 0.0, l1 = 0.0, l2 = 0.0;
    for (int s = 0; s <= BTF_INTERP_WALK_MAX; ++s) {
        uint b = tris + BTF_GPU_WALK_TRI * t;
        l0 = btf_walk_coord(b, 0u, p);
        l1 = btf_walk_coord(b, 1u, p);
        l2 = btf_walk_coord(b, 2u, p);
        uint k = l0 <= l1 ? (l0 <= l2 ? 0u : 2u) : (l1 <= l2 ? 1u : 2u);
        float lk = k == 0u ? l0 : (k == 1u ? l1 : l2);
        if (s == BTF_INTERP_WALK_MAX || lk >= 0.0)
            break;
        int next = int(btf_walk.data[b + BTF_GPU_WALK_TRI_NEIGHBOURS + k]);
        if (next < 0)
            break;
        t = uint(next);
    }
    l0 = l0 > 0.0 ? l0 : 0.0;
    l1 = l1 > 0.0 ? l1 : 0.0;
    l2 = l2 > 0.0 ? l2 : 0.0;
    float sum = l0 + l1 + l2;
    if (!(sum > 0.0))
        return;
    uint b = tris + BTF_GPU_WALK_TRI * t;
    vec3 lw = vec3(l0, l1, l2) / sum;
    int m = 0;
    for (int k = 0; k < 3; ++k) {
        int src = int(btf_walk.data[b + BTF_GPU_WALK_TRI_CORNERS + uint(k)]);
        float w = lw[k];
        if (src >= 0 && w > 0.0) {
            idx[m] = uint(src);
            wt[m] = w;
            ++m;
        }
    }
    for (int i = 1; i < m; ++i) {
        for (int j = i; j > 0 && wt[j] > wt[j - 1]; --j) {
            float tw = wt[j];
            wt[j] = wt[j - 1];
            wt[j - 1] = tw;
            uint ti = idx[j];
            idx[j] = idx[j - 1];
            idx[j - 1] = ti;
        }
    }
}

// Corners come sorted by decreasing weight, so corner 0 is the nearest
// measured direction; the nearest-only variants keep it at weight 1 (no
// fade), or nothing where the entry has no weight at all
// (keep_nearest in fit/src/reference.c).
void btf_keep_nearest(inout uvec4 idx, inout vec4 wt) {
    wt = vec4(wt.x > 0.0 ? 1.0 : 0.0, 0.0, 0.0, 0.0);
}

// One lobe's (d.u)^n where d.u > 0, else 0: btf_lafortune_eval
// (fit/src/lafortune.c) with one addition, the lobe direction d is
// renormalised, because the mip levels' averaging of the stored unit
// vectors shortens them and (d.u)^n with n ~ 40 would darken every
// minified lobe; at a texel of level 0 it is the identity (the filtered
// variants blend values, not directions). Dividing the cosine is one
// division where d / len is three.
float btf_lobe(vec3 d, float n, vec3 u) {
    float len = length(d);
    float c = dot(d, u);
    if (len > 0.0)
        c /= len;
    return c > 0.0 ? pow(c, n) : 0.0;
}

// The material layout: one channel's lobes at p[base..], rho, direction and
// exponent each.
float btf_lafortune(float p[4 * BTF_GPU_MAX_GROUPS], int base, vec3 u) {
    float y = 0.0;
    for (int j = 0; j < BTF_LOBES; ++j) {
        int o = base + BTF_LAFORTUNE_PARAMS * j;
        y += p[o] * btf_lobe(vec3(p[o + 1], p[o + 2], p[o + 3]), p[o + 4], u);
    }
    return y;
}

// The shared shape: lobe j's rho R, G, B at 7j..7j+2, its direction at
// 7j+3..7j+5 and exponent at 7j+6; the same values as btf_lafortune for the
// three channels of the material layout, which repeats the shape.
vec3 btf_lafortune_shared(float p[4 * BTF_GPU_MAX_GROUPS], vec3 u) {
    vec3 y = vec3(0.0);
    for (int j = 0; j < BTF_LOBES; ++j) {
        int o = BTF_GPU_SHARED_PARAMS * j;
        y += vec3(p[o], p[o + 1], p[o + 2]) *
             btf_lobe(vec3(p[o + 3], p[o + 4], p[o + 5]), p[o + 6], u);
    }
    return y;
}

// btf_remap_eval (fit/src/remap.c) of image (view, light), the 3 channels
// at once. s = (y - lo) * inv rather than / (hi - lo): a multiply where the
// CPU divides (within an ulp of s); inv = 0 for an empty range gives the
// CPU's s = 0, and the select maps NaN to 0 as its !(s > 0) does.
vec3 btf_remap_apply(uint n_views, uint view, uint light, vec3 y) {
    if (BTF_POLY_DEGREE <= 0)
        return y;
    uint base = (light * n_views + view) * uint(BTF_REMAP_VEC4S);
    float r[4 * BTF_GPU_REMAP_MAX_VEC4S];
    for (int i = 0; i < BTF_REMAP_VEC4S; ++i) {
        vec4 t = btf_remap.data[base + uint(i)];
        r[4 * i] = t.x;
        r[4 * i + 1] = t.y;
        r[4 * i + 2] = t.z;
        r[4 * i + 3] = t.w;
    }
    const int lo = BTF_GPU_REMAP_LO, inv = BTF_GPU_REMAP_INV, a = BTF_GPU_REMAP_COEFFS;
    vec3 s = (y - vec3(r[lo], r[lo + 1], r[lo + 2])) * vec3(r[inv], r[inv + 1], r[inv + 2]);
    s = mix(vec3(0.0), min(s, vec3(1.0)), greaterThan(s, vec3(0.0)));
    int top = a + 3 * BTF_POLY_DEGREE;
    vec3 m = vec3(r[top], r[top + 1], r[top + 2]);
    for (int k = BTF_POLY_DEGREE - 1; k >= 0; --k)
        m = m * s + vec3(r[a + 3 * k], r[a + 1 + 3 * k], r[a + 2 + 3 * k]);
    return m;
}

// Wraps texel coordinates as the parameter sampler's REPEAT does (float
// floor: GLSL leaves % of negative integers undefined).
ivec2 btf_wrap(vec2 i, vec2 size) {
    return ivec2(i - size * floor(i / size));
}

// What the sampler does with the parameter maps, done by hand: the level of
// detail as Vulkan defines it (lambda = log2 of the larger derivative's
// length in texels of level 0, `size`, of an image of `mips` levels); the
// levels to blend (1, or 2 between floor(lambda) and the next), the first
// one and the second's weight. The nearest filter: the level mipmapMode
// NEAREST rounds to. The compressed module reads it from the index maps, the
// uncompressed one (filtered only) from the parameter maps.
// base0, base1 (compressed): the codebook entry that entry 0 of the first
// and second level is (levels >= 1 have entries of their own after the K
// base entries, btf_gpu_layout.h); 0 for the uncompressed module.
struct btf_lod {
    int levels, first;
    float f;
    uint base0, base1;
};

btf_lod btf_lod_of(vec2 uv_dx, vec2 uv_dy, vec2 size, int mips) {
    float top = float(mips - 1);
    vec2 dx = uv_dx * size, dy = uv_dy * size;
    float lambda = 0.5 * log2(max(dot(dx, dx), dot(dy, dy)));
    btf_lod d;
    d.base0 = 0u;
    d.base1 = 0u;
    if (BTF_NEAREST) {
        d.first = lambda > 0.5 ? int(min(ceil(lambda + 0.5) - 1.0, top)) : 0;
        d.levels = 1;
        d.f = 0.0;
        return d;
    }
    lambda = clamp(lambda, 0.0, top); // also where the derivatives are 0 (-inf)
    d.first = int(lambda);
    d.f = lambda - float(d.first);
    d.levels = d.f > 0.0 ? 2 : 1;
    return d;
}

// The 2 x 2 texels of level l around uv * size - 0.5 (bilinear), wrapped as
// REPEAT: corners (a.x, a.y), (b.x, a.y), (a.x, b.y), (b.x, b.y), and their
// weights times the level's weight wl. size0: level 0's size; the level's
// size is derived from it, because a size query at a level that differs
// between lanes reads one lane's level on llvmpipe (seen as a ring of wrong
// texels where the level changes).
void btf_bilinear(vec2 uv, int l, float wl, ivec2 size0, out ivec2 a, out ivec2 b, out vec4 w) {
    vec2 s = vec2(max(size0 >> l, ivec2(1)));
    vec2 st = uv * s - 0.5;
    vec2 lo = floor(st), fr = st - lo;
    a = btf_wrap(lo, s);
    b = btf_wrap(lo + 1.0, s);
    w = wl * vec4((1.0 - fr.x) * (1.0 - fr.y), fr.x * (1.0 - fr.y), (1.0 - fr.x) * fr.y,
                  fr.x * fr.y);
}

// Corner q of the quad (a, b) of btf_bilinear.
ivec2 btf_corner(ivec2 a, ivec2 b, int q) {
    return ivec2((q & 1) != 0 ? b.x : a.x, (q & 2) != 0 ? b.y : a.y);
}

#if BTF_COMPRESSED
// The index map of view layer `view`: one map per layer or one for all need
// no read; otherwise the table after the walks (btf_gpu_layout.h). The read
// sits in a loop of 0 or 1 trips rather than under an if: drivers that run
// fragments as SIMD lanes (llvmpipe) execute both sides of an if, even a
// uniform one, but leave a loop once no lane continues, and a storage-buffer
// load costs llvmpipe a lane-by-lane loop.
int btf_index_map(uint view, uint n_views) {
    uint maps = uint(textureSize(btf_index_maps, 0).z);
    int map = maps == n_views ? int(view) : 0;
    for (int i = 0; i < int(maps != n_views && maps != 1u); ++i)
        map = int(btf_walk.data[btf_walk.data[BTF_GPU_WALK_MAPS] + view]);
    return map;
}

// The levels' first entries from the level table after the index-map
// table, in a loop of 0 or 1 trips (see btf_index_map): level 0 alone,
// where magnified, reads nothing.
void btf_level_bases(inout btf_lod d, uint n_views) {
    d.base0 = 0u;
    d.base1 = 0u;
    for (int i = 0; i < int(d.first + d.levels > 1); ++i) {
        uint at = btf_walk.data[BTF_GPU_WALK_MAPS] + n_views;
        d.base0 = btf_walk.data[at + uint(d.first)];
        d.base1 = btf_walk.data[at + uint(min(d.first + 1, BTF_GPU_MIP_LEVELS - 1))];
    }
}

btf_lod btf_level_of_detail(vec2 uv_dx, vec2 uv_dy, uint n_views) {
    btf_lod d = btf_lod_of(uv_dx, uv_dy, vec2(textureSize(btf_index_maps, 0).xy),
                           textureQueryLevels(btf_index_maps));
    btf_level_bases(d, n_views);
    return d;
}

// The texels of level l that a sample at uv reads, as entries of the level
// (relative to its first, btf_lod.base*) of index map `map`, and their
// weights (times the level's weight wl): the 2 x 2 of btf_bilinear, or the
// one under uv (nearest).
void btf_quad(vec2 uv, int l, float wl, int map, out uvec4 e, out vec4 w) {
    ivec2 size0 = textureSize(btf_index_maps, 0).xy;
    if (BTF_NEAREST) {
        vec2 s = vec2(max(size0 >> l, ivec2(1))); // see btf_bilinear
        e = uvec4(texelFetch(btf_index_maps, ivec3(btf_wrap(floor(uv * s), s), map), l).r, 0u,
                  0u, 0u);
        w = vec4(1.0, 0.0, 0.0, 0.0);
        return;
    }
    ivec2 a, b;
    btf_bilinear(uv, l, wl, size0, a, b, w);
    e.x = texelFetch(btf_index_maps, ivec3(a.x, a.y, map), l).r;
    e.y = texelFetch(btf_index_maps, ivec3(b.x, a.y, map), l).r;
    e.z = texelFetch(btf_index_maps, ivec3(a.x, b.y, map), l).r;
    e.w = texelFetch(btf_index_maps, ivec3(b.x, b.y, map), l).r;
}

// A sample's footprint in one index map: the entries and weights of its
// first and second level. The level loop has a dynamic trip count for the
// reason above: where no fragment of the group is minified between two
// levels, the second costs nothing.
struct btf_sample {
    uvec4 e0, e1;
    vec4 w0, w1;
    int levels;
};

btf_sample btf_footprint(vec2 uv, btf_lod d, int map) {
    btf_sample t;
    t.levels = d.levels;
    t.e1 = uvec4(0u);
    t.w1 = vec4(0.0);
    for (int k = 0; k < d.levels; ++k) {
        uvec4 e;
        vec4 w;
        btf_quad(uv, d.first + k, k == 0 ? 1.0 - d.f : d.f, map, e, w);
        e += uvec4(k == 0 ? d.base0 : d.base1); // the level's own entries
        if (k == 0) {
            t.e0 = e;
            t.w0 = w;
        } else {
            t.e1 = e;
            t.w1 = w;
        }
    }
    return t;
}
#else
// The filtered variants' footprint in the parameter maps (all views are
// layers of the same images, so one per fragment): per level its index
// (first, first + 1), the quad of btf_bilinear and its weights. The level
// loop has a dynamic trip count (see btf_footprint of the compressed module).
struct btf_sample {
    ivec2 a0, b0, a1, b1;
    vec4 w0, w1;
    int levels, first;
};

btf_sample btf_footprint(vec2 uv, vec2 uv_dx, vec2 uv_dy) {
    ivec2 size0 = textureSize(btf_params[0], 0).xy;
    btf_lod d = btf_lod_of(uv_dx, uv_dy, vec2(size0), textureQueryLevels(btf_params[0]));
    btf_sample t;
    t.levels = d.levels;
    t.first = d.first;
    t.a1 = ivec2(0);
    t.b1 = ivec2(0);
    t.w1 = vec4(0.0);
    for (int k = 0; k < d.levels; ++k) {
        ivec2 a, b;
        vec4 w;
        btf_bilinear(uv, d.first + k, k == 0 ? 1.0 - d.f : d.f, size0, a, b, w);
        if (k == 0) {
            t.a0 = a;
            t.b0 = b;
            t.w0 = w;
        } else {
            t.a1 = a;
            t.b1 = b;
            t.w1 = w;
        }
    }
    return t;
}
#endif

// The lobes of one texel's parameters p (material layout or shared shape)
// at the light direction, the 3 channels.
vec3 btf_lobes(float p[4 * BTF_GPU_MAX_GROUPS], vec3 wi) {
    return BTF_SHARED ? btf_lafortune_shared(p, wi)
                      : vec3(btf_lafortune(p, 0, wi), btf_lafortune(p, BTF_PARAMS, wi),
                             btf_lafortune(p, 2 * BTF_PARAMS, wi));
}

// One view corner: the lobes of view layer `view` at the exact light
// direction, then the light corners' remaps blended with their weights.
// Filtered variants evaluate, then blend: the lobes of each footprint texel
// (2 x 2, or 2 x 2 x 2 between two levels) are evaluated on that texel's own
// parameters and their values blended with the bilinear (and level)
// weights, which is exact bilinear / trilinear filtering of the lobe model's
// output. Blending the parameters instead gives, between two texels whose
// lobes differ, a third lobe neither has (docs/rendering.md, "Interpolation
// choices"). The remap is applied to the blended value.
#if BTF_COMPRESSED
#define BTF_VIEW_SAMPLE btf_sample smp
#else
#define BTF_VIEW_SAMPLE vec2 uv, vec2 uv_dx, vec2 uv_dy, btf_sample smp
#endif
vec3 btf_view_value(BTF_VIEW_SAMPLE, vec3 wi, uint view, uvec4 lidx, vec4 lwt,
                    int n_light_corners, uint n_views, vec4 scale[BTF_GPU_MAX_GROUPS],
                    vec4 offset[BTF_GPU_MAX_GROUPS]) {
    float p[4 * BTF_GPU_MAX_GROUPS]; // one texel's decoded parameters
    vec3 y = vec3(0.0);
    // Constant indices into the sampler array: no dynamic-indexing feature
    // needed; one macro use per group up to BTF_GPU_MAX_GROUPS.
#if BTF_GPU_MAX_GROUPS != 15
#error "btf_view_value reads groups 0..14: one use per group of BTF_GPU_MAX_GROUPS"
#endif
#define BTF_GROUPS_DO(M)                                                                \
    M(0) M(1) M(2) M(3) M(4) M(5) M(6) M(7) M(8) M(9) M(10) M(11) M(12) M(13) M(14)
    // Group G of one texel, t, into p (8-bit maps: decoded first).
#define BTF_STORE(G)                                                                    \
    if (BTF_PARAM_CODED)                                                                \
        t = t * scale[G] + offset[G];                                                   \
    p[4 * G] = t.x;                                                                     \
    p[4 * G + 1] = t.y;                                                                 \
    p[4 * G + 2] = t.z;                                                                 \
    p[4 * G + 3] = t.w;
#if BTF_COMPRESSED
    // Each footprint texel's entry of this view's codebook, decoded and
    // evaluated; the nearest filter has one texel of weight 1.
    // Entry e lies at (e % cw, e / cw), cw a power of two: a mask and a shift.
    uint cw = uint(textureSize(btf_params[0], 0).x);
    uint shift = uint(findMSB(cw));
    const int quad = BTF_NEAREST ? 1 : 4;
    uvec4 cb[BTF_GPU_MAX_GROUPS]; // one entry's words
    int levels = BTF_NEAREST ? 1 : smp.levels; // a constant for the nearest filter
    for (int k = 0; k < levels; ++k) {
        uvec4 e = k == 0 ? smp.e0 : smp.e1;
        vec4 w = k == 0 ? smp.w0 : smp.w1;
        for (int q = 0; q < quad; ++q) {
            ivec3 c = ivec3(int(e[q] & (cw - 1u)), int(e[q] >> shift), int(view));
#define BTF_CB(I)                                                                       \
    if (I < BTF_CB_IMAGES)                                                              \
        cb[I] = texelFetch(btf_params[I], c, 0);
            BTF_GROUPS_DO(BTF_CB)
#undef BTF_CB
            // Group G's words: cb[G] (float32), cb[G / 2] half G % 2 (float16),
            // cb[G / 4][G % 4] (unorm8, as the sampler's unorm conversion).
#define BTF_DECODE(G)                                                                   \
    if (G < BTF_GROUPS) {                                                               \
        vec4 t = BTF_PARAM_CODED ? unpackUnorm4x8(cb[G / 4][G % 4])                     \
                 : BTF_HALF      ? vec4(unpackHalf2x16(cb[G / 2][2 * (G % 2)]),         \
                                        unpackHalf2x16(cb[G / 2][2 * (G % 2) + 1]))     \
                                 : uintBitsToFloat(cb[G]);                              \
        BTF_STORE(G)                                                                    \
    }
            BTF_GROUPS_DO(BTF_DECODE)
#undef BTF_DECODE
            vec3 v = btf_lobes(p, wi);
            y += BTF_NEAREST ? v : w[q] * v;
        }
    }
#else
    if (BTF_NEAREST) {
        // The material's nearest sampler: one texel of the nearest level.
        float layer = float(view);
#define BTF_SAMPLE(G)                                                                   \
    if (G < BTF_GROUPS) {                                                               \
        vec4 t = textureGrad(btf_params[G], vec3(uv, layer), uv_dx, uv_dy);             \
        BTF_STORE(G)                                                                    \
    }
        BTF_GROUPS_DO(BTF_SAMPLE)
#undef BTF_SAMPLE
        y = btf_lobes(p, wi);
    } else {
        // The footprint's texels, read unfiltered at their level.
        for (int k = 0; k < smp.levels; ++k) {
            ivec2 a = k == 0 ? smp.a0 : smp.a1, b = k == 0 ? smp.b0 : smp.b1;
            vec4 w = k == 0 ? smp.w0 : smp.w1;
            int l = smp.first + k;
            for (int q = 0; q < 4; ++q) {
                ivec3 c = ivec3(btf_corner(a, b, q), int(view));
#define BTF_TEXEL(G)                                                                    \
    if (G < BTF_GROUPS) {                                                               \
        vec4 t = texelFetch(btf_params[G], c, l);                                       \
        BTF_STORE(G)                                                                    \
    }
                BTF_GROUPS_DO(BTF_TEXEL)
#undef BTF_TEXEL
                y += w[q] * btf_lobes(p, wi);
            }
        }
    }
#endif
#undef BTF_STORE
#undef BTF_GROUPS_DO
    vec3 m = vec3(0.0);
    if (BTF_LIGHT_CORNERS == 1) {
        if (lwt.x > 0.0)
            m = lwt.x * btf_remap_apply(n_views, view, lidx.x, y);
    } else {
        for (int b = 0; b < n_light_corners; ++b)
            m += lwt[b] * btf_remap_apply(n_views, view, lidx[b], y);
    }
    return m;
}

// Reflected value for one light: wo, wi unit vectors in the surface frame.
// uv_dx, uv_dy: texture-coordinate derivatives (taken in uniform control flow).
// btf_reference_eval (fit/src/reference.c), RGB.
vec3 btf_eval(vec2 uv, vec2 uv_dx, vec2 uv_dy, vec3 wo, vec3 wi) {
    if (!(wo.z > 0.0) || !(wi.z > 0.0))
        return vec3(0.0); // at or below the horizon: nothing
    uvec4 vidx, lidx;
    vec4 vwt, lwt;
    if (BTF_EXACT) {
        btf_walk_lookup(BTF_GPU_WALK_VIEW, wo, vidx, vwt);
        btf_walk_lookup(BTF_GPU_WALK_LIGHT, wi, lidx, lwt);
    } else {
        int n = textureSize(btf_view_index, 0).x; // the header's table_size
        ivec2 tv = btf_table_texel(wo, n);
        vidx = texelFetch(btf_view_index, tv, 0);
        vwt = texelFetch(btf_view_weight, tv, 0);
        ivec2 tl = btf_table_texel(wi, n);
        lidx = texelFetch(btf_light_index, tl, 0);
        lwt = texelFetch(btf_light_weight, tl, 0);
    }
    if (!BTF_VIEW_INTERP)
        btf_keep_nearest(vidx, vwt);
    if (!BTF_LIGHT_INTERP)
        btf_keep_nearest(lidx, lwt);

    // Material-wide values read once, not per corner.
    uint n_views = uint(textureSize(btf_params[0], 0).z);
    vec4 scale[BTF_GPU_MAX_GROUPS], offset[BTF_GPU_MAX_GROUPS];
    for (int g = 0; g < BTF_GROUPS; ++g) {
        scale[g] = BTF_PARAM_CODED ? btf_remap.param_scale[g] : vec4(1.0);
        offset[g] = BTF_PARAM_CODED ? btf_remap.param_offset[g] : vec4(0.0);
    }
    // Corners with weight come first (sorted by decreasing weight), so the
    // loops run over the corners that count and skip the rest. Their trip
    // counts are not constants, which keeps one copy of the corner's code
    // rather than 3 x 3 unrolled ones: on llvmpipe, where every storage
    // buffer load is a lane-by-lane loop, the unrolled full model grew
    // past the instruction cache.
    int nv = int(vwt.x > 0.0);
    if (BTF_VIEW_CORNERS > 1)
        nv += int(vwt.y > 0.0) + int(vwt.z > 0.0);
    int nl = int(lwt.x > 0.0);
    if (BTF_LIGHT_CORNERS > 1)
        nl += int(lwt.y > 0.0) + int(lwt.z > 0.0);
    // A single corner (the nearest-only variants) is straight code: a loop
    // of at most one trip only adds its mask bookkeeping.
    vec3 result = vec3(0.0);
#if BTF_COMPRESSED
    // The level of detail is the views'; the footprint's entries are fetched
    // again only where a corner's view has another index map than the last.
    btf_lod lod = btf_level_of_detail(uv_dx, uv_dy, n_views);
    if (BTF_VIEW_CORNERS == 1) {
        if (vwt.x > 0.0) {
            btf_sample smp = btf_footprint(uv, lod, btf_index_map(vidx.x, n_views));
            result = vwt.x * btf_view_value(smp, wi, vidx.x, lidx, lwt, nl, n_views, scale,
                                            offset);
        }
    } else {
        int map = btf_index_map(vidx.x, n_views);
        btf_sample smp = btf_footprint(uv, lod, map);
        for (int a = 0; a < nv; ++a) {
            int m = btf_index_map(vidx[a], n_views);
            for (int i = 0; i < int(m != map); ++i) { // 0 or 1 trips: see btf_index_map
                smp = btf_footprint(uv, lod, m);
                map = m;
            }
            result += vwt[a] * btf_view_value(smp, wi, vidx[a], lidx, lwt, nl, n_views, scale,
                                              offset);
        }
    }
#else
    // The filtered variants' footprint, shared by the view corners (the
    // views are layers of the same parameter maps).
    btf_sample smp = btf_sample(ivec2(0), ivec2(0), ivec2(0), ivec2(0), vec4(0.0), vec4(0.0), 0, 0);
    if (!BTF_NEAREST)
        smp = btf_footprint(uv, uv_dx, uv_dy);
    if (BTF_VIEW_CORNERS == 1) {
        if (vwt.x > 0.0)
            result = vwt.x * btf_view_value(uv, uv_dx, uv_dy, smp, wi, vidx.x, lidx, lwt, nl,
                                            n_views, scale, offset);
    } else {
        for (int a = 0; a < nv; ++a)
            result += vwt[a] * btf_view_value(uv, uv_dx, uv_dy, smp, wi, vidx[a], lidx, lwt, nl,
                                              n_views, scale, offset);
    }
#endif
    return result;
}

#endif
