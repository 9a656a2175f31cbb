#include "core/surface_check.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <deque>
#include <functional>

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

bool zeroArea(const P& a, const P& b, const P& c) {
    const P u = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, v = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    return u[1] * v[2] - u[2] * v[1] == 0 && u[2] * v[0] - u[0] * v[2] == 0 && u[0] * v[1] - u[1] * v[0] == 0;
}

bool indexDegenerate(const std::array<uint32_t, 3>& t) { return t[0] == t[1] || t[1] == t[2] || t[0] == t[2]; }

int64_t pairsOf(size_t n) { return int64_t(n) * (int64_t(n) - 1) / 2; }

// Edge uses, by sorting the edges' keys: open edges (one triangle) and non-manifold
// ones (three or more). Triangles with a repeated vertex id have no edges to count.
std::vector<std::array<uint32_t, 2>> countEdges(const std::vector<std::array<uint32_t, 3>>& tris, SurfaceReport& r) {
    std::vector<uint64_t> keys;
    keys.reserve(tris.size() * 3);
    for (const auto& t : tris) {
        if (indexDegenerate(t)) continue;
        for (int k = 0; k < 3; ++k) {
            const uint32_t a = std::min(t[size_t(k)], t[size_t((k + 1) % 3)]), b = std::max(t[size_t(k)], t[size_t((k + 1) % 3)]);
            keys.push_back((uint64_t(a) << 32) | b);
        }
    }
    tbb::parallel_sort(keys.begin(), keys.end());
    std::vector<std::array<uint32_t, 2>> open;
    for (size_t i = 0; i < keys.size();) {
        size_t j = i;
        while (j < keys.size() && keys[j] == keys[i]) ++j;
        if (j - i == 1) open.push_back({uint32_t(keys[i] >> 32), uint32_t(keys[i])});
        else if (j - i > 2) ++r.nonManifoldEdges;
        i = j;
    }
    r.openEdges = int64_t(open.size());
    return open;
}

// Holes: connected components of the open edges, measured by their bounding boxes. The
// largest wins; of equal ones, the one with the smallest vertex id.
void findLargestHole(const std::vector<P>& p, const std::vector<std::array<uint32_t, 2>>& open, SurfaceReport& r) {
    std::vector<uint32_t> verts;
    for (const auto& e : open) verts.insert(verts.end(), {e[0], e[1]});
    std::sort(verts.begin(), verts.end());
    verts.erase(std::unique(verts.begin(), verts.end()), verts.end());
    auto compact = [&](uint32_t v) { return size_t(std::lower_bound(verts.begin(), verts.end(), v) - verts.begin()); };
    std::vector<size_t> parent(verts.size());
    for (size_t i = 0; i < parent.size(); ++i) parent[i] = i;
    auto root = [&](size_t i) {
        while (parent[i] != i) i = parent[i] = parent[parent[i]];
        return i;
    };
    for (const auto& e : open) {
        const size_t a = root(compact(e[0])), b = root(compact(e[1]));
        if (a != b) parent[std::max(a, b)] = std::min(a, b);  // a component's root is its smallest vertex
    }
    std::vector<std::array<P, 2>> box(verts.size(), {P{1e300, 1e300, 1e300}, P{-1e300, -1e300, -1e300}});
    for (size_t i = 0; i < verts.size(); ++i) {
        auto& b = box[root(i)];
        for (int a = 0; a < 3; ++a) {
            b[0][size_t(a)] = std::min(b[0][size_t(a)], p[verts[i]][size_t(a)]);
            b[1][size_t(a)] = std::max(b[1][size_t(a)], p[verts[i]][size_t(a)]);
        }
    }
    bool any = false;
    for (size_t i = 0; i < verts.size(); ++i) {
        if (root(i) != i) continue;
        const P& lo = box[i][0];
        const P& hi = box[i][1];
        const double diag = std::sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                                      (hi[2] - lo[2]) * (hi[2] - lo[2]));
        if (!any || diag > r.largestHole) {
            any = true;
            r.largestHole = diag;
            r.hole = {(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2};
        }
    }
}

