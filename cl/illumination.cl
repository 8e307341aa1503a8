// Volume ray casting with global illumination: an image-plane-sweep deep shadow map (thesis
// sections 2.3.1.3, 3.2.1 and Algorithms 1-3, after Sundén, Ynnerman and Ropinski 2011), as two
// dispatcher procedures that evaluate the same discrete sum:
//
//   illumination_packages  one work-group of TF_ILLUMINATION_GROUP_SIZE (n * 32) work-items per
//                          package = one scan-line fragment (or group of
//                          TF_ILLUMINATION_MERGE_FRAGMENTS); the group samples one ray in parallel,
//                          bin k on work-item k mod TF_ILLUMINATION_GROUP_SIZE, and composites with an order-preserving reduction (thesis figure 3.2,
//                          radix 8); the package advances pixelsPerPackage pixels of its
//                          fragment, then re-emits itself.
//   illumination_sweep     the baseline: one package per chunk of a scan line and scan-line
//                          advance, one work-item per pixel (per group of merged fragments)
//                          marching its whole ray; the chunk re-emits itself for the next line,
//                          so one generation (launch) per line.
//
// Needs cl/common.cl and cl/raycast.cl before it (RC_SCENE_PARAMS, rc_scene, rc_blinn_phong).
// host/illumination/illumination_reference.cpp evaluates the same sum in double precision; the geometry
// below comes from host/illumination/illumination_setup.cpp, shared by both.
//
// THE DISCRETE MODEL
//
// Lights. Opacity never depends on lighting, so front-to-back compositing is linear in the
// sample colours: the image is rendered as one sweep (pass) per light, each with its own scan
// direction and shadow arrays, and the passes' colours are summed (host/illumination/illumination.cpp).
// Pass l shades with light l alone, scaled by the light arriving through its own shadow map;
// pass 0 also carries the ambient term and the background, and its opacity is the pixel's
// (every pass composites the same opacities). With shading off (no lights shade) there is one
// pass per light all the same, each contributing c * arriving / lights, so the unshaded colour
// is c times the mean of the lights' arriving light; with no light at all there is one pass,
// the headlight's. Below, "the light" is the light of the pass.
//
// Geometry (host). L is the unit direction the pass's light travels (the headlight when there
// is none), w the unit view direction. Its projection on the image plane,
// in pixel units, is the scan direction: pixels are swept away from the light, so every pixel
// is reached after the pixels its light came through. Fragments are digital lines along it: a
// step advances one pixel along the major axis (the larger component of the direction; +x or
// -x, +y or -y after its sign) and offsets[s] = floor(s * slope + 0.5) pixels along the minor
// axis (|slope| <= 1, Bresenham). Fragment j at step s is the pixel (major(s), j + base +
// offsets[s]); each pixel of the image belongs to exactly one fragment, and fragments that start
// or end outside the image have virtual pixels that are skipped (thesis figures 3.4, 3.5).
//
// Depth. Every ray samples the same view-depth planes z_k = zNear + (k + 0.5) * dz, k < bins,
// where [zNear, zFar] is the box's extent along w (zNear clamped to 0 for a camera inside),
// dz = step * <w, corner ray> and bins = ceil((zFar - zNear) / dz) (thesis eqs 3.6, 3.7). Ray i
// therefore steps dz / <w, dir_i> (eqs 3.8-3.10): the corner ray steps `step`, central rays
// less, and sample k of every ray is bin k of its shadow array (stored bin
// k / TF_ILLUMINATION_MERGE_DEPTH, see below): writes never conflict.
//
// Shadow buffer. Per group of m = TF_ILLUMINATION_MERGE_FRAGMENTS adjacent fragments (fragments
// g * m ... g * m + m - 1, thesis 7.1.1's "combine 2 fragments of the shadow map"; 1 by default) a
// 1-D array S of storedBins = ceil(bins / d) float4, d = TF_ILLUMINATION_MERGE_DEPTH (premultiplied
// colour and opacity of the medium the light crossed), double-buffered by step parity. Stored bin
// j holds the mean of what the samples k in [j * d, (j + 1) * d) of the group's rays wrote (the
// shadow-array resolution: 1 / d bins per sample, eq 3.7's depth scaled by it); S read at the
// fractional sample position q is the stored array at (q + 0.5) / d - 0.5, linearly interpolated between its two nearest bins, and bins outside the array are clear
// (light from outside the box's depth range is unattenuated). With both merges 1 bin k is sample
// k. A group is in the image at a step when any of its fragments is; pixel p = step s of a member
// reads the group's array of step s - 1 when the group was in the image there (else the light
// from the previous ray is clear).
//
// Light transport into sample k of ray p. d = +1 when the light travels away from the eye
// (<L, w> >= 0; the light enters a ray at its near end), else -1: the sample upstream of k on the
// same ray is k - d. At view depth z neighbouring rays of a fragment are z * a apart along the scan
// direction (a: the mean view-plane advance per step, |major pixel step| / |major component of the
// scan direction|, the same for axis and diagonal Bresenham steps so that the read depth does not
// alternate with them). Traced back from (p, z_k) against L, the light meets either the previous
// ray p' or the upstream depth plane z_{k-d} first; rate = <scan direction, L - <L, w> w> / a is
// its lateral speed in rays per unit of light travel times the view depth, reach = z_k |<L, w>|,
// budget = dz * rate (reach / budget = delta: bins the light crosses between two rays):
//   delta <= 1 (reach <= budget): the light comes from p' at the fractional sample position
//     q = k - d * delta, after travelling l = z_k / rate; Sin = S_p'(q).
//   delta > 1: it comes from the upstream plane at the fraction f = budget / reach of the way
//     from p to p', after travelling l = dz / |<L, w>|; Sin = (1 - f) * W_p[k - d] + f * S_p'(k - d),
//     W_p[k - d] being what the upstream sample of the same ray wrote (clear beyond the ray's ends).
// The two agree at delta = 1 (Sin = S_p'(k - d), l = dz / |<L, w>|), so the image is continuous in
// the light direction. A light along the view axis (rate = 0, the sweep then runs along +x) has
// f = 0 everywhere: pure transport along each ray's own samples, front to back for a headlight,
// back to front for light from behind; near-axis lights converge to it as f ~ angle. The host
// never divides by the projection, so no direction gives a division by zero or a NaN.
// Sample k of p (position eye + dir * z_k / <w, dir>) inside the box with a finite scalar s:
//   (c, alphaPerUnit) = table(s)
//   a      = 1 - (1 - alphaPerUnit)^((dz / <w, dir>) / unitDistance)    view step (eq 3.9)
//   aLight = 1 - (1 - alphaPerUnit)^(l / unitDistance)                   light path into it
//   arriving = (1 - Sin.a) + scattering * Sin.rgb                         light left, per channel
//   lit = [pass 0] ambient * c + Blinn-Phong(c) of the pass's light scaled by `arriving`
//         (no usable gradient, or shading off: lit = c * arriving / passes)
//   pixel layer (lit * a, a), composited in k, front to back (eqs 3.4, 3.5)
//   written W_p[k] = Sin + (1 - Sin.a) * aLight * (c, 1)                 back to front from the light
// Any other bin (outside the box, missing data, zero opacity) writes W_p[k] = Sin: light crosses
// empty space unattenuated. With TF_SKIP_EMPTY a bin in a block the transfer function makes
// transparent is known empty without sampling it (the same image). The ray is walked in light order (k ascending for d = +1, descending
// for d = -1, the pixel then composited back to front, the same sum); stored bins receive the
// mean of the W of the group's in-image rays (see above). The pass's pixel is the composite,
// plus (1 - A) * background in pass 0. Early ray termination is off: the shadow must propagate
// behind opaque samples too.
//
// The scheme is a first-order semi-Lagrangian transport of light from ray to neighbouring ray
// and along rays; it converges as steps and pixels shrink together, for orthographic views and
// for perspective views with light perpendicular to w (the thesis' light from above is that case).
// Known approximations: the scan direction is the projection of L at the image centre (the
// thesis' parallel scan lines), so off-centre light drifts radially by up to <L, w> * tan(fov / 2)
// of its lateral motion (the footprint tests need 3 pixels of margin for oblique lights, 1 for
// light in the image plane); transport along a ray follows the ray, not L, so off-centre rays of
// a near-axis light see their own samples where L would cross the neighbouring ones (exact for
// the central ray); the sweep direction and the fragments carry light along the scan direction
// only, so fragments never exchange light (streaks along the light in noisy data); only frustum
// content casts shadows.
//
// Feature defines (each with a default so the file compiles alone):
//   TF_ILLUMINATION_GROUP_SIZE        work-items per package of illumination_packages, a power of two;
//                                     1: the work-item marches the package's rays (il_march, the CPU form).
//   TF_ILLUMINATION_MERGE_FRAGMENTS   adjacent fragments sharing one package and shadow array (1, 2, 4).
//   TF_ILLUMINATION_MERGE_DEPTH       ray samples per stored shadow bin (1, 2, 4, 8).

