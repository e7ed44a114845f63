# libbtf_vk: the Vulkan plugin. Every Vulkan call goes through function
# pointers the engine provides (VK_NO_PROTOTYPES), so the library links no
# Vulkan loader; only the headers are needed.
find_package(Vulkan REQUIRED)

add_library(btf_vk
  src/context.c
  src/material.c
  src/material_compressed.c
  src/draw.c
)
target_include_directories(btf_vk
  PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:include>)
# libbtf_fit's public headers only (btf/btf_util.h for half floats), through btf_fit.
target_compile_definitions(btf_vk PRIVATE VK_NO_PROTOTYPES)
target_link_libraries(btf_vk
  PUBLIC btf_fit Vulkan::Headers
  PRIVATE $<BUILD_INTERFACE:btf_shaders> m)
# Installed (static and shared) by cmake/BtfkitPackage.cmake; the embedded
# SPIR-V is build-tree only, hence BUILD_INTERFACE above.
