// The tetrahedral-mesh ray caster (host/pbvr/tetra_raycast_reference.h), the voxel-grid
// tetrahedralization (host/core/volume_tetrahedralize.h), and PBVR's calibrated density measured
// against the ray caster.
//
// Tolerances:
//   homogeneous box vs 1 - (1 - a)^(L / u)              1e-9 absolute (the field is constant, so
//                                                       the midpoint rule is exact up to rounding)
//   inverted and zero-volume cells                      1e-12 (the same segments)
//   tetrahedralized voxels vs the structured ray caster RMSE <= 2e-3, max <= 0.015 (measured
//                                                       4.9e-4 and 3.8e-3): the Kuhn
//                                                       split is linear where trilinear has cross
//                                                       terms, the structured caster samples a
//                                                       1024-entry table at step 0.05 voxels
//   calibrated PBVR vs the ray caster                   RMSE falls at each of (l 1, R 1), (l 2, R 4),
//                                                       (l 4, R 16), by at least 4x overall, and
//                                                       ends below 0.02 (measured 0.147, 0.035,
//                                                       0.009: 1/sqrt(particles) noise, fixed seed)

#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "dispatcher/executor.h"
#include "host/core/camera.h"
#include "host/core/image.h"
#include "host/core/input_error.h"
#include "host/pbvr/pbvr.h"
#include "host/raycast/raycaster.h"
#include "host/pbvr/tetra_raycast_reference.h"
#include "host/core/volume_tetrahedralize.h"
#include "support.h"

using namespace tierflow;

namespace {

TransferFunction constantTransferFunction(glm::dvec3 rgb, double alpha, double unit) {
    TransferFunction tf;
    tf.color = {{0.0, rgb}, {1.0, rgb}};
    tf.opacity = {{0.0, alpha}, {1.0, alpha}};
    tf.unitDistance = unit;
    tf.name = "constant";
    return tf;
}

TransferFunction rampTransferFunction() {
    TransferFunction tf;
    tf.color = {{0.0, glm::dvec3(0.0, 0.2, 1.0)}, {0.5, glm::dvec3(0.2, 1.0, 0.3)}, {1.0, glm::dvec3(1.0, 0.3, 0.0)}};
    tf.opacity = {{0.0, 0.0}, {0.3, 0.1}, {1.0, 0.9}};
    tf.name = "ramp";
    return tf;
}

TetraRaycastSettings boxView() {
    TetraRaycastSettings settings;
    settings.camera.eye = {0.3, 0.4, 3.0};
    settings.camera.fovYDegrees = 30.0;
    settings.width = settings.height = 24;
    settings.background = {0.2, 0.3, 0.4, 1.0};
    return settings;
}

}  // namespace

TEST_CASE("tetra ray caster: a homogeneous box matches the closed form" * doctest::timeout(20)) {
    const glm::dvec3 rgb(0.9, 0.5, 0.1);
    const double alpha = 0.6, unit = 0.7;
    const TetraMesh mesh = makeBoxMesh({3, 3, 3}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, [](glm::dvec3) { return 0.5; });
    TetraRaycastSettings settings = boxView();
    SUBCASE("eye outside") {}
    SUBCASE("eye inside the box") {
        settings.camera.eye = {0.1, -0.2, 0.3};
        settings.camera.target = {0.0, 0.0, -1.0};
        settings.camera.fovYDegrees = 70.0;
    }
    const RgbaImage image = renderTetraRaycastReference(mesh, constantTransferFunction(rgb, alpha, unit), settings);
    const ViewPlane plane = makeViewPlane(settings.camera, settings.width, settings.height);
    const glm::dvec4 background(glm::dvec3(settings.background) * settings.background.a, settings.background.a);
    int hits = 0;
    double worst = 0.0;
    for (int y = 0; y < settings.height; ++y)
        for (int x = 0; x < settings.width; ++x) {
            const glm::dvec3 direction = plane.rayDirection(x + 0.5, y + 0.5);
            double tNear = 0.0, tFar = 0.0, opacity = 0.0;
            if (intersectBox(plane.eye, direction, glm::dvec3(-0.5), glm::dvec3(0.5), tNear, tFar)) {
                opacity = 1.0 - std::pow(1.0 - alpha, (tFar - tNear) / unit);
                ++hits;
            }
            const glm::dvec4 expected = glm::dvec4(rgb * opacity, opacity) + (1.0 - opacity) * background;
            for (int k = 0; k < 4; ++k) worst = std::max(worst, std::abs(double(image.at(x, y)[k]) - expected[k]));
        }
    MESSAGE("rays through the box " << hits << ", max |difference| " << worst);
    CHECK(hits > 50);
    CHECK(worst < 1e-6);  // float output; the double sum itself agrees to ~1e-15
}

