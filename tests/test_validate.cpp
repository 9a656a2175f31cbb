// The validators: known values, and every check made to fail on a broken mesh (a check
// that cannot fail proves nothing).
#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <cstring>
#include <functional>
#include <map>
#include <random>

#include "core/hex_topology.h"
#include "core/quality.h"
#include "core/refiner.h"
#include "core/units.h"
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

namespace {

// A mesh of axis-aligned boxes (in units of 2^unitShift per base cell), nodes shared by key.
struct BoxMesh {
    HexMesh m;
    std::map<Key, uint32_t> ids;
    explicit BoxMesh(std::array<int64_t, 3> dims, int shift = kSubBits + 1) {
        m.grid.dims = dims;
        m.unitShift = shift;
    }
    uint32_t node(const Key& k) {
        auto [it, fresh] = ids.emplace(k, uint32_t(m.nodes.size()));
        if (fresh) m.nodes.push_back(k);
        return it->second;
    }
    // The box [lo, lo + size] at `level`, as `origin` made it.
    BoxMesh& box(Key lo, std::array<int64_t, 3> size, int level, HexOrigin origin) {
        std::array<uint32_t, 8> c;
        for (int i = 0; i < 8; ++i)
            c[i] = node({lo.x + kCorner[i][0] * size[0], lo.y + kCorner[i][1] * size[1], lo.z + kCorner[i][2] * size[2]});
        m.hexes.push_back(c);
        m.level.push_back(uint8_t(level));
        m.origin.push_back(origin);
        return *this;
    }
    // Base cell (i,j,k) split 1-to-8 into uniform level-1 children.
    BoxMesh& split(int64_t i, int64_t j, int64_t k) {
        const int64_t h = int64_t(1) << (m.unitShift - 1);
        for (int c = 0; c < 8; ++c)
            box({(2 * i + kCorner[c][0]) * h, (2 * j + kCorner[c][1]) * h, (2 * k + kCorner[c][2]) * h}, {h, h, h}, 1,
                HexOrigin::Uniform);
        return *this;
    }
    BoxMesh& whole(int64_t i, int64_t j, int64_t k) {
        const int64_t F = int64_t(1) << m.unitShift;
        return box({i * F, j * F, k * F}, {F, F, F}, 0, HexOrigin::Base);
    }
};

ValidateOptions noBox() {
    ValidateOptions o;
    o.boxDomain = false;
    return o;
}

}  // namespace

TEST(Quality, ExactVolumeAndJacobiansAgreeWithTheFloatingPointOnes) {
    std::mt19937_64 rng(7);
    std::uniform_int_distribution<int64_t> jitter(-300, 300);
    const int64_t F = 1 << 12;
    for (int trial = 0; trial < 2000; ++trial) {
        HexKeys k;
        HexPoints p;
        for (int i = 0; i < 8; ++i) {
            k[i] = {kCorner[i][0] * F + jitter(rng), kCorner[i][1] * F + jitter(rng), kCorner[i][2] * F + jitter(rng)};
            if (trial % 3 == 0) k[i] = {k[i].x * 2 - k[i].y, k[i].y + k[i].z, k[i].z * 3};  // sheared, stretched
        }
        const Key o = k[0];
        for (int i = 0; i < 8; ++i) {
            k[i] = k[i] - o;
            p[i] = {double(k[i].x), double(k[i].y), double(k[i].z)};
        }
        EXPECT_NEAR(double(hexVolume12(k)) / 12, hexVolume(p), 1e-9 * hexVolume(p)) << trial;
        EXPECT_EQ(cornerJacobiansPositive(k), minCornerJacobian(p) > 0) << trial;
    }
    // A box, and the same box with one top corner raised by h: 1 + h/4 as hexVolume has it.
    HexKeys c;
    for (int i = 0; i < 8; ++i) c[i] = {kCorner[i][0] * 4, kCorner[i][1] * 4, kCorner[i][2] * 4};
    EXPECT_EQ(hexVolume12(c), 12 * 64);
    c[6].z = 6;
    EXPECT_EQ(hexVolume12(c), 12 * (64 + 8));
}

TEST(Validate, VolumeIsExact) {
    // One unit (2^-23 cells) of a boundary node moved: a relative change of 1e-14 in the
    // volume, below any floating-point tolerance, found exactly.
    Fixture f;
    auto& m = f.out.mesh;
    for (Key& k : m.nodes)
        if (k.x == 0 && k.y > 0 && k.z > 0) {
            k.x -= 1;
            break;
        }
    ValidationReport v = validateMesh(m, &f.t.level);
    EXPECT_FALSE(v.volumeMatches()) << formatValidation(v);
    EXPECT_FALSE(v.ok());
}

