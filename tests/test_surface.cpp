// Surface meshes in: every format reads the same surface, broken files are refused
// with a reason, and the surface checks find holes and self-intersections.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>

#include "core/errors.h"
#include "core/level_set.h"
#include "core/surface_check.h"
#include "io/atomic_file.h"
#include "io/surface_mesh.h"
#include "tests/test_files.h"
#include "tests/test_scale.h"

using namespace hexrefine;
using io::TriangleMesh;

namespace {

using hexrefine::testing::kSlow;

// An icosphere: a closed, manifold, non-intersecting surface.
TriangleMesh icosphere(int subdivisions, double r = 1.0, double cx = 0.0) {
    const double t = (1 + std::sqrt(5.0)) / 2;
    std::vector<std::array<double, 3>> p = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                                            {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
    std::vector<std::array<uint32_t, 3>> f = {{0, 11, 5}, {0, 5, 1}, {0, 1, 7}, {0, 7, 10}, {0, 10, 11}, {1, 5, 9},
                                              {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8}, {3, 9, 4}, {3, 4, 2},
                                              {3, 2, 6}, {3, 6, 8}, {3, 8, 9}, {4, 9, 5}, {2, 4, 11}, {6, 2, 10},
                                              {8, 6, 7}, {9, 8, 1}};
    for (int s = 0; s < subdivisions; ++s) {
        std::map<std::pair<uint32_t, uint32_t>, uint32_t> mid;
        auto m = [&](uint32_t a, uint32_t b) {
            auto k = std::minmax(a, b);
            auto it = mid.find(k);
            if (it != mid.end()) return it->second;
            p.push_back({(p[a][0] + p[b][0]) / 2, (p[a][1] + p[b][1]) / 2, (p[a][2] + p[b][2]) / 2});
            return mid[k] = uint32_t(p.size() - 1);
        };
        std::vector<std::array<uint32_t, 3>> g;
        for (auto& tr : f) {
            const uint32_t a = m(tr[0], tr[1]), b = m(tr[1], tr[2]), c = m(tr[2], tr[0]);
            g.insert(g.end(), {{tr[0], a, c}, {tr[1], b, a}, {tr[2], c, b}, {a, b, c}});
        }
        f = g;
    }
    TriangleMesh out;
    for (auto& q : p) {
        const double l = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
        out.points.push_back({float(cx + r * q[0] / l), float(r * q[1] / l), float(r * q[2] / l)});
    }
    out.triangles = f;
    return out;
}

// Per test, in a directory of this process's own (ctest runs tests in parallel) that
// goes away with it.
std::string tmp(const std::string& name) {
    static const hexrefine::testing::TempDir dir("surface");
    return dir / (std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "_" + name);
}

void writeAll(const TriangleMesh& m) {
    {
        std::ofstream o(tmp("s.obj"));
        o << "# icosphere\n";
        for (auto& p : m.points) o << "v " << p[0] << " " << p[1] << " " << p[2] << "\n";
        for (auto& t : m.triangles) o << "f " << t[0] + 1 << "/1 " << t[1] + 1 << " " << t[2] + 1 << "\n";
    }
    {
        std::ofstream o(tmp("s.off"));
        o << "OFF\n" << m.points.size() << " " << m.triangles.size() << " 0\n";
        for (auto& p : m.points) o << p[0] << " " << p[1] << " " << p[2] << "\n";
        for (auto& t : m.triangles) o << "3 " << t[0] << " " << t[1] << " " << t[2] << "\n";
    }
    {
        std::ofstream o(tmp("s_ascii.stl"));
        o << "solid s\n";
        for (auto& t : m.triangles) {
            o << " facet normal 0 0 0\n  outer loop\n";
            for (uint32_t v : t) o << "   vertex " << m.points[v][0] << " " << m.points[v][1] << " " << m.points[v][2] << "\n";
            o << "  endloop\n endfacet\n";
        }
        o << "endsolid s\n";
    }
    {
        std::ofstream o(tmp("s_bin.stl"), std::ios::binary);
        char header[80] = {0};
        o.write(header, 80);
        const uint32_t n = uint32_t(m.triangles.size());
        o.write(reinterpret_cast<const char*>(&n), 4);
        for (auto& t : m.triangles) {
            float normal[3] = {0, 0, 0};
            o.write(reinterpret_cast<const char*>(normal), 12);
            for (uint32_t v : t) {
                const float q[3] = {float(m.points[v][0]), float(m.points[v][1]), float(m.points[v][2])};
                o.write(reinterpret_cast<const char*>(q), 12);
            }
            const uint16_t attr = 0;
            o.write(reinterpret_cast<const char*>(&attr), 2);
        }
    }
    for (bool binary : {false, true}) {
        std::ofstream o(tmp(binary ? "s_bin.ply" : "s_ascii.ply"), std::ios::binary);
        o << "ply\nformat " << (binary ? "binary_little_endian" : "ascii") << " 1.0\nelement vertex " << m.points.size()
          << "\nproperty float x\nproperty float y\nproperty float z\nelement face " << m.triangles.size()
          << "\nproperty list uchar int vertex_indices\nend_header\n";
        for (auto& p : m.points) {
            if (binary) {
                const float q[3] = {float(p[0]), float(p[1]), float(p[2])};
                o.write(reinterpret_cast<const char*>(q), 12);
            }
            else o << p[0] << " " << p[1] << " " << p[2] << "\n";
        }
        for (auto& t : m.triangles) {
            if (binary) {
                const uint8_t three = 3;
                o.write(reinterpret_cast<const char*>(&three), 1);
                const int32_t idx[3] = {int32_t(t[0]), int32_t(t[1]), int32_t(t[2])};
                o.write(reinterpret_cast<const char*>(idx), 12);
            } else {
                o << "3 " << t[0] << " " << t[1] << " " << t[2] << "\n";
            }
        }
    }
}

}  // namespace

TEST(SurfaceMesh, EveryFormatReadsTheSameClosedSurface) {
    const TriangleMesh ico = icosphere(2);
    writeAll(ico);
    for (const char* f : {"s.obj", "s.off", "s_ascii.stl", "s_bin.stl", "s_ascii.ply", "s_bin.ply"}) {
        SCOPED_TRACE(f);
        const TriangleMesh m = io::readSurfaceMesh(tmp(f));
        EXPECT_EQ(m.triangles.size(), ico.triangles.size());
        EXPECT_EQ(m.points.size(), ico.points.size());  // STL corners welded back
        const SurfaceReport r = checkSurface(m.points, m.triangles);
        EXPECT_EQ(r.openEdges, 0);
        EXPECT_EQ(r.nonManifoldEdges, 0);
        EXPECT_EQ(r.selfIntersections, 0);
        EXPECT_NEAR(r.hi[0] - r.lo[0], 2.0, 0.05);
    }
}

TEST(SurfaceMesh, BrokenFilesAreRefusedWithAReason) {
    writeAll(icosphere(1));
    auto refused = [](const std::string& path, const std::string& why) {
        try {
            io::readSurfaceMesh(path);
            ADD_FAILURE() << path << " was accepted";
        } catch (const io::IoError& e) {
            EXPECT_NE(std::string(e.what()).find(why), std::string::npos) << path << ": " << e.what();
        }
    };
    for (const char* f : {"s.off", "s_ascii.stl", "s_bin.stl", "s_bin.ply", "s_ascii.ply", "s.obj"}) {
        const std::string whole = hexrefine::testing::readFile(tmp(f));
        std::ofstream(tmp(std::string("cut_") + f), std::ios::binary) << whole.substr(0, whole.size() * 2 / 3);
    }
    refused(tmp("cut_s.off"), "cut off");
    refused(tmp("cut_s_ascii.stl"), "cut off");
    refused(tmp("cut_s_bin.stl"), "cut off");
    refused(tmp("cut_s_bin.ply"), "cut off");
    refused(tmp("cut_s_ascii.ply"), "cut off");
    refused(tmp("cut_s.obj"), "cut off");
    std::ofstream(tmp("empty.obj")) << "# no faces\nv 0 0 0\nv 1 0 0\nv 0 1 0\n";
    refused(tmp("empty.obj"), "no triangles");
    std::ofstream(tmp("junk.ply")) << "not a ply\n";
    refused(tmp("junk.ply"), "not a PLY");
    // Headers that announce more than the file holds are refused before any allocation.
    std::ofstream(tmp("huge.ply")) << "ply\nformat ascii 1.0\nelement vertex 3000000000\nproperty float x\n"
                                      "property float y\nproperty float z\nend_header\n0 0 0\n";
    refused(tmp("huge.ply"), "more than the file holds");
    std::ofstream(tmp("empty_element.ply")) << "ply\nformat ascii 1.0\nelement foo 9000000000000000000\nend_header\n";
    refused(tmp("empty_element.ply"), "no properties");
    std::ofstream(tmp("huge.off")) << "OFF\n2000000000 1 0\n0 0 0\n";
    refused(tmp("huge.off"), "cut off");
    std::ofstream(tmp("c.off")) << "COFF\n3 1 0\n0 0 0 1 1 1 1\n1 0 0 1 1 1 1\n0 1 0 1 1 1 1\n3 0 1 2\n";
    refused(tmp("c.off"), "not supported");
    refused(tmp("missing.stl"), "cannot open");
}

TEST(SurfaceMesh, ChecksFindHolesAndSelfIntersections) {
    TriangleMesh open = icosphere(2);
    open.triangles.erase(open.triangles.begin(), open.triangles.begin() + 3);
    const SurfaceReport r = checkSurface(open.points, open.triangles);
    EXPECT_GT(r.openEdges, 0);
    EXPECT_GT(r.largestHole, 0.1);
    EXPECT_LT(r.largestHole, 1.0);

    // Two overlapping spheres: their surfaces cross along a circle. (Not mirror images
    // of each other: then every crossing would be an exact edge-edge touch.)
    TriangleMesh a = icosphere(2, 1.0, 0.0), b = icosphere(3, 0.9, 1.1);
    const uint32_t base = uint32_t(a.points.size());
    a.points.insert(a.points.end(), b.points.begin(), b.points.end());
    for (auto t : b.triangles) a.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
    const SurfaceReport x = checkSurface(a.points, a.triangles);
    EXPECT_GT(x.selfIntersections, 10);
    EXPECT_NEAR(x.intersection[0], 0.6, 0.4);
    EXPECT_EQ(x.openEdges, 0);
}

TEST(SurfaceMesh, CrossingsExactlyOnTriangleEdgesAreFound) {
    // Two unit cubes offset by half their size along every axis: each cube's edges cross
    // the other's faces exactly at the faces' centres, on the diagonals that split them.
    TriangleMesh m;
    for (float o : {0.0f, 0.5f}) {
        const uint32_t base = uint32_t(m.points.size());
        for (int c = 0; c < 8; ++c) m.points.push_back({o + float(c & 1), o + float((c >> 1) & 1), o + float((c >> 2) & 1)});
        const uint32_t quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
        for (const auto& q : quads) {
            m.triangles.push_back({base + q[0], base + q[1], base + q[2]});
            m.triangles.push_back({base + q[0], base + q[2], base + q[3]});
        }
    }
    const SurfaceReport r = checkSurface(m.points, m.triangles);
    EXPECT_EQ(r.openEdges, 0);
    EXPECT_GT(r.selfIntersections, 0);
    // One cube alone, and the two apart, do not intersect.
    TriangleMesh one = m;
    one.triangles.resize(12);
    EXPECT_EQ(checkSurface(one.points, one.triangles).selfIntersections, 0);
    TriangleMesh apart = m;
    for (size_t i = 8; i < 16; ++i) apart.points[i][0] += 2.0f;
    EXPECT_EQ(checkSurface(apart.points, apart.triangles).selfIntersections, 0);
}

TEST(SurfaceMesh, AreaWithinABoxClipsEachTriangle) {
    // The unit cube's six faces, two triangles each, against boxes that hold all of it,
    // half of it (x <= 0.5: the x = 0 face and half of four others) and none of it.
    std::vector<std::array<double, 3>> p;
    for (int c = 0; c < 8; ++c) p.push_back({double(c & 1), double((c >> 1) & 1), double((c >> 2) & 1)});
    std::vector<std::array<uint32_t, 3>> t;
    const uint32_t quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    for (const auto& q : quads) {
        t.push_back({q[0], q[1], q[2]});
        t.push_back({q[0], q[2], q[3]});
    }
    EXPECT_NEAR(surfaceAreaWithin(p, t, {-1, -1, -1}, {2, 2, 2}), 6.0, 1e-12);
    EXPECT_NEAR(surfaceAreaWithin(p, t, {-1, -1, -1}, {0.5, 2, 2}), 3.0, 1e-12);
    EXPECT_NEAR(surfaceAreaWithin(p, t, {0.25, 0.25, -1}, {0.75, 0.75, 2}), 2 * 0.25, 1e-12);  // z faces' middles
    EXPECT_EQ(surfaceAreaWithin(p, t, {3, 3, 3}, {4, 4, 4}), 0.0);
}

TEST(SurfaceMesh, AHugeTriangleAmongSmallOnesIsCheckedAgainstAllItCrosses) {
    // A plane-like triangle 400 times wider than the sphere cuts it at z = 0.1: it crosses
    // exactly the sphere's triangles that straddle that plane.
    TriangleMesh m = icosphere(4);
    int64_t straddling = 0;
    for (const auto& t : m.triangles) {
        int below = 0, above = 0;
        for (uint32_t v : t) (m.points[v][2] < 0.1f ? below : above)++;
        straddling += below > 0 && above > 0;
    }
    const uint32_t base = uint32_t(m.points.size());
    m.points.push_back({-400.f, -400.f, 0.1f});
    m.points.push_back({400.f, -400.f, 0.1f});
    m.points.push_back({0.f, 400.f, 0.1f});
    m.triangles.push_back({base, base + 1, base + 2});
    const SurfaceReport r = checkSurface(m.points, m.triangles);
    EXPECT_GT(straddling, 50);
    EXPECT_EQ(r.selfIntersections, straddling);
    EXPECT_NEAR(r.intersection[2], 0.1, 1e-6);
}

namespace {

// The pair predicate of the check, written out again as the oracle of a brute-force
// count: segment pq crosses the closed triangle abc from one side to the other.
double orient(const std::array<double, 3>& a, const std::array<double, 3>& b, const std::array<double, 3>& c,
              const std::array<double, 3>& d) {
    const double m[3][3] = {{a[0] - d[0], a[1] - d[1], a[2] - d[2]},
                            {b[0] - d[0], b[1] - d[1], b[2] - d[2]},
                            {c[0] - d[0], c[1] - d[1], c[2] - d[2]}};
    return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
           m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
}
int sgn(double v) { return v > 0 ? 1 : v < 0 ? -1 : 0; }
bool crosses(const std::array<double, 3>& p, const std::array<double, 3>& q, const std::array<double, 3>& a,
             const std::array<double, 3>& b, const std::array<double, 3>& c) {
    const int sp = sgn(orient(a, b, c, p)), sq = sgn(orient(a, b, c, q));
    if (sp == 0 || sq == 0 || sp == sq) return false;
    const int s1 = sgn(orient(p, q, a, b)), s2 = sgn(orient(p, q, b, c)), s3 = sgn(orient(p, q, c, a));
    return (s1 >= 0 && s2 >= 0 && s3 >= 0) || (s1 <= 0 && s2 <= 0 && s3 <= 0);
}
int64_t bruteForceCrossings(const TriangleMesh& m) {
    int64_t n = 0;
    for (size_t i = 0; i < m.triangles.size(); ++i)
        for (size_t j = i + 1; j < m.triangles.size(); ++j) {
            const auto& a = m.triangles[i];
            const auto& b = m.triangles[j];
            bool shares = false;
            for (uint32_t u : a)
                for (uint32_t v : b) shares = shares || u == v;
            if (shares) continue;
            bool x = false;
            for (int k = 0; k < 3 && !x; ++k)
                x = crosses(m.points[a[size_t(k)]], m.points[a[size_t((k + 1) % 3)]], m.points[b[0]], m.points[b[1]], m.points[b[2]]) ||
                    crosses(m.points[b[size_t(k)]], m.points[b[size_t((k + 1) % 3)]], m.points[a[0]], m.points[a[1]], m.points[a[2]]);
            n += x;
        }
    return n;
}

void append(TriangleMesh& m, const TriangleMesh& b) {
    const uint32_t base = uint32_t(m.points.size());
    m.points.insert(m.points.end(), b.points.begin(), b.points.end());
    for (auto t : b.triangles) m.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
}

SurfaceReport checkWithThreads(const TriangleMesh& m, int threads) {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, size_t(threads));
    return checkSurface(m.points, m.triangles);
}

}  // namespace

