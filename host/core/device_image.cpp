#include "host/core/device_image.h"

#include <cstring>
#include <stdexcept>
#include <string>

#include "dispatcher/cl_error.h"
#include "tierflow/cl/image_encode.cl.h"

namespace tierflow {

struct DeviceImageEncoder::PerDevice {
    DeviceContext &device;
    Kernel rgba8, half;
    Buffer encoded;  // on the device
    Buffer staging;  // pinned host memory, mapped at `mapped` for its whole life
    void *mapped = nullptr;

    explicit PerDevice(DeviceContext &device) : device(device) {}
    ~PerDevice() { unmap(); }

    void unmap() {
        if (!mapped) return;
        // Unmapping before the release is the order OpenCL asks for; a failure here (at exit)
        // has nobody to report to.
        cl_event done = nullptr;
        if (clEnqueueUnmapMemObject(device.queue(), staging.get(), mapped, 0, nullptr, &done) == CL_SUCCESS && done) {
            clWaitForEvents(1, &done);
            clReleaseEvent(done);
        }
        mapped = nullptr;
    }

    void reserve(size_t bytes) {
        if (encoded && encoded.bytes() >= bytes) return;
        unmap();
        encoded = device.createBuffer("encoded image", bytes, CL_MEM_WRITE_ONLY);
        staging = device.createBuffer("encoded image (pinned)", bytes, CL_MEM_READ_WRITE | CL_MEM_ALLOC_HOST_PTR);
        cl_int status = CL_SUCCESS;
        mapped = clEnqueueMapBuffer(device.queue(), staging.get(), CL_TRUE, CL_MAP_READ | CL_MAP_WRITE, 0, bytes, 0,
                                    nullptr, nullptr, &status);
        checkCl(status, "clEnqueueMapBuffer", "buffer 'encoded image (pinned)'");
    }
};

DeviceImageEncoder::DeviceImageEncoder() = default;
DeviceImageEncoder::~DeviceImageEncoder() = default;

EncodedImage DeviceImageEncoder::encode(DeviceContext &device, const Buffer &pixels, int width, int height,
                                        PixelEncoding encoding, float scale) {
    const size_t count = size_t(width) * size_t(height);
    if (width <= 0 || height <= 0 || pixels.bytes() < count * 16)
        throw std::invalid_argument("DeviceImageEncoder::encode: buffer '" + pixels.name() + "' of " +
                                    std::to_string(pixels.bytes()) + " bytes does not hold a " + std::to_string(width) +
                                    "x" + std::to_string(height) + " float RGBA image");
    auto &slot = devices_[&device];
    if (!slot) slot = std::make_unique<PerDevice>(device);
    PerDevice &d = *slot;
    const bool rgba8 = encoding == PixelEncoding::Rgba8;
    Kernel &kernel = rgba8 ? d.rgba8 : d.half;
    if (!kernel)
        kernel = device.programs().createKernel(cl_source::image_encode, "",
                                                rgba8 ? "image_encode_rgba8" : "image_encode_half");
    EncodedImage image;
    image.width = width;
    image.height = height;
    image.encoding = encoding;
    image.bytes.resize(count * bytesPerPixel(encoding));
    d.reserve(image.bytes.size());
    KernelArgs(kernel.get())
        .add(pixels).add(cl_uint(count)).add(cl_uint(scale != 1.0f ? 1 : 0)).add(scale).add(d.encoded);
    const size_t local = 64, global = (count + local - 1) / local * local;
    const bool fits = device.caps().maxWorkGroupSize >= local;
    TF_CHECK_CL(clEnqueueNDRangeKernel(device.queue(), kernel.get(), 1, nullptr, &global, fits ? &local : nullptr, 0,
                                       nullptr, nullptr));
    device.read(d.encoded, d.mapped, image.bytes.size());
    std::memcpy(image.bytes.data(), d.mapped, image.bytes.size());
    return image;
}

}  // namespace tierflow
