#include "dispatcher/executor.h"

#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <numeric>
#include <thread>

#include <nlohmann/json.hpp>

#include "dispatcher/detail/generation_engine.h"

namespace tierflow {

std::string_view to_string(ExecutorMode mode) { return mode == ExecutorMode::Resident ? "resident" : "generations"; }

/// Tier one's decision for one event: which device runs which initial packages.
struct Executor::Placement {
    const Event *event = nullptr;
    size_t eventIndex = 0;
    size_t device = 0;
    std::vector<InitialSlice> slices;
};

Executor::Executor(const std::vector<Device> &devices, ExecutorOptions options) : options_(options) {
    if (devices.empty()) throw std::runtime_error("no OpenCL device selected");
    for (size_t i = 0; i < devices.size(); ++i)
        runtimes_.push_back(std::make_unique<DeviceRuntime>(devices[i], i, options_));
}

Executor::~Executor() = default;

size_t Executor::deviceCount() const { return runtimes_.size(); }
DeviceContext &Executor::device(size_t index) { return runtimes_.at(index)->context(); }

void Executor::observe(std::function<void(const GenerationRecord &)> observer) { observer_ = std::move(observer); }

std::vector<double> Executor::throughput() const {
    std::vector<double> rates;
    for (const auto &runtime : runtimes_) rates.push_back(runtime->throughput());
    return rates;
}

DeviceEstimate Executor::estimate(size_t device, const Graph &graph) const {
    return runtimes_.at(device)->estimate(graph);
}

std::vector<Executor::Placement> Executor::place(const std::vector<const Event *> &events) const {
    const size_t devices = runtimes_.size();
    std::vector<double> busy(devices, 0.0);  // seconds of work already placed on each device

    std::vector<size_t> order(events.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t a, size_t b) { return events[a]->priority() > events[b]->priority(); });

    std::vector<Placement> placements;
    for (size_t e : order) {
        const Event &event = *events[e];
        size_t total = 0;
        for (const auto &initial : event.initial()) total += initial.count;
        if (event.resident() && *event.resident() >= devices)
            throw std::invalid_argument("event '" + event.name() + "' is resident on device " +
                                        std::to_string(*event.resident()) + ", but the executor has " +
                                        std::to_string(devices));
        std::vector<DeviceEstimate> estimates(devices);
        for (size_t d = 0; d < devices; ++d) {
            estimates[d] = runtimes_[d]->estimate(event.graph());
            estimates[d].busySeconds = busy[d];
            // Data resident elsewhere costs as much as the work again (a transfer of the event's
            // inputs is assumed to take about as long as running it).
            if (event.resident() && *event.resident() != d) estimates[d].rate *= 0.5;
        }
        const double cost = std::max(event.cost(), 1e-12);

        if (event.isSplittable() && devices > 1 && total > 1) {
            // Every procedure's initial packages in the shares that let all devices finish together.
            const Split split = balanceSplit(cost, estimates);
            std::vector<Placement> parts(devices);
            for (size_t d = 0; d < devices; ++d) parts[d] = {&event, e, d, {}};
            for (const auto &initial : event.initial()) {
                const size_t bytes = initial.records.size() / std::max<size_t>(initial.count, 1);
                const std::vector<size_t> counts = apportion(initial.count, split.shares);
                size_t first = 0;
                for (size_t d = 0; d < devices; ++d) {
                    if (counts[d] > 0)
                        parts[d].slices.push_back({initial.procedure, initial.records.data() + first * bytes, first,
                                                   counts[d]});
                    first += counts[d];
                }
            }
            for (size_t d = 0; d < devices; ++d)
                if (!parts[d].slices.empty()) {
                    busy[d] = split.finishSeconds;
                    placements.push_back(std::move(parts[d]));
                }
            continue;
        }

        const size_t best = earliestFinish(cost, estimates);
        busy[best] = estimates[best].finish(cost);
        Placement placement{&event, e, best, {}};
        for (const auto &initial : event.initial())
            placement.slices.push_back({initial.procedure, initial.records.data(), 0, initial.count});
        placements.push_back(std::move(placement));
    }
    return placements;
}

