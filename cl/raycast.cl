// Volume ray casting with local Blinn-Phong illumination (thesis sections 3.1 and 3.2), as
// two dispatcher procedures that produce the same image:
//
//   raycast_tiles  one work-group of tileSize^2 work-items per tile package; each work-item
//                  marches its pixel's whole ray. Simple, but rays of one group diverge in
//                  length (early termination, box clipping).
//   raycast_rays   one work-item per ray package carrying the ray's state; a package takes at
//                  most samplesPerPackage steps and re-emits the rest of its ray into its own
//                  queue, so every generation runs short, convergent work.
//
// Needs cl/common.cl before it, and cl/philox.cl where TF_JITTER is 1 (the dispatcher prepends
// cl/dispatcher_queue.cl). The host
// side is host/raycast/raycaster.cpp; host/raycast/raycast_reference.cpp evaluates the same discrete sum in
// double precision, so any change to the arithmetic here must be mirrored there.
//
// The discrete sum. A ray through pixel centre (x + 0.5, y + 0.5) is clipped to the volume's
// box [tNear, tFar] (tNear >= 0). Sample k sits at t_k = tNear + (k + j) * step and is taken
// while t_k < tFar. Without jitter j = 0.5, the midpoint: a box of depth d holds round(d / step)
// samples and a homogeneous slab whose depth is a multiple of the step is integrated exactly.
// With ray-start jitter (TF_JITTER) j is the pixel's uniform in (0, 1) from the counter-based
// stream (x, y, 0, RC_JITTER_STREAM) under the scene's seed (rc_start_offset): neighbouring rays
// sample at uncorrelated depths, which turns the rings of a common sampling depth (wood grain)
// into fine noise, and the sum stays unbiased. Each sample:
//   s = trilinear(volume, (p - origin) / spacing)      NaN: empty space, skipped
//   (c, alphaPerUnit) = table(s);  a = 1 - (1 - alphaPerUnit)^(step / unitDistance)
//   c = shade(c) when TF_SHADING (see rc_shade)
//   C += (1 - A) * a * c;  A += (1 - A) * a             front to back, premultiplied (eqs 3.4/3.5)
//   stop once A >= earlyTermination (TF_EARLY_TERMINATION)
// and the pixel is C + (1 - A) * background, background premultiplied.
//
// Empty-space skipping (TF_SKIP_EMPTY) changes which samples are evaluated, never the sum: a
// sample whose block (rc_block_of) the transfer function makes transparent would composite
// nothing, so the ray jumps to the first lattice sample t_k past the block's exit, less a margin
// for float rounding (rc_block_exit); samples inside the margin are evaluated as usual.

#if TF_SAMPLE_IMAGE
#define RC_VOLUME_PARAM __read_only image3d_t
#define rc_sample_raw(volume, scene, v) tf_sample_image(volume, v)
#else
#define RC_VOLUME_PARAM __global const tf_voxel_t *
#define rc_sample_raw(volume, scene, v) tf_sample_buffer(volume, (scene)->dims, v)
#endif
// 16-bit samples (TF_SAMPLES_UNORM16): the interpolated code back to a scalar, one multiply and
// one add (sampleDecode; contraction is off, so the host's decode rounds the same way).
#if TF_SAMPLES_UNORM16
#define rc_decode(scene, code) ((scene)->decode.x + (code) * (scene)->decode.y)
#else
#define rc_decode(scene, value) (value)
#endif
#define rc_sample(volume, scene, v) rc_decode(scene, rc_sample_raw(volume, scene, v))

// Host layout: RaycastTilePackage and RaycastRayPackage in host/raycast/raycaster.cpp (static_asserts).
typedef struct {
    uint tileX, tileY;  // in tiles
    uint unused0, unused1;
} RaycastTilePackage;

typedef struct {
    uint pixel;   // y * width + x
    uint sample;  // index k of the next sample; 0: the ray is not set up yet
    float tNear;  // box entry, so t_k is computed exactly as in raycast_tiles
    float tFar;   // box exit
    float4 rgba;  // accumulated premultiplied colour and opacity
} RaycastRayPackage;

// The arguments both kernels take after TF_PROCEDURE_PARAMS (host: Raycaster's binder).
//   eye, topLeft, pixelDx, pixelDy  host/core/camera.h's ViewPlane (xyz)
//   boxMin, boxMax                  the world box rays are clipped to
//   volumeOrigin, volumeSpacing     world placement of voxel (0, 0, 0) and the voxel size
//   transferTable                   tableEntries RGBA entries over [tableLo, tableLo + (entries - 1) / tableScale]
//   step                            world distance between samples
//   opacityRatio                    step / TransferFunction::unitDistance
//   background                      premultiplied RGBA
//   shading                         (ambient, diffuse, specular, shininess)
//   lights                          per light: (direction towards the light), (colour * intensity)
//   occupancy, blockCounts          per block of TF_BLOCK_VOXELS^3 voxels (x fastest) 1 when some
//                                   sample in it can be visible; the blocks per axis
//   jitterSeed                      the scene's seed as a Philox key (TF_JITTER)
//   gradients, gradientScale        per voxel the central differences in 16 bits (w = 1: none),
//                                   and the world gradient of 32767 per axis (TF_CACHED_GRADIENT)
//   sampleDecode                    TF_SAMPLES_UNORM16: scalar = x + interpolated code * y
#define RC_SCENE_PARAMS                                                                          \
    __global float4 *output, const uint width, const uint height, const float4 eye,             \
        const float4 topLeft, const float4 pixelDx, const float4 pixelDy, const float4 boxMin,   \
        const float4 boxMax, const float4 volumeOrigin, const float4 volumeSpacing,              \
        const int4 volumeDims, RC_VOLUME_PARAM volume, __global const float4 *transferTable,     \
        const uint tableEntries, const float tableLo, const float tableScale, const float step,  \
        const float opacityRatio, const float earlyTermination, const float4 background,         \
        const float4 shading, __global const float4 *lights, __global const uchar *occupancy,       \
        const int4 blockCounts, const uint2 jitterSeed, __global const short4 *gradients,           \
        const float4 gradientScale, const float2 sampleDecode

