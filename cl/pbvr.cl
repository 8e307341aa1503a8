// Particle-based volume rendering of tetrahedral meshes: generation and projection
// (thesis Algorithms 5 and 7). See host/pbvr/pbvr.h for the method; the CPU reference in
// host/pbvr/pbvr_reference.cpp follows the same steps in double precision.
//
// Variants (build options):
//   TF_PBVR_PASS 0  one pass, 64-bit atom_min on (depth bits << 32 | colour index)
//                1  first of two passes: 32-bit atomic_min on the depth bits
//                2  second pass: atomic_min on the colour index where the depth equals the winner's
// pbvr_particles (regrouping off and chunks): a package is one cell's particles
// [first, first + count) of one repetition. With chunkParticles below count the package does
// chunkParticles of them and re-emits the rest; with 0xFFFFFFFF it loops over the whole cell.
// pbvr_flat: a package is a range of the repetition's particles numbered across all cells in
// cell order; the exclusive prefix sum of the per-cell counts maps each back to (cell, index).
// pbvr_span: a package is such a range too, but long (a "span" of spanParticles); one work-group
// cuts it into pbvr_flat packages of chunkParticles and emits them, so the host uploads a few
// spans per frame instead of one record per chunk (25 million records at 4e9 particles).
// Either way a particle is named by (cell, index within the cell), so the modes agree.
// pbvr_flat_spans (flat prepared on the device): the frame's first procedure. The device drew
// the counts and their prefix sum (cl/pbvr_counts.cl); a package names a run of span indices
// of one repetition, and its work-group emits the pbvr_span packages that start before the
// repetition's total, which only the device knows.
// pbvr_cells (off and chunks, budget density, rejection): the frame's first procedure. A package
// is a range of cells of one repetition; its work-item draws each cell's count on the device
// (the host's pbvrCellCounts, in integers) and emits one pbvr_particles package per cell with
// particles: cells emit particle packages, as in the thesis' work-package form.

#ifndef TF_PBVR_PASS
#define TF_PBVR_PASS 0
#endif
// 1: transformed generation (thesis 4.3.1): opacity-attracted cube coordinates, no rejection.
#ifndef TF_PBVR_TRANSFORMED
#define TF_PBVR_TRANSFORMED 0
#endif
// 1: calibrated density (host/pbvr/pbvr.h): keep with probability ln(1 - a) / ln(1 - a_max) (z_ref / z)^2.
#ifndef TF_PBVR_CALIBRATED
#define TF_PBVR_CALIBRATED 0
#endif
// 1: pre-classification (host/pbvr/pbvr.h): vertex colours and opacities interpolated, the key holds
// the colour packed 10:10:10. 0: post (and late, which differs only in the superimposition).
// TF_PBVR_CELL_BASE: the global index of the mesh's first cell, added to every stream key (a
// piece of a partitioned mesh rendered by one MPI rank, host/pbvr/pbvr.h cellIdBase).
#ifndef TF_PBVR_CELL_BASE
#define TF_PBVR_CELL_BASE 0u
#endif
#ifndef TF_PBVR_PRE_CLASSIFICATION
#define TF_PBVR_PRE_CLASSIFICATION 0
#endif
#define TF_PBVR_OPACITY_CAP (1.0f - 1e-4f)

#if TF_PBVR_PASS == 0
#pragma OPENCL EXTENSION cl_khr_int64_base_atomics : enable
#pragma OPENCL EXTENSION cl_khr_int64_extended_atomics : enable
#endif

typedef struct {
    uint cell, first, count, repetition;
} PbvrPackage;

typedef struct {
    uint startLo, startHi, count, repetition;
} PbvrFlatPackage;

typedef struct {
    uint firstCell, cellCount, repetition, unused;
} PbvrCellRange;

// Every kernel of this file is compiled for each procedure, also in graphs without the targets
// they emit to (pbvr_particles emits to itself, pbvr_span to pbvr_flat); those are never launched.
#ifndef TF_PROC_pbvr_particles
#define TF_PROC_pbvr_particles 0
#endif
#ifndef TF_PROC_pbvr_flat
#define TF_PROC_pbvr_flat 0
#endif
#ifndef TF_PROC_pbvr_span
#define TF_PROC_pbvr_span 0
#endif

