// Global illumination (cl/illumination.cl through host/illumination.cpp) on the selected device
// (PoCL's CPU device here): the shadow footprint of a dense occluder against a CPU shadow-ray
// ground truth (one light, and each of two lights), global against local illumination without
// shadows, the fallback for lights along the view axis, packages against sweep, two lights as
// the sum of single-light sweeps, and both methods against the double-precision reference of
// the same discrete sum over step sizes, tiny volumes and a camera inside the volume.
//
// Tolerances, on premultiplied RGBA in [0, 1]:
//   kernel vs renderGlobalReference            2e-3 absolute (float vs double, measured below 2e-5)
//   packages vs sweep                          1e-4 absolute (same per-bin arithmetic; the
//                                              compositing sum is a tree in one, a chain in the
//                                              other; measured below 1e-6)
//   pixels per package 1, 3, 64                 0 (the same operations in the same order)
//   two lights vs key + fill - ambient          1e-5 absolute (kernels; measured 1.2e-7), 1e-6
//                                              (reference; float storage, measured 4.5e-8);
//                                              alpha of two vs one light 1e-7 (measured 0)
//   global with the axis fallback vs local     2e-2 absolute, step 0.1 (different sample
//     at a fine step                           positions: synchronized depth planes vs per-ray)
//   shadow footprint                           pixels clearly inside (shadow ray through the
//                                              occluder shrunk by a margin) keep < 5% of the
//                                              light, clearly outside (missing it grown by the
//                                              margin) > 90%; margins 0.05 (light from above),
//                                              0.08 (in the image plane), 0.15 (oblique) world
//                                              units, 1.1 to 3.3 pixels (see kMarginAbove)
// Images are at most 32x32 so a case runs in about a second after PoCL compiles its variant.

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "dispatcher/executor.h"
#include "host/camera.h"
#include "host/illumination.h"
#include "host/raycaster.h"

using namespace tierflow;

