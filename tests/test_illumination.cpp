// Global illumination (cl/illumination.cl through host/illumination/illumination.cpp) on the selected device
// (PoCL's CPU device here): the shadow footprint of a dense occluder against a CPU shadow-ray
// ground truth (one light, and each of two lights), global against local illumination without
// shadows, lights along the view axis (analytic slabs, reference) and near it (convergence),
// merged fragments and coarser shadow arrays (against the reference and the default), the
// scene keys, the split over two devices, packages against sweep, two lights as
// the sum of single-light sweeps, and both methods against the double-precision reference of
// the same discrete sum over step sizes, tiny volumes and a camera inside the volume.
//
// Tolerances, on premultiplied RGBA in [0, 1]:
//   kernel vs renderGlobalReference            2e-3 absolute (float vs double, measured below 2e-5),
//                                              volumes sampled from buffers (float weights); from
//                                              3D images 2e-2 on GPUs (8-bit weights; H100: 6.6e-3)
//   group size 1 vs sweep                      0 (the same code, il_march)
//   packages vs sweep                          1e-4 absolute (same per-bin arithmetic; the
//                                              compositing sum is a radix-8 reduction in one, a
//                                              chain in the other; measured below 1e-6)
//   pixels per package 1, 3, 64                 0 (the same operations in the same order)
//   two lights vs key + fill - ambient          1e-5 absolute (kernels; measured 1.2e-7), 1e-6
//                                              (reference; float storage, measured 4.5e-8);
//                                              alpha of two vs one light 1e-7 (measured 0)
//   global without occluder vs local           1e-3 absolute, step 0.1
//   along-axis slabs vs exp(-tau)              0.03 in tau (see the case)
//   near-axis vs along-axis image              0.4 * angle + 1e-5 (see the case)
//   merged / coarser shadow vs default         RMSE 0.02 (measured 0.014 at most)
//   two devices vs one                         1e-6 absolute (the same operations; measured 0)
//   shadow footprint                           pixels clearly inside (shadow ray through the
//                                              occluder shrunk by a margin) keep < 5% of the
//                                              light, clearly outside (missing it grown by the
//                                              margin) > 90%; margins 0.05 (light from above),
//                                              0.08 (in the image plane), 0.15 (oblique) world
//                                              units, 1.1 to 3.3 pixels (see kMarginAbove)
// Images are at most 64x64 so a case runs in about a second after PoCL compiles its variant.

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

#include "dispatcher/executor.h"
#include "host/core/camera.h"
#include "host/illumination/illumination.h"
#include "host/core/input_error.h"
#include "host/raycast/raycaster.h"
#include "host/scene/scene.h"
#include "support.h"
#include "marschner_lobb_scene.h"

using namespace tierflow;

