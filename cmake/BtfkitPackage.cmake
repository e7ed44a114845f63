# Installation and the exported package (included by the top CMakeLists.txt
# after every part is defined; docs/api.md and docs/integration.md describe
# what lands where).
#
# Libraries: libbtf_fit and libbtf_vk are installed both static (the targets
# btf_fit / btf_vk the in-tree tools and tests link) and shared. The shared
# ones are linked from the very objects of the static ones, so the build
# compiles nothing twice; those objects are therefore position independent,
# with -fno-semantic-interposition so that calls inside a library are still
# inlined and bound directly (the code of the static archives stays what it
# was under the compiler's default -fPIE).
#
# The shared libraries export their public API only (cmake/btf_fit.map,
# cmake/btf_vk.map); libbtf_vk.so links libbtf_fit.so. The `btf` and
# `btf-demo` programs use only the public headers, as any user does, and are
# installed statically linked: they depend on no installed library.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

option(BTF_BUILD_SHARED "Build and install shared libbtf_fit / libbtf_vk besides the static ones" ON)

set(BTF_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/btfkit)
# While the major version is 0, a minor release may change the ABI, so the
# SONAME carries major.minor (libbtf_fit.so.0.4).
if(PROJECT_VERSION_MAJOR EQUAL 0)
  set(BTF_SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
else()
  set(BTF_SOVERSION ${PROJECT_VERSION_MAJOR})
endif()

set(btf_static_targets btf_fit)
set(btf_shared_targets)
if(TARGET btf_vk)
  list(APPEND btf_static_targets btf_vk)
endif()
set_target_properties(btf_fit PROPERTIES EXPORT_NAME fit_static)
if(TARGET btf_vk)
  set_target_properties(btf_vk PROPERTIES EXPORT_NAME vk_static)
endif()

if(BTF_BUILD_SHARED)
  foreach(t ${btf_static_targets})
    set_target_properties(${t} PROPERTIES POSITION_INDEPENDENT_CODE ON)
    target_compile_options(${t} PRIVATE -fno-semantic-interposition)
  endforeach()

  add_library(btf_fit_shared SHARED $<TARGET_OBJECTS:btf_fit>)
  # Everything btf_fit links (PNG, JPEG, OpenEXRCore, ZLIB, threads, libm),
  # privately: a consumer of the shared library needs none of it.
  target_link_libraries(btf_fit_shared PRIVATE $<TARGET_PROPERTY:btf_fit,LINK_LIBRARIES>)
  target_include_directories(btf_fit_shared PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/fit/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  set(btf_fit_map ${PROJECT_SOURCE_DIR}/cmake/btf_fit.map)
  target_link_options(btf_fit_shared PRIVATE
    LINKER:--version-script=${btf_fit_map} LINKER:--no-undefined)
  set_target_properties(btf_fit_shared PROPERTIES
    OUTPUT_NAME btf_fit
    EXPORT_NAME fit_shared
    VERSION ${PROJECT_VERSION}
    SOVERSION ${BTF_SOVERSION}
    LINK_DEPENDS ${btf_fit_map}
    LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fit)
  list(APPEND btf_shared_targets btf_fit_shared)

  if(TARGET btf_vk)
    # libbtf_vk calls libbtf_fit through its public API only (btf_util.h
    # for half floats), so libbtf_vk.so links libbtf_fit.so and compiles
    # nothing of libbtf_fit again.
    find_package(Vulkan REQUIRED) # its imported targets are local to lib/
    add_library(btf_vk_shared SHARED $<TARGET_OBJECTS:btf_vk>)
    target_include_directories(btf_vk_shared
      PUBLIC
        $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/lib/include>
        $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
    target_link_libraries(btf_vk_shared PUBLIC btf_fit_shared Vulkan::Headers PRIVATE m)
    set(btf_vk_map ${PROJECT_SOURCE_DIR}/cmake/btf_vk.map)
    target_link_options(btf_vk_shared PRIVATE
      LINKER:--version-script=${btf_vk_map} LINKER:--no-undefined)
    set_target_properties(btf_vk_shared PROPERTIES
      OUTPUT_NAME btf_vk
      EXPORT_NAME vk_shared
      VERSION ${PROJECT_VERSION}
      SOVERSION ${BTF_SOVERSION}
      LINK_DEPENDS ${btf_vk_map}
      LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/lib)
    list(APPEND btf_shared_targets btf_vk_shared)
  endif()
endif()

# ---- libraries, headers, programs ----
install(TARGETS ${btf_static_targets} EXPORT btfkit-static
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT devel)
install(EXPORT btfkit-static NAMESPACE btfkit:: DESTINATION ${BTF_CMAKE_DIR}
  FILE btfkit-static-targets.cmake COMPONENT devel)
if(btf_shared_targets)
  install(TARGETS ${btf_shared_targets} EXPORT btfkit-shared
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT runtime NAMELINK_COMPONENT devel)
  install(EXPORT btfkit-shared NAMESPACE btfkit:: DESTINATION ${BTF_CMAKE_DIR}
    FILE btfkit-shared-targets.cmake COMPONENT devel)
endif()

install(DIRECTORY ${PROJECT_SOURCE_DIR}/fit/include/btf DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
  COMPONENT devel FILES_MATCHING PATTERN "*.h")
if(TARGET btf_vk)
  install(FILES ${PROJECT_SOURCE_DIR}/lib/include/btf_vk.h
    DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT devel)
endif()
# btf-demo is installed by demo/CMakeLists.txt, the .spv by shaders/.
install(TARGETS btf RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT tools)

install(FILES ${PROJECT_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT docs)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT docs
  FILES_MATCHING PATTERN "*.md" PATTERN "*.png" PATTERN "*.svg")

# ---- CMake package ----
set(BTF_PACKAGE_HAS_VK OFF)
if(TARGET btf_vk)
  set(BTF_PACKAGE_HAS_VK ON)
endif()
set(BTF_SHADER_INSTALL_DIR ${CMAKE_INSTALL_DATADIR}/btfkit/shaders)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/btfkitConfig.cmake.in
  ${PROJECT_BINARY_DIR}/cmake/btfkitConfig.cmake
  INSTALL_DESTINATION ${BTF_CMAKE_DIR}
  PATH_VARS BTF_SHADER_INSTALL_DIR)
# 0.x: only the same minor version is compatible (see BTF_SOVERSION).
if(PROJECT_VERSION_MAJOR EQUAL 0)
  set(btf_compat SameMinorVersion)
else()
  set(btf_compat SameMajorVersion)
endif()
write_basic_package_version_file(${PROJECT_BINARY_DIR}/cmake/btfkitConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY ${btf_compat})
install(FILES ${PROJECT_BINARY_DIR}/cmake/btfkitConfig.cmake
  ${PROJECT_BINARY_DIR}/cmake/btfkitConfigVersion.cmake
  DESTINATION ${BTF_CMAKE_DIR} COMPONENT devel)

# ---- pkg-config ----
# The .pc files locate the prefix from their own directory (${pcfiledir}),
# so `cmake --install --prefix DIR` and relocated trees stay correct.
file(RELATIVE_PATH BTF_PC_TO_PREFIX
  /prefix/${CMAKE_INSTALL_LIBDIR}/pkgconfig /prefix)
string(REGEX REPLACE "/$" "" BTF_PC_TO_PREFIX "${BTF_PC_TO_PREFIX}")
set(btf_pc_files btfkit-fit)
if(TARGET btf_vk)
  list(APPEND btf_pc_files btfkit-vk)
endif()
foreach(pc ${btf_pc_files})
  configure_file(${PROJECT_SOURCE_DIR}/cmake/${pc}.pc.in ${PROJECT_BINARY_DIR}/cmake/${pc}.pc @ONLY)
  install(FILES ${PROJECT_BINARY_DIR}/cmake/${pc}.pc
    DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig COMPONENT devel)
endforeach()
