// Emission to several queues from one package (tf_reserve_many), and lost work: a package whose
// reservation failed without tf_defer ends the run with outcome lost-work, never "drained".
// Every case checks exact counts: each node of a tree is visited once, in every queue it emits to.

#include <doctest/doctest.h>

#include <string>
#include <vector>

#include "dispatcher/executor.h"

using namespace tierflow;

namespace {

Device testDevice() { return selectDevices("").front(); }

/// One device's visit counters (4 per node and one for strangers), zeroed for every event.
struct VisitCounters {
    size_t nodes;
    Buffer buffer;

    size_t words() const { return 4 * nodes + 1; }
    ArgumentBinder binder() {
        return [this](DeviceContext &device, KernelArgs &args) {
            if (!buffer) buffer = device.createBuffer("visit counters", words() * sizeof(cl_uint));
            const cl_uint zero = 0;
            device.fill(buffer, &zero, sizeof zero, 0, words() * sizeof(cl_uint));
            args.add(buffer).add(cl_uint(nodes));
        };
    }
    std::vector<cl_uint> read(DeviceContext &device) const {
        std::vector<cl_uint> values(words());
        device.read(buffer, values.data(), words() * sizeof(cl_uint));
        return values;
    }
};

struct Node {
    cl_uint id;     // heap index: children of n are 2n + 1 and 2n + 2
    cl_uint depth;
};
struct Leaf {
    cl_uint id;
    cl_uint part;   // 0 for the leaf record, 1..3 for the three "triple" records
};

// A binary tree of forks. Every fork emits, with one all-or-none reservation, its two children
// (when depth > 0) to `fork`, one record to `leaf` and, on even depths, three records to
// `triple`: three queues of different capacities overflowing in every combination. The two
// consumers count visits per (id, part), so a lost, repeated or stale record changes a count.
const char *forkSource = R"(
typedef struct { uint id, depth; } Node;
typedef struct { uint id, part; } Leaf;

__kernel void fork(TF_PROCEDURE_PARAMS) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        Node node = *(__global const Node *)tf_package(&tf, i);
        uint targets[3] = {TF_PROC_fork, TF_PROC_leaf, TF_PROC_triple};
        uint counts[3] = {node.depth > 0 ? 2u : 0u, 1u, node.depth % 2 == 0 ? 3u : 0u};
        uint bases[3];
        if (!tf_reserve_many(&tf, 3, targets, counts, bases)) {
            tf_defer(&tf, i);
            continue;
        }
        for (uint c = 0; c < counts[0]; ++c) {
            Node child = {2 * node.id + 1 + c, node.depth - 1};
            *(__global Node *)tf_slot(&tf, TF_PROC_fork, bases[0] + c) = child;
        }
        Leaf leaf = {node.id, 0};
        *(__global Leaf *)tf_slot(&tf, TF_PROC_leaf, bases[1]) = leaf;
        for (uint c = 0; c < counts[2]; ++c) {
            Leaf part = {node.id, 1 + c};
            *(__global Leaf *)tf_slot(&tf, TF_PROC_triple, bases[2] + c) = part;
        }
    }
}

// Both consumers count (id, part) visits; `triple` is `leaf` under another name. A record
// that is no node of the tree (a stale slot) counts in the last word.
__kernel void leaf(TF_PROCEDURE_PARAMS, __global volatile uint *visits, const uint nodes) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        Leaf leaf = *(__global const Leaf *)tf_package(&tf, i);
        bool known = leaf.id < nodes && leaf.part < 4;
        atomic_inc(visits + (known ? 4 * leaf.id + leaf.part : 4 * nodes));
    }
}
)";

struct ForkTree {
    cl_uint depth;
    size_t nodes() const { return (size_t(1) << (depth + 1)) - 1; }
    cl_uint depthOf(size_t id) const {
        cl_uint level = 0;
        while ((size_t(2) << level) - 1 <= id) ++level;
        return depth - level;
    }
};

struct Capacities {
    size_t fork, leaf, triple;
};

enum class Scheduling { Pipelined, LeafAfterFork, Prioritized };

