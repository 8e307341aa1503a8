#include "host/core/host_memory.h"

#include <sys/resource.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <limits>
#include <string>

#include "host/core/input_error.h"

namespace tierflow {

namespace {

size_t memAvailableBytes() {
    std::ifstream meminfo("/proc/meminfo");
    std::string key;
    size_t kibibytes = 0;
    std::string unit;
    while (meminfo >> key >> kibibytes >> unit)
        if (key == "MemAvailable:") return kibibytes * 1024;
    return std::numeric_limits<size_t>::max();
}

/// A field of /proc/self/status in bytes ("VmSize:", "VmData:"), 0 when absent.
size_t statusBytes(const std::string &field) {
    std::ifstream status("/proc/self/status");
    for (std::string line; std::getline(status, line);)
        if (line.rfind(field, 0) == 0) return size_t(std::stoull(line.substr(field.size()))) * 1024;
    return 0;
}

/// What a setrlimit limit leaves of itself beyond what the process already uses.
size_t resourceHeadroom(int resource, const std::string &usageField) {
    rlimit limit{};
    if (getrlimit(resource, &limit) != 0 || limit.rlim_cur == RLIM_INFINITY) return std::numeric_limits<size_t>::max();
    const size_t used = statusBytes(usageField);
    return size_t(limit.rlim_cur) > used ? size_t(limit.rlim_cur) - used : 0;
}

std::string mebibytes(double bytes) {
    char text[32];
    std::snprintf(text, sizeof text, "%.0f", bytes / double(1 << 20));
    return text;
}

}  // namespace

size_t availableHostBytes() {
    return std::min({memAvailableBytes(), resourceHeadroom(RLIMIT_AS, "VmSize:"), resourceHeadroom(RLIMIT_DATA, "VmData:")});
}

void requireHostBytes(double bytes, const std::string &what, size_t limit) {
    const size_t available = limit ? limit : availableHostBytes();
    if (bytes > double(available))
        throw InputError(what + " needs " + mebibytes(bytes) + " MiB of host memory, more than the " +
                         mebibytes(double(available)) + " MiB available");
}

}  // namespace tierflow
