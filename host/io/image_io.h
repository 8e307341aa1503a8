#pragma once
// RGBA image files: PNG (8-bit) and OpenEXR (half float), written atomically.

#include "host/core/image.h"

#include <filesystem>

namespace tierflow {

/// Writes by extension: .png (8-bit straight alpha, sRGB-agnostic values clamped to [0,1]) or
/// .exr (half-float premultiplied RGBA, the OpenEXR convention). The file appears complete or
/// not at all: it is written to a temporary name beside it and renamed. An unknown extension or
/// an unwritable place is an InputError naming the file.
void writeImage(const RgbaImage &image, const std::filesystem::path &file);
void writePng(const RgbaImage &image, const std::filesystem::path &file);
void writeExr(const RgbaImage &image, const std::filesystem::path &file);
/// Readers, used by tests to check what was written.
RgbaImage readPng(const std::filesystem::path &file);  ///< returns premultiplied values
RgbaImage readExr(const std::filesystem::path &file);

}  // namespace tierflow