namespace {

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
    settings.sampling = VolumeSampling::Buffer;  // float interpolation everywhere (see shadedSettings)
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
/// Where pixel (x, y)'s ray meets the wall's front (z = 0), when that is at least `margin` inside the
/// wall's edges and the ray passes clear of the occluder and its fuzz: the pixels a test judges.
std::optional<glm::dvec3> judgedWallPoint(const ViewPlane &plane, int x, int y, double margin) {
    const glm::dvec3 d = plane.rayDirection(x + 0.5, y + 0.5);
    const glm::dvec3 hit = plane.eye + d * (-plane.eye.z / d.z);
    if (hit.x < kWallMin.x + margin || hit.x > kWallMax.x - margin || hit.y < kWallMin.y + margin ||
        hit.y > kWallMax.y - margin)
        return std::nullopt;
    if (rayHitsBox(plane.eye, d, kOccluderMin - margin, kOccluderMax + margin, 1e9)) return std::nullopt;
    return hit;
}

FootprintCount checkFootprint(const RgbaImage &image, const RaycastSettings &settings, double margin) {
    const ViewPlane plane = makeViewPlane(settings.camera, settings.width, settings.height);
    const glm::dvec3 toLight = -glm::normalize(settings.lights.front().direction);
    FootprintCount count;
    for (int y = 0; y < settings.height; ++y)
        for (int x = 0; x < settings.width; ++x) {
            const std::optional<glm::dvec3> seen = judgedWallPoint(plane, x, y, margin);
            if (!seen) continue;
            const glm::dvec3 hit = *seen;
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

/// Enough pixels judged on both sides of the shadow's edge, and none of them wrong.
void checkCounts(const FootprintCount &count, int insideAtLeast) {
    MESSAGE("inside " << count.inside << ", outside " << count.outside);
    CHECK(count.inside > insideAtLeast);
    CHECK(count.outside > 80);
    CHECK(count.wrongInside == 0);
    CHECK(count.wrongOutside == 0);
}

GlobalIlluminationSettings method(IlluminationMethod which, int pixelsPerPackage = 8) {
    GlobalIlluminationSettings global;
    global.method = which;
    global.pixelsPerPackage = pixelsPerPackage;
    return global;
}

/// Fragment merging and bin sampling as the merge cases sweep them: the packages method, 3 pixels
/// a package, some scattering.
struct MergeSetting {
    int fragments, samples;
};
GlobalIlluminationSettings mergedPackages(MergeSetting setting) {
    GlobalIlluminationSettings global = method(IlluminationMethod::Packages, 3);
    global.fragmentsPerArray = setting.fragments;
    global.samplesPerBin = setting.samples;
    global.scattering = 0.25;
    return global;
}

/// A shaded scene with structure everywhere: Marschner-Lobb with two lights.
RaycastSettings shadedSettings(int size) {
    RaycastSettings settings;
    settings.camera.eye = glm::dvec3(2.2, 1.6, 2.8);
    settings.camera.fovYDegrees = 40.0;
    settings.width = settings.height = size;
    settings.background = glm::dvec4(0.1, 0.2, 0.3, 0.8);
    // The references interpolate in double: compare against float interpolation, which buffers
    // give on every device. A GPU would pick images, whose 8-bit weights are tested on their own.
    settings.sampling = VolumeSampling::Buffer;
    settings.lights = keyAndFillLights();
    return settings;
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
        checkCounts(count, 40);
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
        checkCounts(count, 15);
    }
}

TEST_CASE("illumination: without an occluder, global equals local" * doctest::timeout(120)) {
    const TransferFunction tf = occluderTransferFunction();
    const Volume wallOnly = occluderAndWall(32, false);
    GlobalIlluminator illuminator(testExecutor(), wallOnly, tf);
    Raycaster raycaster(testExecutor(), wallOnly, tf);
    RaycastSettings settings = frontView(glm::dvec3(0.0, -1.0, 0.0));
    settings.stepVoxels = 0.1;
    settings.earlyTermination = 1.0;
    settings.jitter = false;  // the global illuminator's rays sample common depth planes
    const RgbaImage local = raycaster.render(settings);
    // The faint wall shadows itself by at most 1 - 0.98^0.9 (light from above crossing it).
    const RgbaImage global = illuminator.render(settings, method(IlluminationMethod::Packages));
    const double difference = maxAbsDifference(global, local);
    MESSAGE("global vs local, no occluder: " << difference);
    CHECK(difference <= 1e-3);
}

namespace {

/// Two slabs across the view axis on a 32^3 grid over [-1, 1]^3, each `voxels` voxels thick in z
/// and spanning [-0.9, 0.9] in x and y: the dense one (value 0.5, red) from voxel index `dense`,
/// the faint one (value 1, green) from `faint`; a negative index leaves that slab out. Slab faces
/// lie half-way between voxels, where the interpolated value crosses the opacity steps of
/// slabsTransferFunction (0.25 and 0.925), so each slab's optical thickness is `voxels` spacings.
Volume slabs(int dense, int faint, int voxels = 6) {
    const int n = 32;
    Volume volume;
    volume.dims = {n, n, n};
    volume.spacing = glm::dvec3(2.0 / (n - 1));
    volume.origin = glm::dvec3(-1.0);
    volume.source = "test:slabs";
    volume.values.assign(size_t(n) * n * n, 0.0f);
    for (int z = 0; z < n; ++z)
        for (int y = 0; y < n; ++y)
            for (int x = 0; x < n; ++x) {
                const double px = -1.0 + x * volume.spacing.x, py = -1.0 + y * volume.spacing.y;
                if (std::abs(px) > 0.9 || std::abs(py) > 0.9) continue;
                float value = 0.0f;
                if (dense >= 0 && z >= dense && z < dense + voxels) value = 0.5f;
                if (faint >= 0 && z >= faint && z < faint + voxels) value = 1.0f;
                volume.values[(size_t(z) * n + y) * n + x] = value;
            }
    return volume;
}

constexpr double kDenseOpacity = 0.918, kFaintOpacity = 0.3;  // per unit length (unit distance 1)

/// Red and dense around 0.5, green and faint at 1; the dense slab's edges (values below 0.5)
/// never reach green, the faint slab's edges cross the red band identically with and without
/// the dense slab, so the green channel is the faint slab's alone.
TransferFunction slabsTransferFunction() {
    TransferFunction tf;
    tf.color = {{0.0, glm::dvec3(1.0, 0.0, 0.0)}, {0.75, glm::dvec3(1.0, 0.0, 0.0)}, {0.9, glm::dvec3(0.0, 1.0, 0.0)},
                {1.0, glm::dvec3(0.0, 1.0, 0.0)}};
    tf.opacity = {{0.0, 0.0},           {0.249, 0.0}, {0.251, kDenseOpacity}, {0.749, kDenseOpacity},
                  {0.751, 0.0},         {0.924, 0.0}, {0.926, kFaintOpacity}, {1.0, kFaintOpacity}};
    tf.unitDistance = 1.0;
    tf.name = "slabs";
    return tf;
}

}  // namespace

TEST_CASE("illumination: a light along the view axis is transported along each ray (analytic slabs)" *
          doctest::timeout(120)) {
    // A dense slab between the light and a faint slab darkens the faint one by exp(-tau), tau =
    // -ln(1 - 0.918) * 6 voxels (0.387 world units) = 0.97: for a headlight the dense slab is in
    // front of the faint one, for light from behind behind it. Depth bins are planes across the
    // axis and the slabs are too, so every ray's bins see the same optical thickness: the green
    // (faint slab) channel with the dense slab, over the one without it, and over the dense
    // slab's view transmittance (1 - its alpha) for the headlight, whose view passes it too, is
    // the light transmittance. Tolerance: 0.03 in tau (the depth bins, dz = 0.1 voxel, put each
    // face up to half a bin off: 2 * 0.5 * 0.0065 / 0.387 * tau = 0.016), measured below 0.01.
    // A light 0.03 rad off the axis must darken the slab uniformly too (no stripes): every pixel
    // but the first three of each fragment stays within 0.01 of tau (measured 0.003); those see
    // the clear light that enters the image at the fragment's start (0.06 at the second pixel,
    // 0.007 at the third: only frustum content casts shadows).
    const TransferFunction tf = slabsTransferFunction();
    const double spacing = 2.0 / 31.0;
    const double tau = -std::log(1.0 - kDenseOpacity) * 6.0 * spacing;
    struct Light {
        double angle, sign;
    };
    for (const auto [angle, sign] : {Light{0.0, 1.0}, Light{0.0, -1.0}, Light{0.03, 1.0}, Light{0.03, -1.0}}) {
        CAPTURE(angle);
        CAPTURE(sign);
        // Camera on +z looking down -z: the headlight travels -z, light from behind +z. The dense
        // slab sits between the light and the faint slab.
        const bool headlight = sign > 0.0;
        const int dense = headlight ? 20 : 6, faint = headlight ? 6 : 20;
        RaycastSettings settings = frontView(glm::dvec3(std::sin(angle), 0.0, -sign * std::cos(angle)), 16);
        settings.camera.fovYDegrees = 20.0;
        settings.stepVoxels = 0.1;
        const Volume both = slabs(dense, faint), faintOnly = slabs(-1, faint), denseOnly = slabs(dense, -1);
        GlobalIlluminator withBoth(testExecutor(), both, tf), withFaint(testExecutor(), faintOnly, tf),
            withDense(testExecutor(), denseOnly, tf);
        for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
            CAPTURE(to_string(which));
            const RgbaImage image = withBoth.render(settings, method(which));
            const RgbaImage reference = withFaint.render(settings, method(which));
            const RgbaImage occluder = withDense.render(settings, method(which));
            REQUIRE(allFinite(image));
            double worst = 0.0;
            for (size_t i = 0; i < image.pixels.size(); ++i) {
                const int x = int(i) % image.width;
                if (angle > 0.0 && x < 3) continue;  // the light travels +x: fragments start at x = 0
                const double viewTransmittance = headlight ? 1.0 - double(occluder.pixels[i].a) : 1.0;
                REQUIRE(reference.pixels[i].g > 0.05f);
                const double transmittance = double(image.pixels[i].g) / (double(reference.pixels[i].g) * viewTransmittance);
                REQUIRE(transmittance > 0.0);
                worst = std::max(worst, std::abs(-std::log(transmittance) - tau));
            }
            MESSAGE(to_string(which) << std::string(headlight ? ", headlight" : ", light from behind") << ", angle "
                                     << angle << ": tau " << tau << ", largest error " << worst);
            CHECK(worst <= (angle > 0.0 ? 0.01 : 0.03));
            // Without the dense slab the faint one still shades itself: darker than local.
            CHECK(reference.pixels[0].g < 0.999f * reference.pixels[0].a);
        }
    }
}

TEST_CASE("illumination: lights along the view axis agree with renderGlobalReference" * doctest::timeout(120)) {
    // Both signs, both methods, an occluder scene (unshaded) and a shaded, scattering one:
    // tolerance 2e-3 as for every kernel against the reference (float vs double).
    const Volume occluders = occluderAndWall(32);
    const TransferFunction occluderTf = occluderTransferFunction();
    const Volume lobb = marschnerLobb(16);
    const TransferFunction lobbTf = marschnerLobbTransferFunction();
    GlobalIlluminator occluderIlluminator(testExecutor(), occluders, occluderTf);
    GlobalIlluminator lobbIlluminator(testExecutor(), lobb, lobbTf);
    for (double sign : {1.0, -1.0}) {
        CAPTURE(sign);
        const RaycastSettings unshaded = frontView(glm::dvec3(0.0, 0.0, -sign), 24);
        RaycastSettings shaded = shadedSettings(16);
        shaded.lights.resize(1);
        shaded.lights[0].direction = sign * glm::normalize(shaded.camera.target - shaded.camera.eye);
        for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
            CAPTURE(to_string(which));
            GlobalIlluminationSettings global = method(which);
            const RgbaImage image = occluderIlluminator.render(unshaded, global);
            REQUIRE(allFinite(image));
            const double unshadedDifference =
                maxAbsDifference(image, renderGlobalReference(occluders, occluderTf, unshaded, global));
            global.scattering = 0.5;
            const RgbaImage shadedImage = lobbIlluminator.render(shaded, global);
            REQUIRE(allFinite(shadedImage));
            const double shadedDifference = maxAbsDifference(shadedImage, renderGlobalReference(lobb, lobbTf, shaded, global));
            MESSAGE(to_string(which) << ", sign " << sign << ": occluder " << unshadedDifference << ", shaded "
                                     << shadedDifference);
            CHECK(unshadedDifference <= 2e-3);
            CHECK(shadedDifference <= 2e-3);
        }
    }
    // The occluder shadows the wall behind it for a headlight: global is darker than local.
    Raycaster raycaster(testExecutor(), occluders, occluderTf);
    RaycastSettings headlight = frontView(glm::dvec3(0.0, 0.0, -1.0), 24);
    headlight.earlyTermination = 1.0;
    CHECK(maxAbsDifference(occluderIlluminator.render(headlight, method(IlluminationMethod::Packages)),
                           raycaster.render(headlight)) > 0.1);
}

