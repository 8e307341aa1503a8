#include "host/dykstra/dykstra.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <thread>

#include "dispatcher/build_options.h"
#include "dispatcher/executor.h"
#include "host/dykstra/dykstra_sparse.h"
#include "host/core/device_real.h"
#include "host/core/input_error.h"
#include "tierflow/cl/dykstra_project.cl.h"

namespace tierflow {

std::string_view to_string(DykstraMethod method) {
    switch (method) {
    case DykstraMethod::Cpu: return "cpu";
    case DykstraMethod::Linear: return "linear";
    case DykstraMethod::Fast: return "fast";
    case DykstraMethod::Parallel: return "parallel";
    }
    return "unknown";
}

DykstraMethod parseDykstraMethod(std::string_view name, std::string_view option) {
    for (DykstraMethod method :
         {DykstraMethod::Cpu, DykstraMethod::Linear, DykstraMethod::Fast, DykstraMethod::Parallel})
        if (name == to_string(method)) return method;
    throw InputError(std::string(option) + ": unknown method '" + std::string(name) +
                     "' (use cpu, linear, fast or parallel)");
}

std::string_view to_string(DykstraStorage storage) {
    return storage == DykstraStorage::Dense ? "dense" : "sparse";
}

DykstraStorage parseDykstraStorage(std::string_view name, std::string_view option) {
    for (DykstraStorage storage : {DykstraStorage::Dense, DykstraStorage::Sparse})
        if (name == to_string(storage)) return storage;
    throw InputError(std::string(option) + ": unknown storage '" + std::string(name) + "' (use dense or sparse)");
}

std::string_view to_string(DykstraScratch scratch) {
    switch (scratch) {
    case DykstraScratch::Local: return "local";
    case DykstraScratch::ShiftsGlobal: return "shifts-global";
    case DykstraScratch::Global: return "global";
    }
    return "unknown";
}

DykstraScratch parseDykstraScratch(std::string_view name, std::string_view option) {
    for (DykstraScratch scratch : {DykstraScratch::Local, DykstraScratch::ShiftsGlobal, DykstraScratch::Global})
        if (name == to_string(scratch)) return scratch;
    throw InputError(std::string(option) + ": unknown placement '" + std::string(name) +
                     "' (use local, shifts-global or global)");
}

void KSet::validate() const {
    if (labels == 0) throw InputError("labels: L must be at least 1");
    // The device indexes range sets with 32-bit counts.
    if (labels > 16384) throw InputError("labels: L = " + std::to_string(labels) + " is more than 16384");
    const auto positive = [](double value, const char *name) {
        if (!(std::isfinite(value) && value > 0.0)) {
            char text[32];
            std::snprintf(text, sizeof text, "%g", value);
            throw InputError(std::string(name) + ": must be a positive finite number, got " + text);
        }
    };
    positive(lambda, "--lambda");
    positive(nu, "--nu");
    positive(alpha, "--alpha");
}

namespace dykstra_detail {

namespace {

/// Range set s's Dykstra step from the sums the sweep formed: the new increment (dx, dy) stored,
/// its change (ex, ey) for the sweep to apply to the set's labels, and the change's weighted square.
double commitRangeStep(PixelState &state, size_t s, double sumX, double sumY, double n, double qx, double qy,
                       double nu, double &ex, double &ey) {
    double dx, dy;
    rangeStep(sumX, sumY, n, nu, dx, dy);
    ex = qx - dx;
    ey = qy - dy;
    state.range[2 * s] = dx;
    state.range[2 * s + 1] = dy;
    return n * (ex * ex + ey * ey);
}

}  // namespace

double sweepNaive(PixelState &state, double f, const KSet &set) {
    double change = sweepParabola(state.x.data(), state.parabola.data(), f, set);
    const size_t L = set.labels;
    size_t s = 0;
    for (size_t k1 = 0; k1 < L; ++k1)
        for (size_t k2 = k1; k2 < L; ++k2, ++s) {
            const double n = double(k2 - k1 + 1);
            const double qx = state.range[2 * s], qy = state.range[2 * s + 1];
            double sumX = 0.0, sumY = 0.0;
            for (size_t k = k1; k <= k2; ++k) {
                sumX += state.x[3 * k];
                sumY += state.x[3 * k + 1];
            }
            sumX += n * qx;
            sumY += n * qy;
            double ex, ey;
            change += commitRangeStep(state, s, sumX, sumY, n, qx, qy, set.nu, ex, ey);
            for (size_t k = k1; k <= k2; ++k) {
                state.x[3 * k] += ex;
                state.x[3 * k + 1] += ey;
            }
        }
    return change;
}

double sweepFast(PixelState &state, double f, const KSet &set) {
    double change = sweepParabola(state.x.data(), state.parabola.data(), f, set);
    const size_t L = set.labels;
    std::vector<double> shift(2 * L);
    size_t s = 0;
    for (size_t k1 = 0; k1 < L; ++k1) {
        double prefixX = 0.0, prefixY = 0.0, massX = 0.0, massY = 0.0;
        for (size_t k2 = k1; k2 < L; ++k2, ++s) {
            const double n = double(k2 - k1 + 1);
            const double qx = state.range[2 * s], qy = state.range[2 * s + 1];
            prefixX += state.x[3 * k2];
            prefixY += state.x[3 * k2 + 1];
            const double sumX = prefixX + massX + n * qx, sumY = prefixY + massY + n * qy;
            double ex, ey;
            change += commitRangeStep(state, s, sumX, sumY, n, qx, qy, set.nu, ex, ey);
            shift[2 * k2] = ex;
            shift[2 * k2 + 1] = ey;
            massX += n * ex;
            massY += n * ey;
        }
        applyRowShifts(shift.data(), state.x.data(), k1, L);
    }
    return change;
}

void startFromIncrements(PixelState &state, const double *x0, size_t labels) {
    const size_t L = labels;
    std::vector<double> rangeSum(2 * L, 0.0);
    size_t s = 0;
    for (size_t k1 = 0; k1 < L; ++k1) {
        const size_t row = s;
        double suffixX = 0.0, suffixY = 0.0;
        for (size_t k2 = L; k2-- > k1;) {
            suffixX += state.range[2 * (row + k2 - k1)];
            suffixY += state.range[2 * (row + k2 - k1) + 1];
            rangeSum[2 * k2] += suffixX;
            rangeSum[2 * k2 + 1] += suffixY;
        }
        s += L - k1;
    }
    for (size_t k = 0; k < L; ++k) {
        state.x[3 * k] = x0[3 * k] - state.parabola[3 * k] - rangeSum[2 * k];
        state.x[3 * k + 1] = x0[3 * k + 1] - state.parabola[3 * k + 1] - rangeSum[2 * k + 1];
        state.x[3 * k + 2] = x0[3 * k + 2] - state.parabola[3 * k + 2];
    }
}

Certificate certificate(const PixelState &state, double f, const KSet &set) {
    Certificate out;
    const size_t L = set.labels;
    const double a = 1.0 / (4.0 * set.alpha);
    for (size_t k = 0; k < L; ++k) {
        const double t = set.level(k);
        const double c = set.lambda * (t - f) * (t - f);
        const double *xk = &state.x[3 * k];
        const double *inc = &state.parabola[3 * k];
        const double u2 = inc[0] * inc[0] + inc[1] * inc[1];
        double support;
        if (inc[2] < 0.0)
            support = set.alpha * u2 / -inc[2] - inc[2] * c;
        else
            support = u2 == 0.0 && inc[2] == 0.0 ? 0.0 : std::numeric_limits<double>::infinity();
        out.gap += support - (inc[0] * xk[0] + inc[1] * xk[1] + inc[2] * xk[2]);
        out.violation = std::max(out.violation, a * (xk[0] * xk[0] + xk[1] * xk[1]) - c - xk[2]);
    }
    size_t s = 0;
    for (size_t k1 = 0; k1 < L; ++k1) {
        double sumX = 0.0, sumY = 0.0;
        for (size_t k2 = k1; k2 < L; ++k2, ++s) {
            sumX += state.x[3 * k2];
            sumY += state.x[3 * k2 + 1];
            const double dx = state.range[2 * s], dy = state.range[2 * s + 1];
            out.gap += set.nu * std::sqrt(dx * dx + dy * dy) - (dx * sumX + dy * sumY);
            out.violation = std::max(out.violation, std::sqrt(sumX * sumX + sumY * sumY) - set.nu);
        }
    }
    return out;
}

double pixelThreshold(const double *x0, size_t labels, double tolerance) {
    double norm2 = 0.0;
    for (size_t i = 0; i < 3 * labels; ++i) norm2 += x0[i] * x0[i];
    const double bound = tolerance * (1.0 + std::sqrt(norm2));
    return bound * bound;
}

void finishCertificates(ProjectionStatistics &stats, const std::vector<Certificate> &certificates) {
    stats.gap = 0.0;
    stats.maxPixelGap = 0.0;
    stats.maxViolation = 0.0;
    for (const Certificate &c : certificates) {
        stats.gap += c.gap;
        stats.maxPixelGap = std::max(stats.maxPixelGap, c.gap);
        stats.maxViolation = std::max(stats.maxViolation, c.violation);
    }
}

void requireDeviceDouble(Executor &executor, const DykstraSettings &settings) {
    // Tier one places each chunk's event on any of the executor's devices: every one must do.
    for (size_t d = 0; d < executor.deviceCount(); ++d)
        if (settings.deviceDouble && !executor.device(d).caps().fp64)
            throw InputError("--precision: device '" + executor.device(d).caps().name + "' has no cl_khr_fp64");
}

}  // namespace dykstra_detail

using namespace dykstra_detail;

namespace {

using Clock = std::chrono::steady_clock;

void validateInputs(const std::vector<double> &x, const std::vector<double> &data, const KSet &set,
                    const DykstraSettings &settings) {
    set.validate();
    if (data.empty()) throw InputError("data: no pixels");
    if (x.size() != data.size() * set.labels * 3)
        throw InputError("input: " + std::to_string(x.size()) + " numbers do not make " + std::to_string(data.size()) +
                         " pixels of " + std::to_string(set.labels) + " labels x 3");
    if (!(std::isfinite(settings.tolerance) && settings.tolerance >= 0.0))
        throw InputError("--tolerance: must be a finite number >= 0");
    if (settings.maxSweeps < 1) throw InputError("--max-sweeps: must be at least 1");
    if (settings.sweepsPerPackage < 0) throw InputError("sweeps per package: must be >= 0");
    if (settings.sparseFirstCapacity < 1) throw InputError("--sparse-first-capacity: must be at least 1");
    if (settings.sparseGrowth < 2) throw InputError("--sparse-growth: must be at least 2");
    for (double value : x)
        if (!std::isfinite(value)) throw InputError("input: contains a NaN or infinite value");
    for (double value : data)
        if (!std::isfinite(value)) throw InputError("data: contains a NaN or infinite value");
}

PixelState zeroState(size_t labels) {
    PixelState state;
    state.x.assign(3 * labels, 0.0);
    state.parabola.assign(3 * labels, 0.0);
    state.range.assign(2 * (labels * (labels + 1) / 2), 0.0);
    return state;
}

ProjectionStatistics projectCpu(std::vector<double> &x, const std::vector<double> &data, const KSet &set,
                                const DykstraSettings &settings, DykstraState *warm) {
    const size_t pixels = data.size(), L = set.labels;
    ProjectionStatistics stats;
    stats.device = "host";
    stats.sweeps.assign(pixels, 0);
    stats.converged.assign(pixels, 0);
    std::vector<Certificate> certificates(pixels);
    const auto work = [&](size_t begin, size_t end) {
        PixelState state = zeroState(L);
        for (size_t pixel = begin; pixel < end; ++pixel) {
            double *xp = &x[pixel * 3 * L];
            const double threshold = pixelThreshold(xp, L, settings.tolerance);
            if (warm) {
                std::copy_n(&warm->parabola[pixel * 3 * L], 3 * L, state.parabola.begin());
                std::copy_n(&warm->range[pixel * 2 * set.rangeSets()], 2 * set.rangeSets(), state.range.begin());
                startFromIncrements(state, xp, L);
            } else {
                std::copy(xp, xp + 3 * L, state.x.begin());
                std::fill(state.parabola.begin(), state.parabola.end(), 0.0);
                std::fill(state.range.begin(), state.range.end(), 0.0);
            }
            int sweeps = 0;
            bool converged = false;
            while (sweeps < settings.maxSweeps) {
                const double change = sweepFast(state, data[pixel], set);
                ++sweeps;
                if (change <= threshold) {
                    converged = true;
                    break;
                }
            }
            stats.sweeps[pixel] = sweeps;
            stats.converged[pixel] = converged;
            certificates[pixel] = certificate(state, data[pixel], set);
            std::copy(state.x.begin(), state.x.end(), xp);
            if (warm) {
                std::copy(state.parabola.begin(), state.parabola.end(), &warm->parabola[pixel * 3 * L]);
                std::copy(state.range.begin(), state.range.end(), &warm->range[pixel * 2 * set.rangeSets()]);
            }
        }
    };
    const size_t threads = std::clamp<size_t>(std::thread::hardware_concurrency(), 1, std::max<size_t>(1, pixels));
    std::vector<std::thread> pool;
    for (size_t t = 1; t < threads; ++t) pool.emplace_back(work, pixels * t / threads, pixels * (t + 1) / threads);
    work(0, pixels / threads);
    for (std::thread &thread : pool) thread.join();
    finishCertificates(stats, certificates);
    return stats;
}

// Device layout: DykstraPackage in cl/dykstra_project.cl.
struct DykstraPackage {
    cl_uint pixel;
};
static_assert(sizeof(DykstraPackage) == 4);

/// One chunk's device buffers (`real`: float, or double with deviceDouble), laid out for the method.
struct DeviceChunk {
    Buffer x, parabola, range, shift, data, threshold, sweeps, converged;
    cl_uint pixels = 0;
};

struct DeviceProjector {
    /// fast: pixels per package (a warp; a multiple of 16 floats, so tiles own whole cache lines).
    static constexpr size_t kTilePixels = 32;
    static constexpr size_t kParallelGroup = kDykstraParallelGroup;
    Executor &executor;
    KSet set;
    DykstraSettings settings;
    bool carried = true;     ///< the O(L^2) sweep (fast) or the naive one (linear)
    bool parallel = false;   ///< a work-group per pixel, the range sets at once (parallel)
    bool pixelMinor = true;  ///< constraint-major / pixel-minor layout, else per-pixel blocks
    size_t realBytes = sizeof(float);
    Graph graph;
    Task task;
    DeviceContext *device = nullptr;  // the one that ran the current chunk
    DeviceChunk chunk;
    // The chunk's inputs in the method's layout, converted to `real`.
    std::vector<unsigned char> x, data, threshold, parabolaStart, rangeStart;

