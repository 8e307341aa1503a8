// The resident executor (ExecutorMode::Resident) against the host's generation loop on PoCL:
// the same packages and results, overflow and merges, work-group packages, lost work, a
// deadline, and the fallback with its reason for graphs it cannot serve. Where PoCL does not
// run all work-groups of a launch at once, the run falls back and the cases say so.

#include <doctest/doctest.h>

#include <chrono>
#include <string>
#include <vector>

#include "dispatcher/executor.h"

using namespace tierflow;

namespace {

Device testDevice() { return selectDevices("").front(); }

struct Counters {
    size_t words;
    Buffer buffer;

    ArgumentBinder binder() {
        return [this](DeviceContext &device, KernelArgs &args) {
            if (!buffer) buffer = device.createBuffer("test counters", words * sizeof(cl_uint));
            const cl_uint zero = 0;
            device.fill(buffer, &zero, sizeof zero, 0, words * sizeof(cl_uint));
            args.add(buffer);
        };
    }
    std::vector<cl_uint> read(DeviceContext &device) const {
        std::vector<cl_uint> values(words);
        device.read(buffer, values.data(), words * sizeof(cl_uint));
        return values;
    }
};

// Every package of depth d > 0 emits two of depth d - 1; visits[d] counts the packages of depth d,
// visits[depth + 1] the sum of their ids (a lost, repeated or stale package changes it).
const char *treeSource = R"(
typedef struct { uint depth, id; } Node;
#ifdef TF_PROC_tree
__kernel void tree(TF_PROCEDURE_PARAMS, __global volatile uint *visits, const uint top) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        Node node = *(__global const Node *)tf_package(&tf, i);
        uint base = 0;
        if (node.depth > 0 && !tf_reserve(&tf, TF_PROC_tree, 2, &base)) {
            tf_defer(&tf, i);
            continue;
        }
        atomic_inc(visits + node.depth);
        atomic_add(visits + top + 1, node.id);
        for (uint c = 0; c < (node.depth > 0 ? 2u : 0u); ++c) {
            Node child = {node.depth - 1, 2 * node.id + 1 + c};
            *(__global Node *)tf_slot(&tf, TF_PROC_tree, base + c) = child;
        }
    }
}

#endif

// The same tree, one work-group of four per package, emitting once per group.
#ifdef TF_PROC_group_tree
__kernel void group_tree(TF_PROCEDURE_PARAMS, __global volatile uint *visits, const uint top) {
    TF_CONTEXT(tf);
    __local uint scratch[2];
    TF_FOR_EACH_GROUP_PACKAGE(tf, i) {
        Node node = *(__global const Node *)tf_package(&tf, i);
        uint base;
        if (!tf_reserve_group(&tf, TF_PROC_group_tree, node.depth > 0 ? 2u : 0u, &base, scratch)) {
            tf_defer_group(&tf, i, scratch);
            continue;
        }
        if (get_local_id(0) < (node.depth > 0 ? 2u : 0u)) {
            Node child = {node.depth - 1, 2 * node.id + 1 + get_local_id(0)};
            *(__global Node *)tf_slot(&tf, TF_PROC_group_tree, base + get_local_id(0)) = child;
        }
        if (get_local_id(0) == 0) {
            atomic_inc(visits + node.depth);
            atomic_add(visits + top + 1, node.id);
        }
    }
}
#endif
)";

struct Node {
    cl_uint depth, id;
};

struct TreeRun {
    RunReport report;
    std::vector<cl_uint> visits;
};

TreeRun runTree(const char *kernel, bool groups, cl_uint depth, size_t capacity, ExecutorMode mode) {
    Counters visits{depth + 2, {}};
    Graph graph;
    Procedure procedure(kernel, treeSource, kernel, sizeof(Node));
    procedure.initialCapacity(capacity).bind([&visits, depth](DeviceContext &device, KernelArgs &args) {
        visits.binder()(device, args);
        args.add(cl_uint(depth));
    });
    if (groups) procedure.workGroupPerPackage(4);
    Task task = graph.add(std::move(procedure));
    ExecutorOptions options;
    options.mode = mode;
    Executor executor({testDevice()}, options);
    std::vector<Node> root{{depth, 0}};
    RunReport report = executor.run(Event(graph, "tree").add(task, root));
    return {report, visits.read(executor.device(0))};
}

void checkTree(const TreeRun &run, cl_uint depth) {
    CHECK(run.report.outcome == RunOutcome::Drained);
    CHECK(run.report.procedures[0].packages == (size_t(2) << depth) - 1);
    cl_uint idSum = 0;
    for (cl_uint id = 0; id < (cl_uint(2) << depth) - 1; ++id) idSum += id;
    for (cl_uint d = 0; d <= depth; ++d) CHECK(run.visits[d] == (1u << (depth - d)));
    CHECK(run.visits[depth + 1] == idSum);
}

}  // namespace

