#pragma once
// Particle-based volume rendering (PBVR) of tetrahedral meshes, the budget mode of thesis
// chapter 4 (Algorithms 4 to 7):
//   - per cell an expected count p_cell = V_cell / V_grid * p_max (equation 4.1, |det|/6), rounded
//     per repetition to floor(p_cell) or floor(p_cell) + 1 with the fraction as probability, so the
//     mean is p_cell; cells whose transfer-function opacity is 0 over their scalar range, or whose
//     p_cell is below `skipThreshold`, get none (space skipping, Algorithm 5 line 4);
//   - uniform positions by Rocchini-Cignoni cube folding (equation 4.11), barycentric scalar
//     (4.12), acceptance with probability min(1, opacity) of the baked transfer function (4.1.1);
//   - projection into an l x l subpixel z-buffer per pixel: the nearest particle wins, ties go to
//     the smaller colour index, so the result does not depend on the order of the writes. With
//     64-bit atomics one atom_min on (depth bits << 32 | colour index); without them two passes
//     that regenerate the same particles: 32-bit atomic_min on the depth, then atomic_min on the
//     colour index of the particles whose depth equals the winner's. Both give the same buffer.
//   - superimposition: each pixel averages its l x l subpixels, an empty one as the background;
//     R repetitions (different random streams) are averaged in float. It runs on the first device
//     (cl/pbvr_superimpose.cl, the host's float operations in the host's order, and depth
//     weighting's and late classification's double sums and quotients as the host's), so only
//     the image comes back; a device without fp64 hands those two the merged z-buffer, which
//     the host superimposes (pbvrSuperimpose).
// Regrouping: `Off` is one work-item per cell looping over all its particles; `Chunks` lets a
// package do at most `chunkParticles` particles and re-emit the rest of its cell, so each
// generation runs short, even loops; `Flat` numbers the particles of all cells through a prefix
// sum of the counts and gives each work-item `chunkParticles` consecutive ones, in spans of
// `spanParticles` that a procedure (pbvr_span) cuts on the device into the flat packages. All
// three give the same image for the same seed.
// With the budget density and rejection the per-cell counts are drawn on the device
// (PbvrPreparation::Device), so the host keeps per budget only each cell's integer count rule
// (pbvrCountRules) and uploads it once: off and chunks start from pbvr_cells, which takes ranges
// of cells and emits one pbvr_particles package per cell with particles (cells emit particle
// packages, the thesis' work-package form); flat scans the counts into their prefix sum on the
// device (cl/pbvr_counts.cl) and starts from pbvr_flat_spans, which emits the spans. Otherwise
// the host draws the counts and uploads the packages, or the prefix sum and the spans.
// Per frame the renderer reuses what the camera does not change: cell volumes (per mesh), the
// budget mode's expected and per-cell counts, packages and prefix sums (while budget, skip
// threshold, seed and generation stay), and on each device the table and prefix sum uploads.
// Several devices: each repetition's packages are split over the executor's devices by tier one,
// each device projecting into its own z-buffer; the others' buffers are copied to the first
// device and merged there by a kernel of the same smaller-key rule (nearest, ties to the smaller
// colour key), so the image is the one-device image bit for bit. The two-pass test merges the
// depths after the first pass and gives every device the merged buffer for the second.

#include <array>
#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string_view>
#include <vector>

#include "dispatcher/executor.h"
#include "dispatcher/run_report.h"
#include "host/core/camera.h"
#include "host/core/image.h"
#include "host/core/tetra_mesh.h"
#include "host/core/transfer_function.h"

