// Criteria on analytic level sets, and the FE model built from them: refinement hugs
// the surface at every level, curvature and thickness ask for what their definitions
// say, feature thresholds map to levels, and the kept solid has the object's volume.
#include <gtest/gtest.h>
#include <openvdb/tools/Composite.h>
#include <openvdb/tools/LevelSetSphere.h>
#include <openvdb/tools/MeshToVolume.h>

#include <cmath>
#include <random>

#include "core/criteria.h"
#include "core/errors.h"
#include "core/fe_model.h"
#include "core/hex_topology.h"
#include "core/level_set.h"
#include "core/limits.h"
#include "core/refiner.h"
#include "core/validate.h"
#include "tests/fe_model_reference.h"
#include "tests/random_targets.h"
#include "tests/test_scale.h"

using namespace hexrefine;
using openvdb::FloatGrid;
using openvdb::Vec3d;

namespace {

GridSpec gridAround(double lo, double hi, double h) {
    GridSpec g;
    const int64_t n = int64_t(std::ceil((hi - lo) / h));
    g.dims = {n, n, n};
    g.cellSize = h;
    g.origin = {lo, lo, lo};
    return g;
}

FloatGrid::Ptr sphere(double r, Vec3d c, double voxel) {
    return openvdb::tools::createLevelSetSphere<FloatGrid>(float(r), openvdb::Vec3f(c), float(voxel));
}

FloatGrid::Ptr box(Vec3d lo, Vec3d hi, double voxel) {
    std::vector<openvdb::Vec3s> p;
    for (int c = 0; c < 8; ++c) p.emplace_back(c & 1 ? hi.x() : lo.x(), c & 2 ? hi.y() : lo.y(), c & 4 ? hi.z() : lo.z());
    const std::vector<openvdb::Vec4I> q = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    auto xf = openvdb::math::Transform::createLinearTransform(voxel);
    return openvdb::tools::meshToLevelSet<FloatGrid>(*xf, p, std::vector<openvdb::Vec3I>{}, q, 3.0f);
}

// Distance range from c over the box of level-L cell (i,j,k).
std::pair<double, double> distRange(const GridSpec& g, int L, const openvdb::Coord& cell, Vec3d c) {
    const double h = g.cellSize / double(1 << L);
    double near = 0, far = 0;
    for (int a = 0; a < 3; ++a) {
        const double lo = g.origin[size_t(a)] + cell[a] * h, hi = lo + h;
        const double d = std::max({lo - c[a], 0.0, c[a] - hi});
        near += d * d;
        const double f = std::max(std::abs(lo - c[a]), std::abs(hi - c[a]));
        far += f * f;
    }
    return {std::sqrt(near), std::sqrt(far)};
}

}  // namespace

TEST(Criteria, SurfaceHugsTheSphereAtEveryLevel) {
    const double R = 1.0, v = 0.02;
    auto ls = sphere(R, Vec3d(0.03, -0.01, 0.02), v);
    const GridSpec g = gridAround(-1.5, 1.5, 0.25);
    CriteriaOptions o;
    o.levels = 3;
    RefinementTargets t = evaluateCriteria(g, ls.get(), o);
    ASSERT_EQ(t.levels(), 3);
    for (int L = 0; L < 3; ++L) {
        const double h = g.cellSize / double(1 << L);
        int64_t n = 0;
        // Every split cell is (within half a voxel) crossed by the sphere...
        for (auto it = t.split[size_t(L)]->cbeginValueOn(); it; ++it, ++n) {
            const auto [near, far] = distRange(g, L, it.getCoord(), Vec3d(0.03, -0.01, 0.02));
            EXPECT_LE(near, R + v);
            EXPECT_GE(far, R - v);
        }
        // ...every cell the sphere clearly crosses is split...
        const int64_t cells = g.dims[0] << L;
        for (int k = 0; k < cells; ++k)
            for (int j = 0; j < cells; ++j)
                for (int i = 0; i < cells; ++i) {
                    const auto [near, far] = distRange(g, L, openvdb::Coord(i, j, k), Vec3d(0.03, -0.01, 0.02));
                    if (near < R - v && far > R + v) {
                        EXPECT_TRUE(t.split[size_t(L)]->isValueOn(openvdb::Coord(i, j, k))) << "level " << L;
                    }
                }
        // ...and the split cells are a shell, not a ball: about area / h^2 of them.
        const double shell = 4 * M_PI * R * R / (h * h);
        EXPECT_LT(double(n), 3.0 * shell) << "level " << L;
        EXPECT_GT(double(n), 0.8 * shell) << "level " << L;
    }
}

