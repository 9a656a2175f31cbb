#include "core/surface_level_set.h"

#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <openvdb/util/NullInterrupter.h>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <type_traits>

#include "core/errors.h"

namespace hexrefine {

namespace {

namespace m2v = openvdb::tools::mesh_to_volume_internal;
using openvdb::Coord;
using openvdb::CoordBBox;
using openvdb::Int32;
using FloatTree = openvdb::FloatTree;
using Leaf = FloatTree::LeafNodeType;
using Node2 = FloatTree::RootNodeType::ChildNodeType;
using Node1 = Node2::ChildNodeType;
using IndexTree = openvdb::Int32Tree;
using MaskTree = openvdb::BoolTree;

// OpenVDB's mesh adapter over the whole triangle list, so that polygon indices (the
// voxels' closest triangles) and the count (OpenVDB subdivides the triangles of a mesh
// of fewer than 1000) are the whole build's; a triangle this rank does not voxelise has
// no vertices.
class TriangleSubset {
public:
    TriangleSubset(const std::vector<openvdb::Vec3s>& p, const std::vector<openvdb::Vec3I>& t,
                   const std::vector<uint8_t>* use)
        : p_(p), t_(t), use_(use) {}
    size_t polygonCount() const { return t_.size(); }
    size_t pointCount() const { return p_.size(); }
    size_t vertexCount(size_t n) const { return !use_ || (*use_)[n] ? 3 : 0; }
    void getIndexSpacePoint(size_t n, size_t v, openvdb::Vec3d& pos) const {
        const openvdb::Vec3s& q = p_[t_[n][int(v)]];
        pos[0] = double(q[0]), pos[1] = double(q[1]), pos[2] = double(q[2]);
    }

private:
    const std::vector<openvdb::Vec3s>& p_;
    const std::vector<openvdb::Vec3I>& t_;
    const std::vector<uint8_t>* use_;
};

// The slab axis and the other two, in order.
struct Axes {
    int a, u, v;
};
Axes axesOf(int a) { return {a, a == 0 ? 1 : 0, a == 2 ? 1 : 2}; }

bool ownsAlong(const CoordBBox& own, int a, int64_t x) { return !own.empty() && x >= own.min()[a] && x <= own.max()[a]; }

constexpr int32_t kFar = 1 << 29;

// What rank q builds: its owned and read boxes along the axis grown by the margin,
// unbounded across it; empty for a rank with no part.
CoordBBox builtBox(const SurfaceSlabs& s, int q, int margin) {
    const CoordBBox& own = s.owned[size_t(q)];
    const CoordBBox& rd = s.read[size_t(q)];
    if (own.empty()) return CoordBBox();
    const int a = s.axis;
    const int64_t lo = std::min<int64_t>(own.min()[a], rd.min()[a]) - margin;
    const int64_t hi = std::max<int64_t>(own.max()[a], rd.max()[a]) + margin;
    // "Unbounded" is 2^29 either way: OpenVDB's clip overflows on a box of 2^31 voxels; a level
    // set spans at most 2^28 (core/level_set.cpp).
    CoordBBox b(Coord(-kFar), Coord(kFar));
    b.min()[a] = int32_t(std::max<int64_t>(lo, -kFar));
    b.max()[a] = int32_t(std::min<int64_t>(hi, kFar));
    return b;
}

// A block of `size` voxels at o meets box b along the axis (b is unbounded across it).
bool meetsAlong(const CoordBBox& b, int a, const Coord& o, int64_t size) {
    return !b.empty() && int64_t(o[a]) + size - 1 >= b.min()[a] && int64_t(o[a]) <= b.max()[a];
}

// All-to-all: every rank's bytes, this rank's own included, in rank order.
std::vector<Bytes> allGather(Comm& comm, const Bytes& mine) {
    std::vector<std::pair<int, Bytes>> sends;
    std::vector<int> from;
    for (int q = 0; q < comm.size(); ++q)
        if (q != comm.rank()) sends.emplace_back(q, mine), from.push_back(q);
    std::vector<Bytes> got = comm.exchange(sends, from);
    got.insert(got.begin() + comm.rank(), mine);
    return got;
}

void putCoord(Bytes& b, const Coord& c) {
    for (int i = 0; i < 3; ++i) put(b, int32_t(c[i]));
}
Coord getCoord(Reader& r) {
    Coord c;
    for (int i = 0; i < 3; ++i) c[i] = r.get<int32_t>();
    return c;
}

// --- the exterior sign over slabs ----------------------------------------------------------

uint64_t rowKey(const Coord& o, const Axes& x) { return (uint64_t(uint32_t(o[x.u])) << 32) | uint32_t(o[x.v]); }
Coord rowLeaf(uint64_t key, int32_t along, const Axes& x) {
    Coord c;
    c[x.a] = along;
    c[x.u] = int32_t(uint32_t(key >> 32));
    c[x.v] = int32_t(uint32_t(key));
    return c;
}
openvdb::Index faceOffset(int at, int u, int v, const Axes& x) {
    Coord c;
    c[x.a] = at, c[x.u] = u, c[x.v] = v;
    return Leaf::coordToOffset(c);
}
// The exterior (negative, while the sign is traced) voxels of a leaf's face across the
// axis at `at` (0 or 7), bit 8u + v.
uint64_t exteriorFace(const Leaf& l, int at, const Axes& x) {
    const float* d = l.buffer().data();
    uint64_t m = 0;
    for (int u = 0; u < 8; ++u)
        for (int v = 0; v < 8; ++v)
            if (d[faceOffset(at, u, v, x)] < 0.0f) m |= uint64_t(1) << (8 * u + v);
    return m;
}
// A cap: active (OpenVDB finds a row's next leaf only within the active leaves' bounds),
// the surface everywhere (OpenVDB's sweep stops at and never changes a voxel of
// 0), but for the exterior voxels of the neighbour's face, on its face at `at`.
void setCap(Leaf& cap, uint64_t exterior, int at, const Axes& x) {
    float* d = cap.buffer().data();
    std::fill(d, d + Leaf::SIZE, 0.0f);
    for (int u = 0; u < 8; ++u)
        for (int v = 0; v < 8; ++v)
            if (exterior >> (8 * u + v) & 1) d[faceOffset(at, u, v, x)] = -1.0f;
}

// The exterior that the changed leaves' negative voxels add to a tree that a trace has
// already closed, by the flood of OpenVDB's traceExteriorBoundaries started from them
// alone. The trace's outcome is the least set of voxels closed under that flood (a
// voxel above 0.75 next to a negative one, within a leaf or across a face to the next
// leaf of its row, turns negative) that holds its sweeps' seeds, the faces at the row
// ends; a sweep turns only voxels that the flood reaches from those. So from a closed
// tree, flooding from the leaves whose voxels changed reaches what a whole new trace
// would, without its sweeps of every row.
void extendExterior(FloatTree& tree, std::vector<const Leaf*> changed) {
    m2v::LeafNodeConnectivityTable<FloatTree> table(tree);
    const size_t n = table.size();
    std::sort(changed.begin(), changed.end());
    std::unique_ptr<bool[]> now(new bool[n]), next(new bool[n]), voxels(new bool[n * Leaf::SIZE]);
    bool any = false;
    for (size_t i = 0; i < n; ++i) {
        now[i] = std::binary_search(changed.begin(), changed.end(), table.nodes()[i]);
        any = any || now[i];
        next[i] = false;
    }
    std::fill(voxels.get(), voxels.get() + n * Leaf::SIZE, false);
    const tbb::blocked_range<size_t> all(0, n);
    while (any) {
        tbb::parallel_for(all, m2v::SeedFillExteriorSign<FloatTree>(table.nodes(), now.get()));
        tbb::parallel_for(all, m2v::SeedPoints<FloatTree>(table, now.get(), next.get(), voxels.get()));
        std::swap(now, next);
        any = std::find(now.get(), now.get() + n, true) != now.get() + n;
        if (any) tbb::parallel_for(all, m2v::SyncVoxelMask<FloatTree>(table.nodes(), now.get(), voxels.get()));
    }
}

// OpenVDB's traceExteriorBoundaries over the slabs (see the file comment). Seeds are the
// faces at the ends of the whole rows; flooding fills what they reach, so the outcome is
// a fixed point that the caps make each rank's sweep reach too. The first round traces
// the rank's leaves; each later one floods from the caps that changed (extendExterior).
void exteriorOverSlabs(FloatTree& dist, const SurfaceSlabs& s, int margin) {
    Comm& comm = *s.comm;
    const int me = comm.rank(), P = comm.size();
    const Axes x = axesOf(s.axis);
    const CoordBBox& own = s.owned[size_t(me)];
    const float bg = dist.background();
    // The sweep sees this rank's own leaves and the caps only.
    FloatTree mine(bg);
    {
        std::vector<Coord> origins;
        for (auto it = dist.cbeginLeaf(); it; ++it)
            if (ownsAlong(own, x.a, it->origin()[x.a])) origins.push_back(it->origin());
        for (const Coord& o : origins) mine.addLeaf(dist.stealNode<Leaf>(o, bg, false));
    }
    struct Row {
        int32_t first = 0, last = 0;
        Leaf *lo = nullptr, *hi = nullptr, *capLo = nullptr, *capHi = nullptr;
        uint64_t sentFirst = 0, sentLast = 0, before = 0, after = 0;
        uint64_t capBefore = 0, capAfter = 0;  // what the caps hold
        bool hasBefore = false, hasAfter = false;
    };
    std::map<uint64_t, Row> rows;
    for (auto it = mine.beginLeaf(); it; ++it) {
        const int32_t at = it->origin()[x.a];
        auto [r, fresh] = rows.try_emplace(rowKey(it->origin(), x));
        Row& w = r->second;
        if (fresh || at < w.first) w.first = at, w.lo = &*it;
        if (fresh || at > w.last) w.last = at, w.hi = &*it;
    }
    std::vector<int> from;
    for (int q = 0; q < P; ++q)
        if (q != me) from.push_back(q);
    bool traced = false;
    for (;;) {
        Bytes msg;
        msg.reserve(rows.size() * 24);
        for (const auto& [k, w] : rows) {
            put(msg, k);
            put(msg, w.sentFirst);
            put(msg, w.sentLast);
        }
        std::vector<std::pair<int, Bytes>> sends;
        for (int q : from) sends.emplace_back(q, msg);
        const std::vector<Bytes> got = comm.exchange(sends, from);
        // The nearest rank before this one with a row holds its nearest leaf before; the
        // ranks before in ascending order (the last wins), those after in descending.
        auto take = [&](size_t i) {
            Reader rd(got[i]);
            const bool before = from[i] < me;
            while (!rd.done()) {
                const auto k = rd.get<uint64_t>();
                const auto f = rd.get<uint64_t>(), l = rd.get<uint64_t>();
                auto it = rows.find(k);
                if (it == rows.end()) continue;
                if (before) it->second.hasBefore = true, it->second.before = l;
                else it->second.hasAfter = true, it->second.after = f;
            }
        };
        for (size_t i = 0; i < from.size(); ++i)
            if (from[i] < me) take(i);
        for (size_t i = from.size(); i-- > 0;)
            if (from[i] > me) take(i);
        std::vector<const Leaf*> changedCaps;
        for (auto& [k, w] : rows) {
            if (w.hasBefore && (!w.capLo || w.before != w.capBefore)) {
                if (!w.capLo) {
                    w.capLo = new Leaf(rowLeaf(k, own.min()[x.a] - 8, x), 0.0f, true);
                    mine.addLeaf(w.capLo);
                }
                setCap(*w.capLo, w.before, 7, x);
                w.capBefore = w.before;
                changedCaps.push_back(w.capLo);
            }
            if (w.hasAfter && (!w.capHi || w.after != w.capAfter)) {
                if (!w.capHi) {
                    w.capHi = new Leaf(rowLeaf(k, own.max()[x.a] + 1, x), 0.0f, true);
                    mine.addLeaf(w.capHi);
                }
                setCap(*w.capHi, w.after, 0, x);
                w.capAfter = w.after;
                changedCaps.push_back(w.capHi);
            }
        }
        if (!traced) openvdb::tools::traceExteriorBoundaries(mine);
        else if (!changedCaps.empty()) extendExterior(mine, std::move(changedCaps));
        traced = true;
        int64_t changed = 0;
        for (auto& [k, w] : rows) {
            const uint64_t f = exteriorFace(*w.lo, 0, x), l = exteriorFace(*w.hi, 7, x);
            changed |= f != w.sentFirst || l != w.sentLast;
            w.sentFirst = f, w.sentLast = l;
        }
        if (comm.max(changed) == 0) break;
    }
    // The caps out, the leaves back.
    {
        std::vector<Coord> origins;
        for (auto it = mine.cbeginLeaf(); it; ++it) origins.push_back(it->origin());
        for (const Coord& o : origins) {
            Leaf* l = mine.stealNode<Leaf>(o, bg, false);
            if (ownsAlong(own, x.a, o[x.a])) dist.addLeaf(l);
            else delete l;
        }
    }
    // The leaves of the margins take their owners' exterior voxels.
    std::vector<std::pair<int, Bytes>> sends;
    for (int q : from) {
        Bytes b;
        const CoordBBox theirs = builtBox(s, q, margin);
        for (auto it = dist.cbeginLeaf(); it; ++it) {
            const Coord o = it->origin();
            if (!ownsAlong(own, x.a, o[x.a]) || !meetsAlong(theirs, x.a, o, 8)) continue;
            uint64_t m[8] = {};
            bool any = false;
            const float* d = it->buffer().data();
            for (openvdb::Index i = 0; i < Leaf::SIZE; ++i)
                if (d[i] < 0.0f) m[i / 64] |= uint64_t(1) << (i % 64), any = true;
            if (!any) continue;
            putCoord(b, o);
            for (uint64_t w : m) put(b, w);
        }
        sends.emplace_back(q, std::move(b));
    }
    for (const Bytes& b : comm.exchange(sends, from)) {
        Reader rd(b);
        while (!rd.done()) {
            const Coord o = getCoord(rd);
            uint64_t m[8];
            for (uint64_t& w : m) w = rd.get<uint64_t>();
            Leaf* l = dist.probeLeaf(o);
            if (!l) throw InternalError("surface level set: another rank's leaf at (" + std::to_string(o.x()) + ", " +
                                    std::to_string(o.y()) + ", " + std::to_string(o.z()) + ") is missing in this one's margin");
            float* d = l->buffer().data();
            for (openvdb::Index i = 0; i < Leaf::SIZE; ++i)
                if ((m[i / 64] >> (i % 64) & 1) && d[i] > 0.0f) d[i] = -d[i];
        }
    }
}

// --- the tile signs over slabs ---------------------------------------------------------------

// One internal node's table after OpenVDB's signed flood fill: each entry a child (2) or a
// tile inside (1) or outside (0), and the node's first and last signs. `child` per entry:
// 0 a tile, else 1 | first negative << 1 | last negative << 2.
struct FloodedNode {
    std::vector<uint8_t> state;
    bool first = false, last = false;
};
FloodedNode floodNode(const std::vector<uint8_t>& child, int log2) {
    const int D = 1 << log2, N = D * D * D;
    FloodedNode r;
    r.state.assign(size_t(N), 0);
    auto isChild = [&](int i) { return child[size_t(i)] != 0; };
    auto lastIn = [&](int i) { return (child[size_t(i)] & 4) != 0; };
    int first = 0;
    while (first < N && !isChild(first)) ++first;
    if (first == N) return r;  // not made: a node exists for a child
    bool xIn = (child[size_t(first)] & 2) != 0;
    for (int x = 0; x < D; ++x) {
        const int x00 = x << (2 * log2);
        if (isChild(x00)) xIn = lastIn(x00);
        bool yIn = xIn;
        for (int y = 0; y < D; ++y) {
            const int xy0 = x00 + (y << log2);
            if (isChild(xy0)) yIn = lastIn(xy0);
            bool zIn = yIn;
            for (int z = 0; z < D; ++z) {
                const int i = xy0 + z;
                if (isChild(i)) zIn = lastIn(i), r.state[size_t(i)] = 2;
                else r.state[size_t(i)] = zIn ? 1 : 0;
            }
        }
    }
    r.first = isChild(0) ? (child[0] & 2) != 0 : r.state[0] == 1;
    r.last = isChild(N - 1) ? lastIn(N - 1) : r.state[size_t(N - 1)] == 1;
    return r;
}
size_t tableIndex(const Coord& c, int childBits, int log2) {
    const int mask = (1 << log2) - 1;
    return size_t((((c.x() >> childBits) & mask) << (2 * log2)) | (((c.y() >> childBits) & mask) << log2) |
                  ((c.z() >> childBits) & mask));
}
Coord tableOrigin(const Coord& node, size_t i, int childBits, int log2) {
    const int mask = (1 << log2) - 1, n = int(i);
    return node + Coord(((n >> (2 * log2)) & mask) << childBits, ((n >> log2) & mask) << childBits,
                        (n & mask) << childBits);
}

// After OpenVDB's signed flood fill of this rank's tree: its tiles in the built box set
// to what the whole tree's flood fill gives them, from every rank's leaves.
void floodTilesOverSlabs(FloatTree& dist, IndexTree& index, const SurfaceSlabs& s, float outside, float inside,
                         const CoordBBox& built) {
    Comm& comm = *s.comm;
    const Axes x = axesOf(s.axis);
    const CoordBBox& own = s.owned[size_t(comm.rank())];
    Bytes mine;
    for (auto it = dist.cbeginLeaf(); it; ++it) {
        if (!ownsAlong(own, x.a, it->origin()[x.a])) continue;
        putCoord(mine, it->origin());
        const float* d = it->buffer().data();
        put(mine, uint8_t((d[0] < 0.0f ? 2 : 0) | (d[Leaf::SIZE - 1] < 0.0f ? 4 : 0) | 1));
    }
    std::map<Coord, std::vector<uint8_t>> children1, children2;
    for (const Bytes& b : allGather(comm, mine)) {
        Reader rd(b);
        while (!rd.done()) {
            const Coord o = getCoord(rd);
            const uint8_t f = rd.get<uint8_t>();
            std::vector<uint8_t>& t = children1[o & ~(Node1::DIM - 1)];
            t.resize(Node1::NUM_VALUES, 0);
            t[tableIndex(o, 3, 4)] = f;
        }
    }
    std::map<Coord, FloodedNode> flooded1, flooded2;
    for (const auto& [k, t] : children1) {
        FloodedNode f = floodNode(t, 4);
        std::vector<uint8_t>& t2 = children2[k & ~(Node2::DIM - 1)];
        t2.resize(Node2::NUM_VALUES, 0);
        t2[tableIndex(k, 7, 5)] = uint8_t(1 | (f.first ? 2 : 0) | (f.last ? 4 : 0));
        flooded1.emplace(k, std::move(f));
    }
    for (const auto& [k, t] : children2) flooded2.emplace(k, floodNode(t, 5));
    // The root fills the gaps along z between two children whose facing ends are inside.
    std::set<Coord> rootInside;
    for (auto a = flooded2.begin(), b = std::next(a); a != flooded2.end() && b != flooded2.end(); ++a, ++b) {
        const Coord d = b->first - a->first;
        if (d.x() != 0 || d.y() != 0 || d.z() == int(Node2::DIM)) continue;
        if (!a->second.last || !b->second.first) continue;
        for (Coord c = a->first + Coord(0, 0, Node2::DIM); c.z() != b->first.z(); c[2] += Node2::DIM) rootInside.insert(c);
    }
    auto value = [&](bool in) { return in ? inside : outside; };
    const Int32 noIndex = Int32(openvdb::util::INVALID_IDX);
    auto setTile = [&](openvdb::Index level, const Coord& o, float v) {
        dist.addTile(level, o, v, false);
        index.addTile(level, o, noIndex, false);
    };
    // Each internal node's flooded table (of ParentT, passed as a null pointer for its
    // type): a slot the whole tree floods becomes that tile here unless it is one already.
    auto apply = [&](const std::map<Coord, FloodedNode>& flooded, const auto* parent) {
        using ParentT = std::remove_cv_t<std::remove_pointer_t<decltype(parent)>>;
        using ChildT = typename ParentT::ChildNodeType;
        for (const auto& [k, f] : flooded) {
            if (!meetsAlong(built, x.a, k, ParentT::DIM)) continue;
            for (size_t i = 0; i < f.state.size(); ++i) {
                if (f.state[i] == 2) continue;
                const Coord o = tableOrigin(k, i, int(ChildT::TOTAL), int(ParentT::LOG2DIM));
                if (!meetsAlong(built, x.a, o, ChildT::DIM)) continue;
                const float v = value(f.state[i] == 1);
                if (dist.template probeConstNode<ChildT>(o) || dist.getValue(o) != v) setTile(ParentT::LEVEL, o, v);
            }
        }
    };
    apply(flooded1, static_cast<const Node1*>(nullptr));
    apply(flooded2, static_cast<const Node2*>(nullptr));
    // The root's entries that are no child of the whole tree's, and its inside gaps.
    std::vector<std::pair<Coord, float>> rootTiles;
    for (auto it = dist.root().cbeginChildAll(); it; ++it) {
        const Coord k = it.getCoord();
        if (flooded2.count(k)) continue;
        const float v = value(rootInside.count(k) != 0);
        float here;
        if (it.probeChild(here) || here != v) rootTiles.emplace_back(k, v);
    }
    for (const Coord& k : rootInside)
        if (meetsAlong(built, x.a, k, Node2::DIM) && (dist.probeConstNode<Node2>(k) || dist.getValue(k) != inside))
            rootTiles.emplace_back(k, inside);
    for (const auto& [k, v] : rootTiles) setTile(FloatTree::RootNodeType::LEVEL, k, v);
}

// OpenVDB's pruneLevelSet over the slabs: leaves with no active voxel become tiles here;
// nodes with no leaf left anywhere become tiles of their first voxel's sign.
void pruneOverSlabs(FloatTree& dist, const SurfaceSlabs& s, float outside, float inside, const CoordBBox& built) {
    Comm& comm = *s.comm;
    const Axes x = axesOf(s.axis);
    const CoordBBox& own = s.owned[size_t(comm.rank())];
    {
        std::vector<std::pair<Coord, float>> empty;
        for (auto it = dist.cbeginLeaf(); it; ++it)
            if (it->isEmpty()) empty.emplace_back(it->origin(), it->getFirstValue() < 0.0f ? inside : outside);
        for (const auto& [o, v] : empty) dist.addTile(1, o, v, false);
    }
    Bytes mine;
    {
        std::set<Coord> keys;
        for (auto it = dist.cbeginLeaf(); it; ++it)
            if (ownsAlong(own, x.a, it->origin()[x.a])) keys.insert(it->origin() & ~(Node1::DIM - 1));
        for (const Coord& k : keys) putCoord(mine, k);
    }
    std::set<Coord> keep1, keep2;
    for (const Bytes& b : allGather(comm, mine)) {
        Reader rd(b);
        while (!rd.done()) {
            const Coord k = getCoord(rd);
            keep1.insert(k);
            keep2.insert(k & ~(Node2::DIM - 1));
        }
    }
    // Every read box lies in the domain; a pruned node's first voxel is read by its owner.
    const CoordBBox domain = readBoxesOfParts(s);
    Bytes signs;
    auto publish = [&](const Coord& k, uint8_t level) {
        if (!ownsAlong(own, x.a, k[x.a])) return;
        putCoord(signs, k);
        put(signs, uint8_t(level | (dist.getValue(k) < 0.0f ? 4 : 0)));
    };
    if (!domain.empty()) {
        const Coord lo2 = domain.min() & ~(Node2::DIM - 1), lo1 = domain.min() & ~(Node1::DIM - 1);
        for (int64_t i = lo2.x(); i <= domain.max().x(); i += Node2::DIM)
            for (int64_t j = lo2.y(); j <= domain.max().y(); j += Node2::DIM)
                for (int64_t k = lo2.z(); k <= domain.max().z(); k += Node2::DIM) {
                    const Coord n2{int32_t(i), int32_t(j), int32_t(k)};
                    if (!keep2.count(n2)) {
                        publish(n2, 2);
                        continue;
                    }
                    for (int64_t a = std::max<int64_t>(i, lo1.x()); a <= std::min<int64_t>(i + Node2::DIM - 1, domain.max().x()); a += Node1::DIM)
                        for (int64_t b = std::max<int64_t>(j, lo1.y()); b <= std::min<int64_t>(j + Node2::DIM - 1, domain.max().y()); b += Node1::DIM)
                            for (int64_t c = std::max<int64_t>(k, lo1.z()); c <= std::min<int64_t>(k + Node2::DIM - 1, domain.max().z()); c += Node1::DIM) {
                                const Coord n1{int32_t(a), int32_t(b), int32_t(c)};
                                if (!keep1.count(n1)) publish(n1, 1);
                            }
                }
    }
    for (const Bytes& b : allGather(comm, signs)) {
        Reader rd(b);
        while (!rd.done()) {
            const Coord k = getCoord(rd);
            const uint8_t f = rd.get<uint8_t>();
            const int size = (f & 3) == 1 ? Node1::DIM : Node2::DIM;
            if (meetsAlong(built, x.a, k, size)) dist.addTile(openvdb::Index((f & 3) + 1), k, f & 4 ? inside : outside, false);
        }
    }
    dist.root().eraseBackgroundTiles();
}

// Leaves whose origin lies outside the box along the axis go (their place a tile of the
// background; the box is leaf-aligned along the axis).
template <typename TreeT>
void dropLeavesOutside(TreeT& tree, const CoordBBox& box, int a) {
    std::vector<Coord> out;
    for (auto it = tree.cbeginLeaf(); it; ++it)
        if (!meetsAlong(box, a, it->origin(), 1)) out.push_back(it->origin());
    for (const Coord& o : out) delete tree.template stealNode<typename TreeT::LeafNodeType>(o, tree.background(), false);
}

int64_t ownedActiveVoxels(const FloatTree& dist, const SurfaceSlabs& s) {
    const CoordBBox& own = s.owned[size_t(s.comm->rank())];
    int64_t n = 0;
    for (auto it = dist.cbeginLeaf(); it; ++it)
        if (ownsAlong(own, s.axis, it->origin()[s.axis])) n += int64_t(it->onVoxelCount());
    return n;
}

}  // namespace

unsigned bandGrowthRounds(float exterior, float interior, float voxel) {
    // OpenVDB's estimate, in its floats (tools::meshToVolume); none for bands of 2 or less.
    const float minBand = voxel * 2.0f;
    if (!(interior > minBand || exterior > minBand)) return 0;
    const double estimated = 2.0 * std::ceil((std::max(interior, exterior) - minBand) / voxel);
    return estimated < double(std::numeric_limits<unsigned>::max()) ? unsigned(estimated)
                                                                     : std::numeric_limits<unsigned>::max();
}

int slabMargin(unsigned bandRounds) {
    // Beyond 2^28 voxels the built box is unbounded anyway (builtBox).
    const int64_t reach = std::min<int64_t>(8 + 6 * int64_t(bandRounds) + 1, int64_t(1) << 28);
    return int((reach + 7) & ~int64_t(7));
}

CoordBBox readBoxesOfParts(const SurfaceSlabs& s) {
    CoordBBox all;
    for (size_t q = 0; q < s.owned.size(); ++q)
        if (!s.owned[q].empty()) all.expand(s.read[q]);
    return all;
}

void unboundLastSlab(SurfaceSlabs& s) {
    for (size_t q = s.owned.size(); q-- > 0;)
        if (!s.owned[q].empty()) {
            s.owned[q].max()[s.axis] = std::numeric_limits<int32_t>::max();
            return;
        }
}

openvdb::FloatGrid::Ptr surfaceLevelSet(const std::vector<openvdb::Vec3s>& points,
                                        const std::vector<openvdb::Vec3I>& triangles, const openvdb::math::Transform& xform,
                                        float exteriorVoxels, float interiorVoxels, const SurfaceSlabs* slabs) {
    const bool split = slabs && slabs->comm && slabs->comm->size() > 1;
    const float voxel = float(xform.voxelSize()[0]);
    if (!std::isfinite(exteriorVoxels) || !std::isfinite(interiorVoxels) || !std::isfinite(voxel) || !(voxel > 0))
        throw InternalError("surfaceLevelSet: bands and voxel must be finite");
    const float outside = exteriorVoxels * voxel, inside = interiorVoxels * voxel;
    openvdb::FloatGrid::Ptr grid = openvdb::FloatGrid::create(std::numeric_limits<float>::max());
    grid->setTransform(xform.copy());
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    FloatTree& dist = grid->tree();
    IndexTree index{Int32(openvdb::util::INVALID_IDX)};
    const int me = split ? slabs->comm->rank() : 0;
    const unsigned bandRounds = bandGrowthRounds(outside, inside, voxel);
    const int margin = slabMargin(bandRounds);
    const CoordBBox built = split ? builtBox(*slabs, me, margin) : CoordBBox::inf();
    std::vector<uint8_t> use;
    if (split) {
        // The triangles whose voxels (within 3 of them: OpenVDB floods the voxels within
        // 0.87 and their neighbours) may fall in the built box.
        const int a = slabs->axis;
        use.assign(triangles.size(), 0);
        if (!built.empty())
            tbb::parallel_for(tbb::blocked_range<size_t>(0, triangles.size()), [&](const tbb::blocked_range<size_t>& r) {
                for (size_t t = r.begin(); t < r.end(); ++t) {
                    double lo = 1e300, hi = -1e300;
                    for (int v = 0; v < 3; ++v) {
                        lo = std::min(lo, double(points[triangles[t][v]][a]));
                        hi = std::max(hi, double(points[triangles[t][v]][a]));
                    }
                    use[t] = hi + 4 >= double(built.min()[a]) && lo - 4 <= double(built.max()[a]);
                }
            });
    }
    const TriangleSubset mesh(points, triangles, split ? &use : nullptr);
    openvdb::util::NullInterrupter interrupter;
    {
        using Data = m2v::VoxelizationData<FloatTree>;
        tbb::enumerable_thread_specific<Data::Ptr> data;
        tbb::parallel_for(tbb::blocked_range<size_t>(0, mesh.polygonCount()),
                          m2v::VoxelizePolygons<FloatTree, TriangleSubset, openvdb::util::NullInterrupter>(data, mesh,
                                                                                                         &interrupter));
        for (auto& d : data) m2v::combineData(dist, index, d->distTree, d->indexTree);
    }
    if (split) {
        dropLeavesOutside(dist, built, slabs->axis);
        dropLeavesOutside(index, built, slabs->axis);
        exteriorOverSlabs(dist, *slabs, margin);
    } else {
        openvdb::tools::traceExteriorBoundaries(dist);
    }
    std::vector<Leaf*> nodes;
    auto leaves = [&]() -> std::vector<Leaf*>& {
        nodes.clear();
        nodes.reserve(dist.leafCount());
        dist.getNodes(nodes);
        return nodes;
    };
    // The surface's voxels take their sign from the triangles, stray ones go.
    if (!leaves().empty()) {
        const tbb::blocked_range<size_t> r(0, nodes.size());
        tbb::parallel_for(r, m2v::ComputeIntersectingVoxelSign<FloatTree, TriangleSubset>(nodes, dist, index, mesh));
        tbb::parallel_for(r, m2v::ValidateIntersectingVoxels<FloatTree>(dist, nodes));
        tbb::parallel_for(r, m2v::RemoveSelfIntersectingSurface<FloatTree>(nodes, dist, index));
    }
    openvdb::tools::pruneInactive(dist, true);
    openvdb::tools::pruneInactive(index, true);
    int64_t active = split ? ownedActiveVoxels(dist, *slabs) : int64_t(dist.activeVoxelCount());
    if (split) active = slabs->comm->sum(active);
    if (active == 0) {
        dist.clear();
        dist.root().setBackground(outside, false);
        return grid;
    }
    if (!leaves().empty())
        tbb::parallel_for(tbb::blocked_range<size_t>(0, nodes.size()), m2v::TransformValues<FloatTree>(nodes, voxel, false));
    dist.root().setBackground(outside, false);
    openvdb::tools::signedFloodFillWithValues(dist, outside, -inside);
    if (split) floodTilesOverSlabs(dist, index, *slabs, outside, -inside, built);
    // The band grows to its widths, a voxel a round.
    if (bandRounds > 0) {
        MaskTree mask(false);
        if (!leaves().empty()) {
            m2v::ConstructVoxelMask<FloatTree> op(mask, dist, nodes);
            tbb::parallel_reduce(tbb::blocked_range<size_t>(0, nodes.size()), op);
        }
        std::vector<MaskTree::LeafNodeType*> maskNodes;
        for (unsigned count = 0;;) {
            if (mask.leafCount() == 0) break;  // (this rank's: no voxel here would grow later)
            maskNodes.clear();
            maskNodes.reserve(mask.leafCount());
            mask.getNodes(maskNodes);
            tbb::parallel_for(tbb::blocked_range<size_t>(0, maskNodes.size()),
                              m2v::DiffLeafNodeMask<FloatTree>(dist, maskNodes));
            m2v::expandNarrowband(dist, index, mask, maskNodes, mesh, outside, inside, voxel);
            if (++count >= bandRounds) break;
        }
    }
    index.clear();
    // Renormalised, which smooths where the surface crosses itself.
    if (!leaves().empty()) {
        std::unique_ptr<float[]> buffer(new float[Leaf::SIZE * nodes.size()]);
        const float offset = float(0.8 * voxel);
        const tbb::blocked_range<size_t> r(0, nodes.size());
        tbb::parallel_for(r, m2v::OffsetValues<FloatTree>(nodes, -offset));
        tbb::parallel_for(r, m2v::Renormalize<FloatTree>(dist, nodes, buffer.get(), voxel));
        tbb::parallel_for(r, m2v::MinCombine<FloatTree>(nodes, buffer.get()));
        tbb::parallel_for(r, m2v::OffsetValues<FloatTree>(nodes, offset - m2v::Tolerance<float>::epsilon()));
    }
    // Trimmed to the bands.
    if (std::min(inside, outside) < voxel * 4.0f) {
        if (!leaves().empty())
            tbb::parallel_for(tbb::blocked_range<size_t>(0, nodes.size()),
                              m2v::InactivateValues<FloatTree>(nodes, outside, inside));
        if (split) pruneOverSlabs(dist, *slabs, outside, -inside, built);
        else openvdb::tools::pruneLevelSet(dist, outside, -inside);
    }
    if (split) {
        const CoordBBox& rd = slabs->read[size_t(me)];
        if (slabs->owned[size_t(me)].empty()) dist.clear();
        else dropLeavesOutside(dist, rd, slabs->axis);
    }
    return grid;
}

}  // namespace hexrefine
