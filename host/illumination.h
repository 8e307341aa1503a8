#pragma once
// Volume ray casting with global illumination from an image-plane-sweep deep shadow map
// (thesis sections 2.3.1.3 and 3.2.1, after Sundén, Ynnerman and Ropinski 2011), run as
// dispatcher procedures, and its double-precision CPU reference.
//
// The discrete model both methods evaluate is defined at the top of cl/illumination.cl; the
// sweep geometry (scan-line direction, Bresenham fragments, shadow-array depth, per-step light
// travel) is derived once, on the host, in host/illumination_setup.h.
//
// Two methods give the same image (up to the order of the float compositing sums):
//  - packages: one work package per scan-line fragment, a work-group of groupSize (n * 32)
//    work-items samples one ray in parallel and composites with an order-preserving parallel
//    reduction; the package advances pixelsPerPackage pixels of its fragment, then re-emits
//    itself (thesis Algorithm 3);
//  - sweep: the baseline, one generation (launch) per scan-line advance, one work-item per
//    pixel of the scan line marching its whole ray.

#include <memory>
#include <string>
#include <vector>

#include "dispatcher/executor.h"
#include "host/image.h"
#include "host/raycaster.h"

namespace tierflow {

struct GlobalIlluminationSettings {
    IlluminationMethod method = IlluminationMethod::Packages;
    /// packages: pixels a package advances along its fragment before it re-emits itself.
    int pixelsPerPackage = 8;
    /// packages: work-items per package, a power of two, multiple of 32 (thesis: n * 32).
    int groupSize = 64;
    /// Share of the shadow buffer's accumulated colour that reaches a sample as coloured
    /// (forward-scattered) light, in [0, 1]; 0 is pure shadowing.
    double scattering = 0.0;

    static GlobalIlluminationSettings fromScene(const Scene &scene);
};

/// The final shadow arrays, one row per scan-line fragment, one column per depth bin:
/// accumulated opacity and premultiplied colour as seen from the light (thesis figs 6.2, 6.4).
struct ShadowMapImage {
    int fragments = 0, bins = 0;
    std::vector<glm::vec4> entries;  ///< fragments * bins, fragment-major
};

/// Renders one volume with one transfer function with a deep shadow map per directional light
/// (the headlight when there is none): one sweep per light, summed (cl/illumination.cl, "Lights").
/// Settings are those of the local ray caster, except that early ray termination is ignored: the
/// shadow must be propagated behind opaque samples too. Each sweep runs on one device. The
/// report sums the sweeps' counts and times; `shadowMap` receives the first light's map.
/// Not thread-safe.
class GlobalIlluminator {
  public:
    GlobalIlluminator(Executor &executor, const Volume &volume, const TransferFunction &transferFunction);
    ~GlobalIlluminator();
    RgbaImage render(const RaycastSettings &settings, const GlobalIlluminationSettings &global,
                     RunReport *report = nullptr, ShadowMapImage *shadowMap = nullptr);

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
