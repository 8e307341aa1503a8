#include "host/core/input_error.h"
#include "host/core/procedural_volume.h"
#include "host/core/volume.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

namespace tierflow {

namespace {

// Shared by every generator so that "dims >= 1, at most 2^31 voxels, spacing finite and > 0"
// means the same thing here as in the file readers.
void checkGrid(const std::string &source, std::array<int, 3> dims, glm::dvec3 spacing, glm::dvec3 origin) {
    for (int axis = 0; axis < 3; ++axis) {
        if (dims[axis] < 1)
            throw InputError(source + ": dimension " + std::to_string(axis) + " is " + std::to_string(dims[axis]) +
                             ", must be >= 1");
        if (!std::isfinite(spacing[axis]) || spacing[axis] <= 0.0)
            throw InputError(source + ": spacing " + std::to_string(axis) + " is " + std::to_string(spacing[axis]) +
                             ", must be finite and > 0");
        if (!std::isfinite(origin[axis]))
            throw InputError(source + ": origin " + std::to_string(axis) + " is not finite");
    }
    const double voxels = double(dims[0]) * double(dims[1]) * double(dims[2]);
    if (voxels > double(1ull << 31))
        throw InputError(source + ": " + std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" +
                         std::to_string(dims[2]) + " exceeds the limit of 2^31 voxels");
}

Volume emptyGrid(const std::string &source, std::array<int, 3> dims, glm::dvec3 spacing, glm::dvec3 origin) {
    checkGrid(source, dims, spacing, origin);
    Volume volume;
    volume.dims = dims;
    volume.spacing = spacing;
    volume.origin = origin;
    volume.storedType = ScalarType::Float32;
    volume.source = source;
    volume.values.resize(volume.voxelCount());
    return volume;
}

// Fills every sample from its world position, x fastest, matching Volume::at.
template <typename Function> void fillFromWorld(Volume &volume, Function valueAt) {
    size_t index = 0;
    for (int z = 0; z < volume.dims[2]; ++z)
        for (int y = 0; y < volume.dims[1]; ++y)
            for (int x = 0; x < volume.dims[0]; ++x)
                volume.values[index++] = valueAt(volume.origin + glm::dvec3(x, y, z) * volume.spacing);
}

}  // namespace

Volume marschnerLobb(int n) {
    const std::string source = "procedural:marschner-lobb";
    // Two points are the fewest that span [-1,1]; the spacing 2/(n-1) is undefined below that.
    if (n < 2) throw InputError(source + ": n is " + std::to_string(n) + ", must be >= 2");
    Volume volume = emptyGrid(source, {n, n, n}, glm::dvec3(2.0 / (n - 1)), glm::dvec3(-1.0));
    constexpr double pi = std::numbers::pi;
    constexpr double modulationFrequency = 6.0;  // fM in the paper
    constexpr double alpha = 0.25;
    fillFromWorld(volume, [&](glm::dvec3 p) {
        const double r = std::sqrt(p.x * p.x + p.y * p.y);
        const double radial = std::cos(2.0 * pi * modulationFrequency * std::cos(pi * r / 2.0));
        return float((1.0 - std::sin(pi * p.z / 2.0) + alpha * (1.0 + radial)) / (2.0 * (1.0 + alpha)));
    });
    return volume;
}

Volume sphereVolume(std::array<int, 3> dims, glm::dvec3 spacing, glm::dvec3 origin, glm::dvec3 centre, double radius,
                    float inside, float outside) {
    const std::string source = "procedural:sphere";
    if (!std::isfinite(radius) || radius < 0.0)
        throw InputError(source + ": radius is " + std::to_string(radius) + ", must be finite and >= 0");
    Volume volume = emptyGrid(source, dims, spacing, origin);
    // Squared distances avoid a sqrt per sample and compare identically.
    const double radiusSquared = radius * radius;
    fillFromWorld(volume, [&](glm::dvec3 p) {
        const glm::dvec3 d = p - centre;
        return glm::dot(d, d) <= radiusSquared ? inside : outside;
    });
    return volume;
}

Volume constantVolume(std::array<int, 3> dims, glm::dvec3 spacing, glm::dvec3 origin, float value) {
    Volume volume = emptyGrid("procedural:constant", dims, spacing, origin);
    std::fill(volume.values.begin(), volume.values.end(), value);
    return volume;
}

Volume boxVolume(std::array<int, 3> dims, glm::dvec3 spacing, glm::dvec3 origin, glm::dvec3 boxMin, glm::dvec3 boxMax,
                 float inside, float outside) {
    const std::string source = "procedural:box";
    for (int axis = 0; axis < 3; ++axis)
        if (!(boxMin[axis] <= boxMax[axis]))
            throw InputError(source + ": box minimum exceeds maximum (or is NaN) on axis " + std::to_string(axis));
    Volume volume = emptyGrid(source, dims, spacing, origin);
    fillFromWorld(volume, [&](glm::dvec3 p) {
        const bool within = glm::all(glm::greaterThanEqual(p, boxMin)) && glm::all(glm::lessThanEqual(p, boxMax));
        return within ? inside : outside;
    });
    return volume;
}

Volume dragonStandIn(int n) {
    const std::string source = "procedural:dragon-stand-in";
    if (n < 8 || n > 1024) throw InputError(source + ": n is " + std::to_string(n) + ", must be in [8, 1024]");
    Volume volume = emptyGrid(source, {n, n, n}, glm::dvec3(2.0 / (n - 1)), glm::dvec3(-1.0));
    constexpr double pi = std::numbers::pi;
    // The body: one and a half turns of a rising, swaying coil; its radius tapers towards the
    // tail and carries a spiked ridge (12 spikes per turn) on the outside of the coil, whose
    // loops and spikes shadow the body below them, as the dragon's jagged back does.
    constexpr int curveSamples = 240;
    std::vector<glm::dvec3> centre(curveSamples);
    std::vector<double> radius(curveSamples);
    for (int i = 0; i < curveSamples; ++i) {
        const double t = double(i) / double(curveSamples - 1);  // 0 tail, 1 neck
        const double angle = 3.0 * pi * t;
        centre[size_t(i)] = glm::dvec3(0.6 * std::cos(angle), -0.55 + 0.9 * t + 0.1 * std::sin(4.0 * angle),
                                       0.45 * std::sin(angle));
        radius[size_t(i)] = 0.05 + 0.11 * t;
    }
    const glm::dvec3 head = centre.back() + glm::dvec3(0.0, 0.22, 0.05);
    fillFromWorld(volume, [&](glm::dvec3 p) {
        double best = 0.0;
        for (int i = 0; i < curveSamples; ++i) {
            const glm::dvec3 offset = p - centre[size_t(i)];
            const double distance = glm::length(offset);
            const double angle = 3.0 * pi * double(i) / double(curveSamples - 1);
            // Spikes on the upper outside of the coil: the radius grows where the offset points up and out.
            const glm::dvec3 outward = glm::normalize(glm::dvec3(std::cos(angle), 1.2, std::sin(angle)));
            const double facing = distance > 0.0 ? std::max(0.0, glm::dot(offset / distance, outward)) : 0.0;
            const double spike = 1.0 + 0.9 * std::pow(facing, 6.0) * std::pow(std::abs(std::sin(12.0 * angle)), 3.0);
            best = std::max(best, 1.0 - distance / (radius[size_t(i)] * spike));
        }
        best = std::max(best, 1.0 - glm::length((p - head) / glm::dvec3(0.22, 0.14, 0.16)));
        return float(std::clamp(best, 0.0, 1.0));
    });
    return volume;
}

}  // namespace tierflow
