#include "host/pbvr/pbvr.h"
#include "host/core/parallel_for.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <mutex>
#include <stdexcept>
#include <string>

#include "dispatcher/build_options.h"
#include "dispatcher/device_context.h"
#include "dispatcher/event.h"
#include "dispatcher/graph.h"
#include "host/core/device_image.h"
#include "host/core/input_error.h"
#include "host/io/image_io.h"
#include "host/pbvr/pbvr_count_scan.h"
#include "host/pbvr/pbvr_rng.h"
#include "host/core/cl_vector.h"
#include "tierflow/cl/philox.cl.h"
#include "tierflow/cl/pbvr.cl.h"
#include "tierflow/cl/pbvr_counts.cl.h"
#include "tierflow/cl/pbvr_superimpose.cl.h"

namespace tierflow {

std::string_view to_string(PbvrRegrouping regrouping) {
    switch (regrouping) {
    case PbvrRegrouping::Off:
        return "off";
    case PbvrRegrouping::Chunks:
        return "chunks";
    case PbvrRegrouping::Flat:
        return "flat";
    }
    return "unknown";
}

std::string_view to_string(PbvrGeneration generation) {
    return generation == PbvrGeneration::Rejection ? "rejection" : "transformed";
}

std::string_view to_string(PbvrClassification classification) {
    switch (classification) {
    case PbvrClassification::Post:
        return "post";
    case PbvrClassification::Pre:
        return "pre";
    case PbvrClassification::Late:
        return "late";
    }
    return "unknown";
}

uint32_t pbvrPackColour(glm::dvec3 rgb) {
    const auto channel = [](double c) { return uint32_t(std::clamp(c, 0.0, 1.0) * 1023.0 + 0.5); };
    return (channel(rgb.r) << 20) | (channel(rgb.g) << 10) | channel(rgb.b);
}

glm::vec3 pbvrUnpackColour(uint32_t key) {
    return glm::vec3(float((key >> 20) & 1023u), float((key >> 10) & 1023u), float(key & 1023u)) * (1.0f / 1023.0f);
}

std::vector<uint64_t> pbvrCountPrefix(const std::vector<uint32_t> &counts) {
    std::vector<uint64_t> prefix(counts.size() + 1, 0);
    for (size_t c = 0; c < counts.size(); ++c) prefix[c + 1] = prefix[c] + counts[c];
    return prefix;
}

uint32_t pbvrTableIndex(const PbvrTable &table, double scalar) {
    const double last = double(table.entries.size() - 1);
    return uint32_t(std::clamp((scalar - double(table.lo)) * double(table.scale) + 0.5, 0.0, last));
}

std::vector<double> pbvrMeanVertexOpacity(const TetraMesh &mesh, const PbvrTable &table) {
    std::vector<double> mean(mesh.cellCount(), 0.0);
    for (size_t c = 0; c < mesh.cellCount(); ++c)
        for (uint32_t id : mesh.cells[c]) mean[c] += 0.25 * double(table.entries[pbvrTableIndex(table, mesh.scalars[id])].a);
    return mean;
}

std::vector<uint32_t> pbvrTransformedCounts(const std::vector<double> &expected, const std::vector<double> &meanOpacity,
                                            const PbvrSettings &settings, uint32_t repetition) {
    std::vector<uint32_t> counts(expected.size(), 0);
    for (size_t c = 0; c < expected.size(); ++c) {
        const double budget = expected[c];
        const double mu = budget * meanOpacity[c];  // equation 4.29
        if (!(mu > 0.0)) continue;
        if (std::floor(budget) >= 4294967295.0)
            throw InputError("pbvr: cell " + std::to_string(c) + " would need " + std::to_string(budget) +
                             " particles, more than 2^32 - 1; lower p_max or refine the mesh");
        const double sigma = std::max(budget - mu, mu) / 3.0;  // equation 4.30
        const PhiloxCounter r = pbvrRandom(settings.seed, uint32_t(c) + settings.cellIdBase, repetition, kPbvrCountStream);
        // Box-Muller from two uniforms of the cell's count stream.
        const double gauss = std::sqrt(-2.0 * std::log(pbvrUniform(r[0]))) * std::cos(6.283185307179586 * pbvrUniform(r[1]));
        const double drawn = std::clamp(mu + sigma * gauss, 0.0, budget);
        const double whole = std::floor(drawn);
        counts[c] = uint32_t(whole) + (pbvrUniform(r[2]) < drawn - whole ? 1u : 0u);
    }
    return counts;
}

PbvrCalibration pbvrCalibrate(const TetraMesh &mesh, const TransferFunction &transferFunction,
                              const std::vector<uint8_t> &visible, const PbvrSettings &settings) {
    const ViewPlane plane = makeViewPlane(settings.camera, settings.width, settings.height);
    const auto box = mesh.bounds();
    const double near = 1e-3 * glm::length(0.5 * (box[0] + box[1]) - plane.eye);
    // A(z) = (z |pixelDx| / l) (z |pixelDy| / l): the subpixel's world area at depth z.
    const double areaAtUnitDepth = glm::length(plane.pixelDx) * glm::length(plane.pixelDy) /
                                   double(settings.subpixelLevel * settings.subpixelLevel);
    PbvrCalibration calibration;
    calibration.expected.assign(mesh.cellCount(), 0.0);
    calibration.cellTerms.assign(mesh.cellCount(), {0.0f, 1.0f});
    // Per frame (the density follows the camera), so over the host's cores; cells are independent.
    parallelFor(mesh.cellCount(), [&](size_t begin, size_t end) {
    for (size_t c = begin; c < end; ++c) {
        if (!visible[c]) continue;
        double lo = std::numeric_limits<double>::infinity(), hi = -lo, zMin = lo, zMax = -lo;
        for (uint32_t id : mesh.cells[c]) {
            lo = std::min(lo, double(mesh.scalars[id]));
            hi = std::max(hi, double(mesh.scalars[id]));
            const double z = glm::dot(mesh.points[id] - plane.eye, plane.forward);
            zMin = std::min(zMin, z);
            zMax = std::max(zMax, z);
        }
        if (!(zMax > 0.0)) continue;  // wholly behind the eye
        double peak = std::max(transferFunction.evaluate(lo).a, transferFunction.evaluate(hi).a);
        for (const auto &point : transferFunction.opacity)
            if (point.x > lo && point.x < hi) peak = std::max(peak, transferFunction.evaluate(point.x).a);
        peak = std::min(peak, kPbvrOpacityCap);
        if (!(peak > 0.0)) continue;
        const double extinction = -std::log1p(-peak);
        const double zRef = std::max(zMin, near);
        const double density = extinction / (areaAtUnitDepth * zRef * zRef * transferFunction.unitDistance);
        calibration.expected[c] = density * mesh.cellVolume(c);
        if (calibration.expected[c] < settings.skipThreshold) calibration.expected[c] = 0.0;
        calibration.cellTerms[c] = {float(extinction), float(zRef)};
    }
    });
    return calibration;
}

void validate(const PbvrSettings &settings) {
    if (settings.width <= 0 || settings.height <= 0)
        throw InputError("pbvr: image size " + std::to_string(settings.width) + "x" + std::to_string(settings.height) +
                         " is not positive");
    if (settings.subpixelLevel < 1 || settings.subpixelLevel > 64)
        throw InputError("pbvr: subpixel level l = " + std::to_string(settings.subpixelLevel) + " is not in [1, 64]");
    const uint64_t subpixels = uint64_t(settings.width) * uint64_t(settings.height) * uint64_t(settings.subpixelLevel) *
                               uint64_t(settings.subpixelLevel);
    if (subpixels >= (uint64_t(1) << 32))
        throw InputError("pbvr: " + std::to_string(subpixels) + " subpixels exceed the 32-bit subpixel index");
    if (settings.repetitions < 1) throw InputError("pbvr: repetitions R must be at least 1");
    if (settings.firstRepetition < 0 || settings.firstRepetition > (1 << 30) - settings.repetitions)
        throw InputError("pbvr: the first repetition must lie in [0, 2^30 - R]");
    if (!(settings.particleBudget >= 0.0) || !std::isfinite(settings.particleBudget))
        throw InputError("pbvr: particle budget p_max must be finite and not negative");
    if (settings.chunkParticles < 1) throw InputError("pbvr: chunk size K must be at least 1");
    if (settings.spanParticles < 1) throw InputError("pbvr: span size must be at least 1 particle");
    if (settings.tableEntries < 2) throw InputError("pbvr: the transfer-function table needs at least 2 entries");
    if (!(settings.skipThreshold >= 0.0)) throw InputError("pbvr: skip threshold must not be negative");
    if (settings.density == PbvrDensity::Calibrated && settings.generation == PbvrGeneration::Transformed)
        throw InputError("pbvr: calibrated density needs rejection generation (transformed has no acceptance test)");
    if (settings.density == PbvrDensity::Calibrated &&
        (settings.cellIdBase != 0 || settings.gridVolume > 0.0 || settings.scalarRange))
        throw InputError("pbvr: calibrated density needs the whole mesh (its centre); a piece of a partitioned mesh "
                         "renders with \"density\": \"budget\"");
}

PbvrTable makePbvrTable(const TetraMesh &mesh, const TransferFunction &transferFunction, int entries) {
    auto [lo, hi] = std::minmax_element(mesh.scalars.begin(), mesh.scalars.end());
    return makePbvrTable({mesh.scalars.empty() ? 0.0 : double(*lo), mesh.scalars.empty() ? 1.0 : double(*hi)},
                         transferFunction, entries);
}

PbvrTable makePbvrTable(const TetraMesh &mesh, const TransferFunction &transferFunction, const PbvrSettings &settings) {
    return settings.scalarRange ? makePbvrTable(*settings.scalarRange, transferFunction, settings.tableEntries)
                                : makePbvrTable(mesh, transferFunction, settings.tableEntries);
}

PbvrTable makePbvrTable(std::array<double, 2> range, const TransferFunction &transferFunction, int entries) {
    double low = range[0], high = range[1];
    if (!(high > low)) high = low + 1.0;
    PbvrTable table;
    table.entries = transferFunction.bake(entries, low, high);
    for (glm::vec4 &entry : table.entries) entry.a = std::clamp(entry.a, 0.0f, 1.0f);
    table.lo = float(low);
    table.scale = float(double(entries - 1) / (high - low));
    return table;
}

std::vector<uint8_t> pbvrVisibleCells(const TetraMesh &mesh, const TransferFunction &transferFunction) {
    std::vector<uint8_t> visible(mesh.cellCount(), 0);
    parallelFor(mesh.cellCount(), [&](size_t begin, size_t end) {
    for (size_t c = begin; c < end; ++c) {
        double lo = std::numeric_limits<double>::infinity(), hi = -lo;
        for (uint32_t id : mesh.cells[c]) {
            lo = std::min(lo, double(mesh.scalars[id]));
            hi = std::max(hi, double(mesh.scalars[id]));
        }
        // Opacity is piecewise linear: its maximum over [lo, hi] is at an end or a control point.
        double peak = std::max(transferFunction.evaluate(lo).a, transferFunction.evaluate(hi).a);
        for (const auto &point : transferFunction.opacity)
            if (point.x > lo && point.x < hi) peak = std::max(peak, transferFunction.evaluate(point.x).a);
        visible[c] = peak > 0.0 ? 1 : 0;
    }
    });
    return visible;
}

std::vector<double> pbvrCellVolumes(const TetraMesh &mesh) {
    std::vector<double> volume(mesh.cellCount(), 0.0);
    parallelFor(volume.size(), [&](size_t begin, size_t end) {
        for (size_t c = begin; c < end; ++c) volume[c] = mesh.cellVolume(c);
    });
    return volume;
}

std::vector<double> pbvrExpectedCounts(const TetraMesh &mesh, const std::vector<uint8_t> &visible,
                                       const PbvrSettings &settings) {
    return pbvrExpectedCounts(pbvrCellVolumes(mesh), visible, settings);
}

std::vector<double> pbvrExpectedCounts(const std::vector<double> &volume, const std::vector<uint8_t> &visible,
                                       const PbvrSettings &settings) {
    double total = settings.gridVolume;
    if (!(total > 0.0))
        for (double v : volume) total += v;  // in order: the same sum whatever the thread count
    std::vector<double> expected(volume.size(), 0.0);
    parallelFor(expected.size(), [&](size_t begin, size_t end) {
        for (size_t c = begin; c < end; ++c) {
            const double count = volume[c] / total * settings.particleBudget;  // equation 4.1
            if (visible[c] && count > 0.0 && count >= settings.skipThreshold) expected[c] = count;
        }
    });
    return expected;
}

namespace {
/// cl/pbvr.cl draws from cl/philox.cl, shared with the ray caster, and counts cells by
/// cl/pbvr_counts.cl, shared with the flat preparation's scan.
std::string pbvrSource() {
    return std::string(cl_source::philox) + "\n" + std::string(cl_source::pbvr_counts) + "\n" +
           std::string(cl_source::pbvr);
}

/// floor(p_cell), or the InputError of a cell that would need 2^32 particles or more.
double wholeCount(size_t cell, double expected) {
    const double whole = std::floor(expected);
    if (whole >= 4294967295.0)
        throw InputError("pbvr: cell " + std::to_string(cell) + " would need " + std::to_string(expected) +
                         " particles, more than 2^32 - 1; lower p_max or refine the mesh");
    return whole;
}
}  // namespace

std::vector<uint32_t> pbvrCellCounts(const std::vector<double> &expected, const PbvrSettings &settings,
                                     uint32_t repetition) {
    std::vector<uint32_t> counts(expected.size(), 0);
    // Each cell's draw is keyed by the cell, so the split over threads changes nothing.
    parallelFor(expected.size(), [&](size_t begin, size_t end) {
        for (size_t c = begin; c < end; ++c) {
            if (expected[c] <= 0.0) continue;
            const double whole = wholeCount(c, expected[c]);
            const PhiloxCounter r = pbvrRandom(settings.seed, uint32_t(c) + settings.cellIdBase, repetition, kPbvrCountStream);
            counts[c] = uint32_t(whole) + (pbvrUniform(r[0]) < expected[c] - whole ? 1u : 0u);
        }
    });
    return counts;
}

std::vector<std::array<uint32_t, 2>> pbvrCountRules(const std::vector<double> &expected) {
    std::vector<std::array<uint32_t, 2>> rules(expected.size(), {0u, 0u});
    parallelFor(expected.size(), [&](size_t begin, size_t end) {
        for (size_t c = begin; c < end; ++c) {
            if (expected[c] <= 0.0) continue;
            const double whole = wholeCount(c, expected[c]);
            // m + 1/2 < F with F = fraction * 2^24 (exact): m < floor(F) + (F - floor(F) > 1/2).
            const double scaled = (expected[c] - whole) * 16777216.0;
            const double below = std::floor(scaled);
            rules[c] = {uint32_t(whole), uint32_t(below) + (scaled - below > 0.5 ? 1u : 0u)};
        }
    });
    return rules;
}

PbvrProjection makePbvrProjection(const PbvrSettings &settings) {
    const ViewPlane plane = makeViewPlane(settings.camera, settings.width, settings.height);
    PbvrProjection projection;
    projection.eye = plane.eye;
    projection.forward = plane.forward;
    projection.rightScaled = plane.pixelDx / glm::dot(plane.pixelDx, plane.pixelDx);
    projection.downScaled = plane.pixelDy / glm::dot(plane.pixelDy, plane.pixelDy);
    projection.offsetX = glm::dot(plane.topLeft - plane.eye, projection.rightScaled);
    projection.offsetY = glm::dot(plane.topLeft - plane.eye, projection.downScaled);
    return projection;
}

namespace {
float depthOf(uint64_t key) {
    const auto bits = uint32_t(key >> 32);
    float z;
    std::memcpy(&z, &bits, sizeof(z));
    return z;
}
}  // namespace

void pbvrSuperimpose(const std::vector<uint64_t> &depthBuffer, const PbvrTable &table, const PbvrSettings &settings,
                     std::vector<glm::vec4> &sum) {
    const int l = settings.subpixelLevel;
    const size_t subWidth = size_t(settings.width) * size_t(l);
    const glm::vec4 background(glm::vec3(settings.background) * float(settings.background.a),
                               float(settings.background.a));
    const float weight = 1.0f / float(l * l);
    const bool pre = settings.classification == PbvrClassification::Pre;
    const bool late = settings.classification == PbvrClassification::Late;
    sum.resize(size_t(settings.width) * size_t(settings.height), glm::vec4(0.0f));
    parallelFor(size_t(settings.height), [&](size_t rowBegin, size_t rowEnd) {
    for (int y = int(rowBegin); y < int(rowEnd); ++y)
        for (int x = 0; x < settings.width; ++x) {
            const auto keyAt = [&](int sx, int sy) {
                return depthBuffer[(size_t(y) * l + sy) * subWidth + size_t(x) * l + sx];
            };
            // Depth bits of positive floats order like the floats; only their range is needed.
            float zMin = 0.0f, zMax = 0.0f;
            if (settings.depthWeighting) {
                bool any = false;
                for (int sy = 0; sy < l; ++sy)
                    for (int sx = 0; sx < l; ++sx) {
                        const uint64_t key = keyAt(sx, sy);
                        if (key == UINT64_MAX) continue;
                        const float z = depthOf(key);
                        zMin = any ? std::min(zMin, z) : z;
                        zMax = any ? std::max(zMax, z) : z;
                        any = true;
                    }
            }
            glm::vec4 pixel(0.0f);
            // Late classification: the zeta-weighted sum of the hit subpixels' table indices.
            double lateWeight = 0.0, lateIndexSum = 0.0;
            for (int sy = 0; sy < l; ++sy)
                for (int sx = 0; sx < l; ++sx) {
                    const uint64_t key = keyAt(sx, sy);
                    if (key == UINT64_MAX) {
                        pixel += background;
                        continue;
                    }
                    const auto colourKey = uint32_t(key & 0xFFFFFFFFu);
                    const float zeta = settings.depthWeighting && zMax > zMin ? (zMax - depthOf(key)) / (zMax - zMin) : 1.0f;
                    pixel += (1.0f - zeta) * background;
                    if (late) {
                        lateWeight += zeta;
                        lateIndexSum += double(zeta) * double(colourKey);
                        continue;
                    }
                    // Particles are opaque: a hit subpixel shows the particle's colour at alpha 1.
                    const glm::vec4 particle(pre ? pbvrUnpackColour(colourKey) : glm::vec3(table.entries[colourKey]), 1.0f);
                    pixel += zeta * particle;  // equation 4.15
                }
            if (late && lateWeight > 0.0) {
                const auto mean = size_t(std::min(lateIndexSum / lateWeight + 0.5, double(table.entries.size() - 1)));
                pixel += float(lateWeight) * glm::vec4(glm::vec3(table.entries[mean]), 1.0f);
            }
            sum[size_t(y) * settings.width + x] += pixel * weight;
        }
    }, 16);
}

namespace {

struct PbvrPackage {
    cl_uint cell, first, count, repetition;
};
static_assert(sizeof(PbvrPackage) == 16);

struct PbvrFlatPackage {
    cl_uint startLo, startHi, count, repetition;
};
static_assert(sizeof(PbvrFlatPackage) == 16);

/// pbvr_cells: a range of cells whose counts the device draws.
struct PbvrCellRange {
    cl_uint firstCell, cellCount, repetition, unused = 0;
};
static_assert(sizeof(PbvrCellRange) == 16);

/// pbvr_flat_spans: a run of span indices of one repetition (flat prepared on the device).
struct PbvrSpanRun {
    cl_uint firstSpan, spanCount, repetition, unused = 0;
};
static_assert(sizeof(PbvrSpanRun) == 16);
/// Spans per pbvr_flat_spans package at most: one per work-item of its 64-item group.
constexpr uint64_t kSpansPerRun = 64;
/// Cells per pbvr_cells package: 4,600 packages at 1.2M cells, long enough loops that the range
/// records cost nothing, short enough that a GPU still gets thousands of work-items.
constexpr cl_uint kCellsPerRange = 256;


/// Adds the time since the previous lap to one phase of PbvrHostPhases.
class PhaseClock {
  public:
    void lap(double &phase) {
        const auto now = std::chrono::steady_clock::now();
        phase += std::chrono::duration<double>(now - last_).count();
        last_ = now;
    }

