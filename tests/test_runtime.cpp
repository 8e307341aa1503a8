// The OpenCL runtime layer: discovery, selection, capabilities, errors, program cache,
// allocation limits, statistics and trace output.

#include <doctest/doctest.h>

#include <nlohmann/json.hpp>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "dispatcher/build_options.h"
#include "dispatcher/cl_error.h"
#include "dispatcher/device_context.h"
#include "dispatcher/executor.h"

using namespace tierflow;

TEST_CASE("devices are discovered with their capabilities" * doctest::timeout(300)) {
    std::vector<Device> devices = discoverDevices();
    REQUIRE(!devices.empty());
    for (size_t i = 0; i < devices.size(); ++i) {
        const Device &device = devices[i];
        CHECK(device.index == int(i));
        CHECK(!device.caps.name.empty());
        CHECK(device.caps.computeUnits >= 1);
        CHECK(device.caps.maxWorkGroupSize >= 1);
        CHECK(device.caps.maxAllocBytes >= 1);
        CHECK(device.caps.maxAllocBytes <= device.caps.globalMemBytes);
        CHECK(device.caps.localMemBytes > 0);
        // The capability flags follow the extension list, not the vendor.
        CHECK(device.caps.int64Atomics == (device.caps.hasExtension("cl_khr_int64_base_atomics") &&
                                           device.caps.hasExtension("cl_khr_int64_extended_atomics")));
        CHECK(describe(device).find(device.caps.name) != std::string::npos);
    }
}

TEST_CASE("devices are selected by index, type, name and list" * doctest::timeout(300)) {
    std::vector<Device> all = discoverDevices();
    REQUIRE(!all.empty());
    CHECK(selectDevices("0").front().index == 0);
    CHECK(selectDevices("all").size() == all.size());
    std::string type(to_string(all[0].caps.type));
    for (const Device &device : selectDevices(type)) CHECK(to_string(device.caps.type) == type);
    std::string fragment = all[0].caps.name.substr(0, 4);
    CHECK(!selectDevices(fragment).empty());
    CHECK(selectDevices("0,0").size() == 1);  // duplicates removed
    CHECK_THROWS_WITH(selectDevices("99"), doctest::Contains("--device 99"));
    CHECK_THROWS_WITH(selectDevices("no-such-device-anywhere"), doctest::Contains("no-such-device-anywhere"));
    // Issue 14, finding 3: a list naming nothing crashed the callers that take the first device.
    CHECK_THROWS_WITH(selectDevices(","), doctest::Contains("names no device"));
    CHECK_THROWS_WITH(selectDevices(" , ,"), doctest::Contains("names no device"));
    CHECK_THROWS_WITH(selectDevices("123456789012345678901234"), doctest::Contains("no device with that index"));
}

TEST_CASE("an OpenCL error names the status, the call and the place" * doctest::timeout(60)) {
    ClError error(CL_OUT_OF_RESOURCES, "clEnqueueNDRangeKernel", "procedure 'p'");
    std::string message = error.what();
    CHECK(message.find("CL_OUT_OF_RESOURCES") != std::string::npos);
    CHECK(message.find("clEnqueueNDRangeKernel") != std::string::npos);
    CHECK(message.find("test_runtime.cpp") != std::string::npos);
    CHECK(message.find("procedure 'p'") != std::string::npos);
    CHECK(clStatusName(CL_INVALID_KERNEL_ARGS) == "CL_INVALID_KERNEL_ARGS");
    CHECK(clStatusName(-12345) == "CL_UNKNOWN(-12345)");
    CHECK_THROWS_AS(TF_CHECK_CL(clReleaseMemObject(nullptr)), ClError);
}

