// File round trips: what we write, we (and VTK-style readers) read back unchanged.
#include <gtest/gtest.h>
#include <tbb/task_arena.h>
#include <zlib.h>

#include <dirent.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <set>
#include <sstream>

#include "core/refiner.h"
#include "core/validate.h"
#include "core/errors.h"
#include "io/atomic_file.h"
#include "io/check_mesh.h"
#include "io/chunk_stream.h"
#include "io/slice_image.h"
#include "io/vdb_io.h"
#include "io/vtu.h"
#include "tests/test_files.h"
#include "tests/test_util.h"

using namespace hexrefine;
using hexrefine::testing::readFile;
using hexrefine::testing::Targets;

TEST(Vtu, RoundTripKeepsExactKeysFieldsAndTargets) {
    Targets t = Targets(7, 6, 5).box({2, 2, 1}, {4, 4, 3}, 2);
    t.grid.cellSize = 0.25;
    t.grid.origin = {-1.5, 2.0, 10.0};
    auto tree = targetsFromDense(t.grid, t.level);
    RefineOutput out = refine(t.grid, *tree, {});
    const std::vector<io::SplitCell> rec = splitRecords(targetsFromBaseLevels(*tree));
    const hexrefine::testing::TempDir dir("io");
    const std::string path = dir / "roundtrip.vtu";
    io::writeVtu(path, out.mesh, out.scaledJacobian, rec);
    io::VtuContents c = io::readVtu(path);
    std::remove(path.c_str());
    ASSERT_TRUE(c.hexrefineGrid);
    EXPECT_EQ(c.maxSnapError, 0.0);
    EXPECT_TRUE(c.mesh.nodes == out.mesh.nodes);
    EXPECT_TRUE(c.mesh.hexes == out.mesh.hexes);
    EXPECT_TRUE(c.mesh.level == out.mesh.level);
    EXPECT_TRUE(c.mesh.origin == out.mesh.origin);
    EXPECT_TRUE(c.scaledJacobian == out.scaledJacobian);
    ASSERT_TRUE(c.hasTargets);
    EXPECT_EQ(c.targets, rec);
    ValidateOptions vo;
    vo.coverage = coverageFromSplitCells(c.mesh.unitShift, c.targets);
    EXPECT_TRUE(validate(c.mesh, vo).ok());
}

TEST(Vtu, ReadsAsciiFilesFromOtherTools) {
    // Two unit cubes side by side, written the way VTK's ascii writer does.
    const hexrefine::testing::TempDir dir("io");
    const std::string path = dir / "ascii.vtu";
    std::ofstream(path) << R"(<?xml version="1.0"?>
<VTKFile type="UnstructuredGrid" version="0.1" byte_order="LittleEndian">
  <UnstructuredGrid>
    <Piece NumberOfPoints="12" NumberOfCells="2">
      <Points>
        <DataArray type="Float32" NumberOfComponents="3" format="ascii">
          0 0 0 1 0 0 1 1 0 0 1 0 0 0 1 1 0 1 1 1 1 0 1 1
          2 0 0 2 1 0 2 0 1 2 1 1
        </DataArray>
      </Points>
      <Cells>
        <DataArray type="Int32" Name="connectivity" format="ascii">0 1 2 3 4 5 6 7 1 8 9 2 5 10 11 6</DataArray>
        <DataArray type="Int32" Name="offsets" format="ascii">8 16</DataArray>
        <DataArray type="UInt8" Name="types" format="ascii">12 12</DataArray>
      </Cells>
    </Piece>
  </UnstructuredGrid>
</VTKFile>
)";
    io::VtuContents c = io::readVtu(path);
    std::remove(path.c_str());
    EXPECT_FALSE(c.hexrefineGrid);
    ASSERT_EQ(c.mesh.hexCount(), 2u);
    ValidateOptions vo;
    vo.boxDomain = false;
    vo.checkLevels = false;  // no lattice: its keys are a quantised box
    ValidationReport v = validate(c.mesh, vo);
    EXPECT_TRUE(v.ok()) << formatValidation(v);
    EXPECT_EQ(v.boundaryFaces, 10);
    EXPECT_NEAR(v.volume, 2.0, 1e-12);
}

