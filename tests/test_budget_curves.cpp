// Budget curves kept beside the tuning table (host/scene/budget_curves.h).
//
//   case                                       expected
//   write, load, find                          the points come back exactly; another key or device
//                                              finds nothing; a second key keeps the first; a rewrite replaces
//   keys                                       camera, lights, transfer function leave the key; step,
//                                              size, illumination, data change it
//   malformed files                            InputError starting with the file's name, for truncated
//                                              JSON, unknown knobs, points out of order, no own level
//   a renderer given a kept curve              takes it without measuring (curveSource names the file)
//                                              and chooses by it: a curve saying the scene's own level
//                                              costs nothing gives the scene's own level

#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>

#include "host/core/input_error.h"
#include "host/scene/budget_curves.h"
#include "host/scene/device_tuning.h"
#include "host/scene/frame_budget.h"
#include "tests/support.h"

using namespace tierflow;
namespace fs = std::filesystem;

namespace {

const char *volumeScene = R"({
    "volume": {"procedural": "marschner-lobb", "size": 32},
    "transfer_function": "../transfer-functions/marschner-lobb.json",
    "camera": {"eye": [2.5, 1.5, 2.0], "target": [0.5, 0.5, 0.5], "up": [0, 0, 1], "fov_y": 35},
    "image": {"width": 96, "height": 64},
    "lights": [{"direction": [0.3, -0.4, -1.0]}],
    "step": 0.5
})";

/// A fresh, empty folder under the system's temporary folder.
fs::path scratchFolder(const std::string &name) {
    const fs::path folder = fs::temp_directory_path() / ("tierflow-test-budget-curves-" + name);
    fs::remove_all(folder);
    fs::create_directories(folder);
    return folder;
}

void writeText(const fs::path &file, const std::string &text) {
    std::ofstream stream(file, std::ios::binary | std::ios::trunc);
    stream << text;
}

const std::vector<CurvePoint> someCurve = {
    {QualityLevel{.imageDivisor = 4, .stepFactor = 4.0, .samplesPerBin = 4, .fragmentsPerArray = 2}, 0.0125, 0.031},
    {QualityLevel{.imageDivisor = 2, .stepFactor = 1.5}, 0.05, 0.0123456789},
    {QualityLevel{.particleFraction = 0.25, .repetitions = 3, .subpixelLevel = 2}, 0.06, 0.002},
    {QualityLevel{}, 0.2, 0.0}};

void checkSamePoints(const std::vector<CurvePoint> &a, const std::vector<CurvePoint> &b) {
    REQUIRE(a.size() == b.size());
    for (size_t i = 0; i < a.size(); ++i) {
        CHECK(a[i].level == b[i].level);
        CHECK(a[i].seconds == b[i].seconds);
        CHECK(a[i].rmse == b[i].rmse);
    }
}

}  // namespace

TEST_CASE("budget curves: written, read back and found by device and key" * doctest::timeout(30)) {
    const fs::path folder = scratchFolder("roundtrip");
    const fs::path file = folder / tuningFileNameFor("Some Device 80GB");
    CHECK(file.filename() == "some-device-80gb.json");
    BudgetCurveTable::write(file, "Some Device 80GB", "local 96x64 0123", someCurve);
    std::vector<CurvePoint> other = someCurve;
    other.back().seconds = 0.5;
    BudgetCurveTable::write(file, "Some Device 80GB", "global 96x64 0123", other);

    BudgetCurveTable table;
    table.load(folder);
    const BudgetCurveTable::Stored *local = table.find("Some Device 80GB", "local 96x64 0123");
    REQUIRE(local != nullptr);
    checkSamePoints(local->points, someCurve);
    CHECK(local->file == file);
    REQUIRE(table.find("Some Device 80GB", "global 96x64 0123") != nullptr);
    checkSamePoints(table.find("Some Device 80GB", "global 96x64 0123")->points, other);
    CHECK(table.find("Another Device", "local 96x64 0123") == nullptr);
    CHECK(table.find("Some Device 80GB", "local 96x64 4567") == nullptr);

    // A rewrite of one key replaces it and keeps the other.
    BudgetCurveTable::write(file, "Some Device 80GB", "local 96x64 0123", other);
    BudgetCurveTable reread;
    reread.load(folder);
    checkSamePoints(reread.find("Some Device 80GB", "local 96x64 0123")->points, other);
    CHECK(reread.find("Some Device 80GB", "global 96x64 0123") != nullptr);
    // A file of another device is not overwritten with this one's curves.
    CHECK_THROWS_AS(BudgetCurveTable::write(file, "Another Device", "k", someCurve), InputError);

    BudgetCurveTable absent;
    absent.load(folder / "no-such-folder");
    CHECK(absent.find("Some Device 80GB", "local 96x64 0123") == nullptr);
    fs::remove_all(folder);
}

