#pragma once
// What the image writers of host/io share: one libpng encoder (image_io.cpp writes RGBA renders,
// channel_png.cpp gray or RGB channels at 8 or 16 bits); both write through host/io/atomic_file.h,
// so a file appears complete or not at all. Internal to host/io.

#include <png.h>

#include "host/io/atomic_file.h"

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

namespace tierflow {

struct PngPixels {
    uint32_t width = 0, height = 0;
    int channels = 4;  ///< 1 gray, 3 RGB, 4 RGBA (straight alpha)
    int bitDepth = 8;  ///< 8 or 16 (16-bit samples big-endian, as PNG stores them)
    const uint8_t *rows = nullptr;  ///< height rows of width * channels * bitDepth / 8 bytes, row 0 at the top
};

// libpng reports errors by longjmp. Jumping over C++ frames would skip destructors, so the
// functions between setjmp and libpng hold only plain pointers and this fixed message buffer.
struct PngErrorSink {
    char message[256] = "unknown libpng error";
};

/// A libpng read struct whose errors land in `errors` (and jump to the caller's setjmp) and
/// whose warnings are ignored; null when out of memory.
png_structp createPngReader(PngErrorSink &errors);

/// Encodes `pixels` into the open `stream`; on a libpng error returns false with its message in
/// `error`. The caller closes the stream (fclose flushes, so a full disk may only show up there).
bool encodePng(std::FILE *stream, const PngPixels &pixels, std::string &error);

}  // namespace tierflow
