// Volume readers, writers and procedural volumes.
//
// Every file is written by this test, byte by byte, from the format's specification (NRRD,
// MetaImage, NIfTI-1/2, legacy VTK, VTK XML, VolPack .den): the test links only tierflow_lib,
// and files built independently of VTK's writers check the readers against the formats rather
// than against VTK's own conventions. Compressed files use stored (uncompressed) deflate
// blocks, which every inflater must accept, so no zlib is needed here.

#include "host/core/input_error.h"
#include "host/io/volume_io.h"
#include "support.h"

#include <doctest/doctest.h>

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <numbers>
#include <random>
#include <sstream>
#include <string>

namespace fs = std::filesystem;
using tierflow::InputError;
using tierflow::ScalarType;
using tierflow::Volume;

namespace {

// ---------------------------------------------------------------------------------------------
// Scratch files

/// A directory of its own under the system temp dir, removed with everything in it.
class TempDir {
  public:
    TempDir() {
        static std::atomic<int> counter{0};
        const auto unique = std::to_string(::getpid()) + "_" + std::to_string(counter++) + "_" +
                            std::to_string(std::random_device{}());
        path_ = fs::temp_directory_path() / ("tierflow_test_volume_io_" + unique);
        fs::create_directories(path_);
    }
    ~TempDir() {
        std::error_code ignored;
        fs::remove_all(path_, ignored);
    }
    TempDir(const TempDir &) = delete;
    TempDir &operator=(const TempDir &) = delete;
    fs::path operator/(const std::string &name) const { return path_ / name; }

  private:
    fs::path path_;
};

void writeFile(const fs::path &file, const std::string &bytes) {
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), std::streamsize(bytes.size()));
    REQUIRE(out.good());
}

