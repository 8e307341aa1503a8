#pragma once
// PBVR's streams of the counter-based generator (host/core/philox.h; cl/philox.cl on the
// device). A particle's random numbers are a pure function of (seed, cell, repetition, particle
// index), so an image depends neither on the schedule, the device nor the regrouping mode.

#include <cstdint>

#include "host/core/philox.h"

namespace tierflow {

/// Stream 0 of a particle: three cube coordinates and the rejection test.
/// The particle index 0xFFFFFFFF is reserved for the cell's count rounding (pbvrCellCounts).
constexpr uint32_t kPbvrCountStream = 0xFFFFFFFFu;

inline PhiloxCounter pbvrRandom(uint64_t seed, uint32_t cell, uint32_t repetition, uint32_t particle) {
    return philox4x32_10({cell, repetition, particle, 0u}, philoxKey(seed));
}

/// ((bits >> 8) + 0.5) / 2^24, in (0, 1), exactly representable in float.
inline double pbvrUniform(uint32_t bits) { return uniform24(bits); }

}  // namespace tierflow
