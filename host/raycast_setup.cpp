// The quantities the ray caster's host side and its CPU reference must derive identically.

#include "host/raycast_setup.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "host/input_error.h"

namespace tierflow {

namespace raycast_detail {

/// The world box rays are clipped to: [worldMin, worldMax] (the voxel centres), except that an
/// axis with a single voxel layer is taken as one voxel thick, centred on the layer. A slice
/// volume (dims x*y*1) then renders as a slab of thickness spacing.z instead of vanishing: a
/// zero-thickness box would hold no samples for any ray that is not exactly in its plane.
std::array<glm::dvec3, 2> clippingBox(const Volume &volume) {
    glm::dvec3 lo = volume.worldMin(), hi = volume.worldMax();
    for (int axis = 0; axis < 3; ++axis)
        if (volume.dims[axis] == 1) {
            lo[axis] -= 0.5 * volume.spacing[axis];
            hi[axis] += 0.5 * volume.spacing[axis];
        }
    return {lo, hi};
}

/// World distance between samples: stepVoxels in units of the smallest spacing.
double sampleStep(const Volume &volume, double stepVoxels) {
    return stepVoxels * std::min({volume.spacing.x, volume.spacing.y, volume.spacing.z});
}

/// The baked table and the scalar range [lo, hi] its entries span (inclusive ends).
std::vector<glm::vec4> bakeTable(const Volume &volume, const TransferFunction &transferFunction,
                                 std::array<double, 2> &range) {
    const std::array<float, 2> values = volume.range();
    range = {double(values[0]), double(values[1])};
    return transferFunction.bake(kTableEntries, range[0], range[1]);
}

/// Entries per scalar unit for the linear lookup; 0 for an empty range (a constant volume),
/// which maps every scalar to entry 0 = evaluate(lo).
double tableScale(const std::vector<glm::vec4> &table, const std::array<double, 2> &range) {
    return range[1] > range[0] ? double(table.size() - 1) / (range[1] - range[0]) : 0.0;
}

/// Per light: the unit direction towards the light and its radiance (colour * intensity).
/// Empty means the headlight (or shading disabled).
std::vector<std::array<glm::dvec3, 2>> shadingLights(const RaycastSettings &settings) {
    std::vector<std::array<glm::dvec3, 2>> lights;
    if (!settings.shading.enabled) return lights;
    for (size_t i = 0; i < settings.lights.size(); ++i) {
        const DirectionalLight &light = settings.lights[i];
        const double length = glm::length(light.direction);
        if (!(length > 0.0) || !std::isfinite(length))
            throw InputError("lights[" + std::to_string(i) + "].direction must be finite and non-zero");
        lights.push_back({-light.direction / length, light.color * light.intensity});
    }
    return lights;
}

glm::dvec4 premultiplied(glm::dvec4 straight) { return glm::dvec4(glm::dvec3(straight) * straight.a, straight.a); }

/// Rejects settings the kernels cannot honour, naming the setting.
void validate(const RaycastSettings &settings) {
    if (!(settings.stepVoxels > 0.0) || !std::isfinite(settings.stepVoxels))
        throw InputError("step: " + std::to_string(settings.stepVoxels) + " must be finite and > 0");
    if (std::isnan(settings.earlyTermination))
        throw InputError("early_termination must be a number");
    if (settings.tileSize < 1 || settings.tileSize > 64)
        throw InputError("tile_size: " + std::to_string(settings.tileSize) + " is not in [1, 64]");
    if (settings.samplesPerPackage < 1)
        throw InputError("samplesPerPackage: " + std::to_string(settings.samplesPerPackage) + " must be >= 1");
    // The kernels index pixels with 32-bit integers.
    if (double(settings.width) * double(settings.height) >= 4294967296.0)
        throw InputError("image: " + std::to_string(settings.width) + "x" + std::to_string(settings.height) +
                         " has too many pixels");
}

}  // namespace raycast_detail

}  // namespace tierflow
