// decomposition.h: the box of base cells each rank owns.
//
// A run's base grid is cut into P boxes, one per rank, that tile it exactly. Every box
// face lies on a multiple of kBoxAlignment base cells or on the grid's own faces: the
// mesh's numbering walks OpenVDB leaves of 8^3 base cells in order, so a leaf (a "block"
// here) is never split between ranks. Two ways to cut:
//   regularDecomposition   PX x PY x PZ slabs of blocks (--decomp PX,PY,PZ);
//   balancedDecomposition  recursive bisection balanced by the work each box will do,
//                          estimated output hexes, not volume: a box of empty space costs
//                          its base cells only, a refined block 14 hexes per split cell.
// Boxes are ordered by rank. More ranks than blocks, or than blocks along an axis, is
// allowed: the ranks left over own empty boxes (lo == hi).
//
// Cost: the weights are sparse (one entry per block that holds a split cell); each level
// of the recursion sums them into slabs and partitions them, O((E + n) log P) for E
// entries and n blocks along the longest axis.
// Deterministic: integer weights, ties broken towards the lower cut, so the same input
// gives the same boxes for any thread count.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "core/mesh.h"
#include "core/partition.h"
#include "core/targets.h"

namespace hexrefine::dist {

constexpr int64_t kBoxAlignment = 8;  // base cells: one OpenVDB leaf of the base-cell trees

using hexrefine::CellBox;  // core/partition.h

// Work beyond a block's base cells: the estimated hexes its split cells add.
struct BlockWeight {
    std::array<int64_t, 3> block;  // base cell / kBoxAlignment
    int64_t extra = 0;
};

// Blocks along each axis of a grid of these dimensions (the last may be partial).
std::array<int64_t, 3> blockDims(const std::array<int64_t, 3>& dims);

// parts[a] slabs along axis a, cut at block boundaries as evenly as blocks allow; rank
// r = x + PX * (y + PY * z). Throws InputError for a part count below 1.
std::vector<CellBox> regularDecomposition(const std::array<int64_t, 3>& dims, const std::array<int, 3>& parts);

// P boxes balanced by weight: a base cell weighs 1, a block adds its extra. Entries may
// come in any order and repeat a block (their extras add up).
std::vector<CellBox> balancedDecomposition(const std::array<int64_t, 3>& dims, std::vector<BlockWeight> weights, int P);

// The extra weight of every block that holds a split cell of the targets (14 estimated
// hexes per split, as the size checks estimate), in block order (z, then y, then x).
std::vector<BlockWeight> blockWeights(const RefinementTargets& targets);

// The weight of a box: its base cells plus the extras of the blocks inside it.
int64_t boxWeight(const CellBox& box, const std::vector<BlockWeight>& weights);

}  // namespace hexrefine::dist
