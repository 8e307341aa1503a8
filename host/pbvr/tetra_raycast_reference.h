#pragma once
// A double-precision CPU ray caster for tetrahedral meshes: the emission-absorption integral
// that PBVR's calibrated density converges to, for small meshes (tests and the accuracy
// benchmark).
//
// Each ray is clipped against every tetrahedron whose screen bounding box holds it (cells with a
// vertex at or behind the eye plane are tested against every ray): the barycentric coordinates
// of o + t d are affine in t, so the ray's segment in the cell is where all four are >= 0, and
// the scalar (post-classification) or the classified colour and opacity (pre-classification)
// are linear along it. Cells of zero volume are skipped; inverted cells work like upright ones.
// Segments are composited front to back in order of entry, each split into sub-steps of at most
// `maxStep` world units evaluated at their midpoints with the ray caster's conventions
// (host/raycast/raycast_reference.cpp): colour and opacity from the transfer function evaluated in
// double (TransferFunction::evaluate, no table), step opacity 1 - (1 - alpha)^(dt / unit),
// accumulated += (1 - accumulated.a) * alpha_step * (rgb, 1), background under the rest. No
// shading and no early termination. The midpoint rule converges as maxStep^2.

#include "host/core/image.h"
#include "host/pbvr/pbvr.h"
#include "host/core/tetra_mesh.h"
#include "host/core/transfer_function.h"

namespace tierflow {

struct TetraRaycastSettings {
    Camera camera;
    int width = 32, height = 32;
    glm::dvec4 background{0.0};  ///< straight RGBA
    /// Sub-step length in world units; 0 takes 1/1000 of the mesh's bounding-box diagonal.
    double maxStep = 0.0;
    /// n x n rays per pixel at the centres of an n x n grid over the pixel, averaged: with n = l
    /// the rays sit at the centres of PBVR's subpixels; 1 is the ray through the pixel centre.
    int raysPerPixelAxis = 1;
    /// Post or Pre; Late has no ray-casting counterpart (it classifies after superimposition).
    PbvrClassification classification = PbvrClassification::Post;

    /// The camera, image, background and classification of a PBVR render.
    static TetraRaycastSettings fromPbvr(const PbvrSettings &settings);
};

/// The premultiplied image. InputError for Late classification, a non-positive size, step or
/// rays per pixel, or an invalid mesh.
RgbaImage renderTetraRaycastReference(const TetraMesh &mesh, const TransferFunction &transferFunction,
                                      const TetraRaycastSettings &settings);

}  // namespace tierflow
