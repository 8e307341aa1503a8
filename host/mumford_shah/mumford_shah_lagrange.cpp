#include "host/mumford_shah/mumford_shah_lagrange.h"

#include <algorithm>
#include <cmath>

#include "host/dykstra/dykstra.h"

namespace tierflow::mumford_shah_detail {

namespace {

/// The range sums (A psi^x)_{k1k2} = sum_{k=k1..k2} psi^x_k of one pixel, at rangeIndex order.
void rangeSums(const double *psi, size_t L, std::vector<double> &prefix, double *out) {
    prefix.assign(2 * (L + 1), 0.0);
    for (size_t k = 0; k < L; ++k) {
        prefix[2 * (k + 1)] = prefix[2 * k] + psi[3 * k];
        prefix[2 * (k + 1) + 1] = prefix[2 * k + 1] + psi[3 * k + 1];
    }
    size_t index = 0;
    for (size_t k1 = 0; k1 < L; ++k1)
        for (size_t k2 = k1; k2 < L; ++k2, ++index) {
            out[2 * index] = prefix[2 * (k2 + 1)] - prefix[2 * k1];
            out[2 * index + 1] = prefix[2 * (k2 + 1) + 1] - prefix[2 * k1 + 1];
        }
}

/// The adjoint (A^T mu)_k = sum over the sets containing k of mu_{k1k2}, O(L^2): per row k1 the
/// suffix sums over k2 >= k are what label k receives from that row.
void rangeAdjoint(const double *mu, size_t L, double *out) {
    std::fill(out, out + 2 * L, 0.0);
    for (size_t k1 = 0; k1 < L; ++k1) {
        const size_t rowStart = dykstra_detail::rangeIndex(L, k1, k1);
        double suffixX = 0.0, suffixY = 0.0;
        for (size_t k = L; k-- > k1;) {
            suffixX += mu[2 * (rowStart + k - k1)];
            suffixY += mu[2 * (rowStart + k - k1) + 1];
            out[2 * k] += suffixX;
            out[2 * k + 1] += suffixY;
        }
    }
}

}  // namespace

MumfordShahResult solveLagrange(const ChannelImage &f, const Grid &grid, const MumfordShahParameters &parameters,
                                const MumfordShahSettings &settings) {
    const size_t L = grid.labels, P = grid.pixels, sets = L * (L + 1) / 2;
    const LiftedParameters lifted = liftedParameters(parameters, grid.width, grid.height);

    // Preconditioners. Rows of K: psi^x_k meets two entries of D and the (k + 1)(L - k) sets that
    // contain k; psi^t_k two entries of D; s_{k1k2} one. Columns: v_k at most six entries of D
    // (two per difference); mu_{k1k2} one for s and one per label of its range.
    // The dual step is a projection in the metric of 1 / sigma; it is the Euclidean projection onto
    // a parabola set only if all three components of label k share one sigma, so psi^t_k takes
    // psi^x_k's (the smaller; a smaller step is always admissible).
    std::vector<double> sigmaPsi(L), tauMu(sets);
    for (size_t k = 0; k < L; ++k) sigmaPsi[k] = 1.0 / (2.0 + double((k + 1) * (L - k)));
    for (size_t k1 = 0; k1 < L; ++k1)
        for (size_t k2 = k1; k2 < L; ++k2) tauMu[dykstra_detail::rangeIndex(L, k1, k2)] = 1.0 / double(2 + k2 - k1);
    const double sigmaS = 1.0, tauV = 1.0 / 6.0;

    MumfordShahResult result;
    result.device = "host";
    std::vector<double> v = liftedStart(grid, f), vbar = v, vNext(v.size());
    std::vector<double> mu(P * sets * 2, 0.0), muBar = mu, muNext(mu.size());
    std::vector<double> psi(P * L * 3, 0.0), s(P * sets * 2, 0.0), psiPrevious, sPrevious;
    std::vector<double> gradientBuffer, adjoint(2 * L), sums(2 * sets), prefix;
    for (int iteration = 1; iteration <= settings.maxIterations; ++iteration) {
        const bool measure = iteration % settings.residualInterval == 0 || iteration == settings.maxIterations;
        if (measure) psiPrevious = psi, sPrevious = s;
        // Dual ascent: psi += sigma (D vbar - A^T mubar) then onto P; s += sigma mubar then onto
        // the disk of radius nu_K.
        gradient(grid, vbar, gradientBuffer);
        for (size_t p = 0; p < P; ++p) {
            rangeAdjoint(&muBar[p * sets * 2], L, adjoint.data());
            const double data = f.values[p];
            for (size_t k = 0; k < L; ++k) {
                double *q = &psi[(p * L + k) * 3];
                const double *g = &gradientBuffer[(p * L + k) * 3];
                q[0] += sigmaPsi[k] * (g[0] - adjoint[2 * k]);
                q[1] += sigmaPsi[k] * (g[1] - adjoint[2 * k + 1]);
                q[2] += sigmaPsi[k] * g[2];
                const double t = (double(k) + 0.5) / double(L);
                dykstra_detail::projectParabola(q[0], q[1], q[2], lifted.alphaK, lifted.lambdaK * (t - data) * (t - data));
            }
            for (size_t j = 0; j < sets; ++j) {
                double *d = &s[(p * sets + j) * 2];
                d[0] += sigmaS * muBar[(p * sets + j) * 2];
                d[1] += sigmaS * muBar[(p * sets + j) * 2 + 1];
                const double norm = std::hypot(d[0], d[1]);
                if (norm > lifted.nuK) d[0] *= lifted.nuK / norm, d[1] *= lifted.nuK / norm;
            }
        }
        // Primal descent: v -= tau D^T psi then onto C; mu -= tau (s - A psi^x).
        double primalSquares = 0.0;
        for (int y = 0; y < grid.height; ++y)
            for (int x = 0; x < grid.width; ++x) {
                const size_t p = size_t(y) * grid.width + x;
                primalDescent(grid, psi, v, vNext, x, y, tauV, primalSquares);
                rangeSums(&psi[p * L * 3], L, prefix, sums.data());
                for (size_t j = 0; j < sets; ++j)
                    for (int c = 0; c < 2; ++c) {
                        const size_t i = (p * sets + j) * 2 + c;
                        muNext[i] = mu[i] - tauMu[j] * (s[i] - sums[2 * j + c]);
                        const double change = (mu[i] - muNext[i]) / tauMu[j];
                        primalSquares += change * change;
                    }
            }
        // d = Sigma^{-1} (y^n - y^{n+1}) - K (x^{n+1} - xbar^n), as in the Dykstra form.
        if (measure) {
            std::vector<double> dv(v.size()), dmu(mu.size());
            for (size_t i = 0; i < v.size(); ++i) dv[i] = vNext[i] - vbar[i];
            for (size_t i = 0; i < mu.size(); ++i) dmu[i] = muNext[i] - muBar[i];
            gradient(grid, dv, gradientBuffer);
            double dualSquares = 0.0;
            for (size_t p = 0; p < P; ++p) {
                rangeAdjoint(&dmu[p * sets * 2], L, adjoint.data());
                for (size_t k = 0; k < L; ++k)
                    for (int c = 0; c < 3; ++c) {
                        const size_t i = (p * L + k) * 3 + c;
                        const double sigma = sigmaPsi[k];
                        const double coupled = c == 2 ? 0.0 : adjoint[2 * k + c];
                        const double d = (psiPrevious[i] - psi[i]) / sigma - (gradientBuffer[i] - coupled);
                        dualSquares += d * d;
                    }
                for (size_t j = 0; j < sets * 2; ++j) {
                    const size_t i = p * sets * 2 + j;
                    const double d = (sPrevious[i] - s[i]) / sigmaS - dmu[i];
                    dualSquares += d * d;
                }
            }
            result.residuals.push_back({iteration, rms(primalSquares, v.size() + mu.size()),
                                        rms(dualSquares, psi.size() + s.size())});
        }
        overRelax(vbar, vNext, v);
        overRelax(muBar, muNext, mu);
        v.swap(vNext);
        mu.swap(muNext);
        result.iterations = iteration;
        if (measure && residualsReached(result.residuals.back(), settings.tolerance)) {
            result.converged = true;
            break;
        }
    }
    return finishSolve(grid, v, parameters, settings.recovery, result);
}

}  // namespace tierflow::mumford_shah_detail
