#include "host/io/image_io.h"

#include "host/core/input_error.h"

#include <ImfArray.h>
#include <ImfRgbaFile.h>
#include <png.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <csetjmp>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <functional>
#include <string>
#include <system_error>

namespace tierflow {

namespace {

std::string oneLine(std::string text) {
    std::replace(text.begin(), text.end(), '\n', ' ');
    return text;
}

/// Runs `writeTo(temporary)` and renames the result over `file`, so a reader never sees a
/// half-written image: a crash or error leaves at most the temporary, which is removed on errors.
void writeAtomically(const std::filesystem::path &file, const char *format,
                     const std::function<void(const std::filesystem::path &)> &writeTo) {
    // Beside the target, not in /tmp: rename is only atomic within one file system.
    std::filesystem::path temporary = file;
    temporary += ".tmp-" + std::to_string(::getpid());
    auto discard = [&temporary] {
        std::error_code ignored;
        std::filesystem::remove(temporary, ignored);
    };
    try {
        writeTo(temporary);
    } catch (const std::exception &error) {
        discard();
        throw InputError(file.string() + ": cannot write " + format + " image: " + oneLine(error.what()));
    }
    std::error_code renameError;
    std::filesystem::rename(temporary, file, renameError);
    if (renameError) {
        discard();
        throw InputError(file.string() + ": cannot write " + format + " image: " + renameError.message());
    }
}

void requireWritable(const RgbaImage &image, const std::filesystem::path &file) {
    if (image.width <= 0 || image.height <= 0)
        throw InputError(file.string() + ": cannot write an empty image (" + std::to_string(image.width) + "x" +
                         std::to_string(image.height) + ")");
    if (image.pixels.size() != size_t(image.width) * size_t(image.height))
        throw InputError(file.string() + ": image has " + std::to_string(image.pixels.size()) +
                         " pixels, expected " + std::to_string(image.width) + "x" + std::to_string(image.height));
}

uint8_t toByte(float value) {
    if (!(value > 0.0f))
        return 0;  // also maps NaN to 0
    if (value >= 1.0f)
        return 255;
    return uint8_t(std::lround(value * 255.0f));
}

// ---- PNG -------------------------------------------------------------------------------------
// libpng reports errors by longjmp. Jumping over C++ frames would skip destructors, so the
// functions between setjmp and libpng hold only plain pointers and a fixed message buffer.

struct PngJob {
    std::FILE *stream = nullptr;
    uint32_t width = 0;
    uint32_t height = 0;
    const uint8_t *rgba = nullptr;  ///< width * height * 4 bytes, row 0 at the top
    char message[256] = "unknown libpng error";
};

extern "C" void onPngError(png_structp png, png_const_charp message) {
    auto *job = static_cast<PngJob *>(png_get_error_ptr(png));
    std::snprintf(job->message, sizeof(job->message), "%s", message);
    png_longjmp(png, 1);
}

extern "C" void onPngWarning(png_structp, png_const_charp) {}  // warnings are not failures

bool encodePng(PngJob &job) {
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &job, onPngError, onPngWarning);
    if (png == nullptr)
        return false;
    png_infop info = png_create_info_struct(png);
    if (info == nullptr) {
        png_destroy_write_struct(&png, nullptr);
        return false;
    }
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        return false;
    }
    png_init_io(png, job.stream);
    // No gAMA/sRGB chunk: the values are whatever the transfer function produced, and a colour
    // space chunk would make viewers and libpng's simplified reader convert them.
    png_set_IHDR(png, info, job.width, job.height, 8, PNG_COLOR_TYPE_RGB_ALPHA, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    for (uint32_t y = 0; y < job.height; ++y)
        png_write_row(png, job.rgba + size_t(y) * job.width * 4);
    png_write_end(png, nullptr);
    png_destroy_write_struct(&png, &info);
    return true;
}

void writePngFile(const RgbaImage &image, const std::filesystem::path &path) {
    // PNG stores straight alpha; an alpha-0 pixel carries no colour, so it becomes 0,0,0,0.
    std::vector<uint8_t> bytes(image.pixels.size() * 4);
    for (size_t i = 0; i < image.pixels.size(); ++i) {
        const glm::vec4 &pixel = image.pixels[i];
        const float alpha = std::isfinite(pixel.a) ? std::clamp(pixel.a, 0.0f, 1.0f) : 0.0f;
        const glm::vec3 straight = alpha > 0.0f ? glm::vec3(pixel) / alpha : glm::vec3(0.0f);
        bytes[4 * i + 0] = toByte(straight.r);
        bytes[4 * i + 1] = toByte(straight.g);
        bytes[4 * i + 2] = toByte(straight.b);
        bytes[4 * i + 3] = toByte(alpha);
    }
    PngJob job;
    job.stream = std::fopen(path.c_str(), "wb");
    if (job.stream == nullptr)
        throw std::system_error(errno, std::generic_category(), "cannot create " + path.filename().string());
    job.width = uint32_t(image.width);
    job.height = uint32_t(image.height);
    job.rgba = bytes.data();
    const bool encoded = encodePng(job);
    // fclose flushes, so a full disk may only show up here.
    const bool closed = std::fclose(job.stream) == 0;
    if (!encoded)
        throw std::runtime_error(job.message);
    if (!closed)
        throw std::system_error(errno, std::generic_category(), "cannot finish " + path.filename().string());
}

// ---- EXR -------------------------------------------------------------------------------------

void writeExrFile(const RgbaImage &image, const std::filesystem::path &path) {
    // OpenEXR's own convention is premultiplied alpha, which is what the image holds.
    std::vector<Imf::Rgba> halves(image.pixels.size());
    for (size_t i = 0; i < image.pixels.size(); ++i) {
        const glm::vec4 &pixel = image.pixels[i];
        halves[i] = Imf::Rgba(pixel.r, pixel.g, pixel.b, pixel.a);
    }
    Imf::RgbaOutputFile output(path.c_str(), image.width, image.height, Imf::WRITE_RGBA);
    output.setFrameBuffer(halves.data(), 1, size_t(image.width));
    output.writePixels(image.height);
}

std::string lowercaseExtension(const std::filesystem::path &file) {
    std::string extension = file.extension().string();
    std::transform(extension.begin(), extension.end(), extension.begin(),
                   [](unsigned char c) { return char(std::tolower(c)); });
    return extension;
}

}  // namespace

