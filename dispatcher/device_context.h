#pragma once
// Everything tied to one device: its context, an in-order profiling queue, the program cache,
// and allocation that checks the device's limits first, so that "too big" is an error naming
// the buffer rather than a driver crash.

#include <CL/cl.h>

#include <string>
#include <utility>
#include <vector>

#include "dispatcher/cl_handle.h"
#include "dispatcher/device.h"
#include "dispatcher/program_cache.h"

namespace tierflow {

/// Allocation failed: the buffer is larger than the device allows or memory ran out.
class DeviceMemoryError : public std::runtime_error {
  public:
    using std::runtime_error::runtime_error;
};

class DeviceContext {
  public:
    /// `executorIndex` is this device's position in its Executor (Executor::device(index)),
    /// which binders and PerDevice use to tell the devices apart; 0 for a context of its own.
    explicit DeviceContext(const Device &device, size_t executorIndex = 0);
    DeviceContext(const DeviceContext &) = delete;
    DeviceContext &operator=(const DeviceContext &) = delete;

    const Device &device() const { return device_; }
    /// Position in the executor that made this context (RunReport's DeviceStatistics::device).
    size_t index() const { return executorIndex_; }
    const DeviceCapabilities &caps() const { return device_.caps; }
    cl_context context() const { return context_.get(); }
    cl_command_queue queue() const { return queue_.get(); }
    ProgramCache &programs() { return programs_; }

    /// A buffer of `bytes` (at least 1), optionally initialised from `hostData`.
    Buffer createBuffer(const std::string &name, size_t bytes, cl_mem_flags flags = CL_MEM_READ_WRITE,
                        const void *hostData = nullptr);
    /// A 3D image of one channel (CL_R) from host data, x fastest: CL_FLOAT from floats, or
    /// CL_UNORM_INT16 from 16-bit codes (read back as code / 65535).
    Image createImage3D(const std::string &name, size_t width, size_t height, size_t depth,
                        const void *hostData, cl_channel_type channelType = CL_FLOAT);
    /// Whether the device reads one-channel (CL_R) 3D images of `channelType`: OpenCL 1.2 requires
    /// only RGBA and BGRA formats, so CL_R must be asked for. Asked once per type.
    bool readsImage3D(cl_channel_type channelType);

    void write(const Buffer &buffer, const void *data, size_t bytes, size_t offset = 0);
    void read(const Buffer &buffer, void *data, size_t bytes, size_t offset = 0);
    void fill(const Buffer &buffer, const void *pattern, size_t patternBytes, size_t offset, size_t bytes);
    void finish();

    /// Bytes currently allocated through this context (for statistics and sizing tests).
    size_t allocatedBytes() const { return allocatedBytes_; }

  private:
    Device device_;
    size_t executorIndex_;
    Context context_;
    CommandQueue queue_;
    ProgramCache programs_;
    size_t allocatedBytes_ = 0;
    std::vector<std::pair<cl_channel_type, bool>> image3dTypes_;  ///< readsImage3D's answers
};

}  // namespace tierflow
