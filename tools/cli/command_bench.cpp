// `tierflow bench [--suite dispatcher,illumination,pbvr,dykstra,raycast,starpu,vtk] [--quick] [--scene FILE]
//                 [--out DIR] [--device D] [--data DIR]`
// Runs the benchmark suites in one process on one device, prints their tables and writes
// DIR/SUITE.json and DIR/SUITE.TABLE.csv with the device, driver and build in each, plus
// DIR/bench.json listing what ran. Every suite has a "frames" table (its warm frames: host wall
// time, kernel time, GPU busy share and executor mode per configuration); all of them together
// are in DIR/bench.frames.csv and bench.json's "frames", and the largest of each curve is printed
// at the end. A suite whose peer is missing says "not built" or "skipped"
// and the others still run; a suite that fails is reported and makes the exit status 1.
// Under mpirun only --suite multidevice runs, over the ranks (tools/cli/command_bench_mpi.h).

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <memory>
#include <set>
#include <sstream>
#include <system_error>

#include "dispatcher/executor.h"
#include "host/core/input_error.h"
#include "tools/bench/bench_dispatcher.h"
#include "tools/bench/bench_budget.h"
#include "tools/bench/bench_raycast.h"
#include "tools/bench/bench_report.h"
#include "tools/cli/cli_common.h"

#ifdef TIERFLOW_HAVE_MPI
#include "host/mpi/mpi_ranks.h"
#include "tools/cli/command_bench_mpi.h"
#endif
#ifdef TIERFLOW_HAVE_STARPU
#include "tools/bench/bench_starpu.h"
#endif
#ifdef TIERFLOW_HAVE_BENCH_ILLUMINATION
#include "tools/bench/bench_illumination.h"
#endif
#ifdef TIERFLOW_HAVE_BENCH_PBVR
#include "tools/bench/bench_pbvr.h"
#endif
#ifdef TIERFLOW_HAVE_BENCH_DYKSTRA
#include "tools/bench/bench_dykstra.h"
#endif

