#pragma once
// A scene file (JSON) for the renderer. Every key is documented in README.md ("Scene files"), and
// in code beside the reader that reads it (host/scene/scene.cpp and each wing's *_parameters.cpp).
// Unknown keys are an InputError naming the key and the file; relative paths resolve against
// the scene file's folder. `--set key=value` overrides use dotted paths into the same JSON
// ("camera.eye=[0,0,4]", "step=0.25", "shading.specular=0").

#include <glm/glm.hpp>

#include <filesystem>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "host/core/camera.h"
#include "host/illumination/illumination.h"
#include "host/pbvr/pbvr.h"
#include "host/raycast/raycaster.h"
#include "host/core/tetra_mesh.h"
#include "host/core/transfer_function.h"
#include "host/core/volume.h"

namespace tierflow {

struct Scene {
    std::filesystem::path file;  ///< the scene file itself, for messages
    VolumeSource volume;                         ///< unused when `mesh` is set
    std::optional<MeshSource> mesh;              ///< "mesh": render by PBVR instead of ray casting
    std::filesystem::path transferFunctionFile;  ///< "transfer_function"
    std::optional<double> opacityUnitDistance;   ///< "opacity_unit_distance" overrides the TF's (world units)
    /// Camera, image size, background and the ray caster's keys: complete for Raycaster::render
    /// but for the per-device tuned values (host/scene/renderer_choice.h applies them).
    RaycastSettings raycast;
    bool globalIllumination = false;             ///< "illumination": "global" (else "local")
    GlobalIlluminationSettings global;           ///< the global illuminator's keys
    /// "pbvr": the particle settings; camera, image size and background are filled in from the
    /// scene's, so this is complete for PbvrRenderer::render.
    PbvrSettings pbvr;
    /// Every key the file or an override gave, as dotted paths ("tile_size", "pbvr.chunk_size"):
    /// per-device tuned values (host/scene/device_tuning.h) apply only where the user gave none.
    std::set<std::string> givenKeys;
    bool gave(const std::string &key) const { return givenKeys.count(key) > 0; }
    /// The scene's folder and its document (overrides applied) without the keys a view changes
    /// (camera, lights, image, background, transfer function, opacity, illumination): scenes
    /// with equal content keys share their budget curves (host/scene/budget_curves.h).
    std::string contentKey;
};

/// Whether a scene is held to host/scene/scene_cost.h's limits (lights, particles, repetitions,
/// image size per step); Lifted is `tierflow render --no-cost-limit`.
enum class CostLimits { Enforced, Lifted };

/// Parses and validates a scene; `overrides` are "key=value" strings applied before validation
/// (value is JSON, or a bare string). Throws InputError naming the file, key or override.
Scene loadScene(const std::filesystem::path &file, const std::vector<std::string> &overrides = {},
                CostLimits limits = CostLimits::Enforced);
Scene parseScene(const std::string &json, const std::filesystem::path &origin,
                 const std::vector<std::string> &overrides = {}, CostLimits limits = CostLimits::Enforced);

/// The ray caster's and the global illuminator's settings as the scene gave them, before tuning
/// (host/scene/renderer_choice.h adds the tuned values).
inline RaycastSettings raycastSettingsFromScene(const Scene &scene) { return scene.raycast; }
inline GlobalIlluminationSettings globalIlluminationSettingsFromScene(const Scene &scene) { return scene.global; }

/// Loads the scene's volume and transfer function.
Volume loadSceneVolume(const Scene &scene);
/// Loads or generates the scene's mesh; InputError if the scene has none.
TetraMesh loadSceneMesh(const Scene &scene);
TransferFunction loadSceneTransferFunction(const Scene &scene);

}  // namespace tierflow
