#include "core/fe_model.h"

#include <tbb/parallel_for.h>

#include <algorithm>

#include "core/errors.h"
#include "core/face_table.h"
#include "core/hex_topology.h"

namespace hexrefine {

const char* keepName(Keep k) {
    switch (k) {
        case Keep::All: return "all";
        case Keep::Inside: return "inside";
        case Keep::Outside: return "outside";
    }
    return "?";
}

FeModel buildFeModel(const HexMesh& in, const BigVector<float>& sj, const std::vector<uint8_t>& inside, Keep keep,
                     BlockMode mode) {
    const size_t nh = in.hexes.size();
    if (keep != Keep::All && inside.size() != nh)
        throw InputError(std::string("--keep ") + keepName(keep) + " needs a level set to tell inside from outside");
    if (mode == BlockMode::Region && inside.size() != nh)
        throw InputError("--blocks region needs a level set to tell inside from outside");

    // Block of each kept hex; -1 drops it.
    std::vector<int> block(nh);
    int nBlocks = 0;
    for (size_t h = 0; h < nh; ++h) {
        const bool in_ = !inside.empty() && inside[h];
        const bool kept = keep == Keep::All || (keep == Keep::Inside) == in_;
        if (!kept) {
            block[h] = -1;
            continue;
        }
        block[h] = mode == BlockMode::Level ? int(in.level[h]) : (in_ ? 0 : 1);
        nBlocks = std::max(nBlocks, block[h] + 1);
    }
    if (mode == BlockMode::Region) nBlocks = 2;
    std::vector<uint64_t> count(size_t(nBlocks), 0), start(size_t(nBlocks) + 1, 0);
    for (int b : block)
        if (b >= 0) ++count[size_t(b)];
    for (int b = 0; b < nBlocks; ++b) start[size_t(b) + 1] = start[size_t(b)] + count[size_t(b)];
    const uint64_t kept = start.back();
    if (kept == 0)
        throw InputError(std::string("--keep ") + keepName(keep) + " keeps no hex: the object is not in the grid "
                         "(check --origin/--dims, or the level set's sign)");

    FeModel m;
    m.mesh.grid = in.grid;
    m.mesh.unitShift = in.unitShift;
    // Hexes by block, stable; nodes renumbered in their original order.
    std::vector<uint64_t> at(start.begin(), start.end() - 1);
    std::vector<uint32_t> order(kept);
    for (size_t h = 0; h < nh; ++h)
        if (block[h] >= 0) order[at[size_t(block[h])]++] = uint32_t(h);
    std::vector<uint32_t> renumber(in.nodes.size(), UINT32_MAX);
    for (uint32_t h : order)
        for (uint32_t n : in.hexes[h]) renumber[n] = 0;
    uint32_t next = 0;
    for (auto& r : renumber)
        if (r == 0) r = next++;
    m.mesh.nodes.resize(next);
    for (size_t n = 0; n < in.nodes.size(); ++n)
        if (renumber[n] != UINT32_MAX) m.mesh.nodes[renumber[n]] = in.nodes[n];
    m.mesh.hexes.resize(kept);
    m.mesh.level.resize(kept);
    m.mesh.origin.resize(kept);
    m.scaledJacobian.resize(kept);
    tbb::parallel_for(size_t(0), size_t(kept), [&](size_t i) {
        const uint32_t h = order[i];
        for (int v = 0; v < 8; ++v) m.mesh.hexes[i][size_t(v)] = renumber[in.hexes[h][size_t(v)]];
        m.mesh.level[i] = in.level[h];
        m.mesh.origin[i] = in.origin[h];
        m.scaledJacobian[i] = sj[h];
    });
    for (int b = 0; b < nBlocks; ++b) {
        ElementBlock eb;
        eb.id = b + 1;
        eb.name = mode == BlockMode::Level ? "level_" + std::to_string(b) : (b == 0 ? "inside" : "outside");
        eb.begin = start[size_t(b)];
        eb.count = count[size_t(b)];
        if (eb.count) m.blocks.push_back(eb);
    }

    // Side and node sets from the kept mesh's boundary faces.
    const char* faceNames[6] = {"xmin", "xmax", "ymin", "ymax", "zmin", "zmax"};
    std::vector<SideSet> sides(8);
    for (int i = 0; i < 6; ++i) sides[size_t(i)].name = faceNames[i];
    sides[6].name = "surface";
    sides[7].name = "boundary";
    std::array<int64_t, 3> extent;
    for (int a = 0; a < 3; ++a) extent[size_t(a)] = in.grid.dims[size_t(a)] << in.unitShift;
    for (const auto& [h, f] : boundaryFaces(m.mesh)) {
        int onPlane = -1;
        for (int a = 0; a < 3 && onPlane < 0; ++a)
            for (int s = 0; s < 2 && onPlane < 0; ++s) {
                const int64_t v = s ? extent[size_t(a)] : 0;
                bool all = true;
                for (int k = 0; k < 4; ++k) all = all && m.mesh.nodes[m.mesh.hexes[h][size_t(kFace[f][k])]][a] == v;
                if (all) onPlane = 2 * a + s;
            }
        sides[size_t(onPlane >= 0 ? onPlane : 6)].sides.push_back({h, f});
        sides[7].sides.push_back({h, f});
    }
    for (size_t i = 0; i < sides.size(); ++i) {
        sides[i].id = int(i) + 1;
        NodeSet ns;
        ns.id = sides[i].id;
        ns.name = sides[i].name;
        for (const auto& [h, f] : sides[i].sides)
            for (int k = 0; k < 4; ++k) ns.nodes.push_back(m.mesh.hexes[h][size_t(kFace[f][k])]);
        std::sort(ns.nodes.begin(), ns.nodes.end());
        ns.nodes.erase(std::unique(ns.nodes.begin(), ns.nodes.end()), ns.nodes.end());
        m.nodeSets.push_back(std::move(ns));
    }
    m.sideSets = std::move(sides);
    return m;
}

}  // namespace hexrefine
