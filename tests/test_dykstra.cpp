// Dykstra's projection onto the Mumford-Shah set K (host/dykstra/dykstra.h, cl/dykstra_project.cl) on
// the selected device (PoCL's CPU device here).
//
// Tolerances (all on points scaled by 1 + |x0|, the norm of the pixel's input):
//   parabola projection, float64 KKT residual (relative to its terms) 1e-12
//   parabola projection, float32 vs float64                       2e-5 (float32 rounding of the
//                                                                  cubic's coefficients; 2.5e-7 measured)
//   O(L^2) sweep vs naive sweep, float64, 20 sweeps               1e-12 (they associate the range
//                                                                  sums differently; bit for bit only
//                                                                  at L = 1; ~1e-15 measured)
//   cpu method (tolerance 1e-9) vs reference (1e-13)              1e-6
//   device methods (float32, tolerance 1e-5) vs reference         2e-3 (float32 Dykstra: the
//                                                                  increments carry the rounding;
//                                                                  <= 5.1e-5 measured on PoCL)
//   device methods in float64 (where cl_khr_fp64) vs cpu, same    1e-11 fast, 1e-9 linear (the
//     tolerance 1e-10                                             naive sweep rounds differently)
//   parallel (float32, tolerance 1e-6) vs reference, L = 1, 2, 8   2e-5 (simultaneous Dykstra takes
//                                                                  small steps, so a small change per
//                                                                  sweep leaves more error; <= 3.3e-6
//                                                                  measured on PoCL)
//   reference certificates: gap and violation                     1e-7 (scaled as above)
//   sparse sweep vs dense sweepFast, float64                      bit for bit (same arithmetic;
//                                                                  only exact no-ops are skipped)
//   device sparse vs device dense fast, float32, same sweeps      1e-6 (same operations; only the
//                                                                  compilers' contraction may differ;
//                                                                  0 measured on PoCL)
// Seeds are fixed; every case keeps under a few seconds on two cores after PoCL's kernel build.

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "dispatcher/executor.h"
#include "host/dykstra/dykstra.h"
#include "host/dykstra/dykstra_sparse.h"
#include "host/core/input_error.h"
#include "support.h"

using namespace tierflow;
using namespace tierflow::dykstra_detail;

namespace {

struct Problem {
    KSet set;
    std::vector<double> x, data;
    size_t pixels = 0;
};

/// Random points that violate a fair share of the sets: |px| around min(nu, 1) / 2 per label, pt
/// around 0.
Problem randomProblem(size_t pixels, size_t labels, unsigned seed, double lambda = 4.0, double nu = 0.5,
                      double alpha = 1.0) {
    Problem problem;
    problem.set.labels = labels;
    problem.set.lambda = lambda;
    problem.set.nu = nu;
    problem.set.alpha = alpha;
    problem.pixels = pixels;
    std::mt19937 rng(seed);
    std::normal_distribution<double> normal(0.0, 1.0);
    std::uniform_real_distribution<double> uniform(0.0, 1.0);
    problem.x.resize(pixels * labels * 3);
    for (size_t i = 0; i < problem.x.size(); ++i)
        problem.x[i] = i % 3 == 2 ? normal(rng) : 0.5 * std::min(nu, 1.0) * normal(rng);
    problem.data.resize(pixels);
    for (double &f : problem.data) f = uniform(rng);
    return problem;
}

/// Pixel `pixel` of `problem` before its first sweep: its point, every increment zero.
PixelState coldPixel(const Problem &problem, size_t pixel) {
    const size_t labels = problem.set.labels;
    PixelState state;
    state.x.assign(&problem.x[pixel * 3 * labels], &problem.x[(pixel + 1) * 3 * labels]);
    state.parabola.assign(3 * labels, 0.0);
    state.range.assign(2 * problem.set.rangeSets(), 0.0);
    return state;
}

/// max over pixels of max |a - b| / (1 + |x0|).
double scaledDifference(const std::vector<double> &a, const std::vector<double> &b, const std::vector<double> &x0,
                        size_t labels) {
    const size_t stride = 3 * labels;
    double worst = 0.0;
    for (size_t p = 0; p < a.size() / stride; ++p) {
        double norm2 = 0.0;
        for (size_t i = 0; i < stride; ++i) norm2 += x0[p * stride + i] * x0[p * stride + i];
        for (size_t i = 0; i < stride; ++i)
            worst = std::max(worst, std::abs(a[p * stride + i] - b[p * stride + i]) / (1.0 + std::sqrt(norm2)));
    }
    return worst;
}

double maxNorm(const std::vector<double> &x0, size_t labels) {
    double worst = 0.0;
    for (size_t p = 0; p < x0.size() / (3 * labels); ++p) {
        double norm2 = 0.0;
        for (size_t i = 0; i < 3 * labels; ++i) norm2 += x0[p * 3 * labels + i] * x0[p * 3 * labels + i];
        worst = std::max(worst, std::sqrt(norm2));
    }
    return worst;
}

std::vector<double> reference(const Problem &problem, ProjectionStatistics *stats = nullptr) {
    std::vector<double> x = problem.x;
    DykstraSettings settings;
    settings.method = DykstraMethod::Cpu;
    settings.tolerance = 1e-13;
    settings.maxSweeps = 100000;
    ProjectionStatistics s = projectOntoK(x, problem.data, problem.set, settings);
    if (stats) *stats = s;
    return x;
}

std::vector<double> project(const Problem &problem, DykstraMethod method, double tolerance,
                            ProjectionStatistics *stats = nullptr, int sweepsPerPackage = 32, int maxSweeps = 20000,
                            bool deviceDouble = false) {
    std::vector<double> x = problem.x;
    DykstraSettings settings;
    settings.method = method;
    settings.tolerance = tolerance;
    settings.maxSweeps = maxSweeps;
    settings.sweepsPerPackage = sweepsPerPackage;
    settings.deviceDouble = deviceDouble;
    ProjectionStatistics s =
        projectOntoK(x, problem.data, problem.set, settings, method == DykstraMethod::Cpu ? nullptr : &testExecutor());
    if (stats) *stats = s;
    return x;
}

}  // namespace

