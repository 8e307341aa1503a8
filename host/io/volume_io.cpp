// Volume files: readers for .vti, legacy .vtk, NRRD, MetaImage, NIfTI, VolPack .den and raw,
// writers for .vti and .den.
//
// Every reader parses and checks the header itself before a VTK reader sees the file. VTK's
// readers report problems as log messages and still hand back an image (often empty, sometimes
// garbage), leave GetErrorCode() at NoError, and allocate whatever size a header claims. So the
// sizes are checked here against the bytes the file really holds; VTK then decodes the samples
// and its output is checked against what the header promised. The VTK quirks that this file
// works around are noted where they are handled.

#include "host/core/input_error.h"
#include "host/core/volume.h"

#include <vtkCallbackCommand.h>
#include <vtkCommand.h>
#include <vtkDataArray.h>
#include <vtkExecutive.h>
#include <vtkImageData.h>
#include <vtkInformation.h>
#include <vtkMatrix4x4.h>
#include <vtkMetaImageReader.h>
#include <vtkNIFTIImageReader.h>
#include <vtkNew.h>
#include <vtkNrrdReader.h>
#include <vtkPointData.h>
#include <vtkSmartPointer.h>
#include <vtkStreamingDemandDrivenPipeline.h>
#include <vtkStructuredPoints.h>
#include <vtkStructuredPointsReader.h>
#include <vtkType.h>
#include <vtkXMLImageDataReader.h>
#include <vtkXMLImageDataWriter.h>

#include <fcntl.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>
#include <string_view>

namespace tierflow {

namespace fs = std::filesystem;

namespace {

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

std::optional<int64_t> parseInteger(std::string_view text) {
    text = trim(text);
    if (!text.empty() && text.front() == '+') text.remove_prefix(1);
    int64_t value = 0;
    const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (error != std::errc() || end != text.data() + text.size() || text.empty()) return std::nullopt;
    return value;
}

std::optional<double> parseNumber(std::string_view text) {
    text = trim(text);
    if (!text.empty() && text.front() == '+') text.remove_prefix(1);
    double value = 0.0;
    const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (error != std::errc() || end != text.data() + text.size() || text.empty()) return std::nullopt;
    return value;
}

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

constexpr uint64_t maxVoxels = uint64_t(1) << 31;

struct Grid {
    std::array<int, 3> dims{1, 1, 1};
    ScalarType type = ScalarType::UInt8;
    glm::dvec3 spacing{1.0};
    glm::dvec3 origin{0.0};

