// Dykstra's projection onto the Mumford-Shah set K with sparse range increments (fast,
// DykstraStorage::Sparse; the storage, tiers and layouts are described in host/dykstra/dykstra_sparse.h).
// Built after cl/dykstra_project.cl with TF_DYKSTRA_FUNCTIONS_ONLY=1, which gives `real`,
// dk_project_parabola, the range-set step dk_range_step and the dense sweep dk_sweep whose
// arithmetic this sweep repeats operation for operation (so that both give the same iterates),
// and after cl/dispatcher_queue.cl.
//
// Kernel dykstra_sparse_tiles: one work-group of TF_DYKSTRA_SPARSE_GROUP work-items per package, a tile of
// TF_DYKSTRA_SPARSE_GROUP consecutive pixels of this tier (package.pixel is the tile's first). Every work-item
// visits every range set in the same order, so the O(L^2) scan runs in lockstep across the warp
// and only the slot handling diverges. The scan reads the pixel's px values and writes the row's
// shifts in local memory (TF_DYKSTRA_SPARSE_WORK_LOCAL, TF_DYKSTRA_SPARSE_SHIFT_LOCAL; global
// scratch where they do not fit), so global memory sees the parabola block (O(L)) and the slots
// of the active sets per sweep.
//
// Two copies of the state (x, parabola increment, slots); a sweep reads copy `parity` and writes
// the other, and commits by flipping the parity. A sweep that needs more than `capacity` slots is
// abandoned uncommitted: the pixel keeps the state at the start of that sweep and leaves with
// status DS_OVERFLOW, for the next tier (the host moves it). A committed sweep that leaves fewer
// than `demoteBelow` slots (0: never) stops the pixel with status DS_DEMOTE, for a smaller tier:
// the first sweeps from zero increments activate most sets, the later ones a few percent. A pixel
// that reaches pauseAt[p] sweeps stops with status DS_PAUSED, so that one event's slowest pixels
// do not hold back the pixels that wait for another tier (the host runs the tiers in rounds). A
// tile re-emits itself while any of its pixels is still running, as dykstra_project_tiles does.

#ifndef TF_DYKSTRA_SPARSE_LABELS
#define TF_DYKSTRA_SPARSE_LABELS 1
#endif
#ifndef TF_DYKSTRA_SPARSE_GROUP
#define TF_DYKSTRA_SPARSE_GROUP 32
#endif
// 1: constraint-major, pixel-minor (GPUs); 0: per-pixel blocks (CPUs).
#ifndef TF_DYKSTRA_SPARSE_PIXEL_MINOR
#define TF_DYKSTRA_SPARSE_PIXEL_MINOR 1
#endif
#ifndef TF_DYKSTRA_SPARSE_WORK_LOCAL
#define TF_DYKSTRA_SPARSE_WORK_LOCAL 1
#endif
#ifndef TF_DYKSTRA_SPARSE_SHIFT_LOCAL
#define TF_DYKSTRA_SPARSE_SHIFT_LOCAL 1
#endif
// This tier's procedure (its tiles re-emit themselves to it).
#ifndef TF_DYKSTRA_SPARSE_PROC
#define TF_DYKSTRA_SPARSE_PROC 0
#endif

#if TF_DYKSTRA_DOUBLE
typedef double2 real2;
#else
typedef float2 real2;
#endif

// Status per pixel (host: SparseStatus in host/dykstra/dykstra_sparse.cpp).
#define DS_RUNNING 0u
#define DS_CONVERGED 1u
#define DS_OUT_OF_SWEEPS 2u
#define DS_OVERFLOW 3u
#define DS_DEMOTE 4u
#define DS_PAUSED 5u
#define DS_NO_SET 0xffffffffu

#if TF_DYKSTRA_SPARSE_PIXEL_MINOR
#define DS_X(c, k, comp) x[(((ulong)(c) * labels + (k)) * 3 + (comp)) * pixels + p]
#define DS_PARABOLA(c, k, comp) parabola[(((ulong)(c) * labels + (k)) * 3 + (comp)) * pixels + p]
// Slot-major, pixel-minor within a tile: slot j of the tile's work-items is one run of
// TF_DYKSTRA_SPARSE_GROUP.
#define DS_SLOT_BASE(c)                                                                          \
    ((((ulong)(p / TF_DYKSTRA_SPARSE_GROUP) * 2 + (c)) * capacity) * TF_DYKSTRA_SPARSE_GROUP + \
     p % TF_DYKSTRA_SPARSE_GROUP)
