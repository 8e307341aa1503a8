// The MPI rank layer (host/mpi/): run under mpirun with 2 and 3 ranks (tests/CMakeLists.txt).
// Every case is collective, so a check that fails on one rank must not skip the collectives
// that follow: cases use CHECK, never REQUIRE, between MPI calls, and ctest's timeout catches a
// hang. Images rendered over the ranks are compared with one process's on rank 0, bit for bit.
#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <numeric>

#include "host/core/input_error.h"
#include "host/io/mesh_io.h"
#include "host/mpi/mpi_ranks.h"
#include "host/mpi/mpi_mumford_shah.h"
#include "host/mpi/mpi_render.h"
#include "host/scene/scene_renderer.h"
#include "support.h"

using namespace tierflow;

namespace {

Ranks *theRanks = nullptr;
Ranks &ranks() { return *theRanks; }

bool samePixels(const RgbaImage &a, const RgbaImage &b) {
    return a.width == b.width && a.height == b.height &&
           std::memcmp(a.pixels.data(), b.pixels.data(), a.pixels.size() * sizeof(glm::vec4)) == 0;
}

Scene smallScene(const char *file, std::vector<std::string> overrides) {
    overrides.push_back("image.width=64");
    overrides.push_back("image.height=64");
    return loadScene(dataFolder() / "scenes" / file, overrides);
}

/// Renders `scene` twice over the ranks (the second frame split by measured rates) and, on rank
/// 0, in one process; checks both frames against it. Returns the ranks' cell or row ranges.
std::vector<RankShare> checkOverRanks(const Scene &scene) {
    RankedRenderer overRanks(ranks(), testExecutor(), scene, tuningFor(testExecutor().device(0).device()));
    const RankedFrame first = overRanks.render(std::nullopt);
    const RankedFrame second = overRanks.render(std::nullopt);
    if (ranks().root()) {
        SceneRenderer one(testExecutor(), scene);
        const SceneFrame oneFrame = one.renderPixels(scene);
        const RgbaImage &reference = oneFrame.pixels;
        CHECK(samePixels(first.pixels, reference));
        if (scene.mesh) {
            // Each rank drew only its cells' particles: together exactly one process's.
            uint64_t particles = 0;
            for (const RankShare &share : first.ranks) {
                particles += share.particles;
                if (ranks().size() > 1) CHECK(share.particles < oneFrame.pbvr.particles);
            }
            CHECK(particles == oneFrame.pbvr.particles);
        }
        CHECK(samePixels(second.pixels, reference));
        CHECK(maxAbsDifference(first.pixels, RgbaImage(64, 64)) > 0.01);  // something was drawn
    }
    CHECK(first.ranks.size() == size_t(ranks().size()));
    return first.ranks;
}

}  // namespace

TEST_CASE("mpi: rank and size are mpirun's") {
    const char *size = std::getenv("OMPI_COMM_WORLD_SIZE");
    const char *rank = std::getenv("OMPI_COMM_WORLD_RANK");
    CHECK(launchedUnderMpi());
    if (size) CHECK(ranks().size() == std::atoi(size));
    if (rank) CHECK(ranks().rank() == std::atoi(rank));
    CHECK(ranks().sum(1.0) == double(ranks().size()));
}

TEST_CASE("mpi: the split over ranks is the dispatcher's balanceSplit of the gathered estimates") {
    const int n = ranks().size();
    // Rank r runs r + 1 units a second after a fixed cost of 0.1 r seconds.
    const DeviceEstimate mine{double(ranks().rank() + 1), 0.1 * ranks().rank(), 0.0};
    const Split split = ranks().split(20.0, mine);
    std::vector<DeviceEstimate> all;
    for (int r = 0; r < n; ++r) all.push_back({double(r + 1), 0.1 * r, 0.0});
    const Split expected = balanceSplit(20.0, all);
    CHECK(split.shares == expected.shares);
    CHECK(split.finishSeconds == expected.finishSeconds);
    CHECK(std::accumulate(split.shares.begin(), split.shares.end(), 0.0) == doctest::Approx(1.0));
    if (n > 1) CHECK(split.shares.back() > split.shares.front());  // the fastest rank takes most
}

