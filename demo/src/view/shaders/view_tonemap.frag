#version 450
// btf-view, subpass 1: the scene's linear radiance (subpass 0's HDR
// attachment) through btf-demo's tone map, 1 - exp(-1.6 x); an sRGB
// swapchain encodes, an UNORM one gets the sRGB curve here (manual_srgb).
layout(input_attachment_index = 0, set = 0, binding = 0) uniform subpassInput hdr;
layout(push_constant) uniform tone_block {
    int manual_srgb;
} tone;
layout(location = 0) out vec4 color;

float srgb(float x) {
    return x <= 0.0031308 ? 12.92 * x : 1.055 * pow(x, 1.0 / 2.4) - 0.055;
}

void main() {
    vec3 x = max(subpassLoad(hdr).rgb, vec3(0.0));
    vec3 t = 1.0 - exp(-1.6 * x);
    if (tone.manual_srgb != 0)
        t = vec3(srgb(t.r), srgb(t.g), srgb(t.b));
    color = vec4(t, 1.0);
}
