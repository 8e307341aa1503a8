#include "dispatcher/load_balance.h"

#include <algorithm>
#include <numeric>
#include <stdexcept>

namespace tierflow {

Split balanceSplit(double cost, const std::vector<DeviceEstimate> &devices) {
    if (devices.empty()) throw std::invalid_argument("balanceSplit: no device");
    std::vector<size_t> order(devices.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t a, size_t b) { return devices[a].start() < devices[b].start(); });

    double rateSum = 0.0, weightedStart = 0.0, finish = 0.0;
    size_t used = 0;
    for (size_t d : order) {
        // A device that becomes free only after the current finish cannot shorten it.
        if (used > 0 && devices[d].start() >= finish) break;
        rateSum += devices[d].rate;
        weightedStart += devices[d].rate * devices[d].start();
        finish = (cost + weightedStart) / rateSum;
        ++used;
    }
    Split split;
    split.shares.assign(devices.size(), 0.0);
    split.finishSeconds = finish;
    for (size_t i = 0; i < used; ++i) {
        const DeviceEstimate &device = devices[order[i]];
        split.shares[order[i]] = std::max(0.0, device.rate * (finish - device.start()) / cost);
    }
    const double total = std::accumulate(split.shares.begin(), split.shares.end(), 0.0);
    for (double &share : split.shares) share /= total;  // rounding only
    return split;
}

size_t earliestFinish(double cost, const std::vector<DeviceEstimate> &devices) {
    if (devices.empty()) throw std::invalid_argument("earliestFinish: no device");
    size_t best = 0;
    for (size_t d = 1; d < devices.size(); ++d)
        if (devices[d].finish(cost) < devices[best].finish(cost)) best = d;
    return best;
}

std::vector<size_t> apportion(size_t count, const std::vector<double> &shares) {
    std::vector<size_t> parts(shares.size(), 0);
    std::vector<std::pair<double, size_t>> remainders;
    size_t given = 0;
    for (size_t d = 0; d < shares.size(); ++d) {
        const double exact = shares[d] * double(count);
        parts[d] = std::min(count - given, size_t(exact));
        given += parts[d];
        if (shares[d] > 0.0) remainders.push_back({exact - double(parts[d]), d});
    }
    std::stable_sort(remainders.begin(), remainders.end(),
                     [](const auto &a, const auto &b) { return a.first > b.first; });
    for (size_t i = 0; given < count && !remainders.empty(); i = (i + 1) % remainders.size(), ++given)
        ++parts[remainders[i].second];
    return parts;
}

}  // namespace tierflow