TEST(SurfaceMesh, SplitCellsTestEveryPairOnce) {
    // A dense cluster (two crossing fine spheres, 1,280 + 320 triangles) beside four
    // huge triangles that force the root cells to grow until the cluster sits in one:
    // the octant split must find exactly the crossings a test of every pair finds.
    TriangleMesh m = icosphere(3, 0.01, 0.0);
    append(m, icosphere(2, 0.009, 0.011));
    const int64_t clusterOnly = checkSurface(m.points, m.triangles).selfIntersections;
    const uint32_t b = uint32_t(m.points.size());
    for (double z : {-1000.0, -999.0, 1000.0, 999.0}) {  // far from the cluster, apart from each other
        m.points.push_back({-1e4, -1e4, z});
        m.points.push_back({1e4, -1e4, z});
        m.points.push_back({0, 1e4, z});
    }
    for (uint32_t k = 0; k < 4; ++k) m.triangles.push_back({b + 3 * k, b + 3 * k + 1, b + 3 * k + 2});
    const SurfaceReport r = checkSurface(m.points, m.triangles);
    EXPECT_GT(clusterOnly, 50);
    EXPECT_EQ(r.selfIntersections, clusterOnly);
    EXPECT_EQ(r.selfIntersections, bruteForceCrossings(m));
    EXPECT_EQ(r.uncheckedPairs, 0);
}

