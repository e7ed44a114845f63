#version 450
// Vertex stage of the BTF material: hands the fragment stage world-space
// position, normal and tangent so it can build the MikkTSpace-style frame
// the measured directions are expressed in.
#extension GL_GOOGLE_include_directive : require
#include "btf_interface.glsl"

layout(location = BTF_GPU_LOCATION_POSITION) in vec3 in_position;
layout(location = BTF_GPU_LOCATION_NORMAL) in vec3 in_normal;
// xyz along +u, w = handedness (+1 or -1)
layout(location = BTF_GPU_LOCATION_TANGENT) in vec4 in_tangent;
layout(location = BTF_GPU_LOCATION_UV) in vec2 in_uv;

layout(location = 0) out vec3 out_world_pos;
layout(location = 1) out vec3 out_normal;
layout(location = 2) out vec4 out_tangent;
layout(location = 3) out vec2 out_uv;

void main() {
    vec4 world = draw.world_from_object * vec4(in_position, 1.0);
    out_world_pos = world.xyz;
    // Normals transform with the inverse transpose, tangents with the matrix
    // itself: both stay correct under non-uniform scale.
    out_normal = mat3(draw.normal_from_object) * in_normal;
    out_tangent = vec4(mat3(draw.world_from_object) * in_tangent.xyz, in_tangent.w);
    out_uv = in_uv * draw.uv_transform.xy + draw.uv_transform.zw;
    gl_Position = draw.clip_from_object * vec4(in_position, 1.0);
}
