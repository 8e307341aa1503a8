#include "tools/cli/cli_common.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <system_error>

#include "host/core/input_error.h"
#include "host/scene/scene.h"

namespace tierflow::cli {

namespace fs = std::filesystem;

std::string lowercase(std::string text) {
    std::transform(text.begin(), text.end(), text.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    return text;
}

std::string joinNames(const std::vector<std::string> &names) {
    std::string joined;
    for (const std::string &name : names) joined += (joined.empty() ? "" : " + ") + name;
    return joined;
}

fs::path resolveDataFolder(const fs::path &option) {
    if (!option.empty()) return option;
    if (const char *data = std::getenv("TIERFLOW_DATA"); data && *data) return data;
#ifdef TIERFLOW_SOURCE_DATA_DIR
    return TIERFLOW_SOURCE_DATA_DIR;
#else
    return "data";
#endif
}

void createParentFolder(const fs::path &file) {
    fs::path parent = file.parent_path();
    if (parent.empty()) return;
    std::error_code error;
    fs::create_directories(parent, error);
    if (error) throw InputError(file.string() + ": cannot create folder " + parent.string() + ": " + error.message());
}

std::vector<NamedFile> sceneInputs(const Scene &scene, const std::filesystem::path &sceneFile) {
    std::vector<NamedFile> inputs{{"the scene", sceneFile},
                                  {"the scene's 'volume'", scene.volume.file},
                                  {"the scene's 'mesh'", scene.mesh ? scene.mesh->file : std::filesystem::path()},
                                  {"the scene's 'transfer_function'", scene.transferFunctionFile}};
    if (scene.mesh)
        for (size_t i = 0; i < scene.mesh->pieces.size(); ++i)
            inputs.push_back({"the scene's 'mesh.pieces." + std::to_string(i) + "'", scene.mesh->pieces[i]});
    return inputs;
}

void refuseOutputsOverInputs(const std::vector<NamedFile> &outputs, const std::vector<NamedFile> &inputs) {
    for (size_t i = 0; i < outputs.size(); ++i) {
        const NamedFile &output = outputs[i];
        if (output.file.empty()) continue;
        for (const NamedFile &input : inputs) {
            std::error_code error;
            if (!input.file.empty() && fs::equivalent(output.file, input.file, error))
                throw InputError(output.name + ": " + output.file.string() + " is the same file as " + input.name +
                                 " " + input.file.string() + "; refusing to overwrite it");
        }
        // Outputs do not exist yet, so compare the spellings once resolved.
        std::error_code error;
        const fs::path resolved = fs::weakly_canonical(fs::absolute(output.file), error);
        for (size_t j = 0; j < i; ++j) {
            std::error_code otherError;
            if (!outputs[j].file.empty() && !error &&
                fs::weakly_canonical(fs::absolute(outputs[j].file), otherError) == resolved && !otherError)
                throw InputError(output.name + ": " + output.file.string() + " is also the output " +
                                 outputs[j].name);
        }
    }
}

CLI::Validator nonNegativeCount() {
    return CLI::Validator(
        [](std::string &value) -> std::string {
            const size_t first = value.find_first_not_of(" \t");
            if (first != std::string::npos && value[first] == '-') return "must not be negative, got " + value;
            return {};
        },
        "COUNT");
}

CLI::Option *addDeviceOption(CLI::App &command, std::string &device) {
    return command
        .add_option("-d,--device", device, "Devices: index, gpu, cpu, all, a name substring, or a comma-separated list")
        ->envname("TIERFLOW_DEVICE");
}

ProgressLine::ProgressLine(std::string label)
    : label_(std::move(label)), enabled_(::isatty(STDERR_FILENO) == 1), start_(std::chrono::steady_clock::now()) {}

void ProgressLine::update(double fraction) {
    if (!enabled_) return;
    std::lock_guard lock(mutex_);  // reports may come from more than one thread
    if (std::chrono::steady_clock::now() - start_ < std::chrono::seconds(1)) return;
    int percent = int(std::clamp(fraction, 0.0, 1.0) * 100.0);
    if (percent == lastPercent_) return;
    lastPercent_ = percent;
    std::fprintf(stderr, "\r%s %3d%%", label_.c_str(), percent);
    std::fflush(stderr);
    printed_ = true;
}

void ProgressLine::finish() {
    std::lock_guard lock(mutex_);
    if (printed_) std::fputc('\n', stderr);
    printed_ = false;
}

}  // namespace tierflow::cli