TEST(SurfaceMesh, RandomTrianglesMatchABruteForceCount) {
    // 1,500 random triangles of two sizes in a box: many crossings, cells of several depths.
    TriangleMesh m;
    uint64_t s = 12345;
    auto rnd = [&] {
        s = s * 6364136223846793005ull + 1442695040888963407ull;
        return double(s >> 11) / double(1ull << 53);
    };
    for (int t = 0; t < 1500; ++t) {
        const double size = t % 50 == 0 ? 0.6 : 0.08;
        const std::array<double, 3> c = {rnd(), rnd(), rnd()};
        for (int k = 0; k < 3; ++k) m.points.push_back({c[0] + size * rnd(), c[1] + size * rnd(), c[2] + size * rnd()});
        m.triangles.push_back({uint32_t(3 * t), uint32_t(3 * t + 1), uint32_t(3 * t + 2)});
    }
    const SurfaceReport r = checkSurface(m.points, m.triangles);
    EXPECT_GT(r.selfIntersections, 100);
    EXPECT_EQ(r.selfIntersections, bruteForceCrossings(m));
}

TEST(SurfaceMesh, RepeatedTrianglesAreFoundInAnyCornerOrder) {
    TriangleMesh m = icosphere(1);
    const size_t n = m.triangles.size();
    m.triangles.push_back({m.triangles[3][2], m.triangles[3][0], m.triangles[3][1]});  // same ids, rotated
    m.triangles.push_back({m.triangles[5][1], m.triangles[5][0], m.triangles[5][2]});  // flipped
    // The corners of triangle 7 as new vertices (as STL without welding would give).
    const uint32_t b = uint32_t(m.points.size());
    for (uint32_t v : m.triangles[7]) m.points.push_back(m.points[v]);
    m.triangles.push_back({b + 2, b + 1, b});
    const std::vector<uint8_t> rep = repeatedTriangles(m.points, m.triangles);
    EXPECT_EQ(std::count(rep.begin(), rep.end(), 1), 3);
    EXPECT_EQ(rep[n] + rep[n + 1] + rep[n + 2], 3);  // the later copies, not the originals
    const SurfaceReport r = checkSurface(m.points, m.triangles);
    EXPECT_EQ(r.duplicates, 3);
    EXPECT_EQ(r.selfIntersections, 0);
    // Counted once in the area.
    TriangleMesh once = icosphere(1);
    EXPECT_DOUBLE_EQ(surfaceAreaWithin(m.points, m.triangles, r.lo, r.hi),
                     surfaceAreaWithin(once.points, once.triangles, r.lo, r.hi));
}

