#pragma once
// The `flat` regrouping's preparation on the device: one repetition's per-cell counts drawn
// from the count rules (pbvrCountRules) by the same streams as pbvr_cells, and their exclusive
// 64-bit prefix sum, by the reduce-then-scan kernels of cl/pbvr_counts.cl. Nothing of it
// crosses to the host: the prefix stays in a device buffer that pbvr_flat_spans and pbvr_flat read.

#include <CL/cl.h>

#include <cstddef>
#include <cstdint>

#include "dispatcher/cl_handle.h"

namespace tierflow {

class DeviceContext;

/// One device's scan kernels and scratch; the renderer keeps one per device.
class PbvrCountScan {
  public:
    /// Enqueues the counts and the scan of `cells` cells on `device`'s in-order queue, so that
    /// later launches see the result: `prefix` (resized to cells + 1 ulongs) receives the
    /// exclusive prefix sum, prefix[cells] the repetition's total. `countRules` holds one uint2
    /// per cell; `cellIdBase` is TF_PBVR_CELL_BASE, the global index of the first cell.
    void enqueue(DeviceContext &device, const Buffer &countRules, size_t cells, cl_uint2 seed, uint32_t cellIdBase,
                 uint32_t repetition, Buffer &prefix);

  private:
    void build(DeviceContext &device, uint32_t cellIdBase);
    Kernel drawCounts_, countBlocks_, scanBlockSums_, scanCells_;
    uint32_t cellIdBase_ = 0;
    size_t block_ = 0;  // work-items per group, cells per block (a power of two)
    Buffer counts_, blockSums_;
};

}  // namespace tierflow
