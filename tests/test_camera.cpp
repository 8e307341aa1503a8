// The pinhole camera's view plane and the ray-box intersection that starts every ray.

#include "host/core/camera.h"
#include "host/core/input_error.h"

#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <numbers>

using namespace tierflow;

namespace {

constexpr double degrees = std::numbers::pi / 180.0;

double angleBetween(glm::dvec3 a, glm::dvec3 b) {
    // atan2 of |a x b| and a.b stays accurate for small angles, where acos(dot) does not.
    return std::atan2(glm::length(glm::cross(a, b)), glm::dot(a, b));
}

void checkNear(glm::dvec3 actual, glm::dvec3 expected, double tolerance = 1e-12) {
    CAPTURE(actual.x);
    CAPTURE(actual.y);
    CAPTURE(actual.z);
    CHECK(glm::length(actual - expected) <= tolerance);
}

const glm::dvec3 unitMin(0.0), unitMax(1.0);

}  // namespace

TEST_CASE("the image centre looks along the view direction" * doctest::timeout(30)) {
    const Camera camera{glm::dvec3(1.0, 2.0, 5.0), glm::dvec3(0.5, -1.0, 0.0), glm::dvec3(0.0, 1.0, 0.0), 45.0};
    for (auto [width, height] : {std::pair{64, 64}, std::pair{65, 33}, std::pair{1, 1}, std::pair{640, 480}}) {
        CAPTURE(width);
        CAPTURE(height);
        const ViewPlane plane = makeViewPlane(camera, width, height);
        const glm::dvec3 forward = glm::normalize(camera.target - camera.eye);
        checkNear(plane.forward, forward);
        checkNear(plane.rayDirection(width / 2.0, height / 2.0), forward);
        // The view plane sits at distance one from the eye.
        const glm::dvec3 centre = plane.topLeft + plane.pixelDx * (width / 2.0) + plane.pixelDy * (height / 2.0);
        checkNear(centre, camera.eye + forward);
    }
}

TEST_CASE("the basis is orthonormal, right-handed, and row 0 is at the top" * doctest::timeout(30)) {
    const Camera camera{glm::dvec3(0.0, 0.0, 3.0), glm::dvec3(0.0), glm::dvec3(0.0, 2.0, 0.5), 30.0};
    const ViewPlane plane = makeViewPlane(camera, 32, 16);
    CHECK(glm::length(plane.right) == doctest::Approx(1.0));
    CHECK(glm::length(plane.up) == doctest::Approx(1.0));
    CHECK(glm::dot(plane.right, plane.forward) == doctest::Approx(0.0));
    CHECK(glm::dot(plane.up, plane.forward) == doctest::Approx(0.0));
    CHECK(glm::dot(plane.right, plane.up) == doctest::Approx(0.0));
    // Looking down -z with y up, image x is +x and image up is +y (up is orthogonalised).
    checkNear(plane.right, glm::dvec3(1.0, 0.0, 0.0));
    checkNear(plane.up, glm::dvec3(0.0, 1.0, 0.0));
    // Row 0 is the top: its rays lean along up; pixel steps go right and down.
    CHECK(glm::dot(plane.rayDirection(16.0, 0.5), plane.up) > 0.0);
    CHECK(glm::dot(plane.rayDirection(16.0, 15.5), plane.up) < 0.0);
    CHECK(glm::dot(plane.rayDirection(0.5, 8.0), plane.right) < 0.0);
    CHECK(glm::dot(plane.pixelDy, plane.up) < 0.0);
    CHECK(glm::dot(plane.pixelDx, plane.right) > 0.0);
    // Square pixels.
    CHECK(glm::length(plane.pixelDx) == doctest::Approx(glm::length(plane.pixelDy)));
}

TEST_CASE("edge rays match the vertical field of view and the aspect ratio" * doctest::timeout(30)) {
    const double fovY = 50.0;
    const int width = 300, height = 200;
    const Camera camera{glm::dvec3(4.0, -3.0, 2.0), glm::dvec3(1.0, 1.0, 1.0), glm::dvec3(0.0, 0.0, 1.0), fovY};
    const ViewPlane plane = makeViewPlane(camera, width, height);
    const double halfHeight = std::tan(fovY / 2.0 * degrees);
    const double halfWidth = halfHeight * width / height;

    // The top and bottom edges (not pixel centres) are fov/2 away from the view direction.
    CHECK(angleBetween(plane.rayDirection(width / 2.0, 0.0), plane.forward) == doctest::Approx(fovY / 2 * degrees));
    CHECK(angleBetween(plane.rayDirection(width / 2.0, height), plane.forward) ==
          doctest::Approx(fovY / 2 * degrees));
    // Horizontal: atan(aspect * tan(fov/2)).
    CHECK(angleBetween(plane.rayDirection(0.0, height / 2.0), plane.forward) ==
          doctest::Approx(std::atan(halfWidth)));
    // The corner: atan(sqrt(w^2 + h^2)) on a plane at distance one.
    CHECK(angleBetween(plane.rayDirection(0.0, 0.0), plane.forward) ==
          doctest::Approx(std::atan(std::hypot(halfWidth, halfHeight))));
    // Pixel centres: the first one is half a pixel in from the corner.
    const glm::dvec3 firstCentre = plane.topLeft + 0.5 * plane.pixelDx + 0.5 * plane.pixelDy;
    checkNear(glm::normalize(firstCentre - plane.eye), plane.rayDirection(0.5, 0.5));
    CHECK(glm::length(plane.pixelDy) == doctest::Approx(2.0 * halfHeight / height));
}