TEST(SurfaceMesh, CrowdedCrossingsStopAtTheBudgetTheSameForAnyThreadCount) {
    // 4,000 copies of a tetrahedron, each moved a little: every copy crosses most
    // others (~10^8 pairs). The test stops at its budget, counts what it left, and
    // reports the same for one thread and two.
    TriangleMesh m;
    uint64_t s = 7;
    auto rnd = [&] {
        s = s * 6364136223846793005ull + 1442695040888963407ull;
        return double(s >> 11) / double(1ull << 53) - 0.5;
    };
    for (uint32_t k = 0; k < 4000; ++k) {
        const std::array<double, 3> d = {1e-3 * rnd(), 1e-3 * rnd(), 1e-3 * rnd()};
        for (const auto& v : std::vector<std::array<double, 3>>{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}})
            m.points.push_back({v[0] + d[0], v[1] + d[1], v[2] + d[2]});
        const uint32_t b = 4 * k;
        m.triangles.insert(m.triangles.end(), {{b, b + 2, b + 1}, {b, b + 1, b + 3}, {b + 1, b + 2, b + 3}, {b, b + 3, b + 2}});
    }
    const auto t0 = std::chrono::steady_clock::now();
    const SurfaceReport one = checkWithThreads(m, 1);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const SurfaceReport two = checkWithThreads(m, 2);
    const int64_t nt = int64_t(m.triangles.size()), all = nt * (nt - 1) / 2;
    EXPECT_GT(one.selfIntersections, 1000000);
    EXPECT_GT(one.uncheckedPairs, all / 2);
    EXPECT_LE(all - one.uncheckedPairs, kIntersectionPairBudget + kIntersectionPairsPerTriangle * nt);
    EXPECT_LT(seconds, 30.0 * kSlow);
    EXPECT_EQ(two.selfIntersections, one.selfIntersections);
    EXPECT_EQ(two.uncheckedPairs, one.uncheckedPairs);
    EXPECT_EQ(two.intersection, one.intersection);
    EXPECT_EQ(two.unchecked, one.unchecked);
}