    DeviceProjector(Executor &executor, const KSet &set, const DykstraSettings &settings)
        : executor(executor), set(set), settings(settings), carried(settings.method == DykstraMethod::Fast),
          parallel(settings.method == DykstraMethod::Parallel),
          pixelMinor(carried && (settings.layout == DykstraLayout::PixelMinor ||
                                 (settings.layout == DykstraLayout::Auto &&
                                  executor.device(0).caps().type == DeviceType::Gpu))),
          realBytes(settings.deviceDouble ? sizeof(double) : sizeof(float)) {
        BuildOptions options;
        options.define("TF_DYKSTRA_PIXEL_MINOR", pixelMinor)
            .define("TF_DYKSTRA_CARRIED", carried)
            .define("TF_DYKSTRA_DOUBLE", settings.deviceDouble);
        if (parallel) options.define("TF_DYKSTRA_LABELS", set.labels).define("TF_DYKSTRA_GROUP", kParallelGroup);
        Procedure procedure("dykstra_project", std::string(cl_source::dykstra_project),
                            parallel  ? "dykstra_project_parallel"
                            : carried ? "dykstra_project_tiles"
                                      : "dykstra_project",
                            sizeof(DykstraPackage));
        if (parallel)
            procedure.workGroupPerPackage(kParallelGroup);
        else if (carried)
            procedure.workGroupPerPackage(kTilePixels);
        else
            procedure.workItemPerPackage();
        task = graph.add(std::move(procedure.buildOptions(options.str()).bind(
            [this](DeviceContext &context, KernelArgs &args) { bind(context, args); })));
    }

