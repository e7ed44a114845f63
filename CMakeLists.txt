cmake_minimum_required(VERSION 3.22)
project(btfkit VERSION 0.4.0 LANGUAGES C)

# The version lives twice, here and in btf_common.h (for code that includes
# the headers without CMake): refuse to configure when they disagree.
file(STRINGS ${PROJECT_SOURCE_DIR}/fit/include/btf/btf_common.h btf_header_version
     REGEX "^#define BTF_VERSION_STRING ")
if(NOT btf_header_version MATCHES "\"${PROJECT_VERSION}\"")
  message(FATAL_ERROR "fit/include/btf/btf_common.h says ${btf_header_version}, "
                      "CMakeLists.txt says ${PROJECT_VERSION}: make them agree")
endif()

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(BTF_WERROR "Treat warnings as errors" OFF)
option(BTF_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(BTF_SANITIZE_THREAD "Build with ThreadSanitizer (not together with BTF_SANITIZE)" OFF)
option(BTF_BUILD_TESTS "Build the cmocka test suite" ON)
option(BTF_BUILD_VULKAN "Build libbtf_vk, the shaders and btf-demo" ON)

add_compile_options(-Wall -Wextra -Wshadow -Wstrict-prototypes -Wmissing-prototypes)
if(BTF_WERROR)
  add_compile_options(-Werror)
endif()
if(BTF_SANITIZE AND BTF_SANITIZE_THREAD)
  message(FATAL_ERROR "BTF_SANITIZE and BTF_SANITIZE_THREAD cannot be combined")
endif()
if(BTF_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()
if(BTF_SANITIZE_THREAD)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

find_package(Threads REQUIRED)
find_package(PNG REQUIRED)
find_package(JPEG REQUIRED)
find_package(OpenEXR CONFIG REQUIRED)
# tests/headers also compiles the public headers as C++ where a C++ compiler
# exists, and btf-view's Dear ImGui glue (demo/src/view/view_ui.cpp) is C++;
# nothing else is. The language has to be enabled before the first target:
# OpenEXR's imported targets carry C++ compile features.
if(BTF_BUILD_TESTS OR BTF_BUILD_VULKAN)
  include(CheckLanguage)
  check_language(CXX)
  if(CMAKE_CXX_COMPILER)
    enable_language(CXX)
  endif()
endif()

add_subdirectory(fit)
if(BTF_BUILD_VULKAN)
  add_subdirectory(shaders)
  add_subdirectory(lib)
  add_subdirectory(demo)
endif()
# Install rules, shared libraries, CMake package and pkg-config files.
include(cmake/BtfkitPackage.cmake)
# The API reference (target `docs`, optional: needs doxygen).
include(cmake/BtfkitDocs.cmake)

if(BTF_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
