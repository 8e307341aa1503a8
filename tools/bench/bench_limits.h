#pragma once
// The device's own limits (copy and streaming bandwidth, launch floor, trilinear sampling rate
// through images and buffers), against which the algorithms' figures are read. See
// tools/bench/bench_limits.cpp for the options.

namespace tierflow::bench {

/// argv[0] is ignored; prints a table; throws std::invalid_argument on bad options.
int runDeviceLimitsBenchmark(int argc, char **argv);

}  // namespace tierflow::bench
