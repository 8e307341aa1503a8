// PBVR of tetrahedral meshes (cl/pbvr.cl through host/pbvr/pbvr.cpp) on the selected device (PoCL's
// CPU device here): the counter-based generator, uniform folding, the per-cell counts of
// equation 4.1, agreement with the double-precision reference, and the invariances the design
// promises (regrouping mode and depth-test variant do not change the z-buffer).
//
// Tolerances:
//   Philox known answers, host vs device streams        exact
//   folding moments, N = 400000                         |E b - 1/4| < 2e-3, |E b^2 - 1/10| < 2e-3
//                                                       (about 4.6 standard errors)
//   folding chi-square, 20 bins of b_i (Beta(1, 3))     statistic < 45.3 (p = 0.001, 19 dof)
//   counts: mean over 400 repetitions                   within 4 sigma of p_cell (sigma <= 0.5 / 20)
//   transformed counts, 10000 draws, mu 30, sigma 10    |mean - mu| < 0.5, |sd - sigma| < 0.5
//   kernel vs reference: subpixels whose key differs    <= 1 % (float vs double rounding near
//                                                       subpixel borders and table boundaries)
//                        mean |pixel difference|        <= 5e-3
//   off vs chunks vs flat, 64-bit vs two-pass           identical z-buffers
//   superimposition on the device vs on the host        identical images (both depth tests, pre
//                                                       and post, one and two devices)
//   flat counts and prefix sums scanned on the device   exact (graded meshes, one cell, empty
//                                                       cells, sizes off the block, sums > 2^40)
//   flat prepared on the device vs on the host          identical z-buffers, images and counts
//   opacity 0 / opacity 1                               exact (background; alpha 1 inside)
//   homogeneous box coverage vs 1 - exp(-lambda)        0.02 absolute (standard error ~0.006)
//   classification, parity field                        pre: red exactly 0; post: hit colour within
//                                                       0.04 of the Beta(2, 2) mean 0.625; late
//                                                       above post + 0.1 (Jensen, tent concave)
//   classification, constant field                      late = post within 1e-6, pre within 5e-4
//                                                       (10-bit colour key)
//   inverted / zero-volume cells                        counts equal, mean alpha within 0.02
//   budgets above 2^32                                  exact 64-bit prefix sums, |total - p_max|
//                                                       below the cell count
//   image border, camera inside the mesh's hull         kernel vs reference keys differ <= 1 %
//   particles exactly on a subpixel corner              exact: the one subpixel right of and below
//                                                       it (floor), in the kernel and the reference
//   mesh past the right and bottom edges                kernel vs reference keys differ <= 1 %;
//                                                       nothing wraps into column 0 or row 0
//   two devices (POCL_DEVICES="pthread pthread")        identical z-buffers and images

#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "dispatcher/device_context.h"
#include "dispatcher/event.h"
#include "dispatcher/executor.h"
#include "dispatcher/graph.h"
#include "host/core/input_error.h"
#include "host/pbvr/pbvr.h"
#include "host/pbvr/pbvr_rng.h"
#include "tierflow/cl/philox.cl.h"
#include "tierflow/cl/pbvr.cl.h"
#include "tierflow/cl/pbvr_counts.cl.h"
#include "support.h"

using namespace tierflow;

namespace {

TransferFunction rampTransferFunction(double alpha0, double alpha1) {
    TransferFunction tf;
    tf.color = {{0.0, glm::dvec3(0.0, 0.2, 1.0)}, {1.0, glm::dvec3(1.0, 0.5, 0.0)}};
    tf.opacity = {{0.0, alpha0}, {1.0, alpha1}};
    tf.name = "test ramp";
    return tf;
}

TetraMesh unitBox(int n = 4) {
    return makeBoxMesh({n, n, n}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5},
                       [](glm::dvec3 p) { return 0.5 + 0.9 * p.x * std::cos(3.0 * p.y) + 0.3 * p.z; });
}

PbvrSettings smallSettings() {
    PbvrSettings settings;
    settings.camera.eye = {0.6, 0.8, 3.0};
    settings.camera.target = {0.0, 0.0, 0.0};
    settings.camera.fovYDegrees = 30.0;
    settings.width = settings.height = 32;
    settings.subpixelLevel = 2;
    settings.particleBudget = 30000;
    settings.seed = 12345;
    settings.chunkParticles = 16;
    settings.background = {0.1, 0.1, 0.1, 1.0};
    return settings;
}

/// Runs `body` for post and pre classification, each with both depth tests, set in `settings`.
template <typename Body>
void forClassificationsAndDepthTests(PbvrSettings &settings, Body body) {
    for (PbvrClassification classification : {PbvrClassification::Post, PbvrClassification::Pre})
        for (PbvrDepthTest depthTest : {PbvrDepthTest::Auto, PbvrDepthTest::TwoPass32}) {
            CAPTURE(to_string(classification));
            CAPTURE(int(depthTest));
            settings.classification = classification;
            settings.depthTest = depthTest;
            body();
        }
}

/// Mean opacity of the 32 x 32 image's pixels whose centres lie within 10 of its centre
/// (Chebyshev distance): the face of the slab the coverage tests look through.
double centralCoverage(const RgbaImage &image) {
    double coverage = 0.0;
    int pixels = 0;
    for (int y = 0; y < 32; ++y)
        for (int x = 0; x < 32; ++x)
            if (std::max(std::abs(x + 0.5 - 16.0), std::abs(y + 0.5 - 16.0)) < 10.0) {
                coverage += image.at(x, y).a;
                ++pixels;
            }
    return coverage / pixels;
}

}  // namespace

TEST_CASE("Philox-4x32-10 matches the Random123 known answers" * doctest::timeout(5)) {
    CHECK(philox4x32_10({0, 0, 0, 0}, {0, 0}) == PhiloxCounter{0x6627e8d5u, 0xe169c58du, 0xbc57ac4cu, 0x9b00dbd8u});
    CHECK(philox4x32_10({0xffffffffu, 0xffffffffu, 0xffffffffu, 0xffffffffu}, {0xffffffffu, 0xffffffffu}) ==
          PhiloxCounter{0x408f276du, 0x41c83b0eu, 0xa20bc7c6u, 0x6d5451fdu});
    CHECK(philox4x32_10({0x243f6a88u, 0x85a308d3u, 0x13198a2eu, 0x03707344u}, {0xa4093822u, 0x299f31d0u}) ==
          PhiloxCounter{0xd16cfe09u, 0x94fdccebu, 0x5001e420u, 0x24126ea1u});
}

TEST_CASE("the device generator gives the host's streams" * doctest::timeout(20)) {
    struct Probe {
        cl_uint cell, repetition, particle, index;
    };
    const std::string probe = std::string(cl_source::philox) + std::string(cl_source::pbvr_counts) +
                              std::string(cl_source::pbvr) + R"(
__kernel void pbvr_rng_probe(TF_PROCEDURE_PARAMS, const uint2 seed, __global uint4 *out) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        const uint4 p = *(__global const uint4 *)tf_package(&tf, i);
        out[p.w] = tf_philox4x32_10((uint4)(p.x, p.y, p.z, 0u), seed);
    }
})";
    const uint64_t seed = 0x0123456789abcdefull;
    std::vector<Probe> probes;
    for (cl_uint i = 0; i < 256; ++i) probes.push_back({i * 977u, i % 7u, i * 0x9E3779B9u, i});
    std::vector<cl_uint4> device(probes.size());
    Buffer out;
    Graph graph;
    const Task task = graph.add(Procedure("pbvr_particles", probe, "pbvr_rng_probe", sizeof(Probe))
                                    .buildOptions("-DTF_PBVR_PASS=1")
                                    .bind([&](DeviceContext &context, KernelArgs &args) {
                                        out = context.createBuffer("probe", device.size() * sizeof(cl_uint4));
                                        args.add(cl_uint2{{uint32_t(seed), uint32_t(seed >> 32)}}).add(out);
                                    }));
    const RunReport report = testExecutor().run(Event(graph, "rng probe").add(task, probes));
    testExecutor().device(report.placement.front().device).read(out, device.data(), device.size() * sizeof(cl_uint4));
    for (const Probe &p : probes) {
        const PhiloxCounter host = pbvrRandom(seed, p.cell, p.repetition, p.particle);
        for (int k = 0; k < 4; ++k) CHECK(device[p.index].s[k] == host[size_t(k)]);
    }
}

