// The dispatcher on PoCL: emission, generations, overflow, priorities, deadlines, edges and
// tier-one placement. Each case draws its graph; expected results are computed on the host.

#include <doctest/doctest.h>

#include <algorithm>
#include <cstdlib>
#include <map>
#include <mutex>
#include <set>
#include <numeric>

#include "dispatcher/cl_error.h"
#include "dispatcher/executor.h"
#include "support.h"

using namespace tierflow;

namespace {

Device testDevice() { return selectDevices("").front(); }

/// A per-device result buffer, created on first bind and zeroed for every event.
struct PerDeviceCounters {
    size_t words;
    std::map<DeviceContext *, Buffer> buffers;

    explicit PerDeviceCounters(size_t count) : words(count) {}
    ArgumentBinder binder() {
        return [this](DeviceContext &device, KernelArgs &args) {
            Buffer &buffer = buffers[&device];
            if (!buffer) buffer = device.createBuffer("test counters", words * sizeof(cl_uint));
            const cl_uint zero = 0;
            device.fill(buffer, &zero, sizeof zero, 0, words * sizeof(cl_uint));
            args.add(buffer);
        };
    }
    std::vector<cl_uint> read(DeviceContext &device) {
        std::vector<cl_uint> values(words);
        device.read(buffers.at(&device), values.data(), words * sizeof(cl_uint));
        return values;
    }
};

struct Countdown {
    cl_uint depth;
};

// Each package with depth d > 0 emits two children of depth d - 1; visits[d] counts packages.
const char *countdownSource = R"(
typedef struct { uint depth; } Countdown;
__kernel void countdown(TF_PROCEDURE_PARAMS, __global volatile uint *visits) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        Countdown package = *(__global const Countdown *)tf_package(&tf, i);
        uint base = 0;
        if (package.depth > 0 && !tf_reserve(&tf, TF_PROC_countdown, 2, &base)) {
            tf_defer(&tf, i);
            continue;
        }
        atomic_inc(visits + package.depth);
        if (package.depth > 0) {
            Countdown child = {package.depth - 1};
            *(__global Countdown *)tf_slot(&tf, TF_PROC_countdown, base) = child;
            *(__global Countdown *)tf_slot(&tf, TF_PROC_countdown, base + 1) = child;
        }
    }
}
)";

void checkCountdown(const std::vector<cl_uint> &visits, cl_uint depth) {
    for (cl_uint d = 0; d <= depth; ++d) CHECK(visits[d] == (1u << (depth - d)));
}

}  // namespace

TEST_CASE("a countdown tree yields exactly 2^(n+1) - 1 packages" * doctest::timeout(300)) {
    //   countdown(10) -> 2 x countdown(9) -> ... -> 1024 x countdown(0)
    const cl_uint depth = 10;
    PerDeviceCounters visits(depth + 1);
    Graph graph;
    Task countdown = graph.add(Procedure("countdown", countdownSource, "countdown", sizeof(Countdown)).bind(visits.binder()));
    Executor executor({testDevice()});
    std::vector<Countdown> roots{{depth}};
    RunReport report = executor.run(Event(graph, "tree").add(countdown, roots));

    CHECK(report.outcome == RunOutcome::Drained);
    CHECK(report.procedures[0].packages == (1u << (depth + 1)) - 1);
    CHECK(report.generations == depth + 1);
    checkCountdown(visits.read(executor.device(0)), depth);
    CHECK(report.procedures[0].dropped == 0);
}

TEST_CASE("queue overflow grows the queues and loses or repeats no package" * doctest::timeout(300)) {
    // The same tree with queues of 2 packages: every generation from the second overflows.
    const cl_uint depth = 12;
    PerDeviceCounters visits(depth + 1);
    Graph graph;
    Task countdown = graph.add(Procedure("countdown", countdownSource, "countdown", sizeof(Countdown))
                                   .bind(visits.binder())
                                   .initialCapacity(2));
    for (size_t pipelineDepth : {size_t(1), size_t(4)}) {
        CAPTURE(pipelineDepth);
        visits.buffers.clear();  // a new executor may reuse the address of the old device context
        ExecutorOptions options;
        options.pipelineDepth = pipelineDepth;
        Executor executor({testDevice()}, options);
        std::vector<Countdown> roots{{depth}, {depth}};
        RunReport report = executor.run(Event(graph, "overflowing tree").add(countdown, roots));
        CHECK(report.outcome == RunOutcome::Drained);
        CHECK(report.queueGrowths > 0);
        CHECK(report.procedures[0].deferred > 0);
        CHECK(report.procedures[0].packages == 2 * ((1u << (depth + 1)) - 1));
        std::vector<cl_uint> counted = visits.read(executor.device(0));
        for (cl_uint d = 0; d <= depth; ++d) CHECK(counted[d] == 2 * (1u << (depth - d)));
    }
}