namespace tierflow::cli {

namespace {

namespace fs = std::filesystem;

const std::vector<std::string> kSuites = {"dispatcher", "illumination", "pbvr", "dykstra", "raycast", "budget", "starpu", "vtk",
                                         "multidevice"};

struct BenchOptions {
    std::string suites = "dispatcher,illumination,pbvr,dykstra,raycast,starpu,vtk";
    bool quick = false;
    fs::path out = "out/bench";
    std::string device;
    fs::path data;
    fs::path scene;
};

std::vector<std::string> parseSuites(const std::string &list) {
    std::vector<std::string> suites;
    std::stringstream stream(list);
    std::string name;
    while (std::getline(stream, name, ',')) {
        if (name.empty()) continue;
        bool known = false;
        for (const std::string &suite : kSuites) known = known || suite == name;
        if (!known) {
            std::string all;
            for (const std::string &suite : kSuites) all += (all.empty() ? "" : ", ") + suite;
            throw InputError("--suite: unknown suite '" + name + "' (known: " + all + ")");
        }
        bool duplicate = false;
        for (const std::string &chosen : suites) duplicate = duplicate || chosen == name;
        if (!duplicate) suites.push_back(name);
    }
    if (suites.empty()) throw InputError("--suite: no suite named");
    return suites;
}

/// The folder of the running executable, where the standalone peer binaries are built beside it.
fs::path executableFolder() {
    std::error_code error;
    fs::path self = fs::read_symlink("/proc/self/exe", error);
    return error ? fs::path(".") : self.parent_path();
}

std::string shellQuote(const std::string &text) {
    std::string quoted = "'";
    for (char c : text) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return quoted + "'";
}

bool onPath(const std::string &program) {
    return std::system(("command -v " + program + " >/dev/null 2>&1").c_str()) == 0;
}

/// A peer benchmark that keeps the argc/argv interface of its standalone binary: --device,
/// --csv and --json, and --quick.
using ArgvBenchmark = int (*)(int, char **);
[[maybe_unused]] bench::SuiteResult runArgvSuite(const std::string &suite, ArgvBenchmark benchmark, const BenchOptions &options,
                                const std::string &deviceIndex) {
    std::vector<std::string> arguments = {"tierflow bench " + suite, "--device", deviceIndex,
                                          "--csv",  (options.out / (suite + ".csv")).string(),
                                          "--json", (options.out / (suite + ".json")).string()};
    if (options.quick) arguments.push_back("--quick");
    std::vector<char *> argv;
    for (std::string &argument : arguments) argv.push_back(argument.data());
    argv.push_back(nullptr);
    std::fflush(stdout);
    bench::SuiteResult result;
    result.suite = suite;
    const int status = benchmark(int(arguments.size()), argv.data());
    result.status = status == 0 ? "ok" : "error: exit status " + std::to_string(status);
    return result;
}

/// The VTK comparison runs in its own binary: VTK's renderer needs an X display, which
/// xvfb-run provides where there is none, and it keeps VTK's rendering libraries out of tierflow.
bench::SuiteResult runVtkSuite(const BenchOptions &options, const std::string &deviceIndex) {
    bench::SuiteResult result;
    result.suite = "vtk";
    const fs::path binary = executableFolder() / "tierflow_bench_vtk_raycast";
    std::error_code error;
    if (!fs::exists(binary, error)) {
        result.status = "not built (VTK's RenderingVolume and RenderingOpenGL2 modules not found at configure time)";
        return result;
    }
    std::string command = shellQuote(binary.string()) + " --device " + shellQuote(deviceIndex) + " --data " +
                          shellQuote(options.data.string()) + " --scene " + shellQuote(options.scene.string()) + " --out " + shellQuote(options.out.string()) +
                          (options.quick ? " --quick" : "");
    const char *display = std::getenv("DISPLAY");
    if (!display || !*display) {
        if (!onPath("xvfb-run")) {
            result.status = "skipped: no X display and no xvfb-run (apt-get install xvfb)";
            return result;
        }
        command = "xvfb-run -a -s '-screen 0 1280x1024x24' " + command;
    }
    std::fflush(stdout);
    const int status = std::system(command.c_str());
    result.status = status == 0 ? "ok" : "error: tierflow_bench_vtk_raycast failed (status " + std::to_string(status) + ")";
    return result;
}

/// The suite's "frames" rows (tools/bench/bench_report.h framesTable): from its tables, or for a
/// suite that wrote its own files, from its JSON; none where it has no such table.
nlohmann::json framesOf(const bench::SuiteResult &result, bool writtenBySuite, const fs::path &out) {
    nlohmann::json tables = nlohmann::json::array();
    if (!writtenBySuite) {
        for (const bench::Table &table : result.tables) tables.push_back(table.toJson());
    } else {
        try {
            std::ifstream file(out / (result.suite + ".json"));
            tables = nlohmann::json::parse(file).value("tables", tables);
        } catch (const std::exception &) {
            return nlohmann::json::array();  // a suite without its JSON has already said why
        }
    }
    for (const nlohmann::json &table : tables)
        if (table.value("id", "") == "frames") return table["rows"];
    return nlohmann::json::array();
}

const std::vector<std::string> kFrameColumns = {"suite", "work", "method", "variable", "value",
                                                "frame_ms", "kernel_ms", "gpu_busy", "executor_mode"};

/// A table of frame rows (each a suite's frames row with its "suite" added), in kFrameColumns.
bench::Table frameTable(const std::string &title, const std::vector<nlohmann::json> &rows) {
    bench::Table table{"frames", title, kFrameColumns, {}, {}};
    for (const nlohmann::json &row : rows)
        table.row({row.value("suite", ""), row.value("work", ""), row.value("method", ""), row.value("variable", ""),
                   row.value("value", 0.0), row.value("frame_ms", 0.0), row.value("kernel_ms", 0.0),
                   row.value("gpu_busy", 0.0), row.value("executor_mode", "")});
    return table;
}

/// The warm frames of every suite in one table: per curve (suite, work, method) its largest
/// value, the table of frame time, kernel time and GPU busy share.
bench::Table warmFrameSummary(const nlohmann::json &frames) {
    std::vector<std::pair<std::string, nlohmann::json>> largest;  // in the order the curves came
    for (const nlohmann::json &row : frames) {
        const std::string curve = row.value("suite", "") + "\n" + row.value("work", "") + "\n" + row.value("method", "");
        auto found = std::find_if(largest.begin(), largest.end(), [&](const auto &entry) { return entry.first == curve; });
        if (found == largest.end()) largest.emplace_back(curve, row);
        else if (row.value("value", 0.0) >= found->second.value("value", 0.0)) found->second = row;
    }
    std::vector<nlohmann::json> rows;
    for (const auto &entry : largest) rows.push_back(entry.second);
    return frameTable("Warm frames: the largest configuration of every curve (all rows in bench.frames.csv)", rows);
}

int bench(const BenchOptions &given) {
#ifdef TIERFLOW_HAVE_MPI
    // Under mpirun the multidevice suite runs over the ranks and rank 0 writes the report.
    if (launchedUnderMpi())
        return benchOverRanks({given.suites, given.quick, given.out, given.data, given.scene, given.device});
#endif
    BenchOptions options = given;
    const std::vector<std::string> suites = parseSuites(options.suites);
    options.data = resolveDataFolder(options.data);
    std::error_code error;
    if (!fs::is_directory(options.data / "scenes", error))
        throw InputError(options.data.string() + ": not a tierflow data folder (no scenes/; use --data or TIERFLOW_DATA)");

    if (options.scene.empty()) options.scene = options.data / "scenes" / "default.json";
    if (!fs::is_regular_file(options.scene, error)) throw InputError(options.scene.string() + ": scene file not found");
    const Device device = selectDevices(options.device).front();
    const std::string deviceIndex = std::to_string(device.index);
    const bench::Metadata metadata = bench::collectMetadata(device, options.quick);
    bench::SuiteOptions suiteOptions{deviceIndex, options.quick, options.data, options.scene};
    createParentFolder(options.out / "bench.json");  // only once the input is known good
    std::printf("tierflow bench%s on %s (%s, driver %s), build %s %s; results in %s\n", options.quick ? " --quick" : "",
                device.caps.name.c_str(), device.caps.platformName.c_str(), device.caps.driverVersion.c_str(),
                metadata.buildType.c_str(), metadata.gitRevision.c_str(), options.out.string().c_str());

    nlohmann::json summary = {{"metadata", metadata.toJson()}, {"suites", nlohmann::json::array()}};
    nlohmann::json frames = nlohmann::json::array();
    bool failed = false;
    for (const std::string &suite : suites) {
        bench::SuiteResult result;
        result.suite = suite;
        bool writtenBySuite = false;  // the argv-style and subprocess suites write their own files
        const auto start = std::chrono::steady_clock::now();
        try {
            if (suite == "dispatcher") {
                result = bench::runDispatcherSuite(device, options.quick ? bench::DispatcherBenchOptions::quickForm()
                                                                         : bench::DispatcherBenchOptions{});
            } else if (suite == "raycast") {
                result = bench::runRaycastSuite(device, suiteOptions);
            } else if (suite == "budget") {
                result = bench::runBudgetSuite(device, suiteOptions);
            } else if (suite == "starpu") {
#ifdef TIERFLOW_HAVE_STARPU
                result = bench::runStarpuSuite(device, suiteOptions);
#else
                result.status = "not built (StarPU: pkg-config starpu-1.3 not found at configure time; "
                                "tools/setup.sh bench installs libstarpu-dev)";
#endif
            } else if (suite == "multidevice") {
                result.status = "skipped: the multidevice suite runs over MPI ranks (mpirun -np N tierflow bench "
                                "--suite multidevice); one process's device sets: tierflow_bench_multidevice";
            } else if (suite == "vtk") {
                result = runVtkSuite(options, deviceIndex);
                writtenBySuite = true;
            } else if (suite == "illumination") {
#ifdef TIERFLOW_HAVE_BENCH_ILLUMINATION
                result = runArgvSuite(suite, &bench::runIlluminationBenchmark, options, deviceIndex);
                writtenBySuite = true;
#else
                result.status = "not built (tools/bench/bench_illumination.h not present at configure time)";
#endif
            } else if (suite == "pbvr") {
#ifdef TIERFLOW_HAVE_BENCH_PBVR
                result = runArgvSuite(suite, &bench::runPbvrBenchmark, options, deviceIndex);
                writtenBySuite = true;
#else
                result.status = "not built (tools/bench/bench_pbvr.h not present at configure time)";
#endif
            } else if (suite == "dykstra") {
#ifdef TIERFLOW_HAVE_BENCH_DYKSTRA
                result = runArgvSuite(suite, &bench::runDykstraBenchmark, options, deviceIndex);
                writtenBySuite = true;
#else
                result.status = "not built (tools/bench/bench_dykstra.h not present at configure time)";
#endif
            }
        } catch (const std::exception &problem) {
            result.status = std::string("error: ") + problem.what();
        }
        if (result.status.rfind("error", 0) == 0) failed = true;
        const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        bench::printSuite(result);
        std::printf("   (%s: %.1f s)\n", suite.c_str(), seconds);
        if (!writtenBySuite && result.status == "ok") bench::writeSuite(options.out, metadata, result);
        if (result.status == "ok")
            for (nlohmann::json row : framesOf(result, writtenBySuite, options.out)) {
                row["suite"] = suite;
                frames.push_back(row);
            }
        summary["suites"].push_back({{"suite", suite}, {"status", result.status}, {"seconds", seconds}});
    }
    // Every suite's warm frames side by side: all rows in bench.frames.csv and bench.json, the
    // largest of each curve printed.
    const bench::Table allFrames = frameTable("Warm frames of every suite", frames.get<std::vector<nlohmann::json>>());
    writeTextAtomically(options.out / "bench.frames.csv", allFrames.toCsv(metadata, "bench"), "benchmark CSV");
    summary["frames"] = frames;
    if (!frames.empty()) std::printf("%s\n", warmFrameSummary(frames).toText().c_str());
    writeTextAtomically(options.out / "bench.json", summary.dump(2) + "\n", "benchmark summary");
    return failed ? kExitError : 0;
}

}  // namespace

Command addBenchCommand(CLI::App &app) {
    return addSubcommand<BenchOptions>(
        app, "bench", "Run the benchmark suites on one device; tables on stdout, CSV and "
                                                "JSON per suite in --out",
        [](CLI::App &sub, BenchOptions &options) {
            sub.add_option("--suite", options.suites,
                            "Comma-separated suites: dispatcher, illumination, pbvr, dykstra, raycast, budget, starpu, vtk, "
                           "multidevice (under mpirun only) (default: all but budget and multidevice)");
            sub.add_flag("--quick", options.quick, "CI-sized runs (seconds on two cores)");
            sub.add_option("-o,--out", options.out, "Folder for the result files (default out/bench)");
            sub.add_option("--data", options.data, "tierflow data folder (default TIERFLOW_DATA, else the source tree's)");
            sub.add_option("--scene", options.scene,
                            "Volume scene of the raycast and vtk suites (default: the data folder's scenes/default.json)");
            addDeviceOption(sub, options.device);
        },
        cli::bench);
}

}  // namespace tierflow::cli