#define DS_SLOT_STRIDE TF_DYKSTRA_SPARSE_GROUP
#define DS_WORK_GLOBAL(k) work[(ulong)(k) * pixels + p]
#define DS_SHIFT_GLOBAL(k) shift[(ulong)(k) * pixels + p]
// Interleaved by work-item: the warp's reads of one label hit distinct banks.
#define DS_WORK_LOCAL_AT(k) workLocal[(k) * TF_DYKSTRA_SPARSE_GROUP + lid]
#define DS_SHIFT_LOCAL_AT(k) shiftLocal[(k) * TF_DYKSTRA_SPARSE_GROUP + lid]
#else
#define DS_X(c, k, comp) x[(((ulong)p * 2 + (c)) * labels + (k)) * 3 + (comp)]
#define DS_PARABOLA(c, k, comp) parabola[(((ulong)p * 2 + (c)) * labels + (k)) * 3 + (comp)]
#define DS_SLOT_BASE(c) (((ulong)p * 2 + (c)) * capacity)
#define DS_SLOT_STRIDE 1
#define DS_WORK_GLOBAL(k) work[(ulong)p * labels + (k)]
#define DS_SHIFT_GLOBAL(k) shift[(ulong)p * labels + (k)]
// A work-item's arrays contiguous: on a CPU it runs alone through its pixel.
#define DS_WORK_LOCAL_AT(k) workLocal[lid * TF_DYKSTRA_SPARSE_LABELS + (k)]
#define DS_SHIFT_LOCAL_AT(k) shiftLocal[lid * TF_DYKSTRA_SPARSE_LABELS + (k)]
#endif

#if TF_DYKSTRA_SPARSE_WORK_LOCAL
#define DS_WORK(k) DS_WORK_LOCAL_AT(k)
#else
#define DS_WORK(k) DS_WORK_GLOBAL(k)
#endif
#if TF_DYKSTRA_SPARSE_SHIFT_LOCAL
#define DS_SHIFT(k) DS_SHIFT_LOCAL_AT(k)
#else
#define DS_SHIFT(k) DS_SHIFT_GLOBAL(k)
#endif

