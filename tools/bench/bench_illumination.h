#pragma once
// The global illumination benchmark (thesis tables 6.1 and 6.2, and the speed-for-accuracy
// sweep of issue 3); its usage is at the top of tools/bench/bench_illumination.cpp.
// `tierflow_bench_illumination` is a main that calls it, and `tierflow bench` links it in when
// this header exists (tools/bench/bench.cmake).

namespace tierflow::bench {

/// Parses its own arguments (argv[0] is the program or command name); returns the exit status:
/// 0, 1 for an error (one line on stderr), 2 for a usage error.
int runIlluminationBenchmark(int argc, char **argv);

}  // namespace tierflow::bench
