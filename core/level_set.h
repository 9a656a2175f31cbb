// level_set.h: level sets as hexrefine uses them.
//
// The input is a narrow-band signed distance field (OpenVDB level set, float, uniform
// axis-aligned voxels, negative inside). hexrefine makes one from a closed triangle
// surface with OpenVDB's mesh-to-volume, checks a given one (no NaN or infinity, active
// or not; a uniform unrotated transform; a surface inside its band), finds where its
// zero level set is, and tells which hexes lie inside.
#pragma once

#include <algorithm>
#include <array>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <openvdb/openvdb.h>

#include "core/mesh.h"
#include "core/slice.h"
#include "core/surface_level_set.h"

namespace hexrefine {

struct WorldBox {
    std::array<double, 3> lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
    bool empty() const { return lo[0] > hi[0]; }
    void addPoint(const std::array<double, 3>& p) {
        for (int a = 0; a < 3; ++a) {
            lo[size_t(a)] = std::min(lo[size_t(a)], p[size_t(a)]);
            hi[size_t(a)] = std::max(hi[size_t(a)], p[size_t(a)]);
        }
    }
    void add(const WorldBox& b) {
        if (!b.empty()) addPoint(b.lo), addPoint(b.hi);
    }
};

// The surface samples of voxel c (value v0): for each axis whose +1 neighbour n lies
// across the zero level, fn(n, v1, p) with p the crossing in index space (linear
// interpolation along the voxel edge). Each lattice edge is seen from one end only.
template <typename Accessor, typename Fn>
void forEachZeroCrossing(const Accessor& acc, const openvdb::Coord& c, float v0, Fn&& fn) {
    for (int a = 0; a < 3; ++a) {
        openvdb::Coord n = c;
        n[a] += 1;
        const float v1 = acc.getValue(n);
        if ((v0 < 0) == (v1 < 0)) continue;
        openvdb::Vec3d p = c.asVec3d();
        p[a] += double(v0) / double(v0 - v1);
        fn(n, v1, p);
    }
}

// Signed distance field of a closed surface; bands in voxels on either side. Its index
// space starts at a voxel-lattice point next to the surface (a translated transform),
// so float index coordinates stay small wherever the surface lies. Repeated triangles
// (same corners) are made once. Throws InputError when the voxel is below OpenVDB's
// smallest transform scale (about 1.44e-5), the surface spans more than 2^28 voxels, or
// it lies more than 2^40 voxels from the origin (beyond double precision's reach).
// A distributed build (core/surface_level_set.h) asks `plan`, given the index box the band
// can reach and the leaves the surface's area falls in (a point per part of a triangle of
// at most 64 voxels^2: the band's work follows the area), for every rank's slab; with
// none (no plan, or it returns none) the level set is made whole.
using SlabPlan = std::function<std::optional<SurfaceSlabs>(const openvdb::CoordBBox& active,
                                                           const std::vector<std::array<int32_t, 3>>& leaves)>;
openvdb::FloatGrid::Ptr levelSetFromTriangles(const std::vector<std::array<double, 3>>& points,
                                              const std::vector<std::array<uint32_t, 3>>& triangles,
                                              double voxelSize, double exteriorVoxels, double interiorVoxels,
                                              const SlabPlan* plan = nullptr);

// Throws InputError unless the grid's transform is uniform and axis-aligned.
void checkUniformTransform(const openvdb::GridBase& grid, const std::string& what);

// Throws InputError unless the grid is a usable level set (see the file comment).
void checkLevelSet(const openvdb::FloatGrid& grid, const std::string& what);
// The same in two halves, for a grid read in shares (dist/volume_share.h): what each
// share can check alone (transform, background), and the defects of the voxels in
// `owned` (all, when null), which the shares add up before they are refused.
void checkLevelSetHeader(const openvdb::FloatGrid& grid, const std::string& what);
struct LevelSetDefects {
    int64_t activeVoxels = 0, nonFinite = 0;
    openvdb::Coord firstNonFinite = openvdb::Coord::max();  // the smallest, lexicographically
    void addNonFinite(const openvdb::Coord& c) {
        ++nonFinite;
        if (c < firstNonFinite) firstNonFinite = c;
    }
    void add(const LevelSetDefects& o) {
        activeVoxels += o.activeVoxels;
        nonFinite += o.nonFinite;
        if (o.firstNonFinite < firstNonFinite) firstNonFinite = o.firstNonFinite;
    }
};
LevelSetDefects levelSetDefects(const openvdb::FloatGrid& grid, const openvdb::CoordBBox* owned);
void refuseDefects(const LevelSetDefects& defects, const std::string& what);

// Where the zero level set crosses the voxel lattice, in world space, and the surface's
// area estimated from the crossed lattice edges: a surface of area A crosses about
// 1.5 A / voxel^2 of them (the mean of |nx| + |ny| + |nz| over directions), exact to
// within a factor 1.5 either way (axis-aligned planes cross fewest).
struct ZeroCrossing {
    WorldBox bounds;
    double area = 0;
    int64_t edges = 0;  // crossed lattice edges
    static double areaOf(int64_t edges, double voxel) { return double(edges) * voxel * voxel / 1.5; }
};
ZeroCrossing zeroCrossing(const openvdb::FloatGrid& levelSet);
// Only the crossings inside a world box (the part of the surface a base grid holds).
ZeroCrossing zeroCrossingWithin(const openvdb::FloatGrid& levelSet, const WorldBox& within);

// Only the crossings seen from voxels in `owned` (each lattice edge is seen from one
// end): the shares of a grid split among ranks add up to the whole grid's.
ZeroCrossing zeroCrossingOwned(const openvdb::FloatGrid& levelSet, const openvdb::CoordBBox& owned,
                               const WorldBox* within = nullptr);

// The same; throws InputError when there is none.
ZeroCrossing checkedZeroCrossing(const openvdb::FloatGrid& levelSet, const std::string& what);

// World bounds of a grid's active values (voxels and tiles), and of an index box.
WorldBox activeBounds(const openvdb::GridBase& grid);
WorldBox worldBoundsOf(const openvdb::CoordBBox& box, const openvdb::math::Transform& transform);
// The index box of the active values inside `owned` (a rank's share of the grid).
openvdb::CoordBBox activeBoxWithin(const openvdb::FloatGrid& grid, const openvdb::CoordBBox& owned);

// OpenVDB's transforms refuse a voxel under about 1.44e-5 (ScaleMap's determinant
// tolerance), which a 3 mm part in metres meshed at 10 um needs. Such a level set is made
// in working units: the world times 2^k, exact in binary floating point, so every position
// and distance is the user's times 2^k, bit for bit. 1 when the voxel needs no scaling
// (voxels from 2^-13, about 1.2e-4, up); else 2^k with voxelSize * 2^k in [1, 2).
double levelSetWorkingScale(double voxelSize);

// The same grid in working units (origin and cell size times the scale).
GridSpec scaledGrid(const GridSpec& grid, double scale);

// Samples the level set at a slice image's pixel centres and marks where its zero
// crosses, so pictures show the surface over the cells. worldScale: the level set's
// working units per unit of the image (its sdf is stored in the image's units).
void overlaySurface(SliceImage& image, const openvdb::FloatGrid& levelSet, double worldScale = 1.0);

// Per hex: 1 if the level set is negative at its centroid (worldScale as above).
std::vector<uint8_t> insideAtCentroids(const HexMesh& mesh, const openvdb::FloatGrid& levelSet,
                                       double worldScale = 1.0);

}  // namespace hexrefine
