// regions.h: from target levels to the cells each level splits 1-to-8.
//
// T_L: the level-L cells the targets ask to split (core/targets.h). Every level's
// transition takes up to three of its own cells, so before running level L the region
// is padded around everything level L+1 will split, cascading from the finest level up:
//   R_{N-1} = T_{N-1},  R_L = T_L + parent(dilate26(R_{L+1}, 3 cells of level L+1)).
// All of it is sparse tree morphology (dilate, upsample, downsample), parallel over
// leaf nodes; cost and memory follow the refined region, not the bounding box.
#pragma once

#include <vector>

#include "core/mesh.h"
#include "core/targets.h"
#include "core/vdb.h"

namespace hexrefine {

struct LevelRegions {
    int levels = 0;                       // N: the deepest target
    std::vector<MaskTree::Ptr> split;     // R_L, L = 0..N-1, in level-L index space
    std::vector<MaskTree::Ptr> required;  // T_L, for reporting
};

LevelRegions computeRegions(const GridSpec& grid, const RefinementTargets& targets, int paddingFineLayers);

// How far in from the faces of a box, in base cells, R_L computed from targets clipped
// to that box is exact, for every level of N: R_{N-1} = T_{N-1} is exact everywhere,
// and a cell of R_L j cells of level L in has children 2j cells in, whose padding reads
// R_{L+1} from 2j - pad cells in. So u_{N-1} = 0, u_L = ceil((u_{L+1} + pad) / 2) cells
// of level L, and the depth is the largest u_L / 2^L rounded up (3 for pad = 3 and
// N >= 3). A rank grows its ghost box by this much for the regions alone
// (core/partition.h). Never less for more levels, so an upper bound of N is safe.
int64_t regionsExactDepth(int levels, int paddingFineLayers);

// Each active cell becomes its 8 children in the next level's index space.
MaskTree::Ptr upsample(const MaskTree& cells);
// Each active cell becomes its parent in the previous level's index space.
MaskTree::Ptr downsample(const MaskTree& cells);

int64_t activeCount(const MaskTree& t);

}  // namespace hexrefine