TEST(Criteria, CurvatureRefinesSmallRadiiOnly) {
    // A big sphere (R=1.2) and a small one (r=0.15) joined: with K cells per radius the
    // small one needs h <= 0.15/K, the big one h <= 1.2/K.
    auto ls = sphere(1.2, Vec3d(-0.3, 0, 0), 0.01);
    auto small = sphere(0.15, Vec3d(1.25, 0, 0), 0.01);
    openvdb::tools::csgUnion(*ls, *small);
    const GridSpec g = gridAround(-1.8, 1.8, 0.2);
    CriteriaOptions o;
    o.levels = 4;
    o.surface = false;
    o.curvature = true;
    o.curvatureCells = 2;  // small: h <= 0.075 -> level 2 (0.05); big: h <= 0.6 -> level 0
    CriteriaReport rep;
    RefinementTargets t = evaluateCriteria(g, ls.get(), o, &rep);
    EXPECT_NEAR(rep.minCurvatureRadius, 0.15, 0.03);
    ASSERT_EQ(t.levels(), 2);
    // The split cells all lie around the small sphere.
    for (int L = 0; L < t.levels(); ++L)
        for (auto it = t.split[size_t(L)]->cbeginValueOn(); it; ++it) {
            const auto [near, far] = distRange(g, L, it.getCoord(), Vec3d(1.25, 0, 0));
            EXPECT_LT(near, 0.15 + 0.05) << "level " << L;
        }
}

TEST(Criteria, ThicknessRefinesThinPartsOnly) {
    // A thin plate (0.1 thick) and a thick block (1.0), apart.
    auto ls = box(Vec3d(-1.4, -0.8, -0.05), Vec3d(-0.2, 0.8, 0.05), 0.01);
    auto block = box(Vec3d(0.3, -0.5, -0.5), Vec3d(1.3, 0.5, 0.5), 0.01);
    openvdb::tools::csgUnion(*ls, *block);
    const GridSpec g = gridAround(-1.6, 1.6, 0.2);
    CriteriaOptions o;
    o.levels = 4;
    o.surface = false;
    o.thickness = true;
    o.thicknessCells = 2;  // plate: h <= 0.05 -> level 2; block: h <= 0.5 -> level 0
    CriteriaReport rep;
    RefinementTargets t = evaluateCriteria(g, ls.get(), o, &rep);
    ASSERT_EQ(t.levels(), 2);
    EXPECT_NEAR(rep.minThickness, 0.1, 0.02);
    for (int L = 0; L < t.levels(); ++L)
        for (auto it = t.split[size_t(L)]->cbeginValueOn(); it; ++it) {
            const double h = g.cellSize / double(1 << L);
            const double x = g.origin[0] + (it.getCoord().x() + 0.5) * h;
            EXPECT_LT(x, -0.1) << "a cell of the thick block was split at level " << L;
        }
}

