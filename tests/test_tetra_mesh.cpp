// Tetrahedral meshes (host/core/tetra_mesh.h, host/io/mesh_io.h): procedural generators, .vtu and legacy .vtk round
// trips, splitting of hexahedra and wedges, and clear errors for bad files.
// Volumes are compared with 1e-12 relative tolerance (double sums of at most a few thousand cells).

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "host/core/input_error.h"
#include "host/io/mesh_io.h"
#include "support.h"

using namespace tierflow;
namespace fs = std::filesystem;

namespace {

fs::path scratch(const std::string &name) { return scratchFile("tierflow_test_tetra_mesh", name); }

void writeText(const fs::path &file, const std::string &text) { std::ofstream(file, std::ios::binary) << text; }

double xField(glm::dvec3 p) { return p.x; }

}  // namespace

TEST_CASE("box mesh: 6 tetrahedra per cube filling the box" * doctest::timeout(5)) {
    const TetraMesh mesh = makeBoxMesh({3, 2, 4}, {0, 0, 0}, {1, 2, 3}, xField);
    CHECK(mesh.cellCount() == 6u * 3 * 2 * 4);
    CHECK(mesh.points.size() == 4u * 3 * 5);
    CHECK(mesh.totalVolume() == doctest::Approx(6.0).epsilon(1e-12));
    for (size_t c = 0; c < mesh.cellCount(); ++c) CHECK(mesh.cellVolume(c) == doctest::Approx(6.0 / 144).epsilon(1e-12));
}

TEST_CASE("graded mesh: cell volumes span the requested ratio" * doctest::timeout(5)) {
    const TetraMesh mesh = makeGradedMesh({6, 6, 6}, {0, 0, 0}, {1, 1, 1}, 1000.0, xField);
    double lo = 1e300, hi = 0.0;
    for (size_t c = 0; c < mesh.cellCount(); ++c) {
        lo = std::min(lo, mesh.cellVolume(c));
        hi = std::max(hi, mesh.cellVolume(c));
    }
    CHECK(hi / lo == doctest::Approx(1000.0).epsilon(1e-9));
    CHECK(mesh.totalVolume() == doctest::Approx(1.0).epsilon(1e-12));
}

TEST_CASE("vtu and legacy vtk round trips keep points and cells and scalars" * doctest::timeout(5)) {
    const TetraMesh mesh = makeBoxMesh({2, 2, 2}, {-1, 0, 0}, {1, 1, 1}, [](glm::dvec3 p) { return p.x * p.y + p.z; });
    for (const char *name : {"round.vtu", "round.vtk"}) {
        CAPTURE(name);
        writeTetraMesh(mesh, scratch(name));
        const TetraMesh back = readTetraMesh(scratch(name));
        CHECK(back.points == mesh.points);
        CHECK(back.cells == mesh.cells);
        CHECK(back.scalars == mesh.scalars);
    }
}

TEST_CASE("hexahedra and wedges are split conformingly with centroid points" * doctest::timeout(5)) {
    // Two unit hexahedra sharing the face x = 1 and a wedge on top of the first.
    const std::string text = "# vtk DataFile Version 3.0\nmixed\nASCII\nDATASET UNSTRUCTURED_GRID\n"
                             "POINTS 15 double\n"
                             "0 0 0 1 0 0 1 1 0 0 1 0 0 0 1 1 0 1 1 1 1 0 1 1\n"
                             "2 0 0 2 1 0 2 0 1 2 1 1\n"
                             "0 0 2 1 0 2 0 1 2\n"
                             "CELLS 3 25\n8 0 1 2 3 4 5 6 7\n8 1 8 9 2 5 10 11 6\n6 4 5 7 12 13 14\n"
                             "CELL_TYPES 3\n12\n12\n13\n"
                             "POINT_DATA 15\nSCALARS s float 1\nLOOKUP_TABLE default\n"
                             "0 1 2 3 4 5 6 7 8 9 10 11 12 13 14\n";
    writeText(scratch("mixed.vtk"), text);
    const TetraMesh mesh = readTetraMesh(scratch("mixed.vtk"));
    CHECK(mesh.cellCount() == 12u + 12u + 8u);
    CHECK(mesh.points.size() == 15u + 3u);
    CHECK(mesh.totalVolume() == doctest::Approx(2.5).epsilon(1e-12));
    CHECK(mesh.scalars[15] == doctest::Approx(3.5));  // mean of the first hexahedron's scalars
    // Conforming: every triangle of the shared face x = 1 appears in a tetrahedron of each side.
    std::map<std::set<uint32_t>, int> sharedFaceUses;
    for (const auto &cell : mesh.cells)
        for (int skip = 0; skip < 4; ++skip) {
            std::set<uint32_t> face;
            bool onPlane = true;
            for (int v = 0; v < 4; ++v)
                if (v != skip) {
                    face.insert(cell[size_t(v)]);
                    onPlane = onPlane && mesh.points[cell[size_t(v)]].x == 1.0 && mesh.points[cell[size_t(v)]].z <= 1.0;
                }
            if (onPlane) ++sharedFaceUses[face];
        }
    CHECK(sharedFaceUses.size() == 2u);
    for (const auto &[face, uses] : sharedFaceUses) CHECK(uses == 2);
}

