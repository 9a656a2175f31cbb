// slab_fetch.h: a level set held in slabs (core/surface_level_set.h), read over any box.
//
// A surface's level set made in slabs cannot be read again from a file, as a .vdb's share
// is (dist/volume_share.h). The stages after the refinement that read the level set over
// a rank's box (the inside test of its FE piece) or over a plane (rank 0's slice image)
// ask for it here instead. Collective: every rank asks for one box (empty: none) and gets
// the whole grid's values and active states in it, in one exchange: each rank sends the
// part of every asked box that lies in its own slab, its leaves as they are (76 + 2048
// bytes each) and its tiles cut to the box (29 bytes each). The box is best leaf-aligned:
// a tile cut inside a leaf becomes a leaf.
#pragma once

#include <openvdb/openvdb.h>

#include "core/comm.h"
#include "core/surface_level_set.h"

namespace hexrefine::dist {

// `slab`: this rank's part, exact over its owned slab (every voxel across the axis).
openvdb::FloatGrid::Ptr levelSetOverBox(Comm& comm, const openvdb::FloatGrid& slab, const SurfaceSlabs& slabs,
                                        const openvdb::CoordBBox& want);

}  // namespace hexrefine::dist