// tf_philox4x32_10 comes from cl/philox.cl, which the host prepends.
inline float tf_pbvr_uniform(uint bits) { return tf_uniform24(bits); }

#define TF_PBVR_SCENE_PARAMS                                                                        \
    __global const float4 *points, __global const uint4 *cells, __global const float *scalars,           \
        __global const float4 *table, const uint tableEntries, const float tableLo, const float tableScale, \
        const float4 eye, const float4 forward, const float4 rightScaled, const float4 downScaled,        \
        const uint subWidth, const uint subHeight, const float level, const uint2 seed,                   \
        const uint chunkParticles, __global ulong *depthColour, __global uint *depthOnly,                 \
        __global uint *colourOnly, __global const float2 *cellTerms

typedef struct {
    float3 v0, v1, v2, v3;
    float s0, s1, s2, s3;
    float3 attract;  // transformed generation: opacity_i / max_j opacity_j of vertices 1 to 3
    float2 terms;    // calibrated density: (-ln(1 - alpha_max), z_ref)
#if TF_PBVR_PRE_CLASSIFICATION
    float4 e0, e1, e2, e3;  // the classified vertices (table entries of s0 to s3)
#endif
} PbvrCell;

inline uint tf_pbvr_table_index(const uint tableEntries, const float tableLo, const float tableScale, float scalar) {
    return (uint)clamp((scalar - tableLo) * tableScale + 0.5f, 0.0f, (float)(tableEntries - 1));
}

inline float tf_pbvr_opacity(__global const float4 *table, const uint tableEntries, const float tableLo,
                             const float tableScale, float scalar) {
    return table[tf_pbvr_table_index(tableEntries, tableLo, tableScale, scalar)].w;
}

inline PbvrCell tf_pbvr_load_cell(__global const float4 *points, __global const uint4 *cells,
                                  __global const float *scalars, __global const float4 *table,
                                  const uint tableEntries, const float tableLo, const float tableScale,
                                  __global const float2 *cellTerms, uint cell) {
    const uint4 c = cells[cell];
    PbvrCell out;
    out.v0 = points[c.x].xyz;
    out.v1 = points[c.y].xyz;
    out.v2 = points[c.z].xyz;
    out.v3 = points[c.w].xyz;
    out.s0 = scalars[c.x];
    out.s1 = scalars[c.y];
    out.s2 = scalars[c.z];
    out.s3 = scalars[c.w];
    out.attract = (float3)(1.0f);
#if TF_PBVR_CALIBRATED
    out.terms = cellTerms[cell];
#else
    out.terms = (float2)(1.0f);
#endif
#if TF_PBVR_PRE_CLASSIFICATION
    out.e0 = table[tf_pbvr_table_index(tableEntries, tableLo, tableScale, out.s0)];
    out.e1 = table[tf_pbvr_table_index(tableEntries, tableLo, tableScale, out.s1)];
    out.e2 = table[tf_pbvr_table_index(tableEntries, tableLo, tableScale, out.s2)];
    out.e3 = table[tf_pbvr_table_index(tableEntries, tableLo, tableScale, out.s3)];
#endif
#if TF_PBVR_TRANSFORMED
    const float a0 = tf_pbvr_opacity(table, tableEntries, tableLo, tableScale, out.s0);
    const float3 a = (float3)(tf_pbvr_opacity(table, tableEntries, tableLo, tableScale, out.s1),
                              tf_pbvr_opacity(table, tableEntries, tableLo, tableScale, out.s2),
                              tf_pbvr_opacity(table, tableEntries, tableLo, tableScale, out.s3));
    const float peak = fmax(a0, fmax(a.x, fmax(a.y, a.z)));
    out.attract = peak > 0.0f ? a / peak : (float3)(0.0f);
#endif
    return out;
}