#ifndef TF_ILLUMINATION_GROUP_SIZE
#define TF_ILLUMINATION_GROUP_SIZE 64
#endif
#ifndef TF_ILLUMINATION_MERGE_FRAGMENTS
#define TF_ILLUMINATION_MERGE_FRAGMENTS 1
#endif
#ifndef TF_ILLUMINATION_MERGE_DEPTH
#define TF_ILLUMINATION_MERGE_DEPTH 1
#endif

// Host layouts: IlluminationPackage and IlluminationLinePackage in host/illumination/illumination.cpp.
typedef struct {
    uint group;  // fragments group * TF_ILLUMINATION_MERGE_FRAGMENTS + m
    uint step;   // the first step this package renders
    uint unused0, unused1;
} IlluminationPackage;

typedef struct {
    uint chunk;  // groups chunk * get_local_size(0) + lane
    uint step;
    uint unused0, unused1;
} IlluminationLinePackage;

// The arguments after RC_SCENE_PARAMS (host: GlobalIlluminator's binder).
//   shadow       2 * groups * storedBins float4: [parity][group][stored bin]
//   stepOffsets  per step: the Bresenham minor offset
//   stepRate     per step: the light's lateral rate (see "Light transport"); 0 along the axis
//   sweep        (major is x, major sign, major size, minor size)
//   fragments    (base, count, bins, storedBins)
//   depth        (zNear, dz, <L, w>, 1 / unitDistance)
//   forward      (w, scattering)
//   pass         (the pass's light, 1 in pass 0 (ambient, background) else 0, passes, groups)
#define IL_PARAMS                                                                                \
    __global float4 *shadow, __global const int *stepOffsets, __global const float *stepRate,    \
        const int4 sweep, const int4 fragments, const float4 depth, const float4 forward, const int4 pass