namespace {

Executor &testExecutor() {
    static Executor executor(selectDevices(""));
    return executor;
}

double maxAbsDifference(const RgbaImage &a, const RgbaImage &b) {
    REQUIRE(a.width == b.width);
    REQUIRE(a.height == b.height);
    double worst = 0.0;
    for (size_t i = 0; i < a.pixels.size(); ++i)
        for (int c = 0; c < 4; ++c) {
            const double d = std::abs(double(a.pixels[i][c]) - double(b.pixels[i][c]));
            worst = std::isnan(d) ? std::numeric_limits<double>::infinity() : std::max(worst, d);
        }
    return worst;
}

bool allFinite(const RgbaImage &image) {
    return std::all_of(image.pixels.begin(), image.pixels.end(), [](const glm::vec4 &p) {
        return std::isfinite(p.r) && std::isfinite(p.g) && std::isfinite(p.b) && std::isfinite(p.a);
    });
}

/// Volume on [-1, 1]^3 with n^3 samples: 1 inside the occluder box, 0.5 inside the wall, 0 elsewhere.
constexpr glm::dvec3 kOccluderMin{-0.25, 0.3, -0.5}, kOccluderMax{0.25, 0.8, 0.5};
constexpr glm::dvec3 kWallMin{-0.9, -0.9, -0.1}, kWallMax{0.9, 0.1, 0.1};

Volume occluderAndWall(int n, bool withOccluder = true) {
    Volume volume;
    volume.dims = {n, n, n};
    volume.spacing = glm::dvec3(2.0 / (n - 1));
    volume.origin = glm::dvec3(-1.0);
    volume.source = "test:occluder-and-wall";
    volume.values.resize(size_t(n) * n * n);
    auto inside = [](glm::dvec3 p, glm::dvec3 lo, glm::dvec3 hi) {
        return glm::all(glm::greaterThanEqual(p, lo)) && glm::all(glm::lessThanEqual(p, hi));
    };
    for (int z = 0; z < n; ++z)
        for (int y = 0; y < n; ++y)
            for (int x = 0; x < n; ++x) {
                const glm::dvec3 p = volume.origin + glm::dvec3(x, y, z) * volume.spacing;
                float value = 0.0f;
                if (withOccluder && inside(p, kOccluderMin, kOccluderMax)) value = 1.0f;
                if (inside(p, kWallMin, kWallMax)) value = 0.5f;
                volume.values[(size_t(z) * n + y) * n + x] = value;
            }
    return volume;
}

/// Empty at 0, a faint wall at 0.5 (2% per unit), an opaque occluder at 1.
TransferFunction occluderTransferFunction() {
    TransferFunction tf;
    tf.color = {{0.0, glm::dvec3(1.0)}, {1.0, glm::dvec3(1.0)}};
    tf.opacity = {{0.0, 0.0}, {0.5, 0.02}, {0.75, 1.0}, {1.0, 1.0}};
    tf.unitDistance = 1.0;
    tf.name = "occluder";
    return tf;
}

/// Unshaded (colour = table colour * arriving light), so rgb / alpha is the light that arrived.
RaycastSettings frontView(glm::dvec3 lightDirection, int size = 32) {
    RaycastSettings settings;
    settings.camera.eye = glm::dvec3(0.0, 0.0, 4.0);
    settings.camera.target = glm::dvec3(0.0);
    settings.camera.fovYDegrees = 40.0;
    settings.width = settings.height = size;
    settings.shading.enabled = false;
    settings.stepVoxels = 0.5;
    DirectionalLight light;
    light.direction = glm::normalize(lightDirection);
    settings.lights = {light};
    return settings;
}

/// Slab test of a ray against a box; true when it hits for some t in [0, tMax].
bool rayHitsBox(glm::dvec3 origin, glm::dvec3 direction, glm::dvec3 lo, glm::dvec3 hi, double tMax) {
    double tNear = 0.0, tFar = 0.0;
    return intersectBox(origin, direction, lo, hi, tNear, tFar) && tNear <= tMax;
}

/// World distance around the occluder's faces where a pixel is not judged: trilinear fuzz of
/// the 32^3 grid (a voxel is 0.065) plus the model's approximations. Measured on PoCL: light from
/// above passes at 0.04, lights in the image plane at 0.05 to 0.07; lights with a component
/// along the view axis need 0.15 (the radial drift of cl/illumination.cl's parallel scan lines).
/// A pixel at 64x64 is 0.045.
constexpr double kMarginAbove = 0.05, kMarginInPlane = 0.08, kMarginOblique = 0.15;

struct FootprintCount {
    int inside = 0, outside = 0, wrongInside = 0, wrongOutside = 0;
};

/// Where the pixel's ray meets the wall's mid-plane z = 0 inside the wall, a shadow ray towards
/// the light through the occluder (shrunk or grown by `margin`) decides what to expect.
FootprintCount checkFootprint(const RgbaImage &image, const RaycastSettings &settings, double margin) {
    const ViewPlane plane = makeViewPlane(settings.camera, settings.width, settings.height);
    const glm::dvec3 toLight = -glm::normalize(settings.lights.front().direction);
    FootprintCount count;
    for (int y = 0; y < settings.height; ++y)
        for (int x = 0; x < settings.width; ++x) {
            const glm::dvec3 d = plane.rayDirection(x + 0.5, y + 0.5);
            const glm::dvec3 hit = plane.eye + d * (-plane.eye.z / d.z);
            if (hit.x < kWallMin.x + margin || hit.x > kWallMax.x - margin || hit.y < kWallMin.y + margin ||
                hit.y > kWallMax.y - margin)
                continue;
            // Pixels that see the occluder (or its fuzz) in front of the wall judge nothing.
            if (rayHitsBox(plane.eye, d, kOccluderMin - margin, kOccluderMax + margin, 1e9)) continue;
            const glm::vec4 p = image.at(x, y);
            REQUIRE(p.a > 0.0f);
            const double arrived = double(p.r) / double(p.a);
            if (rayHitsBox(hit, toLight, kOccluderMin + margin, kOccluderMax - margin, 10.0)) {
                ++count.inside;
                if (!(arrived < 0.05)) ++count.wrongInside;
            } else if (!rayHitsBox(hit, toLight, kOccluderMin - margin, kOccluderMax + margin, 10.0)) {
                ++count.outside;
                if (!(arrived > 0.90)) ++count.wrongOutside;
            }
        }
    return count;
}

GlobalIlluminationSettings method(IlluminationMethod which, int pixelsPerPackage = 8) {
    GlobalIlluminationSettings global;
    global.method = which;
    global.pixelsPerPackage = pixelsPerPackage;
    return global;
}

/// A shaded scene with structure everywhere: Marschner-Lobb with two lights.
RaycastSettings shadedSettings(int size) {
    RaycastSettings settings;
    settings.camera.eye = glm::dvec3(2.2, 1.6, 2.8);
    settings.camera.fovYDegrees = 40.0;
    settings.width = settings.height = size;
    settings.background = glm::dvec4(0.1, 0.2, 0.3, 0.8);
    DirectionalLight key;
    key.direction = glm::normalize(glm::dvec3(-1.0, -1.0, -0.5));
    DirectionalLight fill;
    fill.direction = glm::normalize(glm::dvec3(1.0, 0.3, -1.0));
    fill.color = glm::dvec3(0.6, 0.7, 1.0);
    fill.intensity = 0.5;
    settings.lights = {key, fill};
    return settings;
}

TransferFunction marschnerLobbTransferFunction() {
    TransferFunction tf;
    tf.color = {{0.0, glm::dvec3(0.2, 0.3, 1.0)}, {0.5, glm::dvec3(0.9, 0.9, 0.2)}, {1.0, glm::dvec3(1.0, 0.2, 0.1)}};
    tf.opacity = {{0.0, 0.0}, {0.4, 0.0}, {0.6, 0.5}, {1.0, 0.9}};
    tf.unitDistance = 0.1;
    return tf;
}

}  // namespace