TEST_CASE("bad mesh files give one-line errors naming the file" * doctest::timeout(5)) {
    const TetraMesh mesh = makeBoxMesh({2, 2, 2}, {0, 0, 0}, {1, 1, 1}, xField);
    writeTetraMesh(mesh, scratch("whole.vtu"));
    std::string bytes;
    {
        std::ifstream in(scratch("whole.vtu"), std::ios::binary);
        bytes.assign(std::istreambuf_iterator<char>(in), {});
    }
    writeText(scratch("truncated.vtu"), bytes.substr(0, bytes.size() / 2));
    writeText(scratch("garbage.vtk"), "# vtk DataFile Version 3.0\nx\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 4 float\n0 0\n");
    writeText(scratch("noscalars.vtk"), "# vtk DataFile Version 3.0\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n"
                                        "POINTS 4 float\n0 0 0 1 0 0 0 1 0 0 0 1\nCELLS 1 5\n4 0 1 2 3\nCELL_TYPES 1\n10\n");
    writeText(scratch("triangle.vtk"), "# vtk DataFile Version 3.0\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n"
                                       "POINTS 3 float\n0 0 0 1 0 0 0 1 0\nCELLS 1 4\n3 0 1 2\nCELL_TYPES 1\n5\n"
                                       "POINT_DATA 3\nSCALARS s float 1\nLOOKUP_TABLE default\n0 1 2\n");
    writeText(scratch("flat.vtk"), "# vtk DataFile Version 3.0\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n"
                                   "POINTS 4 float\n0 0 0 1 0 0 0 1 0 1 1 0\nCELLS 1 5\n4 0 1 2 3\nCELL_TYPES 1\n10\n"
                                   "POINT_DATA 4\nSCALARS s float 1\nLOOKUP_TABLE default\n0 1 2 3\n");
    writeText(scratch("mesh.obj"), "v 0 0 0\n");
    for (const char *name : {"truncated.vtu", "garbage.vtk", "noscalars.vtk", "triangle.vtk", "flat.vtk", "mesh.obj",
                             "missing.vtu"}) {
        CAPTURE(name);
        try {
            readTetraMesh(scratch(name));
            FAIL("no error");
        } catch (const InputError &error) {
            const std::string message = error.what();
            CHECK(message.find(name) != std::string::npos);
            CHECK(message.find('\n') == std::string::npos);
        }
    }
    TetraMesh broken = mesh;
    broken.scalars[3] = std::nanf("");
    CHECK_THROWS_AS(broken.validate(), InputError);
    broken = mesh;
    broken.cells[0][2] = 9999;
    CHECK_THROWS_AS(broken.validate(), InputError);
}

