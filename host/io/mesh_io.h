#pragma once
// Tetrahedral mesh files: VTK .vtu and legacy .vtk unstructured grids, read and written.
//
// Hexahedra and wedges are split on load. Each quadrilateral face is cut along the diagonal
// through its vertex of smallest global index, so two cells sharing a face cut it the same way
// (the split is conforming), and every face triangle is joined to a new point at the cell's
// centroid whose scalar is the mean of the cell's vertex scalars (for a trilinear hexahedron that
// is exactly its value at the centre). A hexahedron gives 12 tetrahedra, a wedge 8.

#include "host/core/tetra_mesh.h"

#include <filesystem>
#include <string>
#include <vector>

namespace tierflow {

/// By extension: .vtu (vtkXMLUnstructuredGridReader), .vtk (vtkUnstructuredGridReader) or .pvtu.
/// `scalarName` empty takes the active point scalars, else the first point array with one
/// component. Tetrahedra, hexahedra, voxels and wedges are accepted; other cell types, missing
/// scalars, corrupt or truncated files are an InputError naming the file.
/// A .pvtu (VTK's partitioned grid) is its pieces read in order and concatenated.
TetraMesh readTetraMesh(const std::filesystem::path &file, const std::string &scalarName = "");
/// The piece files a .pvtu names (its Piece elements' Source), in order, resolved against the
/// .pvtu's folder. InputError naming the file for XML that is not a PUnstructuredGrid or no pieces.
std::vector<std::filesystem::path> readPvtuPieces(const std::filesystem::path &file);
/// Meshes appended in order (points, scalars; cells with their point indices shifted).
TetraMesh concatenateMeshes(const std::vector<TetraMesh> &pieces, std::string source);
/// Writes a tetrahedral .vtu (binary, uncompressed) or legacy .vtk; for tests and data scripts.
void writeTetraMesh(const TetraMesh &mesh, const std::filesystem::path &file, const std::string &scalarName = "scalar");

}  // namespace tierflow