// --- self-intersections ---------------------------------------------------------------
//
// Broad phase: a uniform grid of root cells (twice the median triangle extent, grown
// until the boxes cover at most ~16 cells per triangle), each crowded cell split into
// octants while that helps (a small dense part among large triangles; not coincident
// or fanned triangles, which no split separates). Each
// pair is tested once, in the leaf cell holding the low corner of the overlap of the
// two triangles' boxes. Coordinates are in root-cell units from the surface's low
// corner, so a cell at depth d is floor(u * 2^d) exactly at every level.

constexpr size_t kLeafTriangles = 32;  // a cell with more is split, while that helps
constexpr int kMaxDepth = 16;          // down to 1/65536 of a root cell
constexpr int64_t kCopiesPerTriangle = 16;  // what a root cell's splits may copy, per triangle in it

int64_t cellAt(double u, int depth) { return int64_t(std::floor(std::ldexp(u, depth))); }

struct Leaf {
    int depth;
    std::array<int64_t, 3> c;  // the cell at that depth
    const uint32_t* tris;      // ascending triangle ids
    size_t n;
};

using UBox = std::array<P, 2>;

// Splits a crowded cell into octants while that does not add pair work and copies each
// triangle into two octants at most on average (then, or at kMaxDepth, or when the root
// cell's copies are spent, it is a leaf). A dense cluster in one octant goes down
// unchanged until it spreads out.
void subdivide(const std::vector<UBox>& ub, int depth, const std::array<int64_t, 3>& c, std::vector<uint32_t> tris,
               int64_t& copiesLeft, std::deque<std::vector<uint32_t>>& store, std::vector<Leaf>& out) {
    const size_t n = tris.size();
    if (n > kLeafTriangles && depth < kMaxDepth) {
        std::array<std::vector<uint32_t>, 8> kids;
        for (uint32_t t : tris) {
            int64_t lo[3], hi[3];
            for (int a = 0; a < 3; ++a) {
                lo[a] = std::max(2 * c[size_t(a)], cellAt(ub[t][0][size_t(a)], depth + 1)) - 2 * c[size_t(a)];
                hi[a] = std::min(2 * c[size_t(a)] + 1, cellAt(ub[t][1][size_t(a)], depth + 1)) - 2 * c[size_t(a)];
            }
            for (int64_t z = lo[2]; z <= hi[2]; ++z)
                for (int64_t y = lo[1]; y <= hi[1]; ++y)
                    for (int64_t x = lo[0]; x <= hi[0]; ++x) kids[size_t(z * 4 + y * 2 + x)].push_back(t);
        }
        int64_t kidPairs = 0, copies = 0;
        for (const auto& k : kids) kidPairs += pairsOf(k.size()), copies += int64_t(k.size());
        if (kidPairs <= pairsOf(n) && copies <= 2 * int64_t(n) && copies <= copiesLeft) {
            copiesLeft -= copies;
            for (int k = 0; k < 8; ++k)
                if (!kids[size_t(k)].empty())
                    subdivide(ub, depth + 1, {2 * c[0] + (k & 1), 2 * c[1] + ((k >> 1) & 1), 2 * c[2] + (k >> 2)},
                              std::move(kids[size_t(k)]), copiesLeft, store, out);
            return;
        }
    }
    store.push_back(std::move(tris));
    out.push_back({depth, c, store.back().data(), n});
}