TEST(Criteria, FeatureThresholdsMapToLevels) {
    auto fog = FloatGrid::create(0.f);
    fog->setTransform(openvdb::math::Transform::createLinearTransform(0.1));
    auto acc = fog->getAccessor();
    acc.setValue(openvdb::Coord(3, 3, 3), 0.5f);   // level 1 (>= 0.4)
    acc.setValue(openvdb::Coord(12, 3, 3), 0.9f);  // level 2 (>= 0.8)
    acc.setValue(openvdb::Coord(3, 12, 3), 0.2f);  // nothing
    const GridSpec g = gridAround(0.0, 2.0, 0.5);
    CriteriaOptions o;
    o.feature = fog.get();
    o.featureThresholds = {0.4, 0.8};
    RefinementTargets t = evaluateCriteria(g, nullptr, o);
    ASSERT_EQ(t.levels(), 2);
    // Voxel (3,3,3) spans [0.25, 0.35]: base cell 0; voxel (12,3,3) spans x [1.15, 1.25]: base cell 2.
    EXPECT_EQ(t.split[0]->activeVoxelCount(), 2u);
    EXPECT_TRUE(t.split[0]->isValueOn(openvdb::Coord(0, 0, 0)));
    EXPECT_TRUE(t.split[0]->isValueOn(openvdb::Coord(2, 0, 0)));
    EXPECT_EQ(t.split[1]->activeVoxelCount(), 1u);  // only the 0.9 voxel goes to level 2
    EXPECT_TRUE(t.split[1]->isValueOn(openvdb::Coord(4, 1, 1)));
}

TEST(Criteria, CoarseFeatureVoxelsStillGetTheirPadding) {
    // A feature voxel much larger than the cells marks whole 8^3 blocks at once (stored
    // as tiles); the padding around them must be as around single cells. Two placements:
    // aligned with the tree's leaves and not.
    for (double shift : {0.0, 0.0125}) {
        auto fog = FloatGrid::create(0.f);
        fog->setTransform(openvdb::math::Transform::createLinearTransform(1.0));
        fog->tree().setValue(openvdb::Coord(1, 1, 1), 1.0f);  // spans [0.5, 1.5]^3
        GridSpec g;
        g.dims = {48, 48, 48};
        g.cellSize = 0.05;
        g.origin = {-0.3 + shift, -0.3 + shift, -0.3 + shift};  // 0: the box is 8-block aligned at level 1
        CriteriaOptions o;
        o.feature = fog.get();
        o.featureThresholds = {0.5, 0.5};
        RefinementTargets t = evaluateCriteria(g, nullptr, o);
        ASSERT_EQ(t.levels(), 2);
        RefineOutput out = refine(g, t, {});
        ValidateOptions vo;
        vo.coverage = coverageFromSplitCells(out.mesh.unitShift, splitRecords(t));
        ValidationReport v = validate(out.mesh, vo);
        EXPECT_TRUE(v.ok()) << "shift " << shift << "\n" << formatValidation(v);
        EXPECT_EQ(out.report.retemplateViolations(), 0);
    }
}

TEST(FeModel, KeptSphereHasTheSpheresVolumeAndASurfaceSideSet) {
    const double R = 1.0;
    auto ls = sphere(R, Vec3d(0), 0.01);
    const GridSpec g = gridAround(-1.3, 1.3, 0.2);
    CriteriaOptions o;
    o.levels = 3;
    RefinementTargets t = evaluateCriteria(g, ls.get(), o);
    RefineOutput out = refine(g, t, {});
    const std::vector<uint8_t> inside = insideAtCentroids(out.mesh, *ls);
    FeModel m = buildFeModel(out.mesh, out.scaledJacobian, inside, Keep::Inside, BlockMode::Level);
    ValidateOptions vo;
    vo.boxDomain = false;
    ValidationReport v = validate(m.mesh, vo);
    EXPECT_EQ(v.invertedHexes, 0);
    EXPECT_TRUE(v.conforming()) << formatValidation(v);
    // Stair-stepped at the finest cell (0.025): the volume is the sphere's to within the
    // shell of half-cells across the surface.
    const double exact = 4.0 / 3.0 * M_PI * R * R * R, shell = 4 * M_PI * R * R * 0.025;
    EXPECT_NEAR(v.volume, exact, 0.5 * shell);
    // Blocks partition the kept hexes; the cut surface lies within a cell of the sphere.
    uint64_t total = 0;
    for (const auto& b : m.blocks) total += b.count;
    EXPECT_EQ(total, m.mesh.hexCount());
    const SideSet* surface = nullptr;
    for (const auto& s : m.sideSets)
        if (s.name == "surface") surface = &s;
    ASSERT_NE(surface, nullptr);
    EXPECT_FALSE(surface->sides.empty());
    const double unit = g.cellSize / double(int64_t(1) << m.mesh.unitShift);
    for (const auto& [h, f] : surface->sides) {
        Vec3d c(0);
        for (int k = 0; k < 4; ++k) {
            const Key& n = m.mesh.nodes[m.mesh.hexes[h][size_t(kFace[f][k])]];
            c += Vec3d(g.origin[0] + n.x * unit, g.origin[1] + n.y * unit, g.origin[2] + n.z * unit) / 4.0;
        }
        EXPECT_NEAR(c.length(), R, 0.05);
    }
    for (const auto& s : m.sideSets)
        if (s.name != "surface" && s.name != "boundary") {
            EXPECT_TRUE(s.sides.empty()) << s.name;
        }
}

