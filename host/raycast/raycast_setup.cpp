// The quantities the ray caster's host side and its CPU reference must derive identically.

#include "host/raycast/raycast_setup.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "host/core/input_error.h"
#include "host/core/philox.h"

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

std::vector<glm::vec4> correctTableOpacity(const std::vector<glm::vec4> &table, double ratio) {
    std::vector<glm::vec4> corrected = table;
    for (glm::vec4 &entry : corrected) entry.a = float(correctOpacity(entry.a, ratio, 1.0));
    return corrected;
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

/// The fourth counter word of the jitter's stream (RC_JITTER_STREAM in cl/raycast.cl).
constexpr uint32_t kJitterStream = 0x4A495454u;

double rayStartOffset(const RaycastSettings &settings, int x, int y) {
    if (!settings.jitter) return 0.5;
    return uniform23(philox4x32_10({uint32_t(x), uint32_t(y), 0u, kJitterStream}, philoxKey(settings.seed))[0]);
}

/// Rejects settings the kernels cannot honour, naming the setting.
void validate(const RaycastSettings &settings) {
    if (!(settings.stepVoxels >= kMinStepVoxels && settings.stepVoxels <= kMaxStepVoxels))
        throw InputError("step: " + std::to_string(settings.stepVoxels) + " is not in [0.001, 100]");
    if (std::isnan(settings.earlyTermination))
        throw InputError("early_termination must be a number");
    if (settings.packetWidth != 1 && settings.packetWidth != 4 && settings.packetWidth != 8 && settings.packetWidth != 16)
        throw InputError("packet_width: " + std::to_string(settings.packetWidth) + " is not 1, 4, 8 or 16");
    if (settings.tileSize < 1 || settings.tileSize > 64)
        throw InputError("tile_size: " + std::to_string(settings.tileSize) + " is not in [1, 64]");
    if (settings.samplesPerPackage < 1)
        throw InputError("samplesPerPackage: " + std::to_string(settings.samplesPerPackage) + " must be >= 1");
    // The kernels index pixels with 32-bit integers.
    if (double(settings.width) * double(settings.height) >= 4294967296.0)
        throw InputError("image: " + std::to_string(settings.width) + "x" + std::to_string(settings.height) +
                         " has too many pixels");
}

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

glm::dvec3 blinnPhong(const Shading &shading, glm::dvec3 normal, glm::dvec3 toLight, glm::dvec3 toViewer,
                      glm::dvec3 color, glm::dvec3 radiance) {
    const glm::dvec3 halfway = safeNormalize(toLight + toViewer);
    const double diffuse = shading.diffuse * std::max(glm::dot(normal, toLight), 0.0);
    const double specular = shading.specular * std::pow(std::max(glm::dot(normal, halfway), 0.0), shading.shininess);
    return diffuse * color * radiance + specular * radiance;
}

bool surfaceNormal(const Volume &volume, glm::dvec3 v, glm::dvec3 toViewer, glm::dvec3 &normal) {
    glm::dvec3 gradient;
    for (int axis = 0; axis < 3; ++axis) {
        glm::dvec3 offset(0.0);
        offset[axis] = 1.0;
        gradient[axis] =
            (sampleVolume(volume, v + offset) - sampleVolume(volume, v - offset)) / (2.0 * volume.spacing[axis]);
    }
    const double lengthSquared = glm::dot(gradient, gradient);
    if (!(lengthSquared > 0.0) || std::isinf(lengthSquared)) return false;
    normal = -gradient / std::sqrt(lengthSquared);
    if (glm::dot(normal, toViewer) < 0.0) normal = -normal;
    return true;
}

}  // namespace raycast_detail

}  // namespace tierflow
