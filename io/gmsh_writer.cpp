#include <tbb/parallel_sort.h>

#include <algorithm>
#include <climits>
#include <cerrno>
#include <cstdio>
#include <cstring>

#include "core/errors.h"
#include "core/hex_topology.h"
#include "dist/joined_model.h"
#include "dist/ordered_gather.h"
#include "io/atomic_file.h"
#include "io/chunk_stream.h"
#include "io/output_file.h"
#include "io/fe_writers.h"

namespace hexrefine::io {

namespace {

constexpr int kHex = 5, kQuad = 3;

// In Gmsh's model an element belongs to one entity, and an entity to any number of
// physical groups. A boundary quad in several side sets (a domain face and `boundary`,
// say) is therefore written once, in the surface entity of exactly the side sets it
// belongs to, and that entity is listed in each of their groups.
struct SurfaceEntity {
    uint64_t sets = 0;  // bit k: in side set k
    std::vector<std::pair<uint32_t, uint8_t>> sides;  // (hex, local face), ascending
};

std::vector<SurfaceEntity> surfaceEntities(const std::vector<SideSet>& sideSets) {
    if (sideSets.size() > 64) throw InternalError("Gmsh writer: more than 64 side sets");
    // (hex, face, set) packed so that one sort brings each quad's sets together.
    std::vector<uint64_t> all;
    for (const SideSet& ss : sideSets) all.reserve(all.size() + ss.sides.size());
    for (size_t k = 0; k < sideSets.size(); ++k)
        for (const auto& [h, f] : sideSets[k].sides) all.push_back(uint64_t(h) << 9 | uint64_t(f) << 6 | k);
    tbb::parallel_sort(all.begin(), all.end());
    std::vector<std::pair<uint64_t, uint64_t>> quads;  // (hex << 3 | face, sets)
    for (uint64_t v : all) {
        if (quads.empty() || quads.back().first != v >> 6) quads.push_back({v >> 6, 0});
        quads.back().second |= uint64_t(1) << (v & 63);
    }
    std::vector<SurfaceEntity> out;
    std::vector<uint64_t> masks;
    for (const auto& q : quads) masks.push_back(q.second);
    std::sort(masks.begin(), masks.end());
    masks.erase(std::unique(masks.begin(), masks.end()), masks.end());
    for (uint64_t m : masks) out.push_back({m, {}});
    for (const auto& [hf, m] : quads) {
        auto e = std::lower_bound(masks.begin(), masks.end(), m) - masks.begin();
        out[size_t(e)].sides.push_back({uint32_t(hf >> 3), uint8_t(hf & 7)});
    }
    return out;
}

// The bounding box of an entity's nodes, on integer keys: a node's coordinate grows with
// its key, so the box of the keys gives the box of the coordinates exactly, and ranks
// can combine theirs by integer min and max.
struct KeyBox {
    int64_t lo[3] = {INT64_MAX, INT64_MAX, INT64_MAX}, hi[3] = {INT64_MIN, INT64_MIN, INT64_MIN};
    void add(const Key& k) {
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], k[a]);
            hi[a] = std::max(hi[a], k[a]);
        }
    }
};

// The whole model's sizes and entities, the same numbers whether the model is in memory
// or spread over ranks; the sections below write them.
struct GmshLayout {
    GridSpec grid;
    int unitShift = 0;
    std::vector<ElementBlock> blocks;  // begin and count in the whole model
    std::vector<const SideSet*> sideSets;  // names and ids
    std::vector<int64_t> sideSetCounts;
    std::vector<uint64_t> masks;              // per surface entity: its side sets
    std::vector<uint64_t> entitySizes;        // quads per surface entity
    std::vector<KeyBox> entityBoxes, blockBoxes;
    uint64_t nodes = 0, hexes = 0;
    size_t entityOf(uint64_t sets) const {  // the surface entity of a quad in these side sets
        return size_t(std::lower_bound(masks.begin(), masks.end(), sets) - masks.begin());
    }
    double pos(int64_t key, int a) const {
        return grid.origin[size_t(a)] + double(key) * (grid.cellSize / double(int64_t(1) << unitShift));
    }
};

void writeBox(OutputFile& o, const GmshLayout& L, const KeyBox& b) {
    for (int a = 0; a < 3; ++a) o.value(b.lo[a] == INT64_MAX ? 1e300 : L.pos(b.lo[a], a));
    for (int a = 0; a < 3; ++a) o.value(b.hi[a] == INT64_MIN ? -1e300 : L.pos(b.hi[a], a));
}