TEST(SurfaceMesh, AFanOfSliversNeedsNoPairLoop) {
    // One polygon of 100,000 vertices as a fan: every pair of its triangles shares the
    // apex, so no pair is tested and nothing is left unchecked.
    TriangleMesh m;
    const int n = 100000;
    for (int k = 0; k < n; ++k) m.points.push_back({std::cos(2 * M_PI * k / n), std::sin(2 * M_PI * k / n), 0.0});
    for (uint32_t k = 1; k + 1 < uint32_t(n); ++k) m.triangles.push_back({0, k, k + 1});
    const auto t0 = std::chrono::steady_clock::now();
    const SurfaceReport r = checkSurface(m.points, m.triangles);
    EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 10.0 * kSlow);
    EXPECT_EQ(r.selfIntersections, 0);
    EXPECT_EQ(r.uncheckedPairs, 0);
    EXPECT_EQ(r.openEdges, n);
}

TEST(SurfaceMesh, DegenerateMeansZeroArea) {
    TriangleMesh m = icosphere(1);
    const uint32_t b = uint32_t(m.points.size());
    m.points.insert(m.points.end(), {{5, 5, 5}, {6, 5, 5}, {7, 5, 5}, {5, 5, 5}});
    m.triangles.push_back({b, b + 1, b + 2});  // collinear corners
    m.triangles.push_back({b, b + 3, b + 1});  // two corners at one place
    m.triangles.push_back({b, b, b + 1});      // a repeated id
    EXPECT_EQ(checkSurface(m.points, m.triangles).degenerate, 3);
}

