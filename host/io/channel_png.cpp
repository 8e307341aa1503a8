#include "host/io/channel_png.h"

#include <png.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csetjmp>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <stdexcept>

#include "host/core/input_error.h"
#include "host/io/image_file_support.h"

namespace tierflow {

namespace {

// Between setjmp and libpng only plain pointers live (see PngErrorSink).
struct DecodeJob {
    std::FILE *stream = nullptr;
    PngErrorSink errors;
    uint32_t width = 0, height = 0;
    int channels = 0, bitDepth = 0;
    // Filled in two steps: the header, then the rows into `pixels` (allocated by the caller).
    uint8_t *pixels = nullptr;
    png_structp png = nullptr;
    png_infop info = nullptr;
};

bool decodeHeader(DecodeJob &job) {
    if (setjmp(png_jmpbuf(job.png))) return false;
    png_init_io(job.png, job.stream);
    png_read_info(job.png, job.info);
    const int colorType = png_get_color_type(job.png, job.info);
    const int depth = png_get_bit_depth(job.png, job.info);
    if (colorType == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(job.png);
    if (colorType == PNG_COLOR_TYPE_GRAY && depth < 8) png_set_expand_gray_1_2_4_to_8(job.png);
    if (colorType & PNG_COLOR_MASK_ALPHA) png_set_strip_alpha(job.png);
    png_read_update_info(job.png, job.info);
    job.width = png_get_image_width(job.png, job.info);
    job.height = png_get_image_height(job.png, job.info);
    job.channels = png_get_channels(job.png, job.info);
    job.bitDepth = png_get_bit_depth(job.png, job.info);
    return true;
}

bool decodeRows(DecodeJob &job, size_t rowBytes) {
    if (setjmp(png_jmpbuf(job.png))) return false;
    for (uint32_t y = 0; y < job.height; ++y) png_read_row(job.png, job.pixels + size_t(y) * rowBytes, nullptr);
    png_read_end(job.png, nullptr);
    return true;
}

}  // namespace

ChannelPng readChannelPng(const std::filesystem::path &file) {
    DecodeJob job;
    job.stream = std::fopen(file.c_str(), "rb");
    if (!job.stream) throw InputError(file.string() + ": cannot open: " + std::strerror(errno));
    uint8_t signature[8] = {};
    if (std::fread(signature, 1, 8, job.stream) != 8 || png_sig_cmp(signature, 0, 8) != 0) {
        std::fclose(job.stream);
        throw InputError(file.string() + ": not a PNG file");
    }
    job.png = createPngReader(job.errors);
    job.info = job.png ? png_create_info_struct(job.png) : nullptr;
    const auto fail = [&](const std::string &what) {
        png_destroy_read_struct(&job.png, &job.info, nullptr);
        std::fclose(job.stream);
        throw InputError(file.string() + ": cannot read PNG: " + what);
    };
    if (!job.png || !job.info) fail("out of memory");
    png_set_sig_bytes(job.png, 8);
    if (!decodeHeader(job)) fail(job.errors.message);
    if (job.width == 0 || job.height == 0 || size_t(job.width) * job.height > (size_t(1) << 28))
        fail("absurd size " + std::to_string(job.width) + "x" + std::to_string(job.height));
    const size_t rowBytes = size_t(job.width) * job.channels * (job.bitDepth / 8);
    std::vector<uint8_t> pixels(rowBytes * job.height);
    job.pixels = pixels.data();
    if (!decodeRows(job, rowBytes)) fail(job.errors.message);
    png_destroy_read_struct(&job.png, &job.info, nullptr);
    std::fclose(job.stream);

    ChannelPng image;
    image.width = int(job.width), image.height = int(job.height);
    image.channels = job.channels;
    image.bitDepth = job.bitDepth;
    image.planes.assign(size_t(job.channels), std::vector<double>(size_t(job.width) * job.height));
    const double scale = job.bitDepth == 16 ? 65535.0 : 255.0;
    const size_t samples = size_t(job.width) * job.height;
    for (size_t i = 0; i < samples; ++i)
        for (int c = 0; c < job.channels; ++c) {
            const size_t index = i * job.channels + c;
            const double sample = job.bitDepth == 16 ? double((pixels[2 * index] << 8) | pixels[2 * index + 1])
                                                     : double(pixels[index]);
            image.planes[c][i] = sample / scale;
        }
    return image;
}

void writeChannelPng(const ChannelPng &image, const std::filesystem::path &file, OutputBatch *batch) {
    if (image.width < 1 || image.height < 1 || (image.channels != 1 && image.channels != 3) ||
        (image.bitDepth != 8 && image.bitDepth != 16) || image.planes.size() != size_t(image.channels))
        throw InputError(file.string() + ": cannot write PNG: bad image description");
    const size_t samples = size_t(image.width) * image.height;
    for (const std::vector<double> &plane : image.planes)
        if (plane.size() != samples) throw InputError(file.string() + ": cannot write PNG: plane size mismatch");
    const int bytesPerSample = image.bitDepth / 8;
    std::vector<uint8_t> pixels(samples * image.channels * bytesPerSample);
    const double scale = image.bitDepth == 16 ? 65535.0 : 255.0;
    for (size_t i = 0; i < samples; ++i)
        for (int c = 0; c < image.channels; ++c) {
            const double value = image.planes[c][i];
            const unsigned sample = unsigned(std::lround(std::clamp(std::isfinite(value) ? value : 0.0, 0.0, 1.0) * scale));
            const size_t index = i * image.channels + c;
            if (bytesPerSample == 2) {
                pixels[2 * index] = uint8_t(sample >> 8);
                pixels[2 * index + 1] = uint8_t(sample & 0xff);
            } else {
                pixels[index] = uint8_t(sample);
            }
        }
    PngPixels rows;
    rows.width = uint32_t(image.width), rows.height = uint32_t(image.height);
    rows.channels = image.channels, rows.bitDepth = image.bitDepth;
    rows.rows = pixels.data();
    writeAtomically(file, "cannot write PNG", [&rows](const std::filesystem::path &path) {
        std::FILE *stream = std::fopen(path.c_str(), "wb");
        if (!stream) throw std::runtime_error(std::strerror(errno));
        std::string problem;
        const bool encoded = encodePng(stream, rows, problem);
        const bool closed = std::fclose(stream) == 0;
        if (!encoded || !closed) throw std::runtime_error(encoded ? "write failed" : problem);
    }, batch);
}

}  // namespace tierflow
