#include "dist/volume_share.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "core/errors.h"

namespace hexrefine::dist {

namespace {

using openvdb::Coord;
using openvdb::CoordBBox;

bool alone(Comm* comm) { return !comm || comm->size() == 1; }

// Doubles as integers in the same order (IEEE 754: flip the magnitude of negatives).
int64_t ordered(double d) {
    int64_t i;
    std::memcpy(&i, &d, sizeof i);
    return i ^ ((i >> 63) & std::numeric_limits<int64_t>::max());
}
double fromOrdered(int64_t i) {
    i ^= (i >> 63) & std::numeric_limits<int64_t>::max();
    double d;
    std::memcpy(&d, &i, sizeof d);
    return d;
}

// Every rank's bytes on every rank, in rank order.
std::vector<Bytes> allGather(Comm& comm, const Bytes& mine) {
    std::vector<std::pair<int, Bytes>> sends;
    std::vector<int> from;
    for (int r = 0; r < comm.size(); ++r) {
        sends.emplace_back(r, mine);
        from.push_back(r);
    }
    return comm.exchange(sends, from);
}

void putTree(Bytes& b, const MaskTree& t) {
    put(b, int64_t(t.leafCount()));
    for (auto leaf = t.cbeginLeaf(); leaf; ++leaf) {
        const Coord o = leaf->origin();
        put(b, std::array<int32_t, 3>{o.x(), o.y(), o.z()});
        const auto& m = leaf->getValueMask();
        for (openvdb::Index w = 0; w < m.WORD_COUNT; ++w) put(b, m.template getWord<uint64_t>(w));
    }
    std::vector<CoordBBox> tiles;
    auto it = t.cbeginValueOn();
    it.setMaxDepth(MaskTree::ValueOnCIter::LEAF_DEPTH - 1);  // tiles only
    for (; it; ++it) {
        CoordBBox box;
        it.getBoundingBox(box);
        tiles.push_back(box);
    }
    put(b, int64_t(tiles.size()));
    for (const CoordBBox& box : tiles)
        put(b, std::array<int32_t, 6>{box.min().x(), box.min().y(), box.min().z(), box.max().x(), box.max().y(),
                                      box.max().z()});
}

void unionTree(Reader& r, MaskTree& into) {
    openvdb::tree::ValueAccessor<MaskTree> acc(into);
    const int64_t leaves = r.get<int64_t>();
    for (int64_t i = 0; i < leaves; ++i) {
        const auto o = r.get<std::array<int32_t, 3>>();
        auto* leaf = acc.touchLeaf(Coord(o[0], o[1], o[2]));
        auto& m = leaf->getValueMask();
        for (openvdb::Index w = 0; w < m.WORD_COUNT; ++w) m.template getWord<uint64_t>(w) |= r.get<uint64_t>();
    }
    const int64_t tiles = r.get<int64_t>();
    for (int64_t i = 0; i < tiles; ++i) {
        const auto c = r.get<std::array<int32_t, 6>>();
        into.fill(CoordBBox(Coord(c[0], c[1], c[2]), Coord(c[3], c[4], c[5])), true, true);
    }
}

}  // namespace

LeafOrigins leafOriginsOf(const openvdb::FloatGrid& grid) {
    LeafOrigins out;
    for (auto leaf = grid.tree().cbeginLeaf(); leaf; ++leaf)
        out.push_back({leaf->origin().x(), leaf->origin().y(), leaf->origin().z()});
    return out;
}

VolumeShare volumeShare(const CoordBBox& active, int rank, int ranks, int ghostVoxels, const LeafOrigins* leaves) {
    VolumeShare s;
    if (ranks <= 1) return s;
    const int a = active.empty() ? 0 : int(active.maxExtent());
    const int64_t lo = active.empty() ? 0 : active.min()[a], n = active.empty() ? 1 : int64_t(active.max()[a]) - lo + 1;
    int64_t from = lo + n * rank / ranks, to = lo + n * (rank + 1) / ranks;  // [from, to)
    if (leaves && !leaves->empty() && !active.empty()) {
        // Leaf columns along the axis (8 voxels each, from the active box's first), each
        // leaf counted in its column, clamped to the box; slab r starts at the first
        // column where the count before it reaches r/P of all.
        const int64_t first = lo & ~int64_t(7), columns = ((int64_t(active.max()[a]) & ~int64_t(7)) - first) / 8 + 1;
        std::vector<int64_t> count(size_t(columns), 0);
        for (const auto& o : *leaves)
            ++count[size_t(std::clamp<int64_t>((int64_t(o[size_t(a)]) - first) / 8, 0, columns - 1))];
        const int64_t total = int64_t(leaves->size());
        auto start = [&](int r) {  // in voxels; rank 0 at the box's first voxel, P at its end
            if (r == 0) return lo;
            if (r == ranks) return int64_t(active.max()[a]) + 1;
            int64_t before = 0;
            for (int64_t k = 0; k < columns; ++k) {
                if (before * ranks >= total * r) return std::max(lo, first + 8 * k);
                before += count[size_t(k)];
            }
            return int64_t(active.max()[a]) + 1;
        };
        from = start(rank), to = std::max(from, start(rank + 1));
    }
    if (from == to) {
        s.owned = CoordBBox();  // empty: a rank beyond the grid's extent
        s.read = CoordBBox(Coord(kFarVoxels), Coord(kFarVoxels));  // one voxel: the grid's header and transform
        return s;
    }
    if (active.empty()) return s;  // rank 0 reads and owns it all (nothing, presumably)
    if (rank > 0) s.owned.min()[a] = int32_t(from);
    if (rank < ranks - 1) s.owned.max()[a] = int32_t(to - 1);
    CoordBBox read = active;
    read.expand(ghostVoxels);
    read.min()[a] = int32_t(std::max<int64_t>(read.min()[a], from - ghostVoxels));
    read.max()[a] = int32_t(std::min<int64_t>(read.max()[a], to - 1 + ghostVoxels));
    s.read = leafAligned(read);
    return s;
}

SurfaceSlabs surfaceSlabs(Comm& comm, const CoordBBox& active, int ghostVoxels, const LeafOrigins& leaves) {
    SurfaceSlabs sl;
    sl.comm = &comm;
    sl.axis = active.empty() ? 0 : int(active.maxExtent());  // volumeShare's axis
    for (int r = 0; r < comm.size(); ++r) {
        const VolumeShare share = volumeShare(active, r, comm.size(), ghostVoxels, &leaves);
        sl.owned.push_back(share.owned);
        sl.read.push_back(share.read);
    }
    unboundLastSlab(sl);
    return sl;
}

CoordBBox leafAligned(const CoordBBox& b) {
    auto down = [](int32_t x) { return x & ~7; };
    return CoordBBox(Coord(down(b.min().x()), down(b.min().y()), down(b.min().z())),
                     Coord(down(b.max().x()) + 7, down(b.max().y()) + 7, down(b.max().z()) + 7));
}

int levelSetGhostVoxels(bool curvature, bool thickness, double thicknessCells, double cellSize, double voxel) {
    double g = curvature ? 6 : 1;
    if (thickness) g = std::max(g, std::ceil((thicknessCells * cellSize + voxel) / voxel) + 4);
    if (!(g < 1 << 28)) throw InputError("the thickness criterion's rays would reach " + std::to_string(g) +
                                         " voxels: use fewer --thickness-cells or a larger voxel");
    return int(g);
}

void sumOverRanks(Comm* comm, std::vector<int64_t>& values) {
    if (!alone(comm)) comm->sum(values);
}

void maxOverRanks(Comm* comm, std::vector<double>& values) {
    if (alone(comm)) return;
    std::vector<int64_t> k;
    for (double v : values) k.push_back(ordered(v));
    comm->max(k);
    for (size_t i = 0; i < k.size(); ++i) values[i] = fromOrdered(k[i]);
}

void minOverRanks(Comm* comm, std::vector<double>& values) {
    if (alone(comm)) return;
    std::vector<int64_t> k;
    for (double v : values) k.push_back(~ordered(v));  // ~ reverses the order, with no overflow
    comm->max(k);
    for (size_t i = 0; i < k.size(); ++i) values[i] = fromOrdered(~k[i]);
}

WorldBox boundsOverRanks(Comm* comm, const WorldBox& mine) {
    std::vector<double> lo(mine.lo.begin(), mine.lo.end()), hi(mine.hi.begin(), mine.hi.end());
    minOverRanks(comm, lo);
    maxOverRanks(comm, hi);
    WorldBox out;
    for (size_t a = 0; a < 3; ++a) out.lo[a] = lo[a], out.hi[a] = hi[a];
    return out;
}

CoordBBox boundsOverRanks(Comm* comm, const CoordBBox& mine) {
    if (alone(comm)) return mine;
    std::vector<int64_t> v;
    for (int a = 0; a < 3; ++a) v.push_back(-int64_t(mine.min()[a]));
    for (int a = 0; a < 3; ++a) v.push_back(int64_t(mine.max()[a]));
    comm->max(v);
    return CoordBBox(Coord(int32_t(-v[0]), int32_t(-v[1]), int32_t(-v[2])), Coord(int32_t(v[3]), int32_t(v[4]), int32_t(v[5])));
}

ZeroCrossing zeroCrossingOverRanks(Comm* comm, const ZeroCrossing& mine, double voxel) {
    if (alone(comm)) return mine;
    ZeroCrossing out;
    out.bounds = boundsOverRanks(comm, mine.bounds);
    out.edges = comm->sum(mine.edges);
    out.area = ZeroCrossing::areaOf(out.edges, voxel);
    return out;
}

LevelSetDefects defectsOverRanks(Comm* comm, const LevelSetDefects& mine) {
    if (alone(comm)) return mine;
    Bytes b;
    put(b, mine);
    LevelSetDefects all;
    for (const Bytes& x : allGather(*comm, b)) all.add(Reader(x).get<LevelSetDefects>());
    return all;
}

RefinementTargets targetsOverRanks(Comm* comm, const RefinementTargets& mine) {
    if (alone(comm)) return mine;
    Bytes b;
    put(b, int64_t(mine.levels()));
    for (const auto& t : mine.split) putTree(b, *t);
    const std::vector<Bytes> all = allGather(*comm, b);
    RefinementTargets out;
    for (const Bytes& x : all) {
        Reader r(x);
        const int64_t levels = r.get<int64_t>();
        while (out.levels() < levels) out.split.push_back(std::make_shared<MaskTree>(false));
        for (int64_t L = 0; L < levels; ++L) unionTree(r, *out.split[size_t(L)]);
        if (!r.done()) throw InternalError("a rank's targets message is longer than its trees");
    }
    while (!out.split.empty() && out.split.back()->empty()) out.split.pop_back();
    return out;
}

}  // namespace hexrefine::dist
