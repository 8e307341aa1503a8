// Ray-start jitter (cl/raycast.cl's rc_start_offset, raycast_detail::rayStartOffset): the
// offsets, the kernels against renderReference with jitter on, determinism in the seed, and the
// error against a step-1/16 reference with and without jitter.
//
// Tolerances, on premultiplied RGBA in [0, 1]: kernel vs renderReference 2e-3 absolute (as in
// test_raycast.cpp: float vs double), layouts and skipping 1e-6 (the same float operations).

#include <doctest/doctest.h>

#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "host/core/input_error.h"
#include "host/core/volume.h"
#include "host/raycast/raycast_setup.h"
#include "host/raycast/raycaster.h"
#include "host/scene/scene.h"
#include "marschner_lobb_scene.h"
#include "support.h"

using namespace tierflow;

namespace {

/// The RMS over the image of the error averaged over blocks of `size` x `size` pixels: the part of
/// the error that is structure (rings, bands) rather than pixel noise.
double blockAveragedRms(const RgbaImage &image, const RgbaImage &reference, int size) {
    double sum = 0.0;
    int blocks = 0;
    for (int by = 0; by + size <= image.height; by += size)
        for (int bx = 0; bx + size <= image.width; bx += size) {
            for (int c = 0; c < 4; ++c) {
                double error = 0.0;
                for (int y = by; y < by + size; ++y)
                    for (int x = bx; x < bx + size; ++x) error += double(image.at(x, y)[c]) - reference.at(x, y)[c];
                error /= double(size * size);
                sum += error * error;
            }
            ++blocks;
        }
    return std::sqrt(sum / (4.0 * blocks));
}

}  // namespace

TEST_CASE("jitter: offsets are uniforms of the seed's stream, the midpoint without jitter") {
    RaycastSettings settings;
    settings.jitter = false;
    CHECK(raycast_detail::rayStartOffset(settings, 3, 7) == 0.5);
    settings.jitter = true;
    double sum = 0.0, sumOther = 0.0;
    int same = 0;
    const int n = 64;
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            const double offset = raycast_detail::rayStartOffset(settings, x, y);
            CHECK(offset > 0.0);
            CHECK(offset < 1.0);
            CHECK(double(float(offset)) == offset);  // exact in float: the kernel sees the same value
            sum += offset;
            RaycastSettings other = settings;
            other.seed = 2;
            const double otherOffset = raycast_detail::rayStartOffset(other, x, y);
            sumOther += otherOffset;
            if (otherOffset == offset) ++same;
        }
    // The mean of 4096 uniforms: 0.5 within 4.5 standard deviations (0.0045 each).
    CHECK(std::abs(sum / (n * n) - 0.5) < 0.02);
    CHECK(std::abs(sumOther / (n * n) - 0.5) < 0.02);
    CHECK(same < 4);
    CHECK(raycast_detail::rayStartOffset(settings, 5, 9) == raycast_detail::rayStartOffset(settings, 5, 9));
}

TEST_CASE("jitter: the kernels agree with renderReference, layouts and skipping agree, the seed decides" *
          doctest::timeout(300)) {
    const Volume volume = marschnerLobb(32);
    const TransferFunction tf = marschnerLobbTransferFunction();
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings = shadedMarschnerLobbSettings(40, 32);
    REQUIRE(settings.jitter);  // on by default
    const RgbaImage tiles = raycaster.render(settings);
    const double reference = maxAbsDifference(tiles, renderReference(volume, tf, settings));
    MESSAGE("jitter on: kernel vs renderReference, max abs difference " << reference);
    CHECK(reference <= 2e-3);

    settings.layout = PackageLayout::Rays;
    settings.samplesPerPackage = 9;
    CHECK(maxAbsDifference(raycaster.render(settings), tiles) <= 1e-6);
    settings.emptySpaceSkipping = false;
    CHECK(maxAbsDifference(raycaster.render(settings), tiles) <= 1e-6);
    settings.layout = PackageLayout::Tiles;
    CHECK(maxAbsDifference(raycaster.render(settings), tiles) <= 1e-6);
    settings.emptySpaceSkipping = true;

    CHECK(maxAbsDifference(raycaster.render(settings), tiles) == 0.0);  // same seed, same image
    settings.seed = 12345;
    const RgbaImage otherSeed = raycaster.render(settings);
    CHECK(maxAbsDifference(otherSeed, tiles) > 1e-3);
    CHECK(maxAbsDifference(otherSeed, renderReference(volume, tf, settings)) <= 2e-3);
    settings.jitter = false;
    CHECK(maxAbsDifference(raycaster.render(settings), tiles) > 1e-3);
}