TEST(Validate, FindsHangingNodesWithoutADomainBox) {
    // Base cell 0 split 1-to-8 beside an unsplit cell 1: the coarse face carries the fine
    // faces' nodes, and so do the four faces beside it (on their edge). Without a domain
    // box no face can be called open, yet they are found.
    BoxMesh b({2, 1, 1});
    b.split(0, 0, 0).whole(1, 0, 0);
    ValidationReport v = validate(b.m, noBox());
    EXPECT_EQ(v.hangingFaces, 5) << formatValidation(v);
    EXPECT_FALSE(v.conforming());
    EXPECT_FALSE(v.ok());
    EXPECT_NE(formatValidation(v).find("a hanging node"), std::string::npos) << formatValidation(v);
    // With the box the open faces are found as well.
    ValidationReport w = validate(b.m, {});
    EXPECT_GT(w.unmatchedInteriorFaces, 0);
    EXPECT_EQ(w.hangingFaces, 5);
    // Both cells split, or neither: conformal, nothing found.
    BoxMesh good({2, 1, 1});
    good.split(0, 0, 0).split(1, 0, 0);
    EXPECT_TRUE(validate(good.m, noBox()).ok()) << formatValidation(validate(good.m, noBox()));
    EXPECT_TRUE(validate(good.m, {}).ok());
}

TEST(Validate, FindsTJunctionsAndOverlappingFaces) {
    const int64_t F = int64_t(1) << (kSubBits + 1);
    // Two columns of cubes, the right one shifted up by half a cell: each right face's
    // corners lie on the left faces' edges (T-junctions), with no node shared.
    BoxMesh t({2, 3, 1});
    for (int j = 0; j < 2; ++j) {
        t.box({0, j * F, 0}, {F, F, F}, 0, HexOrigin::Base);
        t.box({F, j * F + F / 2, 0}, {F, F, F}, 0, HexOrigin::Base);
    }
    ValidationReport v = validate(t.m, noBox());
    EXPECT_GT(v.hangingFaces, 0) << formatValidation(v);
    EXPECT_FALSE(v.ok());
    // Two cubes overlapping by half: each one's face centre inside the other's face.
    BoxMesh o({2, 1, 1});
    o.box({0, 0, 0}, {F, F, F}, 0, HexOrigin::Base).box({F / 2, F / 4, 0}, {F, F, F}, 0, HexOrigin::Base);
    EXPECT_GT(validate(o.m, noBox()).hangingFaces, 0);
    // Cubes meeting along an edge only, and at a corner only: conformal, nothing found.
    BoxMesh e({2, 2, 2});
    e.whole(0, 0, 0).whole(1, 1, 0).whole(0, 1, 1);
    ValidationReport ve = validate(e.m, noBox());
    EXPECT_EQ(ve.hangingFaces, 0) << formatValidation(ve);
    EXPECT_TRUE(ve.ok()) << formatValidation(ve);
}

TEST(Validate, FindsHangingNodesInSnappedForeignKeys) {
    // The split beside a whole cell again, every key off by a little (a foreign file's
    // rounded coordinates): found within the tolerance, not exactly.
    BoxMesh b({2, 1, 1});
    b.split(0, 0, 0).whole(1, 0, 0);
    std::mt19937_64 rng(3);
    std::uniform_int_distribution<int64_t> noise(-2, 2);
    for (Key& k : b.m.nodes) k = k + Key{noise(rng), noise(rng), noise(rng)};
    ValidateOptions o = noBox();
    o.checkLevels = false;
    o.tolerance = 8;
    EXPECT_EQ(validate(b.m, o).hangingFaces, 5);
    o.tolerance = 0;
    EXPECT_LT(validate(b.m, o).hangingFaces, 5);  // exactly, most noisy nodes are off the faces
}

