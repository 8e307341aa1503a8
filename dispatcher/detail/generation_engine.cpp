#include "dispatcher/detail/generation_engine.h"

#include "dispatcher/build_options.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <climits>
#include <cstring>
#include <deque>
#include <numeric>
#include <optional>
#include <stdexcept>

#include "dispatcher/detail/resident_program.h"
#include "dispatcher/queue_layout.h"
#include "tierflow/cl/dispatcher_order.cl.h"
#include "tierflow/cl/dispatcher_priority.cl.h"
#include "tierflow/cl/dispatcher_queue.cl.h"
#include "tierflow/cl/dispatcher_resident.cl.h"
#include "tierflow/cl/queue_layout.cl.h"

namespace tierflow {

namespace {

using Clock = std::chrono::steady_clock;

constexpr size_t kRegionAlignment = 256;   // queue regions start on this byte boundary (float4/double4 records)
constexpr cl_uint kPrefixArguments = 10;   // TF_PROCEDURE_PARAMS
constexpr int kSelectionSet = 3;           // counter set of the priority selection arena
constexpr size_t kMaxCapacity = size_t(1) << 31;
constexpr size_t kMaxGraphStates = 16;      // per device

/// Device code that touches the queues starts with the words' names the host uses too.
std::string withQueueLayout(std::string_view source) {
    return std::string(cl_source::queue_layout) + "\n" + std::string(source);
}

size_t roundUp(size_t value, size_t multiple) { return (value + multiple - 1) / multiple * multiple; }

size_t nextPowerOfTwo(size_t value) {
    size_t power = 1;
    while (power < value) power <<= 1;
    return power;
}

double secondsSince(Clock::time_point start) {
    return std::chrono::duration<double>(Clock::now() - start).count();
}

std::optional<std::pair<cl_ulong, cl_ulong>> kernelInterval(cl_event event) {
    cl_ulong start = 0, end = 0;
    if (clGetEventProfilingInfo(event, CL_PROFILING_COMMAND_START, sizeof start, &start, nullptr) != CL_SUCCESS ||
        clGetEventProfilingInfo(event, CL_PROFILING_COMMAND_END, sizeof end, &end, nullptr) != CL_SUCCESS)
        return std::nullopt;
    return std::make_pair(start, end);
}

/// Issue 13: a source that emits to TF_PROC_x does not build in a graph without x. What a failed
/// build says about it: the TF_PROC_ names of `source` that `graph` lacks and the build log
/// mentions, or "" when there are none (a name in a comment or an #ifdef fails no build).
std::string missingProcedures(const std::string &source, const Graph &graph, const std::string &buildLog) {
    auto identifierChar = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; };
    std::vector<std::string> missing;
    const std::string prefix = "TF_PROC_";
    for (size_t at = source.find(prefix); at != std::string::npos; at = source.find(prefix, at + 1)) {
        if (at > 0 && identifierChar(source[at - 1])) continue;
        size_t end = at + prefix.size();
        while (end < source.size() && identifierChar(source[end])) ++end;
        const std::string name = source.substr(at + prefix.size(), end - at - prefix.size());
        bool known = false;
        for (size_t p = 0; p < graph.size(); ++p) known = known || graph.procedure(p).name() == name;
        if (!name.empty() && !known && std::find(missing.begin(), missing.end(), name) == missing.end())
            missing.push_back(name);
    }
    std::vector<std::string> blamed;
    for (const std::string &name : missing)
        if (buildLog.find(prefix + name) != std::string::npos) blamed.push_back(name);
    if (blamed.empty()) return "";
    std::string names, guards;
    for (const std::string &name : blamed) {
        names += (names.empty() ? "" : ", ") + prefix + name;
        guards += (guards.empty() ? "" : ", ") + ("'" + name + "'");
    }
    return "its source emits to " + names + ", but the graph has no procedure " + guards + " (its procedures are " +
           graph.procedureNames() + "); emit only to procedures of the graph, or guard the emission with #ifdef " +
           prefix + blamed.front() + " to share the source between graphs; ";
}

/// "procedure 'name' on <device>": how every error about one procedure on one device starts.
std::string procedureOn(const Procedure &procedure, const Device &device) {
    return "procedure '" + procedure.name() + "' on " + device.caps.name;
}

}  // namespace

/// Per-device state of one graph: kernels and queue memory, kept across events so repeated
/// frames reuse them.
struct DeviceRuntime::GraphState {
    size_t procedures = 0;
    std::vector<Kernel> kernels;
    std::vector<Kernel> keyKernels;  // only for procedures with a priority function
    std::vector<size_t> localSize;
    std::vector<size_t> packageBytes;
    std::vector<size_t> capacity;    // packages per queue region
    std::vector<cl_uint> layout;     // TF_LAYOUT_WORDS per procedure (dispatcher/queue_layout.h)
    Buffer layoutBuffer;
    Buffer arenas[3];                // two ping-pong queue arenas and the priority selection
    // Counter sets 0..2 rotate: a generation reads set g % 3, writes set (g + 1) % 3 and resets
    // the third, which the next generation writes; so no launch is spent on resetting. Set 3
    // belongs to the selection arena.
    Buffer counters[4];              // each: header (TF_COUNTER_HEADER_WORDS) and the hole bitmaps
    size_t counterWords = 0;         // words of each counter set
    bool holeBitsDirty = false;      // some hole bitmap may have bits set (a generation left holes)
    std::vector<Buffer> deferred;    // per procedure: pipelineDepth x capacity records
    Buffer deferredCounts;           // per procedure: records deferred since the last merge
    std::vector<Buffer> keys;        // per procedure with a priority function
    Buffer maxKeys;
    // Counts come back into pinned (mapped) host memory, one slot per generation in flight:
    // a read into pageable memory is not asynchronous on every driver (NVIDIA stages it).
    Buffer readback;
    cl_uint *readbackHost = nullptr;
    size_t readbackSlots = 0;
    cl_command_queue queue = nullptr;
    bool ordered = false;            // tier two orders work at every generation
    bool warmedUp = false;           // every kernel launched once (GenerationLoop::warmUp)
    // The resident executor (ExecutorMode::Resident): its kernel, or why the graph has none here.
    bool residentTried = false;
    std::string residentUnavailable;
    Kernel residentKernel;
    std::vector<cl_uint> residentFirstOwn;  // per procedure: its first own argument of tf_resident
    Buffer residentControl, residentPlan;
    size_t residentGroups = 0;              // work-groups per launch; halved when a launch aborts
    size_t residentBudget = 64;             // generations per launch, adapted to about 2 ms
    uint64_t lastUse = 0;            // for evicting the state of graphs no longer run

    cl_uint *slot(size_t generation) {
        return readbackHost + (generation % readbackSlots) * 2 * TF_COUNTER_HEADER_WORDS(procedures);
    }
    ~GraphState() {
        if (readbackHost) clEnqueueUnmapMemObject(queue, readback.get(), readbackHost, 0, nullptr, nullptr);
    }
};

/// One enqueued generation and where its counts will land.
struct DeviceRuntime::Generation {
    size_t number = 0;
    std::vector<size_t> launched;
    std::vector<bool> fromSelection;
    std::vector<ClEvent> kernelEvents;
    const cl_uint *outCounters = nullptr;       // counter blocks of the output arena
    const cl_uint *selectedCounters = nullptr;  // and of the priority selection (tier two)
    int outArena = 0, outSet = 0;               // where its output went (to find holes later)
    ClEvent countsRead;
};

DeviceRuntime::DeviceRuntime(const Device &device, size_t index, const ExecutorOptions &options)
    : device_(device), index_(index), options_(options), context_(device, index) {
    const std::string source = withQueueLayout(cl_source::dispatcher_order);
    resetKernel_ = context_.programs().createKernel(source, "", "tf_reset_counters");
    carryKernel_ = context_.programs().createKernel(source, "", "tf_carry_all");
    partitionKernel_ = context_.programs().createKernel(source, "", "tf_partition");
}

DeviceRuntime::~DeviceRuntime() = default;

double DeviceRuntime::throughput() const {
    std::lock_guard lock(statsMutex_);
    if (measuredThroughput_ > 0.0) return measuredThroughput_;
    // A first guess until something was measured: compute units times clock.
    return std::max(1.0, double(device_.caps.computeUnits) * std::max<cl_uint>(device_.caps.clockMHz, 1));
}

