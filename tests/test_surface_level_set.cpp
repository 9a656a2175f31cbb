// A surface's level set made by ranks in slabs (core/surface_level_set.h) holds the whole
// build's values and active states in every rank's read box, voxel for voxel; and the
// whole build is OpenVDB's mesh-to-volume's, bit for bit. Shapes: the bunny (open, with
// pockets), tori (a hole through the slabs), nested spheres (an inside reached across
// the cut), an open box and a few large triangles (OpenVDB subdivides those of a small
// mesh), along every axis, split among 2 to 8 thread "ranks" with ghosts of 1 to 20.
#include <gtest/gtest.h>
#include <openvdb/tools/MeshToVolume.h>

#include <cmath>
#include <map>
#include <mutex>
#include <random>

#include "core/level_set.h"
#include "dist/slab_fetch.h"
#include "dist/thread_comm.h"
#include "dist/volume_share.h"
#include "io/surface_mesh.h"
#include "tests/test_scale.h"

using namespace hexrefine;
using io::TriangleMesh;
using openvdb::Coord;
using openvdb::CoordBBox;
using openvdb::FloatGrid;

namespace {

// A parametric surface of revolution, closed: (u, v) on an n x m lattice, wrapped in u
// and v (a torus) or capped at the poles (a sphere, radius r, centre c, `flip` turns it
// inside out for a cavity).
TriangleMesh torus(double R, double r, int n, int m, std::array<double, 3> c = {0, 0, 0}) {
    TriangleMesh t;
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < m; ++j) {
            const double u = 2 * M_PI * i / n, v = 2 * M_PI * j / m;
            t.points.push_back({c[0] + (R + r * std::cos(v)) * std::cos(u), c[1] + (R + r * std::cos(v)) * std::sin(u),
                                c[2] + r * std::sin(v)});
        }
    auto at = [&](int i, int j) { return uint32_t(((i + n) % n) * m + (j + m) % m); };
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < m; ++j) {
            t.triangles.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
            t.triangles.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
        }
    return t;
}

TriangleMesh sphere(double r, int n, std::array<double, 3> c, bool flip) {
    TriangleMesh t;
    t.points.push_back({c[0], c[1], c[2] - r});
    for (int i = 1; i < n; ++i)
        for (int j = 0; j < 2 * n; ++j) {
            const double th = M_PI * i / n, ph = M_PI * j / n;
            t.points.push_back({c[0] + r * std::sin(th) * std::cos(ph), c[1] + r * std::sin(th) * std::sin(ph),
                                c[2] - r * std::cos(th)});
        }
    t.points.push_back({c[0], c[1], c[2] + r});
    const uint32_t top = uint32_t(t.points.size() - 1);
    auto at = [&](int i, int j) { return uint32_t(1 + (i - 1) * 2 * n + (j + 2 * n) % (2 * n)); };
    auto add = [&](uint32_t a, uint32_t b, uint32_t d) {
        if (flip) t.triangles.push_back({a, d, b});
        else t.triangles.push_back({a, b, d});
    };
    for (int j = 0; j < 2 * n; ++j) add(0, at(1, j + 1), at(1, j)), add(top, at(n - 1, j), at(n - 1, j + 1));
    for (int i = 1; i + 1 < n; ++i)
        for (int j = 0; j < 2 * n; ++j) add(at(i, j), at(i, j + 1), at(i + 1, j + 1)), add(at(i, j), at(i + 1, j + 1), at(i + 1, j));
    return t;
}

// A cube of 12 triangles (OpenVDB subdivides them: fewer than 1000), `open` without its
// top.
TriangleMesh cube(double s, bool open) {
    TriangleMesh t;
    for (int k = 0; k < 8; ++k) t.points.push_back({k & 1 ? s : -s, k & 2 ? s : -s, k & 4 ? s : -s});
    const std::vector<std::array<uint32_t, 3>> f = {{0, 2, 1}, {1, 2, 3}, {0, 1, 4}, {1, 5, 4}, {0, 4, 2}, {2, 4, 6},
                                                    {1, 3, 5}, {3, 7, 5}, {2, 6, 3}, {3, 6, 7}, {4, 5, 6}, {5, 7, 6}};
    for (size_t i = 0; i < f.size(); ++i)
        if (!open || i < 10) t.triangles.push_back(f[i]);
    return t;
}

