// The dispatcher's answers to a user's mistakes and to stopping (issue 13, points 5 to 7): errors
// that name the procedure and the argument, a source that emits to a procedure the graph lacks,
// exactly what runs after a cancel, builds kept out of a time limit, and resuming what a stop
// dropped. On PoCL; expected counts are computed on the host.

#include <doctest/doctest.h>

#include <map>
#include <mutex>
#include <numeric>
#include <string>

#include "dispatcher/cl_error.h"
#include "dispatcher/executor.h"
#include "support.h"

using namespace tierflow;

namespace {

Device firstDevice() { return selectDevices("").front(); }

/// What `run` threw, as text, or "" when it did not throw.
template <typename Run>
std::string failureOf(Run run) {
    try {
        run();
    } catch (const std::exception &error) {
        return error.what();
    }
    return "";
}

// A kernel with two arguments of its own after TF_PROCEDURE_PARAMS (arguments 10 and 11).
const char *twoArgumentSource = R"(
__kernel void tally(TF_PROCEDURE_PARAMS, __global volatile uint *total, const uint weight) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) atomic_add(total, weight);
})";

}  // namespace

TEST_CASE("errors: a binder that leaves out an argument is named before any launch" * doctest::timeout(300)) {
    Executor executor({firstDevice()});
    Buffer total = executor.device(0).createBuffer("total", sizeof(cl_uint));
    const std::vector<cl_uint> packages{1, 2, 3};
    for (bool withBinder : {true, false}) {
        CAPTURE(withBinder);
        Graph graph;
        Procedure procedure("tally", twoArgumentSource, "tally", 4);
        if (withBinder) procedure.bind([&](DeviceContext &, KernelArgs &args) { args.add(total); });
        Task tally = graph.add(std::move(procedure));
        const std::string message = failureOf([&] { executor.run(Event(graph, "short").add(tally, packages)); });
        CHECK_MESSAGE(message.find("procedure 'tally'") != std::string::npos, message);
        CHECK_MESSAGE(message.find("kernel 'tally' takes 12 arguments") != std::string::npos, message);
        CHECK_MESSAGE(message.find("but " + std::to_string(withBinder ? 11 : 10) + " are bound") != std::string::npos,
                      message);
        CHECK_MESSAGE(message.find("argument " + std::to_string(withBinder ? 11 : 10) + " is the first missing") !=
                          std::string::npos,
                      message);
        CHECK(message.find('\n') == std::string::npos);  // one line
    }
}

TEST_CASE("errors: a binder argument of the wrong size or past the kernel's last names procedure and index" *
          doctest::timeout(300)) {
    Executor executor({firstDevice()});
    Buffer total = executor.device(0).createBuffer("total", sizeof(cl_uint));
    const std::vector<cl_uint> packages{1};
    {
        Graph graph;
        Task tally = graph.add(Procedure("tally", twoArgumentSource, "tally", 4).bind([&](DeviceContext &, KernelArgs &args) {
            args.add(total).add(cl_ulong(2));  // `weight` is a uint
        }));
        const std::string message = failureOf([&] { executor.run(Event(graph, "wide").add(tally, packages)); });
        CHECK_MESSAGE(message.find("CL_INVALID_ARG_SIZE from clSetKernelArg") != std::string::npos, message);
        CHECK_MESSAGE(message.find("procedure 'tally'") != std::string::npos, message);
        CHECK_MESSAGE(message.find("kernel 'tally' argument 11 (8 bytes") != std::string::npos, message);
        CHECK_MESSAGE(message.find("test_dispatcher_errors.cpp:") != std::string::npos, message);  // the binder's line
    }
    {
        Graph graph;
        Task tally = graph.add(Procedure("tally", twoArgumentSource, "tally", 4).bind([&](DeviceContext &, KernelArgs &args) {
            args.add(total).add(cl_uint(2)).add(cl_uint(3));
        }));
        const std::string message = failureOf([&] { executor.run(Event(graph, "long").add(tally, packages)); });
        CHECK_MESSAGE(message.find("CL_INVALID_ARG_INDEX") != std::string::npos, message);
        CHECK_MESSAGE(message.find("procedure 'tally'") != std::string::npos, message);
        CHECK_MESSAGE(message.find("argument 12 (4 bytes; the kernel takes 12 arguments)") != std::string::npos, message);
    }
}

