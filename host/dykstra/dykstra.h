#pragma once
// Projection onto the set K of the Mumford-Shah relaxation (Pock, Cremers, Bischof, Chambolle,
// ICCV 2009) by Dykstra's algorithm (thesis chapter 5, Algorithm 9), per pixel.
//
// Per pixel: L labels with levels t_k = (k + 1/2) / L, a point (px_k in R^2, pt_k) per label,
// the data value f and parameters lambda, nu, alpha > 0. K is the intersection of
//   the parabola block   pt_k >= |px_k|^2 / (4 alpha) - lambda (t_k - f)^2   for every k
//                        (one set: its labels are disjoint, closed-form projection), and
//   L(L+1)/2 range sets  |sum_{k=k1..k2} px_k| <= nu                          for k1 <= k2.
// Dykstra visits the parabola block, then the range sets in order (k1 ascending, then k2
// ascending). A range set's increment is A^T d for a single 2-vector d (A sums the range), so
// it is stored as 2 numbers; the parabola block's increment is 3L numbers.
//
// Invariant: x = x0 - sum of the increments. Certificate (no reference solver needed): the
// duality gap sum_j (sigma_j(I_j) - <I_j, x>), sigma_j the support function of set j, which with
// the maximum violation of x bounds the distance to the true projection.
//
// Methods: cpu (double, O(L^2) sweep, host threads); linear (device, one work-item per pixel,
// the sets one after another, per-pixel layout, O(L^3) naive sweep: the thesis' Algorithm 9);
// fast (device, O(L^2) carried sweep, layout per DykstraLayout, a package per tile of 32 pixels
// that runs a bounded number of sweeps and re-emits itself while a pixel is unconverged);
// parallel (device, the thesis' section 5.3: a work-group per pixel, all range sets of a sweep at
// once, their updates aggregated by reductions in local memory; simultaneous Dykstra with fixed
// weights, 1/2 parabola and 1/(2m) per range set, which converges to the same projection but
// needs many more sweeps; local memory grows as L^2 and caps L, see parallelLocalBytes). Device
// methods run in float32, or in float64 on request where the device reports cl_khr_fp64.
// fast stores the range sets' increments densely (DykstraStorage::Dense: 2 numbers per set,
// 4 (8L + L(L+1) + 4) bytes per pixel in float32) or, by default, sparsely (host/dykstra/dykstra_sparse.h:
// a sorted slot list of the sets with a non-zero increment, in tiers of growing capacity, so that
// memory follows the active sets, not L^2). Larger inputs run in chunks.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "dispatcher/run_report.h"

