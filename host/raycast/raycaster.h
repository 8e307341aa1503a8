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

#include <glm/glm.hpp>

#include <array>
#include <chrono>
#include <functional>
#include <optional>
#include <memory>
#include <string>
#include <vector>

#include "dispatcher/executor.h"
#include "host/core/image.h"
#include "host/core/camera.h"
#include "host/core/transfer_function.h"
#include "host/io/volume_io.h"
#include "host/raycast/volume_samples.h"

namespace tierflow {

class DeviceImageEncoder;

class Parameters;

/// The sampling distance's range in units of the smallest spacing: what the scene key accepts
/// and what the renderers check, one rule.
inline constexpr double kMinStepVoxels = 1e-3, kMaxStepVoxels = 100.0;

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
    std::vector<std::filesystem::path> pieces;  ///< "pieces": .vtu / .vtk files of one mesh, in order (file empty)
    std::optional<RawLayout> raw;            ///< "raw": {...} for headerless files
    std::string procedural;                  ///< "marschner-lobb", "sphere", "box", "constant"
    int proceduralSize = 64;                 ///< "size" for procedural volumes (n^3)
};

/// Where a tetrahedral mesh (for PBVR) comes from: a .vtu / legacy .vtk file or a generator.
struct MeshSource {
    std::filesystem::path file;              ///< empty for procedural
    std::vector<std::filesystem::path> pieces;  ///< "pieces": .vtu / .vtk files of one mesh, in order (file empty)
    std::string scalar;                      ///< "scalar": point array to use; empty takes the active scalars
    std::string procedural;                  ///< "box" | "graded"
    int proceduralCells = 16;                ///< "cells": cubes per axis (6 tetrahedra each)
    double volumeRatio = 1000.0;             ///< "volume_ratio": graded, largest to smallest cell volume
};

enum class PackageLayout { Tiles, Rays };
std::string to_string(PackageLayout layout);

enum class VolumeSampling { Auto, Buffer, Image };

/// Where the shading gradient comes from: central differences of the interpolated field per
/// sample (six trilinear samples), or the voxels' central differences computed once per volume
/// and interpolated (host/raycast/gradient_cache.h: the same gradient up to 16-bit storage).
enum class GradientMode { PerSample, Cached };

/// Where a sample's opacity is corrected for the step, 1 - (1 - a)^(step / unitDistance): per
/// sample (exp2 and log2 of the interpolated opacity, the reference's order), or once per entry
/// of the transfer-function table for the frame's step, which interpolates corrected opacities
/// instead (an error below the quadrature's at 1024 entries: tests/test_raycast.cpp bounds it).
enum class OpacityCorrection { PerSample, Table };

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
    /// Tiles layout with buffer sampling: rays one work-item marches together as OpenCL vectors
    /// (1, 4, 8 or 16; 1 is one ray per work-item). PoCL does not vectorise the march across
    /// work-items, so packets are the CPU's SIMD; a tuned value per device (raycast.packet_width):
    /// 8 by measurement on the 2-core PoCL machine (default scene: 4/8/16 = 1.45/1.75/1.5x of 1).
    int packetWidth = 8;
    int samplesPerPackage = 64;        ///< rays layout: steps before a package re-emits itself
    /// Auto: a 3D image with hardware filtering on GPUs that support images, a buffer with
    /// manual trilinear interpolation elsewhere (PoCL samples images seven times slower).
    VolumeSampling sampling = VolumeSampling::Auto;
    /// The volume on the devices as float samples or as 16-bit codes over its range, half the
    /// bytes (host/raycast/volume_samples.h: exact for integer data of at most 16 bits, within
    /// half a code step otherwise); Auto takes 16 bits where they are exact.
    SampleFormat samples = SampleFormat::Float;
    /// Rays step over blocks of voxels the transfer function makes transparent; the image is the
    /// same (host/raycast/empty_space.h says why exactly). Off only to measure what it saves.
    bool emptySpaceSkipping = true;
    /// Ray-start jitter: each ray's samples start at a per-pixel offset within the first step,
    /// drawn from the counter-based stream under `seed` (same seed, same image), instead of at
    /// the midpoint; it turns the wood-grain rings of a common sampling depth into fine noise.
    /// Local ray casting only: the global illuminator's rays share depth planes by design.
    bool jitter = true;
    uint64_t seed = 1;
    GradientMode gradients = GradientMode::PerSample;
    /// Table by measurement: 15% of the CPU time of the default scene, the same RMSE to 4 digits.
    OpacityCorrection opacityCorrection = OpacityCorrection::Table;
    /// Called with the finished fraction (0..1) between bands of the image; may be empty.
    std::function<void(double)> progress;
    /// Budgeted frames (host/scene/frame_budget.h), tiles layout: tiles run in square rings about
    /// `focus` (pixel coordinates; the image centre when unset), the innermost first (tier-two
    /// priorities), and the rings not started by `deadline` are dropped (Event::deadline): their
    /// pixels are not written, and unfinishedTiles(report) names them for the caller to fill.
    /// The global illuminator stops its sweeps at the deadline too (GlobalIlluminator::render).
    std::optional<std::chrono::steady_clock::time_point> deadline;
    std::optional<glm::dvec2> focus;
    /// Package rows rendered: tile rows (tiles layout) or pixel rows (rays) [first, end); the
    /// other pixels are not written. A rank's share under MPI (host/mpi/). Unset: all rows.
    std::optional<std::array<int, 2>> packageRows;
};

