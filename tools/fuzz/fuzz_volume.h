#pragma once
// The volume targets' one step: read a file by its extension and check that the volume is what
// it claims, so that a reader returning fewer samples than its dims is a finding too.

#include "host/core/input_error.h"
#include "host/core/volume.h"
#include "host/io/volume_io.h"
#include "tools/fuzz/fuzz_support.h"

#include <filesystem>
#include <optional>

namespace tierflow::fuzz {

/// The volume, or nullopt when readVolume refused the file with an InputError.
inline std::optional<Volume> readCheckedVolume(const std::filesystem::path &file) {
    try {
        Volume volume = readVolume(file);
        require(volume.values.size() == volume.voxelCount());
        (void)volume.range();
        return volume;
    } catch (const InputError &problem) {
        refused(problem);
        return std::nullopt;
    }
}

}  // namespace tierflow::fuzz