TEST_CASE("illumination: a dense occluder darkens the shadow-ray footprint, light from above" * doctest::timeout(120)) {
    const Volume volume = occluderAndWall(32);
    const TransferFunction tf = occluderTransferFunction();
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    const RaycastSettings settings = frontView(glm::dvec3(0.0, -1.0, 0.0), 64);
    for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
        CAPTURE(to_string(which));
        const RgbaImage image = illuminator.render(settings, method(which));
        REQUIRE(allFinite(image));
        const FootprintCount count = checkFootprint(image, settings, kMarginAbove);
        MESSAGE("inside " << count.inside << ", outside " << count.outside);
        CHECK(count.inside > 40);
        CHECK(count.outside > 80);
        CHECK(count.wrongInside == 0);
        CHECK(count.wrongOutside == 0);
    }
}

TEST_CASE("illumination: the footprint follows arbitrary light directions" * doctest::timeout(120)) {
    const Volume volume = occluderAndWall(32);
    const TransferFunction tf = occluderTransferFunction();
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    // Diagonal in the image plane (Bresenham with minor steps), mostly downwards with a
    // leftward slope, lights with a component along and against the view axis, and a grazing
    // light from the right, x dominant (every light in the xy-plane grazes the wall).
    for (glm::dvec3 direction : {glm::dvec3(1.0, -1.0, 0.0), glm::dvec3(-0.4, -1.0, 0.0), glm::dvec3(0.3, -1.0, -0.5),
                                 glm::dvec3(-0.2, -1.0, 0.5), glm::dvec3(-1.0, -1.2, 0.0)}) {
        CAPTURE(direction.x);
        CAPTURE(direction.z);
        const RaycastSettings settings = frontView(direction, 64);
        const RgbaImage image = illuminator.render(settings, method(IlluminationMethod::Packages));
        REQUIRE(allFinite(image));
        const FootprintCount count =
            checkFootprint(image, settings, direction.z == 0.0 ? kMarginInPlane : kMarginOblique);
        MESSAGE("inside " << count.inside << ", outside " << count.outside);
        CHECK(count.inside > 15);
        CHECK(count.outside > 80);
        CHECK(count.wrongInside == 0);
        CHECK(count.wrongOutside == 0);
    }
}

