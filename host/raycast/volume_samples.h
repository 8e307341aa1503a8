#pragma once
// Internal: the volume as 16-bit samples (RaycastSettings::samples, TF_SAMPLES_UNORM16 in
// cl/common.cl): half the bytes of float voxels for the march to read.
//
// Each finite voxel is stored as a code c in [0, 65534] with value = lo + c * step, decoded by
// the kernels after interpolation (one multiply-add per sample, cl/raycast.cl's rc_decode):
//  - integer samples spanning at most 65534 (8- and 16-bit files: the MRI head) take step 1 and
//    lo = their minimum, so every voxel decodes to itself exactly; an interpolated code is then
//    the float interpolant of (voxel - lo), which differs from the float path's by rounding only;
//  - anything else spreads [min, max] over the 65535 codes: step = (max - min) / 65534, and a
//    voxel decodes within step / 2 (plus a float rounding) of its value. A constant volume
//    (min == max) takes step 0: every code 0, no division.
// Code 65535 (kMissingSample) is reserved for NaN voxels (empty space, missing data): the kernels
// read it as NaN, so the NaN rules of float voxels hold unchanged. Infinite voxels clamp to the
// end codes.

#include <cstdint>
#include <vector>

#include "host/core/volume.h"

namespace tierflow {

/// Which samples the volume is uploaded as: float, 16-bit codes, or 16-bit where that is exact
/// (samplesAreExactIn16Bits) and float otherwise.
enum class SampleFormat { Float, Unorm16, Auto };

namespace raycast_detail {

/// The code of a NaN voxel; TF_MISSING_CODE in cl/common.cl.
constexpr uint16_t kMissingSample = 65535;
/// The largest code of a finite voxel.
constexpr uint16_t kLargestCode = 65534;

struct Unorm16Samples {
    std::vector<uint16_t> codes;  ///< per voxel, x fastest
    float lo = 0.0f, step = 0.0f;

    /// The scalar a code stands for, in the kernels' float operations (a product, then a sum).
    float decode(uint16_t code) const;
};

/// True where 16-bit codes hold every voxel exactly: the file stored integers of at most 16 bits
/// (Volume::storedType), the values are integers (a reader's rescale could make them not) and
/// they span at most kLargestCode (a uint16 file using all 65536 values does not fit beside the
/// reserved code).
bool samplesAreExactIn16Bits(const Volume &volume);
/// Unorm16 or Float for `format` on `volume`: Auto resolves through samplesAreExactIn16Bits.
SampleFormat resolveSampleFormat(SampleFormat format, const Volume &volume);
/// The codes, lo and step for `volume` (see the file comment).
Unorm16Samples quantiseSamples(const Volume &volume);

}  // namespace raycast_detail
}  // namespace tierflow
