#pragma once
// RGBA image files: PNG (8-bit) and OpenEXR (half float), written atomically.

#include "host/core/image.h"

#include <cstdint>
#include <filesystem>
#include <vector>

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
/// The same files from pixels already in the file's format (a renderer's renderEncoded): .png
/// takes PixelEncoding::Rgba8, .exr takes Half; the other is an InputError naming the file.
void writeImage(const EncodedImage &image, const std::filesystem::path &file, OutputBatch *batch = nullptr);

/// The bytes of the PNG file writeImage writes for Rgba8 pixels, in memory (`tierflow view`'s
/// still frames go over HTTP); InputError for other pixels.
std::vector<uint8_t> encodePngBytes(const EncodedImage &image);

/// The host's conversions, which writePng and writeExr apply and the device's
/// (cl/image_encode.cl) reproduce bit for bit: Rgba8 divides the colour by alpha (clamped to
/// [0, 1]; NaN or infinite alpha as 0, an alpha-0 pixel as 0,0,0,0), then each channel is 0
/// below or at 0 (and for NaN), 255 at or above 1, else round(v * 255); Half is OpenEXR's
/// float-to-half (round to nearest even, NaN kept as NaN).
EncodedImage encodeImage(const RgbaImage &image, PixelEncoding encoding);
/// Readers, used by tests to check what was written.
RgbaImage readPng(const std::filesystem::path &file);  ///< returns premultiplied values
RgbaImage readExr(const std::filesystem::path &file);

}  // namespace tierflow
