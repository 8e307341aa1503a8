#pragma once
// `tierflow render` under mpirun (README "Running under MPI"): every rank loads the scene and
// renders its share (host/mpi/mpi_render.h); rank 0 writes the image and --stats. Built only
// with TIERFLOW_MPI=ON; without an MPI launcher `tierflow render` never comes here.

#include <filesystem>
#include <string>
#include <vector>

namespace tierflow::cli {

struct RankedRenderOptions {
    std::filesystem::path scene, output, stats;
    std::string device;
    std::vector<std::string> sets;
    bool noCostLimit = false;
    std::string executor;
    /// Options of a one-process render that ranks do not support (named in the refusal).
    std::vector<std::string> unsupported;
};

/// Collective over MPI_COMM_WORLD (it initialises and finalises MPI). Returns the exit status;
/// a failure anywhere is one error line from rank 0 (thrown there) and a quiet non-zero exit
/// elsewhere.
int renderOverRanks(const RankedRenderOptions &options);

}  // namespace tierflow::cli
