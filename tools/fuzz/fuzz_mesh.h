#pragma once
// The mesh targets' one step: read a .vtu or legacy .vtk and check what the PBVR renderer relies
// on (one scalar per point, every index within the points) beyond what validate() promises.

#include "host/core/input_error.h"
#include "host/io/mesh_io.h"
#include "tools/fuzz/fuzz_support.h"

#include <cstddef>
#include <cstdint>
#include <string>

namespace tierflow::fuzz {

inline int fuzzMeshFile(const std::string &name, const uint8_t *data, size_t size) {
    try {
        const TetraMesh mesh = readTetraMesh(writeScratchFile(name, data, size));
        require(mesh.scalars.size() == mesh.points.size() && !mesh.cells.empty());
        for (const auto &cell : mesh.cells)
            for (const uint32_t index : cell) require(index < mesh.points.size());
    } catch (const InputError &problem) {
        refused(problem);  // the expected outcome for bad input
    }
    return 0;
}

}  // namespace tierflow::fuzz
