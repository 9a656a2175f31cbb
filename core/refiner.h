// refiner.h: two-refinement of a Cartesian grid: the production path.
//
// Stages, in the paper's order, per level L = 0..N-1:
//   regions   R_L from the targets, padded so level L+1's transitions stay inside
//             level L's uniform cells (core/regions.h);
//   marking   per pass X, Y, Z: sheet marks, fix-ups, region growth (core/marking.h);
//   synthesis each touched cell's sub-hexes, as patterns through cached transitions
//             (core/patterns.h), TBB over cells;
// then assembly: every node is owned by the one final cell whose half-open box holds
// it, so node ids come from prefix sums over cells in tree order: no global hash or
// sort, and the same numbering for any number of threads.
// Memory is the marks of the refined region plus ~75 bytes per output hex.
#pragma once

#include <vector>

#include "core/marking.h"
#include "core/mesh.h"
#include "core/partition.h"
#include "core/refine_options.h"
#include "core/regions.h"
#include "core/targets.h"
#include "core/vdb.h"

namespace hexrefine {

// Everything the marking stages produced, for output as VDB grids.
struct RefineArtifacts {
    LevelRegions regions;
    std::vector<LevelMarks> marks;  // per level L < N
};

// A run of consecutive ids: local entries [local, local + count) of a rank's arrays are
// the whole mesh's [global, global + count).
struct IdRun {
    int64_t global = 0, local = 0, count = 0;
};

struct RefineOutput {
    // A rank's part: its owned cells' hexes and nodes. The hexes index this rank's nodes:
    // [0, nodes.size()) its own (their ids ascend with the index: leaves in the serial
    // order, orphans last), then foreignIds' in their order. One rank: the whole mesh,
    // indices = ids.
    HexMesh mesh;
    BigVector<float> scaledJacobian;  // per hex
    RefineReport report;              // counts summed over every rank
    // Where the part sits in the whole mesh (64-bit ids); empty when the part is the whole
    // mesh. The ids start at Partition::idOffset.
    std::vector<IdRun> nodeRuns, hexRuns;
    int64_t totalNodes = 0, totalHexes = 0;
    // Node ids from orphanBase up are the 3-template orphans (numbered last), which rank 0
    // holds wherever they are.
    int64_t orphanBase = 0;
    // Distributed: the other ranks' nodes that this rank's hexes use (global ids, sorted)
    // and their keys, so that the part can stand alone as a file.
    std::vector<int64_t> foreignIds;
    std::vector<Key> foreignKeys;
};

// With a distributed partition, every rank calls this together with targets covering at
// least its ghost box grown by regionsExactDepth (core/partition.h, core/regions.h; the
// whole run's targets do); each gets its part of the serial mesh.
RefineOutput refine(const GridSpec& grid, const RefinementTargets& targets, const RefineOptions& options,
                    RefineArtifacts* artifacts = nullptr, const Partition* part = nullptr);

// baseLevels: base-cell index space, active voxels hold levels >= 1.
RefineOutput refine(const GridSpec& grid, const Int32Tree& baseLevels, const RefineOptions& options,
                    RefineArtifacts* artifacts = nullptr);

// Dense per-cell targets (i + nx*(j + ny*k)) to the sparse form.
Int32Tree::Ptr targetsFromDense(const GridSpec& grid, const std::vector<uint8_t>& targets);

}  // namespace hexrefine
