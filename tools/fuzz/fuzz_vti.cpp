// libFuzzer target for VTK XML image data (.vti): the whole file is the input. The project checks
// the header, the appended-data offsets and the zlib block headers before VTK decodes them
// (host/io/volume_vti.cpp), so what VTK is left to trust is what this target exercises.
//
//   ./fuzz_vti -max_total_time=60 -rss_limit_mb=2048 -max_len=65536 corpus/

#include "tools/fuzz/fuzz_volume.h"

#include <cstddef>
#include <cstdint>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    (void)tierflow::fuzz::readCheckedVolume(tierflow::fuzz::writeScratchFile("input.vti", data, size));
    return 0;
}
