// Whole runs under mpirun against the plain run, byte for byte (issue 9): every output
// format and the report minus its timings, for P = 1, 2, 3, 4 and 8, several
// decompositions, threads 1 and 2 inside ranks, on a surface mesh, a .vdb level set, a
// feature grid and random explicit targets. Real Open MPI processes, not a simulation;
// each run is under a timeout so that a hang fails instead of stalling the suite.
#include <nlohmann/json.hpp>
#include <openvdb/tools/Composite.h>
#include <openvdb/tools/LevelSetSphere.h>
#include <unistd.h>

#include <iterator>
#include <random>

#include "tests/cli_fixture.h"
#include "tests/test_scale.h"

using namespace hexrefine::testing;

namespace {

const char* const kFormats[] = {"exo", "vtu", "msh", "inp", "vdb", "png", "exr"};

// A ball level set of radius 10 (40 voxels), named "ball".
openvdb::FloatGrid::Ptr ball() {
    auto ls = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(10.f, openvdb::Vec3f(0.3f, -0.2f, 0.1f), 0.25f);
    ls->setName("ball");
    return ls;
}
// Base cells across the ball at 3 levels: 20 make 0.9 million hexes, 54 s a run in the
// sanitizer build, which takes 10 (the same code paths, a quarter of the hexes).
const std::string kBallCells = kReducedTests ? "10" : "20";

class Mpi : public Cli {
protected:
    // The launcher; root needs --allow-run-as-root, more ranks than cores --oversubscribe.
    // A run's limit: a hang fails instead of stalling the suite. The sanitizer build's
    // ranks run several times slower, oversubscribed beside another test (ctest -j2).
    static inline const std::string kRunTimeout = kReducedTests ? "600" : "300";

    static std::string mpirun(int np) {
        std::string m = "mpirun --oversubscribe";
        if (geteuid() == 0) m += " --allow-run-as-root";
#if defined(HEXREFINE_SANITIZED)
        m += " -x ASAN_OPTIONS=detect_leaks=0";  // Open MPI's own allocations outlive the run
#endif
        return m + " -np " + std::to_string(np);
    }

    // Runs `args` in the work directory, with outputs named run.* there.
    Result runHere(const std::string& launcher, const std::string& args, const std::vector<std::string>& formats) {
        std::string outs;
        for (const std::string& f : formats) outs += " -o run." + f;
        return runUnder("cd " + dir_ + " && exec timeout " + kRunTimeout + " " + launcher, args + outs + " --report run.json -q");
    }

    // The report without the run's measurements: timings, and per rank its box, memory
    // and bytes sent (only distributed runs have "ranks"; checked to be there).
    static std::string reportOf(const std::string& file, int np) {
        auto j = nlohmann::json::parse(readFile(file));
        if (np > 1) {
            EXPECT_EQ(j["ranks"].size(), size_t(np));
            int64_t hexes = 0;
            for (const auto& r : j["ranks"]) hexes += r["hexes"].get<int64_t>();
            EXPECT_EQ(hexes, j["hexes"].get<int64_t>()) << "the ranks' hexes do not add up to the mesh";
            // Each rank's own stage times: rank 0's are the time table's, and every rank
            // timed the refinement's stages.
            for (const auto& [stage, t] : j["seconds"].items()) {
                if (stage != "total") {
                    EXPECT_EQ(j["ranks"][0]["seconds"][stage]["wall"], t["wall"]) << stage;
                }
            }
            for (const auto& r : j["ranks"]) {
                EXPECT_TRUE(r["seconds"].contains("marking")) << r["seconds"].dump();
                EXPECT_EQ(r["seconds"].size(), j["ranks"][0]["seconds"].size()) << r["seconds"].dump();
            }
        }
        j.erase("seconds");
        j.erase("ranks");
        return j.dump(1);
    }