// Candidate pairs of a crowded leaf that share no vertex, by inclusion-exclusion over
// the vertices, vertex pairs and vertex triples the triangles have in common: zero
// for a fan (every triangle holds its apex), whose leaves then need no pair loop.
int64_t pairsSharingNoVertex(const std::vector<std::array<uint32_t, 3>>& tris, const Leaf& leaf) {
    std::vector<uint64_t> ones, twos;
    std::vector<std::array<uint32_t, 3>> threes;
    for (size_t i = 0; i < leaf.n; ++i) {
        std::array<uint32_t, 3> t = tris[leaf.tris[i]];
        std::sort(t.begin(), t.end());
        const size_t m = size_t(std::unique(t.begin(), t.end()) - t.begin());
        for (size_t a = 0; a < m; ++a) {
            ones.push_back(t[a]);
            for (size_t b = a + 1; b < m; ++b) twos.push_back((uint64_t(t[a]) << 32) | t[b]);
        }
        if (m == 3) threes.push_back(t);
    }
    auto sharing = [](auto& v) {
        std::sort(v.begin(), v.end());
        int64_t s = 0;
        for (size_t i = 0; i < v.size();) {
            size_t j = i;
            while (j < v.size() && v[j] == v[i]) ++j;
            s += pairsOf(j - i);
            i = j;
        }
        return s;
    };
    return pairsOf(leaf.n) - (sharing(ones) - sharing(twos) + sharing(threes));
}

struct Crossings {
    int64_t count = 0;
    uint64_t first = UINT64_MAX;  // (i << 32) | j of the crossing pair with the smallest ids
};

Crossings merge(Crossings a, const Crossings& b) {
    a.count += b.count;
    a.first = std::min(a.first, b.first);
    return a;
}

// Row a of a leaf: the pairs (a, b), a < b < end.
void testRow(const std::vector<P>& p, const std::vector<std::array<uint32_t, 3>>& tris, const std::vector<UBox>& ub,
             const Leaf& leaf, size_t a, size_t end, Crossings& out) {
    const uint32_t i = leaf.tris[a];
    const auto& ti = tris[i];
    for (size_t b = a + 1; b < end; ++b) {
        const uint32_t j = leaf.tris[b];
        const auto& tj = tris[j];
        bool shares = false;
        for (uint32_t u : ti)
            for (uint32_t v : tj) shares = shares || u == v;
        if (shares) continue;
        bool home = true;
        for (int k = 0; k < 3 && home; ++k) {
            const double o = std::max(ub[i][0][size_t(k)], ub[j][0][size_t(k)]);
            home = o <= std::min(ub[i][1][size_t(k)], ub[j][1][size_t(k)]) && cellAt(o, leaf.depth) == leaf.c[size_t(k)];
        }
        if (!home) continue;
        bool cross = false;
        for (int k = 0; k < 3 && !cross; ++k) {
            cross = segmentCrosses(p[ti[size_t(k)]], p[ti[size_t((k + 1) % 3)]], p[tj[0]], p[tj[1]], p[tj[2]]) ||
                    segmentCrosses(p[tj[size_t(k)]], p[tj[size_t((k + 1) % 3)]], p[ti[0]], p[ti[1]], p[ti[2]]);
        }
        if (!cross) continue;
        ++out.count;
        out.first = std::min(out.first, (uint64_t(i) << 32) | j);
    }
}

// The leaf's first `limit` pairs (a, b), a < b, in row order; a crowded leaf's rows in
// parallel (row a starts after a * n - a * (a + 1) / 2 pairs).
Crossings testLeaf(const std::vector<P>& p, const std::vector<std::array<uint32_t, 3>>& tris, const std::vector<UBox>& ub,
                   const Leaf& leaf, int64_t limit) {
    const int64_t n = int64_t(leaf.n);
    auto rows = [&](const tbb::blocked_range<size_t>& range, Crossings acc) {
        for (size_t a = range.begin(); a != range.end(); ++a) {
            const int64_t before = int64_t(a) * n - int64_t(a) * (int64_t(a) + 1) / 2;
            const int64_t len = std::clamp<int64_t>(limit - before, 0, n - int64_t(a) - 1);
            testRow(p, tris, ub, leaf, a, a + 1 + size_t(len), acc);
        }
        return acc;
    };
    const tbb::blocked_range<size_t> all(0, leaf.n, 16);
    if (leaf.n <= 256) return rows(all, Crossings());
    return tbb::parallel_reduce(all, Crossings(), rows, merge);
}

