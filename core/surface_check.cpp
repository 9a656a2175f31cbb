#include "core/surface_check.h"

#include <tbb/combinable.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <mutex>
#include <unordered_map>

namespace hexrefine {

namespace {

using P = std::array<double, 3>;

double orient(const P& a, const P& b, const P& c, const P& d) {
    const double ax = a[0] - d[0], ay = a[1] - d[1], az = a[2] - d[2];
    const double bx = b[0] - d[0], by = b[1] - d[1], bz = b[2] - d[2];
    const double cx = c[0] - d[0], cy = c[1] - d[1], cz = c[2] - d[2];
    return ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx);
}

int sign(double v) { return v > 0 ? 1 : (v < 0 ? -1 : 0); }

// Does segment pq pass from one side of triangle abc's plane to the other through the
// closed triangle (its edges and corners too: two boxes offset by half their size cross
// exactly on their faces' diagonals)? Callers skip triangle pairs that share a vertex,
// so a crossing through an edge is a true one. Endpoints on the plane (touching) and
// coplanar overlaps are not counted.
bool segmentCrosses(const P& p, const P& q, const P& a, const P& b, const P& c) {
    const int sp = sign(orient(a, b, c, p)), sq = sign(orient(a, b, c, q));
    if (sp == 0 || sq == 0 || sp == sq) return false;
    const int s1 = sign(orient(p, q, a, b)), s2 = sign(orient(p, q, b, c)), s3 = sign(orient(p, q, c, a));
    return (s1 >= 0 && s2 >= 0 && s3 >= 0) || (s1 <= 0 && s2 <= 0 && s3 <= 0);
}

}  // namespace