// Issue 14, finding 2: vtkUnstructuredGridReader trusts "CELLS n size" (a list holding more than
// `size` numbers corrupted the heap) and allocates what a tiny file claims (1e8 cells in 185
// bytes took 5.9 GB): legacy headers are checked against the file first.
TEST_CASE("legacy mesh headers that lie about their counts are refused before VTK reads them" * doctest::timeout(10)) {
    const std::string head = "# vtk DataFile Version 3.0\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n"
                             "POINTS 4 float\n0 0 0 1 0 0 0 1 0 0 0 1\n";
    const std::string tail = "CELL_TYPES 2\n10 10\nPOINT_DATA 4\nSCALARS s float 1\nLOOKUP_TABLE default\n0 1 2 3\n";
    struct Lie {
        const char *name;
        std::string text;
        const char *fragment;
    };
    std::string binaryHuge = "# vtk DataFile Version 3.0\nx\nBINARY\nDATASET UNSTRUCTURED_GRID\nPOINTS 4 float\n";
    binaryHuge += std::string(48, '\0') + "\nCELLS 100000000 500000000\n" + std::string(20, '\0');
    const std::vector<Lie> lies = {
        {"overrun.vtk", head + "CELLS 2 5\n4 0 1 2 3\n4 0 1 2 3\n" + tail, "does not fit in the list of 5 numbers"},
        {"short.vtk", head + "CELLS 2 12\n4 0 1 2 3\n" + tail, "CELLS: expected 12 integers"},
        {"slack.vtk", head + "CELLS 1 10\n4 0 1 2 3\n4 0 1 2 3\n" + tail, "the cells fill 5 of the 10 numbers"},
        {"index.vtk", head + "CELLS 2 10\n4 0 1 2 3\n4 0 1 2 7\n" + tail, "names point 7, outside the 4 POINTS"},
        {"types.vtk", head + "CELLS 2 10\n4 0 1 2 3\n4 0 1 2 3\nCELL_TYPES 3\n10 10 10\n", "CELL_TYPES 3 does not match"},
        {"pointdata.vtk", head + "CELLS 2 10\n4 0 1 2 3\n4 0 1 2 3\nCELL_TYPES 2\n10 10\nPOINT_DATA 9\n",
         "POINT_DATA 9 does not match"},
        {"points.vtk", "# vtk DataFile Version 3.0\nx\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 100000000 float\n0 0 0\n",
         "truncated: POINTS 100000000 needs at least"},
        {"huge.vtk", binaryHuge, "truncated: CELLS needs at least 2000000000 bytes"},
        // fuzz_mesh_vtk: a POINTS list one value short swallowed "FIELD"; VTK then crashed.
        {"shortpoints.vtk",
         "# vtk DataFile Version 3.0\nx\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 4 float\n0 0 0 1 0 0 0 1 0 0 0\n"
         "FIELD 2 16\n8 0 1 2 3 4 5 6 7\n" + tail,
         "POINTS 4: 'FIELD' where value 12 of 12 was expected"},
    };
    for (const Lie &lie : lies) {
        CAPTURE(lie.name);
        writeText(scratch(lie.name), lie.text);
        try {
            readTetraMesh(scratch(lie.name));
            FAIL("no error");
        } catch (const InputError &error) {
            const std::string message = error.what();
            CHECK(message.find(lie.name) != std::string::npos);
            CHECK_MESSAGE(message.find(lie.fragment) != std::string::npos, message);
            CHECK(message.find('\n') == std::string::npos);
        }
    }
    // The honest version of the same file reads.
    writeText(scratch("honest.vtk"), head + "CELLS 2 10\n4 0 1 2 3\n4 0 1 3 2\n" + tail);
    CHECK(readTetraMesh(scratch("honest.vtk")).cellCount() == 2);
}

