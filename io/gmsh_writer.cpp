#include <tbb/parallel_sort.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>

#include "core/errors.h"
#include "core/hex_topology.h"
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

}  // namespace

void writeGmsh(const std::string& path, const FeModel& m, const FeWriteInfo&) {
    const HexMesh& mesh = m.mesh;
    const double s = mesh.grid.cellSize / double(int64_t(1) << mesh.unitShift);
    auto pos = [&](uint32_t n, int a) { return mesh.grid.origin[size_t(a)] + double(mesh.nodes[n][a]) * s; };
    std::vector<const SideSet*> surfaces;  // the physical groups of dimension 2
    for (const SideSet& ss : m.sideSets)
        if (!ss.sides.empty()) surfaces.push_back(&ss);
    const std::vector<SurfaceEntity> entities = surfaceEntities(m.sideSets);

    OutputFile o(path);
    o.text("$MeshFormat\n4.1 1 8\n");
    o.value(int(1));
    o.text("\n$EndMeshFormat\n");

    // Physical groups: dimension 3 per block, dimension 2 per side set.
    o.text("$PhysicalNames\n" + std::to_string(m.blocks.size() + surfaces.size()) + "\n");
    for (const ElementBlock& b : m.blocks) o.text("3 " + std::to_string(b.id) + " \"" + b.name + "\"\n");
    for (const SideSet* ss : surfaces) o.text("2 " + std::to_string(ss->id) + " \"" + ss->name + "\"\n");
    o.text("$EndPhysicalNames\n");

    // Entities with their bounding boxes.
    auto boxOf = [&](auto forEachNode) {
        std::array<double, 6> b = {1e300, 1e300, 1e300, -1e300, -1e300, -1e300};
        forEachNode([&](uint32_t n) {
            for (int a = 0; a < 3; ++a) {
                b[size_t(a)] = std::min(b[size_t(a)], pos(n, a));
                b[size_t(a) + 3] = std::max(b[size_t(a) + 3], pos(n, a));
            }
        });
        return b;
    };
    o.text("$Entities\n");
    o.value(size_t(0));
    o.value(size_t(0));
    o.value(size_t(entities.size()));
    o.value(size_t(m.blocks.size()));
    for (size_t e = 0; e < entities.size(); ++e) {
        o.value(int(e + 1));
        const auto b = boxOf([&](auto f) {
            for (const auto& [h, face] : entities[e].sides)
                for (int k = 0; k < 4; ++k) f(mesh.hexes[h][size_t(kFace[face][k])]);
        });
        for (double v : b) o.value(v);
        std::vector<int> groups;
        for (size_t k = 0; k < m.sideSets.size(); ++k)
            if (entities[e].sets >> k & 1) groups.push_back(m.sideSets[k].id);
        o.value(size_t(groups.size()));
        for (int g : groups) o.value(g);
        o.value(size_t(0));  // no bounding curves
    }
    for (const ElementBlock& bl : m.blocks) {
        o.value(int(bl.id));
        const auto b = boxOf([&](auto f) {
            for (uint64_t h = bl.begin; h < bl.begin + bl.count; ++h)
                for (uint32_t n : mesh.hexes[size_t(h)]) f(n);
        });
        for (double v : b) o.value(v);
        o.value(size_t(1));
        o.value(int(bl.id));
        o.value(size_t(0));  // no bounding surfaces
    }
    o.text("\n$EndEntities\n");

    // Nodes, all in the first volume entity.
    const size_t nn = mesh.nodes.size();
    o.text("$Nodes\n");
    o.value(size_t(1));
    o.value(size_t(nn));
    o.value(size_t(1));
    o.value(size_t(nn));
    o.value(int(3));
    o.value(int(m.blocks.empty() ? 1 : m.blocks[0].id));
    o.value(int(0));
    o.value(size_t(nn));
    streamChunks(o, nn, 8, [](std::string& b, size_t n) { appendRaw(b, size_t(n + 1)); });
    streamChunks(o, nn, 24, [&](std::string& b, size_t n) {
        for (int a = 0; a < 3; ++a) appendRaw(b, pos(uint32_t(n), a));
    });
    o.text("\n$EndNodes\n");

    // Elements: hexes per block, then each surface entity's quads.
    size_t total = mesh.hexes.size();
    for (const SurfaceEntity& e : entities) total += e.sides.size();
    o.text("$Elements\n");
    o.value(size_t(m.blocks.size() + entities.size()));
    o.value(size_t(total));
    o.value(size_t(1));
    o.value(size_t(total));
    size_t tag = 1;  // running over the blocks, then the side sets
    for (const ElementBlock& b : m.blocks) {
        o.value(int(3));
        o.value(int(b.id));
        o.value(int(kHex));
        o.value(size_t(b.count));
        streamChunks(o, size_t(b.count), 72, [&, first = tag](std::string& buf, size_t i) {
            appendRaw(buf, size_t(first + i));
            for (uint32_t n : mesh.hexes[size_t(b.begin + i)]) appendRaw(buf, size_t(n) + 1);
        });
        tag += size_t(b.count);
    }
    for (size_t e = 0; e < entities.size(); ++e) {
        const auto& sides = entities[e].sides;
        o.value(int(2));
        o.value(int(e + 1));
        o.value(int(kQuad));
        o.value(size_t(sides.size()));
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

}  // namespace hexrefine::io
