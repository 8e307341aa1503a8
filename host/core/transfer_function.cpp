#include "host/core/transfer_function.h"

#include "host/core/input_error.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace tierflow {

namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string &origin, const std::string &what) {
    throw InputError(origin + ": " + what);
}

/// Reads `key` as a flat list of finite numbers whose length is a positive multiple of 4.
std::vector<double> readQuadruples(const json &preset, const char *key, const std::string &origin) {
    const json &list = preset.at(key);
    if (!list.is_array())
        fail(origin, std::string("'") + key + "' is not an array");
    if (list.empty() || list.size() % 4 != 0)
        fail(origin, std::string("'") + key + "' has " + std::to_string(list.size()) +
                         " values, expected a positive multiple of 4");
    std::vector<double> values;
    values.reserve(list.size());
    for (size_t i = 0; i < list.size(); ++i) {
        if (!list[i].is_number())
            fail(origin, std::string("'") + key + "'[" + std::to_string(i) + "] is not a number");
        const double value = list[i].get<double>();
        // JSON has no NaN literal, but a number too large for a double parses to infinity.
        if (!std::isfinite(value))
            fail(origin, std::string("'") + key + "'[" + std::to_string(i) + "] is not finite");
        values.push_back(value);
    }
    return values;
}

void requireUnitInterval(double value, const char *key, size_t index, const char *what, const std::string &origin) {
    if (value < 0.0 || value > 1.0)
        fail(origin, std::string("'") + key + "'[" + std::to_string(index) + "] (" + what + ") is " +
                         std::to_string(value) + ", outside [0, 1]");
}

void requireNonDecreasing(double previous, double current, const char *key, size_t index,
                          const std::string &origin) {
    if (current < previous)
        fail(origin, std::string("'") + key + "'[" + std::to_string(index) + "] (x = " + std::to_string(current) +
                         ") is smaller than the previous x = " + std::to_string(previous) +
                         "; points must be sorted");
}

/// Piecewise-linear interpolation over points sorted by x, clamped to the end values. At a
/// repeated x (a step) the later point wins, so the function is continuous from the right.
template <typename Point, typename Value>
Value interpolate(const std::vector<Point> &points, double s, Value Point::*member) {
    if (s <= points.front().x)
        return points.front().*member;
    if (s >= points.back().x)
        return points.back().*member;
    const auto upper = std::upper_bound(points.begin(), points.end(), s,
                                        [](double value, const Point &point) { return value < point.x; });
    const Point &right = *upper;
    const Point &left = *(upper - 1);
    // upper_bound guarantees left.x <= s < right.x, so the width is positive.
    const double t = (s - left.x) / (right.x - left.x);
    return left.*member + (right.*member - left.*member) * t;
}

}  // namespace

glm::dvec4 TransferFunction::evaluate(double s) const {
    if (std::isnan(s))
        return glm::dvec4(0.0);  // NaN samples are treated as empty space rather than poisoning the ray
    const glm::dvec3 rgb = interpolate(color, s, &ColorPoint::rgb);
    const double alpha = interpolate(opacity, s, &OpacityPoint::alpha);
    return glm::dvec4(rgb, alpha);
}

std::array<double, 2> TransferFunction::range() const {
    return {std::min(color.front().x, opacity.front().x), std::max(color.back().x, opacity.back().x)};
}

std::vector<glm::vec4> TransferFunction::bake(int entries, double lo, double hi) const {
    if (entries < 1)
        throw std::invalid_argument("TransferFunction::bake: entries must be at least 1");
    if (!std::isfinite(lo) || !std::isfinite(hi))
        throw std::invalid_argument("TransferFunction::bake: range must be finite");
    std::vector<glm::vec4> table(static_cast<size_t>(entries));
    for (int i = 0; i < entries; ++i) {
        // Inclusive ends: entry 0 is lo and the last entry is hi, matching linear lookup on the device.
        const double t = entries == 1 ? 0.0 : double(i) / double(entries - 1);
        table[size_t(i)] = glm::vec4(evaluate(lo + (hi - lo) * t));
    }
    return table;
}

