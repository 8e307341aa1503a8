#pragma once
// What the subcommands of the `tierflow` tool and the benchmarks share: exit codes, atomic output,
// the data folder, progress.
// Each subcommand lives in its own command_<name>.cpp and is registered in tierflow_main.cpp.

#include <CLI/CLI.hpp>

#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "host/io/atomic_file.h"

namespace tierflow {
struct Scene;
}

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

/// Registers subcommand `name` whose options live in one `Options` object as long as the command:
/// `declare(sub, options)` binds its CLI11 options to it, and the command runs `run(options)`.
template <typename Options, typename Declare, typename Run>
Command addSubcommand(CLI::App &app, const char *name, const char *description, Declare declare, Run run) {
    auto options = std::make_shared<Options>();
    CLI::App *sub = app.add_subcommand(name, description);
    declare(*sub, *options);
    return {sub, [options, run] { return run(*options); }};
}

std::string lowercase(std::string text);
std::string joinNames(const std::vector<std::string> &names);

/// Statistics, traces and benchmark files go through host/io's one atomic writer.
using tierflow::writeTextAtomically;
/// Creates the folder an output file goes into ("out/" on a fresh checkout).
void createParentFolder(const std::filesystem::path &file);
/// data/ for scenes, volumes and tuning tables: `option` (a --data folder) when given, else
/// TIERFLOW_DATA, else the source tree's (TIERFLOW_SOURCE_DATA_DIR, set by tools/bench/bench.cmake).
std::filesystem::path resolveDataFolder(const std::filesystem::path &option = {});
/// An output option (name and path, e.g. {"-o", out.png}) and the files a command reads.
struct NamedFile {
    std::string name;
    std::filesystem::path file;
};
/// Refuses, before any work, an output that is one of the inputs (the same file by
/// fs::equivalent, whatever the spelling) or the same path as another output: the run would
/// overwrite its own input, or one output would silently replace another. An empty path is unused.
void refuseOutputsOverInputs(const std::vector<NamedFile> &outputs, const std::vector<NamedFile> &inputs);
/// A loaded scene's input files, named for refuseOutputsOverInputs: the scene file, its volume,
/// mesh (or each of its pieces) and transfer function.
std::vector<NamedFile> sceneInputs(const Scene &scene, const std::filesystem::path &sceneFile);
/// For every size_t or unsigned option: CLI11 reads "-1" into one as 2^64 - 1 (strtoull wraps),
/// so the text is checked first. The usage error names the option.
CLI::Validator nonNegativeCount();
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
