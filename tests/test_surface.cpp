// Surface meshes in: every format reads the same surface, broken files are refused
// with a reason, and the surface checks find holes and self-intersections.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <unistd.h>

#include "core/surface_check.h"
#include "io/atomic_file.h"
#include "io/surface_mesh.h"
#include "tests/test_files.h"

using namespace hexrefine;
using io::TriangleMesh;

namespace {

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

// Per test (ctest runs them in parallel), per process.
std::string tmp(const std::string& name) {
    return "/tmp/hexrefine_test_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "_" +
           std::to_string(getpid()) + "_" + name;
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