TEST(Validate, ChecksLevelsAndTemplatesAgainstTheShapes) {
    Fixture f;
    auto& m = f.out.mesh;
    ASSERT_TRUE(validateMesh(m, &f.t.level).ok());
    ASSERT_TRUE(validateMesh(m, &f.t.level).levelsChecked);
    size_t base = 0, templ = 0;
    while (m.origin[base] != HexOrigin::Base) ++base;
    while (m.origin[templ] == HexOrigin::Base || m.origin[templ] == HexOrigin::Uniform) ++templ;
    for (auto change : std::vector<std::function<void(HexMesh&)>>{
             [&](HexMesh& x) { x.level[base] = 1; },                      // a base cell at level 1
             [&](HexMesh& x) { x.origin[base] = HexOrigin::One; },        // a whole cell called a template's
             [&](HexMesh& x) { x.origin[templ] = HexOrigin::Uniform; },   // a template's hex called a cube
             [&](HexMesh& x) { x.level[templ] = uint8_t(x.level[templ] + 1); },  // a level too deep
             [&](HexMesh& x) { x.origin[templ] = HexOrigin(9); }}) {      // not a template
        HexMesh x = m;
        change(x);
        ValidationReport v = validateMesh(x, &f.t.level);
        EXPECT_EQ(v.levelMismatches, 1) << formatValidation(v);
        EXPECT_FALSE(v.ok());
    }
}

TEST(Validate, ComparesStoredScaledJacobians) {
    Fixture f;
    BigVector<float> stored = f.out.scaledJacobian;
    ValidateOptions o;
    o.storedSJ = &stored;
    o.sjTolerance = 0;
    ValidationReport good = validate(f.out.mesh, o);
    EXPECT_TRUE(good.sjChecked);
    EXPECT_EQ(good.sjMismatches, 0) << formatValidation(good);  // hexrefine's are exact
    stored[17] = -0.5f;
    stored[18] = std::nextafter(stored[18], 2.0f);
    ValidationReport bad = validate(f.out.mesh, o);
    EXPECT_EQ(bad.sjMismatches, 2);
    EXPECT_FALSE(bad.ok());
    EXPECT_NE(formatValidation(bad).find("stored scaled Jacobian of -0.5"), std::string::npos) << formatValidation(bad);
}

TEST(Validate, SameReportForAnyThreadCount) {
    // Many problems of every kind, more than the list holds, spread over the mesh.
    Targets t = Targets(12, 12, 12).box({2, 2, 2}, {9, 8, 9}, 2).box({4, 4, 4}, {6, 6, 6}, 3);
    RefineOutput out = refine(t.grid, *targetsFromDense(t.grid, t.level), {});
    HexMesh& m = out.mesh;
    ASSERT_GT(m.hexes.size(), 50000u);
    for (size_t h = 5; h < m.hexes.size(); h += 997) {
        auto& c = m.hexes[h];
        std::swap(c[0], c[4]), std::swap(c[1], c[5]), std::swap(c[2], c[6]), std::swap(c[3], c[7]);  // inverted
    }
    for (size_t h = 11; h < m.hexes.size(); h += 1499) m.level[h] = uint8_t(m.level[h] + 1);
    m.nodes[m.nodes.size() / 2].x += 3;
    for (size_t h = 101; h < m.hexes.size(); h += 9973) {
        m.nodes.push_back(m.nodes[m.hexes[h][6]]);  // a duplicate node: the faces there open
        m.hexes[h][6] = uint32_t(m.nodes.size() - 1);
        m.hexes[h + 1][7] = m.hexes[h + 1][6];  // a degenerate hex
    }
    for (size_t h = 7; h < 70000; h += 7001) {  // over-shared faces
        m.hexes.push_back(m.hexes[h]);
        m.level.push_back(m.level[h]);
        m.origin.push_back(m.origin[h]);
    }
    BigVector<float> stored = scaledJacobians(m);
    for (size_t h = 0; h < stored.size(); h += 2001) stored[h] = 0.25f;
    for (const bool box : {true, false}) {
        ValidateOptions o;
        o.boxDomain = box;
        o.storedSJ = &stored;
        o.coverage = coverageFromBaseLevels(m.grid, m.unitShift, t.level);
        std::string first;
        ValidationReport r1;
        for (int threads : {1, 2, 3, 8}) {
            // The arena has that many slots; the global limit lets that many threads in
            // (more than this machine's cores).
            tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(threads));
            tbb::task_arena arena(threads);
            const ValidationReport r = arena.execute([&] { return validate(m, o); });
            const std::string text = formatValidation(r);
            if (threads == 1) {
                first = text, r1 = r;
                EXPECT_EQ(r.problems.size(), 20u) << text;
                EXPECT_GT(r.invertedHexes, 3);
                EXPECT_GT(r.levelMismatches, 3);
                EXPECT_GT(r.sjMismatches, 3);
                continue;
            }
            EXPECT_EQ(text, first) << threads << " threads";
            EXPECT_EQ(r.problems, r1.problems);
            EXPECT_EQ(std::memcmp(&r.volume, &r1.volume, sizeof(double)), 0);
            EXPECT_EQ(r.hangingFaces, r1.hangingFaces);
            EXPECT_EQ(r.boundaryFaces, r1.boundaryFaces);
            EXPECT_EQ(r.quality.meanSJ, r1.quality.meanSJ);
        }
    }
}

