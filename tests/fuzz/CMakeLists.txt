# Fuzz harnesses of the parsers that read user files. The harness functions
# (btf_fuzz_NAME) are always built into btf_fuzz_harness, which the normal
# suite's fuzz_replay test runs over corpus/ and crashes/. With BTF_FUZZ=ON
# (clang only) each one also becomes a libFuzzer executable fuzz_NAME, and
# ctest -L fuzz runs each for BTF_FUZZ_SMOKE_SECONDS.
#   CC=clang-14 cmake -S . -B build-fuzz -DBTF_FUZZ=ON -DBTF_BUILD_VULKAN=OFF
#   build-fuzz/tests/fuzz/fuzz_lp -max_total_time=600 -jobs=1 tests/fuzz/corpus/lp
option(BTF_FUZZ "Build libFuzzer executables of the fuzz harnesses (clang)" OFF)
set(BTF_FUZZ_SMOKE_SECONDS 20 CACHE STRING "Seconds each harness runs under ctest -L fuzz")

set(BTF_FUZZ_HARNESSES material lp names manifest image material_rt btf14 material_z)

add_library(btf_fuzz_harness STATIC fuzz_util.c fuzz_material.c fuzz_lp.c fuzz_names.c
  fuzz_manifest.c fuzz_image.c fuzz_material_rt.c fuzz_btf14.c fuzz_material_z.c)
target_include_directories(btf_fuzz_harness PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}
  ${PROJECT_SOURCE_DIR}/fit/src)
target_link_libraries(btf_fuzz_harness PUBLIC btf_fit)
target_compile_definitions(btf_fuzz_harness PRIVATE _POSIX_C_SOURCE=200809L)

# Feeds files or folders to one harness: reproduces a fuzzer's crash input
# with any compiler (gcc, valgrind) — btf_fuzz_replay lp crash-1234 corpus/lp
add_executable(btf_fuzz_replay fuzz_replay_main.c)
target_link_libraries(btf_fuzz_replay PRIVATE btf_fuzz_harness)
target_compile_definitions(btf_fuzz_replay PRIVATE _POSIX_C_SOURCE=200809L)

if(BTF_FUZZ)
  if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "BTF_FUZZ needs clang (libFuzzer): configure with CC=clang-14")
  endif()
  # The library is instrumented for coverage and sanitized; everything that
  # links it then needs the sanitizer runtimes too.
  set(fuzz_cflags -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer -g)
  target_compile_options(btf_fit PRIVATE ${fuzz_cflags})
  target_link_options(btf_fit PUBLIC -fsanitize=address,undefined)
  target_compile_options(btf_fuzz_harness PRIVATE ${fuzz_cflags})

  foreach(name IN LISTS BTF_FUZZ_HARNESSES)
    add_executable(fuzz_${name} fuzz_entry.c)
    target_compile_definitions(fuzz_${name} PRIVATE BTF_FUZZ_TARGET=btf_fuzz_${name})
    target_compile_options(fuzz_${name} PRIVATE ${fuzz_cflags})
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(fuzz_${name} PRIVATE btf_fuzz_harness)

    # New inputs go to the build tree's work folder, never into the seeds.
    set(work ${CMAKE_CURRENT_BINARY_DIR}/work/${name})
    set(art ${CMAKE_CURRENT_BINARY_DIR}/artifacts)
    file(MAKE_DIRECTORY ${work} ${art})
    add_test(NAME fuzz_smoke_${name}
      COMMAND fuzz_${name} -max_total_time=${BTF_FUZZ_SMOKE_SECONDS} -timeout=10
        -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix=${art}/${name}-
        ${work} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name}
        ${CMAKE_CURRENT_SOURCE_DIR}/crashes/${name})
    math(EXPR smoke_timeout "${BTF_FUZZ_SMOKE_SECONDS} + 60")
    set_tests_properties(fuzz_smoke_${name} PROPERTIES LABELS fuzz TIMEOUT ${smoke_timeout}
      ENVIRONMENT "BTF_FUZZ_TMP=${CMAKE_CURRENT_BINARY_DIR}")
  endforeach()
endif()

# Remakes the binary seeds: btf_fuzz_make_seeds corpus/material corpus/image
add_executable(btf_fuzz_make_seeds make_seeds.c)
target_link_libraries(btf_fuzz_make_seeds PRIVATE btf_fit OpenEXR::OpenEXRCore)
# ... and those of btf14 with the tests' .btf writer: btf_fuzz_make_btf14_seeds corpus/btf14
if(TARGET btf_test_util)
  add_executable(btf_fuzz_make_btf14_seeds make_btf14_seeds.c)
  target_link_libraries(btf_fuzz_make_btf14_seeds PRIVATE btf_test_util)
endif()
