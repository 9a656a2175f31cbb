// job_partition.cpp: the rank boxes of a run (stage::rankBoxes), from --decomp or balanced
// by the targets' estimated hexes; every rank computes the same boxes from the same
// targets, so nothing is sent.
#include <string>

#include "core/errors.h"
#include "dist/decomposition.h"
#include "io/job_stages.h"

namespace hexrefine::io::stage {

Partition rankBoxes(const JobSpec& s, const GridSpec& grid, const RefinementTargets& targets, Comm* comm) {
    const int P = comm ? comm->size() : 1;
    if (s.decomp) {
        const auto& d = *s.decomp;
        const int64_t boxes = int64_t(d[0]) * d[1] * d[2];
        if (boxes != P)
            throw InputError("--decomp " + std::to_string(d[0]) + "," + std::to_string(d[1]) + "," +
                             std::to_string(d[2]) + " makes " + std::to_string(boxes) + " boxes, but the run has " +
                             std::to_string(P) + (P == 1 ? " rank" : " ranks") + "; start it with mpirun -np " +
                             std::to_string(boxes) + " or give a decomposition of " + std::to_string(P));
    }
    Partition part = Partition::whole(grid.dims);
    if (P == 1) return part;
    part.boxes = s.decomp ? dist::regularDecomposition(grid.dims, *s.decomp)
                          : dist::balancedDecomposition(grid.dims, dist::blockWeights(targets), P);
    part.rank = comm->rank();
    part.comm = comm;
    return part;
}

}  // namespace hexrefine::io::stage
