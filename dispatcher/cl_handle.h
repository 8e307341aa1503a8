#pragma once
// Move-only owners of OpenCL objects (the clpp11 pattern): one class per cl_* type, the
// release call in the destructor, which only logs (never throws) when the release fails.

#include <CL/cl.h>

#include <cstdio>
#include <source_location>
#include <string>
#include <utility>

#include "dispatcher/cl_error.h"

namespace tierflow {

template <typename Handle, cl_int(CL_API_CALL *Release)(Handle), cl_int(CL_API_CALL *Retain)(Handle)>
class ClHandle {
  public:
    ClHandle() = default;
    /// Takes ownership of a handle created by a clCreate* call.
    explicit ClHandle(Handle handle) : handle_(handle) {}
    /// Shares a handle someone else owns (for example one passed in by an application).
    static ClHandle retain(Handle handle) {
        if (handle) TF_CHECK_CL(Retain(handle));
        return ClHandle(handle);
    }
    ClHandle(const ClHandle &) = delete;
    ClHandle &operator=(const ClHandle &) = delete;
    ClHandle(ClHandle &&other) noexcept : handle_(std::exchange(other.handle_, nullptr)) {}
    ClHandle &operator=(ClHandle &&other) noexcept {
        if (this != &other) {
            reset();
            handle_ = std::exchange(other.handle_, nullptr);
        }
        return *this;
    }
    ~ClHandle() { reset(); }

    Handle get() const { return handle_; }
    explicit operator bool() const { return handle_ != nullptr; }

    /// Gives up ownership without releasing: for a handle the driver left in a state where its
    /// release would not return (see ProgramCache::get).
    Handle abandon() { return std::exchange(handle_, nullptr); }

    void reset() {
        if (!handle_) return;
        cl_int status = Release(handle_);
        // Destructors must not throw; a failed release is a driver bug worth seeing.
        if (status != CL_SUCCESS)
            std::fprintf(stderr, "tierflow: warning: OpenCL release failed with %s\n",
                         clStatusName(status).c_str());
        handle_ = nullptr;
    }

  private:
    Handle handle_ = nullptr;
};

using Context = ClHandle<cl_context, clReleaseContext, clRetainContext>;
using CommandQueue = ClHandle<cl_command_queue, clReleaseCommandQueue, clRetainCommandQueue>;
using Program = ClHandle<cl_program, clReleaseProgram, clRetainProgram>;
using Kernel = ClHandle<cl_kernel, clReleaseKernel, clRetainKernel>;
using ClEvent = ClHandle<cl_event, clReleaseEvent, clRetainEvent>;
using MemObject = ClHandle<cl_mem, clReleaseMemObject, clRetainMemObject>;

/// A device buffer that remembers its name and size, so errors and statistics can name it.
class Buffer {
  public:
    Buffer() = default;
    Buffer(MemObject mem, size_t bytes, std::string name)
        : mem_(std::move(mem)), bytes_(bytes), name_(std::move(name)) {}
    cl_mem get() const { return mem_.get(); }
    size_t bytes() const { return bytes_; }
    const std::string &name() const { return name_; }
    explicit operator bool() const { return bool(mem_); }

  private:
    MemObject mem_;
    size_t bytes_ = 0;
    std::string name_;
};

/// A device image (2D or 3D) with its extent.
class Image {
  public:
    Image() = default;
    Image(MemObject mem, size_t width, size_t height, size_t depth, std::string name)
        : mem_(std::move(mem)), width_(width), height_(height), depth_(depth), name_(std::move(name)) {}
    cl_mem get() const { return mem_.get(); }
    size_t width() const { return width_; }
    size_t height() const { return height_; }
    size_t depth() const { return depth_; }
    const std::string &name() const { return name_; }
    explicit operator bool() const { return bool(mem_); }

  private:
    MemObject mem_;
    size_t width_ = 0, height_ = 0, depth_ = 0;
    std::string name_;
};

/// Sets kernel arguments one after another, so call sites read as a list. It counts what it
/// bound (the dispatcher checks a binder's count against the kernel's), and a failed
/// clSetKernelArg names the kernel, the argument index and size, and the caller's line.
class KernelArgs {
  public:
    explicit KernelArgs(cl_kernel kernel, cl_uint first = 0) : kernel_(kernel), first_(first), index_(first) {}
    template <typename T>
    KernelArgs &add(const T &value, std::source_location where = std::source_location::current()) {
        return set(sizeof(T), &value, where);
    }
    KernelArgs &add(const Buffer &buffer, std::source_location where = std::source_location::current()) {
        return add(buffer.get(), where);
    }
    KernelArgs &add(const Image &image, std::source_location where = std::source_location::current()) {
        return add(image.get(), where);
    }
    /// A __local array of the given size in bytes.
    KernelArgs &addLocal(size_t bytes, std::source_location where = std::source_location::current()) {
        return set(bytes, nullptr, where);
    }
    /// Sets every later argument also on `other`, from its argument `first` on (the dispatcher
    /// binds a procedure's arguments into its resident kernel this way, with one binder call).
    KernelArgs &mirrorTo(cl_kernel other, cl_uint first) {
        mirror_ = other;
        mirrorFirst_ = first;
        return *this;
    }
    cl_uint next() const { return index_; }
    cl_uint first() const { return first_; }
    /// Arguments set through this object.
    cl_uint bound() const { return index_ - first_; }

  private:
    KernelArgs &set(size_t bytes, const void *value, const std::source_location &where) {
        const cl_int status = clSetKernelArg(kernel_, index_, bytes, value);
        if (status != CL_SUCCESS)
            throw ClError(status, "clSetKernelArg", describeKernelArgument(kernel_, index_, bytes), where);
        if (mirror_ != nullptr) {
            const cl_uint at = mirrorFirst_ + (index_ - first_);
            const cl_int mirrored = clSetKernelArg(mirror_, at, bytes, value);
            if (mirrored != CL_SUCCESS)
                throw ClError(mirrored, "clSetKernelArg", describeKernelArgument(mirror_, at, bytes), where);
        }
        ++index_;
        return *this;
    }
    cl_kernel kernel_;
    cl_uint first_;
    cl_uint index_;
    cl_kernel mirror_ = nullptr;  // a second kernel that takes the same arguments from mirrorFirst_
    cl_uint mirrorFirst_ = 0;
};

}  // namespace tierflow