TEST_CASE("mpi: cutByShares cuts contiguous ranges at the cumulative shares") {
    const std::vector<double> costs{1, 1, 1, 1, 4, 0, 0, 2};
    CHECK(cutByShares(costs, {0.5, 0.5}) == std::vector<size_t>{0, 4, 8});
    CHECK(cutByShares(costs, {1.0, 0.0}) == std::vector<size_t>{0, 8, 8});
    CHECK(cutByShares(costs, {0.0, 1.0}) == std::vector<size_t>{0, 0, 8});
    CHECK(cutByShares(costs, {0.25, 0.25, 0.5}) == std::vector<size_t>{0, 2, 4, 8});
    CHECK(cutByShares({}, {0.5, 0.5}) == std::vector<size_t>{0, 0, 0});
}

TEST_CASE("mpi: a phase that fails on one rank stops every rank with one message naming it") {
    const int last = ranks().size() - 1;
    bool threw = false;
    std::string message;
    bool reportedHere = false;
    try {
        ranks().phase("reading the pieces", [&] {
            if (ranks().rank() == last) throw InputError("piece-7.vtu: file not found");
        });
    } catch (const RankFailure &failure) {
        threw = true;
        message = failure.what();
        reportedHere = failure.reportedHere();
    }
    CHECK(threw);
    CHECK(reportedHere == ranks().root());
    if (ranks().root())
        CHECK(message == "reading the pieces failed on rank " + std::to_string(last) + ": piece-7.vtu: file not found");
    // All ranks failing alike: one clause naming them all.
    message.clear();
    try {
        ranks().phase("checking", [] { throw InputError("--method: bad"); });
    } catch (const RankFailure &failure) {
        message = failure.what();
    }
    std::string all;
    for (int r = 0; r < ranks().size(); ++r) all += (r ? ", " : "") + std::to_string(r);
    if (ranks().root()) CHECK(message == "checking failed on ranks " + all + ": --method: bad");
    // Every rank is still in step: the next phase succeeds everywhere.
    bool ran = false;
    ranks().phase("the next phase", [&] { ran = true; });
    CHECK(ran);
}

TEST_CASE("mpi: the nearest-wins reduction keeps the smallest key per subpixel on rank 0") {
    const int n = ranks().size(), rank = ranks().rank();
    std::vector<uint64_t> keys(1000);
    for (size_t i = 0; i < keys.size(); ++i)
        keys[i] = i % size_t(n) == size_t(rank) ? (uint64_t(i) << 32 | uint64_t(rank)) : UINT64_MAX;
    ranks().reduceNearest(keys);
    if (ranks().root())
        for (size_t i = 0; i < keys.size(); ++i) CHECK(keys[i] == (uint64_t(i) << 32 | (i % size_t(n))));
}

TEST_CASE("mpi: rows gathered to rank 0") {
    const int n = ranks().size();
    RgbaImage image(3, 2 * n);
    std::vector<int> begin, end;
    for (int r = 0; r < n; ++r) {
        begin.push_back(2 * r);
        end.push_back(2 * r + 2);
    }
    for (int y = begin[ranks().rank()]; y < end[ranks().rank()]; ++y)
        for (int x = 0; x < 3; ++x) image.at(x, y) = glm::vec4(float(y), float(x), 0.0f, 1.0f);
    ranks().gatherRows(image, begin, end);
    if (ranks().root())
        for (int y = 0; y < 2 * n; ++y)
            for (int x = 0; x < 3; ++x) CHECK(image.at(x, y) == glm::vec4(float(y), float(x), 0.0f, 1.0f));
}

TEST_CASE("mpi: PBVR over ranks is one process's image bit for bit") {
    for (const char *regrouping : {"chunks", "flat"}) {
        CAPTURE(regrouping);
        const Scene scene = smallScene("pbvr-graded.json", {"mesh.cells=6", "pbvr.p_max=100000", "pbvr.repetitions=2",
                                                            std::string("pbvr.regrouping=") + regrouping});
        const std::vector<RankShare> shares = checkOverRanks(scene);
        // Contiguous ranges covering the mesh once.
        CHECK(shares.front().firstItem == 0);
        for (size_t r = 1; r < shares.size(); ++r) CHECK(shares[r].firstItem == shares[r - 1].endItem);
        CHECK(shares.back().endItem == 6u * 6u * 6u * 6u);
    }
}