// The boundary of a union of cubic cells (side s) on a lattice, as outward triangles:
// `solid(i, j, k)` says which cells are in.
template <typename Solid>
TriangleMesh cells(int n0, int n1, int n2, double s, Solid solid) {
    TriangleMesh t;
    std::map<std::array<int, 3>, uint32_t> at;
    auto vertex = [&](int i, int j, int k) {
        auto [it, fresh] = at.try_emplace({i, j, k}, uint32_t(t.points.size()));
        if (fresh) t.points.push_back({i * s, j * s, k * s});
        return it->second;
    };
    auto in = [&](int i, int j, int k) {
        return i >= 0 && j >= 0 && k >= 0 && i < n0 && j < n1 && k < n2 && solid(i, j, k);
    };
    for (int i = 0; i < n0; ++i)
        for (int j = 0; j < n1; ++j)
            for (int k = 0; k < n2; ++k) {
                if (!in(i, j, k)) continue;
                for (int a = 0; a < 3; ++a)
                    for (int side = 0; side < 2; ++side) {
                        std::array<int, 3> c{i, j, k}, nb = c;
                        nb[size_t(a)] += side ? 1 : -1;
                        if (in(nb[0], nb[1], nb[2])) continue;
                        // The face's corners, counter-clockwise seen from outside.
                        const int u = (a + 1) % 3, v = (a + 2) % 3;
                        std::array<int, 3> o = c;
                        o[size_t(a)] += side;
                        std::array<std::array<int, 3>, 4> q{o, o, o, o};
                        q[1][size_t(u)] += 1, q[2][size_t(u)] += 1, q[2][size_t(v)] += 1, q[3][size_t(v)] += 1;
                        if (!side) std::swap(q[1], q[3]);
                        uint32_t w[4];
                        for (int m = 0; m < 4; ++m) w[m] = vertex(q[size_t(m)][0], q[size_t(m)][1], q[size_t(m)][2]);
                        t.triangles.push_back({w[0], w[1], w[2]});
                        t.triangles.push_back({w[0], w[2], w[3]});
                    }
            }
    return t;
}

TriangleMesh join(TriangleMesh a, const TriangleMesh& b) {
    const uint32_t n = uint32_t(a.points.size());
    a.points.insert(a.points.end(), b.points.begin(), b.points.end());
    for (auto t : b.triangles) a.triangles.push_back({t[0] + n, t[1] + n, t[2] + n});
    return a;
}

// The axes permuted (the slabs follow the longest).
TriangleMesh permuted(TriangleMesh m, int rot) {
    for (auto& p : m.points) std::rotate(p.begin(), p.begin() + rot % 3, p.end());
    return m;
}

struct Shape {
    std::string name;
    TriangleMesh mesh;
    double voxel;
};

