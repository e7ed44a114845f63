// Resource interface shared by the BTF shaders and mirrored by lib/src
// (btf_vk_draw_ubo in vk_internal.h). Set 0 belongs to the material, set 1
// to the draw (one dynamic uniform buffer offset per draw).
#ifndef BTF_INTERFACE_GLSL
#define BTF_INTERFACE_GLSL

#define BTF_MAX_LIGHTS 8
// Parameter groups of 4 floats per texel: 3 channels x 5 parameters x lobes,
// rounded up to whole RGBA texels (4 lobes: 60 floats -> 15 groups).
#define BTF_MAX_LOBES 4
#define BTF_MAX_GROUPS 15

struct btf_light {
    vec4 position;  // w = 0: direction towards the light (world); w = 1: position (world)
    vec4 intensity; // rgb: irradiance at normal incidence (directional) or intensity (point, / d^2)
};

layout(std140, set = 1, binding = 0) uniform btf_draw_block {
    mat4 clip_from_object;
    mat4 world_from_object;
    mat4 normal_from_object; // inverse transpose of world_from_object (upper 3x3 used)
    vec4 camera_position;    // world, xyz
    vec4 uv_transform;       // uv * xy + zw: tiling
    ivec4 counts;            // x: number of lights
    btf_light lights[BTF_MAX_LIGHTS];
} draw;

#endif