/// A tile of a frame cut short by its deadline: pixels [x0, x1) x [y0, y1) were not written.
struct UnfinishedTile {
    int x0, y0, x1, y1;
    int ring;  ///< its ring about the focus, 0 innermost
};
/// The ring of tile (tx, ty) about `settings`' focus in a budgeted frame: Chebyshev distance of
/// the tile's centre from the focus over a quarter of the image's larger half-extent, in tiles.
int tileRing(const RaycastSettings &settings, int tileX, int tileY);
/// The tiles a deadline dropped from the frame that gave `report`, rendered with `settings`.
std::vector<UnfinishedTile> unfinishedTiles(const RunReport &report, const RaycastSettings &settings);

/// Reads the ray caster's scene keys into `settings`, whose values are the defaults:
/// step, early_termination, shading, lights, packages, tile_size (README "Scene files").
void readRaycastParameters(const Parameters &scene, RaycastSettings &settings);

/// Renders one volume with one transfer function; keeps the per-device uploads for repeated
/// frames. Not thread-safe: one render at a time.
class Raycaster {
  public:
    Raycaster(Executor &executor, const Volume &volume, const TransferFunction &transferFunction);
    ~Raycaster();
    /// A new transfer function for the frames that follow: only its table is re-baked and
    /// re-uploaded, the volume stays on the devices. The next frame equals a new renderer's.
    void setTransferFunction(const TransferFunction &transferFunction);
    /// The premultiplied image; `report` (optional) receives the dispatcher statistics.
    RgbaImage render(const RaycastSettings &settings, RunReport *report = nullptr);
    /// The same frame in a file's pixel format, converted on the device where one device wrote
    /// the whole image (host/core/device_image.h), else on the host; the same bits either way.
    EncodedImage renderEncoded(const RaycastSettings &settings, PixelEncoding encoding, RunReport *report = nullptr);
    /// The encoder renderEncoded converts with: SceneRenderer::submit defers its copies
    /// (host/core/device_image.h) and collects them.
    DeviceImageEncoder &readbackEncoder();

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

/// The same discrete sum as the kernels (same ray setup, step, opacity correction, gradient,
/// shading and compositing order), evaluated in double precision on the host.
RgbaImage renderReference(const Volume &volume, const TransferFunction &transferFunction,
                          const RaycastSettings &settings);

}  // namespace tierflow
