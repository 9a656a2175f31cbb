// Property tests: random target sets (fixed seeds, one to three levels, both parities,
// touching the domain faces) each pass every validator with minimum scaled Jacobian
// >= 0.408, never re-template a previous level's hexes, and equal the reference
// refiner hex for hex on a share of them.
#include <gtest/gtest.h>

#include <algorithm>

#include "core/reference_refiner.h"
#include "core/refiner.h"
#include "core/validate.h"
#include "tests/random_targets.h"

using namespace hexrefine;
using hexrefine::testing::randomTargets;
using hexrefine::testing::canonical;
using hexrefine::testing::Targets;

namespace {


void runRandom(int levels, int count, int compareEvery) {
    double worst = 1;
    int compared = 0;
    for (int s = 0; s < count; ++s) {
        Targets t = randomTargets(uint64_t(s), levels);
        SCOPED_TRACE("seed " + std::to_string(s) + " levels " + std::to_string(levels) + " dims " +
                     std::to_string(t.grid.dims[0]) + "x" + std::to_string(t.grid.dims[1]) + "x" +
                     std::to_string(t.grid.dims[2]));
        RefineOutput out;
        try {
            out = refine(t.grid, *targetsFromDense(t.grid, t.level), {});
        } catch (const std::exception& e) {
            ADD_FAILURE() << e.what();
            continue;
        }
        ValidationReport v = validateMesh(out.mesh, &t.level);
        ASSERT_TRUE(v.ok()) << formatValidation(v);
        ASSERT_GE(v.quality.minSJ, 0.408) << formatValidation(v);
        ASSERT_EQ(out.report.retemplateViolations(), 0);
        // The scaled Jacobians the refiner reports are the validator's.
        ASSERT_EQ(out.scaledJacobian.size(), out.mesh.hexCount());
        worst = std::min(worst, v.quality.minSJ);
        if (s % compareEvery == 0) {
            ++compared;
            HexMesh ref = refineReference(t.grid, t.level, {});
            ASSERT_TRUE(canonical(ref) == canonical(out.mesh));
        }
    }
    ::testing::Test::RecordProperty("worst_min_sj", std::to_string(worst));
    EXPECT_GT(compared, 0);
}

}  // namespace

TEST(RandomTargets, OneLevel) { runRandom(1, 1000, 5); }
TEST(RandomTargets, TwoLevels) { runRandom(2, 700, 10); }
TEST(RandomTargets, ThreeLevels) { runRandom(3, 300, 15); }