namespace {
/// Graphs of the same procedures share a cost history.
std::string signature(const Graph &graph) {
    std::string key;
    for (size_t p = 0; p < graph.size(); ++p) key += graph.procedure(p).name() + '|';
    return key;
}
}  // namespace

DeviceEstimate DeviceRuntime::estimate(const Graph &graph) const {
    const double fallback = throughput();
    std::lock_guard lock(statsMutex_);
    auto found = measuredCosts_.find(signature(graph));
    if (found == measuredCosts_.end()) return {fallback, 0.0, 0.0};
    return {found->second.rate > 0.0 ? found->second.rate : fallback, found->second.fixedSeconds, 0.0};
}

std::vector<TraceSlice> DeviceRuntime::traceSlices() const {
    std::lock_guard lock(statsMutex_);
    return trace_;
}

DeviceRuntime::GraphState &DeviceRuntime::stateFor(const Graph &graph) {
    ++useCounter_;
    auto found = graphs_.find(graph.id());
    if (found != graphs_.end() && found->second->procedures == graph.size()) {
        found->second->lastUse = useCounter_;
        return *found->second;
    }
    // Graphs built per frame would otherwise pile up queue memory: keep the recently used few.
    if (graphs_.size() >= kMaxGraphStates) {
        auto oldest = std::min_element(graphs_.begin(), graphs_.end(), [](const auto &a, const auto &b) {
            return a.second->lastUse < b.second->lastUse;
        });
        graphs_.erase(oldest);
    }

    auto state = std::make_unique<GraphState>();
    state->procedures = graph.size();
    state->lastUse = useCounter_;
    const std::string defines = graph.sharedDefines();
    for (size_t p = 0; p < graph.size(); ++p) {
        const Procedure &procedure = graph.procedure(p);
        // The #line directives make a build log name the procedure's own source and its lines,
        // not lines shifted by the device API prepended to it (procedure names are identifiers).
        std::string source = withQueueLayout(cl_source::dispatcher_queue) + "\n#line 1 \"" + procedure.name() +
                             "\"\n" + procedure.source();
        // The procedure's own options after the graph's, so that its defines win as they would
        // later on a command line.
        BuildOptions built = BuildOptions::parse(defines).add(BuildOptions::parse(procedure.options()));
        if (!procedure.priorityFunctionName().empty()) {
            source += "\n#line 1 \"dispatcher_priority.cl\"\n" + std::string(cl_source::dispatcher_priority);
            built.define("TF_PRIORITY_FUNCTION", procedure.priorityFunctionName());
        }
        const std::string options = built.str();
        try {
            state->kernels.push_back(context_.programs().createKernel(source, options, procedure.kernelName()));
            state->keyKernels.push_back(procedure.priorityFunctionName().empty()
                                            ? Kernel()
                                            : context_.programs().createKernel(source, options, "tf_priority_keys"));
        } catch (const ClError &error) {
            const std::string missing = error.status() == CL_BUILD_PROGRAM_FAILURE
                                            ? missingProcedures(procedure.source(), graph, error.detail())
                                            : std::string();
            throw ClError(error.status(), error.call(),
                          procedureOn(procedure, device_) + ": " + missing + error.detail(), error.where());
        }
        const cl_uint arguments = kernelArgumentCount(state->kernels.back().get());
        if (arguments < kPrefixArguments)
            throw std::invalid_argument(procedureOn(procedure, device_) + ": kernel '" + procedure.kernelName() +
                                        "' takes " + std::to_string(arguments) +
                                        " arguments; a procedure's kernel starts with TF_PROCEDURE_PARAMS (" +
                                        std::to_string(kPrefixArguments) + " arguments)");
        size_t kernelLimit = 0;
        TF_CHECK_CL(clGetKernelWorkGroupInfo(state->kernels.back().get(), device_.id, CL_KERNEL_WORK_GROUP_SIZE,
                                             sizeof kernelLimit, &kernelLimit, nullptr));
        size_t local = procedure.workItems();
        if (procedure.mapping() == PackageMapping::WorkGroupPerPackage) {
            if (local > kernelLimit)
                throw std::runtime_error("procedure '" + procedure.name() + "' needs work-groups of " +
                                         std::to_string(local) + " but " + device_.caps.name + " allows " +
                                         std::to_string(kernelLimit) + " for this kernel");
        } else {
            if (local == 0) local = std::min<size_t>(64, kernelLimit);
            local = std::min(local, kernelLimit);
        }
        state->localSize.push_back(std::max<size_t>(local, 1));
        state->packageBytes.push_back(procedure.packageBytes());
        state->capacity.push_back(0);
        if (procedure.staticPriority() != graph.procedure(0).staticPriority() ||
            !procedure.priorityFunctionName().empty())
            state->ordered = true;
    }
    // The counter sets are allocated with the queues (resize): their hole bitmaps follow the capacities.
    const size_t counterBytes = TF_COUNTER_HEADER_WORDS(graph.size()) * sizeof(cl_uint);
    state->deferredCounts = context_.createBuffer("deferred counters", graph.size() * sizeof(cl_uint));
    state->maxKeys = context_.createBuffer("priority maxima", graph.size() * sizeof(cl_int));
    state->queue = context_.queue();
    state->readbackSlots = std::max<size_t>(options_.pipelineDepth, 1) + 2;
    const size_t readbackBytes = std::max<size_t>(state->readbackSlots * 2 * counterBytes, 16);
    state->readback = context_.createBuffer("count readback", readbackBytes, CL_MEM_ALLOC_HOST_PTR);
    cl_int status = CL_SUCCESS;
    state->readbackHost = static_cast<cl_uint *>(clEnqueueMapBuffer(context_.queue(), state->readback.get(), CL_TRUE,
                                                                    CL_MAP_READ | CL_MAP_WRITE, 0, readbackBytes, 0,
                                                                    nullptr, nullptr, &status));
    checkCl(status, "clEnqueueMapBuffer", "count readback");
    state->deferred.resize(graph.size());
    state->keys.resize(graph.size());
    auto &slot = graphs_[graph.id()];
    slot = std::move(state);
    return *slot;
}

namespace {

size_t bitmapWords(size_t slots) { return (slots + 31) / 32; }

/// Where the queues of one capacity vector lie: arena bytes, and the words of a counter set.
struct QueueExtent {
    size_t arenaBytes = 0;
    size_t counterWords = 0;
};

/// Lays out queue regions (in the arenas) and hole bitmaps (in the counter sets) for `capacity`.
QueueExtent computeLayout(const std::vector<size_t> &capacity, const std::vector<size_t> &packageBytes,
                          std::vector<cl_uint> &layout) {
    layout.assign(capacity.size() * TF_LAYOUT_WORDS, 0);
    QueueExtent extent{0, TF_COUNTER_HEADER_WORDS(capacity.size())};
    for (size_t p = 0; p < capacity.size(); ++p) {
        layout[TF_LAYOUT(p, TF_LAYOUT_OFFSET_LO)] = cl_uint(extent.arenaBytes & 0xffffffffu);
        layout[TF_LAYOUT(p, TF_LAYOUT_OFFSET_HI)] = cl_uint(uint64_t(extent.arenaBytes) >> 32);
        layout[TF_LAYOUT(p, TF_LAYOUT_CAPACITY)] = cl_uint(capacity[p]);
        layout[TF_LAYOUT(p, TF_LAYOUT_PACKAGE_BYTES)] = cl_uint(packageBytes[p]);
        layout[TF_LAYOUT(p, TF_LAYOUT_HOLE_WORD)] = cl_uint(extent.counterWords);
        extent.arenaBytes = roundUp(extent.arenaBytes + capacity[p] * packageBytes[p], kRegionAlignment);
        extent.counterWords += bitmapWords(capacity[p]);
    }
    return extent;
}

size_t regionOffset(const std::vector<cl_uint> &layout, size_t p) {
    return size_t(layout[TF_LAYOUT(p, TF_LAYOUT_OFFSET_LO)]) |
           (size_t(layout[TF_LAYOUT(p, TF_LAYOUT_OFFSET_HI)]) << 32);
}

}  // namespace

