#pragma once
// The Mumford-Shah image solver of Pock, Cremers, Bischof and Chambolle ("An algorithm for
// minimizing the Mumford-Shah functional", ICCV 2009): the convex relaxation of
//   E(u) = lambda int (u - f)^2 + alpha int_{Omega \ S} |grad u|^2 + nu length(S),   u, f in [0, 1],
// in a lifted variable v(x, t) = 1[u(x) > t], minimised by the primal-dual algorithm of Chambolle
// and Pock (2011) with the dual step projected onto K (host/dykstra/dykstra.h) by warm-started Dykstra.
//
// Discrete set. Pixels (i, j) at spacing h (default 1 / max(width, height): the image spans the
// unit square, so the parameters do not depend on the resolution); labels k = 0..L-1 at spacing
// 1/L with levels t_k = (k + 1/2) / L. The primal v_{i,j,k} in [0, 1], nodes k = 0..L-1 with
// v_0 = 1 (the first) and an implicit v_L = 0 (the last): the boundary constraints. The gradient D
// uses unit forward differences (Neumann at the image border):
//   (Dv)_k = (v_k(i+1, j) - v_k(i, j),  v_k(i, j+1) - v_k(i, j),  v_{k+1}(i, j) - v_k(i, j)).
// A binary v (v_k = 1 for k <= label of u) has its t-difference -1 at u's label, where the data
// term is evaluated at t_k.
//
// Parameter mapping (the model must not change with L or h). The continuous pairing
// int int phi . Dv dx dt, written with these differences on cells h^2 x (1/L), is
//   sum h^2 (1/L) [phi^x . (unit x-difference) / h + phi^t (unit t-difference) L]
//   = sum [psi^x . (unit x-difference) + psi^t (unit t-difference)]
// with psi^x = h phi^x / L and psi^t = h^2 phi^t. Substituting into the continuous K
// (phi^t >= |phi^x|^2 / (4 alpha) - lambda (t - f)^2, |int_{t1}^{t2} phi^x dt| <= nu, the integral
// being sum_k phi^x_k / L) gives the discrete K of host/dykstra/dykstra.h with
//   lambda_K = lambda h^2,   alpha_K = alpha / L^2,   nu_K = nu h.
// The whole saddle-point problem is then divided by h (scaling E does not move its minimiser; it
// keeps the dual of order nu for the step sizes below):
//   lambda_K = lambda h,   alpha_K = alpha / (L^2 h),   nu_K = nu.
// Check: a pixel pair whose u differs by one label has unit t-lifted x-difference 1, costing
// alpha_K * 1 = alpha (1/L)^2 / h, which is h^{-1} h^2 alpha |(1/L) / h|^2, the scaled continuous
// cost of that gradient. With alpha_K = alpha instead (unit differences, no grid factor) the
// smoothness weight would grow with L^2 and the same image would segment differently at 8 and 16
// labels (tests/test_mumford_shah.cpp checks that it does not).
//
// Iteration (Chambolle-Pock, theta = 1):
//   psi^{n+1} = P_K(psi^n + sigma D vbar^n)          (Dykstra, warm-started, a few sweeps)
//   v^{n+1}   = P_C(v^n - tau D^T psi^{n+1})          (C: [0, 1], v_0 = 1, fixed pixels kept)
//   vbar^{n+1} = 2 v^{n+1} - v^n.
// Step sizes: |D|^2 <= 12 (each of the three unit forward differences has norm <= 2), so
// tau = sigma = 1 / sqrt(12) satisfies tau sigma |D|^2 <= 1.
//
// Residuals (Goldstein, Li, Yuan, Esser, Baraniuk, "Adaptive primal-dual hybrid gradient methods",
// 2013, for this order of the updates): primal P = (v^n - v^{n+1}) / tau, dual
// d = (psi^n - psi^{n+1}) / sigma - D (v^{n+1} - vbar^n); both are members of the optimality
// conditions' subdifferentials, so both vanish exactly at a saddle point. Reported as root mean
// squares over their components; the solver stops when both are at most `tolerance`.
//
// Recovery, two forms (MumfordShahSettings::recovery):
//   interpolated (default)  u = (sum_{k>=1} v_k + 1/2) / L, the layer-cake integral of v over t;
//   threshold               u = (k* + 1/2) / L with k* the number of nodes k >= 1 whose v_k >= 1/2
//                           (the 1/2 level set: u is one of the label levels).
// Both give t_k where v is binary (at jumps and in flat regions). In smooth regions the relaxed v
// is not binary: each v_k ramps over many pixels (the forward differences pair node k's
// x-difference with the t-difference below it, so a sharp one-label staircase costs up to nu per
// step), and the thresholded u lags a linear ramp by more than a label step, while the interpolated
// u stays within a fraction of one (tests/test_mumford_shah.cpp, the 1-D Dirichlet case). Jump set: a pixel is an edge
// where u differs from its right or lower neighbour by more than sqrt(nu h / alpha), the jump
// height above which the discrete functional prefers a jump (cost nu h) to the gradient (alpha d^2),
// and by more than one label step (a single step is how a quantised smooth ramp climbs).
//
// Methods: cpu (double on the host, host/dykstra/dykstra.h's cpu projection with a DykstraState; the
// reference for the tests) and device (float32; every buffer stays on the device, kernels in
// cl/mumford_shah.cl; only the residuals' per-work-group partial sums are read back, every
// `residualInterval` iterations). A third, lagrange (double on the host), solves the same
// discrete problem without an inner loop (host/mumford_shah/mumford_shah_lagrange.h): a cross-check.
// sweepsPerIteration, projectionTolerance and warmStart mean nothing to it; its residuals are
// those of its own, larger saddle-point system.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "host/dykstra/dykstra.h"

