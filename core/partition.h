// partition.h: the box of the grid one rank refines, and the exchanges that make its
// part of the mesh exactly the serial mesh's.
//
// A rank owns a box of base cells (dist/decomposition.h: faces on multiples of 8 base
// cells, so no OpenVDB leaf of any level is split between ranks) and holds a ghost of
// kGhostCells base cells around it. Ghost depth, stage by stage (in base cells):
//   targets    every rank has the whole run's targets, and computes the regions from
//              those of its ghost box grown by regionsExactDepth (core/regions.h);
//   regions    R_L from targets clipped to a box is exact from u_L cells of level L in
//              from the box's faces, u_L = 0, 2, 3, 3, ... from the finest level up (3
//              base cells at most): so R_L is exact over the whole ghost, which keeps it;
//   marks      exchanged, not computed, in the ghost: after the sheet marks and after
//              every Jacobi round of fix-ups, each rank sends the marks it added on its
//              owned nodes to the ranks whose ghost holds them, and a global "no rank
//              added a mark" ends the pass. Marks travel along sheets across a cut for
//              up to 16 base cells (tests/test_ghost_depth), so no fixed ghost would do;
//              with the exchange, a rank's marks equal the serial marks on its owned and
//              ghost nodes after every round (an owned node's rules read the regions one
//              cell around it);
//   synthesis  a cell's pattern reads its neighbours' regions, marks and patterns of the
//              pass before, one cell of its level per pass, 3 passes: 3 cells of its level
//              around it, and the regions there (R_L, and R_{L-1} for the parents);
//   assembly   a node is owned by the final cell whose half-open box holds it, at most
//              1 base cell away from any cell that uses it: ranks send the first node id
//              of their final cells within 1 base cell of a neighbour's box, and a rank
//              needs the patterns of those ghost cells.
// So the owned cells and the ghost cells within 1 base cell of them are exact with a
// ghost of 1 + 3 = 4 base cells at level 0 and, at level L > 0, 1 + 3 / 2^L rounded up
// (3, then 2: Partition::ghostCellsAt, each level's cells, regions and marks clipped to
// it), the regions' targets reaching 3 more. The tests' cases needed a ghost of 1, and
// with the regions' targets reaching 2 beyond it some broke
// (Distributed.AGhostThinnerThanItsStagesNeedBreaksTheMesh): the regions' 3 are tight,
// the stages' 4 a bound for chains of stencils that random targets rarely line up.
//
// Node and hex ids follow the serial order (level, then OpenVDB leaf order, then cell
// order in the leaf; 3-template orphans last in key order): rank 0 receives every rank's
// per-leaf counts, merges them in that order and sends back each leaf's first ids (the
// p4est lnodes idea, with the leaf as the unit since a rank's leaves interleave with
// others' in the serial order). Costs one record per leaf of final cells (about one per
// 100 hexes), not per node.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "core/comm.h"
#include "core/key.h"
#include "core/mesh.h"
#include "core/vdb.h"

namespace hexrefine {

constexpr int64_t kGhostCells = 4;

// A box of base cells [lo, hi) in the base grid's index space.
struct CellBox {
    std::array<int64_t, 3> lo{0, 0, 0}, hi{0, 0, 0};
    bool empty() const { return hi[0] <= lo[0] || hi[1] <= lo[1] || hi[2] <= lo[2]; }
    int64_t cells() const { return empty() ? 0 : (hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]); }
    bool operator==(const CellBox& o) const { return lo == o.lo && hi == o.hi; }
    bool contains(const std::array<int64_t, 3>& c) const {
        for (size_t a = 0; a < 3; ++a)
            if (c[a] < lo[a] || c[a] >= hi[a]) return false;
        return true;
    }
};

// The box grown by g cells on every side, clipped to a grid of `dims` (empty stays empty).
CellBox grown(const CellBox& b, int64_t g, const std::array<int64_t, 3>& dims);
CellBox intersection(const CellBox& a, const CellBox& b);

struct Partition {
    std::vector<CellBox> boxes;  // every rank's owned box, by rank
    int rank = 0;
    Comm* comm = nullptr;  // null: one rank, nothing to exchange
    std::array<int64_t, 3> dims{0, 0, 0};
    // The refinement's first node and hex id of the whole mesh (0 but in tests: ids past
    // 2^32 without a mesh that large). Distributed runs only.
    int64_t idOffset = 0;
    // The ghost's depth in base cells: kGhostCells but in tests, which show that a
    // thinner one breaks the mesh. Every rank must have the same.
    int64_t ghostCells = kGhostCells;
    // How far beyond the ghost the targets that the regions are computed from reach, in
    // base cells: -1 (the default) for regionsExactDepth (core/regions.h), which makes
    // R_L exact over the whole ghost. Tests set 0 to show that it is needed.
    int64_t regionsBeyondGhost = -1;

