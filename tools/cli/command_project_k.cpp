// `tierflow project-k IN.npy --data F.npy --lambda A --nu B [--alpha C] -o OUT.npy [--method M]
//                    [--tolerance E] [--max-sweeps N] [--sweeps-per-package S] [--precision float|double]
//                    [--storage dense|sparse] [--sparse-first-capacity S] [--sparse-growth G]
//                    [--device D] [--stats S.json]`
// Projects each pixel's (L, 3) block of IN (float32 or float64, shape (P, L, 3)) onto the set K of
// host/dykstra/dykstra.h with the data F (shape (P,)); OUT has IN's shape and dtype.

#include <nlohmann/json.hpp>

#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>

#include "dispatcher/executor.h"
#include "host/dykstra/dykstra.h"
#include "host/core/input_error.h"
#include "host/io/npy.h"
#include "host/scene/device_tuning.h"
#include "host/scene/renderer_choice.h"
#include "tools/cli/cli_common.h"

namespace tierflow::cli {

namespace {

namespace fs = std::filesystem;

struct ProjectKOptions {
    fs::path input, data, output, stats;
    double lambda = 0.0, nu = 0.0, alpha = 1.0;
    std::string method = "fast";
    double tolerance = 1e-5;
    int maxSweeps = 10000;
    std::optional<int> sweepsPerPackage;  ///< unset: the device's tuned value
    std::string device;
    std::string precision = "float";
    std::string storage = "sparse";
    size_t sparseFirstCapacity = 32;
    size_t sparseGrowth = 4;
};

int projectK(const ProjectKOptions &options) {
    if (lowercase(options.output.extension().string()) != ".npy")
        throw InputError(options.output.string() + ": the output must be a .npy file");
    DykstraSettings settings;
    settings.method = parseDykstraMethod(options.method);
    settings.tolerance = options.tolerance;
    settings.maxSweeps = options.maxSweeps;
    if (options.precision != "float" && options.precision != "double")
        throw InputError("--precision: expected float or double, got '" + options.precision + "'");
    settings.deviceDouble = options.precision == "double";
    settings.storage = parseDykstraStorage(options.storage);
    settings.sparseFirstCapacity = options.sparseFirstCapacity;
    settings.sparseGrowth = options.sparseGrowth;
    if (!(settings.tolerance >= 0.0)) throw InputError("--tolerance: must be >= 0");
    if (settings.maxSweeps < 1) throw InputError("--max-sweeps: must be at least 1");
    if (options.sweepsPerPackage && *options.sweepsPerPackage < 0)
        throw InputError("--sweeps-per-package: must be >= 0");

    refuseOutputsOverInputs({{"-o", options.output}, {"--stats", options.stats}},
                            {{"the input", options.input}, {"--data", options.data}});
    NpyArray input = readNpy(options.input);
    if (input.shape.size() != 3 || input.shape[2] != 3) {
        std::string shape;
        for (size_t extent : input.shape) shape += (shape.empty() ? "" : ", ") + std::to_string(extent);
        throw InputError(options.input.string() + ": expected shape (P, L, 3), got (" + shape + ")");
    }
    if (input.shape[0] == 0) throw InputError(options.input.string() + ": P = 0 pixels");
    if (input.shape[1] == 0) throw InputError(options.input.string() + ": L = 0 labels");
    NpyArray data = readNpy(options.data);
    if (data.shape.size() != 1 || data.shape[0] != input.shape[0])
        throw InputError(options.data.string() + ": expected shape (" + std::to_string(input.shape[0]) +
                         ",), one value per pixel of " + options.input.string());

    KSet set;
    set.labels = input.shape[1];
    set.lambda = options.lambda;
    set.nu = options.nu;
    set.alpha = options.alpha;
    set.validate();

    std::unique_ptr<Executor> executor;
    std::vector<std::string> deviceNames;
    if (settings.method != DykstraMethod::Cpu) {
        const std::vector<Device> devices = selectDevices(options.device);
        applyDykstraTuning(tuningFor(devices.front()), settings, options.sweepsPerPackage);
        executor = std::make_unique<Executor>(devices);
        deviceNames.push_back(executor->device(0).caps().name);
    } else if (options.sweepsPerPackage) {
        settings.sweepsPerPackage = *options.sweepsPerPackage;
    }
    std::vector<double> x = std::move(input.values);
    ProjectionStatistics stats = projectOntoK(x, data.values, set, settings, executor.get());

    // The statistics are renamed into place before the result: a run that fails writing either
    // leaves neither.
    OutputBatch outputs;
    if (!options.stats.empty()) {
        nlohmann::json json = {
            {"input", options.input.string()},
            {"data", options.data.string()},
            {"output", options.output.string()},
            {"method", std::string(to_string(settings.method))},
            {"executor_mode", settings.method == DykstraMethod::Cpu ? "host"
                              : stats.chunks                        ? stats.dispatcher.executorMode
                                                                    : "direct"},
            {"pixels", input.shape[0]},
            {"labels", set.labels},
            {"lambda", set.lambda},
            {"nu", set.nu},
            {"alpha", set.alpha},
            {"tolerance", settings.tolerance},
            {"max_sweeps", settings.maxSweeps},
            {"sweeps_per_package", settings.sweepsPerPackage},
            {"precision", settings.method == DykstraMethod::Cpu || settings.deviceDouble ? "double" : "float"},
            {"storage", settings.method == DykstraMethod::Fast ? std::string(to_string(settings.storage)) : "dense"},
            {"sparse_first_capacity", settings.sparseFirstCapacity},
            {"sparse_growth", settings.sparseGrowth},
            {"projection", nlohmann::json::parse(stats.toJson())},
        };
        createParentFolder(options.stats);
        writeTextAtomically(options.stats, json.dump(2) + "\n", "statistics", &outputs);
    }
    createParentFolder(options.output);
    writeNpy(options.output, input.shape, x, input.type, &outputs);
    outputs.commit();
    size_t unconverged = 0;
    for (uint8_t flag : stats.converged) unconverged += flag ? 0 : 1;
    char line[256];
    std::snprintf(line, sizeof line, "in %.3f s on %s (max violation %.3g, duality gap %.3g, %zu unconverged)",
                  stats.seconds, stats.device.c_str(), stats.maxViolation, stats.gap, unconverged);
    std::cout << "wrote " << options.output.string() << " (" << input.shape[0] << " pixels x " << set.labels
              << " labels) " << line << '\n';
    return 0;
}

}  // namespace

Command addProjectKCommand(CLI::App &app) {
    return addSubcommand<ProjectKOptions>(
        app, "project-k", "Project (P, L, 3) points onto the Mumford-Shah set K (Dykstra)",
        [](CLI::App &sub, ProjectKOptions &options) {
            sub.add_option("input", options.input, "Points to project: .npy of shape (P, L, 3), float32 or float64")
                ->required();
            sub.add_option("--data", options.data, "Data values f: .npy of shape (P,)")->required();
            sub.add_option("--lambda", options.lambda, "Data weight lambda > 0")->required();
            sub.add_option("--nu", options.nu, "Jump penalty nu > 0")->required();
            sub.add_option("--alpha", options.alpha, "Smoothness weight alpha > 0 (default 1)");
            sub.add_option("-o,--output", options.output, "Projected points (.npy, the input's shape and dtype)")
                ->required();
            sub.add_option("--method", options.method,
                            "cpu (double, host), linear (thesis form), parallel (thesis 5.3: a work-group per pixel), "
                            "fast (default)");
            sub.add_option("--tolerance", options.tolerance,
                            "Stop a pixel when the sweep's increment change is at most E (1 + |x0|) (default 1e-5)");
            sub.add_option("--max-sweeps", options.maxSweeps, "Sweeps per pixel at most (default 10000)");
            sub.add_option("--sweeps-per-package", options.sweepsPerPackage,
                            "Device methods: sweeps before an unconverged pixel is re-emitted; 0: one launch "
                            "(default: the device's tuned value, 32 without a table)");
            sub.add_option("--precision", options.precision,
                            "Device methods: float (default) or double (needs cl_khr_fp64); cpu is always double");
            sub.add_option("--storage", options.storage,
                            "fast: sparse (default: per pixel only the range sets with a non-zero increment, in tiers "
                            "of 32, 128, ... slots) or dense (every set)");
            sub.add_option("--sparse-first-capacity", options.sparseFirstCapacity,
                            "fast, sparse: slots per pixel of the first tier (default 32)")
                ->check(nonNegativeCount());
            sub.add_option("--sparse-growth", options.sparseGrowth,
                            "fast, sparse: each further tier has G times the slots, up to every set (default 4)")
                ->check(nonNegativeCount());
            addDeviceOption(sub, options.device);
            sub.add_option("--stats", options.stats, "Write statistics as JSON");
        },
        cli::projectK);
}

}  // namespace tierflow::cli
