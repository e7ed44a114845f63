#version 450
// The benchmark's floor: one albedo texture times the cosine, per light.
// What a plain textured material costs on the same sphere.
#extension GL_GOOGLE_include_directive : require
#include "demo_interface.glsl"

layout(set = 0, binding = 1) uniform sampler2D albedo;

layout(location = 0) in vec3 in_world_pos;
layout(location = 1) in vec3 in_normal;
layout(location = 2) in vec4 in_tangent;
layout(location = 3) in vec2 in_uv;
layout(location = 0) out vec4 out_color;

void main() {
    vec3 n = normalize(in_normal);
    vec3 a = texture(albedo, in_uv).rgb;
    vec3 sum = vec3(0.0);
    int count = min(draw.counts.x, DEMO_MAX_LIGHTS);
    for (int i = 0; i < count; ++i) {
        vec3 l, e;
        if (demo_light(i, in_world_pos, l, e))
            sum += e * a * max(dot(n, l), 0.0);
    }
    out_color = vec4(sum, 1.0);
}
