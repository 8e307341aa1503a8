#include "host/mumford_shah/mumford_shah.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <barrier>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <limits>
#include <optional>
#include <thread>

#include "dispatcher/build_options.h"
#include "dispatcher/cl_error.h"
#include "dispatcher/executor.h"
#include "host/dykstra/dykstra.h"
#include "host/core/host_memory.h"
#include "host/core/input_error.h"
#include "host/mumford_shah/mumford_shah_grid.h"
#include "host/mumford_shah/mumford_shah_lagrange.h"
#include "tierflow/cl/dykstra_project.cl.h"
#include "tierflow/cl/mumford_shah.cl.h"

namespace tierflow {

namespace {

using Clock = std::chrono::steady_clock;

/// tau = sigma = 1 / sqrt(12): |D|^2 <= 4 + 4 + 4 for three unit forward differences.
const double kStep = 1.0 / std::sqrt(12.0);

std::string number(double value) {
    char text[32];
    std::snprintf(text, sizeof text, "%g", value);
    return text;
}

using namespace mumford_shah_detail;

// ---- cpu: double on the host -------------------------------------------------------------------

MumfordShahResult solveCpu(const ChannelImage &f, const Grid &grid, const MumfordShahParameters &parameters,
                           const MumfordShahSettings &settings) {
    const size_t L = grid.labels, P = grid.pixels;
    const KSet set = liftedKSet(parameters, grid.width, grid.height);
    const DykstraSettings projection = cpuProjectionSettings(settings);
    DykstraState state;

    MumfordShahResult result;
    result.device = "host";
    std::vector<double> v = liftedStart(grid, f), vbar = v, vNext(v.size());
    std::vector<double> psi(P * L * 3, 0.0), psiPrevious, x0, gradientBuffer;
    const double tau = kStep, sigma = kStep;
    for (int iteration = 1; iteration <= settings.maxIterations; ++iteration) {
        const bool measure = iteration % settings.residualInterval == 0 || iteration == settings.maxIterations;
        if (measure) psiPrevious = psi;
        gradient(grid, vbar, gradientBuffer);
        x0.resize(psi.size());
        for (size_t i = 0; i < psi.size(); ++i) x0[i] = psi[i] + sigma * gradientBuffer[i];
        const Clock::time_point projectionStart = Clock::now();
        ProjectionStatistics stats =
            projectOntoK(x0, f.values, set, projection, nullptr, settings.warmStart ? &state : nullptr);
        result.projectionSeconds += std::chrono::duration<double>(Clock::now() - projectionStart).count();
        for (int s : stats.sweeps) result.sweeps += uint64_t(s);
        psi.swap(x0);

        double primalSquares = 0.0;
        for (int y = 0; y < grid.height; ++y)
            for (int x = 0; x < grid.width; ++x) primalDescent(grid, psi, v, vNext, x, y, tau, primalSquares);
        // d = (psi^n - psi^{n+1}) / sigma - D (v^{n+1} - vbar^n), with the old vbar.
        if (measure) {
            std::vector<double> difference(v.size());
            for (size_t i = 0; i < v.size(); ++i) difference[i] = vNext[i] - vbar[i];
            gradient(grid, difference, gradientBuffer);
            double dualSquares = 0.0;
            for (size_t i = 0; i < psi.size(); ++i) {
                const double d = (psiPrevious[i] - psi[i]) / sigma - gradientBuffer[i];
                dualSquares += d * d;
            }
            result.residuals.push_back({iteration, rms(primalSquares, v.size()), rms(dualSquares, psi.size())});
        }
        overRelax(vbar, vNext, v);
        v.swap(vNext);
        result.iterations = iteration;
        if (measure && residualsReached(result.residuals.back(), settings.tolerance)) {
            result.converged = true;
            break;
        }
    }
    return finishSolve(grid, v, parameters, settings.recovery, result);
}

// ---- device: float32, every buffer resident ---------------------------------------------------

/// Work-items per work-group of the solver's kernels (the residual reductions' tree).
constexpr size_t kGroup = 64;

struct DeviceSolver {
    DeviceContext &device;
    const Grid &grid;
    bool pixelMinor;
    Kernel dual, primal, dualResidual;
    Buffer v, vbar, psi, psiPrevious, parabola, range, shift, data, fixedLabel, scratch, partials, sweeps;
    size_t groups = 0, globalSize = 0;

    DeviceSolver(DeviceContext &device, const Grid &grid, DykstraLayout layout)
        : device(device), grid(grid),
          pixelMinor(layout == DykstraLayout::PixelMinor ||
                     (layout == DykstraLayout::Auto && device.caps().type == DeviceType::Gpu)) {
        // dk_sweep and dk_project_parabola come from the projection's own file (one definition).
        const std::string source =
            std::string(cl_source::dykstra_project) + "\n" + std::string(cl_source::mumford_shah);
        const std::string options = BuildOptions()
                                        .define("TF_DYKSTRA_FUNCTIONS_ONLY", true)
                                        .define("TF_DYKSTRA_CARRIED", true)
                                        .define("TF_DYKSTRA_DOUBLE", false)
                                        .define("TF_DYKSTRA_PIXEL_MINOR", pixelMinor)
                                        .define("TF_MUMFORD_SHAH_GROUP", kGroup)
                                        .str();
        dual = device.programs().createKernel(source, options, "ms_dual");
        primal = device.programs().createKernel(source, options, "ms_primal");
        dualResidual = device.programs().createKernel(source, options, "ms_dual_residual");
        groups = (grid.pixels + kGroup - 1) / kGroup;
        globalSize = groups * kGroup;
    }

