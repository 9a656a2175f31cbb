// units.h: the integer key lattice.
//
// A base cell is 2^(levels + kSubBits) units wide: every level halves the cell, and
// within one level the templates' means need at most a few bits per pass, so 20 spare
// bits keep every key exact (applyRecipe throws if they ever run out).
#pragma once

namespace hexrefine {

inline constexpr int kSubBits = 20;

// Width of a base cell in units, as a power of two, for a run with this many levels.
constexpr int unitShift(int levels) { return levels + kSubBits; }

}  // namespace hexrefine
