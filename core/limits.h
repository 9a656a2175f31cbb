// limits.h: refuse what cannot fit before trying it.
//
// A run's size is known from the targets: every base cell becomes at least one hex and
// a base cell at level L becomes 8^L. The estimate (a lower bound on hexes, times the
// measured peak bytes per hex) is checked against the machine's available memory and
// against the index range of the sparse trees, so an absurd request fails in
// milliseconds with the figure, instead of after minutes of swapping.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace hexrefine {

inline constexpr double kPeakBytesPerHex = 150.0;

struct SizeEstimate {
    double hexes = 0;
    double bytes = 0;
    bool lowerBound = true;  // else an estimate either way
    std::string what;        // when the memory is not the mesh's: what needs it
};

// cellsPerLevel[L]: base cells whose target is exactly L (L >= 1; [0] ignored).
SizeEstimate estimateSize(const GridSpec& grid, const std::vector<int64_t>& cellsPerLevel);

// The surface criterion's mesh, before the criteria run, from the surface's area: about
// k A / h^2 hexes on top of the base cells, h the finest cell, k = 20 (1 - 0.45 / 2^(L-1))
// for L levels (11 at one level, 19 at five: the coarser levels' transitions count less
// the more levels there are). Fitted to a sphere at 1 to 5 levels and the bunny at 3
// and 4; tests check it within a factor 2 on other shapes.
SizeEstimate estimateSurfaceRefinement(const GridSpec& grid, int levels, double area);

// The mesh from the cells each level will split (estimated by the criteria before they
// mark anything): a split cell becomes 8, 7 more hexes, and the transitions around the
// refined region add about twice as many again. With 24 per split cell the estimate was
// 0.4 to 2.2 times the mesh on a sphere (surface, curvature), a thin plate and a CSG part
// (thickness), a torus, the bunny and fog volumes at 2 to 5 levels; tests keep it within
// a factor 3.
inline constexpr double kHexesPerSplitCell = 24.0;
// The same from the targets themselves (T_L, a cell per split): every split adds 7 hexes,
// transitions about as many again. Also the work weight of a rank's box (dist/).
inline constexpr int64_t kHexesPerTargetSplit = 14;
SizeEstimate estimateFromSplitCells(const GridSpec& grid, const std::vector<double>& splitCellsPerLevel);

int64_t availableMemoryBytes();

std::string humanBytes(double bytes);
std::string humanCount(double n);  // 14.1 million

// Throws InputError naming the problem and the estimate; memoryLimit <= 0: available RAM
// (--max-memory BYTES overrides it, for an estimate that errs on the cautious side).
void checkFeasible(const GridSpec& grid, int levels, const SizeEstimate& estimate, double memoryLimit = 0);

// Throws InputError when the grid's written coordinates could not tell its nodes apart
// (far from 0 with tiny cells: doubles there are coarser than a thousandth of the finest
// cell) or its volumes overflow or underflow doubles. Part of checkFeasible.
void checkCoordinates(const GridSpec& grid, int levels);

}  // namespace hexrefine