namespace {

struct FanOut {
    cl_uint id;
    cl_uint level;
};

// A hash shared by kernel and host decides how many children a package has (0 to 6).
cl_uint childCount(cl_uint id, cl_uint level, cl_uint maxLevel) {
    if (level >= maxLevel) return 0;
    cl_uint h = id * 2654435761u ^ (level + 0x9e3779b9u);
    h ^= h >> 15;
    h *= 2246822519u;
    h ^= h >> 13;
    return h % 7;
}

const char *fanOutSource = R"(
typedef struct { uint id; uint level; } FanOut;
uint child_count(uint id, uint level) {
    if (level >= MAX_LEVEL) return 0;
    uint h = id * 2654435761u ^ (level + 0x9e3779b9u);
    h ^= h >> 15; h *= 2246822519u; h ^= h >> 13;
    return h % 7;
}
// One work-group per package: the group reserves once for all its children (aggregated emission).
__kernel void fan_out(TF_PROCEDURE_PARAMS, __global volatile uint *result) {
    TF_CONTEXT(tf);
    __local uint scratch[2];
    TF_FOR_EACH_GROUP_PACKAGE(tf, i) {
        FanOut package = *(__global const FanOut *)tf_package(&tf, i);
        uint children = child_count(package.id, package.level);
        uint base;
        if (!tf_reserve_group(&tf, TF_PROC_fan_out, children, &base, scratch)) {
            tf_defer_group(&tf, i, scratch);
            continue;
        }
        for (uint c = get_local_id(0); c < children; c += get_local_size(0)) {
            FanOut child = {package.id * 7u + c + 1u, package.level + 1};
            *(__global FanOut *)tf_slot(&tf, TF_PROC_fan_out, base + c) = child;
        }
        if (get_local_id(0) == 0) {
            atomic_inc(result);                 // packages
            atomic_add(result + 1, package.id); // checksum of ids (mod 2^32)
            atomic_max(result + 2, package.level);
        }
    }
}
)";

}  // namespace

TEST_CASE("a dynamic fan-out with random sizes yields the expected packages" * doctest::timeout(300)) {
    const cl_uint maxLevel = 7;
    // Host expectation by the same rule.
    cl_uint packages = 0, checksum = 0, deepest = 0;
    std::vector<FanOut> frontier{{1, 0}, {2, 0}, {3, 0}};
    std::vector<FanOut> roots = frontier;
    while (!frontier.empty()) {
        std::vector<FanOut> next;
        for (const FanOut &package : frontier) {
            ++packages;
            checksum += package.id;
            deepest = std::max(deepest, package.level);
            for (cl_uint c = 0; c < childCount(package.id, package.level, maxLevel); ++c)
                next.push_back({package.id * 7u + c + 1u, package.level + 1});
        }
        frontier = std::move(next);
    }
    REQUIRE(packages > 100);

    PerDeviceCounters result(3);
    Graph graph;
    Task fanOut = graph.add(Procedure("fan_out", fanOutSource, "fan_out", sizeof(FanOut))
                                .workGroupPerPackage(4)
                                .buildOptions("-DMAX_LEVEL=" + std::to_string(maxLevel))
                                .initialCapacity(8)
                                .bind(result.binder()));
    Executor executor({testDevice()});
    RunReport report = executor.run(Event(graph, "fan-out").add(fanOut, roots));
    std::vector<cl_uint> got = result.read(executor.device(0));
    CHECK(report.outcome == RunOutcome::Drained);
    CHECK(got[0] == packages);
    CHECK(got[1] == checksum);
    CHECK(got[2] == deepest);
    CHECK(report.procedures[0].packages == packages);
}

