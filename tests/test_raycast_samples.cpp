// The volume as 16-bit samples (RaycastSettings::samples, host/raycast/volume_samples.h,
// TF_SAMPLES_UNORM16 in cl/common.cl): the codes, what `auto` picks, and images with 16-bit
// samples against the same images with float samples, for the ray caster and the global
// illuminator, with empty-space skipping, cached gradients, packets, NaN voxels and a constant
// volume.
//
// Tolerances, on premultiplied RGBA in [0, 1], derived rather than measured (the measured values
// are printed as MESSAGEs):
//  - per sample, the 16-bit scalar lo + T(codes) and the float one T(values) (T: trilinear in
//    float) differ by at most delta. Each of T's three levels of a + (b - a) * f rounds three
//    times, a convex combination that passes input errors on undamped: at most 12 u M per path,
//    u = 2^-24, M the largest magnitude of the values; the decode rounds twice more. So
//    delta = 32 u M where the codes are exact (integer data, step 1), and q / 2 + 32 u M
//    otherwise (q the code step: a voxel decodes within q / 2 of its value).
//  - unshaded, without early termination: a pixel is sum_k T_k a_k c_k + T_N background with
//    T_k = prod_{j<k} (1 - a_j), all terms in [0, 1]; moving each sample's a and c by at most
//    eps moves the pixel by at most 3 N eps (a_k c_k by 2 eps, each transmittance factor by eps),
//    N the samples on the longest ray, eps = L delta with L the largest slope per scalar unit of
//    the step-corrected table. The check allows twice that (the lookup's own rounding).
//  - shaded, the normal turns by about delta / (spacing |gradient|), unbounded where the
//    gradient vanishes; those cases allow 1e-4 max abs (as tests/test_gradient_cache.cpp does for
//    a change of the gradient's rounding), measured below 1e-5 on PoCL.

#include <doctest/doctest.h>

#include <cmath>
#include <limits>

#include "host/core/input_error.h"
#include "host/core/volume.h"
#include "host/illumination/illumination.h"
#include "host/raycast/empty_space.h"
#include "host/raycast/raycast_setup.h"
#include "host/raycast/raycaster.h"
#include "host/raycast/volume_samples.h"
#include "host/io/volume_io.h"
#include "host/scene/scene.h"
#include "marschner_lobb_scene.h"
#include "support.h"

using namespace tierflow;
using namespace tierflow::raycast_detail;

namespace {

constexpr double kUnitRoundoff = 1.0 / 16777216.0;  // 2^-24
constexpr double kShadedTolerance = 1e-4;

/// Marschner-Lobb scaled to integers in [kIntegerLo, kIntegerLo + 255], stored as if read from
/// a 16-bit file; the offset makes the codes differ from the values, so the decode's add counts.
constexpr double kIntegerLo = 1000.0;
Volume integerMarschnerLobb(int n) {
    Volume volume = marschnerLobb(n);
    for (float &value : volume.values) value = float(kIntegerLo) + std::round(value * 255.0f);
    volume.storedType = ScalarType::Int16;
    return volume;
}

/// marschnerLobbTransferFunction over the integer volume's range.
TransferFunction integerTransferFunction() {
    TransferFunction tf = marschnerLobbTransferFunction();
    for (auto &point : tf.color) point.x = kIntegerLo + point.x * 255.0;
    for (auto &point : tf.opacity) point.x = kIntegerLo + point.x * 255.0;
    return tf;
}

/// delta of the file comment for `volume`.
double sampleErrorBound(const Volume &volume) {
    const Unorm16Samples samples = quantiseSamples(volume);
    const std::array<float, 2> range = volume.range();
    const double largest = std::max({std::abs(double(range[0])), std::abs(double(range[1])),
                                     double(range[1]) - double(range[0])});
    const double rounding = 32.0 * kUnitRoundoff * largest;
    return samples.step == 1.0f ? rounding : 0.5 * samples.step + rounding;
}

/// 2 * 3 N L delta of the file comment, for an unshaded frame of `settings` without early termination.
double unshadedImageBound(const Volume &volume, const TransferFunction &tf, const RaycastSettings &settings) {
    std::array<double, 2> range;
    const double step = sampleStep(volume, settings.stepVoxels);
    const std::vector<glm::vec4> table = correctTableOpacity(bakeTable(volume, tf, range), step / tf.unitDistance);
    double slope = 0.0;
    for (size_t i = 0; i + 1 < table.size(); ++i)
        for (int c = 0; c < 4; ++c) slope = std::max(slope, double(std::abs(table[i + 1][c] - table[i][c])));
    slope *= tableScale(table, range);
    const auto box = clippingBox(volume);
    const double samples = std::ceil(glm::length(box[1] - box[0]) / step) + 1.0;
    return 2.0 * 3.0 * samples * slope * sampleErrorBound(volume);
}

RaycastSettings withSamples(RaycastSettings settings, SampleFormat samples) {
    settings.samples = samples;
    return settings;
}

}  // namespace

