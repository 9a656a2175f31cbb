// The 3-template pair with its neighbours, through the production pattern machinery.
//
// A 2x2x2 block of cells, pass X, plane x=1: the cells C (y,z = 0,0) and its mirror C'
// have three of their plane corners marked, U = the block's centre edge node unmarked.
// A (y+1) and B (z+1) and their mirrors get 1-templates and the merges; D stays whole.
// The eight cells together must be a conformal, valid mesh of the block, with the
// 3-template's exact geometry.
#include <gtest/gtest.h>

#include <map>
#include <set>

#include "core/hex_topology.h"
#include "core/patterns.h"
#include "core/quality.h"
#include "core/validate.h"

using namespace hexrefine;

namespace {

constexpr int64_t F = kCellUnits;

struct Cell {
    int x, y, z;
    uint32_t pattern;
};

}  // namespace

TEST(ThreeTemplate, PairWithNeighboursIsConformalAndExact) {
    PatternTable table{RefineOptions{}};
    // Plane x=1 carries marks at (y,z) = (0,0), (1,0), (0,1); U = (1,1) unmarked.
    auto marked = [](int y, int z) { return (y == 0 && z == 0) || (y == 1 && z == 0) || (y == 0 && z == 1); };
    std::vector<Cell> cells;
    for (int x = 0; x < 2; ++x)
        for (int z = 0; z < 2; ++z)
            for (int y = 0; y < 2; ++y) {
                TransitionInput in;
                in.pattern = table.cube(true);
                in.pass = 0;
                in.side = x == 0 ? 1 : -1;  // the plane is the upper face of layer 0
                in.marks = PatternNodeBits(8);
                for (int v = 0; v < 8; ++v) {
                    if (x + kCorner[v][0] != 1) continue;
                    if (marked(y + kCorner[v][1], z + kCorner[v][2])) in.marks.set(size_t(v));
                }
                // A (y=1,z=0) and B (y=0,z=1) neighbour the 3-template C at (y=0,z=0),
                // with U at (1,1) on the shared edge's upper end.
                if (y == 1 && z == 0) in.merges[in.nMerges++] = {uint8_t(2), uint8_t(1)};  // across -y
                if (y == 0 && z == 1) in.merges[in.nMerges++] = {uint8_t(4), uint8_t(1)};  // across -z
                bool any = false;
                for (int v = 0; v < 8; ++v) any = any || in.marks.test(size_t(v));
                cells.push_back({x, y, z, any ? table.apply(in) : in.pattern});
            }

    // Assemble the block with exact keys.
    HexMesh mesh;
    mesh.grid.dims = {2, 2, 2};
    mesh.unitShift = kSubBits;
    std::map<Key, uint32_t> ids;
    std::map<HexOrigin, int> count;
    for (const Cell& c : cells) {
        const Pattern& p = table[c.pattern];
        for (size_t h = 0; h < p.hexes.size(); ++h) {
            std::array<uint32_t, 8> conn;
            for (int v = 0; v < 8; ++v) {
                const Key k = p.nodes[p.hexes[h][v]] + Key{c.x * F, c.y * F, c.z * F};
                auto it = ids.emplace(k, uint32_t(mesh.nodes.size())).first;
                if (it->second == mesh.nodes.size()) mesh.nodes.push_back(k);
                conn[v] = it->second;
            }
            mesh.hexes.push_back(conn);
            mesh.level.push_back(0);
            mesh.origin.push_back(p.origin[h]);
            ++count[p.origin[h]];
        }
    }
    ValidationReport v = validateMesh(mesh);
    EXPECT_TRUE(v.ok()) << formatValidation(v);
    EXPECT_NEAR(v.quality.minSJ, 0.4082, 1e-4);

    // A 3-template pair gives 4 hexes: a kite and a top on each side.
    EXPECT_EQ(count[HexOrigin::ThreeKite], 2);
    EXPECT_EQ(count[HexOrigin::ThreeTop], 2);
    // M0 = midpoint of the two plane edge midpoints at U: (1, .75, .75) in cells.
    const Key M0{F, 3 * F / 4, 3 * F / 4};
    const Key M1a{F / 2, 3 * F / 4, 3 * F / 4}, M1b{3 * F / 2, 3 * F / 4, 3 * F / 4};
    ASSERT_TRUE(ids.count(M0));
    ASSERT_TRUE(ids.count(M1a));
    ASSERT_TRUE(ids.count(M1b));
    // The unmerged positions are gone.
    EXPECT_FALSE(ids.count(Key{F, F, F / 2}));
    EXPECT_FALSE(ids.count(Key{F, F / 2, F}));
    // M0 is shared by both kites and by the reshaped hexes of A, B and their mirrors.
    int kites = 0, merged = 0;
    for (size_t h = 0; h < mesh.hexes.size(); ++h) {
        bool has = false;
        for (uint32_t n : mesh.hexes[h]) has = has || n == ids[M0];
        if (!has) continue;
        kites += mesh.origin[h] == HexOrigin::ThreeKite;
        merged += mesh.origin[h] == HexOrigin::Merged;
    }
    EXPECT_EQ(kites, 2);
    EXPECT_GE(merged, 4);
    // A and B meet directly through the quad (M0, U, U+x... ) on each side: find the
    // face (M0, U, U', M1) shared by a hex of A and a hex of B.
    const Key U{F, F, F};
    std::set<std::set<uint32_t>> quads;
    for (const auto& conn : mesh.hexes)
        for (int f = 0; f < 6; ++f) {
            std::set<uint32_t> q;
            for (int k = 0; k < 4; ++k) q.insert(conn[kFace[f][k]]);
            quads.insert(q);
        }
    EXPECT_TRUE(quads.count({ids[M0], ids[U], ids[Key{0, F, F}], ids[M1a]}));
    EXPECT_TRUE(quads.count({ids[M0], ids[U], ids[Key{2 * F, F, F}], ids[M1b]}));
    // D, diagonal to C, keeps its cube.
    EXPECT_TRUE(table[cells[3].pattern].isCube);
}
