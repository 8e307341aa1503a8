#pragma once
// The StarPU peer (tools/bench/bench_starpu.cpp, built when pkg-config finds starpu-1.3): many tiny
// independent tasks and a dynamic fan-out (tasks submitting tasks) through StarPU's OpenCL
// driver on the same device, beside tierflow's dispatcher doing the same.

#include "dispatcher/device.h"
#include "tools/bench/bench_report.h"

namespace tierflow::bench {

SuiteResult runStarpuSuite(const Device &device, const SuiteOptions &options);

}  // namespace tierflow::bench