TEST(SurfaceMesh, LevelSetFarFromTheOriginMatchesTheOneAtIt) {
    // The same sphere at the origin and at (1e6, 2e6, -3e6) (exact shifts: the voxel is
    // a power of two): the same voxels, values and transform offset.
    const TriangleMesh a = icosphere(2);
    TriangleMesh b = a;
    for (auto& p : b.points) p = {p[0] + 1e6, p[1] + 2e6, p[2] - 3e6};
    const double voxel = 1.0 / 16;
    auto ga = levelSetFromTriangles(a.points, a.triangles, voxel, 3, 3);
    auto gb = levelSetFromTriangles(b.points, b.triangles, voxel, 3, 3);
    ASSERT_GT(ga->activeVoxelCount(), 1000u);
    EXPECT_EQ(ga->activeVoxelCount(), gb->activeVoxelCount());
    const openvdb::Vec3d shift(1e6, 2e6, -3e6);
    EXPECT_EQ(gb->transform().indexToWorld(openvdb::Vec3d(0)) - ga->transform().indexToWorld(openvdb::Vec3d(0)), shift);
    auto acc = gb->getConstAccessor();
    size_t compared = 0;
    for (auto it = ga->cbeginValueOn(); it; ++it, ++compared) {
        const openvdb::Vec3d w = ga->transform().indexToWorld(it.getCoord()) + shift;
        const openvdb::Coord c = openvdb::Coord::round(gb->transform().worldToIndex(w));
        ASSERT_EQ(acc.getValue(c), *it) << c;
    }
    EXPECT_EQ(compared, ga->activeVoxelCount());
}

