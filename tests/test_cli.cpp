// The real command line on good and bad input: every bad input gets a clear message
// on stderr, exit status 2, and leaves no output (nor temporary) file behind.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <openvdb/openvdb.h>
#include <openvdb/tools/LevelSetSphere.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <dirent.h>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>

#include "core/sanitizer.h"
#include "tests/cli_fixture.h"
#include "tests/test_files.h"
#include "tests/test_scale.h"

namespace {

using hexrefine::testing::Cli;
using hexrefine::testing::Result;
using hexrefine::testing::readFile;

}  // namespace

TEST_F(Cli, RefinesAndChecksABox) {
    Result r = run("refine --dims 8,8,8 --refine-box 3,3,3:5,5,5=1 -o " + path("m.vtu") + " -o " + path("m.vdb") +
                   " --validate --report " + path("r.json"));
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.out.find("hexes"), std::string::npos);
    EXPECT_NE(r.out.find("scaled Jacobian min"), std::string::npos);
    EXPECT_NE(r.out.find("conformity: ok"), std::string::npos);
    Result c = run("check " + path("m.vtu"));
    EXPECT_EQ(c.status, 0) << c.out;
    EXPECT_NE(c.out.find("coverage: ok"), std::string::npos);
    EXPECT_NE(readFile(path("r.json")).find("\"scaled_jacobian\""), std::string::npos);
    // Nothing but the three outputs.
    auto left = leftovers({});
    std::sort(left.begin(), left.end());
    EXPECT_EQ(left, (std::vector<std::string>{"m.vdb", "m.vtu", "r.json"}));
}

TEST_F(Cli, ReadsTargetLevelsFromEveryScalarGridType) {
    auto f = openvdb::FloatGrid::create(0.f);
    f->setName("levels");
    f->tree().setValue(openvdb::Coord(2, 2, 2), 2.f);
    auto b = openvdb::BoolGrid::create(false);
    b->setName("mask");
    b->tree().setValue(openvdb::Coord(4, 4, 4), true);
    auto i = openvdb::Int32Grid::create(0);
    i->setName("ints");
    i->tree().setValue(openvdb::Coord(1, 1, 1), 1);
    openvdb::io::File(path("t.vdb")).write({f, b, i});
    for (const char* g : {"levels", "mask", "ints"}) {
        Result r = run("refine --dims 6,6,6 --target-levels " + path("t.vdb") + ":" + g + " -o " + path("o.vtu") +
                       " --validate");
        EXPECT_EQ(r.status, 0) << g << ": " << r.err;
        EXPECT_NE(r.out.find("coverage: ok"), std::string::npos) << r.out;
    }
}

TEST_F(Cli, BadVdbInputs) {
    const std::string out = " -o " + path("o.vtu");
    expectRefused("refine --dims 4,4,4 --target-levels " + path("missing.vdb") + out, "no such file");
    {
        std::ofstream(path("text.vdb")) << "this is not a vdb file\n";
        expectRefused("refine --dims 4,4,4 --target-levels " + path("text.vdb") + out, "not a readable VDB file");
    }
    {
        auto g = openvdb::FloatGrid::create(0.f);
        g->setName("levels");
        for (int k = 0; k < 8; ++k) g->tree().setValue(openvdb::Coord(k, k, k), 1.f);
        writeGrid("full.vdb", g);
        const std::string whole = readFile(path("full.vdb"));
        std::ofstream(path("cut.vdb"), std::ios::binary) << whole.substr(0, whole.size() / 2);
        expectRefused("refine --dims 8,8,8 --target-levels " + path("cut.vdb") + out, "cut off");
        expectRefused("refine --dims 8,8,8 --target-levels " + path("full.vdb") + ":nosuch" + out,
                      "no grid named 'nosuch'");
        expectRefused("refine --dims 4,4,4 --target-levels " + path("full.vdb") + out, "outside --dims");
    }
    {
        // A level set read in parallel (delayed loading): cut off or with corrupt leaf data,
        // still a clear error and a clean exit.
        auto ls = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(20.f, openvdb::Vec3f(0), 0.5f);
        ls->setName("ball");
        writeGrid("ball.vdb", ls);
        std::string bytes = readFile(path("ball.vdb"));
        std::ofstream(path("ball_cut.vdb"), std::ios::binary) << bytes.substr(0, bytes.size() - 3);
        expectRefused("refine " + path("ball_cut.vdb") + " --cells 8" + out, "is cut off");
        for (size_t i = bytes.size() / 2; i < bytes.size() / 2 + 512; ++i) bytes[i] = char(0x5A);
        std::ofstream(path("ball_bad.vdb"), std::ios::binary) << bytes;
        expectRefused("refine " + path("ball_bad.vdb") + " --cells 8" + out, "corrupt");
    }
    {
        auto g = openvdb::FloatGrid::create(0.f);
        g->setName("neg");
        g->tree().setValue(openvdb::Coord(1, 1, 1), -1.f);
        auto h = openvdb::FloatGrid::create(0.f);
        h->setName("frac");
        h->tree().setValue(openvdb::Coord(1, 1, 1), 1.5f);
        openvdb::io::File(path("bad.vdb")).write({g, h});
        expectRefused("refine --dims 4,4,4 --target-levels " + path("bad.vdb") + out, "choose one with");
        expectRefused("refine --dims 4,4,4 --target-levels " + path("bad.vdb") + ":neg" + out, "is not a level");
        expectRefused("refine --dims 4,4,4 --target-levels " + path("bad.vdb") + ":frac" + out, "is not a level");
    }
}

