// The ray caster (cl/raycast.cl through host/raycast/raycaster.cpp) on the selected device (PoCL's CPU
// device here; TIERFLOW_DEVICE picks another): closed forms for homogeneous media, convergence
// in the step, agreement of the two package layouts, and agreement with the double-precision
// reference renderReference.
//
// Tolerances, on premultiplied RGBA in [0, 1]:
//   closed forms (slab, single layer, camera inside,      1e-5 relative: float exp2/log2 over
//     NaN column, Blinn-Phong terms)                      at most ~300 samples
//   tiles vs rays layout, one device vs two               1e-5 absolute (same float operations: 0 measured)
//   kernel vs renderReference                             2e-3 absolute (float vs double; ~1.3e-5 measured
//                                                         on PoCL), 2e-2 for GPU image sampling (8-bit weights)
//   opacity 0 / opacity 1                                 1e-6
// Images are small (at most 64x64) so that a case runs in about a second after PoCL's compile
// of its kernel variant.

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <set>
#include <vector>

#include "dispatcher/executor.h"
#include "host/core/camera.h"
#include "host/core/input_error.h"
#include "host/raycast/raycaster.h"
#include "host/scene/scene.h"
#include "support.h"
#include "marschner_lobb_scene.h"

using namespace tierflow;

namespace {

/// Colour `rgb` everywhere; opacity per unit distance rising linearly from `alpha0` at 0 to
/// `alpha1` at 1 (clamped outside).
TransferFunction rampTransferFunction(double alpha0, double alpha1, glm::dvec3 rgb = glm::dvec3(1.0, 0.6, 0.3)) {
    TransferFunction tf;
    tf.color = {{0.0, rgb}, {1.0, rgb}};
    tf.opacity = {{0.0, alpha0}, {1.0, alpha1}};
    tf.unitDistance = 1.0;
    tf.name = "test ramp";
    return tf;
}

TransferFunction constantTransferFunction(double alpha, glm::dvec3 rgb = glm::dvec3(1.0, 0.6, 0.3)) {
    return rampTransferFunction(alpha, alpha, rgb);
}

/// A camera on the +z side of `centre` looking down -z.
Camera headOn(glm::dvec3 centre, double distance, double fovYDegrees = 20.0) {
    Camera camera;
    camera.eye = centre + glm::dvec3(0.0, 0.0, distance);
    camera.target = centre;
    camera.up = glm::dvec3(0.0, 1.0, 0.0);
    camera.fovYDegrees = fovYDegrees;
    return camera;
}

RaycastSettings unshaded(Camera camera, int width, int height) {
    RaycastSettings settings;
    settings.camera = camera;
    settings.width = width;
    settings.height = height;
    settings.shading.enabled = false;
    settings.jitter = false;  // the closed forms count the midpoint rule's samples
    return settings;
}

/// Midpoint samples t_k = tNear + (k + 0.5) * step with t_k < tFar: the kernels' count.
int samplesAlong(double tNear, double tFar, double step) {
    int count = 0;
    while (tNear + (count + 0.5) * step < tFar) ++count;
    return count;
}

/// 1 - (1 - a)^(L * step / unit): L samples of opacity a per unit distance.
double slabAlpha(double alphaPerUnit, int samples, double step, double unitDistance = 1.0) {
    return 1.0 - std::pow(1.0 - alphaPerUnit, samples * step / unitDistance);
}


}  // namespace