  private:
    std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
};

/// Per device: the uploaded mesh and the buffers of a frame. The versions name what a buffer
/// holds, so that a frame re-uploads only what changed.
struct DeviceResources {
    Buffer points, cells, scalars, table;
    Buffer depthColour, depthOnly, colourOnly, dummy, prefix, cellTerms;
    uint64_t tableVersion = 0, prefixVersion = 0;
    Buffer imageSum;                 // device superimposition: the repetitions' sum per pixel
    Kernel superimpose[6];           // by classification (post, pre, late) x depth weighting
    // Device preparation: the count rules (version countRulesVersion) and the frame's particle
    // total (two uints, zeroed once per frame: totalFrame).
    Buffer countRules, particleTotal;
    uint64_t countRulesVersion = 0, totalFrame = 0;
    // Flat prepared on the device: the count scan, its prefix sum and what it was scanned for.
    PbvrCountScan countScan;
    Buffer scannedPrefix;
    uint64_t scannedRulesVersion = 0;
    uint32_t scannedRepetition = 0;
    // Several devices: another device's buffer copied in for the min-merge kernels, and the
    // kernels of cl/pbvr_superimpose.cl that merge and combine on this device.
    Buffer mergeStaging;
    Kernel mergeKeys, mergeWords, combinePasses;
};

/// What one pass passes to the kernel besides the per-device buffers.
struct PassArguments {
    uint32_t cellIdBase = 0;  // the kernels' TF_PBVR_CELL_BASE: a piece's first global cell
    int pass = 0;  // TF_PBVR_PASS
    size_t subpixels = 0;
    cl_float4 eye{}, forward{}, rightScaled{}, downScaled{};
    cl_uint subWidth = 0, subHeight = 0;
    float level = 1.0f;
    cl_uint2 seed{};
    cl_uint chunkParticles = 0xFFFFFFFFu;  // pbvr_particles: off loops over the whole cell
    cl_uint flatChunk = 0;                 // pbvr_span: particles per flat package
    bool flat = false;
    const std::vector<std::array<float, 2>> *cellTerms = nullptr;  // calibrated density, per cell
    // Two-pass test: where the first pass ran and its depth buffer, for a second pass that tier
    // one places on another device (placement is a hint, not a promise).
    DeviceContext *firstPassDevice = nullptr;
    std::vector<uint32_t> firstPassDepth;
    // Flat: exclusive prefix sum of the counts (cells + 1 entries) and its version.
    const std::vector<cl_ulong> *prefix = nullptr;
    uint64_t prefixVersion = 0;
    // Flat prepared on the device: the prefix is scanned there for `repetition`; pbvr_flat_spans
    // starts a span every spanStep particles.
    bool prefixOnDevice = false;
    uint32_t repetition = 0;
    cl_uint spanStep = 0;
};

/// What the budget mode's counts depend on; with it unchanged, a frame reuses the last frame's
/// expected counts, per-cell counts, packages and prefix sums (the camera does not enter them).
struct CountKey {
    double particleBudget = -1.0, skipThreshold = 0.0;
    uint64_t seed = 0;
    PbvrGeneration generation = PbvrGeneration::Rejection;
    int tableEntries = 0;  // transformed counts use the table's vertex opacities
    size_t cellBegin = 0, cellEnd = SIZE_MAX;
    uint32_t cellIdBase = 0;
    double gridVolume = 0.0;
    bool operator==(const CountKey &) const = default;
};

/// One repetition's counts and what the regrouping modes make of them; built on first use.
struct RepetitionWork {
    std::vector<uint32_t> counts;
    uint64_t particles = 0;
    bool havePackages = false, havePrefix = false;
    std::vector<PbvrPackage> packages;  // off and chunks: one per cell with particles
    std::vector<cl_ulong> prefix;       // flat
    uint64_t prefixVersion = 0;
};

/// Repetitions whose work a renderer keeps between frames: up to 2^24 cell-repetitions (about
/// 0.5 GB with packages and prefix sums); later ones are rebuilt per frame.
size_t cachedRepetitions(size_t cells) { return std::max<size_t>(1, (size_t(1) << 24) / std::max<size_t>(cells, 1)); }

}  // namespace

struct PbvrRenderer::Impl {
    Executor &executor;
    TetraMesh mesh;
    TransferFunction transferFunction;
    std::vector<uint8_t> visible;
    std::vector<double> volumes;  // per cell, |det| / 6
    std::vector<cl_float4> points;
    std::vector<cl_uint4> cells;
    PbvrTable table;
    int tableEntries = 0;
    std::optional<std::array<double, 2>> tableRange;
    uint64_t tableVersion = 0, nextVersion = 1;
    std::mutex mutex;  // binders of several devices may run at once
    std::map<DeviceContext *, DeviceResources> resources;
    std::map<std::string, std::unique_ptr<Graph>> graphs;
    PassArguments frame;
    std::vector<uint64_t> lastDepth;
    // Budget-mode counts of the last frame (CountKey) and the repetitions built from them.
    CountKey countKey;
    std::vector<double> expected;
    uint64_t cellsSkipped = 0;
    std::vector<RepetitionWork> repetitionWork;
    RepetitionWork uncachedWork;  // a repetition past cachedRepetitions, rebuilt per frame
    // Device preparation: the count rules of `expected` (built on first use, version
    // countRulesVersion), the sum of the expected counts, and the frame number that zeroes the
    // devices' particle totals.
    std::vector<std::array<uint32_t, 2>> countRules;
    uint64_t countRulesVersion = 0, frameNumber = 0;
    double expectedTotal = 0.0;
    uint64_t maxParticles = 0;  // what the count rules can draw at most: sum of floor + (threshold > 0)
    // Device superimposition: the device whose z-buffer lastDepth has not been read from yet.
    DeviceContext *depthPending = nullptr;
    // Scratch of the merges, kept so that frames do not reallocate subpixel-sized buffers.
    std::vector<uint64_t> part64;
    EncodedReadback encoded;  // renderEncoded's conversion on the device

