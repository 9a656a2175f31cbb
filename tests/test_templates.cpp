// Each template alone on one hex: classification of all 256 corner masks, the exact
// sub-hex coordinates of the canonical cases (from the notes' template section),
// validity and quality of every oriented case, and conformity across shared faces.
#include <gtest/gtest.h>

#include <algorithm>
#include <bitset>
#include <cmath>
#include <map>
#include <set>

#include "core/errors.h"
#include "core/hex_topology.h"
#include "core/quality.h"
#include "core/templates.h"

using namespace hexrefine;

namespace {

constexpr int64_t S = 256;  // unit cube edge in keys

std::array<Key, 8> unitCube() {
    std::array<Key, 8> c;
    for (int i = 0; i < 8; ++i) c[i] = {kCorner[i][0] * S, kCorner[i][1] * S, kCorner[i][2] * S};
    return c;
}

struct Hex {
    std::array<Key, 8> v;
    HexOrigin origin;
};

std::vector<Hex> applyToCube(uint8_t mask) {
    const auto cube = unitCube();
    std::vector<Hex> out;
    for (const ChildSpec& c : templateCase(mask).children) {
        Hex h;
        for (int i = 0; i < 8; ++i) h.v[i] = applyRecipe(c.v[i], cube);
        h.origin = c.origin;
        out.push_back(h);
    }
    return out;
}

HexPoints points(const Hex& h) {
    HexPoints p;
    for (int i = 0; i < 8; ++i)
        p[i] = {double(h.v[i].x) / S, double(h.v[i].y) / S, double(h.v[i].z) / S};
    return p;
}

// A hex as the set of its corner positions, in half-units of the unit cube (x2), or
// quarter units where needed (x4): we use quarters throughout.
using PointSet = std::set<std::array<int, 3>>;
PointSet quarterSet(const Hex& h) {
    PointSet s;
    for (const Key& k : h.v) s.insert({int(k.x * 4 / S), int(k.y * 4 / S), int(k.z * 4 / S)});
    return s;
}
PointSet Q(std::initializer_list<std::array<double, 3>> pts) {
    PointSet s;
    for (const auto& p : pts) s.insert({int(p[0] * 4), int(p[1] * 4), int(p[2] * 4)});
    return s;
}

int popcount(uint8_t m) { return int(std::bitset<8>(m).count()); }

bool isEdge(uint8_t m) {
    for (const auto& e : kEdge)
        if (m == ((1u << e[0]) | (1u << e[1]))) return true;
    return false;
}
int faceContaining(uint8_t m) {
    for (int f = 0; f < 6; ++f)
        if ((m & faceMask(f)) == m) return f;
    return -1;
}

}  // namespace

TEST(Templates, EveryMaskIsClassifiedAsTheGeometryDemands) {
    int counts[5] = {0, 0, 0, 0, 0};
    for (int m = 0; m < 256; ++m) {
        const uint8_t mask = uint8_t(m);
        const TemplateCase& c = templateCase(mask);
        const int n = popcount(mask);
        CaseKind expected = CaseKind::Invalid;
        if (n == 0 || n == 8) expected = CaseKind::Keep;
        else if (n == 1) expected = CaseKind::One;
        else if (n == 2 && isEdge(mask)) expected = CaseKind::Two;
        else if (n == 3 && faceContaining(mask) >= 0) expected = CaseKind::Three;
        else if (n == 4 && faceContaining(mask) >= 0) expected = CaseKind::Four;
        EXPECT_EQ(int(c.kind), int(expected)) << describeMask(mask);
        if (int(c.kind) >= 1) counts[int(c.kind)]++;
    }
    EXPECT_EQ(counts[1], 8);
    EXPECT_EQ(counts[2], 12);
    EXPECT_EQ(counts[3], 24);
    EXPECT_EQ(counts[4], 6);
}

TEST(Templates, CanonicalOneTemplateCoordinates) {
    auto hexes = applyToCube(0x01);
    ASSERT_EQ(hexes.size(), 4u);
    std::set<PointSet> got;
    for (const auto& h : hexes) got.insert(quarterSet(h));
    const std::set<PointSet> want = {
        Q({{0, 0, 0}, {.5, 0, 0}, {.5, .5, 0}, {0, .5, 0}, {0, 0, .5}, {.5, 0, .5}, {.5, .5, .5}, {0, .5, .5}}),
        Q({{.5, 0, 0}, {1, 0, 0}, {1, 1, 0}, {.5, .5, 0}, {.5, 0, .5}, {1, 0, 1}, {1, 1, 1}, {.5, .5, .5}}),
        Q({{0, .5, 0}, {0, 1, 0}, {1, 1, 0}, {.5, .5, 0}, {0, .5, .5}, {0, 1, 1}, {1, 1, 1}, {.5, .5, .5}}),
        Q({{0, 0, .5}, {0, 0, 1}, {0, 1, 1}, {0, .5, .5}, {.5, 0, .5}, {1, 0, 1}, {1, 1, 1}, {.5, .5, .5}}),
    };
    EXPECT_EQ(got, want);
    // Tags go to the three far faces.
    EXPECT_EQ(templateCase(0x01).untaggedFaces, (1 << 1) | (1 << 3) | (1 << 5));
}

