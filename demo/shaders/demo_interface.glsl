// Resource interface of btf-demo's own pipelines (the Lambert floor of the
// benchmark and the raw-data renderer): one uniform block, set 0 binding 0.
#ifndef DEMO_INTERFACE_GLSL
#define DEMO_INTERFACE_GLSL

#define DEMO_MAX_LIGHTS 8

layout(std140, set = 0, binding = 0) uniform demo_draw_block {
    mat4 clip_from_object;
    mat4 world_from_object;
    mat4 normal_from_object;  // inverse transpose of world_from_object
    vec4 camera_position;     // world, xyz
    vec4 uv_transform;        // uv * xy + zw: tiling
    ivec4 counts;             // x: lights
    vec4 light_position[DEMO_MAX_LIGHTS];  // w = 0: direction; 1: point position
    vec4 light_intensity[DEMO_MAX_LIGHTS]; // rgb
} draw;

// The surface frame exactly as libbtf_vk's btf_material.frag builds it
// (x along u, z the normal, y = w * (z cross x)), so raw data and model
// are looked up at the same local directions.
mat3 demo_to_local(vec3 normal, vec4 tangent) {
    vec3 n = normalize(normal);
    vec3 t = tangent.xyz - n * dot(n, tangent.xyz);
    float tl = length(t);
    if (tl > 0.0) {
        t /= tl;
    } else {
        vec3 a = abs(n.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0);
        t = normalize(a - n * dot(n, a));
    }
    vec3 b = (tangent.w < 0.0 ? -1.0 : 1.0) * cross(n, t);
    return transpose(mat3(t, b, n));
}

// Direction towards light i (world, unit) and its irradiance at the point.
bool demo_light(int i, vec3 world_pos, out vec3 l, out vec3 e) {
    vec4 p = draw.light_position[i];
    e = draw.light_intensity[i].rgb;
    if (p.w == 0.0) {
        l = p.xyz;
    } else {
        l = p.xyz - world_pos;
        float d2 = dot(l, l);
        e = d2 > 0.0 ? e / d2 : vec3(0.0);
    }
    float ll = length(l);
    if (ll <= 0.0)
        return false;
    l /= ll;
    return true;
}

#endif
