# shaders: filled in by the Vulkan work (issues 5 and 6).