TEST(FeModel, DomainFaceSideSetsCoverTheFaces) {
    GridSpec g;
    g.dims = {4, 3, 5};
    g.cellSize = 0.5;
    auto targets = std::make_shared<Int32Tree>(0);
    targets->setValue(Coord(0, 0, 0), 2);  // touches three faces
    targets->setValue(Coord(3, 2, 4), 1);  // and the other three
    RefineOutput out = refine(g, *targets, {});
    FeModel m = buildFeModel(out.mesh, out.scaledJacobian, {}, Keep::All, BlockMode::Level);
    const double unit = g.cellSize / double(int64_t(1) << m.mesh.unitShift);
    const double faceArea[6] = {3 * 5 * .25, 3 * 5 * .25, 4 * 5 * .25, 4 * 5 * .25, 4 * 3 * .25, 4 * 3 * .25};
    size_t all = 0;
    for (int i = 0; i < 6; ++i) {
        const SideSet& s = m.sideSets[size_t(i)];
        double area = 0;
        for (const auto& [h, f] : s.sides) {
            Vec3d p[4];
            for (int k = 0; k < 4; ++k) {
                const Key& n = m.mesh.nodes[m.mesh.hexes[h][size_t(kFace[f][k])]];
                p[k] = Vec3d(n.x, n.y, n.z) * unit;
            }
            area += 0.5 * ((p[2] - p[0]).cross(p[3] - p[1])).length();
        }
        EXPECT_NEAR(area, faceArea[i], 1e-9) << s.name;
        all += s.sides.size();
    }
    EXPECT_TRUE(m.sideSets[6].sides.empty());  // nothing cut
    EXPECT_EQ(m.sideSets[7].sides.size(), all);
    EXPECT_EQ(m.blocks.size(), 3u);
}