TEST_CASE("illumination: without an occluder or along the view axis, global equals local" * doctest::timeout(120)) {
    const TransferFunction tf = occluderTransferFunction();
    const Volume wallOnly = occluderAndWall(32, false);
    GlobalIlluminator illuminator(testExecutor(), wallOnly, tf);
    Raycaster raycaster(testExecutor(), wallOnly, tf);
    RaycastSettings settings = frontView(glm::dvec3(0.0, -1.0, 0.0));
    settings.stepVoxels = 0.1;
    settings.earlyTermination = 1.0;
    const RgbaImage local = raycaster.render(settings);
    // The faint wall shadows itself by at most 1 - 0.98^0.9 (light from above crossing it).
    const RgbaImage global = illuminator.render(settings, method(IlluminationMethod::Packages));
    const double difference = maxAbsDifference(global, local);
    MESSAGE("global vs local, no occluder: " << difference);
    CHECK(difference <= 1e-3);

    // A light along or against the view axis takes the fallback: nothing is read from
    // neighbouring fragments, so even the occluder casts no shadow.
    const Volume volume = occluderAndWall(32);
    GlobalIlluminator withOccluder(testExecutor(), volume, tf);
    Raycaster localWithOccluder(testExecutor(), volume, tf);
    for (glm::dvec3 direction : {glm::dvec3(0.0, 0.0, -1.0), glm::dvec3(0.0, 0.0, 1.0)}) {
        RaycastSettings axis = frontView(direction);
        axis.stepVoxels = 0.1;
        axis.earlyTermination = 1.0;
        for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
            const RgbaImage image = withOccluder.render(axis, method(which));
            REQUIRE(allFinite(image));
            const double axisDifference = maxAbsDifference(image, localWithOccluder.render(axis));
            MESSAGE("global vs local, light along the axis (" << direction.z << "): " << axisDifference);
            CHECK(axisDifference <= 1e-3);
        }
    }
}

TEST_CASE("illumination: lights close to the view axis stay finite and converge to the fallback" * doctest::timeout(120)) {
    const Volume volume = occluderAndWall(32);
    const TransferFunction tf = occluderTransferFunction();
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    const RgbaImage aligned = illuminator.render(frontView(glm::dvec3(0.0, 0.0, -1.0)), method(IlluminationMethod::Packages));
    // Unshaded, so along and against the axis give the same (unshadowed) image. Shadows fade
    // in continuously as the light leaves the axis: the difference grows with the angle,
    // without a jump at the fallback's threshold.
    for (double sign : {-1.0, 1.0}) {
        double previous = 0.0;
        for (double angle : {1e-12, 1e-7, 1e-4, 1e-2, 3e-2, 1e-1, 3e-1}) {
            CAPTURE(angle);
            CAPTURE(sign);
            const RaycastSettings settings = frontView(glm::dvec3(std::sin(angle), 0.0, sign * std::cos(angle)));
            for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
                const RgbaImage image = illuminator.render(settings, method(which));
                REQUIRE(allFinite(image));
                const double difference = maxAbsDifference(image, aligned);
                MESSAGE("angle " << angle << ", sign " << sign << ": difference to the aligned image " << difference);
                if (angle <= 1e-4) CHECK(difference <= 1e-6);
                CHECK(difference >= previous - 1e-6);
                if (which == IlluminationMethod::Sweep) previous = difference;
            }
        }
    }
}

TEST_CASE("illumination: packages and sweep give the same image" * doctest::timeout(120)) {
    const Volume volume = marschnerLobb(24);
    const TransferFunction tf = marschnerLobbTransferFunction();
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    const RaycastSettings settings = shadedSettings(32);
    RunReport sweepReport, packagesReport;
    const RgbaImage sweep = illuminator.render(settings, method(IlluminationMethod::Sweep), &sweepReport);
    const RgbaImage packages = illuminator.render(settings, method(IlluminationMethod::Packages, 8), &packagesReport);
    REQUIRE(allFinite(sweep));
    const double difference = maxAbsDifference(sweep, packages);
    MESSAGE("packages vs sweep: max difference " << difference);
    CHECK(difference <= 1e-4);
    // One generation per scan-line advance and light for the sweep; about majorSize /
    // pixelsPerPackage per light for packages (two lights: two sweeps).
    CHECK(sweepReport.generations == 2 * 32);
    CHECK(packagesReport.generations <= 2 * (32 / 8 + 2));
    for (int pixelsPerPackage : {1, 3, 64})
        CHECK(maxAbsDifference(illuminator.render(settings, method(IlluminationMethod::Packages, pixelsPerPackage)),
                               packages) == 0.0);
    GlobalIlluminationSettings wide = method(IlluminationMethod::Packages);
    wide.groupSize = 128;
    CHECK(maxAbsDifference(illuminator.render(settings, wide), packages) <= 1e-4);
}