TEST_CASE("dykstra: parabola projection satisfies KKT in float64 and float32 agrees over extreme parameters" *
          doctest::timeout(20)) {
    std::mt19937 rng(5);
    std::normal_distribution<double> normal(0.0, 1.0);
    double worstKkt = 0.0, worstFloat = 0.0;
    size_t trigonometric = 0;
    for (double alpha : {1e-6, 1e-3, 1.0, 1e3, 1e6})
        for (double c : {-1e6, -1.0, 0.0, 0.3, 1e6})
            for (double magnitude : {1e-6, 1e-2, 1.0, 1e2, 1e6})
                for (int trial = 0; trial < 40; ++trial) {
                    double px = magnitude * normal(rng), py = magnitude * normal(rng), pt = magnitude * normal(rng);
                    const double yx = px, yy = py, yt = pt;
                    projectParabola(px, py, pt, alpha, c);
                    const double a = 1.0 / (4.0 * alpha);
                    const double scale = 1.0 + std::sqrt(yx * yx + yy * yy + yt * yt) + std::abs(c);
                    const bool feasible = yt >= a * (yx * yx + yy * yy) - c;
                    if (feasible) {
                        CHECK(px == yx);
                        CHECK(pt == yt);
                        continue;
                    }
                    // KKT in the scaled variables R = a |p_x|, Y = a (p_t + c) where the set is Y >= R^2:
                    // the point is on the parabola, p_x is y_x shrunk (same direction), and R' solves
                    // 2 R'^3 + (1 - 2 Y) R' - R = 0. Each residual is relative to its terms, since
                    // pt = R'^2 / a - c cancels for large c (mu = pt - yt is then ill-conditioned).
                    const double r0 = std::sqrt(yx * yx + yy * yy), r1 = std::sqrt(px * px + py * py);
                    const double R = a * r0, R1 = a * r1, Y = a * (yt + c);
                    const double onParabola =
                        std::abs(pt - (a * r1 * r1 - c)) / (std::abs(pt) + a * r1 * r1 + std::abs(c) + 1e-300);
                    const double cubic = std::abs(2.0 * R1 * R1 * R1 + (1.0 - 2.0 * Y) * R1 - R) /
                                         (2.0 * R1 * R1 * R1 + std::abs(1.0 - 2.0 * Y) * R1 + R);
                    const double direction = r0 > 0.0 ? std::abs(px * yy - py * yx) / (r0 * r0) : 0.0;
                    CHECK(r1 <= r0);
                    CHECK(pt >= yt);
                    const double residual = std::max({onParabola, cubic, direction});
                    worstKkt = std::max(worstKkt, residual);

                    float fx = float(yx), fy = float(yy), ft = float(yt);
                    projectParabola(fx, fy, ft, float(alpha), float(c));
                    const double w = (1.0 - 2.0 * Y) / 6.0;
                    if (w < 0.0 && R / 4.0 < -w * std::sqrt(-w)) ++trigonometric;
                    const double floatError =
                        std::max({std::abs(fx - px), std::abs(fy - py), std::abs(ft - pt)}) / scale;
                    worstFloat = std::max(worstFloat, floatError);
                }
    MESSAGE("parabola: worst KKT residual " << worstKkt << ", worst float32 error " << worstFloat << ", "
                                            << trigonometric << " trigonometric cases");
    CHECK(trigonometric > 0);
    CHECK(worstKkt < 1e-12);
    CHECK(worstFloat < 2e-5);
}

TEST_CASE("dykstra: parabola projection degenerate cases" * doctest::timeout(5)) {
    double px = 0.0, py = 0.0, pt = -3.0;  // on the axis below the apex
    projectParabola(px, py, pt, 1.0, 1.0);
    CHECK(px == 0.0);
    CHECK(py == 0.0);
    CHECK(pt == -1.0);
    float fx = 1e-30f, fy = 0.0f, ft = -1.0f;  // a tiny radius: no division blow-up
    projectParabola(fx, fy, ft, 1.0f, 0.0f);
    CHECK(std::isfinite(fx));
    CHECK(ft == doctest::Approx(0.0f).epsilon(1e-6));
    double bx = 2.0, by = 0.0, bt = 1.0;  // on the boundary of {t >= x^2 / 4}: unchanged
    projectParabola(bx, by, bt, 1.0, 0.0);
    CHECK(bx == 2.0);
    CHECK(bt == 1.0);
}

TEST_CASE("dykstra: O(L^2) carried sweep gives the naive sweep's iterates in float64" * doctest::timeout(20)) {
    for (size_t labels : {size_t(1), size_t(2), size_t(3), size_t(8), size_t(33)}) {
        Problem problem = randomProblem(4, labels, 11 + unsigned(labels), 4.0, 0.3);
        double worst = 0.0;
        for (size_t pixel = 0; pixel < problem.pixels; ++pixel) {
            PixelState naive = coldPixel(problem, pixel);
            PixelState fast = naive;
            double norm = 0.0;
            for (double v : naive.x) norm = std::max(norm, std::abs(v));
            for (int sweep = 0; sweep < 20; ++sweep) {
                const double changeNaive = sweepNaive(naive, problem.data[pixel], problem.set);
                const double changeFast = sweepFast(fast, problem.data[pixel], problem.set);
                worst = std::max(worst, std::abs(changeNaive - changeFast) / (1.0 + changeNaive));
                for (size_t i = 0; i < naive.x.size(); ++i)
                    worst = std::max(worst, std::abs(naive.x[i] - fast.x[i]) / (1.0 + norm));
                for (size_t i = 0; i < naive.range.size(); ++i)
                    worst = std::max(worst, std::abs(naive.range[i] - fast.range[i]) / (1.0 + norm));
            }
            if (labels == 1) {
                CHECK(std::memcmp(naive.x.data(), fast.x.data(), naive.x.size() * sizeof(double)) == 0);
                CHECK(std::memcmp(naive.range.data(), fast.range.data(), naive.range.size() * sizeof(double)) == 0);
            }
        }
        MESSAGE("L = " << labels << ": carried vs naive sweep, worst scaled difference " << worst);
        CHECK(worst < 1e-12);
    }
}

TEST_CASE("dykstra: a point inside K is returned unchanged by every method" * doctest::timeout(60)) {
    const size_t labels = 6, pixels = 16;
    Problem problem = randomProblem(pixels, labels, 3);
    std::mt19937 rng(4);
    std::uniform_real_distribution<double> uniform(-1.0, 1.0);
    for (size_t i = 0; i < problem.x.size(); i += 3) {
        // |px_k| < nu / (sqrt(2) L): every range sum stays inside; pt far above the parabola.
        problem.x[i] = uniform(rng) * problem.set.nu / (1.5 * labels);
        problem.x[i + 1] = uniform(rng) * problem.set.nu / (1.5 * labels);
        problem.x[i + 2] = 2.0 + std::abs(uniform(rng));
    }
    for (double &v : problem.x) v = double(float(v));  // exact in float32 too
    for (DykstraMethod method :
         {DykstraMethod::Cpu, DykstraMethod::Linear, DykstraMethod::Fast, DykstraMethod::Parallel}) {
        ProjectionStatistics stats;
        std::vector<double> x = project(problem, method, 1e-6, &stats);
        CHECK_MESSAGE(x == problem.x, to_string(method));
        CHECK(stats.maxViolation <= 0.0);
        CHECK(*std::max_element(stats.sweeps.begin(), stats.sweeps.end()) == 1);
    }
}

