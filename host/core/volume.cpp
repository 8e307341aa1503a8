#include "host/core/volume.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace tierflow {

std::string to_string(ScalarType type) {
    switch (type) {
    case ScalarType::UInt8: return "uint8";
    case ScalarType::Int8: return "int8";
    case ScalarType::UInt16: return "uint16";
    case ScalarType::Int16: return "int16";
    case ScalarType::UInt32: return "uint32";
    case ScalarType::Int32: return "int32";
    case ScalarType::Float32: return "float32";
    case ScalarType::Float64: return "float64";
    }
    return "unknown";
}

size_t scalarBytes(ScalarType type) {
    switch (type) {
    case ScalarType::UInt8:
    case ScalarType::Int8: return 1;
    case ScalarType::UInt16:
    case ScalarType::Int16: return 2;
    case ScalarType::UInt32:
    case ScalarType::Int32:
    case ScalarType::Float32: return 4;
    case ScalarType::Float64: return 8;
    }
    return 0;
}

std::array<float, 2> Volume::range() const {
    float lowest = std::numeric_limits<float>::infinity();
    float highest = -std::numeric_limits<float>::infinity();
    for (float value : values) {
        // NaN marks missing samples and infinities would swamp a transfer-function range.
        if (!std::isfinite(value)) continue;
        lowest = std::min(lowest, value);
        highest = std::max(highest, value);
    }
    if (lowest > highest) return {0.0f, 0.0f};
    return {lowest, highest};
}

}  // namespace tierflow