TEST(SurfaceMesh, LevelSetVoxelsOpenVdbCannotHoldAreInputErrors) {
    const TriangleMesh m = icosphere(1, 1e-4);
    EXPECT_THROW(levelSetFromTriangles(m.points, m.triangles, 1e-5, 3, 3), InputError);  // under OpenVDB's 1.44e-5
    EXPECT_NO_THROW(levelSetFromTriangles(m.points, m.triangles, 2e-5, 3, 3));
    EXPECT_THROW(levelSetFromTriangles(m.points, m.triangles, std::nan(""), 3, 3), InternalError);
    EXPECT_THROW(levelSetFromTriangles(m.points, m.triangles, 0.0, 3, 3), InternalError);
    // A sliver 10^9 voxels long: beyond the index range, refused before OpenVDB allocates.
    TriangleMesh s;
    s.points = {{0, 0, 0}, {1e9, 0, 0}, {0, 1, 0}};
    s.triangles = {{0, 1, 2}};
    EXPECT_THROW(levelSetFromTriangles(s.points, s.triangles, 1.0, 3, 3), InputError);
    // 1e14 from the origin at a voxel of 1/256 (2.6e16 voxels): OpenVDB failed inside
    // mesh-to-volume ("Non-zero scale values required"); 1e6 is fine.
    TriangleMesh far = icosphere(1, 0.1);
    for (auto& p : far.points) p[0] += 1e14;
    EXPECT_THROW(levelSetFromTriangles(far.points, far.triangles, 1.0 / 256, 3, 3), InputError);
    for (auto& p : far.points) p[0] -= 1e14 - 1e6;
    EXPECT_GT(levelSetFromTriangles(far.points, far.triangles, 1.0 / 256, 3, 3)->activeVoxelCount(), 1000u);
}

