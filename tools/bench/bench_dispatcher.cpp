// Dispatcher microbenchmarks: the cost of one generation (launch, count readback, swap) and
// packages per second for emit-heavy graphs, on one device. Medians of repeated runs, a warm-up
// run (kernel builds, first allocations) before each point.

#include "tools/bench/bench_dispatcher.h"

#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "dispatcher/executor.h"
#include "tools/bench/bench_limits.h"

namespace tierflow::bench {

namespace {

// A chain: one package re-emits itself until its counter reaches zero, so every generation
// holds exactly one package and the run measures the dispatcher, not the kernel.
const char *chainSource = R"(
__kernel void chain(TF_PROCEDURE_PARAMS) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        uint left = *(__global const uint *)tf_package(&tf, i);
        uint base;
        if (left == 0) continue;
        if (!tf_reserve(&tf, TF_PROC_chain, 1, &base)) { tf_defer(&tf, i); continue; }
        *(__global uint *)tf_slot(&tf, TF_PROC_chain, base) = left - 1;
    }
})";

// A tree: a package of depth d > 0 emits FAN_OUT children of depth d - 1; emission-bound.
std::string fanOutSource(unsigned fanOut) {
    return "#define FAN_OUT " + std::to_string(fanOut) + "u\n" + R"(
__kernel void fan(TF_PROCEDURE_PARAMS) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        uint depth = *(__global const uint *)tf_package(&tf, i);
        uint base;
        if (depth == 0) continue;
        if (!tf_reserve(&tf, TF_PROC_fan, FAN_OUT, &base)) { tf_defer(&tf, i); continue; }
        for (uint c = 0; c < FAN_OUT; ++c) *(__global uint *)tf_slot(&tf, TF_PROC_fan, base + c) = depth - 1;
    }
})";
}

// Independent tiny tasks: each package bumps a counter, the smallest body a task can have.
const char *tinySource = R"(
__kernel void tiny(TF_PROCEDURE_PARAMS, __global uint *done) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) { atomic_inc(done); }
})";

size_t treePackages(unsigned fanOut, unsigned depth) {
    size_t total = 0, level = 1;
    for (unsigned d = 0; d <= depth; ++d, level *= fanOut) total += level;
    return total;
}

struct LoopTiming {
    double wallPerGeneration = 0, devicePerGeneration = 0, overheadPerGeneration = 0, packagesPerSecond = 0;
    double frameSeconds = 0, kernelSeconds = 0;  ///< the whole run: host wall time, kernel time
    size_t generations = 0, packages = 0;
    std::string executorMode;
};

/// Runs `event` once to warm up, then `repeats` times; medians of the generation loop's figures.
template <typename Check>
LoopTiming timeRuns(Executor &executor, const Event &event, unsigned repeats, Check &&check) {
    check(executor.run(event));
    std::vector<double> wall, device, overhead, rate, frame, kernel;
    LoopTiming timing;
    for (unsigned r = 0; r < repeats; ++r) {
        RunReport report = executor.run(event);
        check(report);
        const double loop = report.wallSeconds - report.setupSeconds;
        const double generations = double(std::max<size_t>(report.generations, 1));
        wall.push_back(loop / generations);
        device.push_back(report.deviceSeconds / generations);
        overhead.push_back(report.overheadSecondsPerGeneration);
        rate.push_back(double(report.packagesRun()) / loop);
        frame.push_back(report.wallSeconds);
        kernel.push_back(report.deviceSeconds);
        timing.executorMode = report.executorMode;
        timing.generations = report.generations;
        timing.packages = report.packagesRun();
    }
    timing.wallPerGeneration = median(wall);
    timing.devicePerGeneration = median(device);
    timing.overheadPerGeneration = median(overhead);
    timing.packagesPerSecond = median(rate);
    timing.frameSeconds = median(frame);
    timing.kernelSeconds = median(kernel);
    return timing;
}

/// Times a chain of `generations` single-package generations, each run checked to the count.
LoopTiming timeChain(Executor &executor, unsigned generations, unsigned repeats) {
    Graph chain;
    Task link = chain.add(Procedure("chain", chainSource, "chain", 4));
    std::vector<cl_uint> start{generations};
    Event event = Event(chain, "chain").add(link, start);
    return timeRuns(executor, event, repeats, [&](const RunReport &report) {
        if (report.generations != generations + 1 || report.packagesRun() != generations + 1)
            throw std::runtime_error("the chain ran " + std::to_string(report.generations) + " generations, expected " +
                                     std::to_string(generations + 1));
    });
}

}  // namespace

DispatcherBenchOptions DispatcherBenchOptions::quickForm() {
    DispatcherBenchOptions options;
    options.generations = 200;
    options.repeats = 3;
    options.treeDepth = 12;
    options.fanOutDepth = 3;
    options.pipelineDepths = {1, 4};
    return options;
}

