#include "tools/bench/bench_report.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <sstream>
#include <stdexcept>

#include "tools/cli/cli_common.h"

#if __has_include("tierflow_git_revision.h")
#include "tierflow_git_revision.h"  // generated at build time by tools/bench/git_revision.cmake
#endif
#ifndef TIERFLOW_GIT_REVISION
#define TIERFLOW_GIT_REVISION "unknown"
#endif
#ifndef TIERFLOW_BUILD_TYPE
#define TIERFLOW_BUILD_TYPE "unknown"
#endif

namespace tierflow::bench {

namespace fs = std::filesystem;

double median(std::vector<double> values) {
    if (values.empty()) throw std::invalid_argument("median of no values");
    std::sort(values.begin(), values.end());
    const size_t middle = values.size() / 2;
    return values.size() % 2 ? values[middle] : 0.5 * (values[middle - 1] + values[middle]);
}

RepeatedTiming timeRepeated(unsigned repeats, const std::function<RunReport()> &run) {
    using Clock = std::chrono::steady_clock;
    run();
    RepeatedTiming timing;
    std::vector<double> device;
    for (unsigned r = 0; r < std::max(repeats, 1u); ++r) {
        Clock::time_point start = Clock::now();
        RunReport report = run();
        timing.wallSamples.push_back(std::chrono::duration<double>(Clock::now() - start).count());
        device.push_back(report.deviceSeconds);
        timing.executorMode = report.executorMode;
    }
    timing.wallSeconds = median(timing.wallSamples);
    timing.deviceSeconds = median(device);
    return timing;
}

nlohmann::json Metadata::toJson() const {
    return {{"device", device},         {"vendor", vendor},
            {"platform", platform},     {"driver", driver},
            {"device_version", deviceVersion}, {"opencl_c_version", openclCVersion},
            {"device_type", deviceType}, {"build_type", buildType},
            {"git_revision", gitRevision}, {"compiler", compiler},
            {"timestamp", timestamp},   {"host", host},
            {"quick", quick}};
}

Metadata collectBuildMetadata(bool quick) {
    Metadata metadata;
    metadata.buildType = TIERFLOW_BUILD_TYPE;
    metadata.gitRevision = TIERFLOW_GIT_REVISION;
#ifdef __VERSION__
    metadata.compiler = __VERSION__;
#endif
    std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
    char stamp[32];
    std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
    metadata.timestamp = stamp;
    char host[256] = {};
    if (::gethostname(host, sizeof host - 1) == 0) metadata.host = host;
    metadata.quick = quick;
    return metadata;
}

Metadata collectMetadata(const Device &device, bool quick) {
    Metadata metadata = collectBuildMetadata(quick);
    metadata.device = device.caps.name;
    metadata.vendor = device.caps.vendor;
    metadata.platform = device.caps.platformName;
    metadata.driver = device.caps.driverVersion;
    metadata.deviceVersion = device.caps.deviceVersion;
    metadata.openclCVersion = device.caps.openclCVersion;
    metadata.deviceType = std::string(to_string(device.caps.type));
    return metadata;
}

namespace {

std::string format(const Cell &cell) {
    if (const auto *text = std::get_if<std::string>(&cell)) return *text;
    if (const auto *integer = std::get_if<int64_t>(&cell)) return std::to_string(*integer);
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%.4g", std::get<double>(cell));
    return buffer;
}

std::string csvField(const std::string &text) {
    if (text.find_first_of(",\"\n") == std::string::npos) return text;
    std::string quoted = "\"";
    for (char c : text) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
    return quoted + "\"";
}

nlohmann::json cellJson(const Cell &cell) {
    if (const auto *text = std::get_if<std::string>(&cell)) return *text;
    if (const auto *integer = std::get_if<int64_t>(&cell)) return *integer;
    return std::get<double>(cell);
}

}  // namespace

Table &Table::row(std::vector<Cell> cells) {
    if (cells.size() != columns.size())
        throw std::logic_error("table " + id + ": row of " + std::to_string(cells.size()) + " cells for " +
                               std::to_string(columns.size()) + " columns");
    rows.push_back(std::move(cells));
    return *this;
}

std::string Table::toText() const {
    std::vector<size_t> widths(columns.size());
    for (size_t c = 0; c < columns.size(); ++c) widths[c] = columns[c].size();
    for (const auto &cells : rows)
        for (size_t c = 0; c < cells.size(); ++c) widths[c] = std::max(widths[c], format(cells[c]).size());
    std::ostringstream out;
    out << title << '\n';
    auto line = [&](auto &&textOf) {
        for (size_t c = 0; c < columns.size(); ++c) {
            std::string text = textOf(c);
            // Numbers right-aligned, labels left-aligned, as the thesis tables do.
            bool left = !rows.empty() && std::holds_alternative<std::string>(rows.front()[c]);
            out << "  ";
            if (left) out << text << std::string(widths[c] - text.size(), ' ');
            else out << std::string(widths[c] - text.size(), ' ') << text;
        }
        out << '\n';
    };
    line([&](size_t c) { return columns[c]; });
    for (const auto &cells : rows) line([&](size_t c) { return format(cells[c]); });
    for (const std::string &note : notes) out << "  note: " << note << '\n';
    return out.str();
}

std::string Table::toCsv(const Metadata &metadata, const std::string &suite) const {
    std::ostringstream out;
    out << "# suite: " << suite << "\n# table: " << id << "\n# title: " << title << '\n';
    const nlohmann::json fields = metadata.toJson();
    for (const auto &[key, value] : fields.items())
        out << "# " << key << ": " << (value.is_string() ? value.get<std::string>() : value.dump()) << '\n';
    for (size_t c = 0; c < columns.size(); ++c) out << (c ? "," : "") << csvField(columns[c]);
    out << '\n';
    for (const auto &cells : rows) {
        for (size_t c = 0; c < cells.size(); ++c) {
            std::string text;
            if (std::holds_alternative<double>(cells[c])) {
                char buffer[40];
                std::snprintf(buffer, sizeof buffer, "%.9g", std::get<double>(cells[c]));
                text = buffer;
            } else {
                text = format(cells[c]);
            }
            out << (c ? "," : "") << csvField(text);
        }
        out << '\n';
    }
    return out.str();
}

nlohmann::json Table::toJson() const {
    nlohmann::json out = {{"id", id}, {"title", title}, {"columns", columns}, {"rows", nlohmann::json::array()},
                          {"notes", notes}};
    for (const auto &cells : rows) {
        nlohmann::json row = nlohmann::json::object();
        for (size_t c = 0; c < cells.size(); ++c) row[columns[c]] = cellJson(cells[c]);
        out["rows"].push_back(row);
    }
    return out;
}

Table framesTable(const std::string &title) {
    return Table{"frames",
                 title,
                 {"work", "method", "variable", "value", "frame_ms", "kernel_ms", "gpu_busy", "executor_mode"},
                 {},
                 {"warm frames: median of the timed repeats after a warm-up; frame_ms is host wall time, kernel_ms "
                  "the kernels' time from profiling events, gpu_busy = kernel_ms / frame_ms"}};
}

void addFrame(Table &frames, const std::string &work, const std::string &method, const std::string &variable,
              double value, double frameSeconds, double kernelSeconds, const std::string &executorMode) {
    frames.row({work, method, variable, value, frameSeconds * 1e3, kernelSeconds * 1e3,
                frameSeconds > 0.0 ? kernelSeconds / frameSeconds : 0.0, executorMode});
}

void writeSuite(const fs::path &folder, const Metadata &metadata, const SuiteResult &result) {
    cli::createParentFolder(folder / "x");
    nlohmann::json document = {{"suite", result.suite},
                               {"status", result.status},
                               {"metadata", metadata.toJson()},
                               {"tables", nlohmann::json::array()},
                               {"extra", result.extra}};
    for (const Table &table : result.tables) {
        document["tables"].push_back(table.toJson());
        cli::writeTextAtomically(folder / (result.suite + "." + table.id + ".csv"), table.toCsv(metadata, result.suite),
                                 "benchmark CSV");
    }
    cli::writeTextAtomically(folder / (result.suite + ".json"), document.dump(2) + "\n", "benchmark JSON");
}

void writeTableFiles(const std::vector<Table> &tables, const Metadata &metadata, const std::string &suite,
                     const fs::path &csv, const fs::path &json, const nlohmann::json &extra) {
    if (!csv.empty()) {
        std::string text;
        for (const Table &table : tables) text += table.toCsv(metadata, suite) + "\n";
        cli::createParentFolder(csv);
        cli::writeTextAtomically(csv, text, "benchmark CSV");
    }
    if (!json.empty()) {
        nlohmann::json document = {{"suite", suite}, {"metadata", metadata.toJson()}, {"tables", nlohmann::json::array()}};
        for (const auto &[key, value] : extra.items()) document[key] = value;
        for (const Table &table : tables) document["tables"].push_back(table.toJson());
        cli::createParentFolder(json);
        cli::writeTextAtomically(json, document.dump(2) + "\n", "benchmark JSON");
    }
}

int runStandaloneBenchmark(CLI::App &app, int argc, char **argv, const char *name, std::filesystem::path &csv,
                           std::filesystem::path &json, const std::function<int()> &body) {
    app.add_option("--csv", csv, "write every table to this CSV file");
    app.add_option("--json", json, "write the metadata and every table to this JSON file");
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError &error) {
        return app.exit(error);
    }
    try {
        return body();
    } catch (const std::exception &error) {
        std::fprintf(stderr, "%s: error: %s\n", name, error.what());
        return 1;
    }
}

void printSuite(const SuiteResult &result) {
    std::printf("== %s: %s\n", result.suite.c_str(), result.status.c_str());
    for (const Table &table : result.tables) std::printf("%s\n", table.toText().c_str());
    std::fflush(stdout);
}

}  // namespace tierflow::bench