namespace {

/// Writes `mesh` as a .pvtu of `count` pieces, contiguous runs of its cells (rank 0 writes; the
/// phase's agreement is the barrier after which every rank may read). Returns the .pvtu.
std::filesystem::path writePieces(const TetraMesh &mesh, int count, const std::string &name) {
    // Named by the rank count: the 2- and 3-rank ctest entries may run at once.
    const std::string stem = name + "-np" + std::to_string(ranks().size());
    const std::filesystem::path pvtu = scratchFile("tierflow-mpi", stem + ".pvtu");
    ranks().phase("writing the pieces", [&] {
        if (!ranks().root()) return;
        std::string xml = "<?xml version=\"1.0\"?>\n<VTKFile type=\"PUnstructuredGrid\" version=\"0.1\">\n"
                          "  <PUnstructuredGrid GhostLevel=\"0\">\n"
                          "    <PPointData Scalars=\"scalar\"><PDataArray type=\"Float32\" Name=\"scalar\"/></PPointData>\n"
                          "    <PPoints><PDataArray type=\"Float64\" NumberOfComponents=\"3\"/></PPoints>\n";
        for (int p = 0; p < count; ++p) {
            const size_t first = mesh.cellCount() * size_t(p) / size_t(count);
            const size_t end = mesh.cellCount() * size_t(p + 1) / size_t(count);
            TetraMesh piece;
            std::vector<uint32_t> local(mesh.points.size(), UINT32_MAX);
            for (size_t c = first; c < end; ++c) {
                std::array<uint32_t, 4> cell{};
                for (int v = 0; v < 4; ++v) {
                    uint32_t &id = local[mesh.cells[c][v]];
                    if (id == UINT32_MAX) {
                        id = uint32_t(piece.points.size());
                        piece.points.push_back(mesh.points[mesh.cells[c][v]]);
                        piece.scalars.push_back(mesh.scalars[mesh.cells[c][v]]);
                    }
                    cell[v] = id;
                }
                piece.cells.push_back(cell);
            }
            const std::string file = stem + "_" + std::to_string(p) + ".vtu";
            writeTetraMesh(piece, pvtu.parent_path() / file);
            xml += "    <Piece Source=\"" + file + "\"/>\n";
        }
        xml += "  </PUnstructuredGrid>\n</VTKFile>\n";
        std::ofstream(pvtu) << xml;
    });
    return pvtu;
}

/// `mesh` is the scene's "mesh" value as JSON text.
Scene meshScene(const std::string &mesh, const std::filesystem::path &file, std::vector<std::string> overrides) {
    const std::string json = R"({"mesh": )" + mesh + R"(,
        "transfer_function": ")" + (dataFolder() / "transfer-functions" / "marschner-lobb.json").string() + R"(",
        "camera": {"eye": [3.2, 2.4, 2.8], "target": [0, 0, 0], "up": [0, 0, 1], "fov_y": 40},
        "image": {"width": 64, "height": 64}, "background": [0, 0, 0, 1],
        "pbvr": {"p_max": 100000, "subpixel_level": 3, "repetitions": 2, "seed": 3}})";
    return parseScene(json, file, overrides);
}

Scene pieceScene(const std::filesystem::path &pvtu, std::vector<std::string> overrides) {
    return meshScene("\"" + pvtu.string() + "\"", pvtu, std::move(overrides));
}

/// The .vtu files `pvtu` names, as a bare list: {"pieces": [...]}.
Scene pieceListScene(const std::filesystem::path &pvtu, std::vector<std::string> overrides) {
    std::string list;
    for (const std::filesystem::path &piece : readPvtuPieces(pvtu)) list += (list.empty() ? "\"" : ", \"") + piece.string() + "\"";
    return meshScene(R"({"pieces": [)" + list + "]}", pvtu, std::move(overrides));
}

}  // namespace

TEST_CASE("mpi: PBVR of a .pvtu, each rank reading its pieces, is one process's image bit for bit") {
    const TetraMesh whole = loadSceneMesh(smallScene("pbvr-graded.json", {"mesh.cells=6"}));
    const std::filesystem::path pvtu = writePieces(whole, 5, "graded-pieces");
    for (const char *regrouping : {"chunks", "flat"}) {
        CAPTURE(regrouping);
        const Scene scene = pieceScene(pvtu, {std::string("pbvr.regrouping=") + regrouping});
        const std::vector<RankShare> shares = checkOverRanks(scene);
        CHECK(shares.front().firstItem == 0);
        CHECK(shares.back().endItem == whole.cellCount());
    }
}

