// libFuzzer target for NumPy .npy arrays (project-k's input): the whole file is the input, read
// once refusing and once allowing non-finite values.
//
//   ./fuzz_npy -max_total_time=60 -rss_limit_mb=2048 -max_len=65536 corpus/

#include "host/core/input_error.h"
#include "host/io/npy.h"
#include "tools/fuzz/fuzz_support.h"

#include <cstddef>
#include <cstdint>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    using namespace tierflow;
    const auto file = fuzz::writeScratchFile("input.npy", data, size);
    for (const bool allowNonFinite : {false, true}) {
        try {
            const NpyArray array = readNpy(file, allowNonFinite);
            fuzz::require(array.values.size() == array.size());
        } catch (const InputError &problem) {
            fuzz::refused(problem);  // the expected outcome for bad input
        }
    }
    return 0;
}
