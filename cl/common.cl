// Shared device code for the renderers: feature defaults, vector helpers, volume sampling,
// transfer-function lookup and opacity correction.
//
// Feature defines (each has a default so this file compiles alone; the host passes the values a
// scene needs, so a variant compiles only what it uses):
//   TF_SAMPLE_IMAGE       1: the volume is an image3d_t sampled with hardware trilinear
//                         filtering; 0: a float buffer with manual trilinear interpolation.
//   TF_SAMPLES_UNORM16    1: the volume holds 16-bit codes (host/raycast/volume_samples.h): the
//                         samplers interpolate codes and cl/raycast.cl's rc_sample turns them back
//                         into scalars with one multiply-add; 0: float scalars.
//   TF_SHADING            1: Blinn-Phong local illumination from the gradient; 0: emission-absorption only.
//   TF_LIGHT_COUNT        directional lights in the light table; 0 means a headlight along the ray.
//   TF_EARLY_TERMINATION  1: stop a ray once its opacity reaches the threshold argument.
//   TF_SKIP_EMPTY         1: rays step over blocks of TF_BLOCK_VOXELS^3 voxels that the transfer
//                         function makes transparent (host/raycast/empty_space.h); the same image.
//   TF_CACHED_GRADIENT    1: the shading gradient is interpolated from per-voxel central differences
//                         computed once per volume (host/raycast/gradient_cache.h).
//   TF_OPACITY_TABLE      1: the table's opacities are already corrected for the step
//                         (OpacityCorrection::Table, local ray casting); 0: per sample.
//   TF_PACKET             rays one work-item marches together as vectors in the tiles layout
//                         (cl/raycast.cl's raycast_packets; 1: raycast_tiles, one ray each).
//   TF_JITTER             1: each ray starts its samples at a per-pixel offset within the first
//                         step (cl/raycast.cl's rc_start_offset; needs cl/philox.cl).
//
// Conventions shared with the host reference (host/raycast/raycast_reference.cpp), which must do the
// same arithmetic in double precision:
//   - voxel (i, j, k) sits at world origin + (i, j, k) * spacing; voxel coordinates are
//     (p - origin) / spacing, so voxel centres are at integer coordinates;
//   - sampling clamps to the edge: coordinates are clamped to [0, dims - 1] before interpolation;
//   - a NaN voxel makes every interpolated value that touches it NaN (0 * NaN is NaN), and the
//     renderers treat a NaN sample as empty space.

#ifndef TF_SAMPLE_IMAGE
#define TF_SAMPLE_IMAGE 0
#endif
#ifndef TF_SAMPLES_UNORM16
#define TF_SAMPLES_UNORM16 0
#endif
#ifndef TF_SHADING
#define TF_SHADING 1
#endif
#ifndef TF_LIGHT_COUNT
#define TF_LIGHT_COUNT 1
#endif
#ifndef TF_EARLY_TERMINATION
#define TF_EARLY_TERMINATION 1
#endif
#ifndef TF_SKIP_EMPTY
#define TF_SKIP_EMPTY 0
#endif
#ifndef TF_CACHED_GRADIENT
#define TF_CACHED_GRADIENT 0
#endif
#ifndef TF_JITTER
#define TF_JITTER 0
#endif
#ifndef TF_OPACITY_TABLE
#define TF_OPACITY_TABLE 0
#endif
#ifndef TF_PACKET
#define TF_PACKET 1
#endif
#ifndef TF_BLOCK_VOXELS
#define TF_BLOCK_VOXELS 8
#endif

// Both package layouts of a renderer call the same helpers from different kernels; without
// contraction the compiler cannot fuse a multiply-add in one inlined copy and not in the other,
// so the layouts produce bit-identical images. The cost is small next to the memory traffic.
#pragma OPENCL FP_CONTRACT OFF

inline float3 tf_xyz(float4 v) { return (float3)(v.x, v.y, v.z); }

