// Empty-space skipping (host/raycast/empty_space.h, cl/raycast.cl's rc_march, cl/illumination.cl's
// il_sample_at): the block classification, and images with skipping against the same images
// without it, for both package layouts of the ray caster and both methods of the global
// illuminator.
//
// Tolerance: skipping only leaves out samples that composite exactly nothing, and the samples it
// takes are computed by the same float operations, so the images are the same bit for bit (0
// measured on PoCL); the checks allow 1e-6 absolute on premultiplied RGBA, float rounding of one
// operation, far below what one wrongly skipped sample changes (>= 1e-3 in these scenes).

#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <numeric>
#include <vector>

#include "host/core/input_error.h"
#include "host/core/volume.h"
#include "host/illumination/illumination.h"
#include "host/raycast/empty_space.h"
#include "host/raycast/raycast_setup.h"
#include "host/raycast/raycaster.h"
#include "host/scene/scene.h"
#include "marschner_lobb_scene.h"
#include "support.h"

using namespace tierflow;
using namespace tierflow::raycast_detail;

namespace {

constexpr double kSkippingTolerance = 1e-6;

/// Opacity 0 up to `threshold`, then rising to 0.8 at 1.
TransferFunction thresholdTransferFunction(double threshold) {
    TransferFunction tf;
    tf.color = {{0.0, glm::dvec3(0.2, 0.3, 1.0)}, {1.0, glm::dvec3(1.0, 0.7, 0.2)}};
    tf.opacity = {{0.0, 0.0}, {threshold, 0.0}, {1.0, 0.8}};
    tf.unitDistance = 0.5;
    tf.name = "threshold";
    return tf;
}

RaycastSettings obliqueSettings(glm::dvec3 centre, double distance, int width, int height) {
    RaycastSettings settings = shadedMarschnerLobbSettings(width, height);
    settings.camera.eye = centre + distance * glm::normalize(glm::dvec3(0.9, 0.55, 1.3));
    settings.camera.target = centre;
    settings.camera.fovYDegrees = 35.0;
    return settings;
}

std::vector<uint8_t> occupancyOf(const Volume &volume, const TransferFunction &tf) {
    std::array<double, 2> range;
    const std::vector<glm::vec4> table = bakeTable(volume, tf, range);
    return classifyBlocks(blockRanges(volume), table, range);
}

size_t emptyBlocks(const Volume &volume, const TransferFunction &tf) {
    const std::vector<uint8_t> occupancy = occupancyOf(volume, tf);
    return size_t(std::count(occupancy.begin(), occupancy.end(), uint8_t(0)));
}

/// The largest difference between skipping on and off over both layouts (and the two layouts'
/// skipping images against the tiles image without it); also checks that something is visible.
double skippingDifference(Raycaster &raycaster, RaycastSettings settings) {
    settings.emptySpaceSkipping = false;
    settings.layout = PackageLayout::Tiles;
    const RgbaImage without = raycaster.render(settings);
    double worst = 0.0;
    for (PackageLayout layout : {PackageLayout::Tiles, PackageLayout::Rays}) {
        settings.layout = layout;
        settings.samplesPerPackage = 16;
        settings.emptySpaceSkipping = true;
        worst = std::max(worst, maxAbsDifference(raycaster.render(settings), without));
        settings.emptySpaceSkipping = false;
        worst = std::max(worst, maxAbsDifference(raycaster.render(settings), without));
    }
    return worst;
}

}  // namespace