    Impl(Executor &executor, const TetraMesh &mesh, const TransferFunction &transferFunction)
        : executor(executor), mesh(mesh), transferFunction(transferFunction) {
        this->mesh.validate();
        visible = pbvrVisibleCells(this->mesh, transferFunction);
        volumes = pbvrCellVolumes(this->mesh);
        for (const auto &p : this->mesh.points) points.push_back(float4Of(p, 1.0));
        for (const auto &c : this->mesh.cells) cells.push_back(cl_uint4{{c[0], c[1], c[2], c[3]}});
    }

    /// The expected counts of this frame: recomputed when the key changes, and always for the
    /// calibrated density (it follows the camera); a change drops the repetitions built on them.
    void updateExpected(const PbvrSettings &settings, PbvrCalibration &calibration) {
        if (settings.density == PbvrDensity::Calibrated) {
            calibration = pbvrCalibrate(mesh, transferFunction, visible, settings);
            expected = std::move(calibration.expected);
            countKey = CountKey{};  // never matches a budget-mode frame
            repetitionWork.clear();
        } else {
            const CountKey key{settings.particleBudget, settings.skipThreshold, settings.seed, settings.generation,
                               settings.generation == PbvrGeneration::Transformed ? settings.tableEntries : 0,
                               settings.cellBegin, settings.cellEnd, settings.cellIdBase, settings.gridVolume};
            if (key == countKey && !expected.empty()) return;
            expected = pbvrExpectedCounts(volumes, visible, settings);
            countKey = key;
            repetitionWork.clear();
        }
        // Cells outside the drawn range (a rank's share under MPI) get no particles; the others
        // keep their counts, which their own streams decide.
        const size_t begin = std::min(settings.cellBegin, expected.size());
        const size_t end = std::clamp(settings.cellEnd, begin, expected.size());
        std::fill(expected.begin(), expected.begin() + ptrdiff_t(begin), 0.0);
        std::fill(expected.begin() + ptrdiff_t(end), expected.end(), 0.0);
        cellsSkipped = uint64_t(std::count(expected.begin(), expected.end(), 0.0));
        expectedTotal = 0.0;
        for (double e : expected) expectedTotal += e;
        countRules.clear();
        maxParticles = 0;
    }

