// The reference refiner against the figures of the notes' prototype section, which
// an implementation of the same rules must match exactly, and the three rules shown
// to be necessary by switching each off.
#include <gtest/gtest.h>

#include "core/reference_refiner.h"
#include "core/validate.h"
#include "tests/test_util.h"

using namespace hexrefine;
using hexrefine::testing::Targets;

namespace {

struct Outcome {
    size_t hexes = 0;
    double minSJ = 0;
    bool valid = false;
    std::string failure;
};

Outcome run(Targets t, RefineOptions o = {}) {
    Outcome out;
    try {
        HexMesh m = refineReference(t.grid, t.level, o);
        ValidationReport v = validateMesh(m, &t.level);
        out.hexes = m.hexCount();
        out.minSJ = v.quality.minSJ;
        out.valid = v.ok();
        if (!out.valid) out.failure = formatValidation(v);
    } catch (const std::exception& e) {
        out.failure = e.what();
    }
    return out;
}

}  // namespace

TEST(ReferenceFigures, SingleCellBlocksAndL) {
    auto single = run(Targets(6, 6, 6).cells({{2, 2, 2}}, 1));
    EXPECT_TRUE(single.valid) << single.failure;
    EXPECT_EQ(single.hexes, 884u);
    EXPECT_NEAR(single.minSJ, 0.5774, 1e-4);

    auto blockOdd = run(Targets(6, 6, 6).box({1, 1, 1}, {3, 3, 3}, 1));
    EXPECT_TRUE(blockOdd.valid) << blockOdd.failure;
    EXPECT_EQ(blockOdd.hexes, 1106u);
    EXPECT_NEAR(blockOdd.minSJ, 0.5774, 1e-4);

    auto blockEven = run(Targets(6, 6, 6).box({2, 2, 2}, {4, 4, 4}, 1));
    EXPECT_TRUE(blockEven.valid) << blockEven.failure;
    EXPECT_EQ(blockEven.hexes, 1176u);
    EXPECT_NEAR(blockEven.minSJ, 0.5774, 1e-4);

    // A 4x4x2 block from cell 2 minus a 2x2x2 corner, in a 9x9x7 grid.
    auto L = run(Targets(9, 9, 7).box({2, 2, 2}, {6, 4, 4}, 1).box({2, 4, 2}, {4, 6, 4}, 1));
    EXPECT_TRUE(L.valid) << L.failure;
    EXPECT_EQ(L.hexes, 2403u);
    EXPECT_NEAR(L.minSJ, 0.4082, 1e-4);
}

TEST(ReferenceFigures, MultiLevel) {
    struct Case {
        Targets t;
        size_t hexes;
        double sj;
    };
    std::vector<Case> cases = {
        {Targets(12, 12, 12).cells({{5, 5, 5}}, 2), 7336, 0.5774},
        {Targets(12, 12, 12).cells({{5, 5, 5}}, 3), 18264, 0.5774},
        {Targets(12, 12, 12).cells({{5, 5, 5}}, 4), 41560, 0.5774},
        {Targets(12, 12, 12).box({5, 5, 5}, {7, 7, 7}, 2), 11152, 0.5774},
        {Targets(12, 12, 12).box({5, 5, 5}, {7, 7, 7}, 3), 31632, 0.5774},
        {Targets(12, 12, 12).cells({{6, 6, 6}, {5, 6, 6}, {6, 6, 5}}, 2), 9888, 0.4082},
        {Targets(12, 12, 12).cells({{6, 6, 6}, {5, 6, 6}, {6, 6, 5}}, 3), 24496, 0.4082},
    };
    for (auto& c : cases) {
        auto o = run(c.t);
        EXPECT_TRUE(o.valid) << o.failure;
        EXPECT_EQ(o.hexes, c.hexes);
        EXPECT_NEAR(o.minSJ, c.sj, 1e-4);
    }
}

TEST(ReferenceRules, SheetsFoundTopologicallyHandleTheSmallestBreakingCase) {
    // The notes' smallest case that breaks a geometric reading of the plane, at both
    // parities.
    auto even = run(Targets(6, 6, 6).cells({{2, 1, 2}, {2, 2, 1}, {2, 2, 2}}, 1));
    EXPECT_TRUE(even.valid) << even.failure;
    EXPECT_GE(even.minSJ, 0.408);
    auto odd = run(Targets(6, 6, 6).cells({{3, 2, 3}, {3, 3, 2}, {3, 3, 3}}, 1));
    EXPECT_TRUE(odd.valid) << odd.failure;
    EXPECT_GE(odd.minSJ, 0.408);
}

TEST(ReferenceRules, EachRuleIsNeeded) {
    Targets one = Targets(6, 6, 6).cells({{2, 2, 2}}, 1);
    RefineOptions noInherit;
    noInherit.inheritTags = false;
    EXPECT_NEAR(run(one, noInherit).minSJ, 0.3234, 1e-4);  // notes: 0.323
    RefineOptions noProp;
    noProp.propagation = false;
    EXPECT_NEAR(run(one, noProp).minSJ, 0.1510, 1e-4);  // notes: 0.151

    // Rule 3 at the boundary: without it the merge pulls nodes off the boundary.
    Targets corner = Targets(5, 5, 5).cells({{0, 0, 0}, {0, 0, 1}, {0, 1, 1}}, 1);
    EXPECT_TRUE(run(corner).valid);
    RefineOptions noBoundary;
    noBoundary.boundaryThreeTemplateRule = false;
    EXPECT_FALSE(run(corner, noBoundary).valid);
}

TEST(ReferenceRules, PaddingPreventsRetemplating) {
    Targets t = Targets(12, 12, 12).cells({{5, 5, 5}}, 2);
    RefineReport rep;
    HexMesh m = refineReference(t.grid, t.level, {}, &rep);
    EXPECT_EQ(rep.retemplateViolations(), 0);
    RefineOptions thin;
    thin.paddingFineLayers = 1;
    RefineReport thinRep;
    try {
        refineReference(t.grid, t.level, thin, &thinRep);
    } catch (const std::exception&) {
    }
    EXPECT_GT(thinRep.retemplateViolations(), 0);
}
