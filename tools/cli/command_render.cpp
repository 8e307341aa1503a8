// `tierflow render SCENE.json -o OUT.png|OUT.exr [--device D] [--stats S.json] [--trace T.json]
//                  [--shadow-map MAP.exr] [--set key=value]...`

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <iostream>
#include <memory>
#include <system_error>

#include "dispatcher/executor.h"
#include "host/io/image_io.h"
#include "host/scene/device_tuning.h"
#include "host/illumination/illumination.h"
#include "host/core/input_error.h"
#include "host/pbvr/pbvr.h"
#include "host/raycast/raycaster.h"
#include "host/scene/renderer_choice.h"
#include "host/scene/scene.h"
#include "host/scene/budget_curves.h"
#include "host/scene/frame_budget.h"
#include "host/scene/scene_renderer.h"
#include "tools/cli/cli_common.h"
#ifdef TIERFLOW_HAVE_MPI
#include "host/mpi/mpi_ranks.h"
#include "tools/cli/command_render_mpi.h"
#endif

namespace tierflow::cli {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct RenderOptions {
    fs::path scene;
    fs::path output;
    std::string device;
    fs::path stats;
    fs::path trace;
    fs::path shadowMap;
    std::vector<std::string> sets;
    bool noCostLimit = false;
    std::string executor = "generations";
    std::string budget;  // empty: no budget
};

#ifdef TIERFLOW_HAVE_MPI
std::vector<std::string> unsupportedUnderMpi(const RenderOptions &options) {
    std::vector<std::string> named;
    if (!options.trace.empty()) named.push_back("--trace");
    if (!options.shadowMap.empty()) named.push_back("--shadow-map");
    if (!options.budget.empty()) named.push_back("--budget");
    return named;
}
#endif

int render(const RenderOptions &options) {
#ifdef TIERFLOW_HAVE_MPI
    // Under mpirun every rank renders its share and rank 0 writes (tools/cli/command_render_mpi.h).
    if (launchedUnderMpi())
        return renderOverRanks({options.scene, options.output, options.stats, options.device, options.sets,
                                options.noCostLimit, options.executor, unsupportedUnderMpi(options)});
#endif
    // Check the cheap things before loading data or compiling kernels.
    std::string extension = lowercase(options.output.extension().string());
    if (extension != ".png" && extension != ".exr")
        throw InputError(options.output.string() + ": unknown image format '" + extension +
                                   "' (use .png or .exr)");
    std::error_code statusError;
    if (!fs::is_regular_file(options.scene, statusError))
        throw InputError(options.scene.string() + ": scene file not found");

    const Scene scene =
        loadScene(options.scene, options.sets, options.noCostLimit ? CostLimits::Lifted : CostLimits::Enforced);
    refuseOutputsOverInputs(
        {{"-o", options.output}, {"--shadow-map", options.shadowMap}, {"--stats", options.stats}, {"--trace", options.trace}},
        sceneInputs(scene, options.scene));
    const bool particles = scene.mesh.has_value();
    const bool global = !particles && scene.globalIllumination;
    if (!options.shadowMap.empty()) {
        if (particles) throw InputError("--shadow-map needs a \"volume\" scene; a \"mesh\" renders by PBVR");
        if (!global) throw InputError("--shadow-map needs \"illumination\": \"global\"");
        if (lowercase(options.shadowMap.extension().string()) != ".exr")
            throw InputError(options.shadowMap.string() + ": the shadow map is written as .exr");
    }
    std::optional<double> budgetSeconds;
    if (!options.budget.empty()) {
        budgetSeconds = parseBudgetSeconds(options.budget, "--budget");
        if (!options.shadowMap.empty()) throw InputError("--shadow-map and --budget: a budgeted frame keeps no shadow map");
    }
    ExecutorOptions executorOptions;
    executorOptions.trace = !options.trace.empty();
    executorOptions.mode = options.executor == "resident" ? ExecutorMode::Resident : ExecutorMode::Generations;
    // An empty specification lets selectDevices() read TIERFLOW_DEVICE.
    std::vector<Device> devices = selectDevices(options.device);
    // Per-device tuned values (data/tuning, written by `tierflow tune`) for the first device,
    // wherever the scene gave no value of its own.
    const DeviceTuning tuning = tuningFor(devices.front());
    applyTuning(tuning, executorOptions);
    Executor executor(devices, executorOptions);
    // Loads only what renders: a mesh scene has no volume, a volume scene no mesh, and with
    // "local" nothing of the shadow machinery exists.
    SceneRenderer renderer(executor, scene, tuning);
    ProgressLine progress;
    // Only when someone can see it: the raycaster splits a watched frame into bands, which costs
    // a little dispatch overhead per band.
    std::function<void(double)> onProgress;
    if (progress.enabled()) onProgress = [&progress](double fraction) { progress.update(fraction); };

    Clock::time_point start = Clock::now();
    ShadowMapImage shadowMap;
    // Converted to the file's pixels on the device where the renderer can (host/core/device_image.h).
    const PixelEncoding encoding = extension == ".png" ? PixelEncoding::Rgba8 : PixelEncoding::Half;
    SceneFrame frame;
    // With a budget: the knobs' levels measured on this scene first (host/scene/frame_budget.h),
    // then the frame of least predicted error that fits; its pixels are composed on the host.
    std::optional<BudgetedFrame> budgeted;
    std::optional<BudgetedRenderer> budgetedRenderer;
    if (budgetSeconds) {
        // Curves kept by `tierflow tune --budget-scene` spare the measuring (host/scene/budget_curves.h).
        budgetedRenderer.emplace(renderer, &budgetCurveTable());
        budgetedRenderer->prepare(scene);
        start = Clock::now();
        budgeted = budgetedRenderer->render(scene, *budgetSeconds);
        frame = budgeted->frame;
        frame.image = encodeImage(budgeted->pixels, encoding);
    } else {
        frame = renderer.render(scene, encoding, options.shadowMap.empty() ? nullptr : &shadowMap, std::move(onProgress));
    }
    const EncodedImage &image = frame.image;
    const RunReport &report = frame.report;
    const RaycastSettings &settings = frame.choice.raycast;
    const GlobalIlluminationSettings &globalSettings = frame.choice.global;
    const PbvrSettings &pbvrSettings = frame.choice.pbvr;
    const PbvrStatistics &pbvrStatistics = frame.pbvr;
    double renderSeconds = std::chrono::duration<double>(Clock::now() - start).count();
    progress.finish();

    // Every output is written to its temporary first and renamed into place at the end, the
    // image last: a run that fails writing any of them leaves none.
    OutputBatch outputs;
    if (!options.shadowMap.empty()) {
        // One row per scan-line fragment, one column per depth bin: the colour layer in RGB
        // (premultiplied, as accumulated from the light), the opacity layer in alpha.
        RgbaImage map(shadowMap.bins, shadowMap.fragments);
        map.pixels = shadowMap.entries;
        createParentFolder(options.shadowMap);
        writeImage(map, options.shadowMap, &outputs);
    }

    std::vector<std::string> deviceNames, driverVersions;
    for (size_t i = 0; i < executor.deviceCount(); ++i) {
        deviceNames.push_back(executor.device(i).caps().name);
        driverVersions.push_back(executor.device(i).caps().driverVersion);
    }

    if (!options.stats.empty()) {
        nlohmann::json stats = {
            {"scene", options.scene.string()},
            {"output", options.output.string()},
            {"device", deviceNames},
            {"driver", driverVersions},
            {"image", {{"width", image.width}, {"height", image.height}}},
            {"render_seconds", renderSeconds},
            {"executor_mode", report.executorMode},
            {"dispatcher", nlohmann::json::parse(report.toJson())},
            {"tuning", {{"device", tuning.device},
                        {"tile_size", settings.tileSize},
                        {"pixels_per_package", globalSettings.pixelsPerPackage},
                        {"group_size", globalSettings.groupSize},
                        {"pipeline_depth", executorOptions.pipelineDepth}}},
        };
        if (particles)
            stats["pbvr"] = {
                {"cells", pbvrStatistics.cells},
                {"particles_generated", pbvrStatistics.particles},
                {"cells_skipped_per_repetition", pbvrStatistics.cellsSkipped},
                {"depth_test", pbvrStatistics.atomic64 ? "atomic64" : "two-pass32"},
                {"preparation", std::string(pbvrStatistics.preparation)},
                {"superimposition", std::string(pbvrStatistics.superimposition)},
                {"regrouping", std::string(to_string(pbvrSettings.regrouping))},
                {"generation", std::string(to_string(pbvrSettings.generation))},
                {"classification", std::string(to_string(pbvrSettings.classification))},
                {"chunk_particles", pbvrSettings.chunkParticles},
            };
        if (budgeted) {
            nlohmann::json curve = nlohmann::json::array();
            for (const CurvePoint &point : budgetedRenderer->curve())
                curve.push_back({{"knobs", point.level.describe()}, {"ms", point.seconds * 1e3}, {"rmse", point.rmse}});
            stats["budget"] = {
                {"budget_ms", budgeted->budgetSeconds * 1e3},
                {"frame_ms", budgeted->seconds * 1e3},
                {"predicted_ms", budgeted->predictedSeconds * 1e3},
                {"predicted_rmse", budgeted->predictedRmse},
                {"knobs", budgeted->level.describe()},
                {"unfinished_tiles", budgeted->unfinishedTiles},
                {"unfinished_pixels", budgeted->unfinishedPixels},
                {"curve_source", budgetedRenderer->curveSource()},
                {"curve_key", budgetedRenderer->curveKey()},
                {"curve", curve},
            };
        }
        createParentFolder(options.stats);
        writeTextAtomically(options.stats, stats.dump(2) + "\n", "statistics", &outputs);
    }
    if (!options.trace.empty()) {
        createParentFolder(options.trace);
        writeTextAtomically(options.trace, executor.traceJson(), "trace", &outputs);
    }
    createParentFolder(options.output);
    writeImage(image, options.output, &outputs);
    outputs.commit();

    char seconds[32];
    std::snprintf(seconds, sizeof seconds, "%.2f", renderSeconds);
    std::cout << "wrote " << options.output.string() << " (" << image.width << "x" << image.height << ") in "
              << seconds << " s on " << joinNames(deviceNames) << '\n';
    return 0;
}

}  // namespace