/// Unit vector, or zero for a zero or non-finite input (the caller decides what that means).
inline float3 tf_safe_normalize(float3 v) {
    float lengthSquared = dot(v, v);
    if (!(lengthSquared > 0.0f) || isinf(lengthSquared)) return (float3)(0.0f);
    return v / sqrt(lengthSquared);
}

/// Slab ray-box intersection. A zero direction component never divides (0 * inf would be NaN
/// for an origin on a face): the ray is inside that slab (faces included) or misses. tNear is
/// clamped to 0 so a camera inside the box starts at the eye.
inline bool tf_intersect_box(float3 origin, float3 direction, float3 boxMin, float3 boxMax,
                             float *tNear, float *tFar) {
    float entry = -INFINITY, exit = INFINITY;
    float o[3] = {origin.x, origin.y, origin.z};
    float d[3] = {direction.x, direction.y, direction.z};
    float lo[3] = {boxMin.x, boxMin.y, boxMin.z};
    float hi[3] = {boxMax.x, boxMax.y, boxMax.z};
    for (int axis = 0; axis < 3; ++axis) {
        if (d[axis] == 0.0f) {
            if (o[axis] < lo[axis] || o[axis] > hi[axis]) return false;
            continue;
        }
        float t0 = (lo[axis] - o[axis]) / d[axis];
        float t1 = (hi[axis] - o[axis]) / d[axis];
        entry = fmax(entry, fmin(t0, t1));
        exit = fmin(exit, fmax(t0, t1));
    }
    if (entry > exit || exit < 0.0f || isinf(entry)) return false;
    *tNear = fmax(entry, 0.0f);
    *tFar = exit;
    return true;
}

/// The cell of trilinear interpolation at voxel coordinates `v`, clamped to the edge: the indices
/// (x fastest) of its eight voxels, c[1 * dx + 2 * dy + 4 * dz], and the weights f. A dimension
/// of one voxel gives that layer everywhere along its axis. Shared by the volume's samples and
/// the cached gradients (cl/raycast.cl), so both read the same voxels.
typedef struct {
    size_t c[8];
    float3 f;
} tf_cell;

inline tf_cell tf_cell_at(int4 dims, float3 v) {
    float3 upper = (float3)((float)(dims.x - 1), (float)(dims.y - 1), (float)(dims.z - 1));
    v = clamp(v, (float3)(0.0f), upper);
    // Truncation is floor here (v >= 0 after the clamp), and PoCL's floor() is a bit-twiddling
    // library routine where a conversion is one instruction (perf of the default scene).
    int x0 = (int)v.x, y0 = (int)v.y, z0 = (int)v.z;
    tf_cell cell;
    cell.f = v - (float3)((float)x0, (float)y0, (float)z0);
    int x1 = min(x0 + 1, dims.x - 1), y1 = min(y0 + 1, dims.y - 1), z1 = min(z0 + 1, dims.z - 1);
    size_t row = (size_t)dims.x, slice = (size_t)dims.x * (size_t)dims.y;
    size_t z0Offset = (size_t)z0 * slice, z1Offset = (size_t)z1 * slice;
    size_t y0Offset = (size_t)y0 * row, y1Offset = (size_t)y1 * row;
    cell.c[0] = z0Offset + y0Offset + x0;
    cell.c[1] = z0Offset + y0Offset + x1;
    cell.c[2] = z0Offset + y1Offset + x0;
    cell.c[3] = z0Offset + y1Offset + x1;
    cell.c[4] = z1Offset + y0Offset + x0;
    cell.c[5] = z1Offset + y0Offset + x1;
    cell.c[6] = z1Offset + y1Offset + x0;
    cell.c[7] = z1Offset + y1Offset + x1;
    return cell;
}

