#include "host/core/tetra_mesh.h"

#include <vtkCallbackCommand.h>
#include <vtkCellArray.h>
#include <vtkCellType.h>
#include <vtkCommand.h>
#include <vtkDataArray.h>
#include <vtkExecutive.h>
#include <vtkFloatArray.h>
#include <vtkIdList.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkUnstructuredGrid.h>
#include <vtkUnstructuredGridReader.h>
#include <vtkUnstructuredGridWriter.h>
#include <vtkXMLUnstructuredGridReader.h>
#include <vtkXMLUnstructuredGridWriter.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <string>

#include "host/core/input_error.h"

namespace tierflow {

namespace fs = std::filesystem;

namespace {

[[noreturn]] void fail(const fs::path &file, const std::string &what) { throw InputError(file.string() + ": " + what); }

/// Collects VTK's error and warning events so that a reader's complaint becomes one InputError
/// line instead of text on stderr and an empty grid.
class VtkMessages {
  public:
    VtkMessages() {
        command_->SetCallback(&VtkMessages::onMessage);
        command_->SetClientData(this);
    }
    VtkMessages(const VtkMessages &) = delete;
    VtkMessages &operator=(const VtkMessages &) = delete;
    ~VtkMessages() { command_->SetClientData(nullptr); }  // the reader may outlive us
    void watch(vtkAlgorithm *reader) {
        for (vtkObject *source : {static_cast<vtkObject *>(reader), static_cast<vtkObject *>(reader->GetExecutive())}) {
            source->AddObserver(vtkCommand::ErrorEvent, command_);
            source->AddObserver(vtkCommand::WarningEvent, command_);
        }
    }
    void watchXml(vtkXMLReader *reader) {
        watch(reader);
        reader->SetReaderErrorObserver(command_);
        reader->SetParserErrorObserver(command_);
    }
    bool sawError() const { return !errors_.empty(); }
    std::string first() const { return errors_.empty() ? "no message" : errors_.front(); }