    /// pbvr_cells' arguments: the count rules (uploaded when they changed) and the particle total.
    void bindCells(DeviceContext &device, KernelArgs &args) {
        std::lock_guard lock(mutex);
        DeviceResources &r = resourcesFor(device);
        uploadCountRules(device, r);
        if (!r.particleTotal) r.particleTotal = device.createBuffer("pbvr particle total", 2 * sizeof(cl_uint));
        if (r.totalFrame != frameNumber) {
            const cl_uint zero = 0;
            device.fill(r.particleTotal, &zero, sizeof(zero), 0, 2 * sizeof(cl_uint));
            r.totalFrame = frameNumber;
        }
        args.add(r.countRules).add(frame.seed).add(r.particleTotal);
    }

    /// The count rules on `device`, uploaded when they changed. Called with the mutex held.
    void uploadCountRules(DeviceContext &device, DeviceResources &r) {
        const size_t ruleBytes = countRules.size() * sizeof(cl_uint2);
        if (!r.countRules || r.countRules.bytes() != std::max<size_t>(ruleBytes, 1)) {
            r.countRules = device.createBuffer("pbvr count rules", ruleBytes, CL_MEM_READ_ONLY);
            r.countRulesVersion = 0;
        }
        if (r.countRulesVersion != countRulesVersion) {
            device.write(r.countRules, countRules.data(), ruleBytes);
            r.countRulesVersion = countRulesVersion;
        }
    }

    /// Flat prepared on the device: this repetition's prefix sum on `device`, scanned there on
    /// first use; the second pass of the two-pass test and later frames of the same budget and
    /// repetition reuse it (the camera does not enter it). Called with the mutex held.
    const Buffer &scannedPrefix(DeviceContext &device, DeviceResources &r) {
        uploadCountRules(device, r);
        if (!r.scannedPrefix || r.scannedRulesVersion != countRulesVersion || r.scannedRepetition != frame.repetition) {
            r.countScan.enqueue(device, r.countRules, expected.size(), frame.seed, frame.cellIdBase, frame.repetition,
                                r.scannedPrefix);
            r.scannedRulesVersion = countRulesVersion;
            r.scannedRepetition = frame.repetition;
        }
        return r.scannedPrefix;
    }

    /// pbvr_flat_spans' arguments: the scanned prefix, the cell count and the span step.
    void bindSpanRuns(DeviceContext &device, KernelArgs &args) {
        std::lock_guard lock(mutex);
        DeviceResources &r = resourcesFor(device);
        args.add(scannedPrefix(device, r)).add(cl_uint(expected.size())).add(frame.spanStep);
    }

