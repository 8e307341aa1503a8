#include "host/mpi/mpi_ranks.h"

#include <mpi.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <limits>
#include <numeric>

namespace tierflow {

bool launchedUnderMpi() {
    // OpenMPI's mpirun, MPICH/Hydra (PMI), PMIx launchers and Slurm's srun set these.
    for (const char *name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "PMI_RANK"})
        if (std::getenv(name)) return true;
    return false;
}

/// Adds the wall time of one MPI call (or a few) to Ranks::mpiSeconds_.
class Ranks::Timer {
  public:
    explicit Timer(Ranks &ranks) : ranks_(ranks), start_(std::chrono::steady_clock::now()) {}
    ~Timer() { ranks_.mpiSeconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count(); }

  private:
    Ranks &ranks_;
    std::chrono::steady_clock::time_point start_;
};

namespace {

void check(int code, const char *call) {
    if (code == MPI_SUCCESS) return;
    char text[MPI_MAX_ERROR_STRING];
    int length = 0;
    MPI_Error_string(code, text, &length);
    throw std::runtime_error(std::string("mpi: ") + call + " failed: " + std::string(text, size_t(length)));
}

// The nearest-wins rule of PBVR's z-buffer (host/pbvr/pbvr.h): the smaller key wins.
void nearestWins(void *in, void *inout, int *count, MPI_Datatype *) {
    const auto *a = static_cast<const uint64_t *>(in);
    auto *b = static_cast<uint64_t *>(inout);
    for (int i = 0; i < *count; ++i) b[i] = std::min(a[i], b[i]);
}

}  // namespace

