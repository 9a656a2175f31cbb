// Surface-mesh input through the real command line (issue 8): every defect found in
// the readers, the surface checks and the mesh-to-level-set conversion, as a run that
// failed before its fix. Bad input exits 2 with a message that names the problem,
// never 3 or a crash; what is printed is the same for any thread count.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "tests/cli_fixture.h"
#include "tests/test_files.h"
#include "tests/test_scale.h"

namespace {

using hexrefine::testing::kSlow;

using hexrefine::testing::Cli;
using hexrefine::testing::Result;
using hexrefine::testing::readFile;
using hexrefine::testing::writeFile;

using Point = std::array<double, 3>;
using Tri = std::array<int, 3>;

// The unit cube at offset o (12 triangles, outward).
void cube(double o, std::vector<Point>& p, std::vector<Tri>& t) {
    const int base = int(p.size());
    for (int c = 0; c < 8; ++c) p.push_back({o + (c & 1), o + ((c >> 1) & 1), o + ((c >> 2) & 1)});
    const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    for (const auto& q : quads) {
        t.push_back({base + q[0], base + q[1], base + q[2]});
        t.push_back({base + q[0], base + q[2], base + q[3]});
    }
}

std::string num(double v) {
    char b[40];
    std::snprintf(b, sizeof b, "%.17g", v);
    return b;
}

std::string obj(const std::vector<Point>& p, const std::vector<Tri>& t) {
    std::string s;
    for (const auto& q : p) s += "v " + num(q[0]) + " " + num(q[1]) + " " + num(q[2]) + "\n";
    for (const auto& f : t) s += "f " + std::to_string(f[0] + 1) + " " + std::to_string(f[1] + 1) + " " + std::to_string(f[2] + 1) + "\n";
    return s;
}

std::string asciiStl(const std::vector<Point>& p, const std::vector<Tri>& t, bool upper) {
    std::string s = "solid cube\n";
    for (const auto& f : t) {
        s += " facet normal 0 0 0\n  outer loop\n";
        for (int v : f) s += "   vertex " + num(p[size_t(v)][0]) + " " + num(p[size_t(v)][1]) + " " + num(p[size_t(v)][2]) + "\n";
        s += "  endloop\n endfacet\n";
    }
    s += "endsolid cube\n";
    if (upper)
        for (char& c : s) c = char(std::toupper(static_cast<unsigned char>(c)));
    return s;
}

std::string plyHeader(size_t nv, size_t nf, const std::string& extra = "") {
    return "ply\nformat ascii 1.0\n" + extra + "element vertex " + std::to_string(nv) +
           "\nproperty float x\nproperty float y\nproperty float z\nelement face " + std::to_string(nf) +
           "\nproperty list uchar int vertex_indices\nend_header\n";
}

std::string plyBody(const std::vector<Point>& p, const std::vector<Tri>& t) {
    std::string s;
    for (const auto& q : p) s += num(q[0]) + " " + num(q[1]) + " " + num(q[2]) + "\n";
    for (const auto& f : t) s += "3 " + std::to_string(f[0]) + " " + std::to_string(f[1]) + " " + std::to_string(f[2]) + "\n";
    return s;
}

// The hex count from a run's summary ("mesh  N hexes, ...").
std::string meshLine(const std::string& out) {
    const size_t at = out.find("\nmesh ");
    return at == std::string::npos ? "" : out.substr(at + 1, out.find('\n', at + 1) - at - 1);
}


// Two Abaqus files of one mesh placed differently: elements and sets must be the same
// text; the node lines come back side by side (same ids) for the caller to compare.
std::vector<std::pair<Point, Point>> matchingNodes(const std::string& na, const std::string& nb) {
    std::vector<std::pair<Point, Point>> out;
    const size_t ea = na.find("*Element"), eb = nb.find("*Element");
    if (ea == std::string::npos || eb == std::string::npos) {
        ADD_FAILURE() << "no *Element section";
        return out;
    }
    EXPECT_TRUE(na.compare(ea, std::string::npos, nb, eb, std::string::npos) == 0) << "elements or sets differ";
    std::istringstream sa(na.substr(na.find("*Node\n") + 6, ea)), sb(nb.substr(nb.find("*Node\n") + 6, eb));
    std::string la, lb;
    while (std::getline(sa, la) && std::getline(sb, lb) && la[0] != '*' && lb[0] != '*') {
        long ia, ib;
        Point a, b;
        if (std::sscanf(la.c_str(), "%ld, %lf, %lf, %lf", &ia, &a[0], &a[1], &a[2]) != 4 ||
            std::sscanf(lb.c_str(), "%ld, %lf, %lf, %lf", &ib, &b[0], &b[1], &b[2]) != 4 || ia != ib) {
            ADD_FAILURE() << "node lines differ in form or id: " << la << " / " << lb;
            return {};
        }
        out.push_back({a, b});
    }
    return out;
}

}  // namespace