TEST_CASE("illumination: one light costs one sweep, each further light one more" * doctest::timeout(120)) {
    const Volume volume = marschnerLobb(16);
    const TransferFunction tf = marschnerLobbTransferFunction();
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    const RaycastSettings two = shadedSettings(24);
    RaycastSettings one = two;
    one.lights.resize(1);
    for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
        CAPTURE(to_string(which));
        RunReport oneReport, twoReport;
        illuminator.render(one, method(which), &oneReport);
        illuminator.render(two, method(which), &twoReport);
        REQUIRE(oneReport.procedures.size() == 1);
        REQUIRE(twoReport.procedures.size() == 1);
        // Both lights sweep along x here (24 steps), so the second sweep repeats the first's launches.
        if (which == IlluminationMethod::Sweep) CHECK(oneReport.generations == 24);
        CHECK(twoReport.procedures[0].launches == 2 * oneReport.procedures[0].launches);
        CHECK(twoReport.generations == 2 * oneReport.generations);
    }
}

TEST_CASE("illumination: two lights give the sum of the single-light images" * doctest::timeout(120)) {
    // Opacity does not depend on lighting, so compositing is linear in the sample colours:
    // image(key, fill) = image(key) + image(fill) - image(ambient and background alone), and
    // the opacity is that of every single-light image. Marschner-Lobb has a gradient wherever
    // it is visible, so no sample takes the unshaded rule (c times the mean arriving light).
    const Volume volume = marschnerLobb(24);
    const TransferFunction tf = marschnerLobbTransferFunction();
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    const RaycastSettings both = shadedSettings(24);
    RaycastSettings keyOnly = both, fillOnly = both, dark = both;
    keyOnly.lights = {both.lights[0]};
    fillOnly.lights = {both.lights[1]};
    dark.lights = {both.lights[0]};
    dark.lights[0].intensity = 0.0;  // ambient and background only, the key's (unused) shadows
    auto linearityError = [](const RgbaImage &sum, const RgbaImage &a, const RgbaImage &b, const RgbaImage &common) {
        double worst = 0.0;
        for (size_t i = 0; i < sum.pixels.size(); ++i)
            for (int c = 0; c < 4; ++c) {
                const double expected =
                    double(a.pixels[i][c]) + double(b.pixels[i][c]) - double(common.pixels[i][c]);
                worst = std::max(worst, std::abs(double(sum.pixels[i][c]) - expected));
            }
        return worst;
    };
    auto alphaDifference = [](const RgbaImage &a, const RgbaImage &b) {
        double worst = 0.0;
        for (size_t i = 0; i < a.pixels.size(); ++i)
            worst = std::max(worst, std::abs(double(a.pixels[i].a) - double(b.pixels[i].a)));
        return worst;
    };
    GlobalIlluminationSettings global = method(IlluminationMethod::Packages);
    global.scattering = 0.5;
    for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
        CAPTURE(to_string(which));
        global.method = which;
        const RgbaImage sum = illuminator.render(both, global);
        const RgbaImage key = illuminator.render(keyOnly, global);
        const RgbaImage fill = illuminator.render(fillOnly, global);
        const RgbaImage common = illuminator.render(dark, global);
        REQUIRE(allFinite(sum));
        const double error = linearityError(sum, key, fill, common);
        MESSAGE(to_string(which) << ": two lights vs key + fill - ambient: " << error);
        CHECK(error <= 1e-5);
        MESSAGE(to_string(which) << ": alpha, two lights vs key alone: " << alphaDifference(sum, key));
        CHECK(alphaDifference(sum, key) <= 1e-7);
        CHECK(alphaDifference(sum, fill) <= 1e-7);
        // The fill light is shadowed too: a light with shadows differs from one without.
        CHECK(maxAbsDifference(sum, key) > 1e-3);
    }
    const RgbaImage reference = renderGlobalReference(volume, tf, both, global);
    const double referenceError =
        linearityError(reference, renderGlobalReference(volume, tf, keyOnly, global),
                       renderGlobalReference(volume, tf, fillOnly, global), renderGlobalReference(volume, tf, dark, global));
    MESSAGE("reference: two lights vs key + fill - ambient: " << referenceError);
    CHECK(referenceError <= 1e-6);  // float storage of the double images
}