// The quality sums' per-value terms, made without library calls, are the library's:
// every float of [-1.5, 1.5] whose bits a random walk over the float's range lands on,
// the bins' edges and their neighbours, the smallest values and the special ones.
std::vector<float> trickyFloats() {
    std::vector<float> vs = {0.0f, -0.0f, 1.0f, -1.0f, 0.9f, 0.1f, 1e-30f, -1e-30f, 0x1p-37f, -0x1p-37f, 0x1p-38f,
                             std::numeric_limits<float>::denorm_min(), 3.999f, 4.0f, -4.0f, 7.5f};
    for (int k = -10; k <= 12; ++k) {  // the bins' edges k / 10 and the floats either side
        const float e = float(k) / 10.0f;
        vs.push_back(e);
        vs.push_back(std::nextafter(e, 2.0f));
        vs.push_back(std::nextafter(e, -2.0f));
    }
    std::mt19937 rng(7);
    for (int i = 0; i < 2000000; ++i) {
        float v;
        const uint32_t bits = uint32_t(rng());
        std::memcpy(&v, &bits, sizeof v);
        if (std::isfinite(v) && std::fabs(v) <= 1.5f) vs.push_back(v);
        vs.push_back(std::uniform_real_distribution<float>(-1.0f, 1.0f)(rng));
    }
    return vs;
}

TEST(Quality, TheSumsTermsAreTheLibrarysRoundingAndFloor) {
    const std::vector<float> vs = trickyFloats();
    int64_t wrongSum = 0, wrongBin = 0;
    for (const float v : vs) {
        wrongSum += fixedPoint60(v) != std::llround(std::ldexp(double(v), 60));
        wrongBin += histogramBin(v) != std::clamp(int(std::floor(double(v) * 10.0)), 0, 9);
    }
    EXPECT_EQ(wrongSum, 0);
    EXPECT_EQ(wrongBin, 0);
    EXPECT_EQ(histogramBin(std::numeric_limits<float>::quiet_NaN()), 0);
    EXPECT_GT(vs.size(), 2000000u);
}

// qualitySums, which counts by comparisons with the bins' edges in chunks, is the sum of
// every value's terms one by one: on the tricky floats with NaN among them, shuffled (the
// edges and the special values land in many chunks), whole and in prefixes that end
// inside a chunk; a -0 and a 0 give one extreme.
TEST(Quality, TheSumsAreEachValuesTermsAddedUp) {
    std::vector<float> vs = trickyFloats();
    for (int i = 0; i < 50; ++i) vs.push_back(std::numeric_limits<float>::quiet_NaN());
    std::shuffle(vs.begin(), vs.end(), std::mt19937(11));
    for (const size_t n : {size_t(0), size_t(1), size_t(70001), vs.size()}) {
        SCOPED_TRACE(n);
        BigVector<float> sj(vs.begin(), vs.begin() + std::ptrdiff_t(n));
        QualitySums ref;
        for (const float v : sj) {
            if (v < ref.minSJ) ref.minSJ = v;  // NaN compares false: left out, as intended
            if (v > ref.maxSJ) ref.maxSJ = v;
            ref.histogram[size_t(histogramBin(v))]++;
            ref.below02 += v < 0.2f;
            ref.below04 += v < 0.4f;
            ref.nonPositive += v <= 0.0f;
            ++ref.count;
            ref.sum += fixedPoint60(v);
        }
        const QualitySums q = qualitySums(sj);
        EXPECT_EQ(q.minSJ, ref.minSJ);
        EXPECT_EQ(q.maxSJ, ref.maxSJ);
        EXPECT_EQ(q.histogram, ref.histogram);
        EXPECT_EQ(q.below02, ref.below02);
        EXPECT_EQ(q.below04, ref.below04);
        EXPECT_EQ(q.nonPositive, ref.nonPositive);
        EXPECT_EQ(q.count, ref.count);
        EXPECT_TRUE(q.sum == ref.sum);
    }
    BigVector<float> zeros = {0.0f, -0.0f, -0.0f};
    EXPECT_FALSE(std::signbit(qualitySums(zeros).minSJ));
    EXPECT_FALSE(std::signbit(qualitySums(zeros).maxSJ));
}
