// The Mumford-Shah solver (host/mumford_shah/mumford_shah.h, cl/mumford_shah.cl) on problems with known
// answers, 1-D problems as W x 1 images. Tolerances:
//   u against an analytic or exact discrete answer     one label step 1/L (u is quantised to the
//                                                       levels t_k; the relaxation is exact only in
//                                                       the limit), plus 1e-9 for rounding
//   jump sets                                           equal
//   device (float32, both layouts) against cpu          |u_d - u_c| <= 1/L everywhere, equal (1e-3)
//     (double), same iterations                         on >= 95% of the pixels, lifted v RMS <= 1e-3
//                                                       (float32 rounding; 2.6e-8 measured on PoCL)
//   noise removal on a brain slice                      PSNR gain >= 3 dB
// Seeds are fixed; each case runs in a few seconds on two cores.

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <random>
#include <vector>

#include <unistd.h>

#include "dispatcher/executor.h"
#include "host/io/channel_png.h"
#include "host/dykstra/dykstra.h"
#include "host/core/input_error.h"
#include "host/mumford_shah/mumford_shah.h"
#include "host/io/volume_io.h"
#include "support.h"

using namespace tierflow;

namespace {

ChannelImage row(const std::vector<double> &values) { return ChannelImage{int(values.size()), 1, values}; }

MumfordShahSettings converging(int iterations = 4000, double tolerance = 1e-4) {
    MumfordShahSettings settings;
    settings.maxIterations = iterations;
    settings.tolerance = tolerance;
    return settings;
}

size_t countEdges(const MumfordShahResult &result) {
    size_t count = 0;
    for (uint8_t edge : result.edges) count += edge;
    return count;
}

/// A W x H image of `clean(x, y)` plus Gaussian noise of deviation `sigma` (seeded), clamped to
/// [0, 1]; the noise is drawn row by row.
template <typename Clean>
ChannelImage noisyImage(int W, int H, unsigned seed, double sigma, Clean clean) {
    std::mt19937 random(seed);
    std::normal_distribution<double> noise(0.0, sigma);
    ChannelImage f{W, H, std::vector<double>(size_t(W) * H)};
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) f.values[size_t(y) * W + x] = std::clamp(clean(x, y) + noise(random), 0.0, 1.0);
    return f;
}

/// The segmentation-like parameters of the 2-D cases: strong data term, moderate jumps.
MumfordShahParameters segmentationParameters(size_t labels) {
    MumfordShahParameters parameters;
    parameters.labels = labels;
    parameters.lambda = 300.0;
    parameters.alpha = 0.2;
    parameters.nu = 0.3;
    return parameters;
}

/// Exact minimiser over u_i in {t_k} of the discrete 1-D functional the lifted problem relaxes
/// (scaled by 1/h as in host/mumford_shah/mumford_shah.h):
///   sum_i lambda h (u_i - f_i)^2 + sum_i min(alpha (u_{i+1} - u_i)^2 / h, nu),
/// by dynamic programming over (pixel, label), O(N L^2).
std::vector<double> truncatedQuadraticMinimiser(const std::vector<double> &f, const MumfordShahParameters &p,
                                                double h) {
    const size_t N = f.size(), L = p.labels;
    const auto level = [&](size_t k) { return (double(k) + 0.5) / double(L); };
    std::vector<double> cost(L), next(L);
    std::vector<std::vector<size_t>> from(N, std::vector<size_t>(L, 0));
    for (size_t k = 0; k < L; ++k) cost[k] = p.lambda * h * (level(k) - f[0]) * (level(k) - f[0]);
    for (size_t i = 1; i < N; ++i) {
        for (size_t k = 0; k < L; ++k) {
            double best = std::numeric_limits<double>::infinity();
            for (size_t j = 0; j < L; ++j) {
                const double d = level(k) - level(j);
                const double c = cost[j] + std::min(p.alpha * d * d / h, p.nu);
                if (c < best) best = c, from[i][k] = j;
            }
            next[k] = best + p.lambda * h * (level(k) - f[i]) * (level(k) - f[i]);
        }
        cost.swap(next);
    }
    std::vector<double> u(N);
    size_t k = size_t(std::min_element(cost.begin(), cost.end()) - cost.begin());
    for (size_t i = N; i-- > 0;) {
        u[i] = level(k);
        k = from[i][k];
    }
    return u;
}