// Everything but the volume (an image cannot be a struct member), so helpers take two arguments.
typedef struct {
    float3 eye, topLeft, pixelDx, pixelDy, boxMin, boxMax, origin, spacing;
    int4 dims;
    __global const float4 *table;
    uint tableEntries;
    float tableLo, tableScale, step, opacityRatio, earlyTermination;
    float4 background, shading;
    __global const float4 *lights;
    __global const uchar *occupancy;
    int4 blocks;
    uint2 seed;
    __global const short4 *gradients;
    float3 gradientScale;
    float2 decode;
} rc_scene;

#define RC_SCENE(scene)                                                                          \
    rc_scene scene;                                                                              \
    scene.eye = tf_xyz(eye);                                                                     \
    scene.topLeft = tf_xyz(topLeft);                                                             \
    scene.pixelDx = tf_xyz(pixelDx);                                                             \
    scene.pixelDy = tf_xyz(pixelDy);                                                             \
    scene.boxMin = tf_xyz(boxMin);                                                               \
    scene.boxMax = tf_xyz(boxMax);                                                               \
    scene.origin = tf_xyz(volumeOrigin);                                                         \
    scene.spacing = tf_xyz(volumeSpacing);                                                       \
    scene.dims = volumeDims;                                                                     \
    scene.table = transferTable;                                                                 \
    scene.tableEntries = tableEntries;                                                           \
    scene.tableLo = tableLo;                                                                     \
    scene.tableScale = tableScale;                                                               \
    scene.step = step;                                                                           \
    scene.opacityRatio = opacityRatio;                                                           \
    scene.earlyTermination = earlyTermination;                                                   \
    scene.background = background;                                                               \
    scene.shading = shading;                                                                     \
    scene.lights = lights;                                                                       \
    scene.occupancy = occupancy;                                                                 \
    scene.blocks = blockCounts;                                                                  \
    scene.seed = jitterSeed;                                                                     \
    scene.gradients = gradients;                                                                 \
    scene.gradientScale = tf_xyz(gradientScale);                                                 \
    scene.decode = sampleDecode

/// Thesis eq. 3.1: the unit direction from the eye through the pixel's centre on the view plane.
inline float3 rc_ray_direction(const rc_scene *scene, uint x, uint y) {
    float3 onPlane = scene->topLeft + scene->pixelDx * ((float)x + 0.5f) + scene->pixelDy * ((float)y + 0.5f);
    float3 d = onPlane - scene->eye;
    return d / sqrt(dot(d, d));
}

/// The jitter's stream: the fourth counter word, so it never meets another stream of the seed.
#define RC_JITTER_STREAM 0x4A495454u

/// j of pixel (x, y): where in its first step the ray's samples start (rayStartOffset on the host).
inline float rc_start_offset(const rc_scene *scene, uint x, uint y) {
#if TF_JITTER
    return tf_uniform23(tf_philox4x32_10((uint4)(x, y, 0u, RC_JITTER_STREAM), scene->seed).x);
#else
    return 0.5f;
#endif
}

#if TF_SHADING
/// x^s for x >= 0, the specular exponent. pow() is correctly rounded in PoCL's library through an
/// extended-precision log and exp, which took a fifth of a shaded frame on the CPU (perf, default
/// scene); exp2(s log2 x) is within a few ulp of it, far inside the renderers' tolerance against
/// the double-precision reference, and is the GPUs' fast path too. An integral exponent up to
/// 1024 (the usual shininess; 32 in the default scene) is squared and multiplied instead, at most
/// 10 squarings within about 20 ulp, cheaper still than exp2 and log2 on the CPU. x = 0 is
/// explicit: log2(0) is -inf, and 0 * -inf would be NaN where pow(0, 0) is 1.
inline float rc_specular_power(float x, float s) {
    uint n = (uint)s;
    if ((float)n == s && n <= 1024u) {
        float power = 1.0f, square = x;
        while (n != 0u) {  // no square past the highest bit: it would only underflow
            if (n & 1u) power *= square;
            n >>= 1;
            if (n != 0u) square *= square;
        }
        return power;  // x^0 = 1, also for x = 0, as pow
    }
    return x > 0.0f ? exp2(s * log2(x)) : (s == 0.0f ? 1.0f : 0.0f);
}

/// The Blinn-Phong halfway vector; zero when the light faces the viewer.
inline float3 rc_halfway(float3 toLight, float3 toViewer) { return tf_safe_normalize(toLight + toViewer); }

/// One Blinn-Phong term for a light of `radiance` (colour * intensity) arriving from `toLight`,
/// with the halfway vector rc_halfway(toLight, toViewer).
inline float3 rc_blinn_phong_halfway(const rc_scene *scene, float3 normal, float3 toLight, float3 halfway,
                                     float3 color, float3 radiance) {
    float diffuse = scene->shading.y * fmax(dot(normal, toLight), 0.0f);
    float specular = scene->shading.z * rc_specular_power(fmax(dot(normal, halfway), 0.0f), scene->shading.w);
    return diffuse * color * radiance + specular * radiance;
}

inline float3 rc_blinn_phong(const rc_scene *scene, float3 normal, float3 toLight, float3 toViewer,
                             float3 color, float3 radiance) {
    return rc_blinn_phong_halfway(scene, normal, toLight, rc_halfway(toLight, toViewer), color, radiance);
}

/// The lights' halfway vectors of a ray: the lights are directional and the ray's direction is
/// fixed, so rc_march computes them once per ray rather than once per sample (a normalisation
/// per light and sample, in perf of the default scene).
#define RC_HALFWAYS (TF_LIGHT_COUNT > 0 ? TF_LIGHT_COUNT : 1)
inline void rc_ray_halfways(const rc_scene *scene, float3 toViewer, float3 *halfways) {
#if TF_LIGHT_COUNT == 0
    halfways[0] = rc_halfway(toViewer, toViewer);
#else
    for (int light = 0; light < TF_LIGHT_COUNT; ++light)
        halfways[light] = rc_halfway(tf_xyz(scene->lights[2 * light]), toViewer);
#endif
}