TEST_CASE("Rocchini-Cignoni folding is uniform over the tetrahedron" * doctest::timeout(5)) {
    const int samples = 400000;
    double mean[4] = {}, square[4] = {};
    const int bins = 20;
    std::vector<double> histogram(size_t(4 * bins), 0.0);
    size_t outside = 0;
    for (int i = 0; i < samples; ++i) {
        const PhiloxCounter r = pbvrRandom(7, 3, 0, uint32_t(i));
        const auto b = foldIntoTetrahedron(pbvrUniform(r[0]), pbvrUniform(r[1]), pbvrUniform(r[2]));
        for (int k = 0; k < 4; ++k) {
            outside += b[size_t(k)] >= -1e-15 ? 0 : 1;
            mean[k] += b[size_t(k)];
            square[k] += b[size_t(k)] * b[size_t(k)];
            histogram[size_t(k * bins + std::min(bins - 1, int(b[size_t(k)] * bins)))] += 1.0;
        }
    }
    CHECK(outside == 0u);
    for (int k = 0; k < 4; ++k) {
        CAPTURE(k);
        CHECK(std::abs(mean[k] / samples - 0.25) < 2e-3);
        CHECK(std::abs(square[k] / samples - 0.1) < 2e-3);  // Var = 3/80 for Dirichlet(1,1,1,1)
        // Each b_i is Beta(1, 3): P(b < x) = 1 - (1 - x)^3.
        double chiSquare = 0.0;
        for (int bin = 0; bin < bins; ++bin) {
            const double x0 = double(bin) / bins, x1 = double(bin + 1) / bins;
            const double expected = samples * (std::pow(1.0 - x0, 3) - std::pow(1.0 - x1, 3));
            const double observed = histogram[size_t(k * bins + bin)];
            chiSquare += (observed - expected) * (observed - expected) / expected;
        }
        MESSAGE("b" << k << ": chi-square " << chiSquare);
        CHECK(chiSquare < 45.3);
    }
}

TEST_CASE("per-cell counts follow equation 4.1 in mean and round only the fraction" * doctest::timeout(5)) {
    const TetraMesh mesh = makeGradedMesh({4, 4, 4}, {0, 0, 0}, {1, 1, 1}, 1000.0, [](glm::dvec3 p) { return p.x; });
    const std::vector<uint8_t> visible(mesh.cellCount(), 1);
    PbvrSettings settings;
    settings.particleBudget = 5000.0;
    const std::vector<double> expected = pbvrExpectedCounts(mesh, visible, settings);
    double sum = 0.0;
    for (size_t c = 0; c < mesh.cellCount(); ++c) {
        CHECK(expected[c] == doctest::Approx(mesh.cellVolume(c) / mesh.totalVolume() * 5000.0).epsilon(1e-12));
        sum += expected[c];
    }
    CHECK(sum == doctest::Approx(5000.0).epsilon(1e-12));
    const int repetitions = 400;
    std::vector<double> mean(mesh.cellCount(), 0.0);
    size_t offRange = 0;
    for (int r = 0; r < repetitions; ++r) {
        const std::vector<uint32_t> counts = pbvrCellCounts(expected, settings, uint32_t(r));
        for (size_t c = 0; c < counts.size(); ++c) {
            const auto whole = uint32_t(std::floor(expected[c]));
            offRange += counts[c] == whole || counts[c] == whole + 1 ? 0 : 1;
            mean[c] += counts[c] / double(repetitions);
        }
    }
    CHECK(offRange == 0u);
    for (size_t c = 0; c < mean.size(); ++c) CHECK(std::abs(mean[c] - expected[c]) < 4.0 * 0.5 / std::sqrt(repetitions));
    // Skipping: below the threshold nothing.
    settings.skipThreshold = 20.0;
    const std::vector<double> skipped = pbvrExpectedCounts(mesh, visible, settings);
    for (size_t c = 0; c < mesh.cellCount(); ++c) CHECK((skipped[c] == 0.0) == (expected[c] < 20.0));
    // A cell of 2^32 or more particles is refused, not wrapped.
    settings.skipThreshold = 0.0;
    CHECK_THROWS_AS(pbvrCellCounts({5.0e9}, settings, 0), InputError);
}

TEST_CASE("transformed counts follow the clamped Gaussian of equations 4.28 to 4.30" * doctest::timeout(5)) {
    PbvrSettings settings;
    settings.seed = 99;
    // P_proj = 1/2: mu = p / 2 and sigma = p / 6, so the clamp at 0 and p (3 sigma) hardly acts.
    const std::vector<double> expected(500, 60.0), meanOpacity(500, 0.5);
    double mean = 0.0, square = 0.0;
    size_t outside = 0;
    const int repetitions = 20;
    for (int r = 0; r < repetitions; ++r)
        for (uint32_t count : pbvrTransformedCounts(expected, meanOpacity, settings, uint32_t(r))) {
            outside += count <= 60u ? 0 : 1;
            mean += count / (500.0 * repetitions);
            square += double(count) * count / (500.0 * repetitions);
        }
    const double deviation = std::sqrt(square - mean * mean);
    MESSAGE("mean " << mean << " (mu 30), standard deviation " << deviation << " (sigma 10, plus rounding)");
    CHECK(outside == 0u);
    CHECK(std::abs(mean - 30.0) < 0.5);  // standard error 10 / sqrt(10000) = 0.1
    CHECK(std::abs(deviation - 10.0) < 0.5);
    // Zero opacity at every vertex: no particles.
    for (uint32_t count : pbvrTransformedCounts(expected, std::vector<double>(500, 0.0), settings, 0)) CHECK(count == 0u);
}

TEST_CASE("kernel matches the double-precision reference" * doctest::timeout(30)) {
    const TetraMesh mesh = unitBox();
    const TransferFunction tf = rampTransferFunction(0.05, 0.6);
    PbvrSettings settings = smallSettings();
    settings.repetitions = 2;
    SUBCASE("outside the mesh") {}
    SUBCASE("transformed generation") {
        settings.generation = PbvrGeneration::Transformed;
        settings.particleBudget = 10000;
    }
    SUBCASE("calibrated density") {
        settings.density = PbvrDensity::Calibrated;
    }
    SUBCASE("pre-classification") {
        settings.classification = PbvrClassification::Pre;
    }
    SUBCASE("pre-classification, calibrated density") {
        settings.classification = PbvrClassification::Pre;
        settings.density = PbvrDensity::Calibrated;
    }
    SUBCASE("camera inside the mesh: particles behind the eye are dropped") {
        settings.camera.eye = {0.1, 0.05, 0.2};
        settings.camera.target = {0.0, 0.0, -1.0};
        settings.camera.fovYDegrees = 60.0;
    }
    PbvrRenderer renderer(testExecutor(), mesh, tf);
    PbvrStatistics stats;
    const RgbaImage image = renderer.render(settings, nullptr, &stats);
    std::vector<uint64_t> referenceDepth;
    const RgbaImage reference = renderPbvrReference(mesh, tf, settings, &referenceDepth);
    const std::vector<uint64_t> &depth = renderer.lastDepthBuffer();
    REQUIRE(depth.size() == referenceDepth.size());
    // The depth bits of a winner differ in the last places (float vs double z); what counts is
    // which subpixels are hit and with which colour.
    size_t differing = 0, hit = 0;
    double depthError = 0.0;
    const auto depthOf = [](uint64_t key) {
        const auto bits = uint32_t(key >> 32);
        float z;
        std::memcpy(&z, &bits, sizeof(z));
        return double(z);
    };
    for (size_t i = 0; i < depth.size(); ++i) {
        const bool bothHit = depth[i] != UINT64_MAX && referenceDepth[i] != UINT64_MAX;
        const bool same = bothHit ? (depth[i] & 0xFFFFFFFFu) == (referenceDepth[i] & 0xFFFFFFFFu) : depth[i] == referenceDepth[i];
        differing += same ? 0 : 1;
        hit += depth[i] != UINT64_MAX ? 1 : 0;
        if (bothHit && same)
            depthError = std::max(depthError, std::abs(depthOf(depth[i]) - depthOf(referenceDepth[i])) / depthOf(referenceDepth[i]));
    }
    double meanError = 0.0, maxError = 0.0;
    for (size_t i = 0; i < image.pixels.size(); ++i)
        for (int k = 0; k < 4; ++k) {
            const double e = std::abs(double(image.pixels[i][k]) - double(reference.pixels[i][k]));
            meanError += e / (4.0 * double(image.pixels.size()));
            maxError = std::max(maxError, e);
        }
    MESSAGE("particles " << stats.particles << ", hit subpixels " << hit << " of " << depth.size() << ", differing keys "
                         << differing << ", mean |diff| " << meanError << ", max |diff| " << maxError
                         << ", max relative depth difference " << depthError
                         << std::string(stats.atomic64 ? " (64-bit atomics)" : " (two-pass)"));
    CHECK(hit > depth.size() / 10);
    CHECK(double(differing) <= 0.01 * double(depth.size()));
    CHECK(meanError <= 5e-3);
    CHECK(depthError <= 1e-5);
}

