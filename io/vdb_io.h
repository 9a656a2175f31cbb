// vdb_io.h: target levels in, refinement grids out, as OpenVDB files.
//
// Every .vdb is checked by io/vdb_check before OpenVDB reads any part of it (OpenVDB
// trusts every count and size in a file): the header, metadata, descriptors and grid
// headers when it is opened, a grid's whole tree, every compressed chunk decoded, before
// that grid is read. A file cut off anywhere is refused as cut off, a damaged one as
// corrupt, naming the part, with the same message for any thread count. Then the
// grid's leaves are decompressed on every core (delayed loading, then a parallel touch
// of each leaf). VDB formats 222 (OpenVDB 3) to 224 are read, with grid offsets (files)
// or without (streams, read serially). The input must not change while it is read (it
// is mapped): a change of size or time is refused.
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

#include <array>
#include <functional>
#include <optional>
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

// Throws InputError unless a .vdb output can hold the grids of a refinement of `grid`
// to `levels` levels: OpenVDB refuses transforms with voxels under about 1.44e-5, so the
// cells of the finest level (cellSize / 2^(levels-1)) must be at least that. Call it
// before any work when an output is a .vdb, with the deepest level the run can reach.
void checkVdbOutput(const GridSpec& grid, int levels);

// Writes exactly `path` (every write and the close checked: a full disk is an IoError);
// wrap in an AtomicFile (io/atomic_file.h) for all-or-nothing. `lowCells`: the whole
// grid's base cells whose hexes' scaled Jacobian goes below 1 (core/cell_quality.h).
void writeRefinementVdb(const std::string& path, const GridSpec& grid, const RefinementTargets& targets,
                        const RefineArtifacts& artifacts, const std::vector<std::pair<int64_t, float>>& lowCells);

// Which part of a grid to read, given its transform and the index box of its active
// voxels as the file records it (empty when the file records none): an index box
// (OpenVDB then reads only the leaves that meet it, and clips the rest to the
// background; the pre-parser decodes only those leaves), or nothing for the whole grid.
// `leafOrigins`: every leaf of the grid, as the pre-parser found them (empty for a file
// without grid offsets, which OpenVDB reads whole anyway).
using ReadBoxFn = std::function<std::optional<openvdb::CoordBBox>(
    const openvdb::math::Transform& transform, const openvdb::CoordBBox& recordedActive,
    const std::vector<std::array<int32_t, 3>>& leafOrigins)>;

// The level set of a .vdb file: the grid called `name`, or with an empty name the only
// grid of class level set (with required=false: none is fine, returns null). Double grids
// are converted to float. Checked (core/level_set); with `part` (a rank's share, which
// may hold nothing) only its header is, and the caller checks the values
// (levelSetDefects). `gridName`: the grid read, to read another part of it later.
openvdb::FloatGrid::Ptr readLevelSet(const std::string& path, const std::string& name, bool required = true,
                                     const ReadBoxFn& part = {}, std::string* gridName = nullptr);

// A feature grid, from FILE.vdb:NAME or NAME (in defaultFile): float or double values
// as they are, bool and mask grids as 1 where active. Uniform transform required. With
// `part`, a share of it (which may be empty: the caller counts the active voxels).
openvdb::FloatGrid::Ptr readFeatureGrid(const std::string& spec, const std::string& defaultFile,
                                        const ReadBoxFn& part = {});

// True if `path` is a VDB file with grid offsets whose header, metadata, descriptors and
// grid headers pass the check (every grid ends within the file): the condition for the
// parallel read. Exposed for tests.
bool vdbGridsEndWithinFile(const std::string& path);

}  // namespace hexrefine::io
