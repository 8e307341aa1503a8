// PBVR per-cell counts on the device, and the exclusive prefix sum over them that the `flat`
// regrouping numbers its particles by (host/pbvr/pbvr_count_scan.h). cl/philox.cl is prepended;
// cl/pbvr.cl's procedures are built with this file in front of them too, for tf_pbvr_cell_count.
//
// The scan is written by hand. Debian does have one in Boost.Compute (libboost1.74-dev,
// boost::compute::exclusive_scan), which the project does not depend on: it would wrap the
// dispatcher's context, queue and buffers in its own types and build its kernels through its own
// program cache, beside ProgramCache and the project's build options, for what is here about 60
// lines. This is the work-efficient (Blelloch) scan in local memory, reduce-then-scan over blocks
// of TF_PBVR_SCAN_BLOCK cells: pbvr_draw_counts draws each cell's count once, pbvr_count_blocks
// sums each block, pbvr_scan_block_sums scans the block sums in one work-group (a few thousand
// at 1.2M cells), pbvr_scan_cells scans each block again and adds its offset. Sums are 64-bit:
// a repetition may draw more than 2^32 particles, a single cell may not. The draw is a kernel of
// its own so that each count is drawn once (both scan passes read it): on PoCL's CPU device the
// Philox draw of 1.17M cells takes about 4x as long as one scan pass.

#ifndef TF_PBVR_CELL_BASE
#define TF_PBVR_CELL_BASE 0u
#endif
#ifndef TF_PBVR_SCAN_BLOCK
#define TF_PBVR_SCAN_BLOCK 256u  // a power of two, at most the device's work-group size
#endif

/// The count of `cell` in `repetition` from its rule (whole, threshold), uploaded once per budget:
/// floor(p_cell) plus one where the count stream's 24-bit uniform index m has
/// (m + 1/2) / 2^24 < p_cell - floor(p_cell), which the host turned into m < threshold exactly
/// (host/pbvr/pbvr.cpp, pbvrCountRules). Rule (0, 0): a skipped or invisible cell.
inline uint tf_pbvr_cell_count(__global const uint2 *countRules, const uint2 seed, uint cell, uint repetition) {
    const uint2 rule = countRules[cell];
    if (rule.y == 0u) return rule.x;
    const uint4 r = tf_philox4x32_10((uint4)(cell + TF_PBVR_CELL_BASE, repetition, 0xFFFFFFFFu, 0u), seed);  // kPbvrCountStream
    return rule.x + ((r.x >> 8) < rule.y ? 1u : 0u);
}

/// Exclusive scan of data[0 .. TF_PBVR_SCAN_BLOCK) in place, called by every work-item of a
/// group of TF_PBVR_SCAN_BLOCK; returns the block's total. Up-sweep then down-sweep (Blelloch
/// 1990): 2 (B - 1) additions for B values, against B log B for the naive Hillis-Steele scan.
inline ulong tf_pbvr_scan_block(__local ulong *data) {
    const uint lid = get_local_id(0);
    for (uint stride = 1u; stride < TF_PBVR_SCAN_BLOCK; stride <<= 1) {
        barrier(CLK_LOCAL_MEM_FENCE);
        const uint i = (lid + 1u) * stride * 2u - 1u;
        if (i < TF_PBVR_SCAN_BLOCK) data[i] += data[i - stride];
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    const ulong total = data[TF_PBVR_SCAN_BLOCK - 1u];
    barrier(CLK_LOCAL_MEM_FENCE);
    if (lid == 0u) data[TF_PBVR_SCAN_BLOCK - 1u] = 0ul;
    for (uint stride = TF_PBVR_SCAN_BLOCK / 2u; stride >= 1u; stride >>= 1) {
        barrier(CLK_LOCAL_MEM_FENCE);
        const uint i = (lid + 1u) * stride * 2u - 1u;
        if (i < TF_PBVR_SCAN_BLOCK) {
            const ulong left = data[i - stride];
            data[i - stride] = data[i];
            data[i] += left;
        }
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    return total;
}

/// One work-item per cell: its count in `repetition`.
__kernel void pbvr_draw_counts(__global const uint2 *countRules, const uint2 seed, const uint cellCount,
                               const uint repetition, __global uint *counts) {
    const uint cell = get_global_id(0);
    if (cell < cellCount) counts[cell] = tf_pbvr_cell_count(countRules, seed, cell, repetition);
}

/// One work-group per block of cells: the block's particle total into blockSums.
__kernel void pbvr_count_blocks(__global const uint *counts, const uint cellCount, __global ulong *blockSums) {
    __local ulong data[TF_PBVR_SCAN_BLOCK];
    const uint cell = get_global_id(0);
    data[get_local_id(0)] = cell < cellCount ? counts[cell] : 0u;
    const ulong total = tf_pbvr_scan_block(data);
    if (get_local_id(0) == 0u) blockSums[get_group_id(0)] = total;
}

/// One work-group: the block sums become the blocks' exclusive offsets, carried over rounds of
/// TF_PBVR_SCAN_BLOCK blocks; prefix[cellCount] receives the repetition's total.
__kernel void pbvr_scan_block_sums(__global ulong *blockSums, const uint blocks, __global ulong *prefix,
                                   const uint cellCount) {
    __local ulong data[TF_PBVR_SCAN_BLOCK];
    const uint lid = get_local_id(0);
    ulong carry = 0ul;
    for (uint base = 0u; base < blocks; base += TF_PBVR_SCAN_BLOCK) {
        const uint block = base + lid;
        data[lid] = block < blocks ? blockSums[block] : 0ul;
        const ulong total = tf_pbvr_scan_block(data);
        if (block < blocks) blockSums[block] = data[lid] + carry;
        carry += total;
    }
    if (lid == 0u) prefix[cellCount] = carry;
}

/// One work-group per block: prefix[cell] = the block's offset plus the counts before the cell.
__kernel void pbvr_scan_cells(__global const uint *counts, const uint cellCount, __global const ulong *blockOffsets,
                              __global ulong *prefix) {
    __local ulong data[TF_PBVR_SCAN_BLOCK];
    const uint cell = get_global_id(0);
    data[get_local_id(0)] = cell < cellCount ? counts[cell] : 0u;
    tf_pbvr_scan_block(data);
    if (cell < cellCount) prefix[cell] = blockOffsets[get_group_id(0)] + data[get_local_id(0)];
}