TEST_F(Cli, BadDimsAndOptions) {
    const std::string box = " --refine-box 0,0,0:1,1,1=1 -o " + path("o.vtu");
    expectRefused("refine --dims 0,4,4" + box, "at least one cell");
    expectRefused("refine --dims 4,four,4" + box, "not a number");
    expectRefused("refine --dims 4,4" + box, "three comma-separated values");
    expectRefused("refine --dims 2e9,2e9,2e9" + box, "memory");
    expectRefused("refine --dims 4,4,4 --refine-box 0,0,0:9,1,1=1 -o " + path("o.vtu"), "outside --dims");
    expectRefused("refine --dims 4,4,4 --refine-box 0,0,0:1,1,1=-1 -o " + path("o.vtu"), "level must be >= 0");
    expectRefused("refine --dims 4,4,4 --refine-box 0,0,0:1,1,1=1.5 -o " + path("o.vtu"), "not a whole number");
    expectRefused("refine --dims 4,4,4 --refine-box 0,0,0:1,1,1=1 -o " + path("o.stl"), "unknown output extension");
    expectRefused("refine --dims 4,4,4 --refine-box 0,0,0:1,1,1=1 -o /nonexistent-dir/o.vtu", "cannot write");
    {
        std::ofstream(path("plain")) << "x";
        expectRefused("refine --dims 4,4,4 --refine-box 0,0,0:1,1,1=1 -o " + path("plain") + "/o.vtu",
                      "cannot write");
        std::remove(path("plain").c_str());
    }
    for (const char* t : {"0", "-2", "abc", "1.5", "100000"})
        expectRefused("refine --dims 4,4,4 --threads " + std::string(t) + box, "--threads");
    expectRefused("refine --dims 4,4,4 --frobnicate" + box, "unknown option '--frobnicate'");
    expectRefused("refine --dims 4,4,4 -o " + path("o.vtu"), "--target-levels");
    expectRefused("frobnicate", "unknown command");
    for (const char* m : {"-1", "0", "nan"}) expectRefused("refine --dims 4,4,4 --max-memory " + std::string(m) + box, "--max-memory");
    // Coordinates that doubles cannot tell apart (a 1e-7 cell at 1e9), volumes that
    // overflow (1e120) or underflow: refused before any work, not validated as ok.
    expectRefused("refine --dims 4,4,4 --origin 1e9,0,0 --cell-size 1e-7 --validate" + box, "cannot be told apart");
    expectRefused("refine --dims 4,4,4 --cell-size 1e120 --validate" + box, "beyond double precision");
    expectRefused("refine --dims 4,4,4 --cell-size 1e-120 --validate" + box, "beyond double precision");
    // The same cell near the origin of coordinates is fine.
    EXPECT_EQ(run("refine --dims 4,4,4 --origin 1,0,0 --cell-size 1e-7 --validate -q" + box).status, 0);
    std::remove(path("o.vtu").c_str());
}