/// One run of an event's part on one device: what used to be the locals of one long function
/// are the members, the steps the two loops share are the member functions. The pipelined loop
/// (tier one only) keeps `depth` generations enqueued and reads their counts asynchronously;
/// the ordered loop (tier two) chooses at every generation what runs.
class DeviceRuntime::GenerationLoop {
  public:
    GenerationLoop(DeviceRuntime &runtime, const Event &event, const std::vector<InitialSlice> &slices,
                   const std::function<void(const GenerationRecord &)> &observer)
        : runtime_(runtime), context_(runtime.context_), options_(runtime.options_), event_(event),
          slices_(slices), observer_(observer), wallStart_(Clock::now()), graph_(event.graph()),
          s(runtime.stateFor(graph_)), P(graph_.size()), queue_(context_.queue()),
          depth_(s.ordered ? 1 : std::max<size_t>(1, options_.pipelineDepth)), none_(P, 0) {
        report_.event = event.name();
        for (size_t p = 0; p < P; ++p) report_.procedures.push_back({graph_.procedure(p).name()});
    }

    /// What a run does before its first generation, without one (Executor::prepare).
    void prepare() { setUp(); }

    RunReport run() {
        setUp();
        const RunOutcome outcome = s.residentKernel ? runResident() : s.ordered ? runOrdered() : runPipelined();
        return finish(outcome);
    }

  private:
    void setUp();
    void prepareResident();
    RunOutcome runResident();
    bool launchResident();
    std::vector<cl_uint> enqueueResident(size_t budget, double &seconds);
    RunOutcome runPipelined();
    void enqueuePipelined(const std::vector<bool> &runnable);
    RunOutcome runOrdered();
    RunReport finish(RunOutcome outcome);
    void keepDropped(size_t p);

    bool resize(const std::vector<size_t> &wanted, int keep, const std::vector<size_t> &valid,
                const std::vector<size_t> &deferredRecords);
    void writeCounters(int set, const std::vector<size_t> &counts);
    void resetAllCounters(const std::vector<size_t> &queued);
    bool ancestorsDrained(size_t p, const std::vector<size_t> &queued) const;
    std::vector<bool> runnableProcedures() const;
    void absorb(Generation &g);
    void absorbCounters(const cl_uint *counters, size_t generation, int arena, int set);
    void drain();
    void merge();
    void compactHoles();
    void bindArguments(size_t p);
    void warmUp();
    void bindPrefix(size_t p, int inputArena, int inputSet, bool resetsSpare);
    void launch(Generation &g, size_t p, int inputArena, size_t sizeHint, bool resetsSpare);
    void enqueueSmall(cl_kernel kernel, size_t items);
    void resetCounters(int set);
    void carry(size_t p, size_t count);
    void readCounts(Generation &g, bool withSelection);
    void rotate();
    std::optional<RunOutcome> stopReason() const;
    bool allEmpty() const {
        return std::all_of(counts_.begin(), counts_.end(), [](size_t c) { return c == 0; });
    }

    DeviceRuntime &runtime_;
    DeviceContext &context_;
    const ExecutorOptions &options_;
    const Event &event_;
    const std::vector<InitialSlice> &slices_;
    const std::function<void(const GenerationRecord &)> &observer_;
    const Clock::time_point wallStart_;
    const Graph &graph_;
    GraphState &s;      // the graph's queues and kernels on this device (short: used on every line)
    const size_t P;     // procedures of the graph
    const cl_command_queue queue_;
    const size_t depth_;
    const std::vector<size_t> none_;
    static constexpr cl_uint kZero = 0;

    RunReport report_;
    int in_ = 0, out_ = 1;                           // queue arenas
    int inSet_ = 0, outSet_ = 1, spareSet_ = 2;      // counter sets, rotated after every generation
    double setupSeconds_ = 0.0;
    Clock::time_point loopStart_;
    std::optional<Clock::time_point> deadline_;
    std::vector<size_t> initialCount_;
    std::vector<size_t> counts_;             // packages queued for the next generation (latest readback)
    std::vector<size_t> previousCounts_;
    std::vector<size_t> deferredSinceMerge_; // cumulative, as the device counts it
    std::vector<size_t> demandSinceMerge_;
    bool mustMerge_ = false;
    // A generation that left holes (tf_reserve_many): where its output is, and the holes per
    // procedure. The generations behind it ran frozen, so their counts say nothing.
    struct HoleSet {  // no default member initializers: clang cannot use them for an optional member
        int arena, set;
        std::vector<size_t> holes;
    };
    std::optional<HoleSet> holeSet_;
    std::optional<LostWork> lostWork_;
    size_t generationsWithWork_ = 0;
    size_t enqueued_ = 0;
    size_t residentLaunches_ = 0;
    double busySeconds_ = 0.0;
    std::deque<Generation> inflight_;
};

RunReport DeviceRuntime::run(const Event &event, const std::vector<InitialSlice> &slices,
                             const std::function<void(const GenerationRecord &)> &observer) {
    return GenerationLoop(*this, event, slices, observer).run();
}

// --- queue memory ------------------------------------------------------------------------------
// Grows the regions to `wanted` packages; keeps `valid` packages of arena `keep` (or none) and
// appends `deferredRecords` packages from the old deferred buffers behind them.
bool DeviceRuntime::GenerationLoop::resize(const std::vector<size_t> &wanted, int keep,
                                           const std::vector<size_t> &valid,
                                           const std::vector<size_t> &deferredRecords) {
    std::vector<size_t> capacity(P);
    bool grew = false;
    for (size_t p = 0; p < P; ++p) {
        capacity[p] = std::max(s.capacity[p], wanted[p]);
        if (capacity[p] > kMaxCapacity)
            throw DeviceMemoryError("queue of procedure '" + graph_.procedure(p).name() + "' would need " +
                                    std::to_string(capacity[p]) + " packages, more than a queue can hold");
        grew = grew || capacity[p] != s.capacity[p] || !s.arenas[0];
    }
    std::vector<cl_uint> layout;
    const QueueExtent extent = computeLayout(capacity, s.packageBytes, layout);
    if (grew) {
        Buffer fresh[3];
        const char *names[3] = {"queue arena A", "queue arena B", "priority selection arena"};
        for (int arena = 0; arena < 3; ++arena) {
            if (arena == 2 && !s.ordered) continue;  // the selection is only used by tier two
            fresh[arena] = context_.createBuffer(names[arena], extent.arenaBytes);
        }
        if (keep >= 0)
            for (size_t p = 0; p < P; ++p)
                if (valid[p] > 0)
                    TF_CHECK_CL(clEnqueueCopyBuffer(queue_, s.arenas[keep].get(), fresh[keep].get(),
                                                    regionOffset(s.layout, p), regionOffset(layout, p),
                                                    valid[p] * s.packageBytes[p], 0, nullptr, nullptr));
        for (int arena = 0; arena < 3; ++arena) s.arenas[arena] = std::move(fresh[arena]);
        if (!s.layoutBuffer || s.layoutBuffer.bytes() < layout.size() * sizeof(cl_uint))
            s.layoutBuffer = context_.createBuffer("queue layout", layout.size() * sizeof(cl_uint));
        context_.write(s.layoutBuffer, layout.data(), layout.size() * sizeof(cl_uint));
    }
    if (grew || !s.counters[0]) {
        // Every caller rewrites the counters after a resize (resetAllCounters): only the hole
        // bitmaps must start clear.
        for (int set = 0; set < 4; ++set) {
            s.counters[set] = context_.createBuffer("queue counters", extent.counterWords * sizeof(cl_uint));
            context_.fill(s.counters[set], &kZero, sizeof kZero, 0, extent.counterWords * sizeof(cl_uint));
        }
        s.counterWords = extent.counterWords;
        s.holeBitsDirty = false;
    }
    for (size_t p = 0; p < P; ++p)
        if (keep >= 0 && deferredRecords[p] > 0)
            TF_CHECK_CL(clEnqueueCopyBuffer(queue_, s.deferred[p].get(), s.arenas[keep].get(), 0,
                                            regionOffset(layout, p) + valid[p] * s.packageBytes[p],
                                            deferredRecords[p] * s.packageBytes[p], 0, nullptr, nullptr));
    for (size_t p = 0; p < P; ++p) {
        // A generation defers at most its input, and at most `depth` generations run
        // between two merges, so this buffer cannot overflow.
        size_t deferredBytes = depth_ * capacity[p] * s.packageBytes[p];
        if (!s.deferred[p] || s.deferred[p].bytes() < deferredBytes) {
            context_.finish();  // the old buffer may still feed a copy
            s.deferred[p] = context_.createBuffer("deferred packages of " + graph_.procedure(p).name(),
                                                  deferredBytes);
        }
        if (!graph_.procedure(p).priorityFunctionName().empty() &&
            (!s.keys[p] || s.keys[p].bytes() < capacity[p] * sizeof(cl_int)))
            s.keys[p] = context_.createBuffer("priority keys of " + graph_.procedure(p).name(),
                                              capacity[p] * sizeof(cl_int));
    }
    s.capacity = capacity;
    s.layout = layout;
    return grew;
}