void Executor::prepare(const Graph &graph) {
    for (auto &runtime : runtimes_) runtime->prepare(graph);
}

RunReport Executor::run(const Event &event) { return run(std::vector<const Event *>{&event}).front(); }

std::vector<RunReport> Executor::run(const std::vector<const Event *> &events) {
    std::vector<Placement> placements = place(events);
    std::vector<std::vector<const Placement *>> perDevice(runtimes_.size());
    for (const Placement &placement : placements) perDevice[placement.device].push_back(&placement);

    std::vector<RunReport> partReports(placements.size());
    std::vector<std::exception_ptr> failures(runtimes_.size());
    auto work = [&](size_t device) {
        try {
            for (const Placement *placement : perDevice[device]) {
                size_t slot = size_t(placement - placements.data());
                partReports[slot] = runtimes_[device]->run(*placement->event, placement->slices, observer_);
            }
        } catch (...) {
            failures[device] = std::current_exception();
        }
    };
    size_t busy = std::count_if(perDevice.begin(), perDevice.end(), [](const auto &list) { return !list.empty(); });
    if (busy <= 1) {
        for (size_t d = 0; d < runtimes_.size(); ++d)
            if (!perDevice[d].empty()) work(d);
    } else {
        std::vector<std::thread> workers;
        for (size_t d = 0; d < runtimes_.size(); ++d)
            if (!perDevice[d].empty()) workers.emplace_back(work, d);
        for (auto &worker : workers) worker.join();
    }
    for (auto &failure : failures)
        if (failure) std::rethrow_exception(failure);

    std::vector<std::vector<RunReport>> parts(events.size());
    for (size_t i = 0; i < placements.size(); ++i) parts[placements[i].eventIndex].push_back(std::move(partReports[i]));
    std::vector<RunReport> reports(events.size());
    for (size_t e = 0; e < events.size(); ++e)
        if (!parts[e].empty()) {
            reports[e] = RunReport::combineConcurrent(parts[e]);
        } else {  // an event without packages drains at once
            reports[e].event = events[e]->name();
            for (size_t p = 0; p < events[e]->graph().size(); ++p)
                reports[e].procedures.push_back({events[e]->graph().procedure(p).name()});
        }
    return reports;
}

std::string Executor::traceJson() const {
    nlohmann::json trace;
    trace["displayTimeUnit"] = "ms";
    auto &rows = trace["traceEvents"] = nlohmann::json::array();
    for (const auto &runtime : runtimes_) {
        rows.push_back({{"name", "thread_name"}, {"ph", "M"}, {"pid", 0}, {"tid", runtime->index()},
                        {"args", {{"name", runtime->context().caps().name}}}});
        for (const TraceSlice &slice : runtime->traceSlices())
            rows.push_back({{"name", slice.name}, {"cat", "kernel"}, {"ph", "X"}, {"pid", 0},
                            {"tid", runtime->index()}, {"ts", slice.startMicroseconds},
                            {"dur", slice.durationMicroseconds}, {"args", {{"generation", slice.generation}, {"packages", slice.packages}}}});
    }
    return trace.dump();
}

void Executor::writeTrace(const std::filesystem::path &file) const {
    // Into a temporary of this process beside the target, renamed once complete, so that a reader
    // never sees half a trace; the CLI goes through host/io/atomic_file instead, which the
    // dispatcher may not use (it knows nothing of host/).
    std::filesystem::path temporary = file;
    temporary += ".tmp-" + std::to_string(::getpid());
    std::error_code error;
    {
        std::ofstream stream(temporary, std::ios::binary | std::ios::trunc);
        if (stream) stream << traceJson();
        if (stream) stream.flush();
        if (!stream) {
            std::filesystem::remove(temporary, error);
            throw std::runtime_error(file.string() + ": cannot write the trace");
        }
    }
    std::filesystem::rename(temporary, file, error);
    if (error) {
        std::error_code ignored;
        std::filesystem::remove(temporary, ignored);
        throw std::runtime_error(file.string() + ": cannot write the trace: " + error.message());
    }
}

}  // namespace tierflow
