#include "dist/slab_fetch.h"

#include <cstring>
#include <memory>
#include <vector>

namespace hexrefine::dist {

namespace {

using openvdb::Coord;
using openvdb::CoordBBox;
using Leaf = openvdb::FloatTree::LeafNodeType;

void putBox(Bytes& b, const CoordBBox& box) {
    for (int i = 0; i < 3; ++i) put(b, int32_t(box.min()[i]));
    for (int i = 0; i < 3; ++i) put(b, int32_t(box.max()[i]));
}
CoordBBox getBox(Reader& r) {
    CoordBBox box;
    for (int i = 0; i < 3; ++i) box.min()[i] = r.get<int32_t>();
    for (int i = 0; i < 3; ++i) box.max()[i] = r.get<int32_t>();
    return box;
}

// `box` cut to [lo, hi] along axis a.
CoordBBox along(CoordBBox box, int a, int lo, int hi) {
    box.min()[a] = std::max(box.min()[a], lo);
    box.max()[a] = std::min(box.max()[a], hi);
    return box;
}

// What of `part` (inside this rank's owned slab) the slab holds: tiles cut to it, then
// leaves, each list with its count.
void putPart(Bytes& b, const openvdb::FloatGrid& slab, const CoordBBox& part) {
    std::vector<std::pair<CoordBBox, std::pair<float, bool>>> tiles;
    auto it = slab.tree().cbeginValueAll();
    it.setMaxDepth(openvdb::FloatTree::ValueAllCIter::LEAF_DEPTH - 1);  // tiles only
    for (; it; ++it) {
        CoordBBox t;
        it.getBoundingBox(t);
        t.intersect(part);
        if (!t.empty()) tiles.push_back({t, {*it, it.isValueOn()}});
    }
    put(b, uint64_t(tiles.size()));
    for (const auto& [t, v] : tiles) {
        putBox(b, t);
        put(b, v.first);
        put(b, uint8_t(v.second));
    }
    std::vector<const Leaf*> leaves;
    for (auto l = slab.tree().cbeginLeaf(); l; ++l)
        if (part.hasOverlap(l->getNodeBoundingBox())) leaves.push_back(l.getLeaf());
    put(b, uint64_t(leaves.size()));
    for (const Leaf* l : leaves) {
        for (int i = 0; i < 3; ++i) put(b, int32_t(l->origin()[i]));
        const auto& mask = l->getValueMask();
        for (openvdb::Index w = 0; w < Leaf::NodeMaskType::WORD_COUNT; ++w) put(b, mask.template getWord<uint64_t>(w));
        const float* d = l->buffer().data();
        b.insert(b.end(), reinterpret_cast<const char*>(d), reinterpret_cast<const char*>(d + Leaf::SIZE));
    }
}

}  // namespace

void growSlabOver(Comm& comm, openvdb::FloatGrid& slab, const SurfaceSlabs& slabs, const CoordBBox& want) {
    const int me = comm.rank(), P = comm.size(), a = slabs.axis;
    std::vector<int> all;
    for (int q = 0; q < P; ++q) all.push_back(q);
    // The parts of `want` beyond the read box along the axis: below it and above it.
    const CoordBBox& read = slabs.read[size_t(me)];
    Bytes mine;
    if (!want.empty()) {
        // (Compared first: a read box unbounded along the axis has no voxel beyond it.)
        if (want.min()[a] < read.min()[a]) putBox(mine, along(want, a, want.min()[a], read.min()[a] - 1));
        if (want.max()[a] > read.max()[a]) putBox(mine, along(want, a, read.max()[a] + 1, want.max()[a]));
    }
    std::vector<std::pair<int, Bytes>> sends;
    for (int q = 0; q < P; ++q) sends.emplace_back(q, mine);
    const std::vector<Bytes> wants = comm.exchange(sends, all);
    sends.clear();
    // Each owner answers with what of those boxes lies in its owned slab.
    const CoordBBox& own = slabs.owned[size_t(me)];
    for (int q = 0; q < P; ++q) {
        Bytes answer;
        Reader rd(wants[size_t(q)]);
        while (!rd.done()) {
            const CoordBBox asked = getBox(rd);
            if (own.empty()) continue;
            const CoordBBox part = along(asked, a, own.min()[a], own.max()[a]);
            if (!part.empty()) putPart(answer, slab, part);
        }
        sends.emplace_back(q, std::move(answer));
    }
    const std::vector<Bytes> parts = comm.exchange(sends, all);
    // Tiles first: the parts are disjoint and lie outside the read box, where a leaf
    // replaces what a tile filled under it.
    std::vector<std::unique_ptr<Leaf>> leaves;
    for (const Bytes& b : parts) {
        Reader rd(b);
        while (!rd.done()) {
            const auto tiles = rd.get<uint64_t>();
            for (uint64_t t = 0; t < tiles; ++t) {
                const CoordBBox box = getBox(rd);
                const float v = rd.get<float>();
                slab.tree().fill(box, v, rd.get<uint8_t>() != 0);
            }
            const auto count = rd.get<uint64_t>();
            for (uint64_t k = 0; k < count; ++k) {
                Coord o;
                for (int i = 0; i < 3; ++i) o[i] = rd.get<int32_t>();
                auto l = std::make_unique<Leaf>(o, slab.background());
                auto& mask = l->getValueMask();
                for (openvdb::Index w = 0; w < Leaf::NodeMaskType::WORD_COUNT; ++w)
                    mask.template getWord<uint64_t>(w) = rd.get<uint64_t>();
                std::memcpy(static_cast<void*>(l->buffer().data()), rd.view(sizeof(float) * Leaf::SIZE),
                            sizeof(float) * Leaf::SIZE);
                leaves.push_back(std::move(l));
            }
        }
    }
    for (auto& l : leaves) slab.tree().addLeaf(l.release());
}

}  // namespace hexrefine::dist
