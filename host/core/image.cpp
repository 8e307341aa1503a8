#include "host/core/image.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace tierflow {

ImageDifference imageDifference(const RgbaImage &a, const RgbaImage &b) {
    if (a.width != b.width || a.height != b.height)
        throw std::invalid_argument("imageDifference: " + std::to_string(a.width) + "x" + std::to_string(a.height) +
                                    " against " + std::to_string(b.width) + "x" + std::to_string(b.height));
    ImageDifference difference;
    double sum = 0.0;
    for (size_t i = 0; i < a.pixels.size(); ++i)
        for (int c = 0; c < 4; ++c) {
            // In double, where the difference of two floats is exact.
            const double d = double(a.pixels[i][c]) - double(b.pixels[i][c]);
            sum += d * d;
            // A NaN must not pass as "no difference" (std::max would drop it).
            difference.maxAbs =
                std::isnan(d) ? std::numeric_limits<double>::infinity() : std::max(difference.maxAbs, std::abs(d));
        }
    difference.rms = std::sqrt(sum / double(4 * a.pixels.size()));
    return difference;
}

}  // namespace tierflow
