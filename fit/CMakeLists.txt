# libbtf_fit: plain C, no Vulkan. One source file a module; list new ones here.
add_library(btf_fit
  src/common.c
  src/sampling.c
  src/interp.c
  src/reference.c
  src/dataset.c
  src/dataset_names.c
  src/dataset_manifest.c
  src/lp.c
  src/image.c
  src/image_png.c
  src/image_jpeg.c
  src/image_exr.c
  src/exr_util.c
  src/material.c
  src/material_file.c
  src/lafortune.c
  src/lm.c
  src/lm_batch.c
  src/lm_batch_avx2.c
  src/lm_batch_avx512.c
  src/remap.c
  src/linear_models.c
  src/fit_view.c
  src/synth.c
  src/synth_materials.c
  src/synth_render.c
  src/font5x7.c
)
target_include_directories(btf_fit PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(btf_fit
  PUBLIC Threads::Threads m
  PRIVATE PNG::PNG JPEG::JPEG OpenEXR::OpenEXRCore)
# CRC-32 of the material file's parts.
find_package(ZLIB REQUIRED)
target_link_libraries(btf_fit PRIVATE ZLIB::ZLIB)
target_compile_definitions(btf_fit PRIVATE _POSIX_C_SOURCE=200809L)
# The batched fitter's kernels: a portable copy (8-float vectors passed between
# inlined helpers: no ABI is crossed, so the psABI note is noise) and
# AVX2+FMA and AVX-512F+FMA copies chosen at run time (lm_batch.c).
set_source_files_properties(src/lm_batch.c PROPERTIES COMPILE_OPTIONS "-Wno-psabi")
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64|i.86")
  set_source_files_properties(src/lm_batch_avx2.c PROPERTIES
    COMPILE_OPTIONS "-mavx2;-mfma;-ffp-contract=fast")
  set_source_files_properties(src/lm_batch_avx512.c PROPERTIES
    COMPILE_OPTIONS "-mavx512f;-mfma;-ffp-contract=fast")
endif()

# The `btf` command. One file a subcommand; register it in tools/btf.c.
add_executable(btf
  tools/btf.c
  tools/cli.c
  tools/cmd_synth.c
  tools/cmd_info.c
  tools/info_material.c
  tools/cmd_fit.c
  tools/cmd_eval.c
  tools/cmd_bench.c
  tools/cmd_merge.c
)
target_link_libraries(btf PRIVATE btf_fit)
# cminpack is the baseline of `btf bench` only: linked into the tool, never
# into libbtf_fit (Debian libcminpack-dev).
find_path(CMINPACK_INCLUDE_DIR cminpack.h PATH_SUFFIXES cminpack-1 REQUIRED)
find_library(CMINPACK_LIBRARY NAMES cminpack REQUIRED)
target_include_directories(btf PRIVATE ${CMINPACK_INCLUDE_DIR})
target_link_libraries(btf PRIVATE ${CMINPACK_LIBRARY})
# The tools share libbtf_fit's internal helpers (temporary files, errors).
target_include_directories(btf PRIVATE src)
target_compile_definitions(btf PRIVATE _POSIX_C_SOURCE=200809L)