// Whatever the paths and messages hold (tabs, quotes, backslashes, control and non-UTF-8
// bytes), the JSON report parses, and gives the paths back.
TEST_F(Cli, TheReportIsValidJsonForAnyPath) {
    const std::string odd = path("a\tb \"q\" back\\slash \x01 \xff.vtu");
    const std::string report = path("r.json");
    const std::string cmd = std::string(HEXREFINE_BIN) + " refine --dims 4,4,4 --refine-box 1,1,1:2,2,2=1 -q -o '" +
                            odd + "' --report " + report;
    ASSERT_EQ(std::system(cmd.c_str()), 0);
    nlohmann::json j;
    ASSERT_NO_THROW(j = nlohmann::json::parse(readFile(report))) << readFile(report);
    ASSERT_EQ(j["outputs"].size(), 1u);
    const std::string back = j["outputs"][0];
    EXPECT_EQ(back.substr(0, odd.size() - 5), odd.substr(0, odd.size() - 5));  // up to the invalid byte
    EXPECT_TRUE(j["scaled_jacobian"]["min"].is_number());
}

TEST_F(Cli, CheckRejectsBrokenFiles) {
    std::ofstream(path("junk.vtu")) << "not a mesh";
    Result r = run("check " + path("junk.vtu"));
    EXPECT_EQ(r.status, 2);
    EXPECT_NE(r.err.find("not a VTK XML"), std::string::npos) << r.err;
    ASSERT_EQ(run("refine --dims 6,6,6 --refine-box 2,2,2:3,3,3=1 -q -o " + path("m.vtu")).status, 0);
    const std::string whole = readFile(path("m.vtu"));
    std::ofstream(path("cut.vtu"), std::ios::binary) << whole.substr(0, whole.size() * 2 / 3);
    Result c = run("check " + path("cut.vtu"));
    EXPECT_EQ(c.status, 2);
    EXPECT_NE(c.err.find("cut off"), std::string::npos) << c.err;
    // Damaged hexrefine files: a field array missing, a count that is not a number.
    auto damaged = [&](const std::string& from, const std::string& to, const std::string& why) {
        std::string t = whole;
        const auto at = t.find(from);
        ASSERT_NE(at, std::string::npos);
        t.replace(at, from.size(), to);
        std::ofstream(path("bad.vtu"), std::ios::binary) << t;
        Result r = run("check " + path("bad.vtu"));
        EXPECT_EQ(r.status, 2) << r.err;
        EXPECT_NE(r.err.find(why), std::string::npos) << r.err;
    };
    damaged("hexrefine_origin", "hexrefine_orxgin", "no hexrefine_origin");
    damaged("NumberOfPoints=\"", "NumberOfPoints=\"x", "is not a count");
    damaged("offset=\"", "offset=\"99999999999", "cut off");
}

TEST_F(Cli, OutputFilesAreByteIdenticalForOneAndTwoThreads) {
    const std::string targets = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/ball_targets.vdb";
    for (const char* t : {"1", "2"}) {
        Result r = run("refine --dims 32,32,32 --target-levels " + targets + " --threads " + t + " -q -o " +
                       path(std::string("m") + t + ".vtu") + " -o " + path(std::string("m") + t + ".vdb"));
        ASSERT_EQ(r.status, 0) << r.err;
    }
    EXPECT_GT(readFile(path("m1.vtu")).size(), 1000000u);
    EXPECT_TRUE(readFile(path("m1.vtu")) == readFile(path("m2.vtu")));
    EXPECT_TRUE(readFile(path("m1.vdb")) == readFile(path("m2.vdb")));
}

