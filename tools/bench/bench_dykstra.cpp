// The Dykstra projection and Mumford-Shah solver benchmark:
//   tierflow_bench_dykstra [--device D] [--quick] [--pixels N] [--cpu-pixels N] [--max-labels L]
//                          [--methods M,...] [--repeats R] [--time-limit S] [--memory-labels L]
//                          [--sparse-scratch local|shifts-global|global]
//                          [--tables T,...] [--solver-size W] [--solver-labels L] [--csv FILE] [--json FILE]
// Tables:
//   memory       thesis table 6.6 (eq. 6.2: 7 L + 4 L (L - 1) / 2 numbers) beside this
//                implementation's dense bytes per pixel (host/dykstra/dykstra.h deviceBytesPerPixel; the
//                solver's, host/mumford_shah/mumford_shah.h) and the sparse storage's (host/dykstra/dykstra_sparse.h),
//                measured: the fast method with sparse storage projects random inputs on the device
//                (up to --memory-labels) and reports the device bytes its largest chunk allocated,
//                per pixel, the share of range sets active (non-zero increment) at the end and how
//                many pixels climbed past the first tier
//   projection   time per projection of N pixels (default 500 x 500; --quick 1000) for L = 2, 4, ...
//                up to --max-labels and as far as the device's memory allows, per method (cpu,
//                linear, fast-dense, fast (sparse storage), parallel), medians of --repeats runs after
//                a warm-up (a run over a tenth of --time-limit is the only sample; once a run took a
//                quarter of it, doubling L would pass it, so the method's larger L are skipped); wall
//                and device (kernel, from profiling events) seconds, sweeps p50 / p90 / max, ns per
//                pixel-sweep. cpu runs on the first --cpu-pixels pixels only (default all) and its
//                seconds for all N pixels are extrapolated (labelled so)
//   speedup      per L and device method, cpu ns per pixel-sweep over the method's (wall, and kernel
//                time), and the cpu's (extrapolated) seconds over the method's wall seconds
//   sweeps       the fast method's sweeps-to-tolerance distribution (power-of-two bins) at one L
//   solver_accuracy  the solver's residual tolerance against the distance of u from a 1e-5 solve
//   accuracy     speed for accuracy: the fast method over the stopping tolerance (1e-2 .. 1e-6) in
//                float32 and float64, time and error against a cpu projection at 1e-10 (L = 8, 32)
//   warm_start   the solver with warm-started against cold-started projections (same image)
//   solver       the full solver's time to its tolerance on a W x W image (default 512, 32 labels;
//                --quick 64, 8) by the device method: wall seconds (set-up and readback included) and
//                the kernels' seconds from profiling events
// Inputs: random points as in tests/test_dykstra.cpp (|px| ~ nu / 2, pt ~ N(0, 1), lambda 4,
// nu 0.5, fixed seed); the solver's image is a noisy disc and square (fixed seed). --csv writes
// every table to one file, --json one document; both carry device, driver and build type.
// The thesis' lazy loading (Algorithm 8) and its error are measured in tests/test_dykstra.cpp.

#include "tools/bench/bench_dykstra.h"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "dispatcher/executor.h"
#include "host/dykstra/dykstra.h"
#include "host/dykstra/dykstra_sparse.h"
#include "host/core/input_error.h"
#include "host/mumford_shah/mumford_shah.h"
#include "tools/bench/bench_report.h"
#include "tools/cli/cli_common.h"

