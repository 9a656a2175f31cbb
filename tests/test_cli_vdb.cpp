// .vdb input and output through the real binary: damaged files (each kind the review or
// the fuzzers found) are refused with exit 2 and a message that names the damaged part,
// the same message for one and two threads; impossible .vdb outputs and full disks fail
// cleanly and leave an earlier file as it was.
#include <openvdb/io/File.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "tests/cli_fixture.h"

namespace {

using hexrefine::testing::Cli;
using hexrefine::testing::readFile;
using hexrefine::testing::Result;
using hexrefine::testing::writeFile;

const std::string kExample = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/ball_targets.vdb";

template <typename T>
T peek(const std::string& b, size_t at) {
    T v;
    std::memcpy(&v, b.data() + at, sizeof v);
    return v;
}

template <typename T>
void poke(std::string& b, size_t at, T v) {
    std::memcpy(&b[at], &v, sizeof v);
}

// Where things are in a one-grid file OpenVDB wrote (no file metadata, grid offsets).
struct Layout {
    size_t gridPos, blockPos, endPos;
    size_t topology;  // after the transform: buffer count, background, tile and child counts
};

size_t findOrFail(const std::string& b, const std::string& what) {
    const size_t at = b.find(what);
    if (at == std::string::npos) throw std::runtime_error("test file lacks " + what);
    return at;
}

Layout layoutOf(const std::string& b) {
    size_t at = 57;  // magic, version, library version, offsets flag, UUID
    if (peek<uint32_t>(b, at) != 0) throw std::runtime_error("test file has file metadata");
    at += 4 + 4;                       // no file metadata; one grid
    for (int s = 0; s < 3; ++s) at += 4 + peek<uint32_t>(b, at);  // name, type, instance parent
    Layout l{size_t(peek<int64_t>(b, at)), size_t(peek<int64_t>(b, at + 8)), size_t(peek<int64_t>(b, at + 16)), 0};
    // The level sets here have a UniformScaleMap: its name, then 15 doubles.
    const std::string map = std::string("\x0f\0\0\0", 4) + "UniformScaleMap";
    l.topology = b.find(map, l.gridPos) + map.size() + 15 * 8;
    return l;
}

// The start (the int64 size) of every leaf's chunk of a blosc-compressed float grid with
// mask compression, in file order.
std::vector<size_t> leafChunks(const std::string& b, const Layout& l, size_t leaves) {
    std::vector<size_t> out;
    size_t at = l.blockPos;
    for (size_t i = 0; i < leaves; ++i) {
        at += 64;  // the value mask
        const int8_t m = peek<int8_t>(b, at++);
        if (m == 2 || m == 4 || m == 5) at += 4;
        if (m == 5) at += 4;
        if (m == 3 || m == 4 || m == 5) at += 64;
        out.push_back(at);
        const int64_t n = peek<int64_t>(b, at);
        at += 8 + size_t(n > 0 ? n : -n);
    }
    return out;
}

class CliVdb : public Cli {
protected:
    // A level set sphere with many leaves, as OpenVDB writes it.
    std::string writeBall(const std::string& name, float voxel = 0.5f) {
        auto ls = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(20.f, openvdb::Vec3f(0), voxel);
        ls->setName("ball");
        leaves_ = ls->tree().leafCount();
        writeGrid(name, ls);
        return readFile(path(name));
    }

    // The binary under a time limit and a 3 GB memory limit: a reader that loops or
    // allocates by a corrupt count fails here instead of succeeding slowly. ASan's shadow
    // memory needs terabytes of address space: there the limit is ASan's, per allocation.
    Result runLimited(const std::string& args) {
#if defined(HEXREFINE_SANITIZED)
        const std::string limit = "export ASAN_OPTIONS=max_allocation_size_mb=3000:$ASAN_OPTIONS; ";
#else
        const std::string limit = "ulimit -v 3000000; ";
#endif
        return runUnder(limit + "exec timeout 30", args);
    }

