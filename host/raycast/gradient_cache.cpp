// Gradients computed once per volume (see gradient_cache.h).

#include "host/raycast/gradient_cache.h"

#include <algorithm>
#include <cmath>

#include "host/core/parallel_for.h"

namespace tierflow::raycast_detail {

GradientCache computeGradientCache(const Volume &volume) {
    const int nx = volume.dims[0], ny = volume.dims[1], nz = volume.dims[2];
    const size_t count = volume.voxelCount();
    std::vector<glm::vec3> exact(count);
    // The difference along `axis` at (x, y, z), neighbours clamped to the edge as the kernels'
    // samples are; NaN where either neighbour is NaN.
    auto difference = [&](int x, int y, int z, int axis) {
        glm::ivec3 lo(x, y, z), hi(x, y, z);
        const int extent = volume.dims[axis];
        lo[axis] = std::max(lo[axis] - 1, 0);
        hi[axis] = std::min(hi[axis] + 1, extent - 1);
        return (volume.at(hi.x, hi.y, hi.z) - volume.at(lo.x, lo.y, lo.z)) / float(2.0 * volume.spacing[axis]);
    };
    parallelFor(size_t(nz), [&](size_t firstZ, size_t endZ) {
        for (int z = int(firstZ); z < int(endZ); ++z)
            for (int y = 0; y < ny; ++y)
                for (int x = 0; x < nx; ++x)
                    exact[(size_t(z) * ny + y) * nx + x] =
                        glm::vec3(difference(x, y, z, 0), difference(x, y, z, 1), difference(x, y, z, 2));
    }, 1);
    GradientCache cache;
    glm::vec3 largest(0.0f);
    for (const glm::vec3 &g : exact)
        for (int axis = 0; axis < 3; ++axis)
            if (std::isfinite(g[axis])) largest[axis] = std::max(largest[axis], std::abs(g[axis]));
    cache.scale = largest / 32767.0f;
    cache.voxels.resize(count);
    for (size_t i = 0; i < count; ++i) {
        const glm::vec3 &g = exact[i];
        cl_short4 stored{{0, 0, 0, 0}};
        if (!std::isfinite(g.x) || !std::isfinite(g.y) || !std::isfinite(g.z)) {
            stored.s[3] = 1;
        } else {
            for (int axis = 0; axis < 3; ++axis)
                stored.s[axis] = largest[axis] > 0.0f ? cl_short(std::lround(g[axis] / largest[axis] * 32767.0f)) : 0;
        }
        cache.voxels[i] = stored;
    }
    return cache;
}

}  // namespace tierflow::raycast_detail