typedef struct {
    __global const int *offsets;
    __global const float *rate;
    int4 sweep, fragments;
    float4 depth;
    float3 forward;
    float scattering;
    int4 pass;
} il_geometry;

#define IL_GEOMETRY(g)                                                                           \
    il_geometry g;                                                                               \
    g.offsets = stepOffsets;                                                                     \
    g.rate = stepRate;                                                                           \
    g.sweep = sweep;                                                                             \
    g.fragments = fragments;                                                                     \
    g.depth = depth;                                                                             \
    g.forward = tf_xyz(forward);                                                                 \
    g.scattering = forward.w;                                                                    \
    g.pass = pass

/// ShadowGeometry::pixel: the pixel of `fragment` at `step`, false outside the image.
inline bool il_pixel(const il_geometry *g, int fragment, int step, uint *x, uint *y) {
    if (step < 0 || step >= g->sweep.z || fragment >= g->fragments.y) return false;
    int major = g->sweep.y > 0 ? step : g->sweep.z - 1 - step;
    int minor = fragment + g->fragments.x + g->offsets[step];
    if (minor < 0 || minor >= g->sweep.w) return false;
    *x = (uint)(g->sweep.x ? major : minor);
    *y = (uint)(g->sweep.x ? minor : major);
    return true;
}

/// ShadowGeometry::groupInImage: some fragment of the group has its pixel in the image.
inline bool il_group_in_image(const il_geometry *g, int group, int step) {
    uint x, y;
    bool any = false;
    for (int m = 0; m < TF_ILLUMINATION_MERGE_FRAGMENTS; ++m)
        any = any || il_pixel(g, group * TF_ILLUMINATION_MERGE_FRAGMENTS + m, step, &x, &y);
    return any;
}

inline __global float4 *il_array(__global float4 *shadow, const il_geometry *g, int step, int group) {
    return shadow + ((size_t)(step & 1) * (size_t)g->pass.w + (size_t)group) * (size_t)g->fragments.w;
}

/// S at the fractional sample position q: linear between the two nearest stored bins; bins
/// outside the array are clear.
inline float4 il_read(__global const float4 *array, int storedBins, float q) {
#if TF_ILLUMINATION_MERGE_DEPTH != 1
    q = (q + 0.5f) / (float)TF_ILLUMINATION_MERGE_DEPTH - 0.5f;
#endif
    if (!(q > -1.0f && q < (float)storedBins)) return (float4)(0.0f);
    float base = floor(q);
    int i0 = (int)base;
    float f = q - base;
    float4 a = i0 >= 0 ? array[i0] : (float4)(0.0f);
    float4 b = i0 + 1 < storedBins ? array[i0 + 1] : (float4)(0.0f);
    return a + (b - a) * f;
}