TEST_F(Cli, BadVolumeAndMeshInputs) {
    const std::string out = " -o " + path("o.exo");
    {
        auto fog = openvdb::FloatGrid::create(0.f);
        fog->setName("density");
        fog->tree().setValue(openvdb::Coord(1, 1, 1), 0.5f);
        writeGrid("fog.vdb", fog);
        expectRefused("refine " + path("fog.vdb") + out, "holds no level set");
        expectRefused("refine " + path("fog.vdb") + " --grid density" + out, "not of class level set");
        expectRefused("refine " + path("fog.vdb") + " --feature-grid density" + out, "--feature-levels");
        expectRefused("refine " + path("fog.vdb") + " --feature-grid density --feature-levels 0.1 --keep inside" + out,
                      "--keep inside needs a level set");
        expectRefused("refine " + path("fog.vdb") + " --feature-grid density --feature-levels 0.1 --blocks region" + out,
                      "--blocks region needs a level set");
        expectRefused("refine " + path("fog.vdb") + " --feature-levels 0.1" + out, "--feature-levels needs --feature-grid");
        expectRefused("refine " + path("fog.vdb") + " --feature-grid density --feature-levels 0.1 --criterion curvature" + out,
                      "--criterion curvature needs a level set");
        expectRefused("refine " + path("fog.vdb") + " --feature-grid density --feature-levels 1,2,3,4,5,6,7,8,9,10,11,12,13" +
                          out, "more than 12");
        expectRefused("refine --dims 4,4,4 --refine-box 0,0,0:1,1,1=1 --keep outside" + out, "--keep outside needs a level set");
        const std::string box = "refine --dims 4,4,4 --refine-box 0,0,0:1,1,1=1 -q";
        expectRefused(box + " -o " + path("m.vtu") + " -o " + dir_ + "/../" + dir_.substr(dir_.rfind('/') + 1) + "/m.vtu",
                      "given twice");
        expectRefused(box + " -o " + path("m.vtu") + " --report " + path("m.vtu"), "--report writes JSON");
        ASSERT_EQ(mkdir(path("sub.vtu").c_str(), 0755), 0);
        expectRefused(box + " -o " + path("sub.vtu"), "is a directory");
        rmdir(path("sub.vtu").c_str());
    }
    {
        auto empty = openvdb::FloatGrid::create(0.3f);
        empty->setName("ls");
        empty->setGridClass(openvdb::GRID_LEVEL_SET);
        writeGrid("empty.vdb", empty);
        expectRefused("refine " + path("empty.vdb") + out, "is empty");
    }
    {
        auto ls = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(1.0f, openvdb::Vec3f(0), 0.1f);
        ls->setName("ls");
        auto skew = ls->deepCopy();
        openvdb::math::Mat4d m = openvdb::math::Mat4d::identity();
        m.setToRotation(openvdb::math::Vec3d(0, 0, 1), 0.3);
        m.preScale(openvdb::Vec3d(0.1));
        skew->setTransform(openvdb::math::Transform::createLinearTransform(m));
        writeGrid("rotated.vdb", skew);
        expectRefused("refine " + path("rotated.vdb") + out, "non-uniform or rotated transform");
        auto squashed = ls->deepCopy();
        squashed->setTransform(openvdb::math::Transform::createLinearTransform(
            openvdb::math::Mat4d(0.1, 0., 0., 0., 0., 0.1, 0., 0., 0., 0., 0.2, 0., 0., 0., 0., 1.)));
        writeGrid("squashed.vdb", squashed);
        expectRefused("refine " + path("squashed.vdb") + out, "non-uniform or rotated transform");
        auto nan = ls->deepCopy();
        nan->tree().setValueOn(openvdb::Coord(10, 0, 0), std::numeric_limits<float>::quiet_NaN());
        writeGrid("nan.vdb", nan);
        expectRefused("refine " + path("nan.vdb") + out, "NaN or infinite");
        auto nanOff = ls->deepCopy();  // NaN where only interpolation near the band's edge reads it
        nanOff->tree().setValueOff(openvdb::Coord(14, 0, 0), std::numeric_limits<float>::quiet_NaN());
        ASSERT_FALSE(nanOff->tree().isValueOn(openvdb::Coord(14, 0, 0)));
        writeGrid("nanoff.vdb", nanOff);
        expectRefused("refine " + path("nanoff.vdb") + out, "NaN or infinite");
        writeGrid("sphere.vdb", ls);
        // 1e5 cells per axis from a 2-unit sphere: refused with the estimate, at once.
        expectRefused("refine " + path("sphere.vdb") + " --cell-size 0.00002" + out, "memory");
        // 11 levels on 8 cells: the surface alone would make billions of hexes. Refused from
        // the surface's area before the criteria run (they would take minutes and GBs):
        // only that estimate says it is one.
        expectRefused("refine " + path("sphere.vdb") + " --levels 11 --cells 8" + out, "this is an estimate");
        // Curvature, thickness and feature criteria at 12 levels: refused from the levels
        // their samples ask for, before any cell is marked (marking took 5-10 GB and
        // minutes before the refusal after the criteria). Only that estimate says it is one.
        expectRefused("refine " + path("sphere.vdb") + " --criterion curvature --curvature-cells 1000 --levels 12" + out,
                      "this is an estimate");
        expectRefused("refine " + path("sphere.vdb") + " --criterion thickness --thickness-cells 1000 --levels 12" + out,
                      "this is an estimate");
        expectRefused("refine " + path("fog.vdb") + " --feature-grid density --feature-levels " +
                          "0.1,0.1,0.1,0.1,0.1,0.1,0.1,0.1,0.1,0.1,0.1,0.1 --cell-size 1" + out,
                      "this is an estimate");
        {
            // A grid that holds a small part of the surface is estimated from that part
            // only: 5 levels on a 4^3 crop fit in 2 GB (the whole sphere would need ~15 GB).
            Result r = run("refine " + path("sphere.vdb") + " --cell-size 0.05 --origin 0.9,-0.1,-0.1 --dims 4,4,4 "
                           "--levels 5 --max-memory 2e9 -q -o " + path("crop.vtu"));
            EXPECT_EQ(r.status, 0) << r.err;
            std::remove(path("crop.vtu").c_str());
        }
        // An output that is the input would replace it.
        const std::string before = readFile(path("sphere.vdb"));
        expectRefused("refine " + path("sphere.vdb") + " --cells 8 -q -o " + dir_ + "/./sphere.vdb", "is the input");
        expectRefused("refine --dims 4,4,4 --target-levels " + path("sphere.vdb") + ":ls -q -o " + path("sphere.vdb"),
                      "is the input");
        EXPECT_EQ(readFile(path("sphere.vdb")), before);
    }
    {
        std::ofstream(path("flat.obj")) << "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
        expectRefused("refine " + path("flat.obj") + out, "no triangles");
        std::ofstream(path("cut.stl")) << "solid x\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0";
        expectRefused("refine " + path("cut.stl") + out, "cut off");
        // An open surface: a cube with a face missing.
        std::ofstream(path("open.obj")) << "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
                                           "f 1 4 3 2\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";
        expectRefused("refine " + path("open.obj") + out, "is open");
        std::ofstream(path("cube.obj")) << "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
                                           "f 1 4 3 2\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\nf 5 6 7 8\n";
        expectRefused("refine " + path("cube.obj") + " --cell-size 1e9" + out, "under 4 voxels");
        // The level set a surface needs at 5 levels, refused before OpenVDB makes it.
        const std::string bunny = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj";
        expectRefused("refine " + bunny + " --levels 5 --cells 32 --max-memory 1e9" + out, "the level set of");
    }
    expectRefused("refine " + path("nothing.vdb") + out, "no such file");
    expectRefused("refine " + path("x.xyz") + out, "unknown input type");
}

