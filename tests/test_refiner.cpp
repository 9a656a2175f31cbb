// The production refiner against the reference, hex for hex, and against the validators.
#include <gtest/gtest.h>

#include <algorithm>

#include "core/errors.h"
#include "core/reference_refiner.h"
#include "core/refiner.h"
#include "core/validate.h"
#include "tests/test_util.h"

using namespace hexrefine;
using hexrefine::testing::canonical;
using hexrefine::testing::Targets;

namespace {


}  // namespace

TEST(Refiner, MatchesReferenceOnNotesFigures) {
    std::vector<Targets> cases = {
        Targets(6, 6, 6).cells({{2, 2, 2}}, 1),
        Targets(6, 6, 6).box({1, 1, 1}, {3, 3, 3}, 1),
        Targets(9, 9, 7).box({2, 2, 2}, {6, 4, 4}, 1).box({2, 4, 2}, {4, 6, 4}, 1),
        Targets(12, 12, 12).cells({{5, 5, 5}}, 2),
        Targets(12, 12, 12).cells({{6, 6, 6}, {5, 6, 6}, {6, 6, 5}}, 3),
        Targets(5, 5, 5).cells({{0, 0, 0}, {0, 0, 1}, {0, 1, 1}}, 1),
    };
    for (auto& t : cases) {
        HexMesh ref = refineReference(t.grid, t.level, {});
        RefineOutput fast = refine(t.grid, *targetsFromDense(t.grid, t.level), {});
        EXPECT_EQ(fast.mesh.hexCount(), ref.hexCount());
        EXPECT_EQ(fast.mesh.nodes.size(), ref.nodes.size());
        EXPECT_TRUE(canonical(fast.mesh) == canonical(ref));
        ValidationReport v = validateMesh(fast.mesh, &t.level);
        EXPECT_TRUE(v.ok()) << formatValidation(v);
    }
}

TEST(Refiner, ThinPaddingIsCaughtAsRetemplating) {
    // With one fine layer of padding, level 2's transitions reach level 1's: the
    // refiner must say so (a count of marks on the previous level's hexes, or a cell
    // that could not be split), never return a mesh that hides it.
    Targets t = Targets(12, 12, 12).cells({{5, 5, 5}}, 2);
    RefineOptions thin;
    thin.paddingFineLayers = 1;
    bool caught = false;
    try {
        RefineOutput out = refine(t.grid, *targetsFromDense(t.grid, t.level), thin);
        caught = out.report.retemplateViolations() > 0;
    } catch (const InternalError&) {
        caught = true;
    }
    EXPECT_TRUE(caught);
    RefineOutput ok = refine(t.grid, *targetsFromDense(t.grid, t.level), {});
    EXPECT_EQ(ok.report.retemplateViolations(), 0);
}