TEST_CASE("illumination: each of two lights casts its own footprint" * doctest::timeout(120)) {
    // Unshaded with two lights: rgb / alpha is the mean of the light arriving from each, so a
    // pixel expects 0 where both are blocked, 1/2 where one is, 1 where neither is; each light
    // is judged as in checkFootprint (clearly inside < 5% of it arrives, clearly outside > 90%).
    const Volume volume = occluderAndWall(32);
    const TransferFunction tf = occluderTransferFunction();
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    RaycastSettings settings = frontView(glm::dvec3(0.0, -1.0, 0.0), 64);
    DirectionalLight diagonal;
    diagonal.direction = glm::normalize(glm::dvec3(1.0, -1.0, 0.0));
    settings.lights.push_back(diagonal);
    const double margin = kMarginInPlane;
    const ViewPlane plane = makeViewPlane(settings.camera, settings.width, settings.height);
    for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
        CAPTURE(to_string(which));
        const RgbaImage image = illuminator.render(settings, method(which));
        REQUIRE(allFinite(image));
        int blockedBy[2] = {0, 0}, neither = 0, judged = 0, wrong = 0;
        for (int y = 0; y < settings.height; ++y)
            for (int x = 0; x < settings.width; ++x) {
                const glm::dvec3 d = plane.rayDirection(x + 0.5, y + 0.5);
                const glm::dvec3 hit = plane.eye + d * (-plane.eye.z / d.z);
                if (hit.x < kWallMin.x + margin || hit.x > kWallMax.x - margin || hit.y < kWallMin.y + margin ||
                    hit.y > kWallMax.y - margin)
                    continue;
                if (rayHitsBox(plane.eye, d, kOccluderMin - margin, kOccluderMax + margin, 1e9)) continue;
                double low = 0.0, high = 0.0;
                bool decided = true, blocked[2] = {false, false};
                for (size_t light = 0; light < 2; ++light) {
                    const glm::dvec3 toLight = -glm::normalize(settings.lights[light].direction);
                    if (rayHitsBox(hit, toLight, kOccluderMin + margin, kOccluderMax - margin, 10.0)) {
                        blocked[light] = true;
                        high += 0.05;
                    } else if (!rayHitsBox(hit, toLight, kOccluderMin - margin, kOccluderMax + margin, 10.0)) {
                        low += 0.90;
                        high += 1.0;
                    } else {
                        decided = false;
                    }
                }
                if (!decided) continue;
                const glm::vec4 p = image.at(x, y);
                REQUIRE(p.a > 0.0f);
                const double arrived = double(p.r) / double(p.a);
                ++judged;
                if (!(arrived >= low / 2.0 && arrived <= high / 2.0 + 1e-6)) ++wrong;
                if (blocked[0] && !blocked[1]) ++blockedBy[0];
                if (blocked[1] && !blocked[0]) ++blockedBy[1];
                if (!blocked[0] && !blocked[1]) ++neither;
            }
        MESSAGE("judged " << judged << ": blocked by above only " << blockedBy[0] << ", by the diagonal only "
                          << blockedBy[1] << ", by neither " << neither);
        CHECK(blockedBy[0] > 15);
        CHECK(blockedBy[1] > 15);
        CHECK(neither > 40);
        CHECK(wrong == 0);
    }
}