SuiteResult runDispatcherSuite(const Device &device, const DispatcherBenchOptions &options) {
    SuiteResult result;
    result.suite = "dispatcher";
    Table generation{"generation_cost",
                     "Cost of one generation: a chain of " + std::to_string(options.generations) +
                         " single-package generations (launch, count readback, swap)",
                     {"pipeline_depth", "us_per_generation", "device_us_per_generation", "overhead_us_per_generation"},
                     {},
                     {"median of " + std::to_string(options.repeats) + " runs after a warm-up; wall time of the "
                      "generation loop (set-up excluded) over generations; device time from profiling events"}};
    Table emission{"emission_rate",
                   "Packages per second, emit-heavy graphs",
                   {"graph", "pipeline_depth", "packages", "generations", "us_per_generation", "packages_per_s"},
                   {},
                   {"median of " + std::to_string(options.repeats) + " runs after a warm-up"}};
    Table floorTable{"launch_floor",
                     "The device's launch floor: one launch and clFinish from the host",
                     {"measure", "us"},
                     {},
                     {"median of 200 after a warm-up; no generation of the host's loop can be cheaper"}};
    Table frames = framesTable("Dispatcher runs as frames: whole runs of chains and trees, host wall time and kernel time");
    Table resident{"resident_generation_cost",
                   "The same chain with the resident executor: one launch runs the generations on the device",
                   {"executor_mode", "us_per_generation", "device_us_per_generation"},
                   {},
                   {"median of " + std::to_string(options.repeats) + " runs after a warm-up; executor_mode says "
                    "'generations' where the device could not run the resident loop (the run's executor_note says why)"}};
    // One executor's chains and trees: rows labelled `label` in the frames and emission tables.
    auto measure = [&](Executor &executor, const std::string &label, int64_t depth) {
        LoopTiming chainTiming = timeChain(executor, options.generations, options.repeats);
        // Time against generations: shorter chains beside the table's, as whole runs (a frame).
        for (unsigned length : {10u, 100u, 1000u}) {
            if (length >= options.generations) continue;
            const LoopTiming timing = timeChain(executor, length, options.repeats);
            addFrame(frames, "dependent chain", label, "generations", double(length + 1), timing.frameSeconds,
                     timing.kernelSeconds, timing.executorMode);
        }
        addFrame(frames, "dependent chain", label, "generations", double(chainTiming.generations),
                 chainTiming.frameSeconds, chainTiming.kernelSeconds, chainTiming.executorMode);
        for (auto [fanOut, treeDepth] : {std::pair{2u, options.treeDepth}, std::pair{16u, options.fanOutDepth}}) {
            const size_t expected = treePackages(fanOut, treeDepth);
            Graph tree;
            Task node = tree.add(Procedure("fan", fanOutSource(fanOut), "fan", 4).initialCapacity(expected));
            std::vector<cl_uint> root{treeDepth};
            Event treeEvent = Event(tree, "tree").add(node, root);
            LoopTiming treeTiming = timeRuns(executor, treeEvent, options.repeats, [&](const RunReport &report) {
                if (report.packagesRun() != expected)
                    throw std::runtime_error("the fan-out tree ran " + std::to_string(report.packagesRun()) +
                                             " packages, expected " + std::to_string(expected));
            });
            addFrame(frames, "fan-out tree", "fan-out " + std::to_string(fanOut) + " at " + label, "packages",
                     double(expected), treeTiming.frameSeconds, treeTiming.kernelSeconds, treeTiming.executorMode);
            emission.row({"fan-out " + std::to_string(fanOut) + ", depth " + std::to_string(treeDepth), depth,
                          int64_t(expected), int64_t(treeTiming.generations), treeTiming.wallPerGeneration * 1e6,
                          treeTiming.packagesPerSecond});
        }
        return chainTiming;
    };
    for (size_t depth : options.pipelineDepths) {
        ExecutorOptions executorOptions;
        executorOptions.pipelineDepth = depth;
        Executor executor({device}, executorOptions);
        if (depth == options.pipelineDepths.front()) {
            const double floor = launchFloorSeconds(executor.device(0), 200);
            floorTable.row({std::string("launch + clFinish (empty kernel, one work-item)"), floor * 1e6});
            result.extra["launch_floor_us"] = floor * 1e6;
        }
        const LoopTiming chainTiming = measure(executor, "pipeline depth " + std::to_string(depth), int64_t(depth));
        generation.row({int64_t(depth), chainTiming.wallPerGeneration * 1e6, chainTiming.devicePerGeneration * 1e6,
                        chainTiming.overheadPerGeneration * 1e6});
    }
    {
        ExecutorOptions executorOptions;
        executorOptions.mode = ExecutorMode::Resident;
        Executor executor({device}, executorOptions);
        // Pipeline depth 0 in the emission table: the resident executor.
        const LoopTiming chainTiming = measure(executor, "resident executor", 0);
        resident.row({chainTiming.executorMode, chainTiming.wallPerGeneration * 1e6, chainTiming.devicePerGeneration * 1e6});
    }
    result.tables = {std::move(generation), std::move(emission), std::move(floorTable), std::move(resident),
                     std::move(frames)};
    return result;
}