TEST_CASE("dykstra: nu very large reduces to the parabola projection" * doctest::timeout(30)) {
    Problem problem = randomProblem(32, 5, 9, 3.0, 1e12);
    std::vector<double> expected = problem.x;
    for (size_t p = 0; p < problem.pixels; ++p)
        for (size_t k = 0; k < 5; ++k) {
            double *v = &expected[(p * 5 + k) * 3];
            const double t = problem.set.level(k), f = problem.data[p];
            projectParabola(v[0], v[1], v[2], 1.0, 3.0 * (t - f) * (t - f));
        }
    std::vector<double> cpu = project(problem, DykstraMethod::Cpu, 1e-12);
    CHECK(cpu == expected);
    std::vector<double> fast = project(problem, DykstraMethod::Fast, 1e-6);
    CHECK(scaledDifference(fast, expected, problem.x, 5) < 1e-5);
}

TEST_CASE("dykstra: all methods agree with the long-converged float64 reference and gap and violation go to zero" *
          doctest::timeout(120)) {
    for (size_t labels : {size_t(1), size_t(2), size_t(7), size_t(16)}) {
        Problem problem = randomProblem(48, labels, 100 + unsigned(labels));
        ProjectionStatistics refStats;
        const std::vector<double> ref = reference(problem, &refStats);
        const double norm = 1.0 + maxNorm(problem.x, labels);
        INFO("L = " << labels);
        CHECK(std::all_of(refStats.converged.begin(), refStats.converged.end(), [](uint8_t c) { return c != 0; }));
        CHECK(refStats.maxViolation < 1e-7 * norm);
        CHECK(std::abs(refStats.maxPixelGap) < 1e-7 * norm * norm);

        ProjectionStatistics cpuStats;
        const std::vector<double> cpu = project(problem, DykstraMethod::Cpu, 1e-9, &cpuStats);
        const double cpuError = scaledDifference(cpu, ref, problem.x, labels);
        CHECK(cpuError < 1e-6);
        for (DykstraMethod method : {DykstraMethod::Linear, DykstraMethod::Fast}) {
            ProjectionStatistics stats;
            const std::vector<double> x = project(problem, method, 1e-5, &stats);
            const double error = scaledDifference(x, ref, problem.x, labels);
            MESSAGE("L = " << labels << " " << to_string(method) << ": error " << error << ", violation "
                           << stats.maxViolation << ", gap " << stats.gap << ", max sweeps "
                           << *std::max_element(stats.sweeps.begin(), stats.sweeps.end()) << " (reference "
                           << *std::max_element(refStats.sweeps.begin(), refStats.sweeps.end()) << ")");
            CHECK(error < 2e-3);
            CHECK(stats.maxViolation < 1e-3 * norm);
        }
    }
}

TEST_CASE("dykstra: device kernels in float64 match the host's float64 sweeps" * doctest::timeout(60)) {
    if (!testExecutor().device(0).caps().fp64) {
        MESSAGE("skipped: " << testExecutor().device(0).caps().name << " has no cl_khr_fp64");
        return;
    }
    for (size_t labels : {size_t(1), size_t(5), size_t(12)}) {
        Problem problem = randomProblem(24, labels, 200 + unsigned(labels));
        ProjectionStatistics cpuStats, fastStats, linearStats;
        const std::vector<double> cpu = project(problem, DykstraMethod::Cpu, 1e-10, &cpuStats);
        const std::vector<double> fast = project(problem, DykstraMethod::Fast, 1e-10, &fastStats, 32, 20000, true);
        const std::vector<double> linear = project(problem, DykstraMethod::Linear, 1e-10, &linearStats, 0, 20000, true);
        const double fastError = scaledDifference(fast, cpu, problem.x, labels);
        const double linearError = scaledDifference(linear, cpu, problem.x, labels);
        MESSAGE("L = " << labels << " float64 on the device: fast vs cpu " << fastError << ", linear vs cpu "
                       << linearError);
        // Same sweeps, so only rounding (contraction, libm) separates them.
        CHECK(fastError < 1e-11);
        CHECK(linearError < 1e-9);
    }
}

TEST_CASE("dykstra: the fast method gives the same iterates in both layouts" * doctest::timeout(60)) {
    Problem problem = randomProblem(70, 6, 41);  // 70: the last tile is partial
    std::vector<std::vector<double>> results;
    std::vector<std::vector<int>> sweeps;
    for (DykstraLayout layout : {DykstraLayout::PixelMinor, DykstraLayout::PixelMajor}) {
        std::vector<double> x = problem.x;
        DykstraSettings settings;
        settings.method = DykstraMethod::Fast;
        settings.layout = layout;
        ProjectionStatistics stats = projectOntoK(x, problem.data, problem.set, settings, &testExecutor());
        CHECK(stats.layout == (layout == DykstraLayout::PixelMinor ? "pixel-minor" : "pixel-major"));
        results.push_back(x);
        sweeps.push_back(stats.sweeps);
    }
    // Same arithmetic at other addresses.
    CHECK(results[0] == results[1]);
    CHECK(sweeps[0] == sweeps[1]);
}

TEST_CASE("dykstra: chunked device runs give the unchunked result" * doctest::timeout(60)) {
    Problem problem = randomProblem(100, 5, 61);
    for (DykstraMethod method : {DykstraMethod::Linear, DykstraMethod::Fast}) {
        DykstraSettings settings;
        settings.method = method;
        settings.storage = DykstraStorage::Dense;  // sparse chunks: the sparse layouts' test
        std::vector<double> whole = problem.x, chunked = problem.x;
        ProjectionStatistics wholeStats = projectOntoK(whole, problem.data, problem.set, settings, &testExecutor());
        settings.chunkPixels = 40;  // 40, 40, 20
        ProjectionStatistics chunkedStats = projectOntoK(chunked, problem.data, problem.set, settings, &testExecutor());
        INFO(to_string(method));
        CHECK(wholeStats.chunks == 1);
        CHECK(chunkedStats.chunks == 3);
        CHECK(whole == chunked);
        CHECK(wholeStats.sweeps == chunkedStats.sweeps);
        CHECK(wholeStats.gap == doctest::Approx(chunkedStats.gap).epsilon(1e-12));
    }
}

