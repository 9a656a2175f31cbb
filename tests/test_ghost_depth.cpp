// Distributed consistency simulated in one process (issue 9): a box of the grid is
// refined alone, with G base cells of ghost around it (the targets there, the grid cut at
// the ghost box's faces); the hexes whose centre lies in the box must be exactly the
// serial run's, key for key. This is the contract a rank's refinement must meet, and it
// measures the ghost depth that refinement without exchanges would need.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <numeric>
#include <random>
#include <set>

#include "core/partition.h"
#include "core/refiner.h"
#include "core/regions.h"
#include "core/targets.h"
#include "dist/decomposition.h"
#include "tests/test_scale.h"

using namespace hexrefine;
using hexrefine::dist::CellBox;
using hexrefine::testing::scaled;

namespace {

using HexKeys = std::array<int64_t, 24>;

// Hexes whose centre lies in `owned` (base cells of the serial grid), as global keys:
// the run's grid starts at base cell `at` of the serial grid, in units of 2^unitShift.
std::set<HexKeys> hexesIn(const HexMesh& m, const CellBox& owned, const std::array<int64_t, 3>& at, int serialShift) {
    std::set<HexKeys> out;
    const int up = serialShift - m.unitShift;
    for (size_t h = 0; h < m.hexCount(); ++h) {
        HexKeys k;
        std::array<int64_t, 3> sum{0, 0, 0};
        for (int c = 0; c < 8; ++c) {
            const Key& n = m.nodes[m.hexes[h][size_t(c)]];
            for (int a = 0; a < 3; ++a) {
                const int64_t g = (n[a] << up) + (at[size_t(a)] << serialShift);
                k[size_t(3 * c + a)] = g;
                sum[size_t(a)] += g;
            }
        }
        bool in = true;
        for (size_t a = 0; a < 3; ++a)
            in = in && sum[a] >= 8 * (owned.lo[a] << serialShift) && sum[a] < 8 * (owned.hi[a] << serialShift);
        if (in) out.insert(k);
    }
    return out;
}

// Random targets: a few boxes of base cells, each asking for 1 to `levels` levels.
Int32Tree::Ptr randomLevels(std::mt19937& rng, const std::array<int64_t, 3>& dims, int levels) {
    auto t = std::make_shared<Int32Tree>(0);
    const int boxes = std::uniform_int_distribution<int>(1, 4)(rng);
    for (int b = 0; b < boxes; ++b) {
        std::array<int, 3> lo, hi;
        for (size_t a = 0; a < 3; ++a) {
            lo[a] = std::uniform_int_distribution<int>(0, int(dims[a]) - 1)(rng);
            hi[a] = std::min(int(dims[a]), lo[a] + std::uniform_int_distribution<int>(1, 5)(rng));
        }
        const int L = std::uniform_int_distribution<int>(1, levels)(rng);
        for (int z = lo[2]; z < hi[2]; ++z)
            for (int y = lo[1]; y < hi[1]; ++y)
                for (int x = lo[0]; x < hi[0]; ++x) {
                    const openvdb::Coord c(x, y, z);
                    t->setValueOn(c, std::max(L, t->getValue(c)));
                }
    }
    return t;
}

// The targets of `levels` inside `box`, moved so that the box starts at the origin.
Int32Tree::Ptr cut(const Int32Tree& levels, const CellBox& box) {
    auto t = std::make_shared<Int32Tree>(0);
    for (auto it = levels.cbeginValueOn(); it; ++it) {
        const openvdb::Coord c = it.getCoord();
        if (c.x() >= box.lo[0] && c.x() < box.hi[0] && c.y() >= box.lo[1] && c.y() < box.hi[1] && c.z() >= box.lo[2] &&
            c.z() < box.hi[2])
            t->setValueOn(openvdb::Coord(c.x() - int(box.lo[0]), c.y() - int(box.lo[1]), c.z() - int(box.lo[2])), *it);
    }
    return t;
}

// Does every owned box, refined alone with `ghost` cells around it, give the serial hexes?
bool sameAsSerial(const GridSpec& grid, const Int32Tree& levels, const std::vector<CellBox>& boxes, int64_t ghost,
                  const RefineOutput& serial) {
    RefineOptions ro;
    for (const CellBox& owned : boxes) {
        CellBox g;
        for (size_t a = 0; a < 3; ++a) {
            g.lo[a] = std::max<int64_t>(0, owned.lo[a] - ghost);
            g.hi[a] = std::min(grid.dims[a], owned.hi[a] + ghost);
        }
        GridSpec sub;
        sub.dims = {g.hi[0] - g.lo[0], g.hi[1] - g.lo[1], g.hi[2] - g.lo[2]};
        const RefineOutput part = refine(sub, *cut(levels, g), ro);
        if (hexesIn(part.mesh, owned, g.lo, serial.mesh.unitShift) !=
            hexesIn(serial.mesh, owned, {0, 0, 0}, serial.mesh.unitShift))
            return false;
    }
    return true;
}

}  // namespace

