#pragma once
// An RGBA float image, premultiplied alpha, row 0 at the top, and how far two images are apart.
// Its files are host/io/image_io.h.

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

/// How far two images of the same size are apart, over all four premultiplied channels of every
/// pixel (each channel value counts once, so alpha weighs as much as a colour).
struct ImageDifference {
    double maxAbs = 0.0;  ///< largest |a - b| of one channel value; infinity where either is NaN
    double rms = 0.0;     ///< root mean square of a - b over the 4 * pixels channel values
};
/// Throws std::invalid_argument when the sizes differ (a caller's mistake, not an input's).
ImageDifference imageDifference(const RgbaImage &a, const RgbaImage &b);

}  // namespace tierflow
