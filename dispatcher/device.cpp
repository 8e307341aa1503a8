#include "dispatcher/device.h"

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <sstream>
#include <stdexcept>

#include "dispatcher/cl_error.h"

namespace tierflow {

std::string_view to_string(DeviceType type) {
    switch (type) {
        case DeviceType::Gpu: return "gpu";
        case DeviceType::Cpu: return "cpu";
        case DeviceType::Accelerator: return "accelerator";
        case DeviceType::Other: break;
    }
    return "other";
}

bool DeviceCapabilities::hasExtension(std::string_view extension) const {
    std::istringstream words(extensions);
    for (std::string word; words >> word;)
        if (word == extension) return true;
    return false;
}

namespace {

std::string deviceString(cl_device_id device, cl_device_info what) {
    size_t size = 0;
    TF_CHECK_CL(clGetDeviceInfo(device, what, 0, nullptr, &size));
    std::string text(size, '\0');
    TF_CHECK_CL(clGetDeviceInfo(device, what, size, text.data(), nullptr));
    while (!text.empty() && (text.back() == '\0' || text.back() == ' ')) text.pop_back();
    return text;
}

template <typename T>
T deviceValue(cl_device_id device, cl_device_info what) {
    T value{};
    TF_CHECK_CL(clGetDeviceInfo(device, what, sizeof(T), &value, nullptr));
    return value;
}

std::string platformString(cl_platform_id platform, cl_platform_info what) {
    size_t size = 0;
    TF_CHECK_CL(clGetPlatformInfo(platform, what, 0, nullptr, &size));
    std::string text(size, '\0');
    TF_CHECK_CL(clGetPlatformInfo(platform, what, size, text.data(), nullptr));
    while (!text.empty() && text.back() == '\0') text.pop_back();
    return text;
}

DeviceCapabilities queryCapabilities(cl_platform_id platform, cl_device_id device) {
    DeviceCapabilities caps;
    caps.name = deviceString(device, CL_DEVICE_NAME);
    caps.vendor = deviceString(device, CL_DEVICE_VENDOR);
    caps.platformName = platformString(platform, CL_PLATFORM_NAME);
    caps.deviceVersion = deviceString(device, CL_DEVICE_VERSION);
    caps.driverVersion = deviceString(device, CL_DRIVER_VERSION);
    caps.openclCVersion = deviceString(device, CL_DEVICE_OPENCL_C_VERSION);
    auto type = deviceValue<cl_device_type>(device, CL_DEVICE_TYPE);
    caps.type = (type & CL_DEVICE_TYPE_GPU)           ? DeviceType::Gpu
                : (type & CL_DEVICE_TYPE_CPU)         ? DeviceType::Cpu
                : (type & CL_DEVICE_TYPE_ACCELERATOR) ? DeviceType::Accelerator
                                                      : DeviceType::Other;
    caps.computeUnits = deviceValue<cl_uint>(device, CL_DEVICE_MAX_COMPUTE_UNITS);
    caps.clockMHz = deviceValue<cl_uint>(device, CL_DEVICE_MAX_CLOCK_FREQUENCY);
    caps.maxWorkGroupSize = deviceValue<size_t>(device, CL_DEVICE_MAX_WORK_GROUP_SIZE);
    TF_CHECK_CL(clGetDeviceInfo(device, CL_DEVICE_MAX_WORK_ITEM_SIZES, sizeof(size_t) * 3,
                                caps.maxWorkItemSizes.data(), nullptr));
    caps.globalMemBytes = deviceValue<cl_ulong>(device, CL_DEVICE_GLOBAL_MEM_SIZE);
    caps.maxAllocBytes = deviceValue<cl_ulong>(device, CL_DEVICE_MAX_MEM_ALLOC_SIZE);
    caps.localMemBytes = deviceValue<cl_ulong>(device, CL_DEVICE_LOCAL_MEM_SIZE);
    caps.localMemIsDedicated =
        deviceValue<cl_device_local_mem_type>(device, CL_DEVICE_LOCAL_MEM_TYPE) == CL_LOCAL;
    caps.images = deviceValue<cl_bool>(device, CL_DEVICE_IMAGE_SUPPORT) == CL_TRUE;
    if (caps.images) {
        caps.image3dMax = {deviceValue<size_t>(device, CL_DEVICE_IMAGE3D_MAX_WIDTH),
                           deviceValue<size_t>(device, CL_DEVICE_IMAGE3D_MAX_HEIGHT),
                           deviceValue<size_t>(device, CL_DEVICE_IMAGE3D_MAX_DEPTH)};
    }
    caps.extensions = deviceString(device, CL_DEVICE_EXTENSIONS);
    caps.fp64 = caps.hasExtension("cl_khr_fp64") ||
                deviceValue<cl_device_fp_config>(device, CL_DEVICE_DOUBLE_FP_CONFIG) != 0;
    caps.int64Atomics = caps.hasExtension("cl_khr_int64_base_atomics") &&
                        caps.hasExtension("cl_khr_int64_extended_atomics");
    auto queueProps = deviceValue<cl_command_queue_properties>(device, CL_DEVICE_QUEUE_PROPERTIES);
    caps.outOfOrderQueue = queueProps & CL_QUEUE_OUT_OF_ORDER_EXEC_MODE_ENABLE;
    caps.profiling = queueProps & CL_QUEUE_PROFILING_ENABLE;
    return caps;
}

std::string lower(std::string_view text) {
    std::string out(text);
    std::transform(out.begin(), out.end(), out.begin(), [](unsigned char c) { return std::tolower(c); });
    return out;
}

std::string trim(std::string_view text) {
    size_t first = text.find_first_not_of(" \t");
    size_t last = text.find_last_not_of(" \t");
    return first == std::string_view::npos ? std::string() : std::string(text.substr(first, last - first + 1));
}

}  // namespace

std::vector<Device> discoverDevices() {
    cl_uint platformCount = 0;
    cl_int status = clGetPlatformIDs(0, nullptr, &platformCount);
    // The ICD loader reports "no platform" as an error; for discovery it just means none.
    if (status == -1001 /* CL_PLATFORM_NOT_FOUND_KHR */ || platformCount == 0) return {};
    checkCl(status, "clGetPlatformIDs");
    std::vector<cl_platform_id> platforms(platformCount);
    TF_CHECK_CL(clGetPlatformIDs(platformCount, platforms.data(), nullptr));

    std::vector<Device> devices;
    for (cl_platform_id platform : platforms) {
        cl_uint count = 0;
        status = clGetDeviceIDs(platform, CL_DEVICE_TYPE_ALL, 0, nullptr, &count);
        if (status == CL_DEVICE_NOT_FOUND || count == 0) continue;
        checkCl(status, "clGetDeviceIDs");
        std::vector<cl_device_id> ids(count);
        TF_CHECK_CL(clGetDeviceIDs(platform, CL_DEVICE_TYPE_ALL, count, ids.data(), nullptr));
        for (cl_device_id id : ids) {
            Device device;
            device.platform = platform;
            device.id = id;
            device.index = static_cast<int>(devices.size());
            device.caps = queryCapabilities(platform, id);
            devices.push_back(std::move(device));
        }
    }
    return devices;
}

std::vector<Device> selectDevices(std::string_view specification) {
    std::vector<Device> all = discoverDevices();
    if (all.empty())
        throw std::runtime_error(
            "no OpenCL device found (install an ICD such as pocl-opencl-icd, or check /etc/OpenCL/vendors)");

    std::string spec = trim(specification);
    if (spec.empty()) {
        const char *fromEnvironment = std::getenv("TIERFLOW_DEVICE");
        if (fromEnvironment && *fromEnvironment) spec = trim(fromEnvironment);
    }
    if (spec.empty()) {
        for (const Device &device : all)
            if (device.caps.type == DeviceType::Gpu) return {device};
        return {all.front()};
    }

    std::vector<Device> chosen;
    auto takeOnce = [&](const Device &device) {
        for (const Device &have : chosen)
            if (have.index == device.index) return;
        chosen.push_back(device);
    };
    std::istringstream parts(spec);
    for (std::string part; std::getline(parts, part, ',');) {
        part = trim(part);
        if (part.empty()) continue;
        std::string key = lower(part);
        bool matched = false;
        auto take = [&](const Device &device) {
            matched = true;
            takeOnce(device);
        };
        bool numeric = std::all_of(key.begin(), key.end(), [](unsigned char c) { return std::isdigit(c); });
        if (key == "all") {
            for (const Device &device : all) take(device);
        } else if (numeric) {
            // More digits than any index needs would overflow std::stoul; no such device exists.
            const size_t index = key.size() > 9 ? all.size() : std::stoul(key);
            if (index >= all.size())
                throw std::runtime_error("--device " + part + ": no device with that index (there are " +
                                         std::to_string(all.size()) + ")");
            take(all[index]);
        } else if (key == "gpu" || key == "cpu" || key == "accelerator") {
            for (const Device &device : all)
                if (to_string(device.caps.type) == key) take(device);
        } else {
            for (const Device &device : all)
                if (lower(device.caps.name).find(key) != std::string::npos ||
                    lower(device.caps.platformName).find(key) != std::string::npos)
                    take(device);
        }
        if (!matched)
            throw std::runtime_error("--device " + part + ": no OpenCL device matches (see `tierflow devices`)");
    }
    // "," or " , " names no device at all: every caller needs at least one.
    if (chosen.empty())
        throw std::runtime_error("--device '" + spec + "': names no device (see `tierflow devices`)");
    return chosen;
}

std::string describe(const Device &device) {
    const DeviceCapabilities &caps = device.caps;
    std::ostringstream text;
    text << "[" << device.index << "] " << caps.name << " (" << to_string(caps.type) << ", "
         << caps.platformName << ", " << caps.computeUnits << " CU, " << (caps.globalMemBytes >> 20)
         << " MiB, max alloc " << (caps.maxAllocBytes >> 20) << " MiB, local " << (caps.localMemBytes >> 10)
         << " KiB, max work-group " << caps.maxWorkGroupSize << ";";
    if (caps.images) text << " images";
    if (caps.fp64) text << " fp64";
    if (caps.int64Atomics) text << " int64-atomics";
    text << ")";
    return text.str();
}

}  // namespace tierflow
