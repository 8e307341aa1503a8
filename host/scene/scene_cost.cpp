#include "host/scene/scene_cost.h"

#include <cstdio>
#include <string>

#include "host/scene/scene.h"

namespace tierflow {

namespace {

std::string number(double value) {
    char text[32];
    std::snprintf(text, sizeof text, "%.15g", value);
    return text;
}

[[noreturn]] void refuse(const Parameters &document, const std::string &key, const std::string &what,
                         double limit, const std::string &overrideKey) {
    document.fail("'" + key + "' " + what + " exceeds the cost limit of " + number(limit) +
                  " (see README, 'Cost limits'; tierflow render --no-cost-limit lifts it)" +
                  document.overrideNote(overrideKey));
}

}  // namespace

void checkSceneCost(const Scene &scene, const Parameters &document) {
    using Limits = SceneCostLimits;
    if (scene.mesh) {
        const PbvrSettings &pbvr = scene.pbvr;
        if (pbvr.particleBudget > Limits::particlesPerRepetition)
            refuse(document, "pbvr.p_max", number(pbvr.particleBudget), Limits::particlesPerRepetition, "pbvr.p_max");
        if (pbvr.repetitions > Limits::repetitions)
            refuse(document, "pbvr.repetitions", std::to_string(pbvr.repetitions), Limits::repetitions,
                   "pbvr.repetitions");
        const double particles = pbvr.particleBudget * double(pbvr.repetitions);
        if (particles > Limits::particles)
            refuse(document, "pbvr.p_max", "x 'pbvr.repetitions' = " + number(particles) + " particles",
                   Limits::particles, "pbvr");
        return;  // a mesh scene does not cast rays: the keys below are checked but unused
    }
    const RaycastSettings &view = scene.raycast;
    if (int(view.lights.size()) > Limits::lights)
        refuse(document, "lights", "has " + std::to_string(view.lights.size()) + " lights, which", Limits::lights,
               "lights");
    const double pixelsPerStep = double(view.width) * double(view.height) / view.stepVoxels;
    if (pixelsPerStep > Limits::pixelsPerStep)
        refuse(document, "image", "width x height / 'step' = " + number(pixelsPerStep), Limits::pixelsPerStep,
               "image");
}

}  // namespace tierflow
