// SceneRenderer (host/scene/scene_renderer.h) on the selected device: a frame after a change of
// view or transfer function equals a fresh renderer's frame of that view, bit for bit, for every
// renderer kind; a view of other data is refused.
//
//   case                                              expected
//   ray casting: camera, then transfer function        bytes equal a fresh renderer's
//   ray casting to global illumination and back       bytes equal fresh renderers'
//   lights moved, added, removed (local and global)   bytes equal fresh renderers', and differ
//   frames submitted, two outstanding, collected       bytes equal render()'s, every renderer kind
//   PBVR: transfer function with other visible cells  bytes and particle count equal a fresh one's
//   a view of another volume                          std::invalid_argument, the renderer still works

#include <doctest/doctest.h>

#include <stdexcept>

#include "host/scene/scene_renderer.h"
#include "tests/support.h"

using namespace tierflow;

namespace {

/// An override naming data/transfer-functions/grey-ramp.json (overrides resolve against the
/// working folder, as on the command line).
std::string greyRamp() {
    return "transfer_function=" + (dataFolder() / "transfer-functions" / "grey-ramp.json").string();
}

const char *volumeScene = R"({
    "volume": {"procedural": "marschner-lobb", "size": 24},
    "transfer_function": "../transfer-functions/marschner-lobb.json",
    "camera": {"eye": [2.5, 1.5, 2.0], "target": [0.5, 0.5, 0.5], "up": [0, 0, 1], "fov_y": 35},
    "image": {"width": 40, "height": 32},
    "step": 0.5
})";

const char *meshScene = R"({
    "mesh": {"procedural": "graded", "cells": 4, "volume_ratio": 50},
    "transfer_function": "../transfer-functions/pbvr-heat.json",
    "camera": {"eye": [2.5, 1.8, 2.2], "target": [0.5, 0.5, 0.5], "up": [0, 0, 1], "fov_y": 40},
    "image": {"width": 32, "height": 24},
    "pbvr": {"p_max": 20000, "repetitions": 2, "subpixel_level": 2, "seed": 7}
})";

/// The frame a renderer made for `view` alone.
EncodedImage freshFrame(const Scene &view, SceneFrame *frameOut = nullptr) {
    SceneRenderer renderer(testExecutor(), view);
    SceneFrame frame = renderer.render(view, PixelEncoding::Rgba8);
    EncodedImage image = frame.image;
    if (frameOut) *frameOut = std::move(frame);
    return image;
}

}  // namespace

TEST_CASE("scene renderer: ray casting keeps its volume across camera and transfer-function changes" *
          doctest::timeout(300)) {
    const Scene first = sceneInDataFolder(volumeScene);
    SceneRenderer renderer(testExecutor(), first);
    const EncodedImage initial = renderer.render(first, PixelEncoding::Rgba8).image;
    CHECK(initial.bytes == freshFrame(first).bytes);

    const Scene moved = sceneInDataFolder(volumeScene, {"camera.eye=[-1.5,2.5,1.0]"});
    const EncodedImage movedImage = renderer.render(moved, PixelEncoding::Rgba8).image;
    CHECK(movedImage.bytes == freshFrame(moved).bytes);
    CHECK(movedImage.bytes != initial.bytes);

    // Another table (a different file, then the same file with another opacity unit distance).
    const Scene grey = sceneInDataFolder(volumeScene, {"camera.eye=[-1.5,2.5,1.0]",
                                             greyRamp()});
    const EncodedImage greyImage = renderer.render(grey, PixelEncoding::Rgba8).image;
    CHECK(greyImage.bytes == freshFrame(grey).bytes);
    CHECK(greyImage.bytes != movedImage.bytes);
    const Scene thinner = sceneInDataFolder(volumeScene, {"camera.eye=[-1.5,2.5,1.0]",
                                                greyRamp(),
                                                "opacity_unit_distance=4.0"});
    const EncodedImage thinnerImage = renderer.render(thinner, PixelEncoding::Rgba8).image;
    CHECK(thinnerImage.bytes == freshFrame(thinner).bytes);
    CHECK(thinnerImage.bytes != greyImage.bytes);
    CHECK(renderer.transferFunction().unitDistance == doctest::Approx(4.0));

    // Back to the first view: the first table again, the first image again.
    CHECK(renderer.render(first, PixelEncoding::Rgba8).image.bytes == initial.bytes);
}

