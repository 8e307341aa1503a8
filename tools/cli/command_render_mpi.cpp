#include "tools/cli/command_render_mpi.h"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <iostream>
#include <optional>

#include "dispatcher/executor.h"
#include "host/core/input_error.h"
#include "host/io/image_io.h"
#include "host/mpi/mpi_render.h"
#include "host/scene/device_tuning.h"
#include "host/scene/scene.h"
#include "tools/cli/cli_common.h"

namespace tierflow::cli {

namespace fs = std::filesystem;

int renderOverRanks(const RankedRenderOptions &options) {
    Ranks ranks;
    try {
        std::optional<Scene> scene;
        std::optional<Executor> executor;
        std::optional<DeviceTuning> tuning;
        std::string extension;
        // The one-process command's checks, on every rank, so that all of them agree to stop.
        ranks.phase("checking the options", [&] {
            if (!options.unsupported.empty())
                throw InputError(options.unsupported.front() + " is not supported under mpirun (README 'Running under MPI')");
            extension = lowercase(options.output.extension().string());
            if (extension != ".png" && extension != ".exr")
                throw InputError(options.output.string() + ": unknown image format '" + extension + "' (use .png or .exr)");
            std::error_code statusError;
            if (!fs::is_regular_file(options.scene, statusError))
                throw InputError(options.scene.string() + ": scene file not found");
            scene = loadScene(options.scene, options.sets, options.noCostLimit ? CostLimits::Lifted : CostLimits::Enforced);
            refuseOutputsOverInputs({{"-o", options.output}, {"--stats", options.stats}},
                                    sceneInputs(*scene, options.scene));
        });
        ranks.phase("selecting devices", [&] {
            ExecutorOptions executorOptions;
            executorOptions.mode = options.executor == "resident" ? ExecutorMode::Resident : ExecutorMode::Generations;
            std::vector<Device> devices = selectDevices(options.device);
            tuning = tuningFor(devices.front());
            applyTuning(*tuning, executorOptions);
            executor.emplace(devices, executorOptions);
        });
        RankedRenderer renderer(ranks, *executor, *scene, *tuning);
        const PixelEncoding encoding = extension == ".png" ? PixelEncoding::Rgba8 : PixelEncoding::Half;
        const RankedFrame frame = renderer.render(encoding);
        std::vector<std::string> deviceNames;
        for (size_t i = 0; i < executor->deviceCount(); ++i) deviceNames.push_back(executor->device(i).caps().name);
        const std::vector<double> deviceCounts = ranks.allGather(double(executor->deviceCount()));
        // Rank 0 writes; the others wait for its outcome, so a failed write is every rank's exit.
        ranks.phase("writing the outputs", [&] {
            if (!ranks.root()) return;
            OutputBatch outputs;
            if (!options.stats.empty()) {
                nlohmann::json perRank = nlohmann::json::array();
                const char *items = frame.choice.kind == RendererKind::Pbvr                  ? "cells"
                                    : frame.choice.kind == RendererKind::GlobalIllumination ? "sweep_units"
                                                                                            : "package_rows";
                for (size_t r = 0; r < frame.ranks.size(); ++r) {
                    const RankShare &share = frame.ranks[r];
                    perRank.push_back({{"rank", r},
                                       {"devices", int(deviceCounts[r])},
                                       {"share", share.share},
                                       {items, {share.firstItem, share.endItem}},
                                       {"seconds", share.seconds},
                                       {"mpi_seconds", share.mpiSeconds}});
                    if (frame.choice.kind == RendererKind::Pbvr) perRank.back()["particles"] = share.particles;
                }
                const nlohmann::json stats = {
                    {"scene", options.scene.string()},
                    {"output", options.output.string()},
                    {"device", deviceNames},
                    {"image", {{"width", frame.image.width}, {"height", frame.image.height}}},
                    {"render_seconds", frame.frameSeconds},
                    {"ranks", perRank},
                };
                createParentFolder(options.stats);
                writeTextAtomically(options.stats, stats.dump(2) + "\n", "statistics", &outputs);
            }
            createParentFolder(options.output);
            writeImage(frame.image, options.output, &outputs);
            outputs.commit();
        });
        if (ranks.root()) {
            char seconds[32];
            std::snprintf(seconds, sizeof seconds, "%.2f", frame.frameSeconds);
            std::cout << "wrote " << options.output.string() << " (" << frame.image.width << "x" << frame.image.height
                      << ") in " << seconds << " s over " << ranks.size() << " ranks on " << joinNames(deviceNames)
                      << " (rank 0)\n";
        }
        return 0;
    } catch (const RankFailure &failure) {
        if (failure.reportedHere()) throw std::runtime_error(failure.what());
        return kExitError;
    }
}

}  // namespace tierflow::cli
