// The "pbvr" object of a mesh scene; README.md ("Scene files") documents it for users.
//
//   "p_max"            particles per repetition by volume, [0, 1e12]
//   "subpixel_level"   l, integer in [1, 16]
//   "repetitions"      R, integer in [1, 100000]
//   "generation"       "rejection" | "transformed"
//   "regrouping"       "off" | "chunks" | "flat"
//   "chunk_size"       K, integer in [1, 2^31 - 1]
//   "depth_weighting"  bool, equation 4.15
//   "seed"             integer in [0, 2^53]
//   "density"          "budget" | "calibrated" (p_max ignored)
//   "classification"   "post" (interpolate the scalar, then classify) | "pre" (classify the
//                      vertices, interpolate colour and opacity) | "late" (classify each pixel's
//                      mean subpixel scalar)
//   "preparation"      "host" | "device" (counts and first packages drawn on the device)
// The defaults are PbvrSettings' (host/pbvr/pbvr.h).

#include "host/pbvr/pbvr.h"

#include "host/core/parameters.h"

#include <limits>

namespace tierflow {

void readPbvrParameters(const Parameters &pbvr, PbvrSettings &settings) {
    // 1e12 particles per repetition: hours on a GPU, and still far from the 2^53 a double counts exactly.
    settings.particleBudget = pbvr.number("p_max", settings.particleBudget, {0.0, 1e12});
    // l = 16 is 256 subpixels of 8 bytes per pixel: 2 KiB, so 512 MiB at 512 x 512.
    settings.subpixelLevel = pbvr.integer("subpixel_level", settings.subpixelLevel, 1, 16);
    settings.repetitions = pbvr.integer("repetitions", settings.repetitions, 1, 100000);
    settings.generation =
        pbvr.choice("generation", settings.generation,
                    {{"rejection", PbvrGeneration::Rejection}, {"transformed", PbvrGeneration::Transformed}});
    settings.regrouping = pbvr.choice(
        "regrouping", settings.regrouping,
        {{"off", PbvrRegrouping::Off}, {"chunks", PbvrRegrouping::Chunks}, {"flat", PbvrRegrouping::Flat}});
    settings.chunkParticles = uint32_t(
        pbvr.integer("chunk_size", int(settings.chunkParticles), 1, std::numeric_limits<int>::max()));
    settings.depthWeighting = pbvr.boolean("depth_weighting", settings.depthWeighting);
    settings.seed = pbvr.count("seed", settings.seed, "an integer in [0, 2^53]");
    settings.density = pbvr.choice("density", settings.density,
                                   {{"budget", PbvrDensity::Budget}, {"calibrated", PbvrDensity::Calibrated}});
    settings.classification = pbvr.choice("classification", settings.classification,
                                          {{"pre", PbvrClassification::Pre},
                                           {"post", PbvrClassification::Post},
                                           {"late", PbvrClassification::Late}});
    settings.preparation = pbvr.choice("preparation", settings.preparation,
                                       {{"host", PbvrPreparation::Host}, {"device", PbvrPreparation::Device}});
}

}  // namespace tierflow