    // Exit 2 and the same message for one and two threads (and nothing left behind);
    // `repeat` times each.
    std::string refusedAlike(const std::string& args, const std::string& message, int repeat = 1) {
        std::string first;
        std::vector<const char*> threads;
        for (int i = 0; i < repeat; ++i) threads.insert(threads.end(), {"1", "2"});
        for (const char* t : threads) {
            SCOPED_TRACE(std::string("--threads ") + t);
            const auto before = leftovers({});
            const Result r = runLimited(args + " --threads " + t);
            EXPECT_EQ(r.status, 2) << r.err;
            EXPECT_NE(r.err.find(message), std::string::npos) << "stderr was: " << r.err;
            EXPECT_EQ(r.err.find("Error:"), std::string::npos) << "library jargon: " << r.err;
            EXPECT_EQ(r.out, "");
            EXPECT_EQ(leftovers(before), std::vector<std::string>{});
            if (first.empty()) first = r.err;
            EXPECT_EQ(r.err, first) << "the message depends on the run";
        }
        return first;
    }

    size_t leaves_ = 0;
    const std::string out_ = " -q -o " + path("o.vtu");
};

// Single flipped bytes of the example target levels that crashed the reader (SIGSEGV in
// malloc, OpenVDB's index < mMask.size() assertion) or were read as garbage, and a
// stride over the whole file: every one exits 0 or 2, never with a signal or 3.
TEST_F(CliVdb, FlippedBytesOfTheExampleNeverCrash) {
    const std::string whole = readFile(kExample);
    std::vector<std::pair<size_t, uint8_t>> flips = {{427, 0x80}, {9028, 0xff}, {13847, 0x00}, {7259, 0x80}};
    for (size_t at = 61; at < whole.size(); at += whole.size() / 8) flips.push_back({at, 0xff});
    for (size_t i = 0; i < flips.size(); ++i) {
        const auto [at, v] = flips[i];
        std::string b = whole;
        b[at] = char(v);
        writeFile(path("f.vdb"), b);
        for (const char* t : {"2", "1"}) {
            if (i >= 4 && *t == '1') continue;  // the stride with two threads only
            const Result r = run("refine --dims 32,32,32 --target-levels " + path("f.vdb") + out_ + " --threads " + t);
            EXPECT_TRUE(r.status == 0 || r.status == 2) << "byte " << at << " = " << int(v) << ": status " << r.status
                                                         << ", " << r.err;
            if (r.status == 2) {
                EXPECT_NE(r.err.find(path("f.vdb")), std::string::npos) << r.err;
            }
        }
        std::remove(path("o.vtu").c_str());
    }
}

// Counts and sizes are checked against the bytes left before anything is allocated or
// looped over: a huge metadata count (gigabytes allocated before), a huge root tile
// count (an endless loop before), a huge leaf index count (its allocation), a raw chunk
// longer than its leaf (a heap overrun before).
TEST_F(CliVdb, ImpossibleCountsAndSizesAreRefusedAtOnce) {
    const std::string whole = writeBall("ball.vdb");
    const Layout l = layoutOf(whole);
    const std::string cmd = "refine " + path("bad.vdb") + " --cells 8" + out_;
    auto refusedWith = [&](std::string b, const std::string& message) {
        writeFile(path("bad.vdb"), b);
        refusedAlike(cmd, message);
    };
    {
        std::string b = whole;
        poke<uint32_t>(b, l.gridPos + 4, 0x7FFFFFF0u);  // the grid's metadata count
        refusedWith(b, "is corrupt: the metadata of grid 'ball' lists 2147483632 items");
    }
    {
        std::string b = whole;
        poke<uint32_t>(b, l.topology + 8, 0xFFFFFFF0u);  // root tiles
        refusedWith(b, "is corrupt: the tree of grid 'ball' lists 4294967280 root tiles");
    }
    {
        std::string b = whole;
        const size_t dl = findOrFail(b, "file_delayed_load") + 17 + 4 + 13 + 4;  // name, type, size
        poke<uint32_t>(b, dl, 0x40000000u);
        refusedWith(b, "(an index of leaf buffers) lists 1073741824 leaves, more than the grid's bytes can hold");
    }
    {
        std::string b = whole;
        const std::vector<size_t> chunks = leafChunks(b, l, leaves_);
        poke<int64_t>(b, chunks[3], -int64_t(b.size()));
        refusedWith(b, "raw bytes where");
    }
}

// Transforms OpenVDB reads as they are but cannot work with.
TEST_F(CliVdb, BrokenTransformsAreRefused) {
    const std::string whole = writeBall("ball.vdb");
    const size_t scale = layoutOf(whole).topology - 15 * 8;  // scale, voxel size, 1/s, 1/s^2, 1/(2s)
    auto set = [&](const std::vector<std::pair<int, double>>& values) {
        std::string b = whole;
        for (const auto& [i, v] : values) poke<double>(b, scale + 8 * size_t(i), v);
        writeFile(path("t.vdb"), b);
        return "refine " + path("t.vdb") + " --cells 8" + out_;
    };
    std::vector<std::pair<int, double>> tiny;  // consistent, but a voxel of 1e-30 (exit 3 before)
    for (int a = 0; a < 3; ++a) {
        tiny.push_back({a, 1e-30});
        tiny.push_back({3 + a, 1e-30});
        tiny.push_back({6 + a, 1e30});
        tiny.push_back({9 + a, 1e60});
        tiny.push_back({12 + a, 5e29});
    }
    refusedAlike(set(tiny), "has voxels of 1e-30, smaller than OpenVDB can work with");
    // Scale 0 or NaN alone (exit 3 before), a NaN voxel size alone (read before, marking one cell).
    refusedAlike(set({{0, 0.0}, {1, 0.0}, {2, 0.0}}), "is corrupt: the transform of grid 'ball' is inconsistent");
    const double nan = std::numeric_limits<double>::quiet_NaN();
    refusedAlike(set({{0, nan}}), "is corrupt: the transform of grid 'ball' holds a NaN or infinite number");
    refusedAlike(set({{3, nan}, {4, nan}, {5, nan}}), "the transform of grid 'ball' holds a NaN");
}

// Where the NaN is named: the smallest voxel in x, y, z order, for any thread count (it
// used to be whichever thread's first, and with one thread the first in tree order).
TEST_F(CliVdb, NaNLocationIsTheSameForAnyThreadCount) {
    auto ls = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(20.f, openvdb::Vec3f(0), 0.5f);
    ls->setName("ball");
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (int k = 0; k < 40; ++k) ls->tree().setValueOnly(openvdb::Coord(1 + k, -30 + k, 7), nan);
    ls->tree().setValueOnly(openvdb::Coord(1, 0, 0), nan);   // first in tree order
    ls->tree().setValueOnly(openvdb::Coord(0, 8, 0), nan);   // smallest in x, y, z order
    writeGrid("nan.vdb", ls);
    refusedAlike("refine " + path("nan.vdb") + " --cells 8" + out_, "NaN or infinite values (the first at voxel (0, 8, 0))",
                 2);
}

// Leaf chunks that do not decompress, in two leaves far apart: the first in file order is
// named, however the parallel decompression splits the leaves.
TEST_F(CliVdb, CorruptLeafDataGivesOneMessageForAnyThreadCount) {
    std::string b = writeBall("ball.vdb");
    const Layout l = layoutOf(b);
    const std::vector<size_t> chunks = leafChunks(b, l, leaves_);
    ASSERT_GT(chunks.size(), 100u);
    for (size_t leaf : {chunks.size() - 5, size_t(40)}) {
        const size_t flags = chunks[leaf] + 8 + 2;  // the blosc header's flags: a flag blosc does not know
        b[flags] = char(uint8_t(b[flags]) | 0x08);
    }
    writeFile(path("bad.vdb"), b);
    const std::string err = refusedAlike("refine " + path("bad.vdb") + " --cells 8" + out_,
                                         "is corrupt: the compressed values of the leaf at (", 2);
    EXPECT_NE(err.find("at byte " + std::to_string(chunks[40] + 8) + ")"), std::string::npos) << err;
}

// Under mpirun each rank decodes only the leaves of its share (dist/volume_share.h): a
// corrupt leaf in one rank's share stops every rank with one message, from rank 0, and
// leaves no file.
TEST_F(CliVdb, CorruptLeafDataInOneShareStopsEveryRank) {
    std::string b = writeBall("ball.vdb");
    const Layout l = layoutOf(b);
    const std::vector<size_t> chunks = leafChunks(b, l, leaves_);
    ASSERT_GT(chunks.size(), 100u);
    const size_t flags = chunks[chunks.size() / 2] + 8 + 2;
    b[flags] = char(uint8_t(b[flags]) | 0x08);
    writeFile(path("bad.vdb"), b);
    std::string mpirun = "mpirun --oversubscribe";
    if (geteuid() == 0) mpirun += " --allow-run-as-root";
#if defined(HEXREFINE_SANITIZED)
    mpirun += " -x ASAN_OPTIONS=detect_leaks=0";
#endif
    for (int np : {2, 3}) {
        SCOPED_TRACE("np " + std::to_string(np));
        const auto before = leftovers({});
        const Result r = runUnder("exec timeout 120 " + mpirun + " -np " + std::to_string(np),
                                  "refine " + path("bad.vdb") + " --cells 8" + out_);
        EXPECT_EQ(r.status, 2) << r.err;
        EXPECT_NE(r.err.find("is corrupt: the compressed values of the leaf at ("), std::string::npos) << r.err;
        EXPECT_EQ(r.err.find("compressed values"), r.err.rfind("compressed values")) << "more than one message: " << r.err;
        EXPECT_EQ(leftovers(before), std::vector<std::string>{});
    }
}

// Corruptions OpenVDB reported in its own words ("Metadata name cannot be an empty
// string", "KeyError: missing instance parent", "LookupError: ... not registered").
TEST_F(CliVdb, CorruptPartsAreNamedNotLibraryJargon) {
    auto ls = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(10.f, openvdb::Vec3f(0), 0.5f);
    ls->setName("ball");
    ls->insertMeta("a", openvdb::StringMetadata("text"));
    auto twin = ls->copyGrid();
    twin->setName("twin");
    openvdb::io::File(path("two.vdb")).write({ls, twin});
    const std::string whole = readFile(path("two.vdb"));
    {
        // Metadata "a" of type string becomes an item without a name of type "unknown".
        std::string b = whole;
        const std::string item = std::string("\x01\0\0\0a\x06\0\0\0string", 15);
        b.replace(findOrFail(b, item), item.size(), std::string("\0\0\0\0\x07\0\0\0unknown", 15));
        writeFile(path("noname.vdb"), b);
        refusedAlike("refine " + path("noname.vdb") + " --grid ball --cells 8" + out_,
                     "is corrupt: the metadata of grid 'ball' has an item without a name");
    }
    {
        std::string b = whole;
        const std::string parent = std::string("\x04\0\0\0ball", 8);
        const size_t at = b.find(parent, findOrFail(b, std::string("\x04\0\0\0twin", 8)));
        ASSERT_NE(at, std::string::npos);
        b[at + 5] = 'x';  // the instance parent's name
        writeFile(path("orphan.vdb"), b);
        refusedAlike("refine " + path("orphan.vdb") + " --grid twin --cells 8" + out_,
                     "is corrupt: grid 'twin' is an instance of 'bxll', which the file does not hold");
    }
    {
        std::string b = whole;
        b[findOrFail(b, "Tree_float_5_4_3") + 9] = 'X';
        writeFile(path("type.vdb"), b);
        refusedAlike("refine " + path("type.vdb") + " --cells 8" + out_,
                     "is corrupt: grid 'ball' is of type 'Tree_floaX_5_4_3', which OpenVDB does not know");
    }
    {
        std::string b = whole;
        poke<uint32_t>(b, 8, 221);  // the format version
        writeFile(path("old.vdb"), b);
        refusedAlike("refine " + path("old.vdb") + " --cells 8" + out_, "is in VDB format 221, older than the format 222");
    }
}

// OpenVDB refuses transforms of voxels under about 1.44e-5: a .vdb output of such cells
// exited 3 after all the work.
TEST_F(CliVdb, VdbOutputOfCellsTooSmallForOpenVdbIsRefused) {
    expectRefused("refine --dims 4,4,4 --cell-size 1e-6 --refine-box 1,1,1:2,2,2=1 -q -o " + path("m.vdb"),
                  "a .vdb output cannot hold the refinement: its level-0 cells of 1e-06 are smaller than the voxels "
                  "OpenVDB can store (1.45e-05 or larger); use a base cell of at least 1.45e-05");
    // The bound given works; with two levels it doubles.
    Result ok = run("refine --dims 4,4,4 --cell-size 1.45e-5 --refine-box 1,1,1:2,2,2=1 -q -o " + path("m.vdb"));
    EXPECT_EQ(ok.status, 0) << ok.err;
    expectRefused("refine --dims 4,4,4 --cell-size 2e-5 --refine-box 1,1,1:2,2,2=2 -q -o " + path("n.vdb"),
                  "its level-1 cells of 1e-05 are smaller than the voxels OpenVDB can store (1.45e-05 or larger); use "
                  "a base cell of at least 2.89e-05");
    ok = run("refine --dims 4,4,4 --cell-size 2.89e-5 --refine-box 1,1,1:2,2,2=2 -q -o " + path("n.vdb"));
    EXPECT_EQ(ok.status, 0) << ok.err;
}

// A full disk (here a file size limit) while the .vdb is written: exit 2 naming the
// output, and the earlier file left as it was (it used to be replaced by a cut-off one).
TEST_F(CliVdb, FullDiskLeavesTheEarlierVdbAsItWas) {
    writeFile(path("m.vdb"), "an earlier file");
    for (const char* t : {"1", "2"}) {
        const Result r = runUnder("ulimit -f 40; exec", "refine --dims 32,32,32 --target-levels " + kExample +
                                                           " -q --threads " + t + " -o " + path("m.vdb"));
        const std::string& err = r.err;
        ASSERT_NE(r.status, -1) << "killed by a signal; stderr: " << err;
        EXPECT_EQ(r.status, 2) << err;
        EXPECT_NE(err.find("write failed for " + path("m.vdb")), std::string::npos) << err;
        EXPECT_EQ(readFile(path("m.vdb")), "an earlier file");
        EXPECT_EQ(leftovers({"m.vdb"}), std::vector<std::string>{});
    }
}

}  // namespace

// A half-float grid whose metadata no longer says is_saved_as_half_float: OpenVDB would
// read its internal nodes' values as floats and its leaves as halves, and its reads went
// astray into a 112 GB allocation (fuzz_vdb_level_set). Refused before OpenVDB reads it.
TEST_F(CliVdb, AHalfFloatTypeWithoutItsMetadataFlagIsRefused) {
    auto ls = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(6.f, openvdb::Vec3f(0), 0.5f);
    ls->setName("ball");
    ls->setSaveFloatAsHalf(true);
    writeGrid("half.vdb", ls);
    const Result ok = run("refine " + path("half.vdb") + " --cells 8" + out_);
    ASSERT_EQ(ok.status, 0) << ok.err;
    std::string bytes = readFile(path("half.vdb"));
    const std::string key = "is_saved_as_half_float";
    const size_t at = bytes.find(key);
    ASSERT_NE(at, std::string::npos);
    bytes.replace(at, key.size(), "is_saved_as_half_floaX");  // same length: the layout stays valid
    writeFile(path("bad.vdb"), bytes);
    std::remove(path("o.vtu").c_str());
    expectRefused("refine " + path("bad.vdb") + " --cells 8" + out_, "but its metadata does not say is_saved_as_half_float");
}