RunReport runForkTree(const ForkTree &tree, Capacities capacity, Scheduling scheduling, size_t pipelineDepth,
                      std::vector<cl_uint> &visits, ExecutorMode mode = ExecutorMode::Generations) {
    VisitCounters counters{tree.nodes(), {}};
    Graph graph;
    Procedure forkProcedure("fork", forkSource, "fork", sizeof(Node));
    forkProcedure.initialCapacity(capacity.fork);
    Procedure leafProcedure("leaf", forkSource, "leaf", sizeof(Leaf));
    leafProcedure.initialCapacity(capacity.leaf).bind(counters.binder());
    Procedure tripleProcedure("triple", forkSource, "leaf", sizeof(Leaf));
    tripleProcedure.initialCapacity(capacity.triple).bind(counters.binder());
    if (scheduling == Scheduling::Prioritized) leafProcedure.priority(1);
    Task fork = graph.add(std::move(forkProcedure));
    Task leaf = graph.add(std::move(leafProcedure));
    graph.add(std::move(tripleProcedure));
    // The edge keeps the leaves queued (carried from generation to generation) while forks run.
    if (scheduling == Scheduling::LeafAfterFork) fork.precede(leaf);

    ExecutorOptions options;
    options.pipelineDepth = pipelineDepth;
    options.mode = mode;
    Executor executor({testDevice()}, options);
    std::vector<Node> root{{0, tree.depth}};
    RunReport report = executor.run(Event(graph, "fork tree").add(fork, root));
    visits = counters.read(executor.device(0));
    return report;
}

void checkForkTree(const ForkTree &tree, const RunReport &report, const std::vector<cl_uint> &visits) {
    REQUIRE(report.outcome == RunOutcome::Drained);
    size_t evenNodes = 0;
    for (size_t id = 0; id < tree.nodes(); ++id) evenNodes += tree.depthOf(id) % 2 == 0;
    CHECK(report.procedures[0].packages == tree.nodes());
    CHECK(report.procedures[1].packages == tree.nodes());
    CHECK(report.procedures[2].packages == 3 * evenNodes);
    size_t wrong = 0;
    for (size_t id = 0; id < tree.nodes(); ++id) {
        const cl_uint expectedTriple = tree.depthOf(id) % 2 == 0 ? 1 : 0;
        wrong += visits[4 * id] != 1;
        for (int part = 1; part <= 3; ++part) wrong += visits[4 * id + part] != expectedTriple;
    }
    CHECK(wrong == 0);
    CHECK(visits[4 * tree.nodes()] == 0);  // no stale record ran
}

}  // namespace

TEST_CASE("one reservation in three queues of unequal capacities drains with exact counts" * doctest::timeout(600)) {
    // 511 forks: every capacity from 1 up makes some of the queues overflow, in every combination
    // (only one, two of them, all three, none).
    const ForkTree tree{8};
    for (size_t forkCapacity : {1, 2, 7, 1024})
        for (size_t leafCapacity : {1, 3, 1024})
            for (size_t tripleCapacity : {1, 5, 2048}) {
                for (size_t pipelineDepth : {1, 4}) {
                    CAPTURE(forkCapacity);
                    CAPTURE(leafCapacity);
                    CAPTURE(tripleCapacity);
                    CAPTURE(pipelineDepth);
                    std::vector<cl_uint> visits;
                    RunReport report = runForkTree(tree, {forkCapacity, leafCapacity, tripleCapacity},
                                                   Scheduling::Pipelined, pipelineDepth, visits);
                    checkForkTree(tree, report, visits);
                    const bool overflows = forkCapacity < 256 || leafCapacity < 256 || tripleCapacity < 768;
                    CHECK((report.queueGrowths > 0) == overflows);
                }
            }
}