#if TF_CACHED_GRADIENT
/// The cached gradient (host/raycast/gradient_cache.h) at voxel position v: trilinear between the
/// eight voxels tf_sample_buffer reads (tf_cell_at); false when one of them has none.
inline bool rc_cached_gradient(const rc_scene *scene, float3 v, float3 *gradient) {
    tf_cell cell = tf_cell_at(scene->dims, v);
    float3 f = cell.f;
    __global const short4 *g = scene->gradients;
    short4 c000 = g[cell.c[0]], c100 = g[cell.c[1]], c010 = g[cell.c[2]], c110 = g[cell.c[3]];
    short4 c001 = g[cell.c[4]], c101 = g[cell.c[5]], c011 = g[cell.c[6]], c111 = g[cell.c[7]];
    if ((c000.w | c100.w | c010.w | c110.w | c001.w | c101.w | c011.w | c111.w) != 0) return false;
    float3 a000 = convert_float3(c000.xyz), a100 = convert_float3(c100.xyz);
    float3 a010 = convert_float3(c010.xyz), a110 = convert_float3(c110.xyz);
    float3 a001 = convert_float3(c001.xyz), a101 = convert_float3(c101.xyz);
    float3 a011 = convert_float3(c011.xyz), a111 = convert_float3(c111.xyz);
    float3 a00 = a000 + (a100 - a000) * f.x, a10 = a010 + (a110 - a010) * f.x;
    float3 a01 = a001 + (a101 - a001) * f.x, a11 = a011 + (a111 - a011) * f.x;
    float3 a0 = a00 + (a10 - a00) * f.y, a1 = a01 + (a11 - a01) * f.y;
    *gradient = (a0 + (a1 - a0) * f.z) * scene->gradientScale;
    return true;
}
#endif

/// The shading normal at voxel position v, or false when there is none (see rc_shade); shared
/// with cl/illumination.cl, which is compiled after this file.
inline bool rc_surface_normal(RC_VOLUME_PARAM volume, const rc_scene *scene, float3 v, float3 toViewer,
                              float3 *normal) {
    float3 gradient;
#if TF_CACHED_GRADIENT
    if (!rc_cached_gradient(scene, v, &gradient)) return false;
#else
    const float3 dx = (float3)(1.0f, 0.0f, 0.0f), dy = (float3)(0.0f, 1.0f, 0.0f), dz = (float3)(0.0f, 0.0f, 1.0f);
    gradient.x = (rc_sample(volume, scene, v + dx) - rc_sample(volume, scene, v - dx)) / (2.0f * scene->spacing.x);
    gradient.y = (rc_sample(volume, scene, v + dy) - rc_sample(volume, scene, v - dy)) / (2.0f * scene->spacing.y);
    gradient.z = (rc_sample(volume, scene, v + dz) - rc_sample(volume, scene, v - dz)) / (2.0f * scene->spacing.z);
#endif
    float lengthSquared = dot(gradient, gradient);
    if (!(lengthSquared > 0.0f) || isinf(lengthSquared)) return false;
    *normal = -gradient / sqrt(lengthSquared);
    if (dot(*normal, toViewer) < 0.0f) *normal = -*normal;
    return true;
}

/// The colour of a sample lit by the directional lights (or a headlight along the ray).
///
/// The gradient (per sample; TF_CACHED_GRADIENT interpolates the same from a per-volume cache) is a central difference of the interpolated field one voxel either side along
/// each axis, divided by the world distance, so anisotropic spacing gives the world gradient.
/// The normal points against the gradient and is flipped towards the viewer (two-sided
/// lighting: an iso-surface is lit from whichever side it is seen).
/// No usable normal (a zero gradient in a homogeneous region, or a NaN or infinite one next to
/// missing data) leaves the colour unshaded: such a sample has no surface to light, and
/// darkening it to the ambient term would make homogeneous material look black.
/// `halfways` come from rc_ray_halfways.
inline float3 rc_shade(RC_VOLUME_PARAM volume, const rc_scene *scene, float3 v, float3 color, float3 toViewer,
                       const float3 *halfways) {
    float3 normal;
    if (!rc_surface_normal(volume, scene, v, toViewer, &normal)) return color;

    float3 lit = scene->shading.x * color;
#if TF_LIGHT_COUNT == 0
    lit += rc_blinn_phong_halfway(scene, normal, toViewer, halfways[0], color, (float3)(1.0f));
#else
    for (int light = 0; light < TF_LIGHT_COUNT; ++light)
        lit += rc_blinn_phong_halfway(scene, normal, tf_xyz(scene->lights[2 * light]), halfways[light], color,
                                      tf_xyz(scene->lights[2 * light + 1]));
#endif
    return lit;
}
#endif

#if TF_SKIP_EMPTY
/// The block whose voxels tf_sample_buffer reads at voxel position v: the same clamp and floor,
/// so a sample's block is exactly the block of the voxels it interpolates.
inline int3 rc_block_of(const rc_scene *scene, float3 v) {
    float3 upper = (float3)((float)(scene->dims.x - 1), (float)(scene->dims.y - 1), (float)(scene->dims.z - 1));
    float3 clamped = clamp(v, (float3)(0.0f), upper);
    int3 voxel = (int3)((int)clamped.x, (int)clamped.y, (int)clamped.z);  // floor, as in tf_cell_at
    return min(voxel / TF_BLOCK_VOXELS, (int3)(scene->blocks.x - 1, scene->blocks.y - 1, scene->blocks.z - 1));
}