    // The one-rank partition of a grid: the serial run.
    static Partition whole(const std::array<int64_t, 3>& dims);
    bool distributed() const { return comm != nullptr && boxes.size() > 1; }
    const CellBox& owned() const { return boxes[size_t(rank)]; }
    // The ghost a level's stages work over (see the top): ghostCells at level 0, and at a
    // finer level L no more than 1 + 3 / 2^L base cells rounded up (3, then 2), which
    // leaves out of the marking and synthesis the sheet that only level 0 needs.
    int64_t ghostCellsAt(int L) const;
    CellBox ghostOf(int r, int L) const { return grown(boxes[size_t(r)], ghostCellsAt(L), dims); }
    CellBox ghost(int L) const { return ghostOf(rank, L); }
    // The widest, level 0's.
    CellBox ghostOf(int r) const { return ghostOf(r, 0); }
    CellBox ghost() const { return ghost(0); }
    // Ranks other than this one whose owned box meets `box` (base cells).
    std::vector<int> ranksMeeting(const CellBox& box) const;
};

// Level-L index boxes (inclusive, as OpenVDB's) of a base-cell box: its cells, and its
// nodes (the upper face included only where the box ends at the grid's face, so that
// every lattice node has one owner).
CoordBBox cellBoxAt(const CellBox& b, int L);
CoordBBox ownedNodesAt(const CellBox& b, int L, const std::array<int64_t, 3>& dims);
CoordBBox allNodesAt(const CellBox& b, int L);  // every node of the box's cells

// Active voxels of `t` inside `box`, and a copy of `t` with only those.
int64_t countIn(const MaskTree& t, const CoordBBox& box);
MaskTree::Ptr clippedTo(const MaskTree& t, const CoordBBox& box);

// The active voxels of a tree inside a box as a message, and back (a voxel outside
// `allowed` is an InternalError naming rank `from`).
Bytes packVoxels(const MaskTree& t, const CoordBBox& box);
void unpackVoxels(const Bytes& b, const CoordBBox& allowed, MaskTree& into, int from);

// The marks' exchange of one level's pass (see the top): marks on nodes a rank does not
// own are never computed there, only received.
class MarkSync {
public:
    MarkSync(const Partition& part, int L);
    // After the sheet marks: keep the owned ones, receive the ghost's.
    void initial(MaskTree& nodes);
    // After a Jacobi round that found `add` (not yet in nodes): adds the owned part of it
    // and the neighbours' new marks to nodes, leaves in `add` every node that changed,
    // and returns whether any rank added a mark.
    bool round(MaskTree& nodes, MaskTree::Ptr& add);

private:
    void send(const MaskTree& owned, MaskTree& into);
    const Partition& part_;
    CoordBBox ownedNodes_;
    std::vector<int> peers_;
    std::vector<CoordBBox> peerGhost_, peerOwned_;  // nodes, at this level
};

// OpenVDB's leaf order for the trees hexrefine uses (Tree4<., 5, 4, 3>), by leaf origin:
// the order a LeafManager visits them. Non-negative coordinates.
bool leafOrderLess(const Coord& a, const Coord& b);

// One leaf of final cells of a rank: its claimed nodes and hexes.
struct LeafCount {
    int32_t level = 0;
    Coord origin;
    int64_t nodes = 0, hexes = 0;
};
struct LeafStart {
    int64_t node = 0, hex = 0;
};
struct LeafNumbering {
    std::vector<LeafStart> start;  // per leaf given, in the same order
    int64_t nodes = 0, hexes = 0;  // whole mesh, orphans excluded
};

// Collective: the serial run's first ids of this rank's leaves (given in its own
// (level, leaf) order).
LeafNumbering numberLeaves(const Partition& part, const std::vector<LeafCount>& mine);

// Collective: every rank sends the values (per slot of `slots`, a level-L tree whose
// voxels hold slot indices) of its owned cells within `depth` base cells of another
// rank's box, and receives theirs for its ghost cells there. Both sides walk the cells in
// leaf order, so only the values travel; the cell sets must agree (checked by count).
void exchangeCellValues(const Partition& part, int L, const Int32Tree& slots, std::vector<int64_t>& values,
                        int64_t depth);

// Collective: the sorted, unique union of every rank's keys.
std::vector<Key> unionOfKeys(const Partition& part, std::vector<Key> mine);

}  // namespace hexrefine
