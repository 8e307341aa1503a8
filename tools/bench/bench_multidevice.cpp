// Tier one over several devices: the same scene rendered frame after frame on each device set
// (one device, two, a GPU with the PoCL CPU, ...), with the median time per frame, the speed-up
// against the first set, each device's share of the packages, and the time spent outside the
// devices' runs (merging the parts and reading them back). Splits follow the cost model of
// dispatcher/load_balance.h, so the first frames (before anything was measured) are warm-up.
//
//   tierflow_bench_multidevice [--scene FILE] [--sets "0;1;0,1"] [--frames N] [--warmup N]
//                              [--set key=value]... [--csv FILE]
//
// Whether adding a device helps is the point of the table: a slow device whose measured fixed
// cost outlasts the others' share gets nothing, and then the pair runs as fast as the faster
// device alone (or slightly slower, for the measurement runs).

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "dispatcher/executor.h"
#include "host/illumination/illumination.h"
#include "host/core/input_error.h"
#include "host/pbvr/pbvr.h"
#include "host/raycast/raycaster.h"
#include "host/scene/device_tuning.h"
#include "host/scene/renderer_choice.h"
#include "host/scene/scene.h"

using namespace tierflow;

namespace {

using Clock = std::chrono::steady_clock;

double median(std::vector<double> values) {
    std::sort(values.begin(), values.end());
    return values.empty() ? 0.0 : values[values.size() / 2];
}

std::vector<std::string> split(const std::string &text, char separator) {
    std::vector<std::string> parts;
    std::stringstream stream(text);
    std::string part;
    while (std::getline(stream, part, separator))
        if (!part.empty()) parts.push_back(part);
    return parts;
}

struct SetResult {
    std::string devices;
    double medianSeconds = 0.0;
    double outsideSeconds = 0.0;       ///< median of frame wall minus the longest device run
    std::vector<double> shares;        ///< packages per device of the set, last frame
};

/// Renders `frames` timed frames after `warmup` untimed ones of `scene` on `devices`.
SetResult measure(const Scene &scene, const std::string &specification, int warmup, int frames) {
    const std::vector<Device> devices = selectDevices(specification);
    Executor executor(devices);
    // The first device's tuned values, as tierflow render applies them.
    const RendererChoice choice = chooseRenderer(scene, tuningFor(devices.front()));
    const TransferFunction transferFunction = loadSceneTransferFunction(scene);
    std::function<RgbaImage(RunReport &)> renderFrame;
    std::unique_ptr<Raycaster> raycaster;
    std::unique_ptr<GlobalIlluminator> illuminator;
    std::unique_ptr<PbvrRenderer> pbvr;
    Volume volume;
    TetraMesh mesh;
    const RaycastSettings &settings = choice.raycast;
    if (choice.kind == RendererKind::Pbvr) {
        mesh = loadSceneMesh(scene);
        pbvr = std::make_unique<PbvrRenderer>(executor, mesh, transferFunction);
        renderFrame = [&](RunReport &report) { return pbvr->render(choice.pbvr, &report); };
    } else if (choice.kind == RendererKind::GlobalIllumination) {
        volume = loadSceneVolume(scene);
        illuminator = std::make_unique<GlobalIlluminator>(executor, volume, transferFunction);
        renderFrame = [&](RunReport &report) { return illuminator->render(settings, choice.global, &report); };
    } else {
        volume = loadSceneVolume(scene);
        raycaster = std::make_unique<Raycaster>(executor, volume, transferFunction);
        renderFrame = [&](RunReport &report) { return raycaster->render(settings, &report); };
    }

    SetResult result;
    for (size_t d = 0; d < executor.deviceCount(); ++d)
        result.devices += (d ? " + " : "") + executor.device(d).caps().name;
    std::vector<double> seconds, outside;
    for (int frame = 0; frame < warmup + frames; ++frame) {
        RunReport report;
        const Clock::time_point start = Clock::now();
        renderFrame(report);
        const double wall = std::chrono::duration<double>(Clock::now() - start).count();
        if (frame < warmup) continue;
        double longest = 0.0;
        for (const DeviceStatistics &device : report.devices) longest = std::max(longest, device.wallSeconds);
        seconds.push_back(wall);
        outside.push_back(std::max(0.0, wall - longest));
        std::vector<double> packages(executor.deviceCount(), 0.0);
        double total = 0.0;
        for (const PlacementRecord &placed : report.placement) {
            packages.at(placed.device) += double(placed.packageCount);
            total += double(placed.packageCount);
        }
        for (double &share : packages) share = total > 0.0 ? share / total : 0.0;
        result.shares = packages;
    }
    result.medianSeconds = median(seconds);
    result.outsideSeconds = median(outside);
    return result;
}

}  // namespace

