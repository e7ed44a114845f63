# libbtf_fit: plain C, no Vulkan. One source file a module; list new ones here.
add_library(btf_fit
  src/common.c
  src/sampling.c
)
target_include_directories(btf_fit PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(btf_fit
  PUBLIC Threads::Threads m
  PRIVATE PNG::PNG JPEG::JPEG OpenEXR::OpenEXRCore)
target_compile_definitions(btf_fit PRIVATE _POSIX_C_SOURCE=200809L)

# The `btf` command. One file a subcommand; register it in tools/btf.c.
add_executable(btf
  tools/btf.c
  tools/cli.c
)
target_link_libraries(btf PRIVATE btf_fit)
target_compile_definitions(btf PRIVATE _POSIX_C_SOURCE=200809L)
