// Mesh files through VTK's unstructured-grid readers and writers; see mesh_io.h.

#include "host/io/mesh_io.h"

#include "host/core/host_memory.h"

#include <new>

#include "host/core/input_error.h"
#include "host/io/mesh_header_check.h"
#include "host/io/vtk_messages.h"
#include "host/io/vtk_xml_check.h"

#include <vtkCellArray.h>
#include <vtkCellType.h>
#include <vtkDataArray.h>
#include <vtkErrorCode.h>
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
#include <vtkXMLDataElement.h>
#include <vtkXMLDataParser.h>

#include <algorithm>
#include <cctype>
#include <limits>
#include <string>

namespace tierflow {

namespace fs = std::filesystem;

namespace {

[[noreturn]] void fail(const fs::path &file, const std::string &what) { throw InputError(file.string() + ": " + what); }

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

}  // namespace

std::vector<fs::path> readPvtuPieces(const fs::path &file) {
    std::error_code error;
    if (!fs::is_regular_file(file, error)) fail(file, "no such file");
    VtkMessages messages(VtkMessages::Warnings::PromoteErrorText);
    vtkNew<vtkXMLDataParser> parser;
    parser->SetFileName(file.string().c_str());
    if (!parser->Parse() || messages.sawError()) fail(file, "not a readable XML file: " + messages.first());
    vtkXMLDataElement *root = parser->GetRootElement();
    vtkXMLDataElement *grid = root ? root->FindNestedElementWithName("PUnstructuredGrid") : nullptr;
    if (!root || std::string(root->GetName()) != "VTKFile" || !grid)
        fail(file, "not a partitioned unstructured grid (no VTKFile with a PUnstructuredGrid)");
    std::vector<fs::path> pieces;
    for (int i = 0; i < grid->GetNumberOfNestedElements(); ++i) {
        vtkXMLDataElement *piece = grid->GetNestedElement(i);
        if (std::string(piece->GetName()) != "Piece") continue;
        const char *source = piece->GetAttribute("Source");
        if (!source || !*source) fail(file, "Piece " + std::to_string(pieces.size()) + " has no Source");
        const fs::path path = fs::path(source).is_absolute() ? fs::path(source) : file.parent_path() / source;
        pieces.push_back(path.lexically_normal());
    }
    if (pieces.empty()) fail(file, "names no Piece");
    return pieces;
}

TetraMesh concatenateMeshes(const std::vector<TetraMesh> &pieces, std::string source) {
    TetraMesh mesh;
    mesh.source = std::move(source);
    for (const TetraMesh &piece : pieces) {
        if (mesh.points.size() + piece.points.size() > std::numeric_limits<uint32_t>::max())
            throw InputError(mesh.source + ": the pieces hold more than 2^32 - 1 points together");
        const auto offset = uint32_t(mesh.points.size());
        mesh.points.insert(mesh.points.end(), piece.points.begin(), piece.points.end());
        mesh.scalars.insert(mesh.scalars.end(), piece.scalars.begin(), piece.scalars.end());
        for (const auto &cell : piece.cells)
            mesh.cells.push_back({cell[0] + offset, cell[1] + offset, cell[2] + offset, cell[3] + offset});
    }
    return mesh;
}

TetraMesh readTetraMesh(const fs::path &file, const std::string &scalarName) {
    std::error_code error;
    if (!fs::is_regular_file(file, error)) fail(file, "no such file");
    const std::string extension = lowerExtension(file);
    if (extension == ".pvtu") {
        // The pieces in the .pvtu's order, so a cell's index is the same whether one process
        // reads them all or each MPI rank its own (host/mpi/).
        std::vector<TetraMesh> pieces;
        for (const fs::path &piece : readPvtuPieces(file)) pieces.push_back(readTetraMesh(piece, scalarName));
        return concatenateMeshes(pieces, file.string());
    }
    // The legacy reader reports short or malformed data ("Error reading ascii data") as a
    // warning and returns a partial grid: such warnings count as errors.
    VtkMessages messages(VtkMessages::Warnings::PromoteErrorText);
    // Either reader, once its file was checked and its messages watched: read, and any error is ours.
    const auto run = [&](auto &reader) {
        reader->SetFileName(file.string().c_str());
        try {
            reader->Update();
        } catch (const std::bad_alloc &) {
            // VTK sizes some arrays from values inside the data (a cell array's last offset).
            fail(file, std::string(reader->GetClassName()) + " could not allocate what the file's data asks for "
                       "(an array size or offset larger than the file holds or than the " +
                       std::to_string(availableHostBytes() >> 20) + " MiB of host memory available allow)");
        }
        if (messages.sawError() || reader->GetErrorCode() != 0)
            fail(file, std::string(reader->GetClassName()) + " failed: " + messages.first());
    };
    if (extension == ".vtu") {
        checkXmlAppendedData(file);
        vtkNew<vtkXMLUnstructuredGridReader> reader;
        messages.watchXml(reader);
        run(reader);
        return fromGrid(file, reader->GetOutput(), scalarName);
    }
    if (extension == ".vtk") {
        mesh_detail::checkLegacyUnstructuredGrid(file);
        vtkNew<vtkUnstructuredGridReader> reader;
        messages.watch(reader);
        reader->ReadAllScalarsOn();
        run(reader);
        if (!reader->IsFileUnstructuredGrid()) fail(file, "not a legacy VTK unstructured grid");
        return fromGrid(file, reader->GetOutput(), scalarName);
    }
    fail(file, "unknown mesh extension '" + extension + "' (expected .vtu, .pvtu or .vtk)");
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
    // Write() returns 1 even when the disk filled up (issue 14): the error code and the writer's
    // error events are what say so.
    VtkMessages messages;
    const auto finish = [&](auto *writer) {
        messages.watch(writer);
        writer->SetInputData(grid);
        const int ok = writer->Write();
        if (!ok || writer->GetErrorCode() != 0 || messages.sawError())
            fail(file, "could not write the mesh: " +
                           (messages.sawError() ? messages.first()
                                                : std::string(vtkErrorCode::GetStringFromErrorCode(writer->GetErrorCode()))));
    };
    if (extension == ".vtu") {
        vtkNew<vtkXMLUnstructuredGridWriter> writer;
        writer->SetFileName(file.string().c_str());
        writer->SetDataModeToBinary();
        writer->SetCompressorTypeToNone();
        finish(writer.Get());
    } else if (extension == ".vtk") {
        vtkNew<vtkUnstructuredGridWriter> writer;
        writer->SetFileName(file.string().c_str());
        writer->SetFileTypeToBinary();
        finish(writer.Get());
    } else {
        fail(file, "unknown mesh extension '" + extension + "' (expected .vtu or .vtk)");
    }
}

}  // namespace tierflow