/// Front layer over back layer, both premultiplied: associative, so the parallel reduction keeps
/// the ray's order.
inline float4 il_over(float4 front, float4 back) {
    float transmit = 1.0f - front.w;
    return (float4)(front.x + transmit * back.x, front.y + transmit * back.y, front.z + transmit * back.z,
                    front.w + transmit * back.w);
}

/// -1 when the light travels towards the eye: rays are walked from their far end.
inline int il_light_order(const il_geometry *g) { return g->depth.z >= 0.0f ? 1 : -1; }

inline float il_depth(const il_geometry *g, int k) { return g->depth.x + ((float)k + 0.5f) * g->depth.y; }

/// "Light transport": Sin = keep * W_p[k - d] + fromPrevious, the light crossing `path`.
typedef struct {
    float4 fromPrevious;
    float keep;
    float path;
} il_inflow;

__attribute__((always_inline)) inline il_inflow il_inflow_at(const il_geometry *g, __global const float4 *previous, bool upstream, float rate, int k) {
    const float z = il_depth(g, k);
    const float lightDepth = fabs(g->depth.z);
    const float reach = z * lightDepth, budget = g->depth.y * rate;
    const int order = il_light_order(g);
    il_inflow inflow;
    if (reach <= budget) {  // budget > 0 here: rate = 0 only for lights along the axis (reach > 0)
        inflow.keep = 0.0f;
        inflow.path = z / rate;
        inflow.fromPrevious = upstream ? il_read(previous, g->fragments.w, (float)k - (float)order * (reach / budget))
                                   : (float4)(0.0f);
    } else {
        const float f = budget / reach;
        inflow.keep = 1.0f - f;
        inflow.path = g->depth.y / lightDepth;
        inflow.fromPrevious = upstream ? f * il_read(previous, g->fragments.w, (float)(k - order)) : (float4)(0.0f);
    }
    return inflow;
}

/// rc_shade restricted to the pass's light (or the headlight), scaled by the light arriving
/// through its shadow map; the ambient term in pass 0 only.
inline float3 il_shade(RC_VOLUME_PARAM volume, const rc_scene *scene, const il_geometry *g, float3 v, float3 color,
                       float3 toViewer, float3 arriving) {
    const float3 unshaded = color * arriving / (float)g->pass.z;  // exact for one pass
#if TF_SHADING
    float3 normal;
    if (!rc_surface_normal(volume, scene, v, toViewer, &normal)) return unshaded;

    float3 lit = g->pass.y ? scene->shading.x * color : (float3)(0.0f);
#if TF_LIGHT_COUNT == 0
    lit += rc_blinn_phong(scene, normal, toViewer, toViewer, color, arriving);
#else
    const int light = g->pass.x;
    lit += rc_blinn_phong(scene, normal, tf_xyz(scene->lights[2 * light]), toViewer, color,
                          tf_xyz(scene->lights[2 * light + 1]) * arriving);
#endif
    return lit;
#else
    return unshaded;
#endif
}

/// The pass's pixel: over the background in pass 0; later passes add colour only.
inline float4 il_pass_pixel(const rc_scene *scene, const il_geometry *g, float4 accumulated) {
    return g->pass.y ? rc_over_background(scene, accumulated) : accumulated;
}

/// Sample k of one ray: its view opacity and, for the light, (colour, aLight); all zero when
/// it is empty (outside the box, missing data, zero opacity).
typedef struct {
    float alpha;
    float4 light;  // (c, aLight)
    float3 v;      // voxel position
} il_sample;

__attribute__((always_inline)) inline il_sample il_sample_at(RC_VOLUME_PARAM volume, const rc_scene *scene, const il_geometry *g, float3 direction,
                              float cosView, int k, float path) {
    il_sample sample;
    sample.alpha = 0.0f;
    sample.light = (float4)(0.0f);
    sample.v = (float3)(0.0f);
    float3 p = scene->eye + direction * (il_depth(g, k) / cosView);
    if (all(p >= scene->boxMin) && all(p <= scene->boxMax)) {
        float3 v = (p - scene->origin) / scene->spacing;
#if TF_SKIP_EMPTY
        // A block the transfer function makes transparent: the sample would be empty (see
        // host/raycast/empty_space.h), so neither the volume nor the table is read.
        if (rc_block_empty(scene, rc_block_of(scene, v))) return sample;
#endif
        float s = rc_sample(volume, scene, v);
        if (!isnan(s)) {
            float4 classified = tf_lookup_table(scene->table, scene->tableEntries, scene->tableLo, scene->tableScale, s);
            float alpha = tf_correct_opacity(classified.w, g->depth.y / cosView * g->depth.w);
            if (alpha > 0.0f) {
                sample.alpha = alpha;
                sample.v = v;
                sample.light = (float4)(tf_xyz(classified), tf_correct_opacity(classified.w, path * g->depth.w));
            }
        }
    }
    return sample;
}

