// Gradients computed once per volume (host/raycast/gradient_cache.h, cl/raycast.cl's
// rc_cached_gradient): the cache's values, and images with the cached gradient against the
// per-sample gradient for the ray caster and the global illuminator.
//
// Tolerances, on premultiplied RGBA in [0, 1]: the cached gradient is the per-sample one up to
// float rounding and 16-bit storage (about 1.5e-5 of the largest gradient per axis), so the
// normal moves a little where the gradient is small against the largest; measured on PoCL
// (Marschner-Lobb 33^3, 48x40, shaded, two lights): max 1.1e-5, RMSE 1.0e-6; with NaN voxels max
// 1.3e-5; global illumination max 1.9e-5. The checks allow 1e-4 max and 1e-5 RMSE, and 2e-3
// against renderReference (test_raycast.cpp's kernel-vs-reference tolerance).

#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <string>

#include "host/core/input_error.h"
#include "host/core/volume.h"
#include "host/illumination/illumination.h"
#include "host/raycast/gradient_cache.h"
#include "host/raycast/raycaster.h"
#include "host/scene/scene.h"
#include "marschner_lobb_scene.h"
#include "support.h"

using namespace tierflow;

namespace {

constexpr double kCachedMaxTolerance = 1e-4, kCachedRmsTolerance = 1e-5;

/// The image with the cached gradient and with the per-sample one.
std::pair<RgbaImage, RgbaImage> cachedAndPerSample(Raycaster &raycaster, RaycastSettings settings) {
    settings.gradients = GradientMode::Cached;
    RgbaImage cached = raycaster.render(settings);
    settings.gradients = GradientMode::PerSample;
    return {std::move(cached), raycaster.render(settings)};
}

}  // namespace

TEST_CASE("gradient cache: central differences over the spacing, clamped at the edges, 16 bits") {
    // v = 2x - 3y + 0.5z at spacing (1, 2, 0.5): world gradient (2, -1.5, 1) inside.
    Volume volume = constantVolume({6, 5, 4}, glm::dvec3(1.0, 2.0, 0.5), glm::dvec3(0.0), 0.0f);
    for (int z = 0; z < 4; ++z)
        for (int y = 0; y < 5; ++y)
            for (int x = 0; x < 6; ++x) volume.values[(size_t(z) * 5 + y) * 6 + x] = 2.0f * x - 3.0f * y + 0.5f * z;
    const raycast_detail::GradientCache cache = raycast_detail::computeGradientCache(volume);
    auto decoded = [&](int x, int y, int z) {
        const cl_short4 stored = cache.voxels[(size_t(z) * 5 + y) * 6 + x];
        CHECK(stored.s[3] == 0);
        return glm::dvec3(stored.s[0], stored.s[1], stored.s[2]) * glm::dvec3(cache.scale);
    };
    const glm::dvec3 inside = decoded(2, 2, 1);
    CHECK(inside.x == doctest::Approx(2.0).epsilon(1e-6));
    CHECK(inside.y == doctest::Approx(-1.5).epsilon(1e-6));
    CHECK(inside.z == doctest::Approx(1.0).epsilon(1e-6));
    // At an edge the missing neighbour is the edge voxel: half the difference.
    CHECK(decoded(0, 2, 1).x == doctest::Approx(1.0).epsilon(1e-4));
    CHECK(decoded(2, 4, 1).y == doctest::Approx(-0.75).epsilon(1e-4));
    SUBCASE("a NaN neighbour flags the voxel") {
        volume.values[(size_t(1) * 5 + 2) * 6 + 3] = std::numeric_limits<float>::quiet_NaN();
        const raycast_detail::GradientCache withNaN = raycast_detail::computeGradientCache(volume);
        CHECK(withNaN.voxels[(size_t(1) * 5 + 2) * 6 + 2].s[3] == 1);  // x neighbour
        CHECK(withNaN.voxels[(size_t(1) * 5 + 3) * 6 + 3].s[3] == 1);  // y neighbour
        CHECK(withNaN.voxels[(size_t(1) * 5 + 2) * 6 + 3].s[3] == 0);  // its own differences skip it
        CHECK(withNaN.voxels[(size_t(1) * 5 + 0) * 6 + 0].s[3] == 0);
    }
}

