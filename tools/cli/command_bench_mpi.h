#pragma once
// `tierflow bench --suite multidevice` under mpirun (README "Running under MPI"): the scene
// rendered frame after frame over the ranks (host/mpi/mpi_render.h), each rank on its own
// devices; rank 0 prints and writes the report: per rank its devices, share, time, kernel time
// and time in MPI, and the frames row. Built only with TIERFLOW_MPI=ON; without an MPI launcher
// `tierflow bench` never comes here.

#include <filesystem>
#include <string>

namespace tierflow::cli {

struct RankedBenchOptions {
    std::string suites;  ///< as --suite: only "multidevice" runs over ranks
    bool quick = false;
    std::filesystem::path out, data, scene;
    std::string device;
};

/// Collective over MPI_COMM_WORLD (it initialises and finalises MPI). Returns the exit status; a
/// failure anywhere is one error line from rank 0 (thrown there) and a quiet non-zero exit elsewhere.
int benchOverRanks(const RankedBenchOptions &options);

}  // namespace tierflow::cli