/// W = Sin + (1 - Sin.a) * aLight * (c, 1); Sin unchanged for an empty sample (aLight = 0).
inline float4 il_written(float4 inflow, float4 sampleLight) {
    float weight = (1.0f - inflow.w) * sampleLight.w;
    return (float4)(inflow.x + weight * sampleLight.x, inflow.y + weight * sampleLight.y, inflow.z + weight * sampleLight.z,
                    inflow.w + weight);
}

/// The sample's premultiplied layer for the pixel, lit by Sin.
inline float4 il_layer(RC_VOLUME_PARAM volume, const rc_scene *scene, const il_geometry *g, float3 direction,
                       const il_sample *sample, float4 inflow) {
    if (!(sample->alpha > 0.0f)) return (float4)(0.0f);
    float3 arriving = (float3)(1.0f - inflow.w) + g->scattering * tf_xyz(inflow);
    float3 lit = il_shade(volume, scene, g, sample->v, tf_xyz(sample->light), -direction, arriving);
    return (float4)(lit.x * sample->alpha, lit.y * sample->alpha, lit.z * sample->alpha, sample->alpha);
}

/// The group's members at `step`: pixel, ray direction and <w, dir>; false outside the image.
typedef struct {
    bool inImage[TF_ILLUMINATION_MERGE_FRAGMENTS];
    uint x[TF_ILLUMINATION_MERGE_FRAGMENTS], y[TF_ILLUMINATION_MERGE_FRAGMENTS];
    float3 direction[TF_ILLUMINATION_MERGE_FRAGMENTS];
    float cosView[TF_ILLUMINATION_MERGE_FRAGMENTS];
    int count;
} il_members;

inline void il_members_at(const rc_scene *scene, const il_geometry *g, int group, int step, il_members *members) {
    members->count = 0;
    for (int m = 0; m < TF_ILLUMINATION_MERGE_FRAGMENTS; ++m) {
        uint x = 0, y = 0;
        members->inImage[m] = il_pixel(g, group * TF_ILLUMINATION_MERGE_FRAGMENTS + m, step, &x, &y);
        members->x[m] = x;
        members->y[m] = y;
        members->direction[m] = rc_ray_direction(scene, x, y);
        members->cosView[m] = dot(members->direction[m], g->forward);
        if (members->inImage[m]) ++members->count;
    }
}

/// Composites partial[0 .. TF_ILLUMINATION_GROUP_SIZE) in order into partial[0]: radix-8 levels, each work-item
/// of a level compositing 8 consecutive runs, so a group of 64 needs 2 barriers rather than a
/// binary tree's 6 (barriers dominate on CPU drivers; on GPUs the runs are short). Expects the
/// group's writes to partial fenced; ends with a barrier.
inline void il_reduce(__local float4 *partial, int lane) {
    for (int width = 1; width < TF_ILLUMINATION_GROUP_SIZE; width *= 8) {
        if (lane % (8 * width) == 0) {
            float4 run = partial[lane];
            for (int j = 1; j < 8 && lane + j * width < TF_ILLUMINATION_GROUP_SIZE; ++j)
                run = il_over(run, partial[lane + j * width]);
            partial[lane] = run;
        }
        barrier(CLK_LOCAL_MEM_FENCE);
    }
}

/// The bins [*first, *last] where the ray `direction` may be inside the box (il_sample_at's test),
/// widened by two bins against rounding; *first > *last when it misses the box. A bin outside
/// samples nothing, so skipping it leaves every sum bit for bit the same (il_written and il_over
/// with an empty sample return their input).
inline void il_box_bins(const rc_scene *scene, const il_geometry *g, float3 direction, float cosView, int *first,
                        int *last) {
    float tNear = 0.0f, tFar = INFINITY;
    const float origin[3] = {scene->eye.x, scene->eye.y, scene->eye.z};
    const float dir[3] = {direction.x, direction.y, direction.z};
    const float lo[3] = {scene->boxMin.x, scene->boxMin.y, scene->boxMin.z};
    const float hi[3] = {scene->boxMax.x, scene->boxMax.y, scene->boxMax.z};
    for (int a = 0; a < 3; ++a) {
        if (dir[a] == 0.0f) {  // parallel to the slab: inside it for every t, or never
            if (origin[a] < lo[a] || origin[a] > hi[a]) tFar = -1.0f;
            continue;
        }
        const float t0 = (lo[a] - origin[a]) / dir[a], t1 = (hi[a] - origin[a]) / dir[a];
        tNear = fmax(tNear, fmin(t0, t1));
        tFar = fmin(tFar, fmax(t0, t1));
    }
    const int bins = g->fragments.z;
    if (!(tNear <= tFar)) {
        *first = bins;
        *last = -1;
        return;
    }
    // z_k = zNear + (k + 0.5) dz at t = z_k / cosView.
    const float kNear = (tNear * cosView - g->depth.x) / g->depth.y - 0.5f;
    const float kFar = (tFar * cosView - g->depth.x) / g->depth.y - 0.5f;
    *first = kNear > 0.0f ? (int)floor(kNear) - 2 : 0;
    *last = kFar < (float)bins ? (int)ceil(kFar) + 2 : bins - 1;
}

