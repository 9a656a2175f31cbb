// marking.h: the node marks of one level's three passes, as sparse-tree stencils.
//
// Paper Algorithm 1, lines 4 and 6, per pass d (X, Y, Z):
//  1. mark the nodes of the sheet faces (between cell layers 2p and 2p+1 along d, by
//     global index) that border a region cell; the last odd plane is one-sided when it
//     is the domain boundary;
//  2. fix-ups to a fixpoint (paper 3.9): a face with two marks on a diagonal gets the
//     other two; two 3-faces sharing an edge at their unmarked node get it marked; a
//     3-face whose A or B side is the domain boundary gets U marked (notes, rule 3);
//  3. the next pass's region is this one plus every cell with a marked node.
// Every rule reads the previous round's marks only, so the fixpoint is the same for any
// thread count or domain split. Only unrefined cells can carry partial marks (a region
// cell's sheet face is marked whole), so all of this lives on the level's lattice:
// nodes inside cells (and propagation) are the per-cell synthesis' business.
#pragma once

#include <array>

#include "core/mesh.h"
#include "core/partition.h"
#include "core/refine_options.h"
#include "core/vdb.h"

namespace hexrefine {

// The cells that exist at level L: the whole grid at level 0, else the children of
// the previous level's split region.
struct LevelDomain {
    std::array<int64_t, 3> cells;  // level-L cells per axis of the whole grid
    const MaskTree* parentSplit = nullptr;  // R_{L-1}; null at level 0
    int level = 0;
    // The rank's part of the grid: marks on its owned nodes are computed, the ghost's
    // are exchanged after every round (core/partition.h). Null: the whole grid.
    const Partition* part = nullptr;
};

struct LevelMarks {
    std::array<MaskTree::Ptr, 4> region;  // region of pass d; [3]: every cell templated
    std::array<MaskTree::Ptr, 3> nodes;   // marked lattice nodes of pass d
    int64_t fixupMarks = 0;            // on owned nodes
    int64_t fixupRounds = 0;           // the same on every rank
    int64_t retemplateViolations = 0;  // on owned nodes
};

LevelMarks markLevel(const LevelDomain& domain, const MaskTree& split, const RefineOptions& options);

}  // namespace hexrefine