TEST_CASE("mpi: PBVR of a bare list of .vtu pieces, each rank reading its own, is one process's image bit for bit") {
    const TetraMesh whole = loadSceneMesh(smallScene("pbvr-graded.json", {"mesh.cells=6"}));
    const std::filesystem::path pvtu = writePieces(whole, 5, "graded-list");
    const Scene scene = pieceListScene(pvtu, {});
    REQUIRE(scene.mesh->pieces.size() == 5u);
    const std::vector<RankShare> shares = checkOverRanks(scene);
    CHECK(shares.front().firstItem == 0);
    for (size_t r = 1; r < shares.size(); ++r) CHECK(shares[r].firstItem == shares[r - 1].endItem);
    CHECK(shares.back().endItem == whole.cellCount());
    // The list's one-process mesh is the .pvtu's: the same cells in the same order.
    if (ranks().root()) {
        const TetraMesh listed = loadSceneMesh(scene), partitioned = loadSceneMesh(pieceScene(pvtu, {}));
        CHECK(listed.cells == partitioned.cells);
        CHECK(listed.scalars == partitioned.scalars);
    }
    // Each rank reads only its own files: the last piece missing fails on the last rank alone.
    const std::filesystem::path missing = pvtu.parent_path() / (pvtu.stem().string() + "_4.vtu");
    ranks().phase("removing a piece", [&] {
        if (ranks().root()) std::filesystem::remove(missing);
    });
    std::string message;
    try {
        RankedRenderer renderer(ranks(), testExecutor(), scene, tuningFor(testExecutor().device(0).device()));
    } catch (const RankFailure &failure) {
        message = failure.what();
    }
    if (ranks().root())
        CHECK(message == "reading the mesh pieces failed on rank " + std::to_string(ranks().size() - 1) + ": " +
                             missing.lexically_normal().string() + ": no such file");
    else
        CHECK(!message.empty());
}

TEST_CASE("mpi: a piece that cannot be read stops every rank with one message naming it") {
    const TetraMesh whole = loadSceneMesh(smallScene("pbvr-graded.json", {"mesh.cells=4"}));
    const std::filesystem::path pvtu = writePieces(whole, 5, "broken-pieces");
    const std::filesystem::path missing = pvtu.parent_path() / (pvtu.stem().string() + "_4.vtu");
    ranks().phase("removing a piece", [&] {
        if (ranks().root()) std::filesystem::remove(missing);
    });
    std::string message;
    bool reportedHere = false;
    try {
        RankedRenderer renderer(ranks(), testExecutor(), pieceScene(pvtu, {}), tuningFor(testExecutor().device(0).device()));
    } catch (const RankFailure &failure) {
        message = failure.what();
        reportedHere = failure.reportedHere();
    }
    CHECK(reportedHere == ranks().root());
    // The last piece is the last rank's (equal estimates, pieces split in order).
    if (ranks().root())
        CHECK(message == "reading the mesh pieces failed on rank " + std::to_string(ranks().size() - 1) + ": " +
                             missing.lexically_normal().string() + ": no such file");
    else
        CHECK(!message.empty());
}

TEST_CASE("mpi: ray casting over ranks is one process's image bit for bit") {
    const Scene scene = smallScene("marschner-lobb.json", {});
    const std::vector<RankShare> shares = checkOverRanks(scene);
    CHECK(shares.back().endItem == 8u);  // 64 rows of 8-pixel tiles
}

