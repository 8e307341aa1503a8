#include "host/io/image_io.h"

#include "host/core/input_error.h"
#include "host/io/image_file_support.h"

#include <ImfArray.h>
#include <ImfRgbaFile.h>
#include <png.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <functional>
#include <string>
#include <system_error>

namespace tierflow {

namespace {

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

std::vector<uint8_t> toRgba8(const RgbaImage &image) {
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
    return bytes;
}

void writePngFile(int width, int height, const std::vector<uint8_t> &bytes, const std::filesystem::path &path) {
    std::FILE *stream = std::fopen(path.c_str(), "wb");
    if (stream == nullptr)
        throw std::system_error(errno, std::generic_category(), "cannot create " + path.filename().string());
    PngPixels pixels;
    pixels.width = uint32_t(width);
    pixels.height = uint32_t(height);
    pixels.channels = 4;
    pixels.rows = const_cast<uint8_t *>(bytes.data());
    std::string problem;
    const bool encoded = encodePng(stream, pixels, problem);
    // fclose flushes, so a full disk may only show up here.
    const bool closed = std::fclose(stream) == 0;
    if (!encoded)
        throw std::runtime_error(problem);
    if (!closed)
        throw std::system_error(errno, std::generic_category(), "cannot finish " + path.filename().string());
}

/// open_memstream gives encodePng the FILE* it writes to, so memory and files share one encoder.
std::vector<uint8_t> pngBytes(int width, int height, const std::vector<uint8_t> &bytes) {
    char *buffer = nullptr;
    size_t size = 0;
    std::FILE *stream = open_memstream(&buffer, &size);
    if (stream == nullptr) throw std::system_error(errno, std::generic_category(), "cannot open a PNG buffer");
    PngPixels pixels;
    pixels.width = uint32_t(width);
    pixels.height = uint32_t(height);
    pixels.channels = 4;
    pixels.rows = bytes.data();
    std::string problem;
    const bool encoded = encodePng(stream, pixels, problem);
    std::fclose(stream);  // sets buffer and size
    std::vector<uint8_t> result(buffer, buffer + (encoded ? size : 0));
    std::free(buffer);
    if (!encoded) throw std::runtime_error(problem);
    return result;
}

// ---- EXR -------------------------------------------------------------------------------------

std::vector<Imf::Rgba> toHalves(const RgbaImage &image) {
    // OpenEXR's own convention is premultiplied alpha, which is what the image holds.
    std::vector<Imf::Rgba> halves(image.pixels.size());
    for (size_t i = 0; i < image.pixels.size(); ++i) {
        const glm::vec4 &pixel = image.pixels[i];
        halves[i] = Imf::Rgba(pixel.r, pixel.g, pixel.b, pixel.a);
    }
    return halves;
}

void writeExrFile(int width, int height, const Imf::Rgba *halves, const std::filesystem::path &path) {
    Imf::RgbaOutputFile output(path.c_str(), width, height, Imf::WRITE_RGBA);
    output.setFrameBuffer(halves, 1, size_t(width));
    output.writePixels(height);
}

void requireWritable(const EncodedImage &image, const std::filesystem::path &file) {
    if (image.width <= 0 || image.height <= 0)
        throw InputError(file.string() + ": cannot write an empty image (" + std::to_string(image.width) + "x" +
                         std::to_string(image.height) + ")");
    if (image.bytes.size() != size_t(image.width) * size_t(image.height) * bytesPerPixel(image.encoding))
        throw InputError(file.string() + ": image has " + std::to_string(image.bytes.size()) + " bytes, expected " +
                         std::to_string(image.width) + "x" + std::to_string(image.height) + " pixels of " +
                         std::to_string(bytesPerPixel(image.encoding)));
}

std::string lowercaseExtension(const std::filesystem::path &file) {
    std::string extension = file.extension().string();
    std::transform(extension.begin(), extension.end(), extension.begin(),
                   [](unsigned char c) { return char(std::tolower(c)); });
    return extension;
}

}  // namespace

void writePng(const RgbaImage &image, const std::filesystem::path &file, OutputBatch *batch) {
    requireWritable(image, file);
    const std::vector<uint8_t> bytes = toRgba8(image);
    writeAtomically(file, "cannot write PNG image",
                    [&](const std::filesystem::path &path) { writePngFile(image.width, image.height, bytes, path); }, batch);
}

void writeExr(const RgbaImage &image, const std::filesystem::path &file, OutputBatch *batch) {
    requireWritable(image, file);
    const std::vector<Imf::Rgba> halves = toHalves(image);
    writeAtomically(file, "cannot write EXR image",
                    [&](const std::filesystem::path &path) { writeExrFile(image.width, image.height, halves.data(), path); },
                    batch);
}

void writeImage(const RgbaImage &image, const std::filesystem::path &file, OutputBatch *batch) {
    const std::string extension = lowercaseExtension(file);
    if (extension == ".png")
        writePng(image, file, batch);
    else if (extension == ".exr")
        writeExr(image, file, batch);
    else
        throw InputError(file.string() + ": unknown image extension '" + file.extension().string() +
                         "' (expected .png or .exr)");
}

void writeImage(const EncodedImage &image, const std::filesystem::path &file, OutputBatch *batch) {
    const std::string extension = lowercaseExtension(file);
    const PixelEncoding wanted = extension == ".png" ? PixelEncoding::Rgba8 : PixelEncoding::Half;
    if (extension != ".png" && extension != ".exr")
        throw InputError(file.string() + ": unknown image extension '" + file.extension().string() +
                         "' (expected .png or .exr)");
    if (image.encoding != wanted)
        throw InputError(file.string() + ": writeImage got " +
                         (image.encoding == PixelEncoding::Rgba8 ? "8-bit RGBA" : "half-float") + " pixels for a " +
                         extension + " file");
    requireWritable(image, file);
    if (wanted == PixelEncoding::Rgba8) {
        writeAtomically(file, "cannot write PNG image",
                        [&](const std::filesystem::path &path) { writePngFile(image.width, image.height, image.bytes, path); },
                        batch);
        return;
    }
    // Imf::Rgba is four halves, which is what the bytes hold.
    static_assert(sizeof(Imf::Rgba) == 8);
    std::vector<Imf::Rgba> halves(size_t(image.width) * size_t(image.height));
    std::memcpy(halves.data(), image.bytes.data(), image.bytes.size());
    writeAtomically(file, "cannot write EXR image",
                    [&](const std::filesystem::path &path) { writeExrFile(image.width, image.height, halves.data(), path); },
                    batch);
}

EncodedImage encodeImage(const RgbaImage &image, PixelEncoding encoding) {
    EncodedImage encoded;
    encoded.width = image.width;
    encoded.height = image.height;
    encoded.encoding = encoding;
    if (encoding == PixelEncoding::Rgba8) {
        encoded.bytes = toRgba8(image);
    } else {
        const std::vector<Imf::Rgba> halves = toHalves(image);
        encoded.bytes.resize(halves.size() * sizeof(Imf::Rgba));
        std::memcpy(encoded.bytes.data(), halves.data(), encoded.bytes.size());
    }
    return encoded;
}

std::vector<uint8_t> encodePngBytes(const EncodedImage &image) {
    if (image.encoding != PixelEncoding::Rgba8)
        throw InputError("encodePngBytes needs 8-bit RGBA pixels, got half-float ones");
    return pngBytes(image.width, image.height, image.bytes);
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
