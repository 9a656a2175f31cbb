#include "core/level_set.h"

#include <openvdb/tools/Interpolation.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/combinable.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/errors.h"
#include "core/surface_check.h"
#include "core/surface_level_set.h"

namespace hexrefine {

namespace {

std::string num(double v) {
    std::ostringstream o;
    o << v;
    return o.str();
}

std::string vec(const openvdb::Vec3d& v) {
    std::ostringstream o;
    o << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
    return o.str();
}

}  // namespace

openvdb::FloatGrid::Ptr levelSetFromTriangles(const std::vector<std::array<double, 3>>& points,
                                              const std::vector<std::array<uint32_t, 3>>& triangles,
                                              double voxelSize, double exteriorVoxels, double interiorVoxels,
                                              const SlabPlan* plan) {
    openvdb::initialize();
    if (!(voxelSize > 0) || !std::isfinite(voxelSize))
        throw InternalError("levelSetFromTriangles: voxel size " + std::to_string(voxelSize) + " is not positive and finite");
    // OpenVDB refuses a transform whose scale's cube is below 3 * Tolerance (ScaleMap).
    if (voxelSize * voxelSize * voxelSize < 3.0 * openvdb::math::Tolerance<double>::value()) {
        std::ostringstream o;
        o << "a level-set voxel of " << voxelSize << " is below OpenVDB's smallest (about 1.44e-5 in the mesh's units); "
          << "give the mesh in smaller units (e.g. millimetres instead of metres), or a larger --cell-size or fewer --levels";
        throw InputError(o.str());
    }
    // Index space relative to a lattice point near the surface: float index coordinates
    // then stay small (a model at 1e6 would otherwise lose all detail to float steps).
    std::array<double, 3> lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
    for (const auto& t : triangles)
        for (uint32_t v : t)
            for (int a = 0; a < 3; ++a) {
                lo[size_t(a)] = std::min(lo[size_t(a)], points[v][size_t(a)]);
                hi[size_t(a)] = std::max(hi[size_t(a)], points[v][size_t(a)]);
            }
    // OpenVDB places voxels by origin + index * voxel in double precision: far from the
    // origin in voxels (2^40 keeps 12 bits below a voxel) neighbours would collide.
    double farthest = 0;
    for (int a = 0; a < 3 && !triangles.empty(); ++a)
        farthest = std::max({farthest, std::abs(lo[size_t(a)]), std::abs(hi[size_t(a)])});
    if (farthest / voxelSize > std::ldexp(1.0, 40)) {
        std::ostringstream o;
        o << "the surface lies " << farthest << " from the origin, " << farthest / voxelSize << " level-set voxels of "
          << voxelSize << ": too far for double precision to place them (at most 2^40 voxels); move the model nearer "
          << "the origin, or use a larger --cell-size";
        throw InputError(o.str());
    }
    openvdb::Vec3d origin(0.0);
    for (int a = 0; a < 3 && !triangles.empty(); ++a) {
        origin[a] = std::floor(lo[size_t(a)] / voxelSize) * voxelSize;
        if ((hi[size_t(a)] - origin[a]) / voxelSize > double(1 << 28)) {
            std::ostringstream o;
            o << "the surface spans " << (hi[size_t(a)] - lo[size_t(a)]) / voxelSize << " level-set voxels of " << voxelSize
              << " along " << "xyz"[a] << ", beyond OpenVDB's index range; use a larger --cell-size or fewer --levels";
            throw InputError(o.str());
        }
    }
    auto xform = openvdb::math::Transform::createLinearTransform(voxelSize);
    xform->postTranslate(origin);
    std::vector<openvdb::Vec3s> pts(points.size());
    for (size_t i = 0; i < points.size(); ++i)
        pts[i] = openvdb::Vec3s(float((points[i][0] - origin[0]) / voxelSize), float((points[i][1] - origin[1]) / voxelSize),
                                float((points[i][2] - origin[2]) / voxelSize));
    // Repeated triangles change no distance; thousands of coincident copies would each
    // be voxelised again.
    const std::vector<uint8_t> repeated = repeatedTriangles(points, triangles);
    std::vector<openvdb::Vec3I> tris;
    tris.reserve(triangles.size());
    for (size_t i = 0; i < triangles.size(); ++i)
        if (!repeated[i]) tris.push_back(openvdb::Vec3I(triangles[i][0], triangles[i][1], triangles[i][2]));
    std::optional<SurfaceSlabs> slabs;
    if (plan) {
        // The index box the band can reach (3 voxels and OpenVDB's flood of 1 more) and
        // the leaves that balance the slabs: the work is the band's voxels, which follow
        // the surface's area, so each triangle is cut into k^2 equal parts of at most a
        // leaf's face (64 voxels^2) and each part's centroid counts (a small triangle once).
        openvdb::CoordBBox active;
        std::vector<std::array<int32_t, 3>> leaves;
        leaves.reserve(tris.size());
        for (const auto& t : tris) {
            const openvdb::Vec3d p0(pts[t[0]]), e1 = openvdb::Vec3d(pts[t[1]]) - p0, e2 = openvdb::Vec3d(pts[t[2]]) - p0;
            for (int v = 0; v < 3; ++v) {
                const openvdb::Vec3d p(pts[t[v]]);
                active.expand(openvdb::Coord::floor(p) - openvdb::Coord(4));
                active.expand(openvdb::Coord::ceil(p) + openvdb::Coord(4));
            }
            const double area = 0.5 * e1.cross(e2).length();
            const int k = std::isfinite(area) ? int(std::clamp(std::ceil(std::sqrt(area / 64.0)), 1.0, 1024.0)) : 1;
            auto add = [&](double u, double v) {
                const openvdb::Coord l = openvdb::Coord::floor(p0 + e1 * (u / k) + e2 * (v / k)) & ~7;
                leaves.push_back({l.x(), l.y(), l.z()});
            };
            for (int i = 0; i < k; ++i)
                for (int j = 0; i + j < k; ++j) {
                    add(i + 1.0 / 3, j + 1.0 / 3);
                    if (i + j < k - 1) add(i + 2.0 / 3, j + 2.0 / 3);
                }
        }
        slabs = (*plan)(active, leaves);
    }
    openvdb::FloatGrid::Ptr grid;
    try {
        grid = surfaceLevelSet(pts, tris, *xform, float(exteriorVoxels), float(interiorVoxels), slabs ? &*slabs : nullptr);
    } catch (const openvdb::Exception& e) {
        throw InternalError(std::string("OpenVDB's mesh-to-volume failed: ") + e.what());
    }
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    return grid;
}

void checkUniformTransform(const openvdb::GridBase& g, const std::string& what) {
    const auto& xf = g.transform();
    if (!xf.isLinear())
        throw InputError(what + " has a non-linear (frustum) transform; resample it to a uniform axis-aligned grid");
    // The matrix from where the map sends the axes, not from getAffineMap(): OpenVDB
    // refuses to make an affine map of a tiny voxel, with an exception of its own.
    const openvdb::math::MapBase& map = *xf.baseMap();
    const openvdb::Vec3d t = map.applyMap(openvdb::Vec3d(0.0));
    openvdb::Vec3d axis[3];
    bool finite = t.isFinite();
    for (int c = 0; c < 3; ++c) {
        openvdb::Vec3d e(0.0);
        e[c] = 1.0;
        axis[c] = map.applyJacobian(e);
        finite = finite && axis[c].isFinite();
    }
    if (!finite || !xf.voxelSize().isFinite())
        throw InputError(what + " has a transform with NaN or infinite entries; the file is corrupt: copy or write it again");
    const double s = axis[0][0];
    bool ok = s > 0;
    for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) ok = ok && std::abs(axis[c][r] - (r == c ? s : 0.0)) <= 1e-9 * std::abs(s);
    if (!ok)
        throw InputError(what + " has a non-uniform or rotated transform (voxel size " + vec(xf.voxelSize()) +
                         "); hexrefine needs cubic, axis-aligned voxels: resample it first "
                         "(for example with OpenVDB's resampleToMatch)");
    // A linear map also stores its voxel size, read from the file as it is.
    for (int c = 0; c < 3; ++c)
        if (std::abs(xf.voxelSize()[c] - s) > 1e-9 * s)
            throw InputError(what + " has an inconsistent transform (scale " + num(s) + ", voxel size " +
                             vec(xf.voxelSize()) + "); the file is corrupt: copy or write it again");
    // OpenVDB makes no transform of a voxel under cbrt(3e-15) (ScaleMap's determinant
    // test), and later stages make some from this one.
    if (!(s * s * s >= 3e-15))
        throw InputError(what + " has voxels of " + num(s) +
                         ", smaller than OpenVDB can work with (at least 1.4423e-05); scale the grid up "
                         "(for example, write it in smaller units)");
}

