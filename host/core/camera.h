#pragma once
// A pinhole camera: eye, target, up and vertical field of view. Rays follow thesis equations
// 3.1 and 3.2: the view plane sits at distance one from the eye, and the ray through pixel
// centre (x + 0.5, y + 0.5) has direction normalize(pixel - eye). Row 0 is the top of the image.

#include <glm/glm.hpp>

namespace tierflow {

struct Camera {
    glm::dvec3 eye{0.0, 0.0, 3.0};
    glm::dvec3 target{0.0};
    glm::dvec3 up{0.0, 1.0, 0.0};
    double fovYDegrees = 30.0;
};

/// The view plane of a camera for an image size, as the kernels consume it.
struct ViewPlane {
    glm::dvec3 eye;
    glm::dvec3 forward;   ///< unit view direction
    glm::dvec3 right;     ///< unit, image x
    glm::dvec3 up;        ///< unit, image -y (towards row 0)
    glm::dvec3 topLeft;   ///< view-plane position of the top-left image corner (distance 1 from eye)
    glm::dvec3 pixelDx;   ///< view-plane step of one pixel to the right
    glm::dvec3 pixelDy;   ///< view-plane step of one pixel down

    glm::dvec3 rayDirection(double px, double py) const {
        return glm::normalize(topLeft + pixelDx * px + pixelDy * py - eye);
    }
};

/// Throws InputError when eye == target, up is parallel to the view direction, fov not in (0,180),
/// or the image size is not positive.
ViewPlane makeViewPlane(const Camera &camera, int width, int height);

/// Ray-box intersection (slab method) in double precision: entry and exit distances along the ray,
/// clamped to tNear >= 0 so a camera inside the box starts at the eye. Returns false when missed.
bool intersectBox(glm::dvec3 origin, glm::dvec3 direction, glm::dvec3 boxMin, glm::dvec3 boxMax, double &tNear,
                  double &tFar);

}  // namespace tierflow