double correctOpacity(double alphaPerUnit, double step, double unitDistance) {
    // 1 - (1 - a)^(step / unit) written as -expm1(ratio * log1p(-a)): for tiny steps or tiny
    // opacities the direct form loses every digit to the subtraction from 1.
    if (std::isnan(alphaPerUnit) || std::isnan(step) || std::isnan(unitDistance))
        return std::numeric_limits<double>::quiet_NaN();
    if (alphaPerUnit <= 0.0 || step <= 0.0)
        return 0.0;
    if (alphaPerUnit >= 1.0)
        return 1.0;  // log1p(-1) = -inf; the explicit case also avoids 0 * inf for a zero ratio
    const double ratio = step / unitDistance;
    return -std::expm1(ratio * std::log1p(-alphaPerUnit));
}

TransferFunction parseTransferFunction(const std::string &text, const std::string &origin) {
    json document;
    try {
        document = json::parse(text);
    } catch (const json::exception &error) {
        fail(origin, std::string("invalid JSON: ") + error.what());
    }
    // ParaView exports a list of presets; a hand-written file may hold just one.
    if (document.is_array()) {
        if (document.empty())
            fail(origin, "the preset list is empty");
        document = document[0];
    }
    if (!document.is_object())
        fail(origin, "expected a ParaView preset object or a list of them");

    TransferFunction function;
    function.name = document.contains("Name") && document["Name"].is_string() ? document["Name"].get<std::string>()
                                                                              : std::string();

    if (!document.contains("RGBPoints"))
        fail(origin, "missing 'RGBPoints' (indexed/categorical presets are not supported)");
    const std::vector<double> rgbPoints = readQuadruples(document, "RGBPoints", origin);
    for (size_t i = 0; i < rgbPoints.size(); i += 4) {
        if (i > 0)
            requireNonDecreasing(rgbPoints[i - 4], rgbPoints[i], "RGBPoints", i, origin);
        for (size_t c = 1; c < 4; ++c)
            requireUnitInterval(rgbPoints[i + c], "RGBPoints", i + c, "colour", origin);
        function.color.push_back({rgbPoints[i], glm::dvec3(rgbPoints[i + 1], rgbPoints[i + 2], rgbPoints[i + 3])});
    }

    if (document.contains("Points")) {
        // Each point is x, opacity, midpoint, sharpness. OpacityPoint holds no midpoint or
        // sharpness, so they are checked for being numbers and then ignored: opacity is linear
        // between points, which is ParaView's own result for its default midpoint 0.5, sharpness 0.
        const std::vector<double> points = readQuadruples(document, "Points", origin);
        for (size_t i = 0; i < points.size(); i += 4) {
            if (i > 0)
                requireNonDecreasing(points[i - 4], points[i], "Points", i, origin);
            requireUnitInterval(points[i + 1], "Points", i + 1, "opacity", origin);
            function.opacity.push_back({points[i], points[i + 1]});
        }
    } else {
        // Colour-only presets (most of ParaView's) still need an opacity: a ramp over the colour range.
        function.opacity.push_back({function.color.front().x, 0.0});
        function.opacity.push_back({function.color.back().x, 1.0});
    }

    if (document.contains("OpacityUnitDistance")) {
        const json &unit = document["OpacityUnitDistance"];
        if (!unit.is_number() || !std::isfinite(unit.get<double>()) || !(unit.get<double>() > 0.0))
            fail(origin, "'OpacityUnitDistance' must be a number > 0, got " + unit.dump());
        function.unitDistance = unit.get<double>();
    }
    return function;
}

TransferFunction readTransferFunction(const std::filesystem::path &file) {
    std::ifstream stream(file, std::ios::binary);
    if (!stream)
        fail(file.string(), "cannot open transfer function file");
    std::ostringstream text;
    text << stream.rdbuf();
    if (stream.bad())
        fail(file.string(), "cannot read transfer function file");
    TransferFunction function = parseTransferFunction(text.str(), file.string());
    if (function.name.empty())
        function.name = file.stem().string();
    return function;
}

}  // namespace tierflow