inline bool rc_block_empty(const rc_scene *scene, int3 block) {
    return scene->occupancy[((size_t)block.z * (size_t)scene->blocks.y + (size_t)block.y) * (size_t)scene->blocks.x +
                            (size_t)block.x] == 0;
}

/// The ray parameter before which every sample computed as rc_march computes it lies in `block`:
/// the exit through the block's faces moved inwards by a margin in voxels that covers the float
/// rounding of the sample positions (a few ulps of the largest coordinate involved) and of t.
/// The first and last blocks of an axis extend to infinity there (coordinates are clamped).
inline float rc_block_exit(const rc_scene *scene, float3 direction, int3 block) {
    float3 o = (scene->eye - scene->origin) / scene->spacing;
    float3 d = direction / scene->spacing;
    float margin = 1e-3f + 1e-5f * (fabs(o.x) + fabs(o.y) + fabs(o.z) + (float)(scene->dims.x + scene->dims.y + scene->dims.z));
    float oa[3] = {o.x, o.y, o.z}, da[3] = {d.x, d.y, d.z};
    int ba[3] = {block.x, block.y, block.z}, na[3] = {scene->blocks.x, scene->blocks.y, scene->blocks.z};
    float exit = INFINITY;
    for (int axis = 0; axis < 3; ++axis) {
        if (da[axis] > 0.0f && ba[axis] < na[axis] - 1)
            exit = fmin(exit, ((float)((ba[axis] + 1) * TF_BLOCK_VOXELS) - margin - oa[axis]) / da[axis]);
        if (da[axis] < 0.0f && ba[axis] > 0)
            exit = fmin(exit, ((float)(ba[axis] * TF_BLOCK_VOXELS) + margin - oa[axis]) / da[axis]);
    }
    return exit;
}
#endif

/// Takes the samples k = *sample, ... of one ray, at most `maxSamples` of them, compositing into
/// *rgba; leaves *sample at the next sample to take. Returns true when the ray is finished: its
/// next sample would lie at or past tFar, or its opacity reached the early-termination threshold.
inline bool rc_march(RC_VOLUME_PARAM volume, const rc_scene *scene, float3 direction, float tNear, float tFar,
                     float offset, uint *sample, uint maxSamples, float4 *rgba) {
    float4 accumulated = *rgba;
    float3 toViewer = -direction;
    // The sample's voxel position is eyeVoxel + directionVoxel * t: three multiply-adds instead of
    // three divisions per sample, the form rc_block_exit's margin already assumes.
    float3 eyeVoxel = (scene->eye - scene->origin) / scene->spacing;
    float3 directionVoxel = direction / scene->spacing;
#if TF_SHADING
    float3 halfways[RC_HALFWAYS];
    rc_ray_halfways(scene, toViewer, halfways);
#endif
    uint k = *sample;
    bool finished = false;
    for (uint taken = 0; taken < maxSamples; ++taken, ++k) {
        float t = tNear + ((float)k + offset) * scene->step;
        if (!(t < tFar)) {
            finished = true;
            break;
        }
        float3 v = eyeVoxel + directionVoxel * t;
#if TF_SKIP_EMPTY
        int3 block = rc_block_of(scene, v);
        if (rc_block_empty(scene, block)) {
            // Jump to the first sample at or past the block's (safe) exit; the loop's ++k follows.
            float exit = rc_block_exit(scene, direction, block);
            if (!(exit < tFar)) {  // the rest of the ray lies in the block
                finished = true;
                break;
            }
            float next = ceil((exit - tNear) / scene->step - offset);
            if (next > (float)k + 1.0f) k = (uint)next - 1u;
            continue;
        }
#endif
        float s = rc_sample(volume, scene, v);
        if (isnan(s)) continue;  // missing data is empty space
        float4 classified = tf_lookup_table(scene->table, scene->tableEntries, scene->tableLo, scene->tableScale, s);
#if TF_OPACITY_TABLE
        float alpha = classified.w;  // the table's opacities are corrected for the step
#else
        float alpha = tf_correct_opacity(classified.w, scene->opacityRatio);
#endif
        if (!(alpha > 0.0f)) continue;  // contributes nothing: skip the gradient
        float3 color = tf_xyz(classified);
#if TF_SHADING
        color = rc_shade(volume, scene, v, color, toViewer, halfways);
#endif
        float weight = (1.0f - accumulated.w) * alpha;
        accumulated.x += weight * color.x;
        accumulated.y += weight * color.y;
        accumulated.z += weight * color.z;
        accumulated.w += weight;
#if TF_EARLY_TERMINATION
        if (accumulated.w >= scene->earlyTermination) {
            ++k;
            finished = true;
            break;
        }
#endif
    }
    // Out of budget exactly at the end of the ray: finished now rather than re-emitted empty.
    if (!finished) finished = !(tNear + ((float)k + offset) * scene->step < tFar);
    *sample = k;
    *rgba = accumulated;
    return finished;
}

inline float4 rc_over_background(const rc_scene *scene, float4 rgba) {
    return rgba + (1.0f - rgba.w) * scene->background;
}

#if TF_PACKET > 1 && !TF_SAMPLE_IMAGE
// Ray packets (TF_PACKET rays per work-item, tiles layout, buffer sampling). PoCL runs a
// work-group as a loop over its work-items and vectorises that loop only where the kernel body
// has no loop of its own; the ray march is one, so every sample ran in scalar code (perf of the
// default scene: rc_march, rc_surface_normal and rc_blinn_phong as calls, no ymm register). Here
// one work-item marches TF_PACKET rays of its tile (consecutive pixels in the tile's row order)
// in lockstep as OpenCL vectors, which the CPU compiler maps onto AVX: the arithmetic of a
// sample is shared by the packet, the voxel, table and gradient reads stay one load per lane
// (rc_gather). Each lane takes exactly the samples of the scalar march (the same t_k, block
// jumps, early termination); the float operations are the same but for dot products and the
// opacity correction's exp2/log2, whose vector forms may round differently (test: the image
// within 1e-5 of raycast_tiles).
#define RC_CAT(a, b) a##b
#define RC_XCAT(a, b) RC_CAT(a, b)
#define floatP RC_XCAT(float, TF_PACKET)
#define intP RC_XCAT(int, TF_PACKET)
#define uintP RC_XCAT(uint, TF_PACKET)
#define convert_floatP RC_XCAT(convert_float, TF_PACKET)
#define convert_intP RC_XCAT(convert_int, TF_PACKET)
#define convert_uintP RC_XCAT(convert_uint, TF_PACKET)
#define vloadP RC_XCAT(vload, TF_PACKET)
#define vstoreP RC_XCAT(vstore, TF_PACKET)
#define as_uintP RC_XCAT(as_uint, TF_PACKET)

