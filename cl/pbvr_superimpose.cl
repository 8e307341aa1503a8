// PBVR superimposition on the device (the last step of thesis Algorithm 5): each pixel averages
// its l x l subpixels of the resolved z-buffer, an empty one as the background, and adds the
// mean to the running sum of the repetitions. It is host/pbvr/pbvr.cpp's pbvrSuperimpose with
// the same float operations in the same order, so the image is the host's bit for bit: depth
// weighting's per-pixel depth range and zeta (equation 4.15), and late classification's sums of
// zeta and zeta-weighted table indices in double, as the host keeps them (both need a device
// with fp64; elsewhere the host superimposes). On the device it spares the host the read of the
// z-buffer (8 bytes per subpixel, 19 MB at 512 x 512 and l = 3) and the loop over it: only the
// sum (16 bytes per pixel) comes back.
//
// Before it, on the device that sums the image: pbvr_merge_keys and pbvr_merge_words fold the
// other devices' buffers (copied in) into this one's by the kernels' own rule, the smaller key
// (nearest, ties to the smaller colour), and pbvr_combine_passes turns the two-pass test's depth
// and colour words into the one-pass key. Plain loads and stores: no atomics are needed.
//
// Variants: TF_PBVR_CLASSIFICATION 0 post (the key holds a table index), 1 pre (a colour packed
// 10:10:10, pbvrPackColour), 2 late (a table index, classified after the average);
// TF_PBVR_DEPTH_WEIGHTING 0 or 1. Both of the last need fp64: zeta's quotient is taken in
// double and rounded to float, which is the correctly rounded float quotient the host computes
// (53 >= 2 x 24 + 2 bits), where OpenCL's float division may be off by 2.5 ulp.

// A fused multiply-add rounds once where the host rounds twice.
#pragma OPENCL FP_CONTRACT OFF

#ifndef TF_PBVR_CLASSIFICATION
#define TF_PBVR_CLASSIFICATION 0
#endif
#ifndef TF_PBVR_DEPTH_WEIGHTING
#define TF_PBVR_DEPTH_WEIGHTING 0
#endif
#if TF_PBVR_CLASSIFICATION == 2 || TF_PBVR_DEPTH_WEIGHTING
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#endif

#define TF_PBVR_EMPTY_KEY 0xFFFFFFFFFFFFFFFFul

/// One work-item per pixel. `background` is premultiplied, `weight` is 1 / l^2 and
/// `colourStep` 1 / 1023, both rounded on the host as pbvrSuperimpose rounds them; `entries` is
/// the table's size (late classification clamps its mean index to it).
__kernel void pbvr_superimpose(__global const ulong *depthColour, __global const float4 *table, const uint entries,
                               const uint width, const uint height, const uint level, const float4 background,
                               const float weight, const float colourStep, __global float4 *sum) {
    const uint x = get_global_id(0), y = get_global_id(1);
    if (x >= width || y >= height) return;
    const ulong subWidth = (ulong)width * level;
    __global const ulong *keys = depthColour + (ulong)y * level * subWidth + (ulong)x * level;
#if TF_PBVR_DEPTH_WEIGHTING
    // The range of the hit subpixels' depths (the high words are the depths' float bits).
    float zMin = 0.0f, zMax = 0.0f;
    bool any = false;
    for (uint sy = 0; sy < level; ++sy)
        for (uint sx = 0; sx < level; ++sx) {
            const ulong key = keys[sy * subWidth + sx];
            if (key == TF_PBVR_EMPTY_KEY) continue;
            const float z = as_float((uint)(key >> 32));
            zMin = any ? fmin(zMin, z) : z;
            zMax = any ? fmax(zMax, z) : z;
            any = true;
        }
#endif
#if TF_PBVR_CLASSIFICATION == 2
    double lateWeight = 0.0, lateIndexSum = 0.0;
#endif
    float4 pixel = (float4)(0.0f);
    for (uint sy = 0; sy < level; ++sy)
        for (uint sx = 0; sx < level; ++sx) {
            const ulong key = keys[sy * subWidth + sx];
            if (key == TF_PBVR_EMPTY_KEY) {
                pixel += background;
                continue;
            }
            const uint colour = (uint)(key & 0xFFFFFFFFu);
#if TF_PBVR_DEPTH_WEIGHTING
            const float zeta =
                zMax > zMin ? (float)((double)(zMax - as_float((uint)(key >> 32))) / (double)(zMax - zMin)) : 1.0f;
            pixel += (1.0f - zeta) * background;
#else
            const float zeta = 1.0f;  // the host's (1 - zeta) * background adds +0 here
#endif
#if TF_PBVR_CLASSIFICATION == 2
            lateWeight += (double)zeta;
            lateIndexSum += (double)zeta * (double)colour;
            continue;
#elif TF_PBVR_CLASSIFICATION == 1
            const float3 rgb = (float3)((float)((colour >> 20) & 1023u), (float)((colour >> 10) & 1023u),
                                        (float)(colour & 1023u)) * colourStep;
#else
            const float3 rgb = table[colour].xyz;
#endif
#if TF_PBVR_CLASSIFICATION != 2
            pixel += zeta * (float4)(rgb, 1.0f);  // particles are opaque (equation 4.15)
#endif
        }
#if TF_PBVR_CLASSIFICATION == 2
    if (lateWeight > 0.0) {
        const uint mean = (uint)fmin(lateIndexSum / lateWeight + 0.5, (double)(entries - 1u));
        pixel += (float)lateWeight * (float4)(table[mean].xyz, 1.0f);
    }
#endif
    sum[(ulong)y * width + x] += pixel * weight;
}

/// into = min(into, other) per 64-bit (depth bits, colour) key.
__kernel void pbvr_merge_keys(__global ulong *into, __global const ulong *other, const uint count) {
    const uint i = get_global_id(0);
    if (i < count) into[i] = min(into[i], other[i]);
}

/// into = min(into, other) per 32-bit word: the two-pass test's depths, or its colours (each
/// device's colour is the smallest among its particles at the merged winning depth).
__kernel void pbvr_merge_words(__global uint *into, __global const uint *other, const uint count) {
    const uint i = get_global_id(0);
    if (i < count) into[i] = min(into[i], other[i]);
}

/// The two-pass test's result as the one-pass key: (depth << 32 | colour), empty where no depth.
__kernel void pbvr_combine_passes(__global const uint *depthOnly, __global const uint *colourOnly,
                                  __global ulong *depthColour, const uint count) {
    const uint i = get_global_id(0);
    if (i >= count) return;
    depthColour[i] = depthOnly[i] != 0xFFFFFFFFu ? ((ulong)depthOnly[i] << 32) | (ulong)colourOnly[i]
                                                 : 0xFFFFFFFFFFFFFFFFul;
}
