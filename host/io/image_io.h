#pragma once
// RGBA image files: PNG (8-bit) and OpenEXR (half float), written atomically.

#include "host/core/image.h"

#include <filesystem>

#include "host/io/atomic_file.h"

namespace tierflow {

/// Writes by extension: .png (8-bit straight alpha, sRGB-agnostic values clamped to [0,1]) or
/// .exr (half-float premultiplied RGBA, the OpenEXR convention). The file appears complete or
/// not at all: it is written to a temporary name beside it and renamed. An unknown extension or
/// an unwritable place is an InputError naming the file. With a batch, the rename waits for
/// batch->commit().
void writeImage(const RgbaImage &image, const std::filesystem::path &file, OutputBatch *batch = nullptr);
void writePng(const RgbaImage &image, const std::filesystem::path &file, OutputBatch *batch = nullptr);
void writeExr(const RgbaImage &image, const std::filesystem::path &file, OutputBatch *batch = nullptr);
/// Readers, used by tests to check what was written.
RgbaImage readPng(const std::filesystem::path &file);  ///< returns premultiplied values
RgbaImage readExr(const std::filesystem::path &file);

}  // namespace tierflow
