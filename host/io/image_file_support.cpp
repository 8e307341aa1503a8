#include "host/io/image_file_support.h"

#include <algorithm>
#include <csetjmp>

namespace tierflow {

namespace {

extern "C" void onPngError(png_structp png, png_const_charp message) {
    auto *sink = static_cast<PngErrorSink *>(png_get_error_ptr(png));
    std::snprintf(sink->message, sizeof sink->message, "%s", message);
    png_longjmp(png, 1);
}

extern "C" void onPngWarning(png_structp, png_const_charp) {}  // warnings are not failures

int colorType(int channels) {
    switch (channels) {
    case 1: return PNG_COLOR_TYPE_GRAY;
    case 3: return PNG_COLOR_TYPE_RGB;
    default: return PNG_COLOR_TYPE_RGB_ALPHA;
    }
}

bool encodeRows(std::FILE *stream, const PngPixels &pixels, PngErrorSink &errors) {
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &errors, onPngError, onPngWarning);
    if (png == nullptr) return false;
    png_infop info = png_create_info_struct(png);
    if (info == nullptr) {
        png_destroy_write_struct(&png, nullptr);
        return false;
    }
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        return false;
    }
    png_init_io(png, stream);
    // No gAMA/sRGB chunk: the values are whatever the transfer function (or the image command)
    // produced, and a colour space chunk would make viewers and libpng's simplified reader convert them.
    png_set_IHDR(png, info, pixels.width, pixels.height, pixels.bitDepth, colorType(pixels.channels),
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    const size_t rowBytes = size_t(pixels.width) * size_t(pixels.channels) * size_t(pixels.bitDepth / 8);
    for (uint32_t y = 0; y < pixels.height; ++y) png_write_row(png, pixels.rows + size_t(y) * rowBytes);
    png_write_end(png, nullptr);
    png_destroy_write_struct(&png, &info);
    return true;
}

}  // namespace

png_structp createPngReader(PngErrorSink &errors) {
    return png_create_read_struct(PNG_LIBPNG_VER_STRING, &errors, onPngError, onPngWarning);
}

bool encodePng(std::FILE *stream, const PngPixels &pixels, std::string &error) {
    PngErrorSink errors;
    if (encodeRows(stream, pixels, errors)) return true;
    error = errors.message;
    return false;
}

}  // namespace tierflow