TEST_CASE("the resident executor runs the fork tree with the same counts" * doctest::timeout(600)) {
    const ForkTree tree{9};
    for (Scheduling scheduling : {Scheduling::Pipelined, Scheduling::LeafAfterFork, Scheduling::Prioritized})
        for (Capacities capacity : {Capacities{4096, 4096, 4096}, Capacities{2, 1, 1}, Capacities{4096, 1, 4096}}) {
            CAPTURE(int(scheduling));
            CAPTURE(capacity.fork);
            CAPTURE(capacity.leaf);
            std::vector<cl_uint> visits, reference;
            RunReport report = runForkTree(tree, capacity, scheduling, 4, visits, ExecutorMode::Resident);
            INFO("note: ", report.executorNote);
            CHECK(report.executorMode == "resident");
            checkForkTree(tree, report, visits);
            RunReport loop = runForkTree(tree, capacity, scheduling, 1, reference, ExecutorMode::Generations);
            CHECK(loop.executorMode == "generations");
            CHECK(reference == visits);
            for (size_t p = 0; p < 3; ++p) CHECK(report.procedures[p].packages == loop.procedures[p].packages);
            // Which packages of a full queue win their slots depends on the work-items' timing,
            // and so do the deferrals and the generations they add; without overflow both loops
            // run the same generations.
            if (report.queueGrowths == 0 && loop.queueGrowths == 0) CHECK(report.generations == loop.generations);
            else CHECK(report.procedures[0].deferred + report.procedures[1].deferred + report.procedures[2].deferred > 0);
        }
}

TEST_CASE("holes left by a partial reservation survive carried queues and tier two" * doctest::timeout(600)) {
    const ForkTree tree{9};
    for (Scheduling scheduling : {Scheduling::LeafAfterFork, Scheduling::Prioritized})
        for (Capacities capacity : {Capacities{2, 1, 1}, Capacities{1, 4096, 1}, Capacities{4096, 1, 4096}}) {
            CAPTURE(int(scheduling));
            CAPTURE(capacity.fork);
            CAPTURE(capacity.leaf);
            CAPTURE(capacity.triple);
            std::vector<cl_uint> visits;
            RunReport report = runForkTree(tree, capacity, scheduling, 4, visits);
            checkForkTree(tree, report, visits);
            CHECK(report.queueGrowths > 0);
        }
}

namespace {

// Forgets tf_defer when the queue is full: the children it meant to emit are gone.
const char *carelessSource = R"(
typedef struct { uint id, depth; } Node;
__kernel void careless(TF_PROCEDURE_PARAMS) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        Node node = *(__global const Node *)tf_package(&tf, i);
        uint base;
        if (node.depth == 0 || !tf_reserve(&tf, TF_PROC_careless, 2, &base)) continue;
        for (uint c = 0; c < 2; ++c) {
            Node child = {2 * node.id + 1 + c, node.depth - 1};
            *(__global Node *)tf_slot(&tf, TF_PROC_careless, base + c) = child;
        }
    }
}
)";

}  // namespace

TEST_CASE("a failed reservation without tf_defer ends the run as lost work, naming procedure and generation") {
    for (size_t pipelineDepth : {1, 4}) {
        CAPTURE(pipelineDepth);
        Graph graph;
        Task careless = graph.add(Procedure("careless", carelessSource, "careless", sizeof(Node)).initialCapacity(4));
        ExecutorOptions options;
        options.pipelineDepth = pipelineDepth;
        Executor executor({testDevice()}, options);
        std::vector<Node> root{{0, 9}};
        RunReport report = executor.run(Event(graph, "careless tree").add(careless, root));
        CHECK(report.outcome == RunOutcome::LostWork);
        REQUIRE(report.lostWork.has_value());
        CHECK(report.lostWork->procedure == "careless");
        // Generations 0 and 1 fit (1 + 2 packages emit 2 + 4); generation 2's four packages ask
        // for 8 slots in a queue of 4: two fail.
        CHECK(report.lostWork->generation == 2);
        CHECK(report.lostWork->packages == 2);
        CHECK(report.describeOutcome().find("procedure 'careless'") != std::string::npos);
        CHECK(report.describeOutcome().find("generation 2") != std::string::npos);
        CHECK(report.toJson().find("\"lost_work\"") != std::string::npos);
    }
    // The same tree with room for everything drains: lost work is about the missing deferral.
    Graph graph;
    Task careless = graph.add(Procedure("careless", carelessSource, "careless", sizeof(Node)).initialCapacity(1024));
    Executor executor({testDevice()});
    std::vector<Node> root{{0, 9}};
    RunReport report = executor.run(Event(graph, "roomy tree").add(careless, root));
    CHECK(report.outcome == RunOutcome::Drained);
    CHECK(!report.lostWork);
    CHECK(report.procedures[0].packages == 1023);
}
