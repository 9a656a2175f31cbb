// surface_check.h: is a triangle surface fit to bound a solid?
//
// Counts open edges (used by one triangle) and their largest hole, non-manifold edges
// (three or more triangles), degenerate triangles and self-intersections (pairs of
// triangles not sharing a vertex whose interiors cross, found through a uniform grid
// broad phase, orientation tests in double precision). A level set made from an
// open or self-intersecting surface has an ill-defined inside, which the caller reports.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace hexrefine {

struct SurfaceReport {
    int64_t triangles = 0, openEdges = 0, nonManifoldEdges = 0, degenerate = 0, selfIntersections = 0;
    double largestHole = 0;  // bounding-box diagonal of the largest boundary loop
    std::array<double, 3> hole{0, 0, 0}, intersection{0, 0, 0};  // where (first found)
    std::array<double, 3> lo{0, 0, 0}, hi{0, 0, 0};  // bounding box
};

SurfaceReport checkSurface(const std::vector<std::array<float, 3>>& points,
                           const std::vector<std::array<uint32_t, 3>>& triangles);

// The area of the triangles' parts inside the box [lo, hi] (each triangle clipped to it).
double surfaceAreaWithin(const std::vector<std::array<float, 3>>& points,
                         const std::vector<std::array<uint32_t, 3>>& triangles, const std::array<double, 3>& lo,
                         const std::array<double, 3>& hi);

}  // namespace hexrefine
