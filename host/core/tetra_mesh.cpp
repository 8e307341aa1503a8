#include "host/core/tetra_mesh.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "host/core/input_error.h"

namespace tierflow {

namespace {

double signedSixVolume(glm::dvec3 a, glm::dvec3 b, glm::dvec3 c, glm::dvec3 d) {
    return glm::dot(b - a, glm::cross(c - a, d - a));
}

void kuhnSplit(glm::ivec3 n, TetraMesh &mesh) {
    const auto index = [&](int i, int j, int k) { return uint32_t((size_t(k) * (n.y + 1) + j) * (n.x + 1) + i); };
    // The six paths from corner 000 to 111 along the axes; all share the main diagonal, and
    // neighbouring cubes cut their shared face along the same diagonal.
    static const int order[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
    for (int k = 0; k < n.z; ++k)
        for (int j = 0; j < n.y; ++j)
            for (int i = 0; i < n.x; ++i)
                for (const auto &path : order) {
                    glm::ivec3 corner(i, j, k);
                    std::array<uint32_t, 4> tet{};
                    tet[0] = index(corner.x, corner.y, corner.z);
                    for (int step = 0; step < 3; ++step) {
                        corner[path[step]] += 1;
                        tet[size_t(step) + 1] = index(corner.x, corner.y, corner.z);
                    }
                    mesh.cells.push_back(tet);
                }
}

TetraMesh tensorMesh(glm::ivec3 n, const std::array<std::vector<double>, 3> &axes,
                     const std::function<double(glm::dvec3)> &field, std::string source) {
    if (n.x < 1 || n.y < 1 || n.z < 1) throw InputError(source + ": every axis needs at least one cell");
    TetraMesh mesh;
    mesh.source = std::move(source);
    for (int k = 0; k <= n.z; ++k)
        for (int j = 0; j <= n.y; ++j)
            for (int i = 0; i <= n.x; ++i) {
                const glm::dvec3 p(axes[0][size_t(i)], axes[1][size_t(j)], axes[2][size_t(k)]);
                mesh.points.push_back(p);
                mesh.scalars.push_back(float(field(p)));
            }
    kuhnSplit(n, mesh);
    mesh.validate();
    return mesh;
}

}  // namespace

double TetraMesh::cellVolume(size_t cell) const {
    const auto &c = cells[cell];
    return std::abs(signedSixVolume(points[c[0]], points[c[1]], points[c[2]], points[c[3]])) / 6.0;
}

double TetraMesh::totalVolume() const {
    double total = 0.0;
    for (size_t c = 0; c < cells.size(); ++c) total += cellVolume(c);
    return total;
}

std::array<glm::dvec3, 2> TetraMesh::bounds() const {
    glm::dvec3 lo(std::numeric_limits<double>::infinity()), hi(-std::numeric_limits<double>::infinity());
    for (const auto &p : points) {
        lo = glm::min(lo, p);
        hi = glm::max(hi, p);
    }
    return {lo, hi};
}

void TetraMesh::validate() const {
    const std::string name = source.empty() ? std::string("mesh") : source;
    if (cells.empty()) throw InputError(name + ": the mesh has no cells");
    if (scalars.size() != points.size())
        throw InputError(name + ": " + std::to_string(scalars.size()) + " scalars for " +
                         std::to_string(points.size()) + " points");
    for (size_t p = 0; p < points.size(); ++p)
        if (!std::isfinite(points[p].x) || !std::isfinite(points[p].y) || !std::isfinite(points[p].z) ||
            !std::isfinite(scalars[p]))
            throw InputError(name + ": point " + std::to_string(p) + " has a non-finite coordinate or scalar");
    for (size_t c = 0; c < cells.size(); ++c)
        for (uint32_t id : cells[c])
            if (id >= points.size())
                throw InputError(name + ": cell " + std::to_string(c) + " refers to point " + std::to_string(id) +
                                 " of " + std::to_string(points.size()));
    const double volume = totalVolume();
    if (!(volume > 0.0) || !std::isfinite(volume))
        throw InputError(name + ": the mesh is degenerate (total cell volume " + std::to_string(volume) + ")");
}

TetraMesh makeBoxMesh(glm::ivec3 n, glm::dvec3 lo, glm::dvec3 hi, const std::function<double(glm::dvec3)> &field) {
    std::array<std::vector<double>, 3> axes;
    for (int a = 0; a < 3; ++a)
        for (int i = 0; i <= std::max(n[a], 0); ++i) axes[size_t(a)].push_back(lo[a] + (hi[a] - lo[a]) * i / n[a]);
    return tensorMesh(n, axes, field, "box mesh");
}

TetraMesh makeGradedMesh(glm::ivec3 n, glm::dvec3 lo, glm::dvec3 hi, double volumeRatio,
                         const std::function<double(glm::dvec3)> &field) {
    if (!(volumeRatio >= 1.0)) throw InputError("graded mesh: the volume ratio must be at least 1");
    std::array<std::vector<double>, 3> axes;
    // Each axis contributes the cube root of the ratio between its first and last cell.
    const double axisRatio = std::cbrt(volumeRatio);
    for (int a = 0; a < 3; ++a) {
        const int cells = std::max(n[a], 0);
        const double growth = cells > 1 ? std::pow(axisRatio, 1.0 / (cells - 1)) : 1.0;
        std::vector<double> widths;
        double sum = 0.0;
        for (int i = 0; i < cells; ++i) {
            widths.push_back(std::pow(growth, i));
            sum += widths.back();
        }
        double x = lo[a];
        axes[size_t(a)].push_back(x);
        for (int i = 0; i < cells; ++i) {
            x += (hi[a] - lo[a]) * widths[size_t(i)] / sum;
            axes[size_t(a)].push_back(i + 1 == cells ? hi[a] : x);
        }
    }
    return tensorMesh(n, axes, field, "graded mesh");
}

}  // namespace tierflow