TEST(Templates, CanonicalTwoTemplateCoordinates) {
    const uint8_t mask = (1 << 0) | (1 << 3);  // edge (0,0,0)-(0,1,0)
    auto hexes = applyToCube(mask);
    ASSERT_EQ(hexes.size(), 3u);
    std::set<PointSet> got;
    for (const auto& h : hexes) got.insert(quarterSet(h));
    auto prism = [](std::initializer_list<std::array<double, 2>> xz) {
        PointSet s;
        for (const auto& q : xz)
            for (double y : {0.0, 1.0}) s.insert({int(q[0] * 4), int(y * 4), int(q[1] * 4)});
        return s;
    };
    const std::set<PointSet> want = {prism({{0, 0}, {.5, 0}, {.5, .5}, {0, .5}}),
                                     prism({{.5, 0}, {1, 0}, {1, 1}, {.5, .5}}),
                                     prism({{0, .5}, {.5, .5}, {1, 1}, {0, 1}})};
    EXPECT_EQ(got, want);
    EXPECT_EQ(templateCase(mask).untaggedFaces, (1 << 1) | (1 << 5));
}

TEST(Templates, CanonicalFourTemplateCoordinates) {
    auto hexes = applyToCube(0x0F);  // face z=0
    ASSERT_EQ(hexes.size(), 2u);
    std::set<PointSet> got;
    for (const auto& h : hexes) got.insert(quarterSet(h));
    const std::set<PointSet> want = {
        Q({{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, .5}, {1, 0, .5}, {1, 1, .5}, {0, 1, .5}}),
        Q({{0, 0, .5}, {1, 0, .5}, {1, 1, .5}, {0, 1, .5}, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}})};
    EXPECT_EQ(got, want);
    EXPECT_EQ(templateCase(0x0F).planeFace, 4);
}

TEST(Templates, CanonicalThreeTemplateCoordinatesAndMerges) {
    const uint8_t mask = (1 << 0) | (1 << 3) | (1 << 2);  // U = corner 1 = (1,0,0)
    const TemplateCase& c = templateCase(mask);
    ASSERT_EQ(c.kind, CaseKind::Three);
    EXPECT_EQ(c.unmarked, 1);
    auto hexes = applyToCube(mask);
    ASSERT_EQ(hexes.size(), 2u);
    // Points in sixteenths: M0 = (.75,.25,0), M1 = (.75,.25,.5).
    auto set16 = [](const Hex& h) {
        std::set<std::array<int, 3>> s;
        for (const Key& k : h.v) s.insert({int(k.x * 16 / S), int(k.y * 16 / S), int(k.z * 16 / S)});
        return s;
    };
    auto P = [](std::initializer_list<std::array<double, 3>> pts) {
        std::set<std::array<int, 3>> s;
        for (const auto& p : pts) s.insert({int(p[0] * 16), int(p[1] * 16), int(p[2] * 16)});
        return s;
    };
    std::set<std::set<std::array<int, 3>>> got = {set16(hexes[0]), set16(hexes[1])};
    const std::set<std::set<std::array<int, 3>>> want = {
        P({{0, 0, 0}, {.75, .25, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, .5}, {.75, .25, .5}, {1, 1, .5}, {0, 1, .5}}),
        P({{0, 0, .5}, {.75, .25, .5}, {1, 1, .5}, {0, 1, .5}, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}})};
    EXPECT_EQ(got, want);
    // The merges: A across x=1 moves (1,.5,0)->M0 and (1,.5,.5)->M1; B across y=0 moves
    // (.5,0,0)->M0 and (.5,0,.5)->M1.
    const auto cube = unitCube();
    std::map<int, std::pair<Key, Key>> byFace;
    for (const MergeSpec& m : c.merge) byFace[m.parentFace] = {applyRecipe(m.edgeMid, cube), applyRecipe(m.faceCentre, cube)};
    ASSERT_EQ(byFace.size(), 2u);
    EXPECT_EQ(byFace[1].first, (Key{S, S / 2, 0}));
    EXPECT_EQ(byFace[1].second, (Key{S, S / 2, S / 2}));
    EXPECT_EQ(byFace[2].first, (Key{S / 2, 0, 0}));
    EXPECT_EQ(byFace[2].second, (Key{S / 2, 0, S / 2}));
    for (const MergeSpec& m : c.merge) {
        EXPECT_EQ(applyRecipe(m.m0, cube), (Key{3 * S / 4, S / 4, 0}));
        EXPECT_EQ(applyRecipe(m.m1, cube), (Key{3 * S / 4, S / 4, S / 2}));
    }
}