TEST_CASE("dykstra: bytes per pixel against the thesis' table 6.6" * doctest::timeout(5)) {
    DykstraSettings fast, linear, sparse;
    fast.method = DykstraMethod::Fast;
    fast.storage = DykstraStorage::Dense;
    linear.method = DykstraMethod::Linear;
    std::string table = "L, thesis eq. 6.2 (float), linear, fast, fast in float64, sparse first tier (32 slots)\n";
    for (size_t labels = 2; labels <= 512; labels *= 2) {
        KSet set;
        set.labels = labels;
        const size_t thesis = 4 * (7 * labels + 4 * labels * (labels - 1) / 2);
        fast.deviceDouble = false;
        const size_t fastBytes = deviceBytesPerPixel(set, fast);
        fast.deviceDouble = true;
        const size_t fastDouble = deviceBytesPerPixel(set, fast);
        const size_t linearBytes = deviceBytesPerPixel(set, linear);
        const size_t sparseBytes = deviceBytesPerPixel(set, sparse);
        table += std::to_string(labels) + ", " + std::to_string(thesis) + ", " + std::to_string(linearBytes) + ", " +
                 std::to_string(fastBytes) + ", " + std::to_string(fastDouble) + ", " + std::to_string(sparseBytes) + "\n";
        CHECK(fastBytes == 4 * (8 * labels + labels * (labels + 1) + 4));
        // Two copies of x, the parabola increment and 32 slots (2 floats and an index each) against
        // one increment per set; from L = 16 on (136 sets) the list is the smaller.
        if (labels >= 16) CHECK(sparseBytes < fastBytes);
        if (labels >= 128) CHECK(sparseBytes < fastBytes / 5);
        if (labels >= 8) CHECK(fastBytes < thesis);  // 2 numbers per set, not 4 (no index lists)
    }
    MESSAGE(table);
    KSet set;
    set.labels = 128;
    CHECK(deviceBytesPerPixel(set, linear) == 4 * (6 * 128 + 128 * 129 + 4));
}

TEST_CASE("dykstra: re-emission regroups pixels without changing the result" * doctest::timeout(60)) {
    Problem problem = randomProblem(40, 9, 21);
    ProjectionStatistics plainStats, emittedStats;
    const std::vector<double> plain = project(problem, DykstraMethod::Fast, 1e-5, &plainStats, 0);
    const std::vector<double> emitted = project(problem, DykstraMethod::Fast, 1e-5, &emittedStats, 3);
    // Each pixel's sweeps are the same arithmetic in the same order whatever the batching.
    CHECK(plain == emitted);
    CHECK(plainStats.sweeps == emittedStats.sweeps);
    CHECK(emittedStats.dispatcher.generations > plainStats.dispatcher.generations);
}

TEST_CASE("dykstra: extreme parameters 1e-6 and 1e6" * doctest::timeout(120)) {
    struct Case {
        double lambda, nu, alpha;
    };
    for (Case c : {Case{1e-6, 0.5, 1.0}, Case{1e6, 0.5, 1.0}, Case{4.0, 1e-6, 1.0}, Case{4.0, 1e6, 1.0},
                   Case{4.0, 0.5, 1e-6}, Case{4.0, 0.5, 1e6}}) {
        Problem problem = randomProblem(12, 6, 31, c.lambda, c.nu, c.alpha);
        INFO("lambda " << c.lambda << " nu " << c.nu << " alpha " << c.alpha);
        ProjectionStatistics refStats;
        const std::vector<double> ref = reference(problem, &refStats);
        const double norm = 1.0 + maxNorm(problem.x, 6) + c.lambda;
        CHECK(refStats.maxViolation < 1e-6 * norm);
        ProjectionStatistics fastStats;
        const std::vector<double> fast = project(problem, DykstraMethod::Fast, 1e-5, &fastStats);
        const double error = scaledDifference(fast, ref, problem.x, 6);
        MESSAGE("lambda " << c.lambda << " nu " << c.nu << " alpha " << c.alpha << ": fast error " << error
                          << ", reference sweeps max "
                          << *std::max_element(refStats.sweeps.begin(), refStats.sweeps.end()));
        CHECK(error < 2e-3 * (1.0 + c.lambda / (1.0 + maxNorm(problem.x, 6))));
    }
}

TEST_CASE("dykstra: bad inputs are InputErrors" * doctest::timeout(5)) {
    Problem problem = randomProblem(2, 3, 1);
    DykstraSettings settings;
    settings.method = DykstraMethod::Cpu;
    KSet bad = problem.set;
    bad.nu = 0.0;
    std::vector<double> x = problem.x;
    CHECK_THROWS_AS(projectOntoK(x, problem.data, bad, settings), InputError);
    bad = problem.set;
    bad.labels = 0;
    CHECK_THROWS_AS(projectOntoK(x, problem.data, bad, settings), InputError);
    x[4] = std::nan("");
    CHECK_THROWS_AS(projectOntoK(x, problem.data, problem.set, settings), InputError);
    CHECK_THROWS_AS(parseDykstraMethod("parallell"), InputError);
    CHECK(parseDykstraMethod("parallel") == DykstraMethod::Parallel);
}

namespace {

/// Runs Dykstra on one pixel with `sweep` until `stop(change, previous x, x)` or `maxSweeps`.
template <typename Stop>
PixelState runPixel(const Problem &problem, size_t pixel, int maxSweeps, Stop stop, int *sweepsOut = nullptr) {
    const size_t L = problem.set.labels;
    PixelState state;
    state.x.assign(&problem.x[pixel * 3 * L], &problem.x[(pixel + 1) * 3 * L]);
    state.parabola.assign(3 * L, 0.0);
    state.range.assign(2 * problem.set.rangeSets(), 0.0);
    int sweeps = 0;
    while (sweeps < maxSweeps) {
        const std::vector<double> previous = state.x;
        const double change = sweepFast(state, problem.data[pixel], problem.set);
        ++sweeps;
        if (stop(change, previous, state.x)) break;
    }
    if (sweepsOut) *sweepsOut = sweeps;
    return state;
}

}  // namespace