// A georeferenced model: the unit cube at (1e6, 1e6, 1e6) became a level set in float
// index space (world / voxel = 2.56e8, float step 32 voxels) and kept no hex. Now the
// same mesh as the cube at the origin, node for node shifted by 1e6.
TEST_F(Cli, SurfaceFarFromTheOriginGivesTheSameMeshShifted) {
    std::vector<Point> p0, p6;
    std::vector<Tri> t0, t6;
    cube(0, p0, t0);
    cube(1e6, p6, t6);
    writeFile(path("near.obj"), obj(p0, t0));
    writeFile(path("far.obj"), obj(p6, t6));
    Result a = run("refine " + path("near.obj") + " --cells 8 --levels 2 --keep inside -o " + path("near.inp"));
    Result b = run("refine " + path("far.obj") + " --cells 8 --levels 2 --keep inside -o " + path("far.inp"));
    ASSERT_EQ(a.status, 0) << a.err;
    ASSERT_EQ(b.status, 0) << b.err;
    EXPECT_NE(meshLine(a.out), "");
    EXPECT_EQ(meshLine(a.out), meshLine(b.out));
    // Nodes: the same count, each shifted by 1e6; elements and sets: the same text.
    const auto nodes = matchingNodes(readFile(path("near.inp")), readFile(path("far.inp")));
    for (const auto& [a, b] : nodes)
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(b[size_t(c)] - a[size_t(c)], 1e6, 1e-6);
    EXPECT_GT(nodes.size(), 1000u);
    // At 1e14 doubles are 0.02 apart, coarser than a thousandth of the finest cell (the first
    // fix exited 3 from inside OpenVDB; before it, the run did not end within a minute). The
    // pipeline refuses it before the level set's own check (2^40 voxels) is reached.
    std::vector<Point> pf;
    std::vector<Tri> tf;
    cube(1e14, pf, tf);
    writeFile(path("farther.obj"), obj(pf, tf));
    expectRefused("refine " + path("farther.obj") + " --cells 8 --levels 2 -o " + path("o.inp"),
                  "coordinates cannot be told apart");
}

// A 3 mm part modelled in metres exited 3: its level-set voxel (1.2e-5) is below the
// smallest OpenVDB's transforms take. The level set is now made in working units, the
// world times 2^17 here (voxel 1.536): the mesh is node for node the mesh of the part made
// 2^17 times larger, divided by 2^17, and it checks clean. (The comparison is at the
// working scale itself: OpenVDB's mesh-to-volume fills a cube's interior differently at
// voxels of 1.5 and 3, so other powers of two can differ where faces lie on cell faces.)
TEST_F(Cli, AMillimetrePartInMetresIsTheSameMeshAsAtItsWorkingScale) {
    const double side = 0.003, big = std::ldexp(side, 17);
    for (double size : {side, big}) {
        std::vector<Point> p;
        std::vector<Tri> t;
        cube(0, p, t);
        for (auto& q : p)
            for (double& c : q) c = c * size - size / 3;  // off-centre: the origin is not a corner
        writeFile(path(size == side ? "small.obj" : "big.obj"), obj(p, t));
    }
    const std::string opts = " --cells 8 --levels 2 --voxels-per-cell 8 --keep inside --validate";
    Result a = run("refine " + path("small.obj") + opts + " -o " + path("small.inp") + " -o " + path("small.vtu"));
    Result b = run("refine " + path("big.obj") + opts + " -o " + path("big.inp"));
    ASSERT_EQ(a.status, 0) << a.err;
    ASSERT_EQ(b.status, 0) << b.err;
    EXPECT_NE(a.out.find("voxel 1.17188e-05"), std::string::npos) << a.out;  // below OpenVDB's 1.44e-5
    EXPECT_NE(meshLine(a.out), "");
    EXPECT_EQ(meshLine(a.out), meshLine(b.out));
    const auto nodes = matchingNodes(readFile(path("small.inp")), readFile(path("big.inp")));
    size_t differ = 0;
    for (const auto& [a, b] : nodes)
        for (int c = 0; c < 3; ++c) differ += std::ldexp(a[size_t(c)], 17) != b[size_t(c)];
    EXPECT_GT(nodes.size(), 1000u);
    EXPECT_EQ(differ, 0u);
    Result c = run("check " + path("small.vtu"));
    EXPECT_EQ(c.status, 0) << c.out << c.err;
}

