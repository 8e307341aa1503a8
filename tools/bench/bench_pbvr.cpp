// The PBVR benchmark: thesis tables 6.3 to 6.5 (time per frame over particle budgets, regrouping
// off against chunks and flat, on the head and ablation grids) and the accuracy of the calibrated
// density against the tetrahedral ray caster.
//
//   tierflow_bench_pbvr [--suite regrouping|chunk-size|accuracy|all] [--device D] [--quick]
//                       [--mesh NAME | FILE | NAME=FILE.vtu[@TF.json] | NAME=graded[:N]]... [--particles 1e6,4e6] [--chunk-sizes 64,256]
//                       [--span-particles N] [--repeats N] [--width W] [--subpixel-level L] [--thesis]
//                       [--csv FILE] [--json FILE]
//
// regrouping  per grid and budget p_max, for off, chunks (K) and flat (K), flat once more with its
//             counts, prefix sum and spans made on the device (device-prepared): the median frame time
//             and kernel time (profiling events) over N repeats after one warm-up; the mean host
//             time outside Executor::run (counts, packages, z-buffer readback, superimposition)
//             and the time inside it (uploads, launches, kernels); generations and packages; the
//             particles per work-item of the first generation (max, mean) and the warp
//             divergence (mean over 32 consecutive packages of max / mean particles), which is
//             what off pays on a 32-wide GPU for a graded grid; the speed-ups over off in frame
//             and kernel time. Every mode must give the image of off.
// chunk-size  the graded grid (the last --mesh) at the largest budget, chunks and flat over K.
// accuracy    calibrated density on a small box mesh against renderTetraRaycastReference (rays at
//             8 x 8 positions per pixel): time, RMSE and PSNR over subpixel level l and
//             repetitions R, and the least-squares slope of log RMSE over log particles per pixel
//             (all repetitions), which is -0.5 for pure Monte-Carlo noise until the floor of the
//             method's bias.
// Grids: --mesh repeatable; default the files of data/make-pbvr-meshes.sh in data/generated-meshes/
// that exist (head-300k, head-1250k, ablation), else (and always with --quick) the procedural
// graded grid. --csv writes
// every table to one file (each headed by its "# table:" and metadata lines), --json one document
// with the metadata (device, driver, build type, ...) and all tables.

#include "tools/bench/bench_pbvr.h"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <utility>
#include <string>
#include <vector>

#include "dispatcher/executor.h"
#include "host/core/input_error.h"
#include "host/pbvr/pbvr.h"
#include "host/io/mesh_io.h"
#include "host/pbvr/tetra_raycast_reference.h"
#include "host/core/transfer_function.h"
#include "tools/bench/bench_report.h"
#include "tools/cli/cli_common.h"