    // The plain run once, then each distributed variant: every file the same.
    void expectSameAsSerial(const std::string& args, const std::vector<std::pair<int, std::string>>& variants,
                            std::vector<std::string> formats = {std::begin(kFormats), std::end(kFormats)},
                            size_t reducedCount = 2) {
        Result s = runHere("", args, formats);
        ASSERT_EQ(s.status, 0) << s.err;
        std::vector<std::string> serial;
        for (const std::string& f : formats) serial.push_back(readFile(path("run." + f)));
        const std::string report = reportOf(path("run.json"), 1);
        // The sanitizer build runs the first variants (two unless told): its job is memory
        // errors and undefined behaviour on every path, which the Release run's full list
        // then covers.
        const size_t count = kReducedTests ? std::min(reducedCount, variants.size()) : variants.size();
        for (size_t v = 0; v < count; ++v) {
            const auto& [np, extra] = variants[v];
            SCOPED_TRACE("mpirun -np " + std::to_string(np) + " " + extra);
            for (const std::string& f : formats) std::remove(path("run." + f).c_str());
            Result p = runHere(mpirun(np), args + " " + extra, formats);
            ASSERT_EQ(p.status, 0) << p.err;
            EXPECT_EQ(p.out, s.out) << "rank 0 prints what the plain run prints, the other ranks nothing";
            for (size_t k = 0; k < formats.size(); ++k) {
                const std::string got = readFile(path("run." + formats[k]));
                EXPECT_GT(got.size(), 0u) << formats[k];
                EXPECT_TRUE(got == serial[k]) << "run." << formats[k] << " differs from the plain run's ("
                                              << got.size() << " bytes against " << serial[k].size() << ")";
            }
            EXPECT_EQ(reportOf(path("run.json"), np), report);
        }
    }
};

}  // namespace

TEST_F(Mpi, SurfaceMeshEveryFormat) {
    expectSameAsSerial("refine " + std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj --levels 2 --cells 20 "
                       "--keep inside --validate",
                       {{1, ""}, {2, "--threads 1"}, {2, "--threads 2"}, {3, "--threads 1"}, {4, "--decomp 1,2,2"}});
}

// With all hexes kept the ranks make the bunny's level set in slabs
// (core/surface_level_set.h): the criteria read only their slab.
TEST_F(Mpi, SurfaceMeshLevelSetInSlabs) {
    expectSameAsSerial("refine " + std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj --levels 2 --cells 20 "
                       "--criterion surface,curvature,thickness --validate",
                       {{2, "--threads 1"}, {3, "--threads 2"}, {5, "--decomp 1,5,1 --threads 1"}}, {"exo", "vtu"});
}

TEST_F(Mpi, LevelSetWithCurvatureAndThickness) {
    writeGrid("ball.vdb", ball());
    expectSameAsSerial("refine ball.vdb --levels 3 --cells " + kBallCells + " --criterion surface,curvature,thickness --keep outside "
                       "--blocks region",
                       {{2, "--decomp 2,1,1"}, {4, ""}, {8, "--threads 1"}}, {"exo", "vtu", "vdb", "exr"});
    // Slices across cuts, with the level set read by rank 0 over the plane only.
    expectSameAsSerial("refine ball.vdb --levels 2 --cells 16 --keep inside --slice y=1.3", {{3, ""}, {4, "--decomp 2,2,1"}},
                       {"png", "exr"});
}

TEST_F(Mpi, FeatureGrid) {
    auto fog = openvdb::FloatGrid::create(0.f);
    fog->setName("density");
    fog->setTransform(openvdb::math::Transform::createLinearTransform(0.5));
    for (int x = 0; x < 40; ++x)
        for (int y = 0; y < 30; ++y)
            for (int z = 0; z < 20; ++z) {
                const float d = float(std::exp(-0.01 * ((x - 20) * (x - 20) + (y - 12) * (y - 12) + (z - 9) * (z - 9))));
                if (d > 0.01f) fog->tree().setValue(openvdb::Coord(x, y, z), d);
            }
    writeGrid("fog.vdb", fog);
    expectSameAsSerial("refine fog.vdb --feature-grid density --feature-levels 0.2,0.6 --cells 24",
                       {{2, ""}, {3, "--decomp 3,1,1"}}, {"exo", "inp", "vdb"});
}