/// The 1-D cases' operator: 16 labels, lambda 1000 and alpha 1 on a 48-pixel row, jump cost `nu`.
MumfordShahParameters oneDimensional(double nu) {
    MumfordShahParameters parameters;
    parameters.labels = 16;
    parameters.lambda = 1000.0;
    parameters.alpha = 1.0;
    parameters.nu = nu;
    return parameters;
}

}  // namespace

TEST_CASE("mumford-shah: a constant image is returned unchanged" * doctest::timeout(60)) {
    MumfordShahParameters parameters;
    parameters.labels = 16;
    const double level = (6 + 0.5) / 16.0;  // a label level: representable exactly
    ChannelImage f{8, 8, std::vector<double>(64, level)};
    MumfordShahResult result = solveMumfordShah(f, parameters, converging(500, 1e-5));
    CHECK(maxAbsDifference(result.u.values, f.values) <= 1e-12);
    CHECK(countEdges(result) == 0);
    // Off the levels: the nearest level, half a label step at most.
    ChannelImage g{8, 8, std::vector<double>(64, 0.43)};
    MumfordShahResult other = solveMumfordShah(g, parameters, converging(500, 1e-5));
    CHECK(maxAbsDifference(other.u.values, g.values) <= 0.5 / 16 + 1e-12);
}

TEST_CASE("mumford-shah: 1-D Dirichlet problem is linear when alpha (m1 - m2)^2 <= nu and one jump otherwise" * doctest::timeout(120)) {
    // Unit interval, N pixels with the ends held at m1 and m2 (h = 1 / (N - 1)); the data term is
    // negligible (lambda = 0.1, f the step between m1 and m2, changing the energies by < 1%). The
    // linear u costs alpha (m2 - m1)^2 = 0.25, one jump costs nu. The relaxation is tight only
    // away from the switch: the linear u's dual field has int phi^x dt = 2 alpha u' (m2 - m1)
    // = 2 alpha (m2 - m1)^2, which the range constraint admits only for nu >= 0.5 (at nu = 0.5 the
    // solver returns a steeper ramp, neither answer), so the sides tested are nu = 1 and 0.125.
    // Forward differences make the lifted problem asymmetric in x (host/mumford_shah/mumford_shah.h): a ramp
    // falling along +x is within one label step of linear, a rising one lags by up to 1.7 label
    // steps (measured 0.072 at L = 24, N = 33); that side is held to two label steps.
    const size_t N = 33;
    const double low = 0.1875, high = 0.6875;  // levels at both L = 8 ((2j + 1) / 16) and L = 24 ((2k + 1) / 48)
    for (bool rising : {false, true}) {
        for (size_t labels : {size_t(8), size_t(24)}) {
            for (double nu : {1.0, 0.125}) {
                CAPTURE(rising);
                CAPTURE(labels);
                CAPTURE(nu);
                const double m1 = rising ? low : high, m2 = rising ? high : low;
                MumfordShahParameters parameters;
                parameters.labels = labels;
                parameters.lambda = 0.1;
                parameters.alpha = 1.0;
                parameters.nu = nu;
                parameters.pixelSpacing = 1.0 / double(N - 1);
                std::vector<double> f(N), fixed(N, std::numeric_limits<double>::quiet_NaN());
                for (size_t i = 0; i < N; ++i) f[i] = i < N / 2 ? m1 : m2;
                fixed.front() = m1;
                fixed.back() = m2;
                MumfordShahResult result =
                    solveMumfordShah(row(f), parameters, converging(6000, 1e-5), nullptr, fixed);
                const double step = 1.0 / double(labels);
                if (nu >= 0.5) {
                    std::vector<double> linear(N);
                    for (size_t i = 0; i < N; ++i) linear[i] = m1 + (m2 - m1) * double(i) / double(N - 1);
                    CHECK(maxAbsDifference(result.u.values, linear) <= (rising ? 2.0 : 1.0) * step + 1e-9);
                    CHECK(countEdges(result) == 0);
                } else {
                    size_t jumps = 0;
                    for (size_t i = 0; i + 1 < N; ++i)
                        jumps += std::abs(result.u.values[i + 1] - result.u.values[i]) > 0.25 ? 1 : 0;
                    CHECK(jumps == 1);
                    CHECK(countEdges(result) == 1);
                    for (size_t i = 0; i < N; ++i)
                        CHECK(std::min(std::abs(result.u.values[i] - m1), std::abs(result.u.values[i] - m2)) <=
                              step + 1e-9);
                }
            }
        }
    }
}

