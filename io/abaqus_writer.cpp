#include <algorithm>
#include <charconv>
#include <cstring>

#include "core/hex_topology.h"
#include "dist/joined_model.h"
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

// An id list, 16 to a line, given in pieces: `at` counts the ids so far, of `total`.
struct IdList {
    uint64_t at = 0, total = 0;
    void add(std::string& s, uint64_t id) {
        putInt(s, id);
        s += (at + 1 == total || at % 16 == 15) ? "\n" : ", ";
        ++at;
    }
};

void idList(std::string& s, const std::vector<uint64_t>& ids) {
    IdList l{0, ids.size()};
    for (uint64_t id : ids) l.add(s, id);
}

void nodeLine(std::string& s, uint64_t id, const double (&xyz)[3]) {
    putInt(s, id);
    for (double v : xyz) {
        s += ", ";
        putReal(s, v);
    }
    s += '\n';
}

template <typename Node>
void elementLine(std::string& s, uint64_t id, const Node* nodes) {  // ids 0-based
    putInt(s, id);
    for (int v = 0; v < 8; ++v) {
        s += ", ";
        putInt(s, uint64_t(nodes[v]) + 1);
    }
    s += '\n';
}

void heading(OutputFile& o, const FeWriteInfo& info) {
    o.text("*Heading\n" + info.title + "\n");
    for (const auto& l : info.info) o.text("** " + l + "\n");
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
    heading(o, info);
    const double sc = mesh.grid.cellSize / double(int64_t(1) << mesh.unitShift);
    put("*Node\n");
    streamChunks(o, mesh.nodes.size(), 64, [&](std::string& s, size_t n) {
        double xyz[3];
        for (int a = 0; a < 3; ++a) xyz[a] = mesh.grid.origin[size_t(a)] + double(mesh.nodes[n][a]) * sc;
        nodeLine(s, n + 1, xyz);
    });
    for (const ElementBlock& b : m.blocks) {
        put("*Element, type=C3D8, elset=" + b.name + "\n");
        streamChunks(o, size_t(b.count), 80, [&](std::string& s, size_t i) {
            const size_t h = size_t(b.begin) + i;
            elementLine(s, h + 1, mesh.hexes[h].data());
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

int64_t writeAbaqusJoined(const std::string& path, const dist::FePiece& fe, const FeWriteInfo& info, Comm* comm) {
    dist::JoinedModel j(fe, comm, fe.share.globalNodes >= info.wideFrom);
    if (!j.root()) {
        j.serve();
        return 0;
    }
    const FeModel& m = fe.model;  // the names: every piece lists all the model's blocks and sets
    const uint64_t W = info.writeChunk;
    OutputFile o(path);
    heading(o, info);
    o.text("*Node\n");
    std::vector<double> xyz[3];
    std::vector<int64_t> ids;
    dist::forEachWindow(uint64_t(j.nodes), W, [&](uint64_t b0, uint64_t n) {
        for (int a = 0; a < 3; ++a) j.nodePositions(a, b0, n, xyz[a]);
        streamChunks(o, n, 64, [&](std::string& s, size_t i) {
            const double p[3] = {xyz[0][i], xyz[1][i], xyz[2][i]};
            nodeLine(s, b0 + i + 1, p);
        });
    });
    for (size_t k = 0; k < j.blocks.size(); ++k) {
        const ElementBlock& b = j.blocks[k];
        o.text("*Element, type=C3D8, elset=" + b.name + "\n");
        dist::forEachWindow(b.count, W, [&](uint64_t b0, uint64_t n) {
            j.connectivity(k, b0, n, ids);
            streamChunks(o, n, 80, [&](std::string& s, size_t i) { elementLine(s, b.begin + b0 + i + 1, &ids[i * 8]); });
        });
    }
    for (size_t k = 0; k < m.nodeSets.size(); ++k) {
        const uint64_t count = uint64_t(j.nodeSetCounts[k]);
        if (!count) continue;
        std::string s = "*Nset, nset=" + m.nodeSets[k].name + "\n";
        IdList list{0, count};
        dist::forEachWindow(count, W, [&](uint64_t, uint64_t n) {
            const uint64_t* keys = j.nodeSet(k, n);
            for (uint64_t i = 0; i < n; ++i) list.add(s, keys[i] + 1);
            o.text(s);
            s.clear();
        });
    }
    // A side set's sides on each face in turn: the set read once per face it has.
    for (size_t k = 0; k < m.sideSets.size(); ++k) {
        const uint64_t count = uint64_t(j.sideSetCounts[k]);
        if (!count) continue;
        const std::string& name = m.sideSets[k].name;
        std::string surface = "*Surface, type=ELEMENT, name=" + name + "\n";
        for (int face = 0; face < 6; ++face) {
            const uint64_t onFace = uint64_t(j.sideSetFaceCounts[k][size_t(face)]);
            if (!onFace) continue;
            const std::string set = name + "_S" + std::to_string(abaqusFace(face));
            std::string s = "*Elset, elset=" + set + "\n";
            IdList list{0, onFace};
            j.restartSideSet(k);
            dist::forEachWindow(count, W, [&](uint64_t, uint64_t n) {
                const uint64_t* keys = j.sideSet(k, n);
                for (uint64_t i = 0; i < n; ++i)
                    if (int(keys[i] % 8) == face) list.add(s, keys[i] / 8 + 1);
                o.text(s);
                s.clear();
            });
            surface += set + ", S" + std::to_string(abaqusFace(face)) + "\n";
        }
        o.text(surface);
    }
    o.close();
    j.finish();
    return j.peakWindowBytes();
}

}  // namespace hexrefine::io
