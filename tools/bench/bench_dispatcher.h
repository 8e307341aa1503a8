#pragma once
// Dispatcher microbenchmarks (tools/bench/bench_dispatcher.cpp): the cost of one generation at
// pipeline depths, packages per second for emit-heavy graphs, and the workloads the StarPU
// comparison runs on tierflow's side.

#include <cstddef>
#include <vector>

#include "dispatcher/device.h"
#include "tools/bench/bench_report.h"

namespace tierflow::bench {

struct DispatcherBenchOptions {
    unsigned generations = 2000;  ///< chain length: generations per run
    unsigned repeats = 5;         ///< timed runs per point (one warm-up run before, not counted)
    unsigned treeDepth = 20;      ///< binary tree: 2^(d+1) - 1 packages
    unsigned fanOutDepth = 5;     ///< fan-out 16: (16^(d+1) - 1) / 15 packages
    std::vector<size_t> pipelineDepths{1, 2, 4, 8};

    static DispatcherBenchOptions quickForm();
};

SuiteResult runDispatcherSuite(const Device &device, const DispatcherBenchOptions &options);

/// Medians over `repeats` runs after a warm-up.
struct PeerWorkloadTiming {
    double seconds = 0.0;        ///< wall, set-up (builds, upload) excluded
    double deviceSeconds = 0.0;  ///< kernel time from profiling events
    size_t tasks = 0;
};
/// `tasks` independent packages, each a trivial kernel body (an atomic increment).
PeerWorkloadTiming tierflowIndependentTasks(const Device &device, size_t tasks, unsigned repeats);
/// A dynamic fan-out: each package of depth d > 0 emits `fanOut` children of depth d - 1.
PeerWorkloadTiming tierflowFanOut(const Device &device, unsigned fanOut, unsigned depth, unsigned repeats);

/// Wall seconds per generation of a chain of single-package generations at a pipeline depth.
double chainSecondsPerGeneration(const Device &device, size_t pipelineDepth, unsigned generations, unsigned repeats);

/// The standalone `tierflow_bench_dispatcher [--device D] [--generations N] [--repeats R]
/// [--tree-depth D] [--quick] [--csv FILE] [--json FILE]`.
int runDispatcherBenchmark(int argc, char **argv);

}  // namespace tierflow::bench
