#pragma once
// The time budget's benchmark (tools/bench/bench_budget.cpp): the measured time-against-error
// curve of every scene kind (host/scene/frame_budget.h) and what budgets choose from it.

#include "dispatcher/device.h"
#include "tools/bench/bench_report.h"

namespace tierflow::bench {

SuiteResult runBudgetSuite(const Device &device, const SuiteOptions &options);

}  // namespace tierflow::bench