TEST_CASE("mpi: global illumination over ranks is one process's image within 1e-6") {
    // The issue's tolerance is 1e-6 max abs; each rank renders whole fragments with the kernels
    // of one process and rank 0 sums the passes as one process does, so in fact the same bits.
    // Lights: along the view axis (eye -> target), grazing (in the image plane, almost), the
    // scene's oblique one (diagonal Bresenham steps), and two lights (two sweeps, two cuts).
    const std::string along = "[-2.5, 3.0, -2.0]", grazing = "[3.0, 2.5, -0.1]", oblique = "[-0.5, 0.6, -0.6]";
    const std::vector<std::string> lights{"[{\"direction\": " + along + "}]", "[{\"direction\": " + grazing + "}]",
                                          "[{\"direction\": " + oblique + "}]",
                                          "[{\"direction\": " + oblique + "}, {\"direction\": " + grazing + ", \"intensity\": 0.5}]"};
    for (const char *method : {"packages", "sweep"})
        for (const std::string &light : lights) {
            CAPTURE(method);
            CAPTURE(light);
            // 61 x 47: fragments and parts of unequal length.
            const Scene scene = loadScene(dataFolder() / "scenes" / "marschner-lobb.json",
                                          {"image.width=61", "image.height=47", "illumination=global", "scattering=0.2",
                                           std::string("method=") + method, "lights=" + light});
            RankedRenderer overRanks(ranks(), testExecutor(), scene, tuningFor(testExecutor().device(0).device()));
            const RankedFrame first = overRanks.render(std::nullopt);
            const RankedFrame second = overRanks.render(std::nullopt);  // split by measured rates
            CHECK(first.ranks.size() == size_t(ranks().size()));
            // The ranks' units are contiguous and cover the first light's sweep once.
            CHECK(first.ranks.front().firstItem == 0u);
            for (size_t r = 1; r < first.ranks.size(); ++r) CHECK(first.ranks[r].firstItem == first.ranks[r - 1].endItem);
            if (ranks().size() > 1 && std::string(method) == "packages")
                for (const RankShare &share : first.ranks) CHECK(share.endItem > share.firstItem);  // every rank works
            if (ranks().root()) {
                SceneRenderer one(testExecutor(), scene);
                const RgbaImage reference = one.renderPixels(scene).pixels;
                CHECK(maxAbsDifference(first.pixels, reference) <= 1e-6);
                CHECK(maxAbsDifference(second.pixels, reference) <= 1e-6);
                CHECK(maxAbsDifference(first.pixels, RgbaImage(61, 47)) > 0.01);  // something was drawn
            }
        }
}

TEST_CASE("mpi: pixels gathered to rank 0 by their part") {
    const int n = ranks().size();
    RgbaImage image(5, 7);
    std::vector<uint16_t> pixelPart(image.pixels.size());
    for (size_t i = 0; i < pixelPart.size(); ++i) pixelPart[i] = uint16_t((i * 7 + i / 3) % size_t(n));
    for (size_t i = 0; i < pixelPart.size(); ++i)
        image.pixels[i] = pixelPart[i] == ranks().rank() ? glm::vec4(float(i), float(ranks().rank()), 0.5f, 1.0f)
                                                         : glm::vec4(-1.0f);
    ranks().gatherPixels(image, pixelPart);
    if (ranks().root())
        for (size_t i = 0; i < pixelPart.size(); ++i)
            CHECK(image.pixels[i] == glm::vec4(float(i), float(pixelPart[i]), 0.5f, 1.0f));
}

TEST_CASE("mpi: Mumford-Shah in bands with halo exchange equals the single-domain solve") {
    // Two flat regions and a ramp, 20 x 23 (rows not divisible by 2 or 3: bands of unequal size).
    ChannelImage f;
    f.width = 20;
    f.height = 23;
    for (int y = 0; y < f.height; ++y)
        for (int x = 0; x < f.width; ++x)
            f.values.push_back(x < 8 ? 0.2 : y < 11 ? 0.85 : 0.3 + 0.02 * double(x));
    MumfordShahParameters parameters;
    parameters.labels = 8;
    MumfordShahSettings settings;
    settings.maxIterations = 80;
    settings.tolerance = 1e-3;
    const MumfordShahResult banded = solveMumfordShahOverRanks(ranks(), f, parameters, settings);
    const MumfordShahResult single = solveMumfordShah(f, parameters, settings);
    CHECK(banded.iterations == single.iterations);
    CHECK(banded.residuals.size() == single.residuals.size());
    if (!banded.residuals.empty()) CHECK(banded.residuals.back().dual == doctest::Approx(single.residuals.back().dual).epsilon(1e-9));
    CHECK(banded.sweeps == single.sweeps);
    if (ranks().root()) {
        CHECK(banded.lifted.size() == single.lifted.size());
        CHECK(maxAbsDifference(banded.lifted, single.lifted) <= 1e-6);
        CHECK(maxAbsDifference(banded.u.values, single.u.values) <= 1e-6);
        CHECK(banded.edges == single.edges);
        // The device method's old way, bands extended by `overlap` rows, solved apart and cut:
        // without the exchange the cut rows differ from the single-domain solve.
        for (int overlap : {2, 8}) {
            double worst = 0.0;
            for (int r = 0; r < ranks().size(); ++r) {
                const int first = f.height * r / ranks().size(), end = f.height * (r + 1) / ranks().size();
                const int lo = std::max(0, first - overlap), hi = std::min(f.height, end + overlap);
                ChannelImage part{f.width, hi - lo, std::vector<double>(f.values.begin() + lo * f.width,
                                                                       f.values.begin() + hi * f.width)};
                MumfordShahParameters scaled = parameters;
                scaled.pixelSpacing = 1.0 / double(std::max(f.width, f.height));  // the whole image's h
                const MumfordShahResult alone = solveMumfordShah(part, scaled, settings);
                for (int y = first; y < end; ++y)
                    for (int x = 0; x < f.width; ++x)
                        worst = std::max(worst, std::abs(alone.u.values[size_t(y - lo) * f.width + x] -
                                                         single.u.values[size_t(y) * f.width + x]));
            }
            MESSAGE("overlapping bands without exchange, overlap " << overlap << " rows: max |u - u_single| = " << worst);
            if (ranks().size() > 1 && overlap == 2) CHECK(worst > 1e-6);
        }
        // The image is not trivial: u has the jump between the regions.
        CHECK(*std::max_element(single.u.values.begin(), single.u.values.end()) -
                  *std::min_element(single.u.values.begin(), single.u.values.end()) > 0.5);
    }
}

