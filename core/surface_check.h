// surface_check.h: is a triangle surface fit to bound a solid?
//
// Counts open edges (used by one triangle) and their largest hole, non-manifold edges
// (three or more triangles), degenerate triangles (zero area), duplicate triangles
// (the same three corners as another) and self-intersections (pairs of triangles not
// sharing a vertex whose interiors cross, found through a grid broad phase whose
// crowded cells are split while that helps, orientation tests in double precision).
// The pair tests are bounded (kIntersectionPairBudget): what a pathological input
// leaves untested is counted, not waited for. Everything reported is the same for any
// thread count: the first of several findings is the one with the smallest triangle
// (or vertex) ids. A level set made from an open or self-intersecting surface has an
// ill-defined inside, which the caller reports.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace hexrefine {

struct SurfaceReport {
    int64_t triangles = 0, openEdges = 0, nonManifoldEdges = 0, degenerate = 0, selfIntersections = 0;
    int64_t duplicates = 0;      // triangles repeating an earlier one's corners (left out of the pair tests)
    int64_t uncheckedPairs = 0;  // candidate triangle pairs the self-intersection test skipped (its work bound)
    double largestHole = 0;      // bounding-box diagonal of the largest boundary loop
    // Where: the largest hole's centre, the first crossing pair's overlap, the first
    // duplicate's centroid, the first cell left untested.
    std::array<double, 3> hole{0, 0, 0}, intersection{0, 0, 0}, duplicate{0, 0, 0}, unchecked{0, 0, 0};
    std::array<double, 3> lo{0, 0, 0}, hi{0, 0, 0};  // bounding box
};

// Pair tests the self-intersection search makes at most, plus this many per triangle:
// a clean mesh needs a few dozen per triangle; thousands of coincident or crossing
// triangles would need billions.
constexpr int64_t kIntersectionPairBudget = int64_t(1) << 25;
constexpr int64_t kIntersectionPairsPerTriangle = 256;

SurfaceReport checkSurface(const std::vector<std::array<double, 3>>& points,
                           const std::vector<std::array<uint32_t, 3>>& triangles);

// 1 for each triangle whose three corner positions (in any order) are those of a
// triangle with a smaller id: a repeat adds nothing to the surface, and many of them
// make pairwise tests and the level set's conversion quadratic.
std::vector<uint8_t> repeatedTriangles(const std::vector<std::array<double, 3>>& points,
                                       const std::vector<std::array<uint32_t, 3>>& triangles);

// The area of the triangles' parts inside the box [lo, hi] (each triangle clipped to it;
// repeated triangles counted once).
double surfaceAreaWithin(const std::vector<std::array<double, 3>>& points,
                         const std::vector<std::array<uint32_t, 3>>& triangles, const std::array<double, 3>& lo,
                         const std::array<double, 3>& hi);

}  // namespace hexrefine
