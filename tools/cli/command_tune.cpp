// `tierflow tune [--device D] [--quick] [-o FILE] [--data DIR] [--scene FILE] [--budget-scene FILE]...`
// Measures the candidates of every tuning key (host/scene/device_tuning.h) on one device with short
// runs of the real kernels through the library, one key at a time with the others at their
// current values, and writes the fastest of each into the device's entry of the tuning table
// (FILE, default: the table folder's <device-name>.json). Timings are medians of repeated runs
// after a warm-up run. With --budget-scene it measures those scenes' budget curves instead
// (host/scene/budget_curves.h) and writes them beside the table, for budgeted frames to choose from.

#include <cctype>
#include <cstdio>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <random>

#include "dispatcher/executor.h"
#include "host/scene/device_tuning.h"
#include "host/dykstra/dykstra.h"
#include "host/illumination/illumination.h"
#include "host/core/input_error.h"
#include "host/pbvr/pbvr.h"
#include "host/raycast/raycaster.h"
#include "host/scene/budget_curves.h"
#include "host/scene/frame_budget.h"
#include "host/scene/scene.h"
#include "host/scene/scene_renderer.h"
#include "tools/bench/bench_dispatcher.h"
#include "tools/bench/bench_report.h"
#include "tools/cli/cli_common.h"

