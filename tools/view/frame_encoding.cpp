#include "tools/view/frame_encoding.h"

#include <turbojpeg.h>

#include <memory>
#include <stdexcept>
#include <string>

#include "host/io/image_io.h"

namespace tierflow::view {

std::vector<uint8_t> encodeJpeg(const EncodedImage &image, int quality) {
    if (image.encoding != PixelEncoding::Rgba8) throw std::invalid_argument("encodeJpeg needs 8-bit RGBA pixels");
    const size_t pixels = size_t(image.width) * size_t(image.height);
    std::vector<uint8_t> rgb(3 * pixels);
    for (size_t i = 0; i < pixels; ++i) {
        const unsigned alpha = image.bytes[4 * i + 3];
        for (size_t c = 0; c < 3; ++c) rgb[3 * i + c] = uint8_t((image.bytes[4 * i + c] * alpha + 127) / 255);
    }
    const std::unique_ptr<void, int (*)(tjhandle)> compressor(tjInitCompress(), tjDestroy);
    if (!compressor) throw std::runtime_error("cannot start the JPEG encoder");
    unsigned char *jpeg = nullptr;
    unsigned long size = 0;
    const int failed = tjCompress2(compressor.get(), rgb.data(), image.width, 0, image.height, TJPF_RGB, &jpeg,
                                   &size, TJSAMP_420, quality, TJFLAG_FASTDCT);
    if (failed) {
        const std::string problem = tjGetErrorStr2(compressor.get());
        tjFree(jpeg);
        throw std::runtime_error("JPEG encoding failed: " + problem);
    }
    std::vector<uint8_t> bytes(jpeg, jpeg + size);
    tjFree(jpeg);
    return bytes;
}

std::vector<uint8_t> encodePng(const EncodedImage &image) { return encodePngBytes(image); }

}  // namespace tierflow::view
