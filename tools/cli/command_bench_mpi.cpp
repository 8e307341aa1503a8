#include "tools/cli/command_bench_mpi.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <optional>

#include "dispatcher/executor.h"
#include "host/core/input_error.h"
#include "host/mpi/mpi_render.h"
#include "host/scene/device_tuning.h"
#include "host/scene/scene.h"
#include "tools/bench/bench_report.h"
#include "tools/cli/cli_common.h"

namespace tierflow::cli {

namespace fs = std::filesystem;

namespace {

/// Per rank, the medians over the timed frames of what RankedFrame reports.
struct RankMedians {
    double share = 0.0, seconds = 0.0, kernelSeconds = 0.0, mpiSeconds = 0.0;
    uint64_t firstItem = 0, endItem = 0;
};

std::vector<RankMedians> rankMedians(const std::vector<RankedFrame> &frames, int rankCount) {
    std::vector<RankMedians> medians(static_cast<size_t>(rankCount));
    for (int r = 0; r < rankCount; ++r) {
        std::vector<double> shares, seconds, kernels, mpi;
        for (const RankedFrame &frame : frames) {
            const RankShare &share = frame.ranks.at(size_t(r));
            shares.push_back(share.share);
            seconds.push_back(share.seconds);
            kernels.push_back(share.kernelSeconds);
            mpi.push_back(share.mpiSeconds);
        }
        const RankShare &last = frames.back().ranks.at(size_t(r));
        medians[size_t(r)] = {bench::median(shares), bench::median(seconds), bench::median(kernels), bench::median(mpi),
                              last.firstItem, last.endItem};
    }
    return medians;
}

}  // namespace

// About 110 lines, kept whole: one sequence of collective phases (options, devices, scene,
// frames, the report) whose steps share the rank's state.
int benchOverRanks(const RankedBenchOptions &options) {
    Ranks ranks;
    try {
        std::optional<Scene> scene;
        std::optional<Executor> executor;
        std::optional<DeviceTuning> tuning;
        std::optional<bench::Metadata> metadata;
        fs::path data, sceneFile;
        ranks.phase("checking the options", [&] {
            if (options.suites != "multidevice")
                throw InputError("--suite: only multidevice runs under mpirun (README 'Running under MPI'), not '" +
                                 options.suites + "'");
            data = resolveDataFolder(options.data);
            std::error_code error;
            if (!fs::is_directory(data / "scenes", error))
                throw InputError(data.string() + ": not a tierflow data folder (no scenes/; use --data or TIERFLOW_DATA)");
            sceneFile = options.scene.empty() ? data / "scenes" / "default.json" : options.scene;
            if (!fs::is_regular_file(sceneFile, error)) throw InputError(sceneFile.string() + ": scene file not found");
            // --quick: a CI-sized frame (seconds on two cores for every rank together).
            std::vector<std::string> sets;
            if (options.quick) sets = {"image.width=96", "image.height=96"};
            scene = loadScene(sceneFile, sets);
        });
        ranks.phase("selecting devices", [&] {
            std::vector<Device> devices = selectDevices(options.device);
            tuning = tuningFor(devices.front());
            ExecutorOptions executorOptions;
            applyTuning(*tuning, executorOptions);
            executor.emplace(devices, executorOptions);
            metadata = bench::collectMetadata(devices.front(), options.quick);
        });
        const int warmup = options.quick ? 1 : 2, timed = options.quick ? 3 : 5;
        RankedRenderer renderer(ranks, *executor, *scene, *tuning);
        std::vector<RankedFrame> frames;
        const auto started = std::chrono::steady_clock::now();
        for (int frame = 0; frame < warmup + timed; ++frame) {
            RankedFrame rendered = renderer.render(std::nullopt);
            if (frame >= warmup) frames.push_back(std::move(rendered));
        }
        const double suiteSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
        std::string names;
        for (size_t d = 0; d < executor->deviceCount(); ++d) names += (d ? " + " : "") + executor->device(d).caps().name;
        // Every rank's device names on rank 0 (gathered as characters).
        std::vector<double> characters(names.begin(), names.end());
        const std::vector<double> allCharacters = ranks.gatherInOrder(characters);
        const std::vector<double> lengths = ranks.allGather(double(names.size()));
        const std::vector<double> deviceCounts = ranks.allGather(double(executor->deviceCount()));

        ranks.phase("writing the report", [&] {
            if (!ranks.root()) return;
            std::vector<double> frameSeconds, kernelSeconds;
            for (const RankedFrame &frame : frames) {
                frameSeconds.push_back(frame.frameSeconds);
                double longest = 0.0;  // the ranks run side by side: the longest rank's kernels
                for (const RankShare &share : frame.ranks) longest = std::max(longest, share.kernelSeconds);
                kernelSeconds.push_back(longest);
            }
            const std::vector<RankMedians> medians = rankMedians(frames, ranks.size());
            bench::SuiteResult result;
            result.suite = "multidevice";
            bench::Table perRank{"ranks",
                                 "Each rank's part of a frame over " + std::to_string(ranks.size()) + " ranks (" +
                                     sceneFile.filename().string() + ")",
                                 {"rank", "devices", "device_names", "share", "first_item", "end_item", "seconds",
                                  "kernel_seconds", "mpi_seconds"},
                                 {},
                                 {"medians over the timed frames; items: cells (PBVR), package rows (ray casting) or "
                                  "the first light's sweep units (global illumination), of the last frame; "
                                  "mpi_seconds: inside MPI calls, waiting on the other ranks included"}};
            size_t offset = 0;
            for (int r = 0; r < ranks.size(); ++r) {
                const size_t length = size_t(lengths[size_t(r)]);
                std::string rankNames;
                for (size_t i = 0; i < length; ++i) rankNames += char(allCharacters[offset + i]);
                offset += length;
                const RankMedians &m = medians[size_t(r)];
                perRank.row({int64_t(r), int64_t(deviceCounts[size_t(r)]), rankNames, m.share, int64_t(m.firstItem),
                             int64_t(m.endItem), m.seconds, m.kernelSeconds, m.mpiSeconds});
            }
            bench::Table framesTable = bench::framesTable("Warm frames over MPI ranks");
            bench::addFrame(framesTable, sceneFile.stem().string(), "mpi ranks", "ranks", double(ranks.size()),
                            bench::median(frameSeconds), bench::median(kernelSeconds), "generations");
            result.tables = {perRank, framesTable};
            result.extra = {{"ranks", ranks.size()}, {"warmup_frames", warmup}, {"timed_frames", timed},
                            {"scene", sceneFile.string()}};
            std::printf("tierflow bench%s over %d ranks, rank 0 on %s; results in %s\n", options.quick ? " --quick" : "",
                        ranks.size(), metadata->device.c_str(), options.out.string().c_str());
            bench::printSuite(result);
            bench::writeSuite(options.out, *metadata, result);
            nlohmann::json framesRows = result.tables.back().toJson()["rows"];
            for (nlohmann::json &row : framesRows) row["suite"] = "multidevice";
            const nlohmann::json summary = {
                {"metadata", metadata->toJson()},
                {"suites", {{{"suite", "multidevice"}, {"status", "ok"}, {"seconds", suiteSeconds}}}},
                {"frames", framesRows}};
            writeTextAtomically(options.out / "bench.json", summary.dump(2) + "\n", "benchmark summary");
        });
        return 0;
    } catch (const RankFailure &failure) {
        if (failure.reportedHere()) throw std::runtime_error(failure.what());
        return kExitError;
    }
}

}  // namespace tierflow::cli