/// data[index] per lane. OpenCL C has no gather; a loop of scalar loads through private arrays,
/// which the compiler unrolls into loads and inserts.
#if TF_SAMPLES_UNORM16
/// The same for 16-bit codes: the lanes' codes gathered, then converted as one vector (a
/// conversion per lane made the 16-bit march slower than the float one on PoCL), the missing
/// code as NaN (tf_voxel's rule).
#define ushortP RC_XCAT(ushort, TF_PACKET)
#define shortP RC_XCAT(short, TF_PACKET)
inline floatP rc_gather(__global const ushort *data, uintP index) {
    uint indices[TF_PACKET];
    ushort codes[TF_PACKET];
    vstoreP(index, 0, indices);
    for (int lane = 0; lane < TF_PACKET; ++lane) codes[lane] = data[indices[lane]];
    ushortP packed = vloadP(0, codes);
    return select(convert_floatP(packed), (floatP)(NAN), convert_intP(packed == (ushort)TF_MISSING_CODE));
}
#else
inline floatP rc_gather(__global const float *data, uintP index) {
    uint indices[TF_PACKET];
    float values[TF_PACKET];
    vstoreP(index, 0, indices);
    for (int lane = 0; lane < TF_PACKET; ++lane) values[lane] = data[indices[lane]];
    return vloadP(0, values);
}
#endif

/// A packet of points in voxel coordinates.
typedef struct {
    floatP x, y, z;
} rc_points;

/// tf_cell_at per lane: the eight voxels' indices (x fastest, c[1 * dx + 2 * dy + 4 * dz]) and
/// the weights, in the same operations. Indices are 32-bit: the host takes packets only for
/// volumes of fewer than 2^32 voxels.
typedef struct {
    uintP c[8];
    floatP fx, fy, fz;
} rc_cells;

inline rc_cells rc_cells_at(int4 dims, rc_points p) {
    floatP x = clamp(p.x, 0.0f, (float)(dims.x - 1));
    floatP y = clamp(p.y, 0.0f, (float)(dims.y - 1));
    floatP z = clamp(p.z, 0.0f, (float)(dims.z - 1));
    intP x0 = convert_intP(x), y0 = convert_intP(y), z0 = convert_intP(z);  // floor: x >= 0
    rc_cells cells;
    cells.fx = x - convert_floatP(x0);
    cells.fy = y - convert_floatP(y0);
    cells.fz = z - convert_floatP(z0);
    intP x1 = min(x0 + 1, dims.x - 1), y1 = min(y0 + 1, dims.y - 1), z1 = min(z0 + 1, dims.z - 1);
    uint row = (uint)dims.x, slice = (uint)dims.x * (uint)dims.y;
    uintP z0Offset = convert_uintP(z0) * slice, z1Offset = convert_uintP(z1) * slice;
    uintP y0Offset = convert_uintP(y0) * row, y1Offset = convert_uintP(y1) * row;
    uintP ux0 = convert_uintP(x0), ux1 = convert_uintP(x1);
    cells.c[0] = z0Offset + y0Offset + ux0;
    cells.c[1] = z0Offset + y0Offset + ux1;
    cells.c[2] = z0Offset + y1Offset + ux0;
    cells.c[3] = z0Offset + y1Offset + ux1;
    cells.c[4] = z1Offset + y0Offset + ux0;
    cells.c[5] = z1Offset + y0Offset + ux1;
    cells.c[6] = z1Offset + y1Offset + ux0;
    cells.c[7] = z1Offset + y1Offset + ux1;
    return cells;
}

/// Trilinear interpolation of eight corner values, tf_sample_buffer's order of operations.
inline floatP rc_trilinear(const floatP *c, const rc_cells *cells) {
    floatP c00 = c[0] + (c[1] - c[0]) * cells->fx, c10 = c[2] + (c[3] - c[2]) * cells->fx;
    floatP c01 = c[4] + (c[5] - c[4]) * cells->fx, c11 = c[6] + (c[7] - c[6]) * cells->fx;
    floatP c0 = c00 + (c10 - c00) * cells->fy, c1 = c01 + (c11 - c01) * cells->fy;
    return c0 + (c1 - c0) * cells->fz;
}

inline floatP rc_sample_packet(__global const tf_voxel_t *volume, const rc_scene *scene, rc_points p) {
    rc_cells cells = rc_cells_at(scene->dims, p);
    floatP c[8];
    for (int corner = 0; corner < 8; ++corner) c[corner] = rc_gather(volume, cells.c[corner]);
    return rc_decode(scene, rc_trilinear(c, &cells));
}

