// Dispatcher microbenchmark: the cost of one generation (launch, count readback, swap) and
// packages per second for an emit-heavy graph, on one device. Prints medians of repeated runs.
//
//   tierflow_bench_dispatcher [--device D] [--generations N] [--repeats R]

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <stdexcept>
#include <vector>

#include "dispatcher/executor.h"

using namespace tierflow;

namespace {

// A chain: one package re-emits itself until its counter reaches zero, so every generation
// holds exactly one package and the run measures the dispatcher, not the kernel.
const char *chainSource = R"(
__kernel void chain(TF_PROCEDURE_PARAMS) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        uint left = *(__global const uint *)tf_package(&tf, i);
        uint base;
        if (left == 0) continue;
        if (!tf_reserve(&tf, TF_PROC_chain, 1, &base)) { tf_defer(&tf, i); continue; }
        *(__global uint *)tf_slot(&tf, TF_PROC_chain, base) = left - 1;
    }
})";

// A binary tree of the given depth: 2^(d+1) - 1 packages, emission-bound.
const char *treeSource = R"(
__kernel void tree(TF_PROCEDURE_PARAMS) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        uint depth = *(__global const uint *)tf_package(&tf, i);
        uint base;
        if (depth == 0) continue;
        if (!tf_reserve(&tf, TF_PROC_tree, 2, &base)) { tf_defer(&tf, i); continue; }
        *(__global uint *)tf_slot(&tf, TF_PROC_tree, base) = depth - 1;
        *(__global uint *)tf_slot(&tf, TF_PROC_tree, base + 1) = depth - 1;
    }
})";

double median(std::vector<double> values) {
    std::sort(values.begin(), values.end());
    return values[values.size() / 2];
}

}  // namespace

int main(int argc, char **argv) {
    std::string deviceSpec;
    cl_uint generations = 2000, repeats = 5, treeDepth = 20;
    for (int i = 1; i < argc; ++i) {
        std::string arg = argv[i];
        auto next = [&]() -> std::string {
            if (i + 1 >= argc) {
                std::fprintf(stderr, "tierflow_bench_dispatcher: error: %s needs a value\n", arg.c_str());
                std::exit(2);
            }
            return argv[++i];
        };
        if (arg == "--device") deviceSpec = next();
        else if (arg == "--generations") generations = cl_uint(std::stoul(next()));
        else if (arg == "--repeats") repeats = cl_uint(std::stoul(next()));
        else if (arg == "--tree-depth") treeDepth = cl_uint(std::stoul(next()));
        else {
            std::fprintf(stderr, "tierflow_bench_dispatcher: error: unknown option %s\n", arg.c_str());
            return 2;
        }
    }
    try {
        Device device = selectDevices(deviceSpec).front();
        std::printf("device: %s (%s)\n", device.caps.name.c_str(), device.caps.driverVersion.c_str());
        std::printf("%-28s %10s %14s %16s\n", "graph", "pipeline", "us/generation", "packages/s");
        for (size_t depth : {size_t(1), size_t(2), size_t(4), size_t(8)}) {
            ExecutorOptions options;
            options.pipelineDepth = depth;
            Executor executor({device}, options);
            Graph chain;
            Task link = chain.add(Procedure("chain", chainSource, "chain", 4));
            std::vector<double> perGeneration;
            std::vector<cl_uint> start{generations};
            executor.run(Event(chain, "warm-up").add(link, start));
            for (cl_uint r = 0; r < repeats; ++r) {
                RunReport report = executor.run(Event(chain, "chain").add(link, start));
                if (report.generations != generations + 1 || report.packagesRun() != generations + 1)
                    throw std::runtime_error("the chain ran " + std::to_string(report.generations) +
                                             " generations, expected " + std::to_string(generations + 1));
                perGeneration.push_back((report.wallSeconds - report.setupSeconds) / double(report.generations) * 1e6);
            }
            std::printf("%-28s %10zu %14.1f %16s\n", ("chain of " + std::to_string(generations)).c_str(), depth,
                        median(perGeneration), "-");

            Graph tree;
            Task node = tree.add(Procedure("tree", treeSource, "tree", 4).initialCapacity(1u << (treeDepth + 1)));
            std::vector<cl_uint> root{treeDepth};
            executor.run(Event(tree, "warm-up").add(node, root));
            std::vector<double> rate, treePerGeneration;
            for (cl_uint r = 0; r < repeats; ++r) {
                RunReport report = executor.run(Event(tree, "tree").add(node, root));
                if (report.packagesRun() != (size_t(2) << treeDepth) - 1)
                    throw std::runtime_error("the tree ran " + std::to_string(report.packagesRun()) + " packages");
                const double loopSeconds = report.wallSeconds - report.setupSeconds;
                rate.push_back(double(report.packagesRun()) / loopSeconds);
                treePerGeneration.push_back(loopSeconds / double(report.generations) * 1e6);
            }
            std::printf("%-28s %10zu %14.1f %16.3g\n", ("binary tree of depth " + std::to_string(treeDepth)).c_str(),
                        depth, median(treePerGeneration), median(rate));
        }
    } catch (const std::exception &error) {
        std::fprintf(stderr, "tierflow_bench_dispatcher: error: %s\n", error.what());
        return 1;
    }
    return 0;
}
