// Budgeted frames and progressive refinement (host/scene/frame_budget.h) on the selected device.
//
//   case                                           expected
//   budget text                                    40ms, 0.5s, 40 parsed; bad text an InputError naming the option
//   ladders                                        coarse first, the scene's own last; knobs applied to the view
//   bilinear upsampling                            constants and linear ramps reproduced exactly (to float rounding)
//   global illumination, 256^2, scripted orbit     frame time <= budget + 50% on >= 90% of 20 frames
//     then refinement                              RMSE against the final image never grows; the final
//                                                  equals a plain render of the view (RMSE < 1e-3)
//   PBVR, refinement by repetitions                the same, the ensemble accumulated to the scene's R
//   ray casting against a deadline                 far: the plain image, nothing dropped; past: every
//                                                  tile dropped; between: the dropped tiles are exactly
//                                                  the rings from some ring outwards (centre first)
//   global illumination against a deadline         far: the plain image; past: every pixel unreached (NaN);
//     (packages and sweep, one and two lights)     between: each pixel the plain one or unreached; a
//                                                  budgeted frame far below its level has no NaN left
//   PBVR against a deadline                        past: one repetition, its image; far: all R
//   local, turned, then global illumination        one curve for the first two, a new one (with shadow knobs) for the last

#include <doctest/doctest.h>

#include <glm/gtc/constants.hpp>

#include <cmath>

#include "host/core/input_error.h"
#include "host/scene/frame_budget.h"
#include "tests/support.h"

using namespace tierflow;

namespace {

const char *volumeScene = R"({
    "volume": {"procedural": "marschner-lobb", "size": 48},
    "transfer_function": "../transfer-functions/marschner-lobb.json",
    "camera": {"eye": [2.5, 1.5, 2.0], "target": [0.5, 0.5, 0.5], "up": [0, 0, 1], "fov_y": 35},
    "image": {"width": 256, "height": 256},
    "lights": [{"direction": [0.3, -0.4, -1.0]}],
    "step": 0.5
})";

const char *meshScene = R"({
    "mesh": {"procedural": "graded", "cells": 5, "volume_ratio": 50},
    "transfer_function": "../transfer-functions/pbvr-heat.json",
    "camera": {"eye": [2.5, 1.8, 2.2], "target": [0.5, 0.5, 0.5], "up": [0, 0, 1], "fov_y": 40},
    "image": {"width": 64, "height": 64},
    "pbvr": {"p_max": 40000, "repetitions": 8, "subpixel_level": 2, "seed": 3}
})";

/// `view` with its camera turned by `degrees` about the vertical axis through the target.
Scene orbited(const Scene &view, double degrees) {
    Scene turned = view;
    Camera &camera = turned.mesh ? turned.pbvr.camera : turned.raycast.camera;
    const double angle = glm::radians(degrees);
    const glm::dvec3 offset = camera.eye - camera.target;
    const glm::dvec3 rotated{offset.x * std::cos(angle) - offset.y * std::sin(angle),
                             offset.x * std::sin(angle) + offset.y * std::cos(angle), offset.z};
    camera.eye = camera.target + rotated;
    turned.raycast.camera = camera;
    turned.pbvr.camera = camera;
    return turned;
}

/// Refines until done; checks each frame is no worse than the one before against the final
/// image, and returns the final one.
RgbaImage refineMonotonically(BudgetedRenderer &budgeted, const BudgetedFrame &first) {
    std::vector<RgbaImage> frames{first.pixels};
    for (int step = 0; !budgeted.refined(); ++step) {
        REQUIRE(step < 64);
        frames.push_back(budgeted.refine().pixels);
    }
    const RgbaImage &final = frames.back();
    double previous = INFINITY;
    for (size_t i = 0; i < frames.size(); ++i) {
        const double error = rmsDifference(frames[i], final);
        INFO("refinement frame " << i << " of " << frames.size() << ": RMSE " << error << ", before " << previous);
        CHECK(error <= previous + 1e-7);
        previous = error;
    }
    MESSAGE(frames.size() << " frames from the budgeted one to the scene's own image");
    return final;
}

}  // namespace