    size_t xIndex(size_t pixel, size_t k, size_t c, size_t pixels) const {
        return pixelMinor ? (k * 3 + c) * pixels + pixel : (pixel * set.labels + k) * 3 + c;
    }
    size_t rangeIndexOf(size_t pixel, size_t s, size_t c, size_t pixels) const {
        return pixelMinor ? (s * 2 + c) * pixels + pixel : (pixel * set.rangeSets() + s) * 2 + c;
    }

    void store(std::vector<unsigned char> &bytes, size_t index, double value) const {
        storeReal(bytes, realBytes, index, value);
    }
    double load(const std::vector<unsigned char> &bytes, size_t index) const { return loadReal(bytes, realBytes, index); }

    void bind(DeviceContext &context, KernelArgs &args) {
        device = &context;
        const size_t P = chunk.pixels, L = set.labels;
        const auto numbers = [&](const char *name, size_t count, size_t bytesEach, const void *init) {
            return context.createBuffer(std::string("dykstra ") + name, std::max<size_t>(count, 1) * bytesEach,
                                        CL_MEM_READ_WRITE, init);
        };
        std::vector<unsigned char> zeros(std::max(2 * set.rangeSets(), 3 * L) * P * realBytes, 0);
        chunk.x = numbers("x", 3 * L * P, realBytes, x.data());
        chunk.parabola = numbers("parabola increments", 3 * L * P, realBytes, parabolaStart.data());
        chunk.range = numbers("range increments", 2 * set.rangeSets() * P, realBytes, rangeStart.data());
        chunk.shift = numbers("row shifts", carried ? 2 * L * P : 1, realBytes, zeros.data());
        chunk.data = numbers("data", P, realBytes, data.data());
        chunk.threshold = numbers("thresholds", P, realBytes, threshold.data());
        chunk.sweeps = numbers("sweeps", P, sizeof(cl_uint), zeros.data());
        chunk.converged = numbers("converged", P, sizeof(cl_uint), zeros.data());
        args.add(chunk.x).add(chunk.parabola).add(chunk.range).add(chunk.shift).add(chunk.data).add(chunk.threshold);
        args.add(chunk.sweeps).add(chunk.converged);
        args.add(cl_uint(P)).add(cl_uint(L));
        if (realBytes == sizeof(float))
            args.add(cl_float(set.lambda)).add(cl_float(set.nu)).add(cl_float(set.alpha));
        else
            args.add(cl_double(set.lambda)).add(cl_double(set.nu)).add(cl_double(set.alpha));
        args.add(cl_uint(settings.maxSweeps)).add(cl_uint(settings.sweepsPerPackage));
    }

