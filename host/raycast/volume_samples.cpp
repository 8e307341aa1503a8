// The volume as 16-bit samples (see volume_samples.h).

#include "host/raycast/volume_samples.h"

#include <algorithm>
#include <cmath>

namespace tierflow::raycast_detail {

float Unorm16Samples::decode(uint16_t code) const {
    // volatile keeps the product a separately rounded float: the kernels compile with
    // FP_CONTRACT OFF, and a fused multiply-add here would round differently.
    volatile float product = float(code) * step;
    return lo + product;
}

namespace {

bool integersOfSixteenBits(ScalarType type) {
    return type == ScalarType::UInt8 || type == ScalarType::Int8 || type == ScalarType::UInt16 ||
           type == ScalarType::Int16;
}

bool allIntegers(const Volume &volume) {
    return std::all_of(volume.values.begin(), volume.values.end(),
                       [](float value) { return std::isnan(value) || (std::isfinite(value) && std::nearbyint(value) == value); });
}

}  // namespace

bool samplesAreExactIn16Bits(const Volume &volume) {
    if (!integersOfSixteenBits(volume.storedType)) return false;
    const std::array<float, 2> range = volume.range();
    return double(range[1]) - double(range[0]) <= double(kLargestCode) && allIntegers(volume);
}

SampleFormat resolveSampleFormat(SampleFormat format, const Volume &volume) {
    if (format != SampleFormat::Auto) return format;
    return samplesAreExactIn16Bits(volume) ? SampleFormat::Unorm16 : SampleFormat::Float;
}

Unorm16Samples quantiseSamples(const Volume &volume) {
    Unorm16Samples samples;
    const std::array<float, 2> range = volume.range();
    const double span = double(range[1]) - double(range[0]);
    const bool unitStep = span <= double(kLargestCode) && allIntegers(volume);
    samples.lo = range[0];
    samples.step = unitStep ? 1.0f : float(span / double(kLargestCode));  // 0 for a constant volume
    samples.codes.resize(volume.values.size());
    for (size_t i = 0; i < volume.values.size(); ++i) {
        const float value = volume.values[i];
        if (std::isnan(value)) {
            samples.codes[i] = kMissingSample;
            continue;
        }
        // In double: (value - lo) / step is exact for integers and at most half a code off otherwise.
        const double code = samples.step > 0.0f ? std::round((double(value) - samples.lo) / samples.step) : 0.0;
        samples.codes[i] = uint16_t(std::clamp(code, 0.0, double(kLargestCode)));
    }
    return samples;
}

}  // namespace tierflow::raycast_detail
