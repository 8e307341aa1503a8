#pragma once
// Internal to the ray caster: what its host side (raycaster.cpp) and its double-precision
// reference (raycast_reference.cpp) must derive in exactly one way, so that kernel and
// reference evaluate the same discrete sum.

#include <glm/glm.hpp>

#include <array>
#include <vector>

#include "host/raycast/raycaster.h"

namespace tierflow::raycast_detail {

/// Transfer-function table size. The table spans the volume's finite value range, where every
/// interpolated sample lies, so no entry is wasted on scalars the data never reaches; 1024
/// entries keep the piecewise-linear error far below the 8-bit display resolution.
constexpr int kTableEntries = 1024;

/// The world box rays are clipped to; an axis with a single voxel layer is one voxel thick.
std::array<glm::dvec3, 2> clippingBox(const Volume &volume);
/// World distance between samples: stepVoxels in units of the smallest spacing.
double sampleStep(const Volume &volume, double stepVoxels);
/// The baked table and the scalar range [lo, hi] its entries span (inclusive ends).
std::vector<glm::vec4> bakeTable(const Volume &volume, const TransferFunction &transferFunction,
                                 std::array<double, 2> &range);
/// The table with each entry's opacity corrected for a step of `ratio` unit distances
/// (OpacityCorrection::Table), in double precision; colours unchanged.
std::vector<glm::vec4> correctTableOpacity(const std::vector<glm::vec4> &table, double ratio);
/// Entries per scalar unit for the linear lookup; 0 for an empty range.
double tableScale(const std::vector<glm::vec4> &table, const std::array<double, 2> &range);
/// Per light: unit direction towards the light and radiance; empty means the headlight.
std::vector<std::array<glm::dvec3, 2>> shadingLights(const RaycastSettings &settings);
glm::dvec4 premultiplied(glm::dvec4 straight);
/// j of pixel (x, y): its samples sit at tNear + (k + j) * step; 0.5 without jitter, else the
/// pixel's uniform of the jitter stream (cl/raycast.cl's rc_start_offset), exact in float.
double rayStartOffset(const RaycastSettings &settings, int x, int y);
/// Rejects settings the kernels cannot honour, naming the setting.
void validate(const RaycastSettings &settings);

/// The kernels' arithmetic in double precision, for the CPU references of the ray caster and of
/// global illumination: tf_sample_buffer (clamp to [0, dims - 1], trilinear, NaN propagates),
/// tf_lookup_table (linear between the same float entries) and tf_safe_normalize.
double sampleVolume(const Volume &volume, glm::dvec3 voxel);
glm::dvec4 lookupTable(const std::vector<glm::vec4> &table, double lo, double scale, double s);
glm::dvec3 safeNormalize(glm::dvec3 v);
/// One Blinn-Phong term (diffuse and specular) of a light of `radiance` arriving from `toLight`.
glm::dvec3 blinnPhong(const Shading &shading, glm::dvec3 normal, glm::dvec3 toLight, glm::dvec3 toViewer,
                      glm::dvec3 color, glm::dvec3 radiance);
/// rc_shade's normal: central differences one voxel either side over the world distance, against
/// the gradient, flipped towards the viewer; false when the gradient is zero or not finite.
bool surfaceNormal(const Volume &volume, glm::dvec3 v, glm::dvec3 toViewer, glm::dvec3 &normal);

}  // namespace tierflow::raycast_detail
