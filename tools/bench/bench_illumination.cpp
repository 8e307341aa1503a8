// The global illumination benchmark: time per frame of the packages and sweep methods over image
// widths and heights (the shape of thesis tables 6.1 and 6.2), their ratio per cell, the share of
// the packages frame spent outside kernels (dispatch), and the largest difference between the two
// images; or, with --accuracy, time and error over step size, shadow-array resolution and fragment
// merging.
//
//   tierflow_bench_illumination [--device D] [--dataset dragon|brainsmall|t1]
//                               [--volume FILE --transfer-function TF.json] [--sizes 64,128,256]
//                               [--repeats R] [--step S] [--pixels-per-package P] [--light x,y,z]
//                               [--suite sizes|accuracy|all] [--accuracy] [--quick] [--csv FILE]
//                               [--json FILE]
//
// Datasets: dragon (default) the generated 64^3 stand-in of the thesis' dragon
// (host/core/procedural_volume.h); brainsmall data/volumes/brainsmall.den (VolPack's 128x128x84 MRI
// head) and t1 data/volumes/KmeansTest_T1UCharRaw.nii.gz, both with
// data/transfer-functions/mri-head.json; --volume and --transfer-function name any other pair.
// Data come from TIERFLOW_DATA, else the source tree's data/.
//
// Camera on +z at 60 degrees vertical field of view (thesis 6.2.2), the light straight down (the
// thesis' vertical light, the sweep's best case) unless --light. Every cell: one warm-up frame
// (kernel builds, allocations), then --repeats frames; medians of the host time around the frame
// and of the kernel time from its profiling events (the RunReport's device seconds; host time
// where the device reports none). Dispatch share: (host - kernel) / host of the packages frame.
//
// --quick (the form `tierflow bench --quick` runs): images 32 and 64, one timed frame, both tables,
// the accuracy table over steps 2, 1, 0.5 and one coarser resolution and one merge.
//
// --suite accuracy (or --accuracy), at the first --sizes entry: per step size (shadow resolution 1, no merging), then per
// shadow resolution and per merge at --step: the time per frame and the error (RMSE and PSNR of
// premultiplied RGBA) of each method against a step-0.0625 frame of the same method (full
// resolution, no merging), and the RMSE between the two methods.
//
// --csv writes every table to one file (each headed by its "# table:" and metadata lines: device,
// driver, build type, ...), --json one document with the metadata and all tables.

#include "tools/bench/bench_illumination.h"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <variant>
#include <vector>

#include "dispatcher/executor.h"
#include "host/illumination/illumination.h"
#include "host/core/image.h"
#include "host/core/input_error.h"
#include "host/core/procedural_volume.h"
#include "host/raycast/raycaster.h"
#include "host/core/transfer_function.h"
#include "host/io/volume_io.h"
#include "host/scene/device_tuning.h"
#include "tools/bench/bench_report.h"
#include "tools/cli/cli_common.h"

