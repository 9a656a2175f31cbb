#include "core/criteria.h"

#include <openvdb/math/Stencils.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/Filter.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/combinable.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

#include "core/level_set.h"
#include "core/regions.h"

namespace hexrefine {

namespace {

// Marks, per level, of the finest level a sample asks to split (r - 1 for level r).
struct LevelMarksLocal {
    std::vector<MaskTree> trees;
    std::vector<std::unique_ptr<openvdb::tree::ValueAccessor<MaskTree>>> acc;
    std::vector<int64_t> samples;
    double minRadius = 1e300, minThickness = 1e300;
    int64_t count = 0;
    explicit LevelMarksLocal(int N) : trees(size_t(N)), samples(size_t(N) + 1, 0) {
        for (auto& t : trees) acc.push_back(std::make_unique<openvdb::tree::ValueAccessor<MaskTree>>(t));
    }
};

class CellMarker {
public:
    CellMarker(const GridSpec& g, int N) : g_(g), N_(N) {}

    // Level-(r-1) cells overlapping the world box [lo, hi].
    void mark(LevelMarksLocal& m, int r, const openvdb::Vec3d& lo, const openvdb::Vec3d& hi) const {
        if (r <= 0) return;
        r = std::min(r, N_);
        const int L = r - 1;
        const double h = g_.cellSize / double(int64_t(1) << L);
        int64_t a[3], b[3];
        for (int k = 0; k < 3; ++k) {
            const int64_t n = g_.dims[size_t(k)] << L;
            // Clamped as doubles: a sample far outside a user-placed grid must not overflow int64.
            const double top = double(n - 1);
            a[k] = int64_t(std::clamp(std::floor((lo[k] - g_.origin[size_t(k)]) / h), 0.0, top + 1));
            b[k] = int64_t(std::clamp(std::floor((hi[k] - g_.origin[size_t(k)]) / h), -1.0, top));
            if (a[k] > b[k]) return;
        }
        const int64_t vol = (b[0] - a[0] + 1) * (b[1] - a[1] + 1) * (b[2] - a[2] + 1);
        if (vol > 64) {
            m.trees[size_t(L)].fill(CoordBBox(Coord(int(a[0]), int(a[1]), int(a[2])), Coord(int(b[0]), int(b[1]), int(b[2]))),
                                    true, true);
            return;
        }
        for (int64_t z = a[2]; z <= b[2]; ++z)
            for (int64_t y = a[1]; y <= b[1]; ++y)
                for (int64_t x = a[0]; x <= b[0]; ++x) m.acc[size_t(L)]->setValueOn(Coord(int(x), int(y), int(z)));
    }

private:
    const GridSpec& g_;
    int N_;
};

int levelFor(double cellsNeeded, double baseSize, double length, int N) {
    // Smallest L with baseSize / 2^L <= length / cellsNeeded.
    if (!(length > 0) || !std::isfinite(length)) return 0;
    const double ratio = cellsNeeded * baseSize / length;
    if (ratio <= 1) return 0;
    return std::min(N, int(std::ceil(std::log2(ratio) - 1e-12)));
}

}  // namespace

RefinementTargets evaluateCriteria(const GridSpec& grid, const openvdb::FloatGrid* ls, const CriteriaOptions& opt,
                                   CriteriaReport* report) {
    const int lsLevels = ls && (opt.surface || opt.curvature || opt.thickness) ? opt.levels : 0;
    const int N = std::max(lsLevels, opt.feature ? int(opt.featureThresholds.size()) : 0);
    RefinementTargets out;
    CriteriaReport rep;
    rep.samplesPerLevel.assign(size_t(N) + 1, 0);
    if (N == 0) {
        if (report) *report = rep;
        return out;
    }
    const CellMarker marker(grid, N);
    tbb::enumerable_thread_specific<LevelMarksLocal> locals([N] { return LevelMarksLocal(N); });

    // Curvature is measured on a copy smoothed at the scale of a voxel (half the finest
    // cell): a level set made from a faceted surface has a crease at every facet edge,
    // whose curvature is noise at any cell size. The 3^3 kernel plus the stencil stay
    // within 3 voxels of the surface, inside any level set's band.
    openvdb::FloatGrid::Ptr smooth;
    if (ls && lsLevels > 0 && opt.curvature) {
        smooth = ls->deepCopy();
        openvdb::tools::Filter<openvdb::FloatGrid> filter(*smooth);  // values only: no renormalisation
        filter.gaussian(1, 1);
    }
    if (ls && lsLevels > 0) {
        const double v = ls->voxelSize()[0];
        const auto& xf = ls->transform();
        // Thicker than M base cells never needs refining: walk no further.
        const double maxDepth = opt.thickness ? opt.thicknessCells * grid.cellSize + v : 0.0;
        openvdb::tree::LeafManager<const openvdb::FloatTree> lm(ls->tree());
        tbb::parallel_for(lm.leafRange(), [&](const auto& range) {
            LevelMarksLocal& m = locals.local();
            auto acc = ls->getConstAccessor();
            openvdb::math::CurvatureStencil<openvdb::FloatGrid> curv(smooth ? *smooth : *ls);
            openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> sampler(acc, xf);
            for (auto leaf = range.begin(); leaf; ++leaf)
                for (auto it = leaf->cbeginValueOn(); it; ++it) {
                    const float v0 = *it;
                    if (std::abs(v0) > 2 * v) continue;
                    const Coord c = it.getCoord();
                    forEachZeroCrossing(acc, c, v0, [&](const Coord& n, float v1, const openvdb::Vec3d& ip) {
                        const openvdb::Vec3d x = xf.indexToWorld(ip);
                        const Coord near = std::abs(v0) <= std::abs(v1) ? c : n;
                        int r = opt.surface ? lsLevels : 0;
                        if (opt.curvature) {
                            curv.moveTo(near);
                            const auto k = curv.principalCurvatures();
                            double kmax = std::max(std::abs(double(k.first)), std::abs(double(k.second)));
                            if (!std::isfinite(kmax)) kmax = std::abs(double(curv.meanCurvature()));
                            if (kmax > 0) {
                                const double R = 1.0 / kmax;
                                m.minRadius = std::min(m.minRadius, R);
                                r = std::max(r, levelFor(opt.curvatureCells, grid.cellSize, R, lsLevels));
                            }
                        }
                        if (opt.thickness) {
                            // Inward normal from central differences at the sample's voxel.
                            openvdb::Vec3d gr;
                            for (int k = 0; k < 3; ++k) {
                                Coord p = near, q = near;
                                p[k] += 1;
                                q[k] -= 1;
                                gr[k] = double(acc.getValue(p) - acc.getValue(q)) / (2 * v);
                            }
                            if (gr.length() > 0) {
                                gr.normalize();
                                // Walk inward until the level set turns positive again:
                                // the distance to the opposite surface along the normal.
                                double prevS = 0, prevV = -1e-30;
                                for (double s = 0.5 * v; s <= maxDepth; s += 0.5 * v) {
                                    const double val = double(sampler.wsSample(x - s * gr));
                                    if (val > 0) {
                                        const double thickness = prevS + (s - prevS) * (-prevV) / (val - prevV);
                                        m.minThickness = std::min(m.minThickness, thickness);
                                        r = std::max(r, levelFor(opt.thicknessCells, grid.cellSize, thickness, lsLevels));
                                        break;
                                    }
                                    prevS = s;
                                    prevV = val;
                                }
                            }
                        }
                        ++m.count;
                        ++m.samples[size_t(r)];
                        const openvdb::Vec3d half(0.5 * v);
                        marker.mark(m, r, x - half, x + half);
                    });
                }
        });
    }

    int64_t featureVoxels = 0;
    if (opt.feature && !opt.featureThresholds.empty()) {
        const openvdb::FloatGrid& fg = *opt.feature;
        const auto& xf = fg.transform();
        auto levelOf = [&](float value) {
            int r = 0;
            for (double t : opt.featureThresholds)
                if (double(value) >= t) ++r;
            return r;
        };
        auto boxOf = [&](const CoordBBox& b, openvdb::Vec3d& lo, openvdb::Vec3d& hi) {
            lo = xf.indexToWorld(b.min().asVec3d() - openvdb::Vec3d(0.5));
            hi = xf.indexToWorld(b.max().asVec3d() + openvdb::Vec3d(0.5));
            for (int k = 0; k < 3; ++k)
                if (lo[k] > hi[k]) std::swap(lo[k], hi[k]);
        };
        openvdb::tree::LeafManager<const openvdb::FloatTree> lm(fg.tree());
        tbb::combinable<int64_t> count([] { return int64_t(0); });
        tbb::parallel_for(lm.leafRange(), [&](const auto& range) {
            LevelMarksLocal& m = locals.local();
            for (auto leaf = range.begin(); leaf; ++leaf)
                for (auto it = leaf->cbeginValueOn(); it; ++it) {
                    const int r = levelOf(*it);
                    if (!r) continue;
                    openvdb::Vec3d lo, hi;
                    boxOf(CoordBBox(it.getCoord(), it.getCoord()), lo, hi);
                    // Shrink by a hair so a voxel that only touches a cell face does not mark it.
                    const openvdb::Vec3d eps(1e-9 * grid.cellSize);
                    marker.mark(m, r, lo + eps, hi - eps);
                    ++count.local();
                }
        });
        // Active tiles (large constant regions), without walking the voxels again.
        LevelMarksLocal& m = locals.local();
        auto it = fg.tree().cbeginValueOn();
        it.setMaxDepth(openvdb::FloatTree::ValueOnCIter::LEAF_DEPTH - 1);
        for (; it; ++it) {
            const int r = levelOf(*it);
            if (!r) continue;
            CoordBBox b;
            it.getBoundingBox(b);
            openvdb::Vec3d lo, hi;
            boxOf(b, lo, hi);
            const openvdb::Vec3d eps(1e-9 * grid.cellSize);
            marker.mark(m, r, lo + eps, hi - eps);
            count.local() += int64_t(b.volume());
        }
        featureVoxels = count.combine([](int64_t a, int64_t b) { return a + b; });
    }

    // Merge, then every level splits the parents of what the finer levels split.
    std::vector<MaskTree::Ptr> marks(static_cast<size_t>(N));
    for (auto& t : marks) t = std::make_shared<MaskTree>(false);
    double minR = 1e300, minT = 1e300;
    for (LevelMarksLocal& m : locals) {
        for (int L = 0; L < N; ++L) marks[size_t(L)]->topologyUnion(m.trees[size_t(L)]);
        for (int L = 0; L <= N; ++L) rep.samplesPerLevel[size_t(L)] += m.samples[size_t(L)];
        rep.surfaceSamples += m.count;
        minR = std::min(minR, m.minRadius);
        minT = std::min(minT, m.minThickness);
    }
    out.split.resize(size_t(N));
    out.split[size_t(N - 1)] = marks[size_t(N - 1)];
    for (int L = N - 2; L >= 0; --L) {
        auto t = downsample(*out.split[size_t(L + 1)]);
        t->topologyUnion(*marks[size_t(L)]);
        out.split[size_t(L)] = t;
    }
    // Drop empty trailing levels (a criterion that never asked that deep).
    while (!out.split.empty() && out.split.back()->empty()) out.split.pop_back();
    rep.featureVoxels = featureVoxels;
    rep.minCurvatureRadius = minR < 1e300 ? minR : 0;
    rep.minThickness = minT < 1e300 ? minT : 0;
    if (report) *report = rep;
    return out;
}

}  // namespace hexrefine
