#pragma once
// What the volume readers of host/io share, one reader per format in volume_<format>.cpp:
// errors that name the file, untrusted header text, file sizes, the grid a header promises and
// the checks every reader applies to it, sample decoding, zlib lengths, and VTK's output checked
// against the header. Internal to host/io; the public entry points are in volume_io.h.
//
// Every reader parses and checks the header itself before a VTK reader sees the file. VTK's
// readers report problems as log messages and still hand back an image (often empty, sometimes
// garbage), leave GetErrorCode() at NoError, and allocate whatever size a header claims. So the
// sizes are checked here against the bytes the file really holds; VTK then decodes the samples
// and its output is checked against what the header promised. The VTK quirks that each format
// works around are noted in its file where they are handled.

#include "host/core/volume.h"
#include "host/io/vtk_messages.h"

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

class vtkDataArray;
class vtkImageData;

namespace tierflow::volume_format {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------
// Errors, files, text

/// Throws InputError "file: what".
[[noreturn]] void fail(const fs::path &file, const std::string &what);
std::string lowercase(std::string text);
std::string_view trim(std::string_view text);
std::vector<std::string> splitWords(std::string_view text);
/// Header text is untrusted: quote at most a short, printable excerpt of it in messages.
std::string excerpt(std::string_view text);
/// The whole text (trimmed, an optional '+') as a number, else nullopt.
std::optional<int64_t> parseInteger(std::string_view text);
std::optional<double> parseNumber(std::string_view text);
/// Size of a regular, readable file; fails naming it otherwise.
uintmax_t requireRegularFile(const fs::path &file);
/// A data file named by a header: errors name the header, which is what the user passed.
uintmax_t requireDataFile(const fs::path &header, const fs::path &dataFile);
std::vector<unsigned char> readBytes(const fs::path &file, uintmax_t offset, size_t count);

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
std::array<int, 3> checkDims(const fs::path &file, const std::vector<int64_t> &sizes);
void checkSpacingAndOrigin(const fs::path &file, const Grid &grid);
[[noreturn]] void failTruncated(const fs::path &file, const Grid &grid, uint64_t available, const char *what);
/// Refuses to write a volume whose fields disagree, which no reader could load back.
void checkWritable(const Volume &volume, const fs::path &file);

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

/// Converts `count` stored samples to float; `bigEndian` is the file's byte order.
void decodeSamples(const unsigned char *bytes, size_t count, ScalarType type, bool bigEndian, float *out);
/// A volume of the grid's shape and placement, without samples.
Volume emptyVolume(const fs::path &file, const Grid &grid);
/// Reverses the order of the rows in every slice, rows and slices as VTK's image had them.
void reverseRows(std::vector<float> &values, size_t rowLength, size_t rowsPerSlice);

// ---------------------------------------------------------------------------------------------
// zlib: the decompressed length must be known before a reader allocates what the header claims.

/// Inflates the gzip stream starting at `offset`, at most `limit` bytes, into `out` if given;
/// returns how many bytes it holds. Like VTK's readers (gzread), data that is not gzip passes
/// through unchanged.
uint64_t gzipRead(const fs::path &file, uintmax_t offset, uint64_t limit, std::vector<unsigned char> *out = nullptr);
/// Bytes a zlib or gzip stream of `compressedBytes` at `offset` inflates to, counting at most `limit`.
uint64_t inflatedLength(const fs::path &file, uintmax_t offset, uint64_t compressedBytes, uint64_t limit);

// ---------------------------------------------------------------------------------------------
// VTK's output, checked against the header

/// Runs a VTK image reader: an error event, an error code or no output fails naming the file.
template <typename Reader> vtkImageData *runReader(const fs::path &file, Reader *reader, VtkMessages &messages) {
    std::string printed;
    {
        StreamCapture capture(std::cerr);
        reader->Update();
        printed = capture.firstLine();
    }
    if (messages.sawError() || reader->GetErrorCode() != 0)
        fail(file, std::string(reader->GetClassName()) + " failed: " + messages.first());
    // MetaIO reports a failed inflate or read only on std::cerr, and VTK then hands back the
    // allocated, unfilled image as if all went well.
    if (!printed.empty()) fail(file, std::string(reader->GetClassName()) + " failed: " + printed);
    vtkImageData *image = reader->GetOutput();
    if (image == nullptr) fail(file, std::string(reader->GetClassName()) + " returned no image: " + messages.first());
    return image;
}

std::optional<ScalarType> scalarTypeFromVtk(int vtkType);
int vtkTypeFromScalar(ScalarType type);
/// The active point scalars, else the first point array, else null.
vtkDataArray *pointScalars(vtkImageData *image);
/// Which of VTK's output checks apply: NRRD's reader regroups axes (see readNrrd).
enum class ShapeCheck { Exact, ValueCountOnly };
/// Copies VTK's decoded samples after checking they are the grid the header promised.
void copyFromImage(const fs::path &file, vtkImageData *image, const Grid &grid, ShapeCheck check, Volume &volume);

/// The common tail of the readers that hand a checked file to VTK: a fresh `Reader` on `file`,
/// its messages watched, its image copied into a volume of `grid`; `inspect(reader, image,
/// volume)` then reads what else the format keeps in the reader (NIfTI's placement, NRRD's rows).
template <typename Reader, typename Inspect>
Volume readThroughVtk(const fs::path &file, const Grid &grid, ShapeCheck check, Inspect inspect) {
    VtkMessages messages;
    vtkNew<Reader> reader;
    messages.watch(reader.Get());
    reader->SetFileName(file.c_str());
    Volume volume = emptyVolume(file, grid);
    vtkImageData *image = runReader(file, reader.Get(), messages);
    copyFromImage(file, image, grid, check, volume);
    inspect(*reader, image, volume);
    return volume;
}
template <typename Reader> Volume readThroughVtk(const fs::path &file, const Grid &grid, ShapeCheck check) {
    return readThroughVtk<Reader>(file, grid, check, [](Reader &, vtkImageData *, Volume &) {});
}

// ---------------------------------------------------------------------------------------------
// One reader per format, each in volume_<format>.cpp

Volume readDen(const fs::path &file);
Volume readNrrd(const fs::path &file);
Volume readMetaImage(const fs::path &file);
Volume readNifti(const fs::path &file, bool gzipped);
Volume readLegacyVtk(const fs::path &file);
Volume readVti(const fs::path &file);

}  // namespace tierflow::volume_format