TEST_CASE("raycast: a homogeneous slab seen head-on matches 1-(1-a)^L and the integral" * doctest::timeout(120)) {
    // A constant volume of 16x16x11 voxels at spacing 1: the box is 15 x 15 x 10 world units.
    const Volume volume = constantVolume({16, 16, 11}, glm::dvec3(1.0), glm::dvec3(0.0), 0.5f);
    const double alpha = 0.1;  // per unit distance
    const TransferFunction tf = constantTransferFunction(alpha);
    Raycaster raycaster(testExecutor(), volume, tf);
    // 33 pixels: the centre pixel's ray is the view axis, through the slab's full depth 10.
    RaycastSettings settings = unshaded(headOn(glm::dvec3(7.5, 7.5, 5.0), 30.0, 10.0), 33, 33);
    settings.earlyTermination = 1.0;
    const double sigma = -std::log(1.0 - alpha);  // extinction: 1 - exp(-sigma d) = 1 - (1 - a)^d
    const double depth = 10.0;

    SUBCASE("the closed form for the discrete sum") {
        for (double stepVoxels : {0.5, 0.3, 1.0}) {
            settings.stepVoxels = stepVoxels;
            const RgbaImage image = raycaster.render(settings);
            const int samples = samplesAlong(0.0, depth, stepVoxels);
            CAPTURE(stepVoxels);
            CAPTURE(samples);
            CHECK(image.at(16, 16).a == doctest::Approx(slabAlpha(alpha, samples, stepVoxels)).epsilon(1e-5));
            // Premultiplied: every sample has the same colour, so C = A * rgb.
            CHECK(image.at(16, 16).g == doctest::Approx(0.6 * image.at(16, 16).a).epsilon(1e-5));
        }
    }
    SUBCASE("the integral 1-exp(-sigma d) as the step shrinks") {
        // The midpoint rule integrates a homogeneous slab exactly when its depth is a multiple of
        // the step, and is off by at most half a step of depth otherwise.
        const double exact = 1.0 - std::exp(-sigma * depth);
        double previous = std::numeric_limits<double>::infinity();
        for (double stepVoxels : {0.3, 0.15, 0.075, 0.0375}) {
            settings.stepVoxels = stepVoxels;
            const double error = std::abs(double(raycaster.render(settings).at(16, 16).a) - exact);
            CAPTURE(stepVoxels);
            CHECK(error <= sigma * std::exp(-sigma * (depth - stepVoxels)) * stepVoxels / 2 + 1e-5);
            CHECK(error < previous);
            previous = error;
        }
        CHECK(previous < 1e-3);
        settings.stepVoxels = 0.25;  // depth 10 is 40 steps: exact up to float rounding
        CHECK(std::abs(double(raycaster.render(settings).at(16, 16).a) - exact) < 1e-5);
    }
}

TEST_CASE("raycast: the error against a fine-step reference shrinks with the step" * doctest::timeout(120)) {
    const Volume volume = marschnerLobb(32);
    const TransferFunction tf = marschnerLobbTransferFunction();
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings;
    settings.camera.eye = glm::dvec3(0.5, 1.0, 3.5);
    settings.width = settings.height = 32;
    settings.earlyTermination = 1.0;  // a threshold would add an error floor of its own
    settings.stepVoxels = 0.05;
    const RgbaImage fine = renderReference(volume, tf, settings);

    std::vector<double> errors;
    for (double stepVoxels : {1.0, 0.5, 0.25}) {
        settings.stepVoxels = stepVoxels;
        errors.push_back(rmsDifference(raycaster.render(settings), fine));
    }
    MESSAGE("RMS error vs step 0.05 reference at steps 1, 0.5, 0.25: " << errors[0] << ", " << errors[1] << ", "
                                                                        << errors[2]);
    CHECK(errors[1] < errors[0]);
    CHECK(errors[2] < errors[1]);
    CHECK(errors[2] < 0.5 * errors[0]);
}

TEST_CASE("raycast: tiles and rays layouts give the same image" * doctest::timeout(120)) {
    const Volume volume = marschnerLobb(32);
    const TransferFunction tf = marschnerLobbTransferFunction();
    Raycaster raycaster(testExecutor(), volume, tf);
    // 45x38 leaves partial tiles at the right and bottom edges.
    RaycastSettings settings = shadedMarschnerLobbSettings(45, 38);
    settings.layout = PackageLayout::Tiles;
    RunReport tilesReport;
    const RgbaImage tiles = raycaster.render(settings, &tilesReport);
    CHECK(tilesReport.packagesRun() == size_t(6 * 5));

    settings.layout = PackageLayout::Rays;
    settings.samplesPerPackage = 7;  // many generations of re-emitted rays
    RunReport raysReport;
    const RgbaImage rays = raycaster.render(settings, &raysReport);
    const double difference = maxAbsDifference(tiles, rays);
    MESSAGE("tiles vs rays: max abs difference " << difference << ", rays ran " << raysReport.packagesRun()
                                                 << " packages in " << raysReport.generations << " generations, "
                                                 << raysReport.queueGrowths << " queue growths, "
                                                 << raysReport.procedures.at(0).deferred << " deferred");
    CHECK(difference <= 1e-5);
    CHECK(raysReport.generations > 5);
    CHECK(raysReport.packagesRun() > size_t(45 * 38));

    SUBCASE("banded for progress, the image does not change") {
        std::vector<double> fractions;
        settings.progress = [&](double fraction) { fractions.push_back(fraction); };
        for (PackageLayout layout : {PackageLayout::Rays, PackageLayout::Tiles}) {
            fractions.clear();
            settings.layout = layout;
            const RgbaImage banded = raycaster.render(settings);
            CHECK(maxAbsDifference(banded, tiles) <= 1e-5);
            REQUIRE(fractions.size() > 1);
            CHECK(std::is_sorted(fractions.begin(), fractions.end()));
            CHECK(fractions.back() == 1.0);
        }
    }
    SUBCASE("queues that start tiny") {
        // The dispatcher sizes queues for the initial packages and a ray re-emits at most itself,
        // so this exercises small-capacity start-up rather than overflow; the image must match.
        ExecutorOptions options;
        options.initialQueueCapacity = 1;
        options.pipelineDepth = 1;
        Executor small(selectDevices(""), options);
        Raycaster smallRaycaster(small, volume, tf);
        CHECK(maxAbsDifference(smallRaycaster.render(settings), tiles) <= 1e-5);
    }
}

