# minimal-engine: a separate project, as an engine would write it. btfkit
# comes from its installed package only:
#   cmake -S demo/minimal-engine -B build-engine -DCMAKE_PREFIX_PATH=/your/btfkit/prefix
#   cmake --build build-engine && build-engine/minimal-engine MATERIAL.exr out.png
cmake_minimum_required(VERSION 3.16)
project(minimal_engine LANGUAGES C)

find_package(btfkit 0.4 CONFIG REQUIRED COMPONENTS fit vk)
find_package(Vulkan REQUIRED) # the loader: this program calls Vulkan itself

add_executable(minimal-engine minimal_engine.c)
# btfkit::vk brings libbtf_vk, libbtf_fit (btf_material_read, btf_image_write_png)
# and the Vulkan headers.
target_link_libraries(minimal-engine PRIVATE btfkit::vk btfkit::fit Vulkan::Vulkan m)
set_target_properties(minimal-engine PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON
  C_EXTENSIONS OFF)
target_compile_options(minimal-engine PRIVATE -Wall -Wextra -pedantic)