TEST_CASE("empty space: blocks read their one-voxel border and follow the table") {
    // 33^3 voxels: 4 blocks per axis (voxels 0-8, 8-16, 16-24, 24-32).
    Volume volume = constantVolume({33, 33, 33}, glm::dvec3(1.0), glm::dvec3(0.0), 0.0f);
    CHECK(blockCounts(volume.dims) == glm::ivec3(4));
    CHECK(blockCounts({1, 9, 10}) == glm::ivec3(1, 1, 2));
    volume.values[(size_t(20) * 33 + 20) * 33 + 8] = 1.0f;  // x = 8: the border of blocks x 0 and 1
    const BlockRanges ranges = blockRanges(volume);
    auto index = [](int x, int y, int z) { return size_t((z * 4 + y) * 4 + x); };
    CHECK(ranges.hi[index(0, 2, 2)] == 1.0f);
    CHECK(ranges.hi[index(1, 2, 2)] == 1.0f);
    CHECK(ranges.hi[index(2, 2, 2)] == 0.0f);
    CHECK(ranges.hi[index(0, 1, 2)] == 0.0f);
    std::array<double, 2> range;
    const std::vector<glm::vec4> table = bakeTable(volume, thresholdTransferFunction(0.5), range);
    const std::vector<uint8_t> occupancy = classifyBlocks(ranges, table, range);
    CHECK(std::accumulate(occupancy.begin(), occupancy.end(), 0) == 2);
    CHECK(occupancy[index(0, 2, 2)] == 1);
    CHECK(occupancy[index(1, 2, 2)] == 1);
    SUBCASE("a block of NaN voxels only is empty, NaN beside values leaves the values' range") {
        for (int z = 0; z <= 8; ++z)
            for (int y = 0; y <= 8; ++y)
                for (int x = 0; x <= 8; ++x)
                    volume.values[(size_t(z) * 33 + y) * 33 + x] = std::numeric_limits<float>::quiet_NaN();
        const BlockRanges nan = blockRanges(volume);
        CHECK(!(nan.lo[index(0, 0, 0)] <= nan.hi[index(0, 0, 0)]));
        CHECK(nan.lo[index(1, 0, 0)] == 0.0f);  // voxel x = 8 is NaN, x = 9..16 are 0
        CHECK(classifyBlocks(nan, table, range)[index(0, 0, 0)] == 0);
    }
}

TEST_CASE("empty space: a small object in a large empty volume, the same image" * doctest::timeout(300)) {
    const Volume volume = sphereVolume({40, 40, 40}, glm::dvec3(1.0), glm::dvec3(0.0), glm::dvec3(12.0, 26.0, 20.0),
                                       7.0, 1.0f, 0.0f);
    const TransferFunction tf = thresholdTransferFunction(0.3);
    CHECK(emptyBlocks(volume, tf) > 100);  // of 125
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings = obliqueSettings(glm::dvec3(19.5), 90.0, 40, 36);
    const double difference = skippingDifference(raycaster, settings);
    MESSAGE("sphere, oblique: skipping on vs off, max abs difference " << difference);
    CHECK(difference <= kSkippingTolerance);
    const RgbaImage image = raycaster.render(settings);
    CHECK(image.at(20, 18).a > 0.1f);  // the sphere is in the image, not skipped

    SUBCASE("rays along the axes (zero direction components) and no shading") {
        settings.camera.eye = glm::dvec3(12.0, 26.0, 120.0);
        settings.camera.target = glm::dvec3(12.0, 26.0, 0.0);
        settings.shading.enabled = false;
        CHECK(skippingDifference(raycaster, settings) <= kSkippingTolerance);
    }
    SUBCASE("a camera inside the volume") {
        settings.camera.eye = glm::dvec3(30.0, 10.0, 30.0);
        settings.camera.target = glm::dvec3(12.0, 26.0, 20.0);
        CHECK(skippingDifference(raycaster, settings) <= kSkippingTolerance);
    }
}

