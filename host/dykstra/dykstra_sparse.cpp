#include "host/dykstra/dykstra_sparse.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <string>

#include "dispatcher/build_options.h"
#include "dispatcher/executor.h"
#include "host/core/device_real.h"
#include "host/core/input_error.h"
#include "host/core/parallel_for.h"
#include "tierflow/cl/dykstra_project.cl.h"
#include "tierflow/cl/dykstra_sparse.cl.h"

namespace tierflow::dykstra_detail {

SparseSweepResult sweepSparse(SparsePixelState &state, double f, const KSet &set, size_t capacity) {
    const size_t L = set.labels;
    // The sweep writes a new state, so that an overflow can leave the old one untouched (the
    // device's two copies).
    std::vector<double> x = state.x, parabola = state.parabola;
    std::vector<SparseSlot> slots;
    slots.reserve(std::min(capacity, state.slots.size() + L));
    double change = sweepParabola(x.data(), parabola.data(), f, set);
    std::vector<double> shift(2 * L);
    size_t read = 0;
    uint32_t s = 0;
    for (size_t k1 = 0; k1 < L; ++k1) {  // sweepFast's arithmetic, increments from the list
        double prefixX = 0.0, prefixY = 0.0, massX = 0.0, massY = 0.0;
        for (size_t k2 = k1; k2 < L; ++k2, ++s) {
            const double n = double(k2 - k1 + 1);
            double qx = 0.0, qy = 0.0;
            if (read < state.slots.size() && state.slots[read].set == s) {
                qx = state.slots[read].dx;
                qy = state.slots[read].dy;
                ++read;
            }
            prefixX += x[3 * k2];
            prefixY += x[3 * k2 + 1];
            const double sumX = prefixX + massX + n * qx, sumY = prefixY + massY + n * qy;
            double dx, dy;
            rangeStep(sumX, sumY, n, set.nu, dx, dy);
            const double ex = qx - dx, ey = qy - dy;
            change += n * (ex * ex + ey * ey);
            if (dx != 0.0 || dy != 0.0) {
                if (slots.size() == capacity) return {change, true};
                slots.push_back({s, dx, dy});
            }
            shift[2 * k2] = ex;
            shift[2 * k2 + 1] = ey;
            massX += n * ex;
            massY += n * ey;
        }
        applyRowShifts(shift.data(), x.data(), k1, L);
    }
    state.x = std::move(x);
    state.parabola = std::move(parabola);
    state.slots = std::move(slots);
    return {change, false};
}

PixelState toDense(const SparsePixelState &state, size_t labels) {
    PixelState dense;
    dense.x = state.x;
    dense.parabola = state.parabola;
    dense.range.assign(labels * (labels + 1), 0.0);
    for (const SparseSlot &slot : state.slots) {
        dense.range[2 * slot.set] = slot.dx;
        dense.range[2 * slot.set + 1] = slot.dy;
    }
    return dense;
}

SparsePixelState toSparse(const PixelState &state) {
    SparsePixelState sparse;
    sparse.x = state.x;
    sparse.parabola = state.parabola;
    for (size_t s = 0; s < state.range.size() / 2; ++s)
        if (state.range[2 * s] != 0.0 || state.range[2 * s + 1] != 0.0)
            sparse.slots.push_back({uint32_t(s), state.range[2 * s], state.range[2 * s + 1]});
    return sparse;
}

std::vector<size_t> sparseTierCapacities(const KSet &set, const DykstraSettings &settings) {
    const size_t all = set.rangeSets();
    std::vector<size_t> capacities{std::min(std::max<size_t>(settings.sparseFirstCapacity, 1), all)};
    while (capacities.back() < all)
        capacities.push_back(std::min(all, capacities.back() * std::max<size_t>(settings.sparseGrowth, 2)));
    return capacities;
}

SparseScratchPlacement sparseScratchPlacement(size_t labels, size_t realBytes, size_t localMemBytes,
                                              DykstraScratch scratch) {
    // A tile's arrays: kSparseTilePixels work-items of L 2-vectors each; the kernel's own local
    // words (reservation scratch, the tile flag) and the runtime's take a little more.
    const size_t array = kSparseTilePixels * labels * 2 * realBytes;
    const size_t reserve = 256;
    SparseScratchPlacement placement;
    placement.workInLocal = scratch != DykstraScratch::Global && array + reserve <= localMemBytes;
    placement.shiftInLocal = scratch == DykstraScratch::Local && 2 * array + reserve <= localMemBytes;
    return placement;
}

size_t sparseBytesPerPixel(const KSet &set, const DykstraSettings &settings, size_t capacity, size_t localMemBytes) {
    const size_t r = settings.deviceDouble ? sizeof(double) : sizeof(float);
    const size_t L = set.labels;
    const SparseScratchPlacement placement = sparseScratchPlacement(L, r, localMemBytes, settings.sparseScratch);
    const size_t numbers = 2 * 3 * L               // x, two copies
                           + 2 * 3 * L             // parabola increment, two copies
                           + 2 * 2 * capacity      // slot values, two copies
                           + (placement.workInLocal ? 0 : 2 * L) + (placement.shiftInLocal ? 0 : 2 * L)
                           + 2;                    // data, threshold
    const size_t words = 2 * capacity + 4;         // slot sets, two copies; count, parity, sweeps, status
    return r * numbers + sizeof(cl_uint) * words;
}

namespace {

// Device layout: DykstraPackage in cl/dykstra_project.cl.
struct DykstraPackage {
    cl_uint pixel;
};

// cl/dykstra_sparse.cl's DS_RUNNING ... DS_PAUSED.
enum SparseStatus : cl_uint { Running = 0, Converged = 1, OutOfSweeps = 2, Overflow = 3, Demote = 4, Paused = 5 };

/// The whole projection's state on the host between tiers (double; the device's float values
/// convert exactly both ways, so a pixel continues bit for bit in the next tier).
struct HostSparseState {
    std::vector<double> parabola;              ///< pixels * 3L
    std::vector<std::vector<SparseSlot>> slots;
    std::vector<double> threshold;
    std::vector<int> sweeps;
    std::vector<cl_uint> status;
};

/// Runs one tier's procedure (capacity S) over a list of pixels, in chunks that fit the devices.
class SparseTierRunner {
  public:
    /// Adds tier `tier`'s procedure to `graph` (every tier of a projection shares one graph, so
    /// that one event runs them together).
    SparseTierRunner(Executor &executor, Graph &graph, size_t tier, const KSet &set, const DykstraSettings &settings,
                     size_t capacity, size_t demoteBelow, bool pixelMinor, SparseScratchPlacement placement)
        : executor_(executor), set_(set), settings_(settings), capacity_(capacity), demoteBelow_(demoteBelow),
          roundSweeps_(settings.sparseRoundSweeps == 0 ? size_t(UINT32_MAX) : settings.sparseRoundSweeps),
          pixelMinor_(pixelMinor), placement_(placement), realBytes_(settings.deviceDouble ? sizeof(double) : sizeof(float)) {
        const std::string source = std::string(cl_source::dykstra_project) + "\n" + std::string(cl_source::dykstra_sparse);
        const std::string options = BuildOptions()
                                        .define("TF_DYKSTRA_FUNCTIONS_ONLY", true)
                                        .define("TF_DYKSTRA_CARRIED", true)
                                        .define("TF_DYKSTRA_DOUBLE", settings.deviceDouble)
                                        .define("TF_DYKSTRA_SPARSE_LABELS", set.labels)
                                        .define("TF_DYKSTRA_SPARSE_GROUP", kSparseTilePixels)
                                        .define("TF_DYKSTRA_SPARSE_PIXEL_MINOR", pixelMinor)
                                        .define("TF_DYKSTRA_SPARSE_WORK_LOCAL", placement.workInLocal)
                                        .define("TF_DYKSTRA_SPARSE_SHIFT_LOCAL", placement.shiftInLocal)
                                        .define("TF_DYKSTRA_SPARSE_PROC", "TF_PROC_dykstra_sparse_" + std::to_string(tier))
                                        .str();
        Procedure procedure("dykstra_sparse_" + std::to_string(tier), source, "dykstra_sparse_tiles",
                            sizeof(DykstraPackage));
        procedure.workGroupPerPackage(kSparseTilePixels);
        task_ = graph.add(std::move(procedure.buildOptions(options).bind(
            [this](DeviceContext &context, KernelArgs &args) { bind(context, args); })));
    }

