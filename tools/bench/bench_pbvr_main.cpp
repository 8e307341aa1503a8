// tierflow_bench_pbvr: the PBVR benchmark as a program of its own (tools/bench/bench_pbvr.h).
#include "tools/bench/bench_pbvr.h"

int main(int argc, char **argv) { return tierflow::bench::runPbvrBenchmark(argc, argv); }
