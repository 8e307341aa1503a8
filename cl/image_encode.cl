// The image's conversion to a file's pixel format on the device, so that 4 or 8 bytes a pixel
// cross the bus instead of 16 (host/core/device_image.h). Each kernel reproduces the host's
// conversion of host/io/image_io.cpp (encodeImage) bit for bit, independent of how the device
// rounds a division or treats subnormals: the pixels are read as bits, the division is
// corrected to the correctly rounded quotient, and the half conversion is OpenEXR's integer
// algorithm (Imath's imath_float_to_half without F16C).
//
// Both kernels: one work-item per pixel; `scale`, where `scaled` is 1, multiplies the pixel
// first (PBVR's mean over its repetitions, the host's sum * (1 / R)).

// A fused multiply-add rounds once where the host rounds twice.
#pragma OPENCL FP_CONTRACT OFF

/// x * 2^64, exact also for a subnormal x on a device that flushes subnormals (the bits are
/// scaled as an integer), and infinite above 2^64, which the callers treat as "at least 1".
inline float tf_times_2_64(uint bits) {
    if ((bits & 0x7F800000u) == 0u) {
        const float magnitude = (float)(bits & 0x007FFFFFu) * 0x1p-85f;  // m 2^-149 2^64
        return (bits & 0x80000000u) ? -magnitude : magnitude;
    }
    return as_float(bits) * 0x1p64f;
}

/// a / b correctly rounded for positive normal b and finite a: OpenCL allows 2.5 ulp for a
/// division; fma's residuals are exact, so the nearest of the neighbours is the quotient (a
/// quotient of floats never lies half-way between two floats).
inline float tf_divide_exactly(float a, float b) {
    float q = a / b;
    if (!isfinite(q)) return q;
    for (int round = 0; round < 4; ++round) {
        const float up = nextafter(q, INFINITY), down = nextafter(q, -INFINITY);
        const float here = fabs(fma(-q, b, a));
        if (fabs(fma(-up, b, a)) < here)
            q = up;
        else if (fabs(fma(-down, b, a)) < here)
            q = down;
        else
            break;
    }
    return q;
}

/// host/io/image_io.cpp's toByte: 0 at or below 0 and for NaN, 255 at or above 1, else
/// lround(v * 255) (round is half away from zero, as lround).
inline uchar tf_to_byte(float value) {
    if (!(value > 0.0f)) return 0;
    if (value >= 1.0f) return 255;
    return (uchar)round(value * 255.0f);
}

inline uint4 tf_scaled_pixel(__global const uint4 *pixels, size_t i, const uint scaled, const float scale) {
    uint4 bits = pixels[i];
    if (scaled) bits = as_uint4(as_float4(bits) * scale);
    return bits;
}

/// PNG: straight alpha, 4 bytes a pixel.
__kernel void image_encode_rgba8(__global const uint4 *pixels, const uint count, const uint scaled, const float scale,
                                 __global uchar4 *out) {
    const size_t i = get_global_id(0);
    if (i >= count) return;
    const uint4 bits = tf_scaled_pixel(pixels, i, scaled, scale);
    // alpha = isfinite(a) ? clamp(a, 0, 1) : 0, on the bits: negative (and -0) gives 0, at or
    // above 1 gives 1, a subnormal stays itself.
    const uint alphaBits = (bits.w & 0x7F800000u) == 0x7F800000u ? 0u
                           : (bits.w & 0x80000000u)              ? 0u
                           : bits.w >= 0x3F800000u               ? 0x3F800000u
                                                                 : bits.w;
    uchar4 byte = (uchar4)(0, 0, 0, 0);
    if (alphaBits != 0u) {
        // Numerator and denominator scaled by 2^64 alike: the quotient is the same number, and
        // both are normal (or the numerator is infinite, its byte 255 as the host's).
        const float alpha = tf_times_2_64(alphaBits);
        byte.x = tf_to_byte(tf_divide_exactly(tf_times_2_64(bits.x), alpha));
        byte.y = tf_to_byte(tf_divide_exactly(tf_times_2_64(bits.y), alpha));
        byte.z = tf_to_byte(tf_divide_exactly(tf_times_2_64(bits.z), alpha));
        // A subnormal alpha times 255 rounds to 0, as on the host.
        byte.w = (alphaBits & 0x7F800000u) == 0u ? 0 : tf_to_byte(as_float(alphaBits));
    }
    out[i] = byte;
}

/// imath_float_to_half (Imath 3, without F16C), on the bits.
inline ushort tf_float_to_half(uint bits) {
    uint ui = bits & ~0x80000000u;
    ushort ret = (ushort)((bits >> 16) & 0x8000u);
    if (ui >= 0x38800000u) {
        if (ui >= 0x7F800000u) {  // infinity or NaN
            ret |= 0x7C00;
            if (ui == 0x7F800000u) return ret;
            const uint m = (ui & 0x7FFFFFu) >> 13;
            return ret | (ushort)m | (ushort)(m == 0u);  // a NaN stays a NaN
        }
        if (ui > 0x477FEFFFu) return ret | 0x7C00;  // too large: infinity
        ui -= 0x38000000u;
        ui = (ui + 0x00000FFFu + ((ui >> 13) & 1u)) >> 13;
        return ret | (ushort)ui;
    }
    if (ui < 0x33000001u) return ret;  // zero, or below half the smallest subnormal half
    const uint e = ui >> 23, shift = 0x7Eu - e, m = 0x800000u | (ui & 0x7FFFFFu), r = m << (32u - shift);
    ret |= (ushort)(m >> shift);
    if (r > 0x80000000u || (r == 0x80000000u && (ret & 1) != 0)) ++ret;
    return ret;
}

/// EXR: premultiplied, 4 halves a pixel.
__kernel void image_encode_half(__global const uint4 *pixels, const uint count, const uint scaled, const float scale,
                                __global ushort4 *out) {
    const size_t i = get_global_id(0);
    if (i >= count) return;
    const uint4 bits = tf_scaled_pixel(pixels, i, scaled, scale);
    out[i] = (ushort4)(tf_float_to_half(bits.x), tf_float_to_half(bits.y), tf_float_to_half(bits.z),
                       tf_float_to_half(bits.w));
}