    size_t bytesPerPixel() const { return sparseBytesPerPixel(set_, settings_, capacity_, localMemBytes()); }

    /// Pixels of one chunk at most: `budgetBytes` of this tier, but at least `minimumChunk`
    /// pixels, and what the devices hold.
    size_t chunkLimit(size_t budgetBytes, size_t minimumChunk) const {
        return std::min(chunkPixels(bytesPerPixel()), std::max(minimumChunk, budgetBytes / bytesPerPixel()));
    }

    Task task() const { return task_; }

    /// Takes `pixels` (indices into `values` and `state`) as this tier's chunk of the next event:
    /// converts their committed state into the tier's layout; returns the chunk's tiles.
    std::vector<DykstraPackage> prepare(std::vector<size_t> pixels, const std::vector<double> &values,
                                        const std::vector<double> &allData, const HostSparseState &state,
                                        SparseTierReport &report) {
        chunk_ = std::move(pixels);
        const size_t L = set_.labels, P = chunk_.size();
        report.capacity = capacity_;
        report.pixels += P;
        report.bytesPerPixel = bytesPerPixel();
        // Whole tiles: the slot layout and the packages are per tile; padding pixels never run.
        pixels_ = (P + kSparseTilePixels - 1) / kSparseTilePixels * kSparseTilePixels;
        report.bytes = std::max(report.bytes, report.bytesPerPixel * pixels_);
        x_.assign(2 * 3 * L * pixels_ * realBytes_, 0);
        parabola_.assign(2 * 3 * L * pixels_ * realBytes_, 0);
        slotSet_.assign(2 * capacity_ * pixels_, 0);
        slotValue_.assign(2 * 2 * capacity_ * pixels_ * realBytes_, 0);
        slotCount_.assign(pixels_, 0);
        sweeps_.assign(pixels_, 0);
        pauseAt_.assign(pixels_, 0);
        status_.assign(pixels_, Converged);  // padding
        data_.assign(pixels_ * realBytes_, 0);
        threshold_.assign(pixels_ * realBytes_, 0);
        // Host loops over the chunk's pixels on the host's cores: beside a GPU, one core converting
        // and certifying 250,000 pixels would take longer than the kernels.
        parallelFor(P, [&](size_t begin, size_t end) {
            for (size_t i = begin; i < end; ++i) upload(i, chunk_[i], values, allData, state);
        }, 256);
        std::vector<DykstraPackage> packages(pixels_ / kSparseTilePixels);
        for (size_t t = 0; t < packages.size(); ++t) packages[t].pixel = cl_uint(t * kSparseTilePixels);
        device_ = nullptr;
        return packages;
    }