TEST_CASE("raycast: a frame split over two devices reads each package from its device" * doctest::timeout(120)) {
    // Two runtimes on the same OpenCL device stand in for two devices: tier one splits the
    // splittable frame between them, and each holds only its own packages' pixels.
    const Device device = selectDevices("").front();
    Executor pair({device, device});
    const Volume volume = marschnerLobb(24);
    const TransferFunction tf = marschnerLobbTransferFunction();
    Raycaster single(testExecutor(), volume, tf);
    Raycaster split(pair, volume, tf);
    RaycastSettings settings = shadedMarschnerLobbSettings(37, 29);
    for (PackageLayout layout : {PackageLayout::Tiles, PackageLayout::Rays}) {
        CAPTURE(to_string(layout));
        settings.layout = layout;
        RunReport report;
        const RgbaImage image = split.render(settings, &report);
        std::set<size_t> devices;
        for (const PlacementRecord &placed : report.placement) devices.insert(placed.device);
        CHECK(devices.size() == 2);
        CHECK(maxAbsDifference(image, single.render(settings)) <= 1e-5);
    }
}

TEST_CASE("raycast: frames over pthread + basic PoCL devices match one device, frame after frame" *
          doctest::timeout(180)) {
    // A heterogeneous pair (pthread runs on every core, basic on one): tier one splits each frame
    // by the costs it measured on the frames before, and the image must not depend on the split.
    const std::vector<Device> devices = cpuDevicePair("pthread basic");
    TF_SKIP_UNLESS_TWO_DEVICES(devices);
    Executor single({devices[0]}), pair(devices);
    const Volume volume = marschnerLobb(24);
    const TransferFunction tf = marschnerLobbTransferFunction();
    Raycaster alone(single, volume, tf), split(pair, volume, tf);
    RaycastSettings settings = shadedMarschnerLobbSettings(48, 40);
    settings.tileSize = 8;
    const RgbaImage expected = alone.render(settings);
    for (int frame = 0; frame < 3; ++frame) {
        CAPTURE(frame);
        RunReport report;
        const RgbaImage image = split.render(settings, &report);
        size_t packages = 0;
        for (const PlacementRecord &placed : report.placement) packages += placed.packageCount;
        CHECK(packages == size_t(6 * 5));
        CHECK(maxAbsDifference(image, expected) <= 1e-5);
    }
}

// Each tile is one work-group of tile_size^2 work-items: every size gives the same pixels, partial
// tiles at the right and bottom edges included (a procedure mapped one work-item per package by
// mistake rendered only the first 64 pixels of each tile, which at tile size 8 was all of them).
TEST_CASE("raycast: tile sizes 1 to 32 give the same image" * doctest::timeout(180)) {
    const Volume volume = marschnerLobb(24);
    const TransferFunction tf = marschnerLobbTransferFunction();
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings = shadedMarschnerLobbSettings(70, 52);
    settings.layout = PackageLayout::Tiles;
    settings.tileSize = 8;
    const RgbaImage expected = raycaster.render(settings);
    for (int tile : {1, 3, 16, 32}) {
        if (size_t(tile) * size_t(tile) > testExecutor().device(0).caps().maxWorkGroupSize) continue;
        CAPTURE(tile);
        settings.tileSize = tile;
        CHECK(maxAbsDifference(raycaster.render(settings), expected) == 0.0);
    }
}