TEST_CASE("dykstra: the thesis' lazy loading (Algorithm 8) is not the projection (measured)" * doctest::timeout(30)) {
    // Algorithm 8 keeps only the range sets violated by the input and drops the rest for good.
    // Emulated here (never shipped): Dykstra over the parabola block and the initially violated
    // range sets, by giving the others an infinite radius.
    const size_t labels = 8;
    Problem problem = randomProblem(24, labels, 77);
    // Larger, mixed-sign px: shifting one range then pushes a neighbouring, unloaded set over nu
    // (for example px = (3, -0.9) with nu = 1: the pair's projection moves px_1 to -1.45).
    for (size_t i = 0; i < problem.x.size(); ++i)
        if (i % 3 != 2) problem.x[i] *= 4.0;
    const std::vector<double> ref = reference(problem);
    double worst = 0.0, activeFraction = 0.0, loadedFraction = 0.0;
    for (size_t pixel = 0; pixel < problem.pixels; ++pixel) {
        const double *x0 = &problem.x[pixel * 3 * labels];
        std::vector<uint8_t> loaded(problem.set.rangeSets(), 0);
        size_t s = 0;
        for (size_t k1 = 0; k1 < labels; ++k1) {
            double sx = 0.0, sy = 0.0;
            for (size_t k2 = k1; k2 < labels; ++k2, ++s) {
                sx += x0[3 * k2];
                sy += x0[3 * k2 + 1];
                loaded[s] = std::sqrt(sx * sx + sy * sy) > problem.set.nu;
                loadedFraction += loaded[s];
            }
        }
        // Lazy Dykstra: a naive sweep that skips unloaded sets.
        PixelState state;
        state.x.assign(x0, x0 + 3 * labels);
        state.parabola.assign(3 * labels, 0.0);
        state.range.assign(2 * problem.set.rangeSets(), 0.0);
        KSet parabolaOnly = problem.set;
        parabolaOnly.nu = 1e300;
        for (int sweep = 0; sweep < 20000; ++sweep) {
            // The parabola block through a sweep whose range sets cannot bind...
            PixelState block = state;
            std::fill(block.range.begin(), block.range.end(), 0.0);  // zero increments: range pass is a no-op
            sweepFast(block, problem.data[pixel], parabolaOnly);
            state.x = block.x;
            state.parabola = block.parabola;
            // ...then the loaded range sets, one after another.
            s = 0;
            for (size_t k1 = 0; k1 < labels; ++k1)
                for (size_t k2 = k1; k2 < labels; ++k2, ++s) {
                    if (!loaded[s]) continue;
                    const double n = double(k2 - k1 + 1);
                    double sx = n * state.range[2 * s], sy = n * state.range[2 * s + 1];
                    for (size_t k = k1; k <= k2; ++k) sx += state.x[3 * k], sy += state.x[3 * k + 1];
                    const double norm = std::sqrt(sx * sx + sy * sy);
                    const double factor = norm > problem.set.nu ? (1.0 - problem.set.nu / norm) / n : 0.0;
                    const double ex = state.range[2 * s] - sx * factor, ey = state.range[2 * s + 1] - sy * factor;
                    state.range[2 * s] = sx * factor;
                    state.range[2 * s + 1] = sy * factor;
                    for (size_t k = k1; k <= k2; ++k) state.x[3 * k] += ex, state.x[3 * k + 1] += ey;
                }
        }
        double norm2 = 0.0;
        for (size_t i = 0; i < 3 * labels; ++i) norm2 += x0[i] * x0[i];
        for (size_t i = 0; i < 3 * labels; ++i)
            worst = std::max(worst, std::abs(state.x[i] - ref[pixel * 3 * labels + i]) / (1.0 + std::sqrt(norm2)));
        // Sets active at the true solution (non-zero increment).
        PixelState exact = runPixel(problem, pixel, 100000, [](double change, auto &, auto &) { return change < 1e-26; });
        for (size_t t = 0; t < problem.set.rangeSets(); ++t)
            activeFraction += (exact.range[2 * t] != 0.0 || exact.range[2 * t + 1] != 0.0);
    }
    const double sets = double(problem.set.rangeSets() * problem.pixels);
    MESSAGE("L = " << labels << ": lazy loading loads " << 100.0 * loadedFraction / sets << "% of the range sets, "
                   << 100.0 * activeFraction / sets << "% are active at the solution; its worst scaled error is "
                   << worst);
    CHECK(worst > 1e-3);  // far outside any stopping tolerance: it solves another problem
}

TEST_CASE("dykstra: Birgin-Raydan stopping vs the change-of-iterate rule (measured)" * doctest::timeout(30)) {
    const size_t labels = 8;
    Problem problem = randomProblem(24, labels, 78);
    const std::vector<double> ref = reference(problem);
    for (double tolerance : {1e-3, 1e-5}) {
        double worstBr = 0.0, worstIterate = 0.0;
        long sweepsBr = 0, sweepsIterate = 0;
        for (size_t pixel = 0; pixel < problem.pixels; ++pixel) {
            const double *x0 = &problem.x[pixel * 3 * labels];
            double norm2 = 0.0;
            for (size_t i = 0; i < 3 * labels; ++i) norm2 += x0[i] * x0[i];
            const double bound = tolerance * (1.0 + std::sqrt(norm2));
            int sweeps = 0;
            PixelState br = runPixel(
                problem, pixel, 100000, [&](double change, auto &, auto &) { return change <= bound * bound; }, &sweeps);
            sweepsBr += sweeps;
            PixelState iterate = runPixel(
                problem, pixel, 100000,
                [&](double, const std::vector<double> &previous, const std::vector<double> &x) {
                    double worst = 0.0;
                    for (size_t i = 0; i < x.size(); ++i) worst = std::max(worst, std::abs(x[i] - previous[i]));
                    return worst <= bound;
                },
                &sweeps);
            sweepsIterate += sweeps;
            for (size_t i = 0; i < 3 * labels; ++i) {
                const double r = ref[pixel * 3 * labels + i];
                worstBr = std::max(worstBr, std::abs(br.x[i] - r) / (1.0 + std::sqrt(norm2)));
                worstIterate = std::max(worstIterate, std::abs(iterate.x[i] - r) / (1.0 + std::sqrt(norm2)));
            }
        }
        MESSAGE("tolerance " << tolerance << ": Birgin-Raydan error " << worstBr << " in "
                             << double(sweepsBr) / double(problem.pixels) << " sweeps per pixel; iterate-change error "
                             << worstIterate << " in " << double(sweepsIterate) / double(problem.pixels));
        CHECK(worstBr < 100 * tolerance);
    }
}