namespace {

struct Ranked {
    cl_int priority;
    cl_uint id;
    cl_uint spawn;  ///< priority of a child to emit, or 0 for none
    cl_uint pad;
};

// Each package appends its id to a log; a package may emit one child of a given priority.
const char *rankedSource = R"(
typedef struct { int priority; uint id; uint spawn; uint pad; } Ranked;
int ranked_priority(__global const uchar *record) { return ((__global const Ranked *)record)->priority; }
__kernel void ranked(TF_PROCEDURE_PARAMS, __global volatile uint *log) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        Ranked package = *(__global const Ranked *)tf_package(&tf, i);
        uint base;
        if (package.spawn && !tf_reserve(&tf, TF_PROC_ranked, 1, &base)) { tf_defer(&tf, i); continue; }
        uint position = atomic_inc(log);
        log[1 + position] = package.id;
        if (package.spawn) {
            Ranked child = {(int)package.spawn, package.id + 1000u, 0u, 0u};
            *(__global Ranked *)tf_slot(&tf, TF_PROC_ranked, base) = child;
        }
    }
}
)";

}  // namespace

TEST_CASE("tier two: priority order is strictly honoured on one device" * doctest::timeout(300)) {
    // Packages of priorities 0..4 arrive shuffled; package 7 (priority 2) emits a child of
    // priority 9, which must run before everything of priority below 9 still queued.
    std::vector<Ranked> packages;
    for (cl_uint id = 0; id < 40; ++id) packages.push_back({cl_int((id * 7) % 5), id, 0, 0});
    packages[7].spawn = 9;  // priority of package 7 is (49 % 5) = 4
    packages[12].spawn = 1; // priority of package 12 is (84 % 5) = 4, child priority 1

    PerDeviceCounters log(1 + 64);
    Graph graph;
    Task ranked = graph.add(Procedure("ranked", rankedSource, "ranked", sizeof(Ranked))
                                .priorityFunction("ranked_priority")
                                .bind(log.binder()));
    Executor executor({testDevice()});
    RunReport report = executor.run(Event(graph, "ranked").add(ranked, packages));
    std::vector<cl_uint> got = log.read(executor.device(0));
    REQUIRE(got[0] == 42);

    std::map<cl_uint, int> priorityOf;
    for (const Ranked &package : packages) priorityOf[package.id] = package.priority;
    priorityOf[1007] = 9;
    priorityOf[1012] = 1;
    std::vector<int> order;
    for (cl_uint k = 0; k < got[0]; ++k) order.push_back(priorityOf.at(got[1 + k]));
    // Expected: all priority-4 packages, then the emitted 9, then 3, 2, 1 (with the emitted 1), 0.
    std::vector<int> expected;
    for (int level : {4, 9, 3, 2, 1, 0}) {
        size_t n = std::count_if(priorityOf.begin(), priorityOf.end(), [&](auto &kv) { return kv.second == level; });
        expected.insert(expected.end(), n, level);
    }
    CHECK(order == expected);
    CHECK(report.generations == 6);
}

TEST_CASE("tier two: a procedure of higher static priority drains first" * doctest::timeout(300)) {
    //   low (priority 1)   high (priority 5)    -- no edge; priority alone orders them
    const char *source = R"(
    __kernel void NAME(TF_PROCEDURE_PARAMS, __global volatile uint *log) {
        TF_CONTEXT(tf);
        TF_FOR_EACH_PACKAGE(tf, i) {
            uint value = *(__global const uint *)tf_package(&tf, i);
            uint position = atomic_inc(log);
            log[1 + position] = value;
        }
    })";
    // Both procedures share one log buffer per device.
    std::map<DeviceContext *, Buffer> logs;
    auto bindLog = [&](DeviceContext &device, KernelArgs &args) {
        Buffer &buffer = logs[&device];
        if (!buffer) {
            buffer = device.createBuffer("log", 64 * sizeof(cl_uint));
            const cl_uint zero = 0;
            device.fill(buffer, &zero, sizeof zero, 0, buffer.bytes());
        }
        args.add(buffer);
    };
    Graph graph;
    Task low = graph.add(Procedure("low", source, "low", 4).buildOptions("-DNAME=low").priority(1).bind(bindLog));
    Task high = graph.add(Procedure("high", source, "high", 4).buildOptions("-DNAME=high").priority(5).bind(bindLog));
    std::vector<cl_uint> lowValues{1, 2, 3}, highValues{100, 200};
    Executor executor({testDevice()});
    executor.run(Event(graph, "two levels").add(low, lowValues).add(high, highValues));
    std::vector<cl_uint> got(6);
    executor.device(0).read(logs.begin()->second, got.data(), got.size() * sizeof(cl_uint));
    REQUIRE(got[0] == 5);
    CHECK(std::set<cl_uint>(got.begin() + 1, got.begin() + 3) == std::set<cl_uint>{100, 200});
    CHECK(std::set<cl_uint>(got.begin() + 3, got.begin() + 6) == std::set<cl_uint>{1, 2, 3});
}

