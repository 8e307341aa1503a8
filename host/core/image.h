#pragma once
// An RGBA float image, premultiplied alpha, row 0 at the top. Its files are host/io/image_io.h.

#include <glm/glm.hpp>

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

}  // namespace tierflow