/// One step of one group marched by one work-item: its members' rays walked bin by bin in light
/// order, the shadow array written and the pixels composited sequentially. The sweep's work-item,
/// and the packages' with TF_ILLUMINATION_GROUP_SIZE 1 (CPU drivers, where the group-parallel
/// form's barriers and local scans cost more than they share; host/illumination/illumination.h).
inline void il_march(RC_VOLUME_PARAM volume, const rc_scene *scene, const il_geometry *g, __global float4 *shadow,
                     __global float4 *output, uint width, int group, int step) {
    const int bins = g->fragments.z;
    const int order = il_light_order(g);
    il_members members;
    il_members_at(scene, g, group, step, &members);
    if (members.count == 0) return;
    const bool upstream = il_group_in_image(g, group, step - 1);
    __global const float4 *previous = il_array(shadow, g, step - 1, group);
    __global float4 *current = il_array(shadow, g, step, group);
    const float rate = g->rate[step];
    float4 accumulated[TF_ILLUMINATION_MERGE_FRAGMENTS], carry[TF_ILLUMINATION_MERGE_FRAGMENTS];
    int boxFirst[TF_ILLUMINATION_MERGE_FRAGMENTS], boxLast[TF_ILLUMINATION_MERGE_FRAGMENTS];
    for (int m = 0; m < TF_ILLUMINATION_MERGE_FRAGMENTS; ++m) {
        accumulated[m] = carry[m] = (float4)(0.0f);
        il_box_bins(scene, g, members.direction[m], members.cosView[m], &boxFirst[m], &boxLast[m]);
    }
#if TF_ILLUMINATION_MERGE_DEPTH != 1
    float4 binSum = (float4)(0.0f);
    int binCount = 0;
#endif
    for (int j = 0; j < bins; ++j) {
        const int k = order > 0 ? j : bins - 1 - j;
        const il_inflow inflow = il_inflow_at(g, previous, upstream, rate, k);
        float4 merged = (float4)(0.0f);
        for (int m = 0; m < TF_ILLUMINATION_MERGE_FRAGMENTS; ++m) {
            if (!members.inImage[m]) continue;
            const float4 light = inflow.keep * carry[m] + inflow.fromPrevious;
            if (k < boxFirst[m] || k > boxLast[m]) {  // outside the box: light passes, nothing composites
                carry[m] = light;
                merged += light;
                continue;
            }
            const il_sample sample = il_sample_at(volume, scene, g, members.direction[m], members.cosView[m], k, inflow.path);
            carry[m] = il_written(light, sample.light);
            merged += carry[m];
            const float4 layer = il_layer(volume, scene, g, members.direction[m], &sample, light);
            accumulated[m] = order > 0 ? il_over(accumulated[m], layer) : il_over(layer, accumulated[m]);
        }
#if TF_ILLUMINATION_MERGE_FRAGMENTS != 1
        merged /= (float)members.count;
#endif
#if TF_ILLUMINATION_MERGE_DEPTH == 1
        current[k] = merged;
#else
        binSum += merged;
        ++binCount;
        if (k % TF_ILLUMINATION_MERGE_DEPTH == (order > 0 ? TF_ILLUMINATION_MERGE_DEPTH - 1 : 0) || j == bins - 1) {
            current[k / TF_ILLUMINATION_MERGE_DEPTH] = binSum / (float)binCount;
            binSum = (float4)(0.0f);
            binCount = 0;
        }
#endif
    }
    for (int m = 0; m < TF_ILLUMINATION_MERGE_FRAGMENTS; ++m)
        if (members.inImage[m])
            output[(size_t)members.y[m] * width + members.x[m]] = il_pass_pixel(scene, g, accumulated[m]);
}