    size_t nodeIndex(size_t p, size_t k) const { return pixelMinor ? k * grid.pixels + p : p * grid.labels + k; }

    std::vector<ClEvent> pending;  ///< launches not yet added to kernelSeconds
    double kernelSeconds = 0.0;

    void launch(const Kernel &kernel) {
        const size_t local = kGroup;
        cl_event event = nullptr;
        TF_CHECK_CL(clEnqueueNDRangeKernel(device.queue(), kernel.get(), 1, nullptr, &globalSize, &local, 0, nullptr,
                                           device.caps().profiling ? &event : nullptr));
        if (event) pending.emplace_back(event);
    }

    /// Adds the finished launches' profiled durations (call after a blocking read).
    void collectKernelTimes() {
        for (const ClEvent &event : pending) {
            cl_ulong start = 0, end = 0;
            if (clGetEventProfilingInfo(event.get(), CL_PROFILING_COMMAND_START, sizeof start, &start, nullptr) ==
                    CL_SUCCESS &&
                clGetEventProfilingInfo(event.get(), CL_PROFILING_COMMAND_END, sizeof end, &end, nullptr) == CL_SUCCESS &&
                end > start)
                kernelSeconds += double(end - start) * 1e-9;
        }
        pending.clear();
    }

    double sumPartials() {
        std::vector<float> host(groups);
        device.read(partials, host.data(), groups * sizeof(float));
        double sum = 0.0;
        for (float value : host) sum += value;
        return sum;
    }
};

/// The device memory a solve may use: `limit`, else half the global memory (PoCL keeps
/// host-side copies, and drivers reserve some); 0 for no limit known.
double deviceBudget(const DeviceCapabilities &caps, size_t limit) {
    return limit ? double(limit) : 0.5 * double(caps.globalMemBytes);
}

/// Issue 14: the host's memory is checked before anything of the solve is allocated (after the
/// device's, whose refusal says more where both would refuse).
void requireHostMemory(const ChannelImage &f, const Grid &grid, const MumfordShahSettings &settings) {
    requireHostBytes(double(mumfordShahHostBytesPerPixel(grid.labels, settings.method)) * double(grid.pixels),
                     "image: " + std::to_string(f.width) + "x" + std::to_string(f.height) + " at " +
                         std::to_string(grid.labels) + " labels (--method " + std::string(to_string(settings.method)) +
                         ")",
                     settings.hostMemoryLimit);
}

/// The device limit a solve uses: the caller's, else (on a CPU device, whose memory is the host's)
/// half of what the host has left, so that bands keep a PoCL solve inside the host's memory.
size_t effectiveDeviceLimit(const DeviceCapabilities &caps, const MumfordShahSettings &settings) {
    if (settings.deviceMemoryLimit || caps.type != DeviceType::Cpu) return settings.deviceMemoryLimit;
    const size_t host = settings.hostMemoryLimit ? settings.hostMemoryLimit : availableHostBytes();
    return size_t(std::min(0.5 * double(host), 0.5 * double(caps.globalMemBytes)));
}

/// Whole rows of `width` pixels at `labels` that fit the device: the budget, the largest buffer
/// (the range increments) under the allocation limit, 32-bit work-item indices.
size_t rowsThatFit(const DeviceCapabilities &caps, size_t width, size_t labels, size_t limit) {
    const double budget = deviceBudget(caps, limit);
    double rows = 1e18;
    // Besides the per-pixel buffers, the residuals' partial sums: a float per work-group.
    const double perPixel = double(mumfordShahBytesPerPixel(labels)) + double(sizeof(float)) / double(kGroup);
    if (budget > 0.0) rows = std::min(rows, (budget - double(sizeof(float))) / (perPixel * double(width)));
    if (caps.maxAllocBytes)
        rows = std::min(rows, double(caps.maxAllocBytes) / (4.0 * double(labels) * double(labels + 1) * double(width)));
    rows = std::min(rows, double((size_t(1) << 32) - 1) / (3.0 * double(labels) * double(width)));
    return size_t(std::max(0.0, std::floor(rows)));
}

[[noreturn]] void refuseSize(const DeviceCapabilities &caps, const Grid &grid, size_t limit) {
    const double perPixel = double(mumfordShahBytesPerPixel(grid.labels));
    throw InputError("image: " + std::to_string(grid.width) + "x" + std::to_string(grid.height) + " at " +
                     std::to_string(grid.labels) + " labels needs " + number(perPixel * double(grid.pixels) / (1 << 20)) +
                     " MiB (" + std::to_string(size_t(perPixel)) + " bytes per pixel) on device '" + caps.name +
                     "', more than its " + number(deviceBudget(caps, limit) / (1 << 20)) +
                     " MiB budget even in bands; use fewer --labels or a smaller image");
}

/// A band's halo rows on the device (MumfordShahBandExchange): its first and last own rows of a
/// field of `rowLength` floats per image row are read back, exchanged, and the neighbours' rows
/// written into the halo rows. Rows are contiguous: the band solve runs pixel-major.
void exchangeHaloRows(DeviceContext &device, const Buffer &field, size_t rowLength, size_t rows,
                      const MumfordShahBandExchange &band) {
    const size_t rowBytes = rowLength * sizeof(float);
    const size_t firstOwn = band.above ? 1 : 0, lastOwn = rows - 1 - (band.below ? 1 : 0);
    std::vector<float> row(rowLength);
    // [halo above] first own [last own] [halo below], as Ranks::exchangeHalos takes a band.
    std::vector<double> edges(band.above ? rowLength : 0);
    for (size_t own : {firstOwn, lastOwn}) {
        if (own == lastOwn && lastOwn == firstOwn && edges.size() > (band.above ? rowLength : 0)) break;  // one own row
        device.read(field, row.data(), rowBytes, own * rowBytes);
        edges.insert(edges.end(), row.begin(), row.end());
    }
    if (band.below) edges.resize(edges.size() + rowLength);
    band.exchange(edges, rowLength);
    if (band.above) {
        std::copy(edges.begin(), edges.begin() + std::ptrdiff_t(rowLength), row.begin());
        device.write(field, row.data(), rowBytes, 0);
    }
    if (band.below) {
        std::copy(edges.end() - std::ptrdiff_t(rowLength), edges.end(), row.begin());
        device.write(field, row.data(), rowBytes, (rows - 1) * rowBytes);
    }
}

// About 130 lines: one solve's buffers, kernel arguments and iteration, which share them all;
// a band with halo exchange (`band`) adds its exchanges between the iteration's launches.
MumfordShahResult solveDevice(const ChannelImage &f, const Grid &grid, const MumfordShahParameters &parameters,
                              const MumfordShahSettings &settings, Executor &executor, size_t deviceIndex = 0,
                              const MumfordShahBandExchange *band = nullptr) {
    DeviceContext &device = executor.device(deviceIndex);
    const size_t limit = effectiveDeviceLimit(device.caps(), settings);
    if (rowsThatFit(device.caps(), size_t(grid.width), grid.labels, limit) < size_t(grid.height))
        refuseSize(device.caps(), grid, limit);
    const size_t L = grid.labels, P = grid.pixels, W = size_t(grid.width);
    // A band takes the operator's scale and the residuals' normalisation from the whole image.
    const int imageWidth = band ? band->imageWidth : grid.width, imageHeight = band ? band->imageHeight : grid.height;
    const size_t imagePixels = size_t(imageWidth) * size_t(imageHeight);
    const LiftedParameters lifted = liftedParameters(parameters, imageWidth, imageHeight);
    const cl_uint ownBegin = cl_uint(band && band->above ? W : 0), ownEnd = cl_uint(P - (band && band->below ? W : 0));
    DeviceSolver solver(device, grid, band ? DykstraLayout::PixelMajor : settings.layout);
    const size_t before = device.allocatedBytes();

    std::vector<double> start = liftedStart(grid, f);
    std::vector<float> vHost(P * L);
    for (size_t p = 0; p < P; ++p)
        for (size_t k = 0; k < L; ++k) vHost[solver.nodeIndex(p, k)] = float(start[p * L + k]);
    std::vector<float> dataHost(f.values.begin(), f.values.end());
    const size_t rangeSets = L * (L + 1) / 2;
    const auto zeros = [&](const char *name, size_t count) {
        Buffer buffer = device.createBuffer(std::string("mumford-shah ") + name, count * sizeof(float));
        const float zero = 0.0f;
        device.fill(buffer, &zero, sizeof zero, 0, count * sizeof(float));
        return buffer;
    };
    solver.v = device.createBuffer("mumford-shah v", P * L * sizeof(float), CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR,
                                   vHost.data());
    solver.vbar = device.createBuffer("mumford-shah vbar", P * L * sizeof(float),
                                      CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, vHost.data());
    solver.psi = zeros("psi", 3 * L * P);
    solver.psiPrevious = zeros("previous psi", 3 * L * P);
    solver.parabola = zeros("parabola increments", 3 * L * P);
    solver.range = zeros("range increments", 2 * rangeSets * P);
    solver.shift = zeros("row shifts", 2 * L * P);
    solver.scratch = zeros("residual scratch", L * P);
    solver.partials = zeros("residual partials", solver.groups);
    solver.data = device.createBuffer("mumford-shah data", P * sizeof(float), CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                      dataHost.data());
    solver.fixedLabel = device.createBuffer("mumford-shah fixed labels", P * sizeof(cl_int),
                                            CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                            const_cast<int *>(grid.fixedLabel.data()));
    std::vector<cl_uint> sweepZeros(P, 0);
    solver.sweeps = device.createBuffer("mumford-shah sweeps", P * sizeof(cl_uint),
                                        CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, sweepZeros.data());

    const cl_uint width = cl_uint(grid.width), height = cl_uint(grid.height), pixels = cl_uint(P),
                  labels = cl_uint(L);
    const cl_float step = cl_float(kStep);
    const cl_float tolerance2 = cl_float(settings.projectionTolerance * settings.projectionTolerance);
    KernelArgs(solver.dual.get())
        .add(solver.vbar).add(solver.psi).add(solver.psiPrevious).add(solver.parabola).add(solver.range)
        .add(solver.shift).add(solver.data).add(solver.sweeps)
        .add(width).add(height).add(pixels).add(labels)
        .add(cl_float(lifted.lambdaK)).add(cl_float(lifted.nuK)).add(cl_float(lifted.alphaK)).add(step)
        .add(cl_uint(settings.sweepsPerIteration)).add(tolerance2).add(cl_uint(settings.warmStart ? 1 : 0));
    KernelArgs(solver.primal.get())
        .add(solver.v).add(solver.vbar).add(solver.psi).add(solver.fixedLabel).add(solver.scratch)
        .add(solver.partials).add(width).add(height).add(pixels).add(labels).add(step).add(cl_uint(0))
        .add(ownBegin).add(ownEnd);
    KernelArgs(solver.dualResidual.get())
        .add(solver.psi).add(solver.psiPrevious).add(solver.scratch).add(solver.partials)
        .add(width).add(height).add(pixels).add(labels).add(step).add(ownBegin).add(ownEnd);
    const cl_uint dualSaveIndex = 19, primalMeasureIndex = 11;

    MumfordShahResult result;
    result.device = device.caps().name;
    result.deviceBytes = device.allocatedBytes() - before;
    for (int iteration = 1; iteration <= settings.maxIterations; ++iteration) {
        const bool measure = iteration % settings.residualInterval == 0 || iteration == settings.maxIterations;
        const cl_uint flag = measure ? 1 : 0;
        // A band's halos where the stencils cross its edges, as the cpu bands exchange them
        // (host/mpi/mpi_mumford_shah.h): vbar before the dual step, psi after it, w before the
        // dual residual.
        if (band) exchangeHaloRows(device, solver.vbar, W * L, size_t(grid.height), *band);
        KernelArgs(solver.dual.get(), dualSaveIndex).add(flag);
        solver.launch(solver.dual);
        if (band) exchangeHaloRows(device, solver.psi, W * L * 3, size_t(grid.height), *band);
        KernelArgs(solver.primal.get(), primalMeasureIndex).add(flag);
        solver.launch(solver.primal);
        result.iterations = iteration;
        if (!measure) continue;
        // The only readbacks: a float per work-group, twice per measured iteration.
        double primalSquares = solver.sumPartials();
        if (band) exchangeHaloRows(device, solver.scratch, W * L, size_t(grid.height), *band);
        solver.launch(solver.dualResidual);
        double dualSquares = solver.sumPartials();
        if (band) primalSquares = band->sum(primalSquares), dualSquares = band->sum(dualSquares);
        solver.collectKernelTimes();
        result.residuals.push_back({iteration, rms(primalSquares, imagePixels * L), rms(dualSquares, imagePixels * L * 3)});
        if (residualsReached(result.residuals.back(), settings.tolerance)) {
            result.converged = true;
            break;
        }
    }
    device.read(solver.v, vHost.data(), vHost.size() * sizeof(float));
    std::vector<cl_uint> sweeps(P);
    device.read(solver.sweeps, sweeps.data(), P * sizeof(cl_uint));
    for (size_t p = ownBegin; p < ownEnd; ++p) result.sweeps += sweeps[p];
    solver.collectKernelTimes();
    result.kernelSeconds = solver.kernelSeconds;
    if (band) {
        // The band's own rows; the caller joins the bands and recovers u from the whole.
        result.lifted.resize((ownEnd - ownBegin) * L);
        for (size_t p = ownBegin; p < ownEnd; ++p)
            for (size_t k = 0; k < L; ++k) result.lifted[(p - ownBegin) * L + k] = vHost[solver.nodeIndex(p, k)];
        return result;
    }
    result.lifted.resize(P * L);
    for (size_t p = 0; p < P; ++p)
        for (size_t k = 0; k < L; ++k) result.lifted[p * L + k] = vHost[solver.nodeIndex(p, k)];
    recover(grid, result.lifted, jumpThreshold(parameters, grid.width, grid.height), settings.recovery, result);
    return result;
}

/// The image in horizontal bands of whole rows, each extended by settings.tileOverlap rows on
/// both sides (solved, then dropped), with the whole image's pixel spacing: for an image too large
/// for the device (bands that fit, one after another), or split over the executor's devices (as
/// many bands as devices at least, band i on device i mod n, the devices in parallel threads).
/// The bands' lifted v are joined and u and the jump set recovered from the whole. Bands are
/// independent problems: the result matches the whole image's where the overlap is wider than
/// the solution's reach (tests/test_mumford_shah.cpp), and it does not depend on the devices.
MumfordShahResult solveDeviceInBands(const ChannelImage &f, const Grid &grid, const MumfordShahParameters &parameters,
                                     const MumfordShahSettings &settings, Executor &executor,
                                     const std::vector<double> &fixedValues) {
    const size_t devices = executor.deviceCount();
    size_t fit = size_t(grid.height) + 2 * size_t(std::max(0, settings.tileOverlap));
    for (size_t d = 0; d < devices; ++d)
        fit = std::min(fit, rowsThatFit(executor.device(d).caps(), size_t(grid.width), grid.labels,
                                        effectiveDeviceLimit(executor.device(d).caps(), settings)));
    const size_t overlap = size_t(std::max(0, settings.tileOverlap));
    if (fit <= 2 * overlap)
        refuseSize(executor.device(0).caps(), grid, effectiveDeviceLimit(executor.device(0).caps(), settings));
    requireHostMemory(f, grid, settings);
    const size_t W = size_t(grid.width), H = size_t(grid.height), L = grid.labels;
    size_t interior = fit - 2 * overlap;
    if (devices > 1 && settings.splitAcrossDevices) interior = std::min(interior, (H + devices - 1) / devices);
    MumfordShahParameters bandParameters = parameters;
    bandParameters.pixelSpacing = liftedParameters(parameters, grid.width, grid.height).h;
    struct Band {
        size_t first, last, low, high;
        MumfordShahResult part;
        std::exception_ptr failure;
    };
    std::vector<Band> bands;
    for (size_t first = 0; first < H; first += interior) {
        const size_t last = std::min(H, first + interior);
        bands.push_back({first, last, first > overlap ? first - overlap : 0, std::min(H, last + overlap), {}, nullptr});
    }
    const auto solveBand = [&](Band &band, size_t device) {
        try {
            ChannelImage image{grid.width, int(band.high - band.low),
                               std::vector<double>(f.values.begin() + band.low * W, f.values.begin() + band.high * W)};
            std::vector<double> bandFixed;
            if (!fixedValues.empty())
                bandFixed.assign(fixedValues.begin() + band.low * W, fixedValues.begin() + band.high * W);
            const Grid bandGrid = makeGrid(image, L, bandFixed);
            band.part = solveDevice(image, bandGrid, bandParameters, settings, executor, device);
        } catch (...) {
            band.failure = std::current_exception();
        }
    };
    const size_t workers = settings.splitAcrossDevices ? std::min(devices, bands.size()) : 1;
    std::vector<std::thread> threads;
    for (size_t worker = 0; worker < workers; ++worker)
        threads.emplace_back([&, worker] {
            for (size_t b = worker; b < bands.size(); b += workers) solveBand(bands[b], worker);
        });
    for (std::thread &thread : threads) thread.join();

    MumfordShahResult result;
    result.lifted.assign(grid.pixels * L, 0.0);
    result.converged = true;
    std::vector<std::string> names;
    for (Band &band : bands) {
        if (band.failure) std::rethrow_exception(band.failure);
        const MumfordShahResult &part = band.part;
        std::copy(part.lifted.begin() + (band.first - band.low) * W * L,
                  part.lifted.begin() + (band.last - band.low) * W * L, result.lifted.begin() + band.first * W * L);
        result.iterations = std::max(result.iterations, part.iterations);
        result.converged = result.converged && part.converged;
        result.residuals.insert(result.residuals.end(), part.residuals.begin(), part.residuals.end());
        result.sweeps += part.sweeps;
        result.kernelSeconds += part.kernelSeconds;
        result.deviceBytes = std::max(result.deviceBytes, part.deviceBytes);
        if (std::find(names.begin(), names.end(), part.device) == names.end()) names.push_back(part.device);
        ++result.tiles;
    }
    for (const std::string &name : names) result.device += (result.device.empty() ? "" : ", ") + name;
    result.devices = workers;
    recover(grid, result.lifted, jumpThreshold(parameters, grid.width, grid.height), settings.recovery, result);
    return result;
}

/// The halo exchange between the bands of one process's devices, each band solved in a thread
/// of its own (solveDeviceWithHalos): the same exchanges as between MPI ranks
/// (MumfordShahBandExchange), through shared slots and a barrier instead of messages. With an
/// `outer` exchange (the process is itself a band of a larger image, one MPI rank of several)
/// the first band's thread also trades the process's first and last own rows with the
/// neighbouring processes and adds the sums over them; it is the caller's thread, so MPI is
/// called from one thread only.
class BandHalos {
  public:
    BandHalos(size_t bands, const MumfordShahBandExchange *outer, bool outerOneOwnRow)
        : barrier_(std::ptrdiff_t(bands)), first_(bands), last_(bands), sums_(bands), outer_(outer),
          outerOneOwnRow_(outerOneOwnRow) {}