TEST_CASE("errors: a kernel without TF_PROCEDURE_PARAMS is named" * doctest::timeout(300)) {
    Executor executor({firstDevice()});
    Graph graph;
    Task bare = graph.add(Procedure("bare", "__kernel void bare(__global uint *x) { x[0] = 1; }", "bare", 4));
    const std::vector<cl_uint> packages{1};
    const std::string message = failureOf([&] { executor.run(Event(graph, "bare").add(bare, packages)); });
    CHECK_MESSAGE(message.find("procedure 'bare'") != std::string::npos, message);
    CHECK_MESSAGE(message.find("kernel 'bare' takes 1 arguments; a procedure's kernel starts with TF_PROCEDURE_PARAMS") !=
                      std::string::npos,
                  message);
}

namespace {

// Two kernels in one source: `relay` is used; `shade`, the kernel of another graph, emits to
// TF_PROC_shade, which only that graph has. GUARD wraps the emission in #ifdef TF_PROC_shade.
const char *sharedSource = R"(
// TF_PROC_comment: a name in a comment fails no build and is not blamed.
__kernel void relay(TF_PROCEDURE_PARAMS, __global volatile uint *total) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) atomic_add(total, *(__global const uint *)tf_package(&tf, i));
}
__kernel void shade(TF_PROCEDURE_PARAMS) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
#if GUARD
#ifdef TF_PROC_shade
        uint base;
        if (tf_reserve(&tf, TF_PROC_shade, 1, &base)) *(__global uint *)tf_slot(&tf, TF_PROC_shade, base) = 0;
#endif
#else
        uint base;
        if (tf_reserve(&tf, TF_PROC_shade, 1, &base)) *(__global uint *)tf_slot(&tf, TF_PROC_shade, base) = 0;
#endif
    }
})";

}  // namespace

TEST_CASE("errors: a source emitting to a procedure the graph lacks names it, and builds when guarded" *
          doctest::timeout(300)) {
    Executor executor({firstDevice()});
    Buffer total = executor.device(0).createBuffer("total", sizeof(cl_uint));
    const std::vector<cl_uint> packages{1, 2, 3, 4};
    for (bool guarded : {false, true}) {
        CAPTURE(guarded);
        Graph graph;
        Task relay = graph.add(Procedure("relay", sharedSource, "relay", 4)
                                   .buildOptions(guarded ? "-DGUARD=1" : "-DGUARD=0")
                                   .bind([&](DeviceContext &device, KernelArgs &args) {
                                       const cl_uint zero = 0;
                                       device.fill(total, &zero, sizeof zero, 0, sizeof zero);
                                       args.add(total);
                                   }));
        Task other = graph.add(Procedure("other", "__kernel void other(TF_PROCEDURE_PARAMS) {}", "other", 4));
        (void)other;
        Event event(graph, "shared source");
        event.add(relay, packages);
        if (!guarded) {
            try {
                executor.run(event);
                FAIL("the build should have failed");
            } catch (const ClError &error) {
                const std::string message = error.what();
                CHECK(error.status() == CL_BUILD_PROGRAM_FAILURE);
                const std::string firstLine = message.substr(0, message.find('\n'));
                CHECK_MESSAGE(firstLine.find("procedure 'relay'") != std::string::npos, firstLine);
                CHECK_MESSAGE(firstLine.find("its source emits to TF_PROC_shade, but the graph has no procedure "
                                             "'shade' (its procedures are 'relay', 'other')") != std::string::npos,
                              firstLine);
                CHECK_MESSAGE(firstLine.find("#ifdef TF_PROC_shade") != std::string::npos, firstLine);
                CHECK(firstLine.find("TF_PROC_comment") == std::string::npos);
            }
        } else {
            RunReport report = executor.run(event);
            CHECK(report.outcome == RunOutcome::Drained);
            CHECK(report.procedures[0].packages == 4);
            cl_uint sum = 0;
            executor.device(0).read(total, &sum, sizeof sum);
            CHECK(sum == 10);
        }
    }
}