TEST_CASE("mumford-shah: nu very large: the H1 smoothing of a linear system" * doctest::timeout(120)) {
    // min sum lambda h (u_i - f_i)^2 + alpha (u_{i+1} - u_i)^2 / h: a tridiagonal system (Neumann
    // ends), solved by the Thomas algorithm.
    const size_t N = 48;
    const MumfordShahParameters parameters = oneDimensional(1e6);
    const double h = 1.0 / double(N);
    std::vector<double> f(N);
    for (size_t i = 0; i < N; ++i) f[i] = i < N / 2 ? 0.2 : 0.8;
    MumfordShahResult result = solveMumfordShah(row(f), parameters, converging(6000, 1e-5));
    const double a = parameters.alpha / h, b = parameters.lambda * h;
    std::vector<double> lower(N, -a), diagonal(N), upper(N, -a), rhs(N);
    for (size_t i = 0; i < N; ++i) {
        diagonal[i] = b + a * ((i > 0) + (i + 1 < N));
        rhs[i] = b * f[i];
    }
    for (size_t i = 1; i < N; ++i) {
        const double m = lower[i] / diagonal[i - 1];
        diagonal[i] -= m * upper[i - 1];
        rhs[i] -= m * rhs[i - 1];
    }
    std::vector<double> smooth(N);
    smooth[N - 1] = rhs[N - 1] / diagonal[N - 1];
    for (size_t i = N - 1; i-- > 0;) smooth[i] = (rhs[i] - upper[i] * smooth[i + 1]) / diagonal[i];
    MESSAGE("iterations " << result.iterations << ", max |u - H1| " << maxAbsDifference(result.u.values, smooth));
    CHECK(maxAbsDifference(result.u.values, smooth) <= 1.0 / 16 + 1e-9);
    CHECK(countEdges(result) == 0);
}

TEST_CASE("mumford-shah: a noisy 1-D step against the exact discrete minimiser (dynamic programming)" * doctest::timeout(120)) {
    const size_t N = 48;
    const MumfordShahParameters parameters = oneDimensional(0.5);
    const double h = 1.0 / double(N);
    std::mt19937 random(7);
    std::normal_distribution<double> noise(0.0, 0.03);
    std::vector<double> f(N);
    for (size_t i = 0; i < N; ++i) f[i] = std::clamp((i < 20 ? 0.25 : 0.75) + noise(random), 0.0, 1.0);
    MumfordShahResult result = solveMumfordShah(row(f), parameters, converging(6000, 1e-5));
    const std::vector<double> exact = truncatedQuadraticMinimiser(f, parameters, h);
    MESSAGE("iterations " << result.iterations << ", max |u - DP| " << maxAbsDifference(result.u.values, exact));
    CHECK(maxAbsDifference(result.u.values, exact) <= 1.0 / 16 + 1e-9);
    const double threshold = jumpThreshold(parameters, int(N), 1);
    for (size_t i = 0; i + 1 < N; ++i) {
        CAPTURE(i);
        CHECK(bool(result.edges[i]) == (std::abs(exact[i + 1] - exact[i]) > threshold + 1e-12));
    }
    CHECK(countEdges(result) == 1);
    CHECK(result.edges[19] == 1);
}

TEST_CASE("mumford-shah: changing L changes accuracy, not the model" * doctest::timeout(120)) {
    // A 2-D image: a disc of 0.7 on 0.2 with noise; the jump set and u agree at L = 8 and 16.
    const ChannelImage f =
        noisyImage(24, 24, 3, 0.05, [](int x, int y) { return std::hypot(x - 11.3, y - 12.1) < 7.0 ? 0.7 : 0.2; });
    MumfordShahParameters parameters = segmentationParameters(8);
    MumfordShahResult coarse = solveMumfordShah(f, parameters, converging(3000, 1e-4));
    parameters.labels = 16;
    MumfordShahResult fine = solveMumfordShah(f, parameters, converging(3000, 1e-4));
    MESSAGE("iterations " << coarse.iterations << ", " << fine.iterations << "; edges " << countEdges(coarse) << ", "
                          << countEdges(fine) << "; max |u8 - u16| " << maxAbsDifference(coarse.u.values, fine.u.values));
    CHECK(countEdges(coarse) > 0);
    CHECK(coarse.edges == fine.edges);
    CHECK(maxAbsDifference(coarse.u.values, fine.u.values) <= 1.0 / 8 + 1e-9);
}

