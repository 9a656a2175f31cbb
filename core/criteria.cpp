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
    std::vector<int64_t> samplesInGrid;  // of those, the ones whose box reaches into the grid
    double minRadius = 1e300, minThickness = 1e300;
    int64_t count = 0;
    explicit LevelMarksLocal(int N) : trees(size_t(N)), samples(size_t(N) + 1, 0), samplesInGrid(size_t(N) + 1, 0) {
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

// Every surface sample of the level set, leaf by leaf in parallel, in a fixed order
// within each leaf: visit(leaf index, sample index in the leaf, the voxel nearer the
// surface, the sample's world position). makeVisitor() is called once per range of
// leaves, so a visitor can hold its own accessors and stencils.
template <typename MakeVisitor>
void forEachSample(const openvdb::FloatGrid& ls, const openvdb::tree::LeafManager<const openvdb::FloatTree>& lm,
                   const CoordBBox* owned, MakeVisitor&& makeVisitor) {
    const double v = ls.voxelSize()[0];
    const auto& xf = ls.transform();
    tbb::parallel_for(lm.leafRange(), [&](const auto& range) {
        auto visit = makeVisitor();
        auto acc = ls.getConstAccessor();
        for (auto leaf = range.begin(); leaf; ++leaf) {
            uint32_t k = 0;
            for (auto it = leaf->cbeginValueOn(); it; ++it) {
                const float v0 = *it;
                if (std::abs(v0) > 2 * v) continue;
                const Coord c = it.getCoord();
                if (owned && !owned->isInside(c)) continue;
                forEachZeroCrossing(acc, c, v0, [&](const Coord& n, float v1, const openvdb::Vec3d& ip) {
                    visit(leaf.pos(), k++, std::abs(v0) <= std::abs(v1) ? c : n, xf.indexToWorld(ip));
                });
            }
        }
    });
}

// The feature grid's active voxels and tiles with the level their value asks for (> 0),
// as index boxes: visit(r, box). Voxels in parallel over leaves, then tiles.
template <typename Visit>
void forEachFeatureBox(const openvdb::FloatGrid& fg, const std::vector<double>& thresholds, const CoordBBox* owned,
                       Visit&& visit) {
    auto levelOf = [&](float value) {
        int r = 0;
        for (double t : thresholds)
            if (double(value) >= t) ++r;
        return r;
    };
    openvdb::tree::LeafManager<const openvdb::FloatTree> lm(fg.tree());
    tbb::parallel_for(lm.leafRange(), [&](const auto& range) {
        for (auto leaf = range.begin(); leaf; ++leaf)
            for (auto it = leaf->cbeginValueOn(); it; ++it)
                if (const int r = levelOf(*it))
                    if (!owned || owned->isInside(it.getCoord())) visit(r, CoordBBox(it.getCoord(), it.getCoord()));
    });
    // Active tiles (large constant regions), without walking the voxels again.
    auto it = fg.tree().cbeginValueOn();
    it.setMaxDepth(openvdb::FloatTree::ValueOnCIter::LEAF_DEPTH - 1);
    for (; it; ++it)
        if (const int r = levelOf(*it)) {
            CoordBBox b;
            it.getBoundingBox(b);
            if (owned) b.intersect(*owned);  // a share's part of it: the parts mark what the tile marks
            if (!b.empty()) visit(r, b);
        }
}

// Cells of size h a world box of side s overlaps, over a set of such boxes (samples on a
// surface, or voxels of a feature): a box marks about ((s + h) / h)^3 cells, but a
// surface's samples lie about s / 1.2 apart, so their boxes overlap into a slab (s + h)
// thick over an area of about s^2 / 1.5 per sample: s^2 (s + h) / 1.5 h^3 per sample.
// Feature voxels tile space: (s / h)^3 each when they are larger than the cells.
double sampleCells(double s, double h) { return s * s * (s + h) / (1.5 * h * h * h); }
double featureVoxelCells(double s, double h) { return s >= h ? std::pow(s / h, 3) : std::pow(s / h, 2); }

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

    // Phase 1: the level each surface sample asks for (stencils and rays, the costly part),
    // kept per leaf in walk order. Marking is what grows with the levels, so the size
    // is checked between the two.
    std::vector<std::vector<uint8_t>> sampleLevel;  // [leaf][sample]
    std::unique_ptr<openvdb::tree::LeafManager<const openvdb::FloatTree>> lm;
    if (ls && lsLevels > 0) {
        // Curvature is measured on a copy smoothed at the scale of a voxel (half the
        // finest cell): a level set made from a faceted surface has a crease at every
        // facet edge, whose curvature is noise at any cell size. The 3^3 kernel plus the
        // stencil stay within 3 voxels of the surface, inside any level set's band.
        openvdb::FloatGrid::Ptr smooth;
        if (opt.curvature) {
            smooth = ls->deepCopy();
            openvdb::tools::Filter<openvdb::FloatGrid> filter(*smooth);  // values only: no renormalisation
            filter.gaussian(1, 1);
        }
        const double v = ls->voxelSize()[0];
        // Thicker than M base cells never needs refining: walk no further.
        const double maxDepth = opt.thickness ? opt.thicknessCells * grid.cellSize + v : 0.0;
        lm = std::make_unique<openvdb::tree::LeafManager<const openvdb::FloatTree>>(ls->tree());
        sampleLevel.resize(lm->leafCount());
        // A visitor's accessors and stencil; on the heap, as the sampler points at the accessor.
        struct Probes {
            openvdb::FloatGrid::ConstAccessor acc;
            openvdb::math::CurvatureStencil<openvdb::FloatGrid> curv;
            openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> sampler;
            Probes(const openvdb::FloatGrid& g, const openvdb::FloatGrid& curvatureOf)
                : acc(g.getConstAccessor()), curv(curvatureOf), sampler(acc, g.transform()) {}
        };
        forEachSample(*ls, *lm, opt.ownedVoxels, [&] {
            return [&, p = std::make_unique<Probes>(*ls, smooth ? *smooth : *ls),
                    m = &locals.local()](size_t leaf, uint32_t, const Coord& near, const openvdb::Vec3d& x) {
                auto& acc = p->acc;
                auto& curv = p->curv;
                auto& sampler = p->sampler;
                int r = opt.surface ? lsLevels : 0;
                if (opt.curvature) {
                    curv.moveTo(near);
                    const auto k = curv.principalCurvatures();
                    double kmax = std::max(std::abs(double(k.first)), std::abs(double(k.second)));
                    if (!std::isfinite(kmax)) kmax = std::abs(double(curv.meanCurvature()));
                    if (kmax > 0) {
                        const double R = 1.0 / kmax;
                        m->minRadius = std::min(m->minRadius, R);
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
                                m->minThickness = std::min(m->minThickness, thickness);
                                r = std::max(r, levelFor(opt.thicknessCells, grid.cellSize, thickness, lsLevels));
                                break;
                            }
                            prevS = s;
                            prevV = val;
                        }
                    }
                }
                ++m->count;
                ++m->samples[size_t(r)];
                bool inGrid = true;
                for (int k = 0; k < 3; ++k) {
                    const double lo = grid.origin[size_t(k)] - 0.5 * v;
                    inGrid = inGrid && x[k] >= lo && x[k] <= lo + double(grid.dims[size_t(k)]) * grid.cellSize + v;
                }
                m->samplesInGrid[size_t(r)] += inGrid;
                sampleLevel[leaf].push_back(uint8_t(r));
            };
        });
    }
    tbb::combinable<std::vector<int64_t>> featurePerLevel([N] { return std::vector<int64_t>(size_t(N) + 1, 0); });
    if (opt.feature && !opt.featureThresholds.empty())
        forEachFeatureBox(*opt.feature, opt.featureThresholds, opt.ownedFeatureVoxels, [&](int r, const CoordBBox& b) {
            featurePerLevel.local()[size_t(r)] += int64_t(b.volume());
        });
    std::vector<int64_t> featureVoxelsAt =
        featurePerLevel.combine([](std::vector<int64_t> a, const std::vector<int64_t>& b) {
            for (size_t i = 0; i < a.size(); ++i) a[i] += b[i];
            return a;
        });
    std::vector<int64_t> inGridPerLevel(size_t(N) + 1, 0);
    for (LevelMarksLocal& m : locals) {
        for (int L = 0; L <= N; ++L) rep.samplesPerLevel[size_t(L)] += m.samples[size_t(L)];
        for (int L = 0; L <= N; ++L) inGridPerLevel[size_t(L)] += m.samplesInGrid[size_t(L)];
        rep.surfaceSamples += m.count;
    }
    if (opt.sumOverRanks) {  // the shares' counts: the whole run's, on every rank
        std::vector<int64_t> all;
        for (auto* v : {&rep.samplesPerLevel, &inGridPerLevel}) all.insert(all.end(), v->begin(), v->end());
        all.insert(all.end(), featureVoxelsAt.begin(), featureVoxelsAt.end());
        all.push_back(rep.surfaceSamples);
        opt.sumOverRanks(all);
        size_t i = 0;
        for (auto* v : {&rep.samplesPerLevel, &inGridPerLevel})
            for (int64_t& x : *v) x = all[i++];
        for (int64_t& x : featureVoxelsAt) x = all[i++];
        rep.surfaceSamples = all[i];
    }
    if (opt.beforeMarking) {
        // Cells each level will split: a sample (or feature voxel) asking for level r
        // splits level-L cells for every L < r.
        std::vector<double> split(size_t(N), 0.0);
        int64_t samples = 0, voxels = 0;
        for (int L = N - 1; L >= 0; --L) {
            samples += inGridPerLevel[size_t(L) + 1];
            voxels += featureVoxelsAt[size_t(L) + 1];
            const double h = grid.cellSize / double(int64_t(1) << L);
            if (samples) split[size_t(L)] += double(samples) * sampleCells(ls->voxelSize()[0], h);
            if (voxels) split[size_t(L)] += double(voxels) * featureVoxelCells(opt.feature->voxelSize()[0], h);
        }
        opt.beforeMarking(split);
    }

    // Phase 2: marking, each sample at the level phase 1 found.
    if (lm) {
        const double v = ls->voxelSize()[0];
        forEachSample(*ls, *lm, opt.ownedVoxels, [&] {
            return [&, m = &locals.local()](size_t leaf, uint32_t k, const Coord&, const openvdb::Vec3d& x) {
                const openvdb::Vec3d half(0.5 * v);
                marker.mark(*m, sampleLevel[leaf][k], x - half, x + half);
            };
        });
        std::vector<std::vector<uint8_t>>().swap(sampleLevel);
    }
    int64_t featureVoxels = 0;
    for (size_t r = 1; r < featureVoxelsAt.size(); ++r) featureVoxels += featureVoxelsAt[r];
    if (opt.feature && !opt.featureThresholds.empty()) {
        const auto& xf = opt.feature->transform();
        forEachFeatureBox(*opt.feature, opt.featureThresholds, opt.ownedFeatureVoxels, [&](int r, const CoordBBox& b) {
            openvdb::Vec3d lo = xf.indexToWorld(b.min().asVec3d() - openvdb::Vec3d(0.5));
            openvdb::Vec3d hi = xf.indexToWorld(b.max().asVec3d() + openvdb::Vec3d(0.5));
            for (int k = 0; k < 3; ++k)
                if (lo[k] > hi[k]) std::swap(lo[k], hi[k]);
            // Shrink by a hair so a voxel that only touches a cell face does not mark it.
            const openvdb::Vec3d eps(1e-9 * grid.cellSize);
            marker.mark(locals.local(), r, lo + eps, hi - eps);
        });
    }

    // Merge, then every level splits the parents of what the finer levels split.
    std::vector<MaskTree::Ptr> marks(static_cast<size_t>(N));
    for (auto& t : marks) t = std::make_shared<MaskTree>(false);
    double minR = 1e300, minT = 1e300;
    for (LevelMarksLocal& m : locals) {
        for (int L = 0; L < N; ++L) marks[size_t(L)]->topologyUnion(m.trees[size_t(L)]);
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
    if (opt.minOverRanks) {
        std::vector<double> m{minR, minT};
        opt.minOverRanks(m);
        minR = m[0], minT = m[1];
    }
    rep.featureVoxels = featureVoxels;
    rep.minCurvatureRadius = minR < 1e300 ? minR : 0;
    rep.minThickness = minT < 1e300 ? minT : 0;
    if (report) *report = rep;
    return out;
}

}  // namespace hexrefine
