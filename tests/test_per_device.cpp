// Per-device data (dispatcher/per_device.h): values made by the binder once per device and kept
// across events, the executor index a binder sees, and the read-back helpers over the devices
// that ran an event, on two PoCL devices with a splittable event and on one device.

#include <doctest/doctest.h>

#include <algorithm>
#include <atomic>
#include <mutex>
#include <numeric>
#include <set>

#include "dispatcher/dispatcher.h"
#include "support.h"

using namespace tierflow;

namespace {

// A package {remaining, bucket} with remaining > 1 splits into two halves of the same bucket;
// one with remaining == 1 is a unit and counts itself in its bucket. A root {v, b} ends as
// exactly v units of bucket b, whichever device ran which part of the tree.
struct Halves {
    cl_uint remaining, bucket;
};

const char *kSplitSource = R"CL(
typedef struct { uint remaining, bucket; } Halves;
__kernel void split(TF_PROCEDURE_PARAMS, __global uint *unitsPerBucket, __global uint *packagesHere) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        Halves package = *(__global const Halves *)tf_package(&tf, i);
        uint base;
        if (package.remaining > 1 && !tf_reserve(&tf, TF_PROC_split, 2, &base)) {
            tf_defer(&tf, i);
            continue;
        }
        atomic_inc(packagesHere);
        if (package.remaining == 1) {
            atomic_inc(&unitsPerBucket[package.bucket]);
        } else {
            Halves low = {package.remaining / 2, package.bucket};
            Halves high = {package.remaining - package.remaining / 2, package.bucket};
            *(__global Halves *)tf_slot(&tf, TF_PROC_split, base) = low;
            *(__global Halves *)tf_slot(&tf, TF_PROC_split, base + 1) = high;
        }
    }
})CL";

constexpr cl_uint kBuckets = 8;

// Packages a tree from a root of `value` runs: value units and value - 1 splits.
size_t packagesOfTree(cl_uint value) { return 2 * size_t(value) - 1; }

}  // namespace

TEST_CASE("per-device data: a splittable event's per-device results reduce to exact totals on two devices" *
          doctest::timeout(300)) {
    const std::vector<Device> devices = cpuDevicePair("pthread pthread");
    TF_SKIP_UNLESS_TWO_DEVICES(devices);

    Executor executor(devices);
    PerDevice<Buffer> units("unitsPerBucket"), packagesHere("packagesHere");
    std::mutex seenMutex;
    std::multiset<size_t> bindersSeen;  // executor index of every binder call
    std::atomic<int> made{0};
    auto bindSplit = [&](DeviceContext &device, KernelArgs &args) {
        {
            std::lock_guard lock(seenMutex);
            bindersSeen.insert(device.index());
        }
        Buffer &unitBuffer = units.on(device, [&](DeviceContext &on) {
            ++made;
            return on.createBuffer("unitsPerBucket", kBuckets * sizeof(cl_uint));
        });
        Buffer &packageBuffer = packagesHere.on(device, [&](DeviceContext &on) {
            ++made;
            return on.createBuffer("packagesHere", sizeof(cl_uint));
        });
        fillZero(device, unitBuffer);
        fillZero(device, packageBuffer);
        args.add(unitBuffer).add(packageBuffer);
    };
    Graph graph;
    Task split = graph.add(Procedure("split", kSplitSource, "split", sizeof(Halves)).bind(bindSplit));

    std::vector<Halves> roots;
    std::vector<cl_uint> expectedUnits(kBuckets, 0);
    size_t expectedPackages = 0;
    for (cl_uint k = 0; k < 2000; ++k) {
        cl_uint value = 1 + k % 37;
        roots.push_back({value, k % kBuckets});
        expectedUnits[k % kBuckets] += value;
        expectedPackages += packagesOfTree(value);
    }

    std::vector<cl_mem> firstBuffers;
    for (int round = 0; round < 2; ++round) {
        CAPTURE(round);
        bindersSeen.clear();
        RunReport report = executor.run(Event(graph, "split").add(split, roots).splittable());
        REQUIRE(report.outcome == RunOutcome::Drained);
        CHECK(report.packagesRun() == expectedPackages);

        const std::vector<size_t> ran = devicesThatRan(report);
        REQUIRE(ran == std::vector<size_t>{0, 1});
        // One binder call per device that ran, each knowing its executor index.
        CHECK(bindersSeen == std::multiset<size_t>{0, 1});

        // Reduced over both devices: every unit of every bucket, each counted once.
        CHECK(reduce<cl_uint>(executor, report, units) == expectedUnits);
        // Concatenated: one count per device, in devicesThatRan's order; both devices worked
        // and together they ran every package.
        std::vector<cl_uint> perDevice = concatenate<cl_uint>(executor, report, packagesHere);
        REQUIRE(perDevice.size() == 2);
        CHECK(perDevice[0] > 0);
        CHECK(perDevice[1] > 0);
        CHECK(size_t(perDevice[0]) + perDevice[1] == expectedPackages);
        // readEach gives the same per-device parts.
        std::vector<std::vector<cl_uint>> parts = readEach<cl_uint>(executor, report, units);
        REQUIRE(parts.size() == 2);
        CHECK(std::accumulate(parts[0].begin(), parts[0].end(), size_t(0)) +
                  std::accumulate(parts[1].begin(), parts[1].end(), size_t(0)) ==
              std::accumulate(expectedUnits.begin(), expectedUnits.end(), size_t(0)));

        // The buffers are made once per device and kept across events (the binder zeroes them).
        std::vector<cl_mem> buffers{units.at(0).get(), units.at(1).get()};
        if (round == 0) firstBuffers = buffers;
        CHECK(buffers == firstBuffers);
        CHECK(buffers[0] != buffers[1]);
    }
    CHECK(made == 4);  // two PerDevice buffers on each of two devices, over both events
    CHECK(units.devices() == std::vector<size_t>{0, 1});
}

