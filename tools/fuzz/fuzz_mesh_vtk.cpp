// libFuzzer target for legacy VTK unstructured grids (.vtk, ASCII or binary), read by
// readTetraMesh after host/io/mesh_header_check.cpp has checked the counts VTK would trust.
//
//   ./fuzz_mesh_vtk -max_total_time=60 -rss_limit_mb=2048 -max_len=65536 corpus/

#include "tools/fuzz/fuzz_mesh.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    return tierflow::fuzz::fuzzMeshFile("input.vtk", data, size);
}