int main(int argc, char **argv) {
    std::string sceneFile = "data/scenes/default.json", sets = "0;1;0,1", csvFile;
    std::vector<std::string> overrides;
    int frames = 5, warmup = 2;
    for (int i = 1; i < argc; ++i) {
        const std::string arg = argv[i];
        auto next = [&]() -> std::string {
            if (i + 1 >= argc) {
                std::fprintf(stderr, "tierflow_bench_multidevice: %s needs a value\n", arg.c_str());
                std::exit(2);
            }
            return argv[++i];
        };
        if (arg == "--scene") sceneFile = next();
        else if (arg == "--sets") sets = next();
        else if (arg == "--frames") frames = std::max(1, std::stoi(next()));
        else if (arg == "--warmup") warmup = std::max(0, std::stoi(next()));
        else if (arg == "--set") overrides.push_back(next());
        else if (arg == "--csv") csvFile = next();
        else {
            std::fprintf(stderr,
                         "tierflow_bench_multidevice: unknown option '%s' (options: --scene FILE --sets \"0;1;0,1\" "
                         "--frames N --warmup N --set key=value --csv FILE)\n",
                         arg.c_str());
            return 2;
        }
    }
    try {
        const Scene scene = loadScene(sceneFile, overrides);
        std::printf("scene %s, %d timed frames after %d warm-up frames per device set\n\n", sceneFile.c_str(), frames,
                    warmup);
        std::printf("%-12s %12s %9s %12s  %s\n", "set", "frame [ms]", "speed-up", "outside [ms]", "shares (devices)");
        std::vector<SetResult> results;
        for (const std::string &specification : split(sets, ';')) {
            results.push_back(measure(scene, specification, warmup, frames));
            const SetResult &r = results.back();
            std::string shares;
            for (double share : r.shares) shares += (shares.empty() ? "" : " / ") + std::to_string(int(share * 100.0 + 0.5)) + "%";
            std::printf("%-12s %12.3f %9.2f %12.3f  %s (%s)\n", specification.c_str(), r.medianSeconds * 1e3,
                        results.front().medianSeconds / std::max(r.medianSeconds, 1e-12), r.outsideSeconds * 1e3,
                        shares.c_str(), r.devices.c_str());
            std::fflush(stdout);
        }
        if (!csvFile.empty()) {
            std::ofstream csv(csvFile);
            csv << "set,devices,frame_seconds,speedup,outside_seconds,shares\n";
            const std::vector<std::string> specifications = split(sets, ';');
            for (size_t i = 0; i < results.size(); ++i) {
                csv << '"' << specifications[i] << "\",\"" << results[i].devices << "\"," << results[i].medianSeconds << ','
                    << results.front().medianSeconds / std::max(results[i].medianSeconds, 1e-12) << ','
                    << results[i].outsideSeconds << ",\"";
                for (size_t d = 0; d < results[i].shares.size(); ++d) csv << (d ? " " : "") << results[i].shares[d];
                csv << "\"\n";
            }
            if (!csv) throw InputError(csvFile + ": cannot write");
        }
    } catch (const std::exception &error) {
        std::fprintf(stderr, "tierflow_bench_multidevice: %s\n", error.what());
        return 1;
    }
    return 0;
}