namespace tierflow::bench {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct IlluminationBenchOptions {
    std::string device;
    std::string dataset = "dragon";
    fs::path volume, transferFunction;
    std::vector<int> sizes{64, 128, 256, 512, 1024};
    unsigned repeats = 3;
    double step = 0.5;
    int pixelsPerPackage = 8;
    int groupSize = 0;  ///< 0: the device's tuned value (1 on CPU drivers, 64 by default)
    std::vector<double> light{0.0, -1.0, 0.0};
    std::string suite = "sizes";
    bool quick = false;
    fs::path csv, json;
};

/// Peak signal-to-noise ratio for values in [0, 1]; a large finite value for identical images
/// (JSON has no infinity).
double psnr(double rmse) { return rmse > 0.0 ? -20.0 * std::log10(rmse) : 999.0; }

struct FrameTiming {
    double hostSeconds = 0.0;
    double kernelSeconds = 0.0;  ///< profiling events; hostSeconds where there are none
    double dispatchShare = 0.0;  ///< (host - kernel) / host
    size_t generations = 0;
    std::string executorMode;
    RgbaImage image;
};

FrameTiming timeFrames(GlobalIlluminator &illuminator, const RaycastSettings &settings,
                       const GlobalIlluminationSettings &global, unsigned repeats) {
    FrameTiming timing;
    RunReport report;
    timing.image = illuminator.render(settings, global, &report);  // warm-up: builds, allocations
    std::vector<double> host, kernel;
    for (unsigned r = 0; r < repeats; ++r) {
        const Clock::time_point start = Clock::now();
        illuminator.render(settings, global, &report);
        const double wall = std::chrono::duration<double>(Clock::now() - start).count();
        host.push_back(wall);
        kernel.push_back(report.deviceSeconds > 0.0 ? report.deviceSeconds : wall);
        timing.generations = report.generations;
        timing.executorMode = report.executorMode;
    }
    timing.hostSeconds = median(host);
    timing.kernelSeconds = median(kernel);
    timing.dispatchShare =
        timing.hostSeconds > 0.0 ? std::max(0.0, timing.hostSeconds - timing.kernelSeconds) / timing.hostSeconds : 0.0;
    return timing;
}

struct Dataset {
    Volume volume;
    TransferFunction transferFunction;
    std::string name;
};

Dataset loadDataset(const IlluminationBenchOptions &options) {
    Dataset dataset;
    if (!options.volume.empty()) {
        if (options.transferFunction.empty()) throw InputError("--volume needs --transfer-function");
        dataset.volume = readVolume(options.volume);
        dataset.transferFunction = readTransferFunction(options.transferFunction);
        dataset.name = options.volume.filename().string();
        return dataset;
    }
    dataset.name = options.dataset;
    if (options.dataset == "dragon") {
        dataset.volume = dragonStandIn(64);
        TransferFunction &tf = dataset.transferFunction;
        tf.color = {{0.0, glm::dvec3(0.9, 0.8, 0.6)}, {1.0, glm::dvec3(0.8, 0.3, 0.2)}};
        tf.opacity = {{0.0, 0.0}, {0.1, 0.0}, {0.3, 0.8}, {1.0, 1.0}};
        tf.unitDistance = 0.05;
        tf.name = "dragon";
        return dataset;
    }
    const fs::path data = cli::resolveDataFolder();
    const fs::path file = options.dataset == "brainsmall" ? data / "volumes" / "brainsmall.den"
                                                          : data / "volumes" / "KmeansTest_T1UCharRaw.nii.gz";
    if (!fs::exists(file))
        throw InputError("--dataset " + options.dataset + ": " + file.string() +
                         " is missing (data/fetch-volumes.sh copies it from its Debian package)");
    dataset.volume = readVolume(file);
    dataset.transferFunction = readTransferFunction(data / "transfer-functions" / "mri-head.json");
    return dataset;
}

/// The thesis' set-up: camera on +z, 60 degrees, framing the whole volume; one light.
RaycastSettings benchSettings(const Volume &volume, const IlluminationBenchOptions &options) {
    const glm::dvec3 centre = 0.5 * (volume.worldMin() + volume.worldMax());
    const double radius = 0.5 * glm::length(volume.worldMax() - volume.worldMin());
    RaycastSettings settings;
    settings.camera.fovYDegrees = 60.0;
    settings.camera.eye = centre + glm::dvec3(0.0, 0.0, 1.1 * radius / std::sin(glm::radians(30.0)));
    settings.camera.target = centre;
    settings.stepVoxels = options.step;
    DirectionalLight key;
    key.direction = glm::normalize(glm::dvec3(options.light[0], options.light[1], options.light[2]));
    settings.lights = {key};
    return settings;
}

/// Thesis tables 6.1 and 6.2: rows are image heights (scan-line advances for light from above),
/// columns widths (fragments); one table row per cell here, the grids printed beside.
Table sizeTable(GlobalIlluminator &illuminator, RaycastSettings settings, const IlluminationBenchOptions &options,
                const std::string &datasetName, Table &frames) {
    Table table;
    table.id = "sizes";
    table.title = "Time per frame over image width (fragments) and height (scan-line advances), " + datasetName +
                  " (thesis tables 6.1, 6.2)";
    table.columns = {"width",         "height",         "packages host ms", "packages kernel ms",
                     "sweep host ms", "sweep kernel ms", "sweep/packages",  "packages dispatch share",
                     "packages generations", "sweep generations", "max |packages - sweep|"};
    struct Cell {
        double packages, sweep, ratio, share;
    };
    std::vector<std::vector<Cell>> grid;
    GlobalIlluminationSettings packages;
    packages.pixelsPerPackage = options.pixelsPerPackage;
    packages.groupSize = options.groupSize;
    GlobalIlluminationSettings sweep = packages;
    sweep.method = IlluminationMethod::Sweep;
    for (int height : options.sizes) {
        grid.emplace_back();
        for (int width : options.sizes) {
            settings.width = width;
            settings.height = height;
            const FrameTiming p = timeFrames(illuminator, settings, packages, options.repeats);
            const FrameTiming s = timeFrames(illuminator, settings, sweep, options.repeats);
            table.row({int64_t(width), int64_t(height), 1e3 * p.hostSeconds, 1e3 * p.kernelSeconds, 1e3 * s.hostSeconds,
                       1e3 * s.kernelSeconds, s.hostSeconds / p.hostSeconds, p.dispatchShare, int64_t(p.generations),
                       int64_t(s.generations), imageDifference(p.image, s.image).maxAbs});
            if (width == height) {  // the square images: one curve per method over the image size
                const std::string work = "global illumination (" + datasetName + ")";
                addFrame(frames, work, "packages", "image size", width, p.hostSeconds, p.kernelSeconds, p.executorMode);
                addFrame(frames, work, "sweep", "image size", width, s.hostSeconds, s.kernelSeconds, s.executorMode);
            }
            grid.back().push_back({1e3 * p.hostSeconds, 1e3 * s.hostSeconds, s.hostSeconds / p.hostSeconds,
                                   p.dispatchShare});
            std::fprintf(stderr, "\r%dx%d done   ", width, height);
        }
    }
    std::fprintf(stderr, "\r");
    // The thesis' layout: one grid per method (host ms), and the ratio per cell.
    auto printGrid = [&](const char *title, auto value, const char *format) {
        std::printf("%s\n%6s", title, "h\\w");
        for (int w : options.sizes) std::printf(" %10d", w);
        std::printf("\n");
        for (size_t r = 0; r < grid.size(); ++r) {
            std::printf("%6d", options.sizes[r]);
            for (const Cell &cell : grid[r]) std::printf(format, value(cell));
            std::printf("\n");
        }
    };
    printGrid("packages, ms per frame", [](const Cell &c) { return c.packages; }, " %10.1f");
    printGrid("sweep, ms per frame", [](const Cell &c) { return c.sweep; }, " %10.1f");
    printGrid("sweep / packages", [](const Cell &c) { return c.ratio; }, " %9.2fx");
    printGrid("packages dispatch share", [](const Cell &c) { return 100.0 * c.share; }, " %9.1f%%");
    table.notes.push_back("medians of " + std::to_string(options.repeats) + " frames after one warm-up; step " +
                          std::to_string(options.step) + " voxels, pixels per package " +
                          std::to_string(options.pixelsPerPackage) + ", group size " +
                          std::to_string(options.groupSize));
    return table;
}

/// Speed for accuracy: step size, shadow resolution and fragment merging against a fine step.
Table accuracyTable(GlobalIlluminator &illuminator, RaycastSettings settings, const IlluminationBenchOptions &options,
                    const std::string &datasetName) {
    settings.width = settings.height = options.sizes.front();
    Table table;
    table.id = "accuracy";
    table.title = "Time and error over step, shadow resolution and merged fragments, " + datasetName + ", " +
                  std::to_string(settings.width) + "x" + std::to_string(settings.height);
    table.columns = {"step",          "shadow resolution", "merge fragments", "packages ms", "packages RMSE",
                     "packages PSNR", "sweep ms",          "sweep RMSE",      "sweep PSNR",  "RMSE packages vs sweep",
                     "packages kernel ms", "sweep kernel ms"};
    GlobalIlluminationSettings packages;
    packages.pixelsPerPackage = options.pixelsPerPackage;
    packages.groupSize = options.groupSize;
    GlobalIlluminationSettings sweep = packages;
    sweep.method = IlluminationMethod::Sweep;
    constexpr double fineStep = 0.0625;
    settings.stepVoxels = fineStep;
    const RgbaImage finePackages = illuminator.render(settings, packages);
    const RgbaImage fineSweep = illuminator.render(settings, sweep);
    struct Variant {
        double step;
        int samplesPerBin, fragmentsPerArray;
    };
    std::vector<Variant> variants;
    if (options.quick) {  // each merge is a kernel variant to build: the fewest that show each axis
        for (double step : {2.0, 1.0, 0.5}) variants.push_back({step, 1, 1});
        variants.push_back({options.step, 2, 1});
        variants.push_back({options.step, 1, 2});
    } else {
        for (double step : {4.0, 2.0, 1.0, 0.5, 0.25, 0.125}) variants.push_back({step, 1, 1});
        for (int samples : {2, 4, 8}) variants.push_back({options.step, samples, 1});
        for (int fragments : {2, 4}) variants.push_back({options.step, 1, fragments});
        variants.push_back({options.step, 2, 2});
    }
    for (const Variant &variant : variants) {
        settings.stepVoxels = variant.step;
        packages.samplesPerBin = sweep.samplesPerBin = variant.samplesPerBin;
        packages.fragmentsPerArray = sweep.fragmentsPerArray = variant.fragmentsPerArray;
        const FrameTiming p = timeFrames(illuminator, settings, packages, options.repeats);
        const FrameTiming s = timeFrames(illuminator, settings, sweep, options.repeats);
        const double errorPackages = imageDifference(p.image, finePackages).rms,
                     errorSweep = imageDifference(s.image, fineSweep).rms;
        table.row({variant.step, 1.0 / variant.samplesPerBin, int64_t(variant.fragmentsPerArray), 1e3 * p.hostSeconds,
                   errorPackages, psnr(errorPackages), 1e3 * s.hostSeconds, errorSweep, psnr(errorSweep),
                   imageDifference(p.image, s.image).rms, 1e3 * p.kernelSeconds, 1e3 * s.kernelSeconds});
    }
    table.notes.push_back("reference: step " + std::to_string(fineStep) +
                          " voxels of the same method, shadow resolution 1, no merging; ms: median host time of " +
                          std::to_string(options.repeats) + " frames after one warm-up");
    return table;
}

}  // namespace