TEST_CASE("illumination: lights close to the view axis converge to the along-axis image" * doctest::timeout(120)) {
    // The neighbouring-ray share f of the inflow is proportional to the light's angle to the
    // axis, so the image converges linearly: max |image(angle) - image(0)| <= 0.4 * angle + 1e-5
    // (measured 0.09 * angle for the headlight side, 0.27 * angle for light from behind on this
    // scene; 1e-5 for float rounding), finite at every angle, and
    // across the hand-over between neighbouring-ray and along-ray transport (each bin's at its
    // own angle) the image changes by at most 1.5 per radian between angles 0.05 apart (measured
    // below 1.0): no jump, no stripes.
    const Volume volume = occluderAndWall(32);
    const TransferFunction tf = occluderTransferFunction();
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    for (double sign : {-1.0, 1.0}) {
        const RgbaImage aligned =
            illuminator.render(frontView(glm::dvec3(0.0, 0.0, sign), 24), method(IlluminationMethod::Packages));
        for (double angle : {1e-12, 1e-7, 1e-4, 1e-2, 3e-2}) {
            CAPTURE(angle);
            CAPTURE(sign);
            const RaycastSettings settings = frontView(glm::dvec3(std::sin(angle), 0.0, sign * std::cos(angle)), 24);
            for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
                const RgbaImage image = illuminator.render(settings, method(which));
                REQUIRE(allFinite(image));
                const double difference = maxAbsDifference(image, aligned);
                MESSAGE("angle " << angle << ", sign " << sign << ": difference to the along-axis image " << difference);
                CHECK(difference <= 0.4 * angle + 1e-5);
            }
        }
        RgbaImage previous = aligned;
        double steepest = 0.0;
        for (int i = 1; i <= 16; ++i) {
            const double angle = 0.05 * i;
            const RgbaImage image =
                illuminator.render(frontView(glm::dvec3(std::sin(angle), 0.0, sign * std::cos(angle)), 24),
                                   method(IlluminationMethod::Packages));
            REQUIRE(allFinite(image));
            steepest = std::max(steepest, maxAbsDifference(image, previous) / 0.05);
            previous = image;
        }
        MESSAGE("sign " << sign << ": steepest change over angles 0 to 0.8: " << steepest << " per radian");
        CHECK(steepest <= 1.5);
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

TEST_CASE("illumination: one work-item per package (group size 1) gives the sweep's image bit for bit" *
          doctest::timeout(300)) {
    // Group size 1 marches each package's rays with the sweep's own code (cl/illumination.cl's
    // il_march, which both call), so the images are equal exactly, for every merge setting, both
    // light orders and a camera inside the volume; against the group-parallel form (radix-8
    // compositing) 1e-4 as packages vs sweep above, and against the reference 2e-3. The
    // Marschner-Lobb volume is not empty at its box's faces, so a box clip (il_box_bins) that
    // dropped a sample would show against the group form, which does not clip.
    const Volume volume = marschnerLobb(24);
    const TransferFunction tf = marschnerLobbTransferFunction();
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    RaycastSettings oblique = shadedSettings(24);
    RaycastSettings alongAxis = shadedSettings(20);
    alongAxis.lights.resize(1);
    alongAxis.lights[0].direction = -glm::normalize(alongAxis.camera.target - alongAxis.camera.eye);  // towards the eye
    RaycastSettings inside = shadedSettings(20);
    inside.camera.eye = glm::dvec3(0.2, 0.1, 0.3);
    inside.camera.fovYDegrees = 60.0;
    for (const RaycastSettings *settings : {&oblique, &alongAxis, &inside})
        for (MergeSetting setting : {MergeSetting{1, 1}, MergeSetting{2, 2}, MergeSetting{4, 1}, MergeSetting{1, 8}}) {
            CAPTURE(settings->width);
            CAPTURE(setting.fragments);
            CAPTURE(setting.samples);
            GlobalIlluminationSettings global = mergedPackages(setting);
            const RgbaImage grouped = illuminator.render(*settings, global);
            global.groupSize = 1;
            const RgbaImage single = illuminator.render(*settings, global);
            global.pixelsPerPackage = 64;
            const RgbaImage singleLong = illuminator.render(*settings, global);
            global.method = IlluminationMethod::Sweep;
            const RgbaImage sweep = illuminator.render(*settings, global);
            REQUIRE(allFinite(single));
            const double toGrouped = maxAbsDifference(single, grouped);
            const double toReference = maxAbsDifference(single, renderGlobalReference(volume, tf, *settings, global));
            MESSAGE("group size 1: vs sweep " << maxAbsDifference(single, sweep) << ", vs group size 64 " << toGrouped
                                              << ", vs reference " << toReference);
            CHECK(maxAbsDifference(single, sweep) == 0.0);
            CHECK(maxAbsDifference(singleLong, single) == 0.0);
            CHECK(toGrouped <= 1e-4);
            CHECK(toReference <= 2e-3);
        }
    GlobalIlluminationSettings bad;
    for (int groupSize : {0, 2, 16, 48, 2048}) {
        bad.groupSize = groupSize;
        CHECK_THROWS_AS(illuminator.render(oblique, bad), InputError);
    }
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
                const std::optional<glm::dvec3> seen = judgedWallPoint(plane, x, y, margin);
                if (!seen) continue;
                const glm::dvec3 hit = *seen;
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
    SUBCASE("sampled from a 3D image") {
        const DeviceCapabilities &caps = testExecutor().device(0).caps();
        if (!caps.images) {
            MESSAGE("skipped: " << caps.name << " has no image support");
            return;
        }
        const Volume volume = marschnerLobb(24);
        GlobalIlluminator illuminator(testExecutor(), volume, tf);
        RaycastSettings settings = shadedSettings(24);
        settings.sampling = VolumeSampling::Image;
        // GPUs interpolate images with 8-bit fixed-point weights; CPU implementations in float.
        const double imageTolerance = caps.type == DeviceType::Gpu ? 2e-2 : tolerance;
        const GlobalIlluminationSettings global = method(IlluminationMethod::Packages);
        const double difference =
            maxAbsDifference(illuminator.render(settings, global), renderGlobalReference(volume, tf, settings, global));
        MESSAGE("image sampling vs reference: " << difference);
        CHECK(difference <= imageTolerance);
    }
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

TEST_CASE("illumination: merged fragments and coarser shadow arrays follow the reference and change little" *
          doctest::timeout(400)) {
    // Each setting against the reference evaluating the same merged model (2e-3, float vs
    // double; measured 5e-6), packages against sweep (1e-4; measured 2.4e-7), and against the
    // default setting: RMSE <= 0.02 on a shaded Marschner-Lobb with two oblique lights
    // (measured 0.0063 for two merged fragments, 0.014 for four, 0.0007 and 0.0063 for 1/2 and
    // 1/8 shadow resolution: the shadow blurs by about one pixel or one shadow bin).
    const Volume volume = marschnerLobb(24);
    const TransferFunction tf = marschnerLobbTransferFunction();
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    const RaycastSettings settings = shadedSettings(24);
    const RgbaImage standard = illuminator.render(settings, method(IlluminationMethod::Packages));
    SUBCASE("each setting") {
        for (MergeSetting setting :
             {MergeSetting{2, 1}, MergeSetting{4, 1}, MergeSetting{1, 2}, MergeSetting{1, 8}, MergeSetting{2, 2}}) {
            CAPTURE(setting.fragments);
            CAPTURE(setting.samples);
            GlobalIlluminationSettings global = mergedPackages(setting);
            const RgbaImage reference = renderGlobalReference(volume, tf, settings, global);
            RunReport packagesReport;
            const RgbaImage packages = illuminator.render(settings, global, &packagesReport);
            global.method = IlluminationMethod::Sweep;
            const RgbaImage sweep = illuminator.render(settings, global);
            REQUIRE(allFinite(packages));
            const double toReference = maxAbsDifference(packages, reference), sweepToReference = maxAbsDifference(sweep, reference);
            const double methods = maxAbsDifference(packages, sweep);
            global.scattering = 0.0;
            const double toStandard = rmsDifference(illuminator.render(settings, global), standard);
            MESSAGE("fragments per array " << setting.fragments << ", samples per bin " << setting.samples
                                           << ": packages vs reference " << toReference << ", sweep vs reference "
                                           << sweepToReference << ", packages vs sweep " << methods
                                           << ", RMSE vs default " << toStandard);
            CHECK(toReference <= 2e-3);
            CHECK(sweepToReference <= 2e-3);
            CHECK(methods <= 1e-4);
            CHECK(toStandard <= 0.02);
            CHECK(toStandard > 0.0);  // the setting does change the shadows
            // One package per group of merged fragments (two lights, two sweeps).
            if (setting.fragments > 1)
                CHECK(packagesReport.procedures[0].packages <= 2u * (24u / 3u + 1u) * (24u / setting.fragments + 2u));
        }
    }
    SUBCASE("the occluder's footprint survives merging") {
        const Volume occluders = occluderAndWall(32);
        const TransferFunction occluderTf = occluderTransferFunction();
        GlobalIlluminator occluderIlluminator(testExecutor(), occluders, occluderTf);
        const RaycastSettings above = frontView(glm::dvec3(0.0, -1.0, 0.0), 64);
        for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
            GlobalIlluminationSettings global = method(which);
            global.fragmentsPerArray = 2;
            global.samplesPerBin = 2;
            const FootprintCount count = checkFootprint(occluderIlluminator.render(above, global), above, kMarginAbove + 0.03);
            CHECK(count.inside > 30);
            CHECK(count.outside > 60);
            CHECK(count.wrongInside == 0);
            CHECK(count.wrongOutside == 0);
        }
    }
    SUBCASE("out-of-range settings are an InputError") {
        GlobalIlluminationSettings global;
        global.fragmentsPerArray = 3;
        CHECK_THROWS_AS(illuminator.render(settings, global), InputError);
        global.fragmentsPerArray = 1;
        global.samplesPerBin = 16;
        CHECK_THROWS_AS(renderGlobalReference(volume, tf, settings, global), InputError);
    }
}

TEST_CASE("illumination: merge_fragments and shadow_resolution are scene keys" * doctest::timeout(30)) {
    const std::string scene = R"({"volume": "v.vti", "transfer_function": "tf.json", "illumination": "global"})";
    const GlobalIlluminationSettings defaults = globalIlluminationSettingsFromScene(parseScene(scene, "/s/scene.json"));
    CHECK(defaults.fragmentsPerArray == 1);
    CHECK(defaults.samplesPerBin == 1);
    const GlobalIlluminationSettings set = globalIlluminationSettingsFromScene(
        parseScene(scene, "/s/scene.json", {"merge_fragments=2", "shadow_resolution=0.25"}));
    CHECK(set.fragmentsPerArray == 2);
    CHECK(set.samplesPerBin == 4);
    for (const std::string bad : {"merge_fragments=3", "merge_fragments=8", "shadow_resolution=0.3", "shadow_resolution=2"}) {
        CAPTURE(bad);
        try {
            parseScene(scene, "/s/scene.json", {bad});
            FAIL("accepted " << bad);
        } catch (const InputError &error) {
            const std::string message = error.what();
            CHECK(message.find(bad.substr(0, bad.find('='))) != std::string::npos);
            CHECK(message.find('\n') == std::string::npos);
        }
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

// The ctest entry illumination.two_pocl_devices runs this case with POCL_DEVICES="pthread pthread"
// (tests/CMakeLists.txt); elsewhere it finds one CPU device and skips.
TEST_CASE("illumination: fragments split over two devices give the one-device image" * doctest::timeout(180)) {
    const std::vector<Device> devices = cpuDevicePair();
    TF_SKIP_UNLESS_TWO_DEVICES(devices);
    Executor single({devices[0]}), pair(devices);
    const Volume volume = marschnerLobb(24);
    const TransferFunction tf = marschnerLobbTransferFunction();
    GlobalIlluminator alone(single, volume, tf), split(pair, volume, tf);
    // 48 pixels wide with the diagonal key light: about 90 fragments, two sweep chunks of 64.
    const RaycastSettings settings = shadedSettings(48);
    for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
        CAPTURE(to_string(which));
        bool splitSeen = false;
        GlobalIlluminationSettings global = method(which);
        global.scattering = 0.5;
        ShadowMapImage aloneMap, splitMap;
        const RgbaImage expected = alone.render(settings, global, nullptr, &aloneMap);
        // Tier one learns the devices' rates from the first frames; every split must agree.
        for (int frame = 0; frame < 3; ++frame) {
            CAPTURE(frame);
            RunReport report;
            const RgbaImage image = split.render(settings, global, &report, &splitMap);
            size_t devicesUsed = 0;
            for (const DeviceStatistics &device : report.devices) devicesUsed += device.generations > 0 ? 1 : 0;
            MESSAGE(to_string(which) << ", frame " << frame << ": " << devicesUsed << " devices, difference "
                                     << maxAbsDifference(image, expected));
            splitSeen = splitSeen || devicesUsed == 2;
            CHECK(maxAbsDifference(image, expected) <= 1e-6);
            REQUIRE(splitMap.entries.size() == aloneMap.entries.size());
            double worst = 0.0;
            for (size_t i = 0; i < splitMap.entries.size(); ++i)
                for (int c = 0; c < 4; ++c)
                    worst = std::max(worst, double(std::abs(splitMap.entries[i][c] - aloneMap.entries[i][c])));
            CHECK(worst <= 1e-6);
        }
        // The packages method runs first on this executor: its frame 0 is split by the devices'
        // equal first guesses, always. The sweep starts from the rates measured since, and a loaded
        // machine measures the two PoCL devices apart, which may put both of its two 64-fragment
        // chunks on one device in every frame (seen once in CI): its split is reported, not required.
        if (which == IlluminationMethod::Packages)
            CHECK(splitSeen);
        else
            WARN_MESSAGE(splitSeen, "tier one kept both sweep chunks on one device in all three frames");
    }
}
