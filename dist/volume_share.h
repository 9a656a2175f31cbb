// volume_share.h: the part of an input volume each rank reads, and the reductions that
// give every rank the whole volume's figures from the parts.
//
// A .vdb grid is split among the ranks in slabs of its index space, along the longest
// axis of its active box (the file's bbox metadata), balanced by the leaves each holds
// (the pre-parser's walk of the tree lists them before any value is decoded). Every
// voxel has one owner: the first and last slabs reach to infinity, and the other axes
// are unbounded. A rank reads its slab grown by a ghost (OpenVDB reads a grid clipped to
// a box, skipping the leaves outside), so that every stencil it evaluates on an owned
// voxel reads the values the whole grid holds. Ghost depth, in voxels, by what reads it:
//   zero crossings  1: each lattice edge is seen from its lower end;
//   curvature       6: OpenVDB's Gaussian is 4 box passes of width 1, the curvature
//                   stencil 1 more, around a sample's voxel or its +1 neighbour;
//   thickness       the ray's depth (--thickness-cells base cells and a voxel) and 4
//                   for the gradient and the trilinear samples;
// (the read box is then grown to whole leaves: leafAligned below);
//   feature grid    0: each voxel asks for its own level (its tiles are cut at the
//                   slab faces, and the pieces mark what the tile marks).
// Shares are ranked by slab; a rank beyond the grid's extent owns an empty slab and
// reads nothing.
//
// What a share cannot see, and a one-rank run can: OpenVDB prunes the tree it clips, so
// a leaf with no active voxel (or all active) whose values are all equal but for a NaN
// becomes a tile of one of them, and leaves wholly outside the active box grown by the
// ghost are not read at all. A NaN there is refused by a plain run only; no stencil of
// the criteria reads it (the inside test's samples at far centroids might).
//
// Memory per rank is its slab plus two ghosts: close to 1/P of the grid while slabs are
// much thicker than the ghost (the thickness criterion's ghost is the widest: three base
// cells at the finest voxel by default).
//
// The reductions are element-wise over all ranks, the same on every rank, and exact
// (integer sums, and minima and maxima of doubles compared as ordered integers), so a
// split run's figures are the one-rank run's bit for bit. With no comm (or one rank)
// they return their input.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <openvdb/openvdb.h>

#include "core/comm.h"
#include "core/level_set.h"
#include "core/surface_level_set.h"
#include "core/targets.h"

namespace hexrefine::dist {

// A voxel no grid sensibly holds: an empty share reads that one, for the grid's header.
constexpr int32_t kFarVoxels = 1 << 30;

// The default, and a one-rank run's: the whole grid.
struct VolumeShare {
    // The voxels this rank answers for (unbounded across the slab), and what it reads:
    // owned grown by the ghost, within the active box grown alike.
    openvdb::CoordBBox owned = openvdb::CoordBBox::inf(), read = openvdb::CoordBBox::inf();
};

// Rank `rank` of `ranks`' share of a grid whose active voxels lie in `active`. With the
// origins of the grid's leaves, the slabs are cut at leaf boundaries so that each holds
// about as many leaves (the same cut on every rank: the same list); without, they are of
// equal width.
using LeafOrigins = std::vector<std::array<int32_t, 3>>;
VolumeShare volumeShare(const openvdb::CoordBBox& active, int rank, int ranks, int ghostVoxels,
                        const LeafOrigins* leaves = nullptr);
LeafOrigins leafOriginsOf(const openvdb::FloatGrid& grid);
// Every rank's share as the slabs a surface's level set is made in (core/
// surface_level_set.h): the same cuts along the same axis, the last one with a part
// unbounded along it.
SurfaceSlabs surfaceSlabs(Comm& comm, const openvdb::CoordBBox& active, int ghostVoxels, const LeafOrigins& leaves);
// The ghost depth above for the level set's criteria; `cellSize` bounds the base cell
// from above (the thickness rays' depth), in the level set's world units.
int levelSetGhostVoxels(bool curvature, bool thickness, double thicknessCells, double cellSize, double voxel);
// The box grown to whole leaves (8^3 voxels). OpenVDB clips a tile that a box cuts by
// filling the part inside with child nodes, transiently: a face on a leaf boundary cuts
// tiles into tiles of leaf size, never into leaves, so a clipped read allocates no leaf
// it does not keep.
openvdb::CoordBBox leafAligned(const openvdb::CoordBBox& b);

void sumOverRanks(Comm* comm, std::vector<int64_t>& values);
void minOverRanks(Comm* comm, std::vector<double>& values);
void maxOverRanks(Comm* comm, std::vector<double>& values);
WorldBox boundsOverRanks(Comm* comm, const WorldBox& mine);
openvdb::CoordBBox boundsOverRanks(Comm* comm, const openvdb::CoordBBox& mine);
// Bounds and edge count of the parts' zero crossings; the area from the total.
ZeroCrossing zeroCrossingOverRanks(Comm* comm, const ZeroCrossing& mine, double voxel);
LevelSetDefects defectsOverRanks(Comm* comm, const LevelSetDefects& mine);
// The union of every rank's targets (each rank's criteria over its share), on every
// rank: sent as leaves (origin and 64-byte mask) and tiles (boxes).
RefinementTargets targetsOverRanks(Comm* comm, const RefinementTargets& mine);

}  // namespace hexrefine::dist
