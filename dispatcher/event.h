#pragma once
// Events start a graph: initial packages for some of its procedures, a priority, optional
// deadline and cancellation, and hints for tier one (estimated cost, where the data already is,
// whether the initial packages may be split over devices).
//
// Stopping (issue 13, point 7). The dispatcher looks at the cancel token, the deadline and the
// time limit before it enqueues each generation; generations already enqueued run to the end.
// Without priorities it keeps ExecutorOptions::pipelineDepth generations enqueued, so a stop seen
// while generation k is awaited lets generations k + 1 ... k + pipelineDepth - 1 run too (a
// cancel from the observer of generation k ends after generation k + pipelineDepth - 1); with
// priorities (tier two) and with pipelineDepth 1, generation k is the last. What they ran counts
// in `packages`, what is still queued in `dropped`. With keepDropped() the report also holds the
// dropped packages' records, and addDropped() starts an event from them: the stopped run and the
// resumed one together run every package exactly once.

#include <atomic>
#include <chrono>
#include <cstring>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "dispatcher/graph.h"

namespace tierflow {

struct RunReport;

/// Shared flag that stops an event before its next generation is enqueued; copies share it.
class CancelToken {
  public:
    CancelToken() : flag_(std::make_shared<std::atomic<bool>>(false)) {}
    void cancel() { flag_->store(true); }
    bool cancelled() const { return flag_->load(); }

  private:
    std::shared_ptr<std::atomic<bool>> flag_;
};

class Event {
  public:
    using Clock = std::chrono::steady_clock;

    explicit Event(const Graph &graph, std::string name = "event") : graph_(&graph), name_(std::move(name)) {}

    /// Initial packages for `procedure`; T must be a plain record of the procedure's package size.
    template <typename T>
    Event &add(Task procedure, std::span<const T> packages) {
        static_assert(std::is_trivially_copyable_v<T>, "work packages are plain records");
        return addBytes(procedure, packages.data(), packages.size(), sizeof(T));
    }
    template <typename T>
    Event &add(Task procedure, const std::vector<T> &packages) {
        return add(procedure, std::span<const T>(packages));
    }
    Event &addBytes(Task procedure, const void *records, size_t count, size_t recordBytes);
    /// The packages `stopped` dropped (a report of an event with keepDropped() over a graph with
    /// procedures of the same names and package sizes) as initial packages, so that this event
    /// resumes the stopped one.
    Event &addDropped(const RunReport &stopped);

    Event &priority(int value) { priority_ = value; return *this; }
    /// A point in wall-clock time: whatever the run does before it counts, kernel builds and the
    /// first launches included where they happen in this run (Executor::prepare does them before).
    Event &deadline(Clock::time_point when) { deadline_ = when; return *this; }
    /// A time limit counted on each device from its first generation: kernel builds, the first
    /// launch of each kernel (where PoCL compiles), package upload and the binders come before it.
    Event &timeout(Clock::duration limit) { timeLimit_ = limit; return *this; }
    /// Keep the records of the packages a stop drops in the report
    /// (ProcedureStatistics::droppedRecords), to resume with addDropped; they are read back from
    /// the devices, so this costs a transfer.
    Event &keepDropped(bool value = true) { keepDropped_ = value; return *this; }
    Event &cancelWith(CancelToken token) { cancel_ = std::move(token); return *this; }
    /// Estimated cost in arbitrary units (say, samples); tier one divides it by each device's
    /// measured throughput.
    Event &cost(double units) { cost_ = units; return *this; }
    /// The device (executor index) that already holds this event's data.
    Event &residentOn(size_t device) { resident_ = device; return *this; }
    /// The initial packages are independent and may be split over devices.
    Event &splittable(bool value = true) { splittable_ = value; return *this; }

    struct InitialPackages {
        size_t procedure;
        std::vector<std::byte> records;
        size_t count;
    };

    const Graph &graph() const { return *graph_; }
    const std::string &name() const { return name_; }
    int priority() const { return priority_; }
    const std::optional<Clock::time_point> &deadline() const { return deadline_; }
    const std::optional<Clock::duration> &timeLimit() const { return timeLimit_; }
    const CancelToken &cancelToken() const { return cancel_; }
    double cost() const { return cost_; }
    const std::optional<size_t> &resident() const { return resident_; }
    bool isSplittable() const { return splittable_; }
    bool keepsDropped() const { return keepDropped_; }
    const std::vector<InitialPackages> &initial() const { return initial_; }

  private:
    const Graph *graph_;
    std::string name_;
    int priority_ = 0;
    std::optional<Clock::time_point> deadline_;
    std::optional<Clock::duration> timeLimit_;
    CancelToken cancel_;
    double cost_ = 1.0;
    std::optional<size_t> resident_;
    bool splittable_ = false;
    bool keepDropped_ = false;
    std::vector<InitialPackages> initial_;
};

}  // namespace tierflow
