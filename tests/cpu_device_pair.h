#pragma once
// Two PoCL CPU devices for the multi-device cases. PoCL exposes several CPU devices through the
// POCL_DEVICES variable ("pthread pthread": two on all cores; "pthread basic": one on all cores
// and one on a single core), which must be set before the OpenCL platform loads. That works
// because ctest runs every case in its own process; the entries that need a pair either set it
// in their ENVIRONMENT (tests/CMakeLists.txt) or pass it here before anything touched OpenCL.

#include <cstdlib>
#include <vector>

#include "dispatcher/device.h"

/// The first two CPU devices, after setting POCL_DEVICES to `poclDevices` unless the environment
/// already names some. Fewer than two: the caller skips (another OpenCL implementation).
inline std::vector<tierflow::Device> cpuDevicePair(const char *poclDevices = nullptr) {
    if (poclDevices) setenv("POCL_DEVICES", poclDevices, 0);
    std::vector<tierflow::Device> devices;
    for (const tierflow::Device &device : tierflow::discoverDevices())
        if (device.caps.type == tierflow::DeviceType::Cpu) devices.push_back(device);
    if (devices.size() > 2) devices.resize(2);
    return devices;
}