TEST_CASE("raycast: the kernels agree with renderReference" * doctest::timeout(120)) {
    const Volume volume = marschnerLobb(32);
    const TransferFunction tf = marschnerLobbTransferFunction();
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings = shadedMarschnerLobbSettings(40, 32);
    const RgbaImage reference = renderReference(volume, tf, settings);
    const double tolerance = 2e-3;

    // Buffers interpolate in float on every device; GPUs would pick images (8-bit weights), tested below.
    settings.sampling = VolumeSampling::Buffer;
    for (PackageLayout layout : {PackageLayout::Tiles, PackageLayout::Rays}) {
        settings.layout = layout;
        const double difference = maxAbsDifference(raycaster.render(settings), reference);
        MESSAGE(to_string(layout) << " vs reference: max abs difference " << difference);
        CHECK(difference <= tolerance);
    }
    SUBCASE("sampled from a 3D image") {
        const DeviceCapabilities &caps = testExecutor().device(0).caps();
        if (!caps.images) {
            MESSAGE("skipped: " << caps.name << " has no image support");
            return;
        }
        settings.layout = PackageLayout::Tiles;
        settings.sampling = VolumeSampling::Image;
        // GPUs interpolate with 8-bit fixed-point weights; CPU implementations in float.
        const double imageTolerance = caps.type == DeviceType::Gpu ? 2e-2 : tolerance;
        const double difference = maxAbsDifference(raycaster.render(settings), reference);
        MESSAGE("image sampling vs reference: max abs difference " << difference);
        CHECK(difference <= imageTolerance);
    }
}

TEST_CASE("raycast: ray packets give raycast_tiles' image within 1e-5" * doctest::timeout(600)) {
    // raycast_packets takes each ray's samples as raycast_tiles does; only dot products and
    // exp2/log2 may round differently in vector form (measured on PoCL: bit for bit with
    // integral shininess and the opacity table, at most 2.4e-7 otherwise).
    // 45x38 leaves partial tiles, tile size 3 packets that straddle rows and tiles.
    Volume volume = marschnerLobb(32);
    const TransferFunction tf = marschnerLobbTransferFunction();
    RaycastSettings settings = shadedMarschnerLobbSettings(45, 38);
    settings.sampling = VolumeSampling::Buffer;
    settings.layout = PackageLayout::Tiles;
    const double tolerance = 1e-5;
    auto compare = [&](Raycaster &raycaster, const std::string &what) {
        RaycastSettings scalar = settings;
        scalar.packetWidth = 1;
        const RgbaImage expected = raycaster.render(scalar);
        double largest = 0.0;
        for (int packet : {4, 8, 16})
            for (int tileSize : {3, 8, 16}) {
                RaycastSettings packets = settings;
                packets.packetWidth = packet;
                packets.tileSize = tileSize;
                const double difference = maxAbsDifference(raycaster.render(packets), expected);
                INFO(what << ", packet " << packet << ", tile " << tileSize << ": max abs difference " << difference);
                CHECK(difference <= tolerance);
                largest = std::max(largest, difference);
            }
        MESSAGE(what << ": packets vs raycast_tiles, max abs difference " << largest);
    };
    {
        Raycaster raycaster(testExecutor(), volume, tf);
        for (GradientMode gradients : {GradientMode::PerSample, GradientMode::Cached}) {
            settings.gradients = gradients;
            compare(raycaster, gradients == GradientMode::Cached ? "two lights, cached gradients" : "two lights");
        }
        settings.gradients = GradientMode::PerSample;
        settings.lights.clear();
        settings.shading.shininess = 7.5;  // not integral: exp2(s log2 x)
        compare(raycaster, "headlight");
        settings.opacityCorrection = OpacityCorrection::PerSample;
        settings.jitter = false;
        settings.earlyTermination = 1.0;
        compare(raycaster, "per-sample opacity, no jitter, no early termination");
        settings.shading.enabled = false;
        settings.emptySpaceSkipping = false;
        compare(raycaster, "unshaded, no skipping");

        // Skipping changes which samples are taken, never the sum: the same image.
        settings = shadedMarschnerLobbSettings(45, 38);
        settings.sampling = VolumeSampling::Buffer;
        settings.packetWidth = 8;
        const RgbaImage skipping = raycaster.render(settings);
        settings.emptySpaceSkipping = false;
        CHECK(maxAbsDifference(raycaster.render(settings), skipping) <= 1e-6);
    }
    // NaN voxels: empty space, and gradients next to them leave samples unshaded.
    for (size_t i = 0; i < volume.values.size(); i += 7) volume.values[i] = std::numeric_limits<float>::quiet_NaN();
    Raycaster withNaN(testExecutor(), volume, tf);
    settings = shadedMarschnerLobbSettings(45, 38);
    settings.sampling = VolumeSampling::Buffer;
    compare(withNaN, "NaN voxels");
}

