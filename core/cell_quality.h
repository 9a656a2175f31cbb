// cell_quality.h: the lowest scaled Jacobian of the hexes in each base cell, for the
// .vdb output's min_scaled_jacobian grid.
//
// A hex counts in the base cell that holds its centroid (clamped to the grid). Only
// cells below 1 are listed: a cell split 1-to-8 or left whole has only cubes. Over a
// rank's own box, grown by one cell (a transition hex may reach a little past its cell,
// so its centroid can lie across the border): O(hexes) with one float per cell of that
// box, so a rank's share shrinks with P. Rank 0 merges the ranks' short lists by the
// minimum per cell.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "core/mesh.h"
#include "core/partition.h"

namespace hexrefine {

// (cell index x + nx (y + ny z) in the whole grid, lowest scaled Jacobian), ascending by
// cell, for the cells whose hexes' minimum is below 1. InternalError if a hex's centroid
// lies more than one cell off `owned`.
std::vector<std::pair<int64_t, float>> lowQualityCells(const HexMesh& mesh, const BigVector<float>& sj,
                                                       const std::array<int64_t, 3>& dims, const CellBox& owned);

}  // namespace hexrefine