// The triangles' bounding boxes (world coordinates).
std::vector<std::array<P, 2>> triangleBoxes(const std::vector<P>& p, const std::vector<std::array<uint32_t, 3>>& tris) {
    std::vector<std::array<P, 2>> box(tris.size());
    for (size_t i = 0; i < tris.size(); ++i) {
        P lo = p[tris[i][0]], hi = lo;
        for (uint32_t v : tris[i])
            for (int a = 0; a < 3; ++a) {
                lo[size_t(a)] = std::min(lo[size_t(a)], p[v][size_t(a)]);
                hi[size_t(a)] = std::max(hi[size_t(a)], p[v][size_t(a)]);
            }
        box[i] = {lo, hi};
    }
    return box;
}

// The root grid: its cell, and every box in its units (from the surface's low corner).
struct RootGrid {
    double cell = 0;
    std::vector<UBox> ub;
};

RootGrid rootGrid(const std::vector<std::array<P, 2>>& box, const std::vector<uint8_t>& repeated, const SurfaceReport& r) {
    std::vector<double> extents;
    for (size_t i = 0; i < box.size(); ++i)
        if (!repeated[i])
            extents.push_back(std::max({box[i][1][0] - box[i][0][0], box[i][1][1] - box[i][0][1], box[i][1][2] - box[i][0][2]}));
    const size_t nc = extents.size();
    std::nth_element(extents.begin(), extents.begin() + long(nc / 2), extents.end());
    double diag = 0;
    for (int a = 0; a < 3; ++a) diag = std::max(diag, r.hi[size_t(a)] - r.lo[size_t(a)]);
    RootGrid g;
    g.cell = std::max({2.0 * extents[nc / 2], diag * 1e-6, 1e-300});  // at most 10^6 cells a side: 21-bit keys
    g.ub.resize(box.size());
    for (;;) {
        double entries = 0;
        for (size_t i = 0; i < box.size(); ++i) {
            for (int s = 0; s < 2; ++s)
                for (int a = 0; a < 3; ++a) g.ub[i][size_t(s)][size_t(a)] = (box[i][size_t(s)][size_t(a)] - r.lo[size_t(a)]) / g.cell;
            if (repeated[i]) continue;
            double n = 1;
            for (int a = 0; a < 3; ++a) n *= double(cellAt(g.ub[i][1][size_t(a)], 0) - cellAt(g.ub[i][0][size_t(a)], 0) + 1);
            entries += n;
        }
        const double most = 16.0 * double(nc) + 64;
        if (entries <= most) break;
        // A box's cell count falls at least as fast as the cell's volume grows.
        g.cell *= std::max(2.0, std::cbrt(entries / most));
    }
    return g;
}

// The leaves, root cell by root cell in key order; `entryTri` and `store` hold their
// triangle lists.
std::vector<Leaf> makeLeaves(const RootGrid& g, const std::vector<uint8_t>& repeated, std::vector<uint32_t>& entryTri,
                             std::vector<std::deque<std::vector<uint32_t>>>& store) {
    // (cell key, triangle) sorted: each root cell's triangles ascending.
    auto key = [](int64_t x, int64_t y, int64_t z) { return uint64_t(x) | (uint64_t(y) << 21) | (uint64_t(z) << 42); };
    const auto& ub = g.ub;
    std::vector<std::pair<uint64_t, uint32_t>> entries;
    for (size_t i = 0; i < ub.size(); ++i) {
        if (repeated[i]) continue;
        for (int64_t z = cellAt(ub[i][0][2], 0); z <= cellAt(ub[i][1][2], 0); ++z)
            for (int64_t y = cellAt(ub[i][0][1], 0); y <= cellAt(ub[i][1][1], 0); ++y)
                for (int64_t x = cellAt(ub[i][0][0], 0); x <= cellAt(ub[i][1][0], 0); ++x)
                    entries.push_back({key(x, y, z), uint32_t(i)});
    }
    tbb::parallel_sort(entries.begin(), entries.end());
    entryTri.resize(entries.size());
    std::vector<size_t> starts;
    for (size_t e = 0; e < entries.size(); ++e) {
        entryTri[e] = entries[e].second;
        if (e == 0 || entries[e].first != entries[e - 1].first) starts.push_back(e);
    }
    starts.push_back(entries.size());
    const size_t roots = starts.size() - 1;
    std::vector<std::vector<Leaf>> rootLeaves(roots);
    store.resize(roots);
    tbb::parallel_for(size_t(0), roots, [&](size_t k) {
        const uint64_t kk = entries[starts[k]].first;
        const std::array<int64_t, 3> c = {int64_t(kk & 0x1FFFFF), int64_t((kk >> 21) & 0x1FFFFF), int64_t(kk >> 42)};
        const size_t n = starts[k + 1] - starts[k];
        if (n <= kLeafTriangles) {
            rootLeaves[k].push_back({0, c, entryTri.data() + starts[k], n});
            return;
        }
        int64_t copiesLeft = kCopiesPerTriangle * int64_t(n);
        subdivide(ub, 0, c, std::vector<uint32_t>(entryTri.begin() + long(starts[k]), entryTri.begin() + long(starts[k + 1])),
                  copiesLeft, store[k], rootLeaves[k]);
    });
    std::vector<Leaf> leaves;
    for (auto& l : rootLeaves) leaves.insert(leaves.end(), l.begin(), l.end());
    return leaves;
}

