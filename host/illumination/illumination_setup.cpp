// The sweep geometry of the global illumination renderer (thesis Algorithm 1).

#include "host/illumination/illumination_setup.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "host/core/input_error.h"

namespace tierflow {

namespace illumination_detail {

int ShadowGeometry::firstStep(int group) const {
    for (int step = 0; step < majorSize; ++step)
        if (groupInImage(group, step)) return step;
    return -1;
}

int ShadowGeometry::lastStep(int group) const {
    for (int step = majorSize - 1; step >= 0; --step)
        if (groupInImage(group, step)) return step;
    return -1;
}

void validate(const GlobalIlluminationSettings &global) {
    if (global.pixelsPerPackage < 1)
        throw InputError("pixels_per_package: " + std::to_string(global.pixelsPerPackage) + " must be >= 1");
    // 1: one work-item marches each package's rays (the CPU form, cl/illumination.cl's il_march).
    if (global.groupSize != 1 &&
        (global.groupSize < 32 || global.groupSize > 1024 || (global.groupSize & (global.groupSize - 1)) != 0))
        throw InputError("group size: " + std::to_string(global.groupSize) + " must be 1 or a power of two in [32, 1024]");
    if (!(global.scattering >= 0.0 && global.scattering <= 1.0))
        throw InputError("scattering: " + std::to_string(global.scattering) + " is not in [0, 1]");
    const int fragments = global.fragmentsPerArray, samples = global.samplesPerBin;
    if (fragments != 1 && fragments != 2 && fragments != 4)
        throw InputError("merge_fragments: " + std::to_string(fragments) + " must be 1, 2 or 4");
    if (samples != 1 && samples != 2 && samples != 4 && samples != 8)
        throw InputError("shadow_resolution: 1/" + std::to_string(samples) + " must be 1, 0.5, 0.25 or 0.125");
}

ShadowGeometry makeShadowGeometry(const ViewPlane &plane, int width, int height, const std::array<glm::dvec3, 2> &box,
                                  const RaycastSettings &settings, double step, double unitDistance,
                                  size_t maxBytes, size_t light, const GlobalIlluminationSettings &global) {
    validate(global);
    ShadowGeometry g;
    g.fragmentsPerArray = global.fragmentsPerArray;
    g.samplesPerBin = global.samplesPerBin;
    // The pass's light, or the headlight (along the view axis).
    g.light = plane.forward;
    if (light < settings.lights.size()) {
        const glm::dvec3 d = settings.lights[light].direction;
        const double length = glm::length(d);
        if (!(length > 0.0) || !std::isfinite(length))
            throw InputError("lights[" + std::to_string(light) + "].direction must be finite and non-zero");
        g.light = d / length;
    }
    g.lightDepth = glm::dot(g.light, plane.forward);
    const glm::dvec3 lateral = g.light - g.lightDepth * plane.forward;  // L projected on the view plane

    // Sweep away from the light: along the light's projection, in pixel units.
    const glm::dvec2 inPixels(glm::dot(g.light, plane.pixelDx) / glm::dot(plane.pixelDx, plane.pixelDx),
                              glm::dot(g.light, plane.pixelDy) / glm::dot(plane.pixelDy, plane.pixelDy));
    const double projected = glm::length(lateral);
    if (projected < kAlignedProjection || !(glm::length(inPixels) > 0.0)) {
        g.aligned = true;
        g.sweep = glm::dvec2(1.0, 0.0);
    } else {
        g.sweep = inPixels / glm::length(inPixels);
    }
    g.majorIsX = std::abs(g.sweep.x) >= std::abs(g.sweep.y);
    const double major = g.majorIsX ? g.sweep.x : g.sweep.y, minor = g.majorIsX ? g.sweep.y : g.sweep.x;
    g.majorSign = major >= 0.0 ? 1 : -1;
    g.majorSize = g.majorIsX ? width : height;
    g.minorSize = g.majorIsX ? height : width;
    const double slope = minor / std::abs(major);  // |slope| <= 1: Bresenham's decision per step
    g.offsets.resize(size_t(g.majorSize));
    for (int s = 0; s < g.majorSize; ++s) g.offsets[size_t(s)] = int(std::floor(double(s) * slope + 0.5));
    const int lastOffset = g.offsets.back();
    g.fragmentBase = -std::max(0, lastOffset);
    g.fragmentCount = g.minorSize + std::abs(lastOffset);
    g.groupCount = (g.fragmentCount + g.fragmentsPerArray - 1) / g.fragmentsPerArray;

    // Shadow-array depth (eqs 3.6, 3.7): view-depth planes through the nearest and farthest box
    // corners; bins of dz = step * cos(corner angle), so the corner ray, which crosses the
    // depth range over the longest path, steps exactly `step` (eq 3.8) and every other ray less
    // (eqs 3.9, 3.10: step_i = dz / <forward, dir_i>): one sample per ray and bin.
    double zMin = INFINITY, zMax = -INFINITY;
    for (int corner = 0; corner < 8; ++corner) {
        const glm::dvec3 p(box[corner & 1].x, box[(corner >> 1) & 1].y, box[(corner >> 2) & 1].z);
        const double z = glm::dot(p - plane.eye, plane.forward);
        zMin = std::min(zMin, z);
        zMax = std::max(zMax, z);
    }
    g.zNear = std::max(zMin, 0.0);  // a camera inside the box starts its bins at the eye
    g.zFar = std::max(zMax, g.zNear);
    const double cornerCos = glm::dot(plane.forward, glm::normalize(plane.topLeft - plane.eye));
    g.dz = step * cornerCos;
    const double binsExact = std::ceil((g.zFar - g.zNear) / g.dz);
    const double bytes =
        2.0 * double(g.groupCount) * std::ceil(std::max(binsExact, 1.0) / double(g.samplesPerBin)) * 16.0;
    if (!std::isfinite(binsExact) || bytes > double(maxBytes))
        throw InputError("step: " + std::to_string(settings.stepVoxels) + " voxels needs " +
                         std::to_string(binsExact) + " shadow bins per fragment (" + std::to_string(bytes / 1048576.0) +
                         " MiB of shadow buffers); use a larger step or a smaller image");
    g.bins = std::max(1, int(binsExact));
    g.storedBins = (g.bins + g.samplesPerBin - 1) / g.samplesPerBin;
    g.inverseUnit = 1.0 / unitDistance;

    // The light's lateral rate (cl/illumination.cl, "Light transport"): at view depth z the
    // rays of consecutive steps are z * advance apart along the scan direction, and the light
    // closes that gap at the speed of its lateral component along it, so it crosses
    // z * advance / <scan, lateral> of light path between them; rate is the inverse,
    // <scan, lateral> / advance, which is 0 for a light along the axis and never infinite. The
    // kernels compare z * |<L, w>| with dz * rate to choose between the previous ray and the
    // ray's own upstream sample, so no quantity divides by the projection.
    const glm::dvec3 majorStep = (g.majorIsX ? plane.pixelDx : plane.pixelDy) * double(g.majorSign);
    // The mean advance along the scan direction per step, the same for every step: the
    // Bresenham steps alternate between axis and diagonal, and their individual lengths would
    // make the read depth alternate with them (visible stripes at the Bresenham period).
    const glm::dvec3 sweepWorld = plane.pixelDx * g.sweep.x + plane.pixelDy * g.sweep.y;
    const double advance = glm::length(majorStep) / std::abs(g.majorIsX ? g.sweep.x : g.sweep.y);
    const double along = g.aligned ? 0.0 : std::max(0.0, glm::dot(glm::normalize(sweepWorld), lateral));
    g.rate.assign(size_t(g.majorSize), along / advance);
    return g;
}

}  // namespace illumination_detail

}  // namespace tierflow
