#pragma once
// Platform and device discovery across every installed ICD, what each device supports, and
// selection by index, type or name. Code paths are chosen from DeviceCapabilities, never from
// the vendor name.

#include <CL/cl.h>

#include <array>
#include <string>
#include <string_view>
#include <vector>

namespace tierflow {

enum class DeviceType { Gpu, Cpu, Accelerator, Other };
std::string_view to_string(DeviceType type);

struct DeviceCapabilities {
    std::string name;
    std::string vendor;
    std::string platformName;
    std::string deviceVersion;   ///< CL_DEVICE_VERSION
    std::string driverVersion;   ///< CL_DRIVER_VERSION
    std::string openclCVersion;  ///< CL_DEVICE_OPENCL_C_VERSION
    DeviceType type = DeviceType::Other;
    cl_uint computeUnits = 0;
    cl_uint clockMHz = 0;
    size_t maxWorkGroupSize = 1;
    std::array<size_t, 3> maxWorkItemSizes{1, 1, 1};
    cl_ulong globalMemBytes = 0;
    cl_ulong maxAllocBytes = 0;
    cl_ulong localMemBytes = 0;
    bool localMemIsDedicated = false;  ///< CL_LOCAL rather than CL_GLOBAL emulation
    bool images = false;
    std::array<size_t, 3> image3dMax{0, 0, 0};
    bool fp64 = false;
    bool int64Atomics = false;  ///< cl_khr_int64_base_atomics and _extended_atomics
    bool outOfOrderQueue = false;
    bool profiling = false;
    std::string extensions;

    bool hasExtension(std::string_view extension) const;
};

/// One OpenCL device as discovered; cheap to copy. `index` is its position in discoverDevices().
struct Device {
    cl_platform_id platform = nullptr;
    cl_device_id id = nullptr;
    int index = -1;
    DeviceCapabilities caps;
};

/// Every device of every platform the ICD loader knows, in platform order. Empty when none.
std::vector<Device> discoverDevices();

/// Selects devices by a specification:
///   ""           the TIERFLOW_DEVICE environment variable if set, else the first GPU, else device 0
///   "all"        every device
///   "2"          the device with that index
///   "gpu", "cpu" every device of that type
///   "name"       every device whose name or platform name contains the text (case-insensitive)
///   "0,2" / "gpu,cpu"  a comma-separated list of the above, duplicates removed
/// Throws std::runtime_error naming the specification when nothing matches, and a clear
/// "no OpenCL device" error when the system has none.
std::vector<Device> selectDevices(std::string_view specification);

/// One line a user can read: "[0] NVIDIA H100 (gpu, NVIDIA CUDA, 132 CU, 80 GiB, fp64 images int64-atomics)".
std::string describe(const Device &device);

}  // namespace tierflow