#if TF_SHADING
/// The shading gradient per lane, rc_surface_normal's; `valid` clears lanes without one.
inline rc_points rc_gradient_packet(__global const tf_voxel_t *volume, const rc_scene *scene, rc_points p, intP *valid) {
    rc_points g;
#if TF_CACHED_GRADIENT
    rc_cells cells = rc_cells_at(scene->dims, p);
    floatP cx[8], cy[8], cz[8];
    intP missing = (intP)(0);
    __global const short *words = (__global const short *)scene->gradients;
    for (int corner = 0; corner < 8; ++corner) {
        uint indices[TF_PACKET];
        float x[TF_PACKET], y[TF_PACKET], z[TF_PACKET];
        int w[TF_PACKET];
        vstoreP(cells.c[corner], 0, indices);
        for (int lane = 0; lane < TF_PACKET; ++lane) {
            short4 voxel = vload4(indices[lane], words);
            x[lane] = (float)voxel.x;
            y[lane] = (float)voxel.y;
            z[lane] = (float)voxel.z;
            w[lane] = voxel.w;
        }
        cx[corner] = vloadP(0, x);
        cy[corner] = vloadP(0, y);
        cz[corner] = vloadP(0, z);
        missing |= vloadP(0, w);
    }
    g.x = rc_trilinear(cx, &cells) * scene->gradientScale.x;
    g.y = rc_trilinear(cy, &cells) * scene->gradientScale.y;
    g.z = rc_trilinear(cz, &cells) * scene->gradientScale.z;
    *valid &= missing == 0;
#else
    rc_points a = p, b = p;
    a.x = p.x + 1.0f;
    b.x = p.x - 1.0f;
    g.x = (rc_sample_packet(volume, scene, a) - rc_sample_packet(volume, scene, b)) / (2.0f * scene->spacing.x);
    a = p, b = p;
    a.y = p.y + 1.0f;
    b.y = p.y - 1.0f;
    g.y = (rc_sample_packet(volume, scene, a) - rc_sample_packet(volume, scene, b)) / (2.0f * scene->spacing.y);
    a = p, b = p;
    a.z = p.z + 1.0f;
    b.z = p.z - 1.0f;
    g.z = (rc_sample_packet(volume, scene, a) - rc_sample_packet(volume, scene, b)) / (2.0f * scene->spacing.z);
#endif
    return g;
}

/// rc_specular_power per lane for one exponent.
inline floatP rc_specular_power_packet(floatP x, float s) {
    uint n = (uint)s;
    if ((float)n == s && n <= 1024u) {
        floatP power = (floatP)(1.0f), square = x;
        while (n != 0u) {
            if (n & 1u) power *= square;
            n >>= 1;
            if (n != 0u) square *= square;
        }
        return power;
    }
    return select(select((floatP)(0.0f), (floatP)(1.0f), (intP)(s == 0.0f ? -1 : 0)), exp2(s * log2(x)), x > 0.0f);
}

/// rc_blinn_phong_halfway per lane: lit += diffuse * color * radiance + specular * radiance.
inline void rc_blinn_phong_packet(const rc_scene *scene, rc_points n, rc_points toLight, rc_points halfway,
                                  const rc_points *color, float3 radiance, rc_points *lit) {
    floatP diffuse = scene->shading.y * fmax(n.x * toLight.x + n.y * toLight.y + n.z * toLight.z, 0.0f);
    floatP specular = scene->shading.z *
        rc_specular_power_packet(fmax(n.x * halfway.x + n.y * halfway.y + n.z * halfway.z, 0.0f), scene->shading.w);
    lit->x += diffuse * color->x * radiance.x + specular * radiance.x;
    lit->y += diffuse * color->y * radiance.y + specular * radiance.y;
    lit->z += diffuse * color->z * radiance.z + specular * radiance.z;
}
#endif

