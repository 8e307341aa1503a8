#pragma once
// A renderer's image converted on the device that rendered it, so that what crosses the bus is
// the file's pixels (4 or 8 bytes each) instead of 16-byte floats, read into pinned host memory.

#include <map>
#include <memory>
#include <optional>
#include <utility>
#include <vector>

#include "dispatcher/device_context.h"
#include "host/core/image.h"

namespace tierflow {

/// Per device: the conversion kernels (cl/image_encode.cl, bit for bit host/io/image_io.h's
/// encodeImage), two device buffers of encoded pixels, and two pinned staging buffers
/// (CL_MEM_ALLOC_HOST_PTR, mapped once and kept mapped) the reads land in, which lets the driver
/// copy by DMA without a bounce through pageable memory. Buffers grow with the image and are
/// kept across frames. Not thread-safe: one frame at a time, as the renderers.
///
/// Deferred (frames that follow each other, SceneRenderer::submit): encode() enqueues the
/// conversion on the device's queue and the copy into pinned memory on a copy queue of its own,
/// and returns the image without its bytes; the next frame's kernels run on the device's queue
/// while the copy crosses the bus. collect() waits for the oldest outstanding copy and fills
/// its bytes. Two images per device may be outstanding (one slot each); a third is an error.
class DeviceImageEncoder {
  public:
    DeviceImageEncoder();
    ~DeviceImageEncoder();
    DeviceImageEncoder(const DeviceImageEncoder &) = delete;
    DeviceImageEncoder &operator=(const DeviceImageEncoder &) = delete;

    /// `pixels` holds width x height premultiplied float RGBA (cl_float4) on `device`; with
    /// `scale` other than 1 each pixel is first multiplied by it in float, as the host's
    /// `pixel * scale`. Throws std::invalid_argument when the buffer is smaller than the image.
    /// Deferred: the returned image has its size and encoding but no bytes until collect().
    EncodedImage encode(DeviceContext &device, const Buffer &pixels, int width, int height, PixelEncoding encoding,
                        float scale = 1.0f);

    void setDeferred(bool deferred) { deferred_ = deferred; }
    bool deferred() const { return deferred_; }
    /// Fills the bytes of `image` from the oldest outstanding copy (in the order encode() was
    /// called) after waiting for it; an image that has its bytes already (converted on the
    /// host, or not deferred) is left as it is. std::logic_error when the sizes do not match.
    void collect(EncodedImage &image);
    /// Copies started and not yet collected.
    size_t outstanding() const;

  private:
    struct PerDevice;
    struct Pending;
    std::map<DeviceContext *, std::unique_ptr<PerDevice>> devices_;
    std::vector<Pending> pending_;  // oldest first
    bool deferred_ = false;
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
        // A deferred conversion leaves `result` sized but without bytes (collect() fills them).
        return result.width == 0 ? onHost(image) : std::move(result);
    }
};

}  // namespace tierflow
