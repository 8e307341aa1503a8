// The `tierflow` command-line tool:
//   tierflow devices
//   tierflow render SCENE.json -o OUT.png|OUT.exr [--device D] [--stats S.json] [--trace T.json]
//                   [--set key=value]...
// Exit status: 0 on success, 1 on any error (bad input, OpenCL failure), 2 on a usage error.
// Errors are one line on stderr, "tierflow: error: <message>"; output files appear complete
// or not at all.

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <string>
#include <system_error>
#include <vector>

#include "dispatcher/device.h"
#include "dispatcher/executor.h"
#include "dispatcher/run_report.h"
#include "host/image.h"
#include "host/input_error.h"
#include "host/raycaster.h"
#include "host/scene.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr int kExitError = 1;
constexpr int kExitUsage = 2;

struct RenderOptions {
    fs::path scene;
    fs::path output;
    std::string device;
    fs::path stats;
    fs::path trace;
    std::vector<std::string> sets;
};

std::string lowercase(std::string text) {
    std::transform(text.begin(), text.end(), text.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    return text;
}

/// Writes text beside `file` and renames it into place, so that a failure never leaves a
/// half-written statistics or trace file (rename is atomic within one file system).
void writeTextAtomically(const fs::path &file, const std::string &text, const char *what) {
    fs::path temporary = file;
    temporary += ".tmp-" + std::to_string(::getpid());
    {
        std::ofstream stream(temporary, std::ios::binary | std::ios::trunc);
        if (stream) stream << text;
        if (stream) stream.flush();
        if (!stream) {
            std::error_code ignored;
            fs::remove(temporary, ignored);
            throw tierflow::InputError(file.string() + ": cannot write " + what + " file");
        }
    }
    std::error_code renameError;
    fs::rename(temporary, file, renameError);
    if (renameError) {
        std::error_code ignored;
        fs::remove(temporary, ignored);
        throw tierflow::InputError(file.string() + ": cannot write " + what + " file: " + renameError.message());
    }
}

/// Creates the folder an output file goes into ("out/" on a fresh checkout).
void createParentFolder(const fs::path &file) {
    fs::path parent = file.parent_path();
    if (parent.empty()) return;
    std::error_code error;
    fs::create_directories(parent, error);
    if (error) throw tierflow::InputError(file.string() + ": cannot create folder " + parent.string() + ": " + error.message());
}

/// Progress on a terminal: silent for the first second (short renders print nothing), then
/// "\rrendering  42%" on stderr, ended by a newline. Never prints when stderr is not a terminal.
class ProgressLine {
  public:
    ProgressLine() : enabled_(::isatty(STDERR_FILENO) == 1), start_(Clock::now()) {}
    ~ProgressLine() { finish(); }

    bool enabled() const { return enabled_; }

    void update(double fraction) {
        if (!enabled_) return;
        std::lock_guard lock(mutex_);  // the renderer may report from more than one thread
        if (Clock::now() - start_ < std::chrono::seconds(1)) return;
        int percent = int(std::clamp(fraction, 0.0, 1.0) * 100.0);
        if (percent == lastPercent_) return;
        lastPercent_ = percent;
        std::fprintf(stderr, "\rrendering %3d%%", percent);
        std::fflush(stderr);
        printed_ = true;
    }

    void finish() {
        std::lock_guard lock(mutex_);
        if (printed_) std::fputc('\n', stderr);
        printed_ = false;
    }

  private:
    bool enabled_;
    Clock::time_point start_;
    std::mutex mutex_;
    int lastPercent_ = -1;
    bool printed_ = false;
};

std::string joinNames(const std::vector<std::string> &names) {
    std::string joined;
    for (const std::string &name : names) joined += (joined.empty() ? "" : " + ") + name;
    return joined;
}

int listDevices() {
    std::vector<tierflow::Device> devices = tierflow::discoverDevices();
    if (devices.empty()) {
        std::cerr << "tierflow: error: no OpenCL device found (install an ICD such as pocl-opencl-icd, "
                     "or a GPU driver that registers one in /etc/OpenCL/vendors)\n";
        return kExitError;
    }
    for (const tierflow::Device &device : devices) std::cout << tierflow::describe(device) << '\n';
    return 0;
}

int render(const RenderOptions &options) {
    // Check the cheap things before loading data or compiling kernels.
    std::string extension = lowercase(options.output.extension().string());
    if (extension != ".png" && extension != ".exr")
        throw tierflow::InputError(options.output.string() + ": unknown image format '" + extension +
                                   "' (use .png or .exr)");
    std::error_code statusError;
    if (!fs::is_regular_file(options.scene, statusError))
        throw tierflow::InputError(options.scene.string() + ": scene file not found");

    tierflow::Scene scene = tierflow::loadScene(options.scene, options.sets);
    tierflow::Volume volume = tierflow::loadSceneVolume(scene);
    tierflow::TransferFunction transferFunction = tierflow::loadSceneTransferFunction(scene);

    tierflow::ExecutorOptions executorOptions;
    executorOptions.trace = !options.trace.empty();
    // An empty specification lets selectDevices() read TIERFLOW_DEVICE.
    std::vector<tierflow::Device> devices = tierflow::selectDevices(options.device);
    tierflow::Executor executor(devices, executorOptions);
    tierflow::Raycaster raycaster(executor, volume, transferFunction);

    tierflow::RaycastSettings settings = tierflow::RaycastSettings::fromScene(scene);
    ProgressLine progress;
    // Only when someone can see it: the raycaster splits a watched frame into bands, which costs
    // a little dispatch overhead per band.
    if (progress.enabled()) settings.progress = [&progress](double fraction) { progress.update(fraction); };

    tierflow::RunReport report;
    Clock::time_point start = Clock::now();
    tierflow::RgbaImage image = raycaster.render(settings, &report);
    double renderSeconds = std::chrono::duration<double>(Clock::now() - start).count();
    progress.finish();

    createParentFolder(options.output);
    tierflow::writeImage(image, options.output);

    std::vector<std::string> deviceNames, driverVersions;
    for (size_t i = 0; i < executor.deviceCount(); ++i) {
        deviceNames.push_back(executor.device(i).caps().name);
        driverVersions.push_back(executor.device(i).caps().driverVersion);
    }

    if (!options.stats.empty()) {
        nlohmann::json stats = {
            {"scene", options.scene.string()},
            {"output", options.output.string()},
            {"device", deviceNames},
            {"driver", driverVersions},
            {"image", {{"width", image.width}, {"height", image.height}}},
            {"render_seconds", renderSeconds},
            {"dispatcher", nlohmann::json::parse(report.toJson())},
        };
        createParentFolder(options.stats);
        writeTextAtomically(options.stats, stats.dump(2) + "\n", "statistics");
    }
    if (!options.trace.empty()) {
        createParentFolder(options.trace);
        writeTextAtomically(options.trace, executor.traceJson(), "trace");
    }

    char seconds[32];
    std::snprintf(seconds, sizeof seconds, "%.2f", renderSeconds);
    std::cout << "wrote " << options.output.string() << " (" << image.width << "x" << image.height << ") in "
              << seconds << " s on " << joinNames(deviceNames) << '\n';
    return 0;
}

/// One line for the error itself; anything after the first line (an OpenCL build log) follows
/// verbatim, since it is what a kernel author needs.
void printError(const std::string &message) {
    size_t newline = message.find('\n');
    std::cerr << "tierflow: error: " << message.substr(0, newline) << '\n';
    if (newline != std::string::npos && newline + 1 < message.size()) {
        std::cerr << message.substr(newline + 1);
        if (message.back() != '\n') std::cerr << '\n';
    }
}

}  // namespace

