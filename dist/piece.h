// piece.h: one rank's part of the mesh as a mesh of its own, for per-rank files.
//
// A rank's hexes index its own nodes and, after them, nodes other ranks own
// (RefineOutput::foreignIds). A piece holds the rank's hexes and every node they use,
// renumbered locally in increasing global id, with each node's and hex's global id, so
// that a solver (or a test) can put the pieces back together by id. No MPI here.
#pragma once

#include <cstdint>
#include <vector>

#include "core/refiner.h"

namespace hexrefine::dist {

struct MeshPiece {
    HexMesh mesh;  // local connectivity
    BigVector<float> scaledJacobian;
    BigVector<int64_t> nodeIds, hexIds;  // global id of each local node and hex
    int64_t orphanBase = 0;                // RefineOutput::orphanBase
};

// From a rank's part (or the whole mesh of a one-rank run); it may hold nodes that only
// other ranks' hexes use: keptPiece drops them.
MeshPiece pieceOf(const RefineOutput& part);
// The same, taking over the part's node keys, hexes and scaled Jacobians (freed from it;
// its levels, templates and ids stay), so that the piece costs about 16 bytes per node
// and hex more than the part instead of a second copy.
MeshPiece pieceOf(RefineOutput&& part);

// Only the hexes with keep[h] != 0, and the nodes they use (ids kept).
MeshPiece keptPiece(const MeshPiece& piece, const std::vector<uint8_t>& keep);

}  // namespace hexrefine::dist