// Issue 14: the XML reader allocates what an appended array's header says before it inflates; the
// fuzz target found a zlib .vtu whose offset, one byte off, made it take 3.2 GB.
// Issue 14: the 10-minute fuzz runs found a legacy mesh whose "FIELDCELLS" line VTK's reader
// takes for a FIELD (it compares keyword prefixes) and then crashes on, and a .vtu whose inline
// cell offsets ask VTK for 1.7e18 bytes, which reached the user as a bare "std::bad_alloc".
TEST_CASE("mesh files the 10-minute fuzz runs found: prefixed keywords and absurd inline offsets" * doctest::timeout(30)) {
    const fs::path here = fs::path(__FILE__).parent_path();
    const fs::path keyword = here / "fuzz/findings/fuzz_mesh_vtk-segv-prefixed-keyword.vtk";
    CHECK_THROWS_WITH_AS(readTetraMesh(keyword), doctest::Contains("'FIELDCELLS' is no keyword"), InputError);
    // A version 0.1 file with 5.x cells, which VTK reads in the old layout (and crashed on).
    const fs::path version = here / "fuzz/findings/fuzz_mesh_vtk-segv-offsets-in-old-version.vtk";
    CHECK_THROWS_WITH_AS(readTetraMesh(version), doctest::Contains("which VTK reads only from version 5 on"), InputError);
    // "Version 5<control>1" is no "%d.%d" to VTK, so version 0: its OFFSETS are refused too.
    const fs::path unparsed = here / "fuzz/findings/fuzz_mesh_vtk-segv-unparsed-version.vtk";
    CHECK_THROWS_WITH_AS(readTetraMesh(unparsed), doctest::Contains("CELLS of a version 0 file"), InputError);
    // A METADATA key without its DATA line, on which VTK's reader reads on without end.
    const fs::path hang = here / "fuzz/findings/fuzz_mesh_vtk-hang-metadata.vtk";
    CHECK_THROWS_WITH_AS(readTetraMesh(hang), doctest::Contains("not followed by its DATA line"), InputError);
    // A METADATA block with lines VTK does not expect and more keys announced than given: a hang too.
    const fs::path count = here / "fuzz/findings/fuzz_mesh_vtk-hang-information-count.vtk";
    CHECK_THROWS_WITH_AS(readTetraMesh(count), doctest::Contains("METADATA: "), InputError);
    // "DATASET UNSTRUCTURED_GRID<vertical tab>POINTS 8 double": one line to the check, words to VTK.
    const fs::path tab = here / "fuzz/findings/fuzz_mesh_vtk-segv-vertical-tab.vtk";
    CHECK_THROWS_WITH_AS(readTetraMesh(tab), doctest::Contains("the DATASET line has 5 words, 2 expected"), InputError);
    const fs::path offsets = here / "fuzz/findings/fuzz_mesh_vtu-huge-offset-inline.vtu";
    try {
        (void)readTetraMesh(offsets);
        FAIL("the .vtu with absurd offsets was read");
    } catch (const InputError &error) {
        const std::string message = error.what();
        CHECK(message.find(offsets.string()) != std::string::npos);
        CHECK(message.find("bad_alloc") == std::string::npos);
    }
    // A mutation whose inline offsets' base64 header claims 6 GB (and its points' more than they
    // hold): refused before VTK allocates.
    const fs::path inlineHeader = here / "fuzz/findings/fuzz_mesh_vtu-oom-inline-header.vtu";
    CHECK_THROWS_WITH_AS(readTetraMesh(inlineHeader), doctest::Contains("truncated: inline DataArray"), InputError);
    // Keywords in lower case are VTK's too, and checked as the upper-case ones are.
    const fs::path lower = scratch("lower.vtk");
    {
        std::ofstream out(lower);
        out << "# vtk DataFile Version 3.0\nlower\nASCII\ndataset unstructured_grid\npoints 4 float\n"
               "0 0 0 1 0 0 0 1 0 0 0 1\ncells 1000000000 5\n4 0 1 2 3\ncell_types 1\n10\n";
    }
    CHECK_THROWS_AS(readTetraMesh(lower), InputError);
}

TEST_CASE("vtu appended-data headers are checked against the file before VTK reads them" * doctest::timeout(30)) {
    const fs::path here = fs::path(__FILE__).parent_path();
    const fs::path finding = here / "fuzz/findings/fuzz_mesh_vtu-oom-zlib-offset.vtu";
    CHECK_THROWS_WITH_AS(readTetraMesh(finding), doctest::Contains("DataArray 'connectivity': block size 3221225600"),
                         InputError);
    // The fuzz seeds are valid files, raw, zlib-compressed and inline: every one still reads.
    size_t seeds = 0;
    for (const auto &entry : fs::directory_iterator(here / "fuzz/corpus/fuzz_mesh_vtu")) {
        CAPTURE(entry.path().string());
        const fs::path copy = scratch("seed.vtu");
        fs::copy_file(entry.path(), copy, fs::copy_options::overwrite_existing);
        CHECK(readTetraMesh(copy).cellCount() > 0);
        ++seeds;
    }
    CHECK(seeds >= 2);
    // The zlib seed with its first array's block count raised to about 2^31.
    std::string bytes;
    {
        std::ifstream in(here / "fuzz/corpus/fuzz_mesh_vtu/cube-6-tetra-zlib.vtu", std::ios::binary);
        bytes.assign(std::istreambuf_iterator<char>(in), {});
    }
    const size_t data = bytes.find('_', bytes.find("<AppendedData")) + 1;
    REQUIRE(data > 0);
    bytes[data + 3] = char(0x7f);  // little-endian UInt32: the high byte of the block count
    writeText(scratch("lying.vtu"), bytes);
    CHECK_THROWS_WITH_AS(readTetraMesh(scratch("lying.vtu")), doctest::Contains("more than the file can describe"),
                         InputError);
}

