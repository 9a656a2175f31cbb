// A volume read in shares (dist/volume_share.h) gives the whole volume's figures: on
// random CSG level sets and feature grids with tiles, split among 2 to 5 thread
// "ranks", each holding only its slab grown by the stated ghost (clipped as OpenVDB's
// clipped read clips), the reduced zero crossing, active box and defects, and the
// criteria's targets and counts, equal the one-rank run's exactly.
#include <gtest/gtest.h>
#include <openvdb/tools/Composite.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <limits>
#include <mutex>
#include <random>

#include "core/criteria.h"
#include "core/level_set.h"
#include "dist/thread_comm.h"
#include "dist/volume_share.h"

using namespace hexrefine;
using openvdb::Coord;
using openvdb::CoordBBox;
using openvdb::FloatGrid;

namespace {

struct Case {
    FloatGrid::Ptr ls, feature;
    CriteriaOptions co;
    GridSpec grid;
    int ranks = 2;
};

// A union of 2-4 balls minus a smaller one (thin walls and curvature), and a fog of a few
// blobs with constant tiles, on a seed.
Case randomCase(uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-1.f, 1.f);
    const float voxel = 0.05f;
    Case c;
    c.ls = openvdb::tools::createLevelSetSphere<FloatGrid>(0.6f + 0.3f * u(rng), openvdb::Vec3f(0), voxel);
    for (int k = 0, n = 1 + int(rng() % 3); k < n; ++k) {
        auto b = openvdb::tools::createLevelSetSphere<FloatGrid>(0.3f + 0.2f * u(rng),
                                                                openvdb::Vec3f(u(rng), u(rng), u(rng)), voxel);
        openvdb::tools::csgUnion(*c.ls, *b);
    }
    if (rng() % 2) {
        auto hole = openvdb::tools::createLevelSetSphere<FloatGrid>(0.45f, openvdb::Vec3f(0.1f * u(rng)), voxel);
        openvdb::tools::csgDifference(*c.ls, *hole);
    }
    c.feature = FloatGrid::create(0.f);
    c.feature->setTransform(openvdb::math::Transform::createLinearTransform(rng() % 2 ? 0.04 : 0.5));
    const int span = c.feature->voxelSize()[0] < 0.1 ? 30 : 3;
    for (int k = 0; k < 3; ++k) {
        const Coord at(int(u(rng) * span), int(u(rng) * span), int(u(rng) * span));
        c.feature->tree().fill(CoordBBox(at, at.offsetBy(int(rng() % 20))), 0.3f + 0.7f * float(rng() % 100) / 100.f);
    }
    c.feature->tree().fill(CoordBBox(Coord(-8), Coord(15)), 0.9f);  // 8^3-aligned: a tile at the leaves' parent
    c.co.levels = 1 + int(rng() % 3);
    c.co.surface = rng() % 3 == 0;  // else it asks every sample for the deepest level, and hides the others
    c.co.curvature = rng() % 2;
    c.co.thickness = rng() % 2;
    c.co.curvatureCells = 2 + double(rng() % 4);
    c.co.thicknessCells = 1 + double(rng() % 3);
    c.co.featureThresholds = {0.4, 0.8};
    c.grid.cellSize = 0.25 + 0.05 * double(rng() % 4);
    c.grid.origin = {-1.6, -1.6, -1.6};
    const int64_t n = int64_t(3.2 / c.grid.cellSize) + 1;
    c.grid.dims = {n, n, n};
    c.ranks = 2 + int(rng() % 4);
    return c;
}

// The share's part of a grid, as the clipped read leaves it.
FloatGrid::Ptr clipped(const FloatGrid& g, const dist::VolumeShare& share) {
    FloatGrid::Ptr out = g.deepCopy();
    out->tree().clip(share.read);
    return out;
}

int64_t voxelsOf(const MaskTree& t) {
    MaskTree copy(t);
    copy.voxelizeActiveTiles();
    return int64_t(copy.activeVoxelCount());
}

// Same active voxels: same count, and the union adds none.
void expectSameVoxels(const MaskTree& a, const MaskTree& b) {
    MaskTree u(a);
    u.topologyUnion(b);
    EXPECT_EQ(voxelsOf(a), voxelsOf(b));
    EXPECT_EQ(voxelsOf(u), voxelsOf(a));
}

}  // namespace

