#pragma once
// What a VTK XML file (.vtu meshes, .vti volumes) claims about its raw appended data, checked
// against the file before VTK's reader sees it: each appended array's header (its byte count, or
// for zlib data its block count and block sizes) read at its offset and checked against the bytes
// that follow, and the decompressed size against what zlib can give from them (at most 1032:1).
// VTK allocates what these headers say before it inflates: the fuzz targets found a .vtu whose
// offset, one byte off, made it take 3.2 GB, and a .vti that asked for 4.3 GB (issue 14).

#include <filesystem>

namespace tierflow {

/// Throws InputError naming the file and the array on the first header that cannot be true.
void checkXmlAppendedData(const std::filesystem::path &file);

}  // namespace tierflow