TEST_CASE("errors: a build failure with no missing procedure blames none" * doctest::timeout(300)) {
    Executor executor({firstDevice()});
    Graph graph;
    // TF_PROC_elsewhere appears (guarded) but the failure is a syntax error.
    Task broken = graph.add(Procedure("broken",
                                      "#ifdef TF_PROC_elsewhere\n#endif\n__kernel void broken(TF_PROCEDURE_PARAMS) { nonsense }",
                                      "broken", 4));
    const std::vector<cl_uint> packages{1};
    const std::string message = failureOf([&] { executor.run(Event(graph, "broken").add(broken, packages)); });
    CHECK_MESSAGE(message.find("procedure 'broken'") != std::string::npos, message);
    CHECK_MESSAGE(message.find("emits to") == std::string::npos, message);
}

namespace {

struct Range {
    cl_uint lo, hi;
};

// Halves a range of leaves down to single leaves, each of which counts its visit: a tree of
// 2 x leaves - 1 packages, one level per generation. Work-item 0 also counts the kernel's launches.
const char *halveSource = R"(
typedef struct { uint lo, hi; } Range;
__kernel void halve(TF_PROCEDURE_PARAMS, __global volatile uint *visits, __global volatile uint *launches) {
    TF_CONTEXT(tf);
    if (get_global_id(0) == 0) atomic_inc(launches);
    TF_FOR_EACH_PACKAGE(tf, i) {
        Range range = *(__global const Range *)tf_package(&tf, i);
        if (range.hi - range.lo == 1) { atomic_inc(visits + range.lo); continue; }
        uint base;
        if (!tf_reserve(&tf, TF_PROC_halve, 2, &base)) { tf_defer(&tf, i); continue; }
        uint middle = range.lo + (range.hi - range.lo) / 2;
        Range left = {range.lo, middle}, right = {middle, range.hi};
        *(__global Range *)tf_slot(&tf, TF_PROC_halve, base) = left;
        *(__global Range *)tf_slot(&tf, TF_PROC_halve, base + 1) = right;
    }
})";

/// Per device: the leaves' visits, kept over events (a resumed run adds to the stopped one's),
/// and the kernel's launches, counted from each bind.
struct HalvingCounts {
    size_t leaves;
    std::mutex mutex;  // binders of different devices run on different threads
    std::map<DeviceContext *, Buffer> visits, launches;

    explicit HalvingCounts(size_t count) : leaves(count) {}
    ArgumentBinder binder() {
        return [this](DeviceContext &device, KernelArgs &args) {
            std::lock_guard lock(mutex);
            const cl_uint zero = 0;
            Buffer &visited = visits[&device];
            if (!visited) {
                visited = device.createBuffer("visits", leaves * sizeof(cl_uint));
                device.fill(visited, &zero, sizeof zero, 0, visited.bytes());
            }
            Buffer &launched = launches[&device];
            if (!launched) launched = device.createBuffer("launches", sizeof(cl_uint));
            device.fill(launched, &zero, sizeof zero, 0, sizeof zero);
            args.add(visited).add(launched);
        };
    }
    /// Visits per leaf, summed over `executor`'s devices.
    std::vector<cl_uint> visitsOver(Executor &executor) {
        std::vector<cl_uint> total(leaves, 0), part(leaves);
        for (size_t d = 0; d < executor.deviceCount(); ++d) {
            auto found = visits.find(&executor.device(d));
            if (found == visits.end()) continue;
            executor.device(d).read(found->second, part.data(), leaves * sizeof(cl_uint));
            for (size_t k = 0; k < leaves; ++k) total[k] += part[k];
        }
        return total;
    }
    cl_uint launchesOn(DeviceContext &device) {
        cl_uint count = 0;
        device.read(launches.at(&device), &count, sizeof count);
        return count;
    }
};

