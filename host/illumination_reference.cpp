// The double-precision CPU reference of cl/illumination.cl: the same discrete sum (sweep
// geometry, synchronized depth bins, shadow reads and writes, shading, compositing), evaluated
// fragment by fragment in sweep order, one sweep per light, their colours summed. Kernel and reference differ by float rounding only; any
// change to the kernel's arithmetic must be mirrored here. The volume sampling, table lookup
// and Blinn-Phong helpers repeat host/raycast_reference.cpp's (file-local there).

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "host/camera.h"
#include "host/illumination.h"
#include "host/illumination_setup.h"
#include "host/raycast_setup.h"

namespace tierflow {

namespace {

using namespace raycast_detail;
using namespace illumination_detail;

/// tf_correct_opacity with its explicit ends.
double correct(double alphaPerUnit, double ratio) {
    if (!(alphaPerUnit > 0.0)) return 0.0;
    if (alphaPerUnit >= 1.0) return 1.0;
    return 1.0 - std::pow(1.0 - alphaPerUnit, ratio);
}

/// il_shade for the pass of light `pass` out of `passes`.
glm::dvec3 shade(const Volume &volume, const RaycastSettings &settings,
                 const std::vector<std::array<glm::dvec3, 2>> &lights, size_t pass, size_t passes, glm::dvec3 v,
                 glm::dvec3 color, glm::dvec3 toViewer, glm::dvec3 arriving) {
    const glm::dvec3 unshaded = color * arriving / double(passes);
    if (!settings.shading.enabled) return unshaded;
    glm::dvec3 normal;
    if (!surfaceNormal(volume, v, toViewer, normal)) return unshaded;
    const Shading &shading = settings.shading;
    glm::dvec3 lit = pass == 0 ? shading.ambient * color : glm::dvec3(0.0);
    if (lights.empty())
        lit += blinnPhong(shading, normal, toViewer, toViewer, color, arriving);
    else
        lit += blinnPhong(shading, normal, lights[pass][0], toViewer, color, lights[pass][1] * arriving);
    return lit;
}

glm::dvec4 over(glm::dvec4 front, glm::dvec4 back) { return front + (1.0 - front.a) * back; }

}  // namespace

RgbaImage renderGlobalReference(const Volume &volume, const TransferFunction &transferFunction,
                                const RaycastSettings &settings, const GlobalIlluminationSettings &global,
                                ShadowMapImage *shadowMap) {
    validate(settings);
    const ViewPlane plane = makeViewPlane(settings.camera, settings.width, settings.height);
    const auto box = clippingBox(volume);
    const double step = sampleStep(volume, settings.stepVoxels);
    std::array<double, 2> range;
    const std::vector<glm::vec4> table = bakeTable(volume, transferFunction, range);
    const double scale = tableScale(table, range);
    const glm::dvec4 background = premultiplied(settings.background);
    const auto lights = shadingLights(settings);
    const size_t passes = shadowPassCount(settings);
    // Sum of the passes' colours; the opacity (and the background) from pass 0.
    std::vector<glm::dvec4> sum(size_t(settings.width) * settings.height, glm::dvec4(0.0));
    for (size_t pass = 0; pass < passes; ++pass) {
        const ShadowGeometry g = makeShadowGeometry(plane, settings.width, settings.height, box, settings, step,
                                                    transferFunction.unitDistance, size_t(1) << 32, pass);
        const size_t bins = size_t(g.bins);
        // [parity][fragment][bin], as the kernels' buffer.
        std::vector<glm::dvec4> shadow(2 * size_t(g.fragmentCount) * bins, glm::dvec4(0.0));
        auto array = [&](int stepIndex, int fragment) {
            return shadow.data() + (size_t(stepIndex & 1) * g.fragmentCount + size_t(fragment)) * bins;
        };

        for (int s = 0; s < g.majorSize; ++s)
            for (int fragment = 0; fragment < g.fragmentCount; ++fragment) {
                int x = 0, y = 0, ux = 0, uy = 0;
                if (!g.pixel(fragment, s, x, y)) continue;
                const double sigma = g.sigma[size_t(s)];
                const bool upstream = sigma >= 0.0 && g.pixel(fragment, s - 1, ux, uy);
                const glm::dvec4 *previous = array(s - 1, fragment);
                glm::dvec4 *current = array(s, fragment);
                const glm::dvec3 direction = plane.rayDirection(x + 0.5, y + 0.5);
                const double cosView = glm::dot(direction, plane.forward);
                glm::dvec4 accumulated(0.0);
                for (size_t k = 0; k < bins; ++k) {
                    const double z = g.zNear + (double(k) + 0.5) * g.dz;
                    glm::dvec4 light(0.0);
                    if (upstream) {
                        const double q = double(k) - z * sigma * g.lightDepth / g.dz;
                        if (q > -1.0 && q < double(bins)) {
                            const double base = std::floor(q);
                            const long i0 = long(base);
                            const glm::dvec4 a = i0 >= 0 ? previous[i0] : glm::dvec4(0.0);
                            const glm::dvec4 b = i0 + 1 < long(bins) ? previous[i0 + 1] : glm::dvec4(0.0);
                            light = a + (b - a) * (q - base);
                        }
                    }
                    glm::dvec4 written = light, layer(0.0);
                    const glm::dvec3 p = plane.eye + direction * (z / cosView);
                    if (glm::all(glm::greaterThanEqual(p, box[0])) && glm::all(glm::lessThanEqual(p, box[1]))) {
                        const glm::dvec3 v = (p - volume.origin) / volume.spacing;
                        const double value = sampleVolume(volume, v);
                        if (!std::isnan(value)) {
                            const glm::dvec4 classified = lookupTable(table, range[0], scale, value);
                            const double alpha = correct(classified.a, g.dz / cosView * g.inverseUnit);
                            if (alpha > 0.0) {
                                const glm::dvec3 color(classified);
                                const glm::dvec3 arriving =
                                    glm::dvec3(1.0 - light.a) + global.scattering * glm::dvec3(light);
                                const glm::dvec3 lit =
                                    shade(volume, settings, lights, pass, passes, v, color, -direction, arriving);
                                layer = glm::dvec4(lit * alpha, alpha);
                                const double alphaLight =
                                    correct(classified.a, z * std::max(sigma, 0.0) * g.inverseUnit);
                                written = light + (1.0 - light.a) * alphaLight * glm::dvec4(color, 1.0);
                            }
                        }
                    }
                    current[k] = written;
                    accumulated = over(accumulated, layer);
                }
                glm::dvec4 &pixel = sum[size_t(y) * size_t(settings.width) + size_t(x)];
                if (pass == 0)
                    pixel = accumulated + (1.0 - accumulated.a) * background;
                else
                    pixel += glm::dvec4(glm::dvec3(accumulated), 0.0);
            }
        if (shadowMap && pass == 0) {
            shadowMap->fragments = g.fragmentCount;
            shadowMap->bins = g.bins;
            shadowMap->entries.assign(size_t(g.fragmentCount) * bins, glm::vec4(0.0f));
            for (int fragment = 0; fragment < g.fragmentCount; ++fragment) {
                int last = -1, x = 0, y = 0;
                for (int s = 0; s < g.majorSize; ++s)
                    if (g.pixel(fragment, s, x, y)) last = s;
                if (last < 0) continue;
                const glm::dvec4 *from = array(last, fragment);
                for (size_t k = 0; k < bins; ++k) shadowMap->entries[size_t(fragment) * bins + k] = glm::vec4(from[k]);
            }
        }
    }
    RgbaImage image(settings.width, settings.height);
    for (size_t i = 0; i < sum.size(); ++i) image.pixels[i] = glm::vec4(sum[i]);
    return image;
}

}  // namespace tierflow
