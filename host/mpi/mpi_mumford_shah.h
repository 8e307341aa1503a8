#pragma once
// The Mumford-Shah solver over MPI ranks (README "Running under MPI"): the image in horizontal
// bands of whole rows, one per rank, each holding one halo row of its neighbours above and below.
// Every iteration exchanges the halos where the stencils reach across a band's edge (MPI_Sendrecv):
// vbar before the dual step (D's forward y-difference of a band's last row needs the next row),
// psi after the projection (D^T's backward difference of a band's first row needs the row
// above), and on residual iterations the primal change. So every pixel sees exactly the values of
// the single-domain solve, unlike the device method's overlapping bands (solved independently and
// cut, an approximation near the cuts); the residuals are summed over the ranks (MPI_Allreduce).
// The cpu method (double on the host) or the device method (float, pixel-major, the halo rows
// read back and written between its launches; over the rank's devices in bands of their own,
// with the same exchange among them) in each band; rank 0 recovers u and the edges.

#include "host/mpi/mpi_ranks.h"
#include "host/mumford_shah/mumford_shah.h"

namespace tierflow {

/// Collective. `f` the whole image on every rank (each rank uses its band and halos); the result
/// (u, edges, lifted v) is complete on rank 0 only; iterations, residuals and sweeps on every
/// rank. InputError for the lagrange method, fewer rows than ranks, or the device method without
/// `executor`.
MumfordShahResult solveMumfordShahOverRanks(Ranks &ranks, const ChannelImage &f, const MumfordShahParameters &parameters,
                                            const MumfordShahSettings &settings, Executor *executor = nullptr);

}  // namespace tierflow
