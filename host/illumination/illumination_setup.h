#pragma once
// Internal to the global illumination renderer: the sweep geometry that the device side
// (illumination.cpp) and the double reference (illumination_reference.cpp) must share. The
// model it parameterises is defined at the top of cl/illumination.cl.

#include <glm/glm.hpp>

#include <algorithm>
#include <array>
#include <vector>

#include "host/core/camera.h"
#include "host/illumination/illumination.h"

namespace tierflow::illumination_detail {

/// Below this length of the light's unit direction projected on the view plane the light is
/// taken as along the view axis: the sweep runs along +x and the lateral rate is 0, so light
/// travels along each ray's own samples only (cl/illumination.cl, "Light transport"). Lights
/// just off the axis have a rate proportional to the projection and converge to that image, so
/// the rule only fixes which scan order is used, never a jump in the image.
constexpr double kAlignedProjection = 1e-9;

struct ShadowGeometry {
    glm::dvec3 light{0.0, 0.0, -1.0};  ///< unit direction the pass's light travels
    double lightDepth = 0.0;           ///< light . forward: bins advanced per unit of light travel * dz
    glm::dvec2 sweep{1.0, 0.0};        ///< unit scan direction in pixel coordinates (x right, y down)
    bool aligned = false;              ///< the fallback direction was used
    bool majorIsX = true;              ///< fragments step one pixel along x per scan-line advance
    int majorSign = 1;                 ///< +1: steps run from pixel 0 upwards along the major axis
    int majorSize = 1, minorSize = 1;  ///< image extent along the major and minor axis
    std::vector<int> offsets;          ///< per step: Bresenham minor offset, offsets[0] = 0
    std::vector<double> rate;          ///< per step: the light's lateral rate (cl/illumination.cl), 0 on the axis
    int fragmentBase = 0;              ///< minor coordinate of fragment 0 at step 0
    int fragmentCount = 1;
    int fragmentsPerArray = 1;         ///< adjacent fragments sharing one shadow array (and package)
    int groupCount = 1;                ///< ceil(fragmentCount / fragmentsPerArray): shadow arrays
    double zNear = 0.0, zFar = 0.0;    ///< view-depth range of the box (eq 3.6's planes)
    double dz = 1.0;                   ///< depth between shadow bins (eq 3.8's z0)
    int bins = 1;                      ///< eq 3.7: samples per ray
    int samplesPerBin = 1;             ///< ray samples per stored shadow bin (1 / shadow resolution)
    int storedBins = 1;                ///< ceil(bins / samplesPerBin): stored bins per shadow array
    double inverseUnit = 1.0;          ///< 1 / TransferFunction::unitDistance

    /// The pixel of `fragment` at `step`; false when it lies outside the image (or the step
    /// outside the sweep).
    bool pixel(int fragment, int step, int &x, int &y) const {
        if (step < 0 || step >= majorSize) return false;
        const int major = majorSign > 0 ? step : majorSize - 1 - step;
        const int minor = fragment + fragmentBase + offsets[size_t(step)];
        if (minor < 0 || minor >= minorSize) return false;
        x = majorIsX ? major : minor;
        y = majorIsX ? minor : major;
        return true;
    }
    /// Some fragment of `group` has its pixel in the image at `step`.
    bool groupInImage(int group, int step) const {
        int x = 0, y = 0;
        for (int m = 0; m < fragmentsPerArray; ++m) {
            const int fragment = group * fragmentsPerArray + m;
            if (fragment < fragmentCount && pixel(fragment, step, x, y)) return true;
        }
        return false;
    }
    /// The first step at which `group` is in the image, or -1.
    int firstStep(int group) const;
    /// The last step at which `group` is in the image, or -1.
    int lastStep(int group) const;
};

/// Fails with an InputError unless the settings' merges and package shape are in range.
void validate(const GlobalIlluminationSettings &global);

/// One sweep per light: max(1, settings.lights.size()) (the headlight when there is none).
inline size_t shadowPassCount(const RaycastSettings &settings) { return std::max<size_t>(1, settings.lights.size()); }

/// The geometry of the sweep for settings.lights[light] (the headlight when there is none).
/// Fails with an InputError when the shadow buffers (2 * groups * storedBins float4) would exceed
/// `maxBytes`, naming the step.
ShadowGeometry makeShadowGeometry(const ViewPlane &plane, int width, int height, const std::array<glm::dvec3, 2> &box,
                                  const RaycastSettings &settings, double step, double unitDistance,
                                  size_t maxBytes, size_t light = 0,
                                  const GlobalIlluminationSettings &global = GlobalIlluminationSettings());

}  // namespace tierflow::illumination_detail
