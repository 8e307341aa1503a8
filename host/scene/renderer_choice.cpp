#include "host/scene/renderer_choice.h"

#include "host/dykstra/dykstra.h"
#include "host/scene/device_tuning.h"

namespace tierflow {

RendererChoice chooseRenderer(const Scene &scene, const DeviceTuning &tuning) {
    RendererChoice choice;
    choice.kind = scene.mesh              ? RendererKind::Pbvr
                  : scene.globalIllumination ? RendererKind::GlobalIllumination
                                             : RendererKind::RayCasting;
    // The tuning table falls back to the built-in defaults, which are the settings structs'; the
    // scene's own keys are put back over the tuned values.
    choice.raycast = scene.raycast;
    applyTuning(tuning, choice.raycast);
    if (scene.gave("tile_size")) choice.raycast.tileSize = scene.raycast.tileSize;
    if (scene.gave("gradients")) choice.raycast.gradients = scene.raycast.gradients;

    choice.global = scene.global;
    applyTuning(tuning, choice.global);
    if (scene.gave("pixels_per_package")) choice.global.pixelsPerPackage = scene.global.pixelsPerPackage;

    choice.pbvr = scene.pbvr;
    applyTuning(tuning, choice.pbvr);
    if (scene.gave("pbvr.chunk_size")) choice.pbvr.chunkParticles = scene.pbvr.chunkParticles;
    return choice;
}

void applyDykstraTuning(const DeviceTuning &tuning, DykstraSettings &settings, std::optional<int> sweepsPerPackage) {
    applyTuning(tuning, settings);
    if (sweepsPerPackage) settings.sweepsPerPackage = *sweepsPerPackage;
}

}  // namespace tierflow
