# btf-view: the interactive viewer, a GLFW window with a Vulkan swapchain and
# a Dear ImGui panel (Debian's libglfw3-dev and libimgui-dev, whose libimgui.a
# carries the GLFW and Vulkan backends). view_ui.cpp, the ImGui glue, is the
# one C++ file; built where GLFW, ImGui and a C++ compiler are found.
find_package(glfw3 3.3 CONFIG QUIET)
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(IMGUI QUIET IMPORTED_TARGET imgui)
endif()
# C++ is enabled by the top CMakeLists.txt where a compiler exists (it must
# be before the first target).
get_property(view_languages GLOBAL PROPERTY ENABLED_LANGUAGES)
if(NOT (glfw3_FOUND AND IMGUI_FOUND AND "CXX" IN_LIST view_languages))
  message(STATUS "btf-view not built: needs GLFW 3.3 (libglfw3-dev), Dear ImGui "
    "(libimgui-dev) and a C++ compiler")
  return()
endif()

# The project's C-only warnings (-Wstrict-prototypes, -Wmissing-prototypes)
# stay on the C files here; g++ would warn about them.
get_property(view_opts DIRECTORY PROPERTY COMPILE_OPTIONS)
set(view_fixed)
foreach(o ${view_opts})
  if(o MATCHES "^-W(strict|missing)-prototypes$")
    list(APPEND view_fixed "$<$<COMPILE_LANGUAGE:C>:${o}>")
  else()
    list(APPEND view_fixed ${o})
  endif()
endforeach()
set_property(DIRECTORY PROPERTY COMPILE_OPTIONS "${view_fixed}")

set(view_shader_dir ${CMAKE_CURRENT_BINARY_DIR}/include/view_shaders)
file(MAKE_DIRECTORY ${view_shader_dir})
set(view_shader_outputs)
foreach(src view_tonemap.vert view_tonemap.frag)
  string(REPLACE "." "_" name ${src})
  set(in ${CMAKE_CURRENT_SOURCE_DIR}/shaders/${src})
  set(spv ${CMAKE_CURRENT_BINARY_DIR}/${src}.spv)
  add_custom_command(
    OUTPUT ${view_shader_dir}/${name}.h ${spv}
    COMMAND ${GLSLANG_VALIDATOR} -V --target-env vulkan1.2 --quiet -o ${spv} ${in}
    COMMAND ${SPIRV_VAL} --target-env vulkan1.2 ${spv}
    COMMAND ${GLSLANG_VALIDATOR} -V --target-env vulkan1.2 --quiet --vn ${name}_spv
            -o ${view_shader_dir}/${name}.h ${in}
    DEPENDS ${in}
    COMMENT "glslangValidator demo/src/view/shaders/${src}"
    VERBATIM)
  list(APPEND view_shader_outputs ${view_shader_dir}/${name}.h)
endforeach()
add_custom_target(btf_view_shaders DEPENDS ${view_shader_outputs})

add_executable(btf-view btf_view.c view_vk.c view_script.c view_ui.cpp ../demo_app.c)
add_dependencies(btf-view btf_view_shaders)
target_include_directories(btf-view PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}
  ${CMAKE_CURRENT_BINARY_DIR}/include)
target_link_libraries(btf-view PRIVATE btf_demo_support glfw PkgConfig::IMGUI)
# The same cache of the default material as btf-demo's (demo_app.c).
target_compile_definitions(btf-view PRIVATE _POSIX_C_SOURCE=200809L
  BTF_DEMO_CACHE_DIR="${CMAKE_BINARY_DIR}/demo-cache")
install(TARGETS btf-view RUNTIME DESTINATION bin)
