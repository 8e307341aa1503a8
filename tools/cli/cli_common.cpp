#include "tools/cli/cli_common.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <system_error>

#include "host/core/input_error.h"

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
            throw InputError(file.string() + ": cannot write " + what + " file");
        }
    }
    std::error_code renameError;
    fs::rename(temporary, file, renameError);
    if (renameError) {
        std::error_code ignored;
        fs::remove(temporary, ignored);
        throw InputError(file.string() + ": cannot write " + what + " file: " + renameError.message());
    }
}

void createParentFolder(const fs::path &file) {
    fs::path parent = file.parent_path();
    if (parent.empty()) return;
    std::error_code error;
    fs::create_directories(parent, error);
    if (error) throw InputError(file.string() + ": cannot create folder " + parent.string() + ": " + error.message());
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