    /// After the event: reads the chunk's committed state back; returns the chunk's pixels.
    std::vector<size_t> finish(std::vector<double> &values, HostSparseState &state, SparseTierReport &report) {
        const size_t P = chunk_.size();
        if (!device_) throw std::runtime_error("project-k: the dispatcher bound no device");
        std::vector<cl_uint> parity(pixels_);
        device_->read(buffers_.x, x_.data(), x_.size());
        device_->read(buffers_.parabola, parabola_.data(), parabola_.size());
        device_->read(buffers_.slotSet, slotSet_.data(), slotSet_.size() * sizeof(cl_uint));
        device_->read(buffers_.slotValue, slotValue_.data(), slotValue_.size());
        device_->read(buffers_.slotCount, slotCount_.data(), slotCount_.size() * sizeof(cl_uint));
        device_->read(buffers_.parity, parity.data(), parity.size() * sizeof(cl_uint));
        device_->read(buffers_.sweeps, sweeps_.data(), sweeps_.size() * sizeof(cl_uint));
        device_->read(buffers_.status, status_.data(), status_.size() * sizeof(cl_uint));
        buffers_ = Buffers{};
        parallelFor(P, [&](size_t begin, size_t end) {
            for (size_t i = begin; i < end; ++i) readBack(i, chunk_[i], parity[i], values, state);
        }, 256);
        for (size_t i = 0; i < P; ++i) {
            report.maxSlots = std::max<size_t>(report.maxSlots, slotCount_[i]);
            if (status_[i] == Overflow) ++report.overflowed;
            if (status_[i] == Demote) ++report.demoted;
        }
        pixels_ = 0;
        x_.clear(), parabola_.clear(), slotValue_.clear(), data_.clear(), threshold_.clear();
        slotSet_.clear(), slotCount_.clear(), sweeps_.clear(), pauseAt_.clear(), status_.clear();
        return std::move(chunk_);
    }

