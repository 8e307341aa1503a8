// tierflow_bench_illumination: the global illumination benchmark as a program of its own
// (tools/bench/bench_illumination.h).
#include "tools/bench/bench_illumination.h"

int main(int argc, char **argv) { return tierflow::bench::runIlluminationBenchmark(argc, argv); }
