// Dykstra's projection onto the Mumford-Shah set K (host/dykstra/dykstra.h defines the set), one
// work-item per pixel. One procedure, two variants chosen by defines and kernel:
//
//   linear  TF_DYKSTRA_PIXEL_MINOR=0 TF_DYKSTRA_CARRIED=0, kernel dykstra_project (a package per
//           pixel): the thesis' Algorithm 9. State per
//           pixel, array of structures (x, the parabola increment, the range increments of one
//           pixel contiguous); each range set sums and shifts its range, O(L^3) per sweep.
//   fast    TF_DYKSTRA_PIXEL_MINOR=1 TF_DYKSTRA_CARRIED=1: the O(L^2) sweep. The range sum of
//           (k1, k2 + 1) is that of (k1, k2) plus x_{k2+1} (still the row's start value) plus
//           the shift mass n * e applied so far; the row's shifts are applied afterwards as one
//           suffix sum. State constraint-major and pixel-minor, so that neighbouring work-items
//           read neighbouring addresses; kernel dykstra_project_tiles (a work-group per tile of
//           consecutive pixels), so that they stay neighbours after regrouping.
//
// A package is only a pixel index: the iteration state (x, increments, sweeps done) lives in the
// per-pixel buffers, so a package that runs again (after deferral) simply continues Dykstra's
// iteration. That is why the re-emission below may reserve after the sweeps (their side
// effects): running a deferred package a second time is harmless. (A package emits at most one,
// so with queues sized for the initial packages no reservation failed in the tests; even a
// queue of capacity 2 grew to hold the initial packages before the first generation.)
//
// A package runs at most sweepsPerPackage sweeps (0: all up to maxSweeps) and re-emits itself
// while its pixel has not converged, so the next generation holds only unconverged pixels.
// Stopping (Birgin and Raydan 2005): the summed squared change of the pixel's increments over a
// sweep is at most threshold[pixel] (the host passes (tolerance * (1 + |x0|))^2).
//
// Standalone: the dispatcher prepends cl/dispatcher_queue.cl (TF_PROCEDURE_PARAMS and friends).
// Host side: host/dykstra/dykstra.cpp (DykstraPackage, the argument order, the layouts). Same arithmetic
// as dykstra_detail::projectParabola and sweepFast / sweepNaive there.

#ifndef TF_DYKSTRA_PIXEL_MINOR
#define TF_DYKSTRA_PIXEL_MINOR 1
#endif
#ifndef TF_DYKSTRA_CARRIED
#define TF_DYKSTRA_CARRIED 1
#endif
// 1 only where the device reports cl_khr_fp64 (the host checks).
#ifndef TF_DYKSTRA_DOUBLE
#define TF_DYKSTRA_DOUBLE 0
#endif

#if TF_DYKSTRA_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real;
#else
typedef float real;
#endif

// Host layout: DykstraPackage in host/dykstra/dykstra.cpp.
typedef struct {
    uint pixel;
} DykstraPackage;

#if TF_DYKSTRA_PIXEL_MINOR
#define DK_X(k, c) x[((ulong)(k) * 3 + (c)) * pixels + p]
#define DK_PARABOLA(k, c) parabola[((ulong)(k) * 3 + (c)) * pixels + p]
#define DK_RANGE(s, c) range[((ulong)(s) * 2 + (c)) * pixels + p]
#define DK_SHIFT(k, c) shift[((ulong)(k) * 2 + (c)) * pixels + p]
#else
#define DK_X(k, c) x[((ulong)p * labels + (k)) * 3 + (c)]
#define DK_PARABOLA(k, c) parabola[((ulong)p * labels + (k)) * 3 + (c)]
#define DK_RANGE(s, c) range[((ulong)p * rangeSets + (s)) * 2 + (c)]
#define DK_SHIFT(k, c) shift[((ulong)p * labels + (k)) * 2 + (c)]
#endif