TEST_F(Cli, ChecksAKeptPartAsAPart) {
    const std::string bunny = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj";
    ASSERT_EQ(run("refine " + bunny + " --levels 2 --cells 10 --keep inside -q -o " + path("in.vtu")).status, 0);
    Result c = run("check " + path("in.vtu"));
    EXPECT_EQ(c.status, 0) << c.out;
    EXPECT_NE(c.out.find("a part of its grid"), std::string::npos) << c.out;
    EXPECT_NE(c.out.find("conformity: ok"), std::string::npos) << c.out;
    EXPECT_NE(c.out.find("coverage: ok"), std::string::npos) << c.out;
}

// Everything a run prints or writes but its timings is the same for any thread count:
// every output file byte for byte, the JSON report without "seconds", and stdout (the
// summary and the validators' verdict) without the time table.
TEST_F(Cli, EverythingButTimingsIsTheSameForAnyThreadCount) {
    const std::string bunny = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj";
    const char* exts[] = {"exo", "vtu", "msh", "inp", "vdb", "exr", "png"};
    auto withoutTimes = [](const std::string& text) {
        std::istringstream in(text);
        std::string line, out;
        bool inTable = false;
        while (std::getline(in, line)) {
            if (line.rfind("time ", 0) == 0) inTable = true;
            else if (!line.empty() && line[0] != ' ') inTable = false;
            if (!inTable) out += line + "\n";
        }
        return out;
    };
    std::string firstOut;
    nlohmann::json firstReport;
    for (const char* t : {"1", "2", "3", "8"}) {
        SCOPED_TRACE(std::string("threads ") + t);
        // Every run writes to the same paths (the report and summary name them), then
        // its directory is set aside.
        const std::string run_ = path("run"), dir = path(std::string("t") + t);
        mkdir(run_.c_str(), 0755);
        std::string outs;
        for (const char* e : exts) outs += " -o " + run_ + "/m." + e;
        Result r = run("refine " + bunny + " --levels 2 --cells 12 --keep inside --validate --threads " + t +
                       " --report " + run_ + "/r.json" + outs);
        ASSERT_EQ(r.status, 0) << r.err;
        ASSERT_EQ(std::rename(run_.c_str(), dir.c_str()), 0);
        auto report = nlohmann::json::parse(readFile(dir + "/r.json"));
        ASSERT_TRUE(report.contains("seconds"));
        report.erase("seconds");
        const std::string out = withoutTimes(r.out);
        ASSERT_NE(out.find("volume: ok"), std::string::npos) << out;
        ASSERT_EQ(out.find("assembly"), std::string::npos) << out;  // the time table is gone
        if (firstOut.empty()) {
            firstOut = out, firstReport = report;
            continue;
        }
        EXPECT_EQ(out, firstOut);
        for (const auto& [key, value] : firstReport.items()) EXPECT_EQ(report[key], value) << key;
        EXPECT_EQ(report.size(), firstReport.size());
        for (const char* e : exts)
            EXPECT_TRUE(readFile(path(std::string("t1/m.") + e)) == readFile(dir + "/m." + e)) << e;
    }
}

