#include "host/mpi/mpi_mumford_shah.h"

#include <chrono>

#include "host/core/input_error.h"
#include "host/mumford_shah/mumford_shah_grid.h"

namespace tierflow {

using namespace mumford_shah_detail;

namespace {

/// This rank's band: own rows [first, end) of the image, stored as rows [first - above, end + below).
struct Band {
    int first = 0, end = 0;
    bool above = false, below = false;
    int storedFirst() const { return first - (above ? 1 : 0); }
    int storedRows() const { return end - first + (above ? 1 : 0) + (below ? 1 : 0); }
    int ownFirst() const { return above ? 1 : 0; }  // in stored rows
};

}  // namespace

// The iteration mirrors solveCpu (host/mumford_shah/mumford_shah.cpp) step for step, with the
// halo exchanges between its steps, so that the two read side by side.
MumfordShahResult solveMumfordShahOverRanks(Ranks &ranks, const ChannelImage &f, const MumfordShahParameters &parameters,
                                            const MumfordShahSettings &settings, Executor *executor) {
    const auto started = std::chrono::steady_clock::now();
    parameters.validate();
    if (settings.method != MumfordShahMethod::Cpu && settings.method != MumfordShahMethod::Device)
        throw InputError("mumford-shah over MPI ranks: only --method cpu and device are split into bands with halos");
    if (settings.method == MumfordShahMethod::Device && !executor)
        throw InputError("mumford-shah over MPI ranks: --method device needs a device");
    if (f.height < ranks.size())
        throw InputError("mumford-shah over MPI ranks: " + std::to_string(f.height) + " rows for " +
                         std::to_string(ranks.size()) + " ranks (each rank needs a row at least)");
    const size_t L = parameters.labels, W = size_t(f.width);
    Band band;
    band.first = int(size_t(f.height) * size_t(ranks.rank()) / size_t(ranks.size()));
    band.end = int(size_t(f.height) * size_t(ranks.rank() + 1) / size_t(ranks.size()));
    band.above = ranks.rank() > 0;
    band.below = ranks.rank() + 1 < ranks.size();

    ChannelImage local;
    local.width = f.width;
    local.height = band.storedRows();
    local.values.assign(f.values.begin() + ptrdiff_t(size_t(band.storedFirst()) * W),
                        f.values.begin() + ptrdiff_t(size_t(band.storedFirst() + local.height) * W));
    if (settings.method == MumfordShahMethod::Device) {
        // The device solve with the same three exchanges per iteration between its launches.
        MumfordShahBandExchange exchange;
        exchange.above = band.above;
        exchange.below = band.below;
        exchange.imageWidth = f.width;
        exchange.imageHeight = f.height;
        exchange.exchange = [&](std::vector<double> &edges, size_t rowLength) {
            ranks.exchangeHalos(edges, rowLength, band.above, band.below);
        };
        exchange.sum = [&](double value) { return ranks.sum(value); };
        MumfordShahResult result = solveMumfordShahDeviceBand(local, parameters, settings, *executor, exchange);
        result.sweeps = uint64_t(ranks.sum(double(result.sweeps)));
        result.kernelSeconds = ranks.sum(result.kernelSeconds);
        std::vector<double> whole = ranks.gatherInOrder(result.lifted);
        result.device += ", " + std::to_string(ranks.size()) + " ranks";
        if (ranks.root()) finishSolve(makeGrid(f, L, {}), whole, parameters, settings.recovery, result);
        result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
        return result;
    }
    const Grid grid = makeGrid(local, L, {});
    // The operator's scale comes from the whole image, not the band.
    const KSet set = liftedKSet(parameters, f.width, f.height);
    const DykstraSettings projection = cpuProjectionSettings(settings);
    DykstraState state;

    const size_t vRow = W * L, psiRow = W * L * 3;
    const size_t ownPixelsBegin = size_t(band.ownFirst()) * W, ownPixelsEnd = ownPixelsBegin + size_t(band.end - band.first) * W;
    const double globalV = double(size_t(f.height) * vRow), globalPsi = double(size_t(f.height) * psiRow);
    MumfordShahResult result;
    result.device = "host, " + std::to_string(ranks.size()) + " ranks";
    std::vector<double> v = liftedStart(grid, local), vbar = v, vNext(v.size());
    std::vector<double> psi(grid.pixels * L * 3, 0.0), psiPrevious, x0, gradientBuffer;
    const double tau = 1.0 / std::sqrt(12.0), sigma = tau;  // as solveCpu's kStep
    uint64_t sweeps = 0;
    for (int iteration = 1; iteration <= settings.maxIterations; ++iteration) {
        const bool measure = iteration % settings.residualInterval == 0 || iteration == settings.maxIterations;
        if (measure) psiPrevious = psi;
        ranks.exchangeHalos(vbar, vRow, band.above, band.below);
        gradient(grid, vbar, gradientBuffer);
        x0.resize(psi.size());
        for (size_t i = 0; i < psi.size(); ++i) x0[i] = psi[i] + sigma * gradientBuffer[i];
        ProjectionStatistics stats =
            projectOntoK(x0, local.values, set, projection, nullptr, settings.warmStart ? &state : nullptr);
        for (size_t p = ownPixelsBegin; p < ownPixelsEnd; ++p) sweeps += uint64_t(stats.sweeps[p]);
        psi.swap(x0);
        ranks.exchangeHalos(psi, psiRow, band.above, band.below);

        double primalSquares = 0.0;
        for (int y = band.ownFirst(); y < band.ownFirst() + (band.end - band.first); ++y)
            for (int x = 0; x < grid.width; ++x) primalDescent(grid, psi, v, vNext, x, y, tau, primalSquares);
        if (measure) {
            std::vector<double> difference(v.size());
            for (size_t i = 0; i < v.size(); ++i) difference[i] = vNext[i] - vbar[i];
            ranks.exchangeHalos(difference, vRow, band.above, band.below);
            gradient(grid, difference, gradientBuffer);
            double dualSquares = 0.0;
            for (size_t i = ownPixelsBegin * L * 3; i < ownPixelsEnd * L * 3; ++i) {
                const double d = (psiPrevious[i] - psi[i]) / sigma - gradientBuffer[i];
                dualSquares += d * d;
            }
            const double primal = ranks.sum(primalSquares), dual = ranks.sum(dualSquares);
            result.residuals.push_back({iteration, std::sqrt(primal / globalV), std::sqrt(dual / globalPsi)});
        }
        overRelax(vbar, vNext, v);
        v.swap(vNext);
        result.iterations = iteration;
        // Every rank holds the same sums (one MPI_Allreduce), so all stop at the same iteration.
        if (measure && residualsReached(result.residuals.back(), settings.tolerance)) {
            result.converged = true;
            break;
        }
    }
    result.sweeps = uint64_t(ranks.sum(double(sweeps)));
    const std::vector<double> own(v.begin() + ptrdiff_t(ownPixelsBegin * L), v.begin() + ptrdiff_t(ownPixelsEnd * L));
    std::vector<double> whole = ranks.gatherInOrder(own);
    if (ranks.root()) {
        const Grid full = makeGrid(f, L, {});
        finishSolve(full, whole, parameters, settings.recovery, result);
    }
    result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    return result;
}

}  // namespace tierflow