TEST_CASE("regrouping and depth-test variants give identical z-buffers" * doctest::timeout(30)) {
    const TetraMesh mesh = makeGradedMesh({4, 4, 4}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, 1000.0,
                                          [](glm::dvec3 p) { return 0.5 + p.x; });
    const TransferFunction tf = rampTransferFunction(0.1, 0.9);
    PbvrRenderer renderer(testExecutor(), mesh, tf);
    PbvrSettings settings = smallSettings();
    settings.regrouping = PbvrRegrouping::Off;
    RunReport offReport, chunkReport;
    const RgbaImage off = renderer.render(settings, &offReport);
    const std::vector<uint64_t> offDepth = renderer.lastDepthBuffer();
    settings.regrouping = PbvrRegrouping::Chunks;
    settings.chunkParticles = 7;
    const RgbaImage chunks = renderer.render(settings, &chunkReport);
    CHECK(renderer.lastDepthBuffer() == offDepth);
    for (size_t i = 0; i < off.pixels.size(); ++i) CHECK(off.pixels[i] == chunks.pixels[i]);
    CHECK(chunkReport.generations > offReport.generations);
    settings.regrouping = PbvrRegrouping::Flat;
    settings.chunkParticles = 13;
    const RgbaImage flat = renderer.render(settings);
    CHECK(renderer.lastDepthBuffer() == offDepth);
    for (size_t i = 0; i < off.pixels.size(); ++i) CHECK(off.pixels[i] == flat.pixels[i]);
    // Many spans, cut on the device: spans of 3 chunks (40 rounds down to 39 particles), of one
    // chunk (a span below the chunk size is one chunk), and spans that leave a short last chunk.
    for (uint32_t spanParticles : {40u, 1u, 100u}) {
        CAPTURE(spanParticles);
        settings.spanParticles = spanParticles;
        RunReport flatReport;
        PbvrStatistics stats;
        const RgbaImage spanned = renderer.render(settings, &flatReport, &stats);
        CHECK(renderer.lastDepthBuffer() == offDepth);
        CHECK(spanned.pixels == off.pixels);
        const uint64_t spanStep = std::max<uint64_t>(1, spanParticles / 13) * 13;
        REQUIRE(flatReport.procedures.size() == 2);
        CHECK(flatReport.procedures[0].name == "pbvr_span");
        CHECK(flatReport.procedures[0].packages == (stats.particles + spanStep - 1) / spanStep);
        CHECK(flatReport.procedures[1].packages == (stats.particles + 12) / 13);
        CHECK(flatReport.procedures[0].packages > 100);
        // Spans in one generation, all their flat packages in the next, in one launch (the
        // queues grew in the first flat frame above).
        CHECK(flatReport.generations == 2);
        CHECK(flatReport.procedures[1].launches == 1);
    }
    settings.spanParticles = PbvrSettings{}.spanParticles;
    settings.regrouping = PbvrRegrouping::Chunks;
    settings.generation = PbvrGeneration::Transformed;
    settings.regrouping = PbvrRegrouping::Off;
    renderer.render(settings);
    const std::vector<uint64_t> transformedDepth = renderer.lastDepthBuffer();
    settings.regrouping = PbvrRegrouping::Flat;
    renderer.render(settings);
    CHECK(renderer.lastDepthBuffer() == transformedDepth);
    settings.regrouping = PbvrRegrouping::Chunks;
    renderer.render(settings);
    CHECK(renderer.lastDepthBuffer() == transformedDepth);
    settings.generation = PbvrGeneration::Rejection;
    settings.depthTest = PbvrDepthTest::TwoPass32;
    PbvrStatistics stats;
    renderer.render(settings, nullptr, &stats);
    CHECK_FALSE(stats.atomic64);
    CHECK(renderer.lastDepthBuffer() == offDepth);
}

TEST_CASE("count rules give pbvrCellCounts exactly" * doctest::timeout(10)) {
    // Fractions at and around the uniform's steps ((m + 1/2) / 2^24) and random ones: the
    // integer rule the device applies against the double comparison of the host.
    std::vector<double> expected{0.0, 1e-12, 0.5 / 16777216.0, std::nextafter(0.5 / 16777216.0, 1.0), 3.0,
                                 7.0 + 1.5 / 16777216.0, 2.0 - 0.5 / 16777216.0, 1e6 + 0.25, 4294967294.5};
    for (int c = 0; c < 20000; ++c) expected.push_back(std::ldexp(double((c * 2654435761u) % 1000003u), -12) + 0.5 * (c % 3));
    PbvrSettings settings;
    settings.seed = 99;
    const auto rules = pbvrCountRules(expected);
    for (uint32_t repetition : {0u, 5u}) {
        const std::vector<uint32_t> counts = pbvrCellCounts(expected, settings, repetition);
        size_t differing = 0;
        for (size_t c = 0; c < expected.size(); ++c) {
            const PhiloxCounter r = pbvrRandom(settings.seed, uint32_t(c), repetition, kPbvrCountStream);
            const uint32_t count = rules[c][1] == 0 ? rules[c][0] : rules[c][0] + ((r[0] >> 8) < rules[c][1] ? 1u : 0u);
            differing += count != counts[c] ? 1 : 0;
        }
        CHECK(differing == 0);
    }
    CHECK(rules[0] == std::array<uint32_t, 2>{0u, 0u});
    CHECK(rules[2] == std::array<uint32_t, 2>{0u, 0u});  // (0 + 1/2) / 2^24 < 1/2 / 2^24 never holds
    CHECK(rules[3] == std::array<uint32_t, 2>{0u, 1u});
    CHECK_THROWS_AS(pbvrCountRules({4294967295.5}), InputError);
}

TEST_CASE("counts and packages drawn on the device give the host-prepared z-buffer" * doctest::timeout(60)) {
    // pbvr_cells draws each cell's count and emits its package on the device; the host path
    // uploads the packages it built. The same particles, so the same z-buffer, image and count.
    const TetraMesh mesh = makeGradedMesh({5, 4, 3}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, 300.0,
                                          [](glm::dvec3 p) { return 0.5 + p.x - 0.3 * p.y; });
    const TransferFunction tf = rampTransferFunction(0.1, 0.9);
    PbvrRenderer renderer(testExecutor(), mesh, tf);
    PbvrSettings settings = smallSettings();
    settings.particleBudget = 20000.5;  // fractional counts in every cell
    settings.repetitions = 3;
    for (PbvrRegrouping regrouping : {PbvrRegrouping::Off, PbvrRegrouping::Chunks})
        for (PbvrDepthTest test : {PbvrDepthTest::Auto, PbvrDepthTest::TwoPass32}) {
            CAPTURE(to_string(regrouping));
            CAPTURE(int(test));
            settings.regrouping = regrouping;
            settings.chunkParticles = 9;
            settings.depthTest = test;
            settings.preparation = PbvrPreparation::Host;
            PbvrStatistics hostStats, deviceStats;
            RunReport hostReport, deviceReport;
            const RgbaImage host = renderer.render(settings, &hostReport, &hostStats);
            const std::vector<uint64_t> hostDepth = renderer.lastDepthBuffer();
            settings.preparation = PbvrPreparation::Device;
            const RgbaImage device = renderer.render(settings, &deviceReport, &deviceStats);
            CHECK(renderer.lastDepthBuffer() == hostDepth);
            CHECK(device.pixels == host.pixels);
            CHECK(deviceStats.particles == hostStats.particles);
            CHECK(deviceStats.particles > 50000);
            REQUIRE(deviceReport.procedures.size() == 2);
            CHECK(deviceReport.procedures[0].name == "pbvr_cells");
            // One range of up to 256 cells per repetition and pass, and then the host's packages.
            const size_t passes = deviceStats.atomic64 ? 1 : 2;
            CHECK(deviceReport.procedures[0].packages == passes * 3 * ((mesh.cellCount() + 255) / 256));
            REQUIRE(hostReport.procedures.size() == 1);
            CHECK(deviceReport.procedures[1].packages == hostReport.procedures[0].packages);
        }
}