// Interrupted by SIGINT or SIGTERM while it writes: the run dies of the signal and leaves
// no temporary (nor output) behind.
TEST_F(Cli, AnInterruptedRunLeavesNoTemporaries) {
    const std::string bunny = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj";
    const std::string cells = hexrefine::testing::kReducedTests ? "24" : "48";
    for (const char* sig : {"INT", "TERM"}) {
        SCOPED_TRACE(sig);
        const std::string dir = path(std::string("run-") + sig);
        mkdir(dir.c_str(), 0755);
        // Job control (set -m) so that the background run does not start with SIGINT ignored.
        const std::string script = "set -m; " + std::string(HEXREFINE_BIN) + " refine " + bunny + " --levels 2 --cells " +
                                   cells + " -q -o " + dir + "/m.vtu -o " + dir + "/m.exo -o " + dir + "/m.inp & pid=$!; " +
                                   "for i in $(seq 6000); do ls -A " + dir + " | grep -q tmp && break; sleep 0.01; done; " +
                                   "kill -" + sig + " $pid; wait $pid; echo $? >" + path("status.txt");
        ASSERT_EQ(std::system(("bash -c '" + script + "'").c_str()), 0);
        const int status = std::atoi(readFile(path("status.txt")).c_str());
        std::remove(path("status.txt").c_str());
        EXPECT_EQ(status, 128 + (std::string(sig) == "INT" ? SIGINT : SIGTERM)) << "not killed by the signal";
        DIR* d = opendir(dir.c_str());
        std::vector<std::string> left;
        while (dirent* e = readdir(d))
            if (std::string(e->d_name) != "." && std::string(e->d_name) != "..") left.push_back(e->d_name);
        closedir(d);
        EXPECT_EQ(left, std::vector<std::string>{});
    }
}