__kernel void dykstra_sparse_tiles(TF_PROCEDURE_PARAMS, __global real *x, __global real *parabola,
                                   __global uint *slotSet, __global real2 *slotValue, __global uint *slotCount,
                                   __global uint *parity, __global real2 *work, __global real2 *shift,
                                   __global const real *data, __global const real *threshold,
                                   __global uint *sweeps, __global const uint *pauseAt, __global uint *status,
                                   const uint pixels,
                                   const uint labels, const uint capacity, const uint demoteBelow,
                                   const real lambda, const real nu, const real alpha, const uint maxSweeps,
                                   const uint sweepsPerPackage) {
    TF_CONTEXT(tf);
    // Each placement uses only one of the local and global forms.
    (void)work;
    (void)shift;
    __local uint scratch[2];
    __local uint unfinished;
#if TF_DYKSTRA_SPARSE_WORK_LOCAL
    __local real2 workLocal[TF_DYKSTRA_SPARSE_LABELS * TF_DYKSTRA_SPARSE_GROUP];
#endif
#if TF_DYKSTRA_SPARSE_SHIFT_LOCAL
    __local real2 shiftLocal[TF_DYKSTRA_SPARSE_LABELS * TF_DYKSTRA_SPARSE_GROUP];
#endif
    const uint lid = get_local_id(0);
    TF_FOR_EACH_GROUP_PACKAGE(tf, i) {
        const DykstraPackage package = *(__global const DykstraPackage *)tf_package(&tf, i);
        const uint p = package.pixel + lid;
        barrier(CLK_LOCAL_MEM_FENCE);  // the previous package's readers of `unfinished` are done
        if (lid == 0) unfinished = 0;
        barrier(CLK_LOCAL_MEM_FENCE);
        if (p < pixels && status[p] == DS_RUNNING) {
            const real f = data[p];
            const real changeLimit = threshold[p];
            uint c = parity[p], count = slotCount[p], done = sweeps[p];
            const uint sweepLimit = min(maxSweeps, pauseAt[p]);
            const uint budget = sweepsPerPackage == 0 ? sweepLimit : min(sweepLimit, done + sweepsPerPackage);
            uint state = DS_RUNNING;
            for (uint k = 0; k < labels; ++k) DS_WORK(k) = (real2)(DS_X(c, k, 0), DS_X(c, k, 1));
            while (done < budget) {
                const uint next = 1 - c;
                real change = (real)0;
                // The parabola block (dk_sweep's first loop).
                for (uint k = 0; k < labels; ++k) {
                    const real t = ((real)k + (real)0.5) / (real)labels;
                    const real cost = lambda * (t - f) * (t - f);
                    const real ix = DS_PARABOLA(c, k, 0), iy = DS_PARABOLA(c, k, 1), it = DS_PARABOLA(c, k, 2);
                    const real2 w = DS_WORK(k);
                    const real yx = w.x + ix, yy = w.y + iy, yt = DS_X(c, k, 2) + it;
                    real px = yx, py = yy, pt = yt;
                    dk_project_parabola(&px, &py, &pt, alpha, cost);
                    const real nx = yx - px, ny = yy - py, nt = yt - pt;
                    change += (nx - ix) * (nx - ix) + (ny - iy) * (ny - iy) + (nt - it) * (nt - it);
                    DS_PARABOLA(next, k, 0) = nx;
                    DS_PARABOLA(next, k, 1) = ny;
                    DS_PARABOLA(next, k, 2) = nt;
                    DS_WORK(k) = (real2)(px, py);
                    DS_X(next, k, 2) = pt;
                }
                // The range sets in sweep order; the old list is read and the new one written
                // in that order (a merge).
                // The next stored set and its increment are loaded one hit ahead, so that a hit
                // does not wait for global memory.
                __global const uint *readSet = slotSet + DS_SLOT_BASE(c);
                __global const real2 *readValue = slotValue + DS_SLOT_BASE(c);
                __global uint *writeSet = slotSet + DS_SLOT_BASE(next);
                __global real2 *writeValue = slotValue + DS_SLOT_BASE(next);
                uint read = 0, written = 0;
                uint nextSet = DS_NO_SET;
                real2 nextValue = (real2)((real)0, (real)0);
                if (count > 0) {
                    nextSet = readSet[0];
                    nextValue = readValue[0];
                }
                bool overflow = false;
                uint s = 0;
                for (uint k1 = 0; k1 < labels; ++k1) {
                    real prefixX = (real)0, prefixY = (real)0, massX = (real)0, massY = (real)0;
                    for (uint k2 = k1; k2 < labels; ++k2, ++s) {
                        const real n = (real)(k2 - k1 + 1);
                        real qx = (real)0, qy = (real)0;
                        if (s == nextSet) {
                            qx = nextValue.x;
                            qy = nextValue.y;
                            ++read;
                            nextSet = DS_NO_SET;
                            if (read < count) {
                                nextSet = readSet[read * DS_SLOT_STRIDE];
                                nextValue = readValue[read * DS_SLOT_STRIDE];
                            }
                        }
                        const real2 w = DS_WORK(k2);
                        prefixX += w.x;
                        prefixY += w.y;
                        const real sumX = prefixX + massX + n * qx, sumY = prefixY + massY + n * qy;
                        real dx, dy;
                        dk_range_step(sumX, sumY, n, nu, &dx, &dy);
                        // A violated set keeps a slot unless its increment rounds to zero.
                        const bool active = dx != (real)0 || dy != (real)0;
                        if (active) {
                            if (written == capacity) {
                                overflow = true;
                                break;
                            }
                            writeSet[written * DS_SLOT_STRIDE] = s;
                            writeValue[written * DS_SLOT_STRIDE] = (real2)(dx, dy);
                            ++written;
                        }
                        const real ex = qx - dx, ey = qy - dy;
                        change += n * (ex * ex + ey * ey);
                        DS_SHIFT(k2) = (real2)(ex, ey);
                        massX += n * ex;
                        massY += n * ey;
                    }
                    if (overflow) break;
                    real shiftX = (real)0, shiftY = (real)0;
                    for (uint k2 = labels; k2-- > k1;) {
                        const real2 e = DS_SHIFT(k2);
                        shiftX += e.x;
                        shiftY += e.y;
                        real2 w = DS_WORK(k2);
                        w.x += shiftX;
                        w.y += shiftY;
                        DS_WORK(k2) = w;
                    }
                }
                if (overflow) {
                    state = DS_OVERFLOW;
                    break;
                }
                for (uint k = 0; k < labels; ++k) {
                    const real2 w = DS_WORK(k);
                    DS_X(next, k, 0) = w.x;
                    DS_X(next, k, 1) = w.y;
                }
                c = next;
                count = written;
                ++done;
                if (change <= changeLimit) {
                    state = DS_CONVERGED;
                    break;
                }
                if (count < demoteBelow) {
                    state = DS_DEMOTE;
                    break;
                }
            }
            if (state == DS_RUNNING && done >= maxSweeps) state = DS_OUT_OF_SWEEPS;
            if (state == DS_RUNNING && done >= sweepLimit) state = DS_PAUSED;
            parity[p] = c;
            slotCount[p] = count;
            sweeps[p] = done;
            status[p] = state;
            if (state == DS_RUNNING) atomic_or(&unfinished, 1u);
        }
        barrier(CLK_LOCAL_MEM_FENCE);
        if (unfinished) {
            uint base;
            if (!tf_reserve_group(&tf, TF_DYKSTRA_SPARSE_PROC, 1, &base, scratch)) {
                tf_defer_group(&tf, i, scratch);
                continue;
            }
            if (lid == 0) *(__global DykstraPackage *)tf_slot(&tf, TF_DYKSTRA_SPARSE_PROC, base) = package;
        }
    }
}
