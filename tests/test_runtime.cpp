// The OpenCL runtime layer: discovery, selection, capabilities, errors, program cache,
// allocation limits, statistics and trace output.

#include <doctest/doctest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <stdexcept>

#include "dispatcher/build_options.h"
#include "dispatcher/cl_error.h"
#include "dispatcher/device_context.h"
#include "dispatcher/executor.h"

using namespace tierflow;

TEST_CASE("devices are discovered with their capabilities") {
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

TEST_CASE("devices are selected by index, type, name and list") {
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
}

TEST_CASE("an OpenCL error names the status, the call and the place") {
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

TEST_CASE("the program cache builds each variant once per device") {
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

TEST_CASE("build options are spelled one way, and the program cache keys on that spelling") {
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

TEST_CASE("a buffer beyond the device's allocation limit is an error naming it and its size") {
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

TEST_CASE("statistics and the Chrome trace are valid JSON with one row per device") {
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
}