/// RMSE (all pixels, and of the error averaged over 4x4 blocks) of the kernel's image at
/// `settings`' step against renderReference at 1/16 of the voxel spacing, without and with jitter.
std::array<double, 4> jitterErrors(const Volume &volume, const TransferFunction &tf, RaycastSettings settings) {
    Raycaster raycaster(testExecutor(), volume, tf);
    const double step = settings.stepVoxels;
    settings.jitter = false;
    settings.stepVoxels = 1.0 / 16.0;
    const RgbaImage fine = renderReference(volume, tf, settings);
    settings.stepVoxels = step;
    const RgbaImage midpoint = raycaster.render(settings);
    settings.jitter = true;
    const RgbaImage jittered = raycaster.render(settings);
    return {rmsDifference(midpoint, fine), rmsDifference(jittered, fine), blockAveragedRms(midpoint, fine, 4),
            blockAveragedRms(jittered, fine, 4)};
}

TEST_CASE("jitter: the error against a step-1/16 reference at equal step, with and without" * doctest::timeout(600)) {
    // Measured on PoCL (64x64): Marschner-Lobb step 0.5 RMSE 0.0041 without, 0.0050 with jitter
    // (4x4-averaged 0.00098, 0.00127: the midpoint rule is second order on smooth data, jitter's
    // per-ray error is noise); the sharp sphere surface step 0.5 RMSE 0.0177, 0.0167 (averaged
    // 0.0099, 0.0063) and step 1 0.040, 0.037 (0.029, 0.019): there the midpoint rule's error is
    // the rings of a common depth, and jitter breaks them into noise that averages away.
    // Bounds: jitter never raises the RMSE beyond 1.5x; on the surface it lowers the averaged error.
    SUBCASE("shaded Marschner-Lobb, smooth data") {
        RaycastSettings settings = shadedMarschnerLobbSettings(64, 64);
        settings.stepVoxels = 0.5;
        const auto e = jitterErrors(marschnerLobb(41), marschnerLobbTransferFunction(), settings);
        MESSAGE("Marschner-Lobb step 0.5: RMSE without jitter " << e[0] << ", with " << e[1] << "; 4x4-averaged "
                                                                << e[2] << ", " << e[3]);
        CHECK(e[1] <= 1.5 * e[0]);
    }
    SUBCASE("a sharp sphere surface, where a common depth draws rings") {
        const Volume volume =
            sphereVolume({40, 40, 40}, glm::dvec3(1.0), glm::dvec3(0.0), glm::dvec3(19.5), 15.0, 1.0f, 0.0f);
        TransferFunction tf = marschnerLobbTransferFunction();
        tf.opacity = {{0.0, 0.0}, {0.45, 0.0}, {0.55, 0.9}, {1.0, 0.9}};
        tf.unitDistance = 1.0;
        for (double step : {0.5, 1.0}) {
            CAPTURE(step);
            RaycastSettings settings = shadedMarschnerLobbSettings(64, 64);
            settings.camera.eye = glm::dvec3(19.5) + 70.0 * glm::normalize(glm::dvec3(0.3, 0.2, 1.0));
            settings.camera.target = glm::dvec3(19.5);
            settings.stepVoxels = step;
            const auto e = jitterErrors(volume, tf, settings);
            MESSAGE("sphere step " << step << ": RMSE without jitter " << e[0] << ", with " << e[1]
                                   << "; 4x4-averaged " << e[2] << ", " << e[3]);
            CHECK(e[1] <= 1.5 * e[0]);
            CHECK(e[3] < 0.8 * e[2]);
        }
    }
}

TEST_CASE("jitter: jitter and seed are scene keys" * doctest::timeout(30)) {
    const std::string scene = R"({"volume": "v.vti", "transfer_function": "tf.json"})";
    const RaycastSettings defaults = raycastSettingsFromScene(parseScene(scene, "/s/scene.json"));
    CHECK(defaults.jitter);
    CHECK(defaults.seed == 1);
    const RaycastSettings set =
        raycastSettingsFromScene(parseScene(scene, "/s/scene.json", {"jitter=false", "seed=77"}));
    CHECK(!set.jitter);
    CHECK(set.seed == 77);
    for (const std::string bad : {"jitter=1", "seed=-1", "seed=0.5"}) {
        CAPTURE(bad);
        try {
            parseScene(scene, "/s/scene.json", {bad});
            FAIL("accepted " << bad);
        } catch (const InputError &error) {
            CHECK(std::string(error.what()).find("'" + bad.substr(0, bad.find('=')) + "'") != std::string::npos);
        }
    }
}
