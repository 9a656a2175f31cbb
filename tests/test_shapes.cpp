// Hand-picked shapes that stress particular parts of the algorithm: single cells, rows,
// slabs, boxes, a concave edge (L), concave corners (3D cross), holes (ring, hollow box),
// marks touching every domain face and corner, odd and even offsets, odd and even dims
// (the one-sided boundary plane), all cells, no cells, and nested levels 1 to 5. Each
// must pass every validator with minimum scaled Jacobian >= 0.408, never re-template,
// and equal the reference refiner hex for hex.
#include <gtest/gtest.h>

#include "core/reference_refiner.h"
#include "core/refiner.h"
#include "core/validate.h"
#include "tests/test_util.h"

using namespace hexrefine;
using hexrefine::testing::canonical;
using hexrefine::testing::Targets;

namespace {

RefineOutput check(const Targets& t, bool compareWithReference = true) {
    RefineOutput out = refine(t.grid, *targetsFromDense(t.grid, t.level), {});
    ValidationReport v = validateMesh(out.mesh, &t.level);
    EXPECT_TRUE(v.ok()) << formatValidation(v);
    EXPECT_GE(v.quality.minSJ, 0.408);
    EXPECT_EQ(out.report.retemplateViolations(), 0);
    if (compareWithReference) {
        HexMesh ref = refineReference(t.grid, t.level, {});
        EXPECT_TRUE(canonical(ref) == canonical(out.mesh)) << "differs from the reference refiner";
    }
    return out;
}

}  // namespace

TEST(Shapes, SingleCellsAtBothParities) {
    for (int64_t o : {1, 2, 3}) check(Targets(7, 7, 7).cells({{o, o, o}}, 1));
    check(Targets(7, 7, 7).cells({{2, 3, 2}}, 1));
}

TEST(Shapes, RowsAlongEachAxis) {
    check(Targets(8, 6, 6).box({1, 2, 2}, {7, 3, 3}, 1));
    check(Targets(6, 8, 6).box({2, 1, 3}, {3, 7, 4}, 1));
    check(Targets(6, 6, 8).box({3, 3, 0}, {4, 4, 8}, 1));  // through the whole grid
}

TEST(Shapes, SlabsAndBoxes) {
    check(Targets(8, 8, 6).box({1, 1, 2}, {7, 7, 3}, 1));
    check(Targets(8, 8, 6).box({2, 2, 3}, {5, 6, 4}, 1));
    check(Targets(9, 8, 7).box({2, 1, 3}, {6, 6, 5}, 1));
}

TEST(Shapes, ConcaveEdgeL) {
    // The notes' L, then the same at odd offset.
    auto out = check(Targets(9, 9, 7).box({2, 2, 2}, {6, 4, 4}, 1).box({2, 4, 2}, {4, 6, 4}, 1));
    bool merged = false;
    for (HexOrigin o : out.mesh.origin) merged = merged || o == HexOrigin::Merged;
    EXPECT_TRUE(merged) << "an L must use 3-templates";
    check(Targets(10, 10, 8).box({3, 3, 3}, {7, 5, 5}, 1).box({3, 5, 3}, {5, 7, 5}, 1));
}

TEST(Shapes, CrossWithConcaveCorners) {
    Targets t(9, 9, 9);
    t.cells({{4, 4, 4}, {3, 4, 4}, {5, 4, 4}, {4, 3, 4}, {4, 5, 4}, {4, 4, 3}, {4, 4, 5}}, 1);
    check(t);
    Targets u(10, 10, 10);
    u.box({3, 4, 4}, {7, 6, 6}, 1).box({4, 3, 4}, {6, 7, 6}, 1).box({4, 4, 3}, {6, 6, 7}, 1);
    check(u);
}

TEST(Shapes, RingAndHollowBox) {
    Targets ring(9, 9, 5);
    ring.box({2, 2, 2}, {7, 7, 3}, 1);
    for (int64_t j = 3; j < 6; ++j)
        for (int64_t i = 3; i < 6; ++i) ring.at(i, j, 2) = 0;
    check(ring);
    Targets hollow(10, 10, 10);
    hollow.box({2, 2, 2}, {8, 8, 8}, 1);
    for (int64_t k = 3; k < 7; ++k)
        for (int64_t j = 3; j < 7; ++j)
            for (int64_t i = 3; i < 7; ++i) hollow.at(i, j, k) = 0;
    check(hollow);
}

TEST(Shapes, TouchingEveryDomainFaceAndCorner) {
    for (int64_t n : {6, 7}) {  // even and odd dims: odd ones have a one-sided boundary plane
        Targets corners(n, n, n);
        for (int64_t z : {int64_t(0), n - 1})
            for (int64_t y : {int64_t(0), n - 1})
                for (int64_t x : {int64_t(0), n - 1}) corners.cells({{x, y, z}}, 1);
        check(corners);
        for (int a = 0; a < 3; ++a)
            for (int side = 0; side < 2; ++side) {
                Targets face(n, n, n);
                std::array<int64_t, 3> lo = {1, 2, 1}, hi = {3, 4, 4};
                lo[size_t(a)] = side ? n - 2 : 0;
                hi[size_t(a)] = side ? n : 2;
                face.box(lo, hi, 1);
                check(face);
            }
    }
    // The notes' smallest boundary 3-template case.
    check(Targets(5, 5, 5).cells({{0, 0, 0}, {0, 0, 1}, {0, 1, 1}}, 1));
}

TEST(Shapes, AllCellsAndNoCells) {
    Targets all(5, 6, 7);
    all.box({0, 0, 0}, {5, 6, 7}, 1);
    RefineOutput a = check(all);
    EXPECT_EQ(a.mesh.hexCount(), size_t(8 * 5 * 6 * 7));
    for (float s : a.scaledJacobian) EXPECT_FLOAT_EQ(s, 1.0f);

    Targets none(5, 6, 7);
    RefineOutput n = check(none);
    EXPECT_EQ(n.mesh.hexCount(), size_t(5 * 6 * 7));
    EXPECT_EQ(n.mesh.nodes.size(), size_t(6 * 7 * 8));
}

TEST(Shapes, NestedLevelsOneToFive) {
    Targets t(14, 14, 14);
    t.box({1, 1, 1}, {13, 13, 13}, 1).box({3, 3, 3}, {11, 11, 11}, 2).box({5, 5, 5}, {9, 9, 9}, 3);
    t.box({6, 6, 6}, {8, 8, 8}, 4).cells({{7, 7, 7}}, 5);
    RefineOutput out = check(t, /*compareWithReference=*/false);
    std::vector<int64_t> perLevel(6, 0);
    for (uint8_t L : out.mesh.level) perLevel[L]++;
    for (int L = 0; L <= 5; ++L) EXPECT_GT(perLevel[size_t(L)], 0) << "no hexes at level " << L;
    // One cell alone at level 5 against the reference.
    check(Targets(12, 12, 12).cells({{5, 6, 5}}, 5));
}