namespace {

// A package that re-emits itself forever: only a deadline or a cancel ends this graph.
const char *foreverSource = R"(
__kernel void forever(TF_PROCEDURE_PARAMS, __global volatile uint *runs) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        uint base;
        if (!tf_reserve(&tf, TF_PROC_forever, 1, &base)) { tf_defer(&tf, i); continue; }
        atomic_inc(runs);
        *(__global uint *)tf_slot(&tf, TF_PROC_forever, base) = *(__global const uint *)tf_package(&tf, i) + 1;
    }
})";

}  // namespace

TEST_CASE("a deadline stops an endless event between generations and reports what was dropped" *
          doctest::timeout(300)) {
    PerDeviceCounters runs(1);
    Graph graph;
    Task forever = graph.add(Procedure("forever", foreverSource, "forever", 4).bind(runs.binder()));
    Executor executor({testDevice()});
    std::vector<cl_uint> seeds(16, 0);
    RunReport report = executor.run(
        Event(graph, "endless").add(forever, seeds).timeout(std::chrono::milliseconds(300)));
    CHECK(report.outcome == RunOutcome::DeadlineExceeded);
    CHECK(report.procedures[0].dropped == 16);
    CHECK(report.procedures[0].packages == runs.read(executor.device(0))[0]);
    CHECK(report.procedures[0].packages == 16 * report.generations);
    CHECK(report.generations > 0);
}

TEST_CASE("a cancel stops an event and reports what ran" * doctest::timeout(300)) {
    PerDeviceCounters runs(1);
    Graph graph;
    Task forever = graph.add(Procedure("forever", foreverSource, "forever", 4).bind(runs.binder()));
    Executor executor({testDevice()});
    CancelToken cancel;
    executor.observe([&](const GenerationRecord &record) {
        if (record.generation == 20) cancel.cancel();
    });
    std::vector<cl_uint> seeds(3, 0);
    RunReport report = executor.run(Event(graph, "cancelled").add(forever, seeds).cancelWith(cancel));
    CHECK(report.outcome == RunOutcome::Cancelled);
    CHECK(report.generations >= 21);
    CHECK(report.procedures[0].dropped == 3);
    CHECK(report.procedures[0].packages == runs.read(executor.device(0))[0]);
}

