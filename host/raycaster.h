#pragma once
// Volume ray casting with local (Blinn-Phong) illumination, run as dispatcher procedures
// (thesis sections 3.1 and 3.2), and its double-precision CPU reference.
//
// Two package layouts give the same image:
//  - tiles: one work-group per tile of tile_size^2 pixels, each work-item marches one ray
//    to the end;
//  - rays: one work-item per ray package that carries the ray's state; a package takes at most
//    `samplesPerPackage` steps and re-emits the remainder, so every generation runs dense,
//    convergent work (tier three modelled through emission).

#include <functional>
#include <memory>
#include <vector>

#include "dispatcher/executor.h"
#include "host/image.h"
#include "host/scene.h"
#include "host/transfer_function.h"
#include "host/volume.h"

namespace tierflow {

enum class VolumeSampling { Auto, Buffer, Image };

struct RaycastSettings {
    Camera camera;
    int width = 512, height = 512;
    glm::dvec4 background{0.0};        ///< straight RGBA
    double stepVoxels = 0.5;           ///< in units of the smallest spacing
    double earlyTermination = 0.99;    ///< 1 disables early ray termination
    Shading shading;
    std::vector<DirectionalLight> lights;  ///< empty: a headlight
    PackageLayout layout = PackageLayout::Tiles;
    int tileSize = 8;
    int samplesPerPackage = 64;        ///< rays layout: steps before a package re-emits itself
    /// Auto: a 3D image with hardware filtering on GPUs that support images, a buffer with
    /// manual trilinear interpolation elsewhere (PoCL samples images seven times slower).
    VolumeSampling sampling = VolumeSampling::Auto;
    /// Called with the finished fraction (0..1) between bands of the image; may be empty.
    std::function<void(double)> progress;

    static RaycastSettings fromScene(const Scene &scene);
};

/// Renders one volume with one transfer function; keeps the per-device uploads for repeated
/// frames. Not thread-safe: one render at a time.
class Raycaster {
  public:
    Raycaster(Executor &executor, const Volume &volume, const TransferFunction &transferFunction);
    ~Raycaster();
    /// The premultiplied image; `report` (optional) receives the dispatcher statistics.
    RgbaImage render(const RaycastSettings &settings, RunReport *report = nullptr);

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

/// The same discrete sum as the kernels (same ray setup, step, opacity correction, gradient,
/// shading and compositing order), evaluated in double precision on the host.
RgbaImage renderReference(const Volume &volume, const TransferFunction &transferFunction,
                          const RaycastSettings &settings);

}  // namespace tierflow
