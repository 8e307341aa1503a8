#pragma once
// The counter-based generator of PBVR: Philox-4x32-10 (Salmon et al., "Parallel random numbers:
// as easy as 1, 2, 3", SC 2011), the same rounds as cl/pbvr.cl. A particle's random numbers are
// a pure function of (seed, cell, repetition, particle index), so an image depends neither on
// the schedule, the device nor the regrouping mode. Uniforms keep the top 24 bits and add half a
// step, so they lie in (0, 1) and are exact in float as well as double: host and device see the
// same values.

#include <array>
#include <cstdint>

namespace tierflow {

using PhiloxCounter = std::array<uint32_t, 4>;

inline PhiloxCounter philox4x32_10(PhiloxCounter counter, std::array<uint32_t, 2> key) {
    constexpr uint32_t multiplier0 = 0xD2511F53u, multiplier1 = 0xCD9E8D57u;
    constexpr uint32_t weyl0 = 0x9E3779B9u, weyl1 = 0xBB67AE85u;
    for (int round = 0; round < 10; ++round) {
        if (round > 0) {
            key[0] += weyl0;
            key[1] += weyl1;
        }
        const uint64_t product0 = uint64_t(multiplier0) * counter[0];
        const uint64_t product1 = uint64_t(multiplier1) * counter[2];
        counter = {uint32_t(product1 >> 32) ^ counter[1] ^ key[0], uint32_t(product1),
                   uint32_t(product0 >> 32) ^ counter[3] ^ key[1], uint32_t(product0)};
    }
    return counter;
}

/// Stream 0 of a particle: three cube coordinates and the rejection test.
/// The particle index 0xFFFFFFFF is reserved for the cell's count rounding (pbvrCellCounts).
constexpr uint32_t kPbvrCountStream = 0xFFFFFFFFu;

inline PhiloxCounter pbvrRandom(uint64_t seed, uint32_t cell, uint32_t repetition, uint32_t particle) {
    return philox4x32_10({cell, repetition, particle, 0u}, {uint32_t(seed), uint32_t(seed >> 32)});
}

/// ((bits >> 8) + 0.5) / 2^24, in (0, 1), exactly representable in float.
inline double pbvrUniform(uint32_t bits) { return (double(bits >> 8) + 0.5) * (1.0 / 16777216.0); }

}  // namespace tierflow