/// Projection onto {pt >= |px|^2 / (4 alpha) - c}; see dykstra_detail::projectParabola.
inline void dk_project_parabola(real *px, real *py, real *pt, real alpha, real c) {
    const real a = (real)1 / ((real)4 * alpha);
    const real r = sqrt(*px * *px + *py * *py);
    const real shifted = *pt + c;
    if (shifted >= a * r * r) return;
    const real R = a * r, Y = a * shifted;
    if (!(R > (real)0)) {
        *px = (real)0;
        *py = (real)0;
        *pt = -c;
        return;
    }
    const real p = ((real)1 - (real)2 * Y) / (real)2;
    const real h = R / (real)4;
    const real w = p / (real)3;
    real root;
    if (w < (real)0) {
        const real m = -w;
        const real m32 = m * sqrt(m);
        const real ratio = h / m32;
        if (ratio < (real)1) {
            // Three real roots (D < 0): Cardano would need complex cube roots.
            root = (real)2 * sqrt(m) * cos(acos(ratio) / (real)3);
        } else {
            const real u = cbrt(h + h * sqrt(fmax((real)0, (real)1 - (real)1 / (ratio * ratio))));
            const real v = w / u;
            root = (real)2 * h / (u * u + w + v * v);
        }
    } else {
        const real w32 = w * sqrt(w);
        const real big = fmax(h, w32), small = fmin(h, w32);
        const real ratio = small / big;
        const real sqrtD = big * sqrt((real)1 + ratio * ratio);
        const real u = cbrt(h + sqrtD);
        const real v = w / u;
        root = (real)2 * h / (u * u + w + v * v);
    }
    root = fmin(root, R);
    const real scale = root / R;
    *px *= scale;
    *py *= scale;
    *pt = root * root / a - c;
}

/// One range set's step (dykstra_detail::rangeStep on the host): the increment (dx, dy) of the
/// set whose shifted range sum is (sumX, sumY) over n labels, zero while the sum lies inside the
/// disk of radius nu. dk_sweep, dykstra_project_parallel and the sparse sweep
/// (cl/dykstra_sparse.cl) all take it from here; the dense and sparse iterates agree bit for bit
/// (tests/test_dykstra.cpp) only while the operations stay as they are.
inline void dk_range_step(const real sumX, const real sumY, const real n, const real nu, real *dx, real *dy) {
    const real norm = sqrt(sumX * sumX + sumY * sumY);
    *dx = (real)0;
    *dy = (real)0;
    if (norm > nu) {
        const real factor = ((real)1 - nu / norm) / n;
        *dx = sumX * factor;
        *dy = sumY * factor;
    }
}

