#pragma once
// Per-device data: one value (typically a Buffer) per device of an executor, made the first
// time a binder asks for it on that device and kept across events, as StarPU's data handles
// keep one replica per memory node. A binder runs once per event and device, on that device's
// thread and at the same time as the other devices' binders (graph.h: ArgumentBinder), so state
// shared between devices needs a PerDevice, never one variable the binders assign in turn.
//
//   tierflow::PerDevice<tierflow::Buffer> visits("visits");
//   procedure.bind([&visits](tierflow::DeviceContext &device, tierflow::KernelArgs &args) {
//       tierflow::Buffer &buffer = visits.on(device, [](tierflow::DeviceContext &made) {
//           return made.createBuffer("visits", 16 * sizeof(cl_uint));
//       });
//       tierflow::fillZero(device, buffer);  // every event counts from zero
//       args.add(buffer);
//   });
//   tierflow::RunReport report = executor.run(event);   // one device or several (splittable)
//   std::vector<cl_uint> total = tierflow::reduce<cl_uint>(executor, report, visits);
//
// The read-back helpers visit only the devices that ran the event (RunReport::devices): a
// device that ran an earlier event still holds that event's values.

#include <cstddef>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "dispatcher/cl_handle.h"
#include "dispatcher/device_context.h"
#include "dispatcher/executor.h"
#include "dispatcher/run_report.h"

namespace tierflow {

namespace per_device_detail {
[[noreturn]] void throwMissing(const std::string &name, size_t device);
[[noreturn]] void throwOtherExecutor(const std::string &name, size_t device);
[[noreturn]] void throwElementSize(const std::string &name, size_t device, size_t bytes, size_t elementBytes);
[[noreturn]] void throwUnequalSizes(const std::string &name, size_t firstDevice, size_t firstBytes, size_t device,
                                    size_t bytes);
}  // namespace per_device_detail

/// One T per executor index. Thread-safe: binders of different devices may call on() at once.
/// One PerDevice serves one executor (a second executor's device of the same index is refused).
template <typename T>
class PerDevice {
  public:
    /// `name` appears in the errors of the read-back helpers.
    explicit PerDevice(std::string name = "per-device data") : name_(std::move(name)) {}
    PerDevice(const PerDevice &) = delete;
    PerDevice &operator=(const PerDevice &) = delete;

    /// `device`'s value: the one made earlier, else `make(device)`'s (called once per device,
    /// outside the lock, so that devices allocate and upload at the same time).
    template <typename Make>
    T &on(DeviceContext &device, Make &&make) {
        {
            std::lock_guard lock(mutex_);
            auto found = values_.find(device.index());
            if (found != values_.end()) return checked(found->second, device);
        }
        auto made = std::make_unique<T>(std::forward<Make>(make)(device));
        std::lock_guard lock(mutex_);
        auto [entry, inserted] = values_.try_emplace(device.index(), Entry{&device, std::move(made)});
        return checked(entry->second, device);
    }

    bool has(size_t device) const {
        std::lock_guard lock(mutex_);
        return values_.count(device) != 0;
    }
    /// The value made on executor device `device`; throws naming this PerDevice if none was.
    T &at(size_t device) {
        std::lock_guard lock(mutex_);
        auto found = values_.find(device);
        if (found == values_.end()) per_device_detail::throwMissing(name_, device);
        return *found->second.value;
    }
    const T &at(size_t device) const { return const_cast<PerDevice *>(this)->at(device); }
    /// Executor indices that hold a value, in order.
    std::vector<size_t> devices() const {
        std::lock_guard lock(mutex_);
        std::vector<size_t> indices;
        for (const auto &entry : values_) indices.push_back(entry.first);
        return indices;
    }
    const std::string &name() const { return name_; }
    /// Drops every value (the next binder makes new ones).
    void clear() {
        std::lock_guard lock(mutex_);
        values_.clear();
    }

  private:
    struct Entry {
        const DeviceContext *context;
        std::unique_ptr<T> value;  // stable address while the map grows
    };
    T &checked(Entry &entry, const DeviceContext &device) const {
        if (entry.context != &device) per_device_detail::throwOtherExecutor(name_, device.index());
        return *entry.value;
    }

    std::string name_;
    mutable std::mutex mutex_;
    std::map<size_t, Entry> values_;
};

/// Fills `buffer` with zero bytes (a binder's usual start for a result buffer).
void fillZero(DeviceContext &device, const Buffer &buffer);

/// The executor indices of the devices that ran `report`'s event, each once, in order.
std::vector<size_t> devicesThatRan(const RunReport &report);

/// Each device's buffer, read as values of T, for the devices that ran `report` (in the order
/// of devicesThatRan). Throws naming `buffers` when a device that ran has none.
template <typename T>
std::vector<std::vector<T>> readEach(Executor &executor, const RunReport &report, const PerDevice<Buffer> &buffers) {
    std::vector<std::vector<T>> parts;
    for (size_t device : devicesThatRan(report)) {
        const Buffer &buffer = buffers.at(device);
        if (buffer.bytes() % sizeof(T) != 0)
            per_device_detail::throwElementSize(buffers.name(), device, buffer.bytes(), sizeof(T));
        std::vector<T> values(buffer.bytes() / sizeof(T));
        executor.device(device).read(buffer, values.data(), values.size() * sizeof(T));
        parts.push_back(std::move(values));
    }
    return parts;
}

/// The devices' buffers one after another (devicesThatRan's order), for results each device
/// writes to a part of its own.
template <typename T>
std::vector<T> concatenate(Executor &executor, const RunReport &report, const PerDevice<Buffer> &buffers) {
    std::vector<T> all;
    for (std::vector<T> &part : readEach<T>(executor, report, buffers)) all.insert(all.end(), part.begin(), part.end());
    return all;
}

/// Element by element `combine` of the devices' buffers (a sum by default), for results every
/// device accumulates over its share of the packages. The buffers must have one size.
template <typename T, typename Combine = std::plus<T>>
std::vector<T> reduce(Executor &executor, const RunReport &report, const PerDevice<Buffer> &buffers,
                      Combine combine = {}) {
    std::vector<std::vector<T>> parts = readEach<T>(executor, report, buffers);
    if (parts.empty()) return {};
    const std::vector<size_t> ran = devicesThatRan(report);
    std::vector<T> result = std::move(parts[0]);
    for (size_t k = 1; k < parts.size(); ++k) {
        if (parts[k].size() != result.size())
            per_device_detail::throwUnequalSizes(buffers.name(), ran[0], result.size() * sizeof(T), ran[k],
                                                 parts[k].size() * sizeof(T));
        for (size_t i = 0; i < result.size(); ++i) result[i] = combine(result[i], parts[k][i]);
    }
    return result;
}

}  // namespace tierflow