SurfaceReport checkSurface(const std::vector<std::array<float, 3>>& pts,
                           const std::vector<std::array<uint32_t, 3>>& tris) {
    SurfaceReport r;
    r.triangles = int64_t(tris.size());
    std::vector<P> p(pts.size());
    for (size_t i = 0; i < pts.size(); ++i) p[i] = {pts[i][0], pts[i][1], pts[i][2]};
    r.lo = {1e300, 1e300, 1e300};
    r.hi = {-1e300, -1e300, -1e300};
    for (const auto& t : tris)
        for (uint32_t v : t)
            for (int a = 0; a < 3; ++a) {
                r.lo[size_t(a)] = std::min(r.lo[size_t(a)], p[v][size_t(a)]);
                r.hi[size_t(a)] = std::max(r.hi[size_t(a)], p[v][size_t(a)]);
            }

    // Edges: count uses; open edges form the holes.
    std::unordered_map<uint64_t, int> uses;
    uses.reserve(tris.size() * 3);
    for (const auto& t : tris) {
        if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) ++r.degenerate;
        for (int k = 0; k < 3; ++k) {
            uint32_t a = t[size_t(k)], b = t[size_t((k + 1) % 3)];
            if (a > b) std::swap(a, b);
            ++uses[(uint64_t(a) << 32) | b];
        }
    }
    std::unordered_map<uint32_t, std::vector<uint32_t>> openAdj;
    for (const auto& [e, n] : uses) {
        if (n == 1) {
            ++r.openEdges;
            openAdj[uint32_t(e >> 32)].push_back(uint32_t(e));
            openAdj[uint32_t(e)].push_back(uint32_t(e >> 32));
        } else if (n > 2) {
            ++r.nonManifoldEdges;
        }
    }
    // Holes: connected components of open edges, measured by their bounding box.
    std::unordered_map<uint32_t, bool> seen;
    for (const auto& [start, _] : openAdj) {
        if (seen[start]) continue;
        P lo = p[start], hi = p[start];
        std::vector<uint32_t> stack = {start};
        seen[start] = true;
        while (!stack.empty()) {
            const uint32_t v = stack.back();
            stack.pop_back();
            for (int a = 0; a < 3; ++a) {
                lo[size_t(a)] = std::min(lo[size_t(a)], p[v][size_t(a)]);
                hi[size_t(a)] = std::max(hi[size_t(a)], p[v][size_t(a)]);
            }
            for (uint32_t w : openAdj[v])
                if (!seen[w]) {
                    seen[w] = true;
                    stack.push_back(w);
                }
        }
        const double diag = std::sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                                      (hi[2] - lo[2]) * (hi[2] - lo[2]));
        if (diag >= r.largestHole) {
            r.largestHole = diag;
            r.hole = {(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2};
        }
    }

    // Self-intersections: grid broad phase; each pair tested once, in the grid cell
    // holding the low corner of the overlap of the two triangles' boxes.
    const size_t nt = tris.size();
    std::vector<std::array<P, 2>> box(nt);
    std::vector<double> extents;
    for (size_t i = 0; i < nt; ++i) {
        P lo = p[tris[i][0]], hi = lo;
        for (uint32_t v : tris[i])
            for (int a = 0; a < 3; ++a) {
                lo[size_t(a)] = std::min(lo[size_t(a)], p[v][size_t(a)]);
                hi[size_t(a)] = std::max(hi[size_t(a)], p[v][size_t(a)]);
            }
        box[i] = {lo, hi};
        extents.push_back(std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]}));
    }
    if (nt == 0) return r;
    std::nth_element(extents.begin(), extents.begin() + long(nt / 2), extents.end());
    // Cell: twice the median triangle extent, grown until the boxes cover at most ~16
    // cells per triangle, so a few huge or sliver triangles cannot blow up the grid.
    double diag = 0;
    for (int a = 0; a < 3; ++a) diag = std::max(diag, r.hi[size_t(a)] - r.lo[size_t(a)]);
    double cell = std::max({2.0 * extents[nt / 2], diag * 1e-6, 1e-300});
    auto cellOf = [&](double v, int a) { return int64_t(std::floor((v - r.lo[size_t(a)]) / cell)); };
    for (;;) {
        double entries = 0;
        for (size_t i = 0; i < nt; ++i) {
            double n = 1;
            for (int a = 0; a < 3; ++a) n *= double(cellOf(box[i][1][size_t(a)], a) - cellOf(box[i][0][size_t(a)], a) + 1);
            entries += n;
        }
        if (entries <= 16.0 * double(nt) + 64) break;
        cell *= 2;
    }
    auto key = [](int64_t x, int64_t y, int64_t z) {
        return uint64_t(x & 0x1FFFFF) | (uint64_t(y & 0x1FFFFF) << 21) | (uint64_t(z & 0x1FFFFF) << 42);
    };
    std::unordered_map<uint64_t, std::vector<uint32_t>> grid;
    for (size_t i = 0; i < nt; ++i)
        for (int64_t z = cellOf(box[i][0][2], 2); z <= cellOf(box[i][1][2], 2); ++z)
            for (int64_t y = cellOf(box[i][0][1], 1); y <= cellOf(box[i][1][1], 1); ++y)
                for (int64_t x = cellOf(box[i][0][0], 0); x <= cellOf(box[i][1][0], 0); ++x)
                    grid[key(x, y, z)].push_back(uint32_t(i));
    tbb::combinable<int64_t> found([] { return int64_t(0); });
    std::mutex where;
    bool located = false;
    tbb::parallel_for(size_t(0), nt, [&](size_t i) {
        const auto& ti = tris[i];
        for (int64_t z = cellOf(box[i][0][2], 2); z <= cellOf(box[i][1][2], 2); ++z)
            for (int64_t y = cellOf(box[i][0][1], 1); y <= cellOf(box[i][1][1], 1); ++y)
                for (int64_t x = cellOf(box[i][0][0], 0); x <= cellOf(box[i][1][0], 0); ++x) {
                    auto it = grid.find(key(x, y, z));
                    if (it == grid.end()) continue;
                    for (uint32_t j : it->second) {
                        if (j <= i) continue;
                        const auto& tj = tris[j];
                        bool shares = false;
                        for (uint32_t a : ti)
                            for (uint32_t b : tj) shares = shares || a == b;
                        if (shares) continue;
                        P olo;
                        bool overlap = true;
                        for (int a = 0; a < 3; ++a) {
                            olo[size_t(a)] = std::max(box[i][0][size_t(a)], box[j][0][size_t(a)]);
                            overlap = overlap && olo[size_t(a)] <= std::min(box[i][1][size_t(a)], box[j][1][size_t(a)]);
                        }
                        if (!overlap || cellOf(olo[0], 0) != x || cellOf(olo[1], 1) != y || cellOf(olo[2], 2) != z) continue;
                        bool cross = false;
                        for (int k = 0; k < 3 && !cross; ++k) {
                            cross = segmentCrosses(p[ti[size_t(k)]], p[ti[size_t((k + 1) % 3)]], p[tj[0]], p[tj[1]], p[tj[2]]) ||
                                    segmentCrosses(p[tj[size_t(k)]], p[tj[size_t((k + 1) % 3)]], p[ti[0]], p[ti[1]], p[ti[2]]);
                        }
                        if (!cross) continue;
                        ++found.local();
                        std::lock_guard<std::mutex> lock(where);
                        if (!located) {
                            located = true;
                            r.intersection = olo;
                        }
                    }
                }
    });
    r.selfIntersections = found.combine([](int64_t a, int64_t b) { return a + b; });
    return r;
}