TEST_CASE("flat counts and prefix sums scanned on the device equal the host's" * doctest::timeout(60)) {
    // cl/pbvr_counts.cl draws each cell's count from its rule and scans them in 64 bits, blocks
    // of up to 256 cells and a carry over rounds of 256 block sums; the host draws with
    // pbvrCellCounts and sums with pbvrCountPrefix. Exact.
    DeviceContext &device = testExecutor().device(0);
    PbvrSettings settings = smallSettings();
    const auto check = [&](const std::vector<double> &expected, uint32_t repetition) {
        const std::vector<uint64_t> host = pbvrCountPrefix(pbvrCellCounts(expected, settings, repetition));
        const std::vector<uint64_t> scanned =
            pbvrDeviceCountPrefix(device, pbvrCountRules(expected), settings.seed, settings.cellIdBase, repetition);
        REQUIRE(scanned.size() == host.size());
        size_t differing = 0;
        for (size_t i = 0; i < host.size(); ++i) differing += scanned[i] != host[i] ? 1 : 0;
        CHECK(differing == 0);
        return host.back();
    };
    SUBCASE("graded meshes") {
        for (const glm::ivec3 cubes : {glm::ivec3(5, 4, 3), glm::ivec3(13, 11, 9)}) {
            const TetraMesh mesh = makeGradedMesh(cubes, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, 300.0,
                                                  [](glm::dvec3 p) { return 0.5 + p.x - 0.3 * p.y; });
            const std::vector<uint8_t> visible = pbvrVisibleCells(mesh, rampTransferFunction(0.0, 0.9));
            for (double budget : {777.25, 20000.5, 3.0e6}) {
                settings.particleBudget = budget;
                CAPTURE(mesh.cellCount());
                CAPTURE(budget);
                for (uint32_t repetition : {0u, 5u}) CHECK(check(pbvrExpectedCounts(mesh, visible, settings), repetition) > 0);
            }
        }
    }
    SUBCASE("one cell, all cells empty, sizes off the block") {
        CHECK(check({2.5}, 0) >= 2);
        CHECK(check({0.0}, 0) == 0);
        CHECK(check(std::vector<double>(1000, 0.0), 0) == 0);
        for (size_t cells : {255u, 256u, 257u, 65537u, 70001u}) {  // 65537 and more: two rounds of block sums
            CAPTURE(cells);
            std::vector<double> expected(cells);
            for (size_t c = 0; c < cells; ++c) expected[c] = double(c % 7) + 0.125 * double(c % 5);
            check(expected, 1);
        }
    }
    SUBCASE("sums far above 2^32: the 64-bit carry") {
        std::vector<double> expected(600);
        for (size_t c = 0; c < expected.size(); ++c) expected[c] = c % 3 == 0 ? 4294967294.5 : 3.0e9 + 0.25 * double(c % 4);
        CHECK(check(expected, 2) > (uint64_t(1) << 40));
        settings.cellIdBase = 1000;  // a piece of a partitioned mesh keys its streams by global cell
        check(expected, 2);
    }
}

TEST_CASE("flat prepared on the device gives the host-prepared image bit for bit" * doctest::timeout(60)) {
    // The device draws the counts, scans them and emits the spans (pbvr_flat_spans); the host
    // path uploads its prefix sum and spans. The same particles: the same z-buffer and image.
    const TetraMesh mesh = makeGradedMesh({5, 4, 3}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, 300.0,
                                          [](glm::dvec3 p) { return 0.5 + p.x - 0.3 * p.y; });
    const TransferFunction tf = rampTransferFunction(0.1, 0.9);
    PbvrRenderer renderer(testExecutor(), mesh, tf);
    PbvrSettings settings = smallSettings();
    settings.particleBudget = 20000.5;
    settings.repetitions = 3;
    settings.regrouping = PbvrRegrouping::Flat;
    settings.chunkParticles = 9;
    settings.spanParticles = 90;  // about 220 spans: runs of 13 per repetition
    forClassificationsAndDepthTests(settings, [&] {
            settings.preparation = PbvrPreparation::Host;
            PbvrStatistics hostStats, deviceStats;
            RunReport deviceReport;
            const RgbaImage host = renderer.render(settings, nullptr, &hostStats);
            const std::vector<uint64_t> hostDepth = renderer.lastDepthBuffer();
            CHECK(hostStats.preparation == "host");
            settings.preparation = PbvrPreparation::Device;
            for (int frame = 0; frame < 2; ++frame) {  // the second frame reuses the scanned prefix sums
                const RgbaImage device = renderer.render(settings, &deviceReport, &deviceStats);
                CHECK(renderer.lastDepthBuffer() == hostDepth);
                CHECK(device.pixels == host.pixels);
                CHECK(deviceStats.particles == hostStats.particles);
            }
            CHECK(deviceStats.preparation == "device");
            CHECK(deviceStats.particles > 50000);
            REQUIRE(deviceReport.procedures.size() == 3);
            CHECK(deviceReport.procedures[0].name == "pbvr_flat_spans");
            CHECK(deviceReport.procedures[1].name == "pbvr_span");
            CHECK(deviceReport.procedures[2].name == "pbvr_flat");
            const size_t passes = deviceStats.atomic64 ? 1 : 2;
            // The spans that start before each repetition's total, cut into pieces of 9.
            CHECK(deviceReport.procedures[1].packages >= passes * 3 * (hostStats.particles / 3 / 90));
            CHECK(deviceReport.procedures[1].packages <= passes * (hostStats.particles / 90 + 3));
        });
    SUBCASE("no particle anywhere") {
        settings.particleBudget = 0.0;
        settings.preparation = PbvrPreparation::Device;
        PbvrStatistics stats;
        const RgbaImage image = renderer.render(settings, nullptr, &stats);
        CHECK(stats.particles == 0);
        size_t other = 0;
        for (const glm::vec4 &pixel : image.pixels) other += pixel != image.pixels.front() ? 1 : 0;
        CHECK(other == 0);
        CHECK(image.pixels.front().a == doctest::Approx(1.0));
        CHECK(image.pixels.front().r == doctest::Approx(0.1));
    }
}

TEST_CASE("superimposition on the device gives the host's image bit for bit" * doctest::timeout(60)) {
    // Both depth tests superimpose on the device (the two-pass buffers combined there first);
    // the CPU function pbvrSuperimpose of the same z-buffer is the reference. l = 3 makes the
    // weight 1/9 inexact, so a different order or a fused multiply-add would show. Depth
    // weighting (zeta's quotient) and late classification (double sums of zeta and indices) too,
    // on a device with fp64; without it they superimpose on the host.
    const TetraMesh mesh = makeGradedMesh({4, 4, 4}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, 100.0,
                                          [](glm::dvec3 p) { return 0.5 + p.x - 0.4 * p.z; });
    const TransferFunction tf = rampTransferFunction(0.2, 0.7);
    PbvrRenderer renderer(testExecutor(), mesh, tf);
    const PbvrTable table = makePbvrTable(mesh, tf, PbvrSettings{}.tableEntries);
    const bool fp64 = testExecutor().device(0).caps().fp64;
    PbvrSettings settings = smallSettings();
    settings.subpixelLevel = 3;
    settings.particleBudget = 8000;  // partial coverage: both background and particles count
    settings.background = {0.3, 0.2, 0.7, 0.6};
    for (bool weighting : {false, true})
        for (PbvrClassification classification :
             {PbvrClassification::Post, PbvrClassification::Pre, PbvrClassification::Late})
            for (PbvrDepthTest depthTest : {PbvrDepthTest::Auto, PbvrDepthTest::TwoPass32}) {
                CAPTURE(weighting);
                CAPTURE(to_string(classification));
                CAPTURE(int(depthTest));
                settings.depthWeighting = weighting;
                settings.classification = classification;
                settings.depthTest = depthTest;
                const bool plain = !weighting && classification != PbvrClassification::Late;
                settings.repetitions = 1;
                PbvrStatistics stats;
                const RgbaImage image = renderer.render(settings, nullptr, &stats);
                CHECK(stats.superimposition == (plain || fp64 ? "device" : "host"));
                std::vector<glm::vec4> sum;
                pbvrSuperimpose(renderer.lastDepthBuffer(), table, settings, sum);
                REQUIRE(sum.size() == image.pixels.size());
                CHECK(std::equal(sum.begin(), sum.end(), image.pixels.begin()));
                // Weighting must have weighed something: a pixel with several depths.
                if (weighting) CHECK(image.pixels != renderer.render([&] {
                    PbvrSettings unweighted = settings;
                    unweighted.depthWeighting = false;
                    return unweighted;
                }()).pixels);
                settings.repetitions = 3;
                const RgbaImage repeated = renderer.render(settings, nullptr, &stats);
                settings.depthTest = depthTest == PbvrDepthTest::Auto ? PbvrDepthTest::TwoPass32 : PbvrDepthTest::Auto;
                CHECK(renderer.render(settings).pixels == repeated.pixels);
            }
}

