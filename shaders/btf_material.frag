#version 450
// The BTF material's fragment stage: outputs linear reflected radiance,
// summed over the draw's lights (the engine tone-maps).
#extension GL_GOOGLE_include_directive : require
#include "btf_eval.glsl"

layout(location = 0) in vec3 in_world_pos;
layout(location = 1) in vec3 in_normal;
layout(location = 2) in vec4 in_tangent;
layout(location = 3) in vec2 in_uv;

layout(location = 0) out vec4 out_color;

void main() {
    // Derivatives first, in uniform control flow, so the parameter fetches
    // can be skipped per sample without undefined implicit LOD.
    vec2 uv_dx = dFdx(in_uv);
    vec2 uv_dy = dFdy(in_uv);

    // MikkTSpace-style frame: x along the texture's u, z the normal,
    // y = w * (z cross x) (the image's up direction, towards smaller v).
    vec3 n = normalize(in_normal);
    vec3 t = in_tangent.xyz - n * dot(n, in_tangent.xyz);
    float tl = length(t);
    if (tl > 0.0) {
        t /= tl;
    } else {
        // No usable tangent: any frame keeps the result finite (azimuth then arbitrary).
        vec3 a = abs(n.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0);
        t = normalize(a - n * dot(n, a));
    }
    vec3 b = (in_tangent.w < 0.0 ? -1.0 : 1.0) * cross(n, t);
    mat3 to_local = transpose(mat3(t, b, n));

    vec3 wo = normalize(to_local * (draw.camera_position.xyz - in_world_pos));
    vec3 sum = vec3(0.0);
    int count = min(draw.counts.x, BTF_GPU_MAX_LIGHTS);
    for (int i = 0; i < count; ++i) {
        btf_light light = draw.lights[i];
        vec3 l;
        vec3 e = light.intensity.rgb;
        if (light.position.w == 0.0) {
            l = light.position.xyz;
        } else {
            l = light.position.xyz - in_world_pos;
            float d2 = dot(l, l);
            e = d2 > 0.0 ? e / d2 : vec3(0.0);
        }
        float ll = length(l);
        if (ll <= 0.0)
            continue;
        vec3 wi = to_local * (l / ll);
        sum += e * btf_eval(in_uv, uv_dx, uv_dy, wo, wi);
    }
    out_color = vec4(sum, 1.0);
}