std::vector<Shape> shapes() {
    std::vector<Shape> s;
    const TriangleMesh bunny = io::readSurfaceMesh(std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj");
    double lo = 1e300, hi = -1e300;
    for (auto& p : bunny.points) lo = std::min(lo, p[0]), hi = std::max(hi, p[0]);
    s.push_back({"bunny", bunny, (hi - lo) / 90});
    s.push_back({"bunny y", permuted(bunny, 1), (hi - lo) / 60});
    s.push_back({"torus", torus(1.0, 0.3, 60, 24), 0.03});
    s.push_back({"torus z", permuted(torus(1.0, 0.12, 48, 16), 2), 0.025});
    s.push_back({"nested spheres", join(sphere(1.0, 24, {0, 0, 0}, false), sphere(0.6, 16, {0.1, 0, 0}, true)), 0.03});
    s.push_back({"cube", cube(0.7, false), 0.02});
    // A blind square hole along the slabs' axis: its inside is outside only through the
    // slabs before (the sign must cross the cuts).
    s.push_back({"blind hole", cells(14, 8, 8, 0.1, [](int i, int j, int k) {
                     return !(i < 12 && j >= 3 && j < 5 && k >= 3 && k < 5);
                 }), 0.025});
    // A large sphere: internal nodes of 128^3 voxels straddle the cuts, with tiles inside
    // and outside.
    s.push_back({"large sphere", sphere(1.0, 40, {0, 0, 0}, false), 1.0 / 150});
    s.push_back({"open cube", permuted(cube(0.5, true), 1), 0.02});
    return s;
}

// Values and active states of b equal a's everywhere in `box`: every voxel of either's
// leaves there and the first voxel of every other leaf-sized block.
int64_t mismatches(const FloatGrid& a, const FloatGrid& b, const CoordBBox& box, std::string& first) {
    int64_t bad = 0;
    auto acc = a.getConstAccessor();
    auto bcc = b.getConstAccessor();
    auto check = [&](const Coord& c) {
        float va, vb;
        const bool oa = acc.probeValue(c, va), ob = bcc.probeValue(c, vb);
        if (oa == ob && (va == vb || (std::isnan(va) && std::isnan(vb)))) return;
        if (!bad++) first = "at (" + std::to_string(c.x()) + ", " + std::to_string(c.y()) + ", " + std::to_string(c.z()) + "): " + std::to_string(va) + (oa ? " on" : " off") + " against " +
                            std::to_string(vb) + (ob ? " on" : " off");
    };
    for (const FloatGrid* g : {&a, &b})
        for (auto it = g->tree().cbeginLeaf(); it; ++it) {
            CoordBBox l = it->getNodeBoundingBox();
            l.intersect(box);
            if (l.empty()) continue;
            for (auto c = l.begin(); c; ++c) check(*c);
        }
    CoordBBox span;
    a.tree().evalLeafBoundingBox(span);
    span.expand(300);
    span.intersect(box);
    if (span.empty()) return bad;
    for (int x = span.min().x() & ~7; x <= span.max().x(); x += 8)
        for (int y = span.min().y() & ~7; y <= span.max().y(); y += 8)
            for (int z = span.min().z() & ~7; z <= span.max().z(); z += 8) {
                const Coord c = Coord::maxComponent(Coord(x, y, z), span.min());
                if (!a.tree().probeConstLeaf(c) && !b.tree().probeConstLeaf(c)) check(c);
            }
    return bad;
}

TEST(SurfaceLevelSet, WholeBuildIsOpenVdbsMeshToVolume) {
    for (const Shape& s : shapes()) {
        SCOPED_TRACE(s.name);
        const auto ours = levelSetFromTriangles(s.mesh.points, s.mesh.triangles, s.voxel, 3, 3);
        // OpenVDB's own, on the same index-space points (the transform is ours).
        const openvdb::math::Transform& xf = ours->transform();
        std::vector<openvdb::Vec3s> p;
        for (const auto& q : s.mesh.points) {
            const openvdb::Vec3d o = xf.indexToWorld(openvdb::Vec3d(0.0));
            p.push_back(openvdb::Vec3s(float((q[0] - o[0]) / s.voxel), float((q[1] - o[1]) / s.voxel),
                                       float((q[2] - o[2]) / s.voxel)));
        }
        std::vector<openvdb::Vec3I> t;
        for (const auto& q : s.mesh.triangles) t.push_back(openvdb::Vec3I(q[0], q[1], q[2]));
        openvdb::tools::QuadAndTriangleDataAdapter<openvdb::Vec3s, openvdb::Vec3I> mesh(p, t);
        const auto theirs = openvdb::tools::meshToVolume<FloatGrid>(mesh, xf, 3.f, 3.f);
        ASSERT_GT(theirs->activeVoxelCount(), 1000u);
        EXPECT_EQ(ours->activeVoxelCount(), theirs->activeVoxelCount());
        EXPECT_EQ(ours->tree().leafCount(), theirs->tree().leafCount());
        EXPECT_TRUE(ours->tree().hasSameTopology(theirs->tree()));
        std::string first;
        EXPECT_EQ(mismatches(*ours, *theirs, CoordBBox::inf(), first), 0) << first;
        // Bit for bit, tiles and inactive values too.
        auto b = theirs->getConstAccessor();
        int64_t tileBad = 0;
        for (auto it = ours->tree().cbeginValueAll(); it; ++it)
            if (it.getDepth() < int(FloatGrid::TreeType::DEPTH) - 1 && b.getValue(it.getCoord()) != *it) ++tileBad;
        EXPECT_EQ(tileBad, 0);
    }
}

// Each rank's part against the whole build, on every rank's read box.
void expectSlabsEqualWhole(const Shape& s, int P, int ghost) {
    SCOPED_TRACE(s.name + ", " + std::to_string(P) + " ranks, ghost " + std::to_string(ghost));
    const auto whole = levelSetFromTriangles(s.mesh.points, s.mesh.triangles, s.voxel, 3, 3);
    std::mutex m;
    std::vector<std::string> failures;
    int64_t activeOwned = 0, nonEmpty = 0;
    dist::runRanks(P, [&](Comm& comm) {
        dist::VolumeShare mine;
        std::optional<SurfaceSlabs> chosen;
        SlabPlan plan = [&](const CoordBBox& active, const std::vector<std::array<int32_t, 3>>& leaves) {
            chosen = dist::surfaceSlabs(comm, active, ghost, leaves);
            mine.owned = chosen->owned[size_t(comm.rank())];
            mine.read = chosen->read[size_t(comm.rank())];
            return chosen;
        };
        const auto part = levelSetFromTriangles(s.mesh.points, s.mesh.triangles, s.voxel, 3, 3, &plan);
        std::string first;
        const int64_t bad = mine.owned.empty() ? 0 : mismatches(*whole, *part, mine.read, first);
        // Any box, read through the slabs (dist/slab_fetch.h): a rank in three asks none.
        CoordBBox span;
        whole->tree().evalLeafBoundingBox(span);
        std::mt19937 rng(uint32_t(comm.rank() * 7919 + P * 31 + ghost));
        CoordBBox want;
        if (comm.rank() % 3 != 2) {
            Coord c;
            for (int i = 0; i < 3; ++i) c[i] = span.min()[i] + int(rng() % uint32_t(span.dim()[i] + 16)) - 8;
            want = dist::leafAligned(CoordBBox(c, c.offsetBy(int(rng() % 60))));
        }
        // The slab grows over the box and stays exact over its read box.
        dist::growSlabOver(comm, *part, *chosen, want);
        std::string firstFetched;
        const int64_t badFetched = (want.empty() ? 0 : mismatches(*whole, *part, want, firstFetched)) +
                                   (mine.owned.empty() ? 0 : mismatches(*whole, *part, mine.read, firstFetched));
        int64_t owned = 0;
        for (auto it = part->tree().cbeginValueOn(); it; ++it)
            if (mine.owned.isInside(it.getCoord())) ++owned;
        std::lock_guard<std::mutex> lock(m);
        activeOwned += owned;
        nonEmpty += part->activeVoxelCount() > 0;
        auto bs = [](const CoordBBox& b) { return "(" + std::to_string(b.min().x()) + "," + std::to_string(b.min().y()) + "," + std::to_string(b.min().z()) + ")-(" + std::to_string(b.max().x()) + "," + std::to_string(b.max().y()) + "," + std::to_string(b.max().z()) + ")"; };
        if (badFetched) failures.push_back("rank " + std::to_string(comm.rank()) + " fetched " + bs(want) + ": " +
                                           std::to_string(badFetched) + " voxels differ, first " + firstFetched);
        if (bad) failures.push_back("rank " + std::to_string(comm.rank()) + " read " + bs(mine.read) + ": " + std::to_string(bad) + " voxels differ, first " + first);
    });
    for (const std::string& f : failures) ADD_FAILURE() << f;
    EXPECT_EQ(activeOwned, int64_t(whole->activeVoxelCount()));  // every active voxel owned once
    EXPECT_GE(nonEmpty, std::min<int64_t>(P, 2));
}

TEST(SurfaceLevelSet, SlabsEqualTheWholeBuild) {
    std::mt19937 rng(7);
    const std::vector<int> ghosts = {1, 6, 20};
    // The sanitizer build takes every other shape, split two and three ways.
    size_t k = 0;
    for (const Shape& s : shapes())
        if (!hexrefine::testing::kReducedTests || k++ % 2 == 0)
            for (int P : {2, 3, 5})
                if (!hexrefine::testing::kReducedTests || P < 5) expectSlabsEqualWhole(s, P, ghosts[rng() % ghosts.size()]);
}

// A cube of 256 voxels in 4 slabs: the middle ones hold the inside of nodes of 128^3
// voxels whose leaves (the faces) lie on the outer ranks only, so pruning such a node is
// the whole tree's decision.
TEST(SurfaceLevelSet, NodesPrunedAcrossSlabs) {
    expectSlabsEqualWhole({"large cube", cube(1.0, false), 1.0 / 128}, 4, 1);
    if (!hexrefine::testing::kReducedTests) expectSlabsEqualWhole({"large cube", cube(1.0, false), 1.0 / 100}, 5, 6);
}

// More ranks than leaf columns: most own nothing, and still take part in every exchange.
TEST(SurfaceLevelSet, EmptySlabsTakePart) {
    expectSlabsEqualWhole({"small cube", cube(0.2, false), 0.05}, 8, 1);
}

}  // namespace
