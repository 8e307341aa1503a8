// `tierflow bench --suite budget`: per scene (the volume scene ray-cast and globally illuminated,
// the procedural PBVR grid), the curve BudgetedRenderer::measure keeps (each level's warm frame
// time and RMSE against the scene's own image), then frames under budgets of a tenth, a quarter,
// a half and all of the scene's own time: the level chosen, its predicted and measured time, the
// predicted RMSE and the measured one against the scene's own image, and the tiles a deadline cut.

#include "tools/bench/bench_budget.h"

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
                   "unfinished_tiles"}, {}, {}};
    choices.notes.push_back("budgets are fractions of the scene's own frame time on this device; rmse is measured "
                            "against the scene's own image; unfinished_tiles: tiles a ray-cast frame's deadline "
                            "cut (filled from the coarsest level)");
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
                         int64_t(frame.unfinishedTiles)});
        }
    }
    result.tables = {curve, choices};
    return result;
}

}  // namespace tierflow::bench
