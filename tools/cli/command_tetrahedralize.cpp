// `tierflow tetrahedralize VOLUME -o MESH.vtu|MESH.vtk [--stride N] [--min-value V] [--max-cells C]`
// Turns a regular volume (any format `render` reads) into a tetrahedral mesh for PBVR: 6
// tetrahedra per voxel cube (host/core/volume_tetrahedralize.h), optionally every N-th sample and
// without the cubes whose corners all lie below V, or the C largest-valued cells' worth of cubes.
// The data scripts (data/make-head-meshes.sh) make the head grids of thesis tables 6.3/6.4 with it.

#include <cstdio>
#include <limits>
#include <memory>

#include "host/core/input_error.h"
#include "host/io/atomic_file.h"
#include "host/io/mesh_io.h"
#include "host/io/volume_io.h"
#include "host/core/volume_tetrahedralize.h"
#include "tools/cli/cli_common.h"

namespace tierflow::cli {

namespace {

namespace fs = std::filesystem;

struct TetrahedralizeCommandOptions {
    fs::path input, output;
    int stride = 1;
    double minValue = -std::numeric_limits<double>::infinity();
    long long maxCells = 0;
};

int tetrahedralize(const TetrahedralizeCommandOptions &options) {
    const std::string extension = lowercase(options.output.extension().string());
    if (extension != ".vtu" && extension != ".vtk")
        throw InputError(options.output.string() + ": the output must be a .vtu or legacy .vtk file");
    if (options.stride < 1) throw InputError("--stride: must be at least 1");
    if (options.maxCells < 0) throw InputError("--max-cells: must not be negative");
    refuseOutputsOverInputs({{"-o", options.output}}, {{"the input", options.input}});
    const Volume volume = readVolume(options.input);
    TetrahedralizeOptions settings;
    settings.stride = options.stride;
    settings.minValue = options.minValue;
    settings.maxCells = size_t(options.maxCells);
    const TetraMesh mesh = tetrahedralizeVolume(volume, settings);
    createParentFolder(options.output);
    // The temporary keeps the extension, which picks VTK's writer; a failure leaves no partial mesh.
    writeAtomically(options.output, "",
                    [&mesh](const fs::path &temporary) { writeTetraMesh(mesh, temporary, "density"); });
    std::printf("wrote %s: %zu tetrahedra, %zu points (from %s, %dx%dx%d, stride %d)\n", options.output.string().c_str(),
                mesh.cellCount(), mesh.points.size(), options.input.string().c_str(), volume.dims[0], volume.dims[1],
                volume.dims[2], options.stride);
    return 0;
}

}  // namespace

Command addTetrahedralizeCommand(CLI::App &app) {
    return addSubcommand<TetrahedralizeCommandOptions>(
        app, "tetrahedralize", "Split a regular volume into a tetrahedral mesh for PBVR",
        [](CLI::App &sub, TetrahedralizeCommandOptions &options) {
            sub.add_option("volume", options.input, "Input volume (.vti, .vtk, .nrrd, .mhd, .nii, .den)")->required();
            sub.add_option("-o,--output", options.output, "Output mesh (.vtu or legacy .vtk)")->required();
            sub.add_option("--stride", options.stride, "Take every N-th sample along each axis (default 1)");
            sub.add_option("--min-value", options.minValue, "Drop cubes whose eight corners are all below V");
            sub.add_option("--max-cells", options.maxCells,
                            "Keep at most C tetrahedra: the cubes of largest corner value (default 0: all)");
        },
        cli::tetrahedralize);
}

}  // namespace tierflow::cli
