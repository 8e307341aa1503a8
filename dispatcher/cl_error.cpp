#include "dispatcher/cl_error.h"

#include <filesystem>

namespace tierflow {

std::string clStatusName(cl_int status) {
    switch (status) {
#define TF_CL_STATUS(name) \
    case name: return #name;
        TF_CL_STATUS(CL_SUCCESS)
        TF_CL_STATUS(CL_DEVICE_NOT_FOUND)
        TF_CL_STATUS(CL_DEVICE_NOT_AVAILABLE)
        TF_CL_STATUS(CL_COMPILER_NOT_AVAILABLE)
        TF_CL_STATUS(CL_MEM_OBJECT_ALLOCATION_FAILURE)
        TF_CL_STATUS(CL_OUT_OF_RESOURCES)
        TF_CL_STATUS(CL_OUT_OF_HOST_MEMORY)
        TF_CL_STATUS(CL_PROFILING_INFO_NOT_AVAILABLE)
        TF_CL_STATUS(CL_MEM_COPY_OVERLAP)
        TF_CL_STATUS(CL_IMAGE_FORMAT_MISMATCH)
        TF_CL_STATUS(CL_IMAGE_FORMAT_NOT_SUPPORTED)
        TF_CL_STATUS(CL_BUILD_PROGRAM_FAILURE)
        TF_CL_STATUS(CL_MAP_FAILURE)
        TF_CL_STATUS(CL_MISALIGNED_SUB_BUFFER_OFFSET)
        TF_CL_STATUS(CL_EXEC_STATUS_ERROR_FOR_EVENTS_IN_WAIT_LIST)
        TF_CL_STATUS(CL_COMPILE_PROGRAM_FAILURE)
        TF_CL_STATUS(CL_LINKER_NOT_AVAILABLE)
        TF_CL_STATUS(CL_LINK_PROGRAM_FAILURE)
        TF_CL_STATUS(CL_DEVICE_PARTITION_FAILED)
        TF_CL_STATUS(CL_KERNEL_ARG_INFO_NOT_AVAILABLE)
        TF_CL_STATUS(CL_INVALID_VALUE)
        TF_CL_STATUS(CL_INVALID_DEVICE_TYPE)
        TF_CL_STATUS(CL_INVALID_PLATFORM)
        TF_CL_STATUS(CL_INVALID_DEVICE)
        TF_CL_STATUS(CL_INVALID_CONTEXT)
        TF_CL_STATUS(CL_INVALID_QUEUE_PROPERTIES)
        TF_CL_STATUS(CL_INVALID_COMMAND_QUEUE)
        TF_CL_STATUS(CL_INVALID_HOST_PTR)
        TF_CL_STATUS(CL_INVALID_MEM_OBJECT)
        TF_CL_STATUS(CL_INVALID_IMAGE_FORMAT_DESCRIPTOR)
        TF_CL_STATUS(CL_INVALID_IMAGE_SIZE)
        TF_CL_STATUS(CL_INVALID_SAMPLER)
        TF_CL_STATUS(CL_INVALID_BINARY)
        TF_CL_STATUS(CL_INVALID_BUILD_OPTIONS)
        TF_CL_STATUS(CL_INVALID_PROGRAM)
        TF_CL_STATUS(CL_INVALID_PROGRAM_EXECUTABLE)
        TF_CL_STATUS(CL_INVALID_KERNEL_NAME)
        TF_CL_STATUS(CL_INVALID_KERNEL_DEFINITION)
        TF_CL_STATUS(CL_INVALID_KERNEL)
        TF_CL_STATUS(CL_INVALID_ARG_INDEX)
        TF_CL_STATUS(CL_INVALID_ARG_VALUE)
        TF_CL_STATUS(CL_INVALID_ARG_SIZE)
        TF_CL_STATUS(CL_INVALID_KERNEL_ARGS)
        TF_CL_STATUS(CL_INVALID_WORK_DIMENSION)
        TF_CL_STATUS(CL_INVALID_WORK_GROUP_SIZE)
        TF_CL_STATUS(CL_INVALID_WORK_ITEM_SIZE)
        TF_CL_STATUS(CL_INVALID_GLOBAL_OFFSET)
        TF_CL_STATUS(CL_INVALID_EVENT_WAIT_LIST)
        TF_CL_STATUS(CL_INVALID_EVENT)
        TF_CL_STATUS(CL_INVALID_OPERATION)
        TF_CL_STATUS(CL_INVALID_GL_OBJECT)
        TF_CL_STATUS(CL_INVALID_BUFFER_SIZE)
        TF_CL_STATUS(CL_INVALID_MIP_LEVEL)
        TF_CL_STATUS(CL_INVALID_GLOBAL_WORK_SIZE)
        TF_CL_STATUS(CL_INVALID_PROPERTY)
        TF_CL_STATUS(CL_INVALID_IMAGE_DESCRIPTOR)
        TF_CL_STATUS(CL_INVALID_COMPILER_OPTIONS)
        TF_CL_STATUS(CL_INVALID_LINKER_OPTIONS)
        TF_CL_STATUS(CL_INVALID_DEVICE_PARTITION_COUNT)
#undef TF_CL_STATUS
        case -1001: return "CL_PLATFORM_NOT_FOUND_KHR";
        default: return "CL_UNKNOWN(" + std::to_string(status) + ")";
    }
}

static std::string describe(cl_int status, const std::string &call, const std::string &detail,
                            const std::source_location &where) {
    std::string text = clStatusName(status) + " from " + call + " at " +
                       std::filesystem::path(where.file_name()).filename().string() + ":" +
                       std::to_string(where.line());
    if (!detail.empty()) text += ": " + detail;
    return text;
}

ClError::ClError(cl_int status, std::string call, std::string detail, std::source_location where)
    : std::runtime_error(describe(status, call, detail, where)),
      status_(status),
      call_(std::move(call)),
      detail_(std::move(detail)),
      where_(where) {}

std::string kernelName(cl_kernel kernel) {
    size_t size = 0;
    if (clGetKernelInfo(kernel, CL_KERNEL_FUNCTION_NAME, 0, nullptr, &size) != CL_SUCCESS || size == 0) return "?";
    std::string name(size, '\0');
    if (clGetKernelInfo(kernel, CL_KERNEL_FUNCTION_NAME, size, name.data(), nullptr) != CL_SUCCESS) return "?";
    while (!name.empty() && name.back() == '\0') name.pop_back();
    return name;
}

cl_uint kernelArgumentCount(cl_kernel kernel) {
    cl_uint count = 0;
    if (clGetKernelInfo(kernel, CL_KERNEL_NUM_ARGS, sizeof count, &count, nullptr) != CL_SUCCESS) return 0;
    return count;
}

std::string describeKernelArgument(cl_kernel kernel, cl_uint index, size_t bytes) {
    return "kernel '" + kernelName(kernel) + "' argument " + std::to_string(index) + " (" + std::to_string(bytes) +
           " bytes; the kernel takes " + std::to_string(kernelArgumentCount(kernel)) + " arguments)";
}

}  // namespace tierflow