TEST_CASE("samples: integer data take step 1 and decode exactly, NaN takes the reserved code") {
    Volume volume = constantVolume({5, 4, 3}, glm::dvec3(1.0), glm::dvec3(0.0), 0.0f);
    for (size_t i = 0; i < volume.values.size(); ++i) volume.values[i] = float(int(i * 977 % 60000) - 30000);
    volume.values[7] = std::numeric_limits<float>::quiet_NaN();
    volume.storedType = ScalarType::Int16;
    const Unorm16Samples samples = quantiseSamples(volume);
    CHECK(samples.step == 1.0f);
    CHECK(samples.lo == volume.range()[0]);
    CHECK(samples.codes[7] == kMissingSample);
    for (size_t i = 0; i < volume.values.size(); ++i) {
        if (i == 7) continue;
        CHECK(samples.codes[i] <= kLargestCode);
        CHECK(samples.decode(samples.codes[i]) == volume.values[i]);
    }
}

TEST_CASE("samples: other data spread over the codes, within half a step, and a constant volume takes step 0") {
    const Volume volume = marschnerLobb(17);
    const Unorm16Samples samples = quantiseSamples(volume);
    const std::array<float, 2> range = volume.range();
    CHECK(samples.step == doctest::Approx((double(range[1]) - range[0]) / 65534.0).epsilon(1e-6));
    double worst = 0.0;
    for (size_t i = 0; i < volume.values.size(); ++i)
        worst = std::max(worst, std::abs(double(samples.decode(samples.codes[i])) - volume.values[i]));
    MESSAGE("largest decode error " << worst << " of a step " << samples.step);
    CHECK(worst <= 0.5 * samples.step + 4.0 * kUnitRoundoff);
    CHECK(samples.decode(kLargestCode) == doctest::Approx(range[1]).epsilon(1e-6));

    const Volume constant = constantVolume({3, 3, 3}, glm::dvec3(1.0), glm::dvec3(0.0), 0.37f);
    const Unorm16Samples flat = quantiseSamples(constant);
    CHECK(flat.step == 0.0f);
    for (uint16_t code : flat.codes) CHECK(code == 0);
    CHECK(flat.decode(0) == 0.37f);
}

TEST_CASE("samples: auto takes 16 bits for integer files of at most 16 bits only") {
    Volume volume = integerMarschnerLobb(9);
    CHECK(samplesAreExactIn16Bits(volume));
    CHECK(resolveSampleFormat(SampleFormat::Auto, volume) == SampleFormat::Unorm16);
    CHECK(resolveSampleFormat(SampleFormat::Float, volume) == SampleFormat::Float);
    volume.storedType = ScalarType::Float32;  // integer values in a float file: not the file's type
    CHECK(resolveSampleFormat(SampleFormat::Auto, volume) == SampleFormat::Float);
    CHECK(resolveSampleFormat(SampleFormat::Unorm16, volume) == SampleFormat::Unorm16);
    volume.storedType = ScalarType::Int32;
    CHECK_FALSE(samplesAreExactIn16Bits(volume));
    volume.storedType = ScalarType::UInt8;
    volume.values[3] = 0.5f;  // a reader's rescale
    CHECK_FALSE(samplesAreExactIn16Bits(volume));
    Volume wide = constantVolume({2, 1, 1}, glm::dvec3(1.0), glm::dvec3(0.0), 0.0f);
    wide.storedType = ScalarType::UInt16;
    wide.values = {0.0f, 65534.0f};
    CHECK(samplesAreExactIn16Bits(wide));
    wide.values = {0.0f, 65535.0f};  // all 65536 values leave no room for the NaN code
    CHECK_FALSE(samplesAreExactIn16Bits(wide));
    CHECK_FALSE(samplesAreExactIn16Bits(marschnerLobb(9)));
    const std::filesystem::path head = brainsmallVolume();
    if (!head.empty()) CHECK(samplesAreExactIn16Bits(readVolume(head)));
}

