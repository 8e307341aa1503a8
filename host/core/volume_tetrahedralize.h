#pragma once
// A regular volume as a tetrahedral mesh: every voxel cell (the cube between 2 x 2 x 2 samples)
// becomes 6 tetrahedra around its main diagonal (the Kuhn split of makeBoxMesh, conforming), the
// points being the samples themselves. The mesh's piecewise-linear scalar agrees with the
// volume's trilinear interpolation at the samples and along the cube edges; inside a cube the
// two differ by the trilinear cross terms (zero for fields linear per axis).

#include <limits>

#include "host/core/tetra_mesh.h"
#include "host/core/volume.h"

namespace tierflow {

struct TetrahedralizeOptions {
    /// Take every `stride`-th sample along each axis (the last sample is always kept), so a
    /// stride of 2 gives about an eighth of the cells.
    int stride = 1;
    /// Cubes whose eight corner samples are all below this are dropped (empty space around a
    /// scan); the default keeps every cube.
    double minValue = -std::numeric_limits<double>::infinity();
    /// If not 0: at most this many tetrahedra, keeping the cubes of largest corner maximum (the
    /// minimum value is raised to the cut; cubes tied at the cut are all dropped, so fewer may
    /// remain). For data scripts that want "about N cells" of a scan.
    size_t maxCells = 0;
};

/// InputError (naming the volume's source) for a stride below 1, a volume with fewer than two
/// samples along an axis after striding, NaN samples in a kept cube, no cube left, or more than
/// 2^32 - 1 points.
TetraMesh tetrahedralizeVolume(const Volume &volume, const TetrahedralizeOptions &options = {});

}  // namespace tierflow
