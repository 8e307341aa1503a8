#pragma once
// The discrete grid of the lifted Mumford-Shah problem (host/mumford_shah/mumford_shah.h derives it): the
// problem's shape, the lifted start, the unit forward differences D and their adjoint, and the
// recovery of u and its jump set. Shared by the two host formulations (Dykstra's projection in
// host/mumford_shah/mumford_shah.cpp, the Lagrange-multiplier form in host/mumford_shah/mumford_shah_lagrange.cpp), so that
// both solve exactly the same discrete saddle-point problem.

#include <cmath>
#include <cstddef>
#include <vector>

#include "host/mumford_shah/mumford_shah.h"

namespace tierflow::mumford_shah_detail {

/// The label of a value in [0, 1]: the k with t_k nearest, i.e. floor(value L) clamped.
size_t labelOf(double value, size_t labels);

/// The problem's shape and the per-pixel Dirichlet labels (-1: free).
struct Grid {
    int width = 0, height = 0;
    size_t pixels = 0, labels = 0;
    std::vector<int> fixedLabel;
};
Grid makeGrid(const ChannelImage &f, size_t labels, const std::vector<double> &fixedValues);

/// u from v (pixel-major) per `recovery`, and the jump set.
void recover(const Grid &grid, const std::vector<double> &v, double threshold, MumfordShahRecovery recovery,
             MumfordShahResult &result);

/// v = 1 up to the label of f (or of the fixed value), 0 above: the lifted indicator.
std::vector<double> liftedStart(const Grid &grid, const ChannelImage &f);

/// (Dv)_k at every pixel into out (pixels * L * 3), unit forward differences, Neumann border.
void gradient(const Grid &grid, const std::vector<double> &v, std::vector<double> &out);

/// (D^T psi)_k at pixel p (the adjoint of `gradient`).
double divergenceAt(const Grid &grid, const std::vector<double> &psi, int x, int y, size_t k);

/// The primal box and boundary constraints C at (pixel p, node k): v_0 = 1, Dirichlet pixels
/// held at their lifted indicator, [0, 1] elsewhere.
double projectPrimal(const Grid &grid, size_t p, size_t k, double value);

/// The primal descent at pixel (x, y): each node's v - tau D^T psi projected onto C into vNext,
/// the squared change over tau added to `squares` node by node (the residual's order).
inline void primalDescent(const Grid &grid, const std::vector<double> &psi, const std::vector<double> &v,
                          std::vector<double> &vNext, int x, int y, double tau, double &squares) {
    const size_t L = grid.labels, p = size_t(y) * grid.width + x;
    for (size_t k = 0; k < L; ++k) {
        const double next = projectPrimal(grid, p, k, v[p * L + k] - tau * divergenceAt(grid, psi, x, y, k));
        const double change = (v[p * L + k] - next) / tau;
        squares += change * change;
        vNext[p * L + k] = next;
    }
}

/// The dual set K of a width x height image (lambda_K, alpha_K, nu_K from liftedParameters) and
/// the cpu projection's settings of a solve: what every host solve of the image projects with.
KSet liftedKSet(const MumfordShahParameters &parameters, int width, int height);
DykstraSettings cpuProjectionSettings(const MumfordShahSettings &settings);

/// The stopping rule: both residuals at most `tolerance` (0: never, run every iteration).
/// Chambolle-Pock's over-relaxation: bar = 2 next - current, elementwise.
inline void overRelax(std::vector<double> &bar, const std::vector<double> &next, const std::vector<double> &current) {
    for (size_t i = 0; i < current.size(); ++i) bar[i] = 2.0 * next[i] - current[i];
}

/// The end of a solve: the lifted v kept for tests, u and the jump set recovered from it.
inline MumfordShahResult finishSolve(const Grid &grid, const std::vector<double> &v, const MumfordShahParameters &parameters,
                                     MumfordShahRecovery recovery, MumfordShahResult &result) {
    result.lifted = v;
    recover(grid, v, jumpThreshold(parameters, grid.width, grid.height), recovery, result);
    return result;
}

inline bool residualsReached(const ResidualSample &sample, double tolerance) {
    return tolerance > 0.0 && sample.primal <= tolerance && sample.dual <= tolerance;
}

inline double rms(double sumSquares, size_t count) { return count ? std::sqrt(sumSquares / double(count)) : 0.0; }

}  // namespace tierflow::mumford_shah_detail
