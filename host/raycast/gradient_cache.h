#pragma once
// Internal: gradients computed once per volume (RaycastSettings::gradients = Cached), which
// cl/raycast.cl's rc_surface_normal interpolates instead of taking six trilinear samples.
//
// The per-sample gradient is the central difference of the interpolated field one voxel either
// side. Trilinear interpolation is linear in the voxel values and a shift by one voxel shifts the
// grid, so that difference equals the trilinear interpolation of the voxels' own central
// differences (with the same clamp to the edge: a missing neighbour is the edge voxel), and it
// reads the same voxels: the cache changes the arithmetic's rounding and the storage's
// quantisation, not the model. Each voxel keeps its difference per axis in 16 bits against the
// volume's largest magnitude on that axis (8 bytes a voxel with the flag); a voxel whose
// difference touches a NaN is flagged, and a sample interpolating a flagged voxel has no normal,
// as a NaN per-sample gradient has none.

#include <CL/cl.h>
#include <glm/glm.hpp>

#include <vector>

#include "host/core/volume.h"

namespace tierflow::raycast_detail {

struct GradientCache {
    std::vector<cl_short4> voxels;  ///< per voxel, x fastest: (dx, dy, dz) / scale * 32767, w = 1 when missing
    glm::vec3 scale{0.0f};          ///< per axis: world gradient of a stored 32767
};

/// Central differences over the world distance (spacing), per voxel.
GradientCache computeGradientCache(const Volume &volume);

}  // namespace tierflow::raycast_detail