// Found by fuzz_ply (long run of 2026-12-15): a face list count of 3.2e65 was converted
// to an integer for the message (undefined behaviour; the message said
// -9223372036854775808 entries). Now the count is named as read.
TEST_F(Cli, AHugePlyListCountIsNamedAsRead) {
    writeFile(path("huge.ply"), plyHeader(3, 1) + "0 0 0\n1 0 0\n0 1 0\n" + std::string(66, '3') + " 0 1 2\n");
    expectRefused("refine " + path("huge.ply") + " -o " + path("o.vtu"), "face 0 has a list of 3.33333e+65 entries");
}

// A cube whose 8 corners coincide, and a PLY without x/y/z, were meshed as a surface of
// zero area (a grid around the origin with nothing in it); a flat box as a solid.
TEST_F(Cli, SurfacesOfZeroAreaAreRefused) {
    std::vector<Point> p;
    std::vector<Tri> t;
    cube(0, p, t);
    for (auto& q : p) q = {0.5, 0.5, 0.5};
    writeFile(path("point.obj"), obj(p, t));
    expectRefused("refine " + path("point.obj") + " -o " + path("o.vtu"), "all 12 triangles have zero area");
    // A closed box squashed flat (z = 0 everywhere) was meshed as if it held a volume.
    std::vector<Point> f;
    std::vector<Tri> ft;
    cube(0, f, ft);
    for (auto& q : f) q[2] = 0;
    writeFile(path("flat.obj"), obj(f, ft));
    expectRefused("refine " + path("flat.obj") + " -o " + path("o.vtu"), "all its vertices lie in one plane");
    std::vector<Point> c;
    std::vector<Tri> ct;
    cube(0, c, ct);
    std::string ply = plyHeader(c.size(), ct.size()) + plyBody(c, ct);
    for (const char* axis : {"x\n", "y\n", "z\n"}) {
        std::string noAxis = ply;
        noAxis.replace(noAxis.find(std::string("float ") + axis), 7, std::string("float w") + axis[0] + "\n");
        writeFile(path("noxyz.ply"), noAxis);
        expectRefused("refine " + path("noxyz.ply") + " -o " + path("o.vtu"), "no x, y and z properties");
    }
}

// A directory named like a mesh failed inside the stream library: exit 3.
TEST_F(Cli, ADirectoryNamedLikeAMeshIsRefused) {
    ASSERT_EQ(mkdir(path("x.obj").c_str(), 0755), 0);
    const auto before = leftovers({});
    Result r = run("refine " + path("x.obj") + " -o " + path("o.vtu"));
    EXPECT_EQ(r.status, 2) << r.err;
    EXPECT_NE(r.err.find("is a directory"), std::string::npos) << r.err;
    EXPECT_EQ(leftovers(before), std::vector<std::string>{});
}

// Text files with a UTF-8 byte-order mark, an upper-case ascii STL and a PLY comment
// that holds the words end_header are read as what they are: the same mesh as the
// plain file (they were refused, or read as binary or as empty).
TEST_F(Cli, ByteOrderMarksUpperCaseStlAndPlyCommentsReadAsThePlainFile) {
    std::vector<Point> p;
    std::vector<Tri> t;
    cube(0, p, t);
    const std::string bom = "\xEF\xBB\xBF";
    writeFile(path("plain.obj"), obj(p, t));
    const std::string out = " --cells 4 --levels 1 -o " + path("o.vtu");
    Result plain = run("refine " + path("plain.obj") + out);
    ASSERT_EQ(plain.status, 0) << plain.err;
    const std::string want = meshLine(plain.out);
    ASSERT_NE(want, "");
    const std::vector<std::pair<std::string, std::string>> files = {
        {"bom.obj", bom + obj(p, t)},
        {"bom.off", bom + "OFF\n8 12 0\n" + [&] {
             std::string s;
             for (const auto& q : p) s += num(q[0]) + " " + num(q[1]) + " " + num(q[2]) + "\n";
             for (const auto& f : t) s += "3 " + std::to_string(f[0]) + " " + std::to_string(f[1]) + " " + std::to_string(f[2]) + "\n";
             return s;
         }()},
        {"bom.ply", bom + plyHeader(p.size(), t.size()) + plyBody(p, t)},
        {"comment.ply", plyHeader(p.size(), t.size(), "comment written before end_header was fixed\n") + plyBody(p, t)},
        {"upper.stl", asciiStl(p, t, true)},
        {"bom_upper.stl", bom + asciiStl(p, t, true)},
        {"bom.stl", bom + asciiStl(p, t, false)},
    };
    for (const auto& [name, bytes] : files) {
        SCOPED_TRACE(name);
        writeFile(path(name), bytes);
        Result r = run("refine " + path(name) + out);
        EXPECT_EQ(r.status, 0) << r.err;
        EXPECT_EQ(meshLine(r.out), want);
        std::remove(path(name).c_str());
    }
}

