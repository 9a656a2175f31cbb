// surface_level_set.h: a closed surface's narrow-band level set, made whole or by ranks
// that each build a slab of it.
//
// The stages are OpenVDB 10's mesh-to-volume's, in its order and through its own operators
// (openvdb/tools/MeshToVolume.h), so that a build with no slabs is, bit for bit,
// openvdb::tools::meshToVolume's (a test compares them). Every stage reads only voxels
// near the ones it writes, but two, which sweep the whole grid:
//   the exterior sign: outside is what is reached from the ends of whole rows of leaves
//     (rows jump the gaps between leaves) through voxels the surface does not cross;
//   the tile signs: the signed flood fill gives each tile of an internal node the sign of
//     the child before it in the node's table, and pruning replaces a node with no active
//     voxel by its first voxel's sign.
// With slabs (cut along one axis at leaf boundaries, ranked in order), a rank voxelises
// the triangles near its slab, keeps the leaves of its read box grown by slabMargin, and
// runs the local stages there (slabMargin says how far their stencils carry an error
// from the margin's faces). The global stages are exchanged:
//   exterior sign, in rounds: a rank sweeps its own leaves with a "cap" leaf at each end
//     of its slab standing for the nearest leaf of that row on the ranks before and after
//     (the cap's face carries that leaf's exterior voxels, the rest blocks), then sends
//     its rows' end faces to every rank; the rounds stop when no rank's end faces changed
//     (a reduction); after the first, a round floods from the caps that changed only.
//     Then the owners send their leaves' exterior voxels to the ranks that hold those
//     leaves in their margins.
//   tile signs: every rank sends its leaves' origins and first and last signs (13 bytes a
//     leaf) to all; each redoes the flood fill of every internal node and the root from
//     them and sets its own tiles so.
//   pruning: which nodes keep a leaf anywhere (their origins, to all), and the sign of each
//     pruned node's first voxel, from the rank that owns that voxel.
// The values and active states are then the whole build's in the rank's read box, which
// is all it keeps. Memory per rank: its slab with margins, the whole surface's triangles,
// and, while the tile signs are redone, 13 bytes per leaf of the whole grid and 8 kB per
// internal node of 128^3 voxels (64 kB per node of 4096^3).
#pragma once

#include <vector>

#include <openvdb/openvdb.h>

#include "core/comm.h"

namespace hexrefine {

// Voxels beyond a rank's read box that it builds too: a multiple of the leaf size, 8 + 6
// per round of the band's growth + 1, rounded up. An error at the built box's faces (a leaf
// boundary) stays in the first leaf beside them through the surface voxels' sign stages
// (3 voxels) and the leaves' flood fill (within each leaf); the band's growth carries it
// up to 6 voxels a round (its new voxels measure the triangles of neighbours up to 6
// away), and the renormalisation 1 more. OpenVDB grows bands of 3 voxels in 2 rounds, so
// 24 (float rounding can make it 4 rounds: 40).
unsigned bandGrowthRounds(float exterior, float interior, float voxel);
int slabMargin(unsigned bandRounds);

// Every rank's slab: owned (unbounded across the axis; the first and last unbounded
// along it too) and read boxes, in the level set's index space, leaf-aligned along `axis`.
// An empty owned box: a rank with no part.
struct SurfaceSlabs {
    Comm* comm = nullptr;
    int axis = 0;
    std::vector<openvdb::CoordBBox> owned, read;
};

// volumeShare leaves ranks beyond the grid's extent empty and the last one with a part
// bounded at the active box: that one is made unbounded along the axis, so that every
// voxel has an owner.
void unboundLastSlab(SurfaceSlabs& slabs);
// The union of the read boxes of the ranks with a part (ranks beyond the grid's extent
// own nothing and read one far voxel).
openvdb::CoordBBox readBoxesOfParts(const SurfaceSlabs& slabs);

// The level set of the triangles (index-space points), with OpenVDB's mesh-to-volume
// default flags and bands in voxels; `slabs` null: the whole grid. With slabs, this
// rank's read box only, and every rank must call it (collective).
openvdb::FloatGrid::Ptr surfaceLevelSet(const std::vector<openvdb::Vec3s>& indexPoints,
                                        const std::vector<openvdb::Vec3I>& triangles, const openvdb::math::Transform& xform,
                                        float exteriorVoxels, float interiorVoxels, const SurfaceSlabs* slabs);

}  // namespace hexrefine
