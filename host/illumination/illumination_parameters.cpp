// The global illuminator's scene keys (ignored with "illumination": "local"); README.md
// ("Scene files") documents them for users.
//
//   "method"              "packages" (a package per scan-line fragment) | "sweep" (one launch per
//                         scan-line advance, the baseline).
//   "pixels_per_package"  packages method: pixels a package advances before it re-emits, [1, 16384].
//   "scattering"          share of the shadow map's colour that reaches a sample as coloured light, [0, 1].
//   "merge_fragments"     adjacent scan-line fragments sharing one package and shadow array, 1 | 2 | 4.
//   "shadow_resolution"   stored shadow bins per ray sample, 1 | 0.5 | 0.25 | 0.125.
// The defaults are GlobalIlluminationSettings' (host/illumination/illumination.h).

#include "host/illumination/illumination.h"

#include "host/core/parameters.h"

namespace tierflow {

void readGlobalIlluminationParameters(const Parameters &scene, GlobalIlluminationSettings &settings) {
    settings.method = scene.choice("method", settings.method,
                                   {{"packages", IlluminationMethod::Packages}, {"sweep", IlluminationMethod::Sweep}});
    settings.pixelsPerPackage = scene.integer("pixels_per_package", settings.pixelsPerPackage, 1, 16384);
    settings.scattering = scene.number("scattering", settings.scattering, {0.0, 1.0});
    settings.fragmentsPerArray = scene.integer("merge_fragments", settings.fragmentsPerArray, 1, 4);
    if (settings.fragmentsPerArray == 3)
        scene.fail("'merge_fragments' must be 1, 2 or 4, got 3" + scene.overrideNote("merge_fragments"));
    const double resolution = scene.number("shadow_resolution", 1.0 / settings.samplesPerBin, {0.125, 1.0});
    if (resolution != 1.0 && resolution != 0.5 && resolution != 0.25 && resolution != 0.125)
        scene.failValue("shadow_resolution", "1, 0.5, 0.25 or 0.125");
    settings.samplesPerBin = int(1.0 / resolution);
}

}  // namespace tierflow