void checkLevelSet(const openvdb::FloatGrid& g, const std::string& what) {
    checkLevelSetHeader(g, what);
    refuseDefects(levelSetDefects(g, nullptr), what);
}

void checkLevelSetHeader(const openvdb::FloatGrid& g, const std::string& what) {
    checkUniformTransform(g, what);
    if (!std::isfinite(g.background()) || g.background() <= 0)
        throw InputError(what + " has background " + std::to_string(g.background()) +
                         "; a level set's background is its positive narrow-band width");
}

LevelSetDefects levelSetDefects(const openvdb::FloatGrid& g, const openvdb::CoordBBox* owned) {
    // The count of values that are not finite and the smallest (x, then y, then z) of
    // them: the same for any thread count and any split of the leaves or of the grid.
    tbb::combinable<LevelSetDefects> parts;
    openvdb::tree::LeafManager<const openvdb::FloatTree> lm(g.tree());
    auto in = [&](const openvdb::Coord& c) { return !owned || owned->isInside(c); };
    // Inactive values too: interpolation near the band's edge reads them.
    tbb::parallel_for(lm.leafRange(), [&](const auto& r) {
        LevelSetDefects& b = parts.local();
        for (auto leaf = r.begin(); leaf; ++leaf) {
            const bool whole = !owned || owned->isInside(leaf->getNodeBoundingBox());
            const float* v = leaf->buffer().data();
            for (openvdb::Index i = 0; i < leaf->SIZE; ++i) {
                if (!whole && !in(leaf->offsetToGlobalCoord(i))) continue;
                b.activeVoxels += leaf->isValueOn(i);
                if (!std::isfinite(v[i])) b.addNonFinite(leaf->offsetToGlobalCoord(i));
            }
        }
    });
    LevelSetDefects all;
    parts.combine_each([&](const LevelSetDefects& b) { all.add(b); });
    auto tiles = g.tree().cbeginValueAll();
    tiles.setMaxDepth(openvdb::FloatTree::ValueAllCIter::LEAF_DEPTH - 1);  // tiles only, not every voxel
    for (; tiles; ++tiles) {
        openvdb::CoordBBox b;
        tiles.getBoundingBox(b);
        if (owned) b.intersect(*owned);
        if (b.empty()) continue;
        if (tiles.isValueOn()) all.activeVoxels += int64_t(b.volume());
        if (!std::isfinite(*tiles)) all.addNonFinite(b.min());
    }
    return all;
}