// Random target boxes at 1-3 levels on random grids, cut at random: many seeds with one
// mpirun each (the in-process test, tests/test_distributed.cpp, covers hundreds more).
TEST_F(Mpi, RandomExplicitTargets) {
    std::mt19937 rng(2026);
    auto uni = [&](int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng); };
    const int ranks[] = {2, 3, 4, 8};
    for (int seed = 0; seed < scaled(8, 2); ++seed) {
        const int nx = uni(9, 30), ny = uni(9, 30), nz = uni(9, 30);
        std::string args = "refine --dims " + std::to_string(nx) + "," + std::to_string(ny) + "," + std::to_string(nz);
        const int boxes = uni(1, 4);
        for (int b = 0; b < boxes; ++b) {
            const int x = uni(0, nx - 1), y = uni(0, ny - 1), z = uni(0, nz - 1);
            args += " --refine-box " + std::to_string(x) + "," + std::to_string(y) + "," + std::to_string(z) + ":" +
                    std::to_string(std::min(nx, x + uni(1, 6))) + "," + std::to_string(std::min(ny, y + uni(1, 6))) + "," +
                    std::to_string(std::min(nz, z + uni(1, 6))) + "=" + std::to_string(uni(1, 3));
        }
        const int np = ranks[seed % 4];
        const std::string decomp = seed % 2 ? "--decomp 1," + std::to_string(np) + ",1" : "";
        SCOPED_TRACE(args);
        expectSameAsSerial(args, {{np, decomp + " --threads " + std::to_string(1 + seed % 2)}}, {"exo", "vtu", "vdb"});
        if (HasFatalFailure()) return;
    }
}

// More ranks than blocks, and than cells along two axes: the ranks with nothing take
// part and the files are the plain run's.
TEST_F(Mpi, MoreRanksThanCellsAlongAnAxis) {
    expectSameAsSerial("refine --dims 4,5,40 --refine-box 1,1,3:3,4,30=2 --refine-box 0,0,31:4,5,33=1",
                       {{8, ""}, {5, "--decomp 1,1,5"}}, {"exo", "vtu"});
}

namespace {

int occurrences(const std::string& text, const std::string& what) {
    int n = 0;
    for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
    return n;
}

}  // namespace

// Failures: every rank stops, one clear message (from rank 0, or from the rank that
// failed inside the lockstep refinement), a non-zero exit, no hang (the timeout), and no
// output file at all.
TEST_F(Mpi, FailuresStopEveryRankWithOneMessageAndNoFiles) {
    const std::string args = "refine --dims 24,16,16 --refine-box 3,3,3:20,12,12=2";
    struct Fault {
        int np;
        std::string extraArgs, env, message;
        bool lockstep;  // fails inside the refinement: MPI_Abort, exit non-zero
    };
    const Fault faults[] = {
        {2, "--bogus", "", "unknown option '--bogus'", false},
        {3, "--decomp 2,1,1", "", "makes 2 boxes, but the run has 3 ranks", false},
        {2, "-o /nonexistent-dir/m.vtu", "", "/nonexistent-dir", false},
        {2, "", "1:input:io", "rank 1 of 2: cannot read the input on this rank", false},
        {3, "", "2:input:oom", "out of memory", false},
        {2, "", "1:refine:oom", "rank 1 of 2 failed", true},
        {2, "", "0:refine:io", "rank 0 of 2 failed", true},
        {4, "", "3:refine:kill", "", true},
    };
    for (const Fault& f : faults) {
        SCOPED_TRACE("np " + std::to_string(f.np) + " " + f.extraArgs + " fault " + f.env);
        const std::string launcher = mpirun(f.np) + (f.env.empty() ? "" : " -x HEXREFINE_FAULT=" + f.env);
        const Result r = runUnder("cd " + dir_ + " && exec timeout 120 " + launcher,
                                  args + " " + f.extraArgs + " -o m.exo -o m.vtu -o m.pvtu -o set.exo --per-rank " +
                                      "--report m.json -q");
        EXPECT_NE(r.status, 0) << r.err;
        EXPECT_NE(r.status, 124) << "timed out: a rank hung";
        if (!f.lockstep) {
            EXPECT_EQ(r.status, 2) << r.err;
        }
        if (!f.message.empty()) {
            EXPECT_EQ(occurrences(r.err, f.message), 1) << r.err;
        }
        EXPECT_EQ(occurrences(r.err, "hexrefine: "), f.lockstep && f.message.empty() ? 0 : 1) << r.err;
        EXPECT_EQ(leftovers({}), std::vector<std::string>{});
    }
}

