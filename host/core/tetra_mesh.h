#pragma once
// An unstructured tetrahedral mesh with one scalar per point, its checks, and procedural
// generators for tests and benchmarks. Its files (.vtu, legacy .vtk) are host/io/mesh_io.h.

#include <glm/glm.hpp>

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace tierflow {

struct TetraMesh {
    std::vector<glm::dvec3> points;
    std::vector<float> scalars;                     ///< one per point
    std::vector<std::array<uint32_t, 4>> cells;     ///< point indices, either orientation
    std::string source;                             ///< file name or generator, for messages

    size_t cellCount() const { return cells.size(); }
    /// |det(v1 - v0, v2 - v0, v3 - v0)| / 6: inverted cells count like upright ones.
    double cellVolume(size_t cell) const;
    double totalVolume() const;
    std::array<glm::dvec3, 2> bounds() const;
    /// Throws InputError (naming `source`) for no cells, out-of-range indices, a scalar count
    /// that differs from the point count, non-finite points or scalars, or zero total volume.
    void validate() const;
};

/// The box [lo, hi] as nx x ny x nz cubes, each split into 6 tetrahedra around its main
/// diagonal (the Kuhn split, conforming), scalar field(x) at each grid point.
TetraMesh makeBoxMesh(glm::ivec3 cellsPerAxis, glm::dvec3 lo, glm::dvec3 hi,
                      const std::function<double(glm::dvec3)> &field);
/// The same split over a tensor grid whose spacing grows geometrically from the corner `lo`
/// along every axis, so that the largest cell is `volumeRatio` times the smallest (thesis 6.3.3
/// uses a graded ablation grid with cells differing 1000:1). `field` as above.
TetraMesh makeGradedMesh(glm::ivec3 cellsPerAxis, glm::dvec3 lo, glm::dvec3 hi, double volumeRatio,
                         const std::function<double(glm::dvec3)> &field);

}  // namespace tierflow