namespace tierflow {

class Executor;

enum class MumfordShahMethod { Cpu, Device, Lagrange };
enum class MumfordShahRecovery { Interpolated, Threshold };
std::string_view to_string(MumfordShahMethod method);
/// "cpu", "device" or "lagrange"; throws InputError naming `option` otherwise.
MumfordShahMethod parseMumfordShahMethod(std::string_view name, std::string_view option = "--method");

struct MumfordShahParameters {
    double lambda = 500.0;  ///< data weight, > 0
    double alpha = 0.05;    ///< smoothness weight, > 0
    double nu = 0.5;        ///< jump-length weight, > 0
    size_t labels = 16;     ///< L >= 2
    /// h; 0: 1 / max(width, height).
    double pixelSpacing = 0.0;
    /// Throws InputError naming the option when a value is out of range.
    void validate() const;
};

struct MumfordShahSettings {
    MumfordShahMethod method = MumfordShahMethod::Cpu;
    int maxIterations = 2000;
    double tolerance = 1e-3;     ///< on both residuals (RMS); 0 runs maxIterations
    int residualInterval = 10;   ///< iterations between residual evaluations (and readbacks)
    int sweepsPerIteration = 4;  ///< Dykstra sweeps per dual step at most
    double projectionTolerance = 1e-4;  ///< Birgin-Raydan rule per dual step (cpu)
    bool warmStart = true;       ///< keep Dykstra's increments across iterations
    MumfordShahRecovery recovery = MumfordShahRecovery::Interpolated;
    /// device: Auto is pixel-minor on GPUs and pixel-major elsewhere, as the fast projection.
    DykstraLayout layout = DykstraLayout::Auto;
    /// device: bytes the solve may allocate; 0: half the device's global memory.
    size_t deviceMemoryLimit = 0;
    /// device: an image over the limit is solved in horizontal bands of whole rows, each extended
    /// by this many rows on both sides (solved, then dropped); < 0 refuses it instead.
    int tileOverlap = 16;
    /// device: with several devices in the executor, split the image into that many bands (at
    /// least) and solve them on the devices in parallel, each band extended as above.
    bool splitAcrossDevices = true;
    /// Host bytes the solve may take; 0: what the host has (host/core/host_memory.h). On a CPU
    /// device (PoCL) the device budget is host memory too, so it is held to half of this.
    size_t hostMemoryLimit = 0;
};

/// A single-channel image, row-major, values in [0, 1].
struct ChannelImage {
    int width = 0, height = 0;
    std::vector<double> values;
};

struct ResidualSample {
    int iteration = 0;
    double primal = 0.0, dual = 0.0;
};

struct MumfordShahResult {
    ChannelImage u;                 ///< per `recovery`
    std::vector<uint8_t> edges;     ///< 1 on the jump set, per pixel
    std::vector<double> lifted;     ///< v, pixel-major (pixel * L + k), for tests
    int iterations = 0;
    bool converged = false;
    std::vector<ResidualSample> residuals;
    uint64_t sweeps = 0;            ///< Dykstra sweeps summed over pixels and iterations
    double seconds = 0.0;
    double projectionSeconds = 0.0; ///< cpu: time inside projectOntoK
    double kernelSeconds = 0.0;     ///< device: the kernels' time from profiling events
    std::string device;
    size_t deviceBytes = 0;         ///< device method: what was allocated (the largest band)
    size_t tiles = 0;               ///< device method: bands the image was split into (0: none)
    size_t devices = 1;             ///< device method: devices that solved bands
    /// {"iterations", "converged", "residuals": [{"iteration", "primal", "dual"}], ...}
    std::string toJson() const;
};

/// The operator's parameters for the image: lambda_K, alpha_K, nu_K as derived above.
struct LiftedParameters {
    double h = 1.0, lambdaK = 0.0, alphaK = 0.0, nuK = 0.0;
};
LiftedParameters liftedParameters(const MumfordShahParameters &parameters, int width, int height);

/// Jump height max(sqrt(nu h / alpha), 1 / L) above which neighbours count as an edge.
double jumpThreshold(const MumfordShahParameters &parameters, int width, int height);

/// Device bytes per pixel of the device method (the analogue of thesis eq. 6.2): the dual psi and
/// its previous value 3L each, the parabola increments 3L, the range increments L (L + 1), the
/// carried sweep's row shifts 2L, v, vbar and the residual scratch L each, f; 4 bytes each.
size_t mumfordShahBytesPerPixel(size_t labels);

/// Host bytes per pixel a solve holds at its peak, an upper bound: cpu and lagrange keep v, vbar
/// and v's next value (3L), psi, its previous value, x0 and the gradient (12L), Dykstra's warm
/// increments (3L + L (L + 1)), the lifted result and the output images (L + 4), all double;
/// device keeps the lifted start and result (2L + 4 doubles) and the float staging (9L).
size_t mumfordShahHostBytesPerPixel(size_t labels, MumfordShahMethod method);

/// A band of a larger image solved with its neighbours' rows exchanged every iteration (the MPI
/// ranks of host/mpi/mpi_mumford_shah.h): the band's image holds its own rows plus one halo row
/// above when `above` and one below when `below`. `exchange(edges, rowLength)` gets
/// [halo above] first own row [last own row] [halo below] (the last own row only when it is not
/// the first) and replaces the halo rows with the neighbours' own rows; `sum` adds a value over
/// all bands (the residuals).
struct MumfordShahBandExchange {
    bool above = false, below = false;
    int imageWidth = 0, imageHeight = 0;  ///< the whole image: the operator's scale, the residuals' count
    std::function<void(std::vector<double> &edges, size_t rowLength)> exchange;
    std::function<double(double)> sum;
};

/// The device method on one band with halo exchange (MumfordShahBandExchange), pixel-major: on
/// the executor's first device, or, with several devices (settings.splitAcrossDevices), in bands
/// of its own rows one per device, exchanging halos among them and, through the calling thread,
/// with `band`'s neighbours. Every own pixel sees the values the single-domain device solve
/// gives it. `lifted` holds the band's own rows only (u and the edges are left to the caller,
/// who joins the bands); iterations and residuals are the whole image's, sweeps the band's own.
MumfordShahResult solveMumfordShahDeviceBand(const ChannelImage &f, const MumfordShahParameters &parameters,
                                             const MumfordShahSettings &settings, Executor &executor,
                                             const MumfordShahBandExchange &band);

/// Solves one channel. `fixedValues` (empty, or one per pixel: NaN where free) are Dirichlet
/// pixels whose u is held at that value (tests use them for the ends of 1-D problems).
/// `executor` is needed by the device method (its first device). Memory is checked before
/// anything is allocated: an image too large for the device is solved in overlapping bands
/// (settings.tileOverlap), or refused with an InputError naming its size when even a band of
/// 2 overlap + 1 rows does not fit.
MumfordShahResult solveMumfordShah(const ChannelImage &f, const MumfordShahParameters &parameters,
                                   const MumfordShahSettings &settings, Executor *executor = nullptr,
                                   const std::vector<double> &fixedValues = {});

}  // namespace tierflow
