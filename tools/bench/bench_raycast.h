#pragma once
// The local-illumination ray caster's benchmarks (tools/bench/bench_raycast.cpp): tiles against rays
// over image sizes, and the speed-for-accuracy curve over the step size.

#include "dispatcher/device.h"
#include "host/core/image.h"
#include "tools/bench/bench_report.h"

namespace tierflow::bench {

SuiteResult runRaycastSuite(const Device &device, const SuiteOptions &options);

/// Root-mean-square difference over every channel of premultiplied RGBA; the images must
/// have the same size (std::invalid_argument otherwise).
double rmse(const RgbaImage &a, const RgbaImage &b);
/// 20 log10(1 / rmse) for values in [0, 1]; infinity for identical images.
double psnr(double rmse);

}  // namespace tierflow::bench
