#pragma once
// An unstructured tetrahedral mesh with one scalar per point, its readers (VTK .vtu and legacy
// .vtk unstructured grids) and procedural generators for tests and benchmarks.
//
// Hexahedra and wedges are split on load. Each quadrilateral face is cut along the diagonal
// through its vertex of smallest global index, so two cells sharing a face cut it the same way
// (the split is conforming), and every face triangle is joined to a new point at the cell's
// centroid whose scalar is the mean of the cell's vertex scalars (for a trilinear hexahedron that
// is exactly its value at the centre). A hexahedron gives 12 tetrahedra, a wedge 8.

#include <glm/glm.hpp>

#include <array>
#include <cstdint>
#include <filesystem>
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

/// By extension: .vtu (vtkXMLUnstructuredGridReader) or .vtk (vtkUnstructuredGridReader).
/// `scalarName` empty takes the active point scalars, else the first point array with one
/// component. Tetrahedra, hexahedra, voxels and wedges are accepted; other cell types, missing
/// scalars, corrupt or truncated files are an InputError naming the file.
TetraMesh readTetraMesh(const std::filesystem::path &file, const std::string &scalarName = "");
/// Writes a tetrahedral .vtu (binary, uncompressed) or legacy .vtk; for tests and data scripts.
void writeTetraMesh(const TetraMesh &mesh, const std::filesystem::path &file, const std::string &scalarName = "scalar");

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