// A joined .exo, .vtu, .inp and .msh under mpirun are streamed from the ranks' FE
// pieces, and the .vdb written from the refinement grids and each rank's low-quality
// cells: nothing is joined on rank 0 (no join phase; rank 0 holds one window of a file,
// not the mesh), and the files and report are the plain run's byte for byte. Partial
// writes of 397 items (HEXREFINE_WRITE_CHUNK, for tests only; the plain run reads it too)
// make even these small meshes take many windows, and a set come over several. (Smaller
// windows mean more rounds, each of which costs oversubscribed ranks a time slice.)
TEST_F(Mpi, JoinedFeFilesAreStreamedFromThePieces) {
    const int chunk = 397;
    setenv("HEXREFINE_WRITE_CHUNK", std::to_string(chunk).c_str(), 1);  // mpirun passes its environment on to the ranks
    writeGrid("ball.vdb", ball());
    const std::string bunny = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj";
    // The sanitizer build runs the first variants of each (eight ranks of the ball take
    // minutes there).
    const struct {
        std::string args;
        std::vector<std::pair<int, std::string>> variants;
        size_t reduced;
    } cases[] = {
        {"refine " + bunny + " --levels 2 --cells 16 --keep inside",
         {{3, "--threads 1"}, {2, "--threads 2"}, {4, "--decomp 1,2,2"}}, 1},
        {"refine ball.vdb --levels 3 --cells " + kBallCells + " --criterion surface,curvature --keep outside --blocks region",
         {{3, ""}, {2, "--threads 2"}, {8, "--threads 1"}}, 2},
        {"refine --dims 17,9,23 --refine-box 2,1,3:9,5,20=2 --refine-box 11,4,0:17,9,2=3", {{5, ""}, {2, "--decomp 1,1,2"}}, 2},
    };
    for (const auto& [args, variants, reduced] : cases) {
        SCOPED_TRACE(args);
        expectSameAsSerial(args, variants, {"exo", "vtu", "inp", "msh", "vdb"}, reduced);
        if (HasFatalFailure()) break;
        // The last variant's report: rank 0 held a window, far less than the mesh.
        const auto j = nlohmann::json::parse(readFile(path("run.json")));
        EXPECT_FALSE(j["seconds"].contains("join on rank 0")) << j["seconds"].dump();
        const int64_t window = j["ranks"][0]["output_window_bytes"].get<int64_t>();
        EXPECT_GT(window, 0);
        EXPECT_LT(window, chunk * 200) << "rank 0 held more than a window of " << chunk << " items";
        EXPECT_LT(window * 20, j["kept_hexes"].get<int64_t>() * 32) << "the window is not small beside the mesh";
        for (size_t r = 1; r < j["ranks"].size(); ++r) {
            EXPECT_EQ(j["ranks"][r]["output_window_bytes"].get<int64_t>(), 0);
        }
    }
    unsetenv("HEXREFINE_WRITE_CHUNK");
}

// Failures as the joined .exo starts to stream (rank 0 has its temporary file): a rank
// killed, rank 0's write failing or a rank out of memory (injected) stop every rank with
// exit non-zero, no hang, and no file left.
TEST_F(Mpi, FailuresWhileStreamingTheJoinedFileLeaveNoFiles) {
    const std::string args = "refine --dims 24,16,16 --refine-box 3,3,3:20,12,12=2 -o m.exo --report m.json -q";
    for (const std::string fault : {"1:output:kill", "0:output:io", "2:output:oom"}) {
        SCOPED_TRACE(fault);
        const Result r = runUnder("cd " + dir_ + " && exec timeout 120 " + mpirun(3) + " -x HEXREFINE_FAULT=" + fault, args);
        EXPECT_NE(r.status, 0) << r.err;
        EXPECT_NE(r.status, 124) << "timed out: a rank hung";
        if (fault[0] != '1') {
            EXPECT_EQ(occurrences(r.err, "rank " + fault.substr(0, 1) + " of 3 failed"), 1) << r.err;
        }
        EXPECT_EQ(leftovers({}), std::vector<std::string>{});
    }
}

