#pragma once
// Which renderer a scene needs, and its settings complete for one device: the one place that
// applies the rule "scene key, else tuned value (host/scene/device_tuning.h), else default".
// tierflow render and the benchmarks call it rather than applying keys by hand.

#include "dispatcher/tuning_table.h"
#include "host/illumination/illumination.h"
#include "host/pbvr/pbvr.h"
#include "host/raycast/raycaster.h"
#include "host/scene/scene.h"

namespace tierflow {

struct DykstraSettings;

enum class RendererKind {
    RayCasting,          ///< a "volume" scene with "illumination": "local"
    GlobalIllumination,  ///< a "volume" scene with "illumination": "global"
    Pbvr,                ///< a "mesh" scene
};

struct RendererChoice {
    RendererKind kind = RendererKind::RayCasting;
    RaycastSettings raycast;            ///< ray casting and global illumination
    GlobalIlluminationSettings global;  ///< global illumination only
    PbvrSettings pbvr;                  ///< PBVR only
};

/// The renderer for `scene` with every tuned key applied where the scene gave no value.
RendererChoice chooseRenderer(const Scene &scene, const DeviceTuning &tuning);

/// Dykstra's tuned keys, where an option gave no value (`sweepsPerPackage`: the option's, if any).
void applyDykstraTuning(const DeviceTuning &tuning, DykstraSettings &settings, std::optional<int> sweepsPerPackage);

}  // namespace tierflow