TEST_CASE("opacity 0 renders the background and opacity 1 a solid silhouette" * doctest::timeout(30)) {
    const TetraMesh mesh = unitBox(2);
    PbvrSettings settings = smallSettings();
    settings.camera.eye = {0.0, 0.0, 3.0};
    {
        PbvrRenderer renderer(testExecutor(), mesh, rampTransferFunction(0.0, 0.0));
        PbvrStatistics stats;
        const RgbaImage image = renderer.render(settings, nullptr, &stats);
        CHECK(stats.particles == 0u);
        CHECK(stats.cellsSkipped == mesh.cellCount());
        for (const glm::vec4 &p : image.pixels) CHECK(p == glm::vec4(0.1f, 0.1f, 0.1f, 1.0f));
    }
    settings.background = {0.0, 0.0, 0.0, 0.0};
    settings.particleBudget = 200000;
    PbvrRenderer renderer(testExecutor(), mesh, rampTransferFunction(1.0, 1.0));
    const RgbaImage image = renderer.render(settings);
    // The front face z = 0.5 spans |x|, |y| < 0.5 / 2.5 / tan(15 deg) * 16 = 11.9 pixels around the centre.
    for (int y = 0; y < 32; ++y)
        for (int x = 0; x < 32; ++x) {
            const double dx = std::abs(x + 0.5 - 16.0), dy = std::abs(y + 0.5 - 16.0);
            CAPTURE(x);
            CAPTURE(y);
            if (std::max(dx, dy) < 10.5) CHECK(image.at(x, y).a == 1.0f);
            if (std::max(dx, dy) > 15.0) CHECK(image.at(x, y).a == 0.0f);
        }
}

TEST_CASE("cells without opacity get no particles" * doctest::timeout(30)) {
    // Opacity 0 below scalar 0.5, scalar = x + 0.5: the half x < 0 is empty.
    const TetraMesh mesh = makeBoxMesh({4, 4, 4}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5},
                                       [](glm::dvec3 p) { return p.x + 0.5; });
    TransferFunction tf = rampTransferFunction(0.0, 1.0);
    tf.opacity = {{0.0, 0.0}, {0.5, 0.0}, {1.0, 1.0}};
    const std::vector<uint8_t> visible = pbvrVisibleCells(mesh, tf);
    PbvrSettings settings = smallSettings();
    settings.camera.eye = {0.0, 0.0, 3.0};
    settings.background = {0.0, 0.0, 0.0, 0.0};
    const std::vector<double> expected = pbvrExpectedCounts(mesh, visible, settings);
    for (size_t c = 0; c < mesh.cellCount(); ++c) {
        double hi = -1.0;
        for (uint32_t id : mesh.cells[c]) hi = std::max(hi, double(mesh.scalars[id]));
        CHECK((expected[c] == 0.0) == (hi <= 0.5));
    }
    PbvrRenderer renderer(testExecutor(), mesh, tf);
    const RgbaImage image = renderer.render(settings);
    // Head on, the empty half x < 0 projects left of the centre column (perspective keeps sides).
    for (int y = 0; y < 32; ++y)
        for (int x = 0; x < 15; ++x) CHECK(image.at(x, y).a == 0.0f);
    double right = 0.0;
    for (int y = 0; y < 32; ++y)
        for (int x = 17; x < 32; ++x) right += image.at(x, y).a;
    CHECK(right > 10.0);
}

TEST_CASE("settings are validated" * doctest::timeout(5)) {
    PbvrSettings settings;
    settings.subpixelLevel = 0;
    CHECK_THROWS_AS(validate(settings), InputError);
    settings = PbvrSettings{};
    settings.repetitions = 0;
    CHECK_THROWS_AS(validate(settings), InputError);
    settings = PbvrSettings{};
    settings.particleBudget = -1.0;
    CHECK_THROWS_AS(validate(settings), InputError);
    settings = PbvrSettings{};
    settings.chunkParticles = 0;
    CHECK_THROWS_AS(validate(settings), InputError);
}

TEST_CASE("homogeneous box: subpixel coverage matches the Poisson closed form" * doctest::timeout(30)) {
    // Density rho = p_max / V, acceptance alpha: a subpixel's frustum through the box (depth
    // z0..z1 from a distant eye, footprint (2 z tan(fov/2) / (l h))^2) holds about
    // Poisson(lambda) accepted particles, lambda = rho alpha (2 tan / (l h))^2 (z1^3 - z0^3) / 3,
    // so it is hit with probability 1 - exp(-lambda). Counts per cell are fixed, not Poisson, but
    // each frustum crosses many cells. Tolerance 0.02 on the mean over ~1600 subpixels x 4
    // repetitions (standard error ~0.006).
    const TetraMesh mesh = unitBox(4);
    PbvrRenderer renderer(testExecutor(), mesh, rampTransferFunction(0.5, 0.5));
    PbvrSettings settings = smallSettings();
    settings.camera.eye = {0.0, 0.0, 20.0};
    const double tanHalf = 0.6 / 19.5;
    settings.camera.fovYDegrees = 2.0 * std::atan(tanHalf) * 180.0 / 3.14159265358979323846;
    settings.background = {0.0, 0.0, 0.0, 0.0};
    settings.particleBudget = 8000;
    settings.repetitions = 4;
    const double footprint = 2.0 * tanHalf / double(settings.subpixelLevel * settings.height);
    const double lambda = settings.particleBudget * 0.5 * footprint * footprint *
                          (std::pow(20.5, 3) - std::pow(19.5, 3)) / 3.0;
    const RgbaImage image = renderer.render(settings);
    const double coverage = centralCoverage(image);
    MESSAGE("lambda " << lambda << ": coverage " << coverage << ", closed form " << 1.0 - std::exp(-lambda));
    CHECK(std::abs(coverage - (1.0 - std::exp(-lambda))) < 0.02);
}

TEST_CASE("depth weighting follows equation 4.15 in the superimposition" * doctest::timeout(5)) {
    PbvrSettings settings;
    settings.width = settings.height = 1;
    settings.subpixelLevel = 2;
    settings.background = {0.0, 0.0, 1.0, 1.0};
    settings.depthWeighting = true;
    PbvrTable table;
    table.entries = {glm::vec4(1.0f, 0.0f, 0.0f, 1.0f)};
    const auto key = [](float z) {
        uint32_t bits;
        std::memcpy(&bits, &z, sizeof(bits));
        return uint64_t(bits) << 32;
    };
    // Depths 1, 2, 3 and one empty subpixel: weights 1, 1/2, 0, the empty one background.
    std::vector<glm::vec4> sum;
    pbvrSuperimpose({key(1.0f), key(2.0f), key(3.0f), UINT64_MAX}, table, settings, sum);
    CHECK(sum[0].r == doctest::Approx(1.5 / 4));
    CHECK(sum[0].b == doctest::Approx(2.5 / 4));
    CHECK(sum[0].a == doctest::Approx(1.0));
    // One shared depth: every weight is 1, as without weighting.
    sum.clear();
    pbvrSuperimpose({key(2.0f), key(2.0f), UINT64_MAX, UINT64_MAX}, table, settings, sum);
    CHECK(sum[0].r == doctest::Approx(0.5));
    CHECK(sum[0].b == doctest::Approx(0.5));
}

