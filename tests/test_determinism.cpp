// The mesh is identical whatever the number of threads: same nodes in the same order,
// same hexes, same fields. (Byte-identical files through the CLI: test_cli.)
#include <gtest/gtest.h>

#include <cmath>

#include "core/refiner.h"
#include "tests/test_util.h"
#include "tests/test_scale.h"

using namespace hexrefine;
using hexrefine::testing::Targets;

namespace {

Targets ballAndShell(int n) {
    Targets t(n, n + 3, n - 2);  // not a cube: axes must not be confused
    const double c = n / 2.0;
    for (int64_t k = 0; k < n - 2; ++k)
        for (int64_t j = 0; j < n + 3; ++j)
            for (int64_t i = 0; i < n; ++i) {
                const double r = std::sqrt((i + .5 - c) * (i + .5 - c) + (j + .5 - c) * (j + .5 - c) +
                                           (k + .5 - c) * (k + .5 - c));
                if (std::abs(r - 0.25 * n) < 1.0) t.at(i, j, k) = 3;
                else if (r < 0.4 * n) t.at(i, j, k) = 1;
                else if (std::abs(i - 3) + std::abs(j - 4) < 3) t.at(i, j, k) = 2;  // a column through the grid
            }
    return t;
}

}  // namespace

// 1 thread against 2, 3, 4 and 8 (more threads than cores: other splits of the work).
TEST(Determinism, AnyThreadCountGivesTheSameMesh) {
    Targets t = ballAndShell(hexrefine::testing::kReducedTests ? 16 : 30);
    auto targets = targetsFromDense(t.grid, t.level);
    RefineOptions one;
    one.threads = 1;
    RefineOutput a = refine(t.grid, *targets, one);
    ASSERT_GT(a.mesh.hexCount(), hexrefine::testing::kReducedTests ? 10000u : 100000u);
    for (int threads : {2, 3, 4, 8}) {
        SCOPED_TRACE(std::to_string(threads) + " threads");
        RefineOptions o;
        o.threads = threads;
        RefineOutput b = refine(t.grid, *targets, o);
        EXPECT_TRUE(a.mesh.nodes == b.mesh.nodes);
        EXPECT_TRUE(a.mesh.hexes == b.mesh.hexes);
        EXPECT_TRUE(a.mesh.level == b.mesh.level);
        EXPECT_TRUE(a.mesh.origin == b.mesh.origin);
        EXPECT_TRUE(a.scaledJacobian == b.scaledJacobian);
    }
    // And the same again: nothing depends on the pattern table's fill order.
    RefineOptions two;
    two.threads = 2;
    RefineOutput c = refine(t.grid, *targets, two);
    EXPECT_TRUE(c.mesh.hexes == a.mesh.hexes);
}