    uint64_t voxels() const { return uint64_t(dims[0]) * uint64_t(dims[1]) * uint64_t(dims[2]); }
    uint64_t dataBytes() const { return voxels() * scalarBytes(type); }
    std::string shape() const {
        return std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" + std::to_string(dims[2]);
    }
    /// "64x64x64 uint16 (524288 bytes)", the phrase every size error uses.
    std::string describe() const {
        return shape() + " " + to_string(type) + " (" + std::to_string(dataBytes()) + " bytes)";
    }
};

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

template <typename T> T loadSample(const unsigned char *bytes, bool swapBytes) {
    unsigned char ordered[sizeof(T)];
    std::memcpy(ordered, bytes, sizeof(T));
    if (swapBytes) std::reverse(ordered, ordered + sizeof(T));
    T value;
    std::memcpy(&value, ordered, sizeof(T));
    return value;
}

template <typename T> void decodeAs(const unsigned char *bytes, size_t count, bool swapBytes, float *out) {
    for (size_t i = 0; i < count; ++i) out[i] = float(loadSample<T>(bytes + i * sizeof(T), swapBytes));
}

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
uint64_t gzipRead(const fs::path &file, uintmax_t offset, uint64_t limit, std::vector<unsigned char> *out = nullptr) {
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
// VTK: collecting messages and converting the output

/// Collects the error and warning text of one reader. An observer on the object that raises a
/// message replaces VTK's default of logging it to stderr, so nothing global is touched.
class VtkMessages {
  public:
    VtkMessages() = default;
    VtkMessages(const VtkMessages &) = delete;
    VtkMessages &operator=(const VtkMessages &) = delete;
    // The reader may outlive this object and still hold the command.
    ~VtkMessages() { command_->SetClientData(nullptr); }

    template <typename Reader> void watch(Reader *reader) {
        command_->SetCallback(&VtkMessages::onMessage);
        command_->SetClientData(this);
        for (vtkObject *source : {static_cast<vtkObject *>(reader), static_cast<vtkObject *>(reader->GetExecutive())}) {
            source->AddObserver(vtkCommand::ErrorEvent, command_);
            source->AddObserver(vtkCommand::WarningEvent, command_);
        }
    }
    /// XML readers raise parse errors from internal objects that only take observers this way.
    void watchXml(vtkXMLReader *reader) {
        watch(reader);
        reader->SetReaderErrorObserver(command_);
        reader->SetParserErrorObserver(command_);
    }
    bool sawError() const { return !errors_.empty(); }
    /// The first error, else the first warning, in one line without VTK's file/line/pointer noise.
    std::string first() const {
        if (!errors_.empty()) return errors_.front();
        if (!warnings_.empty()) return warnings_.front();
        return "no message";
    }

  private:
    static void onMessage(vtkObject *, unsigned long event, void *clientData, void *callData) {
        auto *self = static_cast<VtkMessages *>(clientData);
        if (self == nullptr) return;
        const std::string text = condense(callData ? static_cast<const char *>(callData) : "");
        (event == vtkCommand::ErrorEvent ? self->errors_ : self->warnings_).push_back(text);
    }
    /// "ERROR: In f.cxx, line 5\nvtkNrrdReader (0x55d0): Unknown endian\n\n" -> "vtkNrrdReader: Unknown endian".
    static std::string condense(std::string text) {
        if (text.rfind("ERROR: In ", 0) == 0 || text.rfind("Warning: In ", 0) == 0) {
            const size_t lineEnd = text.find('\n');
            text = lineEnd == std::string::npos ? "" : text.substr(lineEnd + 1);
        }
        text = std::string(trim(text.substr(0, text.find('\n'))));
        const size_t pointer = text.find(" (0x");
        const size_t pointerEnd = text.find("): ", pointer == std::string::npos ? 0 : pointer);
        if (pointer != std::string::npos && pointerEnd != std::string::npos)
            text = text.substr(0, pointer) + text.substr(pointerEnd + 1);
        // VTK quotes header text, which may be any bytes: keep the message one printable line.
        for (char &c : text)
            if (!std::isprint(static_cast<unsigned char>(c))) c = '?';
        return text.size() > 200 ? text.substr(0, 200) + "..." : text;
    }

    vtkNew<vtkCallbackCommand> command_;
    std::vector<std::string> errors_, warnings_;
};

template <typename Reader> vtkImageData *runReader(const fs::path &file, Reader *reader, VtkMessages &messages) {
    reader->Update();
    if (messages.sawError() || reader->GetErrorCode() != 0)
        fail(file, std::string(reader->GetClassName()) + " failed: " + messages.first());
    vtkImageData *image = reader->GetOutput();
    if (image == nullptr) fail(file, std::string(reader->GetClassName()) + " returned no image: " + messages.first());
    return image;
}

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

/// Which of VTK's output checks apply: NRRD's reader regroups axes (see readNrrd).
enum class ShapeCheck { Exact, ValueCountOnly };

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

// ---------------------------------------------------------------------------------------------
// VolPack .den
//
// Read and written by hand: VTK has no reader for it. The layout follows VolPack's
// examples/denfile.c: a 62-byte header of int16 fields (version 1, then orig_min/max/len,
// extr_min/max/len, map_min/max/len, each 3 values, then map_warps) and an int32 map_length,
// followed by map_length uint8 samples, x fastest. The byte order is whatever the writing
// machine used; the version field tells (1 native, 0x0100 swapped). There is no spacing or origin.

constexpr size_t denHeaderBytes = 62;
constexpr size_t denMapLengthOffset = 50;  // map_len[3], then map_warps, then map_length

Volume readDen(const fs::path &file) {
    const uintmax_t fileSize = requireRegularFile(file);
    if (fileSize < denHeaderBytes)
        fail(file, "truncated: a VolPack .den header needs " + std::to_string(denHeaderBytes) + " bytes but the file has " +
                       std::to_string(fileSize));
    const std::vector<unsigned char> header = readBytes(file, 0, denHeaderBytes);
    const uint16_t version = uint16_t(header[0] | header[1] << 8);
    bool bigEndian;
    if (version == 0x0001)
        bigEndian = false;
    else if (version == 0x0100)
        bigEndian = true;
    else
        fail(file, "not a VolPack .den file: version field is " + std::to_string(version) + ", expected 1");
    std::vector<int64_t> sizes;
    for (size_t axis = 0; axis < 3; ++axis)
        sizes.push_back(loadSample<int16_t>(&header[denMapLengthOffset + 2 * axis], bigEndian));
    const int32_t mapLength = loadSample<int32_t>(&header[denMapLengthOffset + 8], bigEndian);

    Grid grid;
    grid.type = ScalarType::UInt8;
    grid.dims = checkDims(file, sizes);
    if (uint64_t(std::max(mapLength, 0)) != grid.voxels() || mapLength < 0)
        fail(file, "inconsistent header: map_length is " + std::to_string(mapLength) + " but the dimensions " +
                       grid.shape() + " hold " + std::to_string(grid.voxels()) + " voxels");
    const uint64_t available = fileSize - denHeaderBytes;
    if (available < grid.dataBytes()) failTruncated(file, grid, available, "data");
    if (available > grid.dataBytes())
        fail(file, "header says " + grid.describe() + " but " + std::to_string(available) +
                       " bytes of data follow; the file is not what its header describes");

    Volume volume = emptyVolume(file, grid);
    const std::vector<unsigned char> data = readBytes(file, denHeaderBytes, size_t(grid.dataBytes()));
    volume.values.resize(grid.voxels());
    decodeSamples(data.data(), data.size(), grid.type, false, volume.values.data());
    return volume;
}

// ---------------------------------------------------------------------------------------------
// NRRD (.nrrd attached, .nhdr detached)
//
// The header is parsed the way vtkNrrdReader parses it (fields "name: value", exact lowercase
// names, a blank line ending the header), but stricter, because vtkNrrdReader
//   - indexes an empty "data file" list (undefined behaviour) and passes a "data file" pattern
//     from the file to snprintf as the format string: only single data files are accepted;
//   - takes a fastest axis of size <= 9 to be vector components (a 4x4x4 volume comes back as a
//     4-component 4x4 image): the samples are still in file order, so only their count is
//     checked and the shape is taken from the header;
//   - flips y for "space: left-anterior-superior" / "3D-left-handed" without moving the
//     origin: rows are put back in file order so that origin + index * spacing holds;
//   - reads "encoding: ascii" from the start of the file, header included, and parses 8-bit
//     samples as characters, silently producing garbage: ascii data is decoded here instead;
//   - crashes (raw) or fails (gzip) when fewer than 2 axes remain after that component guess
//     (1D volumes, 2D ones with a narrow fastest axis): those are decoded here as well.

enum class NrrdEncoding { Raw, Ascii, Gzip };

struct NrrdHeader {
    Grid grid;
    NrrdEncoding encoding = NrrdEncoding::Raw;
    bool bigEndian = false;
    bool rowsFlippedByVtk = false;
    bool detached = false;     ///< samples in a "data file" rather than after the header
    int vtkAxes = 3;           ///< axes vtkNrrdReader keeps after taking a narrow one as components
    fs::path dataFile;         ///< the file holding the samples: the header itself when attached
    uintmax_t dataOffset = 0;  ///< where the samples start in dataFile
};

std::optional<ScalarType> nrrdType(const std::string &name) {
    if (name == "signed char" || name == "int8" || name == "int8_t") return ScalarType::Int8;
    if (name == "uchar" || name == "unsigned char" || name == "uint8" || name == "uint8_t") return ScalarType::UInt8;
    if (name == "short" || name == "short int" || name == "signed short" || name == "signed short int" ||
        name == "int16" || name == "int16_t")
        return ScalarType::Int16;
    if (name == "ushort" || name == "unsigned short" || name == "unsigned short int" || name == "uint16" ||
        name == "uint16_t")
        return ScalarType::UInt16;
    if (name == "int" || name == "signed int" || name == "int32" || name == "int32_t") return ScalarType::Int32;
    if (name == "uint" || name == "unsigned int" || name == "uint32" || name == "uint32_t") return ScalarType::UInt32;
    if (name == "float") return ScalarType::Float32;
    if (name == "double") return ScalarType::Float64;
    return std::nullopt;
}

/// "(1.5,0,0)" -> {1.5, 0, 0}; nullopt unless it is a parenthesised list of `count` numbers.
std::optional<std::vector<double>> nrrdVector(std::string_view text, size_t count) {
    text = trim(text);
    if (text.size() < 2 || text.front() != '(' || text.back() != ')') return std::nullopt;
    text = text.substr(1, text.size() - 2);
    std::vector<double> values;
    while (true) {
        const size_t comma = text.find(',');
        const auto value = parseNumber(text.substr(0, comma));
        if (!value || !std::isfinite(*value)) return std::nullopt;
        values.push_back(*value);
        if (comma == std::string_view::npos) break;
        text.remove_prefix(comma + 1);
    }
    if (values.size() != count) return std::nullopt;
    return values;
}

NrrdHeader parseNrrdHeader(const fs::path &file, uintmax_t fileSize) {
    // vtkNrrdReader looks for the end of the header in the first 4 MiB only.
    constexpr uintmax_t maxHeaderBytes = 0x400000 - 1;
    const size_t scanned = size_t(std::min(fileSize, maxHeaderBytes));
    const std::vector<unsigned char> bytes = readBytes(file, 0, scanned);
    const std::string_view text(reinterpret_cast<const char *>(bytes.data()), bytes.size());

    NrrdHeader header;
    header.dataFile = file;
    std::optional<int> dimension;
    std::optional<ScalarType> type;
    std::vector<int64_t> sizes;
    std::vector<double> spacings;
    std::optional<int> spaceDimension;  // set by "space" (always 3 here) or "space dimension"
    std::vector<std::string> seenFields;
    bool headerEnded = false;
    size_t position = 0;
    for (int lineNumber = 1; position < text.size(); ++lineNumber) {
        const size_t newline = text.find('\n', position);
        std::string_view line = text.substr(position, newline == std::string_view::npos ? text.npos : newline - position);
        position = newline == std::string_view::npos ? text.size() : newline + 1;
        if (line.find('\0') != std::string_view::npos)
            fail(file, "line " + std::to_string(lineNumber) + " of the header contains a NUL byte");
        if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
        const std::string where = "header line " + std::to_string(lineNumber) + ": ";
        if (lineNumber == 1) {
            if (line.size() != 8 || line.substr(0, 7) != "NRRD000" || line[7] < '1' || line[7] > '5')
                fail(file, "not a NRRD file: first line is " + excerpt(line) + ", expected NRRD0001 to NRRD0005");
            continue;
        }
        if (line.empty()) {
            headerEnded = true;
            header.dataOffset = position;
            break;
        }
        if (line.front() == '#') continue;
        // vtkNrrdReader splits at the first ": " and compares the field name untrimmed.
        const size_t separator = line.find(": ");
        if (separator == std::string_view::npos) {
            if (line.find(":=") != std::string_view::npos) continue;  // key/value pair: not geometry
            fail(file, where + "expected 'field: description', got " + excerpt(line));
        }
        const std::string field(line.substr(0, separator));
        const std::string_view value = trim(line.substr(separator + 2));
        // The format allows each field once; vtkNrrdReader appends every "data file" it sees and
        // then crashes reading the second. Spellings without the space are the same field.
        std::string canonical = field;
        canonical.erase(std::remove(canonical.begin(), canonical.end(), ' '), canonical.end());
        if (std::find(seenFields.begin(), seenFields.end(), canonical) != seenFields.end())
            fail(file, where + "field '" + field + "' repeats");
        seenFields.push_back(canonical);
        const auto requireDimension = [&]() {
            if (!dimension) fail(file, where + "'" + field + "' before 'dimension'");
            return size_t(*dimension);
        };
        const auto requireSpace = [&]() {
            if (!spaceDimension) fail(file, where + "'" + field + "' before 'space' or 'space dimension'");
            return size_t(*spaceDimension);
        };
        if (field == "dimension") {
            const auto parsed = parseInteger(value);
            if (!parsed || *parsed < 1) fail(file, where + "dimension " + excerpt(value) + " is not a positive integer");
            if (*parsed > 3) fail(file, where + "dimension " + std::to_string(*parsed) + ": only 1D to 3D scalar volumes are supported");
            dimension = int(*parsed);
        } else if (field == "type") {
            const std::string name(value);
            type = nrrdType(name);
            if (!type) {
                const bool known64 = name.find("long") != std::string::npos || name.find("64") != std::string::npos;
                fail(file, where + (known64 ? "unsupported type " : "unknown type ") + excerpt(value));
            }
        } else if (field == "sizes") {
            const auto words = splitWords(value);
            if (words.size() != requireDimension())
                fail(file, where + "sizes has " + std::to_string(words.size()) + " entries but dimension is " +
                               std::to_string(*dimension));
            sizes.clear();
            for (const std::string &word : words) {
                const auto size = parseInteger(word);
                if (!size) fail(file, where + "size " + excerpt(word) + " is not an integer");
                sizes.push_back(*size);
            }
        } else if (field == "spacings") {
            const auto words = splitWords(value);
            if (words.size() != requireDimension())
                fail(file, where + "spacings has " + std::to_string(words.size()) + " entries but dimension is " +
                               std::to_string(*dimension));
            spacings.clear();
            for (const std::string &word : words) {
                const auto spacing = parseNumber(word);
                if (!spacing) fail(file, where + "spacing " + excerpt(word) + " is not a number");
                // NRRD writes nan for "no spacing known"; the grid then uses unit spacing.
                spacings.push_back(std::isnan(*spacing) ? 1.0 : *spacing);
            }
        } else if (field == "space directions") {
            // "(a,b,c) (d,e,f) ...": VTK splits at whitespace, so a vector holds no spaces.
            const auto vectors = splitWords(value);
            if (vectors.size() != requireDimension())
                fail(file, where + "space directions has " + std::to_string(vectors.size()) +
                               " entries but dimension is " + std::to_string(*dimension));
            spacings.clear();
            const size_t components = requireSpace();
            for (const std::string &entry : vectors) {
                if (entry == "none") fail(file, where + "an axis without a space direction (a vector axis) is not supported");
                const auto direction = nrrdVector(entry, components);
                if (!direction)
                    fail(file, where + "space direction " + excerpt(entry) + " is not a vector of " +
                                   std::to_string(components) + " numbers");
                // Like VTK: the length is the spacing; a rotation cannot be represented and is dropped.
                double lengthSquared = 0.0;
                for (double component : *direction) lengthSquared += component * component;
                spacings.push_back(std::sqrt(lengthSquared));
            }
        } else if (field == "space origin") {
            const size_t components = requireSpace();
            const auto origin = nrrdVector(value, components);
            if (!origin)
                fail(file, where + "space origin " + excerpt(value) + " is not a vector of " + std::to_string(components) +
                               " numbers");
            for (size_t axis = 0; axis < components; ++axis) header.grid.origin[int(axis)] = (*origin)[axis];
        } else if (field == "space") {
            // vtkNrrdReader forces 3 dimensions on seeing "space" and rejects time.
            if (value.find("time") != std::string_view::npos) fail(file, where + "a time axis is not supported");
            if (spaceDimension) fail(file, where + "a second 'space' or 'space dimension'");
            spaceDimension = 3;
            header.rowsFlippedByVtk = value == "left-anterior-superior" || value == "LAS" || value == "3D-left-handed";
        } else if (field == "space dimension") {
            // vtkNrrdReader takes this as the number of axes, so it must equal "dimension".
            const auto parsed = parseInteger(value);
            if (!parsed || !dimension || *parsed != *dimension)
                fail(file, where + "space dimension " + excerpt(value) + " must follow and equal 'dimension'");
            if (spaceDimension) fail(file, where + "a second 'space' or 'space dimension'");
            spaceDimension = int(*parsed);
        } else if (field == "encoding") {
            const std::string encoding = lowercase(std::string(value));
            if (encoding == "raw")
                header.encoding = NrrdEncoding::Raw;
            else if (encoding == "ascii" || encoding == "txt" || encoding == "text")
                header.encoding = NrrdEncoding::Ascii;
            else if (encoding == "gzip" || encoding == "gz")
                header.encoding = NrrdEncoding::Gzip;
            else
                fail(file, where + "unsupported encoding " + excerpt(value) + " (raw, ascii and gzip are)");
        } else if (field == "endian") {
            if (value == "little")
                header.bigEndian = false;
            else if (value == "big")
                header.bigEndian = true;
            else
                fail(file, where + "unknown endian " + excerpt(value));
        } else if (field == "data file" || field == "datafile") {
            const auto words = splitWords(value);
            if (words.empty()) fail(file, where + "empty data file");
            if (words.front() == "LIST" || words.size() >= 4)
                fail(file, where + "data split over several files is not supported");
            const fs::path named{std::string(value)};
            header.dataFile = named.is_absolute() ? named : file.parent_path() / named;
            header.detached = true;
        } else if (field == "byte skip" || field == "byteskip" || field == "line skip" || field == "lineskip") {
            // vtkNrrdReader refuses any skip, including the common "byte skip: -1".
            if (parseInteger(value) != int64_t(0)) fail(file, where + "'" + field + "' other than 0 is not supported");
        } else if (field == "kinds") {
            for (const std::string &kind : splitWords(value))
                if (kind != "domain" && kind != "space" && kind != "none" && kind != "???" && kind != "scalar")
                    fail(file, where + "axis kind " + excerpt(kind) + ": only scalar volumes are supported");
        }
        // Other fields (content, units, centerings, ...) do not change the samples.
    }
    if (!dimension) fail(file, "header has no 'dimension'");
    if (!type) fail(file, "header has no 'type'");
    if (sizes.empty()) fail(file, "header has no 'sizes'");
    if (spaceDimension && *spaceDimension != *dimension)
        fail(file, "a 3D 'space' with dimension " + std::to_string(*dimension) + " is not supported");
    if (!header.detached && !headerEnded)
        fail(file, "no blank line ends the header within the first " + std::to_string(scanned) +
                       " bytes, and no 'data file' is named");
    if (header.detached) header.dataOffset = 0;

    header.vtkAxes = *dimension - (sizes.front() <= 9 ? 1 : 0);
    header.grid.type = *type;
    header.grid.dims = checkDims(file, sizes);
    for (size_t axis = 0; axis < spacings.size(); ++axis) header.grid.spacing[int(axis)] = spacings[axis];
    checkSpacingAndOrigin(file, header.grid);
    return header;
}

/// Reads whitespace-separated numbers; allocation grows only with what the file holds.
Volume decodeNrrdAscii(const fs::path &file, const NrrdHeader &header) {
    const Grid &grid = header.grid;
    const uintmax_t dataSize = header.detached ? requireDataFile(file, header.dataFile) : requireRegularFile(file);
    const uintmax_t available = dataSize - std::min(dataSize, header.dataOffset);
    // Each ascii value takes at least a digit and a separator.
    if (available + 1 < 2 * grid.voxels()) failTruncated(file, grid, available, "ascii data");
    std::ifstream input(header.dataFile, std::ios::binary);
    input.seekg(std::streamoff(header.dataOffset));
    Volume volume = emptyVolume(file, grid);
    volume.values.reserve(size_t(std::min<uint64_t>(grid.voxels(), available / 2 + 1)));
    std::string token;
    while (volume.values.size() < grid.voxels() && input >> token) {
        const auto value = parseNumber(token);
        if (!value)
            fail(file, "ascii sample " + std::to_string(volume.values.size()) + " is " + excerpt(token) + ", not a number");
        volume.values.push_back(float(*value));
    }
    if (volume.values.size() < grid.voxels())
        fail(file, "truncated: header says " + grid.shape() + " (" + std::to_string(grid.voxels()) +
                       " samples) but only " + std::to_string(volume.values.size()) + " ascii samples follow");
    return volume;
}

Volume readNrrd(const fs::path &file) {
    const uintmax_t fileSize = requireRegularFile(file);
    const NrrdHeader header = parseNrrdHeader(file, fileSize);
    if (header.encoding == NrrdEncoding::Ascii) return decodeNrrdAscii(file, header);

    const Grid &grid = header.grid;
    const uintmax_t dataSize = header.detached ? requireDataFile(file, header.dataFile) : fileSize;
    if (header.encoding == NrrdEncoding::Raw) {
        const uintmax_t available = dataSize - std::min(dataSize, header.dataOffset);
        if (available < grid.dataBytes()) failTruncated(file, grid, available, "data");
    } else {
        // vtkNrrdReader hands gzread an unsigned int byte count and checks its int result.
        if (grid.dataBytes() > uint64_t(std::numeric_limits<int>::max()))
            fail(file, grid.describe() + " is too large for VTK's gzip NRRD decoder (2 GiB at most)");
        const uint64_t inflated = gzipRead(header.dataFile, header.dataOffset, grid.dataBytes());
        if (inflated < grid.dataBytes()) failTruncated(file, grid, inflated, "decompressed gzip data");
    }

    if (header.vtkAxes < 2) {
        // Sizes were checked above, so these reads are bounded by what the file holds.
        std::vector<unsigned char> bytes;
        if (header.encoding == NrrdEncoding::Raw)
            bytes = readBytes(header.dataFile, header.dataOffset, size_t(grid.dataBytes()));
        else
            gzipRead(header.dataFile, header.dataOffset, grid.dataBytes(), &bytes);
        Volume volume = emptyVolume(file, grid);
        volume.values.resize(grid.voxels());
        decodeSamples(bytes.data(), volume.values.size(), grid.type, header.bigEndian, volume.values.data());
        return volume;
    }

    VtkMessages messages;
    vtkNew<vtkNrrdReader> reader;
    messages.watch(reader.Get());
    reader->SetFileName(file.c_str());
    vtkImageData *image = runReader(file, reader.Get(), messages);
    Volume volume = emptyVolume(file, grid);
    copyFromImage(file, image, grid, ShapeCheck::ValueCountOnly, volume);
    // Only the raw path (vtkImageReader2) honours FileLowerLeft; VTK's gzip path copies the
    // stream as it is. VTK's rows may be our slices (see the component guess above), so the
    // flip is undone in VTK's own layout.
    if (header.rowsFlippedByVtk && header.encoding == NrrdEncoding::Raw) {
        int vtkDims[3];
        image->GetDimensions(vtkDims);
        const size_t components = size_t(pointScalars(image)->GetNumberOfComponents());
        reverseRows(volume.values, size_t(vtkDims[0]) * components, size_t(vtkDims[1]));
    }
    return volume;
}

// ---------------------------------------------------------------------------------------------
// MetaImage (.mhd with a separate data file, .mha with the data after the header)
//
// "Key = Value" lines up to ElementDataFile, which must come last. Lines are split the way
// MetaIO splits them (at the first '=' or ':', keys case-sensitive, values read into 500-byte
// buffers), so that MetaIO never reads a different size from the one checked here: where the
// two disagree, MetaIO fails on paths that leak memory. Repeated keys, lists of data files,
// file patterns and text data are refused (rare, and each needs its own checks).

std::optional<ScalarType> metaType(const std::string &name) {
    if (name == "MET_UCHAR") return ScalarType::UInt8;
    if (name == "MET_CHAR") return ScalarType::Int8;
    if (name == "MET_USHORT") return ScalarType::UInt16;
    if (name == "MET_SHORT") return ScalarType::Int16;
    if (name == "MET_UINT") return ScalarType::UInt32;
    if (name == "MET_INT") return ScalarType::Int32;
    if (name == "MET_FLOAT") return ScalarType::Float32;
    if (name == "MET_DOUBLE") return ScalarType::Float64;
    return std::nullopt;
}

std::optional<bool> metaBool(std::string_view text) {
    const std::string value(trim(text));
    if (value == "True" || value == "true" || value == "TRUE" || value == "T" || value == "1") return true;
    if (value == "False" || value == "false" || value == "FALSE" || value == "F" || value == "0") return false;
    return std::nullopt;
}

Volume readMetaImage(const fs::path &file) {
    const uintmax_t fileSize = requireRegularFile(file);
    constexpr uintmax_t maxHeaderBytes = 1 << 20;
    const std::vector<unsigned char> bytes = readBytes(file, 0, size_t(std::min(fileSize, maxHeaderBytes)));
    const std::string_view text(reinterpret_cast<const char *>(bytes.data()), bytes.size());

    std::vector<std::pair<std::string, std::string>> entries;  // key, value
    std::optional<uintmax_t> dataOffset;
    size_t position = 0;
    for (int lineNumber = 1; position < text.size() && !dataOffset; ++lineNumber) {
        const size_t newline = text.find('\n', position);
        const std::string_view line = trim(text.substr(position, newline == text.npos ? text.npos : newline - position));
        position = newline == text.npos ? text.size() : newline + 1;
        if (line.find('\0') != std::string_view::npos)
            fail(file, "header line " + std::to_string(lineNumber) + " contains a NUL byte");
        if (line.empty()) continue;
        const std::string where = "header line " + std::to_string(lineNumber) + ": ";
        if (line.size() > 400) fail(file, where + "longer than MetaIO's 500-byte line buffer allows");
        const size_t separator = line.find_first_of("=:");
        if (separator == std::string_view::npos) fail(file, where + "expected 'Key = Value', got " + excerpt(line));
        const std::string key(trim(line.substr(0, separator)));
        for (const auto &entry : entries)
            if (entry.first == key) fail(file, where + "key " + excerpt(key) + " repeats");
        entries.emplace_back(key, std::string(trim(line.substr(separator + 1))));
        if (key == "ElementDataFile") dataOffset = position;
    }
    if (!dataOffset) fail(file, "not a MetaImage header: no ElementDataFile line in the first " + std::to_string(text.size()) + " bytes");
    const auto find = [&](const std::string &key) -> std::optional<std::string> {
        for (const auto &entry : entries)
            if (entry.first == key) return entry.second;
        return std::nullopt;
    };
    const auto numbers = [&](const std::string &key, size_t count) -> std::optional<std::vector<double>> {
        const auto value = find(key);
        if (!value) return std::nullopt;
        const auto words = splitWords(*value);
        if (words.size() != count)
            fail(file, key + " has " + std::to_string(words.size()) + " values but NDims is " + std::to_string(count));
        std::vector<double> result;
        for (const auto &word : words) {
            const auto number = parseNumber(word);
            if (!number) fail(file, key + " value " + excerpt(word) + " is not a number");
            result.push_back(*number);
        }
        return result;
    };

    if (const auto objectType = find("ObjectType"); objectType && *objectType != "Image")
        fail(file, "ObjectType is " + excerpt(*objectType) + ", expected Image");
    const auto ndimsText = find("NDims");
    if (!ndimsText) fail(file, "header has no NDims");
    const auto ndims = parseInteger(*ndimsText);
    if (!ndims || *ndims < 1 || *ndims > 3) fail(file, "NDims " + excerpt(*ndimsText) + ": only 1 to 3 dimensions are supported");
    const size_t axes = size_t(*ndims);
    // MetaIO sizes the per-axis fields by NDims when it meets them, so NDims must come first.
    const auto indexOf = [&](const std::string &key) {
        for (size_t i = 0; i < entries.size(); ++i)
            if (entries[i].first == key) return i;
        return entries.size();
    };
    for (const char *key : {"DimSize", "ElementSpacing", "ElementSize", "Offset", "Origin", "Position"})
        if (indexOf(key) < indexOf("NDims")) fail(file, std::string(key) + " comes before NDims");

    const auto dimSizeText = find("DimSize");
    if (!dimSizeText) fail(file, "header has no DimSize");
    std::vector<int64_t> sizes;
    for (const auto &word : splitWords(*dimSizeText)) {
        const auto size = parseInteger(word);
        if (!size) fail(file, "DimSize value " + excerpt(word) + " is not an integer");
        sizes.push_back(*size);
    }
    if (sizes.size() != axes)
        fail(file, "DimSize has " + std::to_string(sizes.size()) + " values but NDims is " + std::to_string(axes));

    const auto typeText = find("ElementType");
    if (!typeText) fail(file, "header has no ElementType");
    const auto type = metaType(*typeText);
    if (!type) fail(file, "unsupported ElementType " + excerpt(*typeText));
    if (const auto channels = find("ElementNumberOfChannels"); channels && parseInteger(*channels) != int64_t(1))
        fail(file, "ElementNumberOfChannels is " + excerpt(*channels) + "; only single-component volumes are supported");
    if (const auto binary = find("BinaryData"); binary && metaBool(*binary) != true)
        fail(file, "BinaryData is " + excerpt(*binary) + "; only binary data is supported");

    Grid grid;
    grid.type = *type;
    grid.dims = checkDims(file, sizes);
    auto spacing = numbers("ElementSpacing", axes);
    if (!spacing) spacing = numbers("ElementSize", axes);
    auto origin = numbers("Offset", axes);
    if (!origin) origin = numbers("Origin", axes);
    if (!origin) origin = numbers("Position", axes);
    for (size_t axis = 0; axis < axes; ++axis) {
        if (spacing) grid.spacing[int(axis)] = (*spacing)[axis];
        if (origin) grid.origin[int(axis)] = (*origin)[axis];
    }
    checkSpacingAndOrigin(file, grid);

    // MetaIO swaps bytes itself; the flags are checked only so that malformed values are refused.
    for (const char *key : {"BinaryDataByteOrderMSB", "ElementByteOrderMSB"})
        if (const auto value = find(key); value && !metaBool(*value))
            fail(file, std::string(key) + " is " + excerpt(*value) + ", expected True or False");
    bool compressed = false;
    if (const auto value = find("CompressedData")) {
        const auto flag = metaBool(*value);
        if (!flag) fail(file, "CompressedData is " + excerpt(*value) + ", expected True or False");
        compressed = *flag;
    }
    std::optional<int64_t> headerSize;
    if (const auto value = find("HeaderSize")) {
        headerSize = parseInteger(*value);
        if (!headerSize || *headerSize < -1) fail(file, "HeaderSize " + excerpt(*value) + " is not an integer >= -1");
    }

    // Where the samples are: after the header (LOCAL) or in the named file.
    const std::string dataName = *find("ElementDataFile");
    fs::path dataFile = file;
    uintmax_t offset = *dataOffset;
    uintmax_t dataSize = fileSize;
    if (dataName == "LOCAL" || dataName == "Local" || dataName == "local") {
        if (headerSize && *headerSize != 0) fail(file, "HeaderSize with ElementDataFile = LOCAL is not supported");
    } else {
        if (dataName.empty() || dataName.rfind("LIST", 0) == 0 || dataName.find('%') != std::string::npos ||
            splitWords(dataName).size() != 1)
            fail(file, "ElementDataFile " + excerpt(dataName) + ": only LOCAL or a single file name is supported");
        const fs::path named{dataName};
        dataFile = named.is_absolute() ? named : file.parent_path() / named;
        dataSize = requireDataFile(file, dataFile);
        offset = 0;
        if (headerSize && *headerSize == -1) {
            if (compressed) fail(file, "HeaderSize = -1 with compressed data is not supported");
            // MetaIO's convention for "skip whatever header precedes the data": it ends the file.
            if (dataSize < grid.dataBytes()) failTruncated(file, grid, dataSize, "data");
            offset = dataSize - grid.dataBytes();
        } else if (headerSize) {
            offset = uintmax_t(*headerSize);
        }
    }
    const uintmax_t available = dataSize - std::min(dataSize, offset);
    if (!compressed) {
        if (available < grid.dataBytes()) failTruncated(file, grid, available, "data");
    } else {
        uint64_t compressedBytes = available;
        if (const auto value = find("CompressedDataSize")) {
            const auto stated = parseInteger(*value);
            if (!stated || *stated < 0) fail(file, "CompressedDataSize " + excerpt(*value) + " is not a size");
            if (uint64_t(*stated) > available)
                fail(file, "truncated: CompressedDataSize is " + std::to_string(*stated) + " but only " +
                               std::to_string(available) + " bytes follow");
            compressedBytes = uint64_t(*stated);
        }
        const uint64_t inflated = inflatedLength(dataFile, offset, compressedBytes, grid.dataBytes());
        if (inflated < grid.dataBytes()) failTruncated(file, grid, inflated, "decompressed data");
    }

    VtkMessages messages;
    vtkNew<vtkMetaImageReader> reader;
    messages.watch(reader.Get());
    reader->SetFileName(file.c_str());
    Volume volume = emptyVolume(file, grid);
    copyFromImage(file, runReader(file, reader.Get(), messages), grid, ShapeCheck::Exact, volume);
    return volume;
}

// ---------------------------------------------------------------------------------------------
// NIfTI-1 and NIfTI-2 (.nii, .nii.gz)
//
// vtkNIFTIImageReader reverses the slice order when qfac (pixdim[0]) is -1 and moves the qform
// and sform offsets to match, so the origin is taken from those matrices: the world position of
// VTK's first voxel. Rotations cannot be represented in a Volume and are dropped. The stored
// scl_slope / scl_inter are applied (VTK only reports them), since they define the real values.

struct NiftiHeader {
    Grid grid;
    uint64_t voxelOffset = 0;
};

std::optional<ScalarType> niftiType(int code) {
    switch (code) {
    case 2: return ScalarType::UInt8;
    case 4: return ScalarType::Int16;
    case 8: return ScalarType::Int32;
    case 16: return ScalarType::Float32;
    case 64: return ScalarType::Float64;
    case 256: return ScalarType::Int8;
    case 512: return ScalarType::UInt16;
    case 768: return ScalarType::UInt32;
    default: return std::nullopt;
    }
}

NiftiHeader parseNiftiHeader(const fs::path &file, const std::vector<unsigned char> &bytes) {
    constexpr size_t nifti1Bytes = 348, nifti2Bytes = 540;
    if (bytes.size() < nifti1Bytes)
        fail(file, "truncated: a NIfTI header needs 348 bytes but the file holds " + std::to_string(bytes.size()));
    const int32_t sizeLittle = loadSample<int32_t>(bytes.data(), false);
    const int32_t sizeBig = loadSample<int32_t>(bytes.data(), true);
    const bool bigEndian = sizeLittle != int32_t(nifti1Bytes) && sizeLittle != int32_t(nifti2Bytes);
    const int32_t headerBytes = bigEndian ? sizeBig : sizeLittle;
    if (headerBytes != int32_t(nifti1Bytes) && headerBytes != int32_t(nifti2Bytes))
        fail(file, "not a NIfTI file: sizeof_hdr is " + std::to_string(sizeLittle) + ", expected 348 or 540");
    const bool version2 = headerBytes == int32_t(nifti2Bytes);
    if (bytes.size() < size_t(headerBytes))
        fail(file, "truncated: a NIfTI-2 header needs 540 bytes but the file holds " + std::to_string(bytes.size()));
    const auto at16 = [&](size_t offset) { return loadSample<int16_t>(&bytes[offset], bigEndian); };

    // Field offsets from nifti1.h and nifti2.h.
    std::array<int64_t, 8> dim{};
    std::array<double, 8> pixdim{};
    int datatype, bitpix;
    double voxelOffset;
    if (!version2) {
        if (std::memcmp(&bytes[344], "n+1\0", 4) != 0)
            fail(file, "not a single-file NIfTI-1 image: magic is not 'n+1' (a .hdr/.img pair is not supported)");
        for (size_t i = 0; i < 8; ++i) dim[i] = at16(40 + 2 * i);
        datatype = at16(70);
        bitpix = at16(72);
        for (size_t i = 0; i < 8; ++i) pixdim[i] = loadSample<float>(&bytes[76 + 4 * i], bigEndian);
        voxelOffset = loadSample<float>(&bytes[108], bigEndian);
    } else {
        if (std::memcmp(&bytes[4], "n+2\0", 4) != 0) fail(file, "not a single-file NIfTI-2 image: magic is not 'n+2'");
        datatype = at16(12);
        bitpix = at16(14);
        for (size_t i = 0; i < 8; ++i) dim[i] = loadSample<int64_t>(&bytes[16 + 8 * i], bigEndian);
        for (size_t i = 0; i < 8; ++i) pixdim[i] = loadSample<double>(&bytes[104 + 8 * i], bigEndian);
        voxelOffset = double(loadSample<int64_t>(&bytes[168], bigEndian));
    }

    if (dim[0] < 1 || dim[0] > 7) fail(file, "dim[0] is " + std::to_string(dim[0]) + ", must be 1 to 7");
    std::vector<int64_t> sizes;
    for (int64_t axis = 1; axis <= std::min<int64_t>(dim[0], 3); ++axis) sizes.push_back(dim[size_t(axis)]);
    for (int64_t axis = 4; axis <= dim[0]; ++axis)
        if (dim[size_t(axis)] != 1)
            fail(file, "dim[" + std::to_string(axis) + "] is " + std::to_string(dim[size_t(axis)]) +
                           "; only a single 3D scalar volume is supported (no time steps or components)");

    NiftiHeader header;
    const auto type = niftiType(datatype);
    if (!type) fail(file, "unsupported NIfTI datatype " + std::to_string(datatype));
    header.grid.type = *type;
    if (size_t(bitpix) != 8 * scalarBytes(*type))
        fail(file, "bitpix " + std::to_string(bitpix) + " does not match datatype " + to_string(*type));
    header.grid.dims = checkDims(file, sizes);
    for (int axis = 0; axis < 3; ++axis) {
        const double spacing = pixdim[size_t(axis) + 1];
        // A single-sample axis has no extent, and writers often leave its pixdim at 0.
        const bool irrelevant = header.grid.dims[axis] == 1 && !(std::isfinite(spacing) && spacing > 0.0);
        header.grid.spacing[axis] = irrelevant || size_t(axis) >= sizes.size() ? 1.0 : spacing;
    }
    checkSpacingAndOrigin(file, header.grid);
    const double minimumOffset = double(headerBytes) + 4;  // the header, then 4 extension-flag bytes
    if (!std::isfinite(voxelOffset) || voxelOffset < minimumOffset || voxelOffset != std::floor(voxelOffset) ||
        voxelOffset > 1e15) {
        std::ostringstream message;
        message << "vox_offset " << voxelOffset << " is not a whole number >= " << minimumOffset;
        fail(file, message.str());
    }
    header.voxelOffset = uint64_t(voxelOffset);
    return header;
}

Volume readNifti(const fs::path &file, bool gzipped) {
    const uintmax_t fileSize = requireRegularFile(file);
    std::vector<unsigned char> headerBytes;
    if (gzipped) {
        gzFile stream = gzopen(file.c_str(), "rb");
        if (stream == nullptr) fail(file, "cannot open for gzip decompression");
        headerBytes.resize(540);
        const int got = gzread(stream, headerBytes.data(), unsigned(headerBytes.size()));
        int code = 0;
        const std::string problem = got < 0 ? gzerror(stream, &code) : "";
        gzclose(stream);
        if (got < 0) fail(file, "corrupt gzip data: " + problem);
        headerBytes.resize(size_t(got));
    } else {
        headerBytes = readBytes(file, 0, size_t(std::min<uintmax_t>(fileSize, 540)));
    }
    const NiftiHeader header = parseNiftiHeader(file, headerBytes);
    const Grid &grid = header.grid;
    const uint64_t needed = header.voxelOffset + grid.dataBytes();
    const uint64_t total = gzipped ? gzipRead(file, 0, needed) : fileSize;
    if (total < needed)
        failTruncated(file, grid, total - std::min(total, header.voxelOffset), gzipped ? "decompressed data" : "data");

    VtkMessages messages;
    vtkNew<vtkNIFTIImageReader> reader;
    messages.watch(reader.Get());
    reader->SetFileName(file.c_str());
    vtkImageData *image = runReader(file, reader.Get(), messages);
    Volume volume = emptyVolume(file, grid);
    copyFromImage(file, image, grid, ShapeCheck::Exact, volume);
    vtkMatrix4x4 *placement = reader->GetSFormMatrix() ? reader->GetSFormMatrix() : reader->GetQFormMatrix();
    if (placement != nullptr)
        volume.origin = glm::dvec3(placement->GetElement(0, 3), placement->GetElement(1, 3), placement->GetElement(2, 3));
    checkSpacingAndOrigin(file, Grid{volume.dims, grid.type, volume.spacing, volume.origin});
    const double slope = reader->GetRescaleSlope(), intercept = reader->GetRescaleIntercept();
    // scl_slope 0 means "no scaling" in NIfTI.
    if (std::isfinite(slope) && std::isfinite(intercept) && slope != 0.0 && (slope != 1.0 || intercept != 0.0))
        for (float &value : volume.values) value = float(double(value) * slope + intercept);
    return volume;
}

// ---------------------------------------------------------------------------------------------
// Legacy VTK structured points (.vtk)
//
// "# vtk DataFile Version", a title, ASCII|BINARY, "DATASET STRUCTURED_POINTS", DIMENSIONS,
// SPACING (or ASPECT_RATIO) and ORIGIN in any order, "POINT_DATA n", then the first attribute
// must be "SCALARS name type [1]" with "LOOKUP_TABLE name". Binary samples are big-endian and
// start after the end of the LOOKUP_TABLE line; keywords are case-insensitive, as in VTK.

std::optional<ScalarType> legacyType(const std::string &name) {
    if (name == "unsigned_char") return ScalarType::UInt8;
    if (name == "char" || name == "signed_char") return ScalarType::Int8;
    if (name == "unsigned_short") return ScalarType::UInt16;
    if (name == "short") return ScalarType::Int16;
    if (name == "unsigned_int") return ScalarType::UInt32;
    if (name == "int") return ScalarType::Int32;
    if (name == "float") return ScalarType::Float32;
    if (name == "double") return ScalarType::Float64;
    return std::nullopt;
}

/// Whitespace-separated words of the header with the byte offset after each.
class LegacyTokens {
  public:
    LegacyTokens(const fs::path &file, std::string_view text, size_t start) : file_(file), text_(text), position_(start) {}
    std::string next(const char *what) {
        while (position_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[position_]))) ++position_;
        const size_t begin = position_;
        while (position_ < text_.size() && !std::isspace(static_cast<unsigned char>(text_[position_]))) ++position_;
        if (begin == position_) fail(file_, std::string("truncated header: expected ") + what);
        return std::string(text_.substr(begin, position_ - begin));
    }
    double number(const char *what) {
        const std::string word = next(what);
        const auto value = parseNumber(word);
        if (!value) fail(file_, std::string(what) + " " + excerpt(word) + " is not a number");
        return *value;
    }
    int64_t integer(const char *what) {
        const std::string word = next(what);
        const auto value = parseInteger(word);
        if (!value) fail(file_, std::string(what) + " " + excerpt(word) + " is not an integer");
        return *value;
    }
    size_t position() const { return position_; }

