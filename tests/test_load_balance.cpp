// Tier one's cost model (dispatcher/load_balance.h): the makespan split of a divisible event,
// the earliest-finish choice for an indivisible one, and the apportioning of packages; then the
// executor on a heterogeneous pair of PoCL devices (pthread: all cores; basic: one), where the
// split must be the model's split of what the executor measured.

#include <doctest/doctest.h>

#include <cstdlib>
#include <map>
#include <mutex>
#include <numeric>
#include <vector>

#include "dispatcher/executor.h"
#include "dispatcher/load_balance.h"
#include "support.h"

using namespace tierflow;

namespace {
double sum(const std::vector<double> &values) { return std::accumulate(values.begin(), values.end(), 0.0); }
}  // namespace

TEST_CASE("load balance: equal devices share equally, rates 3:1 share 3:1" * doctest::timeout(60)) {
    Split equal = balanceSplit(8.0, {{2.0, 0.0, 0.0}, {2.0, 0.0, 0.0}});
    CHECK(equal.shares[0] == doctest::Approx(0.5));
    CHECK(equal.shares[1] == doctest::Approx(0.5));
    CHECK(equal.finishSeconds == doctest::Approx(2.0));  // 4 units at 2 per second

    Split skewed = balanceSplit(4.0, {{3.0, 0.0, 0.0}, {1.0, 0.0, 0.0}});
    CHECK(skewed.shares[0] == doctest::Approx(0.75));
    CHECK(skewed.shares[1] == doctest::Approx(0.25));
    CHECK(skewed.finishSeconds == doctest::Approx(1.0));
}

TEST_CASE("load balance: a slow device with a fixed cost helps only when the work is large" * doctest::timeout(60)) {
    // A GPU-like device (rate 100, 1 ms per run) and a CPU-like one (rate 1, 50 ms per run).
    const std::vector<DeviceEstimate> pair{{100.0, 0.001, 0.0}, {1.0, 0.05, 0.0}};
    Split small = balanceSplit(1.0, pair);  // the GPU alone is done after 11 ms, before the CPU starts
    CHECK(small.shares[0] == doctest::Approx(1.0));
    CHECK(small.shares[1] == 0.0);
    CHECK(small.finishSeconds == doctest::Approx(0.011));

    Split large = balanceSplit(100.0, pair);
    CHECK(large.shares[1] > 0.0);
    CHECK(sum(large.shares) == doctest::Approx(1.0));
    // Both finish together, earlier than the GPU alone (1.001 s).
    for (size_t d = 0; d < 2; ++d) CHECK(pair[d].finish(large.shares[d] * 100.0) == doctest::Approx(large.finishSeconds));
    CHECK(large.finishSeconds < pair[0].finish(100.0));
    CHECK(large.finishSeconds == doctest::Approx((100.0 + 100.0 * 0.001 + 1.0 * 0.05) / 101.0));
}

TEST_CASE("load balance: work already placed moves the split to the idle device" * doctest::timeout(60)) {
    Split split = balanceSplit(2.0, {{1.0, 0.0, 1.0}, {1.0, 0.0, 0.0}});  // device 0 busy for 1 s
    CHECK(split.shares[0] == doctest::Approx(0.25));
    CHECK(split.shares[1] == doctest::Approx(0.75));
    CHECK(split.finishSeconds == doctest::Approx(1.5));
    CHECK(balanceSplit(0.5, {{1.0, 0.0, 1.0}, {1.0, 0.0, 0.0}}).shares[0] == 0.0);
}

TEST_CASE("load balance: earliest finish for indivisible events, ties to the lower index" * doctest::timeout(60)) {
    CHECK(earliestFinish(1.0, {{1.0, 0.0, 0.0}, {1.0, 0.0, 0.0}}) == 0);
    CHECK(earliestFinish(1.0, {{1.0, 0.0, 0.5}, {1.0, 0.0, 0.0}}) == 1);
    CHECK(earliestFinish(10.0, {{1.0, 0.0, 0.0}, {100.0, 1.0, 0.0}}) == 1);  // 1.1 s against 10 s
    CHECK(earliestFinish(0.5, {{1.0, 0.0, 0.0}, {100.0, 1.0, 0.0}}) == 0);
    CHECK_THROWS(earliestFinish(1.0, {}));
    CHECK_THROWS(balanceSplit(1.0, {}));
}

TEST_CASE("load balance: apportion sums to the count and follows the shares within one item" * doctest::timeout(60)) {
    for (size_t count : {0u, 1u, 2u, 7u, 1000u, 1001u}) {
        CAPTURE(count);
        const std::vector<double> shares{0.2, 0.0, 0.5, 0.3};
        const std::vector<size_t> parts = apportion(count, shares);
        CHECK(std::accumulate(parts.begin(), parts.end(), size_t(0)) == count);
        CHECK(parts[1] == 0);
        for (size_t d = 0; d < shares.size(); ++d) CHECK(std::abs(double(parts[d]) - shares[d] * double(count)) < 1.0);
    }
    CHECK(apportion(5, {1.0, 0.0}) == std::vector<size_t>{5, 0});
}

TEST_CASE("tier one: on pthread + basic PoCL devices the split is the model's split of the measurements" *
          doctest::timeout(300)) {
    const std::vector<Device> devices = cpuDevicePair("pthread basic");
    TF_SKIP_UNLESS_TWO_DEVICES(devices);
    // Enough arithmetic per package that kernel time dominates the launch.
    const char *source = R"(
    __kernel void spin(TF_PROCEDURE_PARAMS, __global float *out) {
        TF_CONTEXT(tf);
        TF_FOR_EACH_PACKAGE(tf, i) {
            uint value = *(__global const uint *)tf_package(&tf, i);
            float x = (float)value;
            for (int k = 0; k < 2000; ++k) x = x * 0.999f + 1.0f;
            out[value] = x;
        }
    })";
    const size_t count = 20000;
    std::map<DeviceContext *, Buffer> outputs;
    std::mutex mutex;
    Graph graph;
    Task spin = graph.add(Procedure("spin", source, "spin", 4).bind([&](DeviceContext &device, KernelArgs &args) {
        std::lock_guard lock(mutex);  // binders of different devices run on different threads
        Buffer &buffer = outputs[&device];
        if (!buffer) buffer = device.createBuffer("spin output", count * sizeof(float));
        args.add(buffer);
    }));
    std::vector<cl_uint> values(count);
    std::iota(values.begin(), values.end(), 0u);
    Executor executor(devices);
    for (int frame = 0; frame < 4; ++frame) {
        CAPTURE(frame);
        std::vector<DeviceEstimate> estimates{executor.estimate(0, graph), executor.estimate(1, graph)};
        const std::vector<size_t> expected = apportion(count, balanceSplit(double(count), estimates).shares);
        RunReport report = executor.run(Event(graph, "frame").add(spin, values).cost(double(count)).splittable());
        std::vector<size_t> placed(2, 0);
        for (const PlacementRecord &part : report.placement) placed.at(part.device) += part.packageCount;
        CHECK(placed == expected);
        CHECK(report.packagesRun() == count);
        // After a run every device that took part has a measured rate for this graph.
        for (size_t d = 0; d < 2; ++d)
            if (placed[d] > 0) CHECK(executor.estimate(d, graph).rate > 0.0);
    }
    // A graph of other procedures has no history: it falls back to the device-wide rate.
    Graph other;
    other.add(Procedure("other", source, "spin", 4));
    CHECK(executor.estimate(0, other).fixedSeconds == 0.0);
    CHECK(executor.estimate(0, other).rate == doctest::Approx(executor.throughput()[0]));
}
