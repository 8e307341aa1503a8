#include "dispatcher/device_context.h"

#include <algorithm>

namespace tierflow {

static std::string mebibytes(size_t bytes) {
    char text[64];
    std::snprintf(text, sizeof text, "%.1f MiB", double(bytes) / (1024.0 * 1024.0));
    return text;
}

static Context createContext(const Device &device) {
    cl_int status = CL_SUCCESS;
    cl_context_properties properties[] = {CL_CONTEXT_PLATFORM,
                                          reinterpret_cast<cl_context_properties>(device.platform), 0};
    Context context(clCreateContext(properties, 1, &device.id, nullptr, nullptr, &status));
    checkCl(status, "clCreateContext", device.caps.name);
    return context;
}

static CommandQueue createQueue(cl_context context, const Device &device) {
    cl_int status = CL_SUCCESS;
    cl_command_queue_properties properties = device.caps.profiling ? CL_QUEUE_PROFILING_ENABLE : 0;
    // clCreateCommandQueue is deprecated in 2.0 but is the one call every 1.2 platform has.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
    CommandQueue queue(clCreateCommandQueue(context, device.id, properties, &status));
#pragma GCC diagnostic pop
    checkCl(status, "clCreateCommandQueue", device.caps.name);
    return queue;
}

DeviceContext::DeviceContext(const Device &device, size_t executorIndex)
    : device_(device),
      executorIndex_(executorIndex),
      context_(createContext(device)),
      queue_(createQueue(context_.get(), device)),
      programs_(context_.get(), device.id) {}

Buffer DeviceContext::createBuffer(const std::string &name, size_t bytes, cl_mem_flags flags,
                                   const void *hostData) {
    bytes = std::max<size_t>(bytes, 1);
    if (bytes > device_.caps.maxAllocBytes)
        throw DeviceMemoryError("buffer '" + name + "' needs " + mebibytes(bytes) + " but " + device_.caps.name +
                                " allows at most " + mebibytes(device_.caps.maxAllocBytes) +
                                " in one allocation (CL_DEVICE_MAX_MEM_ALLOC_SIZE)");
    if (hostData) flags |= CL_MEM_COPY_HOST_PTR;
    cl_int status = CL_SUCCESS;
    MemObject mem(clCreateBuffer(context_.get(), flags, bytes, const_cast<void *>(hostData), &status));
    if (status == CL_MEM_OBJECT_ALLOCATION_FAILURE || status == CL_OUT_OF_RESOURCES ||
        status == CL_OUT_OF_HOST_MEMORY || status == CL_INVALID_BUFFER_SIZE)
        throw DeviceMemoryError("buffer '" + name + "' (" + mebibytes(bytes) + ") could not be allocated on " +
                                device_.caps.name + ": " + clStatusName(status));
    checkCl(status, "clCreateBuffer", "buffer '" + name + "'");
    allocatedBytes_ += bytes;
    return Buffer(std::move(mem), bytes, name);
}

Image DeviceContext::createImage3D(const std::string &name, size_t width, size_t height, size_t depth,
                                   const void *hostData, cl_channel_type channelType) {
    const auto &limit = device_.caps.image3dMax;
    if (!device_.caps.images)
        throw DeviceMemoryError("image '" + name + "': " + device_.caps.name + " has no image support");
    if (width > limit[0] || height > limit[1] || depth > limit[2])
        throw DeviceMemoryError("image '" + name + "' of " + std::to_string(width) + "x" + std::to_string(height) +
                                "x" + std::to_string(depth) + " exceeds the 3D image limit of " + device_.caps.name);
    cl_image_format format{CL_R, channelType};
    cl_image_desc desc{};
    desc.image_type = CL_MEM_OBJECT_IMAGE3D;
    desc.image_width = width;
    desc.image_height = height;
    desc.image_depth = depth;
    cl_int status = CL_SUCCESS;
    cl_mem_flags flags = CL_MEM_READ_ONLY | (hostData ? CL_MEM_COPY_HOST_PTR : 0);
    MemObject mem(clCreateImage(context_.get(), flags, &format, &desc, const_cast<void *>(hostData), &status));
    size_t bytes = width * height * depth * (channelType == CL_UNORM_INT16 ? sizeof(cl_ushort) : sizeof(cl_float));
    if (status == CL_MEM_OBJECT_ALLOCATION_FAILURE || status == CL_OUT_OF_RESOURCES ||
        status == CL_OUT_OF_HOST_MEMORY)
        throw DeviceMemoryError("image '" + name + "' (" + mebibytes(bytes) + ") could not be allocated on " +
                                device_.caps.name + ": " + clStatusName(status));
    checkCl(status, "clCreateImage", "image '" + name + "'");
    allocatedBytes_ += bytes;
    return Image(std::move(mem), width, height, depth, name);
}

bool DeviceContext::readsImage3D(cl_channel_type channelType) {
    for (const auto &[type, reads] : image3dTypes_)
        if (type == channelType) return reads;
    bool reads = false;
    cl_uint count = 0;
    if (device_.caps.images &&
        clGetSupportedImageFormats(context_.get(), CL_MEM_READ_ONLY, CL_MEM_OBJECT_IMAGE3D, 0, nullptr, &count) ==
            CL_SUCCESS) {
        std::vector<cl_image_format> formats(count);
        if (count > 0 && clGetSupportedImageFormats(context_.get(), CL_MEM_READ_ONLY, CL_MEM_OBJECT_IMAGE3D, count,
                                                    formats.data(), nullptr) == CL_SUCCESS)
            for (const cl_image_format &format : formats)
                reads = reads || (format.image_channel_order == CL_R && format.image_channel_data_type == channelType);
    }
    image3dTypes_.emplace_back(channelType, reads);
    return reads;
}

void DeviceContext::write(const Buffer &buffer, const void *data, size_t bytes, size_t offset) {
    if (bytes == 0) return;
    TF_CHECK_CL(clEnqueueWriteBuffer(queue_.get(), buffer.get(), CL_TRUE, offset, bytes, data, 0, nullptr, nullptr));
}

void DeviceContext::read(const Buffer &buffer, void *data, size_t bytes, size_t offset) {
    if (bytes == 0) return;
    TF_CHECK_CL(clEnqueueReadBuffer(queue_.get(), buffer.get(), CL_TRUE, offset, bytes, data, 0, nullptr, nullptr));
}

void DeviceContext::fill(const Buffer &buffer, const void *pattern, size_t patternBytes, size_t offset,
                         size_t bytes) {
    if (bytes == 0) return;
    TF_CHECK_CL(clEnqueueFillBuffer(queue_.get(), buffer.get(), pattern, patternBytes, offset, bytes, 0, nullptr,
                                    nullptr));
}

void DeviceContext::finish() { TF_CHECK_CL(clFinish(queue_.get())); }

}  // namespace tierflow
