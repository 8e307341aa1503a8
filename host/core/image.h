#pragma once
// An RGBA float image, premultiplied alpha, row 0 at the top, and its writers.

#include <glm/glm.hpp>

#include <filesystem>
#include <vector>

namespace tierflow {

struct RgbaImage {
    int width = 0;
    int height = 0;
    std::vector<glm::vec4> pixels;  ///< premultiplied RGBA, row-major, row 0 at the top

    RgbaImage() = default;
    RgbaImage(int w, int h) : width(w), height(h), pixels(size_t(w) * size_t(h), glm::vec4(0.0f)) {}
    glm::vec4 &at(int x, int y) { return pixels[size_t(y) * width + x]; }
    const glm::vec4 &at(int x, int y) const { return pixels[size_t(y) * width + x]; }
};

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