TEST_CASE("budget: times are read as milliseconds or seconds" * doctest::timeout(10)) {
    CHECK(parseBudgetSeconds("40ms", "--budget") == doctest::Approx(0.04));
    CHECK(parseBudgetSeconds("0.5s", "--budget") == doctest::Approx(0.5));
    CHECK(parseBudgetSeconds("40", "--budget") == doctest::Approx(0.04));
    for (const char *bad : {"", "ms", "s", "abc", "-1ms", "0", "nanms", "infs", "1e9s", "40 ms", "40msx", "4e3s"})
        CHECK_THROWS_WITH_AS(parseBudgetSeconds(bad, "--budget"), doctest::Contains("--budget: expected a time"),
                             InputError);
}

TEST_CASE("budget: ladders run from coarse to the scene's own, and levels change only their knobs" *
          doctest::timeout(10)) {
    const Scene volume = sceneInDataFolder(volumeScene);
    const std::vector<QualityLevel> ladder = qualityLadder(volume);
    REQUIRE(ladder.size() >= 3);
    CHECK(ladder.back() == QualityLevel{});
    CHECK(ladder.front().imageDivisor == 4);
    const Scene coarse = sceneAtLevel(volume, ladder.front());
    CHECK(coarse.raycast.width == 64);
    CHECK(coarse.raycast.height == 64);
    CHECK(coarse.raycast.stepVoxels == doctest::Approx(volume.raycast.stepVoxels * ladder.front().stepFactor));
    CHECK(coarse.raycast.camera.eye == volume.raycast.camera.eye);
    // A small image leaves out divisors that would leave fewer than 16 pixels.
    for (const QualityLevel &level : qualityLadder(sceneInDataFolder(volumeScene, {"image.width=40", "image.height=40"})))
        CHECK(level.imageDivisor <= 2);
    // Step factors stay within the step's range.
    CHECK(sceneAtLevel(sceneInDataFolder(volumeScene, {"step=90"}), ladder.front()).raycast.stepVoxels <= kMaxStepVoxels);
    // Global illumination coarsens its shadow map too.
    const std::vector<QualityLevel> global = qualityLadder(sceneInDataFolder(volumeScene, {"illumination=global"}));
    CHECK(global.front().samplesPerBin == 4);
    CHECK(sceneAtLevel(sceneInDataFolder(volumeScene, {"illumination=global"}), global.front()).global.samplesPerBin == 4);

    const Scene mesh = sceneInDataFolder(meshScene);
    const std::vector<QualityLevel> particles = qualityLadder(mesh);
    CHECK(particles.back() == QualityLevel{});
    CHECK(particles.front().particleFraction == doctest::Approx(0.25));
    CHECK(sceneAtLevel(mesh, particles.front()).pbvr.particleBudget == doctest::Approx(10000.0));
    CHECK(sceneAtLevel(mesh, particles.front()).pbvr.subpixelLevel == 1);
    std::vector<int> repetitions;
    for (const QualityLevel &level : particles)
        if (level.particleFraction == 1.0) repetitions.push_back(level.repetitions);
    CHECK(repetitions == std::vector<int>{1, 2, 4, 0});
}

