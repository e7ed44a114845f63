#version 450
// Vertex stage of btf-demo's own pipelines: the same outputs as libbtf_vk's
// btf_vertex.vert, from the demo's uniform block.
#extension GL_GOOGLE_include_directive : require
#include "demo_interface.glsl"

layout(location = 0) in vec3 in_position;
layout(location = 1) in vec3 in_normal;
layout(location = 2) in vec4 in_tangent;
layout(location = 3) in vec2 in_uv;

layout(location = 0) out vec3 out_world_pos;
layout(location = 1) out vec3 out_normal;
layout(location = 2) out vec4 out_tangent;
layout(location = 3) out vec2 out_uv;

void main() {
    vec4 world = draw.world_from_object * vec4(in_position, 1.0);
    out_world_pos = world.xyz;
    out_normal = mat3(draw.normal_from_object) * in_normal;
    out_tangent = vec4(mat3(draw.world_from_object) * in_tangent.xyz, in_tangent.w);
    out_uv = in_uv * draw.uv_transform.xy + draw.uv_transform.zw;
    gl_Position = draw.clip_from_object * vec4(in_position, 1.0);
}
