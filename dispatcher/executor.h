#pragma once
// The executor runs events over the selected devices.
//
// Generations. On a device, the executor launches every procedure that has (or may have)
// queued work and is not held back by an edge, resets the output counters, swaps input and
// output queues, and repeats until a generation emits nothing. Kernels read their package
// count from device memory, so without priorities the executor keeps `pipelineDepth`
// generations enqueued ahead and reads the counts back asynchronously: a round trip is needed
// only to decide termination, edges and placement.
//
// Tier two. When a graph has priorities (different static priorities, or a priority
// function), the executor orders work at every generation: it evaluates the priority keys on
// the device, runs only the packages of the highest queued priority and carries the rest over,
// so a lower-priority package never runs while a higher one is queued on that device.
//
// Stopping. A deadline, time limit or cancel is looked at before each generation is enqueued;
// the generations already enqueued run (up to pipelineDepth - 1 after the one the host was
// waiting for; none with priorities), their packages count as run, the rest as dropped
// (event.h says exactly). Event::keepDropped keeps the dropped records in the report and
// Event::addDropped resumes from them. A time limit (Event::timeout) starts on each device after
// its set-up: kernel builds, one launch of each kernel on empty queues (PoCL compiles work-group
// functions there, not in clBuildProgram), package upload and the binders. A deadline is a point
// in time; prepare(graph) does the builds and first launches before it.
//
// Errors (issue 13). Build logs name the procedure's own source and lines; a build that fails
// on a TF_PROC_ name the graph lacks says which; a binder's arguments are counted against the
// kernel's (CL_KERNEL_NUM_ARGS) before the first launch, and a failed clSetKernelArg names the
// procedure, the kernel, the argument index and the binder's line.
//
// Tier one. Events are placed over devices by priority (higher first), each where it is
// estimated to finish first: its cost over the device's measured rate for graphs of the same
// procedures, plus the device's measured per-run fixed cost, the work already placed there and
// residency (data already on a device). A splittable event's initial packages are split so that
// all devices finish together, which leaves out a device whose fixed cost alone outlasts the
// others' work (dispatcher/load_balance.h). Results do not depend on the placement as long as
// the kernels are deterministic.
//
// Example (the countdown tree of tests/test_dispatcher.cpp):
//
//   struct Countdown { cl_uint n; };
//   tierflow::PerDevice<tierflow::Buffer> visits("visits");  // one buffer per device (per_device.h)
//   tierflow::Graph graph;
//   auto countdown = graph.add(tierflow::Procedure("countdown", source, "countdown", sizeof(Countdown))
//                                  .bind([&](tierflow::DeviceContext &device, tierflow::KernelArgs &args) {
//                                      args.add(visits.on(device, makeVisits));
//                                  }));
//   tierflow::Executor executor(tierflow::selectDevices("cpu"));
//   std::vector<Countdown> roots{{10}};
//   tierflow::RunReport report = executor.run(tierflow::Event(graph, "tree").add(countdown, roots));
//   // report.procedures[0].packages == 2^11 - 1

#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <vector>

#include "dispatcher/device.h"
#include "dispatcher/device_context.h"
#include "dispatcher/event.h"
#include "dispatcher/graph.h"
#include "dispatcher/load_balance.h"
#include "dispatcher/run_report.h"

namespace tierflow {

/// Where the generation loop runs. Generations: on the host, a launch per procedure and
/// generation. Resident: one launch of the device runs generation after generation
/// (cl/dispatcher_resident.cl) and returns to the host only to grow queues, at the end of its
/// generation budget (to check deadline and cancel) and when the work drained; graphs and
/// devices it cannot serve (a priority function, procedures built with different options or
/// work-group sizes, a device that does not run all work-groups of a launch at once: measured)
/// run in generations, and the report says which mode ran and why.
enum class ExecutorMode { Generations, Resident };
std::string_view to_string(ExecutorMode mode);

struct ExecutorOptions {
    ExecutorMode mode = ExecutorMode::Generations;
    /// Generations kept enqueued ahead of the count readback (fast path without priorities).
    size_t pipelineDepth = 4;
    /// Queue capacity for procedures that give no hint.
    size_t initialQueueCapacity = 1024;
    /// A run stops with RunOutcome::GenerationLimit after this many generations.
    size_t maxGenerations = 1u << 22;
    /// Record kernel intervals for traceJson().
    bool trace = false;
};

/// Observer hook: called on the device's worker thread after each generation's counts arrive.
struct GenerationRecord {
    size_t device;
    size_t generation;
    std::vector<size_t> queued;  ///< packages per procedure waiting for the next generation
};

class DeviceRuntime;

class Executor {
  public:
    explicit Executor(const std::vector<Device> &devices, ExecutorOptions options = {});
    ~Executor();
    Executor(const Executor &) = delete;
    Executor &operator=(const Executor &) = delete;

    size_t deviceCount() const;
    DeviceContext &device(size_t index);

    /// Builds `graph`'s kernels on every device and launches each once on empty queues, running
    /// the binders once per device as a run does, so that a later run's deadline does not pay
    /// for compilation on any driver. Optional: a run does what was not done.
    void prepare(const Graph &graph);

    /// Runs one event to completion (or deadline/cancel); tier one picks the device(s).
    RunReport run(const Event &event);
    /// Runs several events concurrently over the devices; reports in the order given.
    std::vector<RunReport> run(const std::vector<const Event *> &events);

    void observe(std::function<void(const GenerationRecord &)> observer);

    /// Chrome-trace JSON (chrome://tracing, Perfetto): one row per device queue, one slice per
    /// kernel launch of all runs so far. Needs ExecutorOptions::trace.
    std::string traceJson() const;
    void writeTrace(const std::filesystem::path &file) const;

    /// Work units per second of kernel time each device achieved so far, over all graphs.
    std::vector<double> throughput() const;
    /// Tier one's current model of `device` for `graph` (rate and fixed cost; busy 0).
    DeviceEstimate estimate(size_t device, const Graph &graph) const;

  private:
    struct Placement;
    std::vector<Placement> place(const std::vector<const Event *> &events) const;

    ExecutorOptions options_;
    std::vector<std::unique_ptr<DeviceRuntime>> runtimes_;
    std::function<void(const GenerationRecord &)> observer_;
    mutable std::mutex mutex_;
};

}  // namespace tierflow
