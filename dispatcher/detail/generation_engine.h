#pragma once
// Internal: one device's side of the executor. Runs parts of events (initial packages for
// some procedures) generation after generation, owns the per-graph queue arenas on that device,
// and measures what it does. The public API is executor.h.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "dispatcher/cl_handle.h"
#include "dispatcher/device_context.h"
#include "dispatcher/event.h"
#include "dispatcher/executor.h"
#include "dispatcher/load_balance.h"
#include "dispatcher/run_report.h"

namespace tierflow {

/// A contiguous run of one procedure's initial packages of an event.
struct InitialSlice {
    size_t procedure = 0;
    const std::byte *records = nullptr;
    size_t firstPackage = 0;
    size_t count = 0;
};

/// One kernel execution interval, for the Chrome trace.
struct TraceSlice {
    std::string name;
    size_t generation = 0;
    size_t packages = 0;  ///< input packages of the launch (speculative launches run on none)
    double startMicroseconds = 0.0;
    double durationMicroseconds = 0.0;
};

class DeviceRuntime {
  public:
    DeviceRuntime(const Device &device, size_t index, const ExecutorOptions &options);
    ~DeviceRuntime();

    DeviceContext &context() { return context_; }
    size_t index() const { return index_; }

    /// Runs `slices` of `event` on this device to completion, deadline or cancel.
    RunReport run(const Event &event, const std::vector<InitialSlice> &slices,
                  const std::function<void(const GenerationRecord &)> &observer);

    /// Builds `graph`'s kernels here, runs its binders and launches each kernel once on empty
    /// queues (Executor::prepare).
    void prepare(const Graph &graph);

    /// Cost units per second of kernel time measured so far over all graphs (or a first guess
    /// from the device's size).
    double throughput() const;
    /// Tier one's model of this device for `graph`: what was measured for graphs of the same
    /// procedures (graphs rebuilt per frame keep their history), else the device-wide rate.
    DeviceEstimate estimate(const Graph &graph) const;
    std::vector<TraceSlice> traceSlices() const;

  private:
    struct GraphState;
    struct Generation;
    class GenerationLoop;  // one call of run()
    GraphState &stateFor(const Graph &graph);
    /// Feeds tier one's cost model with what one run measured.
    void recordCost(const Graph &graph, const std::vector<InitialSlice> &slices, const Event &event,
                    double busySeconds, double loopSeconds, double wallSeconds);

    Device device_;
    size_t index_;
    ExecutorOptions options_;
    DeviceContext context_;
    Kernel resetKernel_, carryKernel_, partitionKernel_;
    std::map<uint64_t, std::unique_ptr<GraphState>> graphs_;
    uint64_t useCounter_ = 0;
    mutable std::mutex statsMutex_;
    double measuredThroughput_ = 0.0;
    /// The resident executor on this device: how many work-groups one launch may have so that
    /// all run at once (0: not measured yet), or why it cannot run here.
    struct ResidentProbe {
        size_t groups = 0;        ///< work-groups of `localSize` that ran at once; 0: none
        std::string unavailable;  ///< why not, when groups is 0
    };
    std::map<size_t, ResidentProbe> residentProbes_;  ///< by work-group size
    const ResidentProbe &probeResident(size_t localSize);
    struct MeasuredCost {
        double rate = 0.0, fixedSeconds = 0.0;
        bool hasFixed = false;
    };
    std::map<std::string, MeasuredCost> measuredCosts_;  ///< by graph signature
    std::vector<TraceSlice> trace_;
    double traceOriginMicroseconds_ = -1.0;
    cl_ulong traceDeviceOrigin_ = 0;
};

}  // namespace tierflow
