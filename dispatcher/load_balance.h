#pragma once
// Tier one's cost model: how long a device takes for a piece of work, and how to split a
// divisible event over devices so that all of them finish together.
//
// A device d runs `units` of cost of a graph in  fixed_d + units / rate_d  seconds, where rate_d
// (cost units per second of kernel time) and fixed_d (seconds a run costs beyond its kernels:
// argument binding, uploads, launches, the count round trips) are measured per graph and per
// device by the executor, and busy_d is the work already placed there. Splitting `cost` units
// over a set S of devices that all finish at time T needs
//     sum_{d in S} rate_d (T - start_d) = cost,   start_d = busy_d + fixed_d,
// so T = (cost + sum rate_d start_d) / sum rate_d. Adding devices in order of start_d lowers T
// only while T is later than the next device's start (water filling): a slow device whose
// fixed cost alone outlasts the others' whole share gets nothing. Adding a PoCL CPU to a GPU
// therefore helps exactly when the CPU can finish its share before the GPU finishes the rest.

#include <cstddef>
#include <vector>

namespace tierflow {

struct DeviceEstimate {
    double rate = 1.0;          ///< cost units per second (> 0)
    double fixedSeconds = 0.0;  ///< per-run cost beyond the kernels
    double busySeconds = 0.0;   ///< work already placed on the device
    double start() const { return busySeconds + fixedSeconds; }
    double finish(double units) const { return start() + units / rate; }
};

struct Split {
    std::vector<double> shares;  ///< per device, summing to 1; 0 for devices left out
    double finishSeconds = 0.0;  ///< when every device with a share is done
};

/// The makespan-minimising split of a divisible event of `cost` units (cost > 0).
Split balanceSplit(double cost, const std::vector<DeviceEstimate> &devices);

/// The device where an indivisible event of `cost` units finishes first (ties: lower index).
size_t earliestFinish(double cost, const std::vector<DeviceEstimate> &devices);

/// Splits `count` items in proportion to `shares` (largest remainders), so the parts sum to
/// `count` and a share of 0 gets no item.
std::vector<size_t> apportion(size_t count, const std::vector<double> &shares);

}  // namespace tierflow
