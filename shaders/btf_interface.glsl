// Resource interface shared by the BTF shaders and mirrored by lib/src
// (btf_vk__draw_ubo in vk_internal.h). Set 0 belongs to the material, set 1
// to the draw (one dynamic uniform buffer offset per draw).
#ifndef BTF_INTERFACE_GLSL
#define BTF_INTERFACE_GLSL

// Bindings, limits and buffer layouts, shared with lib/src (C): BTF_GPU_*,
// BTF_MAX_LOBES, BTF_REMAP_MAX_DEGREE (fit/include/btf, installed as
// include/btf/btf_gpu_layout.h).
#include "btf/btf_gpu_layout.h"

struct btf_light {
    vec4 position;  // w = 0: direction towards the light (world); w = 1: position (world)
    vec4 intensity; // rgb: irradiance at normal incidence (directional) or intensity (point, / d^2)
};

layout(std140, set = BTF_GPU_SET_DRAW, binding = BTF_GPU_BINDING_DRAW) uniform btf_draw_block {
    mat4 clip_from_object;
    mat4 world_from_object;
    mat4 normal_from_object; // inverse transpose of world_from_object (upper 3x3 used)
    vec4 camera_position;    // world, xyz
    vec4 uv_transform;       // uv * xy + zw: tiling
    ivec4 counts;            // x: number of lights
    btf_light lights[BTF_GPU_MAX_LIGHTS];
} draw;

#endif
