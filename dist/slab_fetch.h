// slab_fetch.h: a level set held in slabs (core/surface_level_set.h), grown over any box.
//
// A surface's level set made in slabs cannot be read again from a file, as a .vdb's share
// is (dist/volume_share.h). The stages after the refinement that read the level set over
// a rank's box (the inside test of its FE piece) or over a plane (rank 0's slice image)
// grow the rank's slab over it here instead. Collective: every rank asks for one box
// (empty: none) and only for what of it lies outside its slab's read box along the slab
// axis (at most two boxes, one each side); the owners send, in one exchange, their
// leaves there as they are (76 + 2048 bytes each) and their tiles cut to the boxes (29
// bytes each). Nothing of the slab is copied: the received leaves and tiles go into it,
// so a rank whose box lies inside its read box sends and receives nothing. The box is
// best leaf-aligned: a tile cut inside a leaf becomes a leaf.
#pragma once

#include <openvdb/openvdb.h>

#include "core/comm.h"
#include "core/surface_level_set.h"

namespace hexrefine::dist {

// `slab`: this rank's part, exact over its read box (every voxel across the axis); after
// the call, exact over `want` too. What it held outside both may be replaced.
void growSlabOver(Comm& comm, openvdb::FloatGrid& slab, const SurfaceSlabs& slabs, const openvdb::CoordBBox& want);

}  // namespace hexrefine::dist
