// libFuzzer target for tuning table files (dispatcher/tuning_table.h's JSON), read as `tune` and
// every run read them: loadTuningTable with all keys registered, then a lookup for a GPU and a
// CPU so that the entries' matching runs too. The whole file is the input.
//
//   ./fuzz_tuning -max_total_time=60 -rss_limit_mb=2048 -max_len=16384 corpus/

#include "host/core/input_error.h"
#include "host/scene/device_tuning.h"
#include "tools/fuzz/fuzz_support.h"

#include <cstddef>
#include <cstdint>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    using namespace tierflow;
    try {
        const TuningTable table = loadTuningTable(fuzz::writeScratchFile("input.json", data, size));
        DeviceCapabilities gpu;
        gpu.name = "NVIDIA H100 80GB HBM3";
        gpu.vendor = "NVIDIA Corporation";
        gpu.platformName = "NVIDIA CUDA";
        gpu.type = DeviceType::Gpu;
        DeviceCapabilities cpu;
        cpu.name = "cpu-haswell-AMD EPYC";
        cpu.vendor = "AuthenticAMD";
        cpu.platformName = "Portable Computing Language";
        cpu.type = DeviceType::Cpu;
        for (const DeviceCapabilities &caps : {gpu, cpu}) {
            const DeviceTuning tuning = table.lookup(caps);
            for (const TuningKey &key : table.keys()) {
                const int64_t value = tuning.get(key.name);
                fuzz::require(value >= key.minimum && value <= key.maximum);
            }
        }
    } catch (const InputError &problem) {
        fuzz::refused(problem);  // the expected outcome for bad input
    }
    return 0;
}
