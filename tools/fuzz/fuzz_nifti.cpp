// libFuzzer target for NIfTI-1 and NIfTI-2 (.nii, .nii.gz).
//
// An input that starts with the gzip magic is a .nii.gz as it stands. Any other input is read as
// a .nii and, gzip-compressed here, as a .nii.gz: mutations then reach the header behind the
// decompression, and both readings must agree (the same volume or both refused), since the
// reader checks the decompressed bytes as it checks a plain file.
//
//   ./fuzz_nifti -max_total_time=60 -rss_limit_mb=2048 -max_len=65536 corpus/

#include "tools/fuzz/fuzz_volume.h"

#include <zlib.h>

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace {

void writeGzipped(const std::filesystem::path &file, const uint8_t *data, size_t size) {
    gzFile stream = gzopen(file.c_str(), "wb1");
    tierflow::fuzz::require(stream != nullptr);
    tierflow::fuzz::require(size == 0 || gzwrite(stream, data, unsigned(size)) == int(size));
    tierflow::fuzz::require(gzclose(stream) == Z_OK);
}

bool sameVolume(const tierflow::Volume &a, const tierflow::Volume &b) {
    return a.dims == b.dims && a.values.size() == b.values.size() &&
           std::memcmp(a.values.data(), b.values.data(), a.values.size() * sizeof(a.values[0])) == 0;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    using namespace tierflow::fuzz;
    if (size >= 2 && data[0] == 0x1f && data[1] == 0x8b) {
        (void)readCheckedVolume(writeScratchFile("input.nii.gz", data, size));
        return 0;
    }
    const auto plain = readCheckedVolume(writeScratchFile("input.nii", data, size));
    const std::filesystem::path gzipped = scratchDirectory() / "compressed.nii.gz";
    writeGzipped(gzipped, data, size);
    const auto decompressed = readCheckedVolume(gzipped);
    require(plain.has_value() == decompressed.has_value());
    if (plain) require(sameVolume(*plain, *decompressed));
    return 0;
}
