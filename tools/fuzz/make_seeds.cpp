// Writes the binary seeds of tests/fuzz/corpus/ with the project's own writers (and VTK's, for
// the variants they do not write: compressed, ASCII), so that the corpus can be regenerated when
// a format changes: `build-fuzz/tools/fuzz_make_seeds tests/fuzz/corpus`. Every seed is a valid
// file of a few hundred bytes; the text seeds (scenes, transfer functions, tuning tables) are
// copies of data/ made by tests/fuzz/make_corpus.sh, which runs this too.

#include "host/core/tetra_mesh.h"
#include "host/core/volume.h"
#include "host/io/channel_png.h"
#include "host/io/mesh_io.h"
#include "host/io/npy.h"
#include "host/io/volume_io.h"

#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkUnstructuredGrid.h>
#include <vtkUnstructuredGridWriter.h>
#include <vtkXMLImageDataReader.h>
#include <vtkXMLImageDataWriter.h>
#include <vtkXMLUnstructuredGridReader.h>
#include <vtkXMLUnstructuredGridWriter.h>
#include <zlib.h>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace tierflow;

namespace {

std::string readAll(const fs::path &file) {
    std::ifstream in(file, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void writeAll(const fs::path &file, const std::string &bytes) {
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), std::streamsize(bytes.size()));
    if (!out) throw std::runtime_error(file.string() + ": cannot write");
}

/// fuzz_volume_headers's input: a format-selector byte (its `extensions` order), then the file.
void writeSelected(const fs::path &file, uint8_t selector, const std::string &bytes) {
    writeAll(file, std::string(1, char(selector)) + bytes);
}

void writeGzip(const fs::path &file, const std::string &bytes) {
    gzFile stream = gzopen(file.c_str(), "wb9");
    if (stream == nullptr || gzwrite(stream, bytes.data(), unsigned(bytes.size())) != int(bytes.size()) ||
        gzclose(stream) != Z_OK)
        throw std::runtime_error(file.string() + ": cannot write gzip");
}

/// A NIfTI-1 single file (.nii): the 348-byte header, 4 bytes of no extension, then the samples.
std::string nifti1(int nx, int ny, int nz, int16_t datatype, int16_t bitpix, const std::string &samples) {
    std::string header(352, '\0');
    const auto put = [&](size_t offset, const auto value) { std::memcpy(&header[offset], &value, sizeof(value)); };
    put(0, int32_t(348));
    const int16_t dim[8] = {3, int16_t(nx), int16_t(ny), int16_t(nz), 1, 1, 1, 1};
    std::memcpy(&header[40], dim, sizeof(dim));
    put(70, datatype);
    put(72, bitpix);
    const float pixdim[8] = {1.0f, 1.0f, 1.5f, 2.0f, 0, 0, 0, 0};
    std::memcpy(&header[76], pixdim, sizeof(pixdim));
    put(108, 352.0f);  // vox_offset
    put(112, 1.0f);    // scl_slope
    put(254, int16_t(1));  // sform_code
    const float srow[12] = {1, 0, 0, 0, 0, 1.5f, 0, 0, 0, 0, 2, 0};
    std::memcpy(&header[280], srow, sizeof(srow));
    std::memcpy(&header[344], "n+1\0", 4);
    return header + samples;
}

std::string iota(size_t count) {
    std::string bytes(count, '\0');
    for (size_t i = 0; i < count; ++i) bytes[i] = char(i * 37 % 251);
    return bytes;
}

void volumeSeeds(const fs::path &root) {
    const fs::path vti = root / "fuzz_vti", nifti = root / "fuzz_nifti", headers = root / "fuzz_volume_headers";
    for (const auto &folder : {vti, nifti, headers}) fs::create_directories(folder);

    Volume small = sphereVolume({4, 3, 2}, glm::dvec3(1.0, 1.0, 2.0), glm::dvec3(0.0), glm::dvec3(1.5, 1.0, 0.5), 1.2, 200.0f, 10.0f);
    Volume lobb = marschnerLobb(5);
    writeVti(small, vti / "uint8-4x3x2.vti");
    writeVti(lobb, vti / "float-5x5x5.vti");
    // The same image zlib-compressed and as ASCII inline data: the paths writeVti does not take.
    vtkNew<vtkXMLImageDataReader> reader;
    reader->SetFileName((vti / "uint8-4x3x2.vti").c_str());
    reader->Update();
    for (const bool compressed : {true, false}) {
        vtkNew<vtkXMLImageDataWriter> writer;
        writer->SetInputData(reader->GetOutput());
        const fs::path file = vti / (compressed ? "uint8-zlib.vti" : "uint8-ascii.vti");
        writer->SetFileName(file.c_str());
        if (compressed) {
            writer->SetCompressorTypeToZLib();
            writer->SetDataModeToAppended();
            writer->EncodeAppendedDataOff();
            writer->SetBlockSize(16);  // several blocks, so the block-header checks see more than one
        } else {
            writer->SetCompressorTypeToNone();
            writer->SetDataModeToAscii();
        }
        if (writer->Write() != 1) throw std::runtime_error(file.string() + ": cannot write");
    }

    const std::string niiUint8 = nifti1(4, 3, 2, 2, 8, iota(24));
    std::string floats(3 * 3 * 2 * sizeof(float), '\0');
    for (size_t i = 0; i < 18; ++i) {
        const float value = float(i) * 0.25f - 1.0f;
        std::memcpy(&floats[i * sizeof(float)], &value, sizeof(float));
    }
    const std::string niiFloat = nifti1(3, 3, 2, 16, 32, floats);
    writeAll(nifti / "uint8-4x3x2.nii", niiUint8);
    writeAll(nifti / "float-3x3x2.nii", niiFloat);
    writeGzip(nifti / "uint8-4x3x2.nii.gz", niiUint8);

    // fuzz_volume_headers: selectors 0 .nrrd, 1 .nhdr, 2 .mhd, 3 .den, 4 .vtk, 5 .nii.
    writeSelected(headers / "nrrd-raw.nrrd", 0,
                  "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 3 2\nspacings: 1 1 2\nencoding: raw\n\n" + iota(24));
    writeSelected(headers / "nrrd-ascii.nrrd", 0,
                  "NRRD0004\ntype: short\ndimension: 3\nspace: right-anterior-superior\nsizes: 2 2 2\nspace directions: (1,0,0) (0,1,0) (0,0,1)\n"
                  "space origin: (0,0,0)\nencoding: ascii\nendian: little\n\n1 2 3 4 5 6 7 -8\n");
    writeSelected(headers / "metaimage.mhd", 2,
                  "ObjectType = Image\nNDims = 3\nDimSize = 4 3 2\nElementSpacing = 1 1 2\nElementType = MET_UCHAR\n"
                  "ElementByteOrderMSB = False\nElementDataFile = LOCAL\n" + iota(24));
    const fs::path den = headers / "scratch.den";
    writeDen(small, den);
    writeSelected(headers / "volpack.den", 3, readAll(den));
    fs::remove(den);
    writeSelected(headers / "structured-points.vtk", 4,
                  "# vtk DataFile Version 3.0\nseed\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 2 2 2\n"
                  "SPACING 1 1 1\nORIGIN 0 0 0\nPOINT_DATA 8\nSCALARS values float 1\nLOOKUP_TABLE default\n"
                  "0 1 2 3 4 5 6 7\n");
    writeSelected(headers / "nifti1.nii", 5, niiUint8);
}

void meshSeeds(const fs::path &root) {
    const fs::path vtu = root / "fuzz_mesh_vtu", vtk = root / "fuzz_mesh_vtk";
    for (const auto &folder : {vtu, vtk}) fs::create_directories(folder);
    const auto field = [](glm::dvec3 p) { return p.x + 2.0 * p.y - p.z; };
    const TetraMesh cube = makeBoxMesh({1, 1, 1}, glm::dvec3(0.0), glm::dvec3(1.0), field);
    const TetraMesh slab = makeBoxMesh({2, 1, 1}, glm::dvec3(0.0), glm::dvec3(2.0, 1.0, 1.0), field);
    writeTetraMesh(cube, vtu / "cube-6-tetra.vtu");
    writeTetraMesh(slab, vtu / "slab-12-tetra.vtu");
    writeTetraMesh(cube, vtk / "cube-6-tetra-binary.vtk");
    // ASCII legacy and zlib-compressed XML: the writers' other modes.
    vtkNew<vtkXMLUnstructuredGridReader> reader;
    reader->SetFileName((vtu / "cube-6-tetra.vtu").c_str());
    reader->Update();
    vtkNew<vtkXMLUnstructuredGridWriter> compressed;
    compressed->SetInputData(reader->GetOutput());
    compressed->SetFileName((vtu / "cube-6-tetra-zlib.vtu").c_str());
    compressed->SetCompressorTypeToZLib();
    compressed->SetDataModeToAppended();
    compressed->EncodeAppendedDataOff();
    vtkNew<vtkUnstructuredGridWriter> ascii;
    ascii->SetInputData(reader->GetOutput());
    ascii->SetFileName((vtk / "cube-6-tetra-ascii.vtk").c_str());
    ascii->SetFileTypeToASCII();
    if (compressed->Write() != 1 || ascii->Write() != 1) throw std::runtime_error("cannot write the mesh variants");
    // A hexahedron and a wedge, which readTetraMesh splits into tetrahedra.
    writeAll(vtk / "hexahedron-wedge-ascii.vtk",
             "# vtk DataFile Version 3.0\nseed\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 10 float\n"
             "0 0 0 1 0 0 1 1 0 0 1 0 0 0 1 1 0 1 1 1 1 0 1 1 2 0 0 2 1 0\n"
             "CELLS 2 16\n8 0 1 2 3 4 5 6 7\n6 1 8 2 5 9 6\nCELL_TYPES 2\n12\n13\n"
             "POINT_DATA 10\nSCALARS scalar float 1\nLOOKUP_TABLE default\n0 1 2 3 4 5 6 7 8 9\n");
}

void npySeeds(const fs::path &root) {
    const fs::path npy = root / "fuzz_npy";
    fs::create_directories(npy);
    writeNpy(npy / "float32-3x4.npy", {3, 4}, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11}, NpyType::Float32);
    writeNpy(npy / "float64-2x2x2.npy", {2, 2, 2}, {0.5, -1, 2, 1e-3, 4, 5, 6, 7}, NpyType::Float64);
    writeNpy(npy / "float64-scalar.npy", {}, {3.25}, NpyType::Float64);
    // Big-endian, format 2.0: what writeNpy never writes.
    std::string header = "{'descr': '>f4', 'fortran_order': False, 'shape': (2,), }";
    header.append((64 - (12 + header.size() + 1) % 64) % 64, ' ');  // magic, version, length: 12 bytes
    header += '\n';
    std::string bytes = std::string("\x93NUMPY\x02\x00", 8);
    const uint32_t length = uint32_t(header.size());
    bytes.append(reinterpret_cast<const char *>(&length), 4);
    bytes += header;
    bytes += std::string("\x3f\x80\x00\x00\xc0\x00\x00\x00", 8);  // 1.0f, -2.0f big-endian
    writeAll(npy / "float32-big-endian-v2.npy", bytes);
}