Ranks::Ranks() {
    int initialised = 0;
    MPI_Initialized(&initialised);
    if (initialised) throw std::logic_error("Ranks: MPI is initialised already (one Ranks per process)");
    // Funneled: the solvers run device bands in threads of their own, but only the thread
    // that made the Ranks calls MPI (host/mumford_shah/mumford_shah.cpp, BandHalos).
    int provided = MPI_THREAD_SINGLE;
    check(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
    if (provided < MPI_THREAD_FUNNELED) {
        MPI_Finalize();
        throw std::runtime_error("MPI: the library does not allow threads beside the one that calls it (MPI_THREAD_FUNNELED)");
    }
    // Errors come back as codes (turned into exceptions above) instead of aborting the job.
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
}

Ranks::~Ranks() { MPI_Finalize(); }

void Ranks::phase(const std::string &name, const std::function<void()> &work) {
    std::string error;
    try {
        work();
    } catch (const RankFailure &) {
        throw;  // every rank is unwinding already
    } catch (const std::exception &failure) {
        error = failure.what();
        if (error.empty()) error = "unknown error";
    } catch (...) {
        error = "unknown error";
    }
    Timer timer(*this);
    const int failedHere = error.empty() ? 0 : 1;
    int failedAnywhere = 0;
    check(MPI_Allreduce(&failedHere, &failedAnywhere, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD), "MPI_Allreduce");
    if (!failedAnywhere) return;
    // Every rank takes part in the gather of the errors (empty where nothing failed).
    const std::string &line = error;
    const int length = int(line.size());
    std::vector<int> lengths(root() ? static_cast<size_t>(size_) : 0), offsets(lengths.size());
    check(MPI_Gather(&length, 1, MPI_INT, lengths.data(), 1, MPI_INT, 0, MPI_COMM_WORLD), "MPI_Gather");
    std::string all;
    if (root()) {
        std::exclusive_scan(lengths.begin(), lengths.end(), offsets.begin(), 0);
        all.resize(size_t(offsets.back() + lengths.back()));
    }
    check(MPI_Gatherv(line.data(), length, MPI_CHAR, all.data(), lengths.data(), offsets.data(), MPI_CHAR, 0,
                      MPI_COMM_WORLD),
          "MPI_Gatherv");
    if (!root()) throw RankFailure(name + " failed on another rank (rank 0 reports it)", false);
    // One clause per distinct error, naming the ranks that had it (often all, for a bad option).
    std::vector<std::pair<std::string, std::vector<int>>> errors;
    for (int r = 0; r < size_; ++r) {
        if (lengths[r] == 0) continue;
        const std::string text = all.substr(size_t(offsets[r]), size_t(lengths[r]));
        auto same = std::find_if(errors.begin(), errors.end(), [&](const auto &e) { return e.first == text; });
        if (same == errors.end())
            errors.push_back({text, {r}});
        else
            same->second.push_back(r);
    }
    std::string message;
    for (const auto &[text, failed] : errors) {
        if (!message.empty()) message += "; ";
        message += name + " failed on rank" + (failed.size() > 1 ? "s " : " ");
        for (size_t i = 0; i < failed.size(); ++i) message += (i ? ", " : "") + std::to_string(failed[i]);
        message += ": " + text;
    }
    throw RankFailure(message, true);
}

Split Ranks::split(double cost, const DeviceEstimate &mine) {
    double own[2] = {mine.rate, mine.fixedSeconds};
    std::vector<double> gathered(2 * static_cast<size_t>(size_));
    {
        Timer timer(*this);
        check(MPI_Allgather(own, 2, MPI_DOUBLE, gathered.data(), 2, MPI_DOUBLE, MPI_COMM_WORLD), "MPI_Allgather");
    }
    std::vector<DeviceEstimate> estimates(static_cast<size_t>(size_));
    for (int r = 0; r < size_; ++r) estimates[r] = {gathered[2 * r], gathered[2 * r + 1], 0.0};
    return balanceSplit(std::max(cost, 1e-12), estimates);
}

void Ranks::reduceNearest(std::vector<uint64_t> &keys) {
    Timer timer(*this);
    MPI_Op op;
    check(MPI_Op_create(&nearestWins, 1, &op), "MPI_Op_create");
    std::vector<uint64_t> result(root() ? keys.size() : 0);
    // MPI counts are int: reduce in slices of at most 2^28 keys.
    const size_t slice = size_t(1) << 28;
    int code = MPI_SUCCESS;
    for (size_t first = 0; first < keys.size() && code == MPI_SUCCESS; first += slice) {
        const int count = int(std::min(slice, keys.size() - first));
        code = MPI_Reduce(keys.data() + first, root() ? result.data() + first : nullptr, count, MPI_UINT64_T, op, 0,
                          MPI_COMM_WORLD);
    }
    MPI_Op_free(&op);
    check(code, "MPI_Reduce");
    if (root()) keys = std::move(result);
}

void Ranks::gatherRows(RgbaImage &image, const std::vector<int> &rowBegin, const std::vector<int> &rowEnd) {
    Timer timer(*this);
    // Four floats per pixel; a row range is contiguous in the row-major image.
    const int floatsPerRow = image.width * 4;
    std::vector<int> counts(static_cast<size_t>(size_)), offsets(static_cast<size_t>(size_));
    for (int r = 0; r < size_; ++r) {
        counts[r] = (rowEnd[r] - rowBegin[r]) * floatsPerRow;
        offsets[r] = rowBegin[r] * floatsPerRow;
    }
    float *pixels = reinterpret_cast<float *>(image.pixels.data());
    const void *mine = root() ? MPI_IN_PLACE : static_cast<const void *>(pixels + offsets[rank_]);
    check(MPI_Gatherv(mine, counts[rank_], MPI_FLOAT, pixels, counts.data(), offsets.data(), MPI_FLOAT, 0,
                      MPI_COMM_WORLD),
          "MPI_Gatherv");
}

void Ranks::gatherPixels(RgbaImage &image, const std::vector<uint16_t> &pixelPart) {
    if (pixelPart.size() != image.pixels.size())
        throw std::logic_error("Ranks::gatherPixels: one part per pixel expected");
    Timer timer(*this);
    std::vector<int> counts(static_cast<size_t>(size_), 0), offsets(static_cast<size_t>(size_), 0);
    for (uint16_t part : pixelPart)
        if (part < size_) counts[part] += 4;  // four floats per pixel
    std::exclusive_scan(counts.begin(), counts.end(), offsets.begin(), 0);
    std::vector<glm::vec4> mine;
    mine.reserve(size_t(counts[rank_] / 4));
    for (size_t i = 0; i < pixelPart.size(); ++i)
        if (pixelPart[i] == rank_) mine.push_back(image.pixels[i]);
    std::vector<glm::vec4> all(root() ? pixelPart.size() : 0);
    check(MPI_Gatherv(mine.data(), counts[rank_], MPI_FLOAT, all.data(), counts.data(), offsets.data(), MPI_FLOAT, 0,
                      MPI_COMM_WORLD),
          "MPI_Gatherv");
    if (!root()) return;
    // Each rank's pixels arrive in index order, one run per rank.
    std::vector<size_t> next(static_cast<size_t>(size_));
    for (int r = 0; r < size_; ++r) next[r] = size_t(offsets[r] / 4);
    for (size_t i = 0; i < pixelPart.size(); ++i)
        if (pixelPart[i] < size_) image.pixels[i] = all[next[pixelPart[i]]++];
}

uint64_t Ranks::sumBefore(uint64_t value) {
    Timer timer(*this);
    uint64_t before = 0;
    check(MPI_Exscan(&value, &before, 1, MPI_UINT64_T, MPI_SUM, MPI_COMM_WORLD), "MPI_Exscan");
    return rank_ == 0 ? 0 : before;
}

double Ranks::sumInRankOrder(const std::vector<double> &values) {
    Timer timer(*this);
    // Not MPI_Exscan: MPI may associate the additions in any order, which changes the bits.
    double running = 0.0;
    if (rank_ > 0)
        check(MPI_Recv(&running, 1, MPI_DOUBLE, rank_ - 1, 0, MPI_COMM_WORLD, MPI_STATUS_IGNORE), "MPI_Recv");
    for (double value : values) running += value;
    if (rank_ + 1 < size_) check(MPI_Send(&running, 1, MPI_DOUBLE, rank_ + 1, 0, MPI_COMM_WORLD), "MPI_Send");
    check(MPI_Bcast(&running, 1, MPI_DOUBLE, size_ - 1, MPI_COMM_WORLD), "MPI_Bcast");
    return running;
}

std::array<double, 2> Ranks::range(std::array<double, 2> local) {
    Timer timer(*this);
    std::array<double, 2> global{};
    check(MPI_Allreduce(&local[0], &global[0], 1, MPI_DOUBLE, MPI_MIN, MPI_COMM_WORLD), "MPI_Allreduce");
    check(MPI_Allreduce(&local[1], &global[1], 1, MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD), "MPI_Allreduce");
    return global;
}

namespace {

int mpiCount(size_t count) {
    if (count > size_t(std::numeric_limits<int>::max()))
        throw std::runtime_error("mpi: a message of " + std::to_string(count) + " values exceeds MPI's int count");
    return int(count);
}

}  // namespace

void Ranks::exchangeHalos(std::vector<double> &field, size_t rowLength, bool haloAbove, bool haloBelow) {
    Timer timer(*this);
    const size_t rows = field.size() / rowLength;
    const int count = mpiCount(rowLength);
    const int up = haloAbove ? rank_ - 1 : MPI_PROC_NULL, down = haloBelow ? rank_ + 1 : MPI_PROC_NULL;
    double *firstOwn = field.data() + (haloAbove ? rowLength : 0);
    double *lastOwn = field.data() + (rows - 1 - (haloBelow ? 1 : 0)) * rowLength;
    double *above = field.data(), *below = field.data() + (rows - 1) * rowLength;
    // Upwards: my first row to the rank above, the rank below's first row into my lower halo.
    check(MPI_Sendrecv(firstOwn, count, MPI_DOUBLE, up, 1, below, count, MPI_DOUBLE, down, 1, MPI_COMM_WORLD,
                       MPI_STATUS_IGNORE),
          "MPI_Sendrecv");
    check(MPI_Sendrecv(lastOwn, count, MPI_DOUBLE, down, 2, above, count, MPI_DOUBLE, up, 2, MPI_COMM_WORLD,
                       MPI_STATUS_IGNORE),
          "MPI_Sendrecv");
}

std::vector<double> Ranks::gatherInOrder(const std::vector<double> &mine) {
    Timer timer(*this);
    const int count = mpiCount(mine.size());
    std::vector<int> counts(root() ? static_cast<size_t>(size_) : 0), offsets(counts.size());
    check(MPI_Gather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, MPI_COMM_WORLD), "MPI_Gather");
    std::vector<double> all;
    if (root()) {
        size_t total = 0;
        for (size_t r = 0; r < counts.size(); ++r) {
            offsets[r] = mpiCount(total);
            total += size_t(counts[r]);
        }
        all.resize(total);
    }
    check(MPI_Gatherv(mine.data(), count, MPI_DOUBLE, all.data(), counts.data(), offsets.data(), MPI_DOUBLE, 0,
                      MPI_COMM_WORLD),
          "MPI_Gatherv");
    return all;
}

std::vector<double> Ranks::allGather(double value) {
    Timer timer(*this);
    std::vector<double> values(static_cast<size_t>(size_));
    check(MPI_Allgather(&value, 1, MPI_DOUBLE, values.data(), 1, MPI_DOUBLE, MPI_COMM_WORLD), "MPI_Allgather");
    return values;
}

double Ranks::sum(double value) {
    Timer timer(*this);
    double total = 0.0;
    check(MPI_Allreduce(&value, &total, 1, MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD), "MPI_Allreduce");
    return total;
}

std::vector<size_t> cutByShares(const std::vector<double> &costs, const std::vector<double> &shares) {
    const double total = std::accumulate(costs.begin(), costs.end(), 0.0);
    std::vector<size_t> bounds(shares.size() + 1, 0);
    bounds.back() = costs.size();
    double running = 0.0, target = 0.0;
    size_t item = 0;
    for (size_t r = 0; r + 1 < shares.size(); ++r) {
        target += shares[r] * total;
        // Items go to part r while the running sum stays below its cumulative target.
        while (item < costs.size() && running + costs[item] * 0.5 < target) running += costs[item++];
        bounds[r + 1] = item;
    }
    return bounds;
}

}  // namespace tierflow