void DeviceRuntime::GenerationLoop::writeCounters(int set, const std::vector<size_t> &counts) {
    std::vector<cl_uint> words(TF_COUNTER_HEADER_WORDS(P), 0);
    for (size_t p = 0; p < P; ++p) {
        words[TF_COUNTER(p, TF_COUNTER_HANDED_OUT)] = cl_uint(counts[p]);
        words[TF_COUNTER(p, TF_COUNTER_VALID_END)] = cl_uint(s.capacity[p]);
    }
    context_.write(s.counters[set], words.data(), words.size() * sizeof(cl_uint));
}

void DeviceRuntime::GenerationLoop::resetAllCounters(const std::vector<size_t> &queued) {  // host side, nothing in flight
    writeCounters(inSet_, queued);
    writeCounters(outSet_, none_);
    writeCounters(spareSet_, none_);
    if (s.holeBitsDirty) {
        const size_t header = TF_COUNTER_HEADER_WORDS(P) * sizeof(cl_uint);
        for (int set = 0; set < 3; ++set)
            context_.fill(s.counters[set], &kZero, sizeof kZero, header, s.counterWords * sizeof(cl_uint) - header);
        s.holeBitsDirty = false;
    }
}

// --- initial packages --------------------------------------------------------------------------
void DeviceRuntime::GenerationLoop::setUp() {
    initialCount_.assign(P, 0);
    for (const InitialSlice &slice : slices_) initialCount_[slice.procedure] += slice.count;
    {
        std::vector<size_t> wanted(P);
        for (size_t p = 0; p < P; ++p) {
            size_t hint = graph_.procedure(p).capacityHint() ? graph_.procedure(p).capacityHint()
                                                             : options_.initialQueueCapacity;
            wanted[p] = s.capacity[p] ? std::max(s.capacity[p], nextPowerOfTwo(initialCount_[p]))
                                      : std::max(hint, nextPowerOfTwo(initialCount_[p]));
        }
        resize(wanted, -1, {}, {});
    }
    {
        std::vector<size_t> filled(P, 0);
        for (const InitialSlice &slice : slices_) {
            size_t p = slice.procedure;
            TF_CHECK_CL(clEnqueueWriteBuffer(queue_, s.arenas[in_].get(), CL_TRUE,
                                             regionOffset(s.layout, p) + filled[p] * s.packageBytes[p],
                                             slice.count * s.packageBytes[p], slice.records, 0, nullptr, nullptr));
            filled[p] += slice.count;
        }
    }
    context_.fill(s.deferredCounts, &kZero, sizeof kZero, 0, P * sizeof(cl_uint));
    if (options_.mode == ExecutorMode::Resident) prepareResident();
    for (size_t p = 0; p < P; ++p) bindArguments(p);
    if (!s.warmedUp) warmUp();
    // Building kernels, uploading packages and binding (which may upload data) is set-up; the
    // dispatcher's overhead is what the generation loop adds to the kernels' time.
    context_.finish();
    setupSeconds_ = secondsSince(wallStart_);
    loopStart_ = Clock::now();

    // --- bookkeeping ---
    counts_ = initialCount_;
    resetAllCounters(counts_);
    previousCounts_ = counts_;
    deferredSinceMerge_.assign(P, 0);
    demandSinceMerge_.assign(P, 0);

    deadline_ = event_.deadline();
    if (event_.timeLimit()) {
        Clock::time_point limit = Clock::now() + *event_.timeLimit();
        deadline_ = deadline_ ? std::min(*deadline_, limit) : limit;
    }
}

// Issue 13: an argument the binder left out surfaced at the first launch as
// CL_INVALID_KERNEL_ARGS, naming neither the procedure nor the argument; it is checked here,
// before anything is launched, against the kernel's own count.
void DeviceRuntime::GenerationLoop::bindArguments(size_t p) {
    const Procedure &procedure = graph_.procedure(p);
    cl_kernel kernel = s.kernels[p].get();
    KernelArgs args(kernel, kPrefixArguments);
    if (s.residentKernel) args.mirrorTo(s.residentKernel.get(), s.residentFirstOwn[p]);
    if (const ArgumentBinder &binder = procedure.binder()) {
        try {
            binder(context_, args);
        } catch (const ClError &error) {
            throw ClError(error.status(), error.call(),
                          procedureOn(procedure, runtime_.device_) + ", in its binder: " + error.detail(), error.where());
        }
    }
    const cl_uint expected = kernelArgumentCount(kernel);
    const cl_uint bound = kPrefixArguments + args.bound();
    if (bound != expected)
        throw std::invalid_argument(
            procedureOn(procedure, runtime_.device_) + ": kernel '" + procedure.kernelName() + "' takes " +
            std::to_string(expected) + " arguments (" + std::to_string(kPrefixArguments) +
            " of TF_PROCEDURE_PARAMS, then its own), but " + std::to_string(bound) + " are bound (the binder set " +
            std::to_string(args.bound()) + "); argument " + std::to_string(bound) + " is the first missing");
}

// PoCL compiles a kernel's work-group function at its first launch, not in clBuildProgram: one
// launch of every kernel on empty queues, before a timeout's clock starts, keeps that out of the
// first event's time limit (and out of tier one's measurements). Kernels already run on empty
// queues (the pipeline's speculative launches), so this launch does nothing else.
void DeviceRuntime::GenerationLoop::warmUp() {
    resetAllCounters(none_);
    for (size_t p = 0; p < P; ++p) {
        bindPrefix(p, in_, inSet_, false);
        const size_t local = s.localSize[p];
        try {
            TF_CHECK_CL(clEnqueueNDRangeKernel(queue_, s.kernels[p].get(), 1, nullptr, &local, &local, 0, nullptr,
                                               nullptr));
        } catch (const ClError &error) {
            throw ClError(error.status(), error.call(),
                          procedureOn(graph_.procedure(p), runtime_.device_) + ", warm-up launch: " + error.detail(),
                          error.where());
        }
        if (s.keyKernels[p]) {
            KernelArgs(s.keyKernels[p].get())
                .add(s.arenas[in_]).add(s.counters[inSet_]).add(s.layoutBuffer).add(cl_uint(p))
                .add(s.keys[p]).add(s.maxKeys);
            enqueueSmall(s.keyKernels[p].get(), 0);
            KernelArgs(runtime_.partitionKernel_.get())
                .add(s.arenas[in_]).add(s.counters[inSet_]).add(s.keys[p]).add(cl_int(0))
                .add(s.arenas[2]).add(s.counters[kSelectionSet]).add(s.arenas[out_]).add(s.counters[outSet_])
                .add(s.layoutBuffer).add(cl_uint(p));
            enqueueSmall(runtime_.partitionKernel_.get(), 0);
        }
    }
    resetCounters(spareSet_);
    if (P > 0) carry(0, 0);
    // The resident kernel's first launch, on empty queues, also tells whether all its
    // work-groups run at once (with this kernel's resources, which the probe could not know).
    while (s.residentKernel) {
        double seconds = 0.0;
        if (enqueueResident(1, seconds)[TF_RESIDENT_EXIT] != TF_EXIT_ABORTED) break;
        if (s.residentGroups > 1) {
            s.residentGroups /= 2;
            continue;
        }
        s.residentUnavailable = "the resident kernel's work-groups did not all run at once (measured)";
        s.residentKernel = Kernel();
    }
    s.warmedUp = true;
}

