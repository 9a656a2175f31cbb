// validate_parts.h: --validate over the ranks' parts, without joining the mesh.
//
// Each rank validates its part (core/validate.h) with its neighbours' nodes, and the
// faces between ranks are matched across the cut (dist/cut_faces.h): a face there with
// no partner on any rank is an open face, as it would be in the joined mesh. Unused
// nodes are counted by their owners, after every rank has said which of the others'
// nodes its hexes use. The counts, the scaled Jacobian's figures (core/validate.h:
// QualitySums) and the exact volume sum are reduced on rank 0 into exactly the serial
// run's figures. Shared faces' orientation is checked on each rank, not across the
// cut, and with problems the listed examples are the first few of each rank's, by rank.
// Collective; a plain run is validate() on the whole mesh.
#pragma once

#include "core/partition.h"
#include "core/refiner.h"
#include "core/validate.h"

namespace hexrefine::dist {

// `out` is the rank's part; the result
// is complete on rank 0.
ValidationReport validateParts(const Partition& part, const RefineOutput& out, ValidateOptions options);

}  // namespace hexrefine::dist
