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

struct RefineOutput {
    HexMesh mesh;
    BigVector<float> scaledJacobian;  // per hex
    RefineReport report;
};

RefineOutput refine(const GridSpec& grid, const RefinementTargets& targets, const RefineOptions& options,
                    RefineArtifacts* artifacts = nullptr);

// baseLevels: base-cell index space, active voxels hold levels >= 1.
RefineOutput refine(const GridSpec& grid, const Int32Tree& baseLevels, const RefineOptions& options,
                    RefineArtifacts* artifacts = nullptr);

// Dense per-cell targets (i + nx*(j + ny*k)) to the sparse form.
Int32Tree::Ptr targetsFromDense(const GridSpec& grid, const std::vector<uint8_t>& targets);

}  // namespace hexrefine
