# cmocka unit tests, one file a module: test_NAME.c -> ctest "NAME".
find_package(PkgConfig REQUIRED)
pkg_check_modules(CMOCKA REQUIRED IMPORTED_TARGET cmocka)

set(BTF_TEST_TMP ${CMAKE_CURRENT_BINARY_DIR}/tmp)
file(MAKE_DIRECTORY ${BTF_TEST_TMP})
# Real captures live beside the checkout; tests that need them skip without it.
get_filename_component(BTF_SHARED_DATA ${PROJECT_SOURCE_DIR}/../shared/data ABSOLUTE)

add_library(btf_test_util STATIC util/test_util.c util/btf14_write.c)
target_include_directories(btf_test_util PUBLIC util ${PROJECT_SOURCE_DIR}/fit/src)
target_link_libraries(btf_test_util PUBLIC btf_fit PkgConfig::CMOCKA)
target_compile_definitions(btf_test_util PUBLIC _POSIX_C_SOURCE=200809L)

# btf_add_test(NAME [LABELS ...] [TIMEOUT s]): builds test_NAME.c.
function(btf_add_test name)
  cmake_parse_arguments(T "" "TIMEOUT" "LABELS" ${ARGN})
  add_executable(test_${name} test_${name}.c)
  target_link_libraries(test_${name} PRIVATE btf_test_util)
  add_test(NAME ${name} COMMAND test_${name})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  set_tests_properties(${name} PROPERTIES
    TIMEOUT ${T_TIMEOUT}
    SKIP_RETURN_CODE 77
    ENVIRONMENT "BTF_TEST_TMP=${BTF_TEST_TMP};BTF_SHARED_DATA=${BTF_SHARED_DATA};BTF_TEST_DATA=${CMAKE_CURRENT_SOURCE_DIR}/data;BTF_CLI=$<TARGET_FILE:btf>")
  if(T_LABELS)
    set_tests_properties(${name} PROPERTIES LABELS "${T_LABELS}")
  endif()
endfunction()

btf_add_test(common)
# core/parallel.h: the one thread pool and thread-count clamp.
btf_add_test(parallel)
btf_add_test(half)
btf_add_test(sampling)
btf_add_test(interp)
btf_add_test(lafortune)
btf_add_test(lm)
btf_add_test(remap)
btf_add_test(linear_models)
btf_add_test(fit_view)
btf_add_test(fit_workspace)
# btf_fit_dataset: the API gives the bytes of `btf fit`, resumes, reports events.
btf_add_test(fit_dataset)
btf_add_test(lm_batch)
btf_add_test(bench)
btf_add_test(merge)
btf_add_test(stress)
btf_add_test(recovery)
btf_add_test(stress_long LABELS long TIMEOUT 3600)
btf_add_test(reference)
btf_add_test(metrics)
btf_add_test(image)
btf_add_test(dataset)
btf_add_test(dataset_reload)
btf_add_test(ubo2014)
# The image tests write reference files with libpng, libjpeg and OpenEXRCore directly.
target_link_libraries(test_image PRIVATE PNG::PNG JPEG::JPEG OpenEXR::OpenEXRCore)
target_compile_definitions(test_image PRIVATE
  BTF_TEST_IMAGE_CORPUS="${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus/image")
btf_add_test(material)
btf_add_test(compress)
# `btf info` on a material is tested in-process, so its source joins the test.
target_sources(test_material PRIVATE ${PROJECT_SOURCE_DIR}/fit/tools/info_material.c
  ${PROJECT_SOURCE_DIR}/fit/tools/cli.c)
target_include_directories(test_material PRIVATE ${PROJECT_SOURCE_DIR}/fit/tools)
# The diffuse-term tests read the files' channel lists with OpenEXRCore.
target_link_libraries(test_material PRIVATE OpenEXR::OpenEXRCore)

btf_add_test(synth)
# One allocator rule: copied at create, used at free.
btf_add_test(allocator)
# One set of limits and one GPU layout for fitter, file, libbtf_vk and shaders.
btf_add_test(limits)
target_compile_definitions(test_limits PRIVATE
  BTF_TEST_MATERIAL_CORPUS="${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus/material"
  BTF_TEST_SHADER_DIR="${PROJECT_SOURCE_DIR}/shaders")
if(BTF_BUILD_VULKAN)
  target_link_libraries(test_limits PRIVATE btf_vk btf_shaders)
  target_compile_definitions(test_limits PRIVATE BTF_TEST_SHADERS=1)
endif()

