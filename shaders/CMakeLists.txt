# shaders: GLSL compiled to SPIR-V at build time. Each stage becomes
#   <build>/shaders/spv/NAME.spv            (installed for engines that build their own pipelines)
#   <build>/shaders/include/btf_shaders/NAME.h  (a C array, embedded in libbtf_vk)
# and every .spv is checked by spirv-val as part of the build. The GLSL
# includes fit/include/btf/btf_gpu_layout.h (and btf_limits.h), the layout
# lib/src reads too, as "btf/btf_gpu_layout.h".
find_program(GLSLANG_VALIDATOR glslangValidator REQUIRED)
find_program(SPIRV_VAL spirv-val REQUIRED)

set(BTF_SHADER_INCLUDE_DIR ${PROJECT_SOURCE_DIR}/fit/include)
set(BTF_SHADER_INCLUDES
  ${CMAKE_CURRENT_SOURCE_DIR}/btf_interface.glsl
  ${CMAKE_CURRENT_SOURCE_DIR}/btf_eval.glsl
  ${BTF_SHADER_INCLUDE_DIR}/btf/btf_gpu_layout.h
  ${BTF_SHADER_INCLUDE_DIR}/btf/btf_limits.h)
set(BTF_SHADER_SOURCES btf_vertex.vert btf_material.frag)

set(spv_dir ${CMAKE_CURRENT_BINARY_DIR}/spv)
set(hdr_dir ${CMAKE_CURRENT_BINARY_DIR}/include/btf_shaders)
file(MAKE_DIRECTORY ${spv_dir} ${hdr_dir})

set(outputs)
# btf_shader(OUT SRC [defines...]): SRC compiled with -D defines into
# spv/OUT.spv and include/btf_shaders/OUT_<ext>.h (array OUT_<ext>_spv).
function(btf_shader out src)
  string(REPLACE "." "_" name ${out})
  set(in ${CMAKE_CURRENT_SOURCE_DIR}/${src})
  set(spv ${spv_dir}/${out}.spv)
  set(hdr ${hdr_dir}/${name}.h)
  set(stamp ${spv_dir}/${out}.valid)
  set(defs)
  foreach(d ${ARGN})
    list(APPEND defs -D${d})
  endforeach()
  add_custom_command(
    OUTPUT ${spv} ${hdr}
    COMMAND ${GLSLANG_VALIDATOR} -V --target-env vulkan1.2 --quiet ${defs}
            -I${BTF_SHADER_INCLUDE_DIR} -o ${spv} ${in}
    COMMAND ${GLSLANG_VALIDATOR} -V --target-env vulkan1.2 --quiet ${defs}
            -I${BTF_SHADER_INCLUDE_DIR} --vn ${name}_spv -o ${hdr} ${in}
    DEPENDS ${in} ${BTF_SHADER_INCLUDES}
    COMMENT "glslangValidator ${out}"
    VERBATIM)
  add_custom_command(
    OUTPUT ${stamp}
    COMMAND ${SPIRV_VAL} --target-env vulkan1.2 ${spv}
    COMMAND ${CMAKE_COMMAND} -E touch ${stamp}
    DEPENDS ${spv}
    COMMENT "spirv-val ${out}.spv"
    VERBATIM)
  set(outputs ${outputs} ${spv} ${hdr} ${stamp} PARENT_SCOPE)
  install(FILES ${spv} DESTINATION share/btfkit/shaders)
endfunction()

foreach(src ${BTF_SHADER_SOURCES})
  btf_shader(${src} ${src})
endforeach()
# Compressed materials (btf_gpu_layout.h): the same fragment stage decoding
# codebooks and index maps, a module of its own so that the uncompressed one
# keeps every instruction and binding it had.
btf_shader(btf_material_compressed.frag btf_material.frag BTF_COMPRESSED=1)

add_custom_target(btf_shaders_build DEPENDS ${outputs})
add_library(btf_shaders INTERFACE)
target_include_directories(btf_shaders INTERFACE ${CMAKE_CURRENT_BINARY_DIR}/include)
add_dependencies(btf_shaders btf_shaders_build)
