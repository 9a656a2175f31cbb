// Decomposition into rank boxes (dist/decomposition): random grids, rank counts and
// weights with fixed seeds, checked for exact tiling, block alignment, balance and
// determinism; the weights from targets against a brute-force count.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <random>

#include "core/errors.h"
#include "dist/decomposition.h"
#include "tests/test_scale.h"

using namespace hexrefine;
using namespace hexrefine::dist;
using hexrefine::testing::scaled;

namespace {

// Every base cell in exactly one box, every face on a block boundary or the grid's face.
void expectTiling(const std::array<int64_t, 3>& dims, const std::vector<CellBox>& boxes, const std::string& what) {
    int64_t cells = 0;
    for (const CellBox& b : boxes) {
        cells += b.cells();
        if (b.empty()) {
            EXPECT_TRUE(b == CellBox{}) << what << ": an empty box is the zero box";
            continue;
        }
        for (size_t a = 0; a < 3; ++a) {
            EXPECT_GE(b.lo[a], 0) << what;
            EXPECT_LE(b.hi[a], dims[a]) << what;
            EXPECT_EQ(b.lo[a] % kBoxAlignment, 0) << what << ": box starts inside a block along " << "xyz"[a];
            EXPECT_TRUE(b.hi[a] % kBoxAlignment == 0 || b.hi[a] == dims[a]) << what << ": box ends inside a block";
        }
    }
    EXPECT_EQ(cells, dims[0] * dims[1] * dims[2]) << what << ": the boxes' cells do not add up to the grid's";
    for (size_t i = 0; i < boxes.size(); ++i)
        for (size_t j = i + 1; j < boxes.size(); ++j) {
            int64_t overlap = 1;
            for (size_t a = 0; a < 3; ++a)
                overlap *= std::max<int64_t>(0, std::min(boxes[i].hi[a], boxes[j].hi[a]) -
                                                    std::max(boxes[i].lo[a], boxes[j].lo[a]));
            EXPECT_EQ(overlap, 0) << what << ": boxes " << i << " and " << j << " overlap";
        }
}

std::vector<BlockWeight> randomWeights(std::mt19937& rng, const std::array<int64_t, 3>& dims, int count, int64_t most) {
    const auto nb = blockDims(dims);
    std::vector<BlockWeight> w;
    for (int i = 0; i < count; ++i) {
        BlockWeight e;
        for (size_t a = 0; a < 3; ++a) e.block[a] = std::uniform_int_distribution<int64_t>(0, nb[a] - 1)(rng);
        e.extra = std::uniform_int_distribution<int64_t>(1, most)(rng);
        w.push_back(e);
    }
    return w;
}

}  // namespace

TEST(Decomposition, RandomGridsAreTiledExactlyOnBlockBoundaries) {
    std::mt19937 rng(20261215);
    for (int round = 0; round < scaled(300); ++round) {
        std::array<int64_t, 3> dims;
        for (auto& d : dims) d = std::uniform_int_distribution<int64_t>(1, 90)(rng);
        const int P = std::uniform_int_distribution<int>(1, 40)(rng);
        const auto w = randomWeights(rng, dims, std::uniform_int_distribution<int>(0, 50)(rng), 100000);
        const auto boxes = balancedDecomposition(dims, w, P);
        ASSERT_EQ(boxes.size(), size_t(P));
        expectTiling(dims, boxes, "balanced, round " + std::to_string(round));
        int64_t total = dims[0] * dims[1] * dims[2], sum = 0;
        for (const auto& e : w) total += e.extra;
        for (const CellBox& b : boxes) sum += boxWeight(b, w);
        EXPECT_EQ(sum, total) << "every block's weight is in one box";
        const std::array<int, 3> parts{std::uniform_int_distribution<int>(1, 5)(rng),
                                       std::uniform_int_distribution<int>(1, 5)(rng),
                                       std::uniform_int_distribution<int>(1, 5)(rng)};
        const auto regular = regularDecomposition(dims, parts);
        ASSERT_EQ(regular.size(), size_t(parts[0] * parts[1] * parts[2]));
        expectTiling(dims, regular, "regular, round " + std::to_string(round));
    }
}

// Work, not volume: refinement in one octant of a large grid. The regular split leaves
// one rank nearly all of it; the balanced one keeps every rank within 15% of the mean
// (a cut moves by whole blocks: here a slab of them is 1/16 of the refined work).
TEST(Decomposition, BalancedByWorkNotVolume) {
    const std::array<int64_t, 3> dims{256, 256, 256};
    std::vector<BlockWeight> w;
    for (int64_t z = 0; z < 16; ++z)  // 16^3 blocks of the 32^3, in one corner, refined unevenly
        for (int64_t y = 0; y < 16; ++y)
            for (int64_t x = 0; x < 16; ++x) w.push_back({{x, y, z}, 14 * 512 * (1 + (x + y + z) % 3) * 20});
    int64_t total = 256 * 256 * 256;
    for (const auto& e : w) total += e.extra;
    for (int P : {2, 3, 4, 8}) {
        const auto boxes = balancedDecomposition(dims, w, P);
        const double mean = double(total) / P;
        for (const CellBox& b : boxes) EXPECT_LT(double(boxWeight(b, w)), 1.15 * mean) << "P = " << P;
    }
    const auto regular = regularDecomposition(dims, {2, 2, 2});
    int64_t most = 0;
    for (const CellBox& b : regular) most = std::max(most, boxWeight(b, w));
    EXPECT_GT(double(most), 0.9 * double(total)) << "the corner box holds nearly all the work";
}