TEST_CASE("mumford-shah: the Lagrange-multiplier form (no inner loop) reaches the Dykstra form's solution" *
          doctest::timeout(180)) {
    // Two independent routes to the same discrete saddle point: Dykstra's projection onto K as the
    // dual step (cpu), and the range sets split by multipliers (lagrange, host/mumford_shah/mumford_shah_lagrange.h,
    // preconditioned steps). Both run to residuals of 1e-6 and 1e-7; they must give the same lifted
    // v (RMS <= 1e-3; measured 1e-6 to 8e-5), the same u (1e-3) and the same jump set, on the 1-D
    // Dirichlet problem on both sides of alpha (m1 - m2)^2 = nu, a noisy 1-D step and a 2-D step.
    const auto compare = [](const ChannelImage &f, const MumfordShahParameters &parameters,
                            const std::vector<double> &fixedValues) {
        MumfordShahSettings dykstra = converging(20000, 1e-6);
        dykstra.sweepsPerIteration = 50;
        dykstra.projectionTolerance = 1e-10;
        const MumfordShahResult reference = solveMumfordShah(f, parameters, dykstra, nullptr, fixedValues);
        MumfordShahSettings lagrange = converging(200000, 1e-7);
        lagrange.method = MumfordShahMethod::Lagrange;
        const MumfordShahResult multipliers = solveMumfordShah(f, parameters, lagrange, nullptr, fixedValues);
        double squares = 0.0;
        for (size_t i = 0; i < reference.lifted.size(); ++i)
            squares += (reference.lifted[i] - multipliers.lifted[i]) * (reference.lifted[i] - multipliers.lifted[i]);
        const double liftedRms = std::sqrt(squares / double(reference.lifted.size()));
        MESSAGE("L " << parameters.labels << ": iterations dykstra " << reference.iterations << " lagrange "
                     << multipliers.iterations << ", max |du| " << maxAbsDifference(reference.u.values, multipliers.u.values)
                     << ", lifted RMS " << liftedRms);
        CHECK(reference.converged);
        CHECK(multipliers.converged);
        CHECK(liftedRms <= 1e-3);
        CHECK(maxAbsDifference(reference.u.values, multipliers.u.values) <= 1e-3);
        CHECK(reference.edges == multipliers.edges);
    };
    SUBCASE("1-D Dirichlet ends: linear (nu = 1) and one jump (nu = 0.125)") {
        const size_t N = 33;
        for (double nu : {1.0, 0.125}) {
            CAPTURE(nu);
            MumfordShahParameters parameters;
            parameters.labels = 8;
            parameters.lambda = 0.1;
            parameters.alpha = 1.0;
            parameters.nu = nu;
            parameters.pixelSpacing = 1.0 / double(N - 1);
            std::vector<double> f(N), fixed(N, std::numeric_limits<double>::quiet_NaN());
            for (size_t i = 0; i < N; ++i) f[i] = i < N / 2 ? 0.6875 : 0.1875;
            fixed.front() = 0.6875;
            fixed.back() = 0.1875;
            compare(row(f), parameters, fixed);
        }
    }
    SUBCASE("a noisy 1-D step") {
        const size_t N = 48;
        const MumfordShahParameters parameters = oneDimensional(0.5);
        std::mt19937 random(7);
        std::normal_distribution<double> noise(0.0, 0.03);
        std::vector<double> f(N);
        for (size_t i = 0; i < N; ++i) f[i] = std::clamp((i < 20 ? 0.25 : 0.75) + noise(random), 0.0, 1.0);
        compare(row(f), parameters, {});
    }
    SUBCASE("a noisy 2-D step, 10 x 6") {
        const ChannelImage f = noisyImage(10, 6, 5, 0.04, [](int x, int) { return x > 4 ? 0.8 : 0.3; });
        compare(f, segmentationParameters(6), {});
    }
}

