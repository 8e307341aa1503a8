// The block grid of empty-space skipping (see empty_space.h).

#include "host/raycast/empty_space.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace tierflow::raycast_detail {

glm::ivec3 blockCounts(const std::array<int, 3> &dims) {
    glm::ivec3 counts;
    for (int axis = 0; axis < 3; ++axis)
        counts[axis] = std::max(1, (dims[axis] - 1 + kBlockVoxels - 1) / kBlockVoxels);
    return counts;
}

namespace {

/// The min-max of every block over a grid of `dims` whose voxel i (x fastest) is valueAt(i).
template <typename ValueAt>
BlockRanges rangesOf(const std::array<int, 3> &dims, ValueAt valueAt) {
    BlockRanges ranges;
    ranges.counts = blockCounts(dims);
    const size_t blocks = size_t(ranges.counts.x) * ranges.counts.y * ranges.counts.z;
    ranges.lo.assign(blocks, std::numeric_limits<float>::infinity());
    ranges.hi.assign(blocks, -std::numeric_limits<float>::infinity());
    // Each block reads its (kBlockVoxels + 1)^3 voxels directly: 1.4 reads per voxel, once per
    // volume, simpler than a separable pass.
    auto last = [&](int axis, int block) { return std::min((block + 1) * kBlockVoxels, dims[axis] - 1); };
    size_t index = 0;
    for (int bz = 0; bz < ranges.counts.z; ++bz)
        for (int by = 0; by < ranges.counts.y; ++by)
            for (int bx = 0; bx < ranges.counts.x; ++bx, ++index) {
                float lo = ranges.lo[index], hi = ranges.hi[index];
                for (int z = bz * kBlockVoxels; z <= last(2, bz); ++z)
                    for (int y = by * kBlockVoxels; y <= last(1, by); ++y)
                        for (int x = bx * kBlockVoxels; x <= last(0, bx); ++x) {
                            const float value = valueAt((size_t(z) * dims[1] + y) * dims[0] + x);
                            if (std::isnan(value)) continue;
                            lo = std::min(lo, value);
                            hi = std::max(hi, value);
                        }
                ranges.lo[index] = lo;
                ranges.hi[index] = hi;
            }
    return ranges;
}

}  // namespace

BlockRanges blockRanges(const Volume &volume) {
    return rangesOf(volume.dims, [&](size_t i) { return volume.values[i]; });
}

BlockRanges blockRanges(const std::array<int, 3> &dims, const Unorm16Samples &samples) {
    const float missing = std::numeric_limits<float>::quiet_NaN();
    return rangesOf(dims, [&](size_t i) {
        const uint16_t code = samples.codes[i];
        return code == kMissingSample ? missing : samples.decode(code);
    });
}

std::vector<uint8_t> classifyBlocks(const BlockRanges &ranges, const std::vector<glm::vec4> &table,
                                    const std::array<double, 2> &tableRange) {
    // Which entries have opacity: prefix counts answer each block's entry interval at once.
    const long entries = long(table.size());
    std::vector<long> opaqueBefore(size_t(entries) + 1, 0);
    for (long i = 0; i < entries; ++i) opaqueBefore[i + 1] = opaqueBefore[i] + (table[i].a > 0.0f ? 1 : 0);
    // tableScale's rule; a constant volume (scale 0) maps every scalar to entry 0.
    const double width = tableRange[1] - tableRange[0];
    const double scale = width > 0.0 ? double(entries - 1) / width : 0.0;
    auto entryOf = [&](double s) {
        const double u = (s - tableRange[0]) * scale;
        return std::isnan(u) ? 0.0 : std::clamp(u, 0.0, double(entries - 1));
    };

    std::vector<uint8_t> occupied(ranges.size(), 0);
    for (size_t b = 0; b < ranges.size(); ++b) {
        if (!(ranges.lo[b] <= ranges.hi[b])) continue;  // NaN voxels only: every sample is skipped
        const long first = std::max(0L, long(std::floor(entryOf(ranges.lo[b]))) - 1);
        const long end = std::min(entries, long(std::ceil(entryOf(ranges.hi[b]))) + 2);
        occupied[b] = opaqueBefore[end] - opaqueBefore[first] > 0 ? 1 : 0;
    }
    return occupied;
}

}  // namespace tierflow::raycast_detail