TEST_CASE("raycast: packet_width is a scene key" * doctest::timeout(30)) {
    const std::string scene = R"({"volume": "v.vti", "transfer_function": "tf.json"})";
    CHECK(raycastSettingsFromScene(parseScene(scene, "/s/scene.json", {"packet_width=16"})).packetWidth == 16);
    CHECK(raycastSettingsFromScene(parseScene(scene, "/s/scene.json", {"packet_width=1"})).packetWidth == 1);
    for (const char *bad : {"packet_width=2", "packet_width=32", "packet_width=\"8\""}) {
        try {
            parseScene(scene, "/s/scene.json", {bad});
            FAIL("accepted " << bad);
        } catch (const InputError &error) {
            CHECK(std::string(error.what()).find("'packet_width'") != std::string::npos);
        }
    }
}

TEST_CASE("raycast: opacity corrected in the table stays within 1e-4 of the per-sample correction" * doctest::timeout(180)) {
    // OpacityCorrection::Table interpolates corrected opacities instead of correcting the
    // interpolated one; at 1024 entries the two differ by the table's curvature over one entry.
    // Measured on PoCL: max abs 6e-7 against per sample at step 0.5 and 2 (1e-5 and 2e-5 against
    // the reference, whose tolerance is the kernels' 2e-3). A table left at the step of an earlier
    // frame would be off by the whole correction.
    const Volume volume = marschnerLobb(32);
    const TransferFunction tf = marschnerLobbTransferFunction();
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings = shadedMarschnerLobbSettings(40, 32);
    settings.sampling = VolumeSampling::Buffer;
    const double tolerance = 1e-4, referenceTolerance = 2e-3;
    for (double step : {0.5, 2.0}) {
        settings.stepVoxels = step;
        const RgbaImage reference = renderReference(volume, tf, settings);
        settings.opacityCorrection = OpacityCorrection::PerSample;
        const RgbaImage perSample = raycaster.render(settings);
        settings.opacityCorrection = OpacityCorrection::Table;
        for (PackageLayout layout : {PackageLayout::Tiles, PackageLayout::Rays}) {
            settings.layout = layout;
            const RgbaImage table = raycaster.render(settings);
            const double difference = maxAbsDifference(table, perSample);
            MESSAGE("step " << step << ", " << to_string(layout) << ": table vs per sample " << difference
                            << ", vs reference " << maxAbsDifference(table, reference));
            CHECK(difference <= tolerance);
            CHECK(maxAbsDifference(table, reference) <= referenceTolerance);
        }
    }
}

TEST_CASE("raycast: opacity_correction is a scene key" * doctest::timeout(30)) {
    const std::string scene = R"({"volume": "v.vti", "transfer_function": "tf.json"})";
    CHECK(raycastSettingsFromScene(parseScene(scene, "/s/scene.json")).opacityCorrection == RaycastSettings{}.opacityCorrection);
    CHECK(raycastSettingsFromScene(parseScene(scene, "/s/scene.json", {"opacity_correction=table"})).opacityCorrection ==
          OpacityCorrection::Table);
    CHECK(raycastSettingsFromScene(parseScene(scene, "/s/scene.json", {"opacity_correction=per_sample"}))
              .opacityCorrection == OpacityCorrection::PerSample);
    try {
        parseScene(scene, "/s/scene.json", {"opacity_correction=linear"});
        FAIL("accepted opacity_correction=linear");
    } catch (const InputError &error) {
        CHECK(std::string(error.what()).find("'opacity_correction'") != std::string::npos);
    }
}

