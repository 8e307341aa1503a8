#pragma once
// MPI ranks as tier one's outer level (README "Running under MPI"): the rank layer that
// `tierflow render` uses under mpirun. Each rank runs its own Executor over its own devices; a
// splittable piece of work is first split over ranks by the dispatcher's cost model
// (dispatcher/load_balance.h, the same water filling as over devices) from every rank's rate and
// fixed cost, gathered with MPI_Allgather, then over each rank's devices as in one process.
// Failures: a phase that can fail on some ranks (reading a piece, rendering) ends with an
// MPI_Allreduce of a status flag, so every rank learns of a failure anywhere and stops; the
// failed ranks' messages are gathered to rank 0, which reports them as one line. No rank waits
// on a collective that a failed rank will never reach, so nothing hangs.
// The dispatcher knows nothing of MPI; this wing is built only with TIERFLOW_MPI=ON.

#include <array>
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "dispatcher/load_balance.h"
#include "host/core/image.h"

namespace tierflow {

/// Whether this process was started by an MPI launcher (mpirun, mpiexec, srun): the variables
/// it sets. Without one tierflow never calls MPI_Init, so a plain run is exactly as before.
bool launchedUnderMpi();

/// Thrown on every rank when a phase failed on some rank. what() names the failed ranks and
/// their errors on rank 0; on the other ranks it says only that rank 0 reports it.
class RankFailure : public std::runtime_error {
  public:
    RankFailure(const std::string &message, bool reportedHere)
        : std::runtime_error(message), reportedHere_(reportedHere) {}
    /// True on rank 0, which prints the message; the others stay quiet.
    bool reportedHere() const { return reportedHere_; }

  private:
    bool reportedHere_;
};

/// One process's membership of MPI_COMM_WORLD: MPI_Init on construction, MPI_Finalize on
/// destruction (also while a RankFailure unwinds, so mpirun sees every rank finish cleanly).
/// One per process; not thread-safe (MPI is initialised with MPI_THREAD_SINGLE semantics).
class Ranks {
  public:
    Ranks();
    ~Ranks();
    Ranks(const Ranks &) = delete;
    Ranks &operator=(const Ranks &) = delete;

    int rank() const { return rank_; }
    int size() const { return size_; }
    bool root() const { return rank_ == 0; }
    /// Wall time spent inside this object's MPI calls so far (waiting on other ranks included).
    double mpiSeconds() const { return mpiSeconds_; }

    /// Runs `work`, then agrees over all ranks whether it failed anywhere (MPI_Allreduce of a
    /// flag). If it did, every rank throws RankFailure; rank 0's message is
    /// "<phase> failed on rank R: <error>" per distinct error ("on ranks R1, R2: " where several
    /// ranks failed alike), joined by "; ".
    void phase(const std::string &name, const std::function<void()> &work);

    /// Tier one over ranks: `mine` (this rank's rate in cost units per second over all its
    /// devices, and its fixed cost) is gathered from every rank and `cost` split by balanceSplit;
    /// the shares, one per rank, are the same on every rank.
    Split split(double cost, const DeviceEstimate &mine);

    /// The nearest-wins reduction of PBVR's subpixel z-buffers onto rank 0: per entry the
    /// smallest 64-bit (depth bits << 32 | colour) key, by a custom MPI_Op (MPI has no MIN for
    /// uint64 keys of this meaning on every implementation, and the rule must be PBVR's own).
    /// `keys` must have the same length on every rank; only rank 0's holds the result.
    void reduceNearest(std::vector<uint64_t> &keys);

    /// Gathers rows [rowBegin[r], rowEnd[r]) of rank r's `image` into rank 0's `image` (all
    /// ranks' images width x height; the ranges disjoint). Only rank 0's image is complete.
    void gatherRows(RgbaImage &image, const std::vector<int> &rowBegin, const std::vector<int> &rowEnd);

    /// Gathers the pixels of rank r's `image` whose `pixelPart` is r into rank 0's `image` (all
    /// ranks' images and `pixelPart` the same size; pixelPart the same on every rank): each rank
    /// sends only its own pixels, in index order (one MPI_Gatherv). Only rank 0's image is complete.
    void gatherPixels(RgbaImage &image, const std::vector<uint16_t> &pixelPart);
    /// The sum of `value` over the ranks before this one (MPI_Exscan; 0 on rank 0).
    uint64_t sumBefore(uint64_t value);
    /// sum(values) over all ranks' values in rank order, added one after another exactly as one
    /// process adds the concatenated values (a chain of MPI_Send / MPI_Recv, then MPI_Bcast), so
    /// the floating-point result is the same bits; on every rank.
    double sumInRankOrder(const std::vector<double> &values);
    /// (min lo, max hi) over the ranks, on every rank.
    std::array<double, 2> range(std::array<double, 2> local);
    /// Halo exchange of a field of bands of rows, one band per rank in rank order: `field` holds
    /// this rank's rows, with one halo row first when `haloAbove` (rank - 1's last row) and one
    /// last when `haloBelow` (rank + 1's first row), each `rowLength` values. Two MPI_Sendrecv.
    void exchangeHalos(std::vector<double> &field, size_t rowLength, bool haloAbove, bool haloBelow);
    /// The ranks' `mine` concatenated in rank order on rank 0 (MPI_Gatherv); empty elsewhere.
    std::vector<double> gatherInOrder(const std::vector<double> &mine);
    /// Every rank's value, on every rank (MPI_Allgather): for --stats.
    std::vector<double> allGather(double value);
    /// Sum over ranks, on every rank.
    double sum(double value);

  private:
    int rank_ = 0, size_ = 1;
    double mpiSeconds_ = 0.0;
    class Timer;
};

/// Contiguous ranges of `costs` (one entry per item, e.g. per cell) cut where the running sum
/// crosses the cumulative `shares`: part r is [bounds[r], bounds[r + 1]). A share of 0 gets an
/// empty range; the parts cover every item once, in order.
std::vector<size_t> cutByShares(const std::vector<double> &costs, const std::vector<double> &shares);

}  // namespace tierflow
