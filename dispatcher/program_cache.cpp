#include "dispatcher/program_cache.h"

#include "dispatcher/build_options.h"

namespace tierflow {

uint64_t hashSource(std::string_view source) {
    uint64_t hash = 1469598103934665603ull;
    for (unsigned char c : source) {
        hash ^= c;
        hash *= 1099511628211ull;
    }
    return hash;
}

static std::string buildLog(cl_program program, cl_device_id device) {
    size_t size = 0;
    if (clGetProgramBuildInfo(program, device, CL_PROGRAM_BUILD_LOG, 0, nullptr, &size) != CL_SUCCESS)
        return "(no build log)";
    std::string log(size, '\0');
    clGetProgramBuildInfo(program, device, CL_PROGRAM_BUILD_LOG, size, log.data(), nullptr);
    while (!log.empty() && (log.back() == '\0' || log.back() == '\n')) log.pop_back();
    return log;
}

cl_program ProgramCache::get(std::string_view source, const std::string &options) {
    // One key per variant however its options were spelled (the engine joins the graph's
    // defines to the procedure's by hand); the canonical string is also what gets built.
    const std::string canonical = canonicalBuildOptions(options);
    std::lock_guard lock(mutex_);
    Key key{hashSource(source), source.size(), canonical};
    if (auto found = programs_.find(key); found != programs_.end()) return found->second.get();

    const char *text = source.data();
    size_t length = source.size();
    cl_int status = CL_SUCCESS;
    Program program(clCreateProgramWithSource(context_, 1, &text, &length, &status));
    checkCl(status, "clCreateProgramWithSource");
    std::string allOptions = "-cl-std=CL1.2 " + canonical;
    try {
        status = clBuildProgram(program.get(), 1, &device_, allOptions.c_str(), nullptr, nullptr);
    } catch (...) {
        // PoCL 3.1 lets the compiler's std::bad_alloc (a build under a memory limit) escape
        // clBuildProgram with the program's lock still held, and clReleaseProgram then waits on
        // that lock for ever: the program is abandoned (leaked) so that the error reaches the
        // user instead of a hang.
        (void)program.abandon();
        throw;
    }
    if (status != CL_SUCCESS)
        throw ClError(status, "clBuildProgram", "options '" + options + "', build log:\n" +
                                                    buildLog(program.get(), device_));
    ++builds_;
    return programs_.emplace(key, std::move(program)).first->second.get();
}

Kernel ProgramCache::createKernel(std::string_view source, const std::string &options,
                                  const std::string &kernelName) {
    cl_program program = get(source, options);
    cl_int status = CL_SUCCESS;
    Kernel kernel(clCreateKernel(program, kernelName.c_str(), &status));
    checkCl(status, "clCreateKernel", "kernel '" + kernelName + "'");
    return kernel;
}

size_t ProgramCache::size() const {
    std::lock_guard lock(mutex_);
    return programs_.size();
}

}  // namespace tierflow