/// `count` roots that split [0, leaves) evenly.
std::vector<Range> rootsOver(cl_uint leaves, cl_uint count) {
    std::vector<Range> roots;
    for (cl_uint k = 0; k < count; ++k) roots.push_back({k * (leaves / count), (k + 1) * (leaves / count)});
    return roots;
}

/// Every leaf visited exactly once, and the two runs together ran each package of the trees once.
void checkCompleted(HalvingCounts &counts, Executor &executor, const RunReport &stopped, const RunReport &resumed,
                    size_t roots) {
    CHECK(resumed.outcome == RunOutcome::Drained);
    CHECK(resumed.packagesDropped() == 0);
    CHECK(stopped.packagesRun() + resumed.packagesRun() == 2 * counts.leaves - roots);
    const std::vector<cl_uint> visits = counts.visitsOver(executor);
    size_t wrong = 0;
    for (cl_uint v : visits) wrong += v != 1;
    CHECK(wrong == 0);
}

}  // namespace

TEST_CASE("stop: after a cancel seen at generation k, generations up to k + pipelineDepth - 1 run, exactly" *
          doctest::timeout(300)) {
    // halve over 2^16 leaves: generation g runs 2^g packages and emits 2^(g+1).
    const cl_uint leaves = 1u << 16, cancelAt = 5;
    for (bool ordered : {false, true}) {
        for (size_t depth : {size_t(1), size_t(2), size_t(4)}) {
            CAPTURE(ordered);
            CAPTURE(depth);
            HalvingCounts counts(leaves);
            Graph graph;
            Task halve = graph.add(Procedure("halve", halveSource, "halve", sizeof(Range)).priority(1).bind(counts.binder()));
            // A procedure of another static priority makes the graph ordered (tier two).
            if (ordered) graph.add(Procedure("idle", "__kernel void idle(TF_PROCEDURE_PARAMS) {}", "idle", 4));
            ExecutorOptions options;
            options.pipelineDepth = depth;
            Executor executor({firstDevice()}, options);
            CancelToken cancel;
            executor.observe([&](const GenerationRecord &record) {
                if (record.generation == cancelAt) cancel.cancel();
            });
            RunReport report = executor.run(Event(graph, "cancelled").add(halve, rootsOver(leaves, 1)).cancelWith(cancel));
            const size_t last = cancelAt + (ordered ? 0 : depth - 1);  // the last generation that ran
            CHECK(report.outcome == RunOutcome::Cancelled);
            CHECK(report.generations == last + 1);
            CHECK(report.procedures[0].packages == (size_t(2) << last) - 1);
            CHECK(report.procedures[0].dropped == size_t(2) << last);
            CHECK(report.procedures[0].droppedRecords.empty());  // not asked for
        }
    }
}