  private:
    static void onMessage(vtkObject *, unsigned long event, void *clientData, void *callData) {
        auto *self = static_cast<VtkMessages *>(clientData);
        if (self == nullptr) return;
        std::string text = callData ? static_cast<const char *>(callData) : "";
        // The legacy reader reports short or malformed data ("Error reading ascii data") as a
        // warning and returns a partial grid: treat such warnings as errors.
        if (event != vtkCommand::ErrorEvent && text.find("rror") == std::string::npos) return;
        if (text.rfind("ERROR: In ", 0) == 0 || text.rfind("Warning: In ", 0) == 0) {
            const size_t lineEnd = text.find('\n');
            text = lineEnd == std::string::npos ? "" : text.substr(lineEnd + 1);
        }
        text = text.substr(0, text.find('\n'));
        const size_t pointer = text.find(" (0x");
        const size_t pointerEnd = text.find("): ", pointer == std::string::npos ? 0 : pointer);
        if (pointer != std::string::npos && pointerEnd != std::string::npos)
            text = text.substr(0, pointer) + text.substr(pointerEnd + 1);
        for (char &c : text)
            if (!std::isprint(static_cast<unsigned char>(c))) c = '?';
        self->errors_.push_back(text.size() > 200 ? text.substr(0, 200) + "..." : text);
    }
    vtkNew<vtkCallbackCommand> command_;
    std::vector<std::string> errors_;
};

double signedSixVolume(glm::dvec3 a, glm::dvec3 b, glm::dvec3 c, glm::dvec3 d) {
    return glm::dot(b - a, glm::cross(c - a, d - a));
}

/// Splits one hexahedron or wedge (VTK vertex order in `ids`) as the header describes.
void splitCell(const std::vector<uint32_t> &ids, const std::vector<std::array<int, 4>> &quads,
               const std::vector<std::array<int, 3>> &triangles, TetraMesh &mesh) {
    glm::dvec3 centre(0.0);
    double scalar = 0.0;
    for (uint32_t id : ids) {
        centre += mesh.points[id];
        scalar += double(mesh.scalars[id]);
    }
    const auto centroid = uint32_t(mesh.points.size());
    mesh.points.push_back(centre / double(ids.size()));
    mesh.scalars.push_back(float(scalar / double(ids.size())));
    for (const auto &t : triangles) mesh.cells.push_back({ids[t[0]], ids[t[1]], ids[t[2]], centroid});
    for (const auto &q : quads) {
        const uint32_t a = ids[q[0]], b = ids[q[1]], c = ids[q[2]], d = ids[q[3]];
        const uint32_t smallest = std::min({a, b, c, d});
        if (smallest == a || smallest == c) {
            mesh.cells.push_back({a, b, c, centroid});
            mesh.cells.push_back({a, c, d, centroid});
        } else {
            mesh.cells.push_back({b, c, d, centroid});
            mesh.cells.push_back({b, d, a, centroid});
        }
    }
}

const std::vector<std::array<int, 4>> kHexQuads = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                                                   {1, 2, 6, 5}, {2, 3, 7, 6}, {3, 0, 4, 7}};
const std::vector<std::array<int, 4>> kWedgeQuads = {{0, 1, 4, 3}, {1, 2, 5, 4}, {2, 0, 3, 5}};
const std::vector<std::array<int, 3>> kWedgeTriangles = {{0, 1, 2}, {3, 4, 5}};

TetraMesh fromGrid(const fs::path &file, vtkUnstructuredGrid *grid, const std::string &scalarName) {
    if (grid == nullptr || grid->GetPoints() == nullptr || grid->GetNumberOfPoints() == 0)
        fail(file, "the unstructured grid has no points");
    if (grid->GetNumberOfCells() == 0) fail(file, "the unstructured grid has no cells");
    vtkPointData *pointData = grid->GetPointData();
    vtkDataArray *array = nullptr;
    if (scalarName.empty()) {
        array = pointData->GetScalars();
        for (int a = 0; array == nullptr && a < pointData->GetNumberOfArrays(); ++a)
            if (pointData->GetArray(a) && pointData->GetArray(a)->GetNumberOfComponents() == 1)
                array = pointData->GetArray(a);
        if (array == nullptr) fail(file, "no point scalars (a point array with one component)");
    } else {
        array = pointData->GetArray(scalarName.c_str());
        if (array == nullptr) fail(file, "no point array named '" + scalarName + "'");
    }
    if (array->GetNumberOfComponents() != 1)
        fail(file, std::string("point array '") + (array->GetName() ? array->GetName() : "") + "' has " +
                       std::to_string(array->GetNumberOfComponents()) + " components, not 1");
    const vtkIdType pointCount = grid->GetNumberOfPoints();
    if (array->GetNumberOfTuples() != pointCount)
        fail(file, "the point scalars have " + std::to_string(array->GetNumberOfTuples()) + " values for " +
                       std::to_string(pointCount) + " points");
    if (pointCount >= vtkIdType(std::numeric_limits<uint32_t>::max()))
        fail(file, "more than 2^32 points are not supported");

    TetraMesh mesh;
    mesh.source = file.string();
    mesh.points.resize(size_t(pointCount));
    mesh.scalars.resize(size_t(pointCount));
    for (vtkIdType p = 0; p < pointCount; ++p) {
        double xyz[3];
        grid->GetPoint(p, xyz);
        mesh.points[size_t(p)] = glm::dvec3(xyz[0], xyz[1], xyz[2]);
        mesh.scalars[size_t(p)] = float(array->GetComponent(p, 0));
    }
    vtkNew<vtkIdList> ids;
    std::vector<uint32_t> cell;
    for (vtkIdType c = 0; c < grid->GetNumberOfCells(); ++c) {
        const int type = grid->GetCellType(c);
        grid->GetCellPoints(c, ids);
        cell.clear();
        for (vtkIdType i = 0; i < ids->GetNumberOfIds(); ++i) {
            const vtkIdType id = ids->GetId(i);
            if (id < 0 || id >= pointCount) fail(file, "cell " + std::to_string(c) + " refers to a missing point");
            cell.push_back(uint32_t(id));
        }
        const auto expect = [&](size_t n, const char *name) {
            if (cell.size() != n)
                fail(file, "cell " + std::to_string(c) + " (" + name + ") has " + std::to_string(cell.size()) +
                               " points, not " + std::to_string(n));
        };
        switch (type) {
        case VTK_TETRA:
            expect(4, "tetrahedron");
            mesh.cells.push_back({cell[0], cell[1], cell[2], cell[3]});
            break;
        case VTK_HEXAHEDRON:
            expect(8, "hexahedron");
            splitCell(cell, kHexQuads, {}, mesh);
            break;
        case VTK_VOXEL:
            expect(8, "voxel");
            std::swap(cell[2], cell[3]);  // voxel order to hexahedron order
            std::swap(cell[6], cell[7]);
            splitCell(cell, kHexQuads, {}, mesh);
            break;
        case VTK_WEDGE:
            expect(6, "wedge");
            splitCell(cell, kWedgeQuads, kWedgeTriangles, mesh);
            break;
        default:
            fail(file, "cell " + std::to_string(c) + " has VTK type " + std::to_string(type) +
                           "; only tetrahedra, hexahedra, voxels and wedges are supported");
        }
    }
    mesh.validate();
    return mesh;
}

std::string lowerExtension(const fs::path &file) {
    std::string extension = file.extension().string();
    for (char &c : extension) c = char(std::tolower(static_cast<unsigned char>(c)));
    return extension;
}

void kuhnSplit(glm::ivec3 n, TetraMesh &mesh) {
    const auto index = [&](int i, int j, int k) { return uint32_t((size_t(k) * (n.y + 1) + j) * (n.x + 1) + i); };
    // The six paths from corner 000 to 111 along the axes; all share the main diagonal, and
    // neighbouring cubes cut their shared face along the same diagonal.
    static const int order[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
    for (int k = 0; k < n.z; ++k)
        for (int j = 0; j < n.y; ++j)
            for (int i = 0; i < n.x; ++i)
                for (const auto &path : order) {
                    glm::ivec3 corner(i, j, k);
                    std::array<uint32_t, 4> tet{};
                    tet[0] = index(corner.x, corner.y, corner.z);
                    for (int step = 0; step < 3; ++step) {
                        corner[path[step]] += 1;
                        tet[size_t(step) + 1] = index(corner.x, corner.y, corner.z);
                    }
                    mesh.cells.push_back(tet);
                }
}

TetraMesh tensorMesh(glm::ivec3 n, const std::array<std::vector<double>, 3> &axes,
                     const std::function<double(glm::dvec3)> &field, std::string source) {
    if (n.x < 1 || n.y < 1 || n.z < 1) throw InputError(source + ": every axis needs at least one cell");
    TetraMesh mesh;
    mesh.source = std::move(source);
    for (int k = 0; k <= n.z; ++k)
        for (int j = 0; j <= n.y; ++j)
            for (int i = 0; i <= n.x; ++i) {
                const glm::dvec3 p(axes[0][size_t(i)], axes[1][size_t(j)], axes[2][size_t(k)]);
                mesh.points.push_back(p);
                mesh.scalars.push_back(float(field(p)));
            }
    kuhnSplit(n, mesh);
    mesh.validate();
    return mesh;
}

}  // namespace

double TetraMesh::cellVolume(size_t cell) const {
    const auto &c = cells[cell];
    return std::abs(signedSixVolume(points[c[0]], points[c[1]], points[c[2]], points[c[3]])) / 6.0;
}

double TetraMesh::totalVolume() const {
    double total = 0.0;
    for (size_t c = 0; c < cells.size(); ++c) total += cellVolume(c);
    return total;
}

std::array<glm::dvec3, 2> TetraMesh::bounds() const {
    glm::dvec3 lo(std::numeric_limits<double>::infinity()), hi(-std::numeric_limits<double>::infinity());
    for (const auto &p : points) {
        lo = glm::min(lo, p);
        hi = glm::max(hi, p);
    }
    return {lo, hi};
}

void TetraMesh::validate() const {
    const std::string name = source.empty() ? std::string("mesh") : source;
    if (cells.empty()) throw InputError(name + ": the mesh has no cells");
    if (scalars.size() != points.size())
        throw InputError(name + ": " + std::to_string(scalars.size()) + " scalars for " +
                         std::to_string(points.size()) + " points");
    for (size_t p = 0; p < points.size(); ++p)
        if (!std::isfinite(points[p].x) || !std::isfinite(points[p].y) || !std::isfinite(points[p].z) ||
            !std::isfinite(scalars[p]))
            throw InputError(name + ": point " + std::to_string(p) + " has a non-finite coordinate or scalar");
    for (size_t c = 0; c < cells.size(); ++c)
        for (uint32_t id : cells[c])
            if (id >= points.size())
                throw InputError(name + ": cell " + std::to_string(c) + " refers to point " + std::to_string(id) +
                                 " of " + std::to_string(points.size()));
    const double volume = totalVolume();
    if (!(volume > 0.0) || !std::isfinite(volume))
        throw InputError(name + ": the mesh is degenerate (total cell volume " + std::to_string(volume) + ")");
}

TetraMesh readTetraMesh(const fs::path &file, const std::string &scalarName) {
    std::error_code error;
    if (!fs::is_regular_file(file, error)) fail(file, "no such file");
    const std::string extension = lowerExtension(file);
    VtkMessages messages;
    if (extension == ".vtu") {
        vtkNew<vtkXMLUnstructuredGridReader> reader;
        messages.watchXml(reader);
        reader->SetFileName(file.string().c_str());
        reader->Update();
        if (messages.sawError() || reader->GetErrorCode() != 0)
            fail(file, "vtkXMLUnstructuredGridReader failed: " + messages.first());
        return fromGrid(file, reader->GetOutput(), scalarName);
    }
    if (extension == ".vtk") {
        vtkNew<vtkUnstructuredGridReader> reader;
        messages.watch(reader);
        reader->SetFileName(file.string().c_str());
        reader->ReadAllScalarsOn();
        reader->Update();
        if (messages.sawError() || reader->GetErrorCode() != 0)
            fail(file, "vtkUnstructuredGridReader failed: " + messages.first());
        if (!reader->IsFileUnstructuredGrid()) fail(file, "not a legacy VTK unstructured grid");
        return fromGrid(file, reader->GetOutput(), scalarName);
    }
    fail(file, "unknown mesh extension '" + extension + "' (expected .vtu or .vtk)");
}

void writeTetraMesh(const TetraMesh &mesh, const fs::path &file, const std::string &scalarName) {
    vtkNew<vtkPoints> points;
    points->SetDataTypeToDouble();
    for (const auto &p : mesh.points) points->InsertNextPoint(p.x, p.y, p.z);
    vtkNew<vtkUnstructuredGrid> grid;
    grid->SetPoints(points);
    grid->Allocate(vtkIdType(mesh.cells.size()));
    for (const auto &c : mesh.cells) {
        const vtkIdType ids[4] = {c[0], c[1], c[2], c[3]};
        grid->InsertNextCell(VTK_TETRA, 4, ids);
    }
    vtkNew<vtkFloatArray> scalars;
    scalars->SetName(scalarName.c_str());
    for (float s : mesh.scalars) scalars->InsertNextValue(s);
    grid->GetPointData()->SetScalars(scalars);
    const std::string extension = lowerExtension(file);
    int ok = 0;
    if (extension == ".vtu") {
        vtkNew<vtkXMLUnstructuredGridWriter> writer;
        writer->SetFileName(file.string().c_str());
        writer->SetInputData(grid);
        writer->SetDataModeToBinary();
        writer->SetCompressorTypeToNone();
        ok = writer->Write();
    } else if (extension == ".vtk") {
        vtkNew<vtkUnstructuredGridWriter> writer;
        writer->SetFileName(file.string().c_str());
        writer->SetInputData(grid);
        writer->SetFileTypeToBinary();
        ok = writer->Write();
    } else {
        fail(file, "unknown mesh extension '" + extension + "' (expected .vtu or .vtk)");
    }
    if (!ok) fail(file, "could not write the mesh");
}

TetraMesh makeBoxMesh(glm::ivec3 n, glm::dvec3 lo, glm::dvec3 hi, const std::function<double(glm::dvec3)> &field) {
    std::array<std::vector<double>, 3> axes;
    for (int a = 0; a < 3; ++a)
        for (int i = 0; i <= std::max(n[a], 0); ++i) axes[size_t(a)].push_back(lo[a] + (hi[a] - lo[a]) * i / n[a]);
    return tensorMesh(n, axes, field, "box mesh");
}

TetraMesh makeGradedMesh(glm::ivec3 n, glm::dvec3 lo, glm::dvec3 hi, double volumeRatio,
                         const std::function<double(glm::dvec3)> &field) {
    if (!(volumeRatio >= 1.0)) throw InputError("graded mesh: the volume ratio must be at least 1");
    std::array<std::vector<double>, 3> axes;
    // Each axis contributes the cube root of the ratio between its first and last cell.
    const double axisRatio = std::cbrt(volumeRatio);
    for (int a = 0; a < 3; ++a) {
        const int cells = std::max(n[a], 0);
        const double growth = cells > 1 ? std::pow(axisRatio, 1.0 / (cells - 1)) : 1.0;
        std::vector<double> widths;
        double sum = 0.0;
        for (int i = 0; i < cells; ++i) {
            widths.push_back(std::pow(growth, i));
            sum += widths.back();
        }
        double x = lo[a];
        axes[size_t(a)].push_back(x);
        for (int i = 0; i < cells; ++i) {
            x += (hi[a] - lo[a]) * widths[size_t(i)] / sum;
            axes[size_t(a)].push_back(i + 1 == cells ? hi[a] : x);
        }
    }
    return tensorMesh(n, axes, field, "graded mesh");
}

}  // namespace tierflow
