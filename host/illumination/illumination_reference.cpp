// The double-precision CPU reference of cl/illumination.cl: the same discrete sum (sweep
// geometry, synchronized depth bins, shadow reads and writes, transport along rays, merged
// fragments and bins, shading, compositing), evaluated group by group in sweep order, each ray
// walked in light order as the sweep kernel does, one sweep per light, their colours summed. Kernel and reference differ by float rounding only; any
// change to the kernel's arithmetic must be mirrored here. The volume sampling, table lookup
// and Blinn-Phong helpers repeat host/raycast/raycast_reference.cpp's (file-local there).

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "host/core/camera.h"
#include "host/illumination/illumination.h"
#include "host/illumination/illumination_setup.h"
#include "host/raycast/raycast_setup.h"

namespace tierflow {

namespace {

using namespace raycast_detail;
using namespace illumination_detail;

/// tf_correct_opacity with its explicit ends.
double correct(double alphaPerUnit, double ratio) {
    if (!(alphaPerUnit > 0.0)) return 0.0;
    if (alphaPerUnit >= 1.0) return 1.0;
    return 1.0 - std::pow(1.0 - alphaPerUnit, ratio);
}

/// il_shade for the pass of light `pass` out of `passes`.
glm::dvec3 shade(const Volume &volume, const RaycastSettings &settings,
                 const std::vector<std::array<glm::dvec3, 2>> &lights, size_t pass, size_t passes, glm::dvec3 v,
                 glm::dvec3 color, glm::dvec3 toViewer, glm::dvec3 arriving) {
    const glm::dvec3 unshaded = color * arriving / double(passes);
    if (!settings.shading.enabled) return unshaded;
    glm::dvec3 normal;
    if (!surfaceNormal(volume, v, toViewer, normal)) return unshaded;
    const Shading &shading = settings.shading;
    glm::dvec3 lit = pass == 0 ? shading.ambient * color : glm::dvec3(0.0);
    if (lights.empty())
        lit += blinnPhong(shading, normal, toViewer, toViewer, color, arriving);
    else
        lit += blinnPhong(shading, normal, lights[pass][0], toViewer, color, lights[pass][1] * arriving);
    return lit;
}

glm::dvec4 over(glm::dvec4 front, glm::dvec4 back) { return front + (1.0 - front.a) * back; }

}  // namespace

RgbaImage renderGlobalReference(const Volume &volume, const TransferFunction &transferFunction,
                                const RaycastSettings &settings, const GlobalIlluminationSettings &global,
                                ShadowMapImage *shadowMap) {
    validate(settings);
    const ViewPlane plane = makeViewPlane(settings.camera, settings.width, settings.height);
    const auto box = clippingBox(volume);
    const double step = sampleStep(volume, settings.stepVoxels);
    std::array<double, 2> range;
    const std::vector<glm::vec4> table = bakeTable(volume, transferFunction, range);
    const double scale = tableScale(table, range);
    const glm::dvec4 background = premultiplied(settings.background);
    const auto lights = shadingLights(settings);
    const size_t passes = shadowPassCount(settings);
    // Sum of the passes' colours; the opacity (and the background) from pass 0.
    std::vector<glm::dvec4> sum(size_t(settings.width) * settings.height, glm::dvec4(0.0));
    for (size_t pass = 0; pass < passes; ++pass) {
        const ShadowGeometry g = makeShadowGeometry(plane, settings.width, settings.height, box, settings, step,
                                                    transferFunction.unitDistance, size_t(1) << 32, pass, global);
        const int bins = g.bins;
        const size_t stored = size_t(g.storedBins);
        const int members = g.fragmentsPerArray;
        // [parity][group][stored bin], as the kernels' buffer.
        std::vector<glm::dvec4> shadow(2 * size_t(g.groupCount) * stored, glm::dvec4(0.0));
        auto array = [&](int stepIndex, int group) {
            return shadow.data() + (size_t(stepIndex & 1) * g.groupCount + size_t(group)) * stored;
        };
        // il_read: S at the fractional sample position q, through the stored bins.
        auto read = [&](const glm::dvec4 *from, double q) {
            q = (q + 0.5) / double(g.samplesPerBin) - 0.5;
            if (!(q > -1.0 && q < double(stored))) return glm::dvec4(0.0);
            const double base = std::floor(q);
            const long i0 = long(base);
            const glm::dvec4 a = i0 >= 0 ? from[i0] : glm::dvec4(0.0);
            const glm::dvec4 b = i0 + 1 < long(stored) ? from[i0 + 1] : glm::dvec4(0.0);
            return a + (b - a) * (q - base);
        };
        const int order = g.lightDepth >= 0.0 ? 1 : -1;
        const double lightDepth = std::abs(g.lightDepth);

        for (int s = 0; s < g.majorSize; ++s)
            for (int group = 0; group < g.groupCount; ++group) {
                if (!g.groupInImage(group, s)) continue;
                struct Member {
                    bool inImage = false;
                    int x = 0, y = 0;
                    glm::dvec3 direction{0.0};
                    double cosView = 1.0;
                    glm::dvec4 accumulated{0.0}, upstreamWritten{0.0};
                };
                std::vector<Member> member(static_cast<size_t>(members));
                int inImage = 0;
                for (int m = 0; m < members; ++m) {
                    Member &r = member[size_t(m)];
                    const int fragment = group * members + m;
                    r.inImage = fragment < g.fragmentCount && g.pixel(fragment, s, r.x, r.y);
                    if (!r.inImage) continue;
                    ++inImage;
                    r.direction = plane.rayDirection(r.x + 0.5, r.y + 0.5);
                    r.cosView = glm::dot(r.direction, plane.forward);
                }
                const bool upstream = g.groupInImage(group, s - 1);
                const double rate = g.rate[size_t(s)];
                const glm::dvec4 *previous = array(s - 1, group);
                glm::dvec4 *current = array(s, group);
                glm::dvec4 binSum(0.0);
                int binCount = 0;
                for (int j = 0; j < bins; ++j) {
                    const int k = order > 0 ? j : bins - 1 - j;
                    const double z = g.zNear + (double(k) + 0.5) * g.dz;
                    // "Light transport" of cl/illumination.cl.
                    const double reach = z * lightDepth, budget = g.dz * rate;
                    double keep = 0.0, path = 0.0;
                    glm::dvec4 fromPrevious(0.0);
                    if (reach <= budget) {
                        path = z / rate;
                        if (upstream) fromPrevious = read(previous, double(k) - double(order) * (reach / budget));
                    } else {
                        const double f = budget / reach;
                        keep = 1.0 - f;
                        path = g.dz / lightDepth;
                        if (upstream) fromPrevious = f * read(previous, double(k - order));
                    }
                    glm::dvec4 merged(0.0);
                    for (Member &r : member) {
                        if (!r.inImage) continue;
                        const glm::dvec4 light = keep * r.upstreamWritten + fromPrevious;
                        glm::dvec4 written = light, layer(0.0);
                        const glm::dvec3 p = plane.eye + r.direction * (z / r.cosView);
                        if (glm::all(glm::greaterThanEqual(p, box[0])) && glm::all(glm::lessThanEqual(p, box[1]))) {
                            const glm::dvec3 v = (p - volume.origin) / volume.spacing;
                            const double value = sampleVolume(volume, v);
                            if (!std::isnan(value)) {
                                const glm::dvec4 classified = lookupTable(table, range[0], scale, value);
                                const double alpha = correct(classified.a, g.dz / r.cosView * g.inverseUnit);
                                if (alpha > 0.0) {
                                    const glm::dvec3 color(classified);
                                    const glm::dvec3 arriving =
                                        glm::dvec3(1.0 - light.a) + global.scattering * glm::dvec3(light);
                                    const glm::dvec3 lit =
                                        shade(volume, settings, lights, pass, passes, v, color, -r.direction, arriving);
                                    layer = glm::dvec4(lit * alpha, alpha);
                                    const double alphaLight = correct(classified.a, path * g.inverseUnit);
                                    written = light + (1.0 - light.a) * alphaLight * glm::dvec4(color, 1.0);
                                }
                            }
                        }
                        r.upstreamWritten = written;
                        merged += written;
                        r.accumulated = order > 0 ? over(r.accumulated, layer) : over(layer, r.accumulated);
                    }
                    binSum += merged / double(inImage);
                    ++binCount;
                    const int lastInBin = order > 0 ? g.samplesPerBin - 1 : 0;
                    if (k % g.samplesPerBin == lastInBin || j == bins - 1) {
                        current[k / g.samplesPerBin] = binSum / double(binCount);
                        binSum = glm::dvec4(0.0);
                        binCount = 0;
                    }
                }
                for (const Member &r : member) {
                    if (!r.inImage) continue;
                    glm::dvec4 &pixel = sum[size_t(r.y) * size_t(settings.width) + size_t(r.x)];
                    if (pass == 0)
                        pixel = r.accumulated + (1.0 - r.accumulated.a) * background;
                    else
                        pixel += glm::dvec4(glm::dvec3(r.accumulated), 0.0);
                }
            }
        if (shadowMap && pass == 0) {
            shadowMap->fragments = g.groupCount;
            shadowMap->bins = g.storedBins;
            shadowMap->entries.assign(size_t(g.groupCount) * stored, glm::vec4(0.0f));
            for (int group = 0; group < g.groupCount; ++group) {
                const int last = g.lastStep(group);
                if (last < 0) continue;
                const glm::dvec4 *from = array(last, group);
                for (size_t k = 0; k < stored; ++k) shadowMap->entries[size_t(group) * stored + k] = glm::vec4(from[k]);
            }
        }
    }
    RgbaImage image(settings.width, settings.height);
    for (size_t i = 0; i < sum.size(); ++i) image.pixels[i] = glm::vec4(sum[i]);
    return image;
}

}  // namespace tierflow
