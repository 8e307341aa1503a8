// libFuzzer target for input PNG images (readChannelPng, mumford-shah's reader): the whole file
// is the input. -rss_limit_mb bounds what a small file declaring a huge image may allocate.
//
//   ./fuzz_png -max_total_time=60 -rss_limit_mb=2048 -max_len=65536 corpus/

#include "host/core/input_error.h"
#include "host/io/channel_png.h"
#include "tools/fuzz/fuzz_support.h"

#include <cstddef>
#include <cstdint>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    using namespace tierflow;
    try {
        const ChannelPng image = readChannelPng(fuzz::writeScratchFile("input.png", data, size));
        fuzz::require(image.width > 0 && image.height > 0);
        fuzz::require((image.channels == 1 || image.channels == 3) && image.planes.size() == size_t(image.channels));
        fuzz::require(image.bitDepth == 8 || image.bitDepth == 16);
        for (const auto &plane : image.planes) fuzz::require(plane.size() == size_t(image.width) * size_t(image.height));
    } catch (const InputError &problem) {
        fuzz::refused(problem);  // the expected outcome for bad input
    }
    return 0;
}
