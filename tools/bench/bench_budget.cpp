// `tierflow bench --suite budget`: per scene (the volume scene ray-cast and globally illuminated,
// the procedural PBVR grid), the curve BudgetedRenderer::measure keeps (each level's warm frame
// time and RMSE against the scene's own image), then frames under budgets of a tenth, a quarter,
// a half and all of the scene's own time: the level chosen, its predicted and measured time, the
// predicted RMSE and the measured one against the scene's own image, and the tiles and pixels a
// deadline cut. Last, frames that follow each other (an orbit, as a viewer's drag): one render()
// after another against SceneRenderer::submit/collect, where a frame's copy to pinned host memory
// runs while the next frame is submitted (issue 15).

#include "tools/bench/bench_budget.h"

#include <chrono>
#include <cmath>
#include <optional>

#include "dispatcher/executor.h"
#include "host/scene/frame_budget.h"

namespace tierflow::bench {

namespace {

struct BudgetScene {
    std::string name;
    Scene scene;
};

std::vector<BudgetScene> budgetScenes(const SuiteOptions &options) {
    const int side = options.quick ? 96 : 512;
    const std::vector<std::string> size = {"image.width=" + std::to_string(side), "image.height=" + std::to_string(side)};
    std::vector<BudgetScene> scenes;
    scenes.push_back({"ray casting", loadScene(options.volumeScene, size)});
    std::vector<std::string> global = size;
    global.push_back("illumination=global");
    if (options.quick) global.insert(global.end(), {"image.width=64", "image.height=64"});
    scenes.push_back({"global illumination", loadScene(options.volumeScene, global)});
    std::vector<std::string> particles = size;
    if (options.quick) particles.insert(particles.end(), {"mesh.cells=8", "pbvr.p_max=200000", "pbvr.repetitions=4"});
    scenes.push_back({"PBVR", loadScene(options.dataFolder / "scenes" / "pbvr-graded.json", particles)});
    return scenes;
}

double secondsSince(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

/// `count` views of `scene` with the camera turned about the vertical through its target.
std::vector<Scene> orbitViews(const Scene &scene, int count) {
    std::vector<Scene> views;
    for (int i = 0; i < count; ++i) {
        Scene view = scene;
        Camera &camera = view.mesh ? view.pbvr.camera : view.raycast.camera;
        const double angle = 2.0 * 3.14159265358979 * i / count;
        const glm::dvec3 offset = camera.eye - camera.target;
        camera.eye = camera.target + glm::dvec3(offset.x * std::cos(angle) - offset.y * std::sin(angle),
                                                offset.x * std::sin(angle) + offset.y * std::cos(angle), offset.z);
        view.raycast.camera = view.pbvr.camera = camera;
        views.push_back(view);
    }
    return views;
}

}  // namespace

SuiteResult runBudgetSuite(const Device &device, const SuiteOptions &options) {
    SuiteResult result;
    result.suite = "budget";
    Table curve{"curve", "Budget levels: time against error",
                {"level", "scene", "frame_ms", "rmse"}, {}, {}};
    curve.notes.push_back("each level rendered twice, the second timed (host wall time, upsampling included); "
                          "RMSE over premultiplied RGBA against the scene's own image; levels slower and no "
                          "better than another are dropped");
    Table choices{"choices", "Frames under a budget: chosen level",
                  {"scene", "budget_ms", "level", "predicted_ms", "frame_ms", "predicted_rmse", "rmse",
                   "unfinished_tiles", "unfinished_pixels"}, {}, {}};
    choices.notes.push_back("budgets are fractions of the scene's own frame time on this device; rmse is measured "
                            "against the scene's own image; unfinished_tiles and unfinished_pixels: what a ray-cast "
                            "or global-illumination frame's deadline cut (filled from the coarsest level)");
    const int orbitFrames = options.quick ? 3 : 12;
    Table sequence{"sequence", "Frames that follow each other: one at a time against submitted ahead",
                   {"scene", "frames", "render_ms_per_frame", "pipelined_ms_per_frame", "speedup"}, {}, {}};
    sequence.notes.push_back("an orbit of " + std::to_string(orbitFrames) + " views of the scene's own level, 8-bit "
                             "RGBA converted on the device; render: each frame waits for its pixels; pipelined: "
                             "SceneRenderer::submit keeps one frame's copy to pinned host memory running on a copy "
                             "queue while the next is submitted, collect() in order; after one warm orbit each");
    Table frames = framesTable("Frames that follow each other (orbit), per frame");
    Executor executor({device});
    for (const BudgetScene &entry : budgetScenes(options)) {
        SceneRenderer renderer(executor, entry.scene);
        BudgetedRenderer budgeted(renderer);
        budgeted.measure(entry.scene);
        for (const CurvePoint &point : budgeted.curve())
            curve.row({point.level.describe(), entry.name, point.seconds * 1e3, point.rmse});
        const RgbaImage own = renderer.renderPixels(entry.scene).pixels;
        const double ownSeconds = budgeted.curve().back().seconds;
        for (const double fraction : {0.1, 0.25, 0.5, 1.0}) {
            const BudgetedFrame frame = budgeted.render(entry.scene, fraction * ownSeconds);
            choices.row({entry.name, fraction * ownSeconds * 1e3, frame.level.describe(), frame.predictedSeconds * 1e3,
                         frame.seconds * 1e3, frame.predictedRmse, imageDifference(frame.pixels, own).rms,
                         int64_t(frame.unfinishedTiles), int64_t(frame.unfinishedPixels)});
        }
        const std::vector<Scene> orbit = orbitViews(entry.scene, orbitFrames);
        double renderSeconds = 0.0, pipelinedSeconds = 0.0, kernelSeconds = 0.0;
        std::string mode;
        for (int pass = 0; pass < 2; ++pass) {  // the first pass warms both paths
            auto started = std::chrono::steady_clock::now();
            for (const Scene &view : orbit) {
                const SceneFrame frame = renderer.render(view, PixelEncoding::Rgba8);
                kernelSeconds += pass == 1 ? frame.kernelSeconds() : 0.0;
                mode = frame.report.executorMode;
            }
            renderSeconds = secondsSince(started);
            started = std::chrono::steady_clock::now();
            std::optional<SceneFrame> inFlight;
            for (const Scene &view : orbit) {
                SceneFrame next = renderer.submit(view, PixelEncoding::Rgba8);
                if (inFlight) renderer.collect(*inFlight);
                inFlight = std::move(next);
            }
            renderer.collect(*inFlight);
            pipelinedSeconds = secondsSince(started);
        }
        const double perFrame = renderSeconds / orbitFrames, pipelinedPerFrame = pipelinedSeconds / orbitFrames;
        sequence.row({entry.name, int64_t(orbitFrames), perFrame * 1e3, pipelinedPerFrame * 1e3,
                      perFrame / pipelinedPerFrame});
        const double side = entry.scene.mesh ? entry.scene.pbvr.width : entry.scene.raycast.width;
        addFrame(frames, entry.name + " orbit", "render", "image size", side, perFrame, kernelSeconds / orbitFrames, mode);
        addFrame(frames, entry.name + " orbit", "submit-collect", "image size", side, pipelinedPerFrame,
                 kernelSeconds / orbitFrames, mode);
    }
    result.tables = {curve, choices, sequence, frames};
    return result;
}

}  // namespace tierflow::bench
