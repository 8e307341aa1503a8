#pragma once
// The second formulation of the lifted Mumford-Shah problem: no inner loop. Following the
// Lagrange-multiplier form of Strekalovskiy, Chambolle and Cremers (CVPR 2012; also Chambolle and
// Pock 2011, section 6.3), each range set's constraint |sum_{k=k1..k2} psi^x_k| <= nu_K is split
// by a new dual 2-vector s_{k1k2} with |s| <= nu_K and the coupling s_{k1k2} = sum_{k1..k2} psi^x_k,
// enforced by a primal multiplier mu_{k1k2}:
//   min_{v in C, mu} max_{psi in P, |s| <= nu_K}  <Dv, psi> + sum_{k1<=k2} <mu_{k1k2}, s_{k1k2} - sum_{k1..k2} psi^x_k>
// (P: the parabola sets, C: host/mumford_shah/mumford_shah_grid.h's primal constraints). Maximising over s and
// psi with mu free restores psi in K, so the saddle points' v are those of the Dykstra form. Every
// step is closed form (parabola and disk projections), at the price of L(L+1) more numbers per
// pixel for mu and for s, and of more iterations. Steps: the diagonal preconditioning of Pock and
// Chambolle (ICCV 2011, alpha = 1), since the coupling's row and column sums grow with the range
// lengths: sigma = 1 / (row sum of |K|), tau = 1 / (column sum of |K|).
//
// Here to cross-check the main solver (tests/test_mumford_shah.cpp): same discrete problem, same
// parameter mapping, an independent route to its solution, which it reaches (lifted v within 1e-4
// RMS on the test problems) in 4 to 35 times the Dykstra form's iterations. Double, on the host.

#include "host/mumford_shah/mumford_shah.h"
#include "host/mumford_shah/mumford_shah_grid.h"

namespace tierflow::mumford_shah_detail {

MumfordShahResult solveLagrange(const ChannelImage &f, const Grid &grid, const MumfordShahParameters &parameters,
                                const MumfordShahSettings &settings);

}  // namespace tierflow::mumford_shah_detail
