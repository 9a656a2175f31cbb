#include "core/partition.h"

#include <openvdb/tree/LeafManager.h>

#include <algorithm>
#include <string>

#include "core/errors.h"

namespace hexrefine {

CellBox grown(const CellBox& b, int64_t g, const std::array<int64_t, 3>& dims) {
    if (b.empty()) return b;
    CellBox o;
    for (size_t a = 0; a < 3; ++a) {
        o.lo[a] = std::max<int64_t>(0, b.lo[a] - g);
        o.hi[a] = std::min(dims[a], b.hi[a] + g);
    }
    return o;
}

CellBox intersection(const CellBox& a, const CellBox& b) {
    CellBox o;
    for (size_t k = 0; k < 3; ++k) {
        o.lo[k] = std::max(a.lo[k], b.lo[k]);
        o.hi[k] = std::min(a.hi[k], b.hi[k]);
    }
    return o.empty() ? CellBox{} : o;
}

Partition Partition::whole(const std::array<int64_t, 3>& dims) {
    Partition p;
    p.dims = dims;
    CellBox b;
    b.hi = dims;
    p.boxes = {b};
    return p;
}

int64_t Partition::ghostCellsAt(int L) const {
    if (L <= 0) return ghostCells;
    const int64_t reach = L >= 2 ? 1 : 2;  // 3 cells of level L, in base cells rounded up
    return std::min(ghostCells, 1 + reach);
}

std::vector<int> Partition::ranksMeeting(const CellBox& box) const {
    std::vector<int> out;
    for (size_t r = 0; r < boxes.size(); ++r)
        if (int(r) != rank && !intersection(boxes[r], box).empty()) out.push_back(int(r));
    return out;
}

CoordBBox cellBoxAt(const CellBox& b, int L) {
    if (b.empty()) return CoordBBox();  // OpenVDB's empty box
    return CoordBBox(Coord(int(b.lo[0] << L), int(b.lo[1] << L), int(b.lo[2] << L)),
                     Coord(int((b.hi[0] << L) - 1), int((b.hi[1] << L) - 1), int((b.hi[2] << L) - 1)));
}

CoordBBox ownedNodesAt(const CellBox& b, int L, const std::array<int64_t, 3>& dims) {
    if (b.empty()) return CoordBBox();
    Coord lo, hi;
    for (size_t a = 0; a < 3; ++a) {
        lo[int(a)] = int(b.lo[a] << L);
        hi[int(a)] = int((b.hi[a] << L) - (b.hi[a] == dims[a] ? 0 : 1));
    }
    return CoordBBox(lo, hi);
}

CoordBBox allNodesAt(const CellBox& b, int L) {
    if (b.empty()) return CoordBBox();
    return CoordBBox(Coord(int(b.lo[0] << L), int(b.lo[1] << L), int(b.lo[2] << L)),
                     Coord(int(b.hi[0] << L), int(b.hi[1] << L), int(b.hi[2] << L)));
}

int64_t countIn(const MaskTree& t, const CoordBBox& box) {
    if (box.empty()) return 0;
    int64_t n = 0;
    for (auto leaf = t.cbeginLeaf(); leaf; ++leaf) {
        const CoordBBox lb = leaf->getNodeBoundingBox();
        if (!lb.hasOverlap(box)) continue;
        if (box.isInside(lb)) {
            n += int64_t(leaf->onVoxelCount());
            continue;
        }
        for (auto it = leaf->cbeginValueOn(); it; ++it) n += box.isInside(it.getCoord());
    }
    if (t.hasActiveTiles())  // rare: the engine voxelizes; the walk below visits every voxel
        for (auto it = t.cbeginValueOn(); it; ++it)
            if (!it.isVoxelValue()) {
                CoordBBox tb;
                it.getBoundingBox(tb);
                tb.intersect(box);
                if (!tb.empty()) n += int64_t(tb.volume());
            }
    return n;
}

MaskTree::Ptr clippedTo(const MaskTree& t, const CoordBBox& box) {
    if (box.empty()) return std::make_shared<MaskTree>(false);
    if (t.hasActiveTiles()) {
        // Targets from criteria hold boxes as tiles: intersect with a box of tiles
        // (as core/regions.cpp does), then work on voxels.
        auto out = std::make_shared<MaskTree>(t);
        MaskTree keep(false);
        keep.fill(box, true, true);
        out->topologyIntersection(keep);
        if (out->hasActiveTiles()) out->voxelizeActiveTiles();
        return out;
    }
    auto out = std::make_shared<MaskTree>(false);
    openvdb::tree::ValueAccessor<MaskTree> acc(*out);
    for (auto leaf = t.cbeginLeaf(); leaf; ++leaf) {
        const CoordBBox lb = leaf->getNodeBoundingBox();
        if (!lb.hasOverlap(box)) continue;
        if (box.isInside(lb)) {
            if (leaf->onVoxelCount()) acc.addLeaf(new MaskTree::LeafNodeType(*leaf));
            continue;
        }
        for (auto it = leaf->cbeginValueOn(); it; ++it)
            if (box.isInside(it.getCoord())) acc.setValueOn(it.getCoord());
    }
    return out;
}

// --- marks ---------------------------------------------------------------------------

Bytes packVoxels(const MaskTree& t, const CoordBBox& box) {
    Bytes b;
    for (auto leaf = t.cbeginLeaf(); leaf; ++leaf) {
        if (!leaf->getNodeBoundingBox().hasOverlap(box)) continue;
        for (auto it = leaf->cbeginValueOn(); it; ++it) {
            const Coord c = it.getCoord();
            if (!box.isInside(c)) continue;
            put(b, int32_t(c.x()));
            put(b, int32_t(c.y()));
            put(b, int32_t(c.z()));
        }
    }
    return b;
}

void unpackVoxels(const Bytes& b, const CoordBBox& allowed, MaskTree& into, int from) {
    if (b.size() % 12) throw InternalError("a mark message from rank " + std::to_string(from) + " is cut short");
    openvdb::tree::ValueAccessor<MaskTree> acc(into);
    Reader r(b);
    while (!r.done()) {
        const int32_t x = r.get<int32_t>(), y = r.get<int32_t>(), z = r.get<int32_t>();
        const Coord c(x, y, z);
        if (!allowed.isInside(c))
            throw InternalError("rank " + std::to_string(from) + " sent a mark outside its box");
        acc.setValueOn(c);
    }
}

MarkSync::MarkSync(const Partition& part, int L) : part_(part) {
    ownedNodes_ = ownedNodesAt(part.owned(), L, part.dims);
    const CellBox ghost = part.ghost(L);
    // Ranks whose ghost holds nodes this rank owns, or whose owned nodes are in this
    // rank's ghost: with boxes grown alike, the same set.
    peers_ = part.ranksMeeting(grown(ghost, 1, part.dims));
    for (int r : peers_) {
        const CellBox& b = part.boxes[size_t(r)];
        peerGhost_.push_back(allNodesAt(part.ghostOf(r, L), L));
        peerOwned_.push_back(ownedNodesAt(b, L, part.dims));
    }
}

void MarkSync::send(const MaskTree& owned, MaskTree& into) {
    std::vector<std::pair<int, Bytes>> sends;
    for (size_t k = 0; k < peers_.size(); ++k) sends.emplace_back(peers_[k], packVoxels(owned, peerGhost_[k]));
    const std::vector<Bytes> got = part_.comm->exchange(sends, peers_);
    for (size_t k = 0; k < peers_.size(); ++k) unpackVoxels(got[k], peerOwned_[k], into, peers_[k]);
}

void MarkSync::initial(MaskTree& nodes) {
    MaskTree::Ptr owned = clippedTo(nodes, ownedNodes_);
    MaskTree received(false);
    send(*owned, received);
    nodes.clear();
    nodes.topologyUnion(*owned);
    nodes.topologyUnion(received);
}

bool MarkSync::round(MaskTree& nodes, MaskTree::Ptr& add) {
    MaskTree::Ptr owned = clippedTo(*add, ownedNodes_);
    auto received = std::make_shared<MaskTree>(false);
    send(*owned, *received);
    const bool any = part_.comm->max(int64_t(!owned->empty())) > 0;
    nodes.topologyUnion(*owned);
    received->topologyDifference(nodes);
    nodes.topologyUnion(*received);
    owned->topologyUnion(*received);
    add = owned;
    return any;
}

// --- numbering -----------------------------------------------------------------------

bool leafOrderLess(const Coord& a, const Coord& b) {
    for (int shift : {12, 7, 3})
        for (int k = 0; k < 3; ++k) {
            const int x = a[k] >> shift, y = b[k] >> shift;
            if (x != y) return x < y;
        }
    return false;
}

LeafNumbering numberLeaves(const Partition& part, const std::vector<LeafCount>& mine) {
    LeafNumbering out;
    out.start.resize(mine.size());
    if (!part.distributed()) {
        for (size_t i = 0; i < mine.size(); ++i) {
            out.start[i] = {out.nodes, out.hexes};
            out.nodes += mine[i].nodes;
            out.hexes += mine[i].hexes;
        }
        return out;
    }
    Comm& comm = *part.comm;
    Bytes b;
    for (const LeafCount& l : mine) {
        put(b, l.level);
        put(b, int32_t(l.origin.x()));
        put(b, int32_t(l.origin.y()));
        put(b, int32_t(l.origin.z()));
        put(b, l.nodes);
        put(b, l.hexes);
    }
    const std::vector<Bytes> all = comm.gather(std::move(b), 0);
    std::vector<std::pair<int, Bytes>> replies;
    std::vector<int64_t> totals{0, 0};
    if (comm.rank() == 0) {
        // Merge every rank's list (each already in (level, leaf) order) into the serial order.
        struct Entry {
            LeafCount c;
            int rank;
            size_t index;
        };
        std::vector<Entry> entries;
        std::vector<std::vector<LeafStart>> starts(all.size());  // per rank, in its order
        for (size_t r = 0; r < all.size(); ++r) {
            Reader rd(all[r]);
            size_t i = 0;
            while (!rd.done()) {
                Entry e;
                e.c.level = rd.get<int32_t>();
                const int32_t x = rd.get<int32_t>(), y = rd.get<int32_t>(), z = rd.get<int32_t>();
                e.c.origin = Coord(x, y, z);
                e.c.nodes = rd.get<int64_t>();
                e.c.hexes = rd.get<int64_t>();
                e.rank = int(r);
                e.index = i++;
                entries.push_back(e);
            }
            starts[r].resize(i);
        }
        std::sort(entries.begin(), entries.end(), [](const Entry& p, const Entry& q) {
            if (p.c.level != q.c.level) return p.c.level < q.c.level;
            if (leafOrderLess(p.c.origin, q.c.origin)) return true;
            if (leafOrderLess(q.c.origin, p.c.origin)) return false;
            return p.rank < q.rank;
        });
        int64_t n = 0, h = 0;
        for (size_t i = 0; i < entries.size(); ++i) {
            const Entry& e = entries[i];
            if (i > 0 && entries[i - 1].c.level == e.c.level && entries[i - 1].c.origin == e.c.origin)
                throw InternalError("two ranks hold the same leaf of final cells");
            starts[size_t(e.rank)][e.index] = {n, h};
            n += e.c.nodes;
            h += e.c.hexes;
        }
        totals = {n, h};
        for (size_t r = 0; r < all.size(); ++r) {
            Bytes rb;
            for (const LeafStart& s : starts[r]) {
                put(rb, s.node);
                put(rb, s.hex);
            }
            replies.emplace_back(int(r), std::move(rb));
        }
    }
    const Bytes reply = comm.exchange(replies, {0})[0];
    Reader rd(reply);
    for (LeafStart& s : out.start) {
        s.node = rd.get<int64_t>();
        s.hex = rd.get<int64_t>();
    }
    comm.sum(totals);  // only rank 0's are non-zero
    out.nodes = totals[0];
    out.hexes = totals[1];
    return out;
}

// --- cell values across the cut --------------------------------------------------------

namespace {

// Slots of the cells of `slots` inside `box` (level-L cells), in leaf order.
std::vector<int32_t> slotsIn(const Int32Tree& slots, const CoordBBox& box) {
    std::vector<int32_t> out;
    if (box.empty()) return out;
    for (auto leaf = slots.cbeginLeaf(); leaf; ++leaf) {
        if (!leaf->getNodeBoundingBox().hasOverlap(box)) continue;
        for (auto it = leaf->cbeginValueOn(); it; ++it)
            if (box.isInside(it.getCoord())) out.push_back(*it);
    }
    return out;
}

}  // namespace

void exchangeCellValues(const Partition& part, int L, const Int32Tree& slots, std::vector<int64_t>& values,
                        int64_t depth) {
    if (!part.distributed()) return;
    const CellBox& me = part.owned();
    const std::vector<int> peers = part.ranksMeeting(grown(me, depth, part.dims));
    std::vector<std::pair<int, Bytes>> sends;
    for (int r : peers) {
        const CellBox zone = intersection(me, grown(part.boxes[size_t(r)], depth, part.dims));
        Bytes b;
        for (int32_t s : slotsIn(slots, cellBoxAt(zone, L))) put(b, values[size_t(s)]);
        sends.emplace_back(r, std::move(b));
    }
    const std::vector<Bytes> got = part.comm->exchange(sends, peers);
    for (size_t k = 0; k < peers.size(); ++k) {
        const CellBox zone = intersection(part.boxes[size_t(peers[k])], grown(me, depth, part.dims));
        const std::vector<int32_t> s = slotsIn(slots, cellBoxAt(zone, L));
        if (got[k].size() != s.size() * sizeof(int64_t))
            throw InternalError("level " + std::to_string(L) + ": rank " + std::to_string(peers[k]) + " has " +
                                std::to_string(got[k].size() / sizeof(int64_t)) + " final cells next to rank " +
                                std::to_string(part.rank) + ", which sees " + std::to_string(s.size()));
        Reader rd(got[k]);
        for (int32_t slot : s) values[size_t(slot)] = rd.get<int64_t>();
    }
}

std::vector<Key> unionOfKeys(const Partition& part, std::vector<Key> mine) {
    std::sort(mine.begin(), mine.end());
    mine.erase(std::unique(mine.begin(), mine.end()), mine.end());
    if (!part.distributed()) return mine;
    Comm& comm = *part.comm;
    Bytes b;
    for (const Key& k : mine) put(b, k);
    const std::vector<Bytes> all = comm.gather(std::move(b), 0);
    Bytes merged;
    if (comm.rank() == 0) {
        std::vector<Key> keys;
        for (const Bytes& a : all) {
            Reader rd(a);
            while (!rd.done()) keys.push_back(rd.get<Key>());
        }
        std::sort(keys.begin(), keys.end());
        keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
        for (const Key& k : keys) put(merged, k);
    }
    merged = comm.broadcast(std::move(merged), 0);
    std::vector<Key> out;
    Reader rd(merged);
    while (!rd.done()) out.push_back(rd.get<Key>());
    return out;
}

}  // namespace hexrefine