// Every oriented case: positive Jacobians, the quality the notes give per template,
// volume 1 (the 3-template gives its wedge away to the neighbours: 1 - 1/16).
TEST(Templates, EveryOrientedCaseIsValidWithItsKnownQuality) {
    std::map<HexOrigin, double> minSJ;
    for (int m = 1; m < 255; ++m) {
        const TemplateCase& c = templateCase(uint8_t(m));
        if (c.kind == CaseKind::Invalid) continue;
        double vol = 0;
        for (const Hex& h : applyToCube(uint8_t(m))) {
            const HexPoints p = points(h);
            EXPECT_GT(minCornerJacobian(p), 0) << describeMask(uint8_t(m));
            vol += hexVolume(p);
            auto it = minSJ.emplace(h.origin, 2.0).first;
            it->second = std::min(it->second, scaledJacobian(p));
        }
        // The 3-template gives the wedge around U to its neighbours: on z=0 the kite
        // keeps 3/4 of the square, at z=1/2 the same kite, growing back to the full
        // square at z=1; 3/8 + 7/16 = 13/16 stays in the cell.
        const double expected = c.kind == CaseKind::Three ? 13.0 / 16.0 : 1.0;
        EXPECT_NEAR(vol, expected, 1e-12) << describeMask(uint8_t(m));
    }
    EXPECT_NEAR(minSJ[HexOrigin::One], 1 / std::sqrt(3.0), 1e-9);
    EXPECT_NEAR(minSJ[HexOrigin::Two], 1 / std::sqrt(2.0), 1e-9);
    EXPECT_NEAR(minSJ[HexOrigin::Four], 1.0, 1e-12);
    EXPECT_NEAR(minSJ[HexOrigin::ThreeKite], 0.8, 1e-9);
    EXPECT_NEAR(minSJ[HexOrigin::ThreeTop], 0.6532, 1e-4);
}

// Two hexes that share a face see the same marks on it; their templates must split
// that face the same way, or the mesh is not conformal. Checked for every pair of
// 1-, 2- and 4-template cases across every axis (3-templates reshape neighbours and are
// tested in the refiner tests).
TEST(Templates, SharedFacesSplitIdenticallyOnBothSides) {
    auto subFaces = [](uint8_t mask, int f, int64_t shift, int axis) {
        std::set<std::array<Key, 4>> out;
        const auto cube = unitCube();
        const TemplateCase& c = templateCase(mask);
        std::vector<std::array<Key, 8>> hexes;
        if (c.kind == CaseKind::Keep) hexes.push_back(cube);
        for (const ChildSpec& ch : c.children) {
            std::array<Key, 8> v;
            for (int i = 0; i < 8; ++i) v[i] = applyRecipe(ch.v[i], cube);
            hexes.push_back(v);
        }
        for (const auto& v : hexes)
            for (int g = 0; g < 6; ++g) {
                std::array<Key, 4> q;
                bool on = true;
                for (int k = 0; k < 4; ++k) {
                    q[k] = v[kFace[g][k]];
                    on = on && q[k][axis] == (f & 1) * S;
                    q[k][axis] += shift;
                }
                if (!on) continue;
                std::sort(q.begin(), q.end());
                out.insert(q);
            }
        return out;
    };
    std::vector<uint8_t> masks = {0};
    for (int m = 1; m < 256; ++m) {
        const CaseKind k = templateCase(uint8_t(m)).kind;
        if (k == CaseKind::One || k == CaseKind::Two || k == CaseKind::Four) masks.push_back(uint8_t(m));
    }
    int compared = 0;
    for (int axis = 0; axis < 3; ++axis) {
        const int fPlus = 2 * axis + 1, fMinus = 2 * axis;
        for (uint8_t a : masks)
            for (uint8_t b : masks) {
                // corner marks on A's +axis face vs B's -axis face (same nodes)
                bool same = true;
                for (int i = 0; i < 8; ++i) {
                    if (!kCorner[i][axis]) continue;
                    int j = i;
                    for (int t = 0; t < 8; ++t) {
                        bool match = kCorner[t][axis] == 0;
                        for (int o = 0; o < 3; ++o)
                            if (o != axis) match = match && kCorner[t][o] == kCorner[i][o];
                        if (match) j = t;
                    }
                    same = same && ((a >> i & 1) == (b >> j & 1));
                }
                if (!same) continue;
                ++compared;
                EXPECT_EQ(subFaces(a, fPlus, 0, axis), subFaces(b, fMinus, S, axis))
                    << describeMask(a) << " | " << describeMask(b) << " axis " << axis;
            }
    }
    EXPECT_GT(compared, 100);
}

TEST(Templates, InexactMeansAreRefusedNotRounded) {
    std::array<Key, 8> c = unitCube();
    c[1].x = S + 1;  // not a multiple of 16
    Recipe mid{};
    mid[0] = 8;
    mid[1] = 8;
    // A bug, not bad input: the CLI reports it as an internal error (exit 3).
    EXPECT_THROW(applyRecipe(mid, c), InternalError);
}