    /// The particles the device's scan drew for this repetition (its prefix sum's last entry).
    uint64_t scannedTotal(DeviceContext &device) {
        cl_ulong total = 0;
        device.read(resources.at(&device).scannedPrefix, &total, sizeof(total), expected.size() * sizeof(cl_ulong));
        return total;
    }

    /// The particles pbvr_cells counted this frame on every device.
    uint64_t deviceParticleTotal() {
        uint64_t total = 0;
        for (auto &[device, r] : resources) {
            if (r.totalFrame != frameNumber) continue;
            cl_uint words[2];
            device->read(r.particleTotal, words, sizeof(words));
            total += uint64_t(words[0]) | (uint64_t(words[1]) << 32);
        }
        return total;
    }

    /// One repetition's counts and the records `regrouping` needs, from the cache where they are.
    RepetitionWork &workFor(const PbvrSettings &settings, uint32_t repetition, bool cacheable) {
        RepetitionWork *work = &uncachedWork;
        if (cacheable && repetition < cachedRepetitions(expected.size())) {
            if (repetitionWork.size() <= repetition) repetitionWork.resize(size_t(repetition) + 1);
            work = &repetitionWork[repetition];
        } else {
            *work = RepetitionWork{};
        }
        if (work->counts.empty() && !expected.empty()) {
            work->counts = settings.generation == PbvrGeneration::Transformed
                               ? pbvrTransformedCounts(expected, pbvrMeanVertexOpacity(mesh, table), settings, repetition)
                               : pbvrCellCounts(expected, settings, repetition);
            work->particles = 0;
            for (uint32_t c : work->counts) work->particles += c;
        }
        if (settings.regrouping == PbvrRegrouping::Flat) {
            if (!work->havePrefix) {
                work->prefix = pbvrCountPrefix(work->counts);
                work->prefixVersion = nextVersion++;
                work->havePrefix = true;
            }
        } else if (!work->havePackages) {
            work->packages.clear();
            work->packages.reserve(work->counts.size() - size_t(std::count(work->counts.begin(), work->counts.end(), 0u)));
            for (size_t c = 0; c < work->counts.size(); ++c)
                if (work->counts[c] > 0) work->packages.push_back({cl_uint(c), 0, work->counts[c], repetition});
            work->havePackages = true;
        }
        return *work;
    }

    DeviceResources &resourcesFor(DeviceContext &device) {
        DeviceResources &r = resources[&device];
        if (!r.points)
            r.points = device.createBuffer("pbvr points", points.size() * sizeof(cl_float4), CL_MEM_READ_ONLY,
                                           points.data());
        if (!r.cells)
            r.cells = device.createBuffer("pbvr cells", cells.size() * sizeof(cl_uint4), CL_MEM_READ_ONLY, cells.data());
        if (!r.scalars)
            r.scalars = device.createBuffer("pbvr scalars", mesh.scalars.size() * sizeof(float), CL_MEM_READ_ONLY,
                                            mesh.scalars.data());
        const size_t tableBytes = table.entries.size() * sizeof(glm::vec4);
        if (!r.table || r.table.bytes() != tableBytes) {
            r.table = device.createBuffer("pbvr table", tableBytes, CL_MEM_READ_ONLY);
            r.tableVersion = 0;
        }
        if (r.tableVersion != tableVersion) {
            device.write(r.table, table.entries.data(), tableBytes);
            r.tableVersion = tableVersion;
        }
        if (!r.dummy) r.dummy = device.createBuffer("pbvr unused", 16);
        const auto sized = [&](Buffer &buffer, size_t bytes, const char *name) {
            if (!buffer || buffer.bytes() != bytes) buffer = device.createBuffer(name, bytes);
        };
        if (frame.pass == 0) {
            sized(r.depthColour, frame.subpixels * sizeof(cl_ulong), "pbvr z-buffer");
        } else {
            sized(r.depthOnly, frame.subpixels * sizeof(cl_uint), "pbvr depth buffer");
            sized(r.colourOnly, frame.subpixels * sizeof(cl_uint), "pbvr colour buffer");
        }
        return r;
    }

    void bind(DeviceContext &device, KernelArgs &args) {
        std::lock_guard lock(mutex);
        DeviceResources &r = resourcesFor(device);
        const PassArguments &f = frame;
        // Each repetition starts from an empty buffer; the second pass reads the first's.
        const uint32_t empty32 = 0xFFFFFFFFu;
        if (f.pass == 0) {
            const uint64_t empty64 = UINT64_MAX;
            device.fill(r.depthColour, &empty64, sizeof(empty64), 0, f.subpixels * sizeof(cl_ulong));
        } else if (f.pass == 1) {
            device.fill(r.depthOnly, &empty32, sizeof(empty32), 0, f.subpixels * sizeof(cl_uint));
            device.fill(r.colourOnly, &empty32, sizeof(empty32), 0, f.subpixels * sizeof(cl_uint));
        } else if (&device != f.firstPassDevice) {
            device.write(r.depthOnly, f.firstPassDepth.data(), f.subpixels * sizeof(cl_uint));
            device.fill(r.colourOnly, &empty32, sizeof(empty32), 0, f.subpixels * sizeof(cl_uint));
        }
        args.add(r.points).add(r.cells).add(r.scalars).add(r.table);
        args.add(cl_uint(table.entries.size())).add(table.lo).add(table.scale);
        args.add(f.eye).add(f.forward).add(f.rightScaled).add(f.downScaled);
        args.add(f.subWidth).add(f.subHeight).add(f.level).add(f.seed).add(f.chunkParticles);
        args.add(f.pass == 0 ? r.depthColour : r.dummy);
        args.add(f.pass == 0 ? r.dummy : r.depthOnly);
        args.add(f.pass == 0 ? r.dummy : r.colourOnly);
        const bool terms = f.cellTerms && !f.cellTerms->empty();
        const size_t termBytes = (terms ? f.cellTerms->size() : 1) * sizeof(cl_float2);
        if (!r.cellTerms || r.cellTerms.bytes() != termBytes)
            r.cellTerms = device.createBuffer("pbvr cell density terms", termBytes, CL_MEM_READ_ONLY);
        if (terms) device.write(r.cellTerms, f.cellTerms->data(), termBytes);
        args.add(r.cellTerms);
        if (f.flat && f.prefixOnDevice) {
            args.add(scannedPrefix(device, r)).add(cl_uint(expected.size()));
        } else if (f.flat) {
            const size_t prefixBytes = f.prefix->size() * sizeof(cl_ulong);
            if (!r.prefix || r.prefix.bytes() != prefixBytes) {
                r.prefix = device.createBuffer("pbvr count prefix", prefixBytes, CL_MEM_READ_ONLY);
                r.prefixVersion = 0;
            }
            if (r.prefixVersion != f.prefixVersion) {
                device.write(r.prefix, f.prefix->data(), prefixBytes);
                r.prefixVersion = f.prefixVersion;
            }
            args.add(r.prefix).add(cl_uint(f.prefix->size() - 1));
        }
    }

    /// Adds the superimposed z-buffer of `device` to its image sum (cl/pbvr_superimpose.cl).
    void superimposeOnDevice(DeviceContext &device, const PbvrSettings &settings) {
        DeviceResources &r = resources.at(&device);
        static_assert(int(PbvrClassification::Post) == 0 && int(PbvrClassification::Pre) == 1 &&
                      int(PbvrClassification::Late) == 2, "TF_PBVR_CLASSIFICATION's values");
        const int classification = int(settings.classification), weighting = settings.depthWeighting ? 1 : 0;
        Kernel &kernel = superimposeKernel(device, r.superimpose[2 * classification + weighting], "pbvr_superimpose",
                                           classification, weighting);
        const int l = settings.subpixelLevel;
        const cl_float4 background{{float(settings.background.r) * float(settings.background.a),
                                    float(settings.background.g) * float(settings.background.a),
                                    float(settings.background.b) * float(settings.background.a),
                                    float(settings.background.a)}};
        KernelArgs(kernel.get())
            .add(r.depthColour).add(r.table).add(cl_uint(table.entries.size()))
            .add(cl_uint(settings.width)).add(cl_uint(settings.height))
            .add(cl_uint(l)).add(background).add(1.0f / float(l * l)).add(1.0f / 1023.0f).add(r.imageSum);
        const size_t local[2] = {8, 8};
        const size_t global[2] = {(size_t(settings.width) + 7) / 8 * 8, (size_t(settings.height) + 7) / 8 * 8};
        const bool fits = device.caps().maxWorkGroupSize >= 64;
        TF_CHECK_CL(clEnqueueNDRangeKernel(device.queue(), kernel.get(), 2, nullptr, global, fits ? local : nullptr, 0,
                                           nullptr, nullptr));
    }

