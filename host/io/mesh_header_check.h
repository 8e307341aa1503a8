#pragma once
// Internal to mesh_io.cpp: what a legacy .vtk unstructured grid claims, checked against the file
// before vtkUnstructuredGridReader sees it. That reader trusts its counts: "CELLS n size" whose
// cell list holds more than `size` numbers overruns the array it allocated for `size` (a heap
// corruption, issue 14), and a 185-byte file claiming 1e8 cells makes it allocate gigabytes first.
//
// Checked, in ASCII and binary files, legacy (CELLS n size) and 5.x (OFFSETS, CONNECTIVITY) cell
// layouts: every section's count against the bytes left in the file, the cell list walked to
// its end (each cell's point count within `size`, the list ending exactly there, point indices
// within POINTS), CELL_TYPES and POINT_DATA against the counts before them. Sections after
// POINT_DATA / CELL_DATA are left to VTK, which reads them with bounds.

#include <filesystem>

namespace tierflow::mesh_detail {

/// Throws InputError naming the file and the section on the first inconsistency.
void checkLegacyUnstructuredGrid(const std::filesystem::path &file);


}  // namespace tierflow::mesh_detail
