// libFuzzer target for the volume readers' header handling.
//
// The first input byte picks a format, the rest becomes the file. readVolume must either
// return a volume or throw InputError; anything else (another exception, a sanitizer report,
// a huge allocation, a hang) is a bug. The readers dispatch on the file extension, so the
// input is written to a real file: that is also what VTK's readers need.
//
//   ./fuzz_volume_headers -max_total_time=60 -rss_limit_mb=2048 corpus/

#include "host/core/input_error.h"
#include "host/io/volume_io.h"

#include <unistd.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

namespace {

// .den, .nrrd and .nhdr go to the hand-written parsers; .mhd, .vtk and .nii are parsed here
// and then decoded by VTK. .vti (XML) and .nii.gz are left out: their headers are either VTK's
// to parse or compressed, so fuzzing them finds problems in VTK or zlib rather than here.
constexpr std::array<const char *, 6> extensions{".nrrd", ".nhdr", ".mhd", ".den", ".vtk", ".nii"};

/// One directory per process, so that parallel jobs (-jobs=N) never read each other's input;
/// removed when libFuzzer exits normally.
class ScratchDirectory {
  public:
    ScratchDirectory() : path_(std::filesystem::temp_directory_path() / ("tierflow_fuzz_" + std::to_string(::getpid()))) {
        std::filesystem::create_directories(path_);
    }
    ~ScratchDirectory() {
        std::error_code ignored;
        std::filesystem::remove_all(path_, ignored);
    }
    const std::filesystem::path &path() const { return path_; }

  private:
    std::filesystem::path path_;
};

const std::filesystem::path &scratchDirectory() {
    static const ScratchDirectory directory;
    return directory.path();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    if (size < 1) return 0;
    const std::filesystem::path file = scratchDirectory() / (std::string("input") + extensions[data[0] % extensions.size()]);
    {
        std::ofstream out(file, std::ios::binary | std::ios::trunc);
        out.write(reinterpret_cast<const char *>(data + 1), std::streamsize(size - 1));
    }
    try {
        const tierflow::Volume volume = tierflow::readVolume(file);
        // Touch the result so that a volume with fewer samples than its dims claim is caught here.
        if (volume.values.size() != volume.voxelCount()) __builtin_trap();
        (void)volume.range();
    } catch (const tierflow::InputError &) {
        // Refusing bad input is the expected outcome.
    }
    std::error_code ignored;
    std::filesystem::remove(file, ignored);
    return 0;
}
