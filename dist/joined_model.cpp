#include "dist/joined_model.h"

#include <algorithm>
#include <cstring>
#include <memory>

#include "core/errors.h"

namespace hexrefine::dist {

JoinedModel::JoinedModel(const FePiece& piece, Comm* comm, bool wideIds, int idBase)
    : grid_(piece.model.mesh.grid),
      unitShift_(piece.model.mesh.unitShift),
      root_(!comm || comm->rank() == 0),
      wide_(wideIds),
      idBase_(idBase),
      gather_(comm, arrays(piece)) {
    pending_.resize(sideSetAt_ + sideSetCounts.size());
    std::vector<int64_t> faces;
    for (const SideSet& s : piece.model.sideSets) {
        std::array<int64_t, 6> f{};
        for (const auto& side : s.sides) ++f[side.second];
        faces.insert(faces.end(), f.begin(), f.end());
    }
    if (comm && comm->size() > 1) comm->sum(faces);
    sideSetFaceCounts.resize(piece.model.sideSets.size());
    for (size_t k = 0; k < sideSetFaceCounts.size(); ++k)
        for (size_t f = 0; f < 6; ++f) sideSetFaceCounts[k][f] = faces[k * 6 + f];
}

void JoinedModel::restartSideSet(size_t set) { pending_[sideSetAt_ + set] = Pending{}; }

// The arrays' order (arrays() below): the three coordinates, then per block its four
// fields in the enum's order.
size_t JoinedModel::arrayOf(Field f, size_t k) const {
    return f == Field::Position ? k : blockAt_ + 4 * k + (size_t(f) - size_t(Field::Connectivity));
}

void JoinedModel::plan(const std::vector<Read>& reads) {
    std::vector<OrderedGather::DenseRead> r;
    uint64_t window = 1;  // each read is one window
    for (const Read& q : reads) {
        const uint64_t lo = q.field == Field::Position ? q.b0 : blocks[q.index].begin + q.b0;
        r.push_back({arrayOf(q.field, q.index), lo, lo + q.n});
        window = std::max(window, q.n);
    }
    gather_.plan(std::move(r), window);
}

namespace {

// Hexes [i0, i1)'s node ids (+ base), 8 per hex in the width T: each hex's built in a
// local array and stored at once. Stored id by id through char*, each store may alias
// the arrays, and the pack of the 96^3 shell's rank 0 took 1.6 times as long.
template <typename T>
void packHexes(const std::array<uint32_t, 8>* hexes, const int64_t* nodeIds, int64_t base, size_t i0, size_t i1, char* o) {
    for (size_t i = i0; i < i1; ++i, o += 8 * sizeof(T)) {
        const std::array<uint32_t, 8> c = hexes[i];
        T v[8];
        for (size_t k = 0; k < 8; ++k) v[k] = T(nodeIds[c[k]] + base);
        std::memcpy(o, v, sizeof v);
    }
}

}  // namespace

// The piece's items, array by array in the same order on every rank: the three
// coordinates, per block its connectivity, levels, templates and scaled Jacobians, then
// the node sets and the side sets (whose keys say it all: no item bytes).
std::vector<SpreadArray> JoinedModel::arrays(const FePiece& p) {
    const FeModel& m = p.model;
    const FeShare& sh = p.share;
    const HexMesh& mesh = m.mesh;
    nodes = sh.globalNodes;
    hexes = sh.globalHexes;
    uint64_t begin = 0;  // the whole model's hexes are ordered by block
    for (size_t k = 0; k < m.blocks.size(); ++k) {
        ElementBlock b = m.blocks[k];
        b.begin = begin;
        b.count = uint64_t(sh.blockCounts[k]);
        begin += b.count;
        blocks.push_back(b);
    }
    nodeSetCounts = sh.nodeSetCounts;
    sideSetCounts = sh.sideSetCounts;

    std::vector<SpreadArray> out;
    // Positions are made where the nodes are, as HexMesh::positionOf makes them (the same
    // double on any rank): rank 0 only places them.
    const double s = grid_.cellSize / double(int64_t(1) << unitShift_);
    // (The packs read their arrays through local pointers: a store through char* may
    // alias anything, so members would be loaded again for every item.)
    for (int a = 0; a < 3; ++a)
        out.push_back(SpreadArray::borrowed(sh.owned.ids.data(), sh.owned.ids.size(), sizeof(double),
                                            [&p, a, s, o0 = grid_.origin[size_t(a)]](size_t i0, size_t i1, char* o) {
                                                const OwnedKeys keys = ownedKeys(p);
                                                for (size_t i = i0; i < i1; ++i, o += sizeof(double)) {
                                                    const double v = o0 + double(keys[i][a]) * s;
                                                    std::memcpy(o, &v, sizeof v);
                                                }
                                            }));
    blockAt_ = out.size();
    const size_t idBytes = nodeIdBytes(wide_);
    const bool wide = wide_;
    const int64_t base = idBase_;
    // A block's hexes keyed by their ids in the whole model (windows are asked from the
    // block's first id on).
    for (size_t k = 0; k < m.blocks.size(); ++k) {
        const uint64_t first = m.blocks[k].begin, count = m.blocks[k].count;
        const int64_t* ids = sh.hexIds.data() + first;
        out.push_back(SpreadArray::borrowed(ids, count, 8 * idBytes,
                                            [&mesh, &sh, first, wide, base](size_t i0, size_t i1, char* o) {
                                                const std::array<uint32_t, 8>* hexes = mesh.hexes.data() + first;
                                                const int64_t* nodeIds = sh.nodeIds.data();
                                                if (wide) packHexes<int64_t>(hexes, nodeIds, base, i0, i1, o);
                                                else packHexes<int32_t>(hexes, nodeIds, base, i0, i1, o);
                                            }));
        out.push_back(SpreadArray::borrowed(ids, count, 1, [&mesh, first](size_t i0, size_t i1, char* o) {
            for (size_t i = i0; i < i1; ++i) *o++ = char(mesh.level[size_t(first + i)]);
        }));
        out.push_back(SpreadArray::borrowed(ids, count, 1, [&mesh, first](size_t i0, size_t i1, char* o) {
            for (size_t i = i0; i < i1; ++i) *o++ = char(uint8_t(mesh.origin[size_t(first + i)]));
        }));
        out.push_back(SpreadArray::borrowed(ids, count, sizeof(float), [&m, first](size_t i0, size_t i1, char* o) {
            std::memcpy(o, &m.scaledJacobian[size_t(first + i0)], (i1 - i0) * sizeof(float));
        }));
    }
    // The node sets' keys in one pass over the owned nodes (most are in no set).
    nodeSetAt_ = out.size();
    const size_t nSets = m.nodeSets.size();
    std::vector<std::shared_ptr<std::vector<uint64_t>>> setKeys(nSets);
    for (auto& k : setKeys) k = std::make_shared<std::vector<uint64_t>>();
    if (nSets) {
        std::vector<size_t> sizes(nSets, 0);
        for (const uint8_t b : sh.owned.setBits)
            if (b)
                for (size_t k = 0; k < nSets; ++k) sizes[k] += (b >> k) & 1;
        for (size_t k = 0; k < nSets; ++k) setKeys[k]->reserve(sizes[k]);
        for (size_t i = 0; i < sh.owned.ids.size(); ++i)
            if (const uint8_t b = sh.owned.setBits[i])
                for (size_t k = 0; k < nSets; ++k)
                    if ((b >> k) & 1) setKeys[k]->push_back(uint64_t(sh.owned.ids[i]));
    }
    for (auto& k : setKeys) out.push_back(SpreadArray::held(std::move(k), 0, nullptr));
    sideSetAt_ = out.size();
    for (const SideSet& s : m.sideSets) {
        auto keys = std::make_shared<std::vector<uint64_t>>();
        for (const auto& [h, f] : s.sides) keys->push_back(uint64_t(sh.hexIds[h]) * 8 + f);
        std::sort(keys->begin(), keys->end());
        out.push_back(SpreadArray::held(std::move(keys), 0, nullptr));
    }
    return out;
}

template <typename T>
void JoinedModel::dense(size_t array, uint64_t b0, uint64_t n, std::vector<T>& out) {
    out.resize(n);
    gather_.fetchDense(array, b0, b0 + n, reinterpret_cast<char*>(out.data()));
}

void JoinedModel::nodePositions(int axis, uint64_t b0, uint64_t n, std::vector<double>& out) {
    out.resize(n);
    nodePositions(axis, b0, n, out.data());
}

void JoinedModel::nodePositions(int axis, uint64_t b0, uint64_t n, double* out) {
    gather_.fetchDense(arrayOf(Field::Position, size_t(axis)), b0, b0 + n, reinterpret_cast<char*>(out));
}

void JoinedModel::connectivityRaw(size_t block, uint64_t b0, uint64_t n, char* out) {
    const uint64_t at = blocks[block].begin + b0;
    gather_.fetchDense(arrayOf(Field::Connectivity, block), at, at + n, out);
}

void JoinedModel::connectivity(size_t block, uint64_t b0, uint64_t n, std::vector<int64_t>& out) {
    const size_t idBytes = nodeIdBytes(wide_);
    raw_.resize(n * 8 * idBytes);
    connectivityRaw(block, b0, n, raw_.data());
    out.resize(n * 8);
    for (uint64_t i = 0; i < n * 8; ++i) out[i] = getNodeId(raw_.data() + i * idBytes, wide_);
}

void JoinedModel::levels(size_t block, uint64_t b0, uint64_t n, std::vector<uint8_t>& out) {
    dense(arrayOf(Field::Level, block), blocks[block].begin + b0, n, out);
}

void JoinedModel::templates(size_t block, uint64_t b0, uint64_t n, std::vector<uint8_t>& out) {
    dense(arrayOf(Field::Template, block), blocks[block].begin + b0, n, out);
}

void JoinedModel::scaledJacobians(size_t block, uint64_t b0, uint64_t n, std::vector<float>& out) {
    dense(arrayOf(Field::ScaledJacobian, block), blocks[block].begin + b0, n, out);
}

// A set's entries come by windows of keys until n have come; a window grows while it
// brings few (a sparse set), up to four times the entries asked.
const uint64_t* JoinedModel::next(size_t array, int64_t count, uint64_t keyEnd, uint64_t n) {
    Pending& p = pending_[array];
    if (p.left < 0) p.left = count;
    const uint64_t least = std::max<uint64_t>(n, 1);
    if (p.window == 0) p.window = least;
    p.keys.erase(p.keys.begin(), p.keys.begin() + std::ptrdiff_t(p.used));
    p.used = 0;
    std::vector<uint64_t> got;
    std::vector<char> none;
    while (p.keys.size() < n && p.left > 0 && p.next < keyEnd) {
        const uint64_t hi = p.next + std::min(p.window, keyEnd - p.next);
        gather_.fetch(array, p.next, hi, got, none);
        p.keys.insert(p.keys.end(), got.begin(), got.end());
        p.left -= int64_t(got.size());
        p.next = hi;
        if (got.size() * 4 < n && p.window < 4 * least) p.window *= 2;
    }
    if (p.keys.size() < n || p.left < 0)
        throw InternalError("joined model: the ranks' sets do not hold the whole model's counts");
    p.used = size_t(n);
    return p.keys.data();
}

const uint64_t* JoinedModel::nodeSet(size_t set, uint64_t n) {
    return next(nodeSetAt_ + set, nodeSetCounts[set], uint64_t(nodes), n);
}

const uint64_t* JoinedModel::sideSet(size_t set, uint64_t n) {
    return next(sideSetAt_ + set, sideSetCounts[set], uint64_t(hexes) * 8, n);
}

}  // namespace hexrefine::dist
