#pragma once
// The project's counter-based generator: Philox-4x32-10 (Salmon et al., "Parallel random numbers:
// as easy as 1, 2, 3", SC 2011), the same rounds as cl/philox.cl. A stream's numbers are a pure
// function of (key, counter), so an image that draws from it depends neither on the schedule nor
// the device. Written out by hand: no Debian library offers Philox with a device twin whose
// rounds must match bit for bit. Used by PBVR (host/pbvr/pbvr_rng.h) and the ray caster's
// ray-start jitter.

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

/// The key of a 64-bit seed.
inline std::array<uint32_t, 2> philoxKey(uint64_t seed) { return {uint32_t(seed), uint32_t(seed >> 32)}; }

/// ((bits >> 8) + 0.5) / 2^24, in (0, 1) (tf_uniform24 in cl/philox.cl). Below 0.5 it is exact in
/// float; above, (bits >> 8) + 0.5 needs 25 bits and the device's float rounds it to even, so
/// host and device may differ in the last bit there. uniform23 is exact everywhere.
inline double uniform24(uint32_t bits) { return (double(bits >> 8) + 0.5) * (1.0 / 16777216.0); }

/// ((bits >> 9) + 0.5) / 2^23, in (0, 1) and exactly representable in float, so host and device
/// see the same value (tf_uniform23 in cl/philox.cl).
inline double uniform23(uint32_t bits) { return (double(bits >> 9) + 0.5) * (1.0 / 8388608.0); }

}  // namespace tierflow