/// Generates particle `particle` of `cell` in `repetition` and writes it to the z-buffer.
inline void tf_pbvr_particle(const PbvrCell *c, uint cell, uint repetition, uint particle,
                             __global const float4 *table, const uint tableEntries, const float tableLo,
                             const float tableScale, const float4 eye, const float4 forward,
                             const float4 rightScaled, const float4 downScaled, const uint subWidth,
                             const uint subHeight, const float level, const uint2 seed,
                             __global ulong *depthColour, __global uint *depthOnly, __global uint *colourOnly) {
    // Keyed by the global cell: a piece of a partitioned mesh adds its first cell's index.
    const uint4 r = tf_philox4x32_10((uint4)(cell + TF_PBVR_CELL_BASE, repetition, particle, 0u), seed);
    float s = tf_pbvr_uniform(r.x) * c->attract.x, t = tf_pbvr_uniform(r.y) * c->attract.y,
          u = tf_pbvr_uniform(r.z) * c->attract.z;
    // Rocchini-Cignoni folding (equation 4.11 and the cube-to-prism fold before it).
    if (s + t > 1.0f) {
        s = 1.0f - s;
        t = 1.0f - t;
    }
    if (t + u > 1.0f) {
        const float old = u;
        u = 1.0f - s - t;
        t = 1.0f - old;
    } else if (s + t + u > 1.0f) {
        const float old = u;
        u = s + t + u - 1.0f;
        s = 1.0f - t - old;
    }
    const float b0 = 1.0f - s - t - u;
#if TF_PBVR_PRE_CLASSIFICATION
    const float4 classified = b0 * c->e0 + s * c->e1 + t * c->e2 + u * c->e3;
    const float3 rgb = clamp(classified.xyz, 0.0f, 1.0f) * 1023.0f + 0.5f;
    const uint colour = ((uint)rgb.x << 20) | ((uint)rgb.y << 10) | (uint)rgb.z;
#else
    const float scalar = b0 * c->s0 + s * c->s1 + t * c->s2 + u * c->s3;  // equation 4.12
    const uint colour = tf_pbvr_table_index(tableEntries, tableLo, tableScale, scalar);
#endif
    const float3 d = b0 * c->v0 + s * c->v1 + t * c->v2 + u * c->v3 - eye.xyz;
    const float z = dot(d, forward.xyz);
    if (!(z > 0.0f)) return;  // behind the eye
#if !TF_PBVR_TRANSFORMED
#if TF_PBVR_PRE_CLASSIFICATION
    float keep = classified.w;
#else
    float keep = table[colour].w;
#endif
#if TF_PBVR_CALIBRATED
    const float ratio = c->terms.y / z;
    keep = -log1p(-fmin(keep, TF_PBVR_OPACITY_CAP)) / c->terms.x * ratio * ratio;
#endif
    if (!(tf_pbvr_uniform(r.w) < keep)) return;  // rejection by opacity
#endif
    const float fx = (dot(d, rightScaled.xyz) / z - rightScaled.w) * level;
    const float fy = (dot(d, downScaled.xyz) / z - downScaled.w) * level;
    if (!(fx >= 0.0f && fx < (float)subWidth && fy >= 0.0f && fy < (float)subHeight)) return;
    const uint sub = (uint)fy * subWidth + (uint)fx;
#if TF_PBVR_PASS == 0
    atom_min(depthColour + sub, ((ulong)as_uint(z) << 32) | (ulong)colour);
#elif TF_PBVR_PASS == 1
    atomic_min(depthOnly + sub, as_uint(z));
#else
    if (depthOnly[sub] == as_uint(z)) atomic_min(colourOnly + sub, colour);
#endif
}

#define TF_PBVR_PARTICLE_ARGS                                                                         \
    table, tableEntries, tableLo, tableScale, eye, forward, rightScaled, downScaled, subWidth, subHeight, \
        level, seed, depthColour, depthOnly, colourOnly