TEST_CASE("dykstra: the parallel (product-space) form needs far more sweeps (measured)" * doctest::timeout(60)) {
    // Thesis section 5.3 projects onto all sets at once and aggregates the updates. The form that
    // still converges to the projection is Dykstra in the product space (Gaffke and Mathar 1989,
    // Iusem and De Pierro 1991) with fixed weights w_j = 1 / m over the m = 1 + L(L+1)/2 sets:
    //   y_j = P_j(x + I_j),  I_j' = x + I_j - y_j,  x' = x + sum_j w_j (I_j - I_j').
    // Weights that follow the number of active sets (the thesis' aggregation) change the metric
    // every sweep and lose that guarantee. Emulated here in float64, never shipped.
    for (size_t labels : {size_t(2), size_t(4), size_t(8)}) {
        Problem problem = randomProblem(8, labels, 90 + unsigned(labels));
        const std::vector<double> ref = reference(problem);
        const size_t sets = problem.set.rangeSets();
        const double w = 1.0 / double(sets + 1);
        long sequentialSweeps = 0, parallelSweeps = 0;
        double worst = 0.0;
        for (size_t pixel = 0; pixel < problem.pixels; ++pixel) {
            const double *x0 = &problem.x[pixel * 3 * labels];
            const double *r = &ref[pixel * 3 * labels];
            double norm2 = 0.0;
            for (size_t i = 0; i < 3 * labels; ++i) norm2 += x0[i] * x0[i];
            const double bound = 1e-5 * (1.0 + std::sqrt(norm2));
            const auto error = [&](const std::vector<double> &x) {
                double e = 0.0;
                for (size_t i = 0; i < 3 * labels; ++i) e = std::max(e, std::abs(x[i] - r[i]));
                return e;
            };
            int sweeps = 0;
            runPixel(problem, pixel, 1000000, [&](double, auto &, const std::vector<double> &x) { return error(x) <= bound; },
                     &sweeps);
            sequentialSweeps += sweeps;
            std::vector<double> x(x0, x0 + 3 * labels), parabola(3 * labels, 0.0), range(2 * sets, 0.0);
            int n = 0;
            while (n < 200000 && error(x) > bound) {
                std::vector<double> next = x;
                for (size_t k = 0; k < labels; ++k) {
                    double y[3] = {x[3 * k] + parabola[3 * k], x[3 * k + 1] + parabola[3 * k + 1],
                                   x[3 * k + 2] + parabola[3 * k + 2]};
                    double p[3] = {y[0], y[1], y[2]};
                    const double t = problem.set.level(k), f = problem.data[pixel];
                    projectParabola(p[0], p[1], p[2], 1.0, problem.set.lambda * (t - f) * (t - f));
                    for (int c = 0; c < 3; ++c) {
                        const double increment = y[c] - p[c];
                        next[3 * k + c] += w * (parabola[3 * k + c] - increment);
                        parabola[3 * k + c] = increment;
                    }
                }
                size_t s = 0;
                for (size_t k1 = 0; k1 < labels; ++k1) {
                    double sx = 0.0, sy = 0.0;
                    for (size_t k2 = k1; k2 < labels; ++k2, ++s) {
                        sx += x[3 * k2];
                        sy += x[3 * k2 + 1];
                        const double count = double(k2 - k1 + 1);
                        const double tx = sx + count * range[2 * s], ty = sy + count * range[2 * s + 1];
                        const double norm = std::sqrt(tx * tx + ty * ty);
                        const double factor = norm > problem.set.nu ? (1.0 - problem.set.nu / norm) / count : 0.0;
                        const double ex = range[2 * s] - tx * factor, ey = range[2 * s + 1] - ty * factor;
                        for (size_t k = k1; k <= k2; ++k) next[3 * k] += w * ex, next[3 * k + 1] += w * ey;
                        range[2 * s] = tx * factor;
                        range[2 * s + 1] = ty * factor;
                    }
                }
                x = next;
                ++n;
            }
            parallelSweeps += n;
            worst = std::max(worst, error(x) / (1.0 + std::sqrt(norm2)));
        }
        MESSAGE("L = " << labels << ": sweeps to 1e-5 of the projection, sequential "
                       << double(sequentialSweeps) / double(problem.pixels) << ", parallel (w = 1/" << sets + 1
                       << ") " << double(parallelSweeps) / double(problem.pixels) << " (worst scaled error " << worst
                       << ")");
        CHECK(parallelSweeps > sequentialSweeps);
    }
}

TEST_CASE("dykstra: the parallel method (thesis 5.3) agrees with the cpu reference" * doctest::timeout(120)) {
    for (size_t labels : {size_t(1), size_t(2), size_t(8)}) {
        Problem problem = randomProblem(12, labels, 300 + unsigned(labels));
        const std::vector<double> ref = reference(problem);
        ProjectionStatistics stats;
        const std::vector<double> x = project(problem, DykstraMethod::Parallel, 1e-6, &stats, 64, 100000);
        const double error = scaledDifference(x, ref, problem.x, labels);
        MESSAGE("L = " << labels << " parallel: error " << error << ", violation " << stats.maxViolation
                       << ", max sweeps " << *std::max_element(stats.sweeps.begin(), stats.sweeps.end()));
        CHECK(std::all_of(stats.converged.begin(), stats.converged.end(), [](uint8_t c) { return c != 0; }));
        CHECK(error < 2e-5);
    }
}

TEST_CASE("dykstra: the parallel method refuses an L whose work-group exceeds local memory" * doctest::timeout(10)) {
    const DeviceCapabilities &caps = testExecutor().device(0).caps();
    DykstraSettings settings;
    settings.method = DykstraMethod::Parallel;
    KSet set;
    // The smallest L that does not fit (local memory grows as L^2).
    set.labels = 1;
    while (parallelLocalBytes(set, settings) <= caps.localMemBytes) set.labels *= 2;
    if (set.labels > 16384) {
        MESSAGE("skipped: " << caps.name << " has " << caps.localMemBytes << " bytes of local memory, room past L = 16384");
        return;
    }
    std::vector<double> x(3 * set.labels, 0.0), data(1, 0.5);
    const std::string label = "L = " + std::to_string(set.labels);
    std::string message;
    try {
        projectOntoK(x, data, set, settings, &testExecutor());
    } catch (const InputError &error) {
        message = error.what();
    }
    INFO(message);
    CHECK(message.find(label) != std::string::npos);
    CHECK(message.find("local memory") != std::string::npos);
    set.labels = 2;
    CHECK(parallelLocalBytes(set, settings) <= caps.localMemBytes);
}

TEST_CASE("dykstra: a warm-started projection gives the cold-started one in fewer sweeps" * doctest::timeout(60)) {
    // Project x0, keep the increments, move x0 a little (as the Mumford-Shah dual step does) and
    // project again from x = x0' - sum of increments: the same projection as a cold start of x0',
    // within the methods' tolerances, and fewer sweeps. Also a state for other sizes is reset
    // (a cold start), and the first projection with an empty state equals a cold one.
    Problem problem = randomProblem(64, 8, 23);
    std::mt19937 rng(29);
    std::normal_distribution<double> normal(0.0, 0.01);
    Problem moved = problem;
    for (double &value : moved.x) value += normal(rng);
    const std::vector<double> exact = reference(moved);
    for (DykstraMethod method : {DykstraMethod::Cpu, DykstraMethod::Fast, DykstraMethod::Linear, DykstraMethod::Parallel}) {
        CAPTURE(to_string(method));
        const double tolerance = method == DykstraMethod::Cpu ? 1e-9 : method == DykstraMethod::Parallel ? 1e-6 : 1e-5;
        const double margin = method == DykstraMethod::Cpu ? 1e-6 : method == DykstraMethod::Parallel ? 2e-5 : 2e-3;
        DykstraSettings settings;
        settings.method = method;
        settings.tolerance = tolerance;
        settings.maxSweeps = 200000;
        Executor *executor = method == DykstraMethod::Cpu ? nullptr : &testExecutor();
        DykstraState state;
        state.reset(3, 2);  // another size: reset to zeros by the projection
        std::vector<double> first = problem.x;
        projectOntoK(first, problem.data, problem.set, settings, executor, &state);
        CHECK(state.matches(problem.pixels, problem.set.labels));
        std::vector<double> cold = moved.x, warm = moved.x;
        const ProjectionStatistics coldStats = projectOntoK(cold, moved.data, moved.set, settings, executor);
        const ProjectionStatistics warmStats = projectOntoK(warm, moved.data, moved.set, settings, executor, &state);
        const auto total = [](const ProjectionStatistics &stats) {
            long sum = 0;
            for (int s : stats.sweeps) sum += s;
            return sum;
        };
        MESSAGE(to_string(method) << ": sweeps cold " << total(coldStats) << ", warm " << total(warmStats)
                                  << "; warm vs exact " << scaledDifference(warm, exact, moved.x, 8));
        CHECK(scaledDifference(warm, exact, moved.x, 8) <= margin);
        CHECK(scaledDifference(cold, exact, moved.x, 8) <= margin);
        CHECK(total(warmStats) < total(coldStats));
        CHECK(warmStats.maxViolation <= margin * (1.0 + maxNorm(moved.x, 8)));
    }
}