namespace {

// A small refined mesh as `refine` writes it: 120 hexes with transitions.
std::string smallVtu(const std::string& path, bool wholeDomain = true) {
    Targets t = Targets(5, 2, 2).box({0, 0, 0}, {1, 1, 1}, 1);
    auto tree = targetsFromDense(t.grid, t.level);
    RefineOutput out = refine(t.grid, *tree, {});
    io::writeVtu(path, out.mesh, out.scaledJacobian, splitRecords(targetsFromBaseLevels(*tree)), {}, wholeDomain);
    return readFile(path);
}

// What `hexrefine check` says of these bytes: 0 passed, 1 failed, 2 refused (bad input).
// (On one thread: thousands of tiny meshes gain nothing from waking workers.)
int checkBytes(const std::string& path, const std::string& bytes, std::string* message = nullptr) {
    hexrefine::testing::writeFile(path, bytes);
    std::ostringstream out;
    tbb::task_arena one(1);
    return one.execute([&] {
        try {
            return io::checkMeshFile(path, 0, out);
        } catch (const InputError& e) {
            if (message) *message = e.what();
            return 2;
        }
    });
}

// Positions to damage: every byte of the XML, every `step`-th of the appended data.
std::vector<size_t> positions(const std::string& file, size_t step) {
    std::vector<size_t> at;
    const size_t data = file.find("<AppendedData");
    for (size_t i = 0; i < file.size(); i += i < data ? 1 : step) at.push_back(i);
    return at;
}

}  // namespace

TEST(Vtu, EveryCutIsRefused) {
    // Cut after any byte: refused (bad input), as the closing tags are gone.
    const hexrefine::testing::TempDir tmp("vtu");
    for (bool whole : {true, false}) {
        const std::string m = smallVtu(tmp / "m.vtu", whole);
        ASSERT_EQ(checkBytes(tmp / "m.vtu", m), 0);
        for (size_t n : positions(m, 7)) {
            std::string why;
            ASSERT_EQ(checkBytes(tmp / "cut.vtu", m.substr(0, n), &why), 2) << n;
            if (n > 40) {
                EXPECT_NE(why.find("cut off"), std::string::npos) << n << ": " << why;
            }
        }
    }
}

TEST(Vtu, EveryFlippedByteFailsOrIsRefused) {
    // Each byte inverted in turn: a failed check or a refusal, never a pass, except in
    // the metadata the mesh does not depend on (the declaration, the file version, the
    // points' name, the active scalar's name).
    const hexrefine::testing::TempDir tmp("vtu");
    const std::string m = smallVtu(tmp / "m.vtu", true);
    auto inValue = [&](size_t i, const std::string& value) {
        const size_t b = m.find(value);
        return i >= b && i < b + value.size();
    };
    int counts[3] = {0, 0, 0};
    for (size_t i : positions(m, getenv("ALL_BYTES") ? 1 : 2)) {
        if (i < m.find("<UnstructuredGrid>") && !inValue(i, "type=\"UnstructuredGrid\"") &&
            !inValue(i, "byte_order=\"LittleEndian\"") && !inValue(i, "header_type=\"UInt64\""))
            continue;
        if (inValue(i, "\"scaled_jacobian\">") || inValue(i, "\"Points\"")) continue;
        std::string b = m;
        b[i] = char(~b[i]);
        const int verdict = checkBytes(tmp / "flip.vtu", b);
        ASSERT_NE(verdict, 0) << "byte " << i << " of " << m.size();
        ++counts[verdict];
    }
    EXPECT_GT(counts[1], 100);  // failed checks: fields, keys, geometry
    EXPECT_GT(counts[2], 100);  // refusals: markup, headers, counts
}

