# The API reference: Doxygen over the public headers and docs/*.md, into
# <build>/docs/api/html (docs/api.md). Optional: without doxygen the `docs`
# target only says how to get it, and the rest of the build is unaffected.
option(BTF_BUILD_DOCS "Build the API reference with the default target (needs doxygen)" OFF)

find_package(Doxygen QUIET)
set(BTF_DOCS_OUTPUT ${PROJECT_BINARY_DIR}/docs/api)
if(DOXYGEN_FOUND)
  file(GLOB btf_doc_headers CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/fit/include/btf/*.h)
  file(GLOB btf_doc_pages CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/docs/*.md)
  if(TARGET btf_vk)
    list(APPEND btf_doc_headers ${PROJECT_SOURCE_DIR}/lib/include/btf_vk.h)
  endif()
  set(BTF_DOC_HEADERS ${btf_doc_headers}) # for tests/test_docs.sh
  set(btf_doc_inputs ${PROJECT_SOURCE_DIR}/README.md ${btf_doc_headers} ${btf_doc_pages})
  list(JOIN btf_doc_inputs " " BTF_DOCS_INPUT)
  set(BTF_DOCS_FILTER ${PROJECT_SOURCE_DIR}/docs/doxygen-filter.sh)
  configure_file(${PROJECT_SOURCE_DIR}/docs/Doxyfile.in ${PROJECT_BINARY_DIR}/docs/Doxyfile @ONLY)
  set(btf_docs_all)
  if(BTF_BUILD_DOCS)
    set(btf_docs_all ALL)
  endif()
  add_custom_command(OUTPUT ${BTF_DOCS_OUTPUT}/html/index.html
    COMMAND ${CMAKE_COMMAND} -E make_directory ${BTF_DOCS_OUTPUT}
    COMMAND ${DOXYGEN_EXECUTABLE} ${PROJECT_BINARY_DIR}/docs/Doxyfile
    DEPENDS ${btf_doc_inputs} ${PROJECT_BINARY_DIR}/docs/Doxyfile ${BTF_DOCS_FILTER}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    COMMENT "Doxygen: API reference in ${BTF_DOCS_OUTPUT}/html"
    VERBATIM)
  add_custom_target(docs ${btf_docs_all} DEPENDS ${BTF_DOCS_OUTPUT}/html/index.html)
  # Installed when it has been built (`cmake --build B --target docs` first).
  install(DIRECTORY ${BTF_DOCS_OUTPUT}/html/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/api
    COMPONENT docs OPTIONAL)
else()
  message(STATUS "Doxygen not found: the API reference (target 'docs') is skipped "
    "(apt-get install doxygen)")
  add_custom_target(docs
    COMMAND ${CMAKE_COMMAND} -E echo
      "docs: skipped, doxygen is not installed (apt-get install doxygen, then re-run cmake)"
    VERBATIM)
endif()