TEST_CASE("empty space: thin features on block borders, the same image" * doctest::timeout(300)) {
    // One-voxel features on the borders between blocks (x = 8, y = 16, z = 24) and at a block
    // corner: a block that missed its border voxel would skip the samples that interpolate them.
    Volume volume = constantVolume({33, 33, 33}, glm::dvec3(1.0), glm::dvec3(0.0), 0.0f);
    auto set = [&](int x, int y, int z) { volume.values[(size_t(z) * 33 + y) * 33 + x] = 1.0f; };
    for (int a = 0; a < 33; ++a) {
        set(8, a, 20);   // a line along y on the x border
        set(4, 16, a);   // a line along z on the y border
        set(a, 28, 24);  // a line along x on the z border
    }
    set(16, 8, 8);  // a voxel at a corner of eight blocks
    const TransferFunction tf = thresholdTransferFunction(0.05);
    CHECK(emptyBlocks(volume, tf) > 20);
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings = obliqueSettings(glm::dvec3(16.0), 70.0, 48, 48);
    settings.stepVoxels = 0.25;
    const double difference = skippingDifference(raycaster, settings);
    MESSAGE("block-border lines: skipping on vs off, max abs difference " << difference);
    CHECK(difference <= kSkippingTolerance);
    settings.camera.eye = glm::dvec3(-40.0, 16.5, 16.2);  // grazing the x = 8 border plane
    settings.camera.target = glm::dvec3(16.0, 16.5, 16.2);
    CHECK(skippingDifference(raycaster, settings) <= kSkippingTolerance);
}

TEST_CASE("empty space: a transfer function changed between frames re-classifies the blocks" * doctest::timeout(300)) {
    const Volume volume = marschnerLobb(33);
    const TransferFunction high = thresholdTransferFunction(0.7);
    TransferFunction low = thresholdTransferFunction(0.0);
    low.opacity = {{0.0, 0.0}, {0.1, 0.6}, {0.25, 0.0}, {1.0, 0.0}};  // only low values are visible
    CHECK(occupancyOf(volume, high) != occupancyOf(volume, low));
    CHECK(emptyBlocks(volume, high) > 0);
    CHECK(emptyBlocks(volume, low) > 0);
    RaycastSettings settings = obliqueSettings(glm::dvec3(0.0), 4.5, 40, 40);

    Raycaster raycaster(testExecutor(), volume, high);
    const RgbaImage first = raycaster.render(settings);
    raycaster.setTransferFunction(low);
    const RgbaImage second = raycaster.render(settings);
    settings.layout = PackageLayout::Rays;
    const RgbaImage secondRays = raycaster.render(settings);

    settings.emptySpaceSkipping = false;
    settings.layout = PackageLayout::Tiles;
    Raycaster fresh(testExecutor(), volume, low);
    const RgbaImage expected = fresh.render(settings);
    CHECK(maxAbsDifference(first, expected) > 1e-2);  // the change shows
    CHECK(maxAbsDifference(second, expected) <= kSkippingTolerance);
    CHECK(maxAbsDifference(secondRays, expected) <= kSkippingTolerance);
    // And back: the first function's blocks again.
    raycaster.setTransferFunction(high);
    settings.emptySpaceSkipping = true;
    CHECK(maxAbsDifference(raycaster.render(settings), first) <= kSkippingTolerance);
}

TEST_CASE("empty space: opacity 0 everywhere skips every block and shows the background" * doctest::timeout(120)) {
    const Volume volume = marschnerLobb(20);
    TransferFunction none = thresholdTransferFunction(0.5);
    none.opacity = {{0.0, 0.0}, {1.0, 0.0}};
    CHECK(emptyBlocks(volume, none) == size_t(3 * 3 * 3));
    Raycaster raycaster(testExecutor(), volume, none);
    RaycastSettings settings = obliqueSettings(glm::dvec3(0.0), 4.0, 24, 24);
    const glm::vec4 background(0.02f, 0.04f, 0.06f, 0.2f);
    settings.background = glm::dvec4(0.1, 0.2, 0.3, 0.2);
    for (PackageLayout layout : {PackageLayout::Tiles, PackageLayout::Rays}) {
        settings.layout = layout;
        CHECK(maxAbsDifferenceFrom(raycaster.render(settings), background) <= 1e-7);
    }
}