TEST_CASE("raycast: a camera inside the volume starts at the eye" * doctest::timeout(120)) {
    // [-1, 1]^3 at spacing 0.1; the eye at z = 0.2 looks down -z, so the centre ray runs 1.2.
    const Volume volume = constantVolume({21, 21, 21}, glm::dvec3(0.1), glm::dvec3(-1.0), 0.5f);
    const double alpha = 0.6;
    const TransferFunction tf = constantTransferFunction(alpha);
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings = unshaded(headOn(glm::dvec3(0.0), 0.2, 60.0), 17, 17);
    settings.earlyTermination = 1.0;
    const RgbaImage image = raycaster.render(settings);
    const double step = 0.05;
    CHECK(image.at(8, 8).a == doctest::Approx(slabAlpha(alpha, samplesAlong(0.0, 1.2, step), step)).epsilon(1e-5));
    CHECK(maxAbsDifference(image, renderReference(volume, tf, settings)) <= 2e-3);
}

TEST_CASE("raycast: a single voxel layer renders as a slab one voxel thick" * doctest::timeout(120)) {
    // Documented behaviour (raycast_detail::clippingBox): an axis with one sample spans
    // +-spacing/2 about it, so 8x8x1 at spacing (1, 1, 2) is a slab of thickness 2.
    const Volume volume = constantVolume({8, 8, 1}, glm::dvec3(1.0, 1.0, 2.0), glm::dvec3(0.0), 0.5f);
    const double alpha = 0.3;
    const TransferFunction tf = constantTransferFunction(alpha);
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings = unshaded(headOn(glm::dvec3(3.5, 3.5, 0.0), 20.0, 10.0), 9, 9);
    settings.earlyTermination = 1.0;
    const RgbaImage image = raycaster.render(settings);
    const double step = 0.5;  // half the smallest spacing
    CHECK(samplesAlong(0.0, 2.0, step) == 4);
    CHECK(image.at(4, 4).a == doctest::Approx(slabAlpha(alpha, 4, step)).epsilon(1e-5));
    CHECK(image.at(4, 4).a == doctest::Approx(1.0 - std::pow(1.0 - alpha, 2.0)).epsilon(1e-5));
    CHECK(maxAbsDifference(image, renderReference(volume, tf, settings)) <= 2e-3);
}

TEST_CASE("raycast: anisotropic spacing keeps a world-space sphere round" * doctest::timeout(120)) {
    // The distance from the origin sampled at spacing 1/16 on every axis, and at 1/16, 1/16, 1/5;
    // the transfer function makes the ball of radius 0.6 opaque. A smooth field rather than a
    // binary one, so trilinear interpolation places the surface within a small fraction of a
    // voxel at either spacing. Seen from the side (along x, z up), the silhouettes must agree.
    auto distanceField = [](std::array<int, 3> dims, glm::dvec3 spacing) {
        Volume volume = constantVolume(dims, spacing, glm::dvec3(-1.0), 0.0f);
        for (int z = 0; z < dims[2]; ++z)
            for (int y = 0; y < dims[1]; ++y)
                for (int x = 0; x < dims[0]; ++x)
                    volume.values[(size_t(z) * dims[1] + y) * dims[0] + x] =
                        float(glm::length(volume.origin + glm::dvec3(x, y, z) * spacing));
        return volume;
    };
    const Volume isotropic = distanceField({33, 33, 33}, glm::dvec3(1.0 / 16));
    const Volume anisotropic = distanceField({33, 33, 11}, glm::dvec3(1.0 / 16, 1.0 / 16, 0.2));
    TransferFunction tf = constantTransferFunction(0.0);
    tf.opacity = {{0.0, 0.95}, {0.58, 0.95}, {0.62, 0.0}, {2.0, 0.0}};
    RaycastSettings settings;
    settings.camera.eye = glm::dvec3(4.0, 0.0, 0.0);
    settings.camera.target = glm::dvec3(0.0);
    settings.camera.up = glm::dvec3(0.0, 0.0, 1.0);
    settings.camera.fovYDegrees = 30.0;
    settings.width = settings.height = 48;
    settings.shading.enabled = false;
    Raycaster isotropicRaycaster(testExecutor(), isotropic, tf);
    Raycaster anisotropicRaycaster(testExecutor(), anisotropic, tf);
    const RgbaImage a = isotropicRaycaster.render(settings);
    const RgbaImage b = anisotropicRaycaster.render(settings);

    int inBoth = 0, inEither = 0;
    int topA = settings.height, topB = settings.height, bottomA = -1, bottomB = -1;
    for (int y = 0; y < settings.height; ++y)
        for (int x = 0; x < settings.width; ++x) {
            const bool insideA = a.at(x, y).a > 0.5f, insideB = b.at(x, y).a > 0.5f;
            inBoth += insideA && insideB;
            inEither += insideA || insideB;
            if (insideA) topA = std::min(topA, y), bottomA = std::max(bottomA, y);
            if (insideB) topB = std::min(topB, y), bottomB = std::max(bottomB, y);
        }
    const double overlap = double(inBoth) / double(inEither);
    MESSAGE("silhouette overlap (intersection over union) " << overlap << ", rows " << topA << ".." << bottomA
                                                             << " vs " << topB << ".." << bottomB);
    REQUIRE(inEither > 100);
    CHECK(overlap > 0.97);
    // Ignoring the spacing would stretch the sphere threefold in z (rows).
    CHECK(std::abs(topA - topB) <= 1);
    CHECK(std::abs(bottomA - bottomB) <= 1);
}