#if TF_SAMPLES_UNORM16
/// A voxel of the buffer: a 16-bit code, value = decode.x + code * decode.y after interpolation.
typedef ushort tf_voxel_t;
/// The code of a NaN voxel (kMissingSample in host/raycast/volume_samples.h): it reads as NaN, so
/// that every interpolant touching it is NaN, as with float voxels.
#define TF_MISSING_CODE 65535
inline float tf_voxel(__global const ushort *volume, size_t i) {
    ushort code = volume[i];
    return code == TF_MISSING_CODE ? NAN : (float)code;
}
#else
typedef float tf_voxel_t;
inline float tf_voxel(__global const float *volume, size_t i) { return volume[i]; }
#endif

/// Trilinear interpolation in a buffer of voxels (x fastest) at voxel coordinates `v`, clamped to
/// the edge (tf_cell_at); with TF_SAMPLES_UNORM16 the result is an interpolated code.
inline float tf_sample_buffer(__global const tf_voxel_t *volume, int4 dims, float3 v) {
    tf_cell cell = tf_cell_at(dims, v);
    float3 f = cell.f;
    float c000 = tf_voxel(volume, cell.c[0]), c100 = tf_voxel(volume, cell.c[1]);
    float c010 = tf_voxel(volume, cell.c[2]), c110 = tf_voxel(volume, cell.c[3]);
    float c001 = tf_voxel(volume, cell.c[4]), c101 = tf_voxel(volume, cell.c[5]);
    float c011 = tf_voxel(volume, cell.c[6]), c111 = tf_voxel(volume, cell.c[7]);
    // a + (b - a) * f rather than mix(): mix() may be a native approximation, and the host
    // reference spells out the same expression.
    float c00 = c000 + (c100 - c000) * f.x, c10 = c010 + (c110 - c010) * f.x;
    float c01 = c001 + (c101 - c001) * f.x, c11 = c011 + (c111 - c011) * f.x;
    float c0 = c00 + (c10 - c00) * f.y, c1 = c01 + (c11 - c01) * f.y;
    return c0 + (c1 - c0) * f.z;
}

/// The same through the texture unit: with unnormalised coordinates a texel centre is at +0.5,
/// and CLK_ADDRESS_CLAMP_TO_EDGE with linear filtering is the clamped trilinear interpolation
/// above (up to the hardware's reduced-precision weights on GPUs). A CL_UNORM_INT16 image
/// (TF_SAMPLES_UNORM16) returns code / 65535, which rc_sample's decode scale accounts for.
inline float tf_sample_image(__read_only image3d_t volume, float3 v) {
    const sampler_t linearClamp = CLK_NORMALIZED_COORDS_FALSE | CLK_ADDRESS_CLAMP_TO_EDGE | CLK_FILTER_LINEAR;
    return read_imagef(volume, linearClamp, (float4)(v.x + 0.5f, v.y + 0.5f, v.z + 0.5f, 0.0f)).x;
}

/// Linear interpolation in a table of `entries` RGBA values spread evenly over the scalar range
/// starting at `lo`, with `scale` = (entries - 1) / (hi - lo) (0 for an empty range); scalars
/// outside the range take the end entries, like TransferFunction::evaluate.
inline float4 tf_lookup_table(__global const float4 *table, uint entries, float lo, float scale, float s) {
    float u = clamp((s - lo) * scale, 0.0f, (float)(entries - 1));
    uint i0 = (uint)u;  // floor: u >= 0 (see tf_cell_at)
    uint i1 = min(i0 + 1, entries - 1);
    float f = u - (float)i0;
    float4 a = table[i0], b = table[i1];
    return a + (b - a) * f;
}

/// Opacity of one step from an opacity per unit distance: 1 - (1 - a)^ratio with
/// ratio = step / unitDistance. The ends are explicit: log2(0) is -inf, and 0 * -inf would be
/// NaN for a zero ratio.
inline float tf_correct_opacity(float alphaPerUnit, float ratio) {
    if (!(alphaPerUnit > 0.0f)) return 0.0f;
    if (alphaPerUnit >= 1.0f) return 1.0f;
    return 1.0f - exp2(ratio * log2(1.0f - alphaPerUnit));
}