TEST_CASE("resident: a binary tree gives the generation loop's counts, with and without overflow" * doctest::timeout(600)) {
    const cl_uint depth = 11;
    for (const char *kernel : {"tree", "group_tree"})
        for (size_t capacity : {size_t(2), size_t(4096)}) {
            const std::string name = kernel;
            CAPTURE(name);
            CAPTURE(capacity);
            const bool groups = std::string(kernel) == "group_tree";
            TreeRun resident = runTree(kernel, groups, depth, capacity, ExecutorMode::Resident);
            INFO("note: ", resident.report.executorNote);
            // Work-group procedures run in generations (dispatcher/detail/resident_program.cpp).
            CHECK(resident.report.executorMode == (groups ? "generations" : "resident"));
            if (groups) CHECK(resident.report.executorNote.find("one work-group per package") != std::string::npos);
            checkTree(resident, depth);
            TreeRun loop = runTree(kernel, groups, depth, capacity, ExecutorMode::Generations);
            checkTree(loop, depth);
            CHECK(resident.visits == loop.visits);
            if (capacity > 2) {
                CHECK(resident.report.generations == loop.report.generations);
                CHECK(resident.report.queueGrowths == 0);
            } else {
                CHECK(resident.report.queueGrowths > 0);  // it went back to the host to grow
                CHECK(resident.report.procedures[0].deferred > 0);
            }
            if (!groups) CHECK(resident.report.toJson().find("\"executor_mode\": \"resident\"") != std::string::npos);
        }
}

TEST_CASE("resident: a graph with a priority function runs in generations and says why") {
    const char *source = R"(
    int level(__global const uchar *record) { return (int)*(__global const uint *)record; }
    __kernel void ranked(TF_PROCEDURE_PARAMS) { TF_CONTEXT(tf); }
    )";
    Graph graph;
    Task ranked = graph.add(Procedure("ranked", source, "ranked", 4).priorityFunction("level"));
    ExecutorOptions options;
    options.mode = ExecutorMode::Resident;
    Executor executor({testDevice()}, options);
    std::vector<cl_uint> packages{3, 1, 2};
    RunReport report = executor.run(Event(graph, "ranked").add(ranked, packages));
    CHECK(report.outcome == RunOutcome::Drained);
    CHECK(report.procedures[0].packages == 3);
    CHECK(report.executorMode == "generations");
    CHECK(report.executorNote.find("procedure 'ranked' has a priority function") != std::string::npos);
}

namespace {
// Forgets tf_defer when its queue is full.
const char *carelessSource = R"(
typedef struct { uint depth, id; } Node;
#ifdef TF_PROC_careless
__kernel void careless(TF_PROCEDURE_PARAMS) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        Node node = *(__global const Node *)tf_package(&tf, i);
        uint base;
        if (node.depth == 0 || !tf_reserve(&tf, TF_PROC_careless, 2, &base)) continue;
        Node child = {node.depth - 1, 0};
        *(__global Node *)tf_slot(&tf, TF_PROC_careless, base) = child;
        *(__global Node *)tf_slot(&tf, TF_PROC_careless, base + 1) = child;
    }
}

#endif

// Every package emits one more: it never drains.
#ifdef TF_PROC_forever
__kernel void forever(TF_PROCEDURE_PARAMS) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        uint base;
        if (!tf_reserve(&tf, TF_PROC_forever, 1, &base)) { tf_defer(&tf, i); continue; }
        *(__global uint *)tf_slot(&tf, TF_PROC_forever, base) = *(__global const uint *)tf_package(&tf, i) + 1;
    }
}
#endif
)";
}  // namespace

TEST_CASE("resident: lost work and a deadline end the run as in the generation loop" * doctest::timeout(300)) {
    ExecutorOptions options;
    options.mode = ExecutorMode::Resident;
    Executor executor({testDevice()}, options);
    {
        Graph graph;
        Task careless = graph.add(Procedure("careless", carelessSource, "careless", sizeof(Node)).initialCapacity(4));
        std::vector<Node> root{{9, 0}};
        RunReport report = executor.run(Event(graph, "careless").add(careless, root));
        CHECK(report.executorMode == "resident");
        CHECK(report.outcome == RunOutcome::LostWork);
        REQUIRE(report.lostWork.has_value());
        CHECK(report.lostWork->procedure == "careless");
        CHECK(report.lostWork->generation == 2);
        CHECK(report.lostWork->packages == 2);
    }
    {
        Graph graph;
        Task forever = graph.add(Procedure("forever", carelessSource, "forever", 4));
        std::vector<cl_uint> seeds(64, 0);
        RunReport report = executor.run(
            Event(graph, "endless").add(forever, seeds).timeout(std::chrono::milliseconds(200)));
        CHECK(report.executorMode == "resident");
        CHECK(report.outcome == RunOutcome::DeadlineExceeded);
        CHECK(report.procedures[0].dropped == 64);  // the queue always holds 64 packages
        CHECK(report.procedures[0].packages == 64 * report.generations);
        CHECK(report.generations > 1);
    }
}