bool DeviceRuntime::GenerationLoop::ancestorsDrained(size_t p, const std::vector<size_t> &queued) const {
    for (size_t a : graph_.ancestors(p))
        if (queued[a] > 0) return false;
    return true;
}

std::vector<bool> DeviceRuntime::GenerationLoop::runnableProcedures() const {
    std::vector<bool> runnable(P);
    for (size_t p = 0; p < P; ++p) runnable[p] = ancestorsDrained(p, counts_);
    return runnable;
}

// Reads what a generation did, once its counts have arrived.
void DeviceRuntime::GenerationLoop::absorb(Generation &g) {
    cl_event done = g.countsRead.get();
    TF_CHECK_CL(clWaitForEvents(1, &done));
    // Behind a generation that left holes every launch ran on nothing (tf_make_context).
    const bool frozen = (g.outCounters[TF_SET_FLAGS(P)] & TF_SET_FROZEN) != 0;
    bool hadWork = false;
    for (size_t j = 0; j < g.launched.size(); ++j) {
        size_t p = g.launched[j];
        size_t input = g.fromSelection[j] ? std::min(g.selectedCounters[TF_COUNTER(p, TF_COUNTER_HANDED_OUT)],
                                                     g.selectedCounters[TF_COUNTER(p, TF_COUNTER_VALID_END)])
                                          : counts_[p];
        size_t newlyDeferred = g.outCounters[TF_COUNTER(p, TF_COUNTER_DEFERRED)];
        ProcedureStatistics &stats = report_.procedures[p];
        if (frozen) input = newlyDeferred = 0;
        stats.packages += input - std::min(input, newlyDeferred);
        stats.launches += 1;
        hadWork = hadWork || input > 0;
        if (auto interval = kernelInterval(g.kernelEvents[j].get())) {
            double seconds = double(interval->second - interval->first) * 1e-9;
            stats.deviceSeconds += seconds;
            busySeconds_ += seconds;
            if (options_.trace) {
                std::lock_guard lock(runtime_.statsMutex_);
                if (runtime_.traceOriginMicroseconds_ < 0.0) {
                    runtime_.traceDeviceOrigin_ = interval->first;
                    runtime_.traceOriginMicroseconds_ = 0.0;
                }
                runtime_.trace_.push_back({graph_.procedure(p).name(), g.number, input,
                                           double(interval->first - runtime_.traceDeviceOrigin_) * 1e-3,
                                           double(interval->second - interval->first) * 1e-3});
            }
        }
    }
    if (hadWork) ++generationsWithWork_;
    if (frozen) return;
    absorbCounters(g.outCounters, g.number, g.outArena, g.outSet);
}

// What the counter set a generation wrote (in arena `arena`, counter set `set`) says: the queues
// for the next generation, overflow, holes and lost work. A package whose reservation failed and
// that did not defer itself lost the work it meant to emit; nothing can bring it back, so the run
// ends and says who lost what (only procedures that ran can fail a reservation).
void DeviceRuntime::GenerationLoop::absorbCounters(const cl_uint *counters, size_t generation, int arena, int set) {
    for (size_t p = 0; p < P && !lostWork_; ++p) {
        const size_t failed = counters[TF_COUNTER(p, TF_COUNTER_FAILED)];
        const size_t deferred = counters[TF_COUNTER(p, TF_COUNTER_DEFERRED)];
        if (failed > deferred) lostWork_ = LostWork{graph_.procedure(p).name(), generation, failed - deferred};
    }
    previousCounts_ = counts_;
    for (size_t p = 0; p < P; ++p) {
        counts_[p] = std::min(counters[TF_COUNTER(p, TF_COUNTER_HANDED_OUT)], counters[TF_COUNTER(p, TF_COUNTER_VALID_END)]);
        demandSinceMerge_[p] = std::max<size_t>(demandSinceMerge_[p], counters[TF_COUNTER(p, TF_COUNTER_DEMAND)]);
        deferredSinceMerge_[p] += counters[TF_COUNTER(p, TF_COUNTER_DEFERRED)];
        if (deferredSinceMerge_[p] > 0) mustMerge_ = true;
    }
    if (counters[TF_SET_FLAGS(P)] & TF_SET_HAS_HOLES) {
        HoleSet &holes = holeSet_.emplace(HoleSet{arena, set, {}});
        for (size_t p = 0; p < P; ++p) holes.holes.push_back(counters[TF_COUNTER(p, TF_COUNTER_HOLES)]);
        s.holeBitsDirty = true;
        mustMerge_ = true;
    }
    if (observer_) {
        std::vector<size_t> queued = counts_;
        if (holeSet_)
            for (size_t p = 0; p < P; ++p) queued[p] -= std::min(queued[p], holeSet_->holes[p]);
        observer_({runtime_.index_, generation, queued});
    }
}

void DeviceRuntime::GenerationLoop::drain() {
    while (!inflight_.empty()) {
        absorb(inflight_.front());
        inflight_.pop_front();
    }
}

// Feeds deferred packages back after growing the queues (the pipeline is drained).
void DeviceRuntime::GenerationLoop::merge() {
    if (holeSet_) compactHoles();
    std::vector<size_t> wanted(P);
    for (size_t p = 0; p < P; ++p) {
        size_t needed = counts_[p] + deferredSinceMerge_[p] + demandSinceMerge_[p];
        wanted[p] = needed * 2 > s.capacity[p] ? nextPowerOfTwo(needed * 2) : s.capacity[p];
    }
    if (resize(wanted, in_, counts_, deferredSinceMerge_)) ++report_.queueGrowths;
    for (size_t p = 0; p < P; ++p) {
        report_.procedures[p].deferred += deferredSinceMerge_[p];
        counts_[p] += deferredSinceMerge_[p];
        deferredSinceMerge_[p] = 0;
        demandSinceMerge_[p] = 0;
    }
    resetAllCounters(counts_);  // the capacities may have grown: every set's valid end follows them
    context_.fill(s.deferredCounts, &kZero, sizeof kZero, 0, P * sizeof(cl_uint));
    mustMerge_ = false;
}

// Takes the holes out of the queues of the generation that left them, and makes its output
// the input again (the frozen generations behind it rotated the arenas and sets but wrote
// nothing there). On the host: holes arise only when a multi-queue reservation overflows, and
// every overflow at least doubles a queue, so this runs a few times per run at most, and a
// device compaction would need a scan for so rare a case.
void DeviceRuntime::GenerationLoop::compactHoles() {
    in_ = holeSet_->arena;
    out_ = 1 - in_;
    inSet_ = holeSet_->set;
    outSet_ = (inSet_ + 1) % 3;
    spareSet_ = (inSet_ + 2) % 3;
    for (size_t p = 0; p < P; ++p) {
        if (holeSet_->holes[p] == 0 || counts_[p] == 0) continue;
        const size_t count = counts_[p], bytes = s.packageBytes[p], offset = regionOffset(s.layout, p);
        std::vector<cl_uint> bits(bitmapWords(count));
        context_.read(s.counters[inSet_], bits.data(), bits.size() * sizeof(cl_uint),
                      s.layout[TF_LAYOUT(p, TF_LAYOUT_HOLE_WORD)] * sizeof(cl_uint));
        std::vector<std::byte> records(count * bytes);
        context_.read(s.arenas[in_], records.data(), records.size(), offset);
        size_t kept = 0;
        for (size_t slot = 0; slot < count; ++slot) {
            if (bits[slot / 32] >> (slot % 32) & 1u) continue;
            if (kept != slot) std::memcpy(&records[kept * bytes], &records[slot * bytes], bytes);
            ++kept;
        }
        if (kept > 0) context_.write(s.arenas[in_], records.data(), kept * bytes, offset);
        counts_[p] = kept;
    }
    holeSet_.reset();
}

