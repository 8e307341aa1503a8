#include "host/core/volume_tetrahedralize.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "host/core/input_error.h"

namespace tierflow {

TetraMesh tetrahedralizeVolume(const Volume &volume, const TetrahedralizeOptions &options) {
    const std::string name = volume.source.empty() ? std::string("volume") : volume.source;
    if (options.stride < 1) throw InputError(name + ": the tetrahedralization stride must be at least 1");
    std::array<std::vector<int>, 3> samples;  // the kept sample indices per axis
    for (int axis = 0; axis < 3; ++axis) {
        for (int i = 0; i < volume.dims[size_t(axis)]; i += options.stride) samples[size_t(axis)].push_back(i);
        if (!samples[size_t(axis)].empty() && samples[size_t(axis)].back() != volume.dims[size_t(axis)] - 1)
            samples[size_t(axis)].push_back(volume.dims[size_t(axis)] - 1);
        if (samples[size_t(axis)].size() < 2)
            throw InputError(name + ": tetrahedralizing needs at least two samples along every axis");
    }
    const size_t nx = samples[0].size(), ny = samples[1].size(), nz = samples[2].size();
    if (nx * ny * nz >= size_t(std::numeric_limits<uint32_t>::max()))
        throw InputError(name + ": too many samples to tetrahedralize (more than 2^32 - 1)");
    const auto valueAt = [&](size_t i, size_t j, size_t k) { return volume.at(samples[0][i], samples[1][j], samples[2][k]); };

    const auto cubeMax = [&](size_t i, size_t j, size_t k) {
        float peak = -std::numeric_limits<float>::infinity();
        for (int corner = 0; corner < 8; ++corner) {
            const float v = valueAt(i + (corner & 1), j + ((corner >> 1) & 1), k + (corner >> 2));
            if (std::isnan(v)) throw InputError(name + ": NaN sample in a cube to tetrahedralize; meshes need finite scalars");
            peak = std::max(peak, v);
        }
        return peak;
    };
    double minValue = options.minValue;
    if (options.maxCells > 0) {
        std::vector<float> peaks;
        for (size_t k = 0; k + 1 < nz; ++k)
            for (size_t j = 0; j + 1 < ny; ++j)
                for (size_t i = 0; i + 1 < nx; ++i)
                    if (double(cubeMax(i, j, k)) >= minValue) peaks.push_back(cubeMax(i, j, k));
        const size_t cubes = options.maxCells / 6;
        if (cubes < peaks.size()) {
            // The cubes-th largest peak; keep only those strictly above it.
            std::nth_element(peaks.begin(), peaks.begin() + ptrdiff_t(cubes), peaks.end(), std::greater<float>());
            minValue = std::nextafter(double(peaks[cubes]), std::numeric_limits<double>::infinity());
        }
    }

    TetraMesh mesh;
    mesh.source = name + " (tetrahedralized)";
    // Points are numbered on first use, so dropped space costs no memory.
    std::vector<uint32_t> pointIndex(nx * ny * nz, UINT32_MAX);
    const auto point = [&](size_t i, size_t j, size_t k) {
        uint32_t &index = pointIndex[(k * ny + j) * nx + i];
        if (index == UINT32_MAX) {
            index = uint32_t(mesh.points.size());
            mesh.points.push_back(volume.origin + glm::dvec3(samples[0][i], samples[1][j], samples[2][k]) * volume.spacing);
            mesh.scalars.push_back(valueAt(i, j, k));
        }
        return index;
    };
    static const int order[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
    for (size_t k = 0; k + 1 < nz; ++k)
        for (size_t j = 0; j + 1 < ny; ++j)
            for (size_t i = 0; i + 1 < nx; ++i) {
                if (!(double(cubeMax(i, j, k)) >= minValue)) continue;
                for (const auto &path : order) {
                    size_t corner[3] = {i, j, k};
                    std::array<uint32_t, 4> tet{};
                    tet[0] = point(corner[0], corner[1], corner[2]);
                    for (int step = 0; step < 3; ++step) {
                        corner[path[step]] += 1;
                        tet[size_t(step) + 1] = point(corner[0], corner[1], corner[2]);
                    }
                    mesh.cells.push_back(tet);
                }
            }
    if (mesh.cells.empty()) throw InputError(name + ": no cube has a sample at or above the minimum value");
    mesh.validate();
    return mesh;
}

}  // namespace tierflow
