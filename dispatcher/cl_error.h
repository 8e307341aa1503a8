#pragma once
// One error type for every failed OpenCL call: the status, its CL_* name, the call that
// failed and where. Program build failures append the build log.

#include <CL/cl.h>

#include <source_location>
#include <stdexcept>
#include <string>

namespace tierflow {

/// The CL_* name of an OpenCL status code ("CL_OUT_OF_RESOURCES"), or "CL_UNKNOWN(<n>)".
std::string clStatusName(cl_int status);

class ClError : public std::runtime_error {
  public:
    ClError(cl_int status, std::string call, std::string detail = {},
            std::source_location where = std::source_location::current());

    cl_int status() const { return status_; }
    const std::string &call() const { return call_; }
    /// What was being done, without the status, call and place that what() puts before it: a
    /// caller adding context rethrows with "context: " + detail(), so the prefix appears once.
    const std::string &detail() const { return detail_; }
    const std::source_location &where() const { return where_; }

  private:
    cl_int status_;
    std::string call_;
    std::string detail_;
    std::source_location where_;
};

/// Throws ClError unless status is CL_SUCCESS.
inline void checkCl(cl_int status, const char *call,
                    std::source_location where = std::source_location::current()) {
    if (status != CL_SUCCESS) throw ClError(status, call, {}, where);
}
/// The same, with what was being done ("buffer 'volume'", the device name) in the message.
inline void checkCl(cl_int status, const char *call, const std::string &detail,
                    std::source_location where = std::source_location::current()) {
    if (status != CL_SUCCESS) throw ClError(status, call, detail, where);
}

/// A kernel's function name and argument count (CL_KERNEL_NUM_ARGS), for messages; "?" and 0
/// when the driver does not say.
std::string kernelName(cl_kernel kernel);
cl_uint kernelArgumentCount(cl_kernel kernel);
/// "kernel 'k' argument 11 (8 bytes; the kernel takes 12)": what a failed clSetKernelArg set.
std::string describeKernelArgument(cl_kernel kernel, cl_uint index, size_t bytes);

}  // namespace tierflow

/// Guards an OpenCL call returning cl_int; the error names the call as written.
#define TF_CHECK_CL(expr) ::tierflow::checkCl((expr), #expr)