// The FE model, built from a borrowed refined mesh and from one given up (moved in,
// freed as it is copied), is in both cases the model an explicit serial derivation gives
// (tests/fe_model_reference.h: every face of every hex in a map), field by field, on
// random refined meshes with random inside flags: every keep and block mode, so
// kept/dropped frontiers of every shape are crossed.
TEST(FeModel, BothBuildersGiveTheReferenceModel) {
    int compared = 0;
    for (int s = 0; s < hexrefine::testing::scaled(60, 6); ++s) {
        const hexrefine::testing::Targets t = hexrefine::testing::randomTargets(uint64_t(s) + 9100, 1 + s % 3);
        const RefineOutput out = refine(t.grid, *targetsFromDense(t.grid, t.level), {});
        std::mt19937_64 rng{uint64_t(s)};
        std::vector<uint8_t> inside(out.mesh.hexCount());
        const unsigned bias = unsigned(s % 5);  // from mostly outside to mostly inside
        for (auto& v : inside) v = uint8_t(rng() % 5 <= bias);
        for (Keep keep : {Keep::All, Keep::Inside, Keep::Outside})
            for (BlockMode mode : {BlockMode::Level, BlockMode::Region}) {
                const std::string at = "seed " + std::to_string(s) + " keep " + keepName(keep) +
                                       (mode == BlockMode::Level ? " blocks level" : " blocks region");
                hexrefine::testing::ReferenceFeModel ref;
                if (!hexrefine::testing::referenceFeModel(out.mesh, inside, keep, mode, ref)) {
                    // Keeps no hex: both builders refuse.
                    EXPECT_THROW(buildFeModel(out.mesh, out.scaledJacobian, inside, keep, mode), InputError) << at;
                    HexMesh mesh = out.mesh;
                    BigVector<float> sj = out.scaledJacobian;
                    EXPECT_THROW(buildFeModel(std::move(mesh), std::move(sj), inside, keep, mode), InputError) << at;
                    continue;
                }
                HexMesh mesh = out.mesh;
                BigVector<float> sj = out.scaledJacobian;
                const FeModel borrowed = buildFeModel(out.mesh, out.scaledJacobian, inside, keep, mode);
                const FeModel given = buildFeModel(std::move(mesh), std::move(sj), inside, keep, mode);
                EXPECT_TRUE(mesh.hexes.empty() && mesh.nodes.empty() && mesh.level.empty() && sj.empty()) << at;
                for (const FeModel* m : {&borrowed, &given}) {
                    const std::string which = at + (m == &borrowed ? " (borrowed)" : " (given up)");
                    ASSERT_EQ(m->mesh.hexCount(), ref.keptHexes.size()) << which;
                    ASSERT_EQ(m->mesh.nodes.size(), ref.keptNodes.size()) << which;
                    for (size_t n = 0; n < ref.keptNodes.size(); ++n)
                        ASSERT_EQ(m->mesh.nodes[n], out.mesh.nodes[ref.keptNodes[n]]) << which << " node " << n;
                    for (size_t i = 0; i < ref.keptHexes.size(); ++i) {
                        const uint32_t h = ref.keptHexes[i];
                        for (int v = 0; v < 8; ++v)
                            ASSERT_EQ(m->mesh.nodes[m->mesh.hexes[i][size_t(v)]], out.mesh.nodes[out.mesh.hexes[h][size_t(v)]])
                                << which << " hex " << i;
                        ASSERT_EQ(m->mesh.level[i], out.mesh.level[h]) << which;
                        ASSERT_EQ(m->mesh.origin[i], out.mesh.origin[h]) << which;
                        ASSERT_EQ(m->scaledJacobian[i], out.scaledJacobian[h]) << which;
                    }
                    ASSERT_EQ(m->blocks.size(), ref.blocks.size()) << which;
                    uint64_t begin = 0;
                    for (size_t k = 0; k < ref.blocks.size(); ++k) {
                        EXPECT_EQ(m->blocks[k].name, ref.blocks[k].first) << which;
                        EXPECT_EQ(m->blocks[k].begin, begin) << which;
                        EXPECT_EQ(m->blocks[k].count, ref.blocks[k].second) << which;
                        begin += ref.blocks[k].second;
                    }
                    ASSERT_EQ(m->sideSets.size(), ref.sides.size()) << which;
                    for (size_t k = 0; k < ref.sides.size(); ++k) EXPECT_EQ(m->sideSets[k].sides, ref.sides[k]) << which << " " << m->sideSets[k].name;
                    ASSERT_EQ(m->nodeSets.size(), ref.nodeSets.size()) << which;
                    for (size_t k = 0; k < ref.nodeSets.size(); ++k) EXPECT_EQ(m->nodeSets[k].nodes, ref.nodeSets[k]) << which << " " << m->nodeSets[k].name;
                }
                ++compared;
            }
    }
    EXPECT_GT(compared, hexrefine::testing::scaled(60, 6) * 5);  // most combinations keep something
}