    /// A kernel of cl/pbvr_superimpose.cl on `device`, built into `kernel` on first use, for the
    /// classification (PbvrClassification's order: post, pre, late) and depth weighting.
    static Kernel &superimposeKernel(DeviceContext &device, Kernel &kernel, const char *name, int classification = 0,
                                     int weighting = 0) {
        if (!kernel)
            kernel = device.programs().createKernel(cl_source::pbvr_superimpose,
                                                    BuildOptions()
                                                        .define("TF_PBVR_CLASSIFICATION", classification)
                                                        .define("TF_PBVR_DEPTH_WEIGHTING", weighting)
                                                        .str(),
                                                    name);
        return kernel;
    }

    /// One work-item per subpixel of the frame.
    void launchPerSubpixel(DeviceContext &device, const Kernel &kernel) const {
        const size_t global = (frame.subpixels + 63) / 64 * 64;
        TF_CHECK_CL(clEnqueueNDRangeKernel(device.queue(), kernel.get(), 1, nullptr, &global, nullptr, 0, nullptr, nullptr));
    }

    /// Folds `source`'s buffer `from` into `into` on `target` by a min-merge kernel (keys: the
    /// 64-bit keys, else 32-bit words). Each device has its own context, so the buffer travels
    /// through host memory; the merge itself, the loop over subpixels, runs on the target.
    void mergeOnDevice(DeviceContext &target, const Buffer &into, DeviceContext &source, const Buffer &from, bool keys) {
        DeviceResources &r = resources.at(&target);
        const size_t bytes = frame.subpixels * (keys ? sizeof(cl_ulong) : sizeof(cl_uint));
        if (!r.mergeStaging || r.mergeStaging.bytes() < bytes)
            r.mergeStaging = target.createBuffer("pbvr merge staging", bytes);
        part64.resize(frame.subpixels);
        source.read(from, part64.data(), bytes);
        target.write(r.mergeStaging, part64.data(), bytes);
        Kernel &kernel = superimposeKernel(target, keys ? r.mergeKeys : r.mergeWords,
                                           keys ? "pbvr_merge_keys" : "pbvr_merge_words");
        KernelArgs(kernel.get()).add(into).add(r.mergeStaging).add(cl_uint(frame.subpixels));
        launchPerSubpixel(target, kernel);
    }

    /// The two-pass test's depth and colour buffers of `device` as its one-pass z-buffer.
    void combinePassesOnDevice(DeviceContext &device) {
        DeviceResources &r = resources.at(&device);
        if (!r.depthColour || r.depthColour.bytes() != frame.subpixels * sizeof(cl_ulong))
            r.depthColour = device.createBuffer("pbvr z-buffer", frame.subpixels * sizeof(cl_ulong));
        Kernel &kernel = superimposeKernel(device, r.combinePasses, "pbvr_combine_passes");
        KernelArgs(kernel.get()).add(r.depthOnly).add(r.colourOnly).add(r.depthColour).add(cl_uint(frame.subpixels));
        launchPerSubpixel(device, kernel);
    }

    /// After a pass that ran on `ran`: the other devices' buffers merged into `target`'s, which
    /// holds the frame's result (and, after the first of two passes, the winning depth that the
    /// second pass needs everywhere; the other devices get it from firstPassDepth in bind()).
    /// A target that took no package this pass starts from an empty buffer.
    void mergePass(DeviceContext &target, const std::vector<DeviceContext *> &ran, int pass, bool split) {
        const bool targetRan = std::find(ran.begin(), ran.end(), &target) != ran.end();
        const uint32_t empty32 = 0xFFFFFFFFu;
        const uint64_t empty64 = UINT64_MAX;
        frame.pass = pass;
        DeviceResources &t = resourcesFor(target);
        if (pass == 0) {
            if (!targetRan) target.fill(t.depthColour, &empty64, sizeof(empty64), 0, frame.subpixels * sizeof(cl_ulong));
            for (DeviceContext *device : ran)
                if (device != &target) mergeOnDevice(target, t.depthColour, *device, resources.at(device).depthColour, true);
            return;
        }
        if (pass == 1) {
            if (!targetRan) {
                target.fill(t.depthOnly, &empty32, sizeof(empty32), 0, frame.subpixels * sizeof(cl_uint));
                target.fill(t.colourOnly, &empty32, sizeof(empty32), 0, frame.subpixels * sizeof(cl_uint));
            }
            for (DeviceContext *device : ran)
                if (device != &target) mergeOnDevice(target, t.depthOnly, *device, resources.at(device).depthOnly, false);
            frame.firstPassDevice = &target;
            frame.firstPassDepth.resize(split ? frame.subpixels : 0);
            if (split) target.read(t.depthOnly, frame.firstPassDepth.data(), frame.subpixels * sizeof(cl_uint));
            return;
        }
        for (DeviceContext *device : ran)
            if (device != &target) mergeOnDevice(target, t.colourOnly, *device, resources.at(device).colourOnly, false);
        combinePassesOnDevice(target);
    }