TEST_CASE("the program cache builds each variant once per device" * doctest::timeout(300)) {
    DeviceContext device(selectDevices("").front());
    const char *source = R"(
    #ifndef SCALE
    #define SCALE 1
    #endif
    __kernel void scale(__global int *x) { x[get_global_id(0)] *= SCALE; })";
    cl_program first = device.programs().get(source, "-DSCALE=2");
    cl_program again = device.programs().get(source, "-DSCALE=2");
    cl_program other = device.programs().get(source, "-DSCALE=3");
    CHECK(first == again);
    CHECK(first != other);
    CHECK(device.programs().builds() == 2);

    // The variant really differs: run both.
    for (int scale : {2, 3}) {
        Kernel kernel = device.programs().createKernel(source, "-DSCALE=" + std::to_string(scale), "scale");
        int values[4] = {1, 2, 3, 4};
        Buffer buffer = device.createBuffer("values", sizeof values, CL_MEM_READ_WRITE, values);
        KernelArgs(kernel.get()).add(buffer);
        size_t global = 4;
        TF_CHECK_CL(clEnqueueNDRangeKernel(device.queue(), kernel.get(), 1, nullptr, &global, nullptr, 0, nullptr, nullptr));
        device.read(buffer, values, sizeof values);
        CHECK(values[3] == 4 * scale);
    }
    CHECK_THROWS_WITH_AS(device.programs().get("__kernel void k() { syntax error }", ""),
                         doctest::Contains("build log"), ClError);
}

TEST_CASE("build options are spelled one way, and the program cache keys on that spelling" * doctest::timeout(300)) {
    BuildOptions options;
    options.define("TF_B", 2).define("TF_A", true).flag("-cl-fast-relaxed-math").define("TF_C", "TF_PROC_x");
    CHECK(options.str() == "-cl-fast-relaxed-math -DTF_A=1 -DTF_B=2 -DTF_C=TF_PROC_x");
    options.define("TF_B", size_t(3));  // a later define replaces, as on a command line
    CHECK(options.str() == "-cl-fast-relaxed-math -DTF_A=1 -DTF_B=3 -DTF_C=TF_PROC_x");
    // Floats: the shortest decimal that reads back exactly, always a floating literal.
    CHECK(BuildOptions().define("F", 0.1f).define("G", 3.0f).define("H", 1e-7f).str() == "-DF=0.1f -DG=3.0f -DH=1e-07f");
    CHECK(BuildOptions().define("D", 0.1).define("E", -2.0).str() == "-DD=0.1 -DE=-2.0");
    CHECK_THROWS_AS(BuildOptions().define("F", std::nanf("")), std::invalid_argument);
    CHECK_THROWS_AS(BuildOptions().define("A B", 1), std::invalid_argument);
    CHECK(BuildOptions().define("E", "").str() == "-DE=");
    CHECK(canonicalBuildOptions("  -DB=2 -D A=1\t-DX -I dir -cl-mad-enable") == "-I dir -cl-mad-enable -DA=1 -DB=2 -DX=1");

    DeviceContext device(selectDevices("").front());
    const char *source = "__kernel void k(__global int *x) { x[0] = A + B; }";
    cl_program first = device.programs().get(source, "-DA=1 -DB=2");
    CHECK(device.programs().get(source, "-DB=2  -D A=1") == first);
    CHECK(device.programs().get(source, BuildOptions().define("B", 2).define("A", 1).str()) == first);
    CHECK(device.programs().builds() == 1);
}

TEST_CASE("a buffer beyond the device's allocation limit is an error naming it and its size" * doctest::timeout(300)) {
    DeviceContext device(selectDevices("").front());
    size_t tooBig = size_t(device.caps().maxAllocBytes) + 1;
    CHECK_THROWS_WITH_AS(device.createBuffer("huge volume", tooBig), doctest::Contains("huge volume"),
                         DeviceMemoryError);
    CHECK_THROWS_WITH_AS(device.createBuffer("huge volume", tooBig), doctest::Contains("CL_DEVICE_MAX_MEM_ALLOC_SIZE"),
                         DeviceMemoryError);
    Buffer fine = device.createBuffer("small", 4096);
    CHECK(fine.bytes() == 4096);
    CHECK(device.allocatedBytes() >= 4096);
}