TEST_CASE("samples: block ranges of 16-bit samples hold the decoded voxels") {
    Volume volume = marschnerLobb(20);
    volume.values[5] = std::numeric_limits<float>::quiet_NaN();
    const Unorm16Samples samples = quantiseSamples(volume);
    const BlockRanges ranges = blockRanges(volume.dims, samples);
    const BlockRanges floats = blockRanges(volume);
    REQUIRE(ranges.size() == floats.size());
    for (size_t b = 0; b < ranges.size(); ++b) {
        CHECK(ranges.lo[b] <= ranges.hi[b]);
        CHECK(std::abs(ranges.lo[b] - floats.lo[b]) <= 0.5 * samples.step + 1e-6);
        CHECK(std::abs(ranges.hi[b] - floats.hi[b]) <= 0.5 * samples.step + 1e-6);
    }
    // Block 0 holds voxels [0, 8]^3: its range is exactly the decoded codes' extremes.
    float lo = INFINITY, hi = -INFINITY;
    for (int z = 0; z <= 8; ++z)
        for (int y = 0; y <= 8; ++y)
            for (int x = 0; x <= 8; ++x) {
                const uint16_t code = samples.codes[(size_t(z) * 20 + y) * 20 + x];
                if (code == kMissingSample) continue;
                lo = std::min(lo, samples.decode(code));
                hi = std::max(hi, samples.decode(code));
            }
    CHECK(ranges.lo[0] == lo);
    CHECK(ranges.hi[0] == hi);
}

TEST_CASE("samples: integer data, the 16-bit image equals the float image within the derived bound" *
          doctest::timeout(300)) {
    const Volume volume = integerMarschnerLobb(32);
    const TransferFunction tf = integerTransferFunction();
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings = shadedMarschnerLobbSettings(40, 32);
    settings.sampling = VolumeSampling::Buffer;
    settings.earlyTermination = 1.0;  // the bound's sum runs over every sample
    settings.shading.enabled = false;
    const double bound = unshadedImageBound(volume, tf, settings);
    MESSAGE("derived bound " << bound << " (delta " << sampleErrorBound(volume) << ")");
    CHECK(bound < 1e-2);  // the bound says something
    for (int packet : {1, 8}) {
        for (PackageLayout layout : {PackageLayout::Tiles, PackageLayout::Rays}) {
            CAPTURE(packet);
            CAPTURE(to_string(layout));
            settings.packetWidth = packet;
            settings.layout = layout;
            const RgbaImage floats = raycaster.render(withSamples(settings, SampleFormat::Float));
            const RgbaImage codes = raycaster.render(withSamples(settings, SampleFormat::Unorm16));
            const RgbaImage picked = raycaster.render(withSamples(settings, SampleFormat::Auto));
            const double difference = maxAbsDifference(codes, floats);
            MESSAGE("unshaded: max abs difference " << difference << ", rms " << rmsDifference(codes, floats));
            CHECK(difference <= bound);
            CHECK(maxAbsDifference(picked, codes) == 0.0);  // auto took 16 bits
            CHECK(floats.at(20, 16).a > 0.1f);
        }
    }
    settings.shading.enabled = true;
    settings.layout = PackageLayout::Tiles;
    for (GradientMode gradients : {GradientMode::PerSample, GradientMode::Cached}) {
        settings.gradients = gradients;
        const RgbaImage floats = raycaster.render(withSamples(settings, SampleFormat::Float));
        const RgbaImage codes = raycaster.render(withSamples(settings, SampleFormat::Unorm16));
        const double difference = maxAbsDifference(codes, floats);
        MESSAGE("shaded, gradients " << int(gradients) << ": max abs difference " << difference);
        CHECK(difference <= kShadedTolerance);
    }
    SUBCASE("sampled from a CL_UNORM_INT16 image") {
        const DeviceCapabilities &caps = testExecutor().device(0).caps();
        if (!caps.images || caps.type == DeviceType::Gpu || !testExecutor().device(0).readsImage3D(CL_UNORM_INT16)) {
            // GPUs filter with 8-bit weights, at a precision this bound does not cover.
            MESSAGE("skipped: " << caps.name << " has no image support or filters in fixed point");
            return;
        }
        // code / 65535 rounds once more and the decode scales it back: within delta still.
        settings.layout = PackageLayout::Tiles;
        settings.shading.enabled = false;
        settings.sampling = VolumeSampling::Image;
        const RgbaImage floats = raycaster.render(withSamples(settings, SampleFormat::Float));
        const RgbaImage codes = raycaster.render(withSamples(settings, SampleFormat::Unorm16));
        const double difference = maxAbsDifference(codes, floats);
        MESSAGE("image sampling: max abs difference " << difference);
        CHECK(difference <= bound);
        CHECK(codes.at(20, 16).a > 0.1f);
    }
}

