// libFuzzer target for VTK XML unstructured grids (.vtu), read by readTetraMesh: the whole file
// is the input.
//
//   ./fuzz_mesh_vtu -max_total_time=60 -rss_limit_mb=2048 -max_len=65536 corpus/

#include "tools/fuzz/fuzz_mesh.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    return tierflow::fuzz::fuzzMeshFile("input.vtu", data, size);
}
