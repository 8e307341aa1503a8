#pragma once
// The device's own limits (copy and streaming bandwidth, launch floor, trilinear sampling rate
// through images and buffers), against which the algorithms' figures are read. See
// tools/bench/bench_limits.cpp for the options.

#include <CL/cl.h>

#include <algorithm>
#include <chrono>
#include <vector>

#include "dispatcher/cl_error.h"
#include "dispatcher/device_context.h"

namespace tierflow::bench {

/// argv[0] is ignored; prints a table; throws std::invalid_argument on bad options.
int runDeviceLimitsBenchmark(int argc, char **argv);

/// The launch floor of the device: the median host time of enqueueing an empty one-item kernel
/// and waiting for it (clFinish), after one warm-up launch; no dispatcher generation can be
/// cheaper. Inline so that `tierflow bench` and the standalone benchmarks measure it alike
/// without linking this benchmark's program.
inline double launchFloorSeconds(DeviceContext &context, int launches) {
    static const char *emptySource = "__kernel void launch_floor_empty(__global int *unused) {}";
    Buffer target = context.createBuffer("launch floor target", sizeof(cl_int));
    Kernel empty = context.programs().createKernel(emptySource, "", "launch_floor_empty");
    KernelArgs(empty.get()).add(target);
    cl_command_queue queue = context.queue();
    std::vector<double> seconds;
    const size_t one = 1;
    for (int r = 0; r < std::max(launches, 1) + 1; ++r) {
        const auto start = std::chrono::steady_clock::now();
        TF_CHECK_CL(clEnqueueNDRangeKernel(queue, empty.get(), 1, nullptr, &one, nullptr, 0, nullptr, nullptr));
        TF_CHECK_CL(clFinish(queue));
        if (r > 0) seconds.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    }
    std::sort(seconds.begin(), seconds.end());
    return seconds[seconds.size() / 2];
}

}  // namespace tierflow::bench
