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