namespace tierflow {

class DeviceImageEncoder;

enum class PbvrRegrouping { Off, Chunks, Flat };
std::string_view to_string(PbvrRegrouping regrouping);

/// Rejection: the budget mode above. Transformed (thesis 4.3.1): the count of a cell is drawn
/// from the Gaussian of equations 4.28 to 4.30, mu = p_cell * P_proj with P_proj the mean of the
/// four vertex opacities (4.17) and sigma = max(p_cell - mu, mu) / 3, clamped to [0, p_cell] and
/// randomly rounded; the three cube coordinates are scaled by opacity_i / max_j opacity_j before
/// folding (4.35, Algorithm 7 line 8), and no particle is rejected.
enum class PbvrGeneration { Rejection, Transformed };
std::string_view to_string(PbvrGeneration generation);

/// Budget: p_max split by volume (equation 4.1), the thesis' mode. Calibrated (the KVS density
/// of Sakamoto et al.): a cell's density follows from the opacity per unit distance and the
/// subpixel footprint, rho(s, z) = -ln(1 - alpha(s)) / (A(z) u) with A(z) the world area of a
/// subpixel at depth z and alpha clamped at 1 - 1e-4, so that the expected first-hit image is the
/// emission-absorption integral; p_max is then ignored. A cell gets rho_max V particles with
/// rho_max at its largest opacity and nearest vertex depth z_ref, and a particle is kept with
/// probability rho(s, z) / rho_max = ln(1 - alpha(s)) / ln(1 - alpha_max) (z_ref / z)^2.
enum class PbvrDensity { Budget, Calibrated };

/// Where the transfer function is applied (thesis 4.1.2, figure 4.3).
///   Post: the particle's scalar is interpolated (4.12), then classified; the z-buffer key holds
///         its table index. The thesis' default.
///   Pre:  the four vertex scalars are classified, then colour and opacity are interpolated with
///         the particle's barycentrics; acceptance uses the interpolated opacity and the key holds
///         the interpolated colour packed as 10:10:10 bits (pbvrPackColour).
///   Late: the thesis' "even later stage", after superimposition: generation and acceptance are
///         as in Post, but a pixel averages the scalars (table indices) of its hit subpixels and
///         classifies that mean once, shown over the hit fraction of the pixel: colour
///         table[mean].rgb x hits / l^2 + background x (1 - hits / l^2). This is the one reading
///         of "classification after combining the projected particles" that keeps the particle
///         emission (which needs an opacity per particle) unchanged; the thesis found it visually
///         worse, and it is here to be compared, not recommended.
enum class PbvrClassification { Post, Pre, Late };
std::string_view to_string(PbvrClassification classification);

/// Who draws the per-cell counts and makes the first packages with the budget density and
/// rejection. Device: pbvr_cells draws them and emits the packages (off, chunks), or the count
/// scan and pbvr_flat_spans make the prefix sum and the spans (flat), so a frame uploads a few
/// cell ranges or span runs; the host keeps only each cell's count rule per budget
/// (pbvrCountRules). Host: the host draws and uploads one package per cell, or the prefix sum
/// and the spans, the reference the device path is tested against; transformed generation and
/// the calibrated density always do.
enum class PbvrPreparation { Device, Host };

/// How the z-buffer resolves concurrent writes. Auto takes 64-bit atomics where every device
/// has them.
enum class PbvrDepthTest { Auto, Atomic64, TwoPass32 };

struct PbvrSettings {
    Camera camera;
    int width = 32, height = 32;
    glm::dvec4 background{0.0};       ///< straight RGBA
    double particleBudget = 1.0e5;    ///< p_max of equation 4.1, per repetition
    int subpixelLevel = 4;            ///< l: l x l subpixels per pixel
    int repetitions = 1;              ///< R
    /// The first repetition's index: a frame renders repetitions first .. first + R - 1 of the
    /// ensemble (each drawn from its own streams), so that frames of disjoint ranges can be
    /// averaged into the ensemble of all of them (progressive refinement). Not a scene key.
    int firstRepetition = 0;
    /// Budgeted frames (host/scene/frame_budget.h): no repetition starts after this time, and the
    /// image is the mean of those that ran (PbvrStatistics::repetitions). Not a scene key.
    std::optional<std::chrono::steady_clock::time_point> deadline;
    /// Cells that draw particles: [cellBegin, min(cellEnd, cells)); the others draw none. A
    /// rank's range under MPI (host/mpi/): streams are keyed by the cell's index, so the z-buffers
    /// of ranges covering the mesh, merged nearest-wins, are the whole mesh's. Not a scene key.
    size_t cellBegin = 0, cellEnd = SIZE_MAX;
    /// A piece of a partitioned mesh (host/mpi/ reads a .pvtu piece by piece): the global index of
    /// the mesh's first cell, added to every cell's stream key; the whole grid's volume V_grid
    /// (summed in cell order over all pieces) when not 0; the whole grid's scalar range for the
    /// table when set. With them a piece draws exactly the particles its cells draw in the whole
    /// mesh. Not scene keys; budget density only.
    uint32_t cellIdBase = 0;
    double gridVolume = 0.0;
    std::optional<std::array<double, 2>> scalarRange;
    uint64_t seed = 1;
    double skipThreshold = 0.0;       ///< cells with p_cell below are skipped
    PbvrGeneration generation = PbvrGeneration::Rejection;
    PbvrDensity density = PbvrDensity::Budget;
    PbvrClassification classification = PbvrClassification::Post;
    PbvrRegrouping regrouping = PbvrRegrouping::Chunks;
    uint32_t chunkParticles = 256;    ///< K of Chunks; particles per work-item of Flat
    /// Flat: particles per span, the package the host uploads; the device cuts each span into
    /// flat packages of chunkParticles. Rounded down to a multiple of chunkParticles, at least one.
    uint32_t spanParticles = 1u << 18;
    PbvrDepthTest depthTest = PbvrDepthTest::Auto;
    /// Host by default for now: on PoCL (2 cores) the device path made `off` and `chunks` frames
    /// of the 1,170,672-cell graded grid about 2.5x slower (kernel time, not yet profiled), and
    /// it is unmeasured on a GPU; tests run both and compare them bit for bit.
    PbvrPreparation preparation = PbvrPreparation::Host;
    int tableEntries = 1024;          ///< transfer-function table over the mesh's scalar range
    /// Particle depth enhancement (equation 4.15): a hit subpixel of depth z gets the weight
    /// zeta = (z_max - z) / (z_max - z_min) over the pixel's hit subpixels (1 when they share one
    /// depth) and shows zeta * particle + (1 - zeta) * background. The thesis leaves open what
    /// the lost weight becomes; the background is this implementation's choice.
    bool depthWeighting = false;
};

class Parameters;
/// Reads the "pbvr" object of a mesh scene into `settings`, whose values are the defaults.
void readPbvrParameters(const Parameters &pbvr, PbvrSettings &settings);

/// Throws InputError for a non-positive size, level, repetitions, chunk, span or table size, or
/// a negative or non-finite budget.
void validate(const PbvrSettings &settings);

/// The baked transfer function the kernel and the reference share: entry
/// clamp(round((s - lo) * scale)) holds colour and opacity (clamped to [0, 1]) of scalar s.
struct PbvrTable {
    std::vector<glm::vec4> entries;
    float lo = 0.0f, scale = 0.0f;
};
PbvrTable makePbvrTable(const TetraMesh &mesh, const TransferFunction &transferFunction, int entries);
/// The same over `range` (lo, hi) instead of the mesh's own scalar range.
PbvrTable makePbvrTable(std::array<double, 2> range, const TransferFunction &transferFunction, int entries);
/// The table of `settings`: over settings.scalarRange when set, else the mesh's.
PbvrTable makePbvrTable(const TetraMesh &mesh, const TransferFunction &transferFunction, const PbvrSettings &settings);

/// Per cell: 1 if the transfer function has non-zero opacity somewhere in its scalar range.
std::vector<uint8_t> pbvrVisibleCells(const TetraMesh &mesh, const TransferFunction &transferFunction);

/// V_cell of equation 4.1 per cell (|det| / 6).
std::vector<double> pbvrCellVolumes(const TetraMesh &mesh);
/// p_cell of equation 4.1 (0 for invisible or skipped cells).
std::vector<double> pbvrExpectedCounts(const TetraMesh &mesh, const std::vector<uint8_t> &visible,
                                       const PbvrSettings &settings);
/// The same from the volumes of pbvrCellVolumes, which a renderer computes once per mesh.
std::vector<double> pbvrExpectedCounts(const std::vector<double> &volumes, const std::vector<uint8_t> &visible,
                                       const PbvrSettings &settings);
/// The integer counts of one repetition (random rounding of the expected counts). InputError if
/// a cell would need 2^32 particles or more.
std::vector<uint32_t> pbvrCellCounts(const std::vector<double> &expected, const PbvrSettings &settings,
                                     uint32_t repetition);

/// pbvrCellCounts as integers, for the device: per cell (floor(p_cell), threshold) so that the
/// count is floor(p_cell) + 1 exactly where the count stream's (r0 >> 8) < threshold, that is
/// where ((r0 >> 8) + 1/2) / 2^24 < p_cell - floor(p_cell). (0, 0) for a cell without particles.
/// The same InputError as pbvrCellCounts for a cell that would need 2^32 particles.
std::vector<std::array<uint32_t, 2>> pbvrCountRules(const std::vector<double> &expected);

class DeviceContext;
/// The flat preparation on `device` (host/pbvr/pbvr_count_scan.h): the counts of `rules` drawn
/// there and their exclusive 64-bit prefix sum (cells + 1 entries), read back; for tests, which
/// compare it with pbvrCountPrefix(pbvrCellCounts(...)).
std::vector<uint64_t> pbvrDeviceCountPrefix(DeviceContext &device, const std::vector<std::array<uint32_t, 2>> &rules,
                                            uint64_t seed, uint32_t cellIdBase, uint32_t repetition);

/// Calibrated density per cell: the expected count rho_max V (0 for cells behind the eye or
/// without opacity) and the kernel's (-ln(1 - alpha_max), z_ref). z_ref is at least 1e-3 of the
/// eye's distance to the mesh centre, so a cell through the eye plane stays finite.
struct PbvrCalibration {
    std::vector<double> expected;
    std::vector<std::array<float, 2>> cellTerms;
};
PbvrCalibration pbvrCalibrate(const TetraMesh &mesh, const TransferFunction &transferFunction,
                              const std::vector<uint8_t> &visible, const PbvrSettings &settings);
/// The opacity cap of the calibrated mode.
constexpr double kPbvrOpacityCap = 1.0 - 1e-4;

/// The exclusive prefix sum of one repetition's counts (cells + 1 entries, 64-bit): what the
/// flat regrouping numbers particles by; a total above 2^32 is fine, a single cell is not.
std::vector<uint64_t> pbvrCountPrefix(const std::vector<uint32_t> &counts);

/// Pre-classification's colour key: round(clamp(c, 0, 1) * 1023) per channel, red in bits 20-29.
uint32_t pbvrPackColour(glm::dvec3 rgb);
glm::vec3 pbvrUnpackColour(uint32_t key);

/// P_proj of equation 4.17 per cell: the mean of the table opacities of its four vertices.
std::vector<double> pbvrMeanVertexOpacity(const TetraMesh &mesh, const PbvrTable &table);
/// The table entry of scalar s, in double (the kernel computes the same in float).
uint32_t pbvrTableIndex(const PbvrTable &table, double scalar);
/// The counts of one repetition for transformed generation (equations 4.28 to 4.30).
std::vector<uint32_t> pbvrTransformedCounts(const std::vector<double> &expected, const std::vector<double> &meanOpacity,
                                            const PbvrSettings &settings, uint32_t repetition);

/// Rocchini-Cignoni folding of a point of the unit cube into barycentric coordinates
/// (b0, b1, b2, b3) of a tetrahedron, uniform over it. Equation 4.11 shows the second fold; the
/// first (cube to prism, s + t > 1) precedes it as in Rocchini and Cignoni's paper.
template <typename Real>
std::array<Real, 4> foldIntoTetrahedron(Real s, Real t, Real u) {
    if (s + t > Real(1)) {
        s = Real(1) - s;
        t = Real(1) - t;
    }
    if (t + u > Real(1)) {
        const Real old = u;
        u = Real(1) - s - t;
        t = Real(1) - old;
    } else if (s + t + u > Real(1)) {
        const Real old = u;
        u = s + t + u - Real(1);
        s = Real(1) - t - old;
    }
    return {Real(1) - s - t - u, s, t, u};
}

/// The camera as the projection needs it: pixel coordinates of a point p with d = p - eye and
/// z = dot(d, forward) > 0 are (dot(d, rightScaled) / z - offsetX, dot(d, downScaled) / z - offsetY).
struct PbvrProjection {
    glm::dvec3 eye, forward, rightScaled, downScaled;
    double offsetX = 0.0, offsetY = 0.0;
};
PbvrProjection makePbvrProjection(const PbvrSettings &settings);

/// Adds one repetition's superimposed image (subpixel average, empty subpixels as the
/// premultiplied background) to `sum`, width x height, in float.
void pbvrSuperimpose(const std::vector<uint64_t> &depthBuffer, const PbvrTable &table, const PbvrSettings &settings,
                     std::vector<glm::vec4> &sum);

/// Where a frame's host time goes, in seconds (all repetitions and passes together).
struct PbvrHostPhases {
    double counts = 0.0;       ///< expected and per-cell counts, packages, prefix sums, spans
    double dispatch = 0.0;     ///< Executor::run: uploads, launches and the kernels themselves
    double readback = 0.0;     ///< the merges of several devices or passes, z-buffer reads
    double superimpose = 0.0;  ///< subpixel averages into the image
};

struct PbvrStatistics {
    uint64_t cells = 0;            ///< the mesh's
    int repetitions = 0;           ///< run: R, or fewer where a deadline stopped the frame
    uint64_t particles = 0;        ///< generated (before rejection), all repetitions
    uint64_t cellsSkipped = 0;     ///< per repetition
    bool atomic64 = false;         ///< which depth test ran
    /// Where the counts and first packages were made ("device": pbvr_cells, or the count scan
    /// and pbvr_flat_spans of flat; "host": packages or prefix sum uploaded) and where the
    /// z-buffers were merged and superimposed ("device", or "host" for depth weighting and late
    /// classification on a device without fp64, whose merged z-buffer the host reads).
    std::string_view preparation = "host", superimposition = "host";
    double seconds = 0.0;
    PbvrHostPhases phases;
};

class PbvrRenderer {
  public:
    /// Copies the mesh and transfer function; uploads happen per device on first use.
    PbvrRenderer(Executor &executor, const TetraMesh &mesh, const TransferFunction &transferFunction);
    ~PbvrRenderer();
    PbvrRenderer(const PbvrRenderer &) = delete;
    PbvrRenderer &operator=(const PbvrRenderer &) = delete;