__kernel void pbvr_particles(TF_PROCEDURE_PARAMS, TF_PBVR_SCENE_PARAMS) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        PbvrPackage package = *(__global const PbvrPackage *)tf_package(&tf, i);
        const bool split = package.count > chunkParticles;
        uint slot;
        if (split && !tf_reserve(&tf, TF_PROC_pbvr_particles, 1, &slot)) {
            tf_defer(&tf, i);
            continue;
        }
        const uint n = split ? chunkParticles : package.count;
        const PbvrCell c = tf_pbvr_load_cell(points, cells, scalars, table, tableEntries, tableLo, tableScale, cellTerms, package.cell);
        for (uint k = 0; k < n; ++k)
            tf_pbvr_particle(&c, package.cell, package.repetition, package.first + k, TF_PBVR_PARTICLE_ARGS);
        if (split) {
            PbvrPackage rest = package;
            rest.first += chunkParticles;
            rest.count -= chunkParticles;
            *(__global PbvrPackage *)tf_slot(&tf, TF_PROC_pbvr_particles, slot) = rest;
        }
    }
}

__kernel void pbvr_flat(TF_PROCEDURE_PARAMS, TF_PBVR_SCENE_PARAMS, __global const ulong *prefix, const uint cellCount) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        const PbvrFlatPackage package = *(__global const PbvrFlatPackage *)tf_package(&tf, i);
        const ulong start = (ulong)package.startLo | ((ulong)package.startHi << 32);
        // The last cell whose first particle is at or before `start`: it is not empty.
        uint lo = 0, hi = cellCount;  // prefix[lo] <= start < prefix[hi]
        while (hi - lo > 1) {
            const uint mid = lo + (hi - lo) / 2;
            if (prefix[mid] <= start) lo = mid; else hi = mid;
        }
        uint cell = lo;
        PbvrCell c = tf_pbvr_load_cell(points, cells, scalars, table, tableEntries, tableLo, tableScale, cellTerms, cell);
        for (uint k = 0; k < package.count; ++k) {
            const ulong index = start + k;
            if (prefix[cell + 1] <= index) {
                while (prefix[cell + 1] <= index) ++cell;
                c = tf_pbvr_load_cell(points, cells, scalars, table, tableEntries, tableLo, tableScale, cellTerms, cell);
            }
            tf_pbvr_particle(&c, cell, package.repetition, (uint)(index - prefix[cell]), TF_PBVR_PARTICLE_ARGS);
        }
    }
}

/// One work-group per span: one reservation for all its pieces (the group form aggregates it),
/// then the work-items write consecutive records, so the stores coalesce. A piece starts at a
/// multiple of chunkParticles from the span's start, which the host puts at a multiple of
/// chunkParticles of the repetition: the pieces are the host-built flat packages of before.
__kernel void pbvr_span(TF_PROCEDURE_PARAMS, const uint chunkParticles) {
    TF_CONTEXT(tf);
    __local uint scratch[2];
    TF_FOR_EACH_GROUP_PACKAGE(tf, i) {
        const PbvrFlatPackage span = *(__global const PbvrFlatPackage *)tf_package(&tf, i);
        // count >= 1; written so that a count near 2^32 does not overflow.
        const uint pieces = (span.count - 1) / chunkParticles + 1;
        uint base;
        if (!tf_reserve_group(&tf, TF_PROC_pbvr_flat, pieces, &base, scratch)) {
            tf_defer_group(&tf, i, scratch);
            continue;
        }
        const ulong start = (ulong)span.startLo | ((ulong)span.startHi << 32);
        for (uint k = get_local_id(0); k < pieces; k += get_local_size(0)) {
            const uint offset = k * chunkParticles;  // < span.count, so no overflow
            const ulong pieceStart = start + offset;
            PbvrFlatPackage piece;
            piece.startLo = (uint)pieceStart;
            piece.startHi = (uint)(pieceStart >> 32);
            piece.count = min(chunkParticles, span.count - offset);
            piece.repetition = span.repetition;
            *(__global PbvrFlatPackage *)tf_slot(&tf, TF_PROC_pbvr_flat, base + k) = piece;
        }
    }
}

// tf_pbvr_cell_count comes from cl/pbvr_counts.cl, which the host prepends.