/// One sweep over the parabola block and all range sets; returns the summed squared change of
/// the increments.
inline real dk_sweep(__global real *x, __global real *parabola, __global real *range, __global real *shift,
                     const uint p, const uint pixels, const uint labels, const uint rangeSets, const real f,
                     const real lambda, const real nu, const real alpha) {
    // Each layout and sweep form uses only some of these.
    (void)shift;
    (void)pixels;
    (void)rangeSets;
    real change = (real)0;
    for (uint k = 0; k < labels; ++k) {
        const real t = ((real)k + (real)0.5) / (real)labels;
        const real c = lambda * (t - f) * (t - f);
        const real ix = DK_PARABOLA(k, 0), iy = DK_PARABOLA(k, 1), it = DK_PARABOLA(k, 2);
        const real yx = DK_X(k, 0) + ix, yy = DK_X(k, 1) + iy, yt = DK_X(k, 2) + it;
        real px = yx, py = yy, pt = yt;
        dk_project_parabola(&px, &py, &pt, alpha, c);
        const real nx = yx - px, ny = yy - py, nt = yt - pt;
        change += (nx - ix) * (nx - ix) + (ny - iy) * (ny - iy) + (nt - it) * (nt - it);
        DK_PARABOLA(k, 0) = nx;
        DK_PARABOLA(k, 1) = ny;
        DK_PARABOLA(k, 2) = nt;
        DK_X(k, 0) = px;
        DK_X(k, 1) = py;
        DK_X(k, 2) = pt;
    }
    uint s = 0;
    for (uint k1 = 0; k1 < labels; ++k1) {
#if TF_DYKSTRA_CARRIED
        real prefixX = (real)0, prefixY = (real)0, massX = (real)0, massY = (real)0;
#endif
        for (uint k2 = k1; k2 < labels; ++k2, ++s) {
            const real n = (real)(k2 - k1 + 1);
            const real qx = DK_RANGE(s, 0), qy = DK_RANGE(s, 1);
#if TF_DYKSTRA_CARRIED
            prefixX += DK_X(k2, 0);
            prefixY += DK_X(k2, 1);
            const real sumX = prefixX + massX + n * qx, sumY = prefixY + massY + n * qy;
#else
            real sumX = (real)0, sumY = (real)0;
            for (uint k = k1; k <= k2; ++k) {
                sumX += DK_X(k, 0);
                sumY += DK_X(k, 1);
            }
            sumX += n * qx;
            sumY += n * qy;
#endif
            real dx, dy;
            dk_range_step(sumX, sumY, n, nu, &dx, &dy);
            const real ex = qx - dx, ey = qy - dy;
            change += n * (ex * ex + ey * ey);
            DK_RANGE(s, 0) = dx;
            DK_RANGE(s, 1) = dy;
#if TF_DYKSTRA_CARRIED
            DK_SHIFT(k2, 0) = ex;
            DK_SHIFT(k2, 1) = ey;
            massX += n * ex;
            massY += n * ey;
#else
            for (uint k = k1; k <= k2; ++k) {
                DK_X(k, 0) += ex;
                DK_X(k, 1) += ey;
            }
#endif
        }
#if TF_DYKSTRA_CARRIED
        real shiftX = (real)0, shiftY = (real)0;
        for (uint k2 = labels; k2-- > k1;) {
            shiftX += DK_SHIFT(k2, 0);
            shiftY += DK_SHIFT(k2, 1);
            DK_X(k2, 0) += shiftX;
            DK_X(k2, 1) += shiftY;
        }
#endif
    }
    return change;
}

// The Mumford-Shah solver (cl/mumford_shah.cl) builds this file with TF_DYKSTRA_FUNCTIONS_ONLY=1
// for dk_project_parabola and dk_sweep on its own device-resident buffers, without the dispatcher.
#ifndef TF_DYKSTRA_FUNCTIONS_ONLY
#define TF_DYKSTRA_FUNCTIONS_ONLY 0
#endif
#if !TF_DYKSTRA_FUNCTIONS_ONLY

/// One package's sweeps of pixel p, both packagings: at most sweepsPerPackage (0: all up to
/// maxSweeps) from the count it reached; 1 when the pixel needs another package.
uint dk_sweep_package(__global real *x, __global real *parabola, __global real *range, __global real *shift,
                      __global const real *data, __global const real *threshold, __global uint *sweeps,
                      __global uint *converged, const uint p, const uint pixels, const uint labels,
                      const uint rangeSets, const real lambda, const real nu, const real alpha, const uint maxSweeps,
                      const uint sweepsPerPackage) {
    const real f = data[p];
    uint done = sweeps[p];
    const uint budget = sweepsPerPackage == 0 ? maxSweeps : min(maxSweeps, done + sweepsPerPackage);
    uint finished = 0;
    while (done < budget) {
        const real change = dk_sweep(x, parabola, range, shift, p, pixels, labels, rangeSets, f, lambda, nu, alpha);
        ++done;
        if (change <= threshold[p]) {
            finished = 1;
            break;
        }
    }
    sweeps[p] = done;
    converged[p] = finished;
    return !finished && done < maxSweeps;
}

