// NIfTI-1 and NIfTI-2 (.nii, .nii.gz)
//
// vtkNIFTIImageReader reverses the slice order when qfac (pixdim[0]) is -1 and moves the qform
// and sform offsets to match, so the origin is taken from those matrices: the world position of
// VTK's first voxel. Rotations cannot be represented in a Volume and are dropped. The stored
// scl_slope / scl_inter are applied (VTK only reports them), since they define the real values.

#include "host/io/volume_format_support.h"

#include <vtkImageData.h>
#include <vtkMatrix4x4.h>
#include <vtkNIFTIImageReader.h>
#include <vtkNew.h>

#include <zlib.h>

#include <cmath>

namespace tierflow::volume_format {

namespace {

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

}  // namespace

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

    return readThroughVtk<vtkNIFTIImageReader>(file, grid, ShapeCheck::Exact,
                                               [&](vtkNIFTIImageReader &reader, vtkImageData *, Volume &volume) {
        vtkMatrix4x4 *placement = reader.GetSFormMatrix() ? reader.GetSFormMatrix() : reader.GetQFormMatrix();
        if (placement != nullptr)
            volume.origin =
                glm::dvec3(placement->GetElement(0, 3), placement->GetElement(1, 3), placement->GetElement(2, 3));
        checkSpacingAndOrigin(file, Grid{volume.dims, grid.type, volume.spacing, volume.origin});
        const double slope = reader.GetRescaleSlope(), intercept = reader.GetRescaleIntercept();
        // scl_slope 0 means "no scaling" in NIfTI.
        if (std::isfinite(slope) && std::isfinite(intercept) && slope != 0.0 && (slope != 1.0 || intercept != 0.0))
            for (float &value : volume.values) value = float(double(value) * slope + intercept);
    });
}

}  // namespace tierflow::volume_format