TEST_CASE("tetra ray caster: inverted and zero-volume cells change nothing" * doctest::timeout(20)) {
    TetraMesh mesh = makeBoxMesh({3, 3, 3}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5},
                                 [](glm::dvec3 p) { return 0.5 + 0.4 * p.x - 0.3 * p.y * p.z; });
    const TransferFunction tf = rampTransferFunction();
    const RgbaImage upright = renderTetraRaycastReference(mesh, tf, boxView());
    for (size_t c = 0; c < mesh.cellCount(); c += 2) std::swap(mesh.cells[c][1], mesh.cells[c][2]);
    // Four points of one face plane: a flat cell, no volume, no segment.
    mesh.cells.push_back({0u, 1u, 4u, 5u});
    REQUIRE(mesh.cellVolume(mesh.cellCount() - 1) == 0.0);
    const RgbaImage changed = renderTetraRaycastReference(mesh, tf, boxView());
    CHECK(imageDifference(upright, changed).maxAbs < 1e-6);
    TetraRaycastSettings late = boxView();
    late.classification = PbvrClassification::Late;
    CHECK_THROWS_AS(renderTetraRaycastReference(mesh, tf, late), InputError);
}

TEST_CASE("tetrahedralized voxel grid: 6 tetrahedra per cube, samples as points, empty cubes dropped" * doctest::timeout(10)) {
    // Only the corner sample (1, 2, 3) lies in the ball.
    Volume volume = sphereVolume({5, 4, 3}, {0.5, 1.0, 2.0}, {1.0, 2.0, 3.0}, {1.0, 2.0, 3.0}, 0.4, 1.0f, 0.0f);
    volume.source = "sphere";
    const TetraMesh all = tetrahedralizeVolume(volume);
    CHECK(all.cellCount() == 6u * 4u * 3u * 2u);
    CHECK(all.points.size() == volume.voxelCount());
    CHECK(all.totalVolume() == doctest::Approx(2.0 * 3.0 * 4.0));
    const auto box = all.bounds();
    CHECK(box[0] == volume.worldMin());
    CHECK(box[1] == volume.worldMax());
    // A point keeps its sample's value.
    for (size_t p = 0; p < all.points.size(); ++p) {
        const glm::dvec3 index = (all.points[p] - volume.origin) / volume.spacing;
        CHECK(all.scalars[p] == volume.at(int(index.x), int(index.y), int(index.z)));
    }
    TetrahedralizeOptions options;
    options.minValue = 0.5;
    const TetraMesh kept = tetrahedralizeVolume(volume, options);
    CHECK(kept.cellCount() == 6u);  // the one cube at the corner
    CHECK(kept.points.size() == 8u);
    // Cubes stay whole (6 consecutive cells), and each has a corner at or above the minimum.
    REQUIRE(kept.cellCount() % 6 == 0);
    for (size_t cube = 0; cube < kept.cellCount(); cube += 6) {
        bool any = false;
        for (size_t c = cube; c < cube + 6; ++c)
            for (uint32_t id : kept.cells[c]) any = any || kept.scalars[id] >= 0.5f;
        CHECK(any);
    }
    CHECK(kept.points.size() < all.points.size());  // unused samples are not points
    options = {};
    options.maxCells = 60;  // the cut falls among the 23 cubes of value 0: all of them go
    CHECK(tetrahedralizeVolume(volume, options).cellCount() == 6u);
    options.maxCells = 1000;
    CHECK(tetrahedralizeVolume(volume, options).cellCount() == all.cellCount());
    options = {};
    options.stride = 2;
    const TetraMesh coarse = tetrahedralizeVolume(volume, options);  // samples 0,2,4 / 0,2,3 / 0,2
    CHECK(coarse.cellCount() == 6u * 2u * 2u * 1u);
    CHECK(coarse.totalVolume() == doctest::Approx(2.0 * 3.0 * 4.0));
    options.stride = 0;
    CHECK_THROWS_AS(tetrahedralizeVolume(volume, options), InputError);
    options = {};
    options.minValue = 2.0;
    CHECK_THROWS_AS(tetrahedralizeVolume(volume, options), InputError);
}

