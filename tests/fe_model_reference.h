// An explicit, serial FE model builder for tests: the kept hexes, their blocks, nodes,
// side sets and node sets derived the obvious way (every face of every hex in a map),
// sharing no code with core/fe_model's frontier search, so the two can be compared.
#pragma once

#include <algorithm>
#include <array>
#include <map>
#include <set>
#include <vector>

#include "core/fe_model.h"
#include "core/hex_topology.h"

namespace hexrefine::testing {

struct ReferenceFeModel {
    std::vector<uint32_t> keptHexes;  // old hex index of each new hex, by block
    std::vector<std::pair<std::string, uint64_t>> blocks;  // (name, count), non-empty ones
    std::vector<uint32_t> keptNodes;  // old node index of each new node
    std::vector<std::vector<std::pair<uint32_t, uint8_t>>> sides;  // xmin..zmax, surface, boundary
    std::vector<std::vector<uint32_t>> nodeSets;                   // the same order, new node ids
};

// Returns false when nothing is kept (the real builder refuses that).
inline bool referenceFeModel(const HexMesh& mesh, const std::vector<uint8_t>& inside, Keep keep, BlockMode mode,
                             ReferenceFeModel& out) {
    const size_t nh = mesh.hexes.size();
    auto isKept = [&](size_t h) { return keep == Keep::All || (keep == Keep::Inside) == bool(inside[h]); };
    auto blockOf = [&](size_t h) { return mode == BlockMode::Level ? int(mesh.level[h]) : (inside[h] ? 0 : 1); };
    int nBlocks = 2;
    if (mode == BlockMode::Level) {
        nBlocks = 1;
        for (uint8_t L : mesh.level) nBlocks = std::max(nBlocks, int(L) + 1);
    }
    for (int b = 0; b < nBlocks; ++b) {
        uint64_t count = 0;
        for (size_t h = 0; h < nh; ++h)
            if (isKept(h) && blockOf(h) == b) out.keptHexes.push_back(uint32_t(h)), ++count;
        const std::string name = mode == BlockMode::Level ? "level_" + std::to_string(b) : (b == 0 ? "inside" : "outside");
        if (count) out.blocks.push_back({name, count});
    }
    if (out.keptHexes.empty()) return false;

    std::set<uint32_t> used;
    for (uint32_t h : out.keptHexes)
        for (uint32_t n : mesh.hexes[h]) used.insert(n);
    out.keptNodes.assign(used.begin(), used.end());
    std::map<uint32_t, uint32_t> renumber;
    for (size_t i = 0; i < out.keptNodes.size(); ++i) renumber[out.keptNodes[i]] = uint32_t(i);

    // Every face of every hex, by its sorted nodes: which hexes have it.
    std::map<std::array<uint32_t, 4>, std::vector<uint32_t>> faces;
    auto faceKey = [&](size_t h, int f) {
        std::array<uint32_t, 4> k;
        for (int v = 0; v < 4; ++v) k[size_t(v)] = mesh.hexes[h][size_t(kFace[f][v])];
        std::sort(k.begin(), k.end());
        return k;
    };
    for (size_t h = 0; h < nh; ++h)
        for (int f = 0; f < 6; ++f) faces[faceKey(h, f)].push_back(uint32_t(h));

    out.sides.assign(8, {});
    for (size_t i = 0; i < out.keptHexes.size(); ++i) {
        const uint32_t h = out.keptHexes[i];
        for (int f = 0; f < 6; ++f) {
            int plane = -1;
            for (int a = 0; a < 3; ++a)
                for (int s = 0; s < 2; ++s) {
                    const int64_t at = s ? int64_t(mesh.grid.dims[size_t(a)]) << mesh.unitShift : 0;
                    bool on = true;
                    for (int v = 0; v < 4; ++v) on = on && mesh.nodes[mesh.hexes[h][size_t(kFace[f][v])]][a] == at;
                    if (on) plane = 2 * a + s;
                }
            bool cut = false;
            for (uint32_t other : faces[faceKey(h, f)]) cut = cut || (other != h && !isKept(other));
            const int set = plane >= 0 ? plane : (cut ? 6 : -1);
            if (set < 0) continue;
            out.sides[size_t(set)].push_back({uint32_t(i), uint8_t(f)});
            out.sides[7].push_back({uint32_t(i), uint8_t(f)});
        }
    }
    for (auto& s : out.sides) std::sort(s.begin(), s.end());
    for (const auto& s : out.sides) {
        std::set<uint32_t> nodes;
        for (const auto& [i, f] : s)
            for (int v = 0; v < 4; ++v) nodes.insert(renumber[mesh.hexes[out.keptHexes[i]][size_t(kFace[f][v])]]);
        out.nodeSets.emplace_back(nodes.begin(), nodes.end());
    }
    return true;
}

}  // namespace hexrefine::testing
