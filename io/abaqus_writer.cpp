#include <charconv>
#include <cstring>

#include "core/hex_topology.h"
#include "io/atomic_file.h"
#include "io/chunk_stream.h"
#include "io/fe_writers.h"

namespace hexrefine::io {

namespace {

void putInt(std::string& s, uint64_t v) {
    char b[24];
    auto r = std::to_chars(b, b + sizeof b, v);
    s.append(b, r.ptr);
}

void putReal(std::string& s, double v) {
    char b[32];
    auto r = std::to_chars(b, b + sizeof b, v);  // shortest representation that reads back exactly
    s.append(b, r.ptr);
    if (std::memchr(b, '.', size_t(r.ptr - b)) == nullptr && std::memchr(b, 'e', size_t(r.ptr - b)) == nullptr) s += '.';
}

void idList(std::string& s, const std::vector<uint64_t>& ids) {
    for (size_t i = 0; i < ids.size(); ++i) {
        putInt(s, ids[i]);
        s += (i + 1 == ids.size() || i % 16 == 15) ? "\n" : ", ";
    }
}

}  // namespace

int abaqusFace(int face) {
    static const int map[6] = {6, 4, 3, 5, 1, 2};
    return map[face];
}

void writeAbaqus(const std::string& path, const FeModel& m, const FeWriteInfo& info) {
    const HexMesh& mesh = m.mesh;
    OutputFile o(path);
    auto put = [&](const std::string& s) { o.text(s); };
    put("*Heading\n" + info.title + "\n");
    for (const auto& l : info.info) put("** " + l + "\n");
    const double sc = mesh.grid.cellSize / double(int64_t(1) << mesh.unitShift);
    put("*Node\n");
    streamChunks(o, mesh.nodes.size(), 64, [&](std::string& s, size_t n) {
        putInt(s, n + 1);
        for (int a = 0; a < 3; ++a) {
            s += ", ";
            putReal(s, mesh.grid.origin[size_t(a)] + double(mesh.nodes[n][a]) * sc);
        }
        s += '\n';
    });
    for (const ElementBlock& b : m.blocks) {
        put("*Element, type=C3D8, elset=" + b.name + "\n");
        streamChunks(o, size_t(b.count), 80, [&](std::string& s, size_t i) {
            const size_t h = size_t(b.begin) + i;
            putInt(s, h + 1);
            for (uint32_t n : mesh.hexes[h]) {
                s += ", ";
                putInt(s, uint64_t(n) + 1);
            }
            s += '\n';
        });
    }
    for (const NodeSet& ns : m.nodeSets) {
        if (ns.nodes.empty()) continue;
        std::vector<uint64_t> ids(ns.nodes.begin(), ns.nodes.end());
        for (auto& v : ids) ++v;
        std::string s = "*Nset, nset=" + ns.name + "\n";
        idList(s, ids);
        put(s);
    }
    for (const SideSet& ss : m.sideSets) {
        if (ss.sides.empty()) continue;
        std::string surface = "*Surface, type=ELEMENT, name=" + ss.name + "\n";
        for (int face = 0; face < 6; ++face) {
            std::vector<uint64_t> ids;
            for (const auto& [h, fc] : ss.sides)
                if (fc == face) ids.push_back(uint64_t(h) + 1);
            if (ids.empty()) continue;
            const std::string set = ss.name + "_S" + std::to_string(abaqusFace(face));
            std::string s = "*Elset, elset=" + set + "\n";
            idList(s, ids);
            put(s);
            surface += set + ", S" + std::to_string(abaqusFace(face)) + "\n";
        }
        put(surface);
    }
    o.close();
}

}  // namespace hexrefine::io