void findSelfIntersections(const std::vector<P>& p, const std::vector<std::array<uint32_t, 3>>& tris,
                           const std::vector<uint8_t>& repeated, SurfaceReport& r) {
    const int64_t nc = int64_t(std::count(repeated.begin(), repeated.end(), 0));
    if (nc < 2) return;
    const std::vector<std::array<P, 2>> box = triangleBoxes(p, tris);
    const RootGrid g = rootGrid(box, repeated, r);
    std::vector<uint32_t> entryTri;
    std::vector<std::deque<std::vector<uint32_t>>> store;
    const std::vector<Leaf> leaves = makeLeaves(g, repeated, entryTri, store);
    // The work of each leaf, and which fit in the budget, in leaf order (the same for any
    // thread count); a leaf beyond what is left is tested up to it, the rest counted.
    std::vector<int64_t> work(leaves.size());
    tbb::parallel_for(size_t(0), leaves.size(), [&](size_t l) {
        work[l] = pairsOf(leaves[l].n);
        if (leaves[l].n > kLeafTriangles && pairsSharingNoVertex(tris, leaves[l]) == 0) work[l] = 0;
    });
    int64_t left = kIntersectionPairBudget + kIntersectionPairsPerTriangle * nc;
    std::vector<std::pair<size_t, int64_t>> tested;  // leaf, pairs to test
    for (size_t l = 0; l < leaves.size(); ++l) {
        if (work[l] == 0) continue;
        const int64_t take = std::min(work[l], left);
        if (take) tested.push_back({l, take});
        left -= take;
        if (take == work[l]) continue;
        if (r.uncheckedPairs == 0) {
            const double s = g.cell / double(int64_t(1) << leaves[l].depth);
            for (int a = 0; a < 3; ++a) r.unchecked[size_t(a)] = r.lo[size_t(a)] + (double(leaves[l].c[size_t(a)]) + 0.5) * s;
        }
        r.uncheckedPairs += work[l] - take;
    }
    const Crossings found = tbb::parallel_reduce(
        tbb::blocked_range<size_t>(0, tested.size(), 8), Crossings(),
        [&](const tbb::blocked_range<size_t>& range, Crossings acc) {
            for (size_t k = range.begin(); k != range.end(); ++k)
                acc = merge(acc, testLeaf(p, tris, g.ub, leaves[tested[k].first], tested[k].second));
            return acc;
        },
        merge);
    r.selfIntersections = found.count;
    if (found.count) {
        const size_t i = size_t(found.first >> 32), j = size_t(found.first & 0xFFFFFFFFu);
        for (int a = 0; a < 3; ++a) r.intersection[size_t(a)] = std::max(box[i][0][size_t(a)], box[j][0][size_t(a)]);
    }
}

}  // namespace

