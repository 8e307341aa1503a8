#pragma once
// Volume ray casting with global illumination from an image-plane-sweep deep shadow map
// (thesis sections 2.3.1.3 and 3.2.1, after Sundén, Ynnerman and Ropinski 2011), run as
// dispatcher procedures, and its double-precision CPU reference.
//
// The discrete model both methods evaluate is defined at the top of cl/illumination.cl; the
// sweep geometry (scan-line direction, Bresenham fragments, shadow-array depth, per-step light
// travel) is derived once, on the host, in host/illumination/illumination_setup.h.
//
// Two methods give the same image (up to the order of the float compositing sums):
//  - packages: one work package per scan-line fragment, a work-group of groupSize (n * 32)
//    work-items samples one ray in parallel and composites with an order-preserving parallel
//    reduction (or, groupSize 1, one work-item marches it as the sweep does); the package
//    advances pixelsPerPackage pixels of its fragment, then re-emits itself (thesis Algorithm 3);
//  - sweep: the baseline, one generation (launch) per scan-line advance, one work-item per
//    pixel of the scan line marching its whole ray.

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "dispatcher/executor.h"
#include "host/core/image.h"
#include "host/raycast/raycaster.h"

namespace tierflow {

class DeviceImageEncoder;

/// How "illumination": "global" runs (host/illumination/illumination.h): work packages per scan-line
/// fragment, or one launch per scan-line advance (the baseline).
enum class IlluminationMethod { Packages, Sweep };
std::string to_string(IlluminationMethod method);

struct GlobalIlluminationSettings {
    IlluminationMethod method = IlluminationMethod::Packages;
    /// packages: pixels a package advances along its fragment before it re-emits itself.
    int pixelsPerPackage = 8;
    /// packages: work-items per package, a power of two, multiple of 32 (thesis: n * 32), sharing
    /// each ray's bins; or 1: one work-item marches the package's rays bin by bin, as the sweep's
    /// do (the CPU form: PoCL runs a group's work-items as loops between barriers, so the shared
    /// form pays its barriers and local-memory scans without the parallelism; the tuning table's
    /// CPU entry, data/tuning/default.json). The same image within rounding (sequential compositing).
    int groupSize = 64;
    /// Share of the shadow buffer's accumulated colour that reaches a sample as coloured
    /// (forward-scattered) light, in [0, 1]; 0 is pure shadowing.
    double scattering = 0.0;
    /// Adjacent scan-line fragments that share one package and one shadow array (the mean of
    /// what their rays write): 1, 2 or 4 (thesis 7.1.1, "combine 2 fragments of the shadow map").
    int fragmentsPerArray = 1;
    /// Ray samples per stored shadow bin, 1, 2, 4 or 8: the shadow-array depth of eq 3.7 divided
    /// by it (the scene key shadow_resolution is its inverse).
    int samplesPerBin = 1;
};

/// Reads the global illuminator's scene keys into `settings`, whose values are the defaults:
/// method, pixels_per_package, scattering, merge_fragments, shadow_resolution.
void readGlobalIlluminationParameters(const Parameters &scene, GlobalIlluminationSettings &settings);

/// The final shadow arrays, one row per shadow array (scan-line fragment, or group of merged
/// fragments), one column per stored depth bin:
/// accumulated opacity and premultiplied colour as seen from the light (thesis figs 6.2, 6.4).
struct ShadowMapImage {
    int fragments = 0, bins = 0;
    std::vector<glm::vec4> entries;  ///< fragments * bins, fragment-major
};

/// A frame split over processes (MPI ranks, host/mpi/mpi_render.cpp), each rendering one part.
/// Fragments never exchange light (cl/illumination.cl), so each light's sweep is cut along its
/// fragments: its units (a package's shadow-array group, or a sweep chunk of groups), in order,
/// are cut into contiguous parts by `cut`, which receives each unit's pixel count in the image and
/// returns the parts' bounds (one more than the parts); this process renders part `part` only.
struct IlluminationPart {
    std::function<std::vector<size_t>(const std::vector<double> &unitPixels)> cut;
    int part = 0;
};

/// One part's frame: its lights' pass images with this part's pixels written (the others
/// unspecified), and per pass each pixel's part (y * width + x), for the caller to gather the
/// passes before summing them (addIlluminationPass).
struct PartialIllumination {
    std::vector<RgbaImage> passes;
    std::vector<std::vector<uint16_t>> pixelPart;
    std::vector<size_t> unitBounds;  ///< the first light's cut: part p's units [bounds[p], bounds[p + 1])
};

/// Adds a further light's pass to the frame as render() does: its colour, not its opacity (every
/// pass composites the same opacities, and only pass 0 adds the background).
void addIlluminationPass(RgbaImage &image, const RgbaImage &pass);

/// Renders one volume with one transfer function with a deep shadow map per directional light
/// (the headlight when there is none): one sweep per light, summed (cl/illumination.cl, "Lights").
/// Settings are those of the local ray caster, except that early ray termination is ignored: the
/// shadow must be propagated behind opaque samples too. Tier one may split a sweep's fragments
/// over the executor's devices (contiguous ranges, each device with shadow arrays and an image of
/// its own, merged here by fragment); the same image as on one device. The report sums the
/// sweeps' counts and times; `shadowMap` receives the first light's map. With
/// `settings.deadline` (a budgeted frame, host/scene/frame_budget.h) the sweeps stop where the
/// deadline finds them (Event::deadline): the pixels they had not reached are NaN in all four
/// channels, for the caller to fill.
/// Not thread-safe.
class GlobalIlluminator {
  public:
    GlobalIlluminator(Executor &executor, const Volume &volume, const TransferFunction &transferFunction);
    ~GlobalIlluminator();
    /// A new transfer function for the frames that follow: only its table is re-baked and
    /// re-uploaded, the volume stays on the devices. The next frame equals a new renderer's.
    void setTransferFunction(const TransferFunction &transferFunction);
    RgbaImage render(const RaycastSettings &settings, const GlobalIlluminationSettings &global,
                     RunReport *report = nullptr, ShadowMapImage *shadowMap = nullptr);
    /// The same frame in a file's pixel format: converted on the device where one device ran
    /// the frame's one sweep (host/core/device_image.h), else on the host; the same bits.
    EncodedImage renderEncoded(const RaycastSettings &settings, const GlobalIlluminationSettings &global,
                               PixelEncoding encoding, RunReport *report = nullptr, ShadowMapImage *shadowMap = nullptr);
    /// The encoder renderEncoded converts with: SceneRenderer::submit defers its copies
    /// (host/core/device_image.h) and collects them.
    DeviceImageEncoder &readbackEncoder();
    /// One part of the frame (IlluminationPart): the same pixels as render()'s for this part's
    /// fragments; the whole frame is pass 0 with addIlluminationPass of the others, once every
    /// pass holds every part's pixels.
    PartialIllumination renderPart(const RaycastSettings &settings, const GlobalIlluminationSettings &global,
                                   const IlluminationPart &part, RunReport *report = nullptr);

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

/// The same discrete sum as cl/illumination.cl, in double precision on the host (sequential
/// compositing, as the sweep kernel does; one sweep per light, summed). `shadowMap` receives
/// the first light's map.
RgbaImage renderGlobalReference(const Volume &volume, const TransferFunction &transferFunction,
                                const RaycastSettings &settings, const GlobalIlluminationSettings &global,
                                ShadowMapImage *shadowMap = nullptr);

}  // namespace tierflow