__kernel void dykstra_project(TF_PROCEDURE_PARAMS, __global real *x, __global real *parabola, __global real *range,
                              __global real *shift, __global const real *data, __global const real *threshold,
                              __global uint *sweeps, __global uint *converged, const uint pixels, const uint labels,
                              const real lambda, const real nu, const real alpha, const uint maxSweeps,
                              const uint sweepsPerPackage) {
    TF_CONTEXT(tf);
    const uint rangeSets = labels * (labels + 1) / 2;
    TF_FOR_EACH_PACKAGE(tf, i) {
        const DykstraPackage package = *(__global const DykstraPackage *)tf_package(&tf, i);
        const uint p = package.pixel;
        if (dk_sweep_package(x, parabola, range, shift, data, threshold, sweeps, converged, p, pixels, labels,
                             rangeSets, lambda, nu, alpha, maxSweeps, sweepsPerPackage)) {
            uint base;
            if (!tf_reserve(&tf, TF_PROC_dykstra_project, 1, &base)) {
                tf_defer(&tf, i);
                continue;
            }
            *(__global DykstraPackage *)tf_slot(&tf, TF_PROC_dykstra_project, base) = package;
        }
    }
}

/// The fast method's packaging: one work-group per tile of get_local_size(0) consecutive pixels
/// (package.pixel is the tile's first), one work-item per pixel. A tile re-emits itself while any
/// of its pixels is unconverged; converged pixels skip their sweeps. Tiles keep neighbouring
/// work-items on neighbouring pixels after regrouping, which the pixel-minor layout needs
/// (coalescing on GPUs; on CPUs, re-emitted single pixels interleave threads within cache lines
/// and ran 3x slower on PoCL).
__kernel void dykstra_project_tiles(TF_PROCEDURE_PARAMS, __global real *x, __global real *parabola,
                                    __global real *range, __global real *shift, __global const real *data,
                                    __global const real *threshold, __global uint *sweeps, __global uint *converged,
                                    const uint pixels, const uint labels, const real lambda, const real nu,
                                    const real alpha, const uint maxSweeps, const uint sweepsPerPackage) {
    TF_CONTEXT(tf);
    __local uint scratch[2];
    __local uint unfinished;
    const uint rangeSets = labels * (labels + 1) / 2;
    TF_FOR_EACH_GROUP_PACKAGE(tf, i) {
        const DykstraPackage package = *(__global const DykstraPackage *)tf_package(&tf, i);
        const uint p = package.pixel + get_local_id(0);
        barrier(CLK_LOCAL_MEM_FENCE);  // the previous package's readers of `unfinished` are done
        if (get_local_id(0) == 0) unfinished = 0;
        barrier(CLK_LOCAL_MEM_FENCE);
        if (p < pixels && !converged[p] && sweeps[p] < maxSweeps &&
            dk_sweep_package(x, parabola, range, shift, data, threshold, sweeps, converged, p, pixels, labels,
                             rangeSets, lambda, nu, alpha, maxSweeps, sweepsPerPackage))
            atomic_or(&unfinished, 1u);
        barrier(CLK_LOCAL_MEM_FENCE);
        if (unfinished) {
            uint base;
            if (!tf_reserve_group(&tf, TF_PROC_dykstra_project, 1, &base, scratch)) {
                tf_defer_group(&tf, i, scratch);
                continue;
            }
            if (get_local_id(0) == 0) *(__global DykstraPackage *)tf_slot(&tf, TF_PROC_dykstra_project, base) = package;
        }
    }
}