// --keep all and --keep inside: the .pvtu's pieces, read back by VTK and put together by
// their global ids, are the plain run's .vtu mesh (tests/readers/reassemble_pvtu.py).
TEST_F(Mpi, PerRankPiecesReassembleToTheSerialMesh) {
    const std::string bunny = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj";
    const std::string check = std::string("/usr/bin/python3 ") + HEXREFINE_SOURCE_DIR + "/tests/readers/reassemble_pvtu.py ";
    for (const auto& [np, keep] : {std::pair<int, std::string>{3, "all"}, {2, "inside"}, {1, "all"}}) {
        SCOPED_TRACE("np " + std::to_string(np) + " keep " + keep);
        const std::string args = "refine " + bunny + " --levels 2 --cells 16 --keep " + keep + " -q";
        Result s = run(args + " -o " + path("whole.vtu"));
        ASSERT_EQ(s.status, 0) << s.err;
        Result p = runUnder("exec timeout " + kRunTimeout + " " + mpirun(np), args + " -o " + path("m.pvtu"));
        ASSERT_EQ(p.status, 0) << p.err;
        const std::string pvtu = readFile(path("m.pvtu"));
        EXPECT_EQ(occurrences(pvtu, "<Piece Source="), np);
        Result c = capture(check + path("m.pvtu") + " " + path("whole.vtu") + (keep == "all" ? "" : " --kept"));
        EXPECT_EQ(c.status, 0) << c.out << c.err;
        EXPECT_NE(c.out.find("ok: "), std::string::npos) << c.out;
    }
}

// --per-rank: each rank's Nemesis file of the set (FILE.P.r), read back by VTK and
// netCDF and put together by its global ids, is the plain run's joined .exo: elements,
// blocks, nodes, side and node sets, the whole model's sizes and communication maps
// that agree pairwise (tests/readers/reassemble_exodus.py). The files do not depend on
// the threads, and no joined FILE is written beside them.
TEST_F(Mpi, PerRankExodusSetsReassembleToTheSerialMesh) {
    const std::string bunny = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj";
    const std::string check = std::string("/usr/bin/python3 ") + HEXREFINE_SOURCE_DIR + "/tests/readers/reassemble_exodus.py ";
    struct Variant {
        int np;
        std::string options, ranks;  // for both runs, for the distributed one
    };
    const Variant variants[] = {{3, "--keep inside", ""}, {2, "--keep all --blocks region", "--decomp 1,2,1"},
                                {4, "--keep outside", "--threads 2"}, {1, "--keep inside", ""}};
    // The sanitizer build takes the first two (each is a plain and a distributed run, and
    // VTK's reader over the pieces).
    const size_t count = kReducedTests ? 2 : std::size(variants);
    for (size_t k = 0; k < count; ++k) {
        const Variant& v = variants[k];
        SCOPED_TRACE("np " + std::to_string(v.np) + " " + v.options + " " + v.ranks);
        const std::string args = "refine " + bunny + " --levels 2 --cells 16 " + v.options + " -q";
        Result s = run(args + " -o " + path("whole.exo"));
        ASSERT_EQ(s.status, 0) << s.err;
        Result p = runUnder("exec timeout " + kRunTimeout + " " + mpirun(v.np), args + " " + v.ranks + " --per-rank -o " + path("m.exo"));
        ASSERT_EQ(p.status, 0) << p.err;
        EXPECT_NE(access(path("m.exo").c_str(), F_OK), 0) << "the joined file was written too";
        Result c = capture(check + path("m.exo") + " " + std::to_string(v.np) + " " + path("whole.exo"));
        EXPECT_EQ(c.status, 0) << c.out << c.err;
        EXPECT_NE(c.out.find("ok: "), std::string::npos) << c.out;
        if (v.np > 1) {
            EXPECT_EQ(c.out.find(" 0 node map entries"), std::string::npos) << "no rank shares a node: " << c.out;
        }
        if (v.np == 3) {  // the same bytes with other threads
            std::vector<std::string> before;
            for (int r = 0; r < 3; ++r) before.push_back(readFile(path("m.exo.3." + std::to_string(r))));
            Result t = runUnder("exec timeout " + kRunTimeout + " " + mpirun(3), args + " --threads 1 --per-rank -o " + path("m.exo"));
            ASSERT_EQ(t.status, 0) << t.err;
            for (int r = 0; r < 3; ++r)
                EXPECT_EQ(readFile(path("m.exo.3." + std::to_string(r))), before[size_t(r)]) << "rank " << r;
        }
        for (int r = 0; r < v.np; ++r) std::remove(path("m.exo." + std::to_string(v.np) + "." + std::to_string(r)).c_str());
    }
}