TEST_CASE("raycast: NaN voxels are transparent and never reach the image" * doctest::timeout(120)) {
    // A column of NaN voxels 3 wide along z through the centre of a constant volume.
    Volume volume = constantVolume({17, 17, 17}, glm::dvec3(1.0), glm::dvec3(0.0), 1.0f);
    for (int z = 0; z < 17; ++z)
        for (int y = 7; y <= 9; ++y)
            for (int x = 7; x <= 9; ++x)
                volume.values[(size_t(z) * 17 + y) * 17 + x] = std::numeric_limits<float>::quiet_NaN();
    const double alpha = 0.2;
    const TransferFunction tf = constantTransferFunction(alpha);
    RaycastSettings settings;
    settings.camera = headOn(glm::dvec3(8.0, 8.0, 8.0), 40.0, 30.0);
    settings.width = settings.height = 33;
    settings.earlyTermination = 1.0;
    settings.jitter = false;  // row 9's sample count is the midpoint rule's
    Raycaster raycaster(testExecutor(), volume, tf);

    for (bool shading : {false, true}) {
        CAPTURE(shading);
        settings.shading.enabled = shading;  // with shading, gradients next to NaN leave samples unshaded
        const RgbaImage image = raycaster.render(settings);
        CHECK(allFinite(image));
        CHECK(image.at(16, 16).a == 0.0f);  // the centre ray runs inside the NaN column
        // Row 9 passes 3.6 to 5.5 voxels above the column and leaves through the bottom face:
        // a path of 16.1 holds 32 samples.
        CHECK(image.at(16, 9).a == doctest::Approx(slabAlpha(alpha, 32, 0.5)).epsilon(1e-5));
        const RgbaImage reference = renderReference(volume, tf, settings);
        CHECK(allFinite(reference));
        CHECK(maxAbsDifference(image, reference) <= 2e-3);
    }
}

TEST_CASE("raycast: opacity 0 shows the background, opacity 1 saturates in one sample" * doctest::timeout(120)) {
    const Volume volume = marschnerLobb(16);
    RaycastSettings settings = unshaded(headOn(glm::dvec3(0.0), 4.0, 40.0), 24, 24);
    settings.background = glm::dvec4(0.2, 0.4, 0.6, 0.5);  // straight alpha
    const glm::vec4 premultipliedBackground(0.1f, 0.2f, 0.3f, 0.5f);

    SUBCASE("opacity 0") {
        Raycaster raycaster(testExecutor(), volume, constantTransferFunction(0.0));
        for (PackageLayout layout : {PackageLayout::Tiles, PackageLayout::Rays}) {
            settings.layout = layout;
            CHECK(maxAbsDifferenceFrom(raycaster.render(settings), premultipliedBackground) <= 1e-6);
        }
    }
    SUBCASE("opacity 1") {
        const glm::dvec3 rgb(1.0, 0.5, 0.25);
        Raycaster raycaster(testExecutor(), volume, constantTransferFunction(1.0, rgb));
        settings.layout = PackageLayout::Rays;
        settings.samplesPerPackage = 1;
        RunReport report;
        const RgbaImage image = raycaster.render(settings, &report);
        // The box [-1,1]^3 covers the centre of the view; its first sample is opaque.
        const glm::vec4 centre = image.at(12, 12);
        CHECK(centre.r == doctest::Approx(1.0).epsilon(1e-6));
        CHECK(centre.g == doctest::Approx(0.5).epsilon(1e-6));
        CHECK(centre.b == doctest::Approx(0.25).epsilon(1e-6));
        CHECK(centre.a == 1.0f);
        // Early termination: no ray needs a second package.
        CHECK(report.packagesRun() == size_t(24 * 24));
        CHECK(image.at(0, 0) == premultipliedBackground);  // the corner ray misses the box
    }
}