TEST_CASE("mumford-shah: the device method matches cpu" * doctest::timeout(300)) {
    const ChannelImage f = noisyImage(20, 12, 11, 0.05, [](int x, int y) { return (x > 8 ? 0.75 : 0.3) + 0.02 * y; });
    const MumfordShahParameters parameters = segmentationParameters(8);
    MumfordShahSettings settings = converging(400, 0.0);  // the same iterations on both
    MumfordShahResult cpu = solveMumfordShah(f, parameters, settings);
    settings.method = MumfordShahMethod::Device;
    for (DykstraLayout layout : {DykstraLayout::PixelMajor, DykstraLayout::PixelMinor}) {
    CAPTURE(int(layout));
    settings.layout = layout;
    MumfordShahResult device = solveMumfordShah(f, parameters, settings, &testExecutor());
    REQUIRE(device.u.values.size() == cpu.u.values.size());
    double squares = 0.0;
    for (size_t i = 0; i < cpu.lifted.size(); ++i) squares += (cpu.lifted[i] - device.lifted[i]) * (cpu.lifted[i] - device.lifted[i]);
    const double liftedRms = std::sqrt(squares / double(cpu.lifted.size()));
    size_t equal = 0;
    for (size_t i = 0; i < cpu.u.values.size(); ++i) equal += std::abs(cpu.u.values[i] - device.u.values[i]) <= 1e-3;
    MESSAGE("device " << device.device << ": lifted RMS " << liftedRms << ", max |du| "
                      << maxAbsDifference(cpu.u.values, device.u.values) << ", equal " << equal << "/" << cpu.u.values.size()
                      << ", residuals cpu " << cpu.residuals.back().primal << "/" << cpu.residuals.back().dual
                      << " device " << device.residuals.back().primal << "/" << device.residuals.back().dual
                      << "; sweeps " << cpu.sweeps << " vs " << device.sweeps);
    CHECK(liftedRms <= 1e-3);
    CHECK(maxAbsDifference(cpu.u.values, device.u.values) <= 1.0 / 8);
    CHECK(double(equal) >= 0.95 * double(cpu.u.values.size()));
    CHECK(device.edges == cpu.edges);
    // The residuals agree too (float32 against double).
    CHECK(std::abs(device.residuals.back().primal - cpu.residuals.back().primal) <=
          0.1 * cpu.residuals.back().primal + 1e-4);
    }
}

TEST_CASE("mumford-shah: warm-started projections give the cold-started solution with fewer sweeps" * doctest::timeout(120)) {
    ChannelImage f{16, 16, std::vector<double>(256)};
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 16; ++x) f.values[size_t(y) * 16 + x] = (x - 7.5) * (x - 7.5) + (y - 6.5) * (y - 6.5) < 30 ? 0.8 : 0.25;
    MumfordShahParameters parameters;
    parameters.labels = 8;
    // Each projection to a tight tolerance, so that both solve the same saddle-point problem (a
    // cold start capped at a few sweeps would not: its fixed point is not the projection, while a
    // warm-started one's is, since Dykstra's fixed points are exact projections).
    MumfordShahSettings warm = converging(3000, 1e-4);
    warm.sweepsPerIteration = 2000;
    warm.projectionTolerance = 1e-7;
    MumfordShahSettings cold = warm;
    cold.warmStart = false;
    MumfordShahResult warmResult = solveMumfordShah(f, parameters, warm);
    MumfordShahResult coldResult = solveMumfordShah(f, parameters, cold);
    MESSAGE("sweeps warm " << warmResult.sweeps << " (" << warmResult.iterations << " iterations), cold "
                           << coldResult.sweeps << " (" << coldResult.iterations << ")");
    CHECK(warmResult.converged);
    CHECK(coldResult.converged);
    CHECK(maxAbsDifference(warmResult.u.values, coldResult.u.values) <= 1e-2);
    CHECK(warmResult.edges == coldResult.edges);
    CHECK(warmResult.sweeps < coldResult.sweeps);
    // The default, a few warm-started sweeps per iteration, reaches the same solution.
    MumfordShahResult few = solveMumfordShah(f, parameters, converging(3000, 1e-4));
    MESSAGE("sweeps with at most " << MumfordShahSettings{}.sweepsPerIteration << " per iteration: " << few.sweeps
                                   << " (" << few.iterations << " iterations), max |u - u_exact| "
                                   << maxAbsDifference(few.u.values, warmResult.u.values));
    CHECK(few.converged);
    CHECK(maxAbsDifference(few.u.values, warmResult.u.values) <= 1e-2);
    CHECK(few.edges == warmResult.edges);
}

