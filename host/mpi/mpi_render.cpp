#include "host/mpi/mpi_render.h"

#include <algorithm>
#include <chrono>
#include <limits>

#include "host/core/input_error.h"
#include "host/illumination/illumination.h"
#include "host/io/image_io.h"
#include "host/io/mesh_io.h"
#include "host/pbvr/pbvr.h"
#include "host/raycast/raycaster.h"

namespace tierflow {

namespace {

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

/// A mesh written in pieces and how they are split over the ranks. At namespace scope rather
/// than nested in Impl: clang 15 cannot tell whether a nested struct with default member
/// initializers is default-constructible (std::optional::emplace) before Impl is complete.
struct MeshPieces {
    std::vector<std::filesystem::path> files;
    std::vector<double> shares;     // the split of the pieces over the ranks
    std::vector<size_t> firstCell;  // per rank, and the total at the end
    uint32_t cellIdBase = 0;
    double gridVolume = 0.0;
    std::array<double, 2> scalarRange{};
};

}  // namespace

struct RankedRenderer::Impl {
    Ranks &ranks;
    Executor &executor;
    Scene scene;
    DeviceTuning tuning;
    RendererChoice choice;
    TetraMesh mesh;  // PBVR scenes
    Volume volume;   // ray-cast scenes
    TransferFunction transferFunction;
    std::unique_ptr<PbvrRenderer> pbvr;
    std::unique_ptr<Raycaster> raycaster;
    std::unique_ptr<GlobalIlluminator> illuminator;
    // This rank's model for the next split: before any frame, its device count as the rate.
    DeviceEstimate estimate;
    double lastKernelSeconds = 0.0;  // this rank's kernel time in the last frame (measure)
    // A .pvtu scene: `mesh` holds this rank's pieces only, global cells [cellIdBase, + cells).
    std::optional<MeshPieces> pieces;

    Impl(Ranks &ranks, Executor &executor, const Scene &scene, DeviceTuning tuning)
        : ranks(ranks), executor(executor), scene(scene), tuning(std::move(tuning)) {
        estimate.rate = double(executor.deviceCount());
        ranks.phase("loading the scene", [&] {
            choice = chooseRenderer(this->scene, this->tuning);
            if (this->scene.mesh && !this->scene.mesh->pieces.empty()) {
                pieces.emplace();  // a bare list of pieces, as a .pvtu names them
                pieces->files = this->scene.mesh->pieces;
            } else if (this->scene.mesh && this->scene.mesh->procedural.empty() &&
                       this->scene.mesh->file.extension() == ".pvtu") {
                pieces.emplace();
                pieces->files = readPvtuPieces(this->scene.mesh->file);
            } else if (this->scene.mesh) {
                mesh = loadSceneMesh(this->scene);
            } else {
                volume = loadSceneVolume(this->scene);
            }
            transferFunction = loadSceneTransferFunction(this->scene);
        });
        if (pieces) readPieces();
    }

    /// The .pvtu, or the first of a bare list of pieces.
    std::string meshName() const {
        return scene.mesh->pieces.empty() ? scene.mesh->file.string() : scene.mesh->pieces.front().string();
    }

