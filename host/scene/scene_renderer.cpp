#include "host/scene/scene_renderer.h"

#include <chrono>
#include <optional>
#include <stdexcept>

#include "host/illumination/illumination.h"
#include "host/pbvr/pbvr.h"
#include "host/core/device_image.h"
#include "host/raycast/raycaster.h"

namespace tierflow {

namespace {

bool sameVolumeSource(const VolumeSource &a, const VolumeSource &b) {
    const bool sameRaw = a.raw.has_value() == b.raw.has_value() &&
                         (!a.raw || (a.raw->dims == b.raw->dims && a.raw->type == b.raw->type &&
                                     a.raw->spacing == b.raw->spacing && a.raw->origin == b.raw->origin &&
                                     a.raw->bigEndian == b.raw->bigEndian && a.raw->headerBytes == b.raw->headerBytes));
    return a.file == b.file && a.procedural == b.procedural && sameRaw &&
           (a.procedural.empty() || a.proceduralSize == b.proceduralSize);
}

bool sameMeshSource(const MeshSource &a, const MeshSource &b) {
    return a.file == b.file && a.scalar == b.scalar && a.procedural == b.procedural &&
           (a.procedural.empty() || (a.proceduralCells == b.proceduralCells && a.volumeRatio == b.volumeRatio));
}

}  // namespace

bool sameSceneData(const Scene &a, const Scene &b) {
    if (a.mesh.has_value() != b.mesh.has_value()) return false;
    return a.mesh ? sameMeshSource(*a.mesh, *b.mesh) : sameVolumeSource(a.volume, b.volume);
}

struct SceneRenderer::Impl {
    Executor &executor;
    Scene scene;
    DeviceTuning tuning;
    Volume volume;  // empty for a mesh scene
    TetraMesh mesh;  // empty for a volume scene
    TransferFunction transferFunction;
    // What the transfer function was loaded from: a view that names another reloads it.
    std::filesystem::path transferFunctionFile;
    std::optional<double> opacityUnitDistance;
    // Built on the first frame that needs each: a scene that never turns global illumination
    // on never builds its shadow machinery.
    std::unique_ptr<Raycaster> raycaster;
    std::unique_ptr<GlobalIlluminator> illuminator;
    std::unique_ptr<PbvrRenderer> pbvr;

    Impl(Executor &executor, const Scene &scene, DeviceTuning tuning)
        : executor(executor), scene(scene), tuning(std::move(tuning)) {
        if (scene.mesh)
            mesh = loadSceneMesh(scene);
        else
            volume = loadSceneVolume(scene);
        transferFunction = loadSceneTransferFunction(scene);
        transferFunctionFile = scene.transferFunctionFile;
        opacityUnitDistance = scene.opacityUnitDistance;
    }

    void followTransferFunction(const Scene &view) {
        if (view.transferFunctionFile == transferFunctionFile && view.opacityUnitDistance == opacityUnitDistance)
            return;
        transferFunction = loadSceneTransferFunction(view);
        transferFunctionFile = view.transferFunctionFile;
        opacityUnitDistance = view.opacityUnitDistance;
        if (raycaster) raycaster->setTransferFunction(transferFunction);
        if (illuminator) illuminator->setTransferFunction(transferFunction);
        if (pbvr) pbvr->setTransferFunction(transferFunction);
    }

    /// One frame, encoded on the device where it can be when `encoding` is given, else as floats.
    SceneFrame frame(const Scene &view, std::optional<PixelEncoding> encoding, ShadowMapImage *shadowMap,
                     std::function<void(double)> progress, bool deferred = false) {
        if (!sameSceneData(view, scene))
            throw std::invalid_argument("SceneRenderer: the view names another volume or mesh than the loaded scene");
        const auto started = std::chrono::steady_clock::now();
        followTransferFunction(view);
        SceneFrame frame;
        frame.choice = chooseRenderer(view, tuning);
        // Deferred for this frame only, whatever ends it.
        struct Deferral {
            DeviceImageEncoder *encoder = nullptr;
            ~Deferral() {
                if (encoder) encoder->setDeferred(false);
            }
        } deferral;
        const auto defer = [&](DeviceImageEncoder &encoder) {
            if (!deferred) return;
            encoder.setDeferred(true);
            deferral.encoder = &encoder;
        };
        switch (frame.choice.kind) {
            case RendererKind::Pbvr:
                if (!pbvr) pbvr = std::make_unique<PbvrRenderer>(executor, mesh, transferFunction);
                defer(pbvr->readbackEncoder());
                if (encoding)
                    frame.image = pbvr->renderEncoded(frame.choice.pbvr, *encoding, &frame.report, &frame.pbvr);
                else
                    frame.pixels = pbvr->render(frame.choice.pbvr, &frame.report, &frame.pbvr);
                break;
            case RendererKind::GlobalIllumination:
                if (!illuminator) illuminator = std::make_unique<GlobalIlluminator>(executor, volume, transferFunction);
                defer(illuminator->readbackEncoder());
                if (encoding)
                    frame.image = illuminator->renderEncoded(frame.choice.raycast, frame.choice.global, *encoding,
                                                             &frame.report, shadowMap);
                else
                    frame.pixels = illuminator->render(frame.choice.raycast, frame.choice.global, &frame.report, shadowMap);
                break;
            case RendererKind::RayCasting:
                if (!raycaster) raycaster = std::make_unique<Raycaster>(executor, volume, transferFunction);
                defer(raycaster->readbackEncoder());
                frame.choice.raycast.progress = std::move(progress);
                if (encoding)
                    frame.image = raycaster->renderEncoded(frame.choice.raycast, *encoding, &frame.report);
                else
                    frame.pixels = raycaster->render(frame.choice.raycast, &frame.report);
                frame.choice.raycast.progress = nullptr;
                break;
        }
        frame.frameSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
        return frame;
    }
};

SceneRenderer::SceneRenderer(Executor &executor, const Scene &scene, DeviceTuning tuning)
    : impl_(std::make_unique<Impl>(executor, scene, std::move(tuning))) {}

SceneRenderer::SceneRenderer(Executor &executor, const Scene &scene)
    : SceneRenderer(executor, scene, tuningFor(executor.device(0).device())) {}

SceneRenderer::~SceneRenderer() = default;

const Scene &SceneRenderer::scene() const { return impl_->scene; }
const DeviceTuning &SceneRenderer::tuning() const { return impl_->tuning; }
const TransferFunction &SceneRenderer::transferFunction() const { return impl_->transferFunction; }

SceneFrame SceneRenderer::render(const Scene &view, PixelEncoding encoding, ShadowMapImage *shadowMap,
                                 std::function<void(double)> progress) {
    return impl_->frame(view, encoding, shadowMap, std::move(progress));
}

SceneFrame SceneRenderer::renderPixels(const Scene &view) { return impl_->frame(view, std::nullopt, nullptr, {}); }

SceneFrame SceneRenderer::submit(const Scene &view, PixelEncoding encoding) {
    return impl_->frame(view, encoding, nullptr, {}, true);
}

void SceneRenderer::collect(SceneFrame &frame) {
    Impl &impl = *impl_;
    if (!frame.image.bytes.empty()) return;
    switch (frame.choice.kind) {
        case RendererKind::Pbvr: impl.pbvr->readbackEncoder().collect(frame.image); break;
        case RendererKind::GlobalIllumination: impl.illuminator->readbackEncoder().collect(frame.image); break;
        case RendererKind::RayCasting: impl.raycaster->readbackEncoder().collect(frame.image); break;
    }
}

}  // namespace tierflow
