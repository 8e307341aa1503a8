#include "host/core/device_image.h"

#include <cstring>
#include <stdexcept>
#include <string>

#include "dispatcher/cl_error.h"
#include "tierflow/cl/image_encode.cl.h"

namespace tierflow {

namespace {

/// A second in-order queue on the device's context: copies on it run beside the kernels of the
/// device's own queue (a GPU's copy engine), which an in-order queue would serialize.
CommandQueue createCopyQueue(DeviceContext &device) {
    cl_int status = CL_SUCCESS;
    // clCreateCommandQueue is deprecated in 2.0 but is the one call every 1.2 platform has.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
    CommandQueue queue(clCreateCommandQueue(device.context(), device.device().id, 0, &status));
#pragma GCC diagnostic pop
    checkCl(status, "clCreateCommandQueue", device.caps().name + " (image copy queue)");
    return queue;
}

}  // namespace

struct DeviceImageEncoder::Pending {
    DeviceContext *device;
    int slot;
    cl_event copied;  // owned; released by collect() or the encoder's destructor
    size_t bytes;
    int width, height;
    PixelEncoding encoding;
};

struct DeviceImageEncoder::PerDevice {
    /// One image in flight: its encoded pixels on the device and the pinned memory they land in.
    struct Slot {
        Buffer encoded;  // on the device
        Buffer staging;  // pinned host memory, mapped at `mapped` for its whole life
        void *mapped = nullptr;
        bool busy = false;  // a deferred copy into it is not collected yet
    };
    DeviceContext &device;
    Kernel rgba8, half;
    Slot slots[2];
    CommandQueue copyQueue;  // made on the first deferred frame

    explicit PerDevice(DeviceContext &device) : device(device) {}
    ~PerDevice() {
        for (Slot &slot : slots) unmap(slot);
    }

    void unmap(Slot &slot) {
        if (!slot.mapped) return;
        // Unmapping before the release is the order OpenCL asks for; a failure here (at exit)
        // has nobody to report to.
        cl_event done = nullptr;
        if (clEnqueueUnmapMemObject(device.queue(), slot.staging.get(), slot.mapped, 0, nullptr, &done) == CL_SUCCESS &&
            done) {
            clWaitForEvents(1, &done);
            clReleaseEvent(done);
        }
        slot.mapped = nullptr;
    }

    void reserve(Slot &slot, size_t bytes) {
        if (slot.encoded && slot.encoded.bytes() >= bytes) return;
        unmap(slot);
        slot.encoded = device.createBuffer("encoded image", bytes, CL_MEM_WRITE_ONLY);
        slot.staging = device.createBuffer("encoded image (pinned)", bytes, CL_MEM_READ_WRITE | CL_MEM_ALLOC_HOST_PTR);
        cl_int status = CL_SUCCESS;
        slot.mapped = clEnqueueMapBuffer(device.queue(), slot.staging.get(), CL_TRUE, CL_MAP_READ | CL_MAP_WRITE, 0,
                                         bytes, 0, nullptr, nullptr, &status);
        checkCl(status, "clEnqueueMapBuffer", "buffer 'encoded image (pinned)'");
    }
};

DeviceImageEncoder::DeviceImageEncoder() = default;

DeviceImageEncoder::~DeviceImageEncoder() {
    // Copies never collected (a frame abandoned by an exception) finish before their memory goes.
    for (Pending &pending : pending_) {
        clWaitForEvents(1, &pending.copied);
        clReleaseEvent(pending.copied);
    }
}

EncodedImage DeviceImageEncoder::encode(DeviceContext &device, const Buffer &pixels, int width, int height,
                                        PixelEncoding encoding, float scale) {
    const size_t count = size_t(width) * size_t(height);
    if (width <= 0 || height <= 0 || pixels.bytes() < count * 16)
        throw std::invalid_argument("DeviceImageEncoder::encode: buffer '" + pixels.name() + "' of " +
                                    std::to_string(pixels.bytes()) + " bytes does not hold a " + std::to_string(width) +
                                    "x" + std::to_string(height) + " float RGBA image");
    auto &entry = devices_[&device];
    if (!entry) entry = std::make_unique<PerDevice>(device);
    PerDevice &d = *entry;
    const bool rgba8 = encoding == PixelEncoding::Rgba8;
    Kernel &kernel = rgba8 ? d.rgba8 : d.half;
    if (!kernel)
        kernel = device.programs().createKernel(cl_source::image_encode, "",
                                                rgba8 ? "image_encode_rgba8" : "image_encode_half");
    EncodedImage image;
    image.width = width;
    image.height = height;
    image.encoding = encoding;
    const size_t bytes = count * bytesPerPixel(encoding);
    // A synchronous frame uses slot 0 unless a deferred copy holds it.
    int slot = d.slots[0].busy ? 1 : 0;
    if (d.slots[slot].busy)
        throw std::logic_error("DeviceImageEncoder::encode: two images of this device are still to be collected");
    PerDevice::Slot &target = d.slots[slot];
    d.reserve(target, bytes);
    KernelArgs(kernel.get())
        .add(pixels).add(cl_uint(count)).add(cl_uint(scale != 1.0f ? 1 : 0)).add(scale).add(target.encoded);
    const size_t local = 64, global = (count + local - 1) / local * local;
    const bool fits = device.caps().maxWorkGroupSize >= local;
    if (!deferred_) {
        TF_CHECK_CL(clEnqueueNDRangeKernel(device.queue(), kernel.get(), 1, nullptr, &global, fits ? &local : nullptr,
                                           0, nullptr, nullptr));
        image.bytes.resize(bytes);
        device.read(target.encoded, target.mapped, bytes);
        std::memcpy(image.bytes.data(), target.mapped, bytes);
        return image;
    }
    if (!d.copyQueue) d.copyQueue = createCopyQueue(device);
    cl_event converted = nullptr, copied = nullptr;
    TF_CHECK_CL(clEnqueueNDRangeKernel(device.queue(), kernel.get(), 1, nullptr, &global, fits ? &local : nullptr, 0,
                                       nullptr, &converted));
    TF_CHECK_CL(clFlush(device.queue()));
    const cl_int status = clEnqueueReadBuffer(d.copyQueue.get(), target.encoded.get(), CL_FALSE, 0, bytes,
                                              target.mapped, 1, &converted, &copied);
    clReleaseEvent(converted);
    checkCl(status, "clEnqueueReadBuffer", "buffer 'encoded image' (deferred copy)");
    TF_CHECK_CL(clFlush(d.copyQueue.get()));
    target.busy = true;
    pending_.push_back({&device, slot, copied, bytes, width, height, encoding});
    return image;
}

size_t DeviceImageEncoder::outstanding() const { return pending_.size(); }

void DeviceImageEncoder::collect(EncodedImage &image) {
    if (!image.bytes.empty()) return;
    if (pending_.empty()) throw std::logic_error("DeviceImageEncoder::collect: no image is outstanding");
    Pending pending = pending_.front();
    if (pending.width != image.width || pending.height != image.height || pending.encoding != image.encoding)
        throw std::logic_error("DeviceImageEncoder::collect: the oldest outstanding image is not this one");
    pending_.erase(pending_.begin());
    const cl_int status = clWaitForEvents(1, &pending.copied);
    clReleaseEvent(pending.copied);
    PerDevice::Slot &slot = devices_.at(pending.device)->slots[pending.slot];
    slot.busy = false;
    checkCl(status, "clWaitForEvents", "the deferred copy of an encoded image");
    image.bytes.resize(pending.bytes);
    std::memcpy(image.bytes.data(), slot.mapped, pending.bytes);
}

}  // namespace tierflow