// The size estimate that refuses an impossible run before the criteria make it: within
// a factor 2 of the mesh the surface criterion really makes, from 1 to 4 levels, on
// shapes it was not fitted to: an axis-aligned box (whose area the crossed edges
// underestimate) and an off-centre sphere on a coarse grid. Also the area itself.
TEST(Limits, SurfaceEstimateIsWithinAFactorTwoOfTheMesh) {
    struct Case {
        const char* name;
        FloatGrid::Ptr ls;
        double area;
        GridSpec grid;
    };
    const double R = 0.8;
    std::vector<Case> cases = {
        {"sphere", sphere(R, Vec3d(0.05, -0.03, 0.02), 0.01), 4 * M_PI * R * R, gridAround(-1.0, 1.0, 0.25)},
        {"box", box(Vec3d(-0.7, -0.5, -0.3), Vec3d(0.6, 0.5, 0.4), 0.01), 2 * (1.3 * 1.0 + 1.3 * 0.7 + 1.0 * 0.7),
         gridAround(-0.9, 0.9, 0.2)},
    };
    for (const Case& c : cases) {
        const ZeroCrossing z = zeroCrossing(*c.ls);
        // The crossed edges give the area of a curved surface closely, and an axis-aligned
        // plane's 1.5 times too small (it crosses edges of one axis only).
        EXPECT_GT(z.area, c.area / 1.6) << c.name;
        EXPECT_LT(z.area, c.area * 1.1) << c.name;
        for (int levels = 1; levels <= 4; ++levels) {
            CriteriaOptions o;
            o.levels = levels;
            const RefineOutput out = refine(c.grid, evaluateCriteria(c.grid, c.ls.get(), o), {});
            const SizeEstimate e = estimateSurfaceRefinement(c.grid, levels, z.area);
            const double ratio = e.hexes / double(out.mesh.hexCount());
            EXPECT_GT(ratio, 0.5) << c.name << " at " << levels << " levels: " << out.mesh.hexCount() << " hexes";
            EXPECT_LT(ratio, 2.0) << c.name << " at " << levels << " levels: " << out.mesh.hexCount() << " hexes";
        }
    }
}

// The estimate every criterion gives before it marks any cell (from the level each
// sample or feature voxel asks for) is within a factor 3 of the mesh the marks then make:
// curvature on a sphere, thickness on a thin box, a feature (fog) grid, and the surface,
// over several level counts. Marking is what grows with the levels, so this is what lets
// a run be refused before it costs anything.
TEST(Limits, CriteriaEstimateBeforeMarkingIsWithinAFactorThreeOfTheMesh) {
    auto fog = FloatGrid::create(0.f);
    fog->setTransform(openvdb::math::Transform::createLinearTransform(0.05));
    for (int k = -8; k <= 8; ++k)
        for (int j = -8; j <= 8; ++j)
            for (int i = -8; i <= 8; ++i) {
                const double r = std::sqrt(double(i * i + j * j + k * k)) / 8;
                if (r < 1) fog->tree().setValue(openvdb::Coord(i, j, k), float(1 - r));
            }
    struct Case {
        const char* name;
        FloatGrid::Ptr ls;
        CriteriaOptions o;
        GridSpec grid;
    };
    std::vector<Case> cases;
    for (int levels : {2, 4}) {
        CriteriaOptions curvature;
        curvature.surface = false;
        curvature.curvature = true;
        curvature.curvatureCells = 40;
        curvature.levels = levels;
        cases.push_back({"curvature", sphere(0.8, Vec3d(0.05, -0.03, 0.02), 0.02), curvature, gridAround(-1.0, 1.0, 0.25)});
        CriteriaOptions thickness = curvature;
        thickness.curvature = false;
        thickness.thickness = true;
        thickness.thicknessCells = 4;
        cases.push_back({"thickness", box(Vec3d(-0.7, -0.5, -0.06), Vec3d(0.6, 0.5, 0.06), 0.01), thickness,
                         gridAround(-0.9, 0.9, 0.2)});
        CriteriaOptions surface;
        surface.levels = levels;
        cases.push_back({"surface", sphere(0.7, Vec3d(0.0, 0.03, -0.02), 0.02), surface, gridAround(-1.0, 1.0, 0.25)});
    }
    for (std::vector<double> t : {std::vector<double>{0.3, 0.6}, std::vector<double>{0.2, 0.4, 0.6, 0.8}}) {
        CriteriaOptions feature;
        feature.levels = 0;
        feature.feature = fog.get();
        feature.featureThresholds = t;
        cases.push_back({"feature", nullptr, feature, gridAround(-0.5, 0.5, 0.125)});
    }
    for (Case& c : cases) {
        double estimate = -1;
        c.o.beforeMarking = [&](const std::vector<double>& split) {
            EXPECT_EQ(estimate, -1) << "called twice";
            estimate = estimateFromSplitCells(c.grid, split).hexes;
        };
        const RefinementTargets t = evaluateCriteria(c.grid, c.ls.get(), c.o);
        const std::string what = std::string(c.name) + " at " + std::to_string(t.levels()) + " levels";
        ASSERT_GE(t.levels(), 2) << what;  // something deep enough to estimate
        const double hexes = double(refine(c.grid, t, {}).mesh.hexCount());
        EXPECT_GT(estimate / hexes, 1 / 3.0) << what << ": " << hexes << " hexes, estimated " << estimate;
        EXPECT_LT(estimate / hexes, 3.0) << what << ": " << hexes << " hexes, estimated " << estimate;
    }
    // A refusal thrown from the check stops the criteria before any marking.
    CriteriaOptions deep;
    deep.levels = 12;
    deep.beforeMarking = [](const std::vector<double>& split) {
        EXPECT_EQ(split.size(), 12u);
        throw InputError("refused");
    };
    const GridSpec g = gridAround(-1.0, 1.0, 0.25);
    EXPECT_THROW(evaluateCriteria(g, sphere(0.8, Vec3d(0, 0, 0), 0.02).get(), deep), InputError);
}