// ---------------------------------------------------------------------------------------------
// parallel: the thesis' second form (section 5.3), one work-group per pixel (package.pixel), the
// range sets of a sweep processed at once by the work-items and their updates aggregated by
// reductions in local memory. Built with TF_DYKSTRA_PIXEL_MINOR=0 TF_DYKSTRA_CARRIED=0 and
// TF_DYKSTRA_LABELS (the local arrays are sized at build time; the host checks the device's
// local memory first, which is where this form runs out, thesis 6.4.3).
//
// Projecting onto all sets at once and summing the updates is not Dykstra's algorithm unless the
// sum is weighted: the simultaneous (product-space) Dykstra of Gaffke and Mathar (1989) and
// Iusem and De Pierro (1991), with fixed weights w_j summing to 1,
//   y_j = P_j(x + I_j),  I_j' = x + I_j - y_j,  x' = x + sum_j w_j (I_j - I_j'),
// converges to the same projection onto K. Weights: 1/2 for the parabola block (the only set
// that moves pt) and 1 / (2 m) for each of the m range sets. Weights that follow the number of
// active sets (the thesis' wording) change the metric every sweep and lose the guarantee.
// Each set sums its range from the local iterate as the thesis does, O(L) per set, O(L^3) per
// sweep shared by the work-items. (A prefix-sum array written by work-item 0 and read after a
// barrier read back as zeros on our PoCL, not diagnosed; the direct sums avoid it.) The
// aggregate on label k is sum over k1 <= k <= k2 of e(k1, k2): a suffix sum along each row, then
// a sum down the column k, both in local memory.
#ifndef TF_DYKSTRA_LABELS
#define TF_DYKSTRA_LABELS 1
#endif
// A power of two (the tree reduction).
#ifndef TF_DYKSTRA_GROUP
#define TF_DYKSTRA_GROUP 64
#endif
#define DK_SETS (TF_DYKSTRA_LABELS * (TF_DYKSTRA_LABELS + 1) / 2)

