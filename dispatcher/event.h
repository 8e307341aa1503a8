#pragma once
// Events start a graph: initial packages for some of its procedures, a priority, optional
// deadline and cancellation, and hints for tier one (estimated cost, where the data already is,
// whether the initial packages may be split over devices).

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

/// Shared flag that stops an event between generations; copies share the flag.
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

    Event &priority(int value) { priority_ = value; return *this; }
    Event &deadline(Clock::time_point when) { deadline_ = when; return *this; }
    /// A time limit counted from the event's first generation (after its kernels are built).
    Event &timeout(Clock::duration limit) { timeLimit_ = limit; return *this; }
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
    std::vector<InitialPackages> initial_;
};

}  // namespace tierflow