int main(int argc, char **argv) {
    CLI::App app{"tierflow: dynamically scheduled OpenCL volume rendering", "tierflow"};
    app.require_subcommand(1);

    CLI::App *devicesCommand = app.add_subcommand("devices", "List every OpenCL device, one per line");

    RenderOptions options;
    CLI::App *renderCommand = app.add_subcommand("render", "Render a scene file to a PNG or EXR image");
    renderCommand->add_option("scene", options.scene, "Scene file (JSON)")->required();
    renderCommand->add_option("-o,--output", options.output, "Output image: .png (8-bit straight alpha) or "
                                                             ".exr (half-float premultiplied)")
        ->required();
    renderCommand
        ->add_option("-d,--device", options.device,
                     "Devices: index, gpu, cpu, all, a name substring, or a comma-separated list")
        ->envname("TIERFLOW_DEVICE");
    renderCommand->add_option("--stats", options.stats, "Write run statistics as JSON");
    renderCommand->add_option("--trace", options.trace, "Write a Chrome-trace JSON of the kernel launches");
    renderCommand
        ->add_option("--set", options.sets,
                     "Override a scene key, e.g. --set image.width=256 --set camera.eye=[0,0,4] (repeatable)")
        ->allow_extra_args(false)
        ->check(CLI::Validator(
            [](std::string &value) -> std::string {
                size_t equals = value.find('=');
                if (equals == std::string::npos || equals == 0)
                    return "expected key=value, got '" + value + "'";
                return {};
            },
            "KEY=VALUE"));

    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError &error) {
        int code = app.exit(error);
        return code == 0 ? 0 : kExitUsage;
    }

    try {
        if (*devicesCommand) return listDevices();
        if (*renderCommand) return render(options);
    } catch (const tierflow::InputError &error) {
        printError(error.what());
        return kExitError;
    } catch (const std::exception &error) {  // ClError, DeviceMemoryError, std::runtime_error from selection
        printError(error.what());
        return kExitError;
    } catch (...) {
        printError("unknown failure");
        return kExitError;
    }
    return kExitError;
}