TEST_CASE("calibrated density: a homogeneous slab converges to its emission-absorption opacity" * doctest::timeout(30)) {
    // Opacity alpha per unit distance through a unit-deep box: the ray caster's pixel alpha is
    // 1 - (1 - alpha)^1 whatever the subpixel level; the calibrated density reproduces it in
    // expectation. Tolerance 0.02 absolute on the mean over ~1600 subpixels x 8 repetitions
    // (standard error ~0.005, plus the small bias of fixed per-cell counts against Poisson).
    const TetraMesh mesh = unitBox(4);
    PbvrSettings settings = smallSettings();
    settings.camera.eye = {0.0, 0.0, 20.0};
    settings.camera.fovYDegrees = 2.0 * std::atan(0.6 / 19.5) * 180.0 / 3.14159265358979323846;
    settings.background = {0.0, 0.0, 0.0, 0.0};
    settings.density = PbvrDensity::Calibrated;
    settings.repetitions = 8;
    for (double alpha : {0.3, 0.5, 0.8}) {
        CAPTURE(alpha);
        PbvrRenderer renderer(testExecutor(), mesh, rampTransferFunction(alpha, alpha));
        for (int level : {1, 2, 3}) {
            CAPTURE(level);
            settings.subpixelLevel = level;
            PbvrStatistics stats;
            const RgbaImage image = renderer.render(settings, nullptr, &stats);
            const double coverage = centralCoverage(image);
            MESSAGE("alpha " << alpha << ", l " << level << ": coverage " << coverage << " (closed form " << alpha
                             << "), particles per repetition " << stats.particles / 8);
            CHECK(std::abs(coverage - alpha) < 0.02);
        }
    }
}

namespace {

/// Colour black at scalars 0 and 1, white at 0.5; opacity `alpha` everywhere.
TransferFunction tentTransferFunction(double alpha) {
    TransferFunction tf;
    tf.color = {{0.0, glm::dvec3(0.0)}, {0.5, glm::dvec3(1.0)}, {1.0, glm::dvec3(0.0)}};
    tf.opacity = {{0.0, alpha}, {1.0, alpha}};
    tf.name = "tent";
    return tf;
}

/// Mean red over the pixels of the central 20 x 20 (all inside the box's projection) and their
/// mean alpha.
std::array<double, 2> centralMeans(const RgbaImage &image) {
    double red = 0.0, alpha = 0.0;
    int pixels = 0;
    for (int y = 6; y < 26; ++y)
        for (int x = 6; x < 26; ++x) {
            red += image.at(x, y).r;
            alpha += image.at(x, y).a;
            ++pixels;
        }
    return {red / pixels, alpha / pixels};
}

}  // namespace

TEST_CASE("classification: pre, post and late differ as analysed on a parity field" * doctest::timeout(60)) {
    // Scalar (i + j + k) mod 2 at the grid points: along every Kuhn path the parity alternates,
    // so every tetrahedron has vertex scalars (0, 1, 0, 1).
    //  - pre: every vertex classifies to black, so every particle is black: red exactly 0;
    //  - post: a uniform particle's scalar b1 + b3 is Beta(2, 2), whose tent colour
    //    1 - |2s - 1| has mean 0.625; with opacity low enough that first hits spread over many
    //    cube periods in depth, hit subpixels show that mean (tolerance 0.04; the front-most
    //    period is weighted a little more);
    //  - late: a pixel averages its 16 subpixels' scalars first and shows the tent of the mean;
    //    the tent is concave, so by Jensen's inequality late >= post pixel by pixel, and with
    //    means near 0.5 clearly so (measured 0.79 against 0.61; checked > post + 0.1).
    const int n = 8;
    const TetraMesh mesh = makeBoxMesh({n, n, n}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, [&](glm::dvec3 p) {
        const glm::ivec3 index = glm::ivec3(glm::round((p + 0.5) * double(n)));
        return double((index.x + index.y + index.z) % 2);
    });
    const TransferFunction tf = tentTransferFunction(0.9);
    PbvrRenderer renderer(testExecutor(), mesh, tf);
    PbvrSettings settings = smallSettings();
    settings.camera.eye = {0.0, 0.0, 3.0};
    settings.background = {0.0, 0.0, 0.0, 0.0};
    settings.subpixelLevel = 4;
    settings.particleBudget = 200000;
    settings.classification = PbvrClassification::Post;
    const auto post = centralMeans(renderer.render(settings));
    settings.classification = PbvrClassification::Pre;
    const auto pre = centralMeans(renderer.render(settings));
    settings.classification = PbvrClassification::Late;
    const auto late = centralMeans(renderer.render(settings));
    MESSAGE("mean red / alpha: pre " << pre[0] << " / " << pre[1] << ", post " << post[0] << " / " << post[1] << ", late "
                                     << late[0] << " / " << late[1]);
    // Hit subpixels show the colour at alpha 1, so red / alpha is the hit subpixels' mean colour.
    CHECK(pre[1] > 0.5);
    CHECK(pre[0] == 0.0);
    CHECK(std::abs(post[0] / post[1] - 0.625) < 0.04);
    CHECK(late[0] / late[1] > post[0] / post[1] + 0.1);
    // Same particles accepted (opacity is constant), so the same coverage.
    CHECK(std::abs(pre[1] - post[1]) < 1e-6);
    CHECK(late[1] == post[1]);
}

TEST_CASE("classification: pre, post and late agree on a constant field" * doctest::timeout(60)) {
    const TetraMesh mesh = makeBoxMesh({3, 3, 3}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, [](glm::dvec3) { return 0.3; });
    const TransferFunction tf = rampTransferFunction(0.4, 0.4);
    PbvrRenderer renderer(testExecutor(), mesh, tf);
    PbvrSettings settings = smallSettings();
    settings.classification = PbvrClassification::Post;
    const RgbaImage post = renderer.render(settings);
    settings.classification = PbvrClassification::Late;
    const RgbaImage late = renderer.render(settings);
    settings.classification = PbvrClassification::Pre;
    const RgbaImage pre = renderer.render(settings);
    double worstPre = 0.0;
    for (size_t i = 0; i < post.pixels.size(); ++i) {
        for (int k = 0; k < 4; ++k) {
            // The mean of equal indices is that index; only the float summation order differs.
            CHECK(std::abs(late.pixels[i][k] - post.pixels[i][k]) < 1e-6f);
            worstPre = std::max(worstPre, std::abs(double(pre.pixels[i][k]) - double(post.pixels[i][k])));
        }
    }
    // Pre's key rounds the colour to 10 bits per channel (half a step 4.9e-4); acceptance uses
    // sum b_i alpha = alpha up to float rounding, so the same subpixels are hit.
    MESSAGE("max |pre - post| " << worstPre);
    CHECK(worstPre <= 5e-4);
}

TEST_CASE("late classification superimposes scalars before classifying" * doctest::timeout(5)) {
    // Two hit subpixels of indices 0 and 2 (black, black) and two empty: post shows black over
    // half the pixel, late classifies index 1 (white) over half.
    PbvrSettings settings;
    settings.width = settings.height = 1;
    settings.subpixelLevel = 2;
    settings.background = {0.0, 0.0, 1.0, 1.0};
    PbvrTable table;
    table.entries = {glm::vec4(0, 0, 0, 1), glm::vec4(1, 1, 1, 1), glm::vec4(0, 0, 0, 1)};
    const auto key = [](float z, uint32_t index) {
        uint32_t bits;
        std::memcpy(&bits, &z, sizeof(bits));
        return (uint64_t(bits) << 32) | index;
    };
    const std::vector<uint64_t> buffer{key(2.0f, 0), key(3.0f, 2), UINT64_MAX, UINT64_MAX};
    std::vector<glm::vec4> post, late, pre;
    pbvrSuperimpose(buffer, table, settings, post);
    settings.classification = PbvrClassification::Late;
    pbvrSuperimpose(buffer, table, settings, late);
    CHECK(post[0].r == doctest::Approx(0.0));
    CHECK(post[0].b == doctest::Approx(0.5));
    CHECK(late[0].r == doctest::Approx(0.5));
    CHECK(late[0].b == doctest::Approx(1.0));
    CHECK(late[0].a == doctest::Approx(1.0));
    // Pre: the key is the packed colour itself.
    settings.classification = PbvrClassification::Pre;
    pbvrSuperimpose({key(2.0f, pbvrPackColour({1.0, 0.5, 0.0})), UINT64_MAX, UINT64_MAX, UINT64_MAX}, table, settings, pre);
    CHECK(pre[0].r == doctest::Approx(0.25));
    CHECK(pre[0].g == doctest::Approx(0.25 * 512.0 / 1023.0));
    CHECK(pre[0].b == doctest::Approx(0.75));
    CHECK(pbvrUnpackColour(pbvrPackColour({0.0, 1.0, 0.25})) == glm::vec3(0.0f, 1.0f, 256.0f / 1023.0f));
}

