// The sparse-tree stages: regions against a naive implementation, and memory that
// follows the refined region rather than the bounding box.
#include <gtest/gtest.h>

#include "core/marking.h"
#include "core/reference_refiner.h"
#include "core/refiner.h"
#include "core/regions.h"
#include "tests/random_targets.h"
#include "tests/test_scale.h"

using namespace hexrefine;
using hexrefine::testing::randomTargets;
using hexrefine::testing::Targets;

namespace {

std::vector<Key> cellsOf(const MaskTree& t) {
    std::vector<Key> out;
    for (auto it = t.cbeginValueOn(); it; ++it) {
        if (it.isTileValue()) {
            CoordBBox b;
            it.getBoundingBox(b);
            for (auto c = b.begin(); c; ++c) out.push_back({(*c).x(), (*c).y(), (*c).z()});
        } else {
            const Coord c = it.getCoord();
            out.push_back({c.x(), c.y(), c.z()});
        }
    }
    std::sort(out.begin(), out.end());
    return out;
}

struct MarkMemory {
    int64_t bytes = 0, activeCells = 0, activeNodes = 0;
};

MarkMemory markAll(const GridSpec& grid, const Int32Tree& targets) {
    MarkMemory m;
    LevelRegions regions = computeRegions(grid, targetsFromBaseLevels(targets), 3);
    for (int L = 0; L < regions.levels; ++L) {
        LevelDomain dom;
        for (int a = 0; a < 3; ++a) dom.cells[size_t(a)] = grid.dims[size_t(a)] << L;
        dom.parentSplit = L > 0 ? regions.split[size_t(L - 1)].get() : nullptr;
        LevelMarks marks = markLevel(dom, *regions.split[size_t(L)], RefineOptions{});
        m.bytes += int64_t(regions.split[size_t(L)]->memUsage());
        m.activeCells += int64_t(regions.split[size_t(L)]->activeVoxelCount());
        for (const auto& r : marks.region) m.bytes += int64_t(r->memUsage());
        for (const auto& n : marks.nodes) {
            m.bytes += int64_t(n->memUsage());
            m.activeNodes += int64_t(n->activeVoxelCount());
        }
    }
    return m;
}

}  // namespace

TEST(Regions, SparseTreePaddingEqualsTheNaiveRule) {
    for (int pad : {1, 2, 3})
        for (int s = 0; s < hexrefine::testing::scaled(120, 6); ++s) {
            Targets t = randomTargets(uint64_t(s) + 7000, 1 + s % 3);
            const auto naive = referenceRegions(t.grid, t.level, pad);
            const LevelRegions fast = computeRegions(t.grid, targetsFromBaseLevels(*targetsFromDense(t.grid, t.level)), pad);
            ASSERT_EQ(int(naive.size()), fast.levels);
            for (int L = 0; L < fast.levels; ++L)
                ASSERT_EQ(cellsOf(*fast.split[size_t(L)]), naive[size_t(L)]) << "seed " << s << " level " << L;
        }
}

TEST(Marks, MemoryFollowsTheRefinedRegionNotTheBoundingBox) {
    // The same small refined region in a 100^3 and in a 100,000^3 base grid.
    GridSpec small, huge;
    small.dims = {100, 100, 100};
    huge.dims = {100000, 100000, 100000};
    auto region = [](int at) {
        auto t = std::make_shared<Int32Tree>(0);
        t->fill(CoordBBox(Coord(at), Coord(at + 5)), 1, true);
        t->fill(CoordBBox(Coord(at + 2), Coord(at + 3)), 2, true);
        return t;
    };
    const MarkMemory a = markAll(small, *region(47));
    const MarkMemory b = markAll(huge, *region(49997));
    EXPECT_EQ(a.activeCells, b.activeCells);
    EXPECT_EQ(a.activeNodes, b.activeNodes);
    EXPECT_GT(a.activeNodes, 1000);
    // 10^9 times the cells, about the same bytes (tree nodes only where marks are).
    EXPECT_LT(double(b.bytes), 1.5 * double(a.bytes)) << a.bytes << " vs " << b.bytes;
    EXPECT_LT(b.bytes, int64_t(64) << 20);
}
