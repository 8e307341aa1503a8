// Uses the installed tierflow package: lists the OpenCL devices, then runs a countdown tree
// through the dispatcher on the default device and checks every level of the tree.
//
//   level n      one package, n = depth
//   level n-1    two packages        each package with n > 0 emits two children with n - 1,
//   ...                              so level n holds 2^(depth - n) packages
//   level 0      2^depth packages

#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "dispatcher/dispatcher.h"

namespace {

struct Countdown {
    cl_uint n;
};

constexpr cl_uint kDepth = 8;

// The dispatcher prepends its device-side queue code (TF_PROCEDURE_PARAMS, tf_reserve, ...).
const char *kSource = R"CL(
typedef struct { uint n; } Countdown;

__kernel void countdown(TF_PROCEDURE_PARAMS, __global uint *visitsPerLevel) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        Countdown package = *(__global const Countdown *)tf_package(&tf, i);
        uint base = 0;
        if (package.n > 0 && !tf_reserve(&tf, TF_PROC_countdown, 2, &base)) {
            tf_defer(&tf, i);  // queue full: the dispatcher grows it and runs this package again
            continue;
        }
        atomic_inc(&visitsPerLevel[package.n]);
        if (package.n > 0) {
            Countdown child = {package.n - 1};
            *(__global Countdown *)tf_slot(&tf, TF_PROC_countdown, base) = child;
            *(__global Countdown *)tf_slot(&tf, TF_PROC_countdown, base + 1) = child;
        }
    }
}
)CL";

int run() {
    std::vector<tierflow::Device> all = tierflow::discoverDevices();
    if (all.empty()) {
        std::fprintf(stderr, "example: no OpenCL device found\n");
        return 1;
    }
    for (const tierflow::Device &device : all) std::printf("%s\n", tierflow::describe(device).c_str());

    // The default device: TIERFLOW_DEVICE if set, else the first GPU, else device 0.
    std::vector<tierflow::Device> chosen = tierflow::selectDevices("");
    tierflow::Executor executor({chosen.front()});

    tierflow::Buffer visits;
    tierflow::Graph graph;
    tierflow::Task countdown =
        graph.add(tierflow::Procedure("countdown", kSource, "countdown", sizeof(Countdown))
                      .bind([&visits](tierflow::DeviceContext &device, tierflow::KernelArgs &args) {
                          std::vector<cl_uint> zeros(kDepth + 1, 0);
                          visits = device.createBuffer("visitsPerLevel", zeros.size() * sizeof(cl_uint),
                                                       CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, zeros.data());
                          args.add(visits);
                      }));

    std::vector<Countdown> roots{{kDepth}};
    tierflow::RunReport report = executor.run(tierflow::Event(graph, "countdown").add(countdown, roots));

    std::vector<cl_uint> counts(kDepth + 1, 0);
    executor.device(0).read(visits, counts.data(), counts.size() * sizeof(cl_uint));

    int failures = 0;
    for (cl_uint level = 0; level <= kDepth; ++level) {
        cl_uint expected = 1u << (kDepth - level);
        if (counts[level] != expected) {
            std::fprintf(stderr, "example: level %u ran %u packages, expected %u\n", level, counts[level], expected);
            ++failures;
        }
    }
    size_t expectedTotal = (size_t(1) << (kDepth + 1)) - 1;
    if (report.outcome != tierflow::RunOutcome::Drained || report.packagesRun() != expectedTotal) {
        std::fprintf(stderr, "example: run %s with %zu packages, expected drained with %zu\n",
                     tierflow::to_string(report.outcome).c_str(), report.packagesRun(), expectedTotal);
        ++failures;
    }
    if (failures == 0)
        std::printf("countdown tree of depth %u: %zu packages in %zu generations on %s\n", kDepth,
                    report.packagesRun(), report.generations, chosen.front().caps.name.c_str());
    return failures == 0 ? 0 : 1;
}

}  // namespace

int main() {
    try {
        return run();
    } catch (const std::exception &error) {
        std::fprintf(stderr, "example: error: %s\n", error.what());
        return 1;
    }
}