namespace {

std::vector<double> projectFast(const Problem &problem, DykstraStorage storage, ProjectionStatistics *stats,
                                size_t firstCapacity = 32, size_t growth = 4, double tolerance = 1e-5,
                                int maxSweeps = 20000, size_t minimumChunk = 0) {
    std::vector<double> x = problem.x;
    DykstraSettings settings;
    settings.method = DykstraMethod::Fast;
    settings.storage = storage;
    settings.tolerance = tolerance;
    settings.maxSweeps = maxSweeps;
    settings.sparseFirstCapacity = firstCapacity;
    settings.sparseGrowth = growth;
    settings.sparseMinimumChunk = minimumChunk;
    *stats = projectOntoK(x, problem.data, problem.set, settings, &testExecutor());
    return x;
}

}  // namespace

TEST_CASE("dykstra: the sparse sweep gives sweepFast's iterates bit for bit in float64" * doctest::timeout(20)) {
    for (size_t labels : {size_t(1), size_t(2), size_t(3), size_t(8), size_t(33)}) {
        Problem problem = randomProblem(4, labels, 51 + unsigned(labels), 4.0, 0.3);
        size_t peakSlots = 0;
        for (size_t pixel = 0; pixel < problem.pixels; ++pixel) {
            PixelState dense = coldPixel(problem, pixel);
            SparsePixelState sparse = toSparse(dense);
            CHECK(sparse.slots.empty());
            for (int sweep = 0; sweep < 30; ++sweep) {
                const double changeDense = sweepFast(dense, problem.data[pixel], problem.set);
                const SparseSweepResult result = sweepSparse(sparse, problem.data[pixel], problem.set);
                REQUIRE_FALSE(result.overflow);
                CHECK(result.change == changeDense);
                const PixelState expanded = toDense(sparse, labels);
                CHECK(expanded.x == dense.x);
                CHECK(expanded.parabola == dense.parabola);
                CHECK(expanded.range == dense.range);
                // The list holds exactly the non-zero increments, in sweep order.
                CHECK(toSparse(dense).slots == sparse.slots);
                peakSlots = std::max(peakSlots, sparse.slots.size());
            }
        }
        MESSAGE("L = " << labels << ": at most " << peakSlots << " of " << problem.set.rangeSets()
                       << " range sets held a slot");
        if (labels >= 8) CHECK(peakSlots > 0);
    }
}

TEST_CASE("dykstra: a sparse sweep that needs more slots than its capacity changes nothing" * doctest::timeout(10)) {
    Problem problem = randomProblem(1, 8, 57, 4.0, 0.3);
    PixelState dense;
    dense.x = problem.x;
    dense.parabola.assign(3 * 8, 0.0);
    dense.range.assign(2 * problem.set.rangeSets(), 0.0);
    SparsePixelState sparse = toSparse(dense);
    SparsePixelState unlimited = sparse;
    const SparseSweepResult first = sweepSparse(unlimited, problem.data[0], problem.set);
    REQUIRE(unlimited.slots.size() >= 2);
    const SparsePixelState before = sparse;
    const SparseSweepResult tooSmall =
        sweepSparse(sparse, problem.data[0], problem.set, unlimited.slots.size() - 1);
    CHECK(tooSmall.overflow);
    CHECK(sparse.x == before.x);
    CHECK(sparse.parabola == before.parabola);
    CHECK(sparse.slots == before.slots);
    const SparseSweepResult exact = sweepSparse(sparse, problem.data[0], problem.set, unlimited.slots.size());
    CHECK_FALSE(exact.overflow);
    CHECK(exact.change == first.change);
    CHECK(sparse.slots == unlimited.slots);
}

TEST_CASE("dykstra: tier capacities climb to every set" * doctest::timeout(5)) {
    KSet set;
    set.labels = 64;  // 2080 sets
    DykstraSettings settings;
    CHECK(sparseTierCapacities(set, settings) == std::vector<size_t>{32, 128, 512, 2048, 2080});
    settings.sparseFirstCapacity = 5000;
    CHECK(sparseTierCapacities(set, settings) == std::vector<size_t>{2080});
    set.labels = 1;
    settings.sparseFirstCapacity = 32;
    CHECK(sparseTierCapacities(set, settings) == std::vector<size_t>{1});
    settings.sparseGrowth = 1;
    std::vector<double> x(3, 0.0), data(1, 0.5);
    CHECK_THROWS_AS(projectOntoK(x, data, set, settings, &testExecutor()), InputError);
    CHECK_THROWS_AS(parseDykstraStorage("sparce"), InputError);
    CHECK(parseDykstraStorage("dense") == DykstraStorage::Dense);
}

TEST_CASE("dykstra: the device's sparse storage gives the dense fast method's iterates" * doctest::timeout(120)) {
    struct Case {
        size_t labels, pixels, firstCapacity, growth;
    };
    // L = 1 and 2 (a single tier); 7 and 16 with the default ladder; 12 with a first tier of 2
    // slots doubling (overflow through several tiers); 70 pixels leave a partial tile.
    for (Case c : {Case{1, 40, 32, 4}, Case{2, 40, 32, 4}, Case{7, 70, 32, 4}, Case{16, 40, 32, 4},
                   Case{12, 70, 2, 2}}) {
        Problem problem = randomProblem(c.pixels, c.labels, 400 + unsigned(c.labels));
        ProjectionStatistics denseStats, sparseStats;
        const std::vector<double> dense = projectFast(problem, DykstraStorage::Dense, &denseStats);
        const std::vector<double> sparse = projectFast(problem, DykstraStorage::Sparse, &sparseStats, c.firstCapacity, c.growth);
        const double difference = maxAbsDifference(dense, sparse);
        std::string tiers;
        for (const SparseTierReport &tier : sparseStats.tiers)
            tiers += " " + std::to_string(tier.capacity) + ":" + std::to_string(tier.pixels) + "/" +
                     std::to_string(tier.overflowed);
        MESSAGE("L = " << c.labels << ": sparse vs dense max difference " << difference << "; tiers (capacity:pixels/"
                       << "overflowed)" << tiers);
        INFO("L = " << c.labels);
        CHECK(sparseStats.storage == "sparse");
        CHECK(denseStats.storage == "dense");
        CHECK(difference <= 1e-6 * (1.0 + maxNorm(problem.x, c.labels)));
        CHECK(sparseStats.sweeps == denseStats.sweeps);
        CHECK(sparseStats.converged == denseStats.converged);
        CHECK(sparseStats.gap == doctest::Approx(denseStats.gap).epsilon(1e-4).scale(1.0));
        if (c.firstCapacity == 2) {
            REQUIRE(sparseStats.tiers.size() >= 3);
            CHECK(sparseStats.tiers[0].overflowed > 0);
            CHECK(sparseStats.tiers[1].overflowed > 0);
            CHECK(sparseStats.tiers[1].pixels >= sparseStats.tiers[0].overflowed);
        }
    }
}