namespace tierflow {

class Executor;

enum class DykstraMethod { Cpu, Linear, Fast, Parallel };
std::string_view to_string(DykstraMethod method);
/// "cpu", "linear", "fast", "parallel"; throws InputError naming `option` otherwise.
DykstraMethod parseDykstraMethod(std::string_view name, std::string_view option = "--method");

struct KSet {
    size_t labels = 1;
    double lambda = 1.0, nu = 1.0, alpha = 1.0;
    double level(size_t k) const { return (double(k) + 0.5) / double(labels); }
    size_t rangeSets() const { return labels * (labels + 1) / 2; }
    /// Throws InputError when L = 0 or a parameter is not a positive finite number.
    void validate() const;
};

/// fast: how the range sets' increments are stored (host/dykstra/dykstra_sparse.h). Both give the same
/// iterates: the sparse sweep skips only the storage of sets whose increment is exactly zero.
enum class DykstraStorage { Dense, Sparse };
std::string_view to_string(DykstraStorage storage);
/// "dense", "sparse"; throws InputError naming `option` otherwise.
DykstraStorage parseDykstraStorage(std::string_view name, std::string_view option = "--storage");

/// Sparse storage: where a work-item's scratch of the sweep lives, its px values and its row's
/// shifts (2L numbers each). Local: both in local memory where they fit the device's (px first);
/// ShiftsGlobal: the shifts in global memory, which halves a work-group's local memory (more
/// work-groups per compute unit on a GPU, for global traffic per set); Global: both in global
/// memory (what Local falls back to where local memory is short).
enum class DykstraScratch { Local, ShiftsGlobal, Global };
std::string_view to_string(DykstraScratch scratch);
/// "local", "shifts-global", "global"; throws InputError naming `option` otherwise.
DykstraScratch parseDykstraScratch(std::string_view name, std::string_view option = "--sparse-scratch");

/// Device state layout. Pixel-minor (constraint-major) lets neighbouring work-items of a GPU read
/// neighbouring addresses; on a CPU device a work-item runs alone on a core, where per-pixel
/// blocks keep its state in few cache lines (pixel-minor ran 4-15x slower on PoCL at L >= 64).
enum class DykstraLayout { Auto, PixelMinor, PixelMajor };

struct DykstraSettings {
    DykstraMethod method = DykstraMethod::Fast;
    /// Birgin-Raydan rule: stop a pixel once the root of the summed squared change of all its
    /// increments over one sweep is at most tolerance * (1 + |x0|) (|x0| the pixel's norm).
    double tolerance = 1e-5;
    int maxSweeps = 10000;
    /// Device methods: sweeps a package runs before it re-emits an unconverged pixel; 0 runs
    /// every pixel to the end in one launch (the plain launch).
    int sweepsPerPackage = 32;
    /// Device methods in float64 (cl_khr_fp64 required, else an InputError); float32 otherwise.
    bool deviceDouble = false;
    /// fast: Auto is pixel-minor on GPUs and pixel-major elsewhere; linear is always pixel-major
    /// (the thesis' layout).
    DykstraLayout layout = DykstraLayout::Auto;
    /// Device methods: pixels per chunk (one event each) at most; 0: as many as memory allows.
    size_t chunkPixels = 0;
    /// fast: dense or sparse increments (sparse by default on every device).
    DykstraStorage storage = DykstraStorage::Sparse;
    /// Sparse: slots per pixel of the first tier; each further tier has `sparseGrowth` times
    /// more, up to L(L+1)/2 (every set: it cannot overflow).
    size_t sparseFirstCapacity = 32;
    size_t sparseGrowth = 4;
    /// Sparse: sweeps a pixel runs in one round of the tiers at most (0: no limit), so that one
    /// tier's slowest pixels do not hold back the pixels waiting for another tier.
    size_t sparseRoundSweeps = 1024;
    /// Sparse: pixels a chunk of a larger tier may hold even beyond the first tier's memory
    /// budget; 0: 8 tiles per compute unit of the device (enough to fill it).
    size_t sparseMinimumChunk = 0;
    /// Sparse: where the sweep keeps its scratch (host/dykstra/dykstra_sparse.h sparseScratchPlacement).
    DykstraScratch sparseScratch = DykstraScratch::Local;
};

/// One tier of the sparse storage in a projection: the pixels that reached it and its memory.
struct SparseTierReport {
    size_t capacity = 0;      ///< slots per pixel
    size_t pixels = 0;        ///< times a pixel entered this tier
    size_t overflowed = 0;    ///< times a pixel moved on to the next tier
    size_t demoted = 0;       ///< times a pixel moved down to a smaller tier
    size_t maxSlots = 0;      ///< most slots a pixel of this tier held at the end of a sweep
    size_t bytes = 0;         ///< device bytes of this tier's largest chunk (chunks run one at a time)
    size_t bytesPerPixel = 0;
};

struct ProjectionStatistics {
    std::vector<int> sweeps;      ///< per pixel
    std::vector<uint8_t> converged;
    double maxViolation = 0.0;    ///< over all pixels and sets, in the set's own units
    double gap = 0.0;             ///< duality gap summed over pixels (double evaluation)
    double maxPixelGap = 0.0;
    double seconds = 0.0;         ///< the projection itself (set-up and readback included)
    std::string device;           ///< "host" for cpu
    std::string layout;           ///< device methods: "pixel-minor" or "pixel-major"
    RunReport dispatcher;         ///< device methods, accumulated over chunks
    size_t chunks = 0;
    std::string storage;          ///< fast: "dense" or "sparse"; empty otherwise
    /// Sparse: the tiers that ran, smallest capacity first.
    std::vector<SparseTierReport> tiers;
    /// Device bytes of the projection's state at the most (its largest chunk: chunks and tiers
    /// run one after another).
    size_t deviceBytes = 0;
    /// Sparse: range sets with a non-zero increment at the end, summed over pixels.
    size_t activeSets = 0;
    /// {"sweeps": {min, max, mean, p50, p90, p99, histogram}, "unconverged", "max_violation", "gap", ...}
    std::string toJson() const;
};

/// Device bytes a pixel needs under `settings` (thesis eq. 6.2 for this implementation): x and
/// the parabola increment 3L each, 2 per range set (no index lists: the sets are implicit), the
/// carried sweep's 2L row shifts (fast only), data, threshold, sweep count and flag; 4 or 8 bytes
/// per number (deviceDouble). 0 for cpu. fast with sparse storage: the first tier's bytes on a
/// device with `localMemBytes` of local memory (host/dykstra/dykstra_sparse.h sparseBytesPerPixel).
size_t deviceBytesPerPixel(const KSet &set, const DykstraSettings &settings, size_t localMemBytes = 48 * 1024);

/// parallel: work-items per work-group (a power of two, the reduction's).
inline constexpr size_t kDykstraParallelGroup = 64;

/// Local memory one work-group of the parallel method needs (0 for the other methods):
/// 4 or 8 bytes times (6L + L(L+1) + kDykstraParallelGroup), plus 8. The device methods
/// refuse with an InputError naming L where it exceeds the device's local memory.
size_t parallelLocalBytes(const KSet &set, const DykstraSettings &settings);

/// Dykstra's increments of every pixel, kept from one projection to the next (warm start).
/// Dykstra's algorithm is block coordinate ascent on the dual problem
///   min_I  1/2 |x0 - sum_j I_j|^2 + sum_j sigma_j(I_j)   (sigma_j the support function of set j),
/// whose blocks are the sets' increments; it converges from any increments (Tseng 1993 for
/// smooth-plus-separable duals), so a projection of a new x0 may start from the increments of the
/// last one with x = x0 - sum_j I_j (the invariant). Where x0 moved little (the dual step of the
/// Mumford-Shah solver) a few sweeps suffice. Increments are stored in double in the canonical
/// layout of dykstra_detail::PixelState; for the parallel method they are the weighted ones
/// (x = x0 - sum_j w_j I_j), so a state moves between methods.
struct DykstraState {
    size_t pixels = 0, labels = 0;
    std::vector<double> parabola;  ///< pixels * 3L: the parabola block's increment per label
    std::vector<double> range;     ///< pixels * 2 * rangeSets: set (k1, k2) at dykstra_detail::rangeIndex
    bool matches(size_t pixelCount, size_t labelCount) const {
        return pixels == pixelCount && labels == labelCount && parabola.size() == pixels * 3 * labels &&
               range.size() == pixels * labels * (labels + 1);
    }
    /// All increments zero: the next projection is a cold start.
    void reset(size_t pixelCount, size_t labelCount) {
        pixels = pixelCount, labels = labelCount;
        parabola.assign(pixels * 3 * labels, 0.0);
        range.assign(pixels * labels * (labels + 1), 0.0);
    }
};

/// Projects each of `pixels` points (x: pixels * L * 3 numbers, (px.x, px.y, pt) per label,
/// labels fastest) onto K with the data `data` (pixels values) in place. `executor` is needed by
/// the device methods (the first device runs them) and ignored by cpu. With `warmStart`, the
/// projection starts from its increments (a state of another size is reset first, a cold start)
/// and leaves the final increments there; the stopping rule and certificate are unchanged.
ProjectionStatistics projectOntoK(std::vector<double> &x, const std::vector<double> &data, const KSet &set,
                                  const DykstraSettings &settings, Executor *executor = nullptr,
                                  DykstraState *warmStart = nullptr);

namespace dykstra_detail {

/// Closed-form projection of (px, pt) onto {pt >= |px|^2 / (4 alpha) - c} (c may be any sign).
/// Scaled by a = 1 / (4 alpha) the set is Y >= R^2 with R = a |px|, Y = a (pt + c); the nearest
/// point has radius R' the positive root of 2 R'^3 + (1 - 2Y) R' - R = 0 (unique for R > 0). The
/// root uses no cubes of the coefficients (they overflow float for |Y| past ~1e12): Cardano as
/// R' = -q / (u^2 + p/3 + (p/(3u))^2) with u^3 = -q/2 + sqrt(D), all terms positive (no
/// cancellation), and the trigonometric form where D < 0. Same arithmetic as the device code.
template <typename Real>
inline void projectParabola(Real &px, Real &py, Real &pt, Real alpha, Real c) {
    const Real a = Real(1) / (Real(4) * alpha);
    const Real r = std::sqrt(px * px + py * py);
    const Real shifted = pt + c;
    if (shifted >= a * r * r) return;
    const Real R = a * r, Y = a * shifted;
    if (!(R > Real(0))) {  // on the axis: the apex (Y < 0 here)
        px = Real(0), py = Real(0), pt = -c;
        return;
    }
    const Real p = (Real(1) - Real(2) * Y) / Real(2);
    const Real h = R / Real(4);  // -q/2
    const Real w = p / Real(3);
    Real root;
    if (w < Real(0)) {
        const Real m = -w;
        const Real m32 = m * std::sqrt(m);
        const Real ratio = h / m32;  // D < 0 exactly when ratio < 1
        if (ratio < Real(1)) {
            root = Real(2) * std::sqrt(m) * std::cos(std::acos(ratio) / Real(3));
        } else {
            const Real u = std::cbrt(h + h * std::sqrt(std::max(Real(0), Real(1) - Real(1) / (ratio * ratio))));
            const Real v = w / u;
            root = Real(2) * h / (u * u + w + v * v);
        }
    } else {
        const Real w32 = w * std::sqrt(w);
        const Real big = std::max(h, w32), small = std::min(h, w32);
        const Real ratio = small / big;
        const Real sqrtD = big * std::sqrt(Real(1) + ratio * ratio);
        const Real u = std::cbrt(h + sqrtD);
        const Real v = w / u;
        root = Real(2) * h / (u * u + w + v * v);
    }
    root = std::min(root, R);  // the root lies in (0, R]; rounding may step past it
    const Real scale = root / R;
    px *= scale;
    py *= scale;
    pt = root * root / a - c;
}

/// One pixel's Dykstra state in the canonical layout (double on the host).
struct PixelState {
    std::vector<double> x;          ///< L * 3
    std::vector<double> parabola;   ///< L * 3, the parabola block's increment
    std::vector<double> range;      ///< rangeSets * 2, set (k1, k2) at rangeIndex(L, k1, k2)
};

inline size_t rangeIndex(size_t labels, size_t k1, size_t k2) {
    // Rows k1 = 0..L-1 hold L - k1 sets each.
    return k1 * labels - (k1 == 0 ? 0 : k1 * (k1 - 1) / 2) + (k2 - k1);
}

/// The parabola block of a sweep, for every label k: (px, pt) of x and its increment (3 values
/// each per label) projected onto the label's parabola; returns the block's squared increment
/// change. Shared by the dense sweeps and the sparse one, which must agree bit for bit.
inline double sweepParabola(double *x, double *parabola, double f, const KSet &set) {
    double change = 0.0;
    for (size_t k = 0; k < set.labels; ++k) {
        const double t = set.level(k);
        const double c = set.lambda * (t - f) * (t - f);
        double *inc = &parabola[3 * k];
        double *xk = &x[3 * k];
        const double y[3] = {xk[0] + inc[0], xk[1] + inc[1], xk[2] + inc[2]};
        double p[3] = {y[0], y[1], y[2]};
        projectParabola(p[0], p[1], p[2], set.alpha, c);
        for (int i = 0; i < 3; ++i) {
            const double next = y[i] - p[i];
            change += (next - inc[i]) * (next - inc[i]);
            inc[i] = next;
            xk[i] = p[i];
        }
    }
    return change;
}

/// One range set's step of the carried sweep: the increment d of the set whose shifted range
/// sum is (sumX, sumY) over n labels (zero when the sum is inside the disk of radius nu).
/// Shared by the dense and the sparse host sweeps, which must agree bit for bit.
inline void rangeStep(double sumX, double sumY, double n, double nu, double &dx, double &dy) {
    const double norm = std::sqrt(sumX * sumX + sumY * sumY);
    dx = 0.0, dy = 0.0;
    if (norm > nu) {
        const double factor = (1.0 - nu / norm) / n;
        dx = sumX * factor;
        dy = sumY * factor;
    }
}

/// The end of a row k1 of the carried sweep: the row's shifts (shift[2 k2], shift[2 k2 + 1] for
/// k2 >= k1) applied to px as one suffix sum, so that label k2 receives the shifts of all sets
/// (k1, k) with k >= k2 that contain it. x holds (px.x, px.y, pt) per label.
inline void applyRowShifts(const double *shift, double *x, size_t k1, size_t labels) {
    double shiftX = 0.0, shiftY = 0.0;
    for (size_t k2 = labels; k2-- > k1;) {
        shiftX += shift[2 * k2];
        shiftY += shift[2 * k2 + 1];
        x[3 * k2] += shiftX;
        x[3 * k2 + 1] += shiftY;
    }
}

/// The sweep's squared increment change (Birgin-Raydan), shared by both sweep forms.
/// Naive: every range set sums its range and shifts it (O(L^3)).
double sweepNaive(PixelState &state, double f, const KSet &set);
/// Carried: the range sum of (k1, k2 + 1) is that of (k1, k2) plus one start value plus the
/// shift mass so far; the row's shifts are applied afterwards as one suffix sum (O(L^2)).
double sweepFast(PixelState &state, double f, const KSet &set);

/// x = x0 - sum_j I_j from the increments in `state` (O(L^2): the range sets' increments summed
/// per label by a running sum over k1); writes state.x.
void startFromIncrements(PixelState &state, const double *x0, size_t labels);

/// Duality gap sum_j (sigma_j(I_j) - <I_j, x>) and maximum violation of one pixel's state.
struct Certificate {
    double gap = 0.0, violation = 0.0;
};
Certificate certificate(const PixelState &state, double f, const KSet &set);

}  // namespace dykstra_detail

}  // namespace tierflow
