#pragma once
// What every benchmark shares: the metadata each result file carries (device, driver, OpenCL
// versions, build type, git revision), medians, and result tables printed like the thesis'
// and written as CSV (one file per table, metadata as leading "# key: value" lines) and JSON
// (one file per suite, every table plus the metadata).

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <variant>
#include <vector>

#include "dispatcher/device.h"
#include "dispatcher/run_report.h"

namespace CLI {
class App;
}

namespace tierflow::bench {

/// The median; the mean of the middle two for an even count. std::invalid_argument when empty.
double median(std::vector<double> values);

/// Medians of repeated runs of one configuration, a warm-up run (kernel builds, first uploads)
/// excluded: host wall time around the call, and kernel time from the run's profiling events.
struct RepeatedTiming {
    double wallSeconds = 0.0;
    double deviceSeconds = 0.0;
    std::vector<double> wallSamples;
    std::string executorMode = "generations";  ///< the RunReport's, of the last timed run
};
/// Calls `run` once to warm up, then `repeats` times; `run` returns the dispatcher's report.
RepeatedTiming timeRepeated(unsigned repeats, const std::function<RunReport()> &run);

struct Metadata {
    std::string device, vendor, platform, driver, deviceVersion, openclCVersion, deviceType;
    std::string buildType, gitRevision, compiler, timestamp, host;
    bool quick = false;
    nlohmann::json toJson() const;
};
/// What describes `device` and this build; `quick` is the CI-sized form's flag.
Metadata collectMetadata(const Device &device, bool quick);
/// The same for a run that uses no OpenCL device (a CPU peer alone).
Metadata collectBuildMetadata(bool quick);

using Cell = std::variant<std::string, int64_t, double>;

/// One table of results: named columns, rows of strings, integers or reals.
struct Table {
    std::string id;     ///< file-name part: "generation_cost"
    std::string title;  ///< printed heading: "Cost of one generation (thesis-style table)"
    std::vector<std::string> columns;
    std::vector<std::vector<Cell>> rows;
    std::vector<std::string> notes;  ///< printed under the table, kept in the JSON

    Table &row(std::vector<Cell> cells);
    /// Aligned columns; reals with 4 significant digits.
    std::string toText() const;
    std::string toCsv(const Metadata &metadata, const std::string &suite) const;
    nlohmann::json toJson() const;
};

/// One suite's outcome: its tables, or why it did not run ("not built: ...", "skipped: ...").
struct SuiteResult {
    std::string suite;
    std::string status = "ok";
    std::vector<Table> tables;
    nlohmann::json extra = nlohmann::json::object();
};

/// Writes DIR/SUITE.json and DIR/SUITE.TABLE.csv, each complete or not at all; InputError
/// naming the file when it cannot.
void writeSuite(const std::filesystem::path &folder, const Metadata &metadata, const SuiteResult &result);
/// A standalone benchmark's --csv and --json files: every table in one CSV (each headed by its
/// metadata lines) and one JSON document {suite, metadata, tables, ...extra}; either path may be
/// empty. Each file is written complete or not at all.
void writeTableFiles(const std::vector<Table> &tables, const Metadata &metadata, const std::string &suite,
                     const std::filesystem::path &csv, const std::filesystem::path &json,
                     const nlohmann::json &extra = nlohmann::json::object());
/// A standalone benchmark's command line after its own options: adds --csv and --json (last, as
/// its help lists them), parses (help and usage errors as CLI11 prints them), then runs `body`,
/// whose exception is one line "<name>: error: ..." on stderr and exit status 1.
int runStandaloneBenchmark(CLI::App &app, int argc, char **argv, const char *name, std::filesystem::path &csv,
                           std::filesystem::path &json, const std::function<int()> &body);
/// Prints the suite's tables (or its status) to stdout.
void printSuite(const SuiteResult &result);

/// Every suite's "frames" table: one row per timed configuration of a warm frame (after a
/// warm-up, the median of repeats), in the same columns for every algorithm, so that a reader
/// or plot_bench.py compares them without knowing the suite: `work` (what ran), `method` (one
/// curve per method), `variable` and `value` (the swept quantity: image size, particles, labels,
/// generations), frame_ms (host wall time of the frame: what a user waits for), kernel_ms
/// (device time from profiling events), gpu_busy (kernel over frame) and executor_mode (which
/// loop of the Executor ran; "host" where no device ran, "direct" where kernels were enqueued
/// without the Executor).
Table framesTable(const std::string &title);
/// Appends a row to a framesTable; `work` and `method` without commas, so that the CSV needs no
/// quoting for a reader that splits on commas.
void addFrame(Table &frames, const std::string &work, const std::string &method, const std::string &variable,
              double value, double frameSeconds, double kernelSeconds, const std::string &executorMode);

/// Shared options of the suite functions.
struct SuiteOptions {
    std::string device;  ///< selection, as --device
    bool quick = false;
    std::filesystem::path dataFolder;  ///< data/ (scenes, transfer functions, volumes)
    std::filesystem::path volumeScene;  ///< the ray-casting suites' scene (default data/scenes/default.json)
};

}  // namespace tierflow::bench