// Everything before the node coordinates: format, physical groups (dimension 3 per
// block, 2 per side set that has sides), entities with their boxes, the nodes' header
// and their tags (1 to n: all nodes are in the first volume entity).
void writeHeadAndNodeTags(OutputFile& o, const GmshLayout& L) {
    o.text("$MeshFormat\n4.1 1 8\n");
    o.value(int(1));
    o.text("\n$EndMeshFormat\n");
    size_t surfaces = 0;
    for (int64_t c : L.sideSetCounts) surfaces += c > 0;
    o.text("$PhysicalNames\n" + std::to_string(L.blocks.size() + surfaces) + "\n");
    for (const ElementBlock& b : L.blocks) o.text("3 " + std::to_string(b.id) + " \"" + b.name + "\"\n");
    for (size_t k = 0; k < L.sideSets.size(); ++k)
        if (L.sideSetCounts[k] > 0) o.text("2 " + std::to_string(L.sideSets[k]->id) + " \"" + L.sideSets[k]->name + "\"\n");
    o.text("$EndPhysicalNames\n");

    o.text("$Entities\n");
    o.value(size_t(0));
    o.value(size_t(0));
    o.value(size_t(L.masks.size()));
    o.value(size_t(L.blocks.size()));
    for (size_t e = 0; e < L.masks.size(); ++e) {
        o.value(int(e + 1));
        writeBox(o, L, L.entityBoxes[e]);
        std::vector<int> groups;
        for (size_t k = 0; k < L.sideSets.size(); ++k)
            if (L.masks[e] >> k & 1) groups.push_back(L.sideSets[k]->id);
        o.value(size_t(groups.size()));
        for (int g : groups) o.value(g);
        o.value(size_t(0));  // no bounding curves
    }
    for (size_t k = 0; k < L.blocks.size(); ++k) {
        o.value(int(L.blocks[k].id));
        writeBox(o, L, L.blockBoxes[k]);
        o.value(size_t(1));
        o.value(int(L.blocks[k].id));
        o.value(size_t(0));  // no bounding surfaces
    }
    o.text("\n$EndEntities\n");

    const size_t nn = size_t(L.nodes);
    o.text("$Nodes\n");
    o.value(size_t(1));
    o.value(nn);
    o.value(size_t(1));
    o.value(nn);
    o.value(int(3));
    o.value(int(L.blocks.empty() ? 1 : L.blocks[0].id));
    o.value(int(0));
    o.value(nn);
    streamChunks(o, nn, 8, [](std::string& b, size_t n) { appendRaw(b, size_t(n + 1)); });
}

void writeElementsHead(OutputFile& o, const GmshLayout& L) {
    o.text("\n$EndNodes\n");
    size_t total = size_t(L.hexes);
    for (uint64_t n : L.entitySizes) total += size_t(n);
    o.text("$Elements\n");
    o.value(size_t(L.blocks.size() + L.masks.size()));
    o.value(total);
    o.value(size_t(1));
    o.value(total);
}

void entityHead(OutputFile& o, int dim, int tag, int type, uint64_t count) {
    o.value(dim);
    o.value(tag);
    o.value(type);
    o.value(size_t(count));
}

GmshLayout layoutOf(const FeModel& m) {
    GmshLayout L;
    L.grid = m.mesh.grid;
    L.unitShift = m.mesh.unitShift;
    L.blocks = m.blocks;
    for (const SideSet& ss : m.sideSets) {
        L.sideSets.push_back(&ss);
        L.sideSetCounts.push_back(int64_t(ss.sides.size()));
    }
    L.nodes = m.mesh.nodes.size();
    L.hexes = m.mesh.hexes.size();
    return L;
}

// Each entity's box and each block's, over a model's own hexes (a piece's, on a rank).
void addBoxes(const FeModel& m, const std::vector<SurfaceEntity>& local, GmshLayout& L) {
    const HexMesh& mesh = m.mesh;
    for (const SurfaceEntity& e : local) {
        const size_t at = L.entityOf(e.sets);
        for (const auto& [h, face] : e.sides)
            for (int k = 0; k < 4; ++k) L.entityBoxes[at].add(mesh.nodes[mesh.hexes[h][size_t(kFace[face][k])]]);
    }
    for (size_t k = 0; k < m.blocks.size(); ++k)
        for (uint64_t h = m.blocks[k].begin; h < m.blocks[k].begin + m.blocks[k].count; ++h)
            for (uint32_t n : mesh.hexes[size_t(h)]) L.blockBoxes[k].add(mesh.nodes[n]);
}

}  // namespace