// `resetsSpare`: this launch also resets the spare counter set for the next generation.
void DeviceRuntime::GenerationLoop::launch(Generation &g, size_t p, int inputArena, size_t sizeHint,
                                           bool resetsSpare) {
    cl_kernel kernel = s.kernels[p].get();
    const bool fromSelection = inputArena == 2;
    bindPrefix(p, inputArena, fromSelection ? kSelectionSet : inSet_, resetsSpare);
    const size_t local = s.localSize[p];
    const size_t units = std::max<size_t>(1, runtime_.device_.caps.computeUnits);
    size_t global;
    if (graph_.procedure(p).mapping() == PackageMapping::WorkGroupPerPackage) {
        // Enough groups to fill the device a few times over; groups stride over the rest.
        global = std::clamp<size_t>(sizeHint, 1, units * 64) * local;
    } else {
        global = roundUp(std::clamp<size_t>(sizeHint, 1, units * local * 256), local);
    }
    cl_event done = nullptr;
    try {
        TF_CHECK_CL(clEnqueueNDRangeKernel(queue_, kernel, 1, nullptr, &global, &local, 0, nullptr, &done));
    } catch (const ClError &error) {
        throw ClError(error.status(), error.call(),
                      procedureOn(graph_.procedure(p), runtime_.device_) + ", generation " + std::to_string(g.number) +
                          ": " + error.detail(),
                      error.where());
    }
    g.launched.push_back(p);
    g.fromSelection.push_back(fromSelection);
    g.kernelEvents.emplace_back(done);
}

// The TF_PROCEDURE_PARAMS arguments of procedure p's kernel for one launch.
void DeviceRuntime::GenerationLoop::bindPrefix(size_t p, int inputArena, int inputSet, bool resetsSpare) {
    KernelArgs(s.kernels[p].get())
        .add(s.arenas[inputArena])
        .add(s.counters[inputSet])
        .add(s.arenas[out_])
        .add(s.counters[outSet_])
        .add(s.layoutBuffer)
        .add(s.deferred[p])
        .add(s.deferredCounts)
        .add(cl_uint(p))
        .add(s.counters[spareSet_])
        .add(cl_uint(resetsSpare ? 1 : 0));
}

void DeviceRuntime::GenerationLoop::enqueueSmall(cl_kernel kernel, size_t items) {
    size_t global = roundUp(std::max<size_t>(items, 1), 64), local = 64;
    if (local > runtime_.device_.caps.maxWorkGroupSize) local = 1;
    TF_CHECK_CL(clEnqueueNDRangeKernel(queue_, kernel, 1, nullptr, &global, &local, 0, nullptr, nullptr));
}

void DeviceRuntime::GenerationLoop::resetCounters(int set) {
    KernelArgs(runtime_.resetKernel_.get()).add(s.counters[set]).add(s.layoutBuffer).add(cl_uint(P));
    enqueueSmall(runtime_.resetKernel_.get(), P);
}

void DeviceRuntime::GenerationLoop::carry(size_t p, size_t count) {
    KernelArgs(runtime_.carryKernel_.get())
        .add(s.arenas[in_]).add(s.counters[inSet_]).add(s.arenas[out_]).add(s.counters[outSet_])
        .add(s.layoutBuffer).add(cl_uint(p));
    enqueueSmall(runtime_.carryKernel_.get(), std::min<size_t>(std::max<size_t>(count, 1), 1u << 16));
}

void DeviceRuntime::GenerationLoop::readCounts(Generation &g, bool withSelection) {
    cl_uint *slot = s.slot(g.number);
    const size_t headerWords = TF_COUNTER_HEADER_WORDS(P), blockBytes = headerWords * sizeof(cl_uint);
    g.outCounters = slot;
    g.outArena = out_;
    g.outSet = outSet_;
    if (withSelection) {
        g.selectedCounters = slot + headerWords;
        TF_CHECK_CL(clEnqueueReadBuffer(queue_, s.counters[kSelectionSet].get(), CL_FALSE, 0, blockBytes,
                                        slot + headerWords, 0, nullptr, nullptr));
    }
    cl_event done = nullptr;
    TF_CHECK_CL(clEnqueueReadBuffer(queue_, s.counters[outSet_].get(), CL_FALSE, 0, blockBytes, slot, 0, nullptr,
                                    &done));
    g.countsRead = ClEvent(done);
    TF_CHECK_CL(clFlush(queue_));
}

void DeviceRuntime::GenerationLoop::rotate() {
    std::swap(in_, out_);
    const int consumed = inSet_;
    inSet_ = outSet_;
    outSet_ = spareSet_;
    spareSet_ = consumed;
}

std::optional<RunOutcome> DeviceRuntime::GenerationLoop::stopReason() const {
    if (event_.cancelToken().cancelled()) return RunOutcome::Cancelled;
    if (deadline_ && Clock::now() >= *deadline_) return RunOutcome::DeadlineExceeded;
    if (enqueued_ >= options_.maxGenerations) return RunOutcome::GenerationLimit;
    return std::nullopt;
}

// Fast path: keep `depth` generations enqueued, read counts asynchronously.
RunOutcome DeviceRuntime::GenerationLoop::runPipelined() {
    std::vector<bool> runnable = runnableProcedures();
    while (true) {
        if (mustMerge_) {
            drain();
            if (lostWork_) return RunOutcome::LostWork;
            merge();
            runnable = runnableProcedures();
        }
        if (allEmpty() && inflight_.empty()) return RunOutcome::Drained;
        if (auto reason = stopReason()) {
            drain();
            if (lostWork_) return RunOutcome::LostWork;
            if (mustMerge_) merge();
            return allEmpty() ? RunOutcome::Drained : *reason;
        }
        while (inflight_.size() < depth_ && enqueued_ < options_.maxGenerations) enqueuePipelined(runnable);
        if (inflight_.empty()) return RunOutcome::GenerationLimit;
        absorb(inflight_.front());
        inflight_.pop_front();
        if (lostWork_) return RunOutcome::LostWork;
        if (mustMerge_) continue;
        if (allEmpty()) {
            drain();  // the rest ran on empty queues
            if (lostWork_) return RunOutcome::LostWork;
            if (!mustMerge_ && allEmpty()) return RunOutcome::Drained;
            continue;
        }
        bool unblocks = false;
        for (size_t p = 0; p < P; ++p) unblocks = unblocks || (!runnable[p] && ancestorsDrained(p, counts_));
        bool reblocks = false;
        for (size_t p = 0; p < P; ++p) reblocks = reblocks || (runnable[p] && !ancestorsDrained(p, counts_));
        if (unblocks || reblocks) {
            // Only an exact count (nothing in flight) may release an edge.
            drain();
            if (!mustMerge_) runnable = runnableProcedures();
        }
    }
}

// One more generation behind those in flight: waiting procedures carry their queues over, the
// runnable ones launch.
void DeviceRuntime::GenerationLoop::enqueuePipelined(const std::vector<bool> &runnable) {
    Generation &g = inflight_.emplace_back();
    g.number = enqueued_++;
    // This generation's output set was reset by the previous generation (or the host).
    for (size_t p = 0; p < P; ++p)
        if (!runnable[p]) carry(p, counts_[p]);
    bool spareReset = false;
    for (size_t p = 0; p < P; ++p) {
        if (!runnable[p]) continue;
        // The count is known only for the generation before those in flight; extrapolate
        // its growth so that a growing tree gets a launch of about the right size.
        double growth = previousCounts_[p] > 0
                            ? std::clamp(double(counts_[p]) / double(previousCounts_[p]), 1.0, 8.0)
                            : 2.0;
        size_t hint = size_t(double(std::max<size_t>(counts_[p], 1)) *
                             std::pow(growth, double(inflight_.size() - 1)));
        launch(g, p, in_, hint, !spareReset);
        spareReset = true;
    }
    if (!spareReset) resetCounters(spareSet_);
    readCounts(g, false);
    rotate();
}

