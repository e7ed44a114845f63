# A separate project, as an engine would write it: btfkit comes from
# find_package only (CMAKE_PREFIX_PATH points at the installed prefix).
cmake_minimum_required(VERSION 3.16)
project(btfkit_consumer LANGUAGES C)

find_package(btfkit 0.4 CONFIG REQUIRED COMPONENTS fit vk)
find_package(Vulkan REQUIRED)

# btfkit::vk is the shared library (the default variant).
add_executable(consumer consumer.c)
target_link_libraries(consumer PRIVATE btfkit::vk btfkit::fit Vulkan::Vulkan)
set_target_properties(consumer PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(consumer PRIVATE -Wall -Wextra -pedantic -Werror)

# The static variant: its private dependencies come from the package config.
if(TARGET btfkit::vk_static)
  add_executable(consumer_static consumer.c)
  target_link_libraries(consumer_static PRIVATE btfkit::vk_static Vulkan::Vulkan)
  set_target_properties(consumer_static PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON
    C_EXTENSIONS OFF)
  target_compile_options(consumer_static PRIVATE -Wall -Wextra -pedantic -Werror)
endif()

message(STATUS "btfkit ${btfkit_VERSION}: shaders in ${btfkit_SHADER_DIR}")