void writeGmsh(const std::string& path, const FeModel& m, const FeWriteInfo&) {
    const HexMesh& mesh = m.mesh;
    const std::vector<SurfaceEntity> entities = surfaceEntities(m.sideSets);
    GmshLayout L = layoutOf(m);
    for (const SurfaceEntity& e : entities) {
        L.masks.push_back(e.sets);
        L.entitySizes.push_back(e.sides.size());
    }
    L.entityBoxes.resize(entities.size());
    L.blockBoxes.resize(m.blocks.size());
    addBoxes(m, entities, L);

    OutputFile o(path);
    writeHeadAndNodeTags(o, L);
    streamChunks(o, mesh.nodes.size(), 24, [&](std::string& b, size_t n) {
        for (int a = 0; a < 3; ++a) appendRaw(b, L.pos(mesh.nodes[n][a], a));
    });
    writeElementsHead(o, L);
    // Hexes per block, then each surface entity's quads; tags run over them all.
    size_t tag = 1;
    for (const ElementBlock& b : m.blocks) {
        entityHead(o, 3, b.id, kHex, b.count);
        streamChunks(o, size_t(b.count), 72, [&, first = tag](std::string& buf, size_t i) {
            appendRaw(buf, size_t(first + i));
            for (uint32_t n : mesh.hexes[size_t(b.begin + i)]) appendRaw(buf, size_t(n) + 1);
        });
        tag += size_t(b.count);
    }
    for (size_t e = 0; e < entities.size(); ++e) {
        const auto& sides = entities[e].sides;
        entityHead(o, 2, int(e + 1), kQuad, sides.size());
        streamChunks(o, sides.size(), 40, [&, first = tag](std::string& buf, size_t i) {
            const auto& [h, face] = sides[i];
            appendRaw(buf, size_t(first + i));
            for (int k = 0; k < 4; ++k) appendRaw(buf, size_t(mesh.hexes[h][size_t(kFace[face][k])]) + 1);
        });
        tag += sides.size();
    }
    o.text("\n$EndElements\n");
    o.close();
}

namespace {

// The whole model's layout on every rank, from the pieces: the surface entities are the
// union of the ranks' side-set masks (each quad is on the rank that keeps its hex, with
// all its sets there), their sizes sums and their boxes integer extremes.
GmshLayout joinedLayout(const FeModel& m, const dist::JoinedModel& j, const std::vector<SurfaceEntity>& local, Comm* comm) {
    const bool many = comm && comm->size() > 1;
    GmshLayout L = layoutOf(m);
    L.blocks = j.blocks;
    L.sideSetCounts = j.sideSetCounts;
    L.nodes = uint64_t(j.nodes);
    L.hexes = uint64_t(j.hexes);
    {
        Bytes mine;
        for (const SurfaceEntity& e : local) put(mine, e.sets);
        Bytes all;
        if (many) {
            const std::vector<Bytes> got = comm->gather(std::move(mine), 0);
            for (const Bytes& b : got) all.insert(all.end(), b.begin(), b.end());
            all = comm->broadcast(std::move(all), 0);
        } else {
            all = std::move(mine);
        }
        L.masks.resize(all.size() / sizeof(uint64_t));
        if (!L.masks.empty()) std::memcpy(L.masks.data(), all.data(), L.masks.size() * sizeof(uint64_t));
        std::sort(L.masks.begin(), L.masks.end());
        L.masks.erase(std::unique(L.masks.begin(), L.masks.end()), L.masks.end());
    }
    L.entityBoxes.resize(L.masks.size());
    L.blockBoxes.resize(L.blocks.size());
    addBoxes(m, local, L);
    std::vector<int64_t> sizes(L.masks.size(), 0);
    for (const SurfaceEntity& e : local) sizes[L.entityOf(e.sets)] = int64_t(e.sides.size());
    // The boxes over the ranks: one max of (-lo, hi) per axis; an empty box gives
    // (INT64_MIN, INT64_MIN), which any rank's non-empty box beats.
    std::vector<int64_t> extremes;
    for (const auto* boxes : {&L.entityBoxes, &L.blockBoxes})
        for (const KeyBox& b : *boxes)
            for (int a = 0; a < 3; ++a) {
                extremes.push_back(b.lo[a] == INT64_MAX ? INT64_MIN : -b.lo[a]);
                extremes.push_back(b.hi[a]);
            }
    if (many) {
        comm->sum(sizes);
        comm->max(extremes);
    }
    L.entitySizes.assign(sizes.begin(), sizes.end());
    size_t at = 0;
    for (auto* boxes : {&L.entityBoxes, &L.blockBoxes})
        for (KeyBox& b : *boxes)
            for (int a = 0; a < 3; ++a, at += 2) {
                b.lo[a] = extremes[at] == INT64_MIN ? INT64_MAX : -extremes[at];
                b.hi[a] = extremes[at + 1];
            }
    return L;
}

// Each entity's quads, keyed by (whole model hex, face) as the serial entity lists them,
// with their four node ids (dist::putNodeId).
std::vector<dist::SpreadArray> quadArrays(const dist::FePiece& fe, const std::vector<SurfaceEntity>& local,
                                          const GmshLayout& L, bool wide) {
    const size_t idBytes = dist::nodeIdBytes(wide);
    const FeModel& m = fe.model;
    const dist::FeShare& sh = fe.share;
    std::vector<dist::SpreadArray> quads(L.masks.size());
    for (size_t e = 0; e < quads.size(); ++e)
        quads[e] = dist::SpreadArray::held(std::make_shared<std::vector<uint64_t>>(), 4 * idBytes, nullptr);
    for (const SurfaceEntity& e : local) {
        const size_t k = L.entityOf(e.sets);
        // A piece's hexes are in the whole model's order, so its sides' keys ascend as
        // they are (the gather checks it) and key i is side i.
        auto keys = std::make_shared<std::vector<uint64_t>>();
        for (const auto& [h, face] : e.sides) keys->push_back(uint64_t(sh.hexIds[h]) * 8 + face);
        quads[k] = dist::SpreadArray::held(std::move(keys), 4 * idBytes, nullptr);
        quads[k].pack = dist::packEach(4 * idBytes, [&m, &sh, &e, idBytes, wide](size_t i, char* out) {
            const auto& [h, face] = e.sides[i];
            for (int c = 0; c < 4; ++c)
                dist::putNodeId(out + size_t(c) * idBytes, sh.nodeIds[m.mesh.hexes[h][size_t(kFace[face][c])]], wide);
        });
    }
    return quads;
}

}  // namespace

