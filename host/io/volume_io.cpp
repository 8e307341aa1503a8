// The public entry points of the volume readers: the choice by extension and headerless raw
// files. Each format's reader and writer lives in its own volume_<format>.cpp.

#include "host/io/volume_io.h"

#include "host/core/host_memory.h"
#include "host/core/input_error.h"

#include "host/io/volume_format_support.h"

namespace tierflow {

using namespace volume_format;

namespace {

bool endsWith(const std::string &text, const std::string &suffix) {
    return text.size() >= suffix.size() && text.compare(text.size() - suffix.size(), suffix.size(), suffix) == 0;
}

}  // namespace

namespace {

Volume readByExtension(const fs::path &file) {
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

}  // namespace

Volume readVolume(const fs::path &file) {
    // Sizes are checked before allocating (emptyVolume); what a decoder inside VTK allocates on
    // its own (a lying zlib block header) can still run out, and then says which file did it.
    try {
        return readByExtension(file);
    } catch (const std::bad_alloc &) {
        throw InputError(file.string() + ": ran out of host memory while reading it (" +
                         std::to_string(availableHostBytes() >> 20) + " MiB available)");
    }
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

}  // namespace tierflow
