# Script mode: INPUT (tools/view/page.html), OUTPUT (header). The page becomes
#   namespace tierflow::view { inline constexpr std::string_view kPageHtml = R"tfpage(...)tfpage"; }
file(READ ${INPUT} page)
string(FIND "${page}" ")tfpage\"" clash)
if(NOT clash EQUAL -1)
  message(FATAL_ERROR "${INPUT} contains the raw-string delimiter )tfpage\"")
endif()
file(WRITE ${OUTPUT} "// Generated from ${INPUT}; do not edit.\n#pragma once\n#include <string_view>\n"
  "namespace tierflow::view {\ninline constexpr std::string_view kPageHtml = R\"tfpage(${page})tfpage\";\n}\n")
