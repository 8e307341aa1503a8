// The helpers every volume reader in host/io shares: see volume_format_support.h.

#include "host/io/volume_format_support.h"

#include "host/core/host_memory.h"

#include "host/core/input_error.h"

#include <vtkDataArray.h>
#include <vtkImageData.h>
#include <vtkPointData.h>
#include <vtkType.h>

#include <fcntl.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

namespace tierflow::volume_format {

// ---------------------------------------------------------------------------------------------
// Errors, files, text

[[noreturn]] void fail(const fs::path &file, const std::string &what) {
    throw InputError(file.string() + ": " + what);
}

std::string lowercase(std::string text) {
    std::transform(text.begin(), text.end(), text.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    return text;
}

std::string_view trim(std::string_view text) {
    const auto isSpace = [](char c) { return std::isspace(static_cast<unsigned char>(c)) != 0; };
    while (!text.empty() && isSpace(text.front())) text.remove_prefix(1);
    while (!text.empty() && isSpace(text.back())) text.remove_suffix(1);
    return text;
}

std::vector<std::string> splitWords(std::string_view text) {
    std::vector<std::string> words;
    std::istringstream stream{std::string(text)};
    for (std::string word; stream >> word;) words.push_back(word);
    return words;
}

/// Header text is untrusted: quote at most a short, printable excerpt of it in messages.
std::string excerpt(std::string_view text) {
    std::string shown;
    for (char c : text.substr(0, 40)) shown += std::isprint(static_cast<unsigned char>(c)) ? c : '?';
    if (text.size() > 40) shown += "...";
    return "'" + shown + "'";
}

namespace {

/// The whole of `text` (trimmed, a leading '+' allowed) as a T, else nothing.
template <typename T> std::optional<T> parseWhole(std::string_view text) {
    text = trim(text);
    if (!text.empty() && text.front() == '+') text.remove_prefix(1);
    T value{};
    const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (error != std::errc() || end != text.data() + text.size() || text.empty()) return std::nullopt;
    return value;
}

}  // namespace

std::optional<int64_t> parseInteger(std::string_view text) { return parseWhole<int64_t>(text); }

std::optional<double> parseNumber(std::string_view text) { return parseWhole<double>(text); }

namespace {

/// Size of a regular, readable file, or an explanation of why it is not one.
std::optional<uintmax_t> regularFileSize(const fs::path &file, std::string &why) {
    std::error_code error;
    const fs::file_status status = fs::status(file, error);
    if (error || !fs::exists(status)) {
        why = "no such file";
        return std::nullopt;
    }
    if (fs::is_directory(status)) {
        why = "is a directory";
        return std::nullopt;
    }
    // Devices and pipes have no size to check a header against (and /dev/zero never ends).
    if (!fs::is_regular_file(status)) {
        why = "not a regular file";
        return std::nullopt;
    }
    std::ifstream probe(file, std::ios::binary);
    if (!probe) {
        why = std::string("cannot open: ") + std::strerror(errno);
        return std::nullopt;
    }
    const uintmax_t size = fs::file_size(file, error);
    if (error) {
        why = "cannot read its size: " + error.message();
        return std::nullopt;
    }
    return size;
}

}  // namespace

uintmax_t requireRegularFile(const fs::path &file) {
    std::string why;
    const auto size = regularFileSize(file, why);
    if (!size) fail(file, "cannot read: " + why);
    return *size;
}

/// A data file named by a header: errors name the header, which is what the user passed.
uintmax_t requireDataFile(const fs::path &header, const fs::path &dataFile) {
    std::string why;
    const auto size = regularFileSize(dataFile, why);
    if (!size) fail(header, "data file " + dataFile.string() + " cannot be read: " + why);
    return *size;
}

std::vector<unsigned char> readBytes(const fs::path &file, uintmax_t offset, size_t count) {
    std::ifstream stream(file, std::ios::binary);
    std::vector<unsigned char> bytes(count);
    stream.seekg(std::streamoff(offset));
    stream.read(reinterpret_cast<char *>(bytes.data()), std::streamsize(count));
    if (!stream || size_t(stream.gcount()) != count)
        fail(file, "read failed: expected " + std::to_string(count) + " bytes at offset " + std::to_string(offset));
    return bytes;
}
// ---------------------------------------------------------------------------------------------
// The grid a header promises, and the checks every reader shares

/// Dimensions as a header states them (any count up to 3, missing ones are 1).
std::array<int, 3> checkDims(const fs::path &file, const std::vector<int64_t> &sizes) {
    std::string stated;
    for (size_t axis = 0; axis < sizes.size(); ++axis) {
        if (axis > 0) stated += 'x';
        stated += std::to_string(sizes[axis]);
    }
    for (size_t axis = 0; axis < sizes.size(); ++axis)
        if (sizes[axis] < 1)
            fail(file, "header says " + stated + ": dimension " + std::to_string(axis) + " is " +
                           std::to_string(sizes[axis]) + ", must be >= 1");
    // Double cannot overflow here and is exact far beyond 2^31.
    double product = 1.0;
    for (int64_t size : sizes) product *= double(size);
    if (product > double(maxVoxels))
        fail(file, "header says " + stated + " voxels, more than the limit of 2^31");
    std::array<int, 3> dims{1, 1, 1};
    for (size_t axis = 0; axis < sizes.size(); ++axis) dims[axis] = int(sizes[axis]);
    return dims;
}

void checkSpacingAndOrigin(const fs::path &file, const Grid &grid) {
    for (int axis = 0; axis < 3; ++axis) {
        if (!std::isfinite(grid.spacing[axis]) || grid.spacing[axis] <= 0.0) {
            std::ostringstream message;
            message << "spacing on axis " << axis << " is " << grid.spacing[axis] << ", must be finite and > 0";
            fail(file, message.str());
        }
        if (!std::isfinite(grid.origin[axis])) fail(file, "origin on axis " + std::to_string(axis) + " is not finite");
    }
}

[[noreturn]] void failTruncated(const fs::path &file, const Grid &grid, uint64_t available, const char *what) {
    fail(file, "truncated: header says " + grid.describe() + " but only " + std::to_string(available) + " bytes of " +
                   what + " follow");
}

// ---------------------------------------------------------------------------------------------
// Samples

namespace {

template <typename T> void decodeAs(const unsigned char *bytes, size_t count, bool swapBytes, float *out) {
    for (size_t i = 0; i < count; ++i) out[i] = float(loadSample<T>(bytes + i * sizeof(T), swapBytes));
}

}  // namespace

/// Converts `count` stored samples to float; `bigEndian` is the file's byte order.
void decodeSamples(const unsigned char *bytes, size_t count, ScalarType type, bool bigEndian, float *out) {
    const bool swapBytes = bigEndian != (std::endian::native == std::endian::big);
    switch (type) {
    case ScalarType::UInt8: return decodeAs<uint8_t>(bytes, count, swapBytes, out);
    case ScalarType::Int8: return decodeAs<int8_t>(bytes, count, swapBytes, out);
    case ScalarType::UInt16: return decodeAs<uint16_t>(bytes, count, swapBytes, out);
    case ScalarType::Int16: return decodeAs<int16_t>(bytes, count, swapBytes, out);
    case ScalarType::UInt32: return decodeAs<uint32_t>(bytes, count, swapBytes, out);
    case ScalarType::Int32: return decodeAs<int32_t>(bytes, count, swapBytes, out);
    case ScalarType::Float32: return decodeAs<float>(bytes, count, swapBytes, out);
    case ScalarType::Float64: return decodeAs<double>(bytes, count, swapBytes, out);
    }
}

Volume emptyVolume(const fs::path &file, const Grid &grid) {
    // Before any reader allocates: the samples as stored (VTK's copy) and as floats (ours).
    requireHostBytes(double(grid.dataBytes()) + double(grid.voxels()) * sizeof(float),
                     file.string() + ": its " + grid.shape() + " " + to_string(grid.type) + " samples");
    Volume volume;
    volume.dims = grid.dims;
    volume.spacing = grid.spacing;
    volume.origin = grid.origin;
    volume.storedType = grid.type;
    volume.source = file.string();
    return volume;
}

/// Reverses the order of the rows in every slice, rows and slices as VTK's image had them.
void reverseRows(std::vector<float> &values, size_t rowLength, size_t rowsPerSlice) {
    const size_t sliceLength = rowLength * rowsPerSlice;
    for (size_t slice = 0; slice + sliceLength <= values.size() && sliceLength > 0; slice += sliceLength) {
        float *first = values.data() + slice;
        for (size_t low = 0, high = rowsPerSlice - 1; low < high; ++low, --high)
            std::swap_ranges(first + low * rowLength, first + (low + 1) * rowLength, first + high * rowLength);
    }
}

// ---------------------------------------------------------------------------------------------
// zlib: the decompressed length must be known before a reader allocates what the header claims.
// This inflates the data once more than strictly needed; it is the price of catching a lying
// header in compressed files (a 1 KB gzip stream cannot back a 1 GB volume).

/// Inflates the gzip stream starting at `offset`, at most `limit` bytes, into `out` if given;
/// returns how many bytes it holds. Like VTK's readers (gzread), data that is not gzip passes
/// through unchanged.
uint64_t gzipRead(const fs::path &file, uintmax_t offset, uint64_t limit, std::vector<unsigned char> *out) {
    // As vtkNrrdReader does: the gzip stream of an attached NRRD starts after the text header.
    const int descriptor = ::open(file.c_str(), O_RDONLY);
    if (descriptor < 0) fail(file, std::string("cannot open: ") + std::strerror(errno));
    if (::lseek(descriptor, off_t(offset), SEEK_SET) < 0) {
        ::close(descriptor);
        fail(file, "cannot seek to the gzip data");
    }
    gzFile stream = gzdopen(descriptor, "rb");  // owns the descriptor from here on
    if (stream == nullptr) {
        ::close(descriptor);
        fail(file, "cannot open the gzip data");
    }
    uint64_t total = 0;
    std::string problem;
    std::vector<char> buffer(1 << 16);
    while (total < limit) {
        const unsigned want = unsigned(std::min<uint64_t>(buffer.size(), limit - total));
        const int got = gzread(stream, buffer.data(), want);
        if (got < 0) {
            int code = 0;
            problem = gzerror(stream, &code);
            break;
        }
        if (got == 0) break;
        if (out != nullptr) out->insert(out->end(), buffer.begin(), buffer.begin() + got);
        total += uint64_t(got);
    }
    // zlib passes data that is not gzip through unchanged ("transparent" reading), and stops at
    // `limit` before the stream's trailer: read one byte further so that a truncated stream or a
    // wrong CRC shows, and refuse plain bytes where gzip was promised.
    if (problem.empty() && gzdirect(stream)) problem = "the data is not gzip-compressed";
    if (problem.empty() && total == limit) {
        // A missing trailer is zlib's Z_BUF_ERROR ("unexpected end of file"), which gzread
        // reports only through gzerror: it returns 0, as at a proper end.
        char next;
        (void)gzread(stream, &next, 1);
        int code = Z_OK;
        const char *message = gzerror(stream, &code);
        if (code != Z_OK) problem = message;
    }
    gzclose(stream);
    if (!problem.empty()) fail(file, "corrupt gzip data: " + problem);
    return total;
}

/// Bytes a zlib or gzip stream of `compressedBytes` at `offset` inflates to, counting at most `limit`.
uint64_t inflatedLength(const fs::path &file, uintmax_t offset, uint64_t compressedBytes, uint64_t limit) {
    std::ifstream input(file, std::ios::binary);
    input.seekg(std::streamoff(offset));
    z_stream stream{};
    // 15 + 32: accept zlib and gzip headers alike, as MetaIO does.
    if (inflateInit2(&stream, 15 + 32) != Z_OK) fail(file, "cannot start zlib");
    std::vector<unsigned char> in(1 << 16), out(1 << 16);
    uint64_t produced = 0, consumed = 0;
    int status = Z_OK;
    while (produced < limit && status != Z_STREAM_END) {
        if (stream.avail_in == 0) {
            const size_t want = size_t(std::min<uint64_t>(in.size(), compressedBytes - consumed));
            if (want == 0) break;
            input.read(reinterpret_cast<char *>(in.data()), std::streamsize(want));
            const size_t got = size_t(input.gcount());
            if (got == 0) break;
            consumed += got;
            stream.next_in = in.data();
            stream.avail_in = unsigned(got);
        }
        stream.next_out = out.data();
        stream.avail_out = unsigned(out.size());
        status = inflate(&stream, Z_NO_FLUSH);
        if (status != Z_OK && status != Z_STREAM_END && status != Z_BUF_ERROR) {
            const std::string problem = stream.msg ? stream.msg : "error " + std::to_string(status);
            inflateEnd(&stream);
            fail(file, "corrupt compressed data: " + problem);
        }
        produced += out.size() - stream.avail_out;
        if (status == Z_BUF_ERROR && stream.avail_in == 0 && consumed >= compressedBytes) break;
    }
    inflateEnd(&stream);
    return produced;
}

// ---------------------------------------------------------------------------------------------
// VTK's output, checked against the header


std::optional<ScalarType> scalarTypeFromVtk(int vtkType) {
    switch (vtkType) {
    case VTK_UNSIGNED_CHAR: return ScalarType::UInt8;
    case VTK_CHAR:
    case VTK_SIGNED_CHAR: return ScalarType::Int8;
    case VTK_UNSIGNED_SHORT: return ScalarType::UInt16;
    case VTK_SHORT: return ScalarType::Int16;
    case VTK_UNSIGNED_INT: return ScalarType::UInt32;
    case VTK_INT: return ScalarType::Int32;
    case VTK_FLOAT: return ScalarType::Float32;
    case VTK_DOUBLE: return ScalarType::Float64;
    default: return std::nullopt;
    }
}

int vtkTypeFromScalar(ScalarType type) {
    switch (type) {
    case ScalarType::UInt8: return VTK_UNSIGNED_CHAR;
    case ScalarType::Int8: return VTK_SIGNED_CHAR;
    case ScalarType::UInt16: return VTK_UNSIGNED_SHORT;
    case ScalarType::Int16: return VTK_SHORT;
    case ScalarType::UInt32: return VTK_UNSIGNED_INT;
    case ScalarType::Int32: return VTK_INT;
    case ScalarType::Float32: return VTK_FLOAT;
    case ScalarType::Float64: return VTK_DOUBLE;
    }
    return VTK_FLOAT;
}

vtkDataArray *pointScalars(vtkImageData *image) {
    vtkPointData *points = image->GetPointData();
    if (points == nullptr) return nullptr;
    if (vtkDataArray *scalars = points->GetScalars()) return scalars;
    return points->GetNumberOfArrays() > 0 ? points->GetArray(0) : nullptr;
}

/// Copies VTK's decoded samples after checking they are the grid the header promised.
void copyFromImage(const fs::path &file, vtkImageData *image, const Grid &grid, ShapeCheck check, Volume &volume) {
    vtkDataArray *scalars = pointScalars(image);
    if (scalars == nullptr) fail(file, "no point scalars in the file");
    const auto type = scalarTypeFromVtk(scalars->GetDataType());
    if (!type) fail(file, std::string("unsupported scalar type ") + scalars->GetDataTypeAsString());
    if (*type != grid.type)
        fail(file, "VTK decoded " + to_string(*type) + " samples but the header says " + to_string(grid.type));
    if (check == ShapeCheck::Exact) {
        if (scalars->GetNumberOfComponents() != 1)
            fail(file, std::to_string(scalars->GetNumberOfComponents()) +
                           " components per voxel; only single-component volumes are supported");
        int dims[3];
        image->GetDimensions(dims);
        if (dims[0] != grid.dims[0] || dims[1] != grid.dims[1] || dims[2] != grid.dims[2])
            fail(file, "VTK decoded " + std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" +
                           std::to_string(dims[2]) + " but the header says " + grid.shape());
    }
    if (uint64_t(scalars->GetNumberOfValues()) != grid.voxels())
        fail(file, "VTK decoded " + std::to_string(scalars->GetNumberOfValues()) + " samples but the header says " +
                       grid.describe());
    volume.values.resize(grid.voxels());
    // A contiguous array of the checked type: decode it like file bytes in native order.
    decodeSamples(static_cast<const unsigned char *>(scalars->GetVoidPointer(0)), volume.values.size(), grid.type,
                  std::endian::native == std::endian::big, volume.values.data());
}

/// Refuses to write a volume whose fields disagree, which no reader could load back.
void checkWritable(const Volume &volume, const fs::path &file) {
    Grid grid{volume.dims, ScalarType::Float32, volume.spacing, volume.origin};
    checkDims(file, {volume.dims[0], volume.dims[1], volume.dims[2]});
    checkSpacingAndOrigin(file, grid);
    if (volume.values.size() != volume.voxelCount())
        fail(file, "cannot write: the volume has " + std::to_string(volume.values.size()) + " values but dims " +
                       grid.shape() + " need " + std::to_string(volume.voxelCount()));
}

}  // namespace tierflow::volume_format