TEST_CASE("samples: the 3D image formats a device reads are asked of it, not assumed" * doctest::timeout(60)) {
    DeviceContext &device = testExecutor().device(0);
    if (!device.caps().images) {
        CHECK_FALSE(device.readsImage3D(CL_FLOAT));
        return;
    }
    // The float volumes' format, read on every device of the suite that has images.
    CHECK(device.readsImage3D(CL_FLOAT));
    // CL_UNORM_SHORT_565 is defined for CL_RGB only: no device offers it with CL_R.
    CHECK_FALSE(device.readsImage3D(CL_UNORM_SHORT_565));
    const bool unorm16 = device.readsImage3D(CL_UNORM_INT16);
    CHECK(device.readsImage3D(CL_UNORM_INT16) == unorm16);  // asked once, answered alike
    const std::string answer = unorm16 ? " reads" : " does not read";
    MESSAGE(device.caps().name << answer << " CL_R / CL_UNORM_INT16 3D images");
}

TEST_CASE("samples: non-integer data, the 16-bit image within the quantisation's bound" * doctest::timeout(300)) {
    const Volume volume = marschnerLobb(32);
    const TransferFunction tf = marschnerLobbTransferFunction();
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings = shadedMarschnerLobbSettings(40, 32);
    settings.sampling = VolumeSampling::Buffer;
    settings.earlyTermination = 1.0;
    settings.shading.enabled = false;
    const double bound = unshadedImageBound(volume, tf, settings);
    const RgbaImage floats = raycaster.render(withSamples(settings, SampleFormat::Float));
    const RgbaImage codes = raycaster.render(withSamples(settings, SampleFormat::Unorm16));
    const double difference = maxAbsDifference(codes, floats);
    MESSAGE("derived bound " << bound << ", max abs difference " << difference << ", rms " << rmsDifference(codes, floats));
    CHECK(bound < 1e-2);
    CHECK(difference <= bound);
    CHECK(difference > 0.0);  // the codes are not the values here
    CHECK(maxAbsDifference(raycaster.render(withSamples(settings, SampleFormat::Auto)), floats) == 0.0);
}

TEST_CASE("samples: empty-space skipping gives the same 16-bit image, also after a new transfer function" *
          doctest::timeout(300)) {
    // Non-integer data, so that the 16-bit blocks' ranges are not the float ones; a threshold
    // near a block's range end is where a float range would skip a visible 16-bit sample.
    const Volume volume = sphereVolume({40, 40, 40}, glm::dvec3(1.0), glm::dvec3(0.0), glm::dvec3(12.0, 26.0, 20.0),
                                       9.0, 1.0f, 0.0f);
    TransferFunction tf = marschnerLobbTransferFunction();
    TransferFunction other = tf;
    other.opacity = {{0.0, 0.0}, {0.2, 0.0}, {0.3, 0.4}, {0.6, 0.0}, {1.0, 0.0}};
    Raycaster raycaster(testExecutor(), volume, tf);
    RaycastSettings settings = shadedMarschnerLobbSettings(32, 28);
    settings.camera.eye = glm::dvec3(19.5) + 90.0 * glm::normalize(glm::dvec3(0.9, 0.55, 1.3));
    settings.camera.target = glm::dvec3(19.5);
    settings.camera.fovYDegrees = 35.0;
    settings.sampling = VolumeSampling::Buffer;
    settings.samples = SampleFormat::Unorm16;
    for (const TransferFunction *which : {&tf, &other}) {
        raycaster.setTransferFunction(*which);
        settings.emptySpaceSkipping = true;
        const RgbaImage skipping = raycaster.render(settings);
        settings.emptySpaceSkipping = false;
        const RgbaImage without = raycaster.render(settings);
        const double difference = maxAbsDifference(skipping, without);
        MESSAGE("skipping on vs off, max abs difference " << difference);
        CHECK(difference <= 1e-6);  // tests/test_empty_space.cpp's tolerance
        CHECK(skipping.at(10, 14).a > 0.05f);
    }
}