    MumfordShahBandExchange link(size_t band, size_t bands, int imageWidth, int imageHeight) {
        MumfordShahBandExchange exchange;
        exchange.above = band > 0 || (outer_ && outer_->above);
        exchange.below = band + 1 < bands || (outer_ && outer_->below);
        exchange.imageWidth = imageWidth;
        exchange.imageHeight = imageHeight;
        exchange.exchange = [this, band, bands, above = exchange.above, below = exchange.below](
                                std::vector<double> &edges, size_t rowLength) {
            const auto row = [&](size_t index) { return edges.begin() + std::ptrdiff_t(index * rowLength); };
            const size_t rows = edges.size() / rowLength;
            first_[band].assign(row(above ? 1 : 0), row(above ? 2 : 1));
            last_[band].assign(row(rows - (below ? 2 : 1)), row(rows - (below ? 1 : 0)));
            barrier_.arrive_and_wait();
            if (outer_) {
                if (band == 0) exchangeOuter(bands, rowLength);
                barrier_.arrive_and_wait();  // the outer halos are in before anyone copies them
            }
            if (band > 0)
                std::copy(last_[band - 1].begin(), last_[band - 1].end(), row(0));
            else if (above)
                std::copy(outerAbove_.begin(), outerAbove_.end(), row(0));
            if (band + 1 < bands)
                std::copy(first_[band + 1].begin(), first_[band + 1].end(), row(rows - 1));
            else if (below)
                std::copy(outerBelow_.begin(), outerBelow_.end(), row(rows - 1));
            barrier_.arrive_and_wait();  // the slots are read before anyone writes them again
        };
        exchange.sum = [this, band](double value) {
            sums_[band] = value;
            barrier_.arrive_and_wait();
            if (band == 0) {
                double total = 0.0;
                for (double part : sums_) total += part;  // in band order
                total_ = outer_ ? outer_->sum(total) : total;
            }
            barrier_.arrive_and_wait();
            return total_;  // written again only after the next sum's first barrier
        };
        return exchange;
    }
    /// A band that failed leaves the exchanges, so that the others finish instead of waiting.
    void leave() { barrier_.arrive_and_drop(); }

