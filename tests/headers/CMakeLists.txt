# Every public header compiles on its own (and twice: include guards), as C11
# and, where a C++ compiler exists, as C++11 and C++20, with -Wall -Wextra
# -pedantic -Werror. A C++ program then links against the C libraries, which
# only works where the headers declare extern "C". Only this directory's
# targets are C++, and only where the top CMakeLists.txt found a C++
# compiler: a machine without g++ builds and tests everything else.

# The project's warning set includes C-only flags; these targets use their own.
set_property(DIRECTORY PROPERTY COMPILE_OPTIONS "")
if(BTF_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
endif()

file(GLOB btf_public_headers CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/fit/include/btf/*.h)
set(btf_header_libs btf_fit)
set(btf_header_includes)
foreach(h ${btf_public_headers})
  get_filename_component(n ${h} NAME)
  list(APPEND btf_header_includes btf/${n})
endforeach()
if(TARGET btf_vk)
  list(APPEND btf_header_includes btf_vk.h)
  list(APPEND btf_header_libs btf_vk)
endif()

set(c_sources)
set(cxx_sources)
foreach(inc ${btf_header_includes})
  string(REGEX REPLACE "[/.]" "_" stem ${inc})
  # The typedef keeps the unit non-empty for headers of #defines only
  # (btf_limits.h, btf_gpu_layout.h), which ISO C would otherwise refuse.
  set(body "/* generated: ${inc} stands alone */\n#include <${inc}>\n#include <${inc}>\ntypedef int btf_header_unit;\n")
  file(CONFIGURE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/src/${stem}.c CONTENT "${body}")
  file(CONFIGURE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/src/${stem}.cpp CONTENT "${body}")
  list(APPEND c_sources ${CMAKE_CURRENT_BINARY_DIR}/src/${stem}.c)
  list(APPEND cxx_sources ${CMAKE_CURRENT_BINARY_DIR}/src/${stem}.cpp)
endforeach()

set(strict -Wall -Wextra -pedantic -Werror)
add_library(btf_headers_c OBJECT ${c_sources})
target_link_libraries(btf_headers_c PRIVATE ${btf_header_libs})
target_compile_options(btf_headers_c PRIVATE ${strict} -Wshadow -Wstrict-prototypes
  -Wmissing-prototypes)

if(CMAKE_CXX_COMPILER_LOADED)
  foreach(std 11 20)
    add_library(btf_headers_cxx${std} OBJECT ${cxx_sources})
    target_link_libraries(btf_headers_cxx${std} PRIVATE ${btf_header_libs})
    target_compile_options(btf_headers_cxx${std} PRIVATE ${strict})
    set_target_properties(btf_headers_cxx${std} PROPERTIES
      CXX_STANDARD ${std} CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
  endforeach()

  add_executable(test_headers_cxx test_headers_cxx.cpp)
  target_link_libraries(test_headers_cxx PRIVATE ${btf_header_libs})
  target_compile_options(test_headers_cxx PRIVATE ${strict})
  if(TARGET btf_vk)
    target_compile_definitions(test_headers_cxx PRIVATE BTF_HEADERS_WITH_VK=1)
  endif()
  set_target_properties(test_headers_cxx PROPERTIES
    CXX_STANDARD 11 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
  add_test(NAME headers_cxx COMMAND test_headers_cxx)
  set_tests_properties(headers_cxx PROPERTIES LABELS headers TIMEOUT 60)
else()
  message(STATUS "No C++ compiler: public headers are checked as C only")
endif()
