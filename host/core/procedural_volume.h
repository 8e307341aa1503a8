#pragma once
// Procedural stand-ins for data sets the thesis used but Debian does not ship (the other
// generators, marschnerLobb and friends, are declared in host/core/volume.h).

#include "host/core/volume.h"

namespace tierflow {

/// A stand-in for the thesis' 64^3 Stanford dragon (section 6.2.1): a curled, spiked tube with a
/// head on [-1, 1]^3, n^3 samples in [0, 1] (1 on the tube's centre line, falling to 0 at its
/// surface, which is jagged by the spikes), so that its loops and spikes shadow each other as the
/// dragon's do. Deterministic; n in [8, 1024], InputError otherwise.
Volume dragonStandIn(int n = 64);

}  // namespace tierflow