TEST(Decomposition, UniformWorkIsSplitEvenly) {
    for (int P : {2, 4, 8, 16}) {
        const auto boxes = balancedDecomposition({128, 64, 32}, {}, P);
        for (const CellBox& b : boxes) EXPECT_EQ(b.cells(), 128 * 64 * 32 / P) << "P = " << P;
    }
}

// More ranks than blocks (or than blocks along an axis): the rest own empty boxes.
TEST(Decomposition, MoreRanksThanBlocksGiveEmptyBoxes) {
    const auto one = balancedDecomposition({8, 8, 8}, {}, 5);
    ASSERT_EQ(one.size(), 5u);
    EXPECT_EQ(one[0].cells(), 512);
    for (size_t r = 1; r < 5; ++r) EXPECT_TRUE(one[r].empty());
    const auto thin = balancedDecomposition({5, 3, 200}, {}, 64);  // 1 x 1 x 25 blocks
    expectTiling({5, 3, 200}, thin, "thin");
    int nonEmpty = 0;
    for (const CellBox& b : thin) nonEmpty += !b.empty();
    EXPECT_EQ(nonEmpty, 25);
    const auto regular = regularDecomposition({16, 16, 16}, {3, 1, 1});  // 2 blocks in 3 parts
    expectTiling({16, 16, 16}, regular, "regular 3 of 2");
    EXPECT_EQ(std::count_if(regular.begin(), regular.end(), [](const CellBox& b) { return b.empty(); }), 1);
}

// The same boxes for the same work, in whatever order and grouping the entries come.
TEST(Decomposition, BoxesDependOnTheWeightsNotTheirOrder) {
    std::mt19937 rng(7);
    for (int round = 0; round < scaled(50); ++round) {
        const std::array<int64_t, 3> dims{std::uniform_int_distribution<int64_t>(8, 120)(rng),
                                          std::uniform_int_distribution<int64_t>(8, 120)(rng),
                                          std::uniform_int_distribution<int64_t>(8, 120)(rng)};
        auto w = randomWeights(rng, dims, 40, 50000);
        const int P = std::uniform_int_distribution<int>(2, 20)(rng);
        const auto a = balancedDecomposition(dims, w, P);
        std::shuffle(w.begin(), w.end(), rng);
        std::vector<BlockWeight> halves;
        for (const auto& e : w) {  // each entry as two halves
            halves.push_back({e.block, e.extra / 2});
            halves.push_back({e.block, e.extra - e.extra / 2});
        }
        EXPECT_EQ(a, balancedDecomposition(dims, halves, P)) << "round " << round;
    }
}

TEST(Decomposition, WeightsFromTargetsCountEverySplitCell) {
    std::mt19937 rng(11);
    for (int round = 0; round < scaled(20); ++round) {
        Int32Tree levels(0);
        const int cells = std::uniform_int_distribution<int>(1, 300)(rng);
        for (int i = 0; i < cells; ++i)
            levels.setValueOn(openvdb::Coord(std::uniform_int_distribution<int>(0, 63)(rng),
                                             std::uniform_int_distribution<int>(0, 63)(rng),
                                             std::uniform_int_distribution<int>(0, 63)(rng)),
                              std::uniform_int_distribution<int>(1, 3)(rng));
        const RefinementTargets t = targetsFromBaseLevels(levels);
        std::map<std::array<int64_t, 3>, int64_t> brute;
        for (int L = 0; L < t.levels(); ++L)
            for (auto it = t.split[size_t(L)]->cbeginValueOn(); it; ++it) {
                const openvdb::Coord c = it.getCoord();
                brute[{(c.x() >> L) / 8, (c.y() >> L) / 8, (c.z() >> L) / 8}] += 14;
            }
        const auto w = blockWeights(t);
        ASSERT_EQ(w.size(), brute.size());
        for (const auto& e : w) EXPECT_EQ(e.extra, brute[e.block]);
        for (size_t i = 1; i < w.size(); ++i)  // block order: z, then y, then x
            EXPECT_LT(std::make_tuple(w[i - 1].block[2], w[i - 1].block[1], w[i - 1].block[0]),
                      std::make_tuple(w[i].block[2], w[i].block[1], w[i].block[0]));
    }
}

TEST(Decomposition, BadCountsAreRefused) {
    EXPECT_THROW(regularDecomposition({8, 8, 8}, {0, 1, 1}), InputError);
    EXPECT_THROW(balancedDecomposition({8, 8, 8}, {}, 0), InputError);
    EXPECT_THROW(balancedDecomposition({0, 8, 8}, {}, 2), InputError);
    EXPECT_THROW(balancedDecomposition({8, 8, 8}, {{{1, 0, 0}, 5}}, 2), InternalError);
}
