#pragma once
// The PBVR benchmark (thesis tables 6.3 to 6.5 and the calibrated-density accuracy study); its
// usage is at the top of tools/bench/bench_pbvr.cpp. `tierflow_bench_pbvr` is a main that calls it,
// and `tierflow bench` links it in when this header exists (tools/bench/bench.cmake).

namespace tierflow::bench {

/// Parses its own arguments (argv[0] is the program or command name); returns the exit status:
/// 0, 1 for an error (one line on stderr), 2 for a usage error.
int runPbvrBenchmark(int argc, char **argv);

}  // namespace tierflow::bench