TEST_CASE("budget: bilinear upsampling keeps constants and linear ramps" * doctest::timeout(10)) {
    RgbaImage small(8, 6);
    for (int y = 0; y < small.height; ++y)
        for (int x = 0; x < small.width; ++x) small.at(x, y) = glm::vec4(0.25f, float(x), float(y), 1.0f);
    const RgbaImage large = upsampleBilinear(small, 32, 24);
    for (int y = 0; y < large.height; ++y)
        for (int x = 0; x < large.width; ++x) {
            const glm::vec4 p = large.at(x, y);
            CHECK(p.r == doctest::Approx(0.25f));
            CHECK(p.a == doctest::Approx(1.0f));
            // Pixel centres aligned: x_small = (x + 0.5) / 4 - 0.5, clamped at the borders.
            CHECK(p.g == doctest::Approx(std::clamp((x + 0.5) / 4.0 - 0.5, 0.0, 7.0)).epsilon(1e-6));
            CHECK(p.b == doctest::Approx(std::clamp((y + 0.5) / 4.0 - 0.5, 0.0, 5.0)).epsilon(1e-6));
        }
    CHECK(upsampleBilinear(small, 8, 6).pixels == small.pixels);
}

TEST_CASE("budget: a scripted orbit of global illumination holds its budget, then refines to the scene's image" *
          doctest::timeout(600)) {
    const Scene scene = sceneInDataFolder(volumeScene, {"illumination=global"});
    SceneRenderer renderer(testExecutor(), scene);
    BudgetedRenderer budgeted(renderer);
    budgeted.measure(scene);
    const std::vector<CurvePoint> &curve = budgeted.curve();
    REQUIRE(curve.size() >= 2);
    for (const CurvePoint &point : curve)
        MESSAGE(point.level.describe() << ": " << point.seconds * 1e3 << " ms, RMSE " << point.rmse);
    // A budget that admits the coarse levels but not the scene's own: a few hundred ms on two
    // cores, scaled to what this device measured, so that a choice has to be made.
    const double budget = std::max(3.0 * curve.front().seconds, 0.5 * curve.back().seconds);
    const double margin = 0.5 * budget;
    int held = 0, frames = 20;
    BudgetedFrame last;
    for (int frame = 0; frame < frames; ++frame) {
        last = budgeted.render(orbited(scene, 18.0 * frame), budget);
        CHECK(last.pixels.width == 256);
        held += last.seconds <= budget + margin ? 1 : 0;
        MESSAGE("frame " << frame << ": " << last.seconds * 1e3 << " ms of " << budget * 1e3 << " (" << last.level.describe()
                         << ", predicted " << last.predictedSeconds * 1e3 << " ms)");
    }
    CHECK(held >= 18);
    const RgbaImage final = refineMonotonically(budgeted, last);
    const RgbaImage plain = renderer.renderPixels(orbited(scene, 18.0 * (frames - 1))).pixels;
    CHECK(rmsDifference(final, plain) < 1e-3);
}

TEST_CASE("budget: PBVR refinement accumulates repetitions into the scene's ensemble" * doctest::timeout(600)) {
    const Scene scene = sceneInDataFolder(meshScene);
    SceneRenderer renderer(testExecutor(), scene);
    BudgetedRenderer budgeted(renderer);
    budgeted.measure(scene);
    const std::vector<CurvePoint> &curve = budgeted.curve();
    REQUIRE(curve.size() >= 2);
    // The fastest level only: refinement then walks the whole curve.
    const BudgetedFrame first = budgeted.render(scene, curve.front().seconds);
    CHECK_FALSE(first.level == QualityLevel{});
    const RgbaImage final = refineMonotonically(budgeted, first);
    const RgbaImage plain = renderer.renderPixels(scene).pixels;
    CHECK(rmsDifference(final, plain) < 1e-3);
    CHECK(maxAbsDifference(final, plain) < 1e-5);  // the same repetitions, summed in another order
}

