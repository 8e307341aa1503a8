// VolPack .den
//
// Read and written by hand: VTK has no reader for it. The layout follows VolPack's
// examples/denfile.c: a 62-byte header of int16 fields (version 1, then orig_min/max/len,
// extr_min/max/len, map_min/max/len, each 3 values, then map_warps) and an int32 map_length,
// followed by map_length uint8 samples, x fastest. The byte order is whatever the writing
// machine used; the version field tells (1 native, 0x0100 swapped). There is no spacing or origin.

#include "host/io/volume_format_support.h"
#include "host/io/volume_io.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>

namespace tierflow::volume_format {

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

}  // namespace tierflow::volume_format

namespace tierflow {

using namespace volume_format;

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
