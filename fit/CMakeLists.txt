# libbtf_fit: plain C, no Vulkan. src/ holds one folder per concept, named
# after its public header in include/btf/ (docs/architecture.md); list new
# sources here.
add_library(btf_fit
  src/core/common.c
  src/core/linalg.c
  src/core/parallel.c
  src/core/exr_util.c
  src/image/image.c
  src/image/image_codec.c
  src/image/image_png.c
  src/image/image_jpeg.c
  src/image/image_exr.c
  src/sampling/sampling.c
  src/sampling/interp.c
  src/dataset/dataset.c
  src/dataset/dataset_names.c
  src/dataset/dataset_manifest.c
  src/dataset/dataset_lp.c
  src/dataset/dataset_ubo2014.c
  src/dataset/dataset_identity.c
  src/model/lafortune.c
  src/model/lafortune_lm.c
  src/model/lafortune_fit.c
  src/model/linear_models.c
  src/fit/lm_batch.c
  src/fit/lm_batch_avx2.c
  src/fit/lm_batch_avx512.c
  src/fit/lafortune_batch.c
  src/fit/remap.c
  src/fit/fit_view.c
  src/fit/fit_dataset.c
  src/material/material.c
  src/material/material_file.c
  src/reference/reference.c
  src/reference/metrics.c
  src/compress/compress_features.c
  src/compress/compress.c
  src/compress/compress_mip.c
  src/synth/synth.c
  src/synth/synth_materials.c
  src/synth/synth_render.c
)
target_include_directories(btf_fit
  PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:include>
  PRIVATE src)
target_link_libraries(btf_fit
  PUBLIC Threads::Threads m
  PRIVATE PNG::PNG JPEG::JPEG OpenEXR::OpenEXRCore)
# CRC-32 of the material file's parts.
find_package(ZLIB REQUIRED)
target_link_libraries(btf_fit PRIVATE ZLIB::ZLIB)
target_compile_definitions(btf_fit PRIVATE _POSIX_C_SOURCE=200809L)
# The batched fitter's kernels: a portable copy (8-float vectors passed between
# inlined helpers: no ABI is crossed, so the psABI note is noise) and
# AVX2+FMA and AVX-512F+FMA copies chosen at run time (fit/lm_batch.c).
set_source_files_properties(src/fit/lm_batch.c PROPERTIES COMPILE_OPTIONS "-Wno-psabi")
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64|i.86")
  set_source_files_properties(src/fit/lm_batch_avx2.c PROPERTIES
    COMPILE_OPTIONS "-mavx2;-mfma;-ffp-contract=fast")
  set_source_files_properties(src/fit/lm_batch_avx512.c PROPERTIES
    COMPILE_OPTIONS "-mavx512f;-mfma;-ffp-contract=fast")
endif()

# The 5x7 bitmap font the tools and btf-demo label their figures with: not
# part of the library.
add_library(btf_text STATIC tools/text/font5x7.c)
target_include_directories(btf_text PUBLIC tools)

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
  tools/cmd_compress.c
  tools/bench_codebooks.c
)
target_link_libraries(btf PRIVATE btf_fit btf_text)
# cminpack is the baseline of `btf bench` only: linked into the tool, never
# into libbtf_fit (Debian libcminpack-dev).
find_path(CMINPACK_INCLUDE_DIR cminpack.h PATH_SUFFIXES cminpack-1 REQUIRED)
find_library(CMINPACK_LIBRARY NAMES cminpack REQUIRED)
target_include_directories(btf PRIVATE ${CMINPACK_INCLUDE_DIR})
target_link_libraries(btf PRIVATE ${CMINPACK_LIBRARY})
# The tools see only the public headers, as any user of the library does.
target_compile_definitions(btf PRIVATE _POSIX_C_SOURCE=200809L)