// Messages that named the wrong problem.
TEST_F(Cli, SurfaceMessagesNameTheProblem) {
    const std::string out = " -o " + path("o.vtu");
    // OBJ counts from 1: index 0 said "refers to vertex 0 of 3 (is the file cut off?)".
    writeFile(path("zero.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
    expectRefused("refine " + path("zero.obj") + out, "zero.obj:4: vertex index 0: OBJ indices start at 1");
    writeFile(path("ahead.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
    expectRefused("refine " + path("ahead.obj") + out, "refers to vertex 4 but only 3 are defined before it");
    writeFile(path("back.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n");
    expectRefused("refine " + path("back.obj") + out, "refers to vertex -4 but only 3 are defined before it");
    // OFF counts: "'2.0' is not an index".
    writeFile(path("count.off"), "OFF\n2.0 1 0\n");
    expectRefused("refine " + path("count.off") + out, "count.off:2: the OFF vertex count '2.0' is not a whole number");
    writeFile(path("faces.off"), "OFF\n3 x 0\n0 0 0\n1 0 0\n0 1 0\n");
    expectRefused("refine " + path("faces.off") + out, "the OFF face count 'x' is not a whole number");
    writeFile(path("k.off"), "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3.0 0 1 2\n");
    expectRefused("refine " + path("k.off") + out, "face 0's vertex count '3.0' is not a whole number");
    writeFile(path("range.off"), "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n");
    expectRefused("refine " + path("range.off") + out, "face 0 refers to vertex 3 of 3 (OFF indices start at 0)");
    // Something that is no STL at all: as binary it would announce 1.6 billion triangles.
    writeFile(path("text.stl"), std::string(200, 'x'));
    expectRefused("refine " + path("text.stl") + out, "is not an STL file: it does not start with 'solid'");
    // A cut-off binary STL still says so.
    std::string bin(84 + 50, '\0');
    bin[80] = 2;
    writeFile(path("cut.stl"), bin);
    expectRefused("refine " + path("cut.stl") + out, "cut off: its header announces 2 triangles but only 1 are there");
    // Coordinates no model needs, whose squares and cubes overflowed in the checks.
    writeFile(path("huge.obj"), "v 0 0 0\nv 1e300 0 0\nv 0 1e300 0\nv 0 0 1e300\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n");
    expectRefused("refine " + path("huge.obj") + out, "huge.obj:2: coordinate 1e+300 is not finite or beyond +-1e15");
    // A face listed before the vertices in a PLY used to be checked against no vertices.
    std::vector<Point> p;
    std::vector<Tri> t;
    cube(0, p, t);
    std::string body = plyBody(p, t);
    const size_t split = body.find("3 ");
    const std::string swapped = "ply\nformat ascii 1.0\nelement face 12\nproperty list uchar int vertex_indices\nelement vertex 8\n"
                                "property float x\nproperty float y\nproperty float z\nend_header\n" +
                                body.substr(split) + body.substr(0, split);
    writeFile(path("faces_first.ply"), swapped);
    Result r = run("refine " + path("faces_first.ply") + " --cells 8 --levels 1" + out);
    EXPECT_EQ(r.status, 0) << r.err;
}

// Coincident copies of a solid made the pair tests and the level set quadratic: 8,000
// tetrahedra on top of each other took well over a minute (2,000: 21 s). Each repeat is
// now named once and made once.
TEST_F(Cli, ThousandsOfCoincidentTetrahedraFinishQuickly) {
    std::string s;
    for (int k = 0; k < 8000; ++k) s += "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n";
    for (int k = 0; k < 8000; ++k) {
        const int b = 4 * k + 1;
        s += "f " + std::to_string(b) + " " + std::to_string(b + 2) + " " + std::to_string(b + 1) + "\n";
        s += "f " + std::to_string(b) + " " + std::to_string(b + 1) + " " + std::to_string(b + 3) + "\n";
        s += "f " + std::to_string(b + 1) + " " + std::to_string(b + 2) + " " + std::to_string(b + 3) + "\n";
        s += "f " + std::to_string(b) + " " + std::to_string(b + 3) + " " + std::to_string(b + 2) + "\n";
    }
    writeFile(path("tets.obj"), s);
    const auto t0 = std::chrono::steady_clock::now();
    Result r = run("refine " + path("tets.obj") + " --cells 8 --levels 1 -o " + path("o.vtu"));
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.err.find("repeats 31996 triangles"), std::string::npos) << r.err;
    EXPECT_LT(seconds, 20.0 * kSlow);
}

// One warped polygon of 200,000 vertices (a fan of triangles sharing a corner) was a
// quadratic pair loop: 100 s. Now the fan's shared corner is seen without pairing, and
// the open polygon is refused as open.
TEST_F(Cli, AHugePolygonIsCheckedQuickly) {
    const int n = 200000;
    std::string s;
    for (int k = 0; k < n; ++k) {
        const double a = 2 * M_PI * k / n;
        s += "v " + num(std::cos(a)) + " " + num(std::sin(a)) + " " + num(0.1 * std::sin(3 * a)) + "\n";  // not flat
    }
    s += "f";
    for (int k = 1; k <= n; ++k) s += " " + std::to_string(k);
    s += "\n";
    writeFile(path("disc.obj"), s);
    const auto t0 = std::chrono::steady_clock::now();
    expectRefused("refine " + path("disc.obj") + " -o " + path("o.vtu"), "disc.obj is open: 200000 edges border one triangle");
    EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 20.0 * kSlow);
}

// The crossing named in the self-intersection warning was whichever thread locked
// first; of two equal holes, the one last in hash order was named. Now the pair and
// the hole with the smallest ids, for any thread count.
TEST_F(Cli, SelfIntersectionAndHoleMessagesAreTheSameForAnyThreadCount) {
    // Two pairs of crossing cubes among closed, separate tetrahedra: one pair early in
    // the triangle ids, after 2,000 clean triangles, the other just past the middle,
    // where a second thread starts.
    std::vector<Point> p;
    std::vector<Tri> t;
    auto tets = [&](int n, double y) {
        for (int k = 0; k < n; ++k) {
            const int b = int(p.size());
            const double x = -6 + 0.25 * (k % 32), z = 3 + 0.25 * (k / 32);
            p.insert(p.end(), {{x, y, z}, {x + 0.1, y, z}, {x, y + 0.1, z}, {x, y, z + 0.1}});
            t.insert(t.end(), {{b, b + 2, b + 1}, {b, b + 1, b + 3}, {b + 1, b + 2, b + 3}, {b, b + 3, b + 2}});
        }
    };
    tets(500, 0);
    cube(0, p, t);
    cube(0.5, p, t);
    cube(-5, p, t);
    cube(-5.5, p, t);
    tets(487, 1);
    writeFile(path("row.obj"), obj(p, t));
    // Two equal holes far apart: the one with the smaller vertex ids is named.
    std::vector<Point> q;
    std::vector<Tri> u;
    cube(0, q, u);
    cube(5, q, u);
    u.erase(u.begin() + 12);  // the first triangle of the second cube (ids 8..15)
    u.erase(u.begin() + 1);   // the second of the first cube's first face (ids 0, 1, 3)
    writeFile(path("holes.obj"), obj(q, u));
    for (const char* file : {"row.obj", "holes.obj"}) {
        std::string first;
        for (int threads : {1, 2, 1, 2}) {
            Result r = run("refine " + path(file) + " --allow-open --cells 4 --levels 1 --threads " + std::to_string(threads) +
                           " -o " + path("o.vtu"));
            ASSERT_EQ(r.status, 0) << r.err;
            ASSERT_NE(r.err.find(std::string(file) == "row.obj" ? "intersects itself" : "is open"), std::string::npos) << r.err;
            if (first.empty()) first = r.err;
            EXPECT_EQ(r.err, first) << "--threads " << threads;
        }
        // The first pair of cubes' first crossing (the low corner of the two triangles'
        // overlap); the first cube's hole.
        EXPECT_NE(first.find(std::string(file) == "row.obj" ? "near (0.5, 0.5, 1)" : "near (0.5, 0.5, 0)"), std::string::npos)
            << first;
    }
}