    DeviceContext *device() const { return device_; }

  private:
    size_t localMemBytes() const {
        size_t bytes = executor_.device(0).caps().localMemBytes;
        for (size_t d = 1; d < executor_.deviceCount(); ++d)
            bytes = std::min<size_t>(bytes, executor_.device(d).caps().localMemBytes);
        return bytes;
    }

    size_t chunkPixels(size_t bytesPerPixel) const {
        // The largest buffer (x or the slot values, two copies each) under the allocation limit,
        // everything under half the global memory (queues, and PoCL's host-side copies).
        const double largest = double(realBytes_) * 2.0 * double(std::max(3 * set_.labels, 2 * capacity_));
        size_t pixels = size_t(1) << 30;  // the device indexes with 32-bit pixel counts
        for (size_t d = 0; d < executor_.deviceCount(); ++d) {
            const DeviceCapabilities &caps = executor_.device(d).caps();
            if (caps.maxAllocBytes) pixels = std::min(pixels, size_t(double(caps.maxAllocBytes) / largest));
            if (caps.globalMemBytes)
                pixels = std::min(pixels, size_t(0.5 * double(caps.globalMemBytes) / double(bytesPerPixel)));
        }
        if (settings_.chunkPixels) pixels = std::min(pixels, settings_.chunkPixels);
        if (pixels == 0)
            throw InputError("labels: one pixel of L = " + std::to_string(set_.labels) + " with " +
                             std::to_string(capacity_) + " slots needs " + std::to_string(bytesPerPixel) +
                             " bytes, more than device '" + executor_.device(0).caps().name + "' can hold");
        return pixels;
    }

    size_t xIndex(size_t pixel, size_t copy, size_t k, size_t c) const {
        const size_t L = set_.labels;
        return pixelMinor_ ? ((copy * L + k) * 3 + c) * pixels_ + pixel : ((pixel * 2 + copy) * L + k) * 3 + c;
    }
    size_t slotIndex(size_t pixel, size_t copy, size_t j) const {
        const size_t G = kSparseTilePixels;
        return pixelMinor_ ? (((pixel / G) * 2 + copy) * capacity_ + j) * G + pixel % G
                           : (pixel * 2 + copy) * capacity_ + j;
    }

    void store(std::vector<unsigned char> &bytes, size_t index, double value) const {
        storeReal(bytes, realBytes_, index, value);
    }
    double load(const std::vector<unsigned char> &bytes, size_t index) const { return loadReal(bytes, realBytes_, index); }

