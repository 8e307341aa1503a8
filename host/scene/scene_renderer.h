#pragma once
// One scene kept on the devices across frames: the volume or mesh, the transfer function's
// table, the programs, queues and per-device buffers are made once; a frame is a view (camera,
// lights, image size, step, illumination, PBVR keys), the kernels and the readback of the
// file's pixels. `tierflow render`, `tierflow bench` and `tierflow view` render through it.

#include <functional>
#include <memory>

#include "dispatcher/executor.h"
#include "host/core/image.h"
#include "host/scene/device_tuning.h"
#include "host/scene/renderer_choice.h"
#include "host/scene/scene.h"

namespace tierflow {

/// What one frame produced, and what it cost.
struct SceneFrame {
    EncodedImage image;     ///< render(): the file's pixels
    RgbaImage pixels;       ///< renderPixels(): premultiplied float RGBA
    RunReport report;       ///< the dispatcher's statistics; report.executorMode names the mode that ran
    RendererChoice choice;  ///< the settings it ran with: the view's keys, then the device's tuned values
    PbvrStatistics pbvr;    ///< mesh scenes only
    /// Host wall time from the call to the pixels in host memory.
    double frameSeconds = 0.0;
    /// Kernel time from profiling events, summed over devices.
    double kernelSeconds() const { return report.deviceSeconds; }
};

/// Not thread-safe: one frame at a time (the renderers underneath are not either).
class SceneRenderer {
  public:
    /// Loads `scene`'s volume or mesh and its transfer function (InputError naming the file);
    /// nothing touches a device before the first frame. The executor must outlive the renderer.
    SceneRenderer(Executor &executor, const Scene &scene, DeviceTuning tuning);
    /// The same with the tuned values of the executor's first device (tuningFor).
    SceneRenderer(Executor &executor, const Scene &scene);
    ~SceneRenderer();
    SceneRenderer(const SceneRenderer &) = delete;
    SceneRenderer &operator=(const SceneRenderer &) = delete;

    /// The scene as loaded.
    const Scene &scene() const;
    const DeviceTuning &tuning() const;
    /// The transfer function of the last frame (of the loaded scene before the first).
    const TransferFunction &transferFunction() const;

    /// Renders `view`, a scene with the loaded one's volume or mesh (std::invalid_argument
    /// otherwise). Another "transfer_function" or "opacity_unit_distance" re-bakes the table
    /// only; switching "illumination" builds the other renderer once and keeps both. The image
    /// equals a fresh renderer's of `view`, bit for bit. `shadowMap` (global illumination only)
    /// receives the first light's final shadow map; `progress` sees the finished fraction of a
    /// ray-cast frame that is split into bands.
    SceneFrame render(const Scene &view, PixelEncoding encoding, ShadowMapImage *shadowMap = nullptr,
                      std::function<void(double)> progress = {});
    /// The same frame as premultiplied float pixels (SceneFrame::pixels), for callers that
    /// compose or compare images before encoding them (host/scene/frame_budget.h).
    SceneFrame renderPixels(const Scene &view);

    /// Frames that follow each other: render() without waiting for the pixels. Where the frame
    /// is converted on the device, the copy of the file's pixels into pinned host memory is left
    /// running on a copy queue beside the device's queue (host/core/device_image.h), so that the
    /// next frame's kernels overlap it; the frame's image has its size but no bytes until
    /// collect(). Collect in submission order; at most two frames may be outstanding.
    /// frameSeconds counts to the submission.
    SceneFrame submit(const Scene &view, PixelEncoding encoding);
    /// Waits for `frame`'s copy and fills its image's bytes; a frame that has them is unchanged.
    void collect(SceneFrame &frame);

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

/// Whether two scenes render the same data (volume or mesh source): the condition under which
/// one SceneRenderer serves both.
bool sameSceneData(const Scene &a, const Scene &b);

}  // namespace tierflow
