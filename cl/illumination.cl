// Volume ray casting with global illumination: an image-plane-sweep deep shadow map (thesis
// sections 2.3.1.3, 3.2.1 and Algorithms 1-3, after Sundén, Ynnerman and Ropinski 2011), as two
// dispatcher procedures that evaluate the same discrete sum:
//
//   illumination_packages  one work-group of IL_GROUP_SIZE (n * 32) work-items per package =
//                          one scan-line fragment; the group samples one ray in parallel, bin k
//                          on work-item k mod IL_GROUP_SIZE, and composites with an
//                          order-preserving tree reduction (thesis figure 3.2); the package
//                          advances pixelsPerPackage pixels of its fragment, then re-emits itself.
//   illumination_sweep     the baseline: one package per chunk of a scan line and scan-line
//                          advance, one work-item per pixel marching its whole ray; the chunk
//                          re-emits itself for the next line, so one generation (launch) per line.
//
// Needs cl/common.cl and cl/raycast.cl before it (RC_SCENE_PARAMS, rc_scene, rc_blinn_phong).
// host/illumination_reference.cpp evaluates the same sum in double precision; the geometry
// below comes from host/illumination_setup.cpp, shared by both.
//
// THE DISCRETE MODEL
//
// Lights. Opacity never depends on lighting, so front-to-back compositing is linear in the
// sample colours: the image is rendered as one sweep (pass) per light, each with its own scan
// direction and shadow arrays, and the passes' colours are summed (host/illumination.cpp).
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
// less, and sample k of every ray is bin k of its shadow array: writes never conflict.
//
// Shadow buffer. Per fragment a 1-D array S[k] (float4: premultiplied colour and opacity of the
// medium the light crossed), double-buffered by step parity. Reading for pixel p = step s of a
// fragment (its predecessor p' = step s - 1 is in the image, else the light arrives unattenuated
// and S is clear): at view depth z neighbouring rays of a fragment are z * a apart along the scan
// direction (a: the mean view-plane advance per step, |major pixel step| / |major component of
// the scan direction|, the same for axis and diagonal Bresenham steps so that the read depth does
// not alternate with them); the light closes that gap after travelling l(z) = z * sigma with
// sigma = a / <scan direction, L - <L, w> w>, rising in depth by l * <L, w>; so the sample reads
// S_p' at the fractional bin q = k - z * sigma * <L, w> / dz, linearly interpolated
// between bins floor(q) and floor(q) + 1 (the remaining offset of thesis 3.2.1.3), where bins
// outside [0, bins) are clear (light from outside the box's depth range is unattenuated).
// Sample k of p (position eye + dir * z_k / <w, dir>) inside the box with a finite scalar s:
//   (c, alphaPerUnit) = table(s)
//   a      = 1 - (1 - alphaPerUnit)^((dz / <w, dir>) / unitDistance)    view step (eq 3.9)
//   aLight = 1 - (1 - alphaPerUnit)^(l(z_k) / unitDistance)              light path of one step
//   arriving = (1 - S.a) + scattering * S.rgb                             light left, per channel
//   lit = [pass 0] ambient * c + Blinn-Phong(c) of the pass's light scaled by `arriving`
//         (no usable gradient, or shading off: lit = c * arriving / passes)
//   pixel layer (lit * a, a), composited front to back in k (eqs 3.4, 3.5)
//   written S_p[k] = S + (1 - S.a) * aLight * (c, 1)                     back to front from the light
// Any other bin (outside the box, missing data, zero opacity) writes S_p[k] = S unchanged: light
// crosses empty space unattenuated. The pass's pixel is the composite, plus (1 - A) * background
// in pass 0. Early
// ray termination is off: the shadow must propagate behind opaque samples too.
//
// The scheme is a first-order semi-Lagrangian transport of light from ray to neighbouring ray;
// it converges as steps and pixels shrink together while the read offset |q - k| stays within
// one bin, for orthographic views and for perspective views with light perpendicular to w (the
// thesis' light from above is that case). Known approximations: the scan direction is the projection of L at
// the image centre (the thesis' parallel scan lines), so off-centre light drifts radially by
// up to <L, w> * tan(fov / 2) of its lateral motion (the footprint tests need 3 pixels of margin
// for oblique lights, 1 for light in the image plane); light is transported from ray to
// neighbouring ray only, never along a ray's own bins, so when it crosses more than one bin per
// pixel step (|q - k| > 1: lights closer to the view axis than the grid diagonal) the shadow a
// sample casts on its own ray's deeper samples before the light reaches the next ray is
// missing, and within a few pixel angles of the axis the reads leave the array altogether
// (see illumination_setup.cpp), so near-axis lights fade to the unshadowed image; the sweep
// direction and the fragments carry light along the scan direction only, so fragments never
// exchange light (streaks along the light in noisy data);
// only frustum content casts shadows.
//
// Fallback: a light along or against the view axis has no projection (|L - <L, w> w| < 1e-9):
// the sweep runs along +x and sigma = -1 marks "no predecessor" for every step, giving the
// unshadowed image: no division by zero, no NaN, no direction-dependent stripes.
//
// Feature defines (each with a default so the file compiles alone):
//   IL_GROUP_SIZE  work-items per package of illumination_packages, a power of two.