double chainSecondsPerGeneration(const Device &device, size_t pipelineDepth, unsigned generations, unsigned repeats) {
    ExecutorOptions executorOptions;
    executorOptions.pipelineDepth = pipelineDepth;
    Executor executor({device}, executorOptions);
    return timeChain(executor, generations, repeats).wallPerGeneration;
}

PeerWorkloadTiming tierflowIndependentTasks(const Device &device, size_t tasks, unsigned repeats) {
    Executor executor({device});
    Buffer done;
    Graph graph;
    Task tiny = graph.add(Procedure("tiny", tinySource, "tiny", 4)
                              .initialCapacity(tasks)
                              .bind([&](DeviceContext &context, KernelArgs &args) {
                                  cl_uint zero = 0;
                                  done = context.createBuffer("done", sizeof zero, CL_MEM_COPY_HOST_PTR, &zero);
                                  args.add(done);
                              }));
    std::vector<cl_uint> packages(tasks, 0);
    Event event = Event(graph, "independent").add(tiny, packages);
    LoopTiming timing = timeRuns(executor, event, repeats, [&](const RunReport &report) {
        if (report.packagesRun() != tasks)
            throw std::runtime_error("independent tasks: ran " + std::to_string(report.packagesRun()) + " of " +
                                     std::to_string(tasks));
    });
    PeerWorkloadTiming out;
    out.tasks = tasks;
    out.seconds = double(tasks) / timing.packagesPerSecond;
    out.deviceSeconds = timing.devicePerGeneration * double(timing.generations);
    return out;
}

PeerWorkloadTiming tierflowFanOut(const Device &device, unsigned fanOut, unsigned depth, unsigned repeats) {
    Executor executor({device});
    const size_t expected = treePackages(fanOut, depth);
    Graph tree;
    Task node = tree.add(Procedure("fan", fanOutSource(fanOut), "fan", 4).initialCapacity(expected));
    std::vector<cl_uint> root{depth};
    Event event = Event(tree, "fan-out").add(node, root);
    LoopTiming timing = timeRuns(executor, event, repeats, [&](const RunReport &report) {
        if (report.packagesRun() != expected)
            throw std::runtime_error("fan-out: ran " + std::to_string(report.packagesRun()) + " of " +
                                     std::to_string(expected));
    });
    PeerWorkloadTiming out;
    out.tasks = expected;
    out.seconds = double(expected) / timing.packagesPerSecond;
    out.deviceSeconds = timing.devicePerGeneration * double(timing.generations);
    return out;
}

int runDispatcherBenchmark(int argc, char **argv) {
    std::string deviceSpec;
    std::filesystem::path outFolder;
    DispatcherBenchOptions options;
    bool quick = false;
    for (int i = 1; i < argc; ++i) {
        std::string arg = argv[i];
        auto next = [&]() -> std::string {
            if (i + 1 >= argc) {
                std::fprintf(stderr, "tierflow_bench_dispatcher: error: %s needs a value\n", arg.c_str());
                std::exit(2);
            }
            return argv[++i];
        };
        auto count = [&]() -> unsigned {
            std::string text = next();
            char *end = nullptr;
            unsigned long value = std::strtoul(text.c_str(), &end, 10);
            if (text.empty() || *end || value == 0 || value > 1u << 24) {
                std::fprintf(stderr, "tierflow_bench_dispatcher: error: %s: expected a positive count, got '%s'\n",
                             arg.c_str(), text.c_str());
                std::exit(2);
            }
            return unsigned(value);
        };
        if (arg == "--device") deviceSpec = next();
        else if (arg == "--quick") { options = DispatcherBenchOptions::quickForm(); quick = true; }
        else if (arg == "--generations") options.generations = count();
        else if (arg == "--repeats") options.repeats = count();
        else if (arg == "--tree-depth") options.treeDepth = count();
        else if (arg == "--out") outFolder = next();
        else {
            std::fprintf(stderr, "tierflow_bench_dispatcher: error: unknown option %s\n", arg.c_str());
            return 2;
        }
    }
    try {
        Device device = selectDevices(deviceSpec).front();
        std::printf("device: %s (%s)\n", device.caps.name.c_str(), device.caps.driverVersion.c_str());
        SuiteResult result = runDispatcherSuite(device, options);
        printSuite(result);
        if (!outFolder.empty()) writeSuite(outFolder, collectMetadata(device, quick), result);
    } catch (const std::exception &error) {
        std::fprintf(stderr, "tierflow_bench_dispatcher: error: %s\n", error.what());
        return 1;
    }
    return 0;
}

}  // namespace tierflow::bench

#ifdef TIERFLOW_BENCH_STANDALONE
int main(int argc, char **argv) { return tierflow::bench::runDispatcherBenchmark(argc, argv); }
#endif