# Fuzz harnesses (tests/fuzz); the suite replays their corpora and crash inputs.
add_subdirectory(fuzz)
btf_add_test(fuzz_replay)
target_link_libraries(test_fuzz_replay PRIVATE btf_fuzz_harness)
# `btf fit` end to end: interrupted by signals and full disks, then resumed.
btf_add_test(cli_fit TIMEOUT 600)
# `btf eval` end to end: colour score, holdout, error map (tests/data/rti/loewenkopf).
btf_add_test(cli_eval TIMEOUT 300)
# Headers that claim huge sizes, overflowing sizes, degenerate remap images.
btf_add_test(robustness)
target_link_libraries(test_robustness PRIVATE ZLIB::ZLIB)
# A 151 x 151 .btf (16 x 16 texels; 64 x 64 in the long variant) through `btf info`,
# `btf fit`, `btf eval` and, with Vulkan, `btf-demo --material`.
btf_add_test(ubo2014_fit TIMEOUT 600)
add_executable(test_ubo2014_fit64 test_ubo2014_fit.c)
target_link_libraries(test_ubo2014_fit64 PRIVATE btf_test_util)
target_compile_definitions(test_ubo2014_fit64 PRIVATE BTF_UBO2014_FIT_SIZE=64)
add_test(NAME ubo2014_fit64 COMMAND test_ubo2014_fit64)
# Not a test: times the reader on a file of the real size (docs/ubo2014.md).
add_executable(bench_ubo2014 bench_ubo2014.c)
target_link_libraries(bench_ubo2014 PRIVATE btf_test_util)
set_tests_properties(ubo2014_fit64 PROPERTIES TIMEOUT 3600 LABELS long SKIP_RETURN_CODE 77
  ENVIRONMENT "BTF_TEST_TMP=${BTF_TEST_TMP};BTF_CLI=$<TARGET_FILE:btf>")
if(BTF_BUILD_VULKAN)
  foreach(t test_ubo2014_fit test_ubo2014_fit64)
    target_compile_definitions(${t} PRIVATE BTF_DEMO_EXE="$<TARGET_FILE:btf-demo>")
    add_dependencies(${t} btf-demo btf)
  endforeach()
endif()

# libbtf_vk: every test runs under the Khronos validation layer (skips without a device).
if(BTF_BUILD_VULKAN)
  btf_add_test(vk_reference)
  target_link_libraries(test_vk_reference PRIVATE btf_vk btf_demo_support)
  btf_add_test(vk_material)
  target_link_libraries(test_vk_material PRIVATE btf_vk btf_demo_support)
  btf_add_test(vk_context)
  target_link_libraries(test_vk_context PRIVATE btf_vk btf_demo_support)
  # The recorded upload path (the engine submits) and the float16 fallback.
  btf_add_test(vk_upload)
  target_link_libraries(test_vk_upload PRIVATE btf_vk btf_demo_support)
  # Compressed materials (issue 15): decode then blend, device bytes, both upload paths.
  btf_add_test(vk_compressed)
  target_link_libraries(test_vk_compressed PRIVATE btf_vk btf_demo_support)
  btf_add_test(vk_faults)
  target_link_libraries(test_vk_faults PRIVATE btf_vk btf_demo_support)
  btf_add_test(vk_demo)
  target_link_libraries(test_vk_demo PRIVATE btf_vk btf_demo_support)
  target_compile_definitions(test_vk_demo PRIVATE BTF_DEMO_EXE="$<TARGET_FILE:btf-demo>")
  add_dependencies(test_vk_demo btf-demo)
  # Golden images (tests/golden, policy in TOLERANCE.md; tests/golden/regenerate).
  btf_add_test(vk_golden TIMEOUT 120)
  target_link_libraries(test_vk_golden PRIVATE btf_vk btf_demo_support)
  target_compile_definitions(test_vk_golden PRIVATE
    BTF_GOLDEN_DIR="${CMAKE_CURRENT_SOURCE_DIR}/golden")
  add_dependencies(test_vk_golden btf)
  btf_add_test(vk_bench)
  target_link_libraries(test_vk_bench PRIVATE btf_vk btf_demo_support)
  target_compile_definitions(test_vk_bench PRIVATE BTF_DEMO_EXE="$<TARGET_FILE:btf-demo>")
  add_dependencies(test_vk_bench btf-demo)
endif()

# Public headers as C11 and C++ (tests/headers); the installed package used
# from a separate project with CMake and pkg-config (tests/consumer).
add_subdirectory(headers)
if(BTF_BUILD_VULKAN)
  add_test(NAME consumer COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_consumer.sh
    ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${BTF_TEST_TMP}/consumer
    ${CMAKE_COMMAND} ${CMAKE_C_COMPILER} ${PKG_CONFIG_EXECUTABLE})
  set_tests_properties(consumer PROPERTIES LABELS consumer TIMEOUT 300 SKIP_RETURN_CODE 77)