    /// The graph of one variant and the task that takes its initial packages: pbvr_particles
    /// (off, chunks) or pbvr_span, which emits into pbvr_flat (flat).
    /// Prepared on the device, flat starts from pbvr_flat_spans (emitting into pbvr_span), off
    /// and chunks from pbvr_cells.
    Task taskFor(int pass, bool flat, bool onDevice, bool transformed, bool calibrated, bool pre, Graph *&graphOut) {
        const char *name = flat ? "pbvr_flat" : "pbvr_particles";
        const bool cellsOnDevice = onDevice && !flat, spansOnDevice = onDevice && flat;
        const std::string key = std::to_string(pass) + name + std::to_string(int(onDevice)) +
                                std::to_string(int(transformed)) + std::to_string(int(calibrated)) +
                                std::to_string(int(pre)) + "base" + std::to_string(frame.cellIdBase);
        auto &graph = graphs[key];
        const std::string options = BuildOptions()
                                        .define("TF_PBVR_PASS", pass)
                                        .define("TF_PBVR_TRANSFORMED", transformed)
                                        .define("TF_PBVR_CALIBRATED", calibrated)
                                        .define("TF_PBVR_PRE_CLASSIFICATION", pre)
                                        .define("TF_PBVR_CELL_BASE", std::to_string(frame.cellIdBase) + "u")
                                        .str();
        if (!graph) {
            graph = std::make_unique<Graph>();
            if (spansOnDevice) {
                Procedure runs("pbvr_flat_spans", pbvrSource(), "pbvr_flat_spans", sizeof(PbvrSpanRun));
                runs.workGroupPerPackage(kSpansPerRun).buildOptions(options).priority(0).bind(
                    [this](DeviceContext &device, KernelArgs &args) { bindSpanRuns(device, args); });
                graph->add(std::move(runs));
            }
            if (flat) {
                // 64 work-items per span: two warps' worth of coalesced record stores, and a
                // size every device takes (PoCL's CPU device included).
                Procedure span("pbvr_span", pbvrSource(), "pbvr_span", sizeof(PbvrFlatPackage));
                span.workGroupPerPackage(64).buildOptions(options).priority(spansOnDevice ? 1 : 0).bind(
                    [this](DeviceContext &, KernelArgs &args) { args.add(frame.flatChunk); });
                graph->add(std::move(span));
            }
            if (cellsOnDevice) {
                Procedure cells("pbvr_cells", pbvrSource(), "pbvr_cells", sizeof(PbvrCellRange));
                cells.workItemPerPackage().buildOptions(options).priority(0).bind(
                    [this](DeviceContext &device, KernelArgs &args) { bindCells(device, args); });
                graph->add(std::move(cells));
            }
            Procedure procedure(name, pbvrSource(), name, sizeof(PbvrPackage));
            // Flat: a higher priority than pbvr_span makes the graph ordered (tier two), which
            // launches every generation for the count it has read back. The pipelined path
            // launches ahead of its counts and would size the first pbvr_flat launch for a queue
            // it saw empty (a few work-items striding over millions of packages); ordered, the
            // frame is two generations: spans, then all flat packages in one full-size launch.
            // pbvr_cells: the same reason, the first launch of pbvr_particles sized for every
            // package the cells emitted.
            // pbvr_flat_spans: the same again, one level up.
            procedure.workItemPerPackage().buildOptions(options).priority(spansOnDevice ? 2 : flat || cellsOnDevice ? 1 : 0).bind(
                [this](DeviceContext &device, KernelArgs &args) { bind(device, args); });
            graph->add(std::move(procedure));
        }
        graphOut = graph.get();
        return graph->task(spansOnDevice ? "pbvr_flat_spans" : flat ? "pbvr_span" : cellsOnDevice ? "pbvr_cells" : name);
    }
};

PbvrRenderer::PbvrRenderer(Executor &executor, const TetraMesh &mesh, const TransferFunction &transferFunction)
    : impl_(std::make_unique<Impl>(executor, mesh, transferFunction)) {}

PbvrRenderer::~PbvrRenderer() = default;

void PbvrRenderer::setTransferFunction(const TransferFunction &transferFunction) {
    Impl &impl = *impl_;
    impl.transferFunction = transferFunction;
    // What the transfer function decides: which cells are visible (so the expected counts and
    // the repetitions built on them) and the colour table; the mesh and its uploads stay.
    impl.visible = pbvrVisibleCells(impl.mesh, impl.transferFunction);
    impl.countKey = CountKey{};
    impl.expected.clear();
    impl.repetitionWork.clear();
    impl.tableEntries = 0;  // rebuilt by the next frame, with a new version the devices upload
}

const std::vector<uint64_t> &PbvrRenderer::lastDepthBuffer() const {
    Impl &impl = *impl_;
    if (DeviceContext *device = impl.depthPending) {
        device->read(impl.resources.at(device).depthColour, impl.lastDepth.data(),
                     impl.lastDepth.size() * sizeof(uint64_t));
        impl.depthPending = nullptr;
    }
    return impl.lastDepth;
}

// Over 150 lines, kept whole on purpose: a frame is one sequence of phases (table, expected counts,
// per pass and repetition the first packages, the event, the merge on the first device, the
// superimposition there or on the host) timed one after another into PbvrStatistics by one PhaseClock; the phases share the
// frame's arguments and caches, so pieces cut out would each take most of them as parameters.
RgbaImage PbvrRenderer::render(const PbvrSettings &settings, RunReport *report, PbvrStatistics *statistics) {
    validate(settings);
    const auto started = std::chrono::steady_clock::now();
    PbvrStatistics stats;
    PhaseClock clock;
    Impl &impl = *impl_;
    if (impl.tableEntries != settings.tableEntries || impl.tableRange != settings.scalarRange) {
        impl.table = makePbvrTable(impl.mesh, impl.transferFunction, settings);
        impl.tableEntries = settings.tableEntries;
        impl.tableRange = settings.scalarRange;
        impl.tableVersion = impl.nextVersion++;
    }
    bool atomic64 = true;
    for (size_t d = 0; d < impl.executor.deviceCount(); ++d)
        atomic64 = atomic64 && impl.executor.device(d).caps().int64Atomics;
    if (settings.depthTest == PbvrDepthTest::Atomic64 && !atomic64)
        throw InputError("pbvr: 64-bit atomics were requested but a selected device lacks cl_khr_int64 atomics");
    if (settings.depthTest == PbvrDepthTest::TwoPass32) atomic64 = false;

    const PbvrProjection projection = makePbvrProjection(settings);
    const int l = settings.subpixelLevel;
    PassArguments &f = impl.frame;
    f.subWidth = cl_uint(settings.width * l);
    f.subHeight = cl_uint(settings.height * l);
    f.subpixels = size_t(f.subWidth) * f.subHeight;
    f.eye = float4Of(projection.eye);
    f.forward = float4Of(projection.forward);
    f.rightScaled = float4Of(projection.rightScaled, projection.offsetX);
    f.downScaled = float4Of(projection.downScaled, projection.offsetY);
    f.level = float(l);
    f.seed = cl_uint2{{uint32_t(settings.seed), uint32_t(settings.seed >> 32)}};
    f.chunkParticles = settings.regrouping == PbvrRegrouping::Chunks ? settings.chunkParticles : 0xFFFFFFFFu;
    f.flatChunk = settings.chunkParticles;
    f.flat = settings.regrouping == PbvrRegrouping::Flat;
    f.cellIdBase = settings.cellIdBase;

    const bool calibrated = settings.density == PbvrDensity::Calibrated;
    PbvrCalibration calibration;
    impl.updateExpected(settings, calibration);
    f.cellTerms = &calibration.cellTerms;
    const bool transformed = settings.generation == PbvrGeneration::Transformed;
    stats.atomic64 = atomic64;
    stats.cells = impl.mesh.cellCount();
    stats.cellsSkipped = impl.cellsSkipped;
    // Spans start at multiples of the chunk, so their pieces are the flat packages of old.
    const uint64_t spanStep = uint64_t(std::max(1u, settings.spanParticles / settings.chunkParticles)) *
                              settings.chunkParticles;
    std::vector<glm::vec4> sum;
    RunReport total;  // the passes and repetitions ran one after another
    std::vector<uint64_t> &depth = impl.lastDepth;
    // The first device holds the frame's z-buffer: the other devices' buffers are merged into
    // it and the two-pass test's buffers combined there (mergePass), and it superimposes into
    // its image sum, so only the image comes back; lastDepthBuffer() reads the z-buffer when
    // asked. Depth weighting and late classification keep the host's double sums and quotients
    // (cl/pbvr_superimpose.cl): on a device without fp64 they read the merged z-buffer and
    // superimpose on the host.
    DeviceContext &target = impl.executor.device(0);
    const bool superimposeOnDevice =
        (!settings.depthWeighting && settings.classification != PbvrClassification::Late) || target.caps().fp64;
    stats.superimposition = superimposeOnDevice ? "device" : "host";
    impl.depthPending = nullptr;
    f.pass = 0;
    DeviceResources &targetResources = impl.resourcesFor(target);
    if (superimposeOnDevice) {
        const size_t sumBytes = size_t(settings.width) * size_t(settings.height) * sizeof(cl_float4);
        if (!targetResources.imageSum || targetResources.imageSum.bytes() != sumBytes)
            targetResources.imageSum = target.createBuffer("pbvr image sum", sumBytes);
        const float zero = 0.0f;
        target.fill(targetResources.imageSum, &zero, sizeof(zero), 0, sumBytes);
    }
    depth.resize(f.subpixels);  // the host's copy: read on the host path or by lastDepthBuffer()
    // With the budget density and rejection the counts are drawn on the device: off and chunks
    // start from pbvr_cells (cell ranges), flat from the count scan and pbvr_flat_spans (span
    // runs); the host sends those few records and reads the particle total.
    const bool prepareOnDevice = settings.preparation == PbvrPreparation::Device && !transformed && !calibrated;
    const bool cellsOnDevice = prepareOnDevice && !f.flat, spansOnDevice = prepareOnDevice && f.flat;
    stats.preparation = prepareOnDevice ? "device" : "host";
    f.prefixOnDevice = spansOnDevice;
    f.spanStep = cl_uint(spanStep);
    if (prepareOnDevice && impl.countRules.empty() && !impl.expected.empty()) {
        impl.countRules = pbvrCountRules(impl.expected);
        impl.countRulesVersion = impl.nextVersion++;
        impl.maxParticles = 0;
        for (const auto &rule : impl.countRules) impl.maxParticles += uint64_t(rule[0]) + (rule[1] > 0 ? 1 : 0);
    }
    const uint64_t spanUpperBound = (impl.maxParticles + spanStep - 1) / spanStep;
    if (spansOnDevice && spanUpperBound >= (uint64_t(1) << 32))
        throw InputError("pbvr: flat would need " + std::to_string(spanUpperBound) +
                         " spans, more than 2^32 - 1; raise the span size (spanParticles)");
    ++impl.frameNumber;
    for (int repetition = settings.firstRepetition; repetition < settings.firstRepetition + settings.repetitions;
         ++repetition) {
        static const RepetitionWork noWork;
        const RepetitionWork &work = prepareOnDevice ? noWork : impl.workFor(settings, uint32_t(repetition), !calibrated);
        f.repetition = uint32_t(repetition);
        std::vector<PbvrCellRange> ranges;
        if (cellsOnDevice && impl.expectedTotal > 0.0)
            for (size_t first = 0; first < impl.expected.size(); first += kCellsPerRange)
                ranges.push_back({cl_uint(first), cl_uint(std::min<size_t>(kCellsPerRange, impl.expected.size() - first)),
                                  cl_uint(repetition)});
        std::vector<PbvrSpanRun> spanRuns;
        if (spansOnDevice) {
            // Shorter runs where there are few spans, so that tier one has at least 16 packages
            // per device to split.
            const uint64_t perRun = std::clamp<uint64_t>(spanUpperBound / (16 * impl.executor.deviceCount()), 1,
                                                         kSpansPerRun);
            for (uint64_t first = 0; first < spanUpperBound; first += perRun)
                spanRuns.push_back({cl_uint(first), cl_uint(std::min(perRun, spanUpperBound - first)),
                                    cl_uint(repetition)});
        }
        // On the device the count is known after the frame; any expected particle may be drawn.
        const uint64_t particles =
            cellsOnDevice ? (ranges.empty() ? 0 : 1) : spansOnDevice ? (spanRuns.empty() ? 0 : 1) : work.particles;
        const double cost = prepareOnDevice ? impl.expectedTotal : double(particles);
        std::vector<PbvrFlatPackage> spans;
        if (f.flat && !spansOnDevice) {
            f.prefix = &work.prefix;
            f.prefixVersion = work.prefixVersion;
            for (uint64_t start = 0; start < particles; start += spanStep)
                spans.push_back({cl_uint(start), cl_uint(start >> 32), cl_uint(std::min(spanStep, particles - start)),
                                 cl_uint(repetition)});
        }
        if (!prepareOnDevice) stats.particles += particles;
        clock.lap(stats.phases.counts);
        if (particles == 0) {
            const uint64_t empty64 = UINT64_MAX;
            f.pass = 0;
            target.fill(impl.resourcesFor(target).depthColour, &empty64, sizeof(empty64), 0,
                        f.subpixels * sizeof(cl_ulong));
        }
        if (particles > 0) {
            for (int pass : atomic64 ? std::vector<int>{0} : std::vector<int>{1, 2}) {
                f.pass = pass;
                Graph *graph = nullptr;
                const Task task = impl.taskFor(pass, f.flat, prepareOnDevice, transformed, calibrated,
                                               settings.classification == PbvrClassification::Pre, graph);
                // With several devices the event is split (tier one divides the packages by
                // throughput); each device has its own z-buffer, merged into the first device's
                // by the kernel's own rule, the smaller (depth bits, colour) key, so the result
                // is the one-device buffer bit for bit.
                const bool split = impl.executor.deviceCount() > 1;
                Event event(*graph, "pbvr repetition " + std::to_string(repetition));
                if (spansOnDevice)
                    event.add(task, spanRuns);
                else if (f.flat)
                    event.add(task, spans);
                else if (cellsOnDevice)
                    event.add(task, ranges);
                else
                    event.add(task, work.packages);
                event.cost(cost).splittable(split);
                clock.lap(stats.phases.counts);
                RunReport passReport = impl.executor.run(event);
                clock.lap(stats.phases.dispatch);
                if (passReport.outcome != RunOutcome::Drained)
                    throw std::runtime_error("pbvr: the dispatcher stopped a pass early (" +
                                             passReport.describeOutcome() + ")");
                if (passReport.placement.empty())
                    throw std::runtime_error("pbvr: the dispatcher's report places no package");
                std::vector<DeviceContext *> ran;
                for (const PlacementRecord &record : passReport.placement) {
                    DeviceContext *device = &impl.executor.device(record.device);
                    if (std::find(ran.begin(), ran.end(), device) == ran.end()) ran.push_back(device);
                }
                // The second pass generates the first's particles again: counted once.
                if (spansOnDevice && pass != 2) stats.particles += impl.scannedTotal(*ran.front());
                impl.mergePass(target, ran, pass, split);
                clock.lap(stats.phases.readback);
                total.append(passReport);
            }
        }
        if (superimposeOnDevice) {
            impl.superimposeOnDevice(target, settings);
        } else {
            target.read(impl.resources.at(&target).depthColour, depth.data(), f.subpixels * sizeof(uint64_t));
            clock.lap(stats.phases.readback);
            pbvrSuperimpose(depth, impl.table, settings, sum);
        }
        clock.lap(stats.phases.superimpose);
        ++stats.repetitions;
        // A budgeted frame: the repetitions run by the deadline are a complete ensemble of fewer
        // members, a noisier image but a whole one.
        if (settings.deadline && std::chrono::steady_clock::now() >= *settings.deadline) break;
    }
    if (cellsOnDevice) stats.particles = impl.deviceParticleTotal();
    const float inverse = 1.0f / float(stats.repetitions);
    RgbaImage image;
    if (superimposeOnDevice && impl.encoded.wanted) {
        // The mean over the repetitions and the conversion on the device; only the file's
        // pixels come back, and renderEncoded takes them from impl.encoded.
        impl.encoded.result = impl.encoded.encoder.encode(target, impl.resources.at(&target).imageSum, settings.width,
                                                          settings.height, *impl.encoded.wanted, inverse);
        impl.depthPending = &target;
        clock.lap(stats.phases.superimpose);
    } else {
        if (superimposeOnDevice) {
            sum.resize(size_t(settings.width) * size_t(settings.height));
            target.read(impl.resources.at(&target).imageSum, sum.data(), sum.size() * sizeof(glm::vec4));
            impl.depthPending = &target;
            clock.lap(stats.phases.superimpose);
        }
        image = RgbaImage(settings.width, settings.height);
        for (size_t i = 0; i < sum.size(); ++i) image.pixels[i] = sum[i] * inverse;
        clock.lap(stats.phases.superimpose);
    }
    stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    if (report) *report = std::move(total);
    if (statistics) *statistics = stats;
    return image;
}

EncodedImage PbvrRenderer::renderEncoded(const PbvrSettings &settings, PixelEncoding encoding, RunReport *report,
                                         PbvrStatistics *statistics) {
    return impl_->encoded.run(encoding, [&] { return render(settings, report, statistics); },
                              [&](const RgbaImage &image) { return encodeImage(image, encoding); });
}

DeviceImageEncoder &PbvrRenderer::readbackEncoder() { return impl_->encoded.encoder; }

}  // namespace tierflow