__kernel void raycast_packets(TF_PROCEDURE_PARAMS, RC_SCENE_PARAMS, const uint tileSize) {
    TF_CONTEXT(tf);
    RC_SCENE(scene);
    const float3 eyeVoxel = (scene.eye - scene.origin) / scene.spacing;
    TF_FOR_EACH_GROUP_PACKAGE(tf, i) {
        RaycastTilePackage tile = *(__global const RaycastTilePackage *)tf_package(&tf, i);
        // The packet's rays: set up per lane with raycast_tiles' functions.
        float dx[TF_PACKET], dy[TF_PACKET], dz[TF_PACKET], nearArray[TF_PACKET], farArray[TF_PACKET];
        float offsetArray[TF_PACKET];
        int liveArray[TF_PACKET];
        uint pixelArray[TF_PACKET];
#if TF_SHADING
        float vx[TF_PACKET], vy[TF_PACKET], vz[TF_PACKET];
        float hx[RC_HALFWAYS][TF_PACKET], hy[RC_HALFWAYS][TF_PACKET], hz[RC_HALFWAYS][TF_PACKET];
#endif
        for (int lane = 0; lane < TF_PACKET; ++lane) {
            uint inTile = (uint)get_local_id(0) * TF_PACKET + (uint)lane;
            uint x = tile.tileX * tileSize + inTile % tileSize;
            uint y = tile.tileY * tileSize + inTile / tileSize;
            bool pixel = inTile < tileSize * tileSize && x < width && y < height;
            float3 direction = pixel ? rc_ray_direction(&scene, x, y) : (float3)(0.0f, 0.0f, 1.0f);
            float tNear = 0.0f, tFar = 0.0f;
            bool hit = pixel && tf_intersect_box(scene.eye, direction, scene.boxMin, scene.boxMax, &tNear, &tFar);
            float3 directionVoxel = direction / scene.spacing;
            dx[lane] = directionVoxel.x;
            dy[lane] = directionVoxel.y;
            dz[lane] = directionVoxel.z;
            nearArray[lane] = tNear;
            farArray[lane] = tFar;
            offsetArray[lane] = pixel ? rc_start_offset(&scene, x, y) : 0.5f;
            liveArray[lane] = hit ? -1 : 0;
            pixelArray[lane] = pixel ? y * width + x : UINT_MAX;
#if TF_SHADING
            float3 laneHalfways[RC_HALFWAYS];
            rc_ray_halfways(&scene, -direction, laneHalfways);
            for (int h = 0; h < RC_HALFWAYS; ++h) {
                hx[h][lane] = laneHalfways[h].x;
                hy[h][lane] = laneHalfways[h].y;
                hz[h][lane] = laneHalfways[h].z;
            }
            vx[lane] = -direction.x;  // toViewer in world units, as the scalar march has it
            vy[lane] = -direction.y;
            vz[lane] = -direction.z;
#endif
        }
        rc_points dir = {vloadP(0, dx), vloadP(0, dy), vloadP(0, dz)};
        const floatP tNear = vloadP(0, nearArray), tFar = vloadP(0, farArray), offset = vloadP(0, offsetArray);
        intP active = vloadP(0, liveArray);
#if TF_SHADING
        const rc_points toViewer = {vloadP(0, vx), vloadP(0, vy), vloadP(0, vz)};
#endif
        floatP r = (floatP)(0.0f), g = (floatP)(0.0f), b = (floatP)(0.0f), a = (floatP)(0.0f);
        uintP k = (uintP)(0u);
        while (any(active)) {
            floatP t = tNear + (convert_floatP(k) + offset) * scene.step;
            active &= t < tFar;
            rc_points v = {eyeVoxel.x + dir.x * t, eyeVoxel.y + dir.y * t, eyeVoxel.z + dir.z * t};
            intP sampled = active;
            uintP next = k + 1u;
#if TF_SKIP_EMPTY
            {
                // rc_block_of, rc_block_empty and rc_block_exit per lane.
                intP bx = min(convert_intP(clamp(v.x, 0.0f, (float)(scene.dims.x - 1))) / TF_BLOCK_VOXELS, scene.blocks.x - 1);
                intP by = min(convert_intP(clamp(v.y, 0.0f, (float)(scene.dims.y - 1))) / TF_BLOCK_VOXELS, scene.blocks.y - 1);
                intP bz = min(convert_intP(clamp(v.z, 0.0f, (float)(scene.dims.z - 1))) / TF_BLOCK_VOXELS, scene.blocks.z - 1);
                uint blockIndex[TF_PACKET];
                int occupied[TF_PACKET];
                vstoreP(convert_uintP((bz * scene.blocks.y + by) * scene.blocks.x + bx), 0, blockIndex);
                for (int lane = 0; lane < TF_PACKET; ++lane) occupied[lane] = scene.occupancy[blockIndex[lane]] != 0 ? -1 : 0;
                intP empty = active & ~vloadP(0, occupied);
                if (any(empty)) {
                    float margin = 1e-3f + 1e-5f * (fabs(eyeVoxel.x) + fabs(eyeVoxel.y) + fabs(eyeVoxel.z) +
                                                    (float)(scene.dims.x + scene.dims.y + scene.dims.z));
                    floatP exit = (floatP)(INFINITY);
                    exit = select(exit, fmin(exit, (convert_floatP((bx + 1) * TF_BLOCK_VOXELS) - margin - eyeVoxel.x) / dir.x),
                                  dir.x > 0.0f & bx < scene.blocks.x - 1);
                    exit = select(exit, fmin(exit, (convert_floatP(bx * TF_BLOCK_VOXELS) + margin - eyeVoxel.x) / dir.x),
                                  dir.x < 0.0f & bx > 0);
                    exit = select(exit, fmin(exit, (convert_floatP((by + 1) * TF_BLOCK_VOXELS) - margin - eyeVoxel.y) / dir.y),
                                  dir.y > 0.0f & by < scene.blocks.y - 1);
                    exit = select(exit, fmin(exit, (convert_floatP(by * TF_BLOCK_VOXELS) + margin - eyeVoxel.y) / dir.y),
                                  dir.y < 0.0f & by > 0);
                    exit = select(exit, fmin(exit, (convert_floatP((bz + 1) * TF_BLOCK_VOXELS) - margin - eyeVoxel.z) / dir.z),
                                  dir.z > 0.0f & bz < scene.blocks.z - 1);
                    exit = select(exit, fmin(exit, (convert_floatP(bz * TF_BLOCK_VOXELS) + margin - eyeVoxel.z) / dir.z),
                                  dir.z < 0.0f & bz > 0);
                    active &= ~(empty & !(exit < tFar));  // the rest of the ray lies in the block
                    floatP jump = ceil((exit - tNear) / scene.step - offset);
                    next = select(next, convert_uintP(jump), empty & jump > convert_floatP(k) + 1.0f);
                    sampled &= ~empty;
                }
            }
#endif
            if (any(sampled)) {
                floatP s = rc_sample_packet(volume, &scene, v);
                sampled &= !isnan(s);
                s = select((floatP)(scene.tableLo), s, sampled);  // no lookup of a NaN
                // tf_lookup_table per lane.
                floatP u = clamp((s - scene.tableLo) * scene.tableScale, 0.0f, (float)(scene.tableEntries - 1));
                uintP i0 = convert_uintP(u);
                uintP i1 = min(i0 + 1u, scene.tableEntries - 1u);
                floatP f = u - convert_floatP(i0);
                uint lower[TF_PACKET], upper[TF_PACKET];
                float weights[TF_PACKET];
                vstoreP(f, 0, weights);
                float cr[TF_PACKET], cg[TF_PACKET], cb[TF_PACKET], ca[TF_PACKET];
                vstoreP(i0, 0, lower);
                vstoreP(i1, 0, upper);
                for (int lane = 0; lane < TF_PACKET; ++lane) {
                    float4 lo = scene.table[lower[lane]], hi = scene.table[upper[lane]];
                    float4 entry = lo + (hi - lo) * weights[lane];
                    cr[lane] = entry.x;
                    cg[lane] = entry.y;
                    cb[lane] = entry.z;
                    ca[lane] = entry.w;
                }
                rc_points color = {vloadP(0, cr), vloadP(0, cg), vloadP(0, cb)};
                floatP alphaPerUnit = vloadP(0, ca);
#if TF_OPACITY_TABLE
                floatP alpha = alphaPerUnit;
#else
                floatP alpha = select(select(1.0f - exp2(scene.opacityRatio * log2(1.0f - alphaPerUnit)), (floatP)(1.0f),
                                             alphaPerUnit >= 1.0f),
                                      (floatP)(0.0f), !(alphaPerUnit > 0.0f));
#endif
                intP contributes = sampled & alpha > 0.0f;
                if (any(contributes)) {
#if TF_SHADING
                    intP valid = contributes;
                    rc_points gradient = rc_gradient_packet(volume, &scene, v, &valid);
                    floatP lengthSquared = gradient.x * gradient.x + gradient.y * gradient.y + gradient.z * gradient.z;
                    valid &= lengthSquared > 0.0f & !isinf(lengthSquared);
                    if (any(valid)) {
                        floatP length = sqrt(lengthSquared);
                        rc_points n = {-gradient.x / length, -gradient.y / length, -gradient.z / length};
                        intP away = n.x * toViewer.x + n.y * toViewer.y + n.z * toViewer.z < 0.0f;
                        n.x = select(n.x, -n.x, away);
                        n.y = select(n.y, -n.y, away);
                        n.z = select(n.z, -n.z, away);
                        rc_points lit = {scene.shading.x * color.x, scene.shading.x * color.y, scene.shading.x * color.z};
#if TF_LIGHT_COUNT == 0
                        rc_points halfway = {vloadP(0, hx[0]), vloadP(0, hy[0]), vloadP(0, hz[0])};
                        rc_blinn_phong_packet(&scene, n, toViewer, halfway, &color, (float3)(1.0f), &lit);
#else
                        for (int light = 0; light < TF_LIGHT_COUNT; ++light) {
                            float3 toLight = tf_xyz(scene.lights[2 * light]);
                            rc_points towards = {(floatP)(toLight.x), (floatP)(toLight.y), (floatP)(toLight.z)};
                            rc_points halfway = {vloadP(0, hx[light]), vloadP(0, hy[light]), vloadP(0, hz[light])};
                            rc_blinn_phong_packet(&scene, n, towards, halfway, &color, tf_xyz(scene.lights[2 * light + 1]), &lit);
                        }
#endif
                        color.x = select(color.x, lit.x, valid);
                        color.y = select(color.y, lit.y, valid);
                        color.z = select(color.z, lit.z, valid);
                    }
#endif
                    floatP weight = (1.0f - a) * alpha;
                    r = select(r, r + weight * color.x, contributes);
                    g = select(g, g + weight * color.y, contributes);
                    b = select(b, b + weight * color.z, contributes);
                    a = select(a, a + weight, contributes);
#if TF_EARLY_TERMINATION
                    active &= ~(contributes & a >= scene.earlyTermination);
#endif
                }
            }
            k = next;
        }
        float outR[TF_PACKET], outG[TF_PACKET], outB[TF_PACKET], outA[TF_PACKET];
        vstoreP(r, 0, outR);
        vstoreP(g, 0, outG);
        vstoreP(b, 0, outB);
        vstoreP(a, 0, outA);
        for (int lane = 0; lane < TF_PACKET; ++lane)
            if (pixelArray[lane] != UINT_MAX)
                output[pixelArray[lane]] =
                    rc_over_background(&scene, (float4)(outR[lane], outG[lane], outB[lane], outA[lane]));
    }
}
#endif

