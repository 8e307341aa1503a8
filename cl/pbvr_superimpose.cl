// PBVR superimposition on the device (the last step of thesis Algorithm 5): each pixel averages
// its l x l subpixels of the resolved z-buffer, an empty one as the background, and adds the
// mean to the running sum of the repetitions. It is host/pbvr/pbvr.cpp's pbvrSuperimpose for the
// cases without depth weighting and late classification, with the same float operations in the
// same order, so the image is the host's bit for bit; depth weighting and late classification
// stay on the host (per-pixel depth ranges, double sums). On the device it spares the host the
// read of the z-buffer (8 bytes per subpixel, 19 MB at 512 x 512 and l = 3) and the loop over
// it: only the sum (16 bytes per pixel) comes back.
//
// Before it, on the device that sums the image: pbvr_merge_keys and pbvr_merge_words fold the
// other devices' buffers (copied in) into this one's by the kernels' own rule, the smaller key
// (nearest, ties to the smaller colour), and pbvr_combine_passes turns the two-pass test's depth
// and colour words into the one-pass key. Plain loads and stores: no atomics are needed.
//
// Variants: TF_PBVR_PRE_CLASSIFICATION 1: the key holds a colour packed 10:10:10
// (pbvrPackColour); 0: the key is a table index.

// A fused multiply-add rounds once where the host rounds twice.
#pragma OPENCL FP_CONTRACT OFF

#ifndef TF_PBVR_PRE_CLASSIFICATION
#define TF_PBVR_PRE_CLASSIFICATION 0
#endif

/// One work-item per pixel. `background` is premultiplied, `weight` is 1 / l^2 and
/// `colourStep` 1 / 1023, both rounded on the host as pbvrSuperimpose rounds them.
__kernel void pbvr_superimpose(__global const ulong *depthColour, __global const float4 *table, const uint width,
                               const uint height, const uint level, const float4 background, const float weight,
                               const float colourStep, __global float4 *sum) {
    const uint x = get_global_id(0), y = get_global_id(1);
    if (x >= width || y >= height) return;
    const ulong subWidth = (ulong)width * level;
    float4 pixel = (float4)(0.0f);
    for (uint sy = 0; sy < level; ++sy)
        for (uint sx = 0; sx < level; ++sx) {
            const ulong key = depthColour[((ulong)y * level + sy) * subWidth + (ulong)x * level + sx];
            if (key == 0xFFFFFFFFFFFFFFFFul) {
                pixel += background;
                continue;
            }
            const uint colour = (uint)(key & 0xFFFFFFFFu);
#if TF_PBVR_PRE_CLASSIFICATION
            const float3 rgb = (float3)((float)((colour >> 20) & 1023u), (float)((colour >> 10) & 1023u),
                                        (float)(colour & 1023u)) * colourStep;
#else
            const float3 rgb = table[colour].xyz;
#endif
            pixel += (float4)(rgb, 1.0f);  // particles are opaque
        }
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