int runIlluminationBenchmark(int argc, char **argv) {
    IlluminationBenchOptions options;
    CLI::App app("Global illumination benchmark: packages vs sweep (thesis tables 6.1, 6.2) and speed for accuracy",
                 argc > 0 ? argv[0] : "bench_illumination");
    cli::addDeviceOption(app, options.device);
    app.add_option("--dataset", options.dataset, "dragon (default, generated), brainsmall or t1")
        ->check(CLI::IsMember({"dragon", "brainsmall", "t1"}));
    app.add_option("--volume", options.volume, "a volume file instead of --dataset (needs --transfer-function)");
    app.add_option("--transfer-function", options.transferFunction, "the transfer function of --volume");
    app.add_option("--sizes", options.sizes, "image widths and heights, comma-separated (default 64..1024)")
        ->delimiter(',');
    app.add_option("--repeats", options.repeats, "timed frames per cell after the warm-up (default 3)");
    app.add_option("--step", options.step, "sampling step in voxels (default 0.5)");
    app.add_option("--pixels-per-package", options.pixelsPerPackage, "packages method (default 8)");
    app.add_option("--group-size", options.groupSize,
                   "packages method: work-items per package, 1 or a power of two >= 32 (default: the device's tuning table)");
    app.add_option("--light", options.light, "light direction x,y,z (default 0,-1,0: from above)")
        ->delimiter(',')
        ->expected(3);
    app.add_option("--suite", options.suite, "sizes (default: the thesis tables), accuracy or all")
        ->check(CLI::IsMember({"sizes", "accuracy", "all"}));
    app.add_flag_callback("--accuracy", [&] { options.suite = "accuracy"; }, "the same as --suite accuracy");
    app.add_flag("--quick", options.quick, "CI-sized: images 32 and 64, one timed frame, both tables");
    return runStandaloneBenchmark(app, argc, argv, "bench_illumination", options.csv, options.json, [&] {
        if (options.quick) {
            options.sizes = {32, 64};
            options.repeats = 1;
            options.suite = "all";
        }
        if (options.sizes.empty()) throw InputError("--sizes: needs at least one size");
        for (int size : options.sizes)
            if (size < 1 || size > 16384) throw InputError("--sizes: " + std::to_string(size) + " is not in [1, 16384]");
        if (options.repeats < 1) throw InputError("--repeats: must be at least 1");
        if (!(options.step >= 1e-3 && options.step <= 100.0)) throw InputError("--step: must be in [0.001, 100]");
        if (options.pixelsPerPackage < 1) throw InputError("--pixels-per-package: must be at least 1");
        if (options.light.size() != 3 || !(glm::length(glm::dvec3(options.light[0], options.light[1], options.light[2])) > 0.0))
            throw InputError("--light: needs a non-zero x,y,z");
        const Dataset dataset = loadDataset(options);
        Executor executor(selectDevices(options.device));
        const Metadata metadata = collectMetadata(executor.device(0).device(), options.quick);
        if (options.groupSize == 0)
            options.groupSize = int(tuningFor(executor.device(0).device()).getInt(tuning_keys::kIlluminationGroupSize));
        GlobalIlluminator illuminator(executor, dataset.volume, dataset.transferFunction);
        const RaycastSettings settings = benchSettings(dataset.volume, options);
        std::printf("global illumination benchmark on %s (%s, %s build)\nvolume: %s (%dx%dx%d), step %.3g voxels, "
                    "pixels per package %d, group size %d, light (%.2f, %.2f, %.2f)\n",
                    metadata.device.c_str(), metadata.driver.c_str(), metadata.buildType.c_str(),
                    dataset.volume.source.c_str(), dataset.volume.dims[0], dataset.volume.dims[1],
                    dataset.volume.dims[2], options.step, options.pixelsPerPackage, options.groupSize,
                    settings.lights[0].direction.x, settings.lights[0].direction.y, settings.lights[0].direction.z);
        std::vector<Table> tables;
        Table frames = framesTable("Global illumination, warm frames over the square image size, " + dataset.name);
        if (options.suite == "sizes" || options.suite == "all")
            tables.push_back(sizeTable(illuminator, settings, options, dataset.name, frames));
        if (options.suite == "accuracy" || options.suite == "all")
            tables.push_back(accuracyTable(illuminator, settings, options, dataset.name));
        if (!frames.rows.empty()) tables.push_back(std::move(frames));
        for (const Table &table : tables) std::printf("%s\n", table.toText().c_str());
        writeTableFiles(tables, metadata, "illumination", options.csv, options.json, {{"dataset", dataset.name}});
        return 0;
    });
}

}  // namespace tierflow::bench