__kernel __attribute__((reqd_work_group_size(TF_DYKSTRA_GROUP, 1, 1))) void dykstra_project_parallel(
    TF_PROCEDURE_PARAMS, __global real *x, __global real *parabola, __global real *range, __global real *shift,
    __global const real *data, __global const real *threshold, __global uint *sweeps, __global uint *converged,
    const uint pixels, const uint labels, const real lambda, const real nu, const real alpha, const uint maxSweeps,
    const uint sweepsPerPackage) {
    TF_CONTEXT(tf);
    (void)shift;
    (void)pixels;
    __local uint scratch[2];
    __local real xs[3 * TF_DYKSTRA_LABELS];      // the pixel's iterate
    __local real step[3 * TF_DYKSTRA_LABELS];    // parabola: I - I'
    __local real rowSums[2 * DK_SETS];           // e(k1, k2), then its suffix sums along k2
    __local real partial[TF_DYKSTRA_GROUP];
    const uint lid = get_local_id(0);
    const uint rangeSets = labels * (labels + 1) / 2;
    const real parabolaWeight = (real)0.5, rangeWeight = (real)0.5 / (real)rangeSets;
    TF_FOR_EACH_GROUP_PACKAGE(tf, i) {
        const DykstraPackage package = *(__global const DykstraPackage *)tf_package(&tf, i);
        const uint p = package.pixel;
        const real f = data[p];
        barrier(CLK_LOCAL_MEM_FENCE);  // the previous package's readers are done
        for (uint j = lid; j < 3 * labels; j += TF_DYKSTRA_GROUP) xs[j] = DK_X(j / 3, j % 3);
        barrier(CLK_LOCAL_MEM_FENCE);
        uint done = sweeps[p];
        const uint budget = sweepsPerPackage == 0 ? maxSweeps : min(maxSweeps, done + sweepsPerPackage);
        uint finished = 0;
        while (done < budget) {
            real change = (real)0;
            for (uint k = lid; k < labels; k += TF_DYKSTRA_GROUP) {
                const real t = ((real)k + (real)0.5) / (real)labels;
                const real c = lambda * (t - f) * (t - f);
                const real ix = DK_PARABOLA(k, 0), iy = DK_PARABOLA(k, 1), it = DK_PARABOLA(k, 2);
                const real yx = xs[3 * k] + ix, yy = xs[3 * k + 1] + iy, yt = xs[3 * k + 2] + it;
                real px = yx, py = yy, pt = yt;
                dk_project_parabola(&px, &py, &pt, alpha, c);
                const real nx = yx - px, ny = yy - py, nt = yt - pt;
                change += (nx - ix) * (nx - ix) + (ny - iy) * (ny - iy) + (nt - it) * (nt - it);
                DK_PARABOLA(k, 0) = nx;
                DK_PARABOLA(k, 1) = ny;
                DK_PARABOLA(k, 2) = nt;
                step[3 * k] = ix - nx;
                step[3 * k + 1] = iy - ny;
                step[3 * k + 2] = it - nt;
            }
            barrier(CLK_LOCAL_MEM_FENCE);
            // All range sets against the same iterate (simultaneous).
            for (uint pair = lid; pair < labels * labels; pair += TF_DYKSTRA_GROUP) {
                const uint k1 = pair / labels, k2 = pair % labels;
                if (k2 < k1) continue;
                const uint s = k1 * labels - (k1 == 0 ? 0 : k1 * (k1 - 1) / 2) + (k2 - k1);
                const real n = (real)(k2 - k1 + 1);
                const real qx = DK_RANGE(s, 0), qy = DK_RANGE(s, 1);
                // The thesis' sum over the range (section 5.3), O(L) per set.
                real sumX = n * qx, sumY = n * qy;
                for (uint k = k1; k <= k2; ++k) {
                    sumX += xs[3 * k];
                    sumY += xs[3 * k + 1];
                }
                real dx, dy;
                dk_range_step(sumX, sumY, n, nu, &dx, &dy);
                const real ex = qx - dx, ey = qy - dy;
                change += n * (ex * ex + ey * ey);
                DK_RANGE(s, 0) = dx;
                DK_RANGE(s, 1) = dy;
                rowSums[2 * s] = ex;
                rowSums[2 * s + 1] = ey;
            }
            partial[lid] = change;
            barrier(CLK_LOCAL_MEM_FENCE);
            for (uint k1 = lid; k1 < labels; k1 += TF_DYKSTRA_GROUP) {
                const uint row = k1 * labels - (k1 == 0 ? 0 : k1 * (k1 - 1) / 2);
                for (uint k2 = labels - 1; k2 > k1; --k2) {
                    rowSums[2 * (row + k2 - k1) - 2] += rowSums[2 * (row + k2 - k1)];
                    rowSums[2 * (row + k2 - k1) - 1] += rowSums[2 * (row + k2 - k1) + 1];
                }
            }
            for (uint width = TF_DYKSTRA_GROUP / 2; width > 0; width /= 2) {
                if (lid < width) partial[lid] += partial[lid + width];
                barrier(CLK_LOCAL_MEM_FENCE);
            }
            for (uint k = lid; k < labels; k += TF_DYKSTRA_GROUP) {
                real aggX = (real)0, aggY = (real)0;
                for (uint k1 = 0; k1 <= k; ++k1) {
                    const uint s = k1 * labels - (k1 == 0 ? 0 : k1 * (k1 - 1) / 2) + (k - k1);
                    aggX += rowSums[2 * s];
                    aggY += rowSums[2 * s + 1];
                }
                xs[3 * k] += parabolaWeight * step[3 * k] + rangeWeight * aggX;
                xs[3 * k + 1] += parabolaWeight * step[3 * k + 1] + rangeWeight * aggY;
                xs[3 * k + 2] += parabolaWeight * step[3 * k + 2];
            }
            const real total = partial[0];
            barrier(CLK_LOCAL_MEM_FENCE);
            ++done;
            if (total <= threshold[p]) {
                finished = 1;
                break;
            }
        }
        for (uint j = lid; j < 3 * labels; j += TF_DYKSTRA_GROUP) DK_X(j / 3, j % 3) = xs[j];
        if (lid == 0) {
            sweeps[p] = done;
            converged[p] = finished;
        }
        if (!finished && done < maxSweeps) {
            uint base;
            if (!tf_reserve_group(&tf, TF_PROC_dykstra_project, 1, &base, scratch)) {
                tf_defer_group(&tf, i, scratch);
                continue;
            }
            if (lid == 0) *(__global DykstraPackage *)tf_slot(&tf, TF_PROC_dykstra_project, base) = package;
        }
    }
}

#endif  // !TF_DYKSTRA_FUNCTIONS_ONLY