endif()
# --help, --version, exit codes, --quiet/--json of `btf`, every subcommand and btf-demo.
add_test(NAME cli_conventions COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_cli_conventions.sh
  $<TARGET_FILE:btf> ${PROJECT_VERSION} ${BTF_TEST_TMP}/cli_conventions
  $<$<TARGET_EXISTS:btf-demo>:$<TARGET_FILE:btf-demo>>)
set_tests_properties(cli_conventions PROPERTIES LABELS cli TIMEOUT 120)
# btf compress, btf fit --codebook, btf bench --codebooks (issue 15).
add_test(NAME cli_compress COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_cli_compress.sh
  $<TARGET_FILE:btf> ${BTF_TEST_TMP}/cli_compress)
set_tests_properties(cli_compress PROPERTIES LABELS cli TIMEOUT 900)
# Issue 14's hostile inputs through the CLI (docs/robustness.md).
add_test(NAME hostile_inputs COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_hostile_inputs.sh
  $<TARGET_FILE:btf> ${PROJECT_SOURCE_DIR} ${BTF_TEST_TMP}/hostile_inputs
  $<$<TARGET_EXISTS:btf-demo>:$<TARGET_FILE:btf-demo>>)
set_tests_properties(hostile_inputs PROPERTIES LABELS cli TIMEOUT 300)
# The API reference (cmake/BtfkitDocs.cmake) builds and covers every public header.
if(DOXYGEN_FOUND)
  add_test(NAME docs COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_docs.sh ${DOXYGEN_EXECUTABLE}
    ${PROJECT_BINARY_DIR}/docs/Doxyfile ${BTF_TEST_TMP}/docs ${BTF_DOC_HEADERS})
  set_tests_properties(docs PROPERTIES LABELS docs TIMEOUT 120)
endif()
# docs/architecture.md's rules: concept folders, no include or call cycle, the
# tools, the demo and tests/consumer on public headers only.
add_test(NAME layering COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_layering.sh ${PROJECT_SOURCE_DIR}
  $<TARGET_FILE:btf_fit>)
set_tests_properties(layering PROPERTIES LABELS layering TIMEOUT 60)
# The sources follow .clang-format (skipped where clang-format is missing).
add_test(NAME format COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_format.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(format PROPERTIES LABELS format TIMEOUT 120 SKIP_RETURN_CODE 77)

# ---- meshes from files (issue 16: demo_mesh_import, btf-demo --mesh) ----
if(BTF_BUILD_VULKAN)
  # The importer on tests/data/meshes (no GPU).
  btf_add_test(mesh_import)
  target_link_libraries(test_mesh_import PRIVATE btf_demo_support)
  target_compile_definitions(test_mesh_import PRIVATE BTF_DEMO_EXE="$<TARGET_FILE:btf-demo>")
  add_dependencies(test_mesh_import btf-demo)
endif()
if(BTF_BUILD_VULKAN)
  # Goldens on the cushion (glTF with/without tangents, OBJ), the mirrored-UV
  # twin against the mirror image, btf-demo --mesh; validation layer on.
  btf_add_test(vk_mesh TIMEOUT 180)
  target_link_libraries(test_vk_mesh PRIVATE btf_vk btf_demo_support)
  target_compile_definitions(test_vk_mesh PRIVATE
    BTF_GOLDEN_DIR="${CMAKE_CURRENT_SOURCE_DIR}/golden" BTF_DEMO_EXE="$<TARGET_FILE:btf-demo>")
  add_dependencies(test_vk_mesh btf-demo)
endif()
if(BTF_BUILD_VULKAN)
  # demo/minimal-engine built against an install in a temporary prefix, run
  # offscreen under the validation layer, its pixels checked.
  add_test(NAME minimal_engine COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_minimal_engine.sh
    ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${BTF_TEST_TMP}/minimal_engine
    ${CMAKE_COMMAND} ${CMAKE_C_COMPILER})
  set_tests_properties(minimal_engine PROPERTIES LABELS consumer TIMEOUT 300 SKIP_RETURN_CODE 77)
endif()
# btf-view under Xvfb (started by the test) with the validation layer: a
# scripted run against tests/golden/view, the close step, SIGINT, no display.
if(TARGET btf-view)
  btf_add_test(vk_view TIMEOUT 600)
  target_link_libraries(test_vk_view PRIVATE btf_vk btf_demo_support)
  target_compile_definitions(test_vk_view PRIVATE BTF_VIEW_EXE="$<TARGET_FILE:btf-view>"
    BTF_GOLDEN_DIR="${CMAKE_CURRENT_SOURCE_DIR}/golden")
  # The window manager's close button, sent through Xlib (libx11-dev).
  find_package(X11 REQUIRED)
  target_link_libraries(test_vk_view PRIVATE X11::X11)
  add_dependencies(test_vk_view btf-view btf)
endif()