// A .vdb level set is read in shares (dist/volume_share.h): each rank holds its slab and
// a ghost, well under the whole grid, and the per-rank files (whose inside test reads the
// rank's box of the level set again) and the report are the plain run's.
TEST_F(Mpi, VdbLevelSetIsReadInSharesWithTheSerialResult) {
    // In one octant, so that the upper nodes every share holds (a few hundred KB) are few.
    auto ls = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(8.f, openvdb::Vec3f(10.2f, 9.9f, 10.3f), 0.1f);
    auto hole = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(6.5f, openvdb::Vec3f(11.f, 10.f, 10.f), 0.1f);
    openvdb::tools::csgDifference(*ls, *hole);  // a thin shell: the thickness rays matter
    ls->setName("shell");
    const double whole = double(ls->memUsage());
    writeGrid("shell.vdb", ls);
    const std::string check = std::string("/usr/bin/python3 ") + HEXREFINE_SOURCE_DIR + "/tests/readers/reassemble_exodus.py ";
    // The thickness rays need a ghost of 3 base cells (about 40 voxels here, where the
    // ball is 160 across): a share is then most of the grid, so its memory is checked with
    // curvature alone (6 voxels).
    for (const auto& [np, criteria] : {std::pair<int, std::string>{2, "curvature"}, {4, "curvature"}, {3, "curvature,thickness"}}) {
    SCOPED_TRACE("np " + std::to_string(np) + " " + criteria);
    const std::string args = "refine " + path("shell.vdb") + " --levels 2 --cells 12 --criterion surface," + criteria +
                             " --keep inside -q";
    Result s = run(args + " -o " + path("whole.exo") + " --report " + path("whole.json"));
    ASSERT_EQ(s.status, 0) << s.err;
    {
        Result p = runUnder("exec timeout " + kRunTimeout + " " + mpirun(np),
                            args + " --per-rank -o " + path("m.exo") + " --report " + path("p.json"));
        ASSERT_EQ(p.status, 0) << p.err;
        Result c = capture(check + path("m.exo") + " " + std::to_string(np) + " " + path("whole.exo"));
        EXPECT_EQ(c.status, 0) << c.out << c.err;
        auto a = nlohmann::json::parse(readFile(path("whole.json"))), b = nlohmann::json::parse(readFile(path("p.json")));
        ASSERT_EQ(b["ranks"].size(), size_t(np));
        double held = 0;
        for (const auto& r : b["ranks"]) {
            const double mine = r["input_bytes"].get<double>();
            held += mine;
            if (criteria == "curvature") {
                // Slabs hold about as many leaves; the inner ones read a ghost on both sides.
                EXPECT_LT(mine, whole * (np == 2 ? 0.65 : 0.45)) << "a rank holds more than its share: " << b["ranks"].dump();
            }
            EXPECT_GT(r["bytes_sent"]["input"].get<int64_t>(), 0) << "the shares' figures are exchanged";
        }
        EXPECT_GT(held, whole * 0.9) << "the shares do not cover the grid";
        for (auto* j : {&a, &b}) {
            j->erase("seconds");
            j->erase("outputs");
            j->erase("ranks");
        }
        EXPECT_EQ(b.dump(1), a.dump(1));
        for (int r = 0; r < np; ++r) std::remove(path("m.exo." + std::to_string(np) + "." + std::to_string(r)).c_str());
    }
    }
}