TEST_CASE("an edge holds a procedure back until its predecessor drained with all it emitted" * doctest::timeout(300)) {
    //   produce (countdown tree, emits one `consume` package per leaf) --> consume
    // Each consume package records how many produce packages had run when it ran.
    const char *source = R"(
    typedef struct { uint depth; } Countdown;
    __kernel void produce(TF_PROCEDURE_PARAMS, __global volatile uint *state) {
        TF_CONTEXT(tf);
        TF_FOR_EACH_PACKAGE(tf, i) {
            Countdown package = *(__global const Countdown *)tf_package(&tf, i);
            uint target = package.depth > 0 ? TF_PROC_produce : TF_PROC_consume;
            uint n = package.depth > 0 ? 2 : 1, base;
            if (!tf_reserve(&tf, target, n, &base)) { tf_defer(&tf, i); continue; }
            atomic_inc(state);
            Countdown child = {package.depth > 0 ? package.depth - 1 : 0};
            for (uint k = 0; k < n; ++k) *(__global Countdown *)tf_slot(&tf, target, base + k) = child;
        }
    }
    __kernel void consume(TF_PROCEDURE_PARAMS, __global volatile uint *state) {
        TF_CONTEXT(tf);
        TF_FOR_EACH_PACKAGE(tf, i) {
            atomic_inc(state + 1);
            atomic_min(state + 2, state[0]);
        }
    })";
    std::map<DeviceContext *, Buffer> states;
    auto bindState = [&](DeviceContext &device, KernelArgs &args) {
        Buffer &buffer = states[&device];
        if (!buffer) buffer = device.createBuffer("state", 3 * sizeof(cl_uint));
        cl_uint initial[3] = {0, 0, 0xffffffffu};
        device.write(buffer, initial, sizeof initial);
        args.add(buffer);
    };
    Graph graph;
    Task produce = graph.add(Procedure("produce", source, "produce", 4).bind(bindState));
    Task consume = graph.add(Procedure("consume", source, "consume", 4).bind(bindState));
    produce.precede(consume);
    for (size_t pipelineDepth : {size_t(1), size_t(4)}) {
        ExecutorOptions options;
        options.pipelineDepth = pipelineDepth;
        Executor executor({testDevice()}, options);
        std::vector<Countdown> roots{{6}};
        RunReport report = executor.run(Event(graph, "edge").add(produce, roots));
        cl_uint got[3];
        executor.device(0).read(states.at(&executor.device(0)), got, sizeof got);
        CHECK(report.outcome == RunOutcome::Drained);
        CHECK(got[0] == 127);
        CHECK(got[1] == 64);
        CHECK(got[2] == 127);  // no consume package ran before the last produce package
        states.clear();
    }
}

TEST_CASE("an event without packages and a graph without procedures drain at once" * doctest::timeout(300)) {
    Graph empty;
    Executor executor({testDevice()});
    RunReport nothing = executor.run(Event(empty, "empty graph"));
    CHECK(nothing.outcome == RunOutcome::Drained);
    CHECK(nothing.generations == 0);
    CHECK(nothing.packagesRun() == 0);

    PerDeviceCounters visits(4);
    Graph graph;
    graph.add(Procedure("countdown", countdownSource, "countdown", sizeof(Countdown)).bind(visits.binder()));
    RunReport idle = executor.run(Event(graph, "no packages"));
    CHECK(idle.outcome == RunOutcome::Drained);
    CHECK(idle.generations == 0);
}

TEST_CASE("a procedure whose kernel fails to build gives a clear error with the build log" * doctest::timeout(300)) {
    Graph graph;
    Task broken = graph.add(Procedure("broken", "// line 1\n// line 2\n__kernel void broken(TF_PROCEDURE_PARAMS) { this is not C; }",
                                      "broken", 4));
    Executor executor({testDevice()});
    std::vector<cl_uint> packages{1};
    try {
        executor.run(Event(graph, "broken").add(broken, packages));
        FAIL("the build should have failed");
    } catch (const ClError &error) {
        std::string message = error.what();
        CHECK(error.status() == CL_BUILD_PROGRAM_FAILURE);
        CHECK(message.find("CL_BUILD_PROGRAM_FAILURE") != std::string::npos);
        CHECK(message.find("procedure 'broken'") != std::string::npos);
        CHECK(message.find("error") != std::string::npos);  // the log
        // Issue 13, finding 5: the status, call and place once, not again inside the detail...
        size_t prefixes = 0;
        for (size_t at = message.find("CL_BUILD_PROGRAM_FAILURE"); at != std::string::npos;
             at = message.find("CL_BUILD_PROGRAM_FAILURE", at + 1))
            ++prefixes;
        CHECK(prefixes == 1);
        // ...and the log names the procedure's own source and line (3), not the prepended API's.
        CHECK_MESSAGE(message.find("broken:3:") != std::string::npos, message);
    }
}

// Issue 13, finding 5: a Task of another graph, or a default Task{}, sent its packages to procedure 0.
TEST_CASE("an event refuses tasks that are not of its graph" * doctest::timeout(60)) {
    Graph graph, other;
    const char *source = "__kernel void k(TF_PROCEDURE_PARAMS) {}";
    graph.add(Procedure("mine", source, "k", 4));
    Task foreign = other.add(Procedure("theirs", source, "k", 4));
    const std::vector<cl_uint> packages{1, 2};
    Event event(graph, "checked");
    CHECK_THROWS_WITH_AS(event.add(foreign, packages), doctest::Contains("task 'theirs' belongs to another graph"),
                         std::invalid_argument);
    CHECK_THROWS_WITH_AS(event.add(Task{}, packages), doctest::Contains("an empty Task"), std::invalid_argument);
}

