// The validators: known values, and every check made to fail on a broken mesh (a check
// that cannot fail proves nothing).
#include <gtest/gtest.h>

#include <cmath>

#include "core/hex_topology.h"
#include "core/quality.h"
#include "core/refiner.h"
#include "core/validate.h"
#include "tests/test_util.h"

using namespace hexrefine;
using hexrefine::testing::Targets;

namespace {

HexPoints parallelepiped(Point3 a, Point3 b, Point3 c) {
    HexPoints p;
    for (int i = 0; i < 8; ++i)
        for (int k = 0; k < 3; ++k)
            p[i][k] = kCorner[i][0] * a[k] + kCorner[i][1] * b[k] + kCorner[i][2] * c[k];
    return p;
}

struct Fixture {
    Targets t = Targets(6, 6, 6).box({2, 2, 2}, {4, 3, 4}, 1);
    RefineOutput out = refine(t.grid, *targetsFromDense(t.grid, t.level), {});
};

}  // namespace

TEST(Quality, ScaledJacobianAsVerdictDefinesIt) {
    EXPECT_DOUBLE_EQ(scaledJacobian(parallelepiped({1, 0, 0}, {0, 1, 0}, {0, 0, 1})), 1.0);
    for (double s : {0.5, 1.0, 2.0})
        EXPECT_NEAR(scaledJacobian(parallelepiped({1, 0, 0}, {s, 1, 0}, {0, 0, 1})), 1 / std::sqrt(1 + s * s), 1e-12);
    // Scale and translation do not change it.
    HexPoints p = parallelepiped({2, 0, 0}, {1, 2, 0}, {0, 0, 2});
    for (auto& q : p) q = {q[0] + 5, q[1] - 3, q[2] + 1};
    EXPECT_NEAR(scaledJacobian(p), 1 / std::sqrt(1.25), 1e-12);
    // An inverted hex (mirror image) is negative.
    HexPoints m = parallelepiped({1, 0, 0}, {0, 1, 0}, {0, 0, -1});
    EXPECT_LT(scaledJacobian(m), 0);
    EXPECT_LT(minCornerJacobian(m), 0);
    // One corner pulled inward: the worst corner decides, below the centre's value.
    HexPoints k = parallelepiped({1, 0, 0}, {0, 1, 0}, {0, 0, 1});
    k[6] = {0.6, 0.6, 0.6};
    EXPECT_LT(scaledJacobian(k), 0.9);
}

TEST(Quality, VolumeOfTrilinearHexes) {
    EXPECT_NEAR(hexVolume(parallelepiped({2, 0, 0}, {1, 3, 0}, {0, 0, 0.5})), 3.0, 1e-12);
    // A unit cube with one top corner raised by h: volume 1 + h/4 (trilinear).
    HexPoints p = parallelepiped({1, 0, 0}, {0, 1, 0}, {0, 0, 1});
    p[6][2] = 1.5;
    EXPECT_NEAR(hexVolume(p), 1.125, 1e-12);
}

TEST(Validate, AcceptsAGoodMesh) {
    Fixture f;
    ValidationReport v = validateMesh(f.out.mesh, &f.t.level);
    EXPECT_TRUE(v.ok()) << formatValidation(v);
}

TEST(Validate, DetectsAnInvertedHex) {
    Fixture f;
    auto& h = f.out.mesh.hexes[f.out.mesh.hexes.size() / 2];
    std::array<uint32_t, 8> flipped;
    // Mirror the hex: swap bottom and top loops.
    for (int i = 0; i < 4; ++i) flipped[i] = h[i + 4], flipped[i + 4] = h[i];
    h = flipped;
    ValidationReport v = validateMesh(f.out.mesh, &f.t.level);
    EXPECT_GT(v.invertedHexes, 0);
    EXPECT_GT(v.misorientedFaces, 0);
    EXPECT_FALSE(v.ok());
}

TEST(Validate, DetectsAHole) {
    Fixture f;
    f.out.mesh.hexes.erase(f.out.mesh.hexes.begin() + long(f.out.mesh.hexes.size() / 2));
    f.out.mesh.level.pop_back();
    f.out.mesh.origin.pop_back();
    ValidationReport v = validateMesh(f.out.mesh, &f.t.level);
    EXPECT_GT(v.unmatchedInteriorFaces, 0);
    EXPECT_FALSE(v.volumeMatches());
    EXPECT_FALSE(v.ok());
}

TEST(Validate, DetectsAHangingNodeSplit) {
    // Replace one node of one hex by a duplicate at the same place: the faces around it
    // no longer match their neighbours', as with a split on one side only.
    Fixture f;
    auto& m = f.out.mesh;
    const uint32_t n = m.hexes[m.hexes.size() / 3][6];
    m.nodes.push_back(m.nodes[n]);
    m.hexes[m.hexes.size() / 3][6] = uint32_t(m.nodes.size() - 1);
    ValidationReport v = validateMesh(m, &f.t.level);
    EXPECT_GT(v.duplicateNodes, 0);
    EXPECT_GT(v.unmatchedInteriorFaces, 0);
    EXPECT_FALSE(v.ok());
}

TEST(Validate, DetectsOverSharedFaces) {
    Fixture f;
    auto& m = f.out.mesh;
    m.hexes.push_back(m.hexes[10]);
    m.level.push_back(m.level[10]);
    m.origin.push_back(m.origin[10]);
    ValidationReport v = validateMesh(m, &f.t.level);
    EXPECT_GT(v.overSharedFaces, 0);
    EXPECT_FALSE(v.ok());
}

TEST(Validate, DetectsMissingCoverage) {
    Fixture f;
    std::vector<uint8_t> deeper = f.t.level;
    deeper[size_t(1 + 6 * (1 + 6 * 1))] = 1;  // a cell the mesh did not refine
    ValidationReport v = validateMesh(f.out.mesh, &deeper);
    EXPECT_GT(v.coverageViolations, 0);
    EXPECT_FALSE(v.ok());
    std::vector<uint8_t> level2 = f.t.level;
    for (auto& l : level2) l = l ? 2 : 0;  // asked for level 2, got level 1
    EXPECT_GT(validateMesh(f.out.mesh, &level2).coverageViolations, 0);
}

TEST(Validate, DetectsAMovedBoundary) {
    // A boundary node pulled outward: volume changes, faces stay matched.
    Fixture f;
    auto& m = f.out.mesh;
    for (Key& k : m.nodes)
        if (k.x == 0 && k.y > 0 && k.z > 0 && k.y < (6 << m.unitShift) && k.z < (6 << m.unitShift)) {
            k.x -= int64_t(1) << (m.unitShift - 2);
            break;
        }
    ValidationReport v = validateMesh(m, &f.t.level);
    EXPECT_FALSE(v.volumeMatches());
    EXPECT_GT(v.unmatchedInteriorFaces, 0);  // its faces left the domain box
}