void pngSeeds(const fs::path &root) {
    const fs::path png = root / "fuzz_png";
    fs::create_directories(png);
    const auto ramp = [](int width, int height, double phase) {
        std::vector<double> plane(size_t(width) * size_t(height));
        for (size_t i = 0; i < plane.size(); ++i) plane[i] = double((i * 7 + size_t(phase * 10)) % 16) / 15.0;
        return plane;
    };
    ChannelPng gray{5, 4, 1, 8, {ramp(5, 4, 0.0)}};
    ChannelPng rgb16{3, 2, 3, 16, {ramp(3, 2, 0.0), ramp(3, 2, 0.3), ramp(3, 2, 0.6)}};
    ChannelPng gray16{2, 3, 1, 16, {ramp(2, 3, 0.5)}};
    writeChannelPng(gray, png / "gray8-5x4.png");
    writeChannelPng(rgb16, png / "rgb16-3x2.png");
    writeChannelPng(gray16, png / "gray16-2x3.png");
}

}  // namespace

int main(int argc, char **argv) {
    if (argc != 2) {
        std::cerr << "usage: fuzz_make_seeds CORPUS_DIR\n";
        return 2;
    }
    try {
        const fs::path root = argv[1];
        volumeSeeds(root);
        meshSeeds(root);
        npySeeds(root);
        pngSeeds(root);
    } catch (const std::exception &problem) {
        std::cerr << "fuzz_make_seeds: " << problem.what() << "\n";
        return 1;
    }
    return 0;
}