TEST_CASE("budgets above 2^32 particles are counted in 64 bits" * doctest::timeout(10)) {
    const TetraMesh mesh = unitBox(4);  // 384 cells of equal volume
    const TransferFunction tf = rampTransferFunction(0.5, 0.5);
    PbvrSettings settings = smallSettings();
    settings.particleBudget = 3.0e10;  // ~7.8e7 per cell, 7 x 2^32 in all
    const std::vector<double> expected = pbvrExpectedCounts(mesh, pbvrVisibleCells(mesh, tf), settings);
    const std::vector<uint32_t> counts = pbvrCellCounts(expected, settings, 0);
    const std::vector<uint64_t> prefix = pbvrCountPrefix(counts);
    REQUIRE(prefix.size() == counts.size() + 1);
    long double total = 0.0L;
    for (size_t c = 0; c < counts.size(); ++c) {
        total += counts[c];
        CHECK(prefix[c + 1] - prefix[c] == counts[c]);
        CHECK(std::abs(double(counts[c]) - expected[c]) < 1.0);
    }
    CHECK(double(prefix.back()) == double(total));
    CHECK(prefix.back() > (uint64_t(1) << 32) * 6);
    // Random rounding moves each cell by less than one particle.
    CHECK(std::abs(double(prefix.back()) - settings.particleBudget) < double(counts.size()));
    // Transformed counts take the same 64-bit path; one cell past 2^32 - 1 is refused.
    settings.particleBudget = 2.0e12;
    CHECK_THROWS_AS(pbvrCellCounts(pbvrExpectedCounts(mesh, pbvrVisibleCells(mesh, tf), settings), settings, 0), InputError);
}

TEST_CASE("inverted and zero-volume tetrahedra" * doctest::timeout(60)) {
    // Inverting half the cells (two vertices swapped) keeps every volume (|det| / 6) and count;
    // the particles differ in their realisation only, so coverage agrees statistically (0.02 on
    // the mean alpha of ~1000 pixels). A flat cell gets no particles, and kernel and reference
    // still agree.
    TetraMesh mesh = unitBox(4);
    const TransferFunction tf = rampTransferFunction(0.2, 0.6);
    PbvrSettings settings = smallSettings();
    settings.background = {0.0, 0.0, 0.0, 0.0};
    settings.particleBudget = 3000;  // partial coverage, so that a change would show
    const auto meanAlpha = [](const RgbaImage &image) {
        double sum = 0.0;
        for (const auto &p : image.pixels) sum += p.a / double(image.pixels.size());
        return sum;
    };
    const std::vector<double> uprightCounts = pbvrExpectedCounts(mesh, pbvrVisibleCells(mesh, tf), settings);
    PbvrRenderer uprightRenderer(testExecutor(), mesh, tf);
    const double upright = meanAlpha(uprightRenderer.render(settings));
    for (size_t c = 0; c < mesh.cellCount(); c += 2) std::swap(mesh.cells[c][1], mesh.cells[c][2]);
    mesh.cells.push_back({0u, 1u, 5u, 6u});  // four points of the face z = -0.5
    REQUIRE(mesh.cellVolume(mesh.cellCount() - 1) == 0.0);
    const std::vector<double> counts = pbvrExpectedCounts(mesh, pbvrVisibleCells(mesh, tf), settings);
    for (size_t c = 0; c < uprightCounts.size(); ++c) CHECK(counts[c] == doctest::Approx(uprightCounts[c]));
    CHECK(counts.back() == 0.0);
    PbvrRenderer renderer(testExecutor(), mesh, tf);
    const RgbaImage image = renderer.render(settings);
    std::vector<uint64_t> referenceDepth;
    renderPbvrReference(mesh, tf, settings, &referenceDepth);
    size_t differing = 0;
    for (size_t i = 0; i < referenceDepth.size(); ++i)
        differing += (renderer.lastDepthBuffer()[i] & 0xFFFFFFFFu) == (referenceDepth[i] & 0xFFFFFFFFu) ? 0 : 1;
    MESSAGE("mean alpha upright " << upright << ", inverted " << meanAlpha(image) << ", differing keys " << differing);
    CHECK(std::abs(meanAlpha(image) - upright) < 0.02);
    CHECK(double(differing) <= 0.01 * double(referenceDepth.size()));
}

TEST_CASE("particles on and beyond the image border" * doctest::timeout(60)) {
    // The mesh straddles the left and top image edges and lies partly behind the eye plane:
    // projected positions outside [0, subWidth) x [0, subHeight) and behind the eye are dropped,
    // kernel and reference keep the same subpixels. A particle exactly on a border between
    // subpixels goes to the right / lower one (floor), the same in both.
    const TetraMesh mesh = unitBox(4);
    const TransferFunction tf = rampTransferFunction(0.3, 0.8);
    PbvrSettings settings = smallSettings();
    settings.camera.eye = {0.2, -0.1, 0.9};
    settings.camera.target = {0.6, -0.5, 0.0};
    settings.camera.fovYDegrees = 50.0;
    PbvrRenderer renderer(testExecutor(), mesh, tf);
    PbvrStatistics stats;
    renderer.render(settings, nullptr, &stats);
    std::vector<uint64_t> referenceDepth;
    renderPbvrReference(mesh, tf, settings, &referenceDepth);
    const std::vector<uint64_t> &depth = renderer.lastDepthBuffer();
    REQUIRE(depth.size() == referenceDepth.size());
    size_t differing = 0, leftColumnHits = 0, topRowHits = 0;
    const size_t subWidth = size_t(settings.width * settings.subpixelLevel);
    for (size_t i = 0; i < depth.size(); ++i) {
        const bool same = (depth[i] == UINT64_MAX) == (referenceDepth[i] == UINT64_MAX) &&
                          (depth[i] & 0xFFFFFFFFu) == (referenceDepth[i] & 0xFFFFFFFFu);
        differing += same ? 0 : 1;
        if (depth[i] != UINT64_MAX) {
            leftColumnHits += i % subWidth == 0 ? 1 : 0;
            topRowHits += i < subWidth ? 1 : 0;
        }
    }
    MESSAGE("particles " << stats.particles << ", left column hits " << leftColumnHits << ", top row hits " << topRowHits
                         << ", differing " << differing);
    CHECK(leftColumnHits > 0);  // the mesh reaches past the border, which clips it
    CHECK(topRowHits > 0);
    CHECK(double(differing) <= 0.01 * double(depth.size()));
}

TEST_CASE("particles exactly on a subpixel border go to the subpixel right of and below it" * doctest::timeout(30)) {
    // Four needles along the view axis, each spreading 1e-20 to one side of x = 0 and of y = 0:
    // x / z and y / z are below 1e-19, so in float and in double alike every particle projects
    // to exactly (subWidth / 2, subHeight / 2), the corner of four subpixels, whichever side of
    // the axis it lies on. The floor convention puts all of them in the subpixel to the right and
    // below. That needs the projection's offsets to be exactly -width / 2 and -height / 2, which
    // depends on how tan rounds the field of view: the test takes the first angle that gives it.
    PbvrSettings settings = smallSettings();
    settings.camera.eye = {0.0, 0.0, 1.0};
    settings.camera.target = {0.0, 0.0, 0.0};
    settings.camera.up = {0.0, 1.0, 0.0};
    bool exact = false;
    for (double fov : {40.0, 50.0, 70.0, 20.0, 36.0, 90.0}) {
        settings.camera.fovYDegrees = fov;
        const PbvrProjection projection = makePbvrProjection(settings);
        exact = projection.offsetX == -0.5 * settings.width && projection.offsetY == -0.5 * settings.height &&
                projection.rightScaled.y == 0.0 && projection.rightScaled.z == 0.0 &&
                projection.downScaled.x == 0.0 && projection.downScaled.z == 0.0;
        if (exact) break;
    }
    REQUIRE_MESSAGE(exact, "no field of view gave exact projection offsets");
    TetraMesh mesh;
    const double spread = 1e-20;
    for (double sx : {-1.0, 1.0})
        for (double sy : {-1.0, 1.0}) {
            const auto first = uint32_t(mesh.points.size());
            mesh.points.insert(mesh.points.end(), {{0.0, 0.0, 0.0}, {sx * spread, 0.0, 0.0}, {0.0, sy * spread, 0.0},
                                                   {0.0, 0.0, -0.5}});
            mesh.scalars.insert(mesh.scalars.end(), {0.2f, 0.4f, 0.6f, 0.8f});
            mesh.cells.push_back({first, first + 1, first + 2, first + 3});
        }
    const TransferFunction tf = rampTransferFunction(1.0, 1.0);
    settings.particleBudget = 400;
    const int l = settings.subpixelLevel;
    const size_t subWidth = size_t(settings.width * l), corner = size_t(settings.height * l / 2) * subWidth + subWidth / 2;
    std::vector<uint64_t> referenceDepth;
    renderPbvrReference(mesh, tf, settings, &referenceDepth);
    PbvrRenderer renderer(testExecutor(), mesh, tf);
    for (PbvrRegrouping regrouping : {PbvrRegrouping::Off, PbvrRegrouping::Flat})
        for (PbvrDepthTest depthTest : {PbvrDepthTest::Auto, PbvrDepthTest::TwoPass32}) {
            CAPTURE(to_string(regrouping));
            CAPTURE(int(depthTest));
            settings.regrouping = regrouping;
            settings.depthTest = depthTest;
            PbvrStatistics stats;
            renderer.render(settings, nullptr, &stats);
            REQUIRE(stats.particles > 300);
            const std::vector<uint64_t> &depth = renderer.lastDepthBuffer();
            REQUIRE(depth.size() == referenceDepth.size());
            for (size_t i = 0; i < depth.size(); ++i) {
                CAPTURE(i);
                CHECK((depth[i] != UINT64_MAX) == (i == corner));
                CHECK((referenceDepth[i] != UINT64_MAX) == (i == corner));
            }
        }
}