TEST_CASE("degenerate cameras are InputErrors" * doctest::timeout(30)) {
    const Camera good;
    CHECK_NOTHROW(makeViewPlane(good, 8, 8));

    Camera sameEyeAndTarget = good;
    sameEyeAndTarget.target = sameEyeAndTarget.eye;
    CHECK_THROWS_WITH_AS(makeViewPlane(sameEyeAndTarget, 8, 8), doctest::Contains("camera.eye"), InputError);

    Camera upAlongView = good;
    upAlongView.up = glm::dvec3(0.0, 0.0, -2.0);
    CHECK_THROWS_WITH_AS(makeViewPlane(upAlongView, 8, 8), doctest::Contains("camera.up"), InputError);
    upAlongView.up = glm::dvec3(0.0, 0.0, 1.0);
    CHECK_THROWS_AS(makeViewPlane(upAlongView, 8, 8), InputError);

    Camera zeroUp = good;
    zeroUp.up = glm::dvec3(0.0);
    CHECK_THROWS_WITH_AS(makeViewPlane(zeroUp, 8, 8), doctest::Contains("camera.up"), InputError);

    for (double fov : {0.0, -10.0, 180.0, 270.0, std::numeric_limits<double>::quiet_NaN()}) {
        CAPTURE(fov);
        Camera badFov = good;
        badFov.fovYDegrees = fov;
        CHECK_THROWS_WITH_AS(makeViewPlane(badFov, 8, 8), doctest::Contains("fov_y"), InputError);
    }

    Camera notFinite = good;
    notFinite.eye.x = std::numeric_limits<double>::infinity();
    CHECK_THROWS_AS(makeViewPlane(notFinite, 8, 8), InputError);

    CHECK_THROWS_AS(makeViewPlane(good, 0, 8), InputError);
    CHECK_THROWS_AS(makeViewPlane(good, 8, -1), InputError);

    // Issue 14, finding 10: an eye at 1e308 is finite, but its distance to the target is not;
    // that is the fault named, not camera.up.
    for (glm::dvec3 eye : {glm::dvec3(1e308, 0.0, 1e308), glm::dvec3(1e308, 1e308, 1e308)}) {
        Camera far = good;
        far.eye = eye;
        CHECK_THROWS_WITH_AS(makeViewPlane(far, 8, 8), doctest::Contains("overflows"), InputError);
        CHECK_THROWS_WITH_AS(makeViewPlane(far, 8, 8), doctest::Contains("camera.target"), InputError);
    }
    // A huge up vector only gives a direction: the same basis as a unit one.
    Camera hugeUp = good;
    hugeUp.up = glm::dvec3(0.0, 1e308, 1e308);
    Camera unitUp = good;
    unitUp.up = glm::dvec3(0.0, 1.0, 1.0);
    const ViewPlane huge = makeViewPlane(hugeUp, 8, 8), unit = makeViewPlane(unitUp, 8, 8);
    CHECK(glm::length(huge.up - unit.up) < 1e-12);
    CHECK(glm::length(huge.right - unit.right) < 1e-12);
}

TEST_CASE("intersectBox: ordinary hits and misses" * doctest::timeout(30)) {
    double tNear = -1.0, tFar = -1.0;
    SUBCASE("through the box along +x") {
        REQUIRE(intersectBox({-1.0, 0.5, 0.5}, {1.0, 0.0, 0.0}, unitMin, unitMax, tNear, tFar));
        CHECK(tNear == 1.0);
        CHECK(tFar == 2.0);
    }
    SUBCASE("along -x, with an unnormalised direction") {
        REQUIRE(intersectBox({3.0, 0.5, 0.5}, {-2.0, 0.0, 0.0}, unitMin, unitMax, tNear, tFar));
        CHECK(tNear == 1.0);
        CHECK(tFar == 1.5);
    }
    SUBCASE("diagonally") {
        const glm::dvec3 direction = glm::normalize(glm::dvec3(1.0));
        REQUIRE(intersectBox({-1.0, -1.0, -1.0}, direction, unitMin, unitMax, tNear, tFar));
        CHECK(tNear == doctest::Approx(std::sqrt(3.0)));
        CHECK(tFar == doctest::Approx(2.0 * std::sqrt(3.0)));
    }
    SUBCASE("a box behind the origin is missed") {
        CHECK_FALSE(intersectBox({2.0, 0.5, 0.5}, {1.0, 0.0, 0.0}, unitMin, unitMax, tNear, tFar));
    }
    SUBCASE("a ray passing beside the box is missed") {
        CHECK_FALSE(intersectBox({-1.0, 1.5, 0.5}, {1.0, 0.2, 0.0}, unitMin, unitMax, tNear, tFar));
        CHECK_FALSE(intersectBox({-1.0, -1.0, 0.5}, {1.0, -0.01, 0.0}, unitMin, unitMax, tNear, tFar));
    }
    SUBCASE("a ray that just misses a corner") {
        CHECK_FALSE(intersectBox({-1.0, 0.0, 0.5}, {1.0, 1.0001, 0.0}, unitMin, unitMax, tNear, tFar));
    }
}