TEST_CASE("budget curves: the key follows what the levels' times depend on, not the view" * doctest::timeout(30)) {
    const std::string key = budgetCurveKey(sceneInDataFolder(volumeScene));
    CHECK(key.rfind("local 96x64 ", 0) == 0);
    for (const char *viewChange : {"camera.eye=[-1.5,2.5,1.0]", "lights.0.direction=[1,0,0]",
                                   "opacity_unit_distance=3", "background=[1,1,1,1]"}) {
        CAPTURE(std::string(viewChange));
        CHECK(budgetCurveKey(sceneInDataFolder(volumeScene, {viewChange})) == key);
    }
    for (const char *contentChange : {"step=0.25", "image.width=128", "illumination=global",
                                      "volume.size=40", "early_termination=0.5"}) {
        CAPTURE(std::string(contentChange));
        CHECK(budgetCurveKey(sceneInDataFolder(volumeScene, {contentChange})) != key);
    }
}

TEST_CASE("budget curves: a malformed file is an InputError naming it" * doctest::timeout(30)) {
    const fs::path folder = scratchFolder("malformed");
    const std::string good = R"("device": "D", "curves": [{"key": "k", "points": [)";
    const std::vector<std::pair<std::string, std::string>> cases = {
        {"truncated", R"({"device": "D", "curves": [)"},
        {"unknown-knob", "{" + good + R"({"level": {"image_scale": 2}, "seconds": 0.1, "rmse": 0.1}, {"level": {}, "seconds": 0.2, "rmse": 0}]}]})"},
        {"out-of-order", "{" + good + R"({"level": {"image_divisor": 2}, "seconds": 0.3, "rmse": 0.1}, {"level": {}, "seconds": 0.2, "rmse": 0}]}]})"},
        {"no-own-level", "{" + good + R"({"level": {"image_divisor": 2}, "seconds": 0.1, "rmse": 0.1}]}]})"},
        {"negative-time", "{" + good + R"({"level": {}, "seconds": -1, "rmse": 0}]}]})"},
        {"fractional-divisor", "{" + good + R"({"level": {"image_divisor": 1.5}, "seconds": 0.1, "rmse": 0.1}, {"level": {}, "seconds": 0.2, "rmse": 0}]}]})"},
        {"no-device", R"({"curves": []})"},
    };
    for (const auto &[name, text] : cases) {
        CAPTURE(name);
        const fs::path sub = folder / name;
        fs::create_directories(sub);
        writeText(sub / (name + ".json"), text);
        BudgetCurveTable table;
        try {
            table.load(sub);
            FAIL("no error for " << name);
        } catch (const InputError &error) {
            const std::string message = error.what();
            CHECK(message.find((sub / (name + ".json")).string() + ": ") == 0);
            CHECK(message.find('\n') == std::string::npos);
        }
    }
    fs::remove_all(folder);
}

TEST_CASE("budget curves: a renderer given a kept curve chooses by it without measuring" * doctest::timeout(120)) {
    const Scene scene = sceneInDataFolder(volumeScene);
    SceneRenderer renderer(testExecutor(), scene);
    const fs::path folder = scratchFolder("renderer");
    const fs::path file = folder / "device.json";
    // A curve no device measures: the scene's own level takes a nanosecond, so any budget fits it.
    const std::vector<CurvePoint> kept = {{QualityLevel{.imageDivisor = 2, .stepFactor = 2.0}, 0.5e-9, 0.01},
                                          {QualityLevel{}, 1e-9, 0.0}};
    BudgetCurveTable::write(file, renderer.tuning().device, budgetCurveKey(scene), kept);
    BudgetCurveTable table;
    table.load(folder);

    BudgetedRenderer budgeted(renderer, &table);
    budgeted.prepare(scene);
    CHECK(budgeted.curveSource() == file.string());
    checkSamePoints(budgeted.curve(), kept);
    const BudgetedFrame frame = budgeted.render(scene, 10.0);
    CHECK(frame.level == QualityLevel{});
    CHECK(frame.predictedRmse == 0.0);
    CHECK(frame.pixels.width == 96);

    // Without the table the same renderer measures, and its own level is no longer free.
    BudgetedRenderer measuring(renderer);
    measuring.prepare(scene);
    CHECK(measuring.curveSource() == "measured");
    CHECK(measuring.curve().back().seconds > 1e-6);
    fs::remove_all(folder);
}