// Tier two: order work at every generation; only the highest queued priority runs.
RunOutcome DeviceRuntime::GenerationLoop::runOrdered() {
    const cl_int lowest = INT_MIN;
    while (true) {
        if (lostWork_) return RunOutcome::LostWork;
        if (mustMerge_) merge();
        if (allEmpty()) return RunOutcome::Drained;
        if (auto reason = stopReason()) return *reason;
        std::vector<bool> ready(P);
        std::vector<cl_int> level(P, lowest);
        bool anyKeys = false;
        for (size_t p = 0; p < P; ++p) {
            ready[p] = counts_[p] > 0 && ancestorsDrained(p, counts_);
            if (!ready[p]) continue;
            if (s.keyKernels[p]) {
                anyKeys = true;
                context_.fill(s.maxKeys, &lowest, sizeof lowest, p * sizeof(cl_int), sizeof(cl_int));
                KernelArgs(s.keyKernels[p].get())
                    .add(s.arenas[in_]).add(s.counters[inSet_]).add(s.layoutBuffer).add(cl_uint(p))
                    .add(s.keys[p]).add(s.maxKeys);
                enqueueSmall(s.keyKernels[p].get(), counts_[p]);
            } else {
                level[p] = graph_.procedure(p).staticPriority();
            }
        }
        if (anyKeys) {
            std::vector<cl_int> maxima(P);
            context_.read(s.maxKeys, maxima.data(), P * sizeof(cl_int));
            for (size_t p = 0; p < P; ++p)
                if (ready[p] && s.keyKernels[p]) level[p] = maxima[p];
        }
        cl_int top = lowest;
        for (size_t p = 0; p < P; ++p)
            if (ready[p]) top = std::max(top, level[p]);

        Generation &g = inflight_.emplace_back();
        g.number = enqueued_++;
        resetCounters(outSet_);
        bool selection = false;
        for (size_t p = 0; p < P; ++p)
            if (ready[p] && level[p] == top && s.keyKernels[p]) selection = true;
        if (selection) resetCounters(kSelectionSet);
        // Moves first (carry lands at slot 0), launches after.
        for (size_t p = 0; p < P; ++p) {
            if (counts_[p] == 0) continue;
            bool runs = ready[p] && level[p] == top;
            if (runs && s.keyKernels[p]) {
                KernelArgs(runtime_.partitionKernel_.get())
                    .add(s.arenas[in_]).add(s.counters[inSet_]).add(s.keys[p]).add(cl_int(top))
                    .add(s.arenas[2]).add(s.counters[kSelectionSet]).add(s.arenas[out_]).add(s.counters[outSet_])
                    .add(s.layoutBuffer).add(cl_uint(p));
                enqueueSmall(runtime_.partitionKernel_.get(), counts_[p]);
            } else if (!runs) {
                carry(p, counts_[p]);
            }
        }
        for (size_t p = 0; p < P; ++p)
            if (counts_[p] > 0 && ready[p] && level[p] == top)
                launch(g, p, s.keyKernels[p] ? 2 : in_, counts_[p], false);
        readCounts(g, selection);
        rotate();
        drain();
    }
}

RunReport DeviceRuntime::GenerationLoop::finish(RunOutcome outcome) {
    // Whatever is still queued was dropped by the deadline or cancel.
    drain();
    if (lostWork_) outcome = RunOutcome::LostWork;
    if (holeSet_) compactHoles();  // so that the dropped packages are counted and kept without holes
    if (outcome != RunOutcome::Drained)
        for (size_t p = 0; p < P; ++p) {
            report_.procedures[p].dropped = counts_[p] + deferredSinceMerge_[p];
            if (event_.keepsDropped()) keepDropped(p);
        }
    report_.lostWork = lostWork_;
    if (options_.mode == ExecutorMode::Resident) {
        report_.executorMode = residentLaunches_ == 0 ? "generations" : s.residentKernel ? "resident" : "mixed";
        report_.executorNote = s.residentUnavailable;
    }
    context_.finish();

    RunReport &report = report_;
    report.outcome = outcome;
    report.generations = generationsWithWork_;
    report.wallSeconds = secondsSince(wallStart_);
    report.deviceSeconds = busySeconds_;
    const double loopSeconds = secondsSince(loopStart_);
    report.setupSeconds = setupSeconds_;
    report.overheadSecondsPerGeneration =
        generationsWithWork_ ? std::max(0.0, loopSeconds - busySeconds_) / double(generationsWithWork_) : 0.0;
    report.devices.push_back({runtime_.index_, runtime_.device_.caps.name, generationsWithWork_, busySeconds_,
                              report.wallSeconds, setupSeconds_});
    for (const InitialSlice &slice : slices_)
        report.placement.push_back({runtime_.index_, slice.procedure, slice.firstPackage, slice.count});
    runtime_.recordCost(graph_, slices_, event_, busySeconds_, loopSeconds, report.wallSeconds);
    return std::move(report_);
}

// The records of procedure p's dropped packages, where merge() would take them from: the queue
// the next generation would have read, then the deferred records since the last merge.
void DeviceRuntime::GenerationLoop::keepDropped(size_t p) {
    const size_t bytes = s.packageBytes[p];
    std::vector<std::byte> &records = report_.procedures[p].droppedRecords;
    records.resize((counts_[p] + deferredSinceMerge_[p]) * bytes);
    if (counts_[p] > 0)
        context_.read(s.arenas[in_], records.data(), counts_[p] * bytes, regionOffset(s.layout, p));
    if (deferredSinceMerge_[p] > 0)
        context_.read(s.deferred[p], records.data() + counts_[p] * bytes, deferredSinceMerge_[p] * bytes);
}

// --- the resident executor -----------------------------------------------------------------------
// Builds the graph's resident kernel once per device (or records why it cannot have one). The
// binders then set each procedure's arguments on it too (bindArguments).
void DeviceRuntime::GenerationLoop::prepareResident() {
    if (s.residentTried) return;
    s.residentTried = true;
    const ResidentProgram program = writeResidentProgram(graph_, s.localSize);
    if (!program.unavailable.empty()) {
        s.residentUnavailable = program.unavailable;
        return;
    }
    const ResidentProbe &probe = runtime_.probeResident(program.localSize);
    if (probe.groups == 0) {
        s.residentUnavailable = probe.unavailable;
        return;
    }
    try {
        s.residentKernel = context_.programs().createKernel(program.source, program.options, "tf_resident");
    } catch (const ClError &error) {
        // Sources that build one by one may not build together (two define the same name).
        const std::string detail = error.detail();
        s.residentUnavailable = "the procedures' sources do not build as one program: " +
                                detail.substr(0, std::min(detail.find('\n'), size_t(200)));
        return;
    }
    s.residentFirstOwn = program.firstOwnArgument;
    s.residentGroups = probe.groups;
    s.residentControl = context_.createBuffer("resident control", TF_RESIDENT_WORDS(P) * sizeof(cl_uint));
    std::vector<cl_uint> plan(2 * P, 0);
    for (size_t p = 0; p < P; ++p) {
        for (size_t a : graph_.ancestors(p)) plan[TF_PLAN_ANCESTORS(p)] |= cl_uint(1) << a;
        plan[TF_PLAN_PRIORITY(p)] = cl_uint(graph_.procedure(p).staticPriority());
    }
    s.residentPlan = context_.createBuffer("resident plan", plan.size() * sizeof(cl_uint),
                                           CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, plan.data());
}

// The host's part of a resident run: merge after overflow, stop on deadline or cancel between
// launches, and fall back to the generation loop if the device stops running the launch whole.
RunOutcome DeviceRuntime::GenerationLoop::runResident() {
    while (true) {
        if (lostWork_) return RunOutcome::LostWork;
        if (mustMerge_) merge();
        if (allEmpty()) return RunOutcome::Drained;
        if (auto reason = stopReason()) return *reason;
        if (!launchResident()) return s.ordered ? runOrdered() : runPipelined();
    }
}