TEST_CASE("mpi: Mumford-Shah's device method in bands with halo exchange equals the single-domain device solve") {
    // The image of the cpu case; the device solve in float, pixel-major, a fixed number of
    // iterations (tolerance 0: the residuals' sums are grouped by band, which could move the stop).
    ChannelImage f;
    f.width = 20;
    f.height = 23;
    for (int y = 0; y < f.height; ++y)
        for (int x = 0; x < f.width; ++x)
            f.values.push_back(x < 8 ? 0.2 : y < 11 ? 0.85 : 0.3 + 0.02 * double(x));
    MumfordShahParameters parameters;
    parameters.labels = 8;
    MumfordShahSettings settings;
    settings.method = MumfordShahMethod::Device;
    settings.layout = DykstraLayout::PixelMajor;
    settings.maxIterations = 60;
    settings.tolerance = 0.0;
    const MumfordShahResult banded = solveMumfordShahOverRanks(ranks(), f, parameters, settings, &testExecutor());
    CHECK(banded.iterations == 60);
    // With several devices (ctest's mpi.ranks_2_two_devices) each rank's band is split again,
    // one band per device, exchanging halos among them and with the other ranks.
    const size_t ownRows = size_t(f.height) * size_t(ranks().rank() + 1) / size_t(ranks().size()) -
                           size_t(f.height) * size_t(ranks().rank()) / size_t(ranks().size());
    CHECK(banded.devices == std::min(testExecutor().deviceCount(), ownRows));
    if (ranks().root()) {
        MumfordShahSettings oneDevice = settings;
        oneDevice.splitAcrossDevices = false;
        const MumfordShahResult single = solveMumfordShah(f, parameters, oneDevice, &testExecutor());
        CHECK(banded.residuals.size() == single.residuals.size());
        CHECK(banded.sweeps == single.sweeps);
        CHECK(banded.lifted.size() == single.lifted.size());
        const double lifted = maxAbsDifference(banded.lifted, single.lifted);
        const double u = maxAbsDifference(banded.u.values, single.u.values);
        MESSAGE("device bands with halos over " << ranks().size() << " ranks of " << banded.devices
                                                << " device(s): max |v - v_single| = " << lifted
                                                << ", max |u - u_single| = " << u);
        CHECK(lifted <= 1e-6);
        CHECK(u <= 1e-6);
        CHECK(banded.edges == single.edges);
        if (!banded.residuals.empty())
            CHECK(banded.residuals.back().primal == doctest::Approx(single.residuals.back().primal).epsilon(1e-4));
        CHECK(*std::max_element(single.u.values.begin(), single.u.values.end()) -
                  *std::min_element(single.u.values.begin(), single.u.values.end()) > 0.5);
    }
}

int main(int argc, char **argv) {
    Ranks world;
    theRanks = &world;
    doctest::Context context(argc, argv);
    // Only rank 0 prints the summary; every rank returns its own result to mpirun.
    if (!world.root()) context.setOption("minimal", true);
    return context.run();
}
