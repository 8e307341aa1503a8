#include "host/io/channel_png.h"

#include <png.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csetjmp>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <system_error>

#include "host/core/input_error.h"

namespace tierflow {

namespace {

// libpng reports errors by longjmp: the functions between setjmp and libpng hold only plain
// pointers and a fixed message buffer, so no destructor is skipped.
struct PngErrorSink {
    char message[256] = "unknown libpng error";
};

extern "C" void onChannelPngError(png_structp png, png_const_charp message) {
    auto *sink = static_cast<PngErrorSink *>(png_get_error_ptr(png));
    std::snprintf(sink->message, sizeof sink->message, "%s", message);
    png_longjmp(png, 1);
}

extern "C" void onChannelPngWarning(png_structp, png_const_charp) {}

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

struct EncodeJob {
    std::FILE *stream = nullptr;
    PngErrorSink errors;
    uint32_t width = 0, height = 0;
    int channels = 1, bitDepth = 8;
    const uint8_t *pixels = nullptr;
};

bool encode(EncodeJob &job) {
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &job.errors, onChannelPngError,
                                              onChannelPngWarning);
    if (!png) return false;
    png_infop info = png_create_info_struct(png);
    if (!info) {
        png_destroy_write_struct(&png, nullptr);
        return false;
    }
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        return false;
    }
    png_init_io(png, job.stream);
    png_set_IHDR(png, info, job.width, job.height, job.bitDepth,
                 job.channels == 1 ? PNG_COLOR_TYPE_GRAY : PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    const size_t rowBytes = size_t(job.width) * job.channels * (job.bitDepth / 8);
    for (uint32_t y = 0; y < job.height; ++y) png_write_row(png, job.pixels + size_t(y) * rowBytes);
    png_write_end(png, nullptr);
    png_destroy_write_struct(&png, &info);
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
    job.png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &job.errors, onChannelPngError, onChannelPngWarning);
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

void writeChannelPng(const ChannelPng &image, const std::filesystem::path &file) {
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
    // Beside the target: rename is atomic only within one file system.
    std::filesystem::path temporary = file;
    temporary += ".tmp-" + std::to_string(::getpid());
    EncodeJob job;
    job.width = uint32_t(image.width), job.height = uint32_t(image.height);
    job.channels = image.channels, job.bitDepth = image.bitDepth;
    job.pixels = pixels.data();
    job.stream = std::fopen(temporary.c_str(), "wb");
    if (!job.stream) throw InputError(file.string() + ": cannot write PNG: " + std::strerror(errno));
    const bool encoded = encode(job);
    const bool closed = std::fclose(job.stream) == 0;
    std::error_code ignored;
    if (!encoded || !closed) {
        std::filesystem::remove(temporary, ignored);
        throw InputError(file.string() + ": cannot write PNG: " + (encoded ? "write failed" : job.errors.message));
    }
    std::error_code renameError;
    std::filesystem::rename(temporary, file, renameError);
    if (renameError) {
        std::filesystem::remove(temporary, ignored);
        throw InputError(file.string() + ": cannot write PNG: " + renameError.message());
    }
}

}  // namespace tierflow
