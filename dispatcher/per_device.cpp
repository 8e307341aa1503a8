#include "dispatcher/per_device.h"

#include <algorithm>
#include <stdexcept>

namespace tierflow {

namespace per_device_detail {

void throwMissing(const std::string &name, size_t device) {
    throw std::out_of_range("'" + name + "' has no value on device " + std::to_string(device) +
                            " (no binder asked for it there)");
}

void throwOtherExecutor(const std::string &name, size_t device) {
    throw std::invalid_argument("'" + name + "' already holds a value for device " + std::to_string(device) +
                                " of another executor (one PerDevice serves one executor)");
}

void throwElementSize(const std::string &name, size_t device, size_t bytes, size_t elementBytes) {
    throw std::invalid_argument("'" + name + "' on device " + std::to_string(device) + " holds " +
                                std::to_string(bytes) + " bytes, not a multiple of the " +
                                std::to_string(elementBytes) + "-byte element read back");
}

void throwUnequalSizes(const std::string &name, size_t firstDevice, size_t firstBytes, size_t device, size_t bytes) {
    throw std::invalid_argument("'" + name + "' cannot be reduced: " + std::to_string(firstBytes) +
                                " bytes on device " + std::to_string(firstDevice) + " but " + std::to_string(bytes) +
                                " on device " + std::to_string(device));
}

}  // namespace per_device_detail

void fillZero(DeviceContext &device, const Buffer &buffer) {
    const cl_uint zero = 0;
    if (buffer.bytes() % sizeof zero == 0) {
        device.fill(buffer, &zero, sizeof zero, 0, buffer.bytes());
    } else {
        const unsigned char zeroByte = 0;
        device.fill(buffer, &zeroByte, 1, 0, buffer.bytes());
    }
}

std::vector<size_t> devicesThatRan(const RunReport &report) {
    std::vector<size_t> devices;
    for (const DeviceStatistics &statistics : report.devices) devices.push_back(statistics.device);
    std::sort(devices.begin(), devices.end());
    devices.erase(std::unique(devices.begin(), devices.end()), devices.end());
    return devices;
}

}  // namespace tierflow
