// The double-precision CPU reference of cl/raycast.cl: the same discrete sum (sample positions,
// clamp-to-edge trilinear interpolation, table lookup, opacity correction, gradient, shading,
// compositing and early termination), so kernel and reference differ only by float rounding.
// Any change to the kernel's arithmetic must be mirrored here.

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "host/core/camera.h"
#include "host/core/parallel_for.h"
#include "host/raycast/raycast_setup.h"
#include "host/raycast/raycaster.h"

namespace tierflow {

namespace {

using namespace raycast_detail;

struct ReferenceScene {
    const Volume &volume;
    const RaycastSettings &settings;
    std::vector<std::array<glm::dvec3, 2>> lights;  // empty: headlight
};

/// rc_shade: central differences one voxel either side over the world distance; no usable
/// normal (zero or non-finite gradient) leaves the colour unshaded; two-sided via a flip
/// towards the viewer.
glm::dvec3 shade(const ReferenceScene &scene, glm::dvec3 v, glm::dvec3 color, glm::dvec3 toViewer) {
    const Volume &volume = scene.volume;
    glm::dvec3 normal;
    if (!surfaceNormal(volume, v, toViewer, normal)) return color;

    const Shading &shading = scene.settings.shading;
    glm::dvec3 lit = shading.ambient * color;
    if (scene.lights.empty())
        lit += blinnPhong(shading, normal, toViewer, toViewer, color, glm::dvec3(1.0));
    for (const auto &light : scene.lights) lit += blinnPhong(shading, normal, light[0], toViewer, color, light[1]);
    return lit;
}

}  // namespace

RgbaImage renderReference(const Volume &volume, const TransferFunction &transferFunction,
                          const RaycastSettings &settings) {
    validate(settings);
    const ViewPlane plane = makeViewPlane(settings.camera, settings.width, settings.height);
    const auto box = clippingBox(volume);
    const double step = sampleStep(volume, settings.stepVoxels);
    std::array<double, 2> range;
    const std::vector<glm::vec4> table = bakeTable(volume, transferFunction, range);
    const double scale = tableScale(table, range);
    const glm::dvec4 background = premultiplied(settings.background);
    const ReferenceScene scene{volume, settings, shadingLights(settings)};

    RgbaImage image(settings.width, settings.height);
    // Rows over the host's cores: a 512^2 reference at a fine step takes minutes on one.
    parallelFor(size_t(settings.height), [&](size_t firstRow, size_t endRow) {
        for (int y = int(firstRow); y < int(endRow); ++y)
            for (int x = 0; x < settings.width; ++x) {
                const glm::dvec3 direction = plane.rayDirection(x + 0.5, y + 0.5);
                const glm::dvec3 toViewer = -direction;
                glm::dvec4 accumulated(0.0);
                double tNear = 0.0, tFar = 0.0;
                if (intersectBox(plane.eye, direction, box[0], box[1], tNear, tFar)) {
                    const double offset = rayStartOffset(settings, x, y);
                    for (size_t k = 0;; ++k) {
                        const double t = tNear + (double(k) + offset) * step;
                        if (!(t < tFar)) break;
                        const glm::dvec3 v = (plane.eye + direction * t - volume.origin) / volume.spacing;
                        const double s = sampleVolume(volume, v);
                        if (std::isnan(s)) continue;
                        const glm::dvec4 classified = lookupTable(table, range[0], scale, s);
                        const double alpha = correctOpacity(classified.a, step, transferFunction.unitDistance);
                        if (!(alpha > 0.0)) continue;
                        glm::dvec3 color(classified);
                        if (settings.shading.enabled) color = shade(scene, v, color, toViewer);
                        const double weight = (1.0 - accumulated.a) * alpha;
                        accumulated += glm::dvec4(weight * color, weight);
                        if (accumulated.a >= settings.earlyTermination) break;
                    }
                }
                image.at(x, y) = glm::vec4(accumulated + (1.0 - accumulated.a) * background);
            }
    }, 4);
    return image;
}

}  // namespace tierflow