#ifdef TF_PROC_illumination_packages
__kernel void illumination_packages(TF_PROCEDURE_PARAMS, RC_SCENE_PARAMS, IL_PARAMS, const uint pixelsPerPackage) {
    TF_CONTEXT(tf);
    RC_SCENE(scene);
    IL_GEOMETRY(g);
    __local uint scratch[2];
    // partial: the along-ray scan's sample light, then the compositing, then the stored-bin
    // means; 36 bytes per work-item in all, so 1024 work-items fit in 48 KiB of local memory.
    __local float4 partial[TF_ILLUMINATION_GROUP_SIZE];
    __local float4 inflowLight[TF_ILLUMINATION_GROUP_SIZE];  // the along-ray scan
    __local float inflowKeep[TF_ILLUMINATION_GROUP_SIZE];
    const int lane = (int)get_local_id(0);
    const int bins = g.fragments.z;
    const int order = il_light_order(&g);
    const int chunks = (bins + TF_ILLUMINATION_GROUP_SIZE - 1) / TF_ILLUMINATION_GROUP_SIZE;
    TF_FOR_EACH_GROUP_PACKAGE(tf, i) {
        IlluminationPackage package = *(__global const IlluminationPackage *)tf_package(&tf, i);
        const int group = (int)package.group;
        // The steps this package renders: its group's pixels are contiguous in the sweep, so
        // it stops at the budget or where the group leaves the image. Every work-item
        // derives the same, so the group reserves (before any side effect) or defers as one.
        const int end = min((int)package.step + (int)pixelsPerPackage, g.sweep.z);
        int last = (int)package.step;
        while (last + 1 < end && il_group_in_image(&g, group, last + 1)) ++last;
        const bool emit = last + 1 == end && il_group_in_image(&g, group, end);
        uint slot = 0;
        if (emit && !tf_reserve_group(&tf, TF_PROC_illumination_packages, 1, &slot, scratch)) {
            tf_defer_group(&tf, i, scratch);
            continue;
        }
#if TF_ILLUMINATION_GROUP_SIZE == 1
        for (int step = (int)package.step; step <= last; ++step)
            il_march(volume, &scene, &g, shadow, output, width, group, step);
#else
        for (int step = (int)package.step; step <= last; ++step) {
            il_members members;
            il_members_at(&scene, &g, group, step, &members);
            const bool upstream = il_group_in_image(&g, group, step - 1);
            __global const float4 *previous = il_array(shadow, &g, step - 1, group);
            __global float4 *current = il_array(shadow, &g, step, group);
            const float rate = g.rate[step];
            // Lane 0's, one per merged fragment.
            float4 accumulated[TF_ILLUMINATION_MERGE_FRAGMENTS], carry[TF_ILLUMINATION_MERGE_FRAGMENTS];
            for (int m = 0; m < TF_ILLUMINATION_MERGE_FRAGMENTS; ++m) accumulated[m] = carry[m] = (float4)(0.0f);
            for (int c = 0; c < chunks; ++c) {
                const int first = (order > 0 ? c : chunks - 1 - c) * TF_ILLUMINATION_GROUP_SIZE;
                const int k = first + lane;
                const bool inRange = k < bins;
                const il_inflow inflow = il_inflow_at(&g, previous, upstream, rate, inRange ? k : bins - 1);
                // The chunk needs the sequential along-ray scan when its deepest bin takes
                // light from its own ray (reach grows with depth); the same for every work-item.
                const int deepest = min(first + TF_ILLUMINATION_GROUP_SIZE, bins) - 1;
                const bool alongRay = il_depth(&g, deepest) * fabs(g.depth.z) > g.depth.y * rate;
                float4 merged = (float4)(0.0f);
                for (int m = 0; m < TF_ILLUMINATION_MERGE_FRAGMENTS; ++m) {
                    if (!members.inImage[m]) continue;  // the same for every work-item
                    il_sample sample;
                    sample.alpha = 0.0f;
                    sample.light = (float4)(0.0f);
                    if (inRange)
                        sample = il_sample_at(volume, &scene, &g, members.direction[m], members.cosView[m], k, inflow.path);
                    float4 light = inflow.fromPrevious;
                    if (alongRay) {
                        inflowLight[lane] = inflow.fromPrevious;
                        inflowKeep[lane] = inRange ? inflow.keep : 0.0f;
                        partial[lane] = sample.light;
                        barrier(CLK_LOCAL_MEM_FENCE);
                        if (lane == 0) {
                            float4 upstreamWritten = carry[m];
                            for (int j = 0; j < TF_ILLUMINATION_GROUP_SIZE; ++j) {
                                const int at = order > 0 ? j : TF_ILLUMINATION_GROUP_SIZE - 1 - j;
                                if (first + at >= bins) continue;
                                const float4 arriving = inflowKeep[at] * upstreamWritten + inflowLight[at];
                                inflowLight[at] = arriving;
                                upstreamWritten = il_written(arriving, partial[at]);
                            }
                            carry[m] = upstreamWritten;
                        }
                        barrier(CLK_LOCAL_MEM_FENCE);
                        // Each work-item reads its own slot; the next writes to any slot come
                        // after the compositing's barriers, so no barrier is needed here.
                        light = inflowLight[lane];
                    }
                    const float4 written = il_written(light, sample.light);
                    merged += written;
                    // The last bin of a chunk without the scan hands its W on to the next chunk's.
                    if (!alongRay && lane == (order > 0 ? TF_ILLUMINATION_GROUP_SIZE - 1 : 0)) inflowLight[0] = written;
                    partial[lane] = inRange ? il_layer(volume, &scene, &g, members.direction[m], &sample, light)
                                            : (float4)(0.0f);
                    barrier(CLK_LOCAL_MEM_FENCE);
                    // Read before the reduction's barriers, which the mailbox's next writer must
                    // pass first.
                    if (lane == 0 && !alongRay) carry[m] = inflowLight[0];
                    il_reduce(partial, lane);
                    // Only work-item 0 reads partial[0], and only it writes that slot next: the
                    // next member or chunk may refill partial without another barrier.
                    if (lane == 0)
                        accumulated[m] = order > 0 ? il_over(accumulated[m], partial[0]) : il_over(partial[0], accumulated[m]);
                }
#if TF_ILLUMINATION_MERGE_FRAGMENTS != 1
                merged /= (float)members.count;
#endif
#if TF_ILLUMINATION_MERGE_DEPTH == 1
                if (inRange) current[k] = merged;
#else
                partial[lane] = merged;
                barrier(CLK_LOCAL_MEM_FENCE);
                if (inRange && lane % TF_ILLUMINATION_MERGE_DEPTH == 0) {
                    float4 sum = (float4)(0.0f);
                    int count = 0;
                    for (int j = 0; j < TF_ILLUMINATION_MERGE_DEPTH && k + j < bins; ++j, ++count)
                        sum += partial[lane + j];
                    current[k / TF_ILLUMINATION_MERGE_DEPTH] = sum / (float)count;
                }
                barrier(CLK_LOCAL_MEM_FENCE);
#endif
            }
            if (lane == 0)
                for (int m = 0; m < TF_ILLUMINATION_MERGE_FRAGMENTS; ++m)
                    if (members.inImage[m])
                        output[(size_t)members.y[m] * width + members.x[m]] = il_pass_pixel(&scene, &g, accumulated[m]);
            // This step's array is the next step's input, read by other work-items.
            barrier(CLK_GLOBAL_MEM_FENCE);
        }
#endif
        if (emit && lane == 0) {
            IlluminationPackage next = {package.group, (uint)end, 0u, 0u};
            *(__global IlluminationPackage *)tf_slot(&tf, TF_PROC_illumination_packages, slot) = next;
        }
    }
}
#endif

