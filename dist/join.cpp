#include "dist/join.h"

#include <algorithm>
#include <cstring>
#include <string>

#include "core/errors.h"
#include "core/regions.h"

namespace hexrefine::dist {

namespace {

template <typename T>
void putArray(Bytes& b, const T* p, size_t n) {
    put(b, uint64_t(n));
    const char* c = reinterpret_cast<const char*>(p);
    b.insert(b.end(), c, c + n * sizeof(T));
}

void putRuns(Bytes& b, const std::vector<IdRun>& runs) {
    put(b, uint64_t(runs.size()));
    for (const IdRun& r : runs) put(b, r);
}

// The runs with the whole mesh's ids counted from 0.
std::vector<IdRun> fromZero(std::vector<IdRun> runs, int64_t offset) {
    for (IdRun& r : runs) r.global -= offset;
    return runs;
}

// The part's hexes (which index the rank's nodes, core/refiner.h) with the whole mesh's
// node ids counted from 0.
BigVector<std::array<uint32_t, 8>> wholeMeshHexes(const Partition& part, const RefineOutput& out) {
    const size_t own = out.mesh.nodes.size();
    std::vector<int64_t> idOf(own + out.foreignIds.size(), -1);
    for (const IdRun& r : out.nodeRuns)
        for (int64_t k = 0; k < r.count; ++k) idOf[size_t(r.local + k)] = r.global + k - part.idOffset;
    for (size_t j = 0; j < out.foreignIds.size(); ++j) idOf[own + j] = out.foreignIds[j] - part.idOffset;
    BigVector<std::array<uint32_t, 8>> hexes(out.mesh.hexes.size());
    for (size_t h = 0; h < hexes.size(); ++h)
        for (int v = 0; v < 8; ++v) {
            const uint32_t n = out.mesh.hexes[h][size_t(v)];
            if (n >= idOf.size() || idOf[n] < 0 || idOf[n] >= int64_t(UINT32_MAX))
                throw InternalError("join: a hex of rank " + std::to_string(part.rank) +
                                    " uses a node the whole mesh cannot index");
            hexes[h][size_t(v)] = uint32_t(idOf[n]);
        }
    return hexes;
}

Bytes packPart(const Partition& part, const RefineOutput& out) {
    Bytes b;
    // One allocation: growing a vector of this size copies it and touches its pages twice.
    const size_t nh = out.mesh.hexes.size();
    b.reserve(64 + (out.nodeRuns.size() + out.hexRuns.size()) * sizeof(IdRun) + out.mesh.nodes.size() * sizeof(Key) +
              nh * (sizeof(std::array<uint32_t, 8>) + 2 + sizeof(float)) + 5 * 8);
    putRuns(b, fromZero(out.nodeRuns, part.idOffset));
    putRuns(b, fromZero(out.hexRuns, part.idOffset));
    putArray(b, out.mesh.nodes.data(), out.mesh.nodes.size());
    const auto hexes = wholeMeshHexes(part, out);
    putArray(b, hexes.data(), hexes.size());
    putArray(b, out.mesh.level.data(), out.mesh.level.size());
    putArray(b, out.mesh.origin.data(), out.mesh.origin.size());
    putArray(b, out.scaledJacobian.data(), out.scaledJacobian.size());
    return b;
}

// Reads the part's arrays straight into their places in the whole mesh.
class PartReader {
public:
    explicit PartReader(const Bytes& b) : b_(b) {}
    std::vector<IdRun> runs() {
        const uint64_t n = value<uint64_t>();
        std::vector<IdRun> r(n);
        for (IdRun& x : r) x = value<IdRun>();
        return r;
    }
    template <typename T, typename Dst>
    void array(const std::vector<IdRun>& runs, Dst& dst, int64_t& filled) {
        const uint64_t n = value<uint64_t>();
        need(n * sizeof(T));
        const T* src = reinterpret_cast<const T*>(b_.data() + at_);
        for (const IdRun& r : runs) {
            if (r.local < 0 || r.count < 0 || uint64_t(r.local + r.count) > n || r.global < 0 ||
                size_t(r.global + r.count) > dst.size())
                throw InternalError("join: a rank's id run lies outside the mesh");
            std::memcpy(&dst[size_t(r.global)], src + r.local, size_t(r.count) * sizeof(T));
            filled += r.count;
        }
        at_ += n * sizeof(T);
    }

private:
    void need(size_t n) const {
        if (at_ + n > b_.size()) throw InternalError("join: a rank's part ends early");
    }
    template <typename T>
    T value() {
        need(sizeof(T));
        T v;
        std::memcpy(&v, b_.data() + at_, sizeof(T));
        at_ += sizeof(T);
        return v;
    }
    const Bytes& b_;
    size_t at_ = 0;
};

// Every rank's records on rank 0, in rank order (plain values; empty elsewhere).
template <typename T>
std::vector<T> gatherOnRoot(Comm& comm, const std::vector<T>& mine) {
    Bytes b;
    putArray(b, mine.data(), mine.size());
    std::vector<T> out;
    for (const Bytes& r : comm.gather(std::move(b), 0)) {
        Reader rd(r);
        const size_t n = size_t(rd.get<uint64_t>());
        const char* p = rd.view(n * sizeof(T));
        const size_t at = out.size();
        out.resize(at + n);
        if (n) std::memcpy(static_cast<void*>(out.data() + at), p, n * sizeof(T));
    }
    return out;
}

}  // namespace

void joinOnRoot(const Partition& part, RefineOutput& out) {
    if (!part.distributed()) return;
    // The whole mesh indexes its nodes in 32 bits (every rank knows the total: all refuse).
    if (out.totalNodes >= int64_t(UINT32_MAX) || out.totalHexes >= int64_t(UINT32_MAX))
        throw InputError("the joined mesh would have more than 4 billion nodes or hexes; write --per-rank files");
    Comm& comm = *part.comm;
    const bool root = comm.rank() == 0;
    RefineOutput whole;
    if (root) {
        whole.mesh.grid = out.mesh.grid;
        whole.mesh.unitShift = out.mesh.unitShift;
        whole.mesh.nodes.resize(size_t(out.totalNodes));
        whole.mesh.hexes.resize(size_t(out.totalHexes));
        whole.mesh.level.resize(size_t(out.totalHexes));
        whole.mesh.origin.resize(size_t(out.totalHexes));
        whole.scaledJacobian.resize(size_t(out.totalHexes));
    }
    int64_t nodesFilled = 0, hexesFilled = 0;
    // Rank by rank, so rank 0 holds one part in flight besides the mesh.
    if (root) {  // its own part, without packing it
        auto place = [&](const auto& src, auto& dst, const std::vector<IdRun>& runs, int64_t& filled) {
            for (const IdRun& r : runs) {
                std::memcpy(&dst[size_t(r.global)], &src[size_t(r.local)], size_t(r.count) * sizeof(src[0]));
                filled += r.count;
            }
        };
        int64_t unused = 0;
        const std::vector<IdRun> nodeRuns = fromZero(out.nodeRuns, part.idOffset),
                                 hexRuns = fromZero(out.hexRuns, part.idOffset);
        place(out.mesh.nodes, whole.mesh.nodes, nodeRuns, nodesFilled);
        place(wholeMeshHexes(part, out), whole.mesh.hexes, hexRuns, hexesFilled);
        place(out.mesh.level, whole.mesh.level, hexRuns, unused);
        place(out.mesh.origin, whole.mesh.origin, hexRuns, unused);
        place(out.scaledJacobian, whole.scaledJacobian, hexRuns, unused);
    }
    for (int r = 1; r < comm.size(); ++r) {
        std::vector<std::pair<int, Bytes>> sends;
        if (comm.rank() == r) sends.emplace_back(0, packPart(part, out));
        std::vector<int> from;
        if (root) from.push_back(r);
        const std::vector<Bytes> got = comm.exchange(sends, from);
        if (!root) continue;
        PartReader rd(got[0]);
        const std::vector<IdRun> nodeRuns = rd.runs(), hexRuns = rd.runs();
        int64_t h1 = 0, h2 = 0, h3 = 0, h4 = 0;
        rd.array<Key>(nodeRuns, whole.mesh.nodes, nodesFilled);
        rd.array<std::array<uint32_t, 8>>(hexRuns, whole.mesh.hexes, h1);
        rd.array<uint8_t>(hexRuns, whole.mesh.level, h2);
        rd.array<HexOrigin>(hexRuns, whole.mesh.origin, h3);
        rd.array<float>(hexRuns, whole.scaledJacobian, h4);
        hexesFilled += h1;
    }
    if (root) {
        if (nodesFilled != out.totalNodes || hexesFilled != out.totalHexes)
            throw InternalError("join: the ranks' parts hold " + std::to_string(nodesFilled) + " nodes and " +
                                std::to_string(hexesFilled) + " hexes of " + std::to_string(out.totalNodes) + " and " +
                                std::to_string(out.totalHexes));
        whole.report = std::move(out.report);
        whole.totalNodes = out.totalNodes;
        whole.totalHexes = out.totalHexes;
        out = std::move(whole);
    } else {
        RefineOutput empty;
        empty.mesh.grid = out.mesh.grid;
        empty.mesh.unitShift = out.mesh.unitShift;
        empty.report = std::move(out.report);
        empty.totalNodes = out.totalNodes;
        empty.totalHexes = out.totalHexes;
        out = std::move(empty);
    }
}

void joinArtifactsOnRoot(const Partition& part, const GridSpec& grid, const RefinementTargets& targets,
                         const RefineOptions& options, RefineArtifacts& artifacts) {
    if (!part.distributed()) return;
    Comm& comm = *part.comm;
    const bool root = comm.rank() == 0;
    const CellBox& me = part.owned();
    Bytes b;
    for (size_t L = 0; L < artifacts.marks.size(); ++L) {
        const LevelMarks& m = artifacts.marks[L];
        for (const auto& r : m.region) {
            const Bytes p = packVoxels(*r, cellBoxAt(me, int(L)));
            putArray(b, p.data(), p.size());
        }
        for (const auto& n : m.nodes) {
            const Bytes p = packVoxels(*n, ownedNodesAt(me, int(L), part.dims));
            putArray(b, p.data(), p.size());
        }
        put(b, m.fixupMarks);
        put(b, m.retemplateViolations);
    }
    const std::vector<Bytes> all = comm.gather(std::move(b), 0);
    if (!root) {
        artifacts = RefineArtifacts{};
        return;
    }
    RefineArtifacts whole;
    whole.regions = computeRegions(grid, targets, options.paddingFineLayers);
    whole.marks.resize(artifacts.marks.size());
    for (LevelMarks& m : whole.marks) {
        for (auto& r : m.region) r = std::make_shared<MaskTree>(false);
        for (auto& n : m.nodes) n = std::make_shared<MaskTree>(false);
    }
    for (size_t r = 0; r < all.size(); ++r) {
        Reader rd(all[r]);
        const CellBox& box = part.boxes[r];
        auto voxels = [&](const CoordBBox& allowed, MaskTree& into) {
            const Bytes p = rd.bytes(size_t(rd.get<uint64_t>()));
            unpackVoxels(p, allowed, into, int(r));
        };
        for (size_t L = 0; L < whole.marks.size(); ++L) {
            LevelMarks& m = whole.marks[L];
            for (auto& t : m.region) voxels(cellBoxAt(box, int(L)), *t);
            for (auto& t : m.nodes) voxels(ownedNodesAt(box, int(L), part.dims), *t);
            m.fixupMarks += rd.get<int64_t>();
            m.retemplateViolations += rd.get<int64_t>();
        }
    }
    artifacts = std::move(whole);
}

std::vector<std::pair<int64_t, float>> joinLowQualityCellsOnRoot(const Partition& part,
                                                                 std::vector<std::pair<int64_t, float>> mine) {
    if (!part.distributed()) return mine;
    using Cell = std::pair<int64_t, float>;
    std::vector<Cell> out = gatherOnRoot(*part.comm, mine);
    // A cell near a border can come from two ranks (hexes reach across): its minimum.
    std::sort(out.begin(), out.end(), [](const Cell& x, const Cell& y) { return x.first < y.first; });
    std::vector<Cell> merged;
    for (const Cell& c : out) {
        if (!merged.empty() && merged.back().first == c.first) merged.back().second = std::min(merged.back().second, c.second);
        else merged.push_back(c);
    }
    return merged;
}

namespace {

struct SlicePixel {  // a drawn pixel as it travels
    uint64_t at;
    int64_t hex;
    float quality;
    uint8_t level, tmpl, border, pad;
};

}  // namespace

void joinSliceOnRoot(const Partition& part, SliceImage& img) {
    if (!part.distributed()) return;
    const size_t np = img.pixels();
    std::vector<SlicePixel> mine;
    if (!img.hex.empty())
        for (size_t i = 0; i < np; ++i)
            if (img.hex[i] >= 0 || img.border[i])
                mine.push_back({i, img.hex[i], img.quality[i], img.level[i], img.tmpl[i], img.border[i], 0});
    const std::vector<SlicePixel> all = gatherOnRoot(*part.comm, mine);
    if (part.comm->rank() != 0) {
        img = SliceImage{};
        return;
    }
    img.clearPixels();
    for (const SlicePixel& q : all) {
        if (q.at >= np) throw InternalError("joined slice: a pixel outside the image");
        img.border[q.at] |= q.border;
        if (q.hex >= 0 && (img.hex[q.at] < 0 || q.hex < img.hex[q.at])) {
            img.hex[q.at] = q.hex;
            img.level[q.at] = q.level;
            img.tmpl[q.at] = q.tmpl;
            img.quality[q.at] = q.quality;
        }
    }
}

}  // namespace hexrefine::dist