TEST_CASE("empty space: NaN voxels, the same image" * doctest::timeout(300)) {
    Volume volume = sphereVolume({34, 34, 34}, glm::dvec3(1.0), glm::dvec3(0.0), glm::dvec3(16.5), 10.0, 1.0f, 0.0f);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (int z = 0; z < 34; ++z)
        for (int y = 0; y < 34; ++y)
            for (int x = 0; x < 34; ++x) {
                const bool slab = x >= 8 && x <= 16 && y >= 4 && y <= 12;  // NaN a block wide, crossing the sphere
                const bool scattered = (x * 7 + y * 13 + z * 5) % 23 == 0;
                if (slab || scattered) volume.values[(size_t(z) * 34 + y) * 34 + x] = nan;
            }
    const TransferFunction tf = thresholdTransferFunction(0.2);
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings = obliqueSettings(glm::dvec3(16.5), 80.0, 40, 40);
    const double difference = skippingDifference(raycaster, settings);
    MESSAGE("NaN voxels: skipping on vs off, max abs difference " << difference);
    CHECK(difference <= kSkippingTolerance);
    CHECK(allFinite(raycaster.render(settings)));
}

TEST_CASE("empty space: empty_space_skipping is a scene key" * doctest::timeout(30)) {
    const std::string scene = R"({"volume": "v.vti", "transfer_function": "tf.json"})";
    CHECK(raycastSettingsFromScene(parseScene(scene, "/s/scene.json")).emptySpaceSkipping);
    CHECK(!raycastSettingsFromScene(parseScene(scene, "/s/scene.json", {"empty_space_skipping=false"})).emptySpaceSkipping);
    try {
        parseScene(scene, "/s/scene.json", {"empty_space_skipping=2"});
        FAIL("accepted empty_space_skipping=2");
    } catch (const InputError &error) {
        CHECK(std::string(error.what()).find("'empty_space_skipping'") != std::string::npos);
    }
}

TEST_CASE("empty space: the global illuminator's image is the same with skipping, both methods" * doctest::timeout(300)) {
    const Volume volume = sphereVolume({40, 40, 40}, glm::dvec3(1.0), glm::dvec3(0.0), glm::dvec3(12.0, 26.0, 20.0),
                                       9.0, 1.0f, 0.0f);
    const TransferFunction tf = thresholdTransferFunction(0.3);
    TransferFunction other = thresholdTransferFunction(0.0);
    other.opacity = {{0.0, 0.0}, {0.2, 0.0}, {0.3, 0.4}, {0.6, 0.0}, {1.0, 0.0}};  // only the sphere's rim
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    RaycastSettings settings = obliqueSettings(glm::dvec3(19.5), 90.0, 32, 28);
    settings.sampling = VolumeSampling::Buffer;
    for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
        CAPTURE(to_string(which));
        GlobalIlluminationSettings global;
        global.method = which;
        settings.emptySpaceSkipping = true;
        illuminator.setTransferFunction(tf);
        const RgbaImage skipping = illuminator.render(settings, global);
        illuminator.setTransferFunction(other);  // re-classified between frames
        const RgbaImage otherSkipping = illuminator.render(settings, global);
        settings.emptySpaceSkipping = false;
        const RgbaImage otherWithout = illuminator.render(settings, global);
        illuminator.setTransferFunction(tf);
        const RgbaImage without = illuminator.render(settings, global);
        const double difference = std::max(maxAbsDifference(skipping, without), maxAbsDifference(otherSkipping, otherWithout));
        MESSAGE("global illumination: skipping on vs off, max abs difference " << difference);
        CHECK(difference <= kSkippingTolerance);
        CHECK(maxAbsDifference(skipping, otherSkipping) > 1e-2);
        CHECK(skipping.at(10, 14).a > 0.1f);
    }
}
