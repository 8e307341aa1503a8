#include "host/pbvr/tetra_raycast_reference.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "host/core/camera.h"
#include "host/core/input_error.h"

namespace tierflow {

TetraRaycastSettings TetraRaycastSettings::fromPbvr(const PbvrSettings &settings) {
    TetraRaycastSettings out;
    out.camera = settings.camera;
    out.width = settings.width;
    out.height = settings.height;
    out.background = settings.background;
    out.classification = settings.classification;
    return out;
}

namespace {

/// Barycentric coordinates of o + t d in a cell: b_i(t) = base_i + t slope_i.
struct CellRay {
    double base[4], slope[4];
};

/// The inverse of [v1 - v0, v2 - v0, v3 - v0] applied to the ray; false for a cell of zero volume
/// (relative to its edge lengths, so a tiny but proper cell still counts).
bool cellRay(const TetraMesh &mesh, size_t cell, glm::dvec3 origin, glm::dvec3 direction, CellRay &out) {
    const auto &c = mesh.cells[cell];
    const glm::dvec3 v0 = mesh.points[c[0]];
    const glm::dmat3 edges(mesh.points[c[1]] - v0, mesh.points[c[2]] - v0, mesh.points[c[3]] - v0);
    const double det = glm::determinant(edges);
    const double scale = glm::length(edges[0]) * glm::length(edges[1]) * glm::length(edges[2]);
    if (!(std::abs(det) > 1e-12 * scale)) return false;
    const glm::dmat3 inverse = glm::inverse(edges);
    const glm::dvec3 base = inverse * (origin - v0), slope = inverse * direction;
    out.base[0] = 1.0 - base.x - base.y - base.z;
    out.slope[0] = -slope.x - slope.y - slope.z;
    for (int i = 0; i < 3; ++i) {
        out.base[i + 1] = base[i];
        out.slope[i + 1] = slope[i];
    }
    return true;
}

/// The parameter interval where every b_i(t) >= 0, intersected with [0, inf); false when empty.
bool clipToCell(const CellRay &ray, double &tEnter, double &tExit) {
    tEnter = 0.0;
    tExit = std::numeric_limits<double>::infinity();
    for (int i = 0; i < 4; ++i) {
        if (ray.slope[i] == 0.0) {
            if (ray.base[i] < 0.0) return false;
            continue;
        }
        const double t = -ray.base[i] / ray.slope[i];
        if (ray.slope[i] > 0.0)
            tEnter = std::max(tEnter, t);
        else
            tExit = std::min(tExit, t);
    }
    return tExit > tEnter;
}

struct Segment {
    double tEnter, tExit;
    uint32_t cell;
};

}  // namespace

RgbaImage renderTetraRaycastReference(const TetraMesh &mesh, const TransferFunction &transferFunction,
                                      const TetraRaycastSettings &settings) {
    mesh.validate();
    if (settings.classification == PbvrClassification::Late)
        throw InputError("tetra ray caster: 'late' classification has no ray-casting counterpart (use pre or post)");
    if (settings.raysPerPixelAxis < 1 || settings.raysPerPixelAxis > 64)
        throw InputError("tetra ray caster: rays per pixel axis must be in [1, 64]");
    if (!(settings.maxStep >= 0.0) || !std::isfinite(settings.maxStep))
        throw InputError("tetra ray caster: the step must be finite and not negative");
    const ViewPlane plane = makeViewPlane(settings.camera, settings.width, settings.height);
    const auto box = mesh.bounds();
    const double maxStep = settings.maxStep > 0.0 ? settings.maxStep : 1e-3 * glm::length(box[1] - box[0]);
    const int n = settings.raysPerPixelAxis;
    const int raysX = settings.width * n, raysY = settings.height * n;
    const auto rayDirection = [&](int rx, int ry) { return plane.rayDirection((rx + 0.5) / n, (ry + 0.5) / n); };

    // Bin cells into the rays their screen bounding box covers.
    std::vector<std::vector<Segment>> segments(size_t(raysX) * size_t(raysY));
    const glm::dvec3 rightScaled = plane.pixelDx / glm::dot(plane.pixelDx, plane.pixelDx) * double(n);
    const glm::dvec3 downScaled = plane.pixelDy / glm::dot(plane.pixelDy, plane.pixelDy) * double(n);
    const double offsetX = glm::dot(plane.topLeft - plane.eye, rightScaled);
    const double offsetY = glm::dot(plane.topLeft - plane.eye, downScaled);
    for (size_t cell = 0; cell < mesh.cellCount(); ++cell) {
        int x0 = 0, x1 = raysX - 1, y0 = 0, y1 = raysY - 1;
        double minX = std::numeric_limits<double>::infinity(), maxX = -minX, minY = minX, maxY = -minX;
        bool inFront = true;
        for (uint32_t id : mesh.cells[cell]) {
            const glm::dvec3 d = mesh.points[id] - plane.eye;
            const double z = glm::dot(d, plane.forward);
            if (!(z > 0.0)) {
                inFront = false;
                break;
            }
            const double fx = glm::dot(d, rightScaled) / z - offsetX, fy = glm::dot(d, downScaled) / z - offsetY;
            minX = std::min(minX, fx);
            maxX = std::max(maxX, fx);
            minY = std::min(minY, fy);
            maxY = std::max(maxY, fy);
        }
        if (inFront) {
            // Ray rx passes through fx = rx + 0.5; one ray of margin covers rounding.
            x0 = std::max(x0, int(std::floor(minX - 0.5)) - 1);
            x1 = std::min(x1, int(std::ceil(maxX - 0.5)) + 1);
            y0 = std::max(y0, int(std::floor(minY - 0.5)) - 1);
            y1 = std::min(y1, int(std::ceil(maxY - 0.5)) + 1);
        }
        for (int ry = y0; ry <= y1; ++ry)
            for (int rx = x0; rx <= x1; ++rx) {
                CellRay ray;
                double tEnter, tExit;
                if (!cellRay(mesh, cell, plane.eye, rayDirection(rx, ry), ray) || !clipToCell(ray, tEnter, tExit)) continue;
                segments[size_t(ry) * raysX + rx].push_back({tEnter, tExit, uint32_t(cell)});
            }
    }

    const bool pre = settings.classification == PbvrClassification::Pre;
    const double unit = transferFunction.unitDistance;
    const glm::dvec4 background(glm::dvec3(settings.background) * settings.background.a, settings.background.a);
    RgbaImage image(settings.width, settings.height);
    std::vector<glm::dvec4> sums(size_t(settings.width) * settings.height, glm::dvec4(0.0));
    for (int ry = 0; ry < raysY; ++ry)
        for (int rx = 0; rx < raysX; ++rx) {
            std::vector<Segment> &list = segments[size_t(ry) * raysX + rx];
            std::sort(list.begin(), list.end(), [](const Segment &a, const Segment &b) { return a.tEnter < b.tEnter; });
            const glm::dvec3 direction = rayDirection(rx, ry);
            glm::dvec4 accumulated(0.0);
            for (const Segment &segment : list) {
                CellRay ray;
                cellRay(mesh, segment.cell, plane.eye, direction, ray);
                const auto &c = mesh.cells[segment.cell];
                glm::dvec4 vertex[4];
                for (int v = 0; v < 4; ++v) vertex[v] = transferFunction.evaluate(mesh.scalars[c[size_t(v)]]);
                const double length = segment.tExit - segment.tEnter;
                const int steps = std::max(1, int(std::ceil(length / maxStep)));
                const double dt = length / steps;
                for (int k = 0; k < steps; ++k) {
                    const double t = segment.tEnter + (k + 0.5) * dt;
                    glm::dvec4 classified(0.0);
                    double scalar = 0.0;
                    for (int v = 0; v < 4; ++v) {
                        const double b = ray.base[v] + t * ray.slope[v];
                        if (pre)
                            classified += b * vertex[v];
                        else
                            scalar += b * double(mesh.scalars[c[size_t(v)]]);
                    }
                    if (!pre) classified = transferFunction.evaluate(scalar);
                    const double alpha = correctOpacity(std::clamp(classified.a, 0.0, 1.0), dt, unit);
                    if (!(alpha > 0.0)) continue;
                    const double weight = (1.0 - accumulated.a) * alpha;
                    accumulated += glm::dvec4(weight * glm::clamp(glm::dvec3(classified), 0.0, 1.0), weight);
                }
            }
            sums[size_t(ry / n) * settings.width + rx / n] += accumulated + (1.0 - accumulated.a) * background;
        }
    for (size_t i = 0; i < sums.size(); ++i) image.pixels[i] = glm::vec4(sums[i] / double(n * n));
    return image;
}

}  // namespace tierflow
