// vdb_io.h: target levels in, refinement grids out, as OpenVDB files.
//
// Reading decompresses a grid's leaves on every core (delayed loading, then a parallel
// touch of each leaf), but only after checking that every grid the file's descriptors
// list ends within the file: a mapped leaf past a cut-off end would be a bus error. A
// file cut off anywhere is refused as such. Files the check does not understand (VDB
// formats before 222, streams written without grid offsets) are read serially by
// OpenVDB, which does not notice a cut inside the last leaves. The input must not change
// while it is read (it is mapped): a change of size or time is refused.
//
// Target levels: any scalar grid (float, double, integer) whose active values are whole
// numbers >= 0, or a bool/mask grid meaning level 1, in base-cell index space (voxel
// (i,j,k) is base cell (i,j,k)). Tiles count as all the voxels they cover. Every
// problem (not a VDB, cut off, no such grid, a fractional, negative or NaN level, a
// value outside the grid) is an InputError that says what to do.
//
// Writing: the deepest target level per base cell, each level's requested cells
// (T_L) and split region (R_L), each pass's node marks and the minimum scaled Jacobian
// per base cell, with world transforms, so the refinement can be looked at in any VDB
// tool.
#pragma once

#include <string>
#include <vector>

#include "core/mesh.h"
#include "core/refiner.h"
#include "core/vdb.h"

namespace hexrefine::io {

struct TargetLevels {
    Int32Tree::Ptr tree;  // active voxels hold levels >= 1
    std::string gridName;
    int maxLevel = 0;
    int64_t markedCells = 0;
    std::vector<int64_t> cellsPerLevel;  // [L]: base cells with target exactly L
};

// FILE.vdb:GRID into path and name; anything else leaves both as the caller set them.
void splitGridSpec(const std::string& spec, std::string& path, std::string& name);

// spec: FILE.vdb or FILE.vdb:GRID. Without a grid name the file must hold one grid.
TargetLevels readTargetLevels(const std::string& spec, const GridSpec& grid);

// Target levels from boxes: cells lo <= c < hi get at least level L.
struct RefineBox {
    std::array<int64_t, 3> lo, hi;
    int level;
};
TargetLevels targetLevelsFromBoxes(const std::vector<RefineBox>& boxes, const GridSpec& grid);

// Writes exactly `path`; wrap in an AtomicFile (io/atomic_file.h) for all-or-nothing.
void writeRefinementVdb(const std::string& path, const GridSpec& grid, const RefinementTargets& targets,
                        const RefineArtifacts& artifacts, const HexMesh& mesh, const BigVector<float>& sj);

// The level set of a .vdb file: the grid called `name`, or with an empty name the only
// grid of class level set (with required=false: none is fine, returns null). Double grids
// are converted to float. Checked (core/level_set).
openvdb::FloatGrid::Ptr readLevelSet(const std::string& path, const std::string& name, bool required = true);

// A feature grid, from FILE.vdb:NAME or NAME (in defaultFile): float or double values
// as they are, bool and mask grids as 1 where active. Uniform transform required.
openvdb::FloatGrid::Ptr readFeatureGrid(const std::string& spec, const std::string& defaultFile);

// True if `path` is a VDB file (format 222-224, with grid offsets) whose every grid
// descriptor says the grid ends within the file: the condition for the parallel read.
// Exposed for tests.
bool vdbGridsEndWithinFile(const std::string& path);

}  // namespace hexrefine::io
