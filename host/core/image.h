#pragma once
// An RGBA float image, premultiplied alpha, row 0 at the top, and how far two images are apart.
// Its files are host/io/image_io.h.

#include <glm/glm.hpp>

#include <cstdint>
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

/// How an image leaves a renderer: as floats (RgbaImage), or already in a file's pixel format,
/// converted on the device (host/core/device_image.h) or by the host (host/io/image_io.h's
/// encodeImage, the reference), so that only 8 or 16 bits a channel cross the bus.
enum class PixelEncoding {
    Rgba8,  ///< PNG's: 4 bytes a pixel, straight alpha, clamped to [0, 1] and rounded
    Half,   ///< EXR's: 4 IEEE half floats a pixel (their bits, host byte order), premultiplied
};

struct EncodedImage {
    int width = 0;
    int height = 0;
    PixelEncoding encoding = PixelEncoding::Rgba8;
    std::vector<uint8_t> bytes;  ///< row-major, row 0 at the top; 4 or 8 bytes a pixel
};
/// Bytes a pixel of `encoding`.
inline size_t bytesPerPixel(PixelEncoding encoding) { return encoding == PixelEncoding::Rgba8 ? 4 : 8; }

/// How far two images of the same size are apart, over all four premultiplied channels of every
/// pixel (each channel value counts once, so alpha weighs as much as a colour).
struct ImageDifference {
    double maxAbs = 0.0;  ///< largest |a - b| of one channel value; infinity where either is NaN
    double rms = 0.0;     ///< root mean square of a - b over the 4 * pixels channel values
};
/// Throws std::invalid_argument when the sizes differ (a caller's mistake, not an input's).
ImageDifference imageDifference(const RgbaImage &a, const RgbaImage &b);

}  // namespace tierflow
