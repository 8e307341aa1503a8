#pragma once
// What a scene may cost by default. Every key has a range that is valid in principle (100,000
// lights, 1e12 particles per repetition), and a scene within those ranges can still ask for
// hours of work. These limits keep a render well under an hour on a 2-core CPU (PoCL); each
// refusal names the key and the limit, and `tierflow render --no-cost-limit` lifts them all.
// README.md ("Scene files", "Cost limits") documents them for users.

#include "host/core/parameters.h"

namespace tierflow {

struct Scene;

struct SceneCostLimits {
    /// Each light is one more shading term per sample, and with "illumination": "global" one more
    /// sweep of the whole volume with its own shadow map. The committed scenes use one.
    static constexpr int lights = 16;
    /// PBVR generates, projects and depth-tests every particle: on PoCL over 2 cores that is of
    /// the order of 1e7 particles a second, so 2e8 per repetition is about 20 s. The committed
    /// scenes ask for at most 6e7.
    static constexpr double particlesPerRepetition = 2e8;
    /// Each repetition also clears and resolves the subpixel buffers of the whole image.
    static constexpr int repetitions = 1000;
    /// All repetitions together: 1e9 particles, a few minutes at the rate above (committed: 1.2e8).
    static constexpr double particles = 1e9;
    /// Ray casting takes about width x height x (ray length in voxels) / step samples: 2^25 pixels
    /// per unit step (4096 x 4096 at step 0.5, 512 x 512 at step 1/128) is some 1.5e10 samples
    /// through a 256^3 volume, minutes at PoCL's 1e8 a second. The committed scenes ask for 2^19.
    static constexpr double pixelsPerStep = 33554432.0;  // 2^25
};

/// InputError through `document` ("FILE: 'key' ... exceeds the limit ...") for the first limit
/// the scene exceeds.
void checkSceneCost(const Scene &scene, const Parameters &document);

}  // namespace tierflow