TEST_CASE("scene renderer: switching to global illumination and back" * doctest::timeout(300)) {
    const Scene local = sceneInDataFolder(volumeScene, {"lights=[{\"direction\": [0.3, -0.4, -1.0]}]"});
    const Scene global = sceneInDataFolder(volumeScene, {"lights=[{\"direction\": [0.3, -0.4, -1.0]}]", "illumination=global"});
    SceneRenderer renderer(testExecutor(), local);
    const SceneFrame localFrame = renderer.render(local, PixelEncoding::Rgba8);
    CHECK(localFrame.choice.kind == RendererKind::RayCasting);
    const SceneFrame globalFrame = renderer.render(global, PixelEncoding::Rgba8);
    CHECK(globalFrame.choice.kind == RendererKind::GlobalIllumination);
    CHECK(globalFrame.image.bytes == freshFrame(global).bytes);
    CHECK(globalFrame.image.bytes != localFrame.image.bytes);
    // A transfer-function change while global illumination is on reaches the local renderer too.
    const Scene greyLocal = sceneInDataFolder(volumeScene, {"lights=[{\"direction\": [0.3, -0.4, -1.0]}]",
                                                  greyRamp()});
    const Scene greyGlobal = sceneInDataFolder(volumeScene, {"lights=[{\"direction\": [0.3, -0.4, -1.0]}]", "illumination=global",
                                                   greyRamp()});
    CHECK(renderer.render(greyGlobal, PixelEncoding::Rgba8).image.bytes == freshFrame(greyGlobal).bytes);
    CHECK(renderer.render(greyLocal, PixelEncoding::Rgba8).image.bytes == freshFrame(greyLocal).bytes);
    CHECK(localFrame.frameSeconds > 0.0);
    CHECK(!localFrame.report.executorMode.empty());
}

TEST_CASE("scene renderer: a light moved or added between frames reaches the kernels" * doctest::timeout(300)) {
    // The lights go up to the devices only when they change (VolumeUploads::prepare): a moved,
    // an added and a removed light must each show, for both illuminations.
    for (const char *illumination : {"illumination=local", "illumination=global"}) {
        CAPTURE(std::string(illumination));
        const std::vector<std::string> lightSets = {
            "lights=[{\"direction\": [0.3, -0.4, -1.0]}]", "lights=[{\"direction\": [-1.0, 0.2, 0.3]}]",
            "lights=[{\"direction\": [-1.0, 0.2, 0.3]}, {\"direction\": [0.2, 1.0, -0.2], \"intensity\": 0.5}]",
            "lights=[{\"direction\": [0.3, -0.4, -1.0]}]"};
        const Scene first = sceneInDataFolder(volumeScene, {illumination, lightSets[0]});
        SceneRenderer renderer(testExecutor(), first);
        std::vector<std::vector<uint8_t>> images;
        for (const std::string &lights : lightSets) {
            const Scene view = sceneInDataFolder(volumeScene, {illumination, lights});
            images.push_back(renderer.render(view, PixelEncoding::Rgba8).image.bytes);
            CHECK(images.back() == freshFrame(view).bytes);
        }
        CHECK(images[1] != images[0]);
        CHECK(images[2] != images[1]);
        CHECK(images[3] == images[0]);
    }
}