std::vector<uint8_t> repeatedTriangles(const std::vector<std::array<double, 3>>& p,
                                       const std::vector<std::array<uint32_t, 3>>& tris) {
    auto corners = [&](uint32_t i) {
        std::array<P, 3> c = {p[tris[i][0]], p[tris[i][1]], p[tris[i][2]]};
        std::sort(c.begin(), c.end());
        return c;
    };
    // Sorted by a hash of the corners (16 bytes a triangle, not 72), then by id; equal
    // corners have equal hashes (-0 is hashed as 0, as it compares).
    std::vector<std::pair<uint64_t, uint32_t>> order(tris.size());
    tbb::parallel_for(size_t(0), tris.size(), [&](size_t i) {
        uint64_t h = 0x9E3779B97F4A7C15ull;
        for (const P& q : corners(uint32_t(i)))
            for (double v : q) {
                uint64_t bits;
                const double w = v == 0 ? 0.0 : v;
                std::memcpy(&bits, &w, 8);
                h = (h ^ bits) * 0x100000001B3ull;
                h ^= h >> 29;
            }
        order[i] = {h, uint32_t(i)};
    });
    tbb::parallel_sort(order.begin(), order.end());
    std::vector<uint8_t> repeated(tris.size(), 0);
    std::vector<std::array<P, 3>> firsts;  // distinct corner sets of one hash, smallest id first
    for (size_t k = 0; k < order.size();) {
        size_t e = k;
        while (e < order.size() && order[e].first == order[k].first) ++e;
        firsts.clear();
        for (size_t m = k; m < e; ++m) {
            const std::array<P, 3> c = corners(order[m].second);
            if (std::find(firsts.begin(), firsts.end(), c) != firsts.end()) repeated[order[m].second] = 1;
            else firsts.push_back(c);
        }
        k = e;
    }
    return repeated;
}

SurfaceReport checkSurface(const std::vector<std::array<double, 3>>& p, const std::vector<std::array<uint32_t, 3>>& tris) {
    SurfaceReport r;
    r.triangles = int64_t(tris.size());
    r.lo = {1e300, 1e300, 1e300};
    r.hi = {-1e300, -1e300, -1e300};
    for (const auto& t : tris)
        for (uint32_t v : t)
            for (int a = 0; a < 3; ++a) {
                r.lo[size_t(a)] = std::min(r.lo[size_t(a)], p[v][size_t(a)]);
                r.hi[size_t(a)] = std::max(r.hi[size_t(a)], p[v][size_t(a)]);
            }
    for (const auto& t : tris) r.degenerate += zeroArea(p[t[0]], p[t[1]], p[t[2]]);
    findLargestHole(p, countEdges(tris, r), r);
    const std::vector<uint8_t> repeated = repeatedTriangles(p, tris);
    for (size_t i = 0; i < tris.size(); ++i) {
        if (!repeated[i]) continue;
        if (r.duplicates++ == 0)
            for (int a = 0; a < 3; ++a)
                r.duplicate[size_t(a)] = (p[tris[i][0]][size_t(a)] + p[tris[i][1]][size_t(a)] + p[tris[i][2]][size_t(a)]) / 3;
    }
    findSelfIntersections(p, tris, repeated, r);
    return r;
}

double surfaceAreaWithin(const std::vector<std::array<double, 3>>& pts, const std::vector<std::array<uint32_t, 3>>& tris,
                         const std::array<double, 3>& lo, const std::array<double, 3>& hi) {
    const std::vector<uint8_t> repeated = repeatedTriangles(pts, tris);  // no more surface: counted once
    return tbb::parallel_deterministic_reduce(  // the same sum for any thread count
        tbb::blocked_range<size_t>(0, tris.size(), 4096), 0.0,
        [&](const tbb::blocked_range<size_t>& r, double sum) {
            std::vector<P> poly, next;
            for (size_t i = r.begin(); i != r.end(); ++i) {
                if (repeated[i]) continue;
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