// When every output is a rank's own file, nothing is joined on rank 0: the report's
// figures (hexes per level and template, kept counts, blocks, sets, quality to the last
// bit of the mean, non-manifold edges, and --validate's verdict and figures) come from
// exact reductions over the ranks, and equal the plain run's, which builds the whole
// model.
TEST_F(Mpi, PerRankOnlyRunsReportTheSerialFiguresWithoutAJoin) {
    const std::string bunny = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj";
    for (const std::string keep : {"inside", "outside"}) {
        SCOPED_TRACE("keep " + keep);
        const std::string args = "refine " + bunny + " --levels 2 --cells 16 --keep " + keep + " --validate -q";
        Result s = run(args + " -o " + path("j.exo") + " --report " + path("j.json"));
        ASSERT_EQ(s.status, 0) << s.err;
        for (int np : {1, 3}) {
            Result p = runUnder("exec timeout " + kRunTimeout + " " + mpirun(np),
                                args + " --per-rank -o " + path("p.exo") + " -o " + path("p.pvtu") + " --report " +
                                    path("p.json"));
            ASSERT_EQ(p.status, 0) << p.err;
            auto a = nlohmann::json::parse(readFile(path("j.json"))), b = nlohmann::json::parse(readFile(path("p.json")));
            for (auto* j : {&a, &b}) {
                j->erase("seconds");
                j->erase("outputs");
            }
            if (np > 1) {
                ASSERT_EQ(b["ranks"].size(), size_t(np));
                int64_t received = 0;
                for (const auto& r : b["ranks"]) received += r["bytes_received"]["output"].get<int64_t>();
                // The pieces' exchanges only: far less than the mesh a join would send.
                EXPECT_LT(received, int64_t(b["hexes"].get<int64_t>()) * 8) << b["ranks"].dump();
                b.erase("ranks");
            }
            EXPECT_EQ(b.dump(1), a.dump(1)) << "np " << np;
            EXPECT_EQ(occurrences(p.err, "non-manifold"), occurrences(s.err, "non-manifold")) << p.err;
        }
    }
}

// A --keep that keeps nothing, found by every rank together after the FE pieces'
// reduction: one message from rank 0, exit status 2, no MPI_Abort and no files.
TEST_F(Mpi, PerRankKeepOfNothingIsOneClearRefusal) {
    const std::string bunny = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj";
    const Result r = runUnder("cd " + dir_ + " && exec timeout 120 " + mpirun(2),
                              "refine " + bunny + " --levels 1 --cells 16 --keep inside --origin 100,100,100 "
                              "--dims 8,8,8 --per-rank -o m.exo -q");
    EXPECT_EQ(r.status, 2) << r.err;
    EXPECT_EQ(occurrences(r.err, "keeps no hex"), 1) << r.err;
    EXPECT_EQ(occurrences(r.err, "MPI_ABORT"), 0) << r.err;
    EXPECT_EQ(leftovers({}), std::vector<std::string>{});
}

// A surface whose level set comes out empty (its voxels are larger than it): the ranks
// build their slabs, find no crossing on any of them, and stop with one message.
TEST_F(Mpi, AnEmptyLevelSetInSlabsIsOneClearRefusal) {
    const std::string bunny = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/bunny.obj";
    for (int np : {2, 3}) {
        SCOPED_TRACE("np " + std::to_string(np));
        const Result r = runUnder("cd " + dir_ + " && exec timeout 120 " + mpirun(np),
                                  "refine " + bunny + " --levels 1 --cell-size 1e9 -o m.exo -o m.vtu -q");
        EXPECT_EQ(r.status, 2) << r.err;
        EXPECT_EQ(occurrences(r.err, "is empty: the surface is"), 1) << r.err;
        EXPECT_EQ(occurrences(r.err, "MPI_ABORT"), 0) << r.err;
        EXPECT_EQ(leftovers({}), std::vector<std::string>{});
    }
}