TEST_CASE("bad procedures and events are rejected with the name in the message" * doctest::timeout(300)) {
    CHECK_THROWS_WITH_AS(Procedure("not an identifier", "", "k", 4), doctest::Contains("not an identifier"),
                         std::invalid_argument);
    CHECK_THROWS_WITH_AS(Procedure("odd", "", "k", 6), doctest::Contains("multiple of 4"), std::invalid_argument);
    Graph graph;
    Task a = graph.add(Procedure("a", "", "a", 4));
    Task b = graph.add(Procedure("b", "", "b", 4));
    a.precede(b);
    CHECK_THROWS_WITH_AS(b.precede(a), doctest::Contains("cycle"), std::invalid_argument);
    std::vector<cl_ulong> wrongSize{1};
    CHECK_THROWS_WITH_AS(Event(graph).add(a, wrongSize), doctest::Contains("procedure 'a'"), std::invalid_argument);
}

TEST_CASE("tier one: two PoCL devices share a split event and the results do not depend on placement" *
          doctest::timeout(300)) {
    // PoCL exposes two CPU devices with POCL_DEVICES; this must happen before the platform loads,
    // which is why ctest runs every case in its own process.
    const std::vector<Device> devices = cpuDevicePair("pthread pthread");
    TF_SKIP_UNLESS_TWO_DEVICES(devices);
    const char *source = R"(
    __kernel void square(TF_PROCEDURE_PARAMS, __global uint *out) {
        TF_CONTEXT(tf);
        TF_FOR_EACH_PACKAGE(tf, i) {
            uint value = *(__global const uint *)tf_package(&tf, i);
            out[value] = value * value + 1u;
        }
    })";
    const size_t count = 5000;
    std::map<DeviceContext *, Buffer> outputs;
    auto bindOutput = [&](DeviceContext &device, KernelArgs &args) {
        static std::mutex mutex;  // binders of different devices run on different threads
        std::lock_guard lock(mutex);
        Buffer &buffer = outputs[&device];
        if (!buffer) buffer = device.createBuffer("squares", count * sizeof(cl_uint));
        const cl_uint zero = 0;
        device.fill(buffer, &zero, sizeof zero, 0, buffer.bytes());
        args.add(buffer);
    };
    Graph graph;
    Task square = graph.add(Procedure("square", source, "square", 4).bind(bindOutput));
    std::vector<cl_uint> values(count);
    std::iota(values.begin(), values.end(), 0u);
    Executor executor(devices);
    RunReport report = executor.run(Event(graph, "split").add(square, values).splittable());

    std::set<size_t> used;
    std::vector<cl_uint> merged(count, 0);
    for (const PlacementRecord &part : report.placement) {
        used.insert(part.device);
        std::vector<cl_uint> got(count);
        executor.device(part.device).read(outputs.at(&executor.device(part.device)), got.data(), count * 4);
        for (size_t k = part.firstPackage; k < part.firstPackage + part.packageCount; ++k) merged[k] = got[k];
    }
    CHECK(used.size() == 2);
    CHECK(report.packagesRun() == count);
    for (size_t k = 0; k < count; ++k) REQUIRE(merged[k] == cl_uint(k * k + 1));

    // Two unsplittable events of equal cost land on different devices (load), and an event
    // resident on device 1 runs there. A fresh executor has measured nothing, so both identical
    // devices start with the same throughput estimate (what the scheduler promises is the
    // choice under its cost model, not under timing noise).
    outputs.clear();
    Executor fresh(devices);
    std::vector<cl_uint> few{1, 2, 3};
    Event first(graph, "first"), second(graph, "second"), resident(graph, "resident");
    first.add(square, few);
    second.add(square, few);
    resident.add(square, few).residentOn(1);
    auto reports = fresh.run({&first, &second});
    CHECK(reports[0].devices.at(0).device != reports[1].devices.at(0).device);
    Executor another(devices);
    outputs.clear();
    CHECK(another.run(resident).devices.at(0).device == 1);
}