Command addRenderCommand(CLI::App &app) {
    return addSubcommand<RenderOptions>(
        app, "render", "Render a scene file to a PNG or EXR image",
        [](CLI::App &sub, RenderOptions &options) {
            sub.add_option("scene", options.scene, "Scene file (JSON)")->required();
            sub.add_option("-o,--output", options.output, "Output image: .png (8-bit straight alpha) or "
                                                               ".exr (half-float premultiplied)")
                ->required();
            addDeviceOption(sub, options.device);
            sub.add_option("--stats", options.stats, "Write run statistics as JSON");
            sub.add_option("--trace", options.trace, "Write a Chrome-trace JSON of the kernel launches");
            sub.add_option("--shadow-map", options.shadowMap,
                               "Global illumination: write the first light's final shadow map as .exr (colour in RGB, "
                               "opacity in A; a row per scan-line fragment, a column per depth bin)");
            sub.add_option("--set", options.sets,
                             "Override a scene key, e.g. --set image.width=256 --set camera.eye=[0,0,4] (repeatable)")
                ->allow_extra_args(false)
                ->check(CLI::Validator(
                    [](std::string &value) -> std::string {
                        size_t equals = value.find('=');
                        if (equals == std::string::npos || equals == 0) return "expected key=value, got '" + value + "'";
                        return {};
                    },
                    "KEY=VALUE"));
            sub.add_option("--executor", options.executor,
                           "Where the dispatcher's generations run: 'generations' (the host's loop, default) or "
                           "'resident' (one launch on the device runs them; graphs and devices it cannot serve fall "
                           "back, and --stats says which ran and why)")
                ->check(CLI::IsMember({"generations", "resident"}));
            sub.add_option("--budget", options.budget,
                           "Render the best image that fits this time, e.g. 40ms or 0.5s: the step, image scale, "
                           "shadow resolution and PBVR particles are chosen from time and error measured on this "
                           "scene and device first (--stats lists them)");
            sub.add_flag("--no-cost-limit", options.noCostLimit,
                             "Render a scene beyond the default cost limits (lights, PBVR particles and repetitions, "
                             "image size per step; README 'Cost limits'), which keep a render well under an hour");
        },
        cli::render);
}

}  // namespace tierflow::cli
