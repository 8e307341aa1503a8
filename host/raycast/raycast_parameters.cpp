// The ray caster's scene keys; README.md ("Scene files") documents them for users.
//
//   "step"               sampling distance along rays in units of the smallest voxel spacing,
//                        [0.001, 100].
//   "early_termination"  stop a ray once its opacity reaches this, (0, 1] (1 = never stop early).
//   "shading"            true | false, or {"enabled", "ambient" [0, 10], "diffuse" [0, 10],
//                        "specular" [0, 10], "shininess" [0, 10000]} (Phong, gradient as normal).
//   "lights"             [{"direction": [3] non-zero, normalised on load, the direction the light
//                        travels; "color": [3] each in [0, 1]; "intensity": [0, 1000]}, ...].
//                        Absent or empty: one headlight along the view direction.
//   "packages"           work package shape: "tiles" | "rays".
//   "tile_size"          tile edge in pixels, integer in [1, 32].
//   "packet_width"       rays a work-item marches together as vectors (tiles layout): 1, 4, 8, 16.
//   "empty_space_skipping"  true | false: step over blocks the transfer function makes
//                        transparent (the same image; off to measure what it saves).
//   "jitter"             true | false: ray-start jitter within the first step.
//   "seed"               integer in [0, 2^53]: the jitter's stream; same seed, same image.
//   "gradients"          "per_sample" | "cached": the shading gradient per sample or once per volume.
//   "opacity_correction" "per_sample" | "table": the step's opacity correction per sample or baked
//                        into the transfer-function table once per frame.
//   "samples"            "float" | "unorm16" | "auto": the volume on the devices as float or
//                        16-bit samples; auto: 16 bits where exact (host/raycast/volume_samples.h).
// The defaults are RaycastSettings', Shading's and DirectionalLight's (host/raycast/raycaster.h).

#include "host/raycast/raycaster.h"

#include "host/core/parameters.h"

#include <cmath>

namespace tierflow {

namespace {

Shading readShading(const Parameters &scene, Shading shading) {
    if (scene.isBoolean("shading")) {
        shading.enabled = scene.boolean("shading", shading.enabled);
        return shading;
    }
    if (!scene.has("shading")) return shading;
    if (!scene.isObject("shading")) scene.failValue("shading", "true, false or an object");
    const Parameters object = scene.object("shading");
    shading.enabled = object.boolean("enabled", shading.enabled);
    shading.ambient = object.number("ambient", shading.ambient, {0.0, 10.0});
    shading.diffuse = object.number("diffuse", shading.diffuse, {0.0, 10.0});
    shading.specular = object.number("specular", shading.specular, {0.0, 10.0});
    shading.shininess = object.number("shininess", shading.shininess, {0.0, 10000.0});
    return shading;
}

DirectionalLight readLight(const Parameters &entry) {
    DirectionalLight light;
    if (entry.has("direction")) {
        const glm::dvec3 direction = entry.vector3("direction", light.direction);
        const double length = glm::length(direction);
        if (!(length > 0.0) || !std::isfinite(length)) entry.failValue("direction", "a non-zero direction");
        light.direction = direction / length;
    }
    light.color = entry.vector3("color", light.color, {0.0, 1.0});
    light.intensity = entry.number("intensity", light.intensity, {0.0, 1000.0});
    return light;
}

}  // namespace

void readRaycastParameters(const Parameters &scene, RaycastSettings &settings) {
    settings.stepVoxels = scene.number("step", settings.stepVoxels, {kMinStepVoxels, kMaxStepVoxels});
    settings.earlyTermination = scene.number("early_termination", settings.earlyTermination, {0.0, 1.0, true, false});
    settings.shading = readShading(scene, settings.shading);
    if (scene.has("lights")) {
        settings.lights.clear();
        for (const Parameters &entry : scene.objects("lights", "an array of light objects"))
            settings.lights.push_back(readLight(entry));
    }
    settings.layout = scene.choice("packages", settings.layout,
                                   {{"tiles", PackageLayout::Tiles}, {"rays", PackageLayout::Rays}});
    settings.tileSize = scene.integer("tile_size", settings.tileSize, 1, 32);
    settings.packetWidth = scene.integer("packet_width", settings.packetWidth, 1, 16);
    if (settings.packetWidth != 1 && settings.packetWidth != 4 && settings.packetWidth != 8 && settings.packetWidth != 16)
        scene.failValue("packet_width", "1, 4, 8 or 16");
    settings.emptySpaceSkipping = scene.boolean("empty_space_skipping", settings.emptySpaceSkipping);
    settings.jitter = scene.boolean("jitter", settings.jitter);
    settings.seed = scene.count("seed", settings.seed, "an integer in [0, 2^53]");
    settings.gradients = scene.choice("gradients", settings.gradients,
                                      {{"per_sample", GradientMode::PerSample}, {"cached", GradientMode::Cached}});
    settings.samples = scene.choice("samples", settings.samples,
                                    {{"float", SampleFormat::Float}, {"unorm16", SampleFormat::Unorm16},
                                     {"auto", SampleFormat::Auto}});
    settings.opacityCorrection =
        scene.choice("opacity_correction", settings.opacityCorrection,
                     {{"per_sample", OpacityCorrection::PerSample}, {"table", OpacityCorrection::Table}});
}

}  // namespace tierflow
