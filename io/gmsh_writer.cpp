#include <cerrno>
#include <cstdio>
#include <cstring>

#include "core/hex_topology.h"
#include "io/atomic_file.h"
#include "io/chunk_stream.h"
#include "io/output_file.h"
#include "io/fe_writers.h"

namespace hexrefine::io {

namespace {

constexpr int kHex = 5, kQuad = 3;

}  // namespace

void writeGmsh(const std::string& path, const FeModel& m, const FeWriteInfo&) {
    const HexMesh& mesh = m.mesh;
    const double s = mesh.grid.cellSize / double(int64_t(1) << mesh.unitShift);
    auto pos = [&](uint32_t n, int a) { return mesh.grid.origin[size_t(a)] + double(mesh.nodes[n][a]) * s; };
    std::vector<const SideSet*> surfaces;
    for (const SideSet& ss : m.sideSets)
        if (!ss.sides.empty()) surfaces.push_back(&ss);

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
    o.value(size_t(surfaces.size()));
    o.value(size_t(m.blocks.size()));
    for (const SideSet* ss : surfaces) {
        o.value(int(ss->id));
        const auto b = boxOf([&](auto f) {
            for (const auto& [h, face] : ss->sides)
                for (int k = 0; k < 4; ++k) f(mesh.hexes[h][size_t(kFace[face][k])]);
        });
        for (double v : b) o.value(v);
        o.value(size_t(1));
        o.value(int(ss->id));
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

    // Elements: hexes per block, then each side set's faces as quads.
    size_t total = mesh.hexes.size();
    for (const SideSet* ss : surfaces) total += ss->sides.size();
    o.text("$Elements\n");
    o.value(size_t(m.blocks.size() + surfaces.size()));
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
    for (const SideSet* ss : surfaces) {
        o.value(int(2));
        o.value(int(ss->id));
        o.value(int(kQuad));
        o.value(size_t(ss->sides.size()));
        streamChunks(o, ss->sides.size(), 40, [&, first = tag](std::string& buf, size_t i) {
            const auto& [h, face] = ss->sides[i];
            appendRaw(buf, size_t(first + i));
            for (int k = 0; k < 4; ++k) appendRaw(buf, size_t(mesh.hexes[h][size_t(kFace[face][k])]) + 1);
        });
        tag += ss->sides.size();
    }
    o.text("\n$EndElements\n");
    o.close();
}

}  // namespace hexrefine::io
