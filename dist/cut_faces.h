// cut_faces.h: the faces two ranks' parts share, matched across the cut, and who owns
// what near it.
//
// A hex lies within one base cell of the final cell that makes it (3-templates merge
// nodes across cell faces), so the faces two ranks share are not all on the boxes'
// planes. Every node of such a face is used by hexes of both ranks, so it is another
// rank's or one that another rank uses (nodeSharing): the faces matched are those with
// no partner on the rank, off the grid's faces, whose four nodes are all so. (Near the
// cut, most faces within a base cell of it lie between two hexes of one rank: on the
// 96^3 shell's 2-rank cut 538,544 of them, against 34,848 with four shared nodes.) Each
// goes to every rank whose box meets its nodes' cells grown by 2, which includes the
// rank of the hex across and, by the same rule, makes that rank send its copy back: one
// exchange with the ranks nearby, 33 bytes per face. Used by the FE pieces
// (dist/fe_piece.h: the kept region's surface across a cut, element maps) and by
// validation (conformity across the cut, dist/validate_parts.h).
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "core/big_vector.h"
#include "core/partition.h"
#include "dist/piece.h"

namespace hexrefine::dist {

using Quad = std::array<int64_t, 4>;  // a face's global node ids, sorted

// The ranks a piece talks to: those within the ghost, and rank 0, which holds the
// orphans (and so talks to all). Symmetric; empty for a one-rank partition.
std::vector<int> piecePeers(const Partition& part);

// Collective among peers (piecePeers): sends each peer its bytes of `out` (an empty
// message if it has none) and returns what each peer sent, in the order of `peers`.
// Bytes meant for a rank that is not a peer are an InternalError naming `what`.
std::vector<Bytes> exchangeWithPeers(Comm& comm, const std::vector<int>& peers, std::map<int, Bytes>& out,
                                     const std::string& what);

// The rank whose box holds base cell c, and the owner of a node: the rank of the base
// cell whose half-open box holds it (the refiner's rule), or rank 0 for the orphans.
int ownerOfCell(const Partition& part, const std::array<int64_t, 3>& c);
int ownerOfNode(const Partition& part, const Key& k, int unitShift, int64_t id, int64_t orphanBase);

// Collective among peers: per piece node, whether it is another rank's (kForeignNode: in
// `foreign`, the part's foreignIds, ascending) and whether another rank's hexes use it
// (kUsedElsewhere: another rank lists it in its foreignIds, which each rank sends to the
// owners). One exchange of 8 bytes per foreign node. All zero for a one-rank partition.
constexpr uint8_t kForeignNode = 1, kUsedElsewhere = 2;
BigVector<uint8_t> nodeSharing(const Partition& part, const MeshPiece& piece, const std::vector<int64_t>& foreign);

struct CutFace {
    Quad q;
    uint32_t hex;  // piece hex
    uint8_t face;  // local face
    std::vector<int> ranks;  // where it was sent
    int across = -1;         // the rank holding its partner; -1: none (not conformal)
    uint8_t keptThere = 0;   // that rank's kept(partner)
};

// Whether a hex may have a face on the cut: every face holds corner 0 or corner 6, and a
// face on the cut has all its nodes shared (`sharing` is nodeSharing's, per piece node).
inline bool mayFaceTheCut(const std::array<uint32_t, 8>& hex, const uint8_t* sharing) {
    return (sharing[hex[0]] | sharing[hex[6]]) != 0;
}

// Collective: the piece's faces that may be shared with another rank, each with its
// partner's rank and kept flag. `kept` tells the partner rank about this rank's hex;
// `sharing` is nodeSharing's. `nearCut`, when the caller has them: the hexes that
// mayFaceTheCut, ascending; otherwise found here.
std::vector<CutFace> matchCutFaces(const Partition& part, const MeshPiece& piece, const BigVector<uint8_t>& sharing,
                                   const std::function<bool(size_t)>& kept,
                                   const std::vector<uint32_t>* nearCut = nullptr);

}  // namespace hexrefine::dist