TEST(Vtu, DamagedForeignFilesNeverCrash) {
    // VTK's default encoding (base64, zlib), each byte inverted, cut or dropped: read or
    // refused with a message, nothing else escapes.
    const hexrefine::testing::TempDir tmp("vtu");
    const std::string v = readFile(std::string(HEXREFINE_SOURCE_DIR) + "/tests/data/vtk/block_default.vtu");
    ASSERT_EQ(checkBytes(tmp / "v.vtu", v), 0);
    const size_t last = v.find_last_not_of(" \n") + 1;  // cuts in the final whitespace are harmless
    for (size_t i = 0; i < v.size(); ++i) {
        std::string b = v;
        b[i] = char(~b[i]);
        checkBytes(tmp / "flip.vtu", b);
        if (i % 3 == 0 && i < last) {
            EXPECT_EQ(checkBytes(tmp / "cut.vtu", v.substr(0, i)), 2) << i;
        }
        if (i % 5 == 0) checkBytes(tmp / "drop.vtu", v.substr(0, i) + v.substr(i + 1));
    }
}

namespace {
std::set<std::string> entries(const std::string& dir) {
    std::set<std::string> out;
    DIR* d = opendir(dir.c_str());
    if (!d) return {"(not a directory)"};
    while (dirent* e = readdir(d))
        if (std::string(e->d_name) != "." && std::string(e->d_name) != "..") out.insert(e->d_name);
    closedir(d);
    return out;
}

// dir holds a.txt ("old a"); g is to replace it and create b.txt.
void replaceAAndAddB(io::CommitGroup& g, const std::string& dir) {
    std::ofstream(dir + "/a.txt") << "old a";
    std::ofstream(g.add(dir + "/a.txt").tempPath()) << "new a";
    std::ofstream(g.add(dir + "/b.txt").tempPath()) << "new b";
}
}  // namespace

TEST(CommitGroup, ReplacesAndCreatesAllFilesLeavingNothingElse) {
    const hexrefine::testing::TempDir tmp("commit");
    const std::string& dir = tmp.path();
    {
        io::CommitGroup g;
        replaceAAndAddB(g, dir);
        g.commitAll();
    }
    EXPECT_EQ(readFile(dir + "/a.txt"), "new a");
    EXPECT_EQ(readFile(dir + "/b.txt"), "new b");
    EXPECT_EQ(entries(dir), (std::set<std::string>{"a.txt", "b.txt"}));
}

TEST(CommitGroup, OneFailedRenameUndoesTheOthers) {
    const hexrefine::testing::TempDir tmp("commit");
    const std::string& dir = tmp.path();
    {
        io::CommitGroup g;
        replaceAAndAddB(g, dir);
        std::ofstream(g.add(dir + "/d").tempPath()) << "new d";
        ASSERT_EQ(mkdir((dir + "/d").c_str(), 0755), 0);  // a file cannot replace a directory
        std::ofstream(dir + "/d/x") << "x";
        EXPECT_THROW(g.commitAll(), io::IoError);
    }
    EXPECT_EQ(readFile(dir + "/a.txt"), "old a");  // restored
    EXPECT_EQ(entries(dir), (std::set<std::string>{"a.txt", "d"}));  // b undone, no temporaries or backups
    EXPECT_EQ(entries(dir + "/d"), (std::set<std::string>{"x"}));
}

TEST(AtomicFile, TemporariesAreUniqueWithinAProcess) {
    io::AtomicFile a("/tmp/x.vtu"), b("/tmp/x.vtu");
    EXPECT_NE(a.tempPath(), b.tempPath());
    EXPECT_EQ(io::canonicalDestination("/tmp/../tmp/./x.vtu"), io::canonicalDestination("/tmp/x.vtu"));
}