    /// Data where it lies: each rank reads only its contiguous run of the .pvtu's pieces (split
    /// by the ranks' estimates), then learns where its cells lie in the whole mesh, the whole
    /// grid's volume (summed in cell order, as one process sums it) and scalar range.
    void readPieces() {
        MeshPieces &p = *pieces;
        p.shares = ranks.split(double(p.files.size()), estimate).shares;
        const std::vector<size_t> counts = apportion(p.files.size(), p.shares);
        size_t first = 0;
        for (int r = 0; r < ranks.rank(); ++r) first += counts[size_t(r)];
        const size_t end = first + counts[size_t(ranks.rank())];
        ranks.phase("reading the mesh pieces", [&] {
            std::vector<TetraMesh> mine;
            for (size_t i = first; i < end; ++i) mine.push_back(readTetraMesh(p.files[i], scene.mesh->scalar));
            mesh = concatenateMeshes(mine, meshName() + " pieces " + std::to_string(first) + ".." + std::to_string(end));
        });
        const uint64_t before = ranks.sumBefore(mesh.cellCount());
        const std::vector<double> allFirst = ranks.allGather(double(before));
        const double totalCells = ranks.sum(double(mesh.cellCount()));
        ranks.phase("numbering the cells", [&] {
            if (totalCells >= 4294967296.0)
                throw InputError(meshName() + ": the pieces hold 2^32 cells or more together");
        });
        for (double f : allFirst) p.firstCell.push_back(size_t(f));
        p.firstCell.push_back(size_t(totalCells));
        p.cellIdBase = uint32_t(before);
        p.gridVolume = ranks.sumInRankOrder(pbvrCellVolumes(mesh));
        std::array<double, 2> local{std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
        for (float value : mesh.scalars) local = {std::min(local[0], double(value)), std::max(local[1], double(value))};
        p.scalarRange = ranks.range(local);
    }

    /// The split of `costs` (one per item) over the ranks, and this rank's range of items.
    std::vector<size_t> cut(const std::vector<double> &costs, std::vector<double> &shares) {
        double total = 0.0;
        for (double c : costs) total += c;
        std::vector<double> even(costs.size(), 1.0);
        const bool nothing = !(total > 0.0);  // no particle anywhere: split the items evenly
        shares = ranks.split(nothing ? double(costs.size()) : total, estimate).shares;
        return cutByShares(nothing ? even : costs, shares);
    }

    /// After a frame: this rank's measured rate (its share's cost per kernel second) and fixed
    /// cost (its wall time beyond the kernels), the model of the next frame's split.
    void measure(double cost, double seconds, double kernelSeconds) {
        lastKernelSeconds = kernelSeconds;
        if (cost <= 0.0 || kernelSeconds <= 0.0) return;
        estimate.rate = cost / kernelSeconds;
        estimate.fixedSeconds = std::max(0.0, seconds - kernelSeconds);
    }

    void renderPbvr(std::optional<PixelEncoding> encoding, RankedFrame &frame);
    void renderRaycast(std::optional<PixelEncoding> encoding, RankedFrame &frame);
    void renderGlobal(std::optional<PixelEncoding> encoding, RankedFrame &frame);
};

void RankedRenderer::Impl::renderPbvr(std::optional<PixelEncoding> encoding, RankedFrame &frame) {
    PbvrSettings settings = choice.pbvr;
    if (pieces) {
        settings.cellIdBase = pieces->cellIdBase;
        settings.gridVolume = pieces->gridVolume;
        settings.scalarRange = pieces->scalarRange;
    }
    std::vector<double> expected;
    ranks.phase("counting particles", [&] {
        validate(settings);
        const std::vector<uint8_t> visible = pbvrVisibleCells(mesh, transferFunction);
        expected = settings.density == PbvrDensity::Calibrated
                       ? pbvrCalibrate(mesh, transferFunction, visible, settings).expected
                       : pbvrExpectedCounts(mesh, visible, settings);
        if (!pbvr && mesh.cellCount() > 0) pbvr = std::make_unique<PbvrRenderer>(executor, mesh, transferFunction);
    });
    // Procedural or one file: every rank has the whole mesh and draws its cut of the cells. A
    // .pvtu: every rank draws all of its own pieces' cells, the split made when they were read.
    std::vector<double> shares;
    std::vector<size_t> bounds;
    double myCost = 0.0;
    if (pieces) {
        shares = pieces->shares;
        bounds = pieces->firstCell;
        for (double e : expected) myCost += e;
    } else {
        bounds = cut(expected, shares);
        settings.cellBegin = bounds[size_t(ranks.rank())];
        settings.cellEnd = bounds[size_t(ranks.rank()) + 1];
        for (size_t c = settings.cellBegin; c < settings.cellEnd; ++c) myCost += expected[c];
    }
    const bool drawsCells = pbvr && std::min(settings.cellEnd, mesh.cellCount()) > settings.cellBegin;

    // One repetition at a time: its z-buffer is reduced over the ranks before the next.
    const PbvrTable table = makePbvrTable(mesh, transferFunction, settings);
    std::vector<glm::vec4> sum;
    double seconds = 0.0, kernelSeconds = 0.0;
    uint64_t particles = 0;
    const int first = settings.firstRepetition, count = settings.repetitions;
    std::vector<uint64_t> keys;
    for (int repetition = first; repetition < first + count; ++repetition) {
        PbvrSettings one = settings;
        one.firstRepetition = repetition;
        one.repetitions = 1;
        ranks.phase("pbvr repetition " + std::to_string(repetition), [&] {
            const auto started = Clock::now();
            RunReport report;
            if (drawsCells) {
                PbvrStatistics statistics;
                pbvr->render(one, &report, &statistics);
                particles += statistics.particles;
                keys = pbvr->lastDepthBuffer();
            } else {
                keys.assign(size_t(one.width) * one.height * size_t(one.subpixelLevel) * one.subpixelLevel, UINT64_MAX);
            }
            seconds += secondsSince(started);
            kernelSeconds += report.deviceSeconds;
        });
        ranks.reduceNearest(keys);
        if (ranks.root()) pbvrSuperimpose(keys, table, settings, sum);
    }
    measure(myCost, seconds, kernelSeconds);
    if (ranks.root()) {
        // The mean over the repetitions as PbvrRenderer::render takes it, in float.
        const float inverse = 1.0f / float(count);
        frame.pixels = RgbaImage(settings.width, settings.height);
        for (size_t i = 0; i < sum.size(); ++i) frame.pixels.pixels[i] = sum[i] * inverse;
        if (encoding) frame.image = encodeImage(frame.pixels, *encoding);
    }
    const std::vector<double> allSeconds = ranks.allGather(seconds);
    const std::vector<double> allParticles = ranks.allGather(double(particles));  // exact below 2^53
    for (int r = 0; r < ranks.size(); ++r)
        frame.ranks.push_back({shares[size_t(r)], bounds[size_t(r)], bounds[size_t(r) + 1], allSeconds[size_t(r)], 0.0,
                               uint64_t(allParticles[size_t(r)])});
}

void RankedRenderer::Impl::renderRaycast(std::optional<PixelEncoding> encoding, RankedFrame &frame) {
    RaycastSettings settings = choice.raycast;
    settings.progress = nullptr;
    ranks.phase("preparing the ray caster", [&] {
        if (!raycaster) raycaster = std::make_unique<Raycaster>(executor, volume, transferFunction);
    });
    // Package rows of equal cost: tile rows of the tiles layout, pixel rows of the rays layout.
    const int rowUnit = settings.layout == PackageLayout::Tiles ? settings.tileSize : 1;
    const int units = (settings.height + rowUnit - 1) / rowUnit;
    std::vector<double> shares;
    const std::vector<size_t> bounds = cut(std::vector<double>(size_t(units), 1.0), shares);
    const int mine = ranks.rank();
    settings.packageRows = std::array<int, 2>{int(bounds[size_t(mine)]), int(bounds[size_t(mine) + 1])};
    RgbaImage image(settings.width, settings.height);
    double seconds = 0.0, kernelSeconds = 0.0;
    ranks.phase("ray casting", [&] {
        const auto started = Clock::now();
        if ((*settings.packageRows)[1] > (*settings.packageRows)[0]) {
            RunReport report;
            image = raycaster->render(settings, &report);
            kernelSeconds = report.deviceSeconds;
        }
        seconds = secondsSince(started);
    });
    measure(double((*settings.packageRows)[1] - (*settings.packageRows)[0]), seconds, kernelSeconds);
    std::vector<int> rowBegin, rowEnd;
    for (int r = 0; r < ranks.size(); ++r) {
        rowBegin.push_back(std::min(settings.height, int(bounds[size_t(r)]) * rowUnit));
        rowEnd.push_back(std::min(settings.height, int(bounds[size_t(r) + 1]) * rowUnit));
    }
    ranks.gatherRows(image, rowBegin, rowEnd);
    if (ranks.root()) {
        frame.pixels = std::move(image);
        if (encoding) frame.image = encodeImage(frame.pixels, *encoding);
    }
    const std::vector<double> allSeconds = ranks.allGather(seconds);
    for (int r = 0; r < ranks.size(); ++r)
        frame.ranks.push_back({shares[size_t(r)], bounds[size_t(r)], bounds[size_t(r) + 1], allSeconds[size_t(r)], 0.0});
}

// Global illumination: the volume replicated, each light's sweep cut along its fragments
// (GlobalIlluminator::renderPart), rank r rendering the fragments of its share of the pixels.
// Fragments never exchange light (cl/illumination.cl), so the cut needs no exchange while the
// sweep runs, and afterwards each rank sends only its own pixels to rank 0 (Ranks::gatherPixels):
// the image crosses MPI once per light, the least any split can send. A split across the sweep
// (bands of scan lines) would instead hand every fragment's shadow array (its depth bins, float4
// each) to the next rank once per band and serialise the ranks along the sweep.
void RankedRenderer::Impl::renderGlobal(std::optional<PixelEncoding> encoding, RankedFrame &frame) {
    RaycastSettings settings = choice.raycast;
    settings.progress = nullptr;
    ranks.phase("preparing the global illuminator", [&] {
        if (!illuminator) illuminator = std::make_unique<GlobalIlluminator>(executor, volume, transferFunction);
    });
    // Shares of the pixels, cut per light over its sweep's units by their pixel counts.
    const std::vector<double> shares = ranks.split(double(settings.width) * settings.height, estimate).shares;
    const IlluminationPart part{[&](const std::vector<double> &unitPixels) { return cutByShares(unitPixels, shares); },
                                ranks.rank()};
    PartialIllumination partial;
    double seconds = 0.0, kernelSeconds = 0.0;
    ranks.phase("global illumination", [&] {
        const auto started = Clock::now();
        RunReport report;
        partial = illuminator->renderPart(settings, choice.global, part, &report);
        kernelSeconds = report.deviceSeconds;
        seconds = secondsSince(started);
    });
    double myPixels = 0.0;
    for (const std::vector<uint16_t> &pixelPart : partial.pixelPart)
        myPixels += double(std::count(pixelPart.begin(), pixelPart.end(), uint16_t(ranks.rank())));
    measure(myPixels / double(partial.passes.size()), seconds, kernelSeconds);
    for (size_t light = 0; light < partial.passes.size(); ++light)
        ranks.gatherPixels(partial.passes[light], partial.pixelPart[light]);
    if (ranks.root()) {
        // Summed as one process sums the lights' passes, so the same bits.
        frame.pixels = std::move(partial.passes.front());
        for (size_t light = 1; light < partial.passes.size(); ++light)
            addIlluminationPass(frame.pixels, partial.passes[light]);
        if (encoding) frame.image = encodeImage(frame.pixels, *encoding);
    }
    const std::vector<double> allSeconds = ranks.allGather(seconds);
    const std::vector<size_t> &bounds = partial.unitBounds;
    for (int r = 0; r < ranks.size(); ++r)
        frame.ranks.push_back({shares[size_t(r)], bounds[size_t(r)], bounds[size_t(r) + 1], allSeconds[size_t(r)], 0.0});
}

RankedRenderer::RankedRenderer(Ranks &ranks, Executor &executor, const Scene &scene, DeviceTuning tuning)
    : impl_(std::make_unique<Impl>(ranks, executor, scene, std::move(tuning))) {}

RankedRenderer::~RankedRenderer() = default;

RankedFrame RankedRenderer::render(std::optional<PixelEncoding> encoding) {
    Impl &impl = *impl_;
    const auto started = Clock::now();
    const double mpiBefore = impl.ranks.mpiSeconds();
    RankedFrame frame;
    frame.choice = impl.choice;
    if (impl.choice.kind == RendererKind::Pbvr)
        impl.renderPbvr(encoding, frame);
    else if (impl.choice.kind == RendererKind::GlobalIllumination)
        impl.renderGlobal(encoding, frame);
    else
        impl.renderRaycast(encoding, frame);
    const std::vector<double> kernelSeconds = impl.ranks.allGather(impl.lastKernelSeconds);
    const std::vector<double> mpiSeconds = impl.ranks.allGather(impl.ranks.mpiSeconds() - mpiBefore);
    for (size_t r = 0; r < frame.ranks.size(); ++r) {
        frame.ranks[r].mpiSeconds = mpiSeconds[r];
        frame.ranks[r].kernelSeconds = kernelSeconds[r];
    }
    frame.frameSeconds = secondsSince(started);
    return frame;
}

}  // namespace tierflow