TEST(VolumeShare, SharesGiveTheWholeGridsFigures) {
    for (uint32_t seed = 1; seed <= 40; ++seed) {
        SCOPED_TRACE("seed " + std::to_string(seed));
        Case c = randomCase(seed);
        const float nan = std::numeric_limits<float>::quiet_NaN();
        // NaNs in the band, active or not (dist/volume_share.h says which ones a share
        // cannot see: in leaves OpenVDB's clip prunes).
        int nans = 0, at = 0;
        if (seed % 3 == 0)
            for (auto leaf = c.ls->tree().beginLeaf(); leaf && nans < 3; ++leaf)
                if (!leaf->isEmpty() && !leaf->getValueMask().isOn() && (at++ * 7 + int(seed)) % 11 == 0) {
                    leaf->setValueOnly(openvdb::Index(seed * 37 % 512), nan);
                    ++nans;
                }
        const ZeroCrossing whole = zeroCrossing(*c.ls);
        const LevelSetDefects wholeDefects = levelSetDefects(*c.ls, nullptr);
        const CoordBBox wholeActive = c.feature->evalActiveVoxelBoundingBox();
        const double v = c.ls->voxelSize()[0];
        std::mutex m;
        dist::runRanks(c.ranks, [&](Comm& comm) {
            // Balanced by leaves on odd seeds, of equal width on even ones.
            const dist::LeafOrigins ll = dist::leafOriginsOf(*c.ls), fl = dist::leafOriginsOf(*c.feature);
            const dist::VolumeShare share = dist::volumeShare(c.ls->evalActiveVoxelBoundingBox(), comm.rank(), c.ranks, 1,
                                                              seed % 2 ? &ll : nullptr);
            const dist::VolumeShare fshare = dist::volumeShare(wholeActive, comm.rank(), c.ranks, 0, seed % 2 ? &fl : nullptr);
            const FloatGrid::Ptr ls = clipped(*c.ls, share), fog = clipped(*c.feature, fshare);
            const ZeroCrossing z = dist::zeroCrossingOverRanks(&comm, zeroCrossingOwned(*ls, share.owned), v);
            const LevelSetDefects d = dist::defectsOverRanks(&comm, levelSetDefects(*ls, &share.owned));
            const CoordBBox a = dist::boundsOverRanks(&comm, activeBoxWithin(*fog, fshare.owned));
            const LevelSetDefects f = dist::defectsOverRanks(&comm, levelSetDefects(*fog, &fshare.owned));
            std::lock_guard<std::mutex> lock(m);
            EXPECT_EQ(z.edges, whole.edges);
            EXPECT_EQ(z.area, whole.area);
            EXPECT_EQ(z.bounds.lo, whole.bounds.lo);
            EXPECT_EQ(z.bounds.hi, whole.bounds.hi);
            EXPECT_EQ(d.activeVoxels, wholeDefects.activeVoxels);
            EXPECT_EQ(d.nonFinite, wholeDefects.nonFinite);
            EXPECT_EQ(d.firstNonFinite, wholeDefects.firstNonFinite);
            EXPECT_EQ(a, wholeActive);
            EXPECT_EQ(f.activeVoxels, int64_t(c.feature->activeVoxelCount()));
        });
        EXPECT_EQ(wholeDefects.nonFinite, nans);
    }
}