// The chunked writer: the same bytes as writing item by item, for sizes around its
// chunk and batch boundaries and for one and two threads; a full disk is an IoError.
TEST(ChunkStream, WritesTheItemsInOrderForAnyThreadCount) {
    const hexrefine::testing::TempDir tmp("chunks");
    const size_t chunk = size_t(1) << 14, batch = chunk * 32;
    for (size_t n : {size_t(0), size_t(1), chunk - 1, chunk + 1, batch, 2 * batch + 7}) {
        std::string want;
        auto format = [](std::string& s, size_t i) {
            s += std::to_string(i * 2654435761u % 1000003);
            s += (i % 7 == 0) ? '\n' : ',';
        };
        for (size_t i = 0; i < n; ++i) format(want, i);
        for (int threads : {1, 2}) {
            tbb::task_arena arena(threads);
            arena.execute([&] {
                io::OutputFile o(tmp / "c.txt");
                io::streamChunks(o, n, 8, format);
                o.close();
            });
            EXPECT_TRUE(readFile(tmp / "c.txt") == want) << "n " << n << ", threads " << threads;
        }
    }
}

TEST(ChunkStream, AFullDiskIsAnIoError) {
    io::OutputFile o("/dev/full");
    EXPECT_THROW(
        {
            io::streamChunks(o, size_t(1) << 20, 8, [](std::string& s, size_t i) { io::appendRaw(s, uint64_t(i)); });
            o.close();
        },
        io::IoError);
}

// PNG pixels survive the block-parallel deflate: an image of several deflate blocks,
// decoded with zlib, has exactly the pixels drawn, and 1 and 2 threads write the same file.
TEST(SlicePng, BlockParallelDeflateKeepsEveryPixel) {
    const hexrefine::testing::TempDir tmp("png");
    SliceImage img;
    img.width = 1100, img.height = 700;  // 2.3 MB of raw rows: three deflate blocks
    const size_t np = size_t(img.width) * size_t(img.height);
    img.hex.assign(np, -1);
    img.border.assign(np, 0);
    img.surface.assign(np, 0);
    uint64_t state = 12345;  // a fixed scatter of surface pixels, hard to compress
    for (size_t i = 0; i < np; ++i) {
        state = state * 6364136223846793005ull + 1442695040888963407ull;
        img.surface[i] = uint8_t((state >> 60) < 5);
    }
    std::string bytes[2];
    for (int threads : {1, 2}) {
        tbb::task_arena arena(threads);
        arena.execute([&] { io::writeSlicePng(tmp / "s.png", img); });
        bytes[threads - 1] = readFile(tmp / "s.png");
    }
    EXPECT_TRUE(bytes[0] == bytes[1]);
    // The IDAT payload, inflated: rows of a filter byte and RGB, bottom row first.
    std::string idat;
    for (size_t at = 8; at + 12 <= bytes[0].size();) {
        const auto* b = reinterpret_cast<const unsigned char*>(bytes[0].data() + at);
        const size_t n = (size_t(b[0]) << 24) | (size_t(b[1]) << 16) | (size_t(b[2]) << 8) | size_t(b[3]);
        if (bytes[0].compare(at + 4, 4, "IDAT") == 0) idat += bytes[0].substr(at + 8, n);
        at += 12 + n;
    }
    const size_t stride = 3 * size_t(img.width) + 1;
    std::vector<unsigned char> raw(stride * size_t(img.height) + 1);
    uLongf len = uLongf(raw.size());
    ASSERT_EQ(uncompress(raw.data(), &len, reinterpret_cast<const Bytef*>(idat.data()), uLong(idat.size())), Z_OK);
    ASSERT_EQ(size_t(len), stride * size_t(img.height));
    size_t wrong = 0;
    for (int r = 0; r < img.height; ++r) {
        EXPECT_EQ(raw[size_t(r) * stride], 0);
        for (int x = 0; x < img.width; ++x) {
            const size_t src = size_t(img.height - 1 - r) * size_t(img.width) + size_t(x);
            const unsigned char* p = &raw[size_t(r) * stride + 1 + 3 * size_t(x)];
            const bool red = p[0] == 217 && p[1] == 13 && p[2] == 13, white = p[0] == 255 && p[1] == 255 && p[2] == 255;
            wrong += img.surface[src] ? !red : !white;
        }
    }
    EXPECT_EQ(wrong, 0u);
}