// One launch of tf_resident from the current arenas and counter sets, waited for; returns its
// control block, and its kernel time in `seconds`.
std::vector<cl_uint> DeviceRuntime::GenerationLoop::enqueueResident(size_t budget, double &seconds) {
    std::vector<cl_uint> control(TF_RESIDENT_WORDS(P), 0);
    control[TF_RESIDENT_IN_ARENA] = cl_uint(in_);
    control[TF_RESIDENT_IN_SET] = cl_uint(inSet_);
    control[TF_RESIDENT_OUT_SET] = cl_uint(outSet_);
    control[TF_RESIDENT_SPARE_SET] = cl_uint(spareSet_);
    context_.write(s.residentControl, control.data(), control.size() * sizeof(cl_uint));
    cl_kernel kernel = s.residentKernel.get();
    KernelArgs args(kernel);
    args.add(s.arenas[0]).add(s.arenas[1]).add(s.counters[0]).add(s.counters[1]).add(s.counters[2])
        .add(s.layoutBuffer).add(s.deferredCounts).add(s.residentControl).add(s.residentPlan).add(cl_uint(budget));
    for (size_t p = 0; p < P; ++p) args.add(s.deferred[p]);
    const size_t local = s.localSize.empty() ? 1 : s.localSize[0], global = s.residentGroups * local;
    cl_event done = nullptr;
    TF_CHECK_CL(clEnqueueNDRangeKernel(queue_, kernel, 1, nullptr, &global, &local, 0, nullptr, &done));
    ClEvent launch(done);
    TF_CHECK_CL(clWaitForEvents(1, &done));
    context_.read(s.residentControl, control.data(), control.size() * sizeof(cl_uint));
    seconds = 0.0;
    if (auto interval = kernelInterval(done)) {
        seconds = double(interval->second - interval->first) * 1e-9;
        if (options_.trace) {
            std::lock_guard lock(runtime_.statsMutex_);
            if (runtime_.traceOriginMicroseconds_ < 0.0) {
                runtime_.traceDeviceOrigin_ = interval->first;
                runtime_.traceOriginMicroseconds_ = 0.0;
            }
            size_t packages = 0;
            for (size_t p = 0; p < P; ++p) packages += control[TF_RESIDENT_PACKAGES(p, P)];
            runtime_.trace_.push_back({"resident", enqueued_, packages,
                                       double(interval->first - runtime_.traceDeviceOrigin_) * 1e-3,
                                       double(interval->second - interval->first) * 1e-3});
        }
    }
    return control;
}

// Runs up to the generation budget on the device; false when the device can no longer run the
// launch whole (the run goes on in the generation loop, from the same state: nothing ran).
bool DeviceRuntime::GenerationLoop::launchResident() {
    const size_t budget = std::max<size_t>(1, std::min(s.residentBudget, options_.maxGenerations - enqueued_));
    double seconds = 0.0;
    std::vector<cl_uint> control = enqueueResident(budget, seconds);
    if (control[TF_RESIDENT_EXIT] == TF_EXIT_ABORTED) {
        if (s.residentGroups > 1) {
            s.residentGroups /= 2;
            return true;
        }
        s.residentUnavailable = "the resident kernel's work-groups did not all run at once (measured)";
        s.residentKernel = Kernel();
        return false;
    }
    ++residentLaunches_;
    busySeconds_ += seconds;
    for (size_t p = 0; p < P; ++p) {
        report_.procedures[p].packages += control[TF_RESIDENT_PACKAGES(p, P)];
        report_.procedures[p].launches += control[TF_RESIDENT_LAUNCHES(p, P)];
    }
    generationsWithWork_ += control[TF_RESIDENT_WORKING];
    enqueued_ += control[TF_RESIDENT_GENERATIONS];
    in_ = int(control[TF_RESIDENT_IN_ARENA]);
    out_ = 1 - in_;
    inSet_ = int(control[TF_RESIDENT_IN_SET]);
    outSet_ = int(control[TF_RESIDENT_OUT_SET]);
    spareSet_ = int(control[TF_RESIDENT_SPARE_SET]);
    // The set the next generation reads is the one the last generation wrote.
    std::vector<cl_uint> counters(TF_COUNTER_HEADER_WORDS(P));
    context_.read(s.counters[inSet_], counters.data(), counters.size() * sizeof(cl_uint));
    absorbCounters(counters.data(), enqueued_ - 1, in_, inSet_);
    // Long enough launches that the round trip does not count, short enough that a deadline or
    // cancel is seen within a few milliseconds.
    if (control[TF_RESIDENT_EXIT] == TF_EXIT_BUDGET && seconds < 1e-3)
        s.residentBudget = std::min<size_t>(s.residentBudget * 2, size_t(1) << 20);
    else if (seconds > 4e-3)
        s.residentBudget = std::max<size_t>(s.residentBudget / 2, 1);
    return true;
}

// Whether this device runs `groups` work-groups of one launch at once, and their stores are seen
// by the others after a grid barrier: tried from four per compute unit down to one.
const DeviceRuntime::ResidentProbe &DeviceRuntime::probeResident(size_t localSize) {
    auto found = residentProbes_.find(localSize);
    if (found != residentProbes_.end()) return found->second;
    ResidentProbe &probe = residentProbes_[localSize];
    const std::string source = withQueueLayout(cl_source::dispatcher_order) + "\n" + std::string(cl_source::dispatcher_resident);
    Kernel kernel = context_.programs().createKernel(source, "", "tf_resident_probe");
    const size_t units = std::max<cl_uint>(device_.caps.computeUnits, 1);
    for (size_t groups : {4 * units, 2 * units, units}) {
        const size_t items = groups * localSize;
        Buffer control = context_.createBuffer("resident probe control", TF_RESIDENT_WORDS(0) * sizeof(cl_uint));
        Buffer scratch = context_.createBuffer("resident probe scratch", items * sizeof(cl_uint));
        Buffer result = context_.createBuffer("resident probe result", 2 * sizeof(cl_uint));
        const cl_uint zero = 0;
        context_.fill(control, &zero, sizeof zero, 0, TF_RESIDENT_WORDS(0) * sizeof(cl_uint));
        context_.fill(result, &zero, sizeof zero, 0, 2 * sizeof(cl_uint));
        KernelArgs(kernel.get()).add(control).add(scratch).add(result);
        TF_CHECK_CL(clEnqueueNDRangeKernel(context_.queue(), kernel.get(), 1, nullptr, &items, &localSize, 0, nullptr,
                                           nullptr));
        cl_uint outcome[2] = {0, 0};
        context_.read(result, outcome, sizeof outcome);
        if (outcome[1] == 0) continue;  // not all groups ran at once: try fewer
        if (outcome[0] != 0) {
            probe.unavailable = "work-groups did not see each other's stores after a grid barrier (" +
                                std::to_string(outcome[0]) + " wrong values, measured)";
            return probe;
        }
        probe.groups = groups;
        return probe;
    }
    probe.unavailable = "the device did not run " + std::to_string(units) + " work-groups of " +
                        std::to_string(localSize) + " work-items of one launch at once (measured)";
    return probe;
}

void DeviceRuntime::prepare(const Graph &graph) {
    const Event nothing(graph, "prepare");
    const std::vector<InitialSlice> noSlices;
    const std::function<void(const GenerationRecord &)> noObserver;
    GenerationLoop(*this, nothing, noSlices, noObserver).prepare();
}

// The cost model of tier one (dispatcher/load_balance.h): this part's share of the event's
// cost over kernel time gives the rate, the rest of the wall time is the per-run fixed cost.
// The first run of a graph's procedures builds their kernels, which later runs do not pay.
void DeviceRuntime::recordCost(const Graph &graph, const std::vector<InitialSlice> &slices, const Event &event,
                               double busySeconds, double loopSeconds, double wallSeconds) {
    size_t partPackages = 0, eventPackages = 0;
    for (const InitialSlice &slice : slices) partPackages += slice.count;
    for (const auto &initial : event.initial()) eventPackages += initial.count;
    const double partCost = event.cost() * double(partPackages) / double(std::max<size_t>(eventPackages, 1));
    const double kernelSeconds = busySeconds > 0.0 ? busySeconds : loopSeconds;
    if (partCost > 0.0 && kernelSeconds > 0.0) {
        std::lock_guard lock(statsMutex_);
        const double rate = partCost / kernelSeconds;
        const double fixed = std::max(0.0, wallSeconds - kernelSeconds);
        auto blend = [](double old, double fresh) { return old > 0.0 ? 0.5 * (old + fresh) : fresh; };
        measuredThroughput_ = blend(measuredThroughput_, rate);
        MeasuredCost &cost = measuredCosts_[signature(graph)];
        const bool firstRun = cost.rate == 0.0;
        cost.rate = blend(cost.rate, rate);
        if (!firstRun) {
            cost.fixedSeconds = cost.hasFixed ? 0.5 * (cost.fixedSeconds + fixed) : fixed;
            cost.hasFixed = true;
        }
    }
}

}  // namespace tierflow