TEST_CASE("particles past the last column and row are dropped, not wrapped" * doctest::timeout(30)) {
    // A box straddling the right and bottom image edges, far from the left and top ones: a
    // projected x of subWidth or more that were written would land in column 0 of the next row,
    // a y of subHeight or more past the buffer's end.
    const TetraMesh mesh = makeBoxMesh({4, 4, 4}, {0.55, -1.25, -0.3}, {1.25, -0.55, 0.3},
                                       [](glm::dvec3 p) { return 0.5 + 0.3 * p.x + 0.2 * p.y; });
    const TransferFunction tf = rampTransferFunction(0.6, 0.9);
    PbvrSettings settings = smallSettings();
    settings.camera.eye = {0.0, 0.0, 3.0};
    settings.camera.target = {0.0, 0.0, 0.0};
    settings.camera.up = {0.0, 1.0, 0.0};
    settings.particleBudget = 20000;
    std::vector<uint64_t> referenceDepth;
    renderPbvrReference(mesh, tf, settings, &referenceDepth);
    PbvrRenderer renderer(testExecutor(), mesh, tf);
    const size_t subWidth = size_t(settings.width * settings.subpixelLevel);
    const size_t subHeight = size_t(settings.height * settings.subpixelLevel);
    for (PbvrRegrouping regrouping : {PbvrRegrouping::Off, PbvrRegrouping::Chunks, PbvrRegrouping::Flat}) {
        CAPTURE(to_string(regrouping));
        settings.regrouping = regrouping;
        renderer.render(settings);
        const std::vector<uint64_t> &depth = renderer.lastDepthBuffer();
        REQUIRE(depth.size() == subWidth * subHeight);
        size_t differing = 0, lastColumnHits = 0, lastRowHits = 0, firstColumnHits = 0, firstRowHits = 0;
        for (size_t i = 0; i < depth.size(); ++i) {
            const bool same = (depth[i] == UINT64_MAX) == (referenceDepth[i] == UINT64_MAX) &&
                              (depth[i] & 0xFFFFFFFFu) == (referenceDepth[i] & 0xFFFFFFFFu);
            differing += same ? 0 : 1;
            if (depth[i] == UINT64_MAX) continue;
            lastColumnHits += i % subWidth == subWidth - 1 ? 1 : 0;
            lastRowHits += i / subWidth == subHeight - 1 ? 1 : 0;
            firstColumnHits += i % subWidth == 0 ? 1 : 0;
            firstRowHits += i < subWidth ? 1 : 0;
        }
        MESSAGE("last column hits " << lastColumnHits << ", last row hits " << lastRowHits << ", differing " << differing);
        CHECK(lastColumnHits > subHeight / 8);  // the box covers the lower part of the last column
        CHECK(lastRowHits > subWidth / 8);
        CHECK(firstColumnHits == 0);
        CHECK(firstRowHits == 0);
        CHECK(double(differing) <= 0.01 * double(depth.size()));
    }
}

// The ctest entry test_pbvr.two_pocl_devices runs this case with POCL_DEVICES="pthread pthread"
// (tests/CMakeLists.txt); elsewhere it finds one CPU device and skips.
TEST_CASE("pbvr: cells split over two devices give the one-device z-buffer bit for bit" * doctest::timeout(120)) {
    const std::vector<Device> devices = cpuDevicePair();
    TF_SKIP_UNLESS_TWO_DEVICES(devices);
    Executor single({devices[0]}), pair(devices);
    const TetraMesh mesh = makeGradedMesh({6, 6, 6}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, 1000.0,
                                          [](glm::dvec3 p) { return 0.5 + p.x - 0.3 * p.y; });
    const TransferFunction tf = rampTransferFunction(0.1, 0.9);
    PbvrRenderer alone(single, mesh, tf), split(pair, mesh, tf);
    const PbvrTable table = makePbvrTable(mesh, tf, PbvrSettings{}.tableEntries);
    PbvrSettings settings = smallSettings();
    settings.particleBudget = 60000;
    settings.spanParticles = 2000;  // flat: about 30 spans, so that tier one can split them
    settings.preparation = PbvrPreparation::Device;
    // The other devices' z-buffers are merged into the first device's on it, which superimposes
    // (late too where it has fp64, else it hands the merged buffer to the host). Against the one
    // device's image, and, for one repetition, against pbvrSuperimpose of the one device's z-buffer.
    for (PbvrClassification classification :
         {PbvrClassification::Post, PbvrClassification::Pre, PbvrClassification::Late})
    for (PbvrRegrouping regrouping : {PbvrRegrouping::Off, PbvrRegrouping::Chunks, PbvrRegrouping::Flat})
        for (PbvrDepthTest depthTest : {PbvrDepthTest::Auto, PbvrDepthTest::TwoPass32}) {
            if (classification != PbvrClassification::Post && regrouping != PbvrRegrouping::Flat) continue;
            CAPTURE(to_string(classification));
            CAPTURE(to_string(regrouping));
            CAPTURE(int(depthTest));
            settings.classification = classification;
            settings.regrouping = regrouping;
            settings.depthTest = depthTest;
            settings.repetitions = 1;
            {
                PbvrStatistics stats;
                const RgbaImage image = split.render(settings, nullptr, &stats);
                alone.render(settings);
                std::vector<glm::vec4> sum;
                pbvrSuperimpose(alone.lastDepthBuffer(), table, settings, sum);
                CHECK(split.lastDepthBuffer() == alone.lastDepthBuffer());
                REQUIRE(sum.size() == image.pixels.size());
                CHECK(std::equal(sum.begin(), sum.end(), image.pixels.begin()));
                CHECK(stats.superimposition ==
                      (classification == PbvrClassification::Late && !devices[0].caps.fp64 ? "host" : "device"));
                CHECK(stats.preparation == "device");
            }
            settings.repetitions = 2;
            const RgbaImage expected = alone.render(settings);
            const std::vector<uint64_t> expectedDepth = alone.lastDepthBuffer();
            // Tier one learns the devices' rates from the first frames; every split must agree.
            // Whether it splits at all depends on the rates it measured (a loaded machine may
            // put a small frame on one device), so the split is looked for over a few frames and
            // its absence only warned about: what is guaranteed, and checked, is the image.
            bool bothUsed = false;
            for (int frame = 0; frame < 3 || (!bothUsed && frame < 8); ++frame) {
                RunReport report;
                const RgbaImage image = split.render(settings, &report);
                CHECK(split.lastDepthBuffer() == expectedDepth);
                CHECK(image.pixels == expected.pixels);
                for (const PlacementRecord &record : report.placement) bothUsed = bothUsed || record.device == 1;
            }
            WARN_MESSAGE(bothUsed, "tier one kept every frame on one device; the merge went untested here");
        }
}