// Two kept cells that share only an edge make one non-manifold edge (two segments
// when they are stacked twice); a solid block or the whole box makes none.
TEST(FeModel, NonManifoldEdgesAreWhereKeptHexesMeetAlongAnEdgeOnly) {
    for (int layers : {1, 2}) {
        GridSpec g;
        g.dims = {2, 2, layers};
        const RefineOutput out = refine(g, Int32Tree(0), {});
        ASSERT_EQ(out.mesh.hexCount(), size_t(4 * layers));
        const int64_t unit = int64_t(1) << out.mesh.unitShift;
        auto cellOf = [&](size_t h, int a) {
            int64_t lo = INT64_MAX;
            for (uint32_t n : out.mesh.hexes[h]) lo = std::min(lo, out.mesh.nodes[n][a]);
            return lo / unit;
        };
        std::vector<uint8_t> diagonal(out.mesh.hexCount()), block(out.mesh.hexCount());
        for (size_t h = 0; h < out.mesh.hexCount(); ++h) {
            diagonal[h] = uint8_t(cellOf(h, 0) == cellOf(h, 1));
            block[h] = uint8_t(cellOf(h, 0) == 0);
        }
        const FeModel d = buildFeModel(out.mesh, out.scaledJacobian, diagonal, Keep::Inside, BlockMode::Level);
        const NonManifoldEdges nm = nonManifoldEdges(d);
        EXPECT_EQ(nm.count, uint64_t(layers));
        for (uint32_t n : nm.where) {  // on the line x = y = 1 (base cells)
            EXPECT_EQ(d.mesh.nodes[n].x, unit);
            EXPECT_EQ(d.mesh.nodes[n].y, unit);
        }
        EXPECT_EQ(nonManifoldEdges(buildFeModel(out.mesh, out.scaledJacobian, block, Keep::Inside, BlockMode::Level)).count,
                  0u);
        EXPECT_EQ(nonManifoldEdges(buildFeModel(out.mesh, out.scaledJacobian, {}, Keep::All, BlockMode::Level)).count, 0u);
    }
}