    /// Writes pixel `pixel`'s committed state into chunk position `i` (copy 0).
    void upload(size_t i, size_t pixel, const std::vector<double> &values, const std::vector<double> &allData,
                const HostSparseState &state) {
        const size_t L = set_.labels;
        for (size_t k = 0; k < L; ++k)
            for (size_t c = 0; c < 3; ++c) {
                store(x_, xIndex(i, 0, k, c), values[pixel * 3 * L + 3 * k + c]);
                store(parabola_, xIndex(i, 0, k, c), state.parabola[pixel * 3 * L + 3 * k + c]);
            }
        const std::vector<SparseSlot> &slots = state.slots[pixel];
        if (slots.size() > capacity_) throw std::logic_error("dykstra sparse: a pixel's slots exceed its tier");
        for (size_t j = 0; j < slots.size(); ++j) {
            slotSet_[slotIndex(i, 0, j)] = slots[j].set;
            store(slotValue_, 2 * slotIndex(i, 0, j), slots[j].dx);
            store(slotValue_, 2 * slotIndex(i, 0, j) + 1, slots[j].dy);
        }
        slotCount_[i] = cl_uint(slots.size());
        sweeps_[i] = cl_uint(state.sweeps[pixel]);
        pauseAt_[i] = cl_uint(std::min<size_t>(size_t(state.sweeps[pixel]) + roundSweeps_, UINT32_MAX));
        status_[i] = Running;
        store(data_, i, allData[pixel]);
        store(threshold_, i, state.threshold[pixel]);
    }

    /// Reads chunk position `i`'s committed state (copy `copy`) back into pixel `pixel`.
    void readBack(size_t i, size_t pixel, size_t copy, std::vector<double> &values, HostSparseState &state) const {
        const size_t L = set_.labels;
        for (size_t k = 0; k < L; ++k)
            for (size_t c = 0; c < 3; ++c) {
                values[pixel * 3 * L + 3 * k + c] = load(x_, xIndex(i, copy, k, c));
                state.parabola[pixel * 3 * L + 3 * k + c] = load(parabola_, xIndex(i, copy, k, c));
            }
        std::vector<SparseSlot> &slots = state.slots[pixel];
        slots.resize(slotCount_[i]);
        for (size_t j = 0; j < slots.size(); ++j)
            slots[j] = {slotSet_[slotIndex(i, copy, j)], load(slotValue_, 2 * slotIndex(i, copy, j)),
                        load(slotValue_, 2 * slotIndex(i, copy, j) + 1)};
        state.sweeps[pixel] = int(sweeps_[i]);
        state.status[pixel] = status_[i];
    }

