#pragma once
// Volume files: readers for .vti, legacy .vtk, NRRD, MetaImage, NIfTI, VolPack .den and raw,
// writers for .vti and .den. One file per format (volume_<format>.cpp); what they share is in
// volume_format_support.h.

#include "host/core/volume.h"

#include <glm/glm.hpp>

#include <array>
#include <cstddef>
#include <filesystem>

namespace tierflow {

/// How to interpret a headerless raw file.
struct RawLayout {
    std::array<int, 3> dims{0, 0, 0};
    ScalarType type = ScalarType::UInt8;
    glm::dvec3 spacing{1.0};
    glm::dvec3 origin{0.0};
    bool bigEndian = false;
    size_t headerBytes = 0;  ///< bytes to skip before the first sample
};

/// Reads .vti, legacy .vtk (structured points), .nhdr/.nrrd, .mhd/.mha, .nii/.nii.gz, VolPack
/// .den, chosen by extension. Throws InputError naming the file on any corrupt, truncated or
/// inconsistent input, or when the size is absurd (more than 2^31 voxels or a dimension < 1).
Volume readVolume(const std::filesystem::path &file);
/// Reads a headerless raw file with an explicit layout (extension .raw or any).
Volume readRawVolume(const std::filesystem::path &file, const RawLayout &layout);

/// Writers for tests and for `data/` scripts: a round trip through each reader.
void writeVti(const Volume &volume, const std::filesystem::path &file);
void writeDen(const Volume &volume, const std::filesystem::path &file);  ///< stores uint8, values clamped to [0,255]

}  // namespace tierflow