#ifdef TF_PROC_illumination_sweep
__kernel void illumination_sweep(TF_PROCEDURE_PARAMS, RC_SCENE_PARAMS, IL_PARAMS, const uint unused) {
    TF_CONTEXT(tf);
    RC_SCENE(scene);
    IL_GEOMETRY(g);
    __local uint scratch[2];
    TF_FOR_EACH_GROUP_PACKAGE(tf, i) {
        IlluminationLinePackage package = *(__global const IlluminationLinePackage *)tf_package(&tf, i);
        const int step = (int)package.step;
        const bool emit = step + 1 < g.sweep.z;
        uint slot = 0;
        if (emit && !tf_reserve_group(&tf, TF_PROC_illumination_sweep, 1, &slot, scratch)) {
            tf_defer_group(&tf, i, scratch);
            continue;
        }
        const int group = (int)(package.chunk * get_local_size(0) + get_local_id(0));
        if (group < g.pass.w) il_march(volume, &scene, &g, shadow, output, width, group, step);
        if (emit && get_local_id(0) == 0) {
            IlluminationLinePackage next = {package.chunk, (uint)step + 1u, 0u, 0u};
            *(__global IlluminationLinePackage *)tf_slot(&tf, TF_PROC_illumination_sweep, slot) = next;
        }
    }
}
#endif