TEST(SurfaceMesh, ReadersAcceptWhatTheFormatsAllow) {
    // A tetrahedron as PLY faces before vertices; as STL two solids (two faces each),
    // tabs and CRLF; OBJ relative indices and v/vt/vn; OFF counts on the header line.
    const char* tet = "0 0 0\n1 0 0\n0 1 0\n0 0 1\n";
    const char* faces = "3 0 2 1\n3 0 1 3\n3 1 2 3\n3 0 3 2\n";
    std::ofstream(tmp("f.ply")) << "ply\nformat ascii 1.0\nelement face 4\nproperty list uchar int vertex_indices\n"
                                   "element vertex 4\nproperty double x\nproperty double y\nproperty double z\nend_header\n"
                                << faces << tet;
    auto facet = [](const char* a, const char* b, const char* c) {
        return std::string(" facet normal 0 0 0\r\n  outer loop\r\n\tvertex ") + a + "\r\n\tvertex " + b + "\r\n\tvertex " + c +
               "\r\n  endloop\r\n endfacet\r\n";
    };
    std::ofstream(tmp("s.stl"), std::ios::binary)
        << "solid a\r\n" + facet("0 0 0", "0 1 0", "1 0 0") + facet("0 0 0", "1 0 0", "0 0 1") + "endsolid a\r\nsolid b\r\n" +
               facet("1 0 0", "0 1 0", "0 0 1") + facet("0 0 0", "0 0 1", "0 1 0") + "endsolid b\r\n";
    std::ofstream(tmp("r.obj")) << "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvt 0 0\nvn 0 0 1\n"
                                   "f -4/1/1 -2//1 -3/1\nf 1 2 4\nf 2/1 3/1 4/1\nf -4 -1 -2\n";
    std::ofstream(tmp("h.off")) << "OFF 4 4 0\n" << tet << faces;
    for (const char* f : {"f.ply", "s.stl", "r.obj", "h.off"}) {
        SCOPED_TRACE(f);
        const TriangleMesh m = io::readSurfaceMesh(tmp(f));
        EXPECT_EQ(m.triangles.size(), 4u);
        EXPECT_EQ(m.points.size(), 4u);
        const SurfaceReport r = checkSurface(m.points, m.triangles);
        EXPECT_EQ(r.openEdges, 0);
        EXPECT_NEAR(surfaceAreaWithin(m.points, m.triangles, r.lo, r.hi), 1.5 + std::sqrt(3.0) / 2, 1e-12);
    }
    // A flat closed box (a cube squashed to z = 0) encloses nothing: refused.
    std::ofstream(tmp("flat.obj")) << "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n"
                                      "f 1 3 4 2\nf 5 6 8 7\nf 1 2 6 5\nf 3 7 8 4\nf 1 5 7 3\nf 2 4 8 6\n";
    try {
        io::readSurfaceMesh(tmp("flat.obj"));
        ADD_FAILURE() << "a flat box was accepted";
    } catch (const io::IoError& e) {
        EXPECT_NE(std::string(e.what()).find("lie in one plane"), std::string::npos) << e.what();
    }
    // Double coordinates stay double: a float would round 1000000.1 to 1000000.125.
    std::ofstream(tmp("d.obj")) << "v 1000000.1 0 0\nv 1000001 0 0\nv 1000000.1 1 0\nv 1000000.1 0 1\n"
                                   "f 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n";
    EXPECT_EQ(io::readSurfaceMesh(tmp("d.obj")).points[0][0], 1000000.1);
}