    /// A new transfer function for the frames that follow: the table and the visible cells are
    /// rebuilt, the mesh stays on the devices. The next frame equals a new renderer's.
    void setTransferFunction(const TransferFunction &transferFunction);

    RgbaImage render(const PbvrSettings &settings, RunReport *report = nullptr, PbvrStatistics *statistics = nullptr);
    /// The same frame in a file's pixel format: where the device superimposed, it also divides
    /// by R and converts (host/core/device_image.h), else the host converts; the same bits.
    EncodedImage renderEncoded(const PbvrSettings &settings, PixelEncoding encoding, RunReport *report = nullptr,
                               PbvrStatistics *statistics = nullptr);
    /// The encoder renderEncoded converts with: SceneRenderer::submit defers its copies
    /// (host/core/device_image.h) and collects them.
    DeviceImageEncoder &readbackEncoder();
    /// The resolved z-buffer of the last repetition rendered: (depth bits << 32 | colour index)
    /// per subpixel, row-major, UINT64_MAX where empty. For tests; after a frame superimposed
    /// on the device, the first call reads it from there.
    const std::vector<uint64_t> &lastDepthBuffer() const;

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

/// The same discrete process in double precision on the CPU (same random streams, counts and
/// table); for small meshes. `depthBuffer`, when given, receives the last repetition's buffer
/// with the depth as float bits like the kernel's.
RgbaImage renderPbvrReference(const TetraMesh &mesh, const TransferFunction &transferFunction,
                              const PbvrSettings &settings, std::vector<uint64_t> *depthBuffer = nullptr);

}  // namespace tierflow