TEST_CASE("budget: a ray-cast frame against a deadline runs its tiles in rings from the centre out" *
          doctest::timeout(300)) {
    const Scene scene = sceneInDataFolder(volumeScene, {"image.width=160", "image.height=128", "tile_size=8"});
    SceneRenderer renderer(testExecutor(), scene);
    const SceneFrame plain = renderer.renderPixels(scene);
    const int across = 160 / 8, down = 128 / 8;

    Scene far = scene;
    far.raycast.deadline = std::chrono::steady_clock::now() + std::chrono::hours(1);
    const SceneFrame unhurried = renderer.renderPixels(far);
    CHECK(unfinishedTiles(unhurried.report, unhurried.choice.raycast).empty());
    CHECK(maxAbsDifference(unhurried.pixels, plain.pixels) == 0.0);

    Scene past = scene;
    past.raycast.deadline = std::chrono::steady_clock::now() - std::chrono::seconds(1);
    const SceneFrame late = renderer.renderPixels(past);
    CHECK(unfinishedTiles(late.report, late.choice.raycast).size() == size_t(across * down));

    // Deadlines within the frame: wherever one cuts, it cuts between rings.
    int cuts = 0;
    for (const double fraction : {0.2, 0.4, 0.6, 0.8}) {
        Scene hurried = scene;
        hurried.raycast.deadline = std::chrono::steady_clock::now() +
                                   std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                       std::chrono::duration<double>(fraction * plain.frameSeconds));
        const SceneFrame cut = renderer.renderPixels(hurried);
        const std::vector<UnfinishedTile> dropped = unfinishedTiles(cut.report, cut.choice.raycast);
        if (dropped.empty()) continue;
        ++cuts;
        int firstDropped = INT32_MAX;
        for (const UnfinishedTile &tile : dropped) firstDropped = std::min(firstDropped, tile.ring);
        size_t outer = 0;
        for (int ty = 0; ty < down; ++ty)
            for (int tx = 0; tx < across; ++tx) outer += tileRing(cut.choice.raycast, tx, ty) >= firstDropped;
        CHECK(dropped.size() == outer);
        // What ran is the plain frame's pixels.
        for (int ty = 0; ty < down; ++ty)
            for (int tx = 0; tx < across; ++tx)
                if (tileRing(cut.choice.raycast, tx, ty) < firstDropped)
                    CHECK(cut.pixels.at(tx * 8 + 3, ty * 8 + 5) == plain.pixels.at(tx * 8 + 3, ty * 8 + 5));
    }
    MESSAGE(cuts << " of 4 deadlines within the frame cut it");
    CHECK(tileRing(scene.raycast, across / 2, down / 2) == 0);
    CHECK(tileRing(scene.raycast, 0, 0) == 3);
}

TEST_CASE("budget: a global-illumination frame against a deadline leaves the pixels its sweep had not reached" *
          doctest::timeout(300)) {
    const auto unreached = [](const RgbaImage &image) {
        size_t count = 0;
        for (const glm::vec4 &p : image.pixels) count += std::isnan(p.r) && std::isnan(p.g) && std::isnan(p.b) && std::isnan(p.a);
        return count;
    };
    for (const char *method : {"packages", "sweep"}) {
        for (const char *lights : {"[{\"direction\": [0.3, -0.4, -1.0]}]",
                                   "[{\"direction\": [0.3, -0.4, -1.0]}, {\"direction\": [-1, 0.2, 0.1]}]"}) {
            const std::string methodName = method, lightList = lights;
            CAPTURE(methodName);
            CAPTURE(lightList);
            const Scene scene = sceneInDataFolder(volumeScene, {"illumination=global", "image.width=96", "image.height=80",
                                                                std::string("method=") + method,
                                                                std::string("lights=") + lights});
            SceneRenderer renderer(testExecutor(), scene);
            const SceneFrame plain = renderer.renderPixels(scene);
            const size_t pixels = plain.pixels.pixels.size();
            REQUIRE(unreached(plain.pixels) == 0);

            Scene far = scene;
            far.raycast.deadline = std::chrono::steady_clock::now() + std::chrono::hours(1);
            CHECK(maxAbsDifference(renderer.renderPixels(far).pixels, plain.pixels) == 0.0);

            Scene past = scene;
            past.raycast.deadline = std::chrono::steady_clock::now() - std::chrono::seconds(1);
            CHECK(unreached(renderer.renderPixels(past).pixels) == pixels);

            // Within the frame: every pixel is the plain frame's or unreached, never a stale one.
            int cuts = 0;
            for (const double fraction : {0.3, 0.6}) {
                Scene hurried = scene;
                hurried.raycast.deadline = std::chrono::steady_clock::now() +
                                           std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                               std::chrono::duration<double>(fraction * plain.frameSeconds));
                const SceneFrame cut = renderer.renderPixels(hurried);
                const size_t missing = unreached(cut.pixels);
                cuts += missing > 0 && missing < pixels;
                for (size_t i = 0; i < pixels; ++i) {
                    const glm::vec4 p = cut.pixels.pixels[i];
                    if (!std::isnan(p.a)) REQUIRE(p == plain.pixels.pixels[i]);
                }
            }
            MESSAGE(cuts << " of 2 deadlines within the frame cut it part way");
        }
    }
    // Through the budget: a budget far below the scene's own level still gives a whole image.
    const Scene scene = sceneInDataFolder(volumeScene, {"illumination=global", "image.width=128", "image.height=128"});
    SceneRenderer renderer(testExecutor(), scene);
    BudgetedRenderer budgeted(renderer);
    budgeted.measure(scene);
    const BudgetedFrame frame = budgeted.render(scene, 1e-4);
    CHECK(unreached(frame.pixels) == 0);
    CHECK(frame.pixels.width == 128);
}

