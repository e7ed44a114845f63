# btf-demo: headless sphere render. demo_support (instance/device, offscreen
# target, meshes, procedural material) is shared with the Vulkan tests.
find_package(Vulkan REQUIRED)

add_library(btf_demo_support STATIC
  src/demo_gpu.c
  src/demo_mesh.c
  src/demo_material.c
)
target_include_directories(btf_demo_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(btf_demo_support PUBLIC btf_vk btf_fit Vulkan::Vulkan m)

add_executable(btf-demo src/btf_demo.c)
target_link_libraries(btf-demo PRIVATE btf_demo_support)
target_compile_definitions(btf-demo PRIVATE _POSIX_C_SOURCE=200809L
  BTF_DEMO_CACHE_DIR="${CMAKE_BINARY_DIR}/demo-cache"
  BTF_DEMO_CLI="$<TARGET_FILE:btf>")
# The default material is made by `btf synth` + `btf fit` on first use.
add_dependencies(btf-demo btf)
install(TARGETS btf-demo RUNTIME DESTINATION bin)
