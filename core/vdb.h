// vdb.h: the OpenVDB types hexrefine keeps its marks in.
//
// Cells and nodes of level L live in level L's own index space: cell (i,j,k) of level L
// is voxel (i,j,k) of that level's trees, node (i,j,k) is its min corner. Only the
// refined region is ever allocated, so marks cost memory where refinement happens.
#pragma once

#include <openvdb/openvdb.h>

namespace hexrefine {

using MaskTree = openvdb::MaskTree;
using Int32Tree = openvdb::Int32Tree;
using openvdb::Coord;
using openvdb::CoordBBox;

}  // namespace hexrefine