TEST_CASE("budget: a PBVR frame against a deadline averages the repetitions it ran" * doctest::timeout(300)) {
    const Scene scene = sceneInDataFolder(meshScene);
    SceneRenderer renderer(testExecutor(), scene);
    Scene past = scene;
    past.pbvr.deadline = std::chrono::steady_clock::now() - std::chrono::seconds(1);
    const SceneFrame late = renderer.renderPixels(past);
    CHECK(late.pbvr.repetitions == 1);  // the first repetition always runs
    Scene one = scene;
    one.pbvr.repetitions = 1;
    CHECK(maxAbsDifference(late.pixels, renderer.renderPixels(one).pixels) == 0.0);
    Scene far = scene;
    far.pbvr.deadline = std::chrono::steady_clock::now() + std::chrono::hours(1);
    const SceneFrame unhurried = renderer.renderPixels(far);
    CHECK(unhurried.pbvr.repetitions == scene.pbvr.repetitions);
    CHECK(maxAbsDifference(unhurried.pixels, renderer.renderPixels(scene).pixels) == 0.0);
}

TEST_CASE("budget: another renderer or image size is measured anew, a camera change is not" * doctest::timeout(300)) {
    const Scene local = sceneInDataFolder(volumeScene, {"image.width=64", "image.height=64"});
    SceneRenderer renderer(testExecutor(), local);
    BudgetedRenderer budgeted(renderer);
    (void)budgeted.render(local, 10.0);
    const std::vector<CurvePoint> localCurve = budgeted.curve();
    for (const CurvePoint &point : localCurve) CHECK(point.level.samplesPerBin == 0);
    // The camera turned: the same curve (the same points, not measured again).
    (void)budgeted.render(orbited(local, 30.0), 10.0);
    REQUIRE(budgeted.curve().size() == localCurve.size());
    for (size_t i = 0; i < localCurve.size(); ++i) CHECK(budgeted.curve()[i].seconds == localCurve[i].seconds);
    // Global illumination: its own ladder, with the shadow knobs.
    const Scene global = sceneInDataFolder(volumeScene, {"image.width=64", "image.height=64", "illumination=global"});
    const BudgetedFrame frame = budgeted.render(global, 10.0);
    CHECK(frame.level == QualityLevel{});  // ten seconds: the scene's own
    bool shadowKnobs = false;
    for (const CurvePoint &point : budgeted.curve()) shadowKnobs = shadowKnobs || point.level.samplesPerBin > 0;
    CHECK(shadowKnobs);
}