// Random targets cut by random planes: with no ghost the boxes differ from the serial
// mesh near the cut (so the comparison can fail); with the whole grid as ghost they
// agree (the cut, shift and key scaling are right). In between it measures: on these
// 60 seeds (2026-12-15) the smallest ghost that gave the serial mesh was 0 base cells for
// 18, 1-4 for 37, 6-8 for 4 and 16 for one: marks travel along sheets across a cut, so a
// fixed ghost is not the answer; ranks must exchange boundary marks every round.
TEST(GhostDepth, BoxesRefinedAloneWithAGhostGiveTheSerialMesh) {
    std::mt19937 rng(9);
    const std::array<int64_t, 3> dims{20, 18, 16};
    GridSpec grid;
    grid.dims = dims;
    const std::vector<int64_t> depths{0, 1, 2, 3, 4, 6, 8, 12, 16, 20};  // 20: the whole grid
    std::vector<int> needed(depths.size() + 1, 0);  // seeds whose smallest working depth is depths[i]
    for (int seed = 0; seed < scaled(60, 3); ++seed) {
        const int levels = 1 + seed % 3;
        const auto t = randomLevels(rng, dims, levels);
        const RefineOutput serial = refine(grid, *t, RefineOptions{});
        // Two boxes, cut by a plane across a random axis.
        const int axis = std::uniform_int_distribution<int>(0, 2)(rng);
        const int64_t at = std::uniform_int_distribution<int64_t>(1, dims[size_t(axis)] - 1)(rng);
        CellBox a, b;
        a.hi = dims;
        b.hi = dims;
        a.hi[size_t(axis)] = at;
        b.lo[size_t(axis)] = at;
        size_t d = 0;
        while (d < depths.size() && !sameAsSerial(grid, *t, {a, b}, depths[d], serial)) ++d;
        ++needed[d];
    }
    for (size_t d = 0; d < depths.size(); ++d)
        std::printf("smallest ghost giving the serial mesh: %2lld base cells for %d seeds\n", (long long)depths[d],
                    needed[d]);
    EXPECT_GT(std::accumulate(needed.begin() + 1, needed.end(), 0), 0) << "no seed needed a ghost: the test cannot fail";
    EXPECT_EQ(needed.back(), 0) << "a box refined with the whole grid as its ghost differs from the serial mesh";
}

// The regions' part of the ghost (core/partition.h): R_L computed from the targets of a
// box only (as a rank clips them to its ghost box) is the whole grid's R_L on every cell
// at least u_L cells of level L in from the box's faces inside the grid, with
// u_{N-1} = 0 and u_L = ceil((u_{L+1} + 3) / 2). On some seeds a cell one cell nearer
// differs, so the bound is the cascade's own, not a loose one. regionsExactDepth, which
// a rank's regions reach beyond its ghost, is the largest u_L in base cells.
TEST(GhostDepth, RegionsFromAClippedBoxAreExactFromTheCascadesDepthIn) {
    std::mt19937 rng(31);
    const int pad = RefineOptions{}.paddingFineLayers;
    int tight = 0;
    for (int seed = 0; seed < scaled(120, 12); ++seed) {
        GridSpec grid;
        for (auto& d : grid.dims) d = std::uniform_int_distribution<int64_t>(12, 24)(rng);
        const int levels = 1 + seed % 5;
        const RefinementTargets all = targetsFromBaseLevels(*randomLevels(rng, grid.dims, levels));
        CellBox box;
        for (size_t a = 0; a < 3; ++a) {
            box.lo[a] = std::uniform_int_distribution<int64_t>(0, grid.dims[a] / 2)(rng);
            box.hi[a] = std::uniform_int_distribution<int64_t>(box.lo[a] + 4, grid.dims[a])(rng);
        }
        RefinementTargets clipped;
        for (int L = 0; L < all.levels(); ++L) clipped.split.push_back(clippedTo(*all.split[size_t(L)], cellBoxAt(box, L)));
        const LevelRegions whole = computeRegions(grid, all, pad), part = computeRegions(grid, clipped, pad);
        const int N = whole.levels;
        int64_t u = 0, baseCells = 0;  // u_L, from L = N - 1 down; the most base cells it takes
        for (int L = N - 1; L >= 0; --L) {
            if (L < N - 1) u = (u + pad + 1) / 2;
            baseCells = std::max(baseCells, (u + (int64_t(1) << L) - 1) / (int64_t(1) << L));
            // Depth of a level-L cell in from the box's faces that cut the grid.
            auto depth = [&](const Coord& c) {
                int64_t d = INT64_MAX;
                for (size_t a = 0; a < 3; ++a) {
                    if (box.lo[a] > 0) d = std::min(d, int64_t(c[int(a)]) - (box.lo[a] << L));
                    if (box.hi[a] < grid.dims[a]) d = std::min(d, (box.hi[a] << L) - 1 - int64_t(c[int(a)]));
                }
                return d;
            };
            const CoordBBox cells = cellBoxAt(box, L);
            openvdb::tree::ValueAccessor<const MaskTree> w(*whole.split[size_t(L)]), p(*part.split[size_t(L)]);
            for (auto it = cells.begin(); it; ++it) {
                const Coord c = *it;
                if (w.isValueOn(c) == p.isValueOn(c)) continue;
                const int64_t d = depth(c);
                ASSERT_LT(d, u) << "seed " << seed << ": level " << L << " of " << N << ", cell " << c << " is "
                                << d << " cells in from the box's faces and differs (the bound is " << u << ")";
                tight += d == u - 1;
            }
        }
        // What a rank's regions reach beyond its ghost (core/refiner.cpp) is this bound.
        ASSERT_EQ(regionsExactDepth(N, pad), baseCells) << "seed " << seed << ": " << N << " levels";
    }
    EXPECT_GT(tight, 0) << "no cell one cell nearer than the bound differed: the bound may be loose";
}