namespace tierflow::bench {

namespace {

namespace fs = std::filesystem;

struct GridSpec {
    std::string name;
    fs::path file;  // empty: the procedural graded grid
    fs::path transferFunction;
    int cubesPerAxis = 0;  // the procedural grid: 0 for the default size
};

struct PbvrBenchOptions {
    std::string suite = "all";
    std::string device;
    bool quick = false, thesis = false;
    std::vector<std::string> meshes;
    std::vector<double> particles;
    std::vector<unsigned> chunkSizes;
    unsigned repeats = 3;
    uint32_t spanParticles = PbvrSettings{}.spanParticles;
    int width = 256;
    int subpixelLevel = 2;
    fs::path csv, json;
};

TransferFunction heatTransferFunction() {
    TransferFunction tf;
    tf.color = {{0.0, glm::dvec3(0.1, 0.2, 0.9)}, {0.5, glm::dvec3(0.9, 0.8, 0.2)}, {1.0, glm::dvec3(0.9, 0.1, 0.05)}};
    // Opacity 0.01 even where there is no heat, so every cell, the coarse far ones too, gets
    // particles: the ablation grid's 1000:1 imbalance only shows when the large cells are visible.
    tf.opacity = {{0.0, 0.01}, {0.15, 0.02}, {1.0, 0.9}};
    tf.name = "heat";
    return tf;
}

/// The grids of data/make-pbvr-meshes.sh, by name: the two head meshes (MRI transfer function)
/// and the graded gmsh grid "ablation" (1,214,150 cells, volumes 4.3e6:1, heat transfer function).
std::vector<GridSpec> generatedGrids() {
    const fs::path data = cli::resolveDataFolder(), generated = data / "generated-meshes";
    const fs::path head = data / "transfer-functions" / "mri-head.json";
    return {{"head-300k", generated / "head-300k.vtu", head},
            {"head-1250k", generated / "head-1250k.vtu", head},
            {"ablation", generated / "ablation.vtk", fs::path()}};
}

std::vector<GridSpec> gridsOf(const PbvrBenchOptions &options) {
    std::vector<GridSpec> grids;
    for (const std::string &spec : options.meshes) {
        const size_t equals = spec.find('=');
        if (equals == std::string::npos) {  // a generated grid by name, or a mesh file named by its stem
            const std::vector<GridSpec> known = generatedGrids();
            const auto found = std::find_if(known.begin(), known.end(), [&](const GridSpec &g) { return g.name == spec; });
            if (found == known.end() && fs::is_regular_file(spec)) {
                grids.push_back({fs::path(spec).stem().string(), spec, {}});
                continue;
            }
            if (found == known.end())
                throw InputError("--mesh: '" + spec + "' is neither a generated grid (head-300k, head-1250k, ablation) "
                                 "nor a mesh file; or use NAME=FILE.vtu[@TF.json] or NAME=graded[:N]");
            if (!fs::exists(found->file))
                throw InputError("--mesh: " + found->file.string() + " is missing; run data/make-pbvr-meshes.sh");
            grids.push_back(*found);
            continue;
        }
        if (equals == 0) throw InputError("--mesh: expected NAME=FILE.vtu[@TF.json], got '" + spec + "'");
        GridSpec grid{spec.substr(0, equals), spec.substr(equals + 1), {}};
        if (grid.file == "graded") grid.file.clear();  // the procedural graded grid
        if (grid.file.string().rfind("graded:", 0) == 0) {  // graded:N, N^3 cubes of 6 cells
            const std::string cubes = grid.file.string().substr(7);
            grid.cubesPerAxis = std::atoi(cubes.c_str());
            if (grid.cubesPerAxis < 1 || grid.cubesPerAxis > 256)
                throw InputError("--mesh: graded:N needs N in [1, 256], got '" + cubes + "'");
            grid.file.clear();
        }
        const std::string file = grid.file.string();
        if (const size_t at = file.rfind('@'); at != std::string::npos) {
            grid.transferFunction = file.substr(at + 1);
            grid.file = file.substr(0, at);
        }
        grids.push_back(grid);
    }
    if (!grids.empty()) return grids;
    // CI-sized: the procedural grid alone, even where the generated grids exist.
    if (options.quick) return {{"graded-25k", {}, {}}};
    for (const GridSpec &grid : generatedGrids())
        if (fs::exists(grid.file)) grids.push_back(grid);
    if (grids.empty()) grids.push_back({"graded-83k", {}, {}});  // 24^3 cubes
    return grids;
}

TetraMesh loadGrid(const GridSpec &grid, int cellsPerAxis) {
    if (!grid.file.empty()) return readTetraMesh(grid.file);
    if (grid.cubesPerAxis > 0) cellsPerAxis = grid.cubesPerAxis;
    return makeGradedMesh({cellsPerAxis, cellsPerAxis, cellsPerAxis}, glm::dvec3(-1.0), glm::dvec3(1.0), 1000.0,
                          [](glm::dvec3 p) { return std::exp(-1.5 * glm::dot(p + 1.0, p + 1.0)); });
}

/// A view of the whole mesh from the (+x, +y, +z) side, its bounding sphere filling the image.
Camera cameraFor(const TetraMesh &mesh) {
    const auto box = mesh.bounds();
    const glm::dvec3 centre = 0.5 * (box[0] + box[1]);
    const double radius = 0.5 * glm::length(box[1] - box[0]);
    Camera camera;
    camera.target = centre;
    camera.fovYDegrees = 30.0;
    camera.eye = centre + glm::normalize(glm::dvec3(0.6, 0.45, 0.66)) * radius / std::sin(15.0 * 3.14159265358979 / 180.0);
    camera.up = {0.0, 0.0, 1.0};
    return camera;
}

std::string modeName(PbvrRegrouping mode, unsigned k) {
    return mode == PbvrRegrouping::Off ? "off" : std::string(to_string(mode)) + " K=" + std::to_string(k);
}

struct FrameResult {
    RepeatedTiming timing;
    size_t generations = 0, packages = 0;
    uint64_t particles = 0;
    PbvrHostPhases phases;  // mean over the timed runs
    RgbaImage image;
};

/// `progressive`: each call renders the next repetition (firstRepetition advancing from
/// `settings.firstRepetition`, as a progressively refined view does), so its counts are new every
/// frame and what differs is where they are prepared.
FrameResult timeFrame(PbvrRenderer &renderer, const PbvrSettings &settings, unsigned repeats,
                      bool progressive = false) {
    FrameResult result;
    unsigned calls = 0;
    result.timing = timeRepeated(repeats, [&] {
        RunReport report;
        PbvrStatistics stats;
        PbvrSettings frameSettings = settings;
        if (progressive) frameSettings.firstRepetition += int(calls);
        result.image = renderer.render(frameSettings, &report, &stats);
        result.generations = report.generations;
        result.packages = report.packagesRun();
        result.particles = stats.particles;
        if (calls++ > 0) {  // the first call is the warm-up
            result.phases.counts += stats.phases.counts;
            result.phases.dispatch += stats.phases.dispatch;
            result.phases.readback += stats.phases.readback;
            result.phases.superimpose += stats.phases.superimpose;
        }
        return report;
    });
    const double timed = double(std::max(calls, 2u) - 1);
    result.phases = {result.phases.counts / timed, result.phases.dispatch / timed, result.phases.readback / timed,
                     result.phases.superimpose / timed};
    return result;
}

/// The particles per work-item of the first generation as the dispatcher hands them out:
/// work-item i takes package i, so 32 consecutive packages share a warp. `divergence` is the
/// mean over warps of max / mean particles, the factor by which the warp's slowest item
/// stretches its time over a balanced one (1 for equal loops).
struct PackageBalance {
    uint32_t maxParticles = 0;
    double meanParticles = 0.0, divergence = 1.0;
};

PackageBalance packageBalance(const std::vector<uint32_t> &counts, PbvrRegrouping mode, uint32_t chunk) {
    std::vector<uint32_t> work;
    if (mode == PbvrRegrouping::Flat) {
        uint64_t total = 0;
        for (uint32_t c : counts) total += c;
        for (uint64_t start = 0; start < total; start += chunk) work.push_back(uint32_t(std::min<uint64_t>(chunk, total - start)));
    } else {
        for (uint32_t c : counts)
            if (c > 0) work.push_back(mode == PbvrRegrouping::Chunks ? std::min(c, chunk) : c);
    }
    PackageBalance balance;
    if (work.empty()) return balance;
    double sum = 0.0, divergenceSum = 0.0;
    size_t warps = 0;
    for (size_t begin = 0; begin < work.size(); begin += 32) {
        const size_t end = std::min(work.size(), begin + 32);
        uint32_t warpMax = 0;
        double warpSum = 0.0;
        for (size_t i = begin; i < end; ++i) {
            warpMax = std::max(warpMax, work[i]);
            warpSum += work[i];
        }
        sum += warpSum;
        balance.maxParticles = std::max(balance.maxParticles, warpMax);
        divergenceSum += double(warpMax) / (warpSum / double(end - begin));
        ++warps;
    }
    balance.meanParticles = sum / double(work.size());
    balance.divergence = divergenceSum / double(warps);
    return balance;
}

double imageRmse(const RgbaImage &a, const RgbaImage &b) {
    double sum = 0.0;
    for (size_t i = 0; i < a.pixels.size(); ++i)
        for (int k = 0; k < 4; ++k) {
            const double e = double(a.pixels[i][k]) - double(b.pixels[i][k]);
            sum += e * e;
        }
    return std::sqrt(sum / (4.0 * double(a.pixels.size())));
}

void regroupingSuite(Executor &executor, const PbvrBenchOptions &options, std::vector<Table> &tables, Table &frames) {
    const std::vector<GridSpec> grids = gridsOf(options);
    for (const GridSpec &grid : grids) {
        const TetraMesh mesh = loadGrid(grid, options.quick ? 16 : 24);
        const TransferFunction tf =
            grid.transferFunction.empty() ? heatTransferFunction() : readTransferFunction(grid.transferFunction);
        double smallest = mesh.cellVolume(0), largest = smallest;
        for (size_t c = 0; c < mesh.cellCount(); ++c) {
            smallest = std::min(smallest, mesh.cellVolume(c));
            largest = std::max(largest, mesh.cellVolume(c));
        }
        PbvrRenderer renderer(executor, mesh, tf);
        PbvrSettings settings;
        settings.camera = cameraFor(mesh);
        settings.width = settings.height = options.width;
        settings.subpixelLevel = options.subpixelLevel;
        settings.background = {0.0, 0.0, 0.0, 1.0};
        settings.spanParticles = options.spanParticles;
        Table table;
        table.id = "regrouping_" + grid.name;
        table.title = "PBVR time per frame, " + grid.name + " (" + std::to_string(mesh.cellCount()) +
                      " cells), regrouping off vs chunks vs flat (thesis tables 6.3 to 6.5)";
        table.columns = {"p_max",          "mode",           "ms_per_frame", "kernel_ms",      "host_ms",
                         "counts_ms",      "readback_ms",    "superimpose_ms", "dispatch_ms",  "generations",
                         "packages",       "particles",      "item_max",     "item_mean",      "warp_divergence",
                         "speedup_vs_off", "kernel_speedup_vs_off", "same_image"};
        table.notes.push_back("ms_per_frame: median wall time of a frame; kernel_ms: median kernel time (profiling "
                              "events); host_ms: mean host time outside Executor::run (counts, packages, z-buffer "
                              "readback, superimposition); dispatch_ms: mean time inside Executor::run (uploads, "
                              "launches, kernels); mode: off, chunks and flat prepared on the host (counts, "
                              "prefix sum and spans uploaded), flat device-prepared (counts, prefix sum and spans "
                              "made on the device), and both progressive (a new repetition per frame, so new counts; same_image "
                              "compares the two progressive rows); counts_ms, readback_ms, superimpose_ms: the parts of host_ms (superimpose_ms "
                              "holds the image read after a device superimposition); item_max, item_mean: particles per work-item of the first "
                              "generation; warp_divergence: their max / mean over 32 consecutive packages, averaged");
        const unsigned k = options.chunkSizes.empty() ? 256u : options.chunkSizes.front();
        const std::vector<uint8_t> visible = pbvrVisibleCells(mesh, tf);
        for (double budget : options.particles) {
            settings.particleBudget = budget;
            // The counts of repetition 0, as the renderer draws them, for the balance columns.
            const std::vector<uint32_t> counts =
                pbvrCellCounts(pbvrExpectedCounts(mesh, visible, settings), settings, 0);
            uint32_t cellMax = 0;
            uint64_t cellSum = 0, cellsWithParticles = 0;
            for (uint32_t c : counts) {
                cellMax = std::max(cellMax, c);
                cellSum += c;
                cellsWithParticles += c > 0 ? 1 : 0;
            }
            std::ostringstream cellNote;
            cellNote << "p_max " << budget << ": particles per cell max " << cellMax << ", mean "
                     << double(cellSum) / double(std::max<uint64_t>(cellsWithParticles, 1)) << " over the "
                     << cellsWithParticles << " cells with particles";
            table.notes.push_back(cellNote.str());
            RgbaImage offImage;
            double offSeconds = 0.0, offKernelSeconds = 0.0;
            // Flat twice: its counts, prefix sum and spans made on the host (uploaded), then on
            // the device (the count scan and pbvr_flat_spans, host/pbvr/pbvr.h PbvrPreparation);
            // then both again with a new repetition per frame (progressive), whose counts the
            // renderer cannot reuse from the frame before.
            struct Variant {
                PbvrRegrouping mode;
                PbvrPreparation preparation;
                bool progressive;
            };
            const Variant variants[] = {{PbvrRegrouping::Off, PbvrPreparation::Host, false},
                                        {PbvrRegrouping::Chunks, PbvrPreparation::Host, false},
                                        {PbvrRegrouping::Flat, PbvrPreparation::Host, false},
                                        {PbvrRegrouping::Flat, PbvrPreparation::Device, false},
                                        {PbvrRegrouping::Flat, PbvrPreparation::Host, true},
                                        {PbvrRegrouping::Flat, PbvrPreparation::Device, true}};
            RgbaImage progressiveImage;
            for (const auto &[mode, preparation, progressive] : variants) {
                settings.regrouping = mode;
                settings.preparation = preparation;
                settings.chunkParticles = k;
                // Progressive frames start past the repetitions the other rows cached.
                settings.firstRepetition = progressive ? 1000 : 0;
                const FrameResult frame = timeFrame(renderer, settings, options.repeats, progressive);
                if (mode == PbvrRegrouping::Off) {
                    offImage = frame.image;
                    offSeconds = frame.timing.wallSeconds;
                    offKernelSeconds = frame.timing.deviceSeconds;
                }
                const std::string name = modeName(mode, k) +
                                         (preparation == PbvrPreparation::Device ? " device-prepared" : "") +
                                         (progressive ? " progressive" : "");
                // Progressive frames end on another repetition than off's: compared with each other.
                if (progressive && preparation == PbvrPreparation::Host) progressiveImage = frame.image;
                const RgbaImage &sameAs = progressive ? progressiveImage : offImage;
                addFrame(frames, "PBVR " + grid.name + " (" + std::to_string(mesh.cellCount()) + " cells)",
                         name, "particles", budget, frame.timing.wallSeconds, frame.timing.deviceSeconds,
                         frame.timing.executorMode);
                const PbvrHostPhases &phases = frame.phases;
                const PackageBalance balance = packageBalance(counts, mode, k);
                table.row({budget, name, frame.timing.wallSeconds * 1e3, frame.timing.deviceSeconds * 1e3,
                           (phases.counts + phases.readback + phases.superimpose) * 1e3, phases.counts * 1e3,
                           phases.readback * 1e3, phases.superimpose * 1e3, phases.dispatch * 1e3,
                           int64_t(frame.generations), int64_t(frame.packages), int64_t(frame.particles),
                           int64_t(balance.maxParticles), balance.meanParticles, balance.divergence,
                           offSeconds / frame.timing.wallSeconds,
                           frame.timing.deviceSeconds > 0.0 ? offKernelSeconds / frame.timing.deviceSeconds : 0.0,
                           std::string(frame.image.pixels == sameAs.pixels ? "yes" : "NO")});
                std::fprintf(stderr,
                             "  %s p_max %.3g %s: frame %.1f ms, kernels %.2f ms; host phases: counts %.2f, "
                             "dispatch %.2f, readback %.2f, superimpose %.2f ms\n",
                             grid.name.c_str(), budget, name.c_str(), frame.timing.wallSeconds * 1e3,
                             frame.timing.deviceSeconds * 1e3, phases.counts * 1e3, phases.dispatch * 1e3,
                             phases.readback * 1e3, phases.superimpose * 1e3);
            }
        }
        std::ostringstream note;
        note << "cell volumes span " << largest / smallest << ":1; image " << options.width << "x" << options.width
             << ", l = " << options.subpixelLevel << ", budget density, rejection; median of " << options.repeats
             << " after a warm-up";
        table.notes.push_back(note.str());
        tables.push_back(std::move(table));
    }
}

void chunkSizeSuite(Executor &executor, const PbvrBenchOptions &options, std::vector<Table> &tables) {
    const GridSpec grid = gridsOf(options).back();
    const TetraMesh mesh = loadGrid(grid, options.quick ? 16 : 24);
    const TransferFunction tf =
        grid.transferFunction.empty() ? heatTransferFunction() : readTransferFunction(grid.transferFunction);
    PbvrRenderer renderer(executor, mesh, tf);
    PbvrSettings settings;
    settings.camera = cameraFor(mesh);
    settings.width = settings.height = options.width;
    settings.subpixelLevel = options.subpixelLevel;
    settings.particleBudget = *std::max_element(options.particles.begin(), options.particles.end());
    settings.spanParticles = options.spanParticles;
    Table table;
    table.id = "chunk_size_" + grid.name;
    table.title = "PBVR chunk size K, " + grid.name + ", p_max " + std::to_string(int64_t(settings.particleBudget));
    table.columns = {"mode", "K", "ms_per_frame", "kernel_ms", "host_ms", "generations", "packages"};
    const auto hostSeconds = [](const FrameResult &frame) {
        return frame.phases.counts + frame.phases.readback + frame.phases.superimpose;
    };
    settings.regrouping = PbvrRegrouping::Off;
    const FrameResult off = timeFrame(renderer, settings, options.repeats);
    table.row({std::string("off"), int64_t(0), off.timing.wallSeconds * 1e3, off.timing.deviceSeconds * 1e3,
               hostSeconds(off) * 1e3, int64_t(off.generations), int64_t(off.packages)});
    for (PbvrRegrouping mode : {PbvrRegrouping::Chunks, PbvrRegrouping::Flat})
        for (unsigned k : options.chunkSizes) {
            settings.regrouping = mode;
            settings.chunkParticles = k;
            const FrameResult frame = timeFrame(renderer, settings, options.repeats);
            table.row({std::string(to_string(mode)), int64_t(k), frame.timing.wallSeconds * 1e3,
                       frame.timing.deviceSeconds * 1e3, hostSeconds(frame) * 1e3, int64_t(frame.generations),
                       int64_t(frame.packages)});
            std::fprintf(stderr, "  %s K=%u: %.1f ms\n", std::string(to_string(mode)).c_str(), k,
                         frame.timing.wallSeconds * 1e3);
        }
    tables.push_back(std::move(table));
}

void accuracySuite(Executor &executor, const PbvrBenchOptions &options, std::vector<Table> &tables) {
    const TetraMesh mesh = makeBoxMesh({8, 8, 8}, glm::dvec3(-0.5), glm::dvec3(0.5), [](glm::dvec3 p) {
        return 0.5 + 0.45 * p.x + 0.3 * std::sin(3.0 * p.y) * p.z;
    });
    TransferFunction tf;
    tf.color = {{0.0, glm::dvec3(0.0, 0.2, 1.0)}, {0.5, glm::dvec3(0.2, 1.0, 0.3)}, {1.0, glm::dvec3(1.0, 0.3, 0.0)}};
    tf.opacity = {{0.0, 0.0}, {0.3, 0.1}, {1.0, 0.9}};
    PbvrSettings settings;
    settings.camera.eye = {0.7, 0.5, 2.8};
    settings.width = settings.height = options.quick ? 16 : 32;
    settings.background = {0.0, 0.0, 0.0, 1.0};
    settings.density = PbvrDensity::Calibrated;
    TetraRaycastSettings rays = TetraRaycastSettings::fromPbvr(settings);
    rays.raysPerPixelAxis = 8;
    const RgbaImage reference = renderTetraRaycastReference(mesh, tf, rays);
    PbvrRenderer renderer(executor, mesh, tf);
    Table table;
    table.id = "accuracy";
    table.title = "Calibrated PBVR against the tetrahedral ray caster (" + std::to_string(mesh.cellCount()) + " cells, " +
                  std::to_string(settings.width) + "x" + std::to_string(settings.height) + ")";
    table.columns = {"l", "R", "particles", "particles_per_pixel", "seconds", "rmse", "psnr_db"};
    const std::vector<int> levels = options.quick ? std::vector<int>{1, 2, 4} : std::vector<int>{1, 2, 4, 8, 16};
    const std::vector<int> repetitions = options.quick ? std::vector<int>{1, 4} : std::vector<int>{1, 4, 16, 64};
    std::vector<double> logDensity, logError;
    double floorError = 1e30;
    for (int level : levels)
        for (int r : repetitions) {
            settings.subpixelLevel = level;
            settings.repetitions = r;
            PbvrStatistics stats;
            renderer.render(settings);  // warm-up: kernel build
            const RgbaImage image = renderer.render(settings, nullptr, &stats);
            const double error = imageRmse(image, reference);
            const double perPixel = double(stats.particles) / double(settings.width * settings.height);
            table.row({int64_t(level), int64_t(r), int64_t(stats.particles), perPixel, stats.seconds, error,
                       20.0 * std::log10(1.0 / error)});
            logDensity.push_back(std::log(perPixel));
            logError.push_back(std::log(error));
            floorError = std::min(floorError, error);
        }
    const auto slopeOf = [](const std::vector<double> &x, const std::vector<double> &y) {
        const double n = double(x.size());
        double sx = 0, sy = 0, sxx = 0, sxy = 0;
        for (size_t i = 0; i < x.size(); ++i) {
            sx += x[i];
            sy += y[i];
            sxx += x[i] * x[i];
            sxy += x[i] * y[i];
        }
        return (n * sxy - sx * sy) / (n * sxx - sx * sx);
    };
    // Points well above the floor measure the noise alone.
    std::vector<double> noiseX, noiseY;
    for (size_t i = 0; i < logError.size(); ++i)
        if (logError[i] > std::log(3.0 * floorError)) {
            noiseX.push_back(logDensity[i]);
            noiseY.push_back(logError[i]);
        }
    char note[200];
    std::snprintf(note, sizeof note, "fitted slope of log RMSE over log particles per pixel: %.3f (all points), %.3f "
                  "(RMSE above 3x the smallest, %zu points); expected -0.5; smallest RMSE %.4g",
                  slopeOf(logDensity, logError), noiseX.size() >= 2 ? slopeOf(noiseX, noiseY) : 0.0, noiseX.size(),
                  floorError);
    table.notes.push_back(note);
    tables.push_back(std::move(table));
}

}  // namespace

int runPbvrBenchmark(int argc, char **argv) {
    PbvrBenchOptions options;
    CLI::App app("PBVR benchmark: regrouping tables (thesis 6.3 to 6.5) and calibrated-density accuracy",
                 argc > 0 ? argv[0] : "bench_pbvr");
    app.add_option("--suite", options.suite, "regrouping, chunk-size, accuracy or all (default)")
        ->check(CLI::IsMember({"regrouping", "chunk-size", "accuracy", "all"}));
    cli::addDeviceOption(app, options.device);
    app.add_flag("--quick", options.quick, "CI-sized: small budgets, images and grids");
    app.add_flag("--thesis", options.thesis,
                 "the GPU-sized form of tables 6.3 to 6.5: p_max 5e7 to 4e9, 512 x 512, l = 3, 5 repeats "
                 "(explicit options still win)");
    app.add_option("--mesh", options.meshes,
                   "a generated grid by name (head-300k, head-1250k, ablation: the graded gmsh grid), a mesh "
                   "FILE, NAME=FILE.vtu[@TF.json] or NAME=graded[:N] (procedural, N^3 cubes, 1000:1), repeatable "
                   "(default: the generated grids that exist)");
    app.add_option("--particles", options.particles, "p_max values, comma-separated")->delimiter(',');
    app.add_option("--chunk-sizes", options.chunkSizes, "K values, comma-separated; the first is the regrouping table's")
        ->delimiter(',');
    app.add_option("--span-particles", options.spanParticles,
                   "flat: particles per span the host uploads (default 2^18; the device cuts spans into K-particle packages)");
    app.add_option("--repeats", options.repeats, "timed runs per configuration after the warm-up (default 3)");
    app.add_option("--width", options.width, "image width and height (default 256)");
    app.add_option("--subpixel-level", options.subpixelLevel, "l (default 2)");
    return runStandaloneBenchmark(app, argc, argv, "bench_pbvr", options.csv, options.json, [&] {
        if (options.thesis) {
            if (options.particles.empty()) options.particles = {5e7, 2.5e8, 1e9, 2e9, 4e9};
            if (app.count("--width") == 0) options.width = 512;
            if (app.count("--subpixel-level") == 0) options.subpixelLevel = 3;
            if (app.count("--repeats") == 0) options.repeats = 5;
        }
        if (options.particles.empty())
            options.particles = options.quick ? std::vector<double>{2e5, 1e6} : std::vector<double>{1e6, 4e6, 1.6e7};
        if (options.chunkSizes.empty())
            options.chunkSizes = options.quick ? std::vector<unsigned>{256} : std::vector<unsigned>{256, 64, 1024, 4096};
        if (options.quick) options.width = std::min(options.width, 128);
        for (double p : options.particles)
            if (!(p >= 0.0) || !std::isfinite(p)) throw InputError("--particles: budgets must be finite and >= 0");
        for (unsigned k : options.chunkSizes)
            if (k < 1) throw InputError("--chunk-sizes: K must be at least 1");
        if (options.spanParticles < 1) throw InputError("--span-particles: must be at least 1");
        if (options.width < 1 || options.width > 16384) throw InputError("--width: must be in [1, 16384]");
        Executor executor(selectDevices(options.device));
        const Metadata metadata = collectMetadata(executor.device(0).device(), options.quick);
        std::vector<Table> tables;
        Table frames = framesTable("PBVR, warm frames over the particle budget p_max, one curve per regrouping mode");
        if (options.suite == "regrouping" || options.suite == "all") regroupingSuite(executor, options, tables, frames);
        if (options.suite == "chunk-size" || options.suite == "all") chunkSizeSuite(executor, options, tables);
        if (options.suite == "accuracy" || options.suite == "all") accuracySuite(executor, options, tables);
        if (!frames.rows.empty()) tables.push_back(std::move(frames));
        std::printf("PBVR benchmark on %s (%s, %s build)\n", metadata.device.c_str(), metadata.driver.c_str(),
                    metadata.buildType.c_str());
        for (const Table &table : tables) std::printf("%s\n", table.toText().c_str());
        writeTableFiles(tables, metadata, "pbvr", options.csv, options.json);
        return 0;
    });
}

}  // namespace tierflow::bench
