#pragma once
// A scene file (JSON) for the renderer. Every key is documented in README.md ("Scene files").
// Unknown keys are an InputError naming the key and the file; relative paths resolve against
// the scene file's folder. `--set key=value` overrides use dotted paths into the same JSON
// ("camera.eye=[0,0,4]", "step=0.25", "shading.specular=0").

#include <glm/glm.hpp>

#include <filesystem>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "host/camera.h"
#include "host/pbvr.h"
#include "host/tetra_mesh.h"
#include "host/transfer_function.h"
#include "host/volume.h"

namespace tierflow {

struct DirectionalLight {
    glm::dvec3 direction{0.0, 0.0, -1.0};  ///< direction the light travels (towards the scene), normalised on load
    glm::dvec3 color{1.0};
    double intensity = 1.0;
};

struct Shading {
    bool enabled = true;
    double ambient = 0.2;
    double diffuse = 0.7;
    double specular = 0.3;
    double shininess = 32.0;
};

/// Where the volume comes from: a file (with a raw layout for raw files) or a procedural generator.
struct VolumeSource {
    std::filesystem::path file;              ///< empty for procedural
    std::optional<RawLayout> raw;            ///< "raw": {...} for headerless files
    std::string procedural;                  ///< "marschner-lobb", "sphere", "box", "constant"
    int proceduralSize = 64;                 ///< "size" for procedural volumes (n^3)
};

/// Where a tetrahedral mesh (for PBVR) comes from: a .vtu / legacy .vtk file or a generator.
struct MeshSource {
    std::filesystem::path file;              ///< empty for procedural
    std::string scalar;                      ///< "scalar": point array to use; empty takes the active scalars
    std::string procedural;                  ///< "box" | "graded"
    int proceduralCells = 16;                ///< "cells": cubes per axis (6 tetrahedra each)
    double volumeRatio = 1000.0;             ///< "volume_ratio": graded, largest to smallest cell volume
};

enum class PackageLayout { Tiles, Rays };
std::string to_string(PackageLayout layout);

/// How "illumination": "global" runs (host/illumination.h): work packages per scan-line
/// fragment, or one launch per scan-line advance (the baseline).
enum class IlluminationMethod { Packages, Sweep };
std::string to_string(IlluminationMethod method);

struct Scene {
    std::filesystem::path file;  ///< the scene file itself, for messages
    VolumeSource volume;                         ///< unused when `mesh` is set
    std::optional<MeshSource> mesh;              ///< "mesh": render by PBVR instead of ray casting
    /// "pbvr": the particle settings; camera, image size and background are filled in from the
    /// scene's, so this is complete for PbvrRenderer::render.
    PbvrSettings pbvr;
    std::filesystem::path transferFunctionFile;  ///< "transfer_function"
    std::optional<double> opacityUnitDistance;   ///< "opacity_unit_distance" overrides the TF's (world units)
    Camera camera;
    int width = 512, height = 512;               ///< "image": {"width", "height"}
    glm::dvec4 background{0.0, 0.0, 0.0, 0.0};   ///< straight RGBA
    double stepVoxels = 0.5;                     ///< "step": sampling distance in units of the smallest spacing
    double earlyTermination = 0.99;              ///< "early_termination": stop once alpha reaches it (1 = never)
    Shading shading;
    std::vector<DirectionalLight> lights;        ///< empty: a headlight along the view direction
    std::string illumination = "local";          ///< "local" | "global"
    IlluminationMethod method = IlluminationMethod::Packages;  ///< "method": "packages" | "sweep" (global only)
    int pixelsPerPackage = 8;                    ///< "pixels_per_package": packages method, pixels per emission
    double scattering = 0.0;                     ///< "scattering": share of shadow colour reaching a sample (global)
    int mergeFragments = 1;                      ///< "merge_fragments": fragments per shadow array (global)
    int shadowSamplesPerBin = 1;                 ///< 1 / "shadow_resolution": ray samples per shadow bin (global)
    PackageLayout packages = PackageLayout::Tiles;  ///< "packages": "tiles" | "rays"
    int tileSize = 8;                            ///< "tile_size": tile edge in pixels
    /// Every key the file or an override gave, as dotted paths ("tile_size", "pbvr.chunk_size"):
    /// per-device tuned values (host/device_tuning.h) apply only where the user gave none.
    std::set<std::string> givenKeys;
    bool gave(const std::string &key) const { return givenKeys.count(key) > 0; }
};

/// Parses and validates a scene; `overrides` are "key=value" strings applied before validation
/// (value is JSON, or a bare string). Throws InputError naming the file, key or override.
Scene loadScene(const std::filesystem::path &file, const std::vector<std::string> &overrides = {});
Scene parseScene(const std::string &json, const std::filesystem::path &origin,
                 const std::vector<std::string> &overrides = {});

/// Loads the scene's volume and transfer function.
Volume loadSceneVolume(const Scene &scene);
/// Loads or generates the scene's mesh; InputError if the scene has none.
TetraMesh loadSceneMesh(const Scene &scene);
TransferFunction loadSceneTransferFunction(const Scene &scene);

}  // namespace tierflow