TEST(VolumeShare, CriteriaOnSharesGiveTheWholeRunsTargets) {
    int withThickness = 0, withCurvature = 0, deep = 0;
    for (uint32_t seed = 1; seed <= 40; ++seed) {
        SCOPED_TRACE("seed " + std::to_string(seed));
        const Case c = randomCase(seed);
        CriteriaOptions co = c.co;
        co.feature = c.feature.get();
        CriteriaReport want;
        std::vector<double> wantSplit;
        co.beforeMarking = [&](const std::vector<double>& s) { wantSplit = s; };
        const RefinementTargets serial = evaluateCriteria(c.grid, c.ls.get(), co, &want);
        withThickness += co.thickness && !co.surface && want.minThickness > 0;
        withCurvature += co.curvature && !co.surface && want.minCurvatureRadius > 0;
        deep += serial.levels() >= 3;
        const double v = c.ls->voxelSize()[0];
        const int ghost = dist::levelSetGhostVoxels(co.curvature, co.thickness, co.thicknessCells, c.grid.cellSize, v);
        std::mutex m;
        dist::runRanks(c.ranks, [&](Comm& comm) {
            const dist::LeafOrigins ll = dist::leafOriginsOf(*c.ls), fl = dist::leafOriginsOf(*c.feature);
            const dist::VolumeShare share = dist::volumeShare(c.ls->evalActiveVoxelBoundingBox(), comm.rank(), c.ranks,
                                                              ghost, seed % 2 ? &ll : nullptr);
            const dist::VolumeShare fshare = dist::volumeShare(c.feature->evalActiveVoxelBoundingBox(), comm.rank(),
                                                               c.ranks, 0, seed % 2 ? &fl : nullptr);
            const FloatGrid::Ptr ls = clipped(*c.ls, share), fog = clipped(*c.feature, fshare);
            CriteriaOptions mine = c.co;
            mine.feature = fog.get();
            mine.ownedVoxels = &share.owned;
            mine.ownedFeatureVoxels = &fshare.owned;
            mine.sumOverRanks = [&](std::vector<int64_t>& x) { dist::sumOverRanks(&comm, x); };
            mine.minOverRanks = [&](std::vector<double>& x) { dist::minOverRanks(&comm, x); };
            std::vector<double> split;
            mine.beforeMarking = [&](const std::vector<double>& s) { split = s; };
            CriteriaReport got;
            const RefinementTargets part = evaluateCriteria(c.grid, ls.get(), mine, &got);
            const RefinementTargets all = dist::targetsOverRanks(&comm, part);
            std::lock_guard<std::mutex> lock(m);
            ASSERT_EQ(all.levels(), serial.levels());
            for (int L = 0; L < all.levels(); ++L) expectSameVoxels(*all.split[size_t(L)], *serial.split[size_t(L)]);
            EXPECT_EQ(split, wantSplit);
            EXPECT_EQ(got.surfaceSamples, want.surfaceSamples);
            EXPECT_EQ(got.featureVoxels, want.featureVoxels);
            EXPECT_EQ(got.samplesPerLevel, want.samplesPerLevel);
            EXPECT_EQ(got.minCurvatureRadius, want.minCurvatureRadius);
            EXPECT_EQ(got.minThickness, want.minThickness);
        });
    }
    EXPECT_GT(withThickness, 5);  // the cases do exercise the stencils, the rays and every level
    EXPECT_GT(withCurvature, 5);
    EXPECT_GT(deep, 5);
}

// The ghost the criteria need is the one stated: a share one voxel thinner than the
// thickness rays' reach gets other targets somewhere (so the test above would see it).
TEST(VolumeShare, AThinnerGhostChangesTheTargets) {
    int differ = 0;
    for (uint32_t seed = 1; seed <= 20; ++seed) {
        Case c = randomCase(seed);
        c.co.thickness = true;
        c.co.curvature = false;
        c.co.surface = false;
        c.co.thicknessCells = 3;
        const RefinementTargets serial = evaluateCriteria(c.grid, c.ls.get(), c.co);
        const double v = c.ls->voxelSize()[0];
        const int ghost = dist::levelSetGhostVoxels(false, true, c.co.thicknessCells, c.grid.cellSize, v);
        std::vector<int64_t> voxels(size_t(serial.levels()), 0);
        std::mutex m;
        bool same = true;
        dist::runRanks(c.ranks, [&](Comm& comm) {
            const dist::VolumeShare share =
                dist::volumeShare(c.ls->evalActiveVoxelBoundingBox(), comm.rank(), c.ranks, ghost / 4);
            const FloatGrid::Ptr ls = clipped(*c.ls, share);
            CriteriaOptions mine = c.co;
            mine.ownedVoxels = &share.owned;
            mine.sumOverRanks = [&](std::vector<int64_t>& x) { dist::sumOverRanks(&comm, x); };
            mine.minOverRanks = [&](std::vector<double>& x) { dist::minOverRanks(&comm, x); };
            const RefinementTargets all = dist::targetsOverRanks(&comm, evaluateCriteria(c.grid, ls.get(), mine));
            std::lock_guard<std::mutex> lock(m);
            if (all.levels() != serial.levels()) same = false;
            else
                for (int L = 0; L < all.levels(); ++L)
                    if (voxelsOf(*all.split[size_t(L)]) != voxelsOf(*serial.split[size_t(L)])) same = false;
        });
        differ += !same;
    }
    EXPECT_GT(differ, 0);
}