TEST_CASE("per-device data: values are made once per device and misuse names the data" * doctest::timeout(300)) {
    Executor &executor = testExecutor();
    DeviceContext &device = executor.device(0);
    CHECK(device.index() == 0);

    PerDevice<int> counters("counters");
    int calls = 0;
    int &first = counters.on(device, [&](DeviceContext &) { return ++calls * 10; });
    int &again = counters.on(device, [&](DeviceContext &) { return ++calls * 10; });
    CHECK(calls == 1);
    CHECK(&first == &again);
    CHECK(counters.at(0) == 10);
    CHECK(counters.has(0));
    CHECK_FALSE(counters.has(1));
    CHECK_THROWS_WITH_AS(counters.at(1), doctest::Contains("'counters' has no value on device 1"), std::out_of_range);

    // A second context with the same index (another executor's device 0) is refused by name.
    DeviceContext other(device.device());
    CHECK_THROWS_WITH_AS(counters.on(other, [](DeviceContext &) { return 0; }),
                         doctest::Contains("'counters' already holds a value for device 0 of another executor"),
                         std::invalid_argument);
    counters.clear();
    CHECK(counters.devices().empty());

    // The read-back helpers visit the devices a report lists, each once, and name the data when
    // a device that ran has none or its bytes do not fit the element type.
    RunReport report;
    report.devices.push_back({0, "a", 1, 0.0, 0.0, 0.0});
    report.devices.push_back({0, "a", 1, 0.0, 0.0, 0.0});  // two parts on one device
    CHECK(devicesThatRan(report) == std::vector<size_t>{0});
    PerDevice<Buffer> odd("oddBytes");
    CHECK_THROWS_WITH_AS(reduce<cl_uint>(executor, report, odd), doctest::Contains("'oddBytes' has no value on device 0"),
                         std::out_of_range);
    const unsigned char bytes[6] = {1, 2, 3, 4, 5, 6};
    odd.on(device, [&](DeviceContext &on) { return on.createBuffer("oddBytes", sizeof bytes, CL_MEM_READ_WRITE, bytes); });
    CHECK_THROWS_WITH_AS(readEach<cl_uint>(executor, report, odd),
                         doctest::Contains("'oddBytes' on device 0 holds 6 bytes, not a multiple of the 4-byte"),
                         std::invalid_argument);
    CHECK(concatenate<unsigned char>(executor, report, odd) == std::vector<unsigned char>(bytes, bytes + 6));
    CHECK(reduce<unsigned char>(executor, RunReport{}, odd).empty());  // no device ran: nothing to reduce
}