TEST_CASE("intersectBox: direction components equal to zero" * doctest::timeout(30)) {
    double tNear = -1.0, tFar = -1.0;
    SUBCASE("axis-parallel inside the other slabs") {
        REQUIRE(intersectBox({0.25, 0.75, -2.0}, {0.0, 0.0, 1.0}, unitMin, unitMax, tNear, tFar));
        CHECK(tNear == 2.0);
        CHECK(tFar == 3.0);
        REQUIRE(intersectBox({0.25, 5.0, 0.75}, {0.0, -1.0, 0.0}, unitMin, unitMax, tNear, tFar));
        CHECK(tNear == 4.0);
        CHECK(tFar == 5.0);
    }
    SUBCASE("axis-parallel outside another slab misses") {
        CHECK_FALSE(intersectBox({1.5, 0.5, -2.0}, {0.0, 0.0, 1.0}, unitMin, unitMax, tNear, tFar));
        CHECK_FALSE(intersectBox({0.5, -0.001, -2.0}, {0.0, 0.0, 1.0}, unitMin, unitMax, tNear, tFar));
    }
    SUBCASE("grazing along a face: the origin lies in the face's plane") {
        // Here (boxMin - origin) is 0 and 1/direction is inf: the textbook slab code makes NaN.
        for (double x : {0.0, 1.0}) {
            CAPTURE(x);
            REQUIRE(intersectBox({x, -1.0, 0.5}, {0.0, 1.0, 0.0}, unitMin, unitMax, tNear, tFar));
            CHECK(tNear == 1.0);
            CHECK(tFar == 2.0);
        }
        // Along an edge, two components zero.
        REQUIRE(intersectBox({1.0, 1.0, 4.0}, {0.0, 0.0, -0.5}, unitMin, unitMax, tNear, tFar));
        CHECK(tNear == 6.0);
        CHECK(tFar == 8.0);
    }
    SUBCASE("touching a corner enters and leaves at once") {
        REQUIRE(intersectBox({-1.0, 0.0, 0.5}, {1.0, 1.0, 0.0}, unitMin, unitMax, tNear, tFar));
        CHECK(tNear == 1.0);
        CHECK(tFar == 1.0);
    }
    SUBCASE("denormal components do not turn into NaN") {
        const double tiny = std::numeric_limits<double>::denorm_min();
        REQUIRE(intersectBox({-1.0, 0.0, 0.5}, {1.0, tiny, 0.0}, unitMin, unitMax, tNear, tFar));
        CHECK(tNear == 1.0);
        CHECK(tFar == 2.0);
        CHECK_FALSE(intersectBox({-1.0, -0.5, 0.5}, {1.0, tiny, 0.0}, unitMin, unitMax, tNear, tFar));
    }
    SUBCASE("a flat box, one sample thick") {
        REQUIRE(intersectBox({0.5, 0.5, -1.0}, {0.0, 0.0, 1.0}, {0.0, 0.0, 0.0}, {1.0, 1.0, 0.0}, tNear, tFar));
        CHECK(tNear == 1.0);
        CHECK(tFar == 1.0);
    }
    SUBCASE("not rays at all") {
        CHECK_FALSE(intersectBox({0.5, 0.5, 0.5}, {0.0, 0.0, 0.0}, unitMin, unitMax, tNear, tFar));
        const double nan = std::numeric_limits<double>::quiet_NaN();
        CHECK_FALSE(intersectBox({0.5, 0.5, 0.5}, {nan, 1.0, 0.0}, unitMin, unitMax, tNear, tFar));
    }
}

TEST_CASE("intersectBox: a ray starting inside begins at the origin" * doctest::timeout(30)) {
    double tNear = -1.0, tFar = -1.0;
    REQUIRE(intersectBox({0.5, 0.5, 0.5}, {1.0, 0.0, 0.0}, unitMin, unitMax, tNear, tFar));
    CHECK(tNear == 0.0);
    CHECK(tFar == 0.5);
    REQUIRE(intersectBox({0.25, 0.5, 0.5}, {-1.0, -1.0, 0.0}, unitMin, unitMax, tNear, tFar));
    CHECK(tNear == 0.0);
    CHECK(tFar == 0.25);
    // On the exit face, leaving: still a (zero-length) hit, never a negative tNear.
    REQUIRE(intersectBox({1.0, 0.5, 0.5}, {1.0, 0.0, 0.0}, unitMin, unitMax, tNear, tFar));
    CHECK(tNear == 0.0);
    CHECK(tFar == 0.0);
}
