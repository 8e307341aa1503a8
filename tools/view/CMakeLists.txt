# `tierflow view` (tools/view/view_server.h): the server, its request checks, its image encoders
# and its page, a library of its own so that tests/test_view.cpp runs the server in-process.
# cpp-httplib (libcpp-httplib-dev; Debian builds it as a library, so its pkg-config flags must
# match the library's: OpenSSL, zlib and brotli on) and TurboJPEG (libturbojpeg0-dev).
find_package(PkgConfig REQUIRED)
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET GLOBAL libturbojpeg)

# The page, embedded as a header the way cl/ sources are (cmake/EmbedKernels.cmake), so that the
# binary serves it from memory and never reads a file to answer a request.
set(tierflow_view_page_header ${PROJECT_BINARY_DIR}/generated/tierflow/view/page.html.h)
add_custom_command(OUTPUT ${tierflow_view_page_header}
  COMMAND ${CMAKE_COMMAND} -DINPUT=${CMAKE_CURRENT_SOURCE_DIR}/page.html -DOUTPUT=${tierflow_view_page_header}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/EmbedPage.cmake
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/page.html ${CMAKE_CURRENT_SOURCE_DIR}/EmbedPage.cmake
  COMMENT "Embedding tools/view/page.html" VERBATIM)
add_custom_target(tierflow_view_page DEPENDS ${tierflow_view_page_header})

add_library(tierflow_view STATIC view_server.cpp view_state.cpp frame_encoding.cpp)
add_dependencies(tierflow_view tierflow_view_page)
target_include_directories(tierflow_view PUBLIC ${PROJECT_SOURCE_DIR} PRIVATE ${PROJECT_BINARY_DIR}/generated)
target_link_libraries(tierflow_view PUBLIC tierflow_lib nlohmann_json::nlohmann_json
                      PRIVATE PkgConfig::CPP_HTTPLIB PkgConfig::TURBOJPEG)