TEST_CASE("stop: a cancelled or timed-out tree resumed from its dropped packages runs every package once" *
          doctest::timeout(300)) {
    const cl_uint leaves = 4096;
    for (size_t capacity : {size_t(0), size_t(2)}) {  // 2: queues overflow, packages defer
        for (bool timedOut : {false, true}) {
            CAPTURE(capacity);
            CAPTURE(timedOut);
            HalvingCounts counts(leaves);
            Graph graph;
            Procedure procedure("halve", halveSource, "halve", sizeof(Range));
            if (capacity) procedure.initialCapacity(capacity);
            Task halve = graph.add(std::move(procedure.bind(counts.binder())));
            Executor executor({firstDevice()});
            CancelToken cancel;
            executor.observe([&](const GenerationRecord &record) {
                if (record.generation == 6) cancel.cancel();
            });
            Event first(graph, "stopped");
            first.add(halve, rootsOver(leaves, 1)).keepDropped();
            if (timedOut)
                first.timeout(std::chrono::seconds(0));  // stops before the first generation
            else
                first.cancelWith(cancel);
            RunReport stopped = executor.run(first);
            CHECK(stopped.outcome == (timedOut ? RunOutcome::DeadlineExceeded : RunOutcome::Cancelled));
            CHECK(stopped.procedures[0].dropped > 0);
            CHECK(stopped.procedures[0].droppedRecords.size() == stopped.procedures[0].dropped * sizeof(Range));
            if (timedOut) {
                CHECK(stopped.packagesRun() == 0);
                CHECK(stopped.procedures[0].dropped == 1);
            }
            RunReport resumed = executor.run(Event(graph, "resumed").addDropped(stopped));
            checkCompleted(counts, executor, stopped, resumed, 1);
        }
    }
}

TEST_CASE("stop: a split event cancelled on two devices resumes on both to the exact counts" * doctest::timeout(300)) {
    const std::vector<Device> devices = cpuDevicePair("pthread pthread");
    TF_SKIP_UNLESS_TWO_DEVICES(devices);
    const cl_uint leaves = 4096, roots = 8;
    HalvingCounts counts(leaves);
    Graph graph;
    Task halve = graph.add(Procedure("halve", halveSource, "halve", sizeof(Range)).bind(counts.binder()));
    Executor executor(devices);
    CancelToken cancel;
    executor.observe([&](const GenerationRecord &record) {
        if (record.generation == 4) cancel.cancel();  // from either device's thread
    });
    RunReport stopped = executor.run(
        Event(graph, "stopped").add(halve, rootsOver(leaves, roots)).splittable().cancelWith(cancel).keepDropped());
    CHECK(stopped.outcome == RunOutcome::Cancelled);
    CHECK(stopped.devices.size() == 2);
    CHECK(stopped.procedures[0].droppedRecords.size() == stopped.procedures[0].dropped * sizeof(Range));
    RunReport resumed = executor.run(Event(graph, "resumed").addDropped(stopped).splittable());
    checkCompleted(counts, executor, stopped, resumed, roots);
}

TEST_CASE("stop: kernels are built and launched once before the clock, in the first run or by prepare" *
          doctest::timeout(300)) {
    const cl_uint leaves = 64;
    const std::vector<Range> roots = rootsOver(leaves, 1);
    HalvingCounts counts(leaves);
    Graph graph;
    Task halve = graph.add(Procedure("halve", halveSource, "halve", sizeof(Range)).bind(counts.binder()));
    {
        Executor executor({firstDevice()});
        RunReport first = executor.run(Event(graph, "first").add(halve, roots));
        CHECK(first.outcome == RunOutcome::Drained);
        // The warm-up launch on empty queues came after the binder, before the first generation.
        CHECK(counts.launchesOn(executor.device(0)) == first.procedures[0].launches + 1);
        RunReport second = executor.run(Event(graph, "second").add(halve, roots));
        CHECK(counts.launchesOn(executor.device(0)) == second.procedures[0].launches);
    }
    counts.visits.clear();
    counts.launches.clear();
    {
        Executor executor({firstDevice()});
        executor.prepare(graph);
        const size_t builds = executor.device(0).programs().builds();
        CHECK(counts.launchesOn(executor.device(0)) == 1);  // prepare's warm-up
        RunReport run = executor.run(Event(graph, "prepared").add(halve, roots));
        CHECK(run.outcome == RunOutcome::Drained);
        CHECK(run.procedures[0].packages == 2 * leaves - 1);
        CHECK(executor.device(0).programs().builds() == builds);
        CHECK(counts.launchesOn(executor.device(0)) == run.procedures[0].launches);
    }
}
