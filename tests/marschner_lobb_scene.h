#pragma once
// The shaded Marschner-Lobb scene that the ray caster's and the global illuminator's tests share:
// a ramp transfer function (transparent to dense over [0.4, 1], so most rays stay short of
// saturation and every sample matters) and a key and a fill light from different sides.

#include <glm/glm.hpp>

#include <vector>

#include "host/raycast/raycaster.h"
#include "host/core/transfer_function.h"

inline tierflow::TransferFunction marschnerLobbTransferFunction() {
    tierflow::TransferFunction tf;
    tf.color = {{0.0, glm::dvec3(0.2, 0.3, 1.0)}, {0.5, glm::dvec3(0.9, 0.9, 0.2)}, {1.0, glm::dvec3(1.0, 0.2, 0.1)}};
    tf.opacity = {{0.0, 0.0}, {0.4, 0.0}, {0.6, 0.5}, {1.0, 0.9}};
    tf.unitDistance = 0.1;
    return tf;
}

/// A white key light from the upper front and a dimmer bluish fill from the other side.
inline std::vector<tierflow::DirectionalLight> keyAndFillLights() {
    tierflow::DirectionalLight key;
    key.direction = glm::normalize(glm::dvec3(-1.0, -1.0, -0.5));
    tierflow::DirectionalLight fill;
    fill.direction = glm::normalize(glm::dvec3(1.0, 0.3, -1.0));
    fill.color = glm::dvec3(0.6, 0.7, 1.0);
    fill.intensity = 0.5;
    return {key, fill};
}

/// The shaded scene: an oblique camera at distance 3.9 from the volume's centre, a translucent
/// background and the two lights.
inline tierflow::RaycastSettings shadedMarschnerLobbSettings(int width, int height) {
    tierflow::RaycastSettings settings;
    settings.camera.eye = glm::dvec3(2.2, 1.6, 2.8);
    settings.camera.target = glm::dvec3(0.0);
    settings.camera.fovYDegrees = 40.0;
    settings.width = width;
    settings.height = height;
    settings.background = glm::dvec4(0.1, 0.2, 0.3, 0.8);
    settings.lights = keyAndFillLights();
    return settings;
}