namespace tierflow::bench {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct DykstraBenchOptions {
    std::string device;
    bool quick = false;
    size_t pixels = 0;       // 0: 250000, --quick 1000
    size_t cpuPixels = 0;    // 0: all of `pixels`
    size_t maxLabels = 0;    // 0: 512, --quick 16
    size_t memoryLabels = 0; // 0: 64, --quick 16
    unsigned repeats = 3;
    double timeLimit = 120.0;  // seconds a projection may take (see the header)
    std::vector<std::string> methods{"cpu", "linear", "fast-dense", "fast", "parallel"};
    int solverSize = 0;      // 0: 512, --quick 64
    size_t solverLabels = 0; // 0: 32, --quick 8
    std::vector<std::string> tables{"memory", "projection", "accuracy", "solver"};
    std::string sparseScratch = "local";  // the fast method's scratch (DykstraScratch)
    fs::path csv, json;
};

struct RandomInput {
    KSet set;
    std::vector<double> x, data;
};

RandomInput randomInput(size_t pixels, size_t labels, unsigned seed) {
    RandomInput input;
    input.set.labels = labels;
    input.set.lambda = 4.0;
    input.set.nu = 0.5;
    input.set.alpha = 1.0;
    std::mt19937 random(seed);
    std::normal_distribution<double> normal(0.0, 1.0);
    std::uniform_real_distribution<double> uniform(0.0, 1.0);
    input.x.resize(pixels * labels * 3);
    for (size_t i = 0; i < input.x.size(); ++i) input.x[i] = i % 3 == 2 ? normal(random) : 0.25 * normal(random);
    input.data.resize(pixels);
    for (double &f : input.data) f = uniform(random);
    return input;
}

double quantile(std::vector<int> values, double q) {
    if (values.empty()) return 0.0;
    std::sort(values.begin(), values.end());
    return values[std::min(values.size() - 1, size_t(q * double(values.size())))];
}

/// A projection method of the benchmark: a DykstraMethod, and for fast the storage.
struct BenchMethod {
    std::string name;
    DykstraMethod method = DykstraMethod::Fast;
    DykstraStorage storage = DykstraStorage::Sparse;
};

BenchMethod parseBenchMethod(const std::string &name) {
    if (name == "fast-dense") return {name, DykstraMethod::Fast, DykstraStorage::Dense};
    if (name == "fast" || name == "fast-sparse") return {"fast", DykstraMethod::Fast, DykstraStorage::Sparse};
    try {
        return {name, parseDykstraMethod(name, "--methods")};
    } catch (const InputError &) {
        throw InputError("--methods: unknown method '" + name + "' (use cpu, linear, fast, fast-dense or parallel)");
    }
}

void memoryTable(Executor &executor, const DykstraBenchOptions &options, std::vector<Table> &tables) {
    Table table;
    table.id = "memory";
    table.title = "Memory per pixel over L (thesis table 6.6 beside this implementation)";
    table.columns = {"L", "thesis values", "thesis float B", "thesis double B", "dense fast float B",
                     "dense fast double B", "solver float B", "sparse first tier B", "sparse measured B",
                     "active share", "past first tier"};
    const size_t pixels = options.quick ? 256 : 4096;
    const size_t localMem = executor.device(0).caps().localMemBytes;
    for (size_t L = 2; L <= 512; L *= 2) {
        const int64_t values = int64_t(7 * L + 4 * L * (L - 1) / 2);
        KSet set;
        set.labels = L;
        DykstraSettings dense;
        dense.method = DykstraMethod::Fast;
        dense.storage = DykstraStorage::Dense;
        const size_t denseFloat = deviceBytesPerPixel(set, dense);
        dense.deviceDouble = true;
        const size_t denseDouble = deviceBytesPerPixel(set, dense);
        DykstraSettings sparse;
        sparse.tolerance = 1e-5;
        sparse.maxSweeps = 10000;
        sparse.sparseMinimumChunk = 8 * dykstra_detail::kSparseTilePixels;
        const size_t firstTier = deviceBytesPerPixel(set, sparse, localMem);
        Cell measured = std::string("not measured"), share = std::string("-"), climbed = std::string("-");
        if (L <= options.memoryLabels) {
            RandomInput input = randomInput(pixels, L, 17);
            const ProjectionStatistics stats = projectOntoK(input.x, input.data, input.set, sparse, &executor);
            measured = double(stats.deviceBytes) / double(pixels);
            share = double(stats.activeSets) / (double(pixels) * double(set.rangeSets()));
            size_t entered = 0;
            for (size_t t = 1; t < stats.tiers.size(); ++t) entered += stats.tiers[t].pixels;
            climbed = std::to_string(entered) + " entries of " + std::to_string(pixels) + " pixels";
            std::fflush(stdout);
        }
        table.row({int64_t(L), values, values * 4, values * 8, int64_t(denseFloat), int64_t(denseDouble),
                   int64_t(mumfordShahBytesPerPixel(L)), int64_t(firstTier), measured, share, climbed});
    }
    table.notes.push_back("thesis: eq. 6.2 (points, f, working copies, auxiliaries and constraint indices); dense: x and "
                          "the parabola increment 3L each, 2 per range set, 2L row shifts, f, threshold, counters");
    table.notes.push_back("sparse first tier: two copies of x, the parabola increment and 32 slots (2 floats and an index "
                          "each), f, threshold, counters, and 2L scratch where local memory is short (" +
                          std::to_string(localMem) + " B here); measured: the fast method's largest chunk in bytes "
                          "over " + std::to_string(pixels) + " random pixels (lambda 4, nu 0.5, tolerance 1e-5; the larger tiers in "
                          "chunks of at least 256 pixels, else within the first tier's bytes for all pixels); "
                          "active share: range sets with a non-zero increment at the end; entries past the first "
                          "tier count a pixel once per climb");
    tables.push_back(std::move(table));
}

/// One measured row of the projection table, kept for the speedup table.
struct ProjectionTiming {
    std::string method;
    size_t labels = 0;
    double wallSeconds = 0.0, deviceSeconds = 0.0;
    double sweeps = 0.0;          ///< summed over the pixels that ran
    double extrapolatedSeconds = 0.0;  ///< for all of the table's pixels
};

void projectionTable(Executor &executor, const DykstraBenchOptions &options, std::vector<Table> &tables,
                     std::vector<int> &sweepsAtReference, size_t &referenceLabels, Table &frames) {
    Table table;
    table.id = "projection";
    const size_t pixels = options.pixels;
    const size_t cpuPixels = std::min(pixels, options.cpuPixels ? options.cpuPixels : pixels);
    table.title = "Time per projection of " + std::to_string(pixels) + " pixels (tolerance 1e-5)";
    table.columns = {"method", "L", "pixels run", "wall s", "device s", "s for all pixels", "sweeps p50", "sweeps p90",
                     "sweeps max", "unconverged", "ns per pixel-sweep", "device ns per pixel-sweep", "device MB"};
    const DeviceCapabilities &caps = executor.device(0).caps();
    referenceLabels = std::min<size_t>(options.maxLabels, 32);
    std::vector<ProjectionTiming> timings;
    const auto skipped = [&](const std::string &name, size_t L, const std::string &why) {
        table.row({name, int64_t(L), std::string("-"), why, std::string("-"), std::string("-"), std::string("-"),
                   std::string("-"), std::string("-"), std::string("-"), std::string("-"), std::string("-"),
                   std::string("-")});
    };
    for (const std::string &methodName : options.methods) {
        const BenchMethod bench = parseBenchMethod(methodName);
        const DykstraMethod method = bench.method;
        const std::string &name = bench.name;
        const bool cpu = method == DykstraMethod::Cpu;
        const size_t runPixels = cpu ? cpuPixels : pixels;
        bool overTime = false;
        for (size_t L = 2; L <= options.maxLabels; L *= 2) {
            if (overTime) {
                skipped(name, L, "time limit");
                continue;
            }
            KSet set;
            set.labels = L;
            DykstraSettings settings;
            settings.method = method;
            settings.storage = bench.storage;
            settings.sparseScratch = parseDykstraScratch(options.sparseScratch);
            settings.tolerance = 1e-5;
            settings.maxSweeps = options.quick ? 500 : 10000;
            // Quick: the parallel form needs thousands of sweeps from L = 8 on (measured), minutes on PoCL.
            if (method == DykstraMethod::Parallel && options.quick && L > 4) continue;
            if (method == DykstraMethod::Parallel && parallelLocalBytes(set, settings) > caps.localMemBytes) {
                skipped(name, L, "local memory");
                continue;
            }
            // The host copy in double, and the device's chunks, must fit.
            const double hostBytes = double(runPixels) * double(L) * 3.0 * 8.0 * 3.0;
            if (hostBytes > 8e9) {
                skipped(name, L, "host memory");
                continue;
            }
            // The first runPixels pixels of the table's input: cpu's subset is the device's.
            RandomInput input = randomInput(pixels, L, 11);
            input.x.resize(runPixels * 3 * L);
            input.data.resize(runPixels);
            std::vector<double> wall, device;
            ProjectionStatistics last;
            for (unsigned run = 0; run <= options.repeats; ++run) {
                std::vector<double> x = input.x;
                ProjectionStatistics stats = projectOntoK(x, input.data, input.set, settings, cpu ? nullptr : &executor);
                // The warm-up (kernel builds, first allocations) is dropped, unless it alone took
                // a tenth of the limit: then it is the only sample (a build is short beside it).
                const bool onlySample = run == 0 && stats.seconds > 0.1 * options.timeLimit;
                if (run > 0 || onlySample) {
                    wall.push_back(stats.seconds);
                    device.push_back(stats.dispatcher.deviceSeconds);
                    last = std::move(stats);
                }
                if (onlySample) break;
            }
            // Doubling L at least quadruples the work (O(L^2) per sweep, more sweeps; linear O(L^3)).
            overTime = 4.0 * median(wall) > options.timeLimit;
            size_t unconverged = 0;
            double sweepSum = 0.0;
            for (size_t p = 0; p < last.sweeps.size(); ++p) {
                unconverged += last.converged[p] ? 0 : 1;
                sweepSum += last.sweeps[p];
            }
            ProjectionTiming timing;
            timing.method = name;
            timing.labels = L;
            timing.wallSeconds = median(wall);
            timing.deviceSeconds = cpu ? 0.0 : median(device);
            timing.sweeps = sweepSum;
            timing.extrapolatedSeconds = timing.wallSeconds * double(pixels) / double(runPixels);
            timings.push_back(timing);
            const Cell dash = std::string("-");
            const Cell forAll = runPixels == pixels ? Cell(timing.wallSeconds)
                                                    : Cell(std::to_string(timing.extrapolatedSeconds) + " (extrapolated)");
            table.row({name, int64_t(L), int64_t(runPixels), timing.wallSeconds, cpu ? dash : Cell(timing.deviceSeconds),
                       forAll, quantile(last.sweeps, 0.5), quantile(last.sweeps, 0.9), quantile(last.sweeps, 1.0),
                       int64_t(unconverged), 1e9 * timing.wallSeconds / std::max(1.0, sweepSum),
                       cpu ? dash : Cell(1e9 * timing.deviceSeconds / std::max(1.0, sweepSum)),
                       cpu ? dash : Cell(double(last.deviceBytes) / 1e6)});
            // A device method that ran no chunk through the Executor enqueued its kernels itself.
            addFrame(frames, "Dykstra projection of " + std::to_string(runPixels) + " pixels", name, "labels", double(L),
                     timing.wallSeconds, timing.deviceSeconds,
                     cpu ? "host" : last.chunks ? last.dispatcher.executorMode : "direct");
            if (name == "fast" && L == referenceLabels) sweepsAtReference = last.sweeps;
            // The tables print at the end; a progress line per row keeps what was measured when a
            // long run is stopped from outside.
            std::fprintf(stderr, "  %s L=%zu: %zu pixels, %.4g s wall, %.4g s kernels, %.4g ns per pixel-sweep, %zu unconverged\n",
                         name.c_str(), L, runPixels, timing.wallSeconds, timing.deviceSeconds,
                         1e9 * timing.wallSeconds / std::max(1.0, sweepSum), unconverged);
            std::fflush(stdout);
        }
    }
    table.notes.push_back("random inputs as tests/test_dykstra.cpp; wall includes upload, readback and the host-side "
                          "certificate; device is kernel time from profiling events; device MB: the state's largest "
                          "allocation at one time");
    if (cpuPixels < pixels)
        table.notes.push_back("cpu ran the first " + std::to_string(cpuPixels) + " pixels; its seconds for all " +
                              std::to_string(pixels) + " are extrapolated linearly (pixels are independent)");
    tables.push_back(std::move(table));

    Table speedup;
    speedup.id = "speedup";
    speedup.title = "Device methods against the cpu reference (" + std::to_string(cpuPixels) + " cpu pixels, " +
                    std::to_string(pixels) + " device pixels)";
    speedup.columns = {"method", "L", "cpu ns per pixel-sweep", "ns per pixel-sweep", "ratio (wall)",
                       "ratio (device kernels)", "cpu s for all pixels", "method wall s", "ratio of seconds"};
    for (const ProjectionTiming &timing : timings) {
        if (timing.method == "cpu") continue;
        const auto reference = std::find_if(timings.begin(), timings.end(), [&](const ProjectionTiming &t) {
            return t.method == "cpu" && t.labels == timing.labels;
        });
        if (reference == timings.end()) continue;
        const double cpuNs = 1e9 * reference->wallSeconds / std::max(1.0, reference->sweeps);
        const double wallNs = 1e9 * timing.wallSeconds / std::max(1.0, timing.sweeps);
        const double deviceNs = 1e9 * timing.deviceSeconds / std::max(1.0, timing.sweeps);
        speedup.row({timing.method, int64_t(timing.labels), cpuNs, wallNs, cpuNs / wallNs,
                     deviceNs > 0.0 ? Cell(cpuNs / deviceNs) : Cell(std::string("-")),
                     std::string(reference->extrapolatedSeconds == reference->wallSeconds ? "" : "~") +
                         std::to_string(reference->extrapolatedSeconds),
                     timing.wallSeconds, reference->extrapolatedSeconds / timing.wallSeconds});
    }
    speedup.notes.push_back("ratio > 1: the device method is faster; ns per pixel-sweep divides by the sweeps each "
                            "method ran (float32 on the device, float64 on the cpu: nearly the same counts); ~: "
                            "extrapolated from the cpu's subset");
    tables.push_back(std::move(speedup));
}

void sweepsTable(const std::vector<int> &sweeps, size_t labels, std::vector<Table> &tables) {
    Table table;
    table.id = "sweeps";
    table.title = "Sweeps to tolerance 1e-5, fast method, L = " + std::to_string(labels);
    table.columns = {"from", "to", "pixels", "share"};
    std::vector<size_t> bins(32, 0);
    for (int s : sweeps) {
        int bin = 0;
        while ((2 << bin) <= s) ++bin;
        ++bins[size_t(bin)];
    }
    for (size_t bin = 0; bin < bins.size(); ++bin)
        if (bins[bin])
            table.row({int64_t(1) << bin, (int64_t(2) << bin) - 1, int64_t(bins[bin]),
                       double(bins[bin]) / double(std::max<size_t>(1, sweeps.size()))});
    tables.push_back(std::move(table));
}

/// Speed for accuracy of the projection: the stopping tolerance and the device precision against
/// the error to a long-converged float64 projection (cpu, tolerance 1e-10), fast method.
void accuracyTable(Executor &executor, const DykstraBenchOptions &options, std::vector<Table> &tables) {
    Table table;
    table.id = "accuracy";
    const size_t pixels = options.quick ? 200 : std::min<size_t>(options.pixels, 20000);
    table.title = "Projection: time and error over the stopping tolerance and precision, fast method, " +
                  std::to_string(pixels) + " pixels";
    table.columns = {"tolerance", "L", "precision", "seconds", "mean sweeps", "error (max scaled)", "rms error"};
    const bool fp64 = executor.device(0).caps().fp64;
    for (size_t labels : options.quick ? std::vector<size_t>{8} : std::vector<size_t>{8, 32}) {
        const RandomInput input = randomInput(pixels, labels, 23);
        std::vector<double> reference = input.x;
        DykstraSettings exact;
        exact.method = DykstraMethod::Cpu;
        exact.tolerance = 1e-10;
        exact.maxSweeps = 200000;
        projectOntoK(reference, input.data, input.set, exact);
        for (bool deviceDouble : fp64 ? std::vector<bool>{false, true} : std::vector<bool>{false}) {
            {  // warm-up: builds this precision's kernels
                DykstraSettings warmUp;
                warmUp.method = DykstraMethod::Fast;
                warmUp.deviceDouble = deviceDouble;
                warmUp.tolerance = 1e-2;
                std::vector<double> x = input.x;
                projectOntoK(x, input.data, input.set, warmUp, &executor);
            }
            for (double tolerance : {1e-2, 1e-3, 1e-4, 1e-5, 1e-6}) {
                DykstraSettings settings;
                settings.method = DykstraMethod::Fast;
                settings.tolerance = tolerance;
                settings.deviceDouble = deviceDouble;
                settings.maxSweeps = 100000;
                std::vector<double> x = input.x;
                const ProjectionStatistics stats = projectOntoK(x, input.data, input.set, settings, &executor);
                double worst = 0.0, squares = 0.0;
                const size_t stride = labels * 3;
                for (size_t pixel = 0; pixel < pixels; ++pixel) {
                    double norm = 0.0;
                    for (size_t i = 0; i < stride; ++i) norm += input.x[pixel * stride + i] * input.x[pixel * stride + i];
                    for (size_t i = 0; i < stride; ++i) {
                        const double d = x[pixel * stride + i] - reference[pixel * stride + i];
                        worst = std::max(worst, std::abs(d) / (1.0 + std::sqrt(norm)));
                        squares += d * d;
                    }
                }
                double sweeps = 0.0;
                for (int count : stats.sweeps) sweeps += count;
                table.row({tolerance, int64_t(labels), std::string(deviceDouble ? "float64" : "float32"), stats.seconds,
                           sweeps / double(std::max<size_t>(1, stats.sweeps.size())), worst,
                           std::sqrt(squares / double(x.size()))});
            }
        }
    }
    table.notes.push_back("random inputs as the projection table; error against cpu at tolerance 1e-10, scaled by 1 + |x0| per pixel");
    tables.push_back(std::move(table));
}

ChannelImage solverImage(int width) {
    ChannelImage f{width, width, std::vector<double>(size_t(width) * width)};
    std::mt19937 random(3);
    std::normal_distribution<double> noise(0.0, 0.08);
    for (int y = 0; y < width; ++y)
        for (int x = 0; x < width; ++x) {
            const double u = double(x) / width, v = double(y) / width;
            double value = 0.2 + 0.3 * u;
            if ((u - 0.35) * (u - 0.35) + (v - 0.4) * (v - 0.4) < 0.04) value = 0.85;
            if (u > 0.55 && u < 0.85 && v > 0.55 && v < 0.85) value = 0.1 + 0.2 * v;
            f.values[size_t(y) * width + x] = std::clamp(value + noise(random), 0.0, 1.0);
        }
    return f;
}

std::vector<Cell> solverRow(const std::string &label, int width, size_t labels, const MumfordShahResult &result) {
    const ResidualSample last = result.residuals.empty() ? ResidualSample{} : result.residuals.back();
    return {label, int64_t(width), int64_t(labels), int64_t(result.iterations), std::string(result.converged ? "yes" : "no"),
            result.seconds, result.kernelSeconds, double(result.sweeps) / double(size_t(width) * width), last.primal, last.dual,
            int64_t(result.deviceBytes)};
}

void solverTables(Executor &executor, const DykstraBenchOptions &options, std::vector<Table> &tables, Table &frames) {
    const std::vector<std::string> columns = {"run", "W", "L", "iterations", "converged", "seconds", "kernel s",
                                              "sweeps per pixel", "primal", "dual", "device bytes"};
    MumfordShahParameters parameters;
    MumfordShahSettings settings;
    settings.method = MumfordShahMethod::Device;
    settings.maxIterations = 5000;
    // Warm-up: builds the solver's program, so that no timed run includes it.
    solveMumfordShah(solverImage(8), parameters, settings, &executor);
    {
        Table table;
        table.id = "warm_start";
        table.title = "Solver with warm-started against cold-started projections (device method)";
        table.columns = columns;
        const int width = options.quick ? 32 : 128;
        parameters.labels = 8;
        const ChannelImage f = solverImage(width);
        for (bool warm : {true, false}) {
            MumfordShahSettings run = settings;
            run.warmStart = warm;
            // Cold starts get more sweeps per step: from zero increments a few do not project.
            run.sweepsPerIteration = warm ? settings.sweepsPerIteration : 200;
            const MumfordShahResult result = solveMumfordShah(f, parameters, run, &executor);
            table.row(solverRow(warm ? "warm, <= 4 sweeps" : "cold, <= 200 sweeps", width, parameters.labels, result));
            std::fflush(stdout);
        }
        tables.push_back(std::move(table));
    }
    {
        // Speed for accuracy of the solver: the residual tolerance against the distance of u from
        // a solve to 1e-5.
        Table table;
        table.id = "solver_accuracy";
        const int width = options.quick ? 32 : 128;
        parameters.labels = options.quick ? 8 : 16;
        table.title = "Solver: time and error over the residual tolerance (device method, " + std::to_string(width) +
                      "^2, L = " + std::to_string(parameters.labels) + ")";
        table.columns = {"tolerance", "iterations", "seconds", "rmse", "max |u - u_ref|"};
        const ChannelImage f = solverImage(width);
        MumfordShahSettings tight = settings;
        tight.tolerance = 1e-5;
        tight.maxIterations = 50000;
        const MumfordShahResult reference = solveMumfordShah(f, parameters, tight, &executor);
        for (double tolerance : {3e-2, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4}) {
            MumfordShahSettings run = settings;
            run.tolerance = tolerance;
            const MumfordShahResult result = solveMumfordShah(f, parameters, run, &executor);
            double squares = 0.0, worst = 0.0;
            for (size_t i = 0; i < result.u.values.size(); ++i) {
                const double d = result.u.values[i] - reference.u.values[i];
                squares += d * d;
                worst = std::max(worst, std::abs(d));
            }
            table.row({tolerance, int64_t(result.iterations), result.seconds,
                       std::sqrt(squares / double(std::max<size_t>(1, result.u.values.size()))), worst});
        }
        table.notes.push_back("reference: the same solve to residuals 1e-5 (" + std::to_string(reference.iterations) +
                              " iterations); u in [0, 1], one label step is 1 / L");
        tables.push_back(std::move(table));
    }
    Table table;
    table.id = "solver";
    table.title = "Mumford-Shah solver to tolerance 1e-3 (device method)";
    table.columns = columns;
    parameters.labels = options.solverLabels;
    const ChannelImage f = solverImage(options.solverSize);
    const MumfordShahResult result = solveMumfordShah(f, parameters, settings, &executor);
    table.row(solverRow("default parameters", options.solverSize, parameters.labels, result));
    // The warm frame of the solver: this solve and --repeats - 1 more, medians. The solver
    // enqueues its kernels itself (no Executor loop): its mode is "direct".
    std::vector<double> seconds{result.seconds}, kernelSeconds{result.kernelSeconds};
    for (unsigned r = 1; r < options.repeats; ++r) {
        const MumfordShahResult again = solveMumfordShah(f, parameters, settings, &executor);
        seconds.push_back(again.seconds);
        kernelSeconds.push_back(again.kernelSeconds);
    }
    addFrame(frames, "Mumford-Shah solve at L = " + std::to_string(parameters.labels), "device", "image size",
             double(options.solverSize), median(seconds), median(kernelSeconds), "direct");
    table.notes.push_back("lambda " + std::to_string(parameters.lambda) + ", alpha " + std::to_string(parameters.alpha) +
                          ", nu " + std::to_string(parameters.nu) + ", h = 1 / W; residuals RMS (host/mumford_shah/mumford_shah.h)");
    tables.push_back(std::move(table));
}

}  // namespace

