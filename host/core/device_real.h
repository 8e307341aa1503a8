#pragma once
// Host-side staging of device buffers whose numbers are float or double, chosen at run time
// (the Dykstra methods run in float32, or float64 where the device has cl_khr_fp64): one byte
// array and the element size, instead of a template instantiated per precision for every caller.

#include <cstddef>
#include <cstring>
#include <vector>

namespace tierflow {

/// Writes `value` as element `index` of `bytes`, rounded to float when realBytes is 4.
inline void storeReal(std::vector<unsigned char> &bytes, size_t realBytes, size_t index, double value) {
    if (realBytes == sizeof(float)) {
        const float v = float(value);
        std::memcpy(&bytes[index * sizeof(float)], &v, sizeof v);
    } else {
        std::memcpy(&bytes[index * sizeof(double)], &value, sizeof value);
    }
}

/// Reads element `index` of `bytes` (float when realBytes is 4, else double).
inline double loadReal(const std::vector<unsigned char> &bytes, size_t realBytes, size_t index) {
    if (realBytes == sizeof(float)) {
        float v;
        std::memcpy(&v, &bytes[index * sizeof(float)], sizeof v);
        return v;
    }
    double v;
    std::memcpy(&v, &bytes[index * sizeof(double)], sizeof v);
    return v;
}

}  // namespace tierflow
