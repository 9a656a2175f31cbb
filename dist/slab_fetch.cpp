#include "dist/slab_fetch.h"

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

// What of `part` (inside this rank's slab) the slab holds: tiles cut to it, then leaves.
Bytes partOf(const openvdb::FloatGrid& slab, const CoordBBox& part) {
    Bytes b;
    if (part.empty()) return b;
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
    for (auto l = slab.tree().cbeginLeaf(); l; ++l) {
        if (!part.hasOverlap(l->getNodeBoundingBox())) continue;
        for (int i = 0; i < 3; ++i) put(b, int32_t(l->origin()[i]));
        const auto& mask = l->getValueMask();
        for (openvdb::Index w = 0; w < Leaf::NodeMaskType::WORD_COUNT; ++w) put(b, mask.template getWord<uint64_t>(w));
        const float* d = l->buffer().data();
        b.insert(b.end(), reinterpret_cast<const char*>(d), reinterpret_cast<const char*>(d + Leaf::SIZE));
    }
    return b;
}

}  // namespace

openvdb::FloatGrid::Ptr levelSetOverBox(Comm& comm, const openvdb::FloatGrid& slab, const SurfaceSlabs& slabs,
                                        const CoordBBox& want) {
    const int me = comm.rank(), P = comm.size(), a = slabs.axis;
    std::vector<int> all;
    for (int q = 0; q < P; ++q) all.push_back(q);
    Bytes mine;
    putBox(mine, want);
    std::vector<std::pair<int, Bytes>> sends;
    for (int q = 0; q < P; ++q) sends.emplace_back(q, mine);
    const std::vector<Bytes> wants = comm.exchange(sends, all);
    sends.clear();
    const CoordBBox& own = slabs.owned[size_t(me)];
    for (int q = 0; q < P; ++q) {
        Reader rd(wants[size_t(q)]);
        CoordBBox part = getBox(rd);
        if (own.empty()) part = CoordBBox();
        else if (!part.empty()) {
            part.min()[a] = std::max(part.min()[a], own.min()[a]);
            part.max()[a] = std::min(part.max()[a], own.max()[a]);
        }
        sends.emplace_back(q, partOf(slab, part));
    }
    const std::vector<Bytes> parts = comm.exchange(sends, all);
    openvdb::FloatGrid::Ptr out = openvdb::FloatGrid::create(slab.background());
    out->setTransform(slab.transform().copy());
    out->setGridClass(slab.getGridClass());
    out->setName(slab.getName());
    if (want.empty()) return out;
    // Tiles first: the parts are disjoint, a leaf replaces what a tile filled under it.
    std::vector<std::unique_ptr<Leaf>> leaves;
    for (const Bytes& b : parts) {
        if (b.empty()) continue;
        Reader rd(b);
        const auto tiles = rd.get<uint64_t>();
        for (uint64_t t = 0; t < tiles; ++t) {
            const CoordBBox box = getBox(rd);
            const float v = rd.get<float>();
            out->tree().fill(box, v, rd.get<uint8_t>() != 0);
        }
        while (!rd.done()) {
            Coord o;
            for (int i = 0; i < 3; ++i) o[i] = rd.get<int32_t>();
            auto l = std::make_unique<Leaf>(o, slab.background());
            auto& mask = l->getValueMask();
            for (openvdb::Index w = 0; w < Leaf::NodeMaskType::WORD_COUNT; ++w)
                mask.template getWord<uint64_t>(w) = rd.get<uint64_t>();
            const Bytes values = rd.bytes(sizeof(float) * Leaf::SIZE);
            std::copy(values.begin(), values.end(), reinterpret_cast<char*>(l->buffer().data()));
            leaves.push_back(std::move(l));
        }
    }
    for (auto& l : leaves) out->tree().addLeaf(l.release());
    return out;
}

}  // namespace hexrefine::dist