TEST_CASE("dykstra: sparse storage at L = 128 with few pixels" * doctest::timeout(120)) {
    const size_t labels = 128;
    Problem problem = randomProblem(6, labels, 501, 4.0, 0.5);
    ProjectionStatistics denseStats, sparseStats;
    const std::vector<double> dense = projectFast(problem, DykstraStorage::Dense, &denseStats, 32, 4, 1e-4, 3000);
    const std::vector<double> sparse = projectFast(problem, DykstraStorage::Sparse, &sparseStats, 32, 4, 1e-4, 3000);
    const double difference = maxAbsDifference(dense, sparse);
    MESSAGE("L = 128: sparse vs dense max difference " << difference << ", max sweeps "
                                                        << *std::max_element(sparseStats.sweeps.begin(), sparseStats.sweeps.end()));
    CHECK(difference <= 1e-6 * (1.0 + maxNorm(problem.x, labels)));
    CHECK(sparseStats.sweeps == denseStats.sweeps);
    CHECK(sparseStats.tiers.size() >= 2);
}

TEST_CASE("dykstra: sparse storage needs less memory than dense where few sets are active" * doctest::timeout(120)) {
    // 256 pixels: enough that the larger tiers' batches (here at least a tile; by default enough
    // to fill the device) stay within the first tier's budget, as they do at image sizes.
    const size_t labels = 32;
    Problem problem = randomProblem(256, labels, 503, 4.0, 0.5);
    ProjectionStatistics denseStats, sparseStats;
    projectFast(problem, DykstraStorage::Dense, &denseStats, 32, 4, 1e-4);
    projectFast(problem, DykstraStorage::Sparse, &sparseStats, 32, 4, 1e-4, 20000, kSparseTilePixels);
    const double activeShare = double(sparseStats.activeSets) / double(problem.pixels * problem.set.rangeSets());
    MESSAGE("L = 32: active sets at the end " << 100.0 * activeShare << "%, device bytes sparse "
                                             << sparseStats.deviceBytes << ", dense " << denseStats.deviceBytes);
    for (const SparseTierReport &tier : sparseStats.tiers)
        MESSAGE("tier " << tier.capacity << ": " << tier.pixels << " entries, " << tier.overflowed << " overflowed, "
                        << tier.demoted << " demoted, max slots " << tier.maxSlots << ", " << tier.bytesPerPixel
                        << " B/pixel, largest chunk " << tier.bytes << " B");
    CHECK(sparseStats.sweeps == denseStats.sweeps);
    CHECK(activeShare < 0.2);
    CHECK(sparseStats.deviceBytes < denseStats.deviceBytes);
    // The tiers of one event are allocated together: at most their largest chunks at once.
    size_t tierBytes = 0;
    for (const SparseTierReport &tier : sparseStats.tiers) tierBytes += tier.bytes;
    CHECK(sparseStats.deviceBytes <= tierBytes);
    KSet set = problem.set;
    set.labels = 128;
    DykstraSettings settings;
    settings.storage = DykstraStorage::Dense;
    const size_t denseBytes = deviceBytesPerPixel(set, settings);
    settings.storage = DykstraStorage::Sparse;
    CHECK(deviceBytesPerPixel(set, settings) < denseBytes / 5);
}

TEST_CASE("dykstra: sparse storage gives the same iterates in both layouts, every scratch placement, in chunks and rounds" * doctest::timeout(300)) {
    Problem problem = randomProblem(70, 6, 43);
    std::vector<std::vector<double>> results;
    std::vector<std::vector<int>> sweeps;
    struct Variant {
        DykstraLayout layout;
        DykstraScratch scratch;
        size_t roundSweeps = 1024;
    };
    // The scratch placements in both layouts; Auto in chunks; rounds of 5 sweeps (every pixel
    // pauses and resumes in another event many times).
    for (Variant variant : {Variant{DykstraLayout::PixelMinor, DykstraScratch::Local},
                            Variant{DykstraLayout::PixelMajor, DykstraScratch::Local},
                            Variant{DykstraLayout::Auto, DykstraScratch::Local},
                            Variant{DykstraLayout::PixelMinor, DykstraScratch::ShiftsGlobal},
                            Variant{DykstraLayout::PixelMinor, DykstraScratch::Global},
                            Variant{DykstraLayout::PixelMajor, DykstraScratch::Global},
                            Variant{DykstraLayout::PixelMinor, DykstraScratch::Local, 5}}) {
        const DykstraLayout layout = variant.layout;
        CAPTURE(to_string(variant.scratch));
        std::vector<double> x = problem.x;
        DykstraSettings settings;
        settings.layout = layout;
        settings.sparseScratch = variant.scratch;
        settings.sparseRoundSweeps = variant.roundSweeps;
        settings.sparseFirstCapacity = 4;
        if (layout == DykstraLayout::Auto) settings.chunkPixels = 20;  // 20, 20, 20, 10
        const ProjectionStatistics stats = projectOntoK(x, problem.data, problem.set, settings, &testExecutor());
        if (layout == DykstraLayout::PixelMinor) CHECK(stats.layout == "pixel-minor");
        if (layout == DykstraLayout::PixelMajor) CHECK(stats.layout == "pixel-major");
        if (layout == DykstraLayout::Auto) CHECK(stats.chunks >= 4);
        results.push_back(x);
        sweeps.push_back(stats.sweeps);
    }
    for (size_t i = 1; i < results.size(); ++i) {
        CHECK(results[0] == results[i]);
        CHECK(sweeps[0] == sweeps[i]);
    }
    CHECK_THROWS_AS(parseDykstraScratch("shared"), InputError);
    KSet set;
    set.labels = 64;
    const size_t nvidiaLocal = 48 * 1024;  // 32 work-items x 64 labels x 8 bytes = 16 KiB per array
    CHECK(sparseScratchPlacement(64, 4, nvidiaLocal).shiftInLocal);
    CHECK_FALSE(sparseScratchPlacement(128, 4, nvidiaLocal).shiftInLocal);
    CHECK(sparseScratchPlacement(128, 4, nvidiaLocal).workInLocal);
    CHECK_FALSE(sparseScratchPlacement(256, 4, nvidiaLocal).workInLocal);
    CHECK_FALSE(sparseScratchPlacement(64, 4, nvidiaLocal, DykstraScratch::ShiftsGlobal).shiftInLocal);
}