/// One work-item per range of cells: counts its cells' packages, reserves them with one call,
/// then writes them, and adds the range's particles to the device's 64-bit total (two uints:
/// 32-bit atomics with a carry, so devices without 64-bit atomics count too). The second pass of
/// the two-pass test generates the same particles and does not count them again.
__kernel void pbvr_cells(TF_PROCEDURE_PARAMS, __global const uint2 *countRules, const uint2 seed,
                         __global uint *particleTotal) {
    TF_CONTEXT(tf);
    TF_FOR_EACH_PACKAGE(tf, i) {
        const PbvrCellRange range = *(__global const PbvrCellRange *)tf_package(&tf, i);
        uint packages = 0;
        for (uint k = 0; k < range.cellCount; ++k)
            packages += tf_pbvr_cell_count(countRules, seed, range.firstCell + k, range.repetition) > 0u ? 1u : 0u;
        uint slot = 0;
        if (packages > 0u && !tf_reserve(&tf, TF_PROC_pbvr_particles, packages, &slot)) {
            tf_defer(&tf, i);
            continue;
        }
        ulong total = 0;
        for (uint k = 0; k < range.cellCount && packages > 0u; ++k) {
            const uint cell = range.firstCell + k;
            const uint count = tf_pbvr_cell_count(countRules, seed, cell, range.repetition);
            if (count == 0u) continue;
            PbvrPackage package;
            package.cell = cell;
            package.first = 0;
            package.count = count;
            package.repetition = range.repetition;
            *(__global PbvrPackage *)tf_slot(&tf, TF_PROC_pbvr_particles, slot++) = package;
            total += count;
        }
#if TF_PBVR_PASS != 2
        if (total > 0) {
            const uint low = (uint)total, old = atomic_add(particleTotal, low);
            const uint carry = old + low < old ? 1u : 0u;
            if ((uint)(total >> 32) + carry > 0u) atomic_add(particleTotal + 1, (uint)(total >> 32) + carry);
        }
#endif
    }
}

/// Flat prepared on the device: a run of span indices [firstSpan, firstSpan + spanCount) of one
/// repetition. Span s starts at particle s * spanStep; those starting at or after the total
/// (prefix[cellCount], written by pbvr_scan_block_sums) are not emitted, so the host can send
/// runs for the count rules' upper bound without knowing the drawn total.
typedef struct {
    uint firstSpan, spanCount, repetition, unused;
} PbvrSpanRun;

__kernel void pbvr_flat_spans(TF_PROCEDURE_PARAMS, __global const ulong *prefix, const uint cellCount,
                              const uint spanStep) {
    TF_CONTEXT(tf);
    __local uint scratch[2];
    TF_FOR_EACH_GROUP_PACKAGE(tf, i) {
        const PbvrSpanRun run = *(__global const PbvrSpanRun *)tf_package(&tf, i);
        const ulong total = prefix[cellCount];
        const ulong first = (ulong)run.firstSpan * spanStep;
        // Spans of this run that start before the total: ceil((total - first) / spanStep), at most spanCount.
        const uint spans = total > first ? (uint)min((ulong)run.spanCount, (total - first - 1ul) / spanStep + 1ul) : 0u;
        // A run past the total reserves nothing (tf_reserve_many takes a count of 0 as a fit)
        // rather than skipping the reservation, so that no branch leads around its barriers.
        // A `continue` here, uniform over the group and so legal OpenCL, ran wrongly on PoCL
        // 3.1: the flat packages came out with the right count and particle sum but a
        // different set of starts (some written twice, others never), in every run with 8
        // worker threads and never with 1 (tests/CMakeLists.txt runs the case with 8).
        uint base;
        if (!tf_reserve_group(&tf, TF_PROC_pbvr_span, spans, &base, scratch)) {
            tf_defer_group(&tf, i, scratch);
            continue;
        }
        for (uint k = get_local_id(0); k < spans; k += get_local_size(0)) {
            const ulong start = first + (ulong)k * spanStep;
            PbvrFlatPackage span;
            span.startLo = (uint)start;
            span.startHi = (uint)(start >> 32);
            span.count = (uint)min((ulong)spanStep, total - start);
            span.repetition = run.repetition;
            *(__global PbvrFlatPackage *)tf_slot(&tf, TF_PROC_pbvr_span, base + k) = span;
        }
    }
}