TEST_CASE("mumford-shah: noise removal raises the PSNR of a brain slice" * doctest::timeout(120)) {
    const std::filesystem::path found = brainsmallVolume();
    if (found.empty()) {
        MESSAGE("brainsmall.den not installed: skipped");
        return;
    }
    const Volume brain = readVolume(found);
    // The central 64 x 64 of slice 42, scaled to [0, 1], with Gaussian noise of sigma 0.1.
    const int W = 64, x0 = (brain.dims[0] - W) / 2, y0 = (brain.dims[1] - W) / 2, z = brain.dims[2] / 2;
    const float top = brain.range()[1];
    ChannelImage clean{W, W, std::vector<double>(size_t(W) * W)}, noisy = clean;
    std::mt19937 random(5);
    std::normal_distribution<double> noise(0.0, 0.1);
    for (int y = 0; y < W; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t p = size_t(y) * W + x;
            clean.values[p] = brain.at(x0 + x, y0 + y, z) / top;
            noisy.values[p] = std::clamp(clean.values[p] + noise(random), 0.0, 1.0);
        }
    const auto psnr = [&](const std::vector<double> &values) {
        double squares = 0.0;
        for (size_t p = 0; p < values.size(); ++p) squares += (values[p] - clean.values[p]) * (values[p] - clean.values[p]);
        return 10.0 * std::log10(double(values.size()) / squares);
    };
    MumfordShahParameters parameters;
    parameters.labels = 16;
    parameters.lambda = 200.0;
    parameters.alpha = 0.02;
    parameters.nu = 0.1;
    MumfordShahResult result = solveMumfordShah(noisy, parameters, converging(1000, 1e-3));
    MESSAGE("PSNR noisy " << psnr(noisy.values) << " dB, denoised " << psnr(result.u.values) << " dB, "
                          << result.iterations << " iterations, " << result.seconds << " s");
    CHECK(psnr(result.u.values) >= psnr(noisy.values) + 3.0);
}

TEST_CASE("mumford-shah: bad input is an InputError naming the option and an image too large for the device is refused" *
          doctest::timeout(60)) {
    ChannelImage f{4, 4, std::vector<double>(16, 0.5)};
    MumfordShahParameters parameters;
    const auto fails = [&](const MumfordShahParameters &p, const MumfordShahSettings &s, const char *name) {
        try {
            solveMumfordShah(f, p, s);
            FAIL("no error for " << name);
        } catch (const InputError &error) {
            CHECK(std::string(error.what()).find(name) != std::string::npos);
        }
    };
    MumfordShahParameters bad = parameters;
    bad.lambda = -1.0;
    fails(bad, {}, "--lambda");
    bad = parameters;
    bad.labels = 0;
    fails(bad, {}, "--labels");
    bad = parameters;
    bad.nu = 0.0;
    fails(bad, {}, "--nu");
    MumfordShahSettings settings;
    settings.maxIterations = 0;
    fails(parameters, settings, "--iterations");
    // 2048 x 2048 at 1024 labels needs ~4 MiB a pixel: refused before anything is allocated.
    ChannelImage huge{2048, 2048, std::vector<double>(size_t(2048) * 2048, 0.5)};
    MumfordShahParameters many = parameters;
    many.labels = 1024;
    MumfordShahSettings device;
    device.method = MumfordShahMethod::Device;
    const size_t before = testExecutor().device(0).allocatedBytes();
    try {
        solveMumfordShah(huge, many, device, &testExecutor());
        FAIL("no error for a huge image");
    } catch (const InputError &error) {
        MESSAGE(std::string(error.what()));
        CHECK(std::string(error.what()).find("2048x2048") != std::string::npos);
        CHECK(std::string(error.what()).find("bytes per pixel") != std::string::npos);
    }
    CHECK(testExecutor().device(0).allocatedBytes() == before);
    // psi, its previous value, the parabola increments 3L each; range L (L + 1); shifts 2L; v,
    // vbar, w L each; f; the sweep counter and the fixed label.
    CHECK(mumfordShahBytesPerPixel(32) == 4 * (3 * 96 + 32 * 33 + 64 + 3 * 32 + 1) + 8);
}