TEST_CASE("raycast: Blinn-Phong with the light along the view axis" * doctest::timeout(120)) {
    // Values rise linearly with z, so the gradient is +z everywhere and the normal, flipped to
    // the viewer on the +z side, is +z. Opacity 1: the first sample alone makes the pixel.
    Volume volume = constantVolume({9, 9, 9}, glm::dvec3(0.25), glm::dvec3(-1.0), 0.0f);
    for (int z = 0; z < 9; ++z)
        for (int y = 0; y < 9; ++y)
            for (int x = 0; x < 9; ++x) volume.values[(size_t(z) * 9 + y) * 9 + x] = float(z) / 8.0f;
    const glm::dvec3 rgb(0.8, 0.4, 0.2);
    const TransferFunction tf = constantTransferFunction(1.0, rgb);
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings;
    settings.camera = headOn(glm::dvec3(0.0), 4.0, 20.0);
    settings.width = settings.height = 9;  // the centre pixel's ray is the view axis
    const Shading &s = settings.shading;

    SUBCASE("a directional light along the view direction") {
        DirectionalLight light;
        light.direction = glm::dvec3(0.0, 0.0, -1.0);  // travelling with the view
        settings.lights = {light};
        const glm::vec4 centre = raycaster.render(settings).at(4, 4);
        // N.L = 1 and H = V, so N.H = 1: (ambient + diffuse) * c + specular.
        for (int c = 0; c < 3; ++c)
            CHECK(centre[c] == doctest::Approx((s.ambient + s.diffuse) * rgb[c] + s.specular).epsilon(1e-5));
        CHECK(centre.a == 1.0f);
    }
    SUBCASE("the headlight") {
        settings.lights.clear();
        const glm::vec4 centre = raycaster.render(settings).at(4, 4);
        for (int c = 0; c < 3; ++c)
            CHECK(centre[c] == doctest::Approx((s.ambient + s.diffuse) * rgb[c] + s.specular).epsilon(1e-5));
    }
    SUBCASE("a light across the view: no diffuse term, specular at 45 degrees") {
        DirectionalLight light;
        light.direction = glm::dvec3(-1.0, 0.0, 0.0);
        settings.lights = {light};
        const glm::vec4 centre = raycaster.render(settings).at(4, 4);
        const double specular = s.specular * std::pow(std::sqrt(0.5), s.shininess);
        for (int c = 0; c < 3; ++c)
            CHECK(centre[c] == doctest::Approx(s.ambient * rgb[c] + specular).epsilon(1e-5));
    }
    SUBCASE("a light from behind lights the flipped side") {
        DirectionalLight light;
        light.direction = glm::dvec3(0.0, 0.0, 1.0);  // towards the viewer: L = -V
        settings.lights = {light};
        const glm::vec4 centre = raycaster.render(settings).at(4, 4);
        // The normal faces the viewer, so N.L = -1: ambient only; H is undefined (zero).
        for (int c = 0; c < 3; ++c) CHECK(centre[c] == doctest::Approx(s.ambient * rgb[c]).epsilon(1e-5));
    }
    CHECK(maxAbsDifference(raycaster.render(settings), renderReference(volume, tf, settings)) <= 2e-3);
}

TEST_CASE("raycast: settings from a scene" * doctest::timeout(30)) {
    Scene scene;
    scene.raycast.width = 17;
    scene.raycast.height = 9;
    scene.raycast.stepVoxels = 0.125;
    scene.raycast.earlyTermination = 0.95;
    scene.raycast.layout = PackageLayout::Rays;
    scene.raycast.tileSize = 4;
    scene.raycast.shading.specular = 0.0;
    scene.raycast.lights.push_back(DirectionalLight{});
    const RaycastSettings settings = raycastSettingsFromScene(scene);
    CHECK(settings.width == 17);
    CHECK(settings.height == 9);
    CHECK(settings.stepVoxels == 0.125);
    CHECK(settings.earlyTermination == 0.95);
    CHECK(settings.layout == PackageLayout::Rays);
    CHECK(settings.tileSize == 4);
    CHECK(settings.shading.specular == 0.0);
    CHECK(settings.lights.size() == 1);
}
