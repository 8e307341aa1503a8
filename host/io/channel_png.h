#pragma once
// PNG images as float channels in [0, 1], for image-processing commands (mumford-shah): 8- or
// 16-bit, gray or colour, kept at the file's bit depth. host/core/image.h's readers serve the renderer
// (8-bit premultiplied RGBA) and would round 16-bit data.

#include <filesystem>
#include <vector>

#include "host/io/atomic_file.h"

namespace tierflow {

struct ChannelPng {
    int width = 0, height = 0;
    int channels = 1;   ///< 1 (gray) or 3 (RGB)
    int bitDepth = 8;   ///< 8 or 16
    std::vector<std::vector<double>> planes;  ///< one per channel, row-major, row 0 at the top
};

/// Reads gray, gray+alpha, RGB or RGBA at 8 or 16 bits (palettes expand to RGB, alpha is dropped,
/// low bit depths expand to 8). Values are sample / (2^bits - 1); no gamma conversion. Throws
/// InputError naming the file when it is missing or not a PNG.
ChannelPng readChannelPng(const std::filesystem::path &file);

/// Writes the planes (1 or 3, values clamped to [0, 1]) at `bitDepth`, to a temporary name
/// beside the file and renamed (with a batch, by batch->commit()), so the file appears complete or
/// not at all.
void writeChannelPng(const ChannelPng &image, const std::filesystem::path &file, OutputBatch *batch = nullptr);

}  // namespace tierflow