__kernel void raycast_tiles(TF_PROCEDURE_PARAMS, RC_SCENE_PARAMS, const uint tileSize) {
    TF_CONTEXT(tf);
    RC_SCENE(scene);
    TF_FOR_EACH_GROUP_PACKAGE(tf, i) {
        RaycastTilePackage tile = *(__global const RaycastTilePackage *)tf_package(&tf, i);
        uint x = tile.tileX * tileSize + (uint)get_local_id(0) % tileSize;
        uint y = tile.tileY * tileSize + (uint)get_local_id(0) / tileSize;
        if (x >= width || y >= height) continue;  // a partial tile at the image's right or bottom edge

        float3 direction = rc_ray_direction(&scene, x, y);
        float tNear, tFar;
        float4 rgba = (float4)(0.0f);
        if (tf_intersect_box(scene.eye, direction, scene.boxMin, scene.boxMax, &tNear, &tFar)) {
            uint sample = 0;
            rc_march(volume, &scene, direction, tNear, tFar, rc_start_offset(&scene, x, y), &sample, UINT_MAX, &rgba);
        }
        output[(size_t)y * width + x] = rc_over_background(&scene, rgba);
    }
}

// The rays layout emits into its own queue, so it exists only in a graph that names a
// procedure raycast_rays (the dispatcher defines TF_PROC_<name> for every procedure).
#ifdef TF_PROC_raycast_rays
__kernel void raycast_rays(TF_PROCEDURE_PARAMS, RC_SCENE_PARAMS, const uint samplesPerPackage) {
    TF_CONTEXT(tf);
    RC_SCENE(scene);
    TF_FOR_EACH_PACKAGE(tf, i) {
        RaycastRayPackage ray = *(__global const RaycastRayPackage *)tf_package(&tf, i);
        uint x = ray.pixel % width, y = ray.pixel / width;
        float3 direction = rc_ray_direction(&scene, x, y);
        if (ray.sample == 0) {
            // The box is clipped on the device, in the same float arithmetic as raycast_tiles.
            ray.rgba = (float4)(0.0f);
            if (!tf_intersect_box(scene.eye, direction, scene.boxMin, scene.boxMax, &ray.tNear, &ray.tFar)) {
                output[ray.pixel] = scene.background;
                continue;
            }
        }
        bool finished = rc_march(volume, &scene, direction, ray.tNear, ray.tFar, rc_start_offset(&scene, x, y),
                                 &ray.sample, samplesPerPackage, &ray.rgba);
        if (finished) {
            output[ray.pixel] = rc_over_background(&scene, ray.rgba);
            continue;
        }
        uint base;
        if (!tf_reserve(&tf, TF_PROC_raycast_rays, 1, &base)) {
            tf_defer(&tf, i);  // the input record is untouched, so it reruns from the same state
            continue;
        }
        *(__global RaycastRayPackage *)tf_slot(&tf, TF_PROC_raycast_rays, base) = ray;
    }
}
#endif