void refuseDefects(const LevelSetDefects& d, const std::string& what) {
    if (d.activeVoxels == 0) throw InputError(what + " is empty (no active voxels)");
    if (d.nonFinite)
        throw InputError(what + " holds " + std::to_string(d.nonFinite) + " NaN or infinite values (the first at voxel " +
                         vec(openvdb::Vec3d(d.firstNonFinite.asVec3d())) + "); repair or rebuild the level set");
}

ZeroCrossing checkedZeroCrossing(const openvdb::FloatGrid& g, const std::string& what) {
    ZeroCrossing z = zeroCrossing(g);
    if (z.bounds.empty()) throw InputError(what + " has no zero crossing: there is no surface inside its narrow band");
    return z;
}

namespace {
ZeroCrossing crossings(const openvdb::FloatGrid& g, const WorldBox* within, const openvdb::CoordBBox* owned) {
    struct Part {
        WorldBox box;
        int64_t edges = 0;
    };
    openvdb::tree::LeafManager<const openvdb::FloatTree> lm(g.tree());
    tbb::combinable<Part> parts;
    const auto& xf = g.transform();
    tbb::parallel_for(lm.leafRange(), [&](const auto& r) {
        auto acc = g.getConstAccessor();
        Part& part = parts.local();
        for (auto leaf = r.begin(); leaf; ++leaf)
            for (auto it = leaf->cbeginValueOn(); it; ++it) {
                if (owned && !owned->isInside(it.getCoord())) continue;
                forEachZeroCrossing(acc, it.getCoord(), *it, [&](const openvdb::Coord&, float, const openvdb::Vec3d& p) {
                    const openvdb::Vec3d w = xf.indexToWorld(p);
                    if (within)
                        for (int a = 0; a < 3; ++a)
                            if (w[a] < within->lo[size_t(a)] || w[a] > within->hi[size_t(a)]) return;
                    part.box.addPoint({w.x(), w.y(), w.z()});
                    ++part.edges;
                });
            }
    });
    ZeroCrossing out;
    int64_t edges = 0;
    parts.combine_each([&](const Part& p) {
        out.bounds.add(p.box);
        edges += p.edges;
    });
    out.edges = edges;
    out.area = ZeroCrossing::areaOf(edges, g.voxelSize()[0]);
    return out;
}
}  // namespace

ZeroCrossing zeroCrossing(const openvdb::FloatGrid& g) { return crossings(g, nullptr, nullptr); }

ZeroCrossing zeroCrossingWithin(const openvdb::FloatGrid& g, const WorldBox& within) {
    return crossings(g, &within, nullptr);
}

ZeroCrossing zeroCrossingOwned(const openvdb::FloatGrid& g, const openvdb::CoordBBox& owned, const WorldBox* within) {
    return crossings(g, within, &owned);
}

WorldBox activeBounds(const openvdb::GridBase& g) { return worldBoundsOf(g.evalActiveVoxelBoundingBox(), g.transform()); }

