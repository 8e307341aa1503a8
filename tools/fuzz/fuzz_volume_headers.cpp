// libFuzzer target for the volume readers' header handling.
//
// The first input byte picks a format, the rest becomes the file. readVolume must either
// return a volume or throw InputError; anything else (another exception, a sanitizer report,
// a huge allocation, a hang) is a bug. The readers dispatch on the file extension, so the
// input is written to a real file: that is also what VTK's readers need.
//
//   ./fuzz_volume_headers -max_total_time=60 -rss_limit_mb=2048 -max_len=65536 corpus/

#include "tools/fuzz/fuzz_volume.h"

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

namespace {

// .den, .nrrd and .nhdr go to the hand-written parsers; .mhd, .vtk and .nii are parsed here
// and then decoded by VTK. .vti and .nii.gz have their own targets (fuzz_vti, fuzz_nifti).
constexpr std::array<const char *, 6> extensions{".nrrd", ".nhdr", ".mhd", ".den", ".vtk", ".nii"};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    if (size < 1) return 0;
    const auto file = tierflow::fuzz::writeScratchFile(std::string("input") + extensions[data[0] % extensions.size()],
                                                      data + 1, size - 1);
    (void)tierflow::fuzz::readCheckedVolume(file);
    return 0;
}