  private:
    /// The process's first own row (band 0's) and last (the last band's) to the neighbouring
    /// processes, in MumfordShahBandExchange's layout; their rows come back as outerAbove_ and
    /// outerBelow_.
    void exchangeOuter(size_t bands, size_t rowLength) {
        std::vector<double> edges(outer_->above ? rowLength : 0);
        edges.insert(edges.end(), first_[0].begin(), first_[0].end());
        if (!outerOneOwnRow_) edges.insert(edges.end(), last_[bands - 1].begin(), last_[bands - 1].end());
        if (outer_->below) edges.resize(edges.size() + rowLength);
        outer_->exchange(edges, rowLength);
        if (outer_->above) outerAbove_.assign(edges.begin(), edges.begin() + std::ptrdiff_t(rowLength));
        if (outer_->below) outerBelow_.assign(edges.end() - std::ptrdiff_t(rowLength), edges.end());
    }

    std::barrier<> barrier_;
    std::vector<std::vector<double>> first_, last_;
    std::vector<double> sums_;
    double total_ = 0.0;
    const MumfordShahBandExchange *outer_;
    bool outerOneOwnRow_;
    std::vector<double> outerAbove_, outerBelow_;
};

/// The image split over the executor's devices in bands of whole rows, one per device, each with
/// one halo row of its neighbours exchanged every iteration (BandHalos), so that u is the
/// single-domain device solve's (within float rounding of the residuals' sums), unlike overlapping
/// bands solved apart. Empty when a band with its halos does not fit its device.
/// With `outer`, `f` is one band of a larger image (MumfordShahBandExchange: its halo rows
/// included) and the result holds the lifted v of its own rows only, as solveDevice's band
/// result does: the caller joins the bands and recovers u.
std::optional<MumfordShahResult> solveDeviceWithHalos(const ChannelImage &f, const Grid &grid,
                                                      const MumfordShahParameters &parameters,
                                                      const MumfordShahSettings &settings, Executor &executor,
                                                      const std::vector<double> &fixedValues,
                                                      const MumfordShahBandExchange *outer = nullptr) {
    const size_t H = size_t(grid.height), W = size_t(grid.width), L = grid.labels;
    // Own rows [ownFirst, ownFirst + own) of f's rows; the rest are the outer halos.
    const size_t ownFirst = outer && outer->above ? 1 : 0, own = H - ownFirst - (outer && outer->below ? 1 : 0);
    const size_t bands = std::min(executor.deviceCount(), own);
    const auto hasAbove = [&](size_t b) { return b > 0 || (outer && outer->above); };
    const auto hasBelow = [&](size_t b) { return b + 1 < bands || (outer && outer->below); };
    const auto storedLow = [&](size_t b) { return ownFirst + own * b / bands - (hasAbove(b) ? 1 : 0); };
    const auto storedHigh = [&](size_t b) { return ownFirst + own * (b + 1) / bands + (hasBelow(b) ? 1 : 0); };
    for (size_t b = 0; b < bands; ++b) {
        const DeviceCapabilities &caps = executor.device(b).caps();
        if (rowsThatFit(caps, W, L, effectiveDeviceLimit(caps, settings)) < storedHigh(b) - storedLow(b)) return std::nullopt;
    }
    requireHostMemory(f, grid, settings);
    const int imageWidth = outer ? outer->imageWidth : grid.width, imageHeight = outer ? outer->imageHeight : grid.height;
    BandHalos halos(bands, outer, own == 1);
    std::vector<MumfordShahResult> parts(bands);
    std::vector<std::exception_ptr> failures(bands);
    const auto solveBand = [&](size_t b) {
        try {
            const size_t low = storedLow(b), high = storedHigh(b);
            ChannelImage image{grid.width, int(high - low),
                               std::vector<double>(f.values.begin() + std::ptrdiff_t(low * W),
                                                   f.values.begin() + std::ptrdiff_t(high * W))};
            std::vector<double> bandFixed;
            if (!fixedValues.empty())
                bandFixed.assign(fixedValues.begin() + std::ptrdiff_t(low * W), fixedValues.begin() + std::ptrdiff_t(high * W));
            const MumfordShahBandExchange link = halos.link(b, bands, imageWidth, imageHeight);
            parts[b] = solveDevice(image, makeGrid(image, L, bandFixed), parameters, settings, executor, b, &link);
        } catch (...) {
            failures[b] = std::current_exception();
            halos.leave();
        }
    };
    // Band 0 on this thread: with an outer exchange it is the one that calls MPI.
    std::vector<std::thread> threads;
    for (size_t b = 1; b < bands; ++b) threads.emplace_back(solveBand, b);
    solveBand(0);
    for (std::thread &thread : threads) thread.join();
    for (const std::exception_ptr &failure : failures)
        if (failure) std::rethrow_exception(failure);
    MumfordShahResult result;
    std::vector<std::string> names;
    for (const MumfordShahResult &part : parts) {
        result.lifted.insert(result.lifted.end(), part.lifted.begin(), part.lifted.end());
        result.sweeps += part.sweeps;
        result.kernelSeconds += part.kernelSeconds;
        result.deviceBytes = std::max(result.deviceBytes, part.deviceBytes);
        if (std::find(names.begin(), names.end(), part.device) == names.end()) names.push_back(part.device);
    }
    // Every band ran the same iterations and holds the whole image's residuals.
    result.iterations = parts.front().iterations;
    result.converged = parts.front().converged;
    result.residuals = parts.front().residuals;
    for (const std::string &name : names) result.device += (result.device.empty() ? "" : ", ") + name;
    result.tiles = bands;
    result.devices = bands;
    if (!outer) recover(grid, result.lifted, jumpThreshold(parameters, grid.width, grid.height), settings.recovery, result);
    return result;
}

}  // namespace

std::string_view to_string(MumfordShahMethod method) {
    switch (method) {
    case MumfordShahMethod::Cpu: return "cpu";
    case MumfordShahMethod::Device: return "device";
    case MumfordShahMethod::Lagrange: return "lagrange";
    }
    return "unknown";
}

MumfordShahMethod parseMumfordShahMethod(std::string_view name, std::string_view option) {
    for (MumfordShahMethod method : {MumfordShahMethod::Cpu, MumfordShahMethod::Device, MumfordShahMethod::Lagrange})
        if (name == to_string(method)) return method;
    throw InputError(std::string(option) + ": unknown method '" + std::string(name) + "' (use cpu, device or lagrange)");
}

void MumfordShahParameters::validate() const {
    const auto positive = [](double value, const char *name) {
        if (!(std::isfinite(value) && value > 0.0))
            throw InputError(std::string(name) + ": must be a positive finite number, got " + number(value));
    };
    positive(lambda, "--lambda");
    positive(alpha, "--alpha");
    positive(nu, "--nu");
    if (labels < 2 || labels > 1024)
        throw InputError("--labels: must be in [2, 1024], got " + std::to_string(labels));
    if (!(std::isfinite(pixelSpacing) && pixelSpacing >= 0.0))
        throw InputError("--pixel-spacing: must be a finite number >= 0 (0: 1 / max(width, height)), got " +
                         number(pixelSpacing));
}

LiftedParameters liftedParameters(const MumfordShahParameters &parameters, int width, int height) {
    LiftedParameters out;
    out.h = parameters.pixelSpacing > 0.0 ? parameters.pixelSpacing : 1.0 / double(std::max(1, std::max(width, height)));
    const double L = double(parameters.labels);
    out.lambdaK = parameters.lambda * out.h;
    out.alphaK = parameters.alpha / (L * L * out.h);
    out.nuK = parameters.nu;
    return out;
}

double jumpThreshold(const MumfordShahParameters &parameters, int width, int height) {
    const double h = liftedParameters(parameters, width, height).h;
    return std::max(std::sqrt(parameters.nu * h / parameters.alpha), 1.0 / double(parameters.labels));
}

size_t mumfordShahHostBytesPerPixel(size_t labels, MumfordShahMethod method) {
    const size_t L = labels;
    if (method == MumfordShahMethod::Device) return sizeof(double) * (2 * L + 4) + sizeof(float) * 9 * L;
    return sizeof(double) * (3 * L + 12 * L + 3 * L + L * (L + 1) + L + 4);
}

size_t mumfordShahBytesPerPixel(size_t labels) {
    const size_t L = labels;
    return sizeof(float) * (3 * L + 3 * L + 3 * L + L * (L + 1) + 2 * L + L + L + L + 1) + 2 * sizeof(cl_uint);
}

MumfordShahResult solveMumfordShah(const ChannelImage &f, const MumfordShahParameters &parameters,
                                   const MumfordShahSettings &settings, Executor *executor,
                                   const std::vector<double> &fixedValues) {
    parameters.validate();
    if (f.width < 1 || f.height < 1 || f.values.size() != size_t(f.width) * size_t(f.height))
        throw InputError("image: empty or inconsistent (" + std::to_string(f.width) + "x" + std::to_string(f.height) +
                         ", " + std::to_string(f.values.size()) + " values)");
    for (double value : f.values)
        if (!std::isfinite(value)) throw InputError("image: contains a NaN or infinite value");
    if (!fixedValues.empty() && fixedValues.size() != f.values.size())
        throw InputError("fixed values: " + std::to_string(fixedValues.size()) + " for " +
                         std::to_string(f.values.size()) + " pixels");
    if (settings.maxIterations < 1) throw InputError("--iterations: must be at least 1");
    if (!(std::isfinite(settings.tolerance) && settings.tolerance >= 0.0))
        throw InputError("--tolerance: must be a finite number >= 0");
    if (settings.residualInterval < 1) throw InputError("--residual-interval: must be at least 1");
    if (settings.sweepsPerIteration < 1) throw InputError("--sweeps: must be at least 1");
    if (settings.tileOverlap > 4096) throw InputError("--overlap: must be at most 4096");
    const Grid grid = makeGrid(f, parameters.labels, fixedValues);
    const Clock::time_point start = Clock::now();
    MumfordShahResult result;
    if (settings.method == MumfordShahMethod::Cpu) {
        requireHostMemory(f, grid, settings);
        result = solveCpu(f, grid, parameters, settings);
    } else if (settings.method == MumfordShahMethod::Lagrange) {
        requireHostMemory(f, grid, settings);
        result = solveLagrange(f, grid, parameters, settings);
    } else {
        if (!executor) throw InputError("--method: device needs a device");
        const DeviceCapabilities &caps = executor->device(0).caps();
        const bool split = settings.splitAcrossDevices && executor->deviceCount() > 1 && f.height > 1;
        const size_t limit = effectiveDeviceLimit(caps, settings);
        if (!split && rowsThatFit(caps, size_t(f.width), grid.labels, limit) >= size_t(f.height)) {
            requireHostMemory(f, grid, settings);
            result = solveDevice(f, grid, parameters, settings, *executor);
        }
        else if (std::optional<MumfordShahResult> banded;
                 split && (banded = solveDeviceWithHalos(f, grid, parameters, settings, *executor, fixedValues)))
            result = std::move(*banded);
        else if (split && settings.tileOverlap < 0)
            throw InputError("--overlap: splitting over devices needs an overlap >= 0 where a band with halos does "
                             "not fit a device");
        else if (settings.tileOverlap >= 0)
            result = solveDeviceInBands(f, grid, parameters, settings, *executor, fixedValues);
        else
            refuseSize(caps, grid, limit);
    }
    result.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    return result;
}

MumfordShahResult solveMumfordShahDeviceBand(const ChannelImage &f, const MumfordShahParameters &parameters,
                                             const MumfordShahSettings &settings, Executor &executor,
                                             const MumfordShahBandExchange &band) {
    parameters.validate();
    const int own = f.height - (band.above ? 1 : 0) - (band.below ? 1 : 0);
    if (f.width < 1 || own < 1 || f.values.size() != size_t(f.width) * size_t(f.height))
        throw InputError("mumford-shah band: " + std::to_string(f.width) + "x" + std::to_string(f.height) +
                         " with its halos holds no own row");
    const Grid grid = makeGrid(f, parameters.labels, {});
    requireHostMemory(f, grid, settings);
    const Clock::time_point start = Clock::now();
    // Several devices: the band in bands of its own, one per device, the outer halos traded by
    // the first (solveDeviceWithHalos); one device, or bands that do not fit: the whole band on
    // the first device.
    std::optional<MumfordShahResult> split;
    if (settings.splitAcrossDevices && executor.deviceCount() > 1 && own > 1)
        split = solveDeviceWithHalos(f, grid, parameters, settings, executor, {}, &band);
    MumfordShahResult result = split ? std::move(*split) : solveDevice(f, grid, parameters, settings, executor, 0, &band);
    result.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    return result;
}

std::string MumfordShahResult::toJson() const {
    nlohmann::json samples = nlohmann::json::array();
    for (const ResidualSample &sample : residuals)
        samples.push_back({{"iteration", sample.iteration}, {"primal", sample.primal}, {"dual", sample.dual}});
    size_t edgePixels = 0;
    for (uint8_t edge : edges) edgePixels += edge;
    nlohmann::json out = {
        {"iterations", iterations},
        {"converged", converged},
        {"seconds", seconds},
        {"projection_seconds", projectionSeconds},
        {"kernel_seconds", kernelSeconds},
        {"dykstra_sweeps", sweeps},
        {"device", device},
        {"device_bytes", deviceBytes},
        {"bands", tiles},
        {"devices", devices},
        {"edge_pixels", edgePixels},
        {"residuals", samples},
    };
    return out.dump(2);
}

}  // namespace tierflow
