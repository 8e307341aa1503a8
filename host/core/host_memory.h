#pragma once
// How much memory this process may still take on the host, so that a size can be refused with a
// message naming it before anything is allocated (rather than a std::bad_alloc, or the kernel's
// OOM killer, after gigabytes were touched).

#include <cstddef>
#include <string>

namespace tierflow {

/// The smaller of the memory the kernel reports available (MemAvailable in /proc/meminfo) and what
/// the process's address-space and data-segment limits (setrlimit, `ulimit -v`) leave beyond its
/// current use; SIZE_MAX when none is known.
size_t availableHostBytes();

/// Throws InputError "<what> needs N MiB of host memory, more than the M MiB available" when
/// `bytes` exceeds `limit` (0: availableHostBytes()).
void requireHostBytes(double bytes, const std::string &what, size_t limit = 0);

}  // namespace tierflow