// Issue 14, finding 4: the XML writer's Write() succeeded on a full disk and left a truncated mesh.
TEST_CASE("a mesh writer that fails (a full disk) is an error naming the file" * doctest::timeout(10)) {
    const TetraMesh mesh = makeBoxMesh({4, 4, 4}, {0, 0, 0}, {1, 1, 1}, xField);
    if (!fs::exists("/dev/full")) {
        MESSAGE("no /dev/full here; skipped");
        return;
    }
    for (const char *name : {"full.vtu", "full.vtk"}) {
        CAPTURE(name);
        const fs::path link = scratch(name);
        std::error_code ignored;
        fs::remove(link, ignored);
        fs::create_symlink("/dev/full", link);
        const std::string expected = std::string(name) + ": could not write the mesh";
        CHECK_THROWS_WITH_AS(writeTetraMesh(mesh, link), doctest::Contains(expected.c_str()), InputError);
        fs::remove(link, ignored);
    }
}

TEST_CASE("the converted gmsh ablation grid reads with its heat scalar and graded cells" * doctest::timeout(10)) {
    // data/meshes/ablation-coarse.vtk: data/meshes/ablation.geo at scale 1 through
    // data/pbvr_mesh_convert.py (big-endian binary legacy VTK, double points, tetrahedra only,
    // SCALARS heat float). The box is 10 cm on a side; cells near the needle tip are 0.04 cm.
    const TetraMesh mesh = readTetraMesh(dataFolder() / "meshes/ablation-coarse.vtk", "heat");
    CHECK(mesh.cellCount() == 17834u);
    CHECK(mesh.totalVolume() == doctest::Approx(1000.0).epsilon(1e-9));
    double smallest = mesh.cellVolume(0), largest = smallest;
    for (size_t c = 0; c < mesh.cellCount(); ++c) {
        smallest = std::min(smallest, mesh.cellVolume(c));
        largest = std::max(largest, mesh.cellVolume(c));
    }
    MESSAGE("cell volumes " << smallest << " to " << largest << " (" << largest / smallest << ":1)");
    CHECK(largest / smallest > 1000.0);
    const auto [lo, hi] = std::minmax_element(mesh.scalars.begin(), mesh.scalars.end());
    CHECK(*lo >= 0.0f);
    CHECK(*hi <= 1.0f);
    CHECK(*hi > 0.9f);  // the lesion's centre (0, 0, 0.3) lies close to the finely meshed tip
}

TEST_CASE("the real meshes of data/make-pbvr-meshes.sh read, when made" * doctest::timeout(30)) {
    // Generated, not committed: checked only where the script has run.
    const fs::path folder = dataFolder() / "generated-meshes";
    for (const auto &[name, cells] : {std::pair{"aneurysm.vtk", size_t(37548)}, std::pair{"fire_ug.vtu", size_t(0)}}) {
        CAPTURE(name);
        if (!fs::exists(folder / name)) {
            MESSAGE(name << " not made (data/make-pbvr-meshes.sh --real); skipped");
            continue;
        }
        const TetraMesh mesh = readTetraMesh(folder / name);
        const auto [lo, hi] = std::minmax_element(mesh.scalars.begin(), mesh.scalars.end());
        const auto box = mesh.bounds();
        MESSAGE(std::string(name) << ": " << mesh.cellCount() << " tetrahedra, scalar " << *lo << " to " << *hi << ", bounds (" << box[0].x
                     << ", " << box[0].y << ", " << box[0].z << ") to (" << box[1].x << ", " << box[1].y << ", " << box[1].z << ")");
        CHECK(mesh.cellCount() > 0u);
        if (cells) CHECK(mesh.cellCount() == cells);
        CHECK(mesh.totalVolume() > 0.0);
    }
}
