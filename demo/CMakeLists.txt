# btf-demo: headless sphere render. demo_support (instance/device, offscreen
# target, meshes, procedural material, the demo's own Lambert and raw-data
# pipelines) is shared with the Vulkan tests.
find_package(Vulkan REQUIRED)
find_program(GLSLANG_VALIDATOR glslangValidator REQUIRED)
find_program(SPIRV_VAL spirv-val REQUIRED)

# The demo's shaders (not libbtf_vk's): embedded as C arrays, validated.
set(demo_shader_dir ${CMAKE_CURRENT_BINARY_DIR}/include/demo_shaders)
file(MAKE_DIRECTORY ${demo_shader_dir})
set(demo_shader_outputs)
foreach(src demo_plain.vert demo_lambert.frag demo_raw.frag)
  string(REPLACE "." "_" name ${src})
  set(in ${CMAKE_CURRENT_SOURCE_DIR}/shaders/${src})
  set(hdr ${demo_shader_dir}/${name}.h)
  set(spv ${CMAKE_CURRENT_BINARY_DIR}/${src}.spv)
  add_custom_command(
    OUTPUT ${hdr} ${spv}
    COMMAND ${GLSLANG_VALIDATOR} -V --target-env vulkan1.2 --quiet -o ${spv} ${in}
    COMMAND ${SPIRV_VAL} --target-env vulkan1.2 ${spv}
    COMMAND ${GLSLANG_VALIDATOR} -V --target-env vulkan1.2 --quiet --vn ${name}_spv -o ${hdr} ${in}
    DEPENDS ${in} ${CMAKE_CURRENT_SOURCE_DIR}/shaders/demo_interface.glsl
    COMMENT "glslangValidator demo/${src}"
    VERBATIM)
  list(APPEND demo_shader_outputs ${hdr})
endforeach()
add_custom_target(btf_demo_shaders DEPENDS ${demo_shader_outputs})

add_library(btf_demo_support STATIC
  src/demo_gpu.c
  src/demo_mesh.c
  src/demo_material.c
  src/demo_pipe.c
)
add_dependencies(btf_demo_support btf_demo_shaders)
# Like any user of btfkit, the demo sees only the public headers.
target_include_directories(btf_demo_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src
  PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/include)
target_link_libraries(btf_demo_support PUBLIC btf_vk btf_fit btf_text Vulkan::Vulkan m)

add_executable(btf-demo src/btf_demo.c src/demo_app.c src/demo_figure.c src/demo_bench.c)
target_link_libraries(btf-demo PRIVATE btf_demo_support)
target_compile_definitions(btf-demo PRIVATE _POSIX_C_SOURCE=200809L
  BTF_DEMO_CACHE_DIR="${CMAKE_BINARY_DIR}/demo-cache")
# The default material is made by btf_synth_generate + btf_fit_dataset on
# first use (demo_material.c).
install(TARGETS btf-demo RUNTIME DESTINATION bin)

# ---- meshes from files (demo_mesh_import.c, issue 16): assimp's C API ----
# Debian's libassimp-dev ships assimpConfig.cmake (Debian 12: assimp 5.2).
# BTF_DEMO_MESH_DIR is where the project's own meshes are (the tree's
# tests/data/meshes; installed to share/btfkit/meshes): btf-demo and btf-view
# take their default mesh (cushion.gltf) from there.
find_package(assimp CONFIG REQUIRED)
include(GNUInstallDirs)
target_sources(btf_demo_support PRIVATE src/demo_mesh_import.c)
target_link_libraries(btf_demo_support PRIVATE assimp::assimp)
set(BTF_DEMO_MESH_DIR ${PROJECT_SOURCE_DIR}/tests/data/meshes CACHE PATH
  "Folder of btfkit's own meshes (the default mesh cushion.gltf)")
set(BTF_DEMO_MESH_INSTALL_DIR ${CMAKE_INSTALL_DATADIR}/btfkit/meshes)
target_compile_definitions(btf_demo_support PUBLIC
  BTF_DEMO_MESH_DIR="${BTF_DEMO_MESH_DIR}"
  BTF_DEMO_MESH_INSTALL_DIR="${CMAKE_INSTALL_PREFIX}/${BTF_DEMO_MESH_INSTALL_DIR}")
install(FILES ${BTF_DEMO_MESH_DIR}/cushion.gltf ${BTF_DEMO_MESH_DIR}/cushion.obj
  DESTINATION ${BTF_DEMO_MESH_INSTALL_DIR})

# btf-view, the interactive viewer: demo/src/view/CMakeLists.txt.
add_subdirectory(src/view)