    void bind(DeviceContext &context, KernelArgs &args) {
        device_ = &context;
        const size_t L = set_.labels;
        const auto numbers = [&](const char *name, size_t bytes, const void *init) {
            return context.createBuffer(std::string("dykstra sparse ") + name, std::max<size_t>(bytes, 4),
                                        CL_MEM_READ_WRITE, init);
        };
        const std::vector<cl_uint> zeros(pixels_, 0);
        const size_t scratchBytes = 2 * L * pixels_ * realBytes_;
        // Pixel-minor, the second copies of x and the parabola increment are the buffers' second
        // halves, written by the first sweep: only the first halves travel.
        const auto firstCopy = [&](const char *name, const std::vector<unsigned char> &bytes) {
            if (!pixelMinor_) return numbers(name, bytes.size(), bytes.data());
            Buffer buffer = numbers(name, bytes.size(), nullptr);
            context.write(buffer, bytes.data(), bytes.size() / 2);
            return buffer;
        };
        buffers_.x = firstCopy("x", x_);
        buffers_.parabola = firstCopy("parabola increments", parabola_);
        buffers_.slotSet = numbers("slot sets", slotSet_.size() * sizeof(cl_uint), slotSet_.data());
        buffers_.slotValue = numbers("slot increments", slotValue_.size(), slotValue_.data());
        buffers_.slotCount = numbers("slot counts", slotCount_.size() * sizeof(cl_uint), slotCount_.data());
        buffers_.parity = numbers("parities", pixels_ * sizeof(cl_uint), zeros.data());
        buffers_.work = numbers("work", placement_.workInLocal ? 0 : scratchBytes, nullptr);
        buffers_.shift = numbers("row shifts", placement_.shiftInLocal ? 0 : scratchBytes, nullptr);
        buffers_.data = numbers("data", data_.size(), data_.data());
        buffers_.threshold = numbers("thresholds", threshold_.size(), threshold_.data());
        buffers_.sweeps = numbers("sweeps", sweeps_.size() * sizeof(cl_uint), sweeps_.data());
        buffers_.pauseAt = numbers("pause points", pauseAt_.size() * sizeof(cl_uint), pauseAt_.data());
        buffers_.status = numbers("status", status_.size() * sizeof(cl_uint), status_.data());
        args.add(buffers_.x).add(buffers_.parabola).add(buffers_.slotSet).add(buffers_.slotValue);
        args.add(buffers_.slotCount).add(buffers_.parity).add(buffers_.work).add(buffers_.shift);
        args.add(buffers_.data).add(buffers_.threshold).add(buffers_.sweeps).add(buffers_.pauseAt).add(buffers_.status);
        args.add(cl_uint(pixels_)).add(cl_uint(L)).add(cl_uint(capacity_)).add(cl_uint(demoteBelow_));
        if (realBytes_ == sizeof(float))
            args.add(cl_float(set_.lambda)).add(cl_float(set_.nu)).add(cl_float(set_.alpha));
        else
            args.add(cl_double(set_.lambda)).add(cl_double(set_.nu)).add(cl_double(set_.alpha));
        args.add(cl_uint(settings_.maxSweeps)).add(cl_uint(settings_.sweepsPerPackage));
    }

    struct Buffers {
        Buffer x, parabola, slotSet, slotValue, slotCount, parity, work, shift, data, threshold, sweeps, pauseAt, status;
    };

