// Philox-4x32-10, the project's counter-based generator: the same rounds as host/core/philox.h,
// so a stream drawn on the device equals the host's. Prepended to the kernels that draw from it
// (cl/pbvr.cl, cl/raycast.cl's ray-start jitter); needs nothing before it.

inline uint4 tf_philox4x32_10(uint4 counter, uint2 key) {
    for (int round = 0; round < 10; ++round) {
        if (round > 0) {
            key.x += 0x9E3779B9u;
            key.y += 0xBB67AE85u;
        }
        // The 64-bit product rather than mul_hi: the same bits, and PoCL's CPU device drew the
        // PBVR counts of 1.17M cells about 2x faster so (mul_hi is not vectorised there); GPUs
        // compile both to one wide multiply.
        const ulong p0 = (ulong)0xD2511F53u * counter.x, p1 = (ulong)0xCD9E8D57u * counter.z;
        const uint hi0 = (uint)(p0 >> 32), lo0 = (uint)p0;
        const uint hi1 = (uint)(p1 >> 32), lo1 = (uint)p1;
        counter = (uint4)(hi1 ^ counter.y ^ key.x, lo1, hi0 ^ counter.w ^ key.y, lo0);
    }
    return counter;
}

/// ((bits >> 8) + 0.5) / 2^24, in (0, 1) (uniform24 on the host; see there for its last bit).
inline float tf_uniform24(uint bits) { return ((float)(bits >> 8) + 0.5f) * (1.0f / 16777216.0f); }

/// ((bits >> 9) + 0.5) / 2^23, in (0, 1), exact in float (uniform23 on the host).
inline float tf_uniform23(uint bits) { return ((float)(bits >> 9) + 0.5f) * (1.0f / 8388608.0f); }