#ifndef IL_GROUP_SIZE
#define IL_GROUP_SIZE 64
#endif

// Host layouts: IlluminationPackage and IlluminationLinePackage in host/illumination.cpp.
typedef struct {
    uint fragment;
    uint step;  // the first step this package renders
    uint unused0, unused1;
} IlluminationPackage;

typedef struct {
    uint chunk;  // fragments chunk * get_local_size(0) + lane
    uint step;
    uint unused0, unused1;
} IlluminationLinePackage;

// The arguments after RC_SCENE_PARAMS (host: GlobalIlluminator's binder).
//   shadow       2 * fragments * bins float4: [parity][fragment][bin]
//   stepOffsets  per step: the Bresenham minor offset
//   stepSigma    per step: light travel per unit view depth from the previous step; < 0: none
//   sweep        (major is x, major sign, major size, minor size)
//   fragments    (base, count, bins, unused)
//   depth        (zNear, dz, <L, w>, 1 / unitDistance)
//   forward      (w, scattering)
//   pass         (the pass's light, 1 in pass 0 (ambient, background) else 0, passes, unused)
#define IL_PARAMS                                                                                \
    __global float4 *shadow, __global const int *stepOffsets, __global const float *stepSigma,  \
        const int4 sweep, const int4 fragments, const float4 depth, const float4 forward, const int4 pass

typedef struct {
    __global const int *offsets;
    __global const float *sigma;
    int4 sweep, fragments;
    float4 depth;
    float3 forward;
    float scattering;
    int4 pass;
} il_geometry;

#define IL_GEOMETRY(g)                                                                           \
    il_geometry g;                                                                               \
    g.offsets = stepOffsets;                                                                     \
    g.sigma = stepSigma;                                                                         \
    g.sweep = sweep;                                                                             \
    g.fragments = fragments;                                                                     \
    g.depth = depth;                                                                             \
    g.forward = tf_xyz(forward);                                                                 \
    g.scattering = forward.w;                                                                    \
    g.pass = pass

/// ShadowGeometry::pixel: the pixel of `fragment` at `step`, false outside the image.
inline bool il_pixel(const il_geometry *g, int fragment, int step, uint *x, uint *y) {
    if (step < 0 || step >= g->sweep.z) return false;
    int major = g->sweep.y > 0 ? step : g->sweep.z - 1 - step;
    int minor = fragment + g->fragments.x + g->offsets[step];
    if (minor < 0 || minor >= g->sweep.w) return false;
    *x = (uint)(g->sweep.x ? major : minor);
    *y = (uint)(g->sweep.x ? minor : major);
    return true;
}

inline __global float4 *il_array(__global float4 *shadow, const il_geometry *g, int step, int fragment) {
    return shadow + ((size_t)(step & 1) * (size_t)g->fragments.y + (size_t)fragment) * (size_t)g->fragments.z;
}