TEST_CASE("statistics and the Chrome trace are valid JSON with one row per device" * doctest::timeout(300)) {
    ExecutorOptions options;
    options.trace = true;
    Executor executor({selectDevices("").front()}, options);
    Graph graph;
    Task touch = graph.add(Procedure("touch", "__kernel void touch(TF_PROCEDURE_PARAMS) { TF_CONTEXT(tf); }", "touch", 4));
    std::vector<cl_uint> packages(10, 1);
    RunReport report = executor.run(Event(graph, "touch").add(touch, packages));

    nlohmann::json stats = nlohmann::json::parse(report.toJson());
    CHECK(stats["event"] == "touch");
    CHECK(stats["outcome"] == "drained");
    CHECK(stats["generations"] == 1);
    CHECK(stats["procedures"][0]["packages"] == 10);
    CHECK(stats["devices"].size() == 1);
    CHECK(stats["wall_seconds"].get<double>() > 0.0);

    nlohmann::json trace = nlohmann::json::parse(executor.traceJson());
    size_t slices = 0, rows = 0;
    for (const auto &row : trace["traceEvents"]) {
        // Launches enqueued ahead of the count readback may find empty queues; they stay in the
        // trace (they cost device time) with zero packages.
        if (row["ph"] == "X" && row["args"]["packages"] == 10) {
            ++slices;
            CHECK(row["name"] == "touch");
            CHECK(row["dur"].get<double>() >= 0.0);
        }
        if (row["ph"] == "M") ++rows;
    }
    CHECK(slices == 1);
    CHECK(rows == 1);

    // writeTrace puts the whole trace in place or, failing, nothing, and names the file.
    const std::filesystem::path folder = std::filesystem::temp_directory_path() /
                                         ("tierflow-trace-" + std::to_string(::getpid()));
    std::filesystem::create_directories(folder);
    executor.writeTrace(folder / "trace.json");
    std::ifstream written(folder / "trace.json");
    CHECK(nlohmann::json::parse(written) == trace);
    const std::filesystem::path nowhere = folder / "missing" / "trace.json";
    try {
        executor.writeTrace(nowhere);
        FAIL("writeTrace into a missing folder succeeded");
    } catch (const std::runtime_error &error) {
        CHECK(std::string(error.what()).find(nowhere.string()) != std::string::npos);
    }
    size_t files = 0;
    for ([[maybe_unused]] const auto &entry : std::filesystem::directory_iterator(folder)) ++files;
    CHECK(files == 1);  // no temporary left behind
    std::filesystem::remove_all(folder);
}

namespace {
/// A report in which every field is set and differs from the other part's.
RunReport reportPart(size_t scale, size_t device, RunOutcome outcome) {
    RunReport report;
    report.event = "part " + std::to_string(scale);
    report.outcome = outcome;
    report.generations = 2 * scale;
    report.queueGrowths = 3 * scale;
    report.wallSeconds = 5.0 * double(scale);
    report.setupSeconds = 1.0 * double(scale);
    report.deviceSeconds = 2.0 * double(scale);
    report.overheadSecondsPerGeneration = 0.25 * double(scale);
    report.procedures = {{"a", 10 * scale, 4 * scale, 2 * scale, 1 * scale, 0.5 * double(scale)},
                         {"b", 20 * scale, 6 * scale, 3 * scale, 5 * scale, 1.5 * double(scale)}};
    report.devices = {{device, "device " + std::to_string(device), 2 * scale, 2.0 * double(scale),
                       5.0 * double(scale), 1.0 * double(scale)}};
    report.placement = {{device, 0, 7 * scale, 9 * scale}};
    return report;
}

struct Totals {
    RunOutcome outcome;
    size_t generations, queueGrowths;
    double wallSeconds, setupSeconds, deviceSeconds;
};

void checkTotals(const RunReport &total, const Totals &expected) {
    CHECK(total.event == "part 1");
    CHECK(total.outcome == expected.outcome);
    CHECK(total.generations == expected.generations);
    CHECK(total.queueGrowths == expected.queueGrowths);
    CHECK(total.wallSeconds == doctest::Approx(expected.wallSeconds));
    CHECK(total.setupSeconds == doctest::Approx(expected.setupSeconds));
    CHECK(total.deviceSeconds == doctest::Approx(expected.deviceSeconds));
}

void checkProcedures(const RunReport &total) {
    REQUIRE(total.procedures.size() == 2);
    CHECK(total.procedures[0].name == "a");
    CHECK(total.procedures[0].packages == 30);
    CHECK(total.procedures[0].launches == 12);
    CHECK(total.procedures[0].deferred == 6);
    CHECK(total.procedures[0].dropped == 3);
    CHECK(total.procedures[0].deviceSeconds == doctest::Approx(1.5));
    CHECK(total.procedures[1].packages == 60);
    CHECK(total.procedures[1].launches == 18);
    CHECK(total.procedures[1].deferred == 9);
    CHECK(total.procedures[1].dropped == 15);
    CHECK(total.procedures[1].deviceSeconds == doctest::Approx(4.5));
    CHECK(total.packagesRun() == 90);
    CHECK(total.packagesDropped() == 18);
}
}  // namespace