std::string readFile(const fs::path &file) {
    std::ifstream in(file, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
}

/// Appends values in a chosen byte order.
template <typename T> void append(std::string &bytes, T value, bool bigEndian = false) {
    char raw[sizeof(T)];
    std::memcpy(raw, &value, sizeof(T));
    if (bigEndian != (std::endian::native == std::endian::big)) std::reverse(raw, raw + sizeof(T));
    bytes.append(raw, sizeof(T));
}

template <typename T> void store(std::string &bytes, size_t offset, T value, bool bigEndian = false) {
    std::string encoded;
    append(encoded, value, bigEndian);
    bytes.replace(offset, sizeof(T), encoded);
}

// ---------------------------------------------------------------------------------------------
// Stored-block gzip and zlib streams (RFC 1950-1952)

uint32_t crc32(const std::string &data) {
    uint32_t crc = 0xffffffffu;
    for (unsigned char byte : data) {
        crc ^= byte;
        for (int bit = 0; bit < 8; ++bit) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

uint32_t adler32(const std::string &data) {
    uint32_t a = 1, b = 0;
    for (unsigned char byte : data) {
        a = (a + byte) % 65521;
        b = (b + a) % 65521;
    }
    return b << 16 | a;
}

std::string storedDeflate(const std::string &data) {
    std::string out;
    size_t position = 0;
    do {
        const size_t length = std::min<size_t>(65535, data.size() - position);
        const bool last = position + length == data.size();
        out += char(last ? 1 : 0);  // BFINAL, BTYPE 00 (stored)
        append(out, uint16_t(length));
        append(out, uint16_t(~length));
        out.append(data, position, length);
        position += length;
    } while (position < data.size());
    return out;
}

std::string gzipStored(const std::string &data) {
    std::string out = {'\x1f', '\x8b', '\x08', '\0', '\0', '\0', '\0', '\0', '\0', '\x03'};
    out += storedDeflate(data);
    append(out, crc32(data));
    append(out, uint32_t(data.size()));
    return out;
}

std::string zlibStored(const std::string &data) {
    std::string out = {'\x78', '\x01'};
    out += storedDeflate(data);
    append(out, adler32(data), true);
    return out;
}

// ---------------------------------------------------------------------------------------------
// A reference grid: 11x3x2 (the fastest axis above 9, see the NRRD case), anisotropic spacing

const std::array<int, 3> refDims{11, 3, 2};
const glm::dvec3 refSpacing{0.5, 1.5, 2.5};
const glm::dvec3 refOrigin{-1.0, 0.25, 2.0};
constexpr size_t refVoxels = 11 * 3 * 2;

/// Integer values that span negatives, so that signedness and byte order both matter.
double refValue(size_t index, ScalarType type) {
    switch (type) {
    case ScalarType::UInt8: return double(index * 3 + 7);
    case ScalarType::Int8: return double(int(index) * 3 - 90);
    case ScalarType::UInt16: return double(index * 997 + 3);
    case ScalarType::Int16: return double(int(index) * 499 - 16000);
    case ScalarType::UInt32: return double(index * 65537 + 1);
    case ScalarType::Int32: return double(int(index) * 70001 - 2000000);
    case ScalarType::Float32:
    case ScalarType::Float64: return double(index) * 0.25 - 3.0;
    }
    return 0.0;
}

/// The samples of the reference grid in a file's byte order; `nanAt` makes one float sample NaN.
std::string refSamples(ScalarType type, bool bigEndian, size_t count = refVoxels,
                       size_t nanAt = std::numeric_limits<size_t>::max()) {
    std::string bytes;
    for (size_t i = 0; i < count; ++i) {
        const double value = i == nanAt ? std::numeric_limits<double>::quiet_NaN() : refValue(i, type);
        switch (type) {
        case ScalarType::UInt8: append(bytes, uint8_t(value), bigEndian); break;
        case ScalarType::Int8: append(bytes, int8_t(value), bigEndian); break;
        case ScalarType::UInt16: append(bytes, uint16_t(value), bigEndian); break;
        case ScalarType::Int16: append(bytes, int16_t(value), bigEndian); break;
        case ScalarType::UInt32: append(bytes, uint32_t(value), bigEndian); break;
        case ScalarType::Int32: append(bytes, int32_t(value), bigEndian); break;
        case ScalarType::Float32: append(bytes, float(value), bigEndian); break;
        case ScalarType::Float64: append(bytes, value, bigEndian); break;
        }
    }
    return bytes;
}

void checkGrid(const Volume &volume, std::array<int, 3> dims, glm::dvec3 spacing, glm::dvec3 origin) {
    CHECK(volume.dims == dims);
    CHECK(volume.values.size() == volume.voxelCount());
    for (int axis = 0; axis < 3; ++axis) {
        CAPTURE(axis);
        CHECK(volume.spacing[axis] == doctest::Approx(spacing[axis]).epsilon(1e-12));
        CHECK(volume.origin[axis] == doctest::Approx(origin[axis]).epsilon(1e-12));
    }
}

/// Every sample equals the reference exactly (all reference values are exact in float).
void checkRefValues(const Volume &volume, ScalarType type, size_t nanAt = std::numeric_limits<size_t>::max()) {
    REQUIRE(volume.values.size() == refVoxels);
    CHECK(volume.storedType == type);
    size_t mismatches = 0, firstMismatch = 0;
    for (size_t i = 0; i < refVoxels; ++i) {
        const bool ok = i == nanAt ? std::isnan(volume.values[i]) : volume.values[i] == float(refValue(i, type));
        if (!ok && mismatches++ == 0) firstMismatch = i;
    }
    CAPTURE(firstMismatch);
    CHECK(mismatches == 0);
    // Spot checks through at(), which also fixes the x-fastest order.
    CHECK(volume.at(0, 0, 0) == float(refValue(0, type)));
    CHECK(volume.at(10, 0, 0) == float(refValue(10, type)));
    CHECK(volume.at(0, 1, 0) == float(refValue(11, type)));
    CHECK(volume.at(10, 2, 1) == float(refValue(65, type)));
}

/// The message of the InputError that `call` throws, or a marker that it threw none. Any other
/// exception escapes and fails the test: readers must throw nothing but InputError for bad input.
std::string inputErrorOf(const std::function<void()> &call) {
    try {
        call();
    } catch (const InputError &error) {
        return error.what();
    }
    return "(no InputError thrown)";
}

bool contains(const std::string &text, const std::string &part) { return text.find(part) != std::string::npos; }

/// One line, naming the file, and saying what went wrong.
#define CHECK_INPUT_ERROR(call, file, fragment)                                                   \
    do {                                                                                          \
        const std::string message_ = inputErrorOf([&] { (void)(call); });                        \
        INFO("message: ", message_);                                                              \
        CHECK(contains(message_, fs::path(file).string()));                                       \
        CHECK(contains(message_, fragment));                                                      \
        CHECK(!contains(message_, "\n"));                                                         \
    } while (false)

// ---------------------------------------------------------------------------------------------
// Format builders

std::string nrrdHeader(const std::string &type, const std::string &sizes, const std::string &extra = "") {
    const int dimension = int(std::count(sizes.begin(), sizes.end(), ' ')) + 1;
    return "NRRD0004\n# written by test_volume_io\ntype: " + type + "\ndimension: " + std::to_string(dimension) +
           "\nsizes: " + sizes + "\n" + extra;
}

/// `file` reads as the reference grid (refDims, refSpacing, `origin`) holding the reference values of `type`.
void checkReadsReference(const fs::path &file, ScalarType type, glm::dvec3 origin) {
    const Volume volume = tierflow::readVolume(file);
    checkGrid(volume, refDims, refSpacing, origin);
    checkRefValues(volume, type);
}

std::string metaHeader(const std::string &elementType, const std::string &dimSize, const std::string &extra,
                       const std::string &dataFile = "LOCAL") {
    const int ndims = int(std::count(dimSize.begin(), dimSize.end(), ' ')) + 1;
    return "ObjectType = Image\nNDims = " + std::to_string(ndims) + "\nDimSize = " + dimSize +
           "\nElementType = " + elementType + "\nBinaryData = True\n" + extra + "ElementDataFile = " + dataFile + "\n";
}

/// A NIfTI-1 header (nifti1.h offsets) plus the 4 extension bytes, data at vox_offset 352.
struct Nifti1 {
    std::array<int16_t, 8> dim{3, 11, 3, 2, 1, 1, 1, 1};
    int16_t datatype = 4;  // int16
    int16_t bitpix = 16;
    std::array<float, 8> pixdim{1, 0.5f, 1.5f, 2.5f, 1, 1, 1, 1};  // pixdim[0] is qfac
    float voxOffset = 352;
    float sclSlope = 0, sclInter = 0;
    int16_t qformCode = 1, sformCode = 0;
    glm::vec3 qoffset{-1.0f, 0.25f, 2.0f};
    std::array<std::array<float, 4>, 3> srow{};
    bool bigEndian = false;

    std::string bytes() const {
        std::string header(352, '\0');
        store(header, 0, int32_t(348), bigEndian);
        for (size_t i = 0; i < 8; ++i) store(header, 40 + 2 * i, dim[i], bigEndian);
        store(header, 70, datatype, bigEndian);
        store(header, 72, bitpix, bigEndian);
        for (size_t i = 0; i < 8; ++i) store(header, 76 + 4 * i, pixdim[i], bigEndian);
        store(header, 108, voxOffset, bigEndian);
        store(header, 112, sclSlope, bigEndian);
        store(header, 116, sclInter, bigEndian);
        store(header, 252, qformCode, bigEndian);
        store(header, 254, sformCode, bigEndian);
        // quatern_b/c/d stay 0: the identity rotation.
        for (int axis = 0; axis < 3; ++axis) store(header, 268 + 4 * size_t(axis), qoffset[axis], bigEndian);
        for (size_t row = 0; row < 3; ++row)
            for (size_t column = 0; column < 4; ++column) store(header, 280 + 16 * row + 4 * column, srow[row][column], bigEndian);
        header.replace(344, 4, std::string("n+1\0", 4));
        return header;
    }
};

std::string legacyVtk(const std::string &format, const std::string &type, const std::string &dims, int points,
                      const std::string &data) {
    return "# vtk DataFile Version 3.0\nwritten by test_volume_io\n" + format +
           "\nDATASET STRUCTURED_POINTS\nDIMENSIONS " + dims + "\nSPACING 0.5 1.5 2.5\nORIGIN -1 0.25 2\nPOINT_DATA " +
           std::to_string(points) + "\nSCALARS values " + type + " 1\nLOOKUP_TABLE default\n" + data;
}

std::string denHeader(int16_t x, int16_t y, int16_t z, int32_t mapLength, bool bigEndian) {
    std::string header;
    append(header, int16_t(1), bigEndian);
    for (int group = 0; group < 3; ++group) {
        for (int16_t value : {int16_t(0), int16_t(0), int16_t(0)}) append(header, value, bigEndian);
        for (int16_t value : {int16_t(x - 1), int16_t(y - 1), int16_t(z - 1)}) append(header, value, bigEndian);
        for (int16_t value : {x, y, z}) append(header, value, bigEndian);
    }
    append(header, int16_t(0), bigEndian);  // map_warps
    append(header, mapLength, bigEndian);
    return header;
}

double marschnerLobbReference(double x, double y, double z) {
    const double pi = std::numbers::pi, r = std::sqrt(x * x + y * y);
    const double rhoR = std::cos(2.0 * pi * 6.0 * std::cos(pi * r / 2.0));
    return (1.0 - std::sin(pi * z / 2.0) + 0.25 * (1.0 + rhoR)) / (2.0 * 1.25);
}

}  // namespace

// =============================================================================================

TEST_CASE("scalar types name themselves and know their size" * doctest::timeout(10)) {
    CHECK(tierflow::to_string(ScalarType::UInt8) == "uint8");
    CHECK(tierflow::to_string(ScalarType::Int16) == "int16");
    CHECK(tierflow::to_string(ScalarType::Float64) == "float64");
    CHECK(tierflow::scalarBytes(ScalarType::Int8) == 1);
    CHECK(tierflow::scalarBytes(ScalarType::UInt16) == 2);
    CHECK(tierflow::scalarBytes(ScalarType::Int32) == 4);
    CHECK(tierflow::scalarBytes(ScalarType::Float32) == 4);
    CHECK(tierflow::scalarBytes(ScalarType::Float64) == 8);
}

TEST_CASE("range skips NaN and infinities, and is {0,0} without finite values" * doctest::timeout(10)) {
    Volume volume;
    volume.dims = {5, 1, 1};
    const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
    volume.values = {nan, 3.0f, -2.5f, inf, 7.0f};
    CHECK(volume.range() == std::array<float, 2>{-2.5f, 7.0f});
    volume.values = {nan, -inf, nan, inf, nan};
    CHECK(volume.range() == std::array<float, 2>{0.0f, 0.0f});
}

// ---------------------------------------------------------------------------------------------
// Procedural volumes

TEST_CASE("Marschner-Lobb matches the analytic function on its grid" * doctest::timeout(30)) {
    const Volume volume = tierflow::marschnerLobb(41);
    checkGrid(volume, {41, 41, 41}, glm::dvec3(0.05), glm::dvec3(-1.0));
    CHECK(volume.worldMax().x == doctest::Approx(1.0));
    // The centre: r = 0 gives rho_r = cos(12 pi) = 1, so (1 - 0 + 0.25 * 2) / 2.5.
    CHECK(volume.at(20, 20, 20) == doctest::Approx(0.6).epsilon(1e-6));
    const std::array<std::array<int, 3>, 6> points{{{0, 0, 0}, {40, 40, 40}, {40, 0, 20}, {7, 33, 2}, {20, 3, 39}, {13, 27, 20}}};
    for (const auto &p : points) {
        CAPTURE(p);
        const double x = -1.0 + 0.05 * p[0], y = -1.0 + 0.05 * p[1], z = -1.0 + 0.05 * p[2];
        CHECK(volume.at(p[0], p[1], p[2]) == doctest::Approx(marschnerLobbReference(x, y, z)).epsilon(1e-6));
    }
    const auto range = volume.range();
    CHECK(range[0] >= 0.0f);
    CHECK(range[1] <= 1.0f);
    CHECK(range[1] > 0.9f);  // the function reaches (2 + 0.5) / 2.5 = 1 at z = -1, r where rho_r = 1
    CHECK_INPUT_ERROR(tierflow::marschnerLobb(1), "marschner-lobb", "n is 1");
    CHECK_INPUT_ERROR(tierflow::marschnerLobb(-4), "marschner-lobb", "n is -4");
}

TEST_CASE("sphere volume is inside within the radius, in world units" * doctest::timeout(10)) {
    const Volume volume = tierflow::sphereVolume({9, 9, 9}, glm::dvec3(1.0), glm::dvec3(0.0), glm::dvec3(4.0), 2.0, 1.0f, 0.0f);
    CHECK(volume.at(4, 4, 4) == 1.0f);
    CHECK(volume.at(6, 4, 4) == 1.0f);  // exactly on the surface counts as inside
    CHECK(volume.at(7, 4, 4) == 0.0f);
    CHECK(volume.at(0, 0, 0) == 0.0f);
    // Integer points with x^2 + y^2 + z^2 <= 4: 1 + 6 + 12 + 8 + 6.
    CHECK(std::count(volume.values.begin(), volume.values.end(), 1.0f) == 33);

    // Anisotropic: sample (i, j, k) sits at origin + (0.5 i, 1 j, 2 k).
    const Volume stretched = tierflow::sphereVolume({9, 9, 9}, {0.5, 1.0, 2.0}, {-2.0, -4.0, -8.0}, glm::dvec3(0.0), 2.0, 5.0f, -1.0f);
    CHECK(stretched.at(4, 4, 4) == 5.0f);  // world (0, 0, 0)
    CHECK(stretched.at(8, 4, 4) == 5.0f);  // world (2, 0, 0)
    CHECK(stretched.at(4, 7, 4) == -1.0f); // world (0, 3, 0)
    CHECK(stretched.at(4, 4, 5) == 5.0f);  // world (0, 0, 2)
    CHECK(stretched.at(4, 4, 6) == -1.0f); // world (0, 0, 4)
    CHECK_INPUT_ERROR(tierflow::sphereVolume({4, 4, 4}, glm::dvec3(1.0), glm::dvec3(0.0), glm::dvec3(0.0), -1.0, 1, 0),
                      "procedural:sphere", "radius");
}

TEST_CASE("constant and box volumes, and their argument checks" * doctest::timeout(10)) {
    const Volume constant = tierflow::constantVolume({3, 4, 5}, {1.0, 2.0, 3.0}, {1.0, 1.0, 1.0}, 2.5f);
    checkGrid(constant, {3, 4, 5}, {1.0, 2.0, 3.0}, {1.0, 1.0, 1.0});
    CHECK(std::all_of(constant.values.begin(), constant.values.end(), [](float v) { return v == 2.5f; }));
    CHECK(constant.worldMax() == glm::dvec3(3.0, 7.0, 13.0));

    const Volume box = tierflow::boxVolume({5, 4, 3}, glm::dvec3(1.0), glm::dvec3(0.0), {1.0, 1.0, 0.0}, {3.0, 2.0, 0.0}, 9.0f, 0.0f);
    CHECK(std::count(box.values.begin(), box.values.end(), 9.0f) == 3 * 2 * 1);  // bounds are inclusive
    CHECK(box.at(1, 1, 0) == 9.0f);
    CHECK(box.at(3, 2, 0) == 9.0f);
    CHECK(box.at(4, 2, 0) == 0.0f);
    CHECK(box.at(2, 2, 1) == 0.0f);

    CHECK_INPUT_ERROR(tierflow::constantVolume({0, 4, 4}, glm::dvec3(1.0), glm::dvec3(0.0), 1.0f), "procedural:constant", "must be >= 1");
    CHECK_INPUT_ERROR(tierflow::constantVolume({4, -2, 4}, glm::dvec3(1.0), glm::dvec3(0.0), 1.0f), "procedural:constant", "is -2");
    CHECK_INPUT_ERROR(tierflow::constantVolume({4, 4, 4}, {1.0, 0.0, 1.0}, glm::dvec3(0.0), 1.0f), "procedural:constant", "spacing");
    CHECK_INPUT_ERROR(tierflow::constantVolume({4, 4, 4}, {1.0, 1.0, -3.0}, glm::dvec3(0.0), 1.0f), "procedural:constant", "spacing");
    // Refused before any allocation: 2048^3 = 2^33 voxels.
    CHECK_INPUT_ERROR(tierflow::constantVolume({2048, 2048, 2048}, glm::dvec3(1.0), glm::dvec3(0.0), 1.0f), "procedural:constant", "2^31");
    CHECK_INPUT_ERROR(tierflow::boxVolume({4, 4, 4}, glm::dvec3(1.0), glm::dvec3(0.0), glm::dvec3(2.0), glm::dvec3(1.0), 1, 0),
                      "procedural:box", "minimum exceeds maximum");
}

// ---------------------------------------------------------------------------------------------
// VTK XML image data

TEST_CASE("vti: writeVti round trip keeps geometry, float values and NaN" * doctest::timeout(30)) {
    TempDir dir;
    Volume volume;
    volume.dims = refDims;
    volume.spacing = refSpacing;
    volume.origin = refOrigin;
    for (size_t i = 0; i < refVoxels; ++i) volume.values.push_back(float(refValue(i, ScalarType::Float32)));
    volume.values[17] = std::numeric_limits<float>::quiet_NaN();
    const fs::path file = dir / "float.vti";
    tierflow::writeVti(volume, file);
    const Volume read = tierflow::readVolume(file);
    checkGrid(read, refDims, refSpacing, refOrigin);
    checkRefValues(read, ScalarType::Float32, 17);
    CHECK(read.source == file.string());

    // Integer volumes keep their type, so a uint8 file reads back as uint8.
    for (ScalarType type : {ScalarType::UInt8, ScalarType::Int16, ScalarType::UInt16}) {
        CAPTURE(tierflow::to_string(type));
        Volume typed = volume;
        typed.storedType = type;
        for (size_t i = 0; i < refVoxels; ++i) typed.values[i] = float(refValue(i, type));
        const fs::path typedFile = dir / ("typed_" + tierflow::to_string(type) + ".VTI");  // extensions ignore case
        tierflow::writeVti(typed, typedFile);
        const Volume back = tierflow::readVolume(typedFile);
        checkGrid(back, refDims, refSpacing, refOrigin);
        checkRefValues(back, type);
    }
}

TEST_CASE("vti: a hand-written file whose extent does not start at 0" * doctest::timeout(30)) {
    TempDir dir;
    const fs::path file = dir / "extent.vti";
    std::string values;
    for (int i = 0; i < 24; ++i) values += std::to_string(i * 100 - 1000) + " ";
    writeFile(file, "<?xml version=\"1.0\"?>\n"
                    "<VTKFile type=\"ImageData\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
                    "  <ImageData WholeExtent=\"2 5 0 2 1 2\" Origin=\"10 20 30\" Spacing=\"0.5 1 2\">\n"
                    "    <Piece Extent=\"2 5 0 2 1 2\">\n"
                    "      <PointData Scalars=\"density\">\n"
                    "        <DataArray type=\"Int16\" Name=\"density\" format=\"ascii\">" +
                        values +
                        "</DataArray>\n"
                        "      </PointData>\n"
                        "    </Piece>\n"
                        "  </ImageData>\n"
                        "</VTKFile>\n");
    const Volume volume = tierflow::readVolume(file);
    // The first sample is at index (2, 0, 1): origin + (2 * 0.5, 0, 1 * 2).
    checkGrid(volume, {4, 3, 2}, {0.5, 1.0, 2.0}, {11.0, 20.0, 32.0});
    CHECK(volume.storedType == ScalarType::Int16);
    CHECK(volume.at(0, 0, 0) == -1000.0f);
    CHECK(volume.at(3, 0, 0) == -700.0f);
    CHECK(volume.at(0, 1, 0) == -600.0f);
    CHECK(volume.at(3, 2, 1) == 1300.0f);
}

TEST_CASE("vti: truncated, multi-component and malformed files are refused" * doctest::timeout(30)) {
    TempDir dir;
    const Volume volume = tierflow::marschnerLobb(24);
    const fs::path whole = dir / "whole.vti";
    tierflow::writeVti(volume, whole);
    const std::string bytes = readFile(whole);
    const fs::path cut = dir / "cut.vti";
    writeFile(cut, bytes.substr(0, bytes.size() / 2));
    CHECK_INPUT_ERROR(tierflow::readVolume(cut), cut, "truncated: DataArray 'values' claims");

    const fs::path vectors = dir / "vectors.vti";
    writeFile(vectors, "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"0.1\">\n"
                       "<ImageData WholeExtent=\"0 1 0 0 0 0\" Origin=\"0 0 0\" Spacing=\"1 1 1\">\n"
                       "<Piece Extent=\"0 1 0 0 0 0\"><PointData Vectors=\"v\">\n"
                       "<DataArray type=\"Float32\" Name=\"v\" NumberOfComponents=\"3\" format=\"ascii\">1 2 3 4 5 6</DataArray>\n"
                       "</PointData></Piece></ImageData></VTKFile>\n");
    CHECK_INPUT_ERROR(tierflow::readVolume(vectors), vectors, "components");

    const fs::path garbage = dir / "garbage.vti";
    writeFile(garbage, "this is not XML at all");
    CHECK_INPUT_ERROR(tierflow::readVolume(garbage), garbage, "vtkXMLImageDataReader");

    const fs::path huge = dir / "huge.vti";
    writeFile(huge, "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"0.1\">\n"
                    "<ImageData WholeExtent=\"0 99999 0 99999 0 99999\" Origin=\"0 0 0\" Spacing=\"1 1 1\">\n"
                    "<Piece Extent=\"0 99999 0 99999 0 99999\"><PointData Scalars=\"s\">\n"
                    "<DataArray type=\"Float32\" Name=\"s\" format=\"ascii\">1 2 3</DataArray>\n"
                    "</PointData></Piece></ImageData></VTKFile>\n");
    CHECK_INPUT_ERROR(tierflow::readVolume(huge), huge, "2^31");

    // Issue 14, finding 10: a file without samples is small for its extent, but not truncated.
    const fs::path empty = dir / "no-point-data.vti";
    writeFile(empty, "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"0.1\">\n"
                     "<ImageData WholeExtent=\"0 99 0 99 0 99\" Origin=\"0 0 0\" Spacing=\"1 1 1\">\n"
                     "<Piece Extent=\"0 99 0 99 0 99\"></Piece></ImageData></VTKFile>\n");
    CHECK_INPUT_ERROR(tierflow::readVolume(empty), empty, "no point data");
}

// ---------------------------------------------------------------------------------------------
// Legacy VTK

TEST_CASE("legacy vtk: binary big-endian int16 and float with NaN" * doctest::timeout(30)) {
    TempDir dir;
    const fs::path shorts = dir / "shorts.vtk";
    writeFile(shorts, legacyVtk("BINARY", "short", "11 3 2", 66, refSamples(ScalarType::Int16, true)));
    const Volume volume = tierflow::readVolume(shorts);
    checkGrid(volume, refDims, refSpacing, refOrigin);
    checkRefValues(volume, ScalarType::Int16);

    const fs::path floats = dir / "floats.vtk";
    writeFile(floats, legacyVtk("BINARY", "float", "11 3 2", 66, refSamples(ScalarType::Float32, true, refVoxels, 40)));
    checkRefValues(tierflow::readVolume(floats), ScalarType::Float32, 40);
}

TEST_CASE("legacy vtk: ascii uint8" * doctest::timeout(30)) {
    TempDir dir;
    std::string text;
    for (size_t i = 0; i < refVoxels; ++i) text += std::to_string(int(refValue(i, ScalarType::UInt8))) + (i % 11 == 10 ? "\n" : " ");
    const fs::path file = dir / "bytes.vtk";
    writeFile(file, legacyVtk("ASCII", "unsigned_char", "11 3 2", 66, text));
    checkReadsReference(file, ScalarType::UInt8, refOrigin);
}

TEST_CASE("legacy vtk: truncated and lying headers" * doctest::timeout(30)) {
    TempDir dir;
    const std::string data = refSamples(ScalarType::Int16, true);
    const fs::path truncated = dir / "truncated.vtk";
    writeFile(truncated, legacyVtk("BINARY", "short", "11 3 2", 66, data.substr(0, 50)));
    CHECK_INPUT_ERROR(tierflow::readVolume(truncated), truncated, "truncated: header says 11x3x2 int16 (132 bytes) but only 50 bytes");

    const fs::path larger = dir / "larger.vtk";
    writeFile(larger, legacyVtk("BINARY", "short", "11 3 20", 660, data));
    CHECK_INPUT_ERROR(tierflow::readVolume(larger), larger, "truncated");

    const fs::path fewValues = dir / "few.vtk";
    writeFile(fewValues, legacyVtk("ASCII", "short", "11 3 2", 66, "1 2 3 4 5\n"));
    CHECK_INPUT_ERROR(tierflow::readVolume(fewValues), fewValues, "only 5 ascii values");

    const fs::path zero = dir / "zero.vtk";
    writeFile(zero, legacyVtk("BINARY", "short", "11 0 2", 0, ""));
    CHECK_INPUT_ERROR(tierflow::readVolume(zero), zero, "must be >= 1");

    const fs::path negative = dir / "negative.vtk";
    writeFile(negative, legacyVtk("BINARY", "short", "-11 3 2", -66, data));
    CHECK_INPUT_ERROR(tierflow::readVolume(negative), negative, "must be >= 1");

    const fs::path absurd = dir / "absurd.vtk";
    writeFile(absurd, legacyVtk("BINARY", "short", "100000 100000 100000", 0, data));
    CHECK_INPUT_ERROR(tierflow::readVolume(absurd), absurd, "2^31");

    const fs::path mismatch = dir / "mismatch.vtk";
    writeFile(mismatch, legacyVtk("BINARY", "short", "11 3 2", 65, data));
    CHECK_INPUT_ERROR(tierflow::readVolume(mismatch), mismatch, "POINT_DATA 65");

    const fs::path unknownType = dir / "type.vtk";
    writeFile(unknownType, legacyVtk("BINARY", "quaternion", "11 3 2", 66, data));
    CHECK_INPUT_ERROR(tierflow::readVolume(unknownType), unknownType, "unsupported scalar type");

    const fs::path polydata = dir / "poly.vtk";
    writeFile(polydata, "# vtk DataFile Version 3.0\npoly\nASCII\nDATASET POLYDATA\nPOINTS 0 float\n");
    CHECK_INPUT_ERROR(tierflow::readVolume(polydata), polydata, "STRUCTURED_POINTS");
}

// ---------------------------------------------------------------------------------------------
// NRRD

TEST_CASE("nrrd: attached raw uint16 little-endian with spacings" * doctest::timeout(30)) {
    TempDir dir;
    const fs::path file = dir / "u16.nrrd";
    writeFile(file, nrrdHeader("uint16", "11 3 2", "encoding: raw\nendian: little\nspacings: 0.5 1.5 2.5\n\n") +
                        refSamples(ScalarType::UInt16, false));
    checkReadsReference(file, ScalarType::UInt16, glm::dvec3(0.0));
}

TEST_CASE("nrrd: big-endian int16 with space directions and origin, CRLF lines" * doctest::timeout(30)) {
    TempDir dir;
    const fs::path file = dir / "space.NRRD";
    std::string header = nrrdHeader("short", "11 3 2",
                                    "encoding: raw\nendian: big\nspace: right-anterior-superior\n"
                                    "space directions: (0.5,0,0) (0,1.5,0) (0,0,2.5)\nspace origin: (-1,0.25,2)\n"
                                    "kinds: domain domain domain\n\n");
    std::string crlf;
    for (char c : header) crlf += c == '\n' ? std::string("\r\n") : std::string(1, c);
    writeFile(file, crlf + refSamples(ScalarType::Int16, true));
    checkReadsReference(file, ScalarType::Int16, refOrigin);
}

TEST_CASE("nrrd: detached header with float data and NaN" * doctest::timeout(30)) {
    TempDir dir;
    writeFile(dir / "floats.raw", refSamples(ScalarType::Float32, false, refVoxels, 5));
    const fs::path header = dir / "floats.nhdr";
    writeFile(header, nrrdHeader("float", "11 3 2", "encoding: raw\nendian: little\nspacings: 0.5 1.5 2.5\ndata file: floats.raw\n"));
    const Volume volume = tierflow::readVolume(header);
    checkGrid(volume, refDims, refSpacing, glm::dvec3(0.0));
    checkRefValues(volume, ScalarType::Float32, 5);

    const fs::path missing = dir / "missing.nhdr";
    writeFile(missing, nrrdHeader("float", "11 3 2", "encoding: raw\ndata file: nowhere.raw\n"));
    CHECK_INPUT_ERROR(tierflow::readVolume(missing), missing, "nowhere.raw");
}

TEST_CASE("nrrd: gzip, ascii, int8 and 2D volumes" * doctest::timeout(30)) {
    TempDir dir;
    const fs::path gzip = dir / "gzip.nrrd";
    writeFile(gzip, nrrdHeader("uint8", "11 3 2", "encoding: gzip\n\n") + gzipStored(refSamples(ScalarType::UInt8, false)));
    checkRefValues(tierflow::readVolume(gzip), ScalarType::UInt8);

    // zlib would read plain bytes through, and stop before a missing or wrong trailer.
    const std::string samples = refSamples(ScalarType::UInt8, false);
    const std::string stream = gzipStored(samples);
    const fs::path plain = dir / "plain.nrrd", cut = dir / "cut.nrrd", crc = dir / "crc.nrrd";
    writeFile(plain, nrrdHeader("uint8", "11 3 2", "encoding: gzip\n\n") + samples);
    CHECK_INPUT_ERROR(tierflow::readVolume(plain), plain, "not gzip-compressed");
    writeFile(cut, nrrdHeader("uint8", "11 3 2", "encoding: gzip\n\n") + stream.substr(0, stream.size() - 8));
    CHECK_INPUT_ERROR(tierflow::readVolume(cut), cut, "corrupt gzip data");
    std::string wrongCrc = stream;
    wrongCrc[wrongCrc.size() - 8] ^= 0x5a;
    writeFile(crc, nrrdHeader("uint8", "11 3 2", "encoding: gzip\n\n") + wrongCrc);
    CHECK_INPUT_ERROR(tierflow::readVolume(crc), crc, "corrupt gzip data");

    // VTK's own ascii path would parse these as header text and 8-bit characters.
    struct AsciiCase {
        const char *typeName;
        ScalarType type;
    };
    for (const AsciiCase &c : {AsciiCase{"int16", ScalarType::Int16}, AsciiCase{"uint8", ScalarType::UInt8}}) {
        const char *typeName = c.typeName;
        const ScalarType type = c.type;
        INFO("type: ", typeName);
        std::string text;
        for (size_t i = 0; i < refVoxels; ++i) text += std::to_string(int(refValue(i, type))) + "\n";
        const fs::path ascii = dir / (std::string("ascii_") + typeName + ".nrrd");
        writeFile(ascii, nrrdHeader(typeName, "11 3 2", "encoding: ascii\nspacings: 0.5 1.5 2.5\n\n") + text);
        const Volume volume = tierflow::readVolume(ascii);
        checkGrid(volume, refDims, refSpacing, glm::dvec3(0.0));
        checkRefValues(volume, type);
    }

    const fs::path int8 = dir / "int8.nrrd";
    writeFile(int8, nrrdHeader("signed char", "11 3 2", "encoding: raw\n\n") + refSamples(ScalarType::Int8, false));
    checkRefValues(tierflow::readVolume(int8), ScalarType::Int8);

    const fs::path flat = dir / "flat.nrrd";
    // As teem and ITK write 2D images: a 2D space with 2-vectors.
    writeFile(flat, nrrdHeader("uint8", "11 6",
                               "encoding: raw\nspace dimension: 2\nspace directions: (0.5,0) (0,1.5)\nspace origin: (4,5)\n\n") +
                        refSamples(ScalarType::UInt8, false));
    const Volume image = tierflow::readVolume(flat);
    checkGrid(image, {11, 6, 1}, {0.5, 1.5, 1.0}, {4.0, 5.0, 0.0});
    CHECK(image.values[65] == float(refValue(65, ScalarType::UInt8)));
}

TEST_CASE("nrrd: a fastest axis of 9 or fewer samples stays an axis" * doctest::timeout(30)) {
    // vtkNrrdReader reads it as vector components of a smaller image; the reader undoes that.
    TempDir dir;
    const fs::path file = dir / "narrow.nrrd";
    writeFile(file, nrrdHeader("uint8", "4 3 2", "encoding: raw\nspacings: 0.5 1.5 2.5\nspace dimension: 3\nspace origin: (1,2,3)\n\n") +
                        refSamples(ScalarType::UInt8, false, 24));
    const Volume volume = tierflow::readVolume(file);
    checkGrid(volume, {4, 3, 2}, refSpacing, {1.0, 2.0, 3.0});
    for (size_t i = 0; i < 24; ++i) CHECK(volume.values[i] == float(refValue(i, ScalarType::UInt8)));
    CHECK(volume.at(3, 2, 1) == float(refValue(23, ScalarType::UInt8)));
}

TEST_CASE("nrrd: 1D and narrow 2D volumes, on which vtkNrrdReader crashes" * doctest::timeout(30)) {
    // With the fastest axis taken as components, fewer than 2 axes are left for VTK's raw reader.
    TempDir dir;
    const fs::path line = dir / "line.nrrd";
    writeFile(line, nrrdHeader("short", "5", "encoding: raw\nendian: big\nspacings: 0.5\n\n") + refSamples(ScalarType::Int16, true, 5));
    const Volume lineVolume = tierflow::readVolume(line);
    checkGrid(lineVolume, {5, 1, 1}, {0.5, 1.0, 1.0}, glm::dvec3(0.0));
    for (size_t i = 0; i < 5; ++i) CHECK(lineVolume.values[i] == float(refValue(i, ScalarType::Int16)));

    writeFile(dir / "narrow.raw", refSamples(ScalarType::UInt8, false, 21));
    const fs::path narrow = dir / "narrow.nhdr";
    writeFile(narrow, nrrdHeader("uint8", "3 7", "encoding: raw\ndata file: narrow.raw\n"));
    const Volume narrowVolume = tierflow::readVolume(narrow);
    CHECK(narrowVolume.dims == std::array<int, 3>{3, 7, 1});
    CHECK(narrowVolume.at(2, 6, 0) == float(refValue(20, ScalarType::UInt8)));

    const fs::path packed = dir / "packed.nrrd";
    writeFile(packed, nrrdHeader("uint8", "2 2", "encoding: gzip\n\n") + gzipStored(refSamples(ScalarType::UInt8, false, 4)));
    const Volume packedVolume = tierflow::readVolume(packed);
    CHECK(packedVolume.dims == std::array<int, 3>{2, 2, 1});
    CHECK(packedVolume.at(1, 1, 0) == float(refValue(3, ScalarType::UInt8)));

    const fs::path shortLine = dir / "short.nrrd";
    writeFile(shortLine, nrrdHeader("short", "5", "encoding: raw\n\n") + refSamples(ScalarType::Int16, false, 4));
    CHECK_INPUT_ERROR(tierflow::readVolume(shortLine), shortLine, "truncated");
}

TEST_CASE("nrrd: left-handed spaces keep the file's row order" * doctest::timeout(30)) {
    // vtkNrrdReader flips y for these spaces without moving the origin; samples must stay where
    // origin + index * spacing puts them, for raw and gzip data and for a narrow fastest axis.
    TempDir dir;
    const std::string space = "space: left-anterior-superior\nspace directions: (0.5,0,0) (0,1.5,0) (0,0,2.5)\n";
    struct Case {
        const char *name, *sizes, *encoding;
        size_t count;
    };
    for (const Case &c : {Case{"raw", "11 3 2", "raw", refVoxels}, Case{"gzip", "11 3 2", "gzip", refVoxels},
                          Case{"narrow", "4 3 2", "raw", 24}}) {
        INFO("case: ", c.name);
        const std::string samples = refSamples(ScalarType::UInt8, false, c.count);
        const fs::path file = dir / (std::string("las_") + c.name + ".nrrd");
        writeFile(file, nrrdHeader("uint8", c.sizes, space + "encoding: " + c.encoding + "\n\n") +
                            (std::string(c.encoding) == "gzip" ? gzipStored(samples) : samples));
        const Volume volume = tierflow::readVolume(file);
        CHECK(volume.spacing == refSpacing);
        for (size_t i = 0; i < c.count; ++i) CHECK(volume.values[i] == float(refValue(i, ScalarType::UInt8)));
    }
}

TEST_CASE("nrrd: truncated and lying headers" * doctest::timeout(30)) {
    TempDir dir;
    const fs::path truncated = dir / "x.nrrd";
    writeFile(truncated, nrrdHeader("uint16", "64 64 64", "encoding: raw\nendian: little\n\n") + std::string(1000, '\x01'));
    // The exact wording the command-line tool shows.
    CHECK(inputErrorOf([&] { tierflow::readVolume(truncated); }) ==
          truncated.string() + ": truncated: header says 64x64x64 uint16 (524288 bytes) but only 1000 bytes of data follow");

    const fs::path gzip = dir / "gzip.nrrd";
    writeFile(gzip, nrrdHeader("uint8", "11 3 4", "encoding: gzip\n\n") + gzipStored(refSamples(ScalarType::UInt8, false)));
    CHECK_INPUT_ERROR(tierflow::readVolume(gzip), gzip, "only 66 bytes of decompressed gzip data");

    const fs::path cutGzip = dir / "cutgzip.nrrd";
    const std::string stream = gzipStored(refSamples(ScalarType::UInt8, false));
    writeFile(cutGzip, nrrdHeader("uint8", "11 3 2", "encoding: gzip\n\n") + stream.substr(0, stream.size() / 2));
    CHECK_INPUT_ERROR(tierflow::readVolume(cutGzip), cutGzip, "gzip");

    const fs::path shortRaw = dir / "short.raw";
    writeFile(shortRaw, std::string(10, '\0'));
    const fs::path detached = dir / "short.nhdr";
    writeFile(detached, nrrdHeader("float", "11 3 2", "encoding: raw\ndata file: short.raw\n"));
    CHECK_INPUT_ERROR(tierflow::readVolume(detached), detached, "truncated: header says 11x3x2 float32 (264 bytes) but only 10");

    const fs::path ascii = dir / "ascii.nrrd";
    writeFile(ascii, nrrdHeader("float", "11 3 2", "encoding: ascii\n\n") + "1 2 3\n");
    CHECK_INPUT_ERROR(tierflow::readVolume(ascii), ascii, "truncated");

    const std::string data = refSamples(ScalarType::UInt8, false);
    struct Lie {
        const char *name, *header, *fragment;
    };
    for (const Lie &lie : {Lie{"zero", "type: uint8\ndimension: 3\nsizes: 11 0 2\n", "must be >= 1"},
                           Lie{"negative", "type: uint8\ndimension: 3\nsizes: 11 -3 2\n", "is -3"},
                           Lie{"absurd", "type: uint8\ndimension: 3\nsizes: 100000 100000 100000\n", "2^31"},
                           Lie{"type", "type: quaternion\ndimension: 3\nsizes: 11 3 2\n", "unknown type"},
                           Lie{"int64", "type: int64\ndimension: 3\nsizes: 11 3 2\n", "unsupported type"},
                           Lie{"count", "type: uint8\ndimension: 3\nsizes: 11 3\n", "sizes has 2 entries"},
                           Lie{"order", "type: uint8\nsizes: 11 3 2\ndimension: 3\n", "before 'dimension'"},
                           Lie{"spacing", "type: uint8\ndimension: 3\nsizes: 11 3 2\nspacings: 1 0 1\n", "spacing on axis 1"},
                           Lie{"encoding", "type: uint8\ndimension: 3\nsizes: 11 3 2\nencoding: bzip2\n", "unsupported encoding"},
                           Lie{"vector", "type: uint8\ndimension: 3\nsizes: 3 11 2\nkinds: RGB-color domain domain\n", "RGB-color"},
                           Lie{"pattern", "type: uint8\ndimension: 3\nsizes: 11 3 2\ndata file: slice%n%n%n.raw 1 2 1\n", "several files"},
                           Lie{"empty", "type: uint8\ndimension: 3\nsizes: 11 3 2\ndata file: \n", "empty data file"},
                           Lie{"skip", "type: uint8\ndimension: 3\nsizes: 11 3 2\nbyte skip: -1\n", "byte skip"},
                           // vtkNrrdReader would read two data files, and crash on the second.
                           Lie{"repeat", "type: uint8\ndimension: 3\nsizes: 11 3 2\ndata file: a.raw\ndatafile: b.raw\n", "repeats"}}) {
        INFO("case: ", lie.name);
        const fs::path file = dir / (std::string("lie_") + lie.name + ".nrrd");
        writeFile(file, std::string("NRRD0004\n") + lie.header + "\n" + data);
        CHECK_INPUT_ERROR(tierflow::readVolume(file), file, lie.fragment);
    }
    const fs::path notNrrd = dir / "garbage.nrrd";
    writeFile(notNrrd, "P5 12 12 255\n");
    CHECK_INPUT_ERROR(tierflow::readVolume(notNrrd), notNrrd, "not a NRRD file");
}

// ---------------------------------------------------------------------------------------------
// MetaImage

TEST_CASE("mha: local uint16 and int8 data" * doctest::timeout(30)) {
    TempDir dir;
    const fs::path file = dir / "u16.mha";
    writeFile(file, metaHeader("MET_USHORT", "11 3 2", "ElementSpacing = 0.5 1.5 2.5\nOffset = -1 0.25 2\nBinaryDataByteOrderMSB = False\n") +
                        refSamples(ScalarType::UInt16, false));
    checkReadsReference(file, ScalarType::UInt16, refOrigin);

    const fs::path int8 = dir / "int8.mha";
    writeFile(int8, metaHeader("MET_CHAR", "11 3 2", "") + refSamples(ScalarType::Int8, false));
    checkRefValues(tierflow::readVolume(int8), ScalarType::Int8);
}

TEST_CASE("mhd: separate big-endian float file with NaN, and compressed local data" * doctest::timeout(30)) {
    TempDir dir;
    writeFile(dir / "floats.raw", refSamples(ScalarType::Float32, true, refVoxels, 60));
    const fs::path header = dir / "floats.mhd";
    writeFile(header, metaHeader("MET_FLOAT", "11 3 2", "ElementSpacing = 0.5 1.5 2.5\nPosition = -1 0.25 2\nElementByteOrderMSB = True\n",
                                 "floats.raw"));
    const Volume volume = tierflow::readVolume(header);
    checkGrid(volume, refDims, refSpacing, refOrigin);
    checkRefValues(volume, ScalarType::Float32, 60);

    const std::string compressed = zlibStored(refSamples(ScalarType::Int16, false));
    const fs::path packed = dir / "packed.mha";
    writeFile(packed, metaHeader("MET_SHORT", "11 3 2", "CompressedData = True\nCompressedDataSize = " + std::to_string(compressed.size()) + "\n") +
                          compressed);
    checkRefValues(tierflow::readVolume(packed), ScalarType::Int16);
}

TEST_CASE("mhd/mha: truncated and lying headers" * doctest::timeout(30)) {
    TempDir dir;
    const std::string data = refSamples(ScalarType::UInt16, false);
    const fs::path truncated = dir / "truncated.mha";
    writeFile(truncated, metaHeader("MET_USHORT", "11 3 2", "") + data.substr(0, 100));
    CHECK_INPUT_ERROR(tierflow::readVolume(truncated), truncated, "truncated: header says 11x3x2 uint16 (132 bytes) but only 100 bytes");

    writeFile(dir / "short.raw", data.substr(0, 7));
    const fs::path shortData = dir / "short.mhd";
    writeFile(shortData, metaHeader("MET_USHORT", "11 3 2", "", "short.raw"));
    CHECK_INPUT_ERROR(tierflow::readVolume(shortData), shortData, "only 7 bytes");

    const fs::path packed = dir / "packed.mha";
    const std::string deflated = zlibStored(data);
    writeFile(packed, metaHeader("MET_USHORT", "11 3 3",
                                 "CompressedData = True\nCompressedDataSize = " + std::to_string(deflated.size()) + "\n") +
                          deflated);
    CHECK_INPUT_ERROR(tierflow::readVolume(packed), packed, "decompressed");
    // Issue 14, finding 5: without CompressedDataSize MetaIO failed on stderr and the render went on.
    const fs::path unsized = dir / "unsized.mha";
    writeFile(unsized, metaHeader("MET_USHORT", "11 3 2", "CompressedData = True\n") + deflated);
    CHECK_INPUT_ERROR(tierflow::readVolume(unsized), unsized, "needs a CompressedDataSize line");
    // Issue 14, finding 1: string fields of 255 to 400 bytes overflowed MetaIO's buffers (abort).
    for (const char *key : {"Comment", "Name", "ObjectSubType", "AnatomicalOrientation"}) {
        for (size_t length : {255, 300, 370}) {
            INFO(key << " of " << length << " bytes");
            const fs::path commented = dir / "comment.mha";
            writeFile(commented, metaHeader("MET_USHORT", "11 3 2", std::string(key) + " = " + std::string(length, 'x') + "\n") + data);
            CHECK_INPUT_ERROR(tierflow::readVolume(commented), commented, "255-byte field buffers");
        }
        const fs::path fits = dir / "fits.mha";
        writeFile(fits, metaHeader("MET_USHORT", "11 3 2", std::string(key == std::string("Comment") ? "Comment" : "Name") +
                                                               " = " + std::string(254, 'x') + "\n") + data);
        CHECK(tierflow::readVolume(fits).voxelCount() == 66);
    }

    struct Lie {
        const char *name, *type, *dims, *extra, *fragment;
    };
    for (const Lie &lie : {Lie{"zero", "MET_USHORT", "11 0 2", "", "must be >= 1"},
                           Lie{"negative", "MET_USHORT", "-11 3 2", "", "is -11"},
                           Lie{"absurd", "MET_USHORT", "100000 100000 100000", "", "2^31"},
                           Lie{"type", "MET_QUATERNION", "11 3 2", "", "unsupported ElementType"},
                           Lie{"channels", "MET_USHORT", "11 3 2", "ElementNumberOfChannels = 3\n", "single-component"},
                           Lie{"spacing", "MET_USHORT", "11 3 2", "ElementSpacing = 1 1\n", "ElementSpacing has 2 values"},
                           Lie{"repeat", "MET_USHORT", "11 3 2", "DimSize = 100 100 100\n", "repeats"}}) {
        INFO("case: ", lie.name);
        const fs::path file = dir / (std::string("lie_") + lie.name + ".mha");
        writeFile(file, metaHeader(lie.type, lie.dims, lie.extra) + data);
        CHECK_INPUT_ERROR(tierflow::readVolume(file), file, lie.fragment);
    }
    const fs::path pattern = dir / "pattern.mhd";
    writeFile(pattern, metaHeader("MET_USHORT", "11 3 2", "", "slice%03d.raw 1 2 1"));
    CHECK_INPUT_ERROR(tierflow::readVolume(pattern), pattern, "single file name");
}

// ---------------------------------------------------------------------------------------------
// NIfTI

TEST_CASE("nii: NIfTI-1 int16 with qform origin, big-endian uint16, float with NaN" * doctest::timeout(30)) {
    TempDir dir;
    const fs::path file = dir / "shorts.nii";
    writeFile(file, Nifti1{}.bytes() + refSamples(ScalarType::Int16, false));
    checkReadsReference(file, ScalarType::Int16, refOrigin);

    Nifti1 big;
    big.bigEndian = true;
    big.datatype = 512;
    big.bitpix = 16;
    const fs::path bigFile = dir / "big.nii";
    writeFile(bigFile, big.bytes() + refSamples(ScalarType::UInt16, true));
    checkRefValues(tierflow::readVolume(bigFile), ScalarType::UInt16);

    Nifti1 floats;
    floats.datatype = 16;
    floats.bitpix = 32;
    const fs::path floatFile = dir / "floats.nii";
    writeFile(floatFile, floats.bytes() + refSamples(ScalarType::Float32, false, refVoxels, 33));
    checkRefValues(tierflow::readVolume(floatFile), ScalarType::Float32, 33);
}

TEST_CASE("nii.gz: gzip-compressed NIfTI-1 uint8" * doctest::timeout(30)) {
    TempDir dir;
    Nifti1 bytes;
    bytes.datatype = 2;
    bytes.bitpix = 8;
    const fs::path file = dir / "bytes.nii.gz";
    writeFile(file, gzipStored(bytes.bytes() + refSamples(ScalarType::UInt8, false)));
    checkReadsReference(file, ScalarType::UInt8, refOrigin);
}

TEST_CASE("nii: sform origin, scaling, NIfTI-2 and qfac -1" * doctest::timeout(30)) {
    TempDir dir;
    Nifti1 sform;
    sform.qformCode = 0;
    sform.sformCode = 1;
    sform.srow = {{{0.5f, 0, 0, 7}, {0, 1.5f, 0, 8}, {0, 0, 2.5f, 9}}};
    const fs::path sformFile = dir / "sform.nii";
    writeFile(sformFile, sform.bytes() + refSamples(ScalarType::Int16, false));
    checkGrid(tierflow::readVolume(sformFile), refDims, refSpacing, {7.0, 8.0, 9.0});

    // scl_slope / scl_inter define the real values: v = 2 * stored - 1.
    Nifti1 scaled;
    scaled.sclSlope = 2.0f;
    scaled.sclInter = -1.0f;
    const fs::path scaledFile = dir / "scaled.nii";
    writeFile(scaledFile, scaled.bytes() + refSamples(ScalarType::Int16, false));
    const Volume scaledVolume = tierflow::readVolume(scaledFile);
    CHECK(scaledVolume.storedType == ScalarType::Int16);
    CHECK(scaledVolume.at(0, 0, 0) == float(2 * refValue(0, ScalarType::Int16) - 1));
    CHECK(scaledVolume.at(10, 2, 1) == float(2 * refValue(65, ScalarType::Int16) - 1));

    // NIfTI-2 (nifti2.h offsets): 64-bit dims, double pixdim, vox_offset 544.
    std::string header(544, '\0');
    store(header, 0, int32_t(540));
    header.replace(4, 8, std::string("n+2\0\r\n\032\n", 8));
    store(header, 12, int16_t(2));  // uint8
    store(header, 14, int16_t(8));
    const std::array<int64_t, 8> dim{3, 11, 3, 2, 1, 1, 1, 1};
    const std::array<double, 8> pixdim{1, 0.5, 1.5, 2.5, 1, 1, 1, 1};
    for (size_t i = 0; i < 8; ++i) store(header, 16 + 8 * i, dim[i]);
    for (size_t i = 0; i < 8; ++i) store(header, 104 + 8 * i, pixdim[i]);
    store(header, 168, int64_t(544));
    const fs::path version2 = dir / "version2.nii";
    writeFile(version2, header + refSamples(ScalarType::UInt8, false));
    const Volume volume2 = tierflow::readVolume(version2);
    checkGrid(volume2, refDims, refSpacing, glm::dvec3(0.0));
    checkRefValues(volume2, ScalarType::UInt8);

    // qfac -1: VTK reverses the slices to keep (i, j, k) right-handed and moves the offset to the
    // new first slice, so world positions are unchanged: first slice at z = 2 - (2 - 1) * 2.5.
    Nifti1 flipped;
    flipped.pixdim[0] = -1.0f;
    const fs::path flippedFile = dir / "flipped.nii";
    writeFile(flippedFile, flipped.bytes() + refSamples(ScalarType::Int16, false));
    const Volume flippedVolume = tierflow::readVolume(flippedFile);
    checkGrid(flippedVolume, refDims, refSpacing, {-1.0, 0.25, -0.5});
    CHECK(flippedVolume.at(0, 0, 0) == float(refValue(33, ScalarType::Int16)));
    CHECK(flippedVolume.at(10, 2, 1) == float(refValue(32, ScalarType::Int16)));
}

TEST_CASE("nii: truncated and lying headers" * doctest::timeout(30)) {
    TempDir dir;
    const std::string data = refSamples(ScalarType::Int16, false);
    const fs::path truncated = dir / "truncated.nii";
    writeFile(truncated, Nifti1{}.bytes() + data.substr(0, 20));
    CHECK_INPUT_ERROR(tierflow::readVolume(truncated), truncated, "truncated: header says 11x3x2 int16 (132 bytes) but only 20 bytes");

    const fs::path truncatedGz = dir / "truncated.nii.gz";
    writeFile(truncatedGz, gzipStored(Nifti1{}.bytes() + data.substr(0, 20)));
    CHECK_INPUT_ERROR(tierflow::readVolume(truncatedGz), truncatedGz, "only 20 bytes of decompressed data");

    const fs::path shortHeader = dir / "header.nii";
    writeFile(shortHeader, Nifti1{}.bytes().substr(0, 100));
    CHECK_INPUT_ERROR(tierflow::readVolume(shortHeader), shortHeader, "348 bytes");

    struct Lie {
        const char *name, *fragment;
        std::function<void(Nifti1 &)> change;
    };
    const std::vector<Lie> lies{
        {"zero", "must be >= 1", [](Nifti1 &n) { n.dim[2] = 0; }},
        {"negative", "is -3", [](Nifti1 &n) { n.dim[2] = -3; }},
        {"absurd", "2^31", [](Nifti1 &n) { n.dim = {3, 30000, 30000, 30000, 1, 1, 1, 1}; }},
        {"type", "unsupported NIfTI datatype 1234", [](Nifti1 &n) { n.datatype = 1234; }},
        {"bitpix", "bitpix", [](Nifti1 &n) { n.bitpix = 8; }},
        {"time", "dim[4]", [](Nifti1 &n) { n.dim = {4, 11, 3, 2, 5, 1, 1, 1}; }},
        {"spacing", "spacing on axis 0", [](Nifti1 &n) { n.pixdim[1] = -2.0f; }},
        {"offset", "vox_offset", [](Nifti1 &n) { n.voxOffset = 100.0f; }},
    };
    for (const Lie &lie : lies) {
        INFO("case: ", lie.name);
        Nifti1 header;
        lie.change(header);
        const fs::path file = dir / (std::string("lie_") + lie.name + ".nii");
        writeFile(file, header.bytes() + data);
        CHECK_INPUT_ERROR(tierflow::readVolume(file), file, lie.fragment);
    }
    const fs::path notNifti = dir / "lie_magic.nii";
    writeFile(notNifti, "abcd" + Nifti1{}.bytes().substr(4) + data);
    CHECK_INPUT_ERROR(tierflow::readVolume(notNifti), notNifti, "not a NIfTI file");
}

// ---------------------------------------------------------------------------------------------
// VolPack .den

TEST_CASE("den: writeDen round trip clamps and rounds to uint8" * doctest::timeout(30)) {
    TempDir dir;
    Volume volume;
    volume.dims = refDims;
    volume.spacing = refSpacing;  // .den has no spacing: it reads back as 1
    for (size_t i = 0; i < refVoxels; ++i) volume.values.push_back(float(refValue(i, ScalarType::UInt8)));
    volume.values[0] = -5.0f;
    volume.values[1] = 300.0f;
    volume.values[2] = 12.6f;
    volume.values[3] = std::numeric_limits<float>::quiet_NaN();
    const fs::path file = dir / "round.den";
    tierflow::writeDen(volume, file);
    CHECK(fs::file_size(file) == 62 + refVoxels);
    const Volume read = tierflow::readVolume(file);
    checkGrid(read, refDims, glm::dvec3(1.0), glm::dvec3(0.0));
    CHECK(read.storedType == ScalarType::UInt8);
    CHECK(read.values[0] == 0.0f);
    CHECK(read.values[1] == 255.0f);
    CHECK(read.values[2] == 13.0f);
    CHECK(read.values[3] == 0.0f);
    for (size_t i = 4; i < refVoxels; ++i) CHECK(read.values[i] == float(refValue(i, ScalarType::UInt8)));
}

TEST_CASE("den: byte-swapped headers read too" * doctest::timeout(30)) {
    TempDir dir;
    const fs::path file = dir / "swapped.den";
    writeFile(file, denHeader(11, 3, 2, 66, true) + refSamples(ScalarType::UInt8, false));
    const Volume volume = tierflow::readVolume(file);
    checkGrid(volume, refDims, glm::dvec3(1.0), glm::dvec3(0.0));
    checkRefValues(volume, ScalarType::UInt8);
}

TEST_CASE("den: truncated and lying headers" * doctest::timeout(30)) {
    TempDir dir;
    const std::string data = refSamples(ScalarType::UInt8, false);
    struct Lie {
        const char *name;
        std::string bytes;
        const char *fragment;
    };
    for (const Lie &lie : {Lie{"truncated", denHeader(11, 3, 2, 66, false) + data.substr(0, 30), "truncated: header says 11x3x2 uint8 (66 bytes) but only 30"},
                           Lie{"longer", denHeader(11, 3, 2, 66, false) + data + "extra", "71 bytes of data follow"},
                           Lie{"zero", denHeader(11, 0, 2, 0, false) + data, "must be >= 1"},
                           Lie{"negative", denHeader(11, -3, 2, -66, false) + data, "is -3"},
                           Lie{"absurd", denHeader(30000, 30000, 30000, 1, false) + data, "2^31"},
                           Lie{"length", denHeader(11, 3, 2, 65, false) + data, "map_length is 65"},
                           Lie{"version", std::string(62, '\x07') + data, "not a VolPack .den file"},
                           Lie{"header", std::string(20, '\x01'), "62 bytes"}}) {
        INFO("case: ", lie.name);
        const fs::path file = dir / (std::string("lie_") + lie.name + ".den");
        writeFile(file, lie.bytes);
        CHECK_INPUT_ERROR(tierflow::readVolume(file), file, lie.fragment);
    }
    Volume tooWide = tierflow::constantVolume({40000, 1, 1}, glm::dvec3(1.0), glm::dvec3(0.0), 1.0f);
    CHECK_INPUT_ERROR(tierflow::writeDen(tooWide, dir / "wide.den"), "wide.den", "int16");
}

TEST_CASE("den: the VolPack example brain, when installed" * doctest::timeout(30)) {
    // Installed by data/fetch-volumes.sh or by libvolpack1-dev itself; skipped without either.
    const fs::path found = brainsmallVolume();
    if (found.empty()) {
        MESSAGE("brainsmall.den not installed: skipped");
        return;
    }
    const Volume brain = tierflow::readVolume(found);
    CHECK(brain.dims == std::array<int, 3>{128, 128, 84});
    CHECK(brain.storedType == ScalarType::UInt8);
    const auto range = brain.range();
    CHECK(range[0] == 0.0f);
    CHECK(range[1] > 100.0f);
    CHECK(range[1] <= 255.0f);
}

// ---------------------------------------------------------------------------------------------
// Raw

TEST_CASE("raw: explicit layout with header bytes and byte order" * doctest::timeout(30)) {
    TempDir dir;
    const fs::path file = dir / "volume.raw";
    writeFile(file, std::string(16, 'H') + refSamples(ScalarType::UInt16, true));
    tierflow::RawLayout layout;
    layout.dims = refDims;
    layout.type = ScalarType::UInt16;
    layout.spacing = refSpacing;
    layout.origin = refOrigin;
    layout.bigEndian = true;
    layout.headerBytes = 16;
    const Volume volume = tierflow::readRawVolume(file, layout);
    checkGrid(volume, refDims, refSpacing, refOrigin);
    checkRefValues(volume, ScalarType::UInt16);

    const fs::path floats = dir / "floats.bin";
    writeFile(floats, refSamples(ScalarType::Float64, false, refVoxels, 9));
    tierflow::RawLayout doubles;
    doubles.dims = refDims;
    doubles.type = ScalarType::Float64;
    checkRefValues(tierflow::readRawVolume(floats, doubles), ScalarType::Float64, 9);
}

TEST_CASE("raw: the file size must match the layout exactly" * doctest::timeout(30)) {
    TempDir dir;
    const fs::path file = dir / "volume.raw";
    writeFile(file, refSamples(ScalarType::UInt16, false));
    tierflow::RawLayout layout;
    layout.dims = refDims;
    layout.type = ScalarType::UInt16;
    layout.headerBytes = 4;
    CHECK_INPUT_ERROR(tierflow::readRawVolume(file, layout), file, "needs 136 bytes but the file has 132");
    layout.headerBytes = 0;
    layout.type = ScalarType::UInt8;
    CHECK_INPUT_ERROR(tierflow::readRawVolume(file, layout), file, "needs 66 bytes but the file has 132");
    layout.dims = {11, 0, 2};
    CHECK_INPUT_ERROR(tierflow::readRawVolume(file, layout), file, "must be >= 1");
    layout.dims = refDims;
    layout.spacing = {1.0, std::numeric_limits<double>::infinity(), 1.0};
    CHECK_INPUT_ERROR(tierflow::readRawVolume(file, layout), file, "spacing on axis 1");
}

// ---------------------------------------------------------------------------------------------
// Dispatch

TEST_CASE("missing files, directories and unknown extensions name the file" * doctest::timeout(10)) {
    TempDir dir;
    CHECK_INPUT_ERROR(tierflow::readVolume(dir / "absent.nrrd"), dir / "absent.nrrd", "no such file");
    CHECK_INPUT_ERROR(tierflow::readVolume(dir / "absent.nii.gz"), dir / "absent.nii.gz", "no such file");
    fs::create_directories(dir / "folder.vti");
    CHECK_INPUT_ERROR(tierflow::readVolume(dir / "folder.vti"), dir / "folder.vti", "is a directory");
    writeFile(dir / "picture.png", "not a volume");
    CHECK_INPUT_ERROR(tierflow::readVolume(dir / "picture.png"), dir / "picture.png", "unknown volume extension '.png'");
    writeFile(dir / "noextension", "not a volume");
    CHECK_INPUT_ERROR(tierflow::readVolume(dir / "noextension"), dir / "noextension", "unknown volume extension");
    CHECK_INPUT_ERROR(tierflow::readRawVolume(dir / "absent.raw", tierflow::RawLayout{}), dir / "absent.raw", "no such file");
}

// Issue 14, the 10-minute fuzz run: a .vti that makes the reader ask for 2^50 bytes is an error
// naming the file, not an abort.
TEST_CASE("vti: a file that asks for more memory than there is names itself" * doctest::timeout(30)) {
    const fs::path finding = fs::path(__FILE__).parent_path() / "fuzz/findings/fuzz_vti-huge-allocation.vti";
    CHECK_INPUT_ERROR(tierflow::readVolume(finding), finding, "");
}

// Issue 14: the fuzz target found a zlib .vti whose appended data lacks its '_' marker, so VTK read
// a block table from the wrong bytes and asked for 4.3 GB; appended data is checked first
// (host/io/vtk_xml_check), as the truncated file above shows for the block sizes.
TEST_CASE("vti: appended-data headers that cannot be true are refused before VTK allocates" * doctest::timeout(30)) {
    const fs::path finding = fs::path(__FILE__).parent_path() / "fuzz/findings/fuzz_vti-oom-zlib-blocks.vti";
    try {
        tierflow::readVolume(finding);
        FAIL("no error");
    } catch (const InputError &error) {
        const std::string message = error.what();
        CHECK(message.find(finding.string()) != std::string::npos);
        CHECK(message.find("AppendedData does not start with its '_' marker") != std::string::npos);
    }
}