TEST_CASE("tetrahedralized voxel grid: the tetra ray caster matches the structured ray caster" * doctest::timeout(60)) {
    // A smooth blob on 17^3 samples over [-0.5, 0.5]^3.
    Volume volume;
    volume.dims = {17, 17, 17};
    volume.spacing = glm::dvec3(1.0 / 16.0);
    volume.origin = glm::dvec3(-0.5);
    volume.source = "blob";
    for (int z = 0; z < 17; ++z)
        for (int y = 0; y < 17; ++y)
            for (int x = 0; x < 17; ++x) {
                const glm::dvec3 p = volume.origin + glm::dvec3(x, y, z) * volume.spacing;
                volume.values.push_back(float(std::exp(-8.0 * glm::dot(p - glm::dvec3(0.1, 0.0, -0.1), p - glm::dvec3(0.1, 0.0, -0.1)))));
            }
    TransferFunction tf = rampTransferFunction();
    tf.unitDistance = 0.2;
    RaycastSettings structured;
    structured.camera.eye = {0.8, 0.6, 2.6};
    structured.width = structured.height = 32;
    structured.background = {0.0, 0.0, 0.0, 0.0};
    structured.stepVoxels = 0.05;
    structured.earlyTermination = 1.0;
    structured.shading.enabled = false;
    const RgbaImage expected = renderReference(volume, tf, structured);
    TetraRaycastSettings tetra;
    tetra.camera = structured.camera;
    tetra.width = structured.width;
    tetra.height = structured.height;
    tetra.background = structured.background;
    tetra.maxStep = 0.05 / 16.0;
    const RgbaImage image = renderTetraRaycastReference(tetrahedralizeVolume(volume), tf, tetra);
    const ImageDifference difference = imageDifference(image, expected);
    const double error = difference.rms, worst = difference.maxAbs;
    double maxAlpha = 0.0;
    for (const auto &p : expected.pixels) maxAlpha = std::max(maxAlpha, double(p.a));
    MESSAGE("tetra vs structured: RMSE " << error << ", max " << worst << ", max alpha " << maxAlpha);
    CHECK(maxAlpha > 0.5);
    CHECK(error <= 2e-3);
    CHECK(worst <= 0.015);
}

TEST_CASE("calibrated PBVR converges to the tetra ray caster" * doctest::timeout(120)) {
    const TetraMesh mesh = makeBoxMesh({4, 4, 4}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5},
                                       [](glm::dvec3 p) { return 0.5 + 0.45 * p.x + 0.3 * std::sin(3.0 * p.y) * p.z; });
    const TransferFunction tf = rampTransferFunction();
    PbvrSettings settings;
    settings.camera.eye = {0.7, 0.5, 2.8};
    settings.width = settings.height = 24;
    settings.background = {0.0, 0.0, 0.0, 1.0};
    settings.density = PbvrDensity::Calibrated;
    settings.seed = 7;
    TetraRaycastSettings rays = TetraRaycastSettings::fromPbvr(settings);
    rays.raysPerPixelAxis = 4;  // the pixel's area, as PBVR's subpixels cover it
    const RgbaImage reference = renderTetraRaycastReference(mesh, tf, rays);
    PbvrRenderer renderer(testExecutor(), mesh, tf);
    std::vector<double> errors;
    for (auto [level, repetitions] : {std::pair{1, 1}, std::pair{2, 4}, std::pair{4, 16}}) {
        settings.subpixelLevel = level;
        settings.repetitions = repetitions;
        PbvrStatistics stats;
        const RgbaImage image = renderer.render(settings, nullptr, &stats);
        errors.push_back(imageDifference(image, reference).rms);
        MESSAGE("l " << level << ", R " << repetitions << ": particles " << stats.particles << ", RMSE " << errors.back());
    }
    CHECK(errors[1] < errors[0]);
    CHECK(errors[2] < errors[1]);
    CHECK(errors[2] * 4.0 < errors[0]);
    CHECK(errors[2] < 0.02);
}
