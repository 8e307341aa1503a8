// The double-precision CPU reference of cl/raycast.cl: the same discrete sum (sample positions,
// clamp-to-edge trilinear interpolation, table lookup, opacity correction, gradient, shading,
// compositing and early termination), so kernel and reference differ only by float rounding.
// Any change to the kernel's arithmetic must be mirrored here.

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "host/camera.h"
#include "host/raycast_setup.h"
#include "host/raycaster.h"

namespace tierflow {

namespace {

using namespace raycast_detail;

/// tf_sample_buffer in double: clamp to [0, dims - 1], then trilinear; NaN voxels propagate.
double sampleVolume(const Volume &volume, glm::dvec3 v) {
    const glm::dvec3 upper(volume.dims[0] - 1, volume.dims[1] - 1, volume.dims[2] - 1);
    v = glm::clamp(v, glm::dvec3(0.0), upper);
    const glm::dvec3 base = glm::floor(v);
    const glm::dvec3 f = v - base;
    const int x0 = int(base.x), y0 = int(base.y), z0 = int(base.z);
    const int x1 = std::min(x0 + 1, volume.dims[0] - 1), y1 = std::min(y0 + 1, volume.dims[1] - 1),
              z1 = std::min(z0 + 1, volume.dims[2] - 1);
    auto at = [&](int x, int y, int z) { return double(volume.at(x, y, z)); };
    const double c00 = at(x0, y0, z0) + (at(x1, y0, z0) - at(x0, y0, z0)) * f.x;
    const double c10 = at(x0, y1, z0) + (at(x1, y1, z0) - at(x0, y1, z0)) * f.x;
    const double c01 = at(x0, y0, z1) + (at(x1, y0, z1) - at(x0, y0, z1)) * f.x;
    const double c11 = at(x0, y1, z1) + (at(x1, y1, z1) - at(x0, y1, z1)) * f.x;
    const double c0 = c00 + (c10 - c00) * f.y, c1 = c01 + (c11 - c01) * f.y;
    return c0 + (c1 - c0) * f.z;
}

/// tf_lookup_table in double, from the same (float) table entries.
glm::dvec4 lookupTable(const std::vector<glm::vec4> &table, double lo, double scale, double s) {
    const double u = std::clamp((s - lo) * scale, 0.0, double(table.size() - 1));
    const double base = std::floor(u);
    const size_t i0 = size_t(base);
    const size_t i1 = std::min(i0 + 1, table.size() - 1);
    const glm::dvec4 a(table[i0]), b(table[i1]);
    return a + (b - a) * (u - base);
}

glm::dvec3 safeNormalize(glm::dvec3 v) {
    const double lengthSquared = glm::dot(v, v);
    if (!(lengthSquared > 0.0) || std::isinf(lengthSquared)) return glm::dvec3(0.0);
    return v / std::sqrt(lengthSquared);
}

struct ReferenceScene {
    const Volume &volume;
    const RaycastSettings &settings;
    std::vector<std::array<glm::dvec3, 2>> lights;  // empty: headlight
};

glm::dvec3 blinnPhong(const Shading &shading, glm::dvec3 normal, glm::dvec3 toLight, glm::dvec3 toViewer,
                      glm::dvec3 color, glm::dvec3 radiance) {
    const glm::dvec3 halfway = safeNormalize(toLight + toViewer);
    const double diffuse = shading.diffuse * std::max(glm::dot(normal, toLight), 0.0);
    const double specular = shading.specular * std::pow(std::max(glm::dot(normal, halfway), 0.0), shading.shininess);
    return diffuse * color * radiance + specular * radiance;
}

/// rc_shade: central differences one voxel either side over the world distance; no usable
/// normal (zero or non-finite gradient) leaves the colour unshaded; two-sided via a flip
/// towards the viewer.
glm::dvec3 shade(const ReferenceScene &scene, glm::dvec3 v, glm::dvec3 color, glm::dvec3 toViewer) {
    const Volume &volume = scene.volume;
    glm::dvec3 gradient;
    for (int axis = 0; axis < 3; ++axis) {
        glm::dvec3 offset(0.0);
        offset[axis] = 1.0;
        gradient[axis] =
            (sampleVolume(volume, v + offset) - sampleVolume(volume, v - offset)) / (2.0 * volume.spacing[axis]);
    }
    const double lengthSquared = glm::dot(gradient, gradient);
    if (!(lengthSquared > 0.0) || std::isinf(lengthSquared)) return color;
    glm::dvec3 normal = -gradient / std::sqrt(lengthSquared);
    if (glm::dot(normal, toViewer) < 0.0) normal = -normal;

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
    for (int y = 0; y < settings.height; ++y)
        for (int x = 0; x < settings.width; ++x) {
            const glm::dvec3 direction = plane.rayDirection(x + 0.5, y + 0.5);
            const glm::dvec3 toViewer = -direction;
            glm::dvec4 accumulated(0.0);
            double tNear = 0.0, tFar = 0.0;
            if (intersectBox(plane.eye, direction, box[0], box[1], tNear, tFar)) {
                for (size_t k = 0;; ++k) {
                    const double t = tNear + (double(k) + 0.5) * step;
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
    return image;
}

}  // namespace tierflow
