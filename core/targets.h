// targets.h: what must be refined, level by level.
//
// The universal form of a refinement request: for each level L < N, the level-L cells
// that must be split 1-to-8 (T_L), in level L's index space. A per-base-cell level map
// is the special case "all descendants of the cell down to its level"; criteria that
// hug a surface produce T_L directly, one level at a time, as an octree mesher does.
#pragma once

#include <array>
#include <vector>

#include "core/mesh.h"
#include "core/vdb.h"

namespace hexrefine {

struct RefinementTargets {
    std::vector<MaskTree::Ptr> split;  // T_L, L = 0..N-1
    int levels() const { return int(split.size()); }
};

// From one level per base cell (active voxels of a base-index tree hold levels >= 1).
RefinementTargets targetsFromBaseLevels(const Int32Tree& baseLevels);

// (L, i, j, k) for every cell of every T_L: how files record the request.
std::vector<std::array<int32_t, 4>> splitRecords(const RefinementTargets& targets);

// The deepest level asked for inside each base cell (for reports and VDB output).
Int32Tree::Ptr maxLevelPerBaseCell(const RefinementTargets& targets);

// Base cells whose deepest requested level is exactly L, for L = 0..N.
std::vector<int64_t> baseCellsPerLevel(const RefinementTargets& targets);

}  // namespace hexrefine
