// Property tests: random target sets (fixed seeds, one to three levels, both parities,
// touching the domain faces) each pass every validator with minimum scaled Jacobian
// >= 0.408, never re-template a previous level's hexes, and equal the reference
// refiner hex for hex on a share of them.
#include <gtest/gtest.h>

#include <algorithm>

#include "core/quality.h"
#include "core/reference_refiner.h"
#include "core/refiner.h"
#include "core/validate.h"
#include "tests/random_targets.h"
#include "tests/test_scale.h"

using namespace hexrefine;
using hexrefine::testing::randomTargets;
using hexrefine::testing::canonical;
using hexrefine::testing::Targets;

namespace {


void runRandom(int levels, int count, int compareEvery) {
    double worst = 1;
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
        // The scaled Jacobians the refiner reports (from each pattern's own frame) are
        // the ones Verdict's definition gives on the mesh's positions, hex by hex.
        ASSERT_EQ(out.scaledJacobian.size(), out.mesh.hexCount());
        for (size_t h = 0; h < out.mesh.hexCount(); ++h) {
            HexPoints p;
            for (int v = 0; v < 8; ++v) p[size_t(v)] = out.mesh.position(out.mesh.hexes[h][size_t(v)]);
            ASSERT_NEAR(out.scaledJacobian[h], scaledJacobian(p), 1e-6) << "hex " << h;
        }
        worst = std::min(worst, v.quality.minSJ);
        if (s % compareEvery == 0) {
            HexMesh ref = refineReference(t.grid, t.level, {});
            ASSERT_TRUE(canonical(ref) == canonical(out.mesh));
        }
    }
    ::testing::Test::RecordProperty("worst_min_sj", std::to_string(worst));
}

}  // namespace

using hexrefine::testing::scaled;

TEST(RandomTargets, OneLevel) { runRandom(1, scaled(1000), 5); }
TEST(RandomTargets, TwoLevels) { runRandom(2, scaled(700), 10); }
TEST(RandomTargets, ThreeLevels) { runRandom(3, scaled(300), 15); }