    Executor &executor_;
    KSet set_;
    DykstraSettings settings_;
    size_t capacity_, demoteBelow_, roundSweeps_;
    bool pixelMinor_;
    SparseScratchPlacement placement_;
    size_t realBytes_;
    Task task_;
    DeviceContext *device_ = nullptr;  // the one that ran the current chunk
    Buffers buffers_;
    std::vector<size_t> chunk_;  // the pixels of the current chunk
    size_t pixels_ = 0;          // chunk_ rounded up to whole tiles
    // The chunk's state in the tier's layout (`real` bytes, or uints).
    std::vector<unsigned char> x_, parabola_, slotValue_, data_, threshold_;
    std::vector<cl_uint> slotSet_, slotCount_, sweeps_, pauseAt_, status_;
};

}  // namespace

ProjectionStatistics projectDeviceSparse(std::vector<double> &x, const std::vector<double> &data, const KSet &set,
                                         const DykstraSettings &settings, Executor &executor, DykstraState *warm) {
    const size_t pixels = data.size(), L = set.labels;
    requireDeviceDouble(executor, settings);
    ProjectionStatistics stats;
    stats.storage = to_string(DykstraStorage::Sparse);
    const DeviceCapabilities &caps = executor.device(0).caps();
    const bool pixelMinor = settings.layout == DykstraLayout::PixelMinor ||
                            (settings.layout == DykstraLayout::Auto && caps.type == DeviceType::Gpu);
    stats.layout = pixelMinor ? "pixel-minor" : "pixel-major";
    size_t localMem = caps.localMemBytes;
    for (size_t d = 1; d < executor.deviceCount(); ++d)
        localMem = std::min<size_t>(localMem, executor.device(d).caps().localMemBytes);
    const SparseScratchPlacement placement = sparseScratchPlacement(
        L, settings.deviceDouble ? sizeof(double) : sizeof(float), localMem, settings.sparseScratch);
    const std::vector<size_t> capacities = sparseTierCapacities(set, settings);

    HostSparseState state;
    state.parabola.assign(pixels * 3 * L, 0.0);
    state.slots.resize(pixels);
    state.threshold.resize(pixels);
    state.sweeps.assign(pixels, 0);
    state.status.assign(pixels, Running);
    // Each pixel starts in the first tier its (warm-start) slots fit.
    std::vector<std::vector<size_t>> tierPixels(capacities.size());
    parallelFor(pixels, [&](size_t begin, size_t end) {
        PixelState start;
        start.x.assign(3 * L, 0.0);
        for (size_t pixel = begin; pixel < end; ++pixel) {
            double *xp = &x[pixel * 3 * L];
            state.threshold[pixel] = pixelThreshold(xp, L, settings.tolerance);
            if (warm) {
                start.parabola.assign(&warm->parabola[pixel * 3 * L], &warm->parabola[(pixel + 1) * 3 * L]);
                start.range.assign(&warm->range[pixel * 2 * set.rangeSets()],
                                   &warm->range[(pixel + 1) * 2 * set.rangeSets()]);
                startFromIncrements(start, xp, L);
                SparsePixelState sparse = toSparse(start);
                std::copy(sparse.x.begin(), sparse.x.end(), xp);
                std::copy(sparse.parabola.begin(), sparse.parabola.end(), &state.parabola[pixel * 3 * L]);
                state.slots[pixel] = std::move(sparse.slots);
            }
        }
    }, 256);
    for (size_t pixel = 0; pixel < pixels; ++pixel) {
        size_t tier = 0;
        while (capacities[tier] < state.slots[pixel].size()) ++tier;
        tierPixels[tier].push_back(pixel);
    }
    // Memory follows the steady state: every tier's chunks stay within what the first tier needs
    // for all pixels (or sparseMinimumChunk pixels), so the first sweeps' many active sets (from
    // zero increments most sets are violated once) run in batches through the larger tiers and
    // come back down (demotion).
    // Every tier's procedure in one graph, so that one event runs all tiers at once: no tier
    // waits for another tier's slowest pixels.
    Graph graph;
    std::vector<std::unique_ptr<SparseTierRunner>> runners;
    std::vector<SparseTierReport> reports(capacities.size());
    for (size_t tier = 0; tier < capacities.size(); ++tier) {
        // Demote where the slots fit half of the next smaller tier (hysteresis against bouncing).
        const size_t demoteBelow = tier == 0 ? 0 : capacities[tier - 1] / 2 + 1;
        runners.push_back(std::make_unique<SparseTierRunner>(executor, graph, tier, set, settings, capacities[tier],
                                                             demoteBelow, pixelMinor, placement));
    }
    const size_t budget = runners[0]->bytesPerPixel() * std::max(pixels, kSparseTilePixels);
    // A chunk of a large tier still fills the device (a few tiles per compute unit): the budget
    // alone would leave a GPU with one work-group at L = 512.
    size_t minimumChunk = settings.sparseMinimumChunk;
    if (minimumChunk == 0) minimumChunk = 8 * kSparseTilePixels * std::max<size_t>(1, caps.computeUnits);
    minimumChunk = std::max(minimumChunk, kSparseTilePixels);
    // Rounds: one event runs a chunk of every tier with pixels waiting, each pixel for at most
    // sparseRoundSweeps sweeps; then overflowed pixels move up a tier, demoted and paused ones
    // to the smallest tier holding twice their slots (demotion asks for a lower one). Every
    // demotion or pause follows a committed sweep and a pixel climbs at most the ladder without
    // one, so the rounds end within maxSweeps.
    const auto waiting = [&] {
        return std::any_of(tierPixels.begin(), tierPixels.end(), [](const auto &list) { return !list.empty(); });
    };
    while (waiting()) {
        Event event(graph, "project-k sparse");
        std::vector<bool> running(capacities.size(), false);
        double cost = 0.0;
        size_t eventBytes = 0;
        for (size_t tier = 0; tier < capacities.size(); ++tier) {
            std::vector<size_t> &list = tierPixels[tier];
            if (list.empty()) continue;
            const size_t take = std::min(list.size(), runners[tier]->chunkLimit(budget, minimumChunk));
            std::vector<size_t> chunk(list.end() - std::ptrdiff_t(take), list.end());
            list.resize(list.size() - take);
            std::sort(chunk.begin(), chunk.end());  // neighbouring pixels in neighbouring tiles
            const std::vector<DykstraPackage> packages = runners[tier]->prepare(std::move(chunk), x, data, state,
                                                                                reports[tier]);
            event.add(runners[tier]->task(), packages);
            cost += double(packages.size() * kSparseTilePixels) * double(set.rangeSets());
            eventBytes += reports[tier].bytesPerPixel * packages.size() * kSparseTilePixels;
            running[tier] = true;
        }
        event.cost(cost);
        const RunReport run = executor.run(event);
        if (run.outcome != RunOutcome::Drained)
            throw std::runtime_error("project-k: the dispatcher stopped early (" + run.describeOutcome() + ")");
        stats.dispatcher.append(run);
        ++stats.chunks;
        stats.deviceBytes = std::max(stats.deviceBytes, eventBytes);
        for (size_t tier = 0; tier < capacities.size(); ++tier) {
            if (!running[tier]) continue;
            stats.device = runners[tier]->device() ? runners[tier]->device()->caps().name : stats.device;
            for (size_t pixel : runners[tier]->finish(x, state, reports[tier])) {
                const cl_uint status = state.status[pixel];
                if (status == Overflow) {
                    state.status[pixel] = Running;
                    tierPixels[tier + 1].push_back(pixel);
                } else if (status == Demote || status == Paused) {
                    size_t target = 0;
                    while (capacities[target] < 2 * state.slots[pixel].size()) ++target;
                    if (status == Demote) target = std::min(target, tier - 1);
                    state.status[pixel] = Running;
                    tierPixels[std::min(target, tier)].push_back(pixel);
                }
            }
        }
    }
    for (const SparseTierReport &report : reports)
        if (report.pixels) stats.tiers.push_back(report);

    stats.sweeps = state.sweeps;
    stats.converged.assign(pixels, 0);
    std::vector<Certificate> certificates(pixels);
    for (size_t pixel = 0; pixel < pixels; ++pixel) {
        if (state.status[pixel] == Overflow || state.status[pixel] == Running)
            throw std::logic_error("dykstra sparse: a pixel ended in no tier");
        stats.converged[pixel] = state.status[pixel] == Converged;
        stats.activeSets += state.slots[pixel].size();
    }
    parallelFor(pixels, [&](size_t begin, size_t end) {
        SparsePixelState pixelState;
        for (size_t pixel = begin; pixel < end; ++pixel) {
            pixelState.x.assign(&x[pixel * 3 * L], &x[(pixel + 1) * 3 * L]);
            pixelState.parabola.assign(&state.parabola[pixel * 3 * L], &state.parabola[(pixel + 1) * 3 * L]);
            pixelState.slots = std::move(state.slots[pixel]);
            const PixelState dense = toDense(pixelState, L);
            certificates[pixel] = certificate(dense, data[pixel], set);
            if (warm) {
                std::copy(dense.parabola.begin(), dense.parabola.end(), &warm->parabola[pixel * 3 * L]);
                std::copy(dense.range.begin(), dense.range.end(), &warm->range[pixel * 2 * set.rangeSets()]);
            }
        }
    }, 64);
    finishCertificates(stats, certificates);
    return stats;
}

}  // namespace tierflow::dykstra_detail
