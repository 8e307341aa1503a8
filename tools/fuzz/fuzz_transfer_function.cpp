// libFuzzer target for transfer functions (ParaView colormap preset JSON): the input is the JSON
// text. A function that parses must evaluate and bake to finite values, since the renderers
// upload the baked table as it is.
//
//   ./fuzz_transfer_function -max_total_time=60 -rss_limit_mb=2048 -max_len=16384 corpus/

#include "host/core/input_error.h"
#include "host/core/transfer_function.h"
#include "tools/fuzz/fuzz_support.h"

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    using namespace tierflow;
    try {
        const TransferFunction function =
            parseTransferFunction(std::string(reinterpret_cast<const char *>(data), size), "fuzz.json");
        fuzz::require(!function.color.empty() && !function.opacity.empty());
        const auto range = function.range();
        for (const auto &entry : function.bake(16, range[0], range[1]))
            for (int channel = 0; channel < 4; ++channel) fuzz::require(std::isfinite(entry[channel]));
    } catch (const InputError &problem) {
        fuzz::refused(problem);  // the expected outcome for bad input
    }
    return 0;
}
