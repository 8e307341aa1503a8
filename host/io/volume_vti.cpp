// VTK XML image data (.vti)
//
// XML is left to VTK, but the extent is read first (UpdateInformation allocates nothing) and
// checked before the samples are. A file must hold at least one byte per voxel, or 1/1032 of
// one when compressed (zlib's largest ratio), which stops tiny files claiming huge extents.

#include "host/io/volume_format_support.h"
#include "host/io/vtk_xml_check.h"
#include "host/io/volume_io.h"

#include <vtkDataArray.h>
#include <vtkImageData.h>
#include <vtkInformation.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkSmartPointer.h>
#include <vtkStreamingDemandDrivenPipeline.h>
#include <vtkXMLImageDataReader.h>
#include <vtkXMLImageDataWriter.h>

#include <algorithm>
#include <cmath>

namespace tierflow::volume_format {

namespace {

/// The stored type if every value survives a round trip through it, else float32.
ScalarType exactStorageType(const Volume &volume) {
    const auto fits = [&](double lowest, double highest) {
        return std::all_of(volume.values.begin(), volume.values.end(), [&](float value) {
            return value >= lowest && value <= highest && value == std::trunc(value);  // false for NaN
        });
    };
    switch (volume.storedType) {
    case ScalarType::UInt8: return fits(0, 255) ? ScalarType::UInt8 : ScalarType::Float32;
    case ScalarType::Int8: return fits(-128, 127) ? ScalarType::Int8 : ScalarType::Float32;
    case ScalarType::UInt16: return fits(0, 65535) ? ScalarType::UInt16 : ScalarType::Float32;
    case ScalarType::Int16: return fits(-32768, 32767) ? ScalarType::Int16 : ScalarType::Float32;
    case ScalarType::UInt32: return fits(0, 4294967295.0) ? ScalarType::UInt32 : ScalarType::Float32;
    case ScalarType::Int32: return fits(-2147483648.0, 2147483647.0) ? ScalarType::Int32 : ScalarType::Float32;
    case ScalarType::Float32:
    case ScalarType::Float64: return ScalarType::Float32;
    }
    return ScalarType::Float32;
}

}  // namespace

Volume readVti(const fs::path &file) {
    const uintmax_t fileSize = requireRegularFile(file);
    checkXmlAppendedData(file);
    VtkMessages messages;
    vtkNew<vtkXMLImageDataReader> reader;
    messages.watchXml(reader.Get());
    reader->SetFileName(file.c_str());
    reader->UpdateInformation();
    if (messages.sawError()) fail(file, "vtkXMLImageDataReader failed: " + messages.first());
    // Before the size check: a file without samples is small, and would be called truncated.
    if (reader->GetNumberOfPointArrays() == 0) fail(file, "no point data (the samples of a volume are point data)");
    int extent[6];
    reader->GetOutputInformation(0)->Get(vtkStreamingDemandDrivenPipeline::WHOLE_EXTENT(), extent);
    Grid grid;
    grid.dims = checkDims(file, {int64_t(extent[1]) - extent[0] + 1, int64_t(extent[3]) - extent[2] + 1,
                                 int64_t(extent[5]) - extent[4] + 1});
    const std::vector<unsigned char> start = readBytes(file, 0, size_t(std::min<uintmax_t>(fileSize, 4096)));
    const bool compressed = std::string_view(reinterpret_cast<const char *>(start.data()), start.size()).find("compressor=") !=
                            std::string_view::npos;
    const double smallestBytes = double(grid.voxels()) / (compressed ? 1032.0 : 1.0);
    if (double(fileSize) < smallestBytes)
        fail(file, "truncated: header says " + grid.shape() + " but the file has only " + std::to_string(fileSize) + " bytes");

    vtkImageData *image = runReader(file, reader.Get(), messages);
    vtkDataArray *scalars = pointScalars(image);
    if (scalars == nullptr) fail(file, "no point scalars in the file");
    const auto type = scalarTypeFromVtk(scalars->GetDataType());
    if (!type) fail(file, std::string("unsupported scalar type ") + scalars->GetDataTypeAsString());
    grid.type = *type;
    double spacing[3], origin[3];
    image->GetSpacing(spacing);
    image->GetOrigin(origin);
    // The extent may start anywhere; the first sample sits at origin + extent-start * spacing.
    for (int axis = 0; axis < 3; ++axis) {
        grid.spacing[axis] = spacing[axis];
        grid.origin[axis] = origin[axis] + extent[2 * axis] * spacing[axis];
    }
    checkSpacingAndOrigin(file, grid);
    Volume volume = emptyVolume(file, grid);
    copyFromImage(file, image, grid, ShapeCheck::Exact, volume);
    return volume;
}

}  // namespace tierflow::volume_format

namespace tierflow {

using namespace volume_format;

void writeVti(const Volume &volume, const fs::path &file) {
    checkWritable(volume, file);
    vtkNew<vtkImageData> image;
    image->SetDimensions(volume.dims[0], volume.dims[1], volume.dims[2]);
    image->SetSpacing(volume.spacing.x, volume.spacing.y, volume.spacing.z);
    image->SetOrigin(volume.origin.x, volume.origin.y, volume.origin.z);
    // Integer volumes keep their type (a uint8 file stays a quarter the size); others go as float32.
    const ScalarType type = exactStorageType(volume);
    vtkSmartPointer<vtkDataArray> scalars = vtkSmartPointer<vtkDataArray>::Take(vtkDataArray::CreateDataArray(vtkTypeFromScalar(type)));
    scalars->SetName("values");
    scalars->SetNumberOfComponents(1);
    scalars->SetNumberOfTuples(vtkIdType(volume.values.size()));
    for (size_t i = 0; i < volume.values.size(); ++i) scalars->SetTuple1(vtkIdType(i), double(volume.values[i]));
    image->GetPointData()->SetScalars(scalars);

    VtkMessages messages;
    vtkNew<vtkXMLImageDataWriter> writer;
    messages.watch(writer.Get());
    writer->SetInputData(image);
    writer->SetFileName(file.c_str());
    writer->SetDataModeToAppended();
    writer->EncodeAppendedDataOff();  // raw appended bytes: no base64 inflation
    if (writer->Write() != 1 || messages.sawError()) fail(file, "cannot write: " + messages.first());
}

}  // namespace tierflow
