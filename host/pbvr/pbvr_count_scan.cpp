#include "host/pbvr/pbvr_count_scan.h"

#include <algorithm>
#include <string>

#include "dispatcher/build_options.h"
#include "dispatcher/cl_error.h"
#include "dispatcher/device_context.h"
#include "host/pbvr/pbvr.h"
#include "tierflow/cl/pbvr_counts.cl.h"
#include "tierflow/cl/philox.cl.h"

namespace tierflow {

namespace {
const std::string &countSource() {
    static const std::string source = std::string(cl_source::philox) + "\n" + std::string(cl_source::pbvr_counts);
    return source;
}

void launch(DeviceContext &device, const Kernel &kernel, size_t global, size_t local) {
    TF_CHECK_CL(clEnqueueNDRangeKernel(device.queue(), kernel.get(), 1, nullptr, &global, &local, 0, nullptr, nullptr));
}
}  // namespace

void PbvrCountScan::build(DeviceContext &device, uint32_t cellIdBase) {
    // 256 cells a block (2 KB of local sums), fewer where the device's groups are smaller.
    block_ = 1;
    while (block_ * 2 <= std::min<size_t>(256, device.caps().maxWorkGroupSize)) block_ *= 2;
    const std::string options = BuildOptions()
                                    .define("TF_PBVR_CELL_BASE", std::to_string(cellIdBase) + "u")
                                    .define("TF_PBVR_SCAN_BLOCK", std::to_string(block_) + "u")
                                    .str();
    drawCounts_ = device.programs().createKernel(countSource(), options, "pbvr_draw_counts");
    countBlocks_ = device.programs().createKernel(countSource(), options, "pbvr_count_blocks");
    scanBlockSums_ = device.programs().createKernel(countSource(), options, "pbvr_scan_block_sums");
    scanCells_ = device.programs().createKernel(countSource(), options, "pbvr_scan_cells");
    cellIdBase_ = cellIdBase;
}

void PbvrCountScan::enqueue(DeviceContext &device, const Buffer &countRules, size_t cells, cl_uint2 seed,
                            uint32_t cellIdBase, uint32_t repetition, Buffer &prefix) {
    if (!countBlocks_ || cellIdBase != cellIdBase_) build(device, cellIdBase);
    const size_t prefixBytes = (cells + 1) * sizeof(cl_ulong);
    if (!prefix || prefix.bytes() != prefixBytes) prefix = device.createBuffer("pbvr count prefix", prefixBytes);
    const size_t blocks = (cells + block_ - 1) / block_;
    if (blocks == 0) {
        const cl_ulong zero = 0;
        device.fill(prefix, &zero, sizeof(zero), 0, sizeof(zero));
        return;
    }
    if (!blockSums_ || blockSums_.bytes() < blocks * sizeof(cl_ulong))
        blockSums_ = device.createBuffer("pbvr count block sums", blocks * sizeof(cl_ulong));
    if (!counts_ || counts_.bytes() < cells * sizeof(cl_uint))
        counts_ = device.createBuffer("pbvr cell counts", cells * sizeof(cl_uint));
    const auto cellCount = cl_uint(cells);
    KernelArgs(drawCounts_.get()).add(countRules).add(seed).add(cellCount).add(cl_uint(repetition)).add(counts_);
    launch(device, drawCounts_, blocks * block_, block_);
    KernelArgs(countBlocks_.get()).add(counts_).add(cellCount).add(blockSums_);
    launch(device, countBlocks_, blocks * block_, block_);
    KernelArgs(scanBlockSums_.get()).add(blockSums_).add(cl_uint(blocks)).add(prefix).add(cellCount);
    launch(device, scanBlockSums_, block_, block_);
    KernelArgs(scanCells_.get()).add(counts_).add(cellCount).add(blockSums_).add(prefix);
    launch(device, scanCells_, blocks * block_, block_);
}

std::vector<uint64_t> pbvrDeviceCountPrefix(DeviceContext &device, const std::vector<std::array<uint32_t, 2>> &rules,
                                            uint64_t seed, uint32_t cellIdBase, uint32_t repetition) {
    Buffer ruleBuffer = device.createBuffer("pbvr count rules", std::max<size_t>(rules.size(), 1) * sizeof(cl_uint2),
                                            CL_MEM_READ_ONLY);
    if (!rules.empty()) device.write(ruleBuffer, rules.data(), rules.size() * sizeof(cl_uint2));
    PbvrCountScan scan;
    Buffer prefix;
    scan.enqueue(device, ruleBuffer, rules.size(), cl_uint2{{uint32_t(seed), uint32_t(seed >> 32)}}, cellIdBase,
                 repetition, prefix);
    std::vector<uint64_t> result(rules.size() + 1);
    device.read(prefix, result.data(), result.size() * sizeof(uint64_t));
    return result;
}

}  // namespace tierflow
