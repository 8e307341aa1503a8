// Uses the installed tierflow dispatcher (tierflow::dispatcher alone, no glm): a countdown
// forest of two procedures run as one splittable event over the selected devices, with each
// device's results in per-device buffers that are reduced to exact totals.
//
//   countdown    a package {n, root} with n > 0 emits two countdown packages {n - 1, root};
//                one with n == 0 is a leaf and emits one tally package {root}
//   tally        counts the leaves of each root
//
// Usage: example [DEVICES [EXPECTED_DEVICE_COUNT]]   (DEVICES as for selectDevices, default "")
// The install test runs `example cpu 2` under POCL_DEVICES="pthread pthread".
// The part between the README markers is the README's "Writing a procedure" example, word for
// word (the install test compares them).

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <vector>

// README example begin
#include "dispatcher/dispatcher.h"

struct Countdown {
    cl_uint n, root;
};
struct Leaf {
    cl_uint root;
};

// The dispatcher prepends its device-side API (dispatcher/dispatcher_queue.cl) to this source.
const char *kSource = R"CL(
typedef struct { uint n, root; } Countdown;
typedef struct { uint root; } Leaf;

__kernel void countdown(TF_PROCEDURE_PARAMS, __global uint *visitsPerLevel) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        Countdown package = *(__global const Countdown *)tf_package(&tf, i);
        // Reserve first: a package whose reservation fails defers itself and runs again,
        // so nothing it does may show before the reservation succeeded.
        uint target = package.n > 0 ? TF_PROC_countdown : TF_PROC_tally;
        uint base;
        if (!tf_reserve(&tf, target, package.n > 0 ? 2 : 1, &base)) {
            tf_defer(&tf, i);
            continue;
        }
        atomic_inc(&visitsPerLevel[package.n]);
        if (package.n > 0) {
            Countdown child = {package.n - 1, package.root};
            *(__global Countdown *)tf_slot(&tf, TF_PROC_countdown, base) = child;
            *(__global Countdown *)tf_slot(&tf, TF_PROC_countdown, base + 1) = child;
        } else {
            Leaf leaf = {package.root};
            *(__global Leaf *)tf_slot(&tf, TF_PROC_tally, base) = leaf;
        }
    }
}

__kernel void tally(TF_PROCEDURE_PARAMS, __global uint *leavesPerRoot) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        Leaf leaf = *(__global const Leaf *)tf_package(&tf, i);
        atomic_inc(&leavesPerRoot[leaf.root]);
    }
}
)CL";

constexpr cl_uint kDepth = 8, kRoots = 64;

// One zeroed buffer of `count` uints per device, made the first time the binder runs there.
tierflow::ArgumentBinder countersOn(tierflow::PerDevice<tierflow::Buffer> &counters, size_t count) {
    return [&counters, count](tierflow::DeviceContext &device, tierflow::KernelArgs &args) {
        tierflow::Buffer &buffer = counters.on(device, [&](tierflow::DeviceContext &made) {
            return made.createBuffer(counters.name(), count * sizeof(cl_uint));
        });
        tierflow::fillZero(device, buffer);  // every event counts from zero
        args.add(buffer);
    };
}

struct Forest {
    tierflow::RunReport report;
    std::vector<cl_uint> visitsPerLevel, leavesPerRoot;
};

Forest runForest(const std::vector<tierflow::Device> &devices) {
    tierflow::Executor executor(devices);
    tierflow::PerDevice<tierflow::Buffer> visits("visitsPerLevel"), leaves("leavesPerRoot");
    tierflow::Graph graph;
    tierflow::Task countdown = graph.add(tierflow::Procedure("countdown", kSource, "countdown", sizeof(Countdown))
                                             .bind(countersOn(visits, kDepth + 1)));
    graph.add(tierflow::Procedure("tally", kSource, "tally", sizeof(Leaf)).bind(countersOn(leaves, kRoots)));

    std::vector<Countdown> roots;
    for (cl_uint root = 0; root < kRoots; ++root) roots.push_back({kDepth, root});
    // Splittable: tier one may share the roots out over all devices.
    tierflow::RunReport report = executor.run(tierflow::Event(graph, "forest").add(countdown, roots).splittable());

    // Each device counted its own share; the sums over the devices that ran are the totals.
    return {report, tierflow::reduce<cl_uint>(executor, report, visits),
            tierflow::reduce<cl_uint>(executor, report, leaves)};
}
// README example end

int checkForest(const Forest &forest, size_t expectedDevices) {
    const tierflow::RunReport &report = forest.report;
    const std::vector<cl_uint> &visitsPerLevel = forest.visitsPerLevel, &leavesPerRoot = forest.leavesPerRoot;
    int failures = 0;
    auto expect = [&failures](bool holds, const std::string &what) {
        if (!holds) {
            std::fprintf(stderr, "example: %s\n", what.c_str());
            ++failures;
        }
    };
    for (cl_uint level = 0; level <= kDepth; ++level)
        expect(visitsPerLevel.at(level) == kRoots << (kDepth - level),
               "level " + std::to_string(level) + " ran " + std::to_string(visitsPerLevel.at(level)) +
                   " countdown packages, expected " + std::to_string(kRoots << (kDepth - level)));
    for (cl_uint root = 0; root < kRoots; ++root)
        expect(leavesPerRoot.at(root) == 1u << kDepth,
               "root " + std::to_string(root) + " has " + std::to_string(leavesPerRoot.at(root)) + " leaves, expected " +
                   std::to_string(1u << kDepth));
    // Every countdown package runs once, and each leaf adds one tally package.
    const size_t expectedPackages = kRoots * ((size_t(2) << kDepth) - 1) + (size_t(kRoots) << kDepth);
    expect(report.outcome == tierflow::RunOutcome::Drained && report.packagesRun() == expectedPackages,
           "run " + tierflow::to_string(report.outcome) + " with " + std::to_string(report.packagesRun()) +
               " packages, expected drained with " + std::to_string(expectedPackages));
    const std::vector<size_t> ran = tierflow::devicesThatRan(report);
    expect(ran.size() >= expectedDevices, "the event ran on " + std::to_string(ran.size()) + " device(s), expected " +
                                              std::to_string(expectedDevices));
    if (failures == 0)
        std::printf("countdown forest of %u roots, depth %u: %zu packages in %zu generations on %zu device(s)\n",
                    kRoots, kDepth, report.packagesRun(), report.generations, ran.size());
    return failures == 0 ? 0 : 1;
}

int main(int argc, char **argv) {
    try {
        std::vector<tierflow::Device> all = tierflow::discoverDevices();
        for (const tierflow::Device &device : all) std::printf("%s\n", tierflow::describe(device).c_str());
        std::vector<tierflow::Device> chosen = tierflow::selectDevices(argc > 1 ? argv[1] : "");
        size_t expectedDevices = argc > 2 ? std::strtoul(argv[2], nullptr, 10) : 1;
        return checkForest(runForest(chosen), expectedDevices);
    } catch (const std::exception &error) {
        std::fprintf(stderr, "example: error: %s\n", error.what());
        return 1;
    }
}