void writePng(const RgbaImage &image, const std::filesystem::path &file) {
    requireWritable(image, file);
    writeAtomically(file, "PNG", [&image](const std::filesystem::path &path) { writePngFile(image, path); });
}

void writeExr(const RgbaImage &image, const std::filesystem::path &file) {
    requireWritable(image, file);
    writeAtomically(file, "EXR", [&image](const std::filesystem::path &path) { writeExrFile(image, path); });
}

void writeImage(const RgbaImage &image, const std::filesystem::path &file) {
    const std::string extension = lowercaseExtension(file);
    if (extension == ".png")
        writePng(image, file);
    else if (extension == ".exr")
        writeExr(image, file);
    else
        throw InputError(file.string() + ": unknown image extension '" + file.extension().string() +
                         "' (expected .png or .exr)");
}

RgbaImage readPng(const std::filesystem::path &file) {
    // The simplified API suffices here: readers only check what writePng wrote.
    png_image header{};
    header.version = PNG_IMAGE_VERSION;
    if (!png_image_begin_read_from_file(&header, file.c_str())) {
        const std::string message = header.message;
        png_image_free(&header);
        throw InputError(file.string() + ": cannot read PNG: " + message);
    }
    header.format = PNG_FORMAT_RGBA;
    std::vector<uint8_t> bytes(PNG_IMAGE_SIZE(header));
    if (!png_image_finish_read(&header, nullptr, bytes.data(), 0, nullptr)) {
        const std::string message = header.message;
        png_image_free(&header);
        throw InputError(file.string() + ": cannot read PNG: " + message);
    }
    RgbaImage image(int(header.width), int(header.height));
    for (size_t i = 0; i < image.pixels.size(); ++i) {
        const float alpha = bytes[4 * i + 3] / 255.0f;
        image.pixels[i] = glm::vec4(bytes[4 * i + 0] / 255.0f * alpha, bytes[4 * i + 1] / 255.0f * alpha,
                                    bytes[4 * i + 2] / 255.0f * alpha, alpha);
    }
    return image;
}

RgbaImage readExr(const std::filesystem::path &file) {
    try {
        Imf::RgbaInputFile input(file.c_str());
        const Imath::Box2i window = input.dataWindow();
        const int width = window.max.x - window.min.x + 1;
        const int height = window.max.y - window.min.y + 1;
        Imf::Array2D<Imf::Rgba> halves(height, width);
        // OpenEXR addresses the frame buffer by absolute pixel coordinates, hence the offset origin.
        input.setFrameBuffer(&halves[0][0] - window.min.x - ptrdiff_t(window.min.y) * width, 1, size_t(width));
        input.readPixels(window.min.y, window.max.y);
        RgbaImage image(width, height);
        for (int y = 0; y < height; ++y)
            for (int x = 0; x < width; ++x) {
                const Imf::Rgba &pixel = halves[y][x];
                image.at(x, y) = glm::vec4(float(pixel.r), float(pixel.g), float(pixel.b), float(pixel.a));
            }
        return image;
    } catch (const std::exception &error) {
        throw InputError(file.string() + ": cannot read EXR: " + oneLine(error.what()));
    }
}

}  // namespace tierflow