/// S at fractional bin q, linear between the two nearest bins; bins outside the array are clear.
inline float4 il_read(__global const float4 *array, int bins, float q) {
    if (!(q > -1.0f && q < (float)bins)) return (float4)(0.0f);
    float base = floor(q);
    int i0 = (int)base;
    float f = q - base;
    float4 a = i0 >= 0 ? array[i0] : (float4)(0.0f);
    float4 b = i0 + 1 < bins ? array[i0 + 1] : (float4)(0.0f);
    return a + (b - a) * f;
}

/// Front layer over back layer, both premultiplied: associative, so the tree reduction keeps
/// the ray's order.
inline float4 il_over(float4 front, float4 back) {
    float transmit = 1.0f - front.w;
    return (float4)(front.x + transmit * back.x, front.y + transmit * back.y, front.z + transmit * back.z,
                    front.w + transmit * back.w);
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

/// Bin k of one ray: reads the predecessor's shadow array (when `upstream`), writes this
/// pixel's bin k, returns the sample's premultiplied layer for the pixel.
inline float4 il_bin(RC_VOLUME_PARAM volume, const rc_scene *scene, const il_geometry *g, float3 direction,
                     float cosView, int k, bool upstream, __global const float4 *previous, float sigma,
                     __global float4 *current) {
    float z = g->depth.x + ((float)k + 0.5f) * g->depth.y;
    float4 light = (float4)(0.0f);
    if (upstream) light = il_read(previous, g->fragments.z, (float)k - z * sigma * g->depth.z / g->depth.y);
    float4 written = light;
    float4 layer = (float4)(0.0f);
    float3 p = scene->eye + direction * (z / cosView);
    if (all(p >= scene->boxMin) && all(p <= scene->boxMax)) {
        float3 v = (p - scene->origin) / scene->spacing;
        float s = rc_sample(volume, scene, v);
        if (!isnan(s)) {
            float4 classified = tf_lookup_table(scene->table, scene->tableEntries, scene->tableLo, scene->tableScale, s);
            float alpha = tf_correct_opacity(classified.w, g->depth.y / cosView * g->depth.w);
            if (alpha > 0.0f) {
                float3 color = tf_xyz(classified);
                float3 arriving = (float3)(1.0f - light.w) + g->scattering * tf_xyz(light);
                float3 lit = il_shade(volume, scene, g, v, color, -direction, arriving);
                layer = (float4)(lit.x * alpha, lit.y * alpha, lit.z * alpha, alpha);
                float alphaLight = tf_correct_opacity(classified.w, z * fmax(sigma, 0.0f) * g->depth.w);
                float weight = (1.0f - light.w) * alphaLight;
                written = (float4)(light.x + weight * color.x, light.y + weight * color.y,
                                   light.z + weight * color.z, light.w + weight);
            }
        }
    }
    current[k] = written;
    return layer;
}

#ifdef TF_PROC_illumination_packages
__kernel void illumination_packages(TF_PROCEDURE_PARAMS, RC_SCENE_PARAMS, IL_PARAMS, const uint pixelsPerPackage) {
    TF_CONTEXT(tf);
    RC_SCENE(scene);
    IL_GEOMETRY(g);
    __local uint scratch[2];
    __local float4 partial[IL_GROUP_SIZE];
    const int lane = (int)get_local_id(0);
    const int bins = g.fragments.z;
    TF_FOR_EACH_GROUP_PACKAGE(tf, i) {
        IlluminationPackage package = *(__global const IlluminationPackage *)tf_package(&tf, i);
        const int fragment = (int)package.fragment;
        // The steps this package renders: its fragment's pixels are contiguous in the sweep, so
        // it stops at the budget or where the fragment leaves the image. Every work-item
        // derives the same, so the group reserves (before any side effect) or defers as one.
        const int end = min((int)package.step + (int)pixelsPerPackage, g.sweep.z);
        uint x, y;
        int last = (int)package.step;
        while (last + 1 < end && il_pixel(&g, fragment, last + 1, &x, &y)) ++last;
        const bool emit = last + 1 == end && il_pixel(&g, fragment, end, &x, &y);
        uint slot = 0;
        if (emit && !tf_reserve_group(&tf, TF_PROC_illumination_packages, 1, &slot, scratch)) {
            tf_defer_group(&tf, i, scratch);
            continue;
        }
        for (int step = (int)package.step; step <= last; ++step) {
            il_pixel(&g, fragment, step, &x, &y);
            uint upstreamX, upstreamY;
            const bool upstream = g.sigma[step] >= 0.0f && il_pixel(&g, fragment, step - 1, &upstreamX, &upstreamY);
            __global const float4 *previous = il_array(shadow, &g, step - 1, fragment);
            __global float4 *current = il_array(shadow, &g, step, fragment);
            const float3 direction = rc_ray_direction(&scene, x, y);
            const float cosView = dot(direction, g.forward);
            const float sigma = g.sigma[step];
            float4 accumulated = (float4)(0.0f);
            for (int first = 0; first < bins; first += IL_GROUP_SIZE) {
                const int k = first + lane;
                partial[lane] = k < bins ? il_bin(volume, &scene, &g, direction, cosView, k, upstream, previous,
                                                  sigma, current)
                                         : (float4)(0.0f);
                barrier(CLK_LOCAL_MEM_FENCE);
                for (int stride = 1; stride < IL_GROUP_SIZE; stride <<= 1) {
                    if ((lane & (2 * stride - 1)) == 0) partial[lane] = il_over(partial[lane], partial[lane + stride]);
                    barrier(CLK_LOCAL_MEM_FENCE);
                }
                if (lane == 0) accumulated = il_over(accumulated, partial[0]);
                barrier(CLK_LOCAL_MEM_FENCE);  // partial is refilled next iteration
            }
            if (lane == 0) output[(size_t)y * width + x] = il_pass_pixel(&scene, &g, accumulated);
            // This pixel's array is the next pixel's input, read by other work-items.
            barrier(CLK_GLOBAL_MEM_FENCE);
        }
        if (emit && lane == 0) {
            IlluminationPackage next = {package.fragment, (uint)end, 0u, 0u};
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
    const int bins = g.fragments.z;
    TF_FOR_EACH_GROUP_PACKAGE(tf, i) {
        IlluminationLinePackage package = *(__global const IlluminationLinePackage *)tf_package(&tf, i);
        const int step = (int)package.step;
        const bool emit = step + 1 < g.sweep.z;
        uint slot = 0;
        if (emit && !tf_reserve_group(&tf, TF_PROC_illumination_sweep, 1, &slot, scratch)) {
            tf_defer_group(&tf, i, scratch);
            continue;
        }
        const int fragment = (int)(package.chunk * get_local_size(0) + get_local_id(0));
        uint x, y;
        if (fragment < g.fragments.y && il_pixel(&g, fragment, step, &x, &y)) {
            uint upstreamX, upstreamY;
            const bool upstream = g.sigma[step] >= 0.0f && il_pixel(&g, fragment, step - 1, &upstreamX, &upstreamY);
            __global const float4 *previous = il_array(shadow, &g, step - 1, fragment);
            __global float4 *current = il_array(shadow, &g, step, fragment);
            const float3 direction = rc_ray_direction(&scene, x, y);
            const float cosView = dot(direction, g.forward);
            const float sigma = g.sigma[step];
            float4 accumulated = (float4)(0.0f);
            for (int k = 0; k < bins; ++k)
                accumulated = il_over(accumulated, il_bin(volume, &scene, &g, direction, cosView, k, upstream,
                                                          previous, sigma, current));
            output[(size_t)y * width + x] = il_pass_pixel(&scene, &g, accumulated);
        }
        if (emit && get_local_id(0) == 0) {
            IlluminationLinePackage next = {package.chunk, (uint)step + 1u, 0u, 0u};
            *(__global IlluminationLinePackage *)tf_slot(&tf, TF_PROC_illumination_sweep, slot) = next;
        }
    }
}
#endif