    /// Projects pixels [first, first + count) of `values` in place.
    void runChunk(std::vector<double> &values, const std::vector<double> &allData, size_t first, size_t count,
                  ProjectionStatistics &stats, std::vector<Certificate> &certificates, DykstraState *warm) {
        const size_t L = set.labels, P = count;
        chunk = DeviceChunk{};
        chunk.pixels = cl_uint(P);
        x.assign(3 * L * P * realBytes, 0);
        data.assign(P * realBytes, 0);
        threshold.assign(P * realBytes, 0);
        parabolaStart.assign(3 * L * P * realBytes, 0);
        rangeStart.assign(2 * set.rangeSets() * P * realBytes, 0);
        // parallel keeps unweighted increments on the device (x = x0 - sum_j w_j I_j).
        const double parabolaWeight = parallel ? 0.5 : 1.0;
        const double rangeWeight = parallel ? 0.5 / double(set.rangeSets()) : 1.0;
        PixelState start = zeroState(L);
        for (size_t pixel = 0; pixel < P; ++pixel) {
            const size_t global = first + pixel;
            const double *xp = &values[global * 3 * L];
            const double *xStart = xp;
            if (warm) {
                std::copy_n(&warm->parabola[global * 3 * L], 3 * L, start.parabola.begin());
                std::copy_n(&warm->range[global * 2 * set.rangeSets()], 2 * set.rangeSets(), start.range.begin());
                startFromIncrements(start, xp, L);
                xStart = start.x.data();
                for (size_t k = 0; k < L; ++k)
                    for (size_t c = 0; c < 3; ++c)
                        store(parabolaStart, xIndex(pixel, k, c, P), start.parabola[3 * k + c] / parabolaWeight);
                for (size_t s = 0; s < set.rangeSets(); ++s)
                    for (size_t c = 0; c < 2; ++c)
                        store(rangeStart, rangeIndexOf(pixel, s, c, P), start.range[2 * s + c] / rangeWeight);
            }
            for (size_t k = 0; k < L; ++k)
                for (size_t c = 0; c < 3; ++c) store(x, xIndex(pixel, k, c, P), xStart[3 * k + c]);
            store(data, pixel, allData[global]);
            store(threshold, pixel, pixelThreshold(xp, L, settings.tolerance));
        }
        // linear: a package per pixel; fast: a package per tile of kTilePixels pixels.
        const size_t step = carried && !parallel ? kTilePixels : 1;
        std::vector<DykstraPackage> packages((P + step - 1) / step);
        for (size_t i = 0; i < packages.size(); ++i) packages[i].pixel = cl_uint(i * step);
        Event event(graph, "project-k");
        event.add(task, packages).cost(double(P) * double(set.rangeSets()));
        device = nullptr;
        RunReport report = executor.run(event);
        if (report.outcome != RunOutcome::Drained)
            throw std::runtime_error("project-k: the dispatcher stopped early (" + report.describeOutcome() + ")");
        if (!device) throw std::runtime_error("project-k: the dispatcher ran no package");
        stats.dispatcher.append(report);
        stats.device = device->caps().name;
        stats.layout = pixelMinor ? "pixel-minor" : "pixel-major";
        ++stats.chunks;

        std::vector<unsigned char> xOut(3 * L * P * realBytes), parabolaOut(3 * L * P * realBytes),
            rangeOut(2 * set.rangeSets() * P * realBytes);
        std::vector<cl_uint> sweeps(P), converged(P);
        device->read(chunk.x, xOut.data(), xOut.size());
        device->read(chunk.parabola, parabolaOut.data(), parabolaOut.size());
        device->read(chunk.range, rangeOut.data(), rangeOut.size());
        device->read(chunk.sweeps, sweeps.data(), P * sizeof(cl_uint));
        device->read(chunk.converged, converged.data(), P * sizeof(cl_uint));
        chunk = DeviceChunk{};
        PixelState state = zeroState(L);
        // parallel: simultaneous Dykstra keeps x = x0 - sum_j w_j I_j, so the weighted increments
        // are the ones the certificate (x = x0 - sum of increments) takes.
        for (size_t pixel = 0; pixel < P; ++pixel) {
            for (size_t k = 0; k < L; ++k)
                for (size_t c = 0; c < 3; ++c) {
                    state.x[3 * k + c] = load(xOut, xIndex(pixel, k, c, P));
                    state.parabola[3 * k + c] = parabolaWeight * load(parabolaOut, xIndex(pixel, k, c, P));
                }
            for (size_t s = 0; s < set.rangeSets(); ++s)
                for (size_t c = 0; c < 2; ++c)
                    state.range[2 * s + c] = rangeWeight * load(rangeOut, rangeIndexOf(pixel, s, c, P));
            const size_t global = first + pixel;
            certificates[global] = certificate(state, allData[global], set);
            std::copy(state.x.begin(), state.x.end(), &values[global * 3 * L]);
            if (warm) {
                std::copy(state.parabola.begin(), state.parabola.end(), &warm->parabola[global * 3 * L]);
                std::copy(state.range.begin(), state.range.end(), &warm->range[global * 2 * set.rangeSets()]);
            }
            stats.sweeps[global] = int(sweeps[pixel]);
            stats.converged[global] = converged[pixel] != 0;
        }
    }

};

ProjectionStatistics projectDevice(std::vector<double> &x, const std::vector<double> &data, const KSet &set,
                                   const DykstraSettings &settings, Executor &executor, DykstraState *warm) {
    const size_t pixels = data.size();
    ProjectionStatistics stats;
    stats.sweeps.assign(pixels, 0);
    stats.converged.assign(pixels, 0);
    std::vector<Certificate> certificates(pixels);
    requireDeviceDouble(executor, settings);
    if (settings.method == DykstraMethod::Parallel) {
        const size_t needed = parallelLocalBytes(set, settings);
        for (size_t d = 0; d < executor.deviceCount(); ++d) {
            const DeviceCapabilities &caps = executor.device(d).caps();
            if (needed > caps.localMemBytes)
                throw InputError("labels: --method parallel at L = " + std::to_string(set.labels) + " needs " +
                                 std::to_string(needed) + " bytes of local memory per work-group, more than the " +
                                 std::to_string(caps.localMemBytes) + " of device '" + caps.name +
                                 "' (use --method fast)");
        }
    }
    DeviceProjector projector(executor, set, settings);

    // Chunks that fit every device: the largest buffer (range increments) under the allocation
    // limit, everything under half the global memory (queues, and PoCL's host-side copies).
    const double rangeBytesPerPixel = 2.0 * double(set.rangeSets()) * double(projector.realBytes);
    const double totalBytesPerPixel = double(deviceBytesPerPixel(set, settings));
    size_t chunkPixels = pixels;
    std::string smallest = executor.device(0).caps().name;
    for (size_t d = 0; d < executor.deviceCount(); ++d) {
        const DeviceCapabilities &caps = executor.device(d).caps();
        const size_t before = chunkPixels;
        if (caps.maxAllocBytes)
            chunkPixels = std::min(chunkPixels, size_t(double(caps.maxAllocBytes) / rangeBytesPerPixel));
        if (caps.globalMemBytes)
            chunkPixels = std::min(chunkPixels, size_t(0.5 * double(caps.globalMemBytes) / totalBytesPerPixel));
        if (chunkPixels < before) smallest = caps.name;
    }
    // The device indexes with 32-bit pixel counts.
    chunkPixels = std::min<size_t>(chunkPixels, size_t(1) << 30);
    if (settings.chunkPixels) chunkPixels = std::min(chunkPixels, settings.chunkPixels);
    if (chunkPixels == 0)
        throw InputError("labels: one pixel of L = " + std::to_string(set.labels) + " needs " +
                         std::to_string(size_t(totalBytesPerPixel)) + " bytes, more than device '" + smallest +
                         "' can hold");
    for (size_t first = 0; first < pixels; first += chunkPixels)
        projector.runChunk(x, data, first, std::min(chunkPixels, pixels - first), stats, certificates, warm);
    finishCertificates(stats, certificates);
    if (settings.method == DykstraMethod::Fast) stats.storage = to_string(DykstraStorage::Dense);
    stats.deviceBytes = size_t(totalBytesPerPixel) * chunkPixels;
    return stats;
}

}  // namespace

size_t deviceBytesPerPixel(const KSet &set, const DykstraSettings &settings, size_t localMemBytes) {
    if (settings.method == DykstraMethod::Cpu) return 0;
    if (settings.method == DykstraMethod::Fast && settings.storage == DykstraStorage::Sparse)
        return sparseBytesPerPixel(set, settings, sparseTierCapacities(set, settings).front(), localMemBytes);
    const size_t real = settings.deviceDouble ? sizeof(double) : sizeof(float);
    const size_t shifts = settings.method == DykstraMethod::Fast ? 2 * set.labels : 0;
    return real * (6 * set.labels + 2 * set.rangeSets() + shifts + 2) + 2 * sizeof(cl_uint);
}

size_t parallelLocalBytes(const KSet &set, const DykstraSettings &settings) {
    if (settings.method != DykstraMethod::Parallel) return 0;
    const size_t real = settings.deviceDouble ? sizeof(double) : sizeof(float);
    // The kernel's arrays: iterate and parabola step 3L each, the range sets' updates 2 each
    // (the L^2 term that caps L), the reduction's partial sums; the dispatcher's scratch 2 uints.
    return real * (6 * set.labels + 2 * set.rangeSets() + kDykstraParallelGroup) + 2 * sizeof(cl_uint);
}

ProjectionStatistics projectOntoK(std::vector<double> &x, const std::vector<double> &data, const KSet &set,
                                  const DykstraSettings &settings, Executor *executor, DykstraState *warmStart) {
    validateInputs(x, data, set, settings);
    if (warmStart && !warmStart->matches(data.size(), set.labels)) warmStart->reset(data.size(), set.labels);
    const Clock::time_point start = Clock::now();
    ProjectionStatistics stats;
    if (settings.method == DykstraMethod::Cpu) {
        stats = projectCpu(x, data, set, settings, warmStart);
    } else {
        if (!executor) throw InputError("--method: " + std::string(to_string(settings.method)) + " needs a device");
        if (settings.method == DykstraMethod::Fast && settings.storage == DykstraStorage::Sparse)
            stats = projectDeviceSparse(x, data, set, settings, *executor, warmStart);
        else
            stats = projectDevice(x, data, set, settings, *executor, warmStart);
    }
    stats.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    return stats;
}

std::string ProjectionStatistics::toJson() const {
    nlohmann::json sweepStats;
    std::vector<int> sorted = sweeps;
    std::sort(sorted.begin(), sorted.end());
    size_t unconverged = 0;
    for (uint8_t flag : converged) unconverged += flag ? 0 : 1;
    if (!sorted.empty()) {
        double sum = 0.0;
        for (int s : sorted) sum += s;
        const auto quantile = [&](double q) { return sorted[std::min(sorted.size() - 1, size_t(q * double(sorted.size())))]; };
        // Power-of-two bins: [1], [2, 3], [4, 7], ...
        std::map<int, size_t> bins;
        for (int s : sorted) {
            int bin = 1;
            while (bin * 2 <= s) bin *= 2;
            ++bins[bin];
        }
        nlohmann::json histogram = nlohmann::json::array();
        for (const auto &[low, count] : bins) histogram.push_back({{"from", low}, {"to", 2 * low - 1}, {"pixels", count}});
        sweepStats = {{"min", sorted.front()}, {"max", sorted.back()}, {"mean", sum / double(sorted.size())},
                      {"p50", quantile(0.5)}, {"p90", quantile(0.9)}, {"p99", quantile(0.99)},
                      {"histogram", histogram}};
    }
    nlohmann::json out = {
        {"pixels", sweeps.size()}, {"sweeps", sweepStats}, {"unconverged", unconverged},
        {"max_violation", maxViolation}, {"duality_gap", gap}, {"max_pixel_duality_gap", maxPixelGap},
        {"seconds", seconds}, {"device", device}, {"layout", layout}, {"chunks", chunks},
        {"device_bytes", deviceBytes},
    };
    if (!storage.empty()) out["storage"] = storage;
    if (!tiers.empty()) {
        nlohmann::json list = nlohmann::json::array();
        for (const SparseTierReport &tier : tiers)
            list.push_back({{"capacity", tier.capacity}, {"pixels", tier.pixels}, {"overflowed", tier.overflowed},
                            {"demoted", tier.demoted}, {"max_slots", tier.maxSlots}, {"bytes", tier.bytes}, {"bytes_per_pixel", tier.bytesPerPixel}});
        out["tiers"] = list;
        out["active_sets"] = activeSets;
    }
    if (chunks) out["dispatcher"] = nlohmann::json::parse(dispatcher.toJson());
    return out.dump(2);
}

}  // namespace tierflow
