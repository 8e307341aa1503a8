#pragma once
// Host loops over cells or pixels that a frame needs between device runs (PBVR's per-cell
// counts, the superimposition of the subpixel buffer). Beside a GPU, one core doing them would
// take longer than the kernels; split over the host's cores they do not. The standard parallel
// algorithms would do, but GCC's need TBB at link time, which a plain thread split does not.

#include <algorithm>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

namespace tierflow {

/// Calls body(begin, end) for contiguous ranges covering [0, count), on up to the host's
/// hardware threads, ranges of at least `grain` items. Bodies must write disjoint outputs.
/// The first exception a body throws is rethrown after all ranges finished.
template <typename Body>
void parallelFor(size_t count, Body body, size_t grain = 8192) {
    const size_t hardware = std::max<size_t>(1, std::thread::hardware_concurrency());
    const size_t threads = std::clamp<size_t>(count / std::max<size_t>(grain, 1), 1, hardware);
    if (threads == 1) {
        body(size_t(0), count);
        return;
    }
    std::vector<std::exception_ptr> failures(threads);
    std::vector<std::thread> workers;
    for (size_t t = 0; t < threads; ++t)
        workers.emplace_back([&, t] {
            try {
                body(count * t / threads, count * (t + 1) / threads);
            } catch (...) {
                failures[t] = std::current_exception();
            }
        });
    for (std::thread &worker : workers) worker.join();
    for (const std::exception_ptr &failure : failures)
        if (failure) std::rethrow_exception(failure);
}

}  // namespace tierflow