double surfaceAreaWithin(const std::vector<std::array<float, 3>>& pts, const std::vector<std::array<uint32_t, 3>>& tris,
                         const std::array<double, 3>& lo, const std::array<double, 3>& hi) {
    return tbb::parallel_deterministic_reduce(  // the same sum for any thread count
        tbb::blocked_range<size_t>(0, tris.size(), 4096), 0.0,
        [&](const tbb::blocked_range<size_t>& r, double sum) {
            std::vector<P> poly, next;
            for (size_t i = r.begin(); i != r.end(); ++i) {
                poly.clear();
                for (uint32_t v : tris[i]) poly.push_back({pts[v][0], pts[v][1], pts[v][2]});
                // Clipped against the six planes in turn (Sutherland-Hodgman).
                for (int a = 0; a < 3 && !poly.empty(); ++a)
                    for (int side = 0; side < 2 && !poly.empty(); ++side) {
                        auto inside = [&](const P& q) { return side ? q[size_t(a)] <= hi[size_t(a)] : q[size_t(a)] >= lo[size_t(a)]; };
                        const double plane = side ? hi[size_t(a)] : lo[size_t(a)];
                        next.clear();
                        for (size_t k = 0; k < poly.size(); ++k) {
                            const P& p0 = poly[k];
                            const P& p1 = poly[(k + 1) % poly.size()];
                            if (inside(p0)) next.push_back(p0);
                            if (inside(p0) != inside(p1)) {
                                const double t = (plane - p0[size_t(a)]) / (p1[size_t(a)] - p0[size_t(a)]);
                                next.push_back({p0[0] + t * (p1[0] - p0[0]), p0[1] + t * (p1[1] - p0[1]),
                                                p0[2] + t * (p1[2] - p0[2])});
                            }
                        }
                        std::swap(poly, next);
                    }
                // A planar polygon's area: half the length of the sum of its fan's cross products.
                double c[3] = {0, 0, 0};
                for (size_t k = 1; k + 1 < poly.size(); ++k) {
                    const P u = {poly[k][0] - poly[0][0], poly[k][1] - poly[0][1], poly[k][2] - poly[0][2]};
                    const P w = {poly[k + 1][0] - poly[0][0], poly[k + 1][1] - poly[0][1], poly[k + 1][2] - poly[0][2]};
                    c[0] += u[1] * w[2] - u[2] * w[1];
                    c[1] += u[2] * w[0] - u[0] * w[2];
                    c[2] += u[0] * w[1] - u[1] * w[0];
                }
                sum += 0.5 * std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
            }
            return sum;
        },
        std::plus<double>());
}

}  // namespace hexrefine