TEST_CASE("appending a run report adds every count and time of the part that followed" *
          doctest::timeout(120)) {
    RunReport total;
    total.append(reportPart(1, 0, RunOutcome::Drained));
    const RunReport first = reportPart(1, 0, RunOutcome::Drained);
    CHECK(total.toJson() == first.toJson());  // appending to an empty report copies

    total.append(reportPart(2, 0, RunOutcome::DeadlineExceeded)).append(reportPart(0, 1, RunOutcome::Cancelled));
    // The first outcome that was not Drained; counts and times add.
    checkTotals(total, {RunOutcome::DeadlineExceeded, 6, 9, 15.0, 3.0, 6.0});
    // Averaged over generations: (0.25 * 2 + 0.5 * 4) / 6.
    CHECK(total.overheadSecondsPerGeneration == doctest::Approx(2.5 / 6.0));
    checkProcedures(total);
    REQUIRE(total.devices.size() == 2);  // the same device once, its runs added
    CHECK(total.devices[0].device == 0);
    CHECK(total.devices[0].generations == 6);
    CHECK(total.devices[0].deviceSeconds == doctest::Approx(6.0));
    CHECK(total.devices[0].wallSeconds == doctest::Approx(15.0));
    CHECK(total.devices[0].setupSeconds == doctest::Approx(3.0));
    CHECK(total.devices[1].device == 1);
    CHECK(total.placement.size() == 3);
    CHECK(total.placement[1].firstPackage == 14);

    // Parts of other graphs meet by name.
    RunReport other;
    other.procedures = {{"b", 1}, {"c", 2}};
    total.append(other);
    REQUIRE(total.procedures.size() == 3);
    CHECK(total.procedures[1].packages == 61);
    CHECK(total.procedures[2].name == "c");
    CHECK(total.procedures[2].packages == 2);

    // A later outcome shows where the first drained.
    RunReport drained = reportPart(1, 0, RunOutcome::Drained);
    drained.append(reportPart(1, 0, RunOutcome::GenerationLimit));
    CHECK(drained.outcome == RunOutcome::GenerationLimit);
}

TEST_CASE("concurrent run reports take the longest part's time and add the work" * doctest::timeout(120)) {
    const RunReport one = reportPart(1, 0, RunOutcome::Drained);
    CHECK(RunReport::combineConcurrent({one}).toJson() == one.toJson());  // one part as it is
    CHECK(RunReport::combineConcurrent({}).procedures.empty());

    const RunReport total = RunReport::combineConcurrent(
        {one, reportPart(2, 1, RunOutcome::Cancelled), reportPart(0, 2, RunOutcome::Drained)});
    // The longest part's generations, wall and set-up time; growths and kernel time add.
    checkTotals(total, {RunOutcome::Cancelled, 4, 9, 10.0, 2.0, 6.0});
    // Every device's loop time not covered by kernels, (5 - 1 - 2) + (10 - 2 - 4), over 6 generations.
    CHECK(total.overheadSecondsPerGeneration == doctest::Approx(6.0 / 6.0));
    checkProcedures(total);
    REQUIRE(total.devices.size() == 3);
    CHECK(total.devices[1].device == 1);
    CHECK(total.devices[1].generations == 4);
    CHECK(total.devices[1].wallSeconds == doctest::Approx(10.0));
    CHECK(total.devices[1].setupSeconds == doctest::Approx(2.0));
    REQUIRE(total.placement.size() == 3);
    CHECK(total.placement[1].device == 1);
    CHECK(total.placement[1].packageCount == 18);
}