TEST_CASE("mumford-shah: its PNG channels round-trip at 8 and 16 bits in gray and colour" * doctest::timeout(30)) {
    namespace fs = std::filesystem;
    const fs::path folder = fs::temp_directory_path() / ("tierflow-channel-png-" + std::to_string(::getpid()));
    fs::create_directories(folder);
    for (int bits : {8, 16})
        for (int channels : {1, 3}) {
            CAPTURE(bits);
            CAPTURE(channels);
            ChannelPng image;
            image.width = 5, image.height = 3, image.channels = channels, image.bitDepth = bits;
            const double scale = bits == 16 ? 65535.0 : 255.0;
            for (int c = 0; c < channels; ++c) {
                std::vector<double> plane(15);
                for (size_t i = 0; i < plane.size(); ++i) plane[i] = std::round(scale * double(i * 7 + c) / 120.0) / scale;
                image.planes.push_back(plane);
            }
            const fs::path file = folder / ("image-" + std::to_string(bits) + "-" + std::to_string(channels) + ".png");
            writeChannelPng(image, file);
            const ChannelPng back = readChannelPng(file);
            CHECK(back.width == 5);
            CHECK(back.height == 3);
            CHECK(back.channels == channels);
            CHECK(back.bitDepth == bits);
            for (int c = 0; c < channels; ++c) CHECK(maxAbsDifference(back.planes[c], image.planes[c]) <= 1e-12);
        }
    // Not a PNG, and a missing file: InputErrors naming the file.
    const fs::path text = folder / "not-a-png.png";
    { std::FILE *stream = std::fopen(text.c_str(), "w"); std::fputs("hello", stream); std::fclose(stream); }
    CHECK_THROWS_WITH_AS(readChannelPng(text), doctest::Contains("not-a-png.png"), InputError);
    CHECK_THROWS_WITH_AS(readChannelPng(folder / "missing.png"), doctest::Contains("missing.png"), InputError);
    fs::remove_all(folder);
}

TEST_CASE("mumford-shah: an image over the device budget is solved in overlapping bands" * doctest::timeout(120)) {
    // 24 x 40 pixels with a budget of 22 rows: bands of 10 rows plus 6 on each side. The bands'
    // result equals the whole image's within a label step, with the same jump set (the solution's
    // dependence on pixels 6 rows away is far below that here).
    const int W = 24, H = 40;
    const ChannelImage f =
        noisyImage(W, H, 13, 0.05, [](int x, int y) { return std::hypot(x - 11.0, y - 19.0) < 8.0 ? 0.75 : 0.25; });
    const MumfordShahParameters parameters = segmentationParameters(8);
    MumfordShahSettings settings = converging(2000, 1e-4);
    settings.method = MumfordShahMethod::Device;
    const MumfordShahResult whole = solveMumfordShah(f, parameters, settings, &testExecutor());
    settings.deviceMemoryLimit = 22 * W * mumfordShahBytesPerPixel(8) + 4096;  // + the partial sums
    settings.tileOverlap = 6;
    const MumfordShahResult bands = solveMumfordShah(f, parameters, settings, &testExecutor());
    MESSAGE("bands " << bands.tiles << ", max |u_bands - u_whole| " << maxAbsDifference(bands.u.values, whole.u.values));
    CHECK(whole.tiles == 0);
    CHECK(bands.tiles == 4);
    CHECK(bands.deviceBytes <= settings.deviceMemoryLimit);
    CHECK(maxAbsDifference(bands.u.values, whole.u.values) <= 1.0 / 8);
    CHECK(bands.edges == whole.edges);
    // Overlap 11 leaves no room for a band: refused, naming the size.
    settings.tileOverlap = 11;
    CHECK_THROWS_WITH_AS(solveMumfordShah(f, parameters, settings, &testExecutor()), doctest::Contains("24x40"),
                         InputError);
}

