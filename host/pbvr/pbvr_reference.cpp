// The CPU reference of PBVR: the discrete process of cl/pbvr.cl in double precision, one
// particle after another. It shares the counts, random streams, table and projection set-up
// with the kernel, so the two differ only by float rounding: a particle near a subpixel border,
// a colour-table rounding boundary or an opacity threshold may land differently.

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "host/pbvr/pbvr.h"
#include "host/pbvr/pbvr_rng.h"

namespace tierflow {

RgbaImage renderPbvrReference(const TetraMesh &mesh, const TransferFunction &transferFunction,
                              const PbvrSettings &settings, std::vector<uint64_t> *depthBuffer) {
    validate(settings);
    mesh.validate();
    const PbvrTable table = makePbvrTable(mesh, transferFunction, settings.tableEntries);
    const std::vector<uint8_t> visible = pbvrVisibleCells(mesh, transferFunction);
    const bool calibrated = settings.density == PbvrDensity::Calibrated;
    const PbvrCalibration calibration = calibrated ? pbvrCalibrate(mesh, transferFunction, visible, settings) : PbvrCalibration{};
    const std::vector<double> expected = calibrated ? calibration.expected : pbvrExpectedCounts(mesh, visible, settings);
    const PbvrProjection projection = makePbvrProjection(settings);
    const int l = settings.subpixelLevel;
    const size_t subWidth = size_t(settings.width) * l, subHeight = size_t(settings.height) * l;
    std::vector<uint64_t> depth(subWidth * subHeight);
    std::vector<double> nearest(depth.size());
    std::vector<glm::vec4> sum;
    const bool transformed = settings.generation == PbvrGeneration::Transformed;
    const bool pre = settings.classification == PbvrClassification::Pre;
    const std::vector<double> meanOpacity = transformed ? pbvrMeanVertexOpacity(mesh, table) : std::vector<double>{};
    for (int repetition = settings.firstRepetition; repetition < settings.firstRepetition + settings.repetitions;
         ++repetition) {
        const std::vector<uint32_t> counts =
            transformed ? pbvrTransformedCounts(expected, meanOpacity, settings, uint32_t(repetition))
                        : pbvrCellCounts(expected, settings, uint32_t(repetition));
        std::fill(depth.begin(), depth.end(), UINT64_MAX);
        std::fill(nearest.begin(), nearest.end(), std::numeric_limits<double>::infinity());
        for (size_t c = 0; c < counts.size(); ++c) {
            const auto &cell = mesh.cells[c];
            // Attraction (equation 4.35): the cube coordinates of vertices 1 to 3 shrink with
            // their opacity relative to the cell's largest.
            double attract[3] = {1.0, 1.0, 1.0};
            if (transformed) {
                double opacity[4], peak = 0.0;
                for (int v = 0; v < 4; ++v) {
                    opacity[v] = double(table.entries[pbvrTableIndex(table, mesh.scalars[cell[size_t(v)]])].a);
                    peak = std::max(peak, opacity[v]);
                }
                for (int v = 0; v < 3; ++v) attract[v] = peak > 0.0 ? opacity[v + 1] / peak : 0.0;
            }
            for (uint32_t particle = 0; particle < counts[c]; ++particle) {
                const PhiloxCounter r = pbvrRandom(settings.seed, uint32_t(c), uint32_t(repetition), particle);
                const auto b = foldIntoTetrahedron(pbvrUniform(r[0]) * attract[0], pbvrUniform(r[1]) * attract[1],
                                                   pbvrUniform(r[2]) * attract[2]);
                double scalar = 0.0;
                glm::dvec3 position(0.0);
                glm::dvec4 classified(0.0);  // pre-classification: the interpolated vertex entries
                for (int v = 0; v < 4; ++v) {
                    const uint32_t id = cell[size_t(v)];
                    scalar += b[size_t(v)] * double(mesh.scalars[id]);
                    position += b[size_t(v)] * mesh.points[id];
                    if (pre) classified += b[size_t(v)] * glm::dvec4(table.entries[pbvrTableIndex(table, mesh.scalars[id])]);
                }
                const uint32_t colour = pre ? pbvrPackColour(glm::dvec3(classified)) : pbvrTableIndex(table, scalar);
                const glm::dvec3 d = position - projection.eye;
                const double z = glm::dot(d, projection.forward);
                if (!(z > 0.0)) continue;
                double keep = pre ? classified.a : double(table.entries[colour].a);
                if (calibrated) {
                    const auto &terms = calibration.cellTerms[c];
                    const double ratio = double(terms[1]) / z;
                    keep = -std::log1p(-std::min(keep, kPbvrOpacityCap)) / double(terms[0]) * ratio * ratio;
                }
                if (!transformed && !(pbvrUniform(r[3]) < keep)) continue;
                const double fx = (glm::dot(d, projection.rightScaled) / z - projection.offsetX) * l;
                const double fy = (glm::dot(d, projection.downScaled) / z - projection.offsetY) * l;
                if (!(fx >= 0.0 && fx < double(subWidth) && fy >= 0.0 && fy < double(subHeight))) continue;
                const size_t sub = size_t(fy) * subWidth + size_t(fx);
                if (z < nearest[sub] || (z == nearest[sub] && colour < (depth[sub] & 0xFFFFFFFFu))) {
                    nearest[sub] = z;
                    uint32_t bits;
                    const float zf = float(z);
                    std::memcpy(&bits, &zf, sizeof(bits));
                    depth[sub] = (uint64_t(bits) << 32) | colour;
                }
            }
        }
        pbvrSuperimpose(depth, table, settings, sum);
    }
    RgbaImage image(settings.width, settings.height);
    const float inverse = 1.0f / float(settings.repetitions);
    for (size_t i = 0; i < sum.size(); ++i) image.pixels[i] = sum[i] * inverse;
    if (depthBuffer) *depthBuffer = std::move(depth);
    return image;
}

}  // namespace tierflow
