#pragma once
// A 1D transfer function: colour and opacity as piecewise-linear functions of the scalar,
// read from ParaView's colormap preset JSON ("RGBPoints": x r g b ..., "Points": x a mid sharp ...).
// Opacity is given per unit distance (like VTK's scalar opacity unit distance): a sample taken
// with step length s has opacity 1 - (1 - a)^(s / unitDistance), so the step changes accuracy,
// not appearance.

#include <glm/glm.hpp>

#include <array>
#include <filesystem>
#include <string>
#include <vector>

namespace tierflow {

struct TransferFunction {
    struct ColorPoint {
        double x;
        glm::dvec3 rgb;
    };
    struct OpacityPoint {
        double x;
        double alpha;
    };
    std::vector<ColorPoint> color;      ///< sorted by x, at least one
    std::vector<OpacityPoint> opacity;  ///< sorted by x, at least one
    double unitDistance = 1.0;          ///< world length over which `alpha` applies
    std::string name;

    /// Colour (rgb) and opacity per unit distance at scalar s; clamps outside the points' range.
    glm::dvec4 evaluate(double s) const;
    /// The scalar range covered by the points (union of colour and opacity ranges).
    std::array<double, 2> range() const;
    /// `entries` samples of evaluate() evenly over [lo, hi] (inclusive ends), as float RGBA,
    /// for a device lookup table with linear interpolation between entries.
    std::vector<glm::vec4> bake(int entries, double lo, double hi) const;
};

/// Opacity of one step of length `step` for an opacity `alphaPerUnit` given per `unitDistance`.
double correctOpacity(double alphaPerUnit, double step, double unitDistance);

/// Reads a ParaView preset file (a JSON array of presets, the first is used, or one object).
/// Unknown keys are ignored as ParaView does, but a missing RGBPoints, an odd-length list,
/// unsorted or NaN points, or opacities outside [0,1] are an InputError naming the file.
TransferFunction readTransferFunction(const std::filesystem::path &file);
/// The same from JSON text; `origin` names the source in errors.
TransferFunction parseTransferFunction(const std::string &json, const std::string &origin);

}  // namespace tierflow