int runDykstraBenchmark(int argc, char **argv) {
    DykstraBenchOptions options;
    CLI::App app("Dykstra projection and Mumford-Shah solver benchmark (thesis 6.4, table 6.6)",
                 argc > 0 ? argv[0] : "bench_dykstra");
    cli::addDeviceOption(app, options.device);
    app.add_flag("--quick", options.quick, "CI-sized: 1000 pixels, L <= 16 (parallel L <= 4), a 64 x 64 solve at 8 labels");
    app.add_option("--pixels", options.pixels, "pixels per projection (default 250000)");
    app.add_option("--cpu-pixels", options.cpuPixels,
                   "cpu method: project only the first N pixels and extrapolate its seconds (default all)");
    app.add_option("--memory-labels", options.memoryLabels,
                   "largest L whose sparse memory the memory table measures on the device (default 64)");
    app.add_option("--max-labels", options.maxLabels, "largest L of the projection table (default 512)");
    app.add_option("--methods", options.methods,
                   "projection methods, comma-separated: cpu, linear, fast (sparse storage), fast-dense, parallel "
                   "(default all)")
        ->delimiter(',');
    app.add_option("--tables", options.tables,
                   "table groups, comma-separated: memory, projection (with speedup and sweeps), accuracy, solver "
                   "(with warm_start and solver_accuracy) (default all)")
        ->delimiter(',');
    app.add_option("--sparse-scratch", options.sparseScratch,
                   "fast (sparse): the sweep's px values and row shifts in local memory where they fit (local, "
                   "default), the shifts in global memory (shifts-global: half the local memory per work-group), "
                   "or both in global memory (global)");
    app.add_option("--repeats", options.repeats, "timed runs per configuration after the warm-up (default 3)");
    app.add_option("--time-limit", options.timeLimit,
                   "seconds a projection may take: a method's larger L are skipped once a run took a quarter "
                   "(default 120)");
    app.add_option("--solver-size", options.solverSize, "solver image width and height (default 512)");
    app.add_option("--solver-labels", options.solverLabels, "solver labels (default 32)");
    return runStandaloneBenchmark(app, argc, argv, "bench_dykstra", options.csv, options.json, [&] {
        if (!options.pixels) options.pixels = options.quick ? 1000 : 250000;
        if (!options.maxLabels) options.maxLabels = options.quick ? 16 : 512;
        if (!options.memoryLabels) options.memoryLabels = options.quick ? 16 : 64;
        for (const std::string &method : options.methods) parseBenchMethod(method);
        parseDykstraScratch(options.sparseScratch);
        for (const std::string &name : options.tables)
            if (name != "memory" && name != "projection" && name != "accuracy" && name != "solver")
                throw InputError("--tables: unknown table group '" + name + "' (use memory, projection, accuracy, solver)");
        if (!options.solverSize) options.solverSize = options.quick ? 64 : 512;
        if (!options.solverLabels) options.solverLabels = options.quick ? 8 : 32;
        if (options.quick) options.repeats = std::min(options.repeats, 1u);
        if (options.repeats < 1) throw InputError("--repeats: must be at least 1");
        if (options.maxLabels < 2 || options.maxLabels > 16384) throw InputError("--max-labels: must be in [2, 16384]");
        if (options.solverSize < 2 || options.solverSize > 16384) throw InputError("--solver-size: must be in [2, 16384]");
        Executor executor(selectDevices(options.device));
        const Metadata metadata = collectMetadata(executor.device(0).device(), options.quick);
        std::printf("Dykstra benchmark on %s (%s, %s build)\n", metadata.device.c_str(), metadata.driver.c_str(),
                    metadata.buildType.c_str());
        std::vector<Table> tables;
        Table frames = framesTable("Dykstra projection over the labels L, one curve per method, and the Mumford-Shah solve");
        const auto wanted = [&](const char *name) {
            return std::find(options.tables.begin(), options.tables.end(), name) != options.tables.end();
        };
        if (wanted("memory")) memoryTable(executor, options, tables);
        if (wanted("projection")) {
            std::vector<int> sweeps;
            size_t sweepLabels = 0;
            projectionTable(executor, options, tables, sweeps, sweepLabels, frames);
            if (!sweeps.empty()) sweepsTable(sweeps, sweepLabels, tables);
        }
        if (wanted("accuracy")) accuracyTable(executor, options, tables);
        if (wanted("solver")) solverTables(executor, options, tables, frames);
        if (!frames.rows.empty()) tables.push_back(std::move(frames));
        for (const Table &table : tables) std::printf("%s\n", table.toText().c_str());
        writeTableFiles(tables, metadata, "dykstra", options.csv, options.json);
        return 0;
    });
}

}  // namespace tierflow::bench

// tierflow_bench_dykstra: this benchmark as a program of its own (tools/CMakeLists.txt defines
// TIERFLOW_BENCH_DYKSTRA_MAIN there only; `tierflow bench` links the function above).
#ifdef TIERFLOW_BENCH_DYKSTRA_MAIN
int main(int argc, char **argv) { return tierflow::bench::runDykstraBenchmark(argc, argv); }
#endif