TEST_CASE("illumination: the kernels agree with renderGlobalReference" * doctest::timeout(120)) {
    const TransferFunction tf = marschnerLobbTransferFunction();
    const double tolerance = 2e-3;
    SUBCASE("shaded, two lights, scattering") {
        const Volume volume = marschnerLobb(24);
        GlobalIlluminator illuminator(testExecutor(), volume, tf);
        const RaycastSettings settings = shadedSettings(24);
        GlobalIlluminationSettings global = method(IlluminationMethod::Packages);
        global.scattering = 0.5;
        const RgbaImage reference = renderGlobalReference(volume, tf, settings, global);
        for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
            global.method = which;
            const double difference = maxAbsDifference(illuminator.render(settings, global), reference);
            MESSAGE(to_string(which) << " vs reference: " << difference);
            CHECK(difference <= tolerance);
        }
    }
    SUBCASE("step sizes from 1/100 to 10 voxels") {
        const Volume volume = marschnerLobb(8);
        GlobalIlluminator illuminator(testExecutor(), volume, tf);
        for (double stepVoxels : {0.01, 0.1, 1.0, 10.0}) {
            CAPTURE(stepVoxels);
            RaycastSettings settings = shadedSettings(16);
            settings.stepVoxels = stepVoxels;
            const GlobalIlluminationSettings global = method(IlluminationMethod::Packages);
            const RgbaImage image = illuminator.render(settings, global);
            REQUIRE(allFinite(image));
            const double difference = maxAbsDifference(image, renderGlobalReference(volume, tf, settings, global));
            MESSAGE("step " << stepVoxels << ": " << difference);
            CHECK(difference <= tolerance);
        }
    }
    SUBCASE("a 2x2x2 volume, thinner than one step") {
        Volume volume;
        volume.dims = {2, 2, 2};
        volume.spacing = glm::dvec3(1.0);
        volume.origin = glm::dvec3(-0.5);
        volume.values = {0.0f, 1.0f, 0.5f, 0.8f, 0.9f, 0.2f, 1.0f, 0.7f};
        volume.source = "test:2x2x2";
        GlobalIlluminator illuminator(testExecutor(), volume, tf);
        RaycastSettings settings = shadedSettings(16);
        settings.stepVoxels = 3.0;
        for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
            const RgbaImage image = illuminator.render(settings, method(which));
            REQUIRE(allFinite(image));
            CHECK(maxAbsDifference(image, renderGlobalReference(volume, tf, settings, method(which))) <= tolerance);
        }
    }
    SUBCASE("a camera inside the volume") {
        const Volume volume = marschnerLobb(16);
        GlobalIlluminator illuminator(testExecutor(), volume, tf);
        RaycastSettings settings = shadedSettings(16);
        settings.camera.eye = glm::dvec3(0.2, 0.1, 0.3);
        settings.camera.fovYDegrees = 60.0;
        const RgbaImage image = illuminator.render(settings, method(IlluminationMethod::Packages));
        REQUIRE(allFinite(image));
        CHECK(maxAbsDifference(image, renderGlobalReference(volume, tf, settings, method(IlluminationMethod::Packages))) <=
              tolerance);
    }
}

TEST_CASE("illumination: the shadow map holds the occluder's opacity" * doctest::timeout(120)) {
    const Volume volume = occluderAndWall(32);
    const TransferFunction tf = occluderTransferFunction();
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    const RaycastSettings settings = frontView(glm::dvec3(0.0, -1.0, 0.0));
    ShadowMapImage map, referenceMap;
    illuminator.render(settings, method(IlluminationMethod::Packages), nullptr, &map);
    renderGlobalReference(volume, tf, settings, method(IlluminationMethod::Packages), &referenceMap);
    REQUIRE(map.fragments == 32);  // light from above: one fragment per column
    REQUIRE(map.entries.size() == referenceMap.entries.size());
    double worst = 0.0, opaque = 0.0;
    for (size_t i = 0; i < map.entries.size(); ++i) {
        for (int c = 0; c < 4; ++c) worst = std::max(worst, double(std::abs(map.entries[i][c] - referenceMap.entries[i][c])));
        opaque = std::max(opaque, double(map.entries[i].a));
    }
    CHECK(worst <= 2e-3);
    CHECK(opaque > 0.99);  // the central columns end below the occluder
}

// Every package emits at most its own successor, so the queues sized for the initial packages
// never overflow, whatever the executor's initial capacity.
TEST_CASE("illumination: a small initial queue capacity changes nothing" * doctest::timeout(120)) {
    const Volume volume = marschnerLobb(16);
    const TransferFunction tf = marschnerLobbTransferFunction();
    const RaycastSettings settings = shadedSettings(24);
    GlobalIlluminator roomy(testExecutor(), volume, tf);
    ExecutorOptions options;
    options.initialQueueCapacity = 2;
    Executor cramped(selectDevices(""), options);
    GlobalIlluminator small(cramped, volume, tf);
    for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
        CAPTURE(to_string(which));
        RunReport report;
        const RgbaImage image = small.render(settings, method(which, 2), &report);
        CHECK(report.queueGrowths == 0);
        CHECK(maxAbsDifference(image, roomy.render(settings, method(which, 2))) == 0.0);
    }
}
