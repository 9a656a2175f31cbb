// join.h: what rank 0 gathers from every rank's part, in the serial order.
//
// joinOnRoot: the whole mesh. Each rank's RefineOutput holds its owned cells' hexes and
// nodes and where they sit in the whole mesh (IdRun, core/refiner.h). Rank 0 receives
// every part and places it; the result equals the one-rank run's mesh entry for entry
// (checked: every id is filled exactly once). Other ranks keep an empty mesh. Memory on
// rank 0: the whole mesh plus one rank's part in flight. No run uses it (the joined files
// are streamed, dist/joined_model.h); the tests compare the joined mesh with the serial.
// The rest gathers what is small beside the mesh: a .vdb output's grids and quality
// cells, a slice image's pixels.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "core/partition.h"
#include "core/refiner.h"
#include "core/slice.h"

namespace hexrefine::dist {

void joinOnRoot(const Partition& part, RefineOutput& out);

// The refinement grids of a .vdb output on rank 0: the regions recomputed from the
// targets (every rank holds them), each level's marks gathered from the ranks' owned
// cells and nodes. Collective.
void joinArtifactsOnRoot(const Partition& part, const GridSpec& grid, const RefinementTargets& targets,
                         const RefineOptions& options, RefineArtifacts& artifacts);

// The .vdb output's low-quality base cells (core/cell_quality.h) on rank 0, from each
// rank's list over its own box (and a cell beyond): the minimum per cell. Collective;
// the other ranks get an empty list.
std::vector<std::pair<int64_t, float>> joinLowQualityCellsOnRoot(const Partition& part,
                                                                 std::vector<std::pair<int64_t, float>> mine);

// A slice image on rank 0 from every rank's drawing of its own hexes into the same frame
// (core/slice.h): per pixel the lowest hex id with its fields, the borders or'ed; the
// image of the whole mesh exactly. Each rank sends only the pixels it drew. Collective;
// the other ranks' images are emptied.
void joinSliceOnRoot(const Partition& part, SliceImage& image);

}  // namespace hexrefine::dist
