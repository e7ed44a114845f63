#version 450
// btf-demo --mode raw: the measured images themselves. Each uploaded view is
// one layer of a 2D array holding that view's light images as an atlas of
// cells (cell l at column l % cols, row l / cols). The view and light
// lookup tables are libbtf_vk's (btf_interp.h, same texel rule), so the
// raw picture blends the same 3 views x 3 lights with the same weights as
// the model's FULL variant: the only difference left is the model.
#extension GL_GOOGLE_include_directive : require
#include "demo_interface.glsl"

layout(constant_id = 0) const bool RAW_VIEW_INTERP = true;  // false: nearest view
layout(constant_id = 1) const bool RAW_LIGHT_INTERP = true; // false: nearest light

layout(set = 0, binding = 1) uniform sampler2DArray images;
// header: table N, n_views, n_lights, atlas columns, width, height, 0, 0;
// then slot[n_views] (layer of each view, or ~0u: not uploaded), then the
// view table (4 indices per texel, then 4 weights as float bits, N*N texels
// each) and the light table laid out the same way.
layout(std430, set = 0, binding = 2) readonly buffer raw_tables {
    uint header[8];
    uint data[];
} tables;

layout(location = 0) in vec3 in_world_pos;
layout(location = 1) in vec3 in_normal;
layout(location = 2) in vec4 in_tangent;
layout(location = 3) in vec2 in_uv;
layout(location = 0) out vec4 out_color;

uint table_texel(vec3 u, int n) {
    vec2 p = u.xy / (1.0 + u.z);
    ivec2 ij = clamp(ivec2(floor((p + 1.0) * (0.5 * float(n)))), ivec2(0), ivec2(n - 1));
    return uint(ij.y * n + ij.x);
}

void lookup(uint base, uint texel, uint nn, out uvec4 idx, out vec4 wt) {
    uint o = base + 4u * texel;
    uint w = base + 4u * nn + 4u * texel;
    idx = uvec4(tables.data[o], tables.data[o + 1u], tables.data[o + 2u], tables.data[o + 3u]);
    wt = vec4(uintBitsToFloat(tables.data[w]), uintBitsToFloat(tables.data[w + 1u]),
              uintBitsToFloat(tables.data[w + 2u]), uintBitsToFloat(tables.data[w + 3u]));
}

void main() {
    int n = int(tables.header[0]);
    uint nn = uint(n * n);
    uint n_views = tables.header[1];
    uint cols = tables.header[3];
    ivec2 size = ivec2(tables.header[4], tables.header[5]);
    uint view_base = n_views;
    uint light_base = view_base + 8u * nn;

    mat3 to_local = demo_to_local(in_normal, in_tangent);
    vec3 wo = normalize(to_local * (draw.camera_position.xyz - in_world_pos));
    // Nearest texel, wrapped: the addressing of BTF_VK_FILTER_NEAREST.
    ivec2 texel = clamp(ivec2(floor(fract(in_uv) * vec2(size))), ivec2(0), size - 1);
    vec3 sum = vec3(0.0);
    if (wo.z > 0.0) {
        uvec4 vidx;
        vec4 vwt;
        lookup(view_base, table_texel(wo, n), nn, vidx, vwt);
        if (!RAW_VIEW_INTERP)
            vwt = vec4(vwt.x > 0.0 ? 1.0 : 0.0, 0.0, 0.0, 0.0);
        int count = min(draw.counts.x, DEMO_MAX_LIGHTS);
        for (int i = 0; i < count; ++i) {
            vec3 l, e;
            if (!demo_light(i, in_world_pos, l, e))
                continue;
            vec3 wi = to_local * l;
            if (!(wi.z > 0.0))
                continue;
            uvec4 lidx;
            vec4 lwt;
            lookup(light_base, table_texel(wi, n), nn, lidx, lwt);
            if (!RAW_LIGHT_INTERP)
                lwt = vec4(lwt.x > 0.0 ? 1.0 : 0.0, 0.0, 0.0, 0.0);
            vec3 v = vec3(0.0);
            for (int a = 0; a < 3; ++a) {
                if (vwt[a] <= 0.0)
                    continue;
                uint slot = tables.data[vidx[a]];
                if (slot == 0xffffffffu)
                    continue; // a view outside the uploaded subset loses its weight
                vec3 m = vec3(0.0);
                for (int b = 0; b < 3; ++b) {
                    if (lwt[b] <= 0.0)
                        continue;
                    ivec2 cell = ivec2(int(lidx[b] % cols), int(lidx[b] / cols)) * size;
                    m += lwt[b] * texelFetch(images, ivec3(cell + texel, int(slot)), 0).rgb;
                }
                v += vwt[a] * m;
            }
            sum += e * v;
        }
    }
    out_color = vec4(sum, 1.0);
}
