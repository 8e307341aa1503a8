#pragma once
// Scenes rendered over MPI ranks (README "Running under MPI"), each rank with its own Executor:
//   - PBVR: every rank loads the same mesh (procedural or one file) and draws particles only for
//     its contiguous range of cells (PbvrSettings::cellBegin/cellEnd), cut by the ranks' cost
//     split over the cells' expected counts. The streams are keyed by the global cell index, so
//     the union of the ranks' particles is one process's; the subpixel z-buffers are reduced to
//     rank 0 nearest-wins (Ranks::reduceNearest), which superimposes them once. The image does
//     not depend on the number of ranks.
//   - Ray casting: the volume replicated on every rank, the package rows (tile rows) split by the
//     cost split, rank r rendering its rows only (RaycastSettings::packageRows); rows gathered to
//     rank 0. Tiles are independent, so the image is one process's bit for bit.
//   - Global illumination: the volume replicated, each light's sweep cut along its fragments
//     (which never exchange light) by the ranks' shares of the pixels; each rank sends rank 0
//     only its own pixels of each light's pass, which rank 0 sums as one process does.

#include <optional>
#include <vector>

#include "dispatcher/executor.h"
#include "host/core/image.h"
#include "host/mpi/mpi_ranks.h"
#include "host/scene/device_tuning.h"
#include "host/scene/renderer_choice.h"
#include "host/scene/scene.h"

namespace tierflow {

/// One rank's part of a frame, as every rank sees it (gathered).
struct RankShare {
    double share = 0.0;         ///< of the frame's cost, from the split
    uint64_t firstItem = 0;     ///< cells (PBVR), package rows (ray casting) or the first light's sweep units
                                ///< (global illumination): [firstItem, endItem)
    uint64_t endItem = 0;
    double seconds = 0.0;       ///< this rank's own rendering (its executor's runs)
    double mpiSeconds = 0.0;    ///< inside MPI calls (waiting on the others included)
    uint64_t particles = 0;     ///< PBVR: particles this rank generated, all repetitions
    double kernelSeconds = 0.0; ///< this rank's kernels (profiling events, summed over its devices)
};

struct RankedFrame {
    EncodedImage image;         ///< rank 0 only
    RgbaImage pixels;           ///< rank 0 only: premultiplied float RGBA before encoding
    RendererChoice choice;
    std::vector<RankShare> ranks;
    double frameSeconds = 0.0;  ///< wall time of the frame on this rank
};

/// Keeps a scene loaded on this rank and renders frames of it over all ranks. The first frame
/// splits by the ranks' device counts (nothing is measured yet); later frames by each rank's
/// measured rate (cost per second of its last frame) and fixed cost, gathered from every rank.
/// Every constructor and render call is collective: all ranks must call it, in the same order.
/// A failure on any rank (an unreadable file, a device error) throws RankFailure on all of them.
class RankedRenderer {
  public:
    RankedRenderer(Ranks &ranks, Executor &executor, const Scene &scene, DeviceTuning tuning);
    ~RankedRenderer();
    RankedRenderer(const RankedRenderer &) = delete;
    RankedRenderer &operator=(const RankedRenderer &) = delete;

    /// `encoding` unset: only RankedFrame::pixels (rank 0).
    RankedFrame render(std::optional<PixelEncoding> encoding);

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace tierflow
