// fe_piece.h: one rank's part of the FE model (core/fe_model.h), as a parallel solver
// reads it from a per-rank (Nemesis) file.
//
// The piece holds what --keep keeps of the rank's hexes, in every block of the whole
// model (listed even when empty here), with the side and node sets restricted to it.
// Each node and hex carries its id in the whole model, the one the serial run gives it,
// and the piece says which nodes and faces it shares with which rank. Nothing is
// gathered: each rank talks to the ranks within one base cell, plus two ordered scans
// on rank 0 of one record per run of consecutive ids (as the refiner's numbering).
// Collective, in three exchanges:
//  1. the faces lying on the rank's box faces go to the rank across. A kept face whose
//     partner is dropped is on the kept region's surface; one whose partner is kept goes
//     in the element communication map; one with no partner is a non-conformity across
//     the cut (InternalError: the refinement guarantees there is none);
//  2. the nodes of kept hexes that another rank owns go to their owner, with their
//     node-set bits; the owner numbers every node some rank keeps, in the serial model's
//     order (kept nodes in original id order), by an ordered scan of its runs;
//  3. the owners reply with each node's model id and every rank that uses it.
#pragma once

#include <cstdint>
#include <vector>

#include "core/fe_model.h"
#include "core/partition.h"
#include "dist/piece.h"

namespace hexrefine::dist {

// What a per-rank file adds to its model: its place in the whole.
struct FeShare {
    int rank = 0, ranks = 1;
    int64_t globalNodes = 0, globalHexes = 0;
    BigVector<int64_t> nodeIds, hexIds;  // per model node and hex: id in the whole model (0-based)
    // Per block and set of the model (all of the whole model's): its size in the whole.
    std::vector<int64_t> blockCounts, nodeSetCounts, sideSetCounts;
    struct NodeMap {
        int rank = 0;
        std::vector<uint32_t> nodes;  // model nodes shared with that rank, ascending
    };
    struct FaceMap {
        int rank = 0;
        std::vector<std::pair<uint32_t, uint8_t>> faces;  // (model hex, local face) facing that rank's kept hex
    };
    std::vector<NodeMap> nodeMaps;  // by rank
    std::vector<FaceMap> faceMaps;  // by rank
    BigVector<uint8_t> borderNode;  // per model node: shared with another rank
    BigVector<int32_t> nodeOwner;   // per model node: the rank that numbers it
    // The nodes this rank numbers (owns, and some rank keeps; some only other ranks'
    // hexes use): ids ascending, where their keys are and their bits in the whole model's
    // node sets. A joined file streamed from the pieces takes each node from its owner.
    struct Owned {
        BigVector<int64_t> ids;
        // Per node: its index in the model's nodes, or (past them) model nodes + j for
        // extraKeys[j], a node no kept hex of this rank uses.
        BigVector<uint32_t> at;
        std::vector<Key> extraKeys;
        BigVector<uint8_t> setBits;  // bit k: in node set k
    } owned;
};

struct FePiece {
    FeModel model;
    FeShare share;
};

// The keys of the owned nodes (FeShare::Owned): keys[i] is owned node i's. The arrays'
// pointers are held here, so that a loop writing through char* need not load them again
// for every node.
struct OwnedKeys {
    const uint32_t* at;
    const Key *nodes, *extra;
    size_t n;
    const Key& operator[](size_t i) const { return at[i] < n ? nodes[at[i]] : extra[at[i] - n]; }
};
inline OwnedKeys ownedKeys(const FePiece& p) {
    return {p.share.owned.at.data(), p.model.mesh.nodes.data(), p.share.owned.extraKeys.data(),
            p.model.mesh.nodes.size()};
}

// Collective: the kept region's non-manifold boundary edges over all ranks
// (core/fe_model.h: nonManifoldEdges), counted by the owner of each edge's lower node.
// On rank 0: the count and the first edge in the whole model's order (global ids and
// positions), as the serial count gives them.
struct NonManifoldAll {
    int64_t count = 0;
    int64_t where[2] = {-1, -1};
    std::array<double, 3> at[2]{};
};
NonManifoldAll nonManifoldEdges(const Partition& part, const FePiece& piece);

// `piece` is dist::pieceOf a rank's part, `inside` per piece hex as for buildFeModel;
// `foreign` are the part's foreignIds. Without `maps` (no per-rank file to write), the
// element communication maps are left empty, and with every hex kept the faces on the
// cut are not matched at all (exchange 1): none of them bounds the kept region.
FePiece buildFePiece(const Partition& part, const MeshPiece& piece, const std::vector<int64_t>& foreign,
                     const std::vector<uint8_t>& inside, Keep keep, BlockMode blocks, bool maps = true);
// The same, the model taking the piece's mesh and scaled Jacobians over (freed as they
// are copied: the rank's peak holds one copy of its mesh, not two); its ids stay.
FePiece buildFePiece(const Partition& part, MeshPiece&& piece, const std::vector<int64_t>& foreign,
                     const std::vector<uint8_t>& inside, Keep keep, BlockMode blocks, bool maps = true);

}  // namespace hexrefine::dist
