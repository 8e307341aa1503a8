#include "host/mumford_shah/mumford_shah_grid.h"

#include <algorithm>
#include <cmath>

namespace tierflow::mumford_shah_detail {

size_t labelOf(double value, size_t labels) {
    const double scaled = std::floor(value * double(labels));
    return size_t(std::clamp(scaled, 0.0, double(labels - 1)));
}

KSet liftedKSet(const MumfordShahParameters &parameters, int width, int height) {
    const LiftedParameters lifted = liftedParameters(parameters, width, height);
    KSet set;
    set.labels = parameters.labels;
    set.lambda = lifted.lambdaK;
    set.alpha = lifted.alphaK;
    set.nu = lifted.nuK;
    return set;
}

DykstraSettings cpuProjectionSettings(const MumfordShahSettings &settings) {
    DykstraSettings projection;
    projection.method = DykstraMethod::Cpu;
    projection.tolerance = settings.projectionTolerance;
    projection.maxSweeps = settings.sweepsPerIteration;
    return projection;
}

Grid makeGrid(const ChannelImage &f, size_t labels, const std::vector<double> &fixedValues) {
    Grid grid;
    grid.width = f.width, grid.height = f.height;
    grid.pixels = size_t(f.width) * size_t(f.height);
    grid.labels = labels;
    grid.fixedLabel.assign(grid.pixels, -1);
    for (size_t p = 0; p < fixedValues.size(); ++p)
        if (!std::isnan(fixedValues[p])) grid.fixedLabel[p] = int(labelOf(fixedValues[p], labels));
    return grid;
}

void recover(const Grid &grid, const std::vector<double> &v, double threshold, MumfordShahRecovery recovery,
             MumfordShahResult &result) {
    const size_t L = grid.labels;
    result.u.width = grid.width, result.u.height = grid.height;
    result.u.values.assign(grid.pixels, 0.0);
    for (size_t p = 0; p < grid.pixels; ++p) {
        double count = 0.0;
        for (size_t k = 1; k < L; ++k)
            count += recovery == MumfordShahRecovery::Threshold ? (v[p * L + k] >= 0.5 ? 1.0 : 0.0) : v[p * L + k];
        result.u.values[p] = (count + 0.5) / double(L);
    }
    result.edges.assign(grid.pixels, 0);
    for (int y = 0; y < grid.height; ++y)
        for (int x = 0; x < grid.width; ++x) {
            const size_t p = size_t(y) * grid.width + x;
            const double here = result.u.values[p];
            bool edge = false;
            if (x + 1 < grid.width) edge |= std::abs(result.u.values[p + 1] - here) > threshold;
            if (y + 1 < grid.height) edge |= std::abs(result.u.values[p + grid.width] - here) > threshold;
            result.edges[p] = edge;
        }
}

std::vector<double> liftedStart(const Grid &grid, const ChannelImage &f) {
    const size_t L = grid.labels;
    std::vector<double> v(grid.pixels * L);
    for (size_t p = 0; p < grid.pixels; ++p) {
        const size_t label = grid.fixedLabel[p] >= 0 ? size_t(grid.fixedLabel[p]) : labelOf(f.values[p], L);
        for (size_t k = 0; k < L; ++k) v[p * L + k] = k <= label ? 1.0 : 0.0;
    }
    return v;
}

void gradient(const Grid &grid, const std::vector<double> &v, std::vector<double> &out) {
    const size_t L = grid.labels;
    out.resize(grid.pixels * L * 3);
    for (int y = 0; y < grid.height; ++y)
        for (int x = 0; x < grid.width; ++x) {
            const size_t p = size_t(y) * grid.width + x;
            for (size_t k = 0; k < L; ++k) {
                const double here = v[p * L + k];
                double *g = &out[(p * L + k) * 3];
                g[0] = x + 1 < grid.width ? v[(p + 1) * L + k] - here : 0.0;
                g[1] = y + 1 < grid.height ? v[(p + grid.width) * L + k] - here : 0.0;
                g[2] = (k + 1 < L ? v[p * L + k + 1] : 0.0) - here;
            }
        }
}

double divergenceAt(const Grid &grid, const std::vector<double> &psi, int x, int y, size_t k) {
    const size_t L = grid.labels;
    const size_t p = size_t(y) * grid.width + x;
    const auto at = [&](size_t pixel, size_t label, int c) { return psi[(pixel * L + label) * 3 + c]; };
    double value = 0.0;
    if (x + 1 < grid.width) value -= at(p, k, 0);
    if (x > 0) value += at(p - 1, k, 0);
    if (y + 1 < grid.height) value -= at(p, k, 1);
    if (y > 0) value += at(p - grid.width, k, 1);
    value -= at(p, k, 2);
    if (k > 0) value += at(p, k - 1, 2);
    return value;
}

double projectPrimal(const Grid &grid, size_t p, size_t k, double value) {
    if (grid.fixedLabel[p] >= 0) return k <= size_t(grid.fixedLabel[p]) ? 1.0 : 0.0;
    if (k == 0) return 1.0;
    return std::clamp(value, 0.0, 1.0);
}

}  // namespace tierflow::mumford_shah_detail