int64_t writeGmshJoined(const std::string& path, const dist::FePiece& fe, const FeWriteInfo& info, Comm* comm) {
    const bool wide = fe.share.globalNodes >= info.wideFrom;
    dist::JoinedModel j(fe, comm, wide);
    const std::vector<SurfaceEntity> local = surfaceEntities(fe.model.sideSets);
    const GmshLayout L = joinedLayout(fe.model, j, local, comm);
    const size_t idBytes = dist::nodeIdBytes(wide);
    std::vector<dist::SpreadArray> quads = quadArrays(fe, local, L, wide);

    if (!j.root()) {
        j.serve();
        dist::OrderedGather q(comm, std::move(quads));
        q.serve();
        return 0;
    }
    const uint64_t W = std::max<uint64_t>(1, info.writeChunk);
    OutputFile o(path);
    writeHeadAndNodeTags(o, L);
    std::vector<double> xyz[3];
    std::vector<int64_t> ids;
    dist::forEachWindow(L.nodes, W, [&](uint64_t b0, uint64_t n) {
        for (int a = 0; a < 3; ++a) j.nodePositions(a, b0, n, xyz[a]);
        streamChunks(o, n, 24, [&](std::string& b, size_t i) {
            for (int a = 0; a < 3; ++a) appendRaw(b, xyz[a][i]);
        });
    });
    writeElementsHead(o, L);
    size_t tag = 1;
    for (size_t k = 0; k < L.blocks.size(); ++k) {
        const ElementBlock& b = L.blocks[k];
        entityHead(o, 3, b.id, kHex, b.count);
        dist::forEachWindow(b.count, W, [&](uint64_t b0, uint64_t n) {
            j.connectivity(k, b0, n, ids);
            streamChunks(o, n, 72, [&, first = tag + b0](std::string& buf, size_t i) {
                appendRaw(buf, size_t(first + i));
                for (int v = 0; v < 8; ++v) appendRaw(buf, size_t(ids[i * 8 + size_t(v)]) + 1);
            });
        });
        tag += size_t(b.count);
    }
    j.finish();
    int64_t peak = j.peakWindowBytes();
    dist::OrderedGather q(comm, std::move(quads));
    std::vector<uint64_t> keys;
    std::vector<char> items;
    for (size_t e = 0; e < L.masks.size(); ++e) {
        entityHead(o, 2, int(e + 1), kQuad, L.entitySizes[e]);
        // Windows of W hexes' keys: at most 6 W quads each.
        uint64_t got = 0;
        for (uint64_t k0 = 0; got < L.entitySizes[e] && k0 < L.hexes * 8; k0 += W * 8) {
            q.fetch(e, k0, std::min(L.hexes * 8, k0 + W * 8), keys, items);
            streamChunks(o, keys.size(), 40, [&, first = tag + got](std::string& buf, size_t i) {
                appendRaw(buf, size_t(first + i));
                for (int c = 0; c < 4; ++c)
                    appendRaw(buf, size_t(dist::getNodeId(items.data() + (i * 4 + size_t(c)) * idBytes, wide)) + 1);
            });
            got += keys.size();
        }
        if (got != L.entitySizes[e]) throw InternalError("Gmsh joined writer: the ranks' quads do not make an entity's count");
        tag += size_t(got);
    }
    o.text("\n$EndElements\n");
    o.close();
    q.finish();
    return std::max(peak, q.peakWindowBytes());
}

}  // namespace hexrefine::io
