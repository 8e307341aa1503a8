#include "host/core/camera.h"

#include "host/core/input_error.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>
#include <string>

namespace tierflow {

namespace {

std::string format(glm::dvec3 v) {
    std::ostringstream text;
    text << '[' << v.x << ", " << v.y << ", " << v.z << ']';
    return text.str();
}

bool isFinite(glm::dvec3 v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

}  // namespace

ViewPlane makeViewPlane(const Camera &camera, int width, int height) {
    if (!isFinite(camera.eye) || !isFinite(camera.target) || !isFinite(camera.up))
        throw InputError("camera: eye, target and up must be finite");
    if (width <= 0 || height <= 0)
        throw InputError("camera: image size " + std::to_string(width) + "x" + std::to_string(height) +
                         " is not positive");
    if (!(camera.fovYDegrees > 0.0 && camera.fovYDegrees < 180.0))
        throw InputError("camera.fov_y: " + std::to_string(camera.fovYDegrees) + " degrees is not in (0, 180)");

    const glm::dvec3 view = camera.target - camera.eye;
    const double viewLength = glm::length(view);
    if (!(viewLength > 0.0))
        throw InputError("camera.eye equals camera.target " + format(camera.target));
    // Finite coordinates can still be too far apart for a double (an eye at 1e308): the view
    // direction would divide to zero and look like an up vector parallel to it.
    if (!std::isfinite(viewLength))
        throw InputError("camera: the distance from camera.eye " + format(camera.eye) + " to camera.target " +
                         format(camera.target) + " overflows a double");
    const double upLength = glm::length(camera.up);
    if (!(upLength > 0.0))
        throw InputError("camera.up is zero");

    const glm::dvec3 forward = view / viewLength;
    // Only the up vector's direction matters, so a huge one is scaled down first rather than
    // refused (its length overflowing is no fault of the scene); a normal one is used as given.
    const double upScale = std::max({std::abs(camera.up.x), std::abs(camera.up.y), std::abs(camera.up.z)});
    const glm::dvec3 upDirection =
        std::isfinite(upLength) ? camera.up / upLength : glm::normalize(camera.up / upScale);
    const glm::dvec3 side = glm::cross(forward, upDirection);
    // Both factors are unit vectors, so |side| is the sine of their angle; below ~1e-9 the
    // right vector would be mostly rounding noise and the image would spin arbitrarily.
    if (glm::length(side) < 1e-9)
        throw InputError("camera.up " + format(camera.up) + " is parallel to the view direction " + format(forward));

    ViewPlane plane;
    plane.eye = camera.eye;
    plane.forward = forward;
    plane.right = glm::normalize(side);
    plane.up = glm::cross(plane.right, forward);  // unit: right and forward are orthonormal

    const double halfHeight = std::tan(camera.fovYDegrees * std::numbers::pi / 360.0);
    const double halfWidth = halfHeight * double(width) / double(height);
    plane.pixelDx = plane.right * (2.0 * halfWidth / double(width));
    plane.pixelDy = -plane.up * (2.0 * halfHeight / double(height));
    plane.topLeft = camera.eye + forward - plane.right * halfWidth + plane.up * halfHeight;
    return plane;
}

bool intersectBox(glm::dvec3 origin, glm::dvec3 direction, glm::dvec3 boxMin, glm::dvec3 boxMax, double &tNear,
                  double &tFar) {
    if (!isFinite(origin) || !isFinite(direction) || !isFinite(boxMin) || !isFinite(boxMax))
        return false;
    if (direction == glm::dvec3(0.0))
        return false;  // not a ray

    double entry = -std::numeric_limits<double>::infinity();
    double exit = std::numeric_limits<double>::infinity();
    for (int axis = 0; axis < 3; ++axis) {
        if (direction[axis] == 0.0) {
            // Parallel to this slab: the multiply-by-reciprocal form would compute 0 * inf = NaN
            // for an origin on a face. Inside (faces included, so grazing rays hit) or never.
            if (origin[axis] < boxMin[axis] || origin[axis] > boxMax[axis])
                return false;
            continue;
        }
        // Dividing rather than multiplying by 1/d keeps denormal components exact: (0)/d is 0
        // even where 1/d overflows to infinity.
        double t0 = (boxMin[axis] - origin[axis]) / direction[axis];
        double t1 = (boxMax[axis] - origin[axis]) / direction[axis];
        if (t0 > t1)
            std::swap(t0, t1);
        entry = std::max(entry, t0);
        exit = std::min(exit, t1);
    }
    // An infinite entry comes from a near-zero component whose slab is at infinite distance.
    if (entry > exit || exit < 0.0 || entry == std::numeric_limits<double>::infinity())
        return false;
    tNear = std::max(entry, 0.0);
    tFar = exit;
    return true;
}

}  // namespace tierflow