// A write that fails part way (here a file-size limit, as a full disk would) is reported
// with the file the user named, exit status 2, and leaves nothing behind, whichever
// writer fails and whether the outputs are written one after another or side by side.
TEST_F(Cli, AFailedWriteIsReportedAndLeavesNothing) {
    const std::string bunny = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj";
    const std::vector<std::vector<std::string>> sets = {{"m.exo"}, {"m.msh", "m.exo"}, {"m.exo", "m.vtu", "m.inp"},
                                                        {"m.inp"}, {"m.vtu"}};
    const std::string cells = hexrefine::testing::kReducedTests ? "16" : "24";  // over the limit either way
    for (const auto& names : sets)
        for (const char* threads : {"1", "2"}) {
            std::string outs;
            for (const auto& n : names) outs += " -o " + path(n);
            const std::string args = "refine " + bunny + " --levels 2 --cells " + cells + " -q --threads " + threads + outs;
            SCOPED_TRACE(args);
            const Result r = runUnder("ulimit -f 300; exec", args);
            const std::string& err = r.err;
            ASSERT_NE(r.status, -1) << "killed by a signal; stderr: " << err;
            EXPECT_EQ(r.status, 2) << err;
            // The message names an output as the user wrote it (a temporary is "dir/.m.exo.tmp...").
            bool namesAnOutput = false;
            for (const auto& n : names) namesAnOutput = namesAnOutput || err.find(path(n)) != std::string::npos;
            EXPECT_TRUE(namesAnOutput) << "names none of the outputs: " << err;
            EXPECT_EQ(err.find(".tmp"), std::string::npos) << "names a temporary: " << err;
            EXPECT_EQ(leftovers({}), std::vector<std::string>{});
        }
}

// --per-rank turns Exodus outputs into per-rank sets; without one it would do nothing.
TEST_F(Cli, PerRankWithoutAnExodusOutputIsRefused) {
    expectRefused("refine --dims 8,8,8 --refine-box 2,2,2:5,5,5=1 --per-rank -o " + path("m.vtu"),
                  "--per-rank writes each .exo/.e output as one file per rank");
    // A plain run is the one-rank case: FILE.1.0, and no joined file.
    Result r = run("refine --dims 8,8,8 --refine-box 2,2,2:5,5,5=1 --per-rank -q -o " + path("m.exo"));
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(leftovers({}), std::vector<std::string>{"m.exo.1.0"});
}

// The tool starts itself again with glibc's malloc in transparent huge pages where that
// exists (io/huge_page_malloc.h), unless told not to; a user's own setting is kept.
TEST_F(Cli, MallocIsInHugePagesUnlessTheUserSaysOtherwise) {
    std::ifstream thp("/sys/kernel/mm/transparent_hugepage/enabled");
    std::string mode;
    std::getline(thp, mode);
    const bool possible = !HEXREFINE_SANITIZER_ALLOCATOR &&
                          (mode.find("[always]") != std::string::npos || mode.find("[madvise]") != std::string::npos);
    auto state = [&](const std::string& env) {
        Result r = runUnder("exec env -u GLIBC_TUNABLES -u HEXREFINE_HUGE_PAGES " + env, "--version");
        EXPECT_EQ(r.status, 0) << r.err;
        const size_t at = r.out.find("malloc: ");
        return at == std::string::npos ? r.out : r.out.substr(at, r.out.find('\n', at) - at);
    };
    const std::string on = "malloc: transparent huge pages (GLIBC_TUNABLES glibc.malloc.hugetlb=1)";
    if (possible) {
        EXPECT_EQ(state(""), on);
        EXPECT_EQ(state("GLIBC_TUNABLES=glibc.malloc.check=0"), on);  // added to the user's tunables
    } else {
        EXPECT_EQ(state("").rfind("malloc: default pages (", 0), 0u) << state("");
    }
    EXPECT_EQ(state("HEXREFINE_HUGE_PAGES=0"), possible ? "malloc: default pages (HEXREFINE_HUGE_PAGES=0)"
                                                        : state(""));
    EXPECT_EQ(state("GLIBC_TUNABLES=glibc.malloc.hugetlb=0"), "malloc: default pages (GLIBC_TUNABLES glibc.malloc.hugetlb=0)");
    // The pages malloc uses change no byte of the output.
    const std::string args = "refine --dims 24,24,24 --refine-box 4,4,4:15,12,18=2 --threads 2 -q -o ";
    ASSERT_EQ(runUnder("exec env -u GLIBC_TUNABLES", args + path("a.exo")).status, 0);
    ASSERT_EQ(runUnder("exec env -u GLIBC_TUNABLES HEXREFINE_HUGE_PAGES=0", args + path("b.exo")).status, 0);
    EXPECT_GT(readFile(path("a.exo")).size(), 10000u);
    EXPECT_TRUE(readFile(path("a.exo")) == readFile(path("b.exo")));
}
