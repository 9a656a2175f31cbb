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
};

// cellsPerLevel[L]: base cells whose target is exactly L (L >= 1; [0] ignored).
SizeEstimate estimateSize(const GridSpec& grid, const std::vector<int64_t>& cellsPerLevel);

int64_t availableMemoryBytes();

std::string humanBytes(double bytes);

// Throws InputError naming the problem and the estimate; memoryLimit <= 0: available RAM.
void checkFeasible(const GridSpec& grid, int levels, const SizeEstimate& estimate, double memoryLimit = 0);

}  // namespace hexrefine