TEST_CASE("samples: NaN voxels stay empty and a constant volume renders as the float one" * doctest::timeout(120)) {
    Volume volume = constantVolume({17, 17, 17}, glm::dvec3(1.0), glm::dvec3(0.0), 1.0f);
    const TransferFunction tf = marschnerLobbTransferFunction();
    RaycastSettings settings;
    settings.camera.eye = glm::dvec3(8.0, 8.0, 48.0);
    settings.camera.target = glm::dvec3(8.0);
    settings.camera.fovYDegrees = 30.0;
    settings.width = settings.height = 33;
    settings.jitter = false;
    settings.sampling = VolumeSampling::Buffer;
    {
        Raycaster raycaster(testExecutor(), volume, tf);  // min == max: step 0
        const RgbaImage floats = raycaster.render(withSamples(settings, SampleFormat::Float));
        const RgbaImage codes = raycaster.render(withSamples(settings, SampleFormat::Unorm16));
        CHECK(allFinite(codes));
        CHECK(maxAbsDifference(codes, floats) == 0.0);
        CHECK(codes.at(16, 16).a > 0.5f);
    }
    for (int z = 0; z < 17; ++z)
        for (int y = 7; y <= 9; ++y)
            for (int x = 7; x <= 9; ++x)
                volume.values[(size_t(z) * 17 + y) * 17 + x] = std::numeric_limits<float>::quiet_NaN();
    Raycaster raycaster(testExecutor(), volume, tf);
    for (int packet : {1, 8}) {
        CAPTURE(packet);
        settings.packetWidth = packet;
        const RgbaImage floats = raycaster.render(withSamples(settings, SampleFormat::Float));
        const RgbaImage codes = raycaster.render(withSamples(settings, SampleFormat::Unorm16));
        CHECK(allFinite(codes));
        CHECK(codes.at(16, 16).a == 0.0f);  // the centre ray runs inside the NaN column
        CHECK(maxAbsDifference(codes, floats) <= kShadedTolerance);
    }
    // A hardware filter would interpolate the NaN code as a value: one clear line instead.
    settings.sampling = VolumeSampling::Image;
    settings.samples = SampleFormat::Unorm16;
    if (testExecutor().device(0).caps().images)
        CHECK_THROWS_WITH_AS(raycaster.render(settings), doctest::Contains("samples: \"unorm16\" with image sampling"),
                             InputError);
}

TEST_CASE("samples: the global illuminator with 16-bit samples, integer data" * doctest::timeout(300)) {
    const Volume volume = integerMarschnerLobb(24);
    const TransferFunction tf = integerTransferFunction();
    GlobalIlluminator illuminator(testExecutor(), volume, tf);
    RaycastSettings settings = shadedMarschnerLobbSettings(32, 28);
    settings.sampling = VolumeSampling::Buffer;
    for (IlluminationMethod which : {IlluminationMethod::Packages, IlluminationMethod::Sweep}) {
        CAPTURE(to_string(which));
        GlobalIlluminationSettings global;
        global.method = which;
        const RgbaImage floats = illuminator.render(withSamples(settings, SampleFormat::Float), global);
        const RgbaImage codes = illuminator.render(withSamples(settings, SampleFormat::Unorm16), global);
        const double difference = maxAbsDifference(codes, floats);
        MESSAGE("global illumination: max abs difference " << difference);
        CHECK(difference <= kShadedTolerance);
        CHECK(floats.at(16, 14).a > 0.1f);
    }
}

TEST_CASE("samples: the scene key" * doctest::timeout(30)) {
    const std::string head = R"({"volume": {"procedural": "marschner-lobb", "size": 8},
                                 "transfer_function": "../transfer-functions/marschner-lobb.json")";
    CHECK(sceneInDataFolder(head + "}").raycast.samples == SampleFormat::Float);
    CHECK(sceneInDataFolder(head + R"(, "samples": "unorm16"})").raycast.samples == SampleFormat::Unorm16);
    CHECK(sceneInDataFolder(head + R"(, "samples": "auto"})").raycast.samples == SampleFormat::Auto);
    CHECK_THROWS_WITH_AS(sceneInDataFolder(head + R"(, "samples": "half"})"),
                         doctest::Contains("'samples' must be \"float\", \"unorm16\" or \"auto\""), InputError);
}
