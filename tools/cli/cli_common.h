#pragma once
// What the subcommands of the `tierflow` tool and the benchmarks share: exit codes, atomic output,
// the data folder, progress.
// Each subcommand lives in its own command_<name>.cpp and is registered in tierflow_main.cpp.

#include <CLI/CLI.hpp>

#include <chrono>
#include <filesystem>
#include <functional>
#include <mutex>
#include <string>
#include <vector>

namespace tierflow::cli {

constexpr int kExitError = 1;
constexpr int kExitUsage = 2;

/// A registered subcommand: its CLI11 node and what runs it once the options are parsed.
/// `run` returns the exit status; it throws InputError or another std::exception on failure,
/// which main turns into one line "tierflow: error: ...".
struct Command {
    CLI::App *app = nullptr;
    std::function<int()> run;
};

std::string lowercase(std::string text);
std::string joinNames(const std::vector<std::string> &names);

/// Writes text beside `file` and renames it into place, so that a failure never leaves a
/// half-written statistics or trace file (rename is atomic within one file system).
void writeTextAtomically(const std::filesystem::path &file, const std::string &text, const char *what);
/// Creates the folder an output file goes into ("out/" on a fresh checkout).
void createParentFolder(const std::filesystem::path &file);
/// data/ for scenes, volumes and tuning tables: `option` (a --data folder) when given, else
/// TIERFLOW_DATA, else the source tree's (TIERFLOW_SOURCE_DATA_DIR, set by tools/bench/bench.cmake).
std::filesystem::path resolveDataFolder(const std::filesystem::path &option = {});
/// The --device option every command that runs kernels takes (also read from TIERFLOW_DEVICE).
CLI::Option *addDeviceOption(CLI::App &command, std::string &device);

/// Progress on a terminal: silent for the first second (short runs print nothing), then
/// "\r<label>  42%" on stderr, ended by a newline. Never prints when stderr is not a terminal.
class ProgressLine {
  public:
    explicit ProgressLine(std::string label = "rendering");
    ~ProgressLine() { finish(); }
    bool enabled() const { return enabled_; }
    void update(double fraction);
    void finish();

  private:
    std::string label_;
    bool enabled_;
    std::chrono::steady_clock::time_point start_;
    std::mutex mutex_;
    int lastPercent_ = -1;
    bool printed_ = false;
};

}  // namespace tierflow::cli