TEST_CASE("scene renderer: PBVR takes a transfer function that changes which cells are visible" *
          doctest::timeout(300)) {
    const Scene heat = sceneInDataFolder(meshScene);
    // pbvr-heat makes scalars under 0.15 transparent, the grey ramp only 0: another set of cells
    // draws particles.
    const Scene fire = sceneInDataFolder(meshScene, {greyRamp()});
    SceneRenderer renderer(testExecutor(), heat);
    const SceneFrame heatFrame = renderer.render(heat, PixelEncoding::Rgba8);
    const SceneFrame fireFrame = renderer.render(fire, PixelEncoding::Rgba8);
    SceneFrame freshFire;
    CHECK(fireFrame.image.bytes == freshFrame(fire, &freshFire).bytes);
    CHECK(fireFrame.pbvr.particles == freshFire.pbvr.particles);
    CHECK(fireFrame.pbvr.cellsSkipped == freshFire.pbvr.cellsSkipped);
    CHECK(fireFrame.image.bytes != heatFrame.image.bytes);
    CHECK(heatFrame.pbvr.cells == 4u * 4u * 4u * 6u);
    CHECK(renderer.render(heat, PixelEncoding::Rgba8).image.bytes == heatFrame.image.bytes);
}

TEST_CASE("scene renderer: frames submitted one after another equal rendered ones" * doctest::timeout(300)) {
    // Two outstanding at a time, collected in order, for every renderer kind: the overlap of a
    // frame's copy with the next frame's kernels changes no byte.
    const std::vector<std::vector<std::string>> kinds = {{}, {"illumination=global"}};
    for (const bool mesh : {false, true}) {
        for (const std::vector<std::string> &kind : mesh ? std::vector<std::vector<std::string>>{{}} : kinds) {
            const char *text = mesh ? meshScene : volumeScene;
            std::vector<Scene> views;
            for (const char *eye : {"camera.eye=[2.5,1.5,2.0]", "camera.eye=[-1.5,2.5,1.0]", "camera.eye=[0.5,-2.5,1.5]"}) {
                std::vector<std::string> overrides = kind;
                overrides.push_back(eye);
                views.push_back(sceneInDataFolder(text, overrides));
            }
            SceneRenderer renderer(testExecutor(), views[0]);
            std::vector<SceneFrame> frames;
            frames.push_back(renderer.submit(views[0], PixelEncoding::Rgba8));
            frames.push_back(renderer.submit(views[1], PixelEncoding::Half));
            CHECK(frames[0].image.width == views[0].raycast.width);
            renderer.collect(frames[0]);
            frames.push_back(renderer.submit(views[2], PixelEncoding::Rgba8));
            renderer.collect(frames[1]);
            renderer.collect(frames[2]);
            const PixelEncoding encodings[3] = {PixelEncoding::Rgba8, PixelEncoding::Half, PixelEncoding::Rgba8};
            for (size_t i = 0; i < 3; ++i) {
                CAPTURE(i);
                CAPTURE(mesh);
                CHECK(frames[i].image.bytes == renderer.render(views[i], encodings[i]).image.bytes);
            }
            CHECK(frames[0].image.bytes != frames[2].image.bytes);
        }
    }
}

TEST_CASE("scene renderer: a view of other data is refused" * doctest::timeout(120)) {
    const Scene scene = sceneInDataFolder(volumeScene);
    SceneRenderer renderer(testExecutor(), scene);
    const Scene other = sceneInDataFolder(volumeScene, {"volume={\"procedural\": \"sphere\", \"size\": 24}"});
    CHECK_FALSE(sameSceneData(scene, other));
    CHECK(sameSceneData(scene, sceneInDataFolder(volumeScene, {"step=0.25"})));
    CHECK_THROWS_AS(renderer.render(other, PixelEncoding::Rgba8), std::invalid_argument);
    CHECK(renderer.render(scene, PixelEncoding::Rgba8).image.bytes == freshFrame(scene).bytes);
    CHECK_FALSE(sameSceneData(scene, sceneInDataFolder(meshScene)));
}
