#pragma once
// A scalar volume on a regular grid, following VTK's image-data convention: the sample with
// index (i, j, k) sits at world position origin + (i, j, k) * spacing, x varying fastest.

#include <glm/glm.hpp>

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace tierflow {

enum class ScalarType { UInt8, Int8, UInt16, Int16, UInt32, Int32, Float32, Float64 };
std::string to_string(ScalarType type);
size_t scalarBytes(ScalarType type);

struct Volume {
    std::array<int, 3> dims{0, 0, 0};
    glm::dvec3 spacing{1.0};
    glm::dvec3 origin{0.0};
    /// Samples converted to float, x fastest then y then z; NaN is kept as NaN.
    std::vector<float> values;
    /// The type the file stored, for statistics and for choosing transfer-function ranges.
    ScalarType storedType = ScalarType::Float32;
    /// Where it came from, for error messages ("brainsmall.den", "procedural:sphere").
    std::string source;

    size_t voxelCount() const { return size_t(dims[0]) * size_t(dims[1]) * size_t(dims[2]); }
    float at(int x, int y, int z) const { return values[(size_t(z) * dims[1] + y) * dims[0] + x]; }
    glm::dvec3 worldMin() const { return origin; }
    glm::dvec3 worldMax() const { return origin + glm::dvec3(dims[0] - 1, dims[1] - 1, dims[2] - 1) * spacing; }
    /// Smallest and largest finite value; {0, 0} when none is finite.
    std::array<float, 2> range() const;
};

/// Procedural volumes for tests and demos.
/// Marschner-Lobb (1994) on [-1,1]^3 sampled at n^3 points, fM = 6, alpha = 0.25, values in [0,1].
Volume marschnerLobb(int n);
/// A volume of `dims` with `inside` within the ball (centre, radius in world units) and `outside` elsewhere;
/// spacing and origin as given.
Volume sphereVolume(std::array<int, 3> dims, glm::dvec3 spacing, glm::dvec3 origin, glm::dvec3 centre, double radius,
                    float inside, float outside);
/// A constant volume: every sample `value`.
Volume constantVolume(std::array<int, 3> dims, glm::dvec3 spacing, glm::dvec3 origin, float value);
/// An axis-aligned box of `inside` in world coordinates [boxMin, boxMax], `outside` elsewhere.
Volume boxVolume(std::array<int, 3> dims, glm::dvec3 spacing, glm::dvec3 origin, glm::dvec3 boxMin, glm::dvec3 boxMax,
                 float inside, float outside);

}  // namespace tierflow
