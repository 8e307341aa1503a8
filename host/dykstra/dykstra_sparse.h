#pragma once
// Sparse storage of the range sets' increments for Dykstra's projection (host/dykstra/dykstra.h, method
// fast, DykstraStorage::Sparse; issue 5 (c)).
//
// A range set needs stored state only while its increment is non-zero: a set that is satisfied
// and has a zero increment is an exact no-op of Dykstra's step (its sum is projected onto itself,
// the increment stays zero, nothing moves), but a set with a non-zero increment must be visited
// in every sweep even while satisfied (its step hands the increment back). At the solution only a
// few percent of the L(L+1)/2 sets are active, so each pixel keeps a slot list (set index, the
// 2-vector increment), sorted by the sweep order. The O(L^2) carried sweep (sweepFast) still visits
// every set and computes its range sum; it reads a set's increment from the list when the list's
// next entry is that set (zero otherwise), and writes the new list while it sweeps: a set whose
// new increment is non-zero gets a slot (a newly violated set is inserted in order, since the
// list is written in sweep order, insertion is linear), one whose increment became exactly zero is
// dropped. The arithmetic is the dense sweep's, so the iterates are the same bit for bit.
//
// Tiers. A pixel's list has a capacity S from a ladder (sparseFirstCapacity, times sparseGrowth,
// ..., up to L(L+1)/2, which cannot overflow). Each tier is a procedure of one graph (its tiles
// re-emit themselves to it), and one event runs a chunk of every tier that has pixels waiting, so
// the tiers progress together. The procedure keeps two copies of the state (x, parabola
// increment, slot list) and writes the other copy while it sweeps; a sweep that would need more
// than S slots is not committed (the pixel keeps the state at the start of that sweep) and the
// pixel stops. Once the event has drained, the overflowed pixels, with their committed state (x,
// parabola increment, slots, sweeps done), are the next tier's in the next event: its procedure
// takes them over in tiles of its own, and its memory is allocated for the pixels that reached
// it. (Regrouping on the host between events, not by re-emission to the next tier inside one
// event, is what makes that allocation exact: inside an event the next tier's storage would have
// to be sized before anyone knows how many pixels reach it.)
//
// Down again. From zero increments the first sweeps violate most sets (each projection leaves its
// sum at nu, so the next longer range is over it again), the later ones a few percent: at L = 64
// every pixel of random inputs climbs to 512 slots in its first sweep and needs about 60 at the end.
// A pixel whose committed slots fit half of the next smaller tier stops too (demotion), and the
// larger tiers run in chunks within the first tier's budget (its bytes for all pixels; at least
// sparseMinimumChunk pixels, enough to fill the device), so memory follows the steady state, not
// the first sweeps. Each event runs a pixel for at most sparseRoundSweeps sweeps (then it pauses
// and is re-tiered), so that pixels waiting to move wait for at most that many sweeps.
//
// Device state of one tier, per pixel, 4 or 8 bytes per number r: x and the parabola increment
// 2 x 3L each, the slot values 2 x 2S, the slot set indices 2 x S uints, data, threshold; slot
// count, copy parity, sweeps and status uints. During a sweep the pixel's px values and the row's
// shifts are kept in local memory (2L numbers each per work-item) where they fit the device's
// local memory, else in global scratch (2L each). Layout on GPUs: constraint-major and pixel-minor,
// the slots slot-major and pixel-minor within tiles of kSparseTilePixels, so that a warp's
// work-items read neighbouring addresses; on CPUs per-pixel blocks (as DykstraLayout).

#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "host/dykstra/dykstra.h"

namespace tierflow {

class Executor;

namespace dykstra_detail {

/// fast with sparse storage: pixels per package (a warp) and per tile of the slot layout.
inline constexpr size_t kSparseTilePixels = 32;

struct SparseSlot {
    uint32_t set = 0;  ///< rangeIndex(L, k1, k2)
    double dx = 0.0, dy = 0.0;
    bool operator==(const SparseSlot &) const = default;
};

/// One pixel's Dykstra state with sparse range increments (double on the host): the canonical
/// PixelState with `range` replaced by the sorted list of sets with a non-zero increment.
struct SparsePixelState {
    std::vector<double> x;          ///< L * 3
    std::vector<double> parabola;   ///< L * 3
    std::vector<SparseSlot> slots;  ///< ascending set index, every increment non-zero
};

struct SparseSweepResult {
    double change = 0.0;    ///< the sweep's squared increment change (Birgin-Raydan), as sweepFast
    bool overflow = false;  ///< more than `capacity` slots were needed; the state is unchanged
};

/// One sweep of sweepFast on sparse state: the same arithmetic (so the same iterates, bit for
/// bit), reading and writing stored increments only for slotted sets. A sweep that needs more
/// than `capacity` slots leaves `state` as it was and reports overflow (the device's tier exit).
SparseSweepResult sweepSparse(SparsePixelState &state, double f, const KSet &set,
                              size_t capacity = std::numeric_limits<size_t>::max());

/// The dense state of a sparse one (range increments zero outside the slots), and back (every
/// non-zero increment gets a slot).
PixelState toDense(const SparsePixelState &state, size_t labels);
SparsePixelState toSparse(const PixelState &state);

/// Slots per pixel of each tier, first to last; the last is L(L+1)/2 (never overflows).
std::vector<size_t> sparseTierCapacities(const KSet &set, const DykstraSettings &settings);

/// Where the sweep keeps a work-item's px values (`work`) and its row's shifts (`shift`) under
/// `scratch`: local memory when kSparseTilePixels work-items' arrays fit `localMemBytes` (px first:
/// it is read twice per set, the shifts once), else global scratch.
struct SparseScratchPlacement {
    bool workInLocal = true, shiftInLocal = true;
};
SparseScratchPlacement sparseScratchPlacement(size_t labels, size_t realBytes, size_t localMemBytes,
                                              DykstraScratch scratch = DykstraScratch::Local);

/// Device bytes per pixel of a tier with `capacity` slots (see the file comment).
size_t sparseBytesPerPixel(const KSet &set, const DykstraSettings &settings, size_t capacity, size_t localMemBytes);

/// projectOntoK for method fast with sparse storage on the executor's devices.
ProjectionStatistics projectDeviceSparse(std::vector<double> &x, const std::vector<double> &data, const KSet &set,
                                         const DykstraSettings &settings, Executor &executor, DykstraState *warm);

// Shared with host/dykstra/dykstra.cpp's other methods.
/// (tolerance * (1 + |x0|))^2 for one pixel.
double pixelThreshold(const double *x0, size_t labels, double tolerance);
/// Sums the pixels' certificates into stats' gap, maximum pixel gap and maximum violation.
void finishCertificates(ProjectionStatistics &stats, const std::vector<Certificate> &certificates);
/// Throws InputError naming the device that lacks cl_khr_fp64 where `deviceDouble` asks for it.
void requireDeviceDouble(Executor &executor, const DykstraSettings &settings);

}  // namespace dykstra_detail

}  // namespace tierflow