namespace tierflow::cli {

namespace {

namespace fs = std::filesystem;

struct TuneOptions {
    std::string device;
    bool quick = false;
    fs::path output;
    fs::path data;
    fs::path scene;
    std::vector<fs::path> budgetScenes;
};

/// The file a tune writes by default: beside the table that runs read.
fs::path defaultOutput(const std::string &deviceName, const fs::path &dataFolder) {
    std::optional<fs::path> location = tuningTableLocation();
    std::error_code error;
    if (location && !fs::is_directory(*location, error)) return *location;  // TIERFLOW_TUNING names one file
    fs::path folder = location ? *location : dataFolder / "tuning";
    return folder / tuningFileNameFor(deviceName);
}

struct Candidate {
    int64_t value;
    double seconds;
};

/// One key's measurement: the time per candidate and the winner. Candidates a device cannot
/// run (a work-group larger than it allows) are left out before measuring.
struct KeyResult {
    std::string key;
    std::vector<Candidate> candidates;
    int64_t best = 0;
    std::string workload;
};

/// Times every candidate; one that fails (a work-group the kernel cannot have on this device,
/// an allocation too large) is reported and left out. No candidate running is an error.
KeyResult measure(const std::string &key, const std::string &workload, const std::vector<int64_t> &values,
                  const std::function<double(int64_t)> &secondsFor) {
    KeyResult result{key, {}, 0, workload};
    double bestSeconds = std::numeric_limits<double>::infinity();
    std::string failures;
    for (int64_t value : values) {
        try {
            const double seconds = secondsFor(value);
            result.candidates.push_back({value, seconds});
            if (seconds < bestSeconds) bestSeconds = seconds, result.best = value;
        } catch (const std::exception &problem) {
            std::string message = problem.what();
            failures += " " + std::to_string(value) + ":failed(" + message.substr(0, message.find('\n')) + ")";
        }
    }
    std::printf("  %-34s", key.c_str());
    for (const Candidate &candidate : result.candidates)
        std::printf(" %lld:%.3gms", (long long)candidate.value, candidate.seconds * 1e3);
    std::printf("%s", failures.c_str());
    if (result.candidates.empty()) {
        std::printf("\n");
        throw std::runtime_error(key + ": no candidate ran on this device");
    }
    std::printf("  -> %lld  (%s)\n", (long long)result.best, workload.c_str());
    std::fflush(stdout);
    return result;
}

/// `--budget-scene`: the budget curves of the scenes (host/scene/budget_curves.h), each measured
/// as a first budgeted frame would measure it, written beside the tuning table.
int tuneBudgetCurves(const TuneOptions &options) {
    const fs::path data = resolveDataFolder(options.data);
    const std::vector<Device> devices = selectDevices(options.device);
    ExecutorOptions executorOptions;
    applyTuning(tuningFor(devices.front()), executorOptions);
    Executor executor(devices, executorOptions);
    const std::string &name = devices.front().caps.name;
    std::optional<fs::path> location = tuningTableLocation();
    const fs::path output = !options.output.empty()
                                ? options.output
                                : BudgetCurveTable::folderFor(location ? *location : data / "tuning") /
                                      tuningFileNameFor(name);
    if (lowercase(output.extension().string()) != ".json")
        throw InputError(output.string() + ": budget curves are written as .json");
    for (const fs::path &file : options.budgetScenes) {
        const Scene scene = loadScene(file);
        SceneRenderer renderer(executor, scene);
        BudgetedRenderer budgeted(renderer);
        std::printf("budget curve of %s on %s (%s):\n", file.string().c_str(), name.c_str(),
                    budgetCurveKey(scene).c_str());
        std::fflush(stdout);
        budgeted.measure(scene);
        for (const CurvePoint &point : budgeted.curve())
            std::printf("  %-58s %9.2f ms  RMSE %.3g\n", point.level.describe().c_str(), point.seconds * 1e3, point.rmse);
        createParentFolder(output);
        BudgetCurveTable::write(output, name, budgeted.curveKey(), budgeted.curve());
        std::printf("wrote %s: curve \"%s\" (%zu points)\n", output.string().c_str(), budgeted.curveKey().c_str(),
                    budgeted.curve().size());
    }
    return 0;
}

int tune(const TuneOptions &options) {
    if (!options.budgetScenes.empty()) return tuneBudgetCurves(options);
    const fs::path data = resolveDataFolder(options.data);
    const fs::path volumeScene = options.scene.empty() ? data / "scenes" / "default.json" : options.scene;
    const fs::path meshScene = data / "scenes" / "pbvr-graded.json";
    std::error_code error;
    for (const fs::path &scene : {volumeScene, meshScene})
        if (!fs::is_regular_file(scene, error))
            throw InputError(scene.string() + ": scene not found (use --data or TIERFLOW_DATA)");

    const Device device = selectDevices(options.device).front();
    // The current values (this device's entry, if any): keys not measured better stay as they are.
    const DeviceTuning current = tuningFor(device);
    const fs::path output = options.output.empty() ? defaultOutput(device.caps.name, data) : options.output;
    if (lowercase(output.extension().string()) != ".json")
        throw InputError(output.string() + ": the tuning table is written as .json");
    const unsigned repeats = options.quick ? 1 : 5;
    std::printf("tuning %s (%s)%s; candidates: median ms per run of %u after a warm-up\n", device.caps.name.c_str(),
                device.caps.driverVersion.c_str(), options.quick ? ", quick" : "", repeats);

    std::vector<KeyResult> results;
    auto limitToDevice = [&](std::vector<int64_t> values) {
        std::vector<int64_t> fitting;
        for (int64_t value : values)
            if (size_t(value) <= device.caps.maxWorkGroupSize) fitting.push_back(value);
        return fitting;
    };

    {  // The dispatcher: a chain of generations, one package each.
        const unsigned generations = options.quick ? 50 : 2000;
        results.push_back(measure(tuning_keys::kPipelineDepth, "chain of " + std::to_string(generations) + " generations",
                                  options.quick ? std::vector<int64_t>{1, 4} : std::vector<int64_t>{1, 2, 4, 8, 16},
                                  [&](int64_t depth) {
                                      return bench::chainSecondsPerGeneration(device, size_t(depth), generations, repeats) *
                                             generations;
                                  }));
    }

    Executor executor({device});
    {  // The local ray caster on the default scene.
        Scene scene = loadScene(volumeScene);
        Volume volume = loadSceneVolume(scene);
        TransferFunction transferFunction = loadSceneTransferFunction(scene);
        const int size = options.quick ? 48 : 512;
        RaycastSettings base = raycastSettingsFromScene(scene);
        applyTuning(current, base);
        base.width = base.height = size;
        const std::string workload = volumeScene.filename().string() + ", " + std::to_string(size) + "^2";
        {
            Raycaster raycaster(executor, volume, transferFunction);
            auto time = [&](RaycastSettings settings) {
                return bench::timeRepeated(repeats, [&] {
                           RunReport report;
                           raycaster.render(settings, &report);
                           return report;
                       })
                    .wallSeconds;
            };
            std::vector<int64_t> tiles =
                limitToDevice(options.quick ? std::vector<int64_t>{4, 8} : std::vector<int64_t>{4, 8, 12, 16, 32});
            // A tile is a work-group of tile^2 work-items.
            std::vector<int64_t> fittingTiles;
            for (int64_t tile : tiles)
                if (size_t(tile * tile) <= device.caps.maxWorkGroupSize) fittingTiles.push_back(tile);
            results.push_back(measure(tuning_keys::kRaycastTileSize, workload + ", tiles", fittingTiles, [&](int64_t tile) {
                RaycastSettings settings = base;
                settings.layout = PackageLayout::Tiles;
                settings.tileSize = int(tile);
                return time(settings);
            }));
            results.push_back(measure(tuning_keys::kRaycastCachedGradients, workload + ", tiles, shaded", {0, 1},
                                      [&](int64_t cached) {
                                          RaycastSettings settings = base;
                                          settings.layout = PackageLayout::Tiles;
                                          settings.shading.enabled = true;
                                          settings.gradients = cached ? GradientMode::Cached : GradientMode::PerSample;
                                          return time(settings);
                                      }));
            results.push_back(measure(tuning_keys::kRaycastPacketWidth, workload + ", tiles, buffer sampling",
                                      options.quick ? std::vector<int64_t>{1, 8} : std::vector<int64_t>{1, 4, 8, 16},
                                      [&](int64_t packet) {
                                          RaycastSettings settings = base;
                                          settings.layout = PackageLayout::Tiles;
                                          settings.sampling = VolumeSampling::Buffer;
                                          settings.packetWidth = int(packet);
                                          return time(settings);
                                      }));
            results.push_back(measure(tuning_keys::kRaycastSamplesPerPackage, workload + ", rays",
                                      options.quick ? std::vector<int64_t>{32, 128} : std::vector<int64_t>{16, 32, 64, 128, 256, 1024},
                                      [&](int64_t samples) {
                                          RaycastSettings settings = base;
                                          settings.layout = PackageLayout::Rays;
                                          settings.samplesPerPackage = int(samples);
                                          return time(settings);
                                      }));
        }
        {  // Global illumination, packages method.
            GlobalIlluminator illuminator(executor, volume, transferFunction);
            const int giSize = options.quick ? 32 : 256;
            RaycastSettings settings = base;
            settings.width = settings.height = giSize;
            GlobalIlluminationSettings global = globalIlluminationSettingsFromScene(scene);
            global.method = IlluminationMethod::Packages;
            applyTuning(current, global);
            auto time = [&](const GlobalIlluminationSettings &candidate) {
                return bench::timeRepeated(repeats, [&] {
                           RunReport report;
                           illuminator.render(settings, candidate, &report);
                           return report;
                       })
                    .wallSeconds;
            };
            const std::string giWorkload = volumeScene.filename().string() + ", global, " + std::to_string(giSize) + "^2";
            KeyResult pixels = measure(tuning_keys::kIlluminationPixelsPerPackage, giWorkload,
                                       options.quick ? std::vector<int64_t>{4, 16} : std::vector<int64_t>{2, 4, 8, 16, 32, 64},
                                       [&](int64_t value) {
                                           GlobalIlluminationSettings candidate = global;
                                           candidate.pixelsPerPackage = int(value);
                                           return time(candidate);
                                       });
            global.pixelsPerPackage = int(pixels.best);
            results.push_back(pixels);
            results.push_back(measure(tuning_keys::kIlluminationGroupSize, giWorkload,
                                      limitToDevice(options.quick ? std::vector<int64_t>{1, 64}
                                                                  : std::vector<int64_t>{1, 32, 64, 128, 256}),
                                      [&](int64_t value) {
                                          GlobalIlluminationSettings candidate = global;
                                          candidate.groupSize = int(value);
                                          return time(candidate);
                                      }));
        }
    }
    {  // PBVR, chunks regrouping, on the shipped graded mesh.
        Scene scene = loadScene(meshScene, options.quick ? std::vector<std::string>{"mesh.cells=6"} : std::vector<std::string>{});
        TetraMesh mesh = loadSceneMesh(scene);
        TransferFunction transferFunction = loadSceneTransferFunction(scene);
        PbvrRenderer renderer(executor, mesh, transferFunction);
        PbvrSettings settings = scene.pbvr;
        settings.regrouping = PbvrRegrouping::Chunks;
        settings.repetitions = 1;
        if (options.quick) {
            settings.width = settings.height = 32;
            settings.particleBudget = 2e4;
        }
        const std::string workload = "graded mesh, " + std::to_string(mesh.cellCount()) + " cells, " +
                                     std::to_string(int64_t(settings.particleBudget)) + " particles";
        results.push_back(measure(tuning_keys::kPbvrChunkParticles, workload,
                                  options.quick ? std::vector<int64_t>{64, 1024}
                                                : std::vector<int64_t>{32, 64, 128, 256, 512, 1024, 4096},
                                  [&](int64_t chunk) {
                                      PbvrSettings candidate = settings;
                                      candidate.chunkParticles = uint32_t(chunk);
                                      return bench::timeRepeated(repeats, [&] {
                                                 RunReport report;
                                                 renderer.render(candidate, &report);
                                                 return report;
                                             })
                                          .wallSeconds;
                                  }));
    }
    {  // Dykstra, fast method, random points about K (fixed seed).
        KSet set;
        set.labels = options.quick ? 4 : 16;
        set.lambda = 0.5;
        set.nu = 0.2;
        const size_t pixels = options.quick ? 256 : 16384;
        std::mt19937_64 random(7);
        std::normal_distribution<double> normal(0.0, 1.0);
        std::uniform_real_distribution<double> uniform(0.0, 1.0);
        std::vector<double> points(pixels * set.labels * 3), values(pixels);
        for (double &value : points) value = normal(random);
        for (double &value : values) value = uniform(random);
        DykstraSettings settings;
        settings.method = DykstraMethod::Fast;
        settings.maxSweeps = options.quick ? 200 : 2000;
        results.push_back(measure(tuning_keys::kDykstraSweepsPerPackage,
                                  std::to_string(pixels) + " pixels x " + std::to_string(set.labels) + " labels",
                                  options.quick ? std::vector<int64_t>{8, 32} : std::vector<int64_t>{4, 8, 16, 32, 64, 128},
                                  [&](int64_t sweeps) {
                                      DykstraSettings candidate = settings;
                                      candidate.sweepsPerPackage = int(sweeps);
                                      std::vector<double> x = points;
                                      projectOntoK(x, values, set, candidate, &executor);  // warm-up
                                      std::vector<double> samples;
                                      for (unsigned r = 0; r < repeats; ++r) {
                                          x = points;
                                          samples.push_back(projectOntoK(x, values, set, candidate, &executor).seconds);
                                      }
                                      return bench::median(samples);
                                  }));
    }

    std::map<std::string, int64_t> values;
    for (const KeyResult &result : results) values[result.key] = result.best;
    createParentFolder(output);
    try {
        TuningTable(allTuningKeys()).writeDeviceEntry(output, device.caps.name, values);
    } catch (const TuningError &problem) {
        throw InputError(problem.what());
    }
    std::printf("wrote %s: entry \"%s\" (%zu keys)\n", output.string().c_str(), device.caps.name.c_str(), values.size());
    return 0;
}

}  // namespace

Command addTuneCommand(CLI::App &app) {
    return addSubcommand<TuneOptions>(
        app, "tune", "Measure the tuning keys on one device and write its tuning-table entry",
        [](CLI::App &sub, TuneOptions &options) {
            sub.add_flag("--quick", options.quick, "Two candidates per key on tiny inputs (for tests)");
            sub.add_option("-o,--output", options.output,
                            "Tuning table to write or update (.json; default: <table folder>/<device-name>.json)");
            sub.add_option("--data", options.data, "tierflow data folder (default TIERFLOW_DATA, else the source tree's)");
            sub.add_option("--scene", options.scene, "Volume scene for the ray-casting keys (default: scenes/default.json)");
            sub.add_option("--budget-scene", options.budgetScenes,
                           "Measure this scene's budget curve instead of the tuning keys and keep it beside the table "
                           "(<table folder>/budget-curves/<device-name>.json, or -o); repeatable")
                ->check(CLI::ExistingFile);
            addDeviceOption(sub, options.device);
        },
        cli::tune);
}

}  // namespace tierflow::cli
