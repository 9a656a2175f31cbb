#include "dist/cut_faces.h"

#include <tbb/parallel_sort.h>

#include <algorithm>
#include <map>
#include <string>

#include "core/errors.h"
#include "core/hex_topology.h"

namespace hexrefine::dist {

// The rank whose box holds base cell c (every cell of the grid has one).
int ownerOfCell(const Partition& part, const std::array<int64_t, 3>& c) {
    for (size_t r = 0; r < part.boxes.size(); ++r)
        if (part.boxes[r].contains(c)) return int(r);
    throw InternalError("no rank's box holds base cell " + std::to_string(c[0]) + "," + std::to_string(c[1]) + "," +
                        std::to_string(c[2]));
}

// The owner of a node: the rank of the base cell whose half-open box holds it (the
// refiner's rule; the grid's upper faces belong to the last cells).
int ownerOfNode(const Partition& part, const Key& k, int unitShift, int64_t id, int64_t orphanBase) {
    if (id >= orphanBase) return 0;
    std::array<int64_t, 3> c;
    for (int a = 0; a < 3; ++a) c[size_t(a)] = std::min(k[a] >> unitShift, part.dims[size_t(a)] - 1);
    return ownerOfCell(part, c);
}

// The ranks a piece talks to: those within the ghost (a hex and its nodes are within 1
// base cell of the cell that makes it; the ghost leaves room), and rank 0, which holds
// the orphans (and so talks to all). Symmetric.
std::vector<int> piecePeers(const Partition& part) {
    std::vector<int> peers;
    if (!part.distributed()) return peers;
    const int me = part.rank;
    peers = part.ranksMeeting(grown(part.owned(), kGhostCells, part.dims));
    for (int r = 0; r < int(part.boxes.size()); ++r)
        if (r != me && (me == 0 || r == 0)) peers.push_back(r);
    std::sort(peers.begin(), peers.end());
    peers.erase(std::unique(peers.begin(), peers.end()), peers.end());
    return peers;
}

std::vector<Bytes> exchangeWithPeers(Comm& comm, const std::vector<int>& peers, std::map<int, Bytes>& out,
                                     const std::string& what) {
    for (const auto& [r, b] : out)
        if (!b.empty() && !std::binary_search(peers.begin(), peers.end(), r))
            throw InternalError(what + ": rank " + std::to_string(comm.rank()) + " has data for rank " + std::to_string(r) +
                                ", which it does not talk to");
    std::vector<std::pair<int, Bytes>> sends;
    for (int r : peers) sends.emplace_back(r, std::move(out[r]));
    return comm.exchange(sends, peers);
}

namespace {
// Every face of a hex holds corner 0 or corner 6: mayFaceTheCut (cut_faces.h) rests on it.
constexpr bool everyFaceHoldsCorner0Or6() {
    for (const auto& f : kFace) {
        bool has = false;
        for (int v : f) has = has || v == 0 || v == 6;
        if (!has) return false;
    }
    return true;
}
static_assert(everyFaceHoldsCorner0Or6());
}  // namespace

BigVector<uint8_t> nodeSharing(const Partition& part, const MeshPiece& piece, const std::vector<int64_t>& foreign) {
    const HexMesh& mesh = piece.mesh;
    const size_t nn = mesh.nodes.size();
    BigVector<uint8_t> s(nn, 0);
    if (!part.distributed()) {
        if (!foreign.empty()) throw InternalError("a one-rank piece uses another rank's nodes");
        return s;
    }
    // Both lists ascend: one merge pass marks the foreign nodes and sends each to its owner.
    std::map<int, Bytes> ask;
    size_t j = 0;
    for (size_t pn = 0; pn < nn && j < foreign.size(); ++pn) {
        if (piece.nodeIds[pn] != foreign[j]) continue;
        s[pn] = kForeignNode;
        put(ask[ownerOfNode(part, mesh.nodes[pn], mesh.unitShift, foreign[j], piece.orphanBase)], foreign[j]);
        ++j;
    }
    if (j != foreign.size())
        throw InternalError("rank " + std::to_string(part.rank) + "'s piece lacks the foreign node " +
                            std::to_string(foreign[j]));
    const std::vector<int> peers = piecePeers(part);
    const std::vector<Bytes> in = exchangeWithPeers(*part.comm, peers, ask, "the foreign nodes to their owners");
    for (size_t i = 0; i < in.size(); ++i) {
        Reader rd(in[i]);
        auto at = piece.nodeIds.begin();
        while (!rd.done()) {  // ascending, as the sender's foreign ids
            const int64_t g = rd.get<int64_t>();
            at = std::lower_bound(at, piece.nodeIds.end(), g);
            if (at == piece.nodeIds.end() || *at != g || s[size_t(at - piece.nodeIds.begin())] & kForeignNode)
                throw InternalError("rank " + std::to_string(peers[i]) + " takes rank " + std::to_string(part.rank) +
                                    " for the owner of node " + std::to_string(g) + ", which it does not own");
            s[size_t(at - piece.nodeIds.begin())] |= kUsedElsewhere;
        }
    }
    return s;
}

std::vector<CutFace> matchCutFaces(const Partition& part, const MeshPiece& piece, const BigVector<uint8_t>& sharing,
                                   const std::function<bool(size_t)>& kept, const std::vector<uint32_t>* nearCut) {
    const HexMesh& mesh = piece.mesh;
    const size_t nh = mesh.hexCount(), nn = mesh.nodes.size();
    const int me = part.rank, u = mesh.unitShift;
    Comm* comm = part.distributed() ? part.comm : nullptr;
    const std::vector<int> peers = piecePeers(part);
    // The faces two ranks share are not all on the boxes' planes (3-templates merge nodes
    // across cell faces), but each of their nodes is used by hexes of both ranks: the
    // faces with no partner here, off the grid's faces, whose four nodes are all shared
    // (cut_faces.h). Each goes to every rank whose box meets its nodes' cells grown by 2,
    // which includes the rank of the hex across and, by the same rule, makes that rank
    // send its copy back.
    const CellBox& box = part.owned();
    std::vector<CutFace> cut;
    if (comm && !box.empty()) {
        if (sharing.size() != nn) throw InternalError("cut faces: the node sharing is not the piece's");
        const uint8_t* shared = sharing.data();  // nonzero: shared with another rank
        struct LocalFace {
            std::array<uint32_t, 4> first;  // local ids, sorted
            std::pair<uint32_t, uint8_t> second;
        };
        // One pass over the hexes finds the few with a shared corner 0 or 6 (every face
        // holds one of them); their faces are listed from that list.
        std::vector<uint32_t> found;
        if (!nearCut)
            for (size_t h = 0; h < nh; ++h)
                if (mayFaceTheCut(mesh.hexes[h], shared)) found.push_back(uint32_t(h));
        const std::vector<uint32_t>& candidates = nearCut ? *nearCut : found;
        BigVector<LocalFace> faces;
        faces.reserve(candidates.size() * 6);
        for (const uint32_t h : candidates) {
            for (int f = 0; f < 6; ++f) {
                std::array<uint32_t, 4> q;
                bool all = true;
                for (int v = 0; v < 4; ++v) {
                    q[size_t(v)] = mesh.hexes[h][size_t(kFace[f][v])];
                    all = all && shared[size_t(q[size_t(v)])];
                }
                if (!all) continue;
                std::sort(q.begin(), q.end());
                faces.push_back({q, {h, uint8_t(f)}});
            }
        }
        // Paired by their sorted nodes in an open-addressing table (a sort of the half a
        // million faces near the shell's cut took 33 ms, a third of matching). The faces
        // left unpaired are visited in the order they were listed (by hex and face), so
        // the result does not depend on the table.
        const size_t nf = faces.size();
        size_t cap = 16;
        while (cap < 2 * nf) cap *= 2;
        const int shift = 64 - __builtin_ctzll(cap);
        BigVector<uint32_t> slot(cap, UINT32_MAX), partner(nf, UINT32_MAX);
        for (size_t i = 0; i < nf; ++i) {
            const std::array<uint32_t, 4>& q = faces[i].first;
            const uint64_t x = ((uint64_t(q[0]) << 32 | q[1]) * 0x9E3779B97F4A7C15ull) ^
                               ((uint64_t(q[2]) << 32 | q[3]) * 0xC2B2AE3D27D4EB4Full);
            for (size_t at = size_t((x ^ (x >> 29)) * 0xBF58476D1CE4E5B9ull >> shift);; at = (at + 1) & (cap - 1)) {
                const uint32_t k = slot[at];
                if (k == UINT32_MAX) {
                    slot[at] = uint32_t(i);
                    break;
                }
                if (faces[k].first != q) continue;
                if (partner[k] != UINT32_MAX)
                    throw InternalError("a face of rank " + std::to_string(me) + " is shared by more than two hexes");
                partner[k] = uint32_t(i);
                partner[i] = k;
                break;
            }
        }
        release(&slot);
        for (size_t i = 0; i < nf; ++i) {
            if (partner[i] != UINT32_MAX) continue;
            const std::array<uint32_t, 4>& q = faces[i].first;
            bool onGrid = false;
            for (int a = 0; a < 3 && !onGrid; ++a)
                for (int64_t plane : {int64_t(0), part.dims[size_t(a)] << u}) {
                    bool on = true;
                    for (int64_t n : q) on = on && mesh.nodes[size_t(n)][a] == plane;
                    onGrid = onGrid || on;
                }
            if (!onGrid) {
                CellBox around;
                for (int a = 0; a < 3; ++a) {
                    around.lo[size_t(a)] = INT64_MAX;
                    around.hi[size_t(a)] = INT64_MIN;
                }
                for (int64_t n : q)
                    for (int a = 0; a < 3; ++a) {
                        const int64_t c = std::min(mesh.nodes[size_t(n)][a] >> u, part.dims[size_t(a)] - 1);
                        around.lo[size_t(a)] = std::min(around.lo[size_t(a)], c);
                        around.hi[size_t(a)] = std::max(around.hi[size_t(a)], c + 1);
                    }
                CutFace c;
                for (int v = 0; v < 4; ++v) c.q[size_t(v)] = piece.nodeIds[size_t(q[size_t(v)])];
                std::sort(c.q.begin(), c.q.end());
                c.hex = faces[i].second.first;
                c.face = faces[i].second.second;
                c.ranks = part.ranksMeeting(grown(around, 2, part.dims));
                cut.push_back(std::move(c));
            }
        }
    }
    if (!comm) return cut;
    std::map<int, Bytes> out;
    for (const CutFace& c : cut)
        for (int r : c.ranks) {
            Bytes& b = out[r];
            for (int64_t id : c.q) put(b, id);
            put(b, uint8_t(kept(c.hex)));
        }
    const std::vector<Bytes> in = exchangeWithPeers(*comm, peers, out, "the faces on the cut");
    // The copies sent here of faces this rank also has. Faces sent here that this rank
    // does not have were for another rank near them.
    std::vector<std::pair<Quad, size_t>> mine(cut.size());
    for (size_t i = 0; i < cut.size(); ++i) mine[i] = {cut[i].q, i};
    tbb::parallel_sort(mine.begin(), mine.end());
    for (size_t i = 0; i < peers.size(); ++i) {
        Reader rd(in[i]);
        while (!rd.done()) {
            Quad q;
            for (int64_t& id : q) id = rd.get<int64_t>();
            const uint8_t k = rd.get<uint8_t>();
            auto it = std::lower_bound(mine.begin(), mine.end(), std::make_pair(q, size_t(0)));
            if (it == mine.end() || it->first != q) continue;
            CutFace& c = cut[it->second];
            if (c.across >= 0)
                throw InternalError("a face of rank " + std::to_string(me) + " is also a face of ranks " +
                                    std::to_string(c.across) + " and " + std::to_string(peers[i]));
            c.across = peers[i];
            c.keptThere = k;
        }
    }
    return cut;
}

}  // namespace hexrefine::dist