TEST_CASE("gradient cache: the image follows the per-sample gradient's" * doctest::timeout(300)) {
    const Volume volume = marschnerLobb(33);
    const TransferFunction tf = marschnerLobbTransferFunction();
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings = shadedMarschnerLobbSettings(48, 40);
    auto [cached, perSample] = cachedAndPerSample(raycaster, settings);
    const double maxDifference = maxAbsDifference(cached, perSample), rms = rmsDifference(cached, perSample);
    MESSAGE("cached vs per-sample gradient: max abs difference " << maxDifference << ", RMSE " << rms);
    CHECK(maxDifference <= kCachedMaxTolerance);
    CHECK(rms <= kCachedRmsTolerance);
    CHECK(maxDifference > 0.0);  // the cache did run
    CHECK(maxAbsDifference(cached, renderReference(volume, tf, settings)) <= 2e-3);

    settings.layout = PackageLayout::Rays;
    settings.gradients = GradientMode::Cached;
    CHECK(maxAbsDifference(raycaster.render(settings), cached) <= 1e-6);
    settings.emptySpaceSkipping = false;
    CHECK(maxAbsDifference(raycaster.render(settings), cached) <= 1e-6);
}

TEST_CASE("gradient cache: NaN voxels leave samples beside them unshaded, as per sample" * doctest::timeout(300)) {
    Volume volume = marschnerLobb(25);
    for (size_t i = 0; i < volume.values.size(); i += 37) volume.values[i] = std::numeric_limits<float>::quiet_NaN();
    const TransferFunction tf = marschnerLobbTransferFunction();
    Raycaster raycaster(testExecutor(), volume, tf);
    auto [cached, perSample] = cachedAndPerSample(raycaster, shadedMarschnerLobbSettings(32, 32));
    CHECK(allFinite(cached));
    MESSAGE("NaN voxels, cached vs per-sample: max abs difference " << maxAbsDifference(cached, perSample));
    CHECK(maxAbsDifference(cached, perSample) <= kCachedMaxTolerance);
}

TEST_CASE("gradient cache: the global illuminator shades from it too" * doctest::timeout(300)) {
    const Volume volume = marschnerLobb(25);
    const TransferFunction tf = marschnerLobbTransferFunction();
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    RaycastSettings settings = shadedMarschnerLobbSettings(32, 32);
    settings.sampling = VolumeSampling::Buffer;
    const GlobalIlluminationSettings global;
    const RgbaImage perSample = illuminator.render(settings, global);
    settings.gradients = GradientMode::Cached;
    const RgbaImage cached = illuminator.render(settings, global);
    MESSAGE("global illumination, cached vs per-sample: max abs difference " << maxAbsDifference(cached, perSample));
    CHECK(maxAbsDifference(cached, perSample) <= kCachedMaxTolerance);
    CHECK(maxAbsDifference(cached, perSample) > 0.0);
}

TEST_CASE("gradient cache: gradients is a scene key" * doctest::timeout(30)) {
    const std::string scene = R"({"volume": "v.vti", "transfer_function": "tf.json"})";
    CHECK(raycastSettingsFromScene(parseScene(scene, "/s/scene.json")).gradients == GradientMode::PerSample);
    CHECK(raycastSettingsFromScene(parseScene(scene, "/s/scene.json", {"gradients=cached"})).gradients ==
          GradientMode::Cached);
    try {
        parseScene(scene, "/s/scene.json", {"gradients=sobel"});
        FAIL("accepted gradients=sobel");
    } catch (const InputError &error) {
        CHECK(std::string(error.what()).find("'gradients'") != std::string::npos);
    }
}
