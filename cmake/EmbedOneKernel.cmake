# Script mode: INPUT (a .cl file), OUTPUT (header), NAME (identifier).
file(READ ${INPUT} source)
# A raw string literal keeps the source readable in the header; the delimiter cannot occur in OpenCL C.
string(FIND "${source}" ")tfcl\"" clash)
if(NOT clash EQUAL -1)
  message(FATAL_ERROR "${INPUT} contains the raw-string delimiter )tfcl\"")
endif()
file(WRITE ${OUTPUT} "// Generated from ${INPUT}; do not edit.\n#pragma once\n#include <string_view>\n"
  "namespace tierflow::cl_source {\ninline constexpr std::string_view ${NAME} = R\"tfcl(${source})tfcl\";\n}\n")
