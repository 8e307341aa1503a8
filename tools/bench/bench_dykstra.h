#pragma once
// The Dykstra / Mumford-Shah benchmark (thesis section 6.4, table 6.6, and issue 5's performance
// evidence); its usage is at the top of tools/bench/bench_dykstra.cpp. `tierflow_bench_dykstra` is a
// main that calls it, and `tierflow bench --suite dykstra` links it in when this header exists
// (tools/bench/bench.cmake).

namespace tierflow::bench {

/// Parses its own arguments (argv[0] is the program or command name); returns the exit status:
/// 0, 1 for an error (one line on stderr), 2 for a usage error.
int runDykstraBenchmark(int argc, char **argv);

}  // namespace tierflow::bench