TEST_CASE("mumford-shah: the image split over two devices, bands with halo exchange" * doctest::timeout(120)) {
    // Runs as its own ctest entry with POCL_DEVICES="pthread pthread" (tests/CMakeLists.txt);
    // skipped with one device. Two bands, one per device, each with one halo row of the other
    // exchanged every iteration: the single-domain device solve's v within 1e-6 (fixed iterations:
    // the residuals' float sums are grouped by band, which could move a tolerance's stop), and the
    // same jump set. The old way, bands extended by an overlap and solved apart, differs from it.
    const std::vector<Device> devices = cpuDevicePair();
    TF_SKIP_UNLESS_TWO_DEVICES(devices);
    Executor pair(devices);
    const int W = 24, H = 40;
    const ChannelImage f =
        noisyImage(W, H, 17, 0.05, [](int x, int y) { return std::hypot(x - 12.0, y - 21.0) < 9.0 ? 0.7 : 0.2; });
    const MumfordShahParameters parameters = segmentationParameters(8);
    MumfordShahSettings settings = converging(300, 0.0);
    settings.method = MumfordShahMethod::Device;
    settings.tileOverlap = -1;  // not needed: the halos are exchanged
    const MumfordShahResult split = solveMumfordShah(f, parameters, settings, &pair);
    settings.splitAcrossDevices = false;
    const MumfordShahResult whole = solveMumfordShah(f, parameters, settings, &pair);
    const double difference = maxAbsDifference(split.lifted, whole.lifted);
    MESSAGE("devices " << split.devices << " (" << split.device << "), bands " << split.tiles
                       << ", max |v_split - v_whole| " << difference << ", max |u_split - u_whole| "
                       << maxAbsDifference(split.u.values, whole.u.values));
    CHECK(split.devices == 2);
    CHECK(split.tiles == 2);
    CHECK(whole.tiles == 0);
    CHECK(split.iterations == whole.iterations);
    CHECK(split.sweeps == whole.sweeps);
    CHECK(difference <= 1e-6);
    CHECK(maxAbsDifference(split.u.values, whole.u.values) <= 1e-6);
    CHECK(split.edges == whole.edges);
    // The old overlap without exchange: each half extended by `overlap` rows, solved apart, cut.
    for (int overlap : {2, 8}) {
        double worst = 0.0;
        for (int half = 0; half < 2; ++half) {
            const int first = H * half / 2, end = H * (half + 1) / 2;
            const int low = std::max(0, first - overlap), high = std::min(H, end + overlap);
            const ChannelImage part{W, high - low, std::vector<double>(f.values.begin() + low * W, f.values.begin() + high * W)};
            MumfordShahParameters scaled = parameters;
            scaled.pixelSpacing = 1.0 / double(std::max(W, H));  // the whole image's h
            const MumfordShahResult alone = solveMumfordShah(part, scaled, settings, &pair);
            for (int y = first; y < end; ++y)
                for (int x = 0; x < W; ++x)
                    worst = std::max(worst, std::abs(alone.u.values[size_t(y - low) * W + x] - whole.u.values[size_t(y) * W + x]));
        }
        MESSAGE("overlapping bands without exchange, overlap " << overlap << " rows: max |u - u_whole| = " << worst);
        if (overlap == 2) CHECK(worst > 1e-6);
    }
}

// Issue 14, finding 6: an image the host cannot hold is refused before anything is allocated,
// with its size, the method and the limit (an 8000 x 8000 PNG of 62 KB grew to 24 GB before).
TEST_CASE("mumford-shah: an image over the host's memory is refused naming its size" * doctest::timeout(60)) {
    ChannelImage f{1000, 1000, std::vector<double>(size_t(1000) * 1000, 0.5)};
    MumfordShahParameters parameters;
    parameters.labels = 2;
    for (MumfordShahMethod method : {MumfordShahMethod::Cpu, MumfordShahMethod::Lagrange, MumfordShahMethod::Device}) {
        MumfordShahSettings settings;
        settings.method = method;
        settings.maxIterations = 1;
        settings.hostMemoryLimit = size_t(8) << 20;  // 8 MiB: less than any method needs here
        const size_t needed = mumfordShahHostBytesPerPixel(2, method) * f.values.size();
        CHECK(needed > settings.hostMemoryLimit);
        try {
            solveMumfordShah(f, parameters, settings, &testExecutor());
            FAIL("no error for method " << to_string(method));
        } catch (const InputError &error) {
            const std::string message = error.what();
            INFO(message);
            CHECK(message.find("1000x1000 at 2 labels") != std::string::npos);
            if (method == MumfordShahMethod::Device && testExecutor().device(0).caps().type == DeviceType::Cpu) {
                // A CPU device's memory is the host's: its budget, half the host's 8 MiB, refuses first.
                CHECK(message.find("more than its 4 MiB budget even in bands") != std::string::npos);
                continue;
            }
            CHECK(message.find("--method " + std::string(to_string(method))) != std::string::npos);
            CHECK(message.find("host memory") != std::string::npos);
            CHECK(message.find("more than the 8 MiB available") != std::string::npos);
        }
    }
    // The estimate bounds what the cpu method keeps: it grows with L^2 (the warm increments).
    CHECK(mumfordShahHostBytesPerPixel(64, MumfordShahMethod::Cpu) >
          30 * mumfordShahHostBytesPerPixel(2, MumfordShahMethod::Cpu));
}