  private:
    const fs::path &file_;
    std::string_view text_;
    size_t position_;
};

Volume readLegacyVtk(const fs::path &file) {
    const uintmax_t fileSize = requireRegularFile(file);
    // The header is a few short lines; VTK reads lines of at most 256 characters.
    constexpr uintmax_t maxHeaderBytes = 1 << 16;
    const std::vector<unsigned char> bytes = readBytes(file, 0, size_t(std::min(fileSize, maxHeaderBytes)));
    const std::string_view text(reinterpret_cast<const char *>(bytes.data()), bytes.size());

    const auto lineAt = [&](size_t &position) {
        const size_t newline = text.find('\n', position);
        if (newline == text.npos) fail(file, "truncated header: fewer than 3 lines");
        const std::string_view line = text.substr(position, newline - position);
        position = newline + 1;
        return line;
    };
    size_t position = 0;
    if (lowercase(std::string(trim(lineAt(position)))).rfind("# vtk datafile version", 0) != 0)
        fail(file, "not a legacy VTK file: the first line is not '# vtk DataFile Version ...'");
    lineAt(position);  // title
    const std::string format = lowercase(std::string(trim(lineAt(position))));
    const bool binary = format.rfind("binary", 0) == 0;
    if (!binary && format.rfind("ascii", 0) != 0) fail(file, "third line is " + excerpt(format) + ", expected ASCII or BINARY");

    LegacyTokens tokens(file, text, position);
    if (lowercase(tokens.next("DATASET")) != "dataset") fail(file, "expected DATASET after the file type");
    const std::string dataset = tokens.next("a dataset type");
    if (lowercase(dataset) != "structured_points")
        fail(file, "dataset is " + excerpt(dataset) + "; only STRUCTURED_POINTS is supported");

    Grid grid;
    std::optional<std::vector<int64_t>> sizes;
    while (true) {
        const std::string keyword = lowercase(tokens.next("POINT_DATA"));
        if (keyword == "dimensions") {
            sizes = std::vector<int64_t>{};
            for (int axis = 0; axis < 3; ++axis) sizes->push_back(tokens.integer("dimension"));
        } else if (keyword == "spacing" || keyword == "aspect_ratio") {
            for (int axis = 0; axis < 3; ++axis) grid.spacing[axis] = tokens.number("spacing");
        } else if (keyword == "origin") {
            for (int axis = 0; axis < 3; ++axis) grid.origin[axis] = tokens.number("origin");
        } else if (keyword == "point_data") {
            break;
        } else {
            fail(file, "unexpected " + excerpt(keyword) + " before POINT_DATA (field and cell data are not supported)");
        }
    }
    if (!sizes) fail(file, "no DIMENSIONS before POINT_DATA");
    grid.dims = checkDims(file, *sizes);
    checkSpacingAndOrigin(file, grid);
    const int64_t points = tokens.integer("point count");
    if (points < 0 || uint64_t(points) != grid.voxels())
        fail(file, "POINT_DATA " + std::to_string(points) + " does not match DIMENSIONS " + grid.shape() + " (" +
                       std::to_string(grid.voxels()) + " points)");
    const std::string attribute = lowercase(tokens.next("SCALARS"));
    if (attribute != "scalars") fail(file, "first point attribute is " + excerpt(attribute) + "; expected SCALARS");
    tokens.next("a scalar name");
    const std::string typeName = lowercase(tokens.next("a scalar type"));
    const auto type = legacyType(typeName);
    if (!type) fail(file, "unsupported scalar type " + excerpt(typeName));
    grid.type = *type;
    std::string word = lowercase(tokens.next("LOOKUP_TABLE"));
    if (word != "lookup_table") {
        if (parseInteger(word) != int64_t(1))
            fail(file, "SCALARS with " + excerpt(word) + " components; only single-component volumes are supported");
        word = lowercase(tokens.next("LOOKUP_TABLE"));
    }
    if (word != "lookup_table") fail(file, "expected LOOKUP_TABLE after SCALARS, got " + excerpt(word));
    tokens.next("a lookup table name");

    // VTK reads the rest of the LOOKUP_TABLE line, then the samples.
    size_t dataStart = tokens.position();
    const size_t lineEnd = text.find('\n', dataStart);
    if (lineEnd == text.npos) fail(file, "truncated: no data after LOOKUP_TABLE");
    if (!trim(text.substr(dataStart, lineEnd - dataStart)).empty())
        fail(file, "unexpected text after the LOOKUP_TABLE name");
    dataStart = lineEnd + 1;
    const uintmax_t available = fileSize - dataStart;
    if (binary) {
        if (available < grid.dataBytes()) failTruncated(file, grid, available, "data");
    } else {
        // Count the values that follow before VTK allocates for them.
        std::ifstream input(file, std::ios::binary);
        input.seekg(std::streamoff(dataStart));
        uint64_t count = 0;
        for (std::string value; count < grid.voxels() && input >> value;) ++count;
        if (count < grid.voxels())
            fail(file, "truncated: header says " + grid.shape() + " (" + std::to_string(grid.voxels()) +
                           " samples) but only " + std::to_string(count) + " ascii values follow");
    }

    VtkMessages messages;
    vtkNew<vtkStructuredPointsReader> reader;
    messages.watch(reader.Get());
    reader->SetFileName(file.c_str());
    Volume volume = emptyVolume(file, grid);
    copyFromImage(file, runReader(file, reader.Get(), messages), grid, ShapeCheck::Exact, volume);
    return volume;
}

// ---------------------------------------------------------------------------------------------
// VTK XML image data (.vti)
//
// XML is left to VTK, but the extent is read first (UpdateInformation allocates nothing) and
// checked before the samples are. A file must hold at least one byte per voxel, or 1/1032 of
// one when compressed (zlib's largest ratio), which stops tiny files claiming huge extents.

Volume readVti(const fs::path &file) {
    const uintmax_t fileSize = requireRegularFile(file);
    VtkMessages messages;
    vtkNew<vtkXMLImageDataReader> reader;
    messages.watchXml(reader.Get());
    reader->SetFileName(file.c_str());
    reader->UpdateInformation();
    if (messages.sawError()) fail(file, "vtkXMLImageDataReader failed: " + messages.first());
    int extent[6];
    reader->GetOutputInformation(0)->Get(vtkStreamingDemandDrivenPipeline::WHOLE_EXTENT(), extent);
    Grid grid;
    grid.dims = checkDims(file, {int64_t(extent[1]) - extent[0] + 1, int64_t(extent[3]) - extent[2] + 1,
                                 int64_t(extent[5]) - extent[4] + 1});
    const std::vector<unsigned char> start = readBytes(file, 0, size_t(std::min<uintmax_t>(fileSize, 4096)));
    const bool compressed = std::string_view(reinterpret_cast<const char *>(start.data()), start.size()).find("compressor=") !=
                            std::string_view::npos;
    const double smallestBytes = double(grid.voxels()) / (compressed ? 1032.0 : 1.0);
    if (double(fileSize) < smallestBytes)
        fail(file, "truncated: header says " + grid.shape() + " but the file has only " + std::to_string(fileSize) + " bytes");

    vtkImageData *image = runReader(file, reader.Get(), messages);
    vtkDataArray *scalars = pointScalars(image);
    if (scalars == nullptr) fail(file, "no point scalars in the file");
    const auto type = scalarTypeFromVtk(scalars->GetDataType());
    if (!type) fail(file, std::string("unsupported scalar type ") + scalars->GetDataTypeAsString());
    grid.type = *type;
    double spacing[3], origin[3];
    image->GetSpacing(spacing);
    image->GetOrigin(origin);
    // The extent may start anywhere; the first sample sits at origin + extent-start * spacing.
    for (int axis = 0; axis < 3; ++axis) {
        grid.spacing[axis] = spacing[axis];
        grid.origin[axis] = origin[axis] + extent[2 * axis] * spacing[axis];
    }
    checkSpacingAndOrigin(file, grid);
    Volume volume = emptyVolume(file, grid);
    copyFromImage(file, image, grid, ShapeCheck::Exact, volume);
    return volume;
}

bool endsWith(const std::string &text, const std::string &suffix) {
    return text.size() >= suffix.size() && text.compare(text.size() - suffix.size(), suffix.size(), suffix) == 0;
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

/// The stored type if every value survives a round trip through it, else float32.
ScalarType exactStorageType(const Volume &volume) {
    const auto fits = [&](double lowest, double highest) {
        return std::all_of(volume.values.begin(), volume.values.end(), [&](float value) {
            return value >= lowest && value <= highest && value == std::trunc(value);  // false for NaN
        });
    };
    switch (volume.storedType) {
    case ScalarType::UInt8: return fits(0, 255) ? ScalarType::UInt8 : ScalarType::Float32;
    case ScalarType::Int8: return fits(-128, 127) ? ScalarType::Int8 : ScalarType::Float32;
    case ScalarType::UInt16: return fits(0, 65535) ? ScalarType::UInt16 : ScalarType::Float32;
    case ScalarType::Int16: return fits(-32768, 32767) ? ScalarType::Int16 : ScalarType::Float32;
    case ScalarType::UInt32: return fits(0, 4294967295.0) ? ScalarType::UInt32 : ScalarType::Float32;
    case ScalarType::Int32: return fits(-2147483648.0, 2147483647.0) ? ScalarType::Int32 : ScalarType::Float32;
    case ScalarType::Float32:
    case ScalarType::Float64: return ScalarType::Float32;
    }
    return ScalarType::Float32;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Public entry points

Volume readVolume(const fs::path &file) {
    const std::string name = lowercase(file.filename().string());
    const std::string extension = lowercase(file.extension().string());
    if (endsWith(name, ".nii.gz")) return readNifti(file, true);
    if (extension == ".nii") return readNifti(file, false);
    if (extension == ".vti") return readVti(file);
    if (extension == ".vtk") return readLegacyVtk(file);
    if (extension == ".nrrd" || extension == ".nhdr") return readNrrd(file);
    if (extension == ".mhd" || extension == ".mha") return readMetaImage(file);
    if (extension == ".den") return readDen(file);
    fail(file, "unknown volume extension " + excerpt(extension) +
                   "; expected .vti, .vtk, .nrrd, .nhdr, .mhd, .mha, .nii, .nii.gz or .den (headerless files need an "
                   "explicit raw layout)");
}

Volume readRawVolume(const fs::path &file, const RawLayout &layout) {
    const uintmax_t fileSize = requireRegularFile(file);
    Grid grid{checkDims(file, {layout.dims[0], layout.dims[1], layout.dims[2]}), layout.type, layout.spacing,
              layout.origin};
    checkSpacingAndOrigin(file, grid);
    const uint64_t expected = uint64_t(layout.headerBytes) + grid.dataBytes();
    // Exact: a raw file has nothing else to say what it holds, so any difference means a wrong layout.
    if (fileSize != expected)
        fail(file, "size mismatch: a raw " + grid.describe() + " after " + std::to_string(layout.headerBytes) +
                       " header bytes needs " + std::to_string(expected) + " bytes but the file has " +
                       std::to_string(fileSize));
    const std::vector<unsigned char> data = readBytes(file, layout.headerBytes, size_t(grid.dataBytes()));
    Volume volume = emptyVolume(file, grid);
    volume.values.resize(grid.voxels());
    decodeSamples(data.data(), size_t(grid.voxels()), grid.type, layout.bigEndian, volume.values.data());
    return volume;
}

void writeVti(const Volume &volume, const fs::path &file) {
    checkWritable(volume, file);
    vtkNew<vtkImageData> image;
    image->SetDimensions(volume.dims[0], volume.dims[1], volume.dims[2]);
    image->SetSpacing(volume.spacing.x, volume.spacing.y, volume.spacing.z);
    image->SetOrigin(volume.origin.x, volume.origin.y, volume.origin.z);
    // Integer volumes keep their type (a uint8 file stays a quarter the size); others go as float32.
    const ScalarType type = exactStorageType(volume);
    vtkSmartPointer<vtkDataArray> scalars = vtkSmartPointer<vtkDataArray>::Take(vtkDataArray::CreateDataArray(vtkTypeFromScalar(type)));
    scalars->SetName("values");
    scalars->SetNumberOfComponents(1);
    scalars->SetNumberOfTuples(vtkIdType(volume.values.size()));
    for (size_t i = 0; i < volume.values.size(); ++i) scalars->SetTuple1(vtkIdType(i), double(volume.values[i]));
    image->GetPointData()->SetScalars(scalars);

    VtkMessages messages;
    vtkNew<vtkXMLImageDataWriter> writer;
    messages.watch(writer.Get());
    writer->SetInputData(image);
    writer->SetFileName(file.c_str());
    writer->SetDataModeToAppended();
    writer->EncodeAppendedDataOff();  // raw appended bytes: no base64 inflation
    if (writer->Write() != 1 || messages.sawError()) fail(file, "cannot write: " + messages.first());
}

void writeDen(const Volume &volume, const fs::path &file) {
    checkWritable(volume, file);
    for (int axis = 0; axis < 3; ++axis)
        if (volume.dims[axis] > std::numeric_limits<int16_t>::max())
            fail(file, "cannot write: .den stores dimensions as int16, and dimension " + std::to_string(axis) + " is " +
                           std::to_string(volume.dims[axis]));
    if (volume.voxelCount() > uint64_t(std::numeric_limits<int32_t>::max()))
        fail(file, "cannot write: .den stores the voxel count as int32");

    // Little-endian with version 1, the layout of VolPack's write_den on the machines it runs on today.
    std::vector<unsigned char> header(denHeaderBytes, 0);
    const auto put16 = [&](size_t offset, int value) {
        header[offset] = uint8_t(value & 0xff);
        header[offset + 1] = uint8_t((value >> 8) & 0xff);
    };
    put16(0, 1);
    for (size_t axis = 0; axis < 3; ++axis) {
        const int length = volume.dims[axis], last = volume.dims[axis] - 1;
        // orig, extr and map ranges are all the whole volume: min 0, max length-1, len length.
        for (size_t group = 0; group < 3; ++group) {
            const size_t base = 2 + group * 18;
            put16(base + 6 + 2 * axis, last);
            put16(base + 12 + 2 * axis, length);
        }
    }
    const uint32_t mapLength = uint32_t(volume.voxelCount());
    for (size_t byte = 0; byte < 4; ++byte) header[denMapLengthOffset + 8 + byte] = uint8_t(mapLength >> (8 * byte));

    std::vector<unsigned char> samples(volume.values.size());
    std::transform(volume.values.begin(), volume.values.end(), samples.begin(), [](float value) {
        return std::isnan(value) ? uint8_t(0) : uint8_t(std::lround(std::clamp(value, 0.0f, 255.0f)));
    });
    std::ofstream output(file, std::ios::binary | std::ios::trunc);
    output.write(reinterpret_cast<const char *>(header.data()), std::streamsize(header.size()));
    output.write(reinterpret_cast<const char *>(samples.data()), std::streamsize(samples.size()));
    output.close();
    if (!output) fail(file, std::string("cannot write: ") + std::strerror(errno));
}

}  // namespace tierflow
