#pragma once
// Internal: the coarse block grid of empty-space skipping, shared by the ray caster and the
// global illuminator (cl/raycast.cl's rc_block_of and rc_march, cl/illumination.cl's
// il_sample_at read it).
//
// Block b of an axis holds the samples whose clamped voxel coordinate has floor in
// [b * kBlockVoxels, (b + 1) * kBlockVoxels) (the last block also takes the edge voxel), so it
// reads voxels b * kBlockVoxels ... (b + 1) * kBlockVoxels: the block's own voxels and the
// one-voxel border the trilinear filter reaches. Its range is the min-max of those voxels,
// NaN voxels left out (a sample touching one is NaN, which the renderers skip anyway). A block
// is empty when the transfer-function table has zero opacity over its range widened by one
// entry either side (the float lookup may round to the neighbouring entry, and a float
// interpolant may lie an ulp outside its corners): every sample in it then composites nothing,
// so stepping over it leaves the image as it was.

#include <glm/glm.hpp>

#include <array>
#include <cstdint>
#include <vector>

#include "host/core/volume.h"
#include "host/raycast/volume_samples.h"

namespace tierflow::raycast_detail {

/// Voxels per block edge (TF_BLOCK_VOXELS in the kernels): 8^3 keeps the grid at 1/512 of the
/// volume and the blocks small against the features of medical data.
constexpr int kBlockVoxels = 8;

struct BlockRanges {
    glm::ivec3 counts{1};
    std::vector<float> lo, hi;  ///< per block, x fastest; lo > hi for a block of NaN voxels only

    size_t size() const { return lo.size(); }
};

/// Blocks per axis: ceil((dims - 1) / kBlockVoxels), at least 1.
glm::ivec3 blockCounts(const std::array<int, 3> &dims);
/// The min-max of every block (once per volume).
BlockRanges blockRanges(const Volume &volume);
/// The same over 16-bit samples, in decoded values: a decoded interpolant of codes lies between
/// its corners' decoded values (the decode is monotonic), so the ranges stay exact.
BlockRanges blockRanges(const std::array<int, 3> &dims, const Unorm16Samples &samples);
/// 1 for a block some sample of which can be visible under `table`, 0 for an empty one.
std::vector<uint8_t> classifyBlocks(const BlockRanges &ranges, const std::vector<glm::vec4> &table,
                                    const std::array<double, 2> &tableRange);

}  // namespace tierflow::raycast_detail
