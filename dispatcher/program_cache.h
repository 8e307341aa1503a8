#pragma once
// Built programs, cached by device, source hash and build options, so that each kernel
// variant (selected with -D defines) is compiled once per device.

#include <CL/cl.h>

#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <tuple>

#include "dispatcher/cl_handle.h"

namespace tierflow {

class ProgramCache {
  public:
    ProgramCache(cl_context context, cl_device_id device) : context_(context), device_(device) {}

    /// The program built from `source` with `options`; builds it on first use. Options that
    /// differ only in spelling (order, "-DX" for "-DX=1"; see build_options.h) share a program.
    /// A failed build throws ClError whose message holds the build log.
    cl_program get(std::string_view source, const std::string &options);

    /// A new kernel object from a cached program (kernels carry argument state, so each
    /// user gets its own).
    Kernel createKernel(std::string_view source, const std::string &options, const std::string &kernelName);

    size_t size() const;
    size_t builds() const { return builds_; }

  private:
    using Key = std::tuple<uint64_t, size_t, std::string>;  // source hash, source length, options
    cl_context context_;
    cl_device_id device_;
    mutable std::mutex mutex_;
    std::map<Key, Program> programs_;
    size_t builds_ = 0;
};

/// 64-bit FNV-1a: stable across runs and platforms (std::hash is neither promised to be).
uint64_t hashSource(std::string_view source);

}  // namespace tierflow
