#pragma once
// A renderer's image converted on the device that rendered it, so that what crosses the bus is
// the file's pixels (4 or 8 bytes each) instead of 16-byte floats, read into pinned host memory.

#include <map>
#include <memory>
#include <optional>
#include <utility>

#include "dispatcher/device_context.h"
#include "host/core/image.h"

namespace tierflow {

/// Per device: the conversion kernels (cl/image_encode.cl, bit for bit host/io/image_io.h's
/// encodeImage), a device buffer of encoded pixels, and a pinned staging buffer
/// (CL_MEM_ALLOC_HOST_PTR, mapped once and kept mapped) the read lands in, which lets the driver
/// copy by DMA without a bounce through pageable memory. Buffers grow with the image and are
/// kept across frames. Not thread-safe: one frame at a time, as the renderers.
class DeviceImageEncoder {
  public:
    DeviceImageEncoder();
    ~DeviceImageEncoder();
    DeviceImageEncoder(const DeviceImageEncoder &) = delete;
    DeviceImageEncoder &operator=(const DeviceImageEncoder &) = delete;

    /// `pixels` holds width x height premultiplied float RGBA (cl_float4) on `device`; with
    /// `scale` other than 1 each pixel is first multiplied by it in float, as the host's
    /// `pixel * scale`. Throws std::invalid_argument when the buffer is smaller than the image.
    EncodedImage encode(DeviceContext &device, const Buffer &pixels, int width, int height, PixelEncoding encoding,
                        float scale = 1.0f);

  private:
    struct PerDevice;
    std::map<DeviceContext *, std::unique_ptr<PerDevice>> devices_;
};

/// What a renderer keeps for its renderEncoded: while a frame runs with `wanted` set, its
/// readback converts on the device into `result` where it can (one device holding the final
/// image) and leaves its float image empty.
struct EncodedReadback {
    std::optional<PixelEncoding> wanted;
    EncodedImage result;
    DeviceImageEncoder encoder;

    /// Runs `render` (returning RgbaImage) with `encoding` wanted; the device's pixels, or
    /// `onHost(float image)` where the frame ended on the host.
    template <typename Render, typename OnHost>
    EncodedImage run(PixelEncoding encoding, Render &&render, OnHost &&onHost) {
        struct Reset {
            EncodedReadback &readback;
            ~Reset() { readback.wanted.reset(); }
        } reset{*this};
        wanted = encoding;
        result = EncodedImage();
        const RgbaImage image = render();
        return result.bytes.empty() ? onHost(image) : std::move(result);
    }
};

}  // namespace tierflow