WorldBox worldBoundsOf(const openvdb::CoordBBox& b, const openvdb::math::Transform& xf) {
    WorldBox out;
    if (b.empty()) return out;
    for (int corner = 0; corner < 8; ++corner) {
        openvdb::Vec3d p(corner & 1 ? b.max().x() + 0.5 : b.min().x() - 0.5,
                         corner & 2 ? b.max().y() + 0.5 : b.min().y() - 0.5,
                         corner & 4 ? b.max().z() + 0.5 : b.min().z() - 0.5);
        const openvdb::Vec3d w = xf.indexToWorld(p);
        out.addPoint({w.x(), w.y(), w.z()});
    }
    return out;
}

openvdb::CoordBBox activeBoxWithin(const openvdb::FloatGrid& g, const openvdb::CoordBBox& owned) {
    openvdb::CoordBBox out;
    for (auto leaf = g.tree().cbeginLeaf(); leaf; ++leaf) {
        const openvdb::CoordBBox nb = leaf->getNodeBoundingBox();
        if (!nb.hasOverlap(owned) || leaf->isEmpty()) continue;
        if (owned.isInside(nb)) {
            leaf->evalActiveBoundingBox(out, true);  // expands `out`
            continue;
        }
        for (auto it = leaf->cbeginValueOn(); it; ++it)
            if (owned.isInside(it.getCoord())) out.expand(it.getCoord());
    }
    auto tiles = g.tree().cbeginValueOn();
    tiles.setMaxDepth(openvdb::FloatTree::ValueOnCIter::LEAF_DEPTH - 1);
    for (; tiles; ++tiles) {
        openvdb::CoordBBox b;
        tiles.getBoundingBox(b);
        b.intersect(owned);
        if (!b.empty()) out.expand(b);
    }
    return out;
}

double levelSetWorkingScale(double voxelSize) {
    if (!(voxelSize > 0) || voxelSize >= std::ldexp(1.0, -13)) return 1.0;
    int e = 0;
    std::frexp(voxelSize, &e);  // voxelSize = m * 2^e, m in [0.5, 1)
    return std::ldexp(1.0, 1 - e);
}

GridSpec scaledGrid(const GridSpec& grid, double scale) {
    GridSpec g = grid;
    g.cellSize *= scale;
    for (double& o : g.origin) o *= scale;
    return g;
}

void overlaySurface(SliceImage& img, const openvdb::FloatGrid& g, double worldScale) {
    const int a = img.axis, ua = a == 0 ? 1 : 0, va = a == 2 ? 1 : 2;
    const size_t w = size_t(img.width), h = size_t(img.height);
    img.sdf.assign(w * h, 0.f);
    img.surface.assign(w * h, 0);
    tbb::parallel_for(size_t(0), h, [&](size_t y) {
        auto acc = g.getConstAccessor();
        openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> sampler(acc, g.transform());
        for (size_t x = 0; x < w; ++x) {
            openvdb::Vec3d p;
            p[a] = img.value;
            p[ua] = img.u0 + (double(x) + 0.5) * img.pixel;
            p[va] = img.v0 + (double(y) + 0.5) * img.pixel;
            img.sdf[y * w + x] = float(double(sampler.wsSample(p * worldScale)) / worldScale);
        }
    });
    tbb::parallel_for(size_t(0), h, [&](size_t y) {
        for (size_t x = 0; x < w; ++x) {
            const float v = img.sdf[y * w + x];
            const bool right = x + 1 < w && (v < 0) != (img.sdf[y * w + x + 1] < 0);
            const bool up = y + 1 < h && (v < 0) != (img.sdf[(y + 1) * w + x] < 0);
            if (right || up) img.surface[y * w + x] = 1;
        }
    });
}

std::vector<uint8_t> insideAtCentroids(const HexMesh& m, const openvdb::FloatGrid& g, double worldScale) {
    std::vector<uint8_t> inside(m.hexes.size());
    const double s = m.grid.cellSize / double(int64_t(1) << m.unitShift);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, m.hexes.size(), 4096), [&](const auto& r) {
        auto acc = g.getConstAccessor();
        openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> sampler(
            acc, g.transform());
        for (size_t h = r.begin(); h != r.end(); ++h) {
            Key sum{0, 0, 0};
            for (uint32_t n : m.hexes[h]) sum = sum + m.nodes[n];
            const openvdb::Vec3d w(m.grid.origin[0] + double(sum.x) / 8.0 * s, m.grid.origin[1] + double(sum.y) / 8.0 * s,
                                   m.grid.origin[2] + double(sum.z) / 8.0 * s);
            inside[h] = sampler.wsSample(w * worldScale) < 0.f;
        }
    });
    return inside;
}

}  // namespace hexrefine
