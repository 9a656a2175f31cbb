// reference_refiner.h: two-refinement done the obvious way, as a test oracle.
//
// Builds every sub-hex explicitly, finds the refinement sheets topologically through
// a global face map, keeps node marks in a global hash set and applies templates
// hex by hex (paper Algorithm 1 with the notes' three rules). Single-threaded and
// memory-hungry (hundreds of bytes per hex): meant for grids of a few thousand base
// cells, where the production refiner must produce exactly the same mesh.
#pragma once

#include <cstdint>
#include <vector>

#include "core/mesh.h"
#include "core/refine_options.h"

namespace hexrefine {

// targets: one level per base cell, index i + nx*(j + ny*k).
HexMesh refineReference(const GridSpec& grid, const std::vector<uint8_t>& targets,
                        const RefineOptions& options, RefineReport* report = nullptr);

// Level-L cells split 1-to-8 (R_L), for L = 0..N-1, computed naively from the targets
// with the cascading padding rule. Cells are level-L index triples.
std::vector<std::vector<Key>> referenceRegions(const GridSpec& grid,
                                               const std::vector<uint8_t>& targets,
                                               int paddingFineLayers);

}  // namespace hexrefine
