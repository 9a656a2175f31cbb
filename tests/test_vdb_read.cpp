// The parallel .vdb read: the same grid as OpenVDB's own serial read, and damaged files
// (cut off anywhere, or with corrupt leaf data) refused with an InputError, never a crash.
#include <gtest/gtest.h>
#include <openvdb/io/File.h>
#include <openvdb/io/Stream.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <fstream>
#include <string>
#include <vector>

#include "core/errors.h"
#include "io/vdb_io.h"
#include "tests/test_files.h"

using namespace hexrefine;

namespace {

using hexrefine::testing::readFile;
using hexrefine::testing::writeFile;

class VdbRead : public ::testing::Test {
protected:
    void SetUp() override {
        openvdb::initialize();
        // Two level sets, so a cut inside the second leaves the first one whole.
        auto a = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(24.f, openvdb::Vec3f(1, 2, 3), 0.5f);
        a->setName("first");
        auto b = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(16.f, openvdb::Vec3f(-5, 0, 0), 0.5f);
        b->setName("second");
        openvdb::io::File(path("two.vdb")).write({a, b});
        whole_ = readFile(path("two.vdb"));
    }
    std::string path(const std::string& name) const { return dir_ / name; }

    static openvdb::FloatGrid::Ptr serialRead(const std::string& file, const std::string& name) {
        openvdb::io::File f(file);
        f.open(false);
        return openvdb::gridPtrCast<openvdb::FloatGrid>(f.readGrid(name));
    }

    static void expectSameGrid(const openvdb::FloatGrid& got, const openvdb::FloatGrid& want) {
        ASSERT_EQ(got.tree().leafCount(), want.tree().leafCount());
        ASSERT_EQ(got.activeVoxelCount(), want.activeVoxelCount());
        EXPECT_EQ(got.transform(), want.transform());
        EXPECT_EQ(got.background(), want.background());
        auto acc = got.getConstAccessor();
        int64_t compared = 0;
        for (auto it = want.cbeginValueOn(); it; ++it, ++compared) {
            ASSERT_TRUE(acc.isValueOn(it.getCoord())) << it.getCoord();
            ASSERT_EQ(acc.getValue(it.getCoord()), *it) << it.getCoord();
        }
        EXPECT_EQ(compared, int64_t(want.activeVoxelCount()));
    }

    hexrefine::testing::TempDir dir_{"vdbread"};
    std::string whole_;
};

TEST_F(VdbRead, ParallelReadGivesTheSerialReadsGrid) {
    ASSERT_TRUE(io::vdbGridsEndWithinFile(path("two.vdb")));  // so the parallel path is the one tested
    for (const char* name : {"first", "second"}) {
        auto got = io::readLevelSet(path("two.vdb"), name);
        ASSERT_TRUE(got);
        expectSameGrid(*got, *serialRead(path("two.vdb"), name));
    }
}

TEST_F(VdbRead, EveryCutOffFileIsRefusedAsCutOff) {
    // 97 cut points spread over the file, plus the last few bytes (which OpenVDB's own
    // serial reader does not notice).
    std::vector<size_t> cuts;
    for (int i = 1; i < 98; ++i) cuts.push_back(whole_.size() * i / 98);
    for (size_t k = 1; k <= 4; ++k) cuts.push_back(whole_.size() - k);
    for (size_t cut : cuts) {
        writeFile(path("cut.vdb"), whole_.substr(0, cut));
        EXPECT_FALSE(io::vdbGridsEndWithinFile(path("cut.vdb"))) << "cut at " << cut;
        for (const char* name : {"first", "second", ""}) {
            try {
                io::readLevelSet(path("cut.vdb"), name);
                ADD_FAILURE() << "cut at " << cut << " read grid '" << name << "'";
            } catch (const InputError& e) {
                EXPECT_NE(std::string(e.what()).find("cut off"), std::string::npos) << e.what();
            }
        }
    }
}

// Cuts right at and just past each grid's end, and inside each descriptor: where the
// descriptor read runs out of bytes rather than where a grid's data does.
TEST_F(VdbRead, CutsAtGridBoundariesAreRefusedAsCutOff) {
    // The first grid ends where the second grid's descriptor begins, with its name as a
    // length-prefixed string; the second ends with the file.
    const std::string second = std::string("\x06\0\0\0", 4) + "second";
    const size_t firstEnd = whole_.find(second);
    ASSERT_NE(firstEnd, std::string::npos);
    const std::vector<int64_t> ends = {int64_t(firstEnd), int64_t(whole_.size())};
    for (int64_t end : ends)
        for (int64_t delta : {-1, 0, 1, 5, 20, 60}) {
            const int64_t cut = end + delta;
            if (cut <= 0 || cut >= int64_t(whole_.size())) continue;
            writeFile(path("cut.vdb"), whole_.substr(0, size_t(cut)));
            for (const char* name : {"first", "second"}) {
                try {
                    io::readLevelSet(path("cut.vdb"), name);
                    ADD_FAILURE() << "cut at " << cut << " read grid '" << name << "'";
                } catch (const InputError& e) {
                    EXPECT_NE(std::string(e.what()).find("cut off"), std::string::npos) << cut << ": " << e.what();
                }
            }
        }
}

TEST_F(VdbRead, InstancedGridsAreCheckedAndReadInParallel) {
    auto a = serialRead(path("two.vdb"), "first");
    auto b = a->copyGrid();  // shares the tree: written as an instance of a
    b->setName("twin");
    openvdb::io::File(path("inst.vdb")).write({a, b});
    ASSERT_TRUE(io::vdbGridsEndWithinFile(path("inst.vdb")));
    auto got = io::readLevelSet(path("inst.vdb"), "twin");
    expectSameGrid(*got, *a);
    const std::string bytes = readFile(path("inst.vdb"));
    for (size_t k : {size_t(1), size_t(3), bytes.size() / 3}) {
        writeFile(path("inst_cut.vdb"), bytes.substr(0, bytes.size() - k));
        EXPECT_FALSE(io::vdbGridsEndWithinFile(path("inst_cut.vdb")));
        EXPECT_THROW(io::readLevelSet(path("inst_cut.vdb"), "twin"), InputError);
    }
}

TEST_F(VdbRead, CorruptLeafDataIsAnErrorNotACrash) {
    // Overwrite bytes inside the first grid's leaf data (past its header and topology).
    int refused = 0;
    for (int at : {30, 45, 60}) {
        std::string bad = whole_;
        const size_t pos = bad.size() * at / 200;
        for (size_t i = pos; i < pos + 256; ++i) bad[i] = char(0xA5);
        writeFile(path("bad.vdb"), bad);
        ASSERT_TRUE(io::vdbGridsEndWithinFile(path("bad.vdb")));  // descriptors intact: parallel path
        try {
            io::readLevelSet(path("bad.vdb"), "first");
        } catch (const InputError& e) {
            ++refused;
            EXPECT_NE(std::string(e.what()).find("corrupt"), std::string::npos) << e.what();
            EXPECT_LT(std::string(e.what()).size(), 600u) << "the message should stay readable";
        }
    }
    EXPECT_EQ(refused, 3);
}

// The check must not refuse what OpenVDB writes: every compression, halves, doubles,
// streams without grid offsets, instances, and the grid types the other readers take.
TEST_F(VdbRead, EveryVariantOpenVdbWritesIsRead) {
    auto ls = serialRead(path("two.vdb"), "first");
    const std::vector<uint32_t> compressions = {
        openvdb::io::COMPRESS_NONE, openvdb::io::COMPRESS_ACTIVE_MASK, openvdb::io::COMPRESS_ZIP,
        openvdb::io::COMPRESS_ZIP | openvdb::io::COMPRESS_ACTIVE_MASK, openvdb::io::COMPRESS_BLOSC,
        openvdb::io::COMPRESS_BLOSC | openvdb::io::COMPRESS_ACTIVE_MASK};
    for (uint32_t c : compressions)
        for (bool half : {false, true}) {
            SCOPED_TRACE("compression " + std::to_string(c) + (half ? ", half" : ""));
            auto g = ls->deepCopy();
            g->setSaveFloatAsHalf(half);
            openvdb::io::File f(path("v.vdb"));
            f.setCompression(c);
            f.write({g});
            f.close();
            auto got = io::readLevelSet(path("v.vdb"), "first");
            expectSameGrid(*got, *serialRead(path("v.vdb"), "first"));
        }
    {
        std::ofstream o(path("stream.vdb"), std::ios::binary);
        openvdb::io::Stream(o).write(openvdb::GridCPtrVec{ls});
    }
    EXPECT_FALSE(io::vdbGridsEndWithinFile(path("stream.vdb")));  // no offsets: read serially
    expectSameGrid(*io::readLevelSet(path("stream.vdb"), ""), *ls);

    GridSpec spec;
    spec.dims = {40, 40, 40};
    auto b = openvdb::BoolGrid::create(false);
    b->setName("b");
    b->tree().setValue(openvdb::Coord(3, 4, 5), true);
    b->tree().addTile(1, openvdb::Coord(8, 16, 24), true, true);
    auto m = openvdb::MaskGrid::create(false);
    m->setName("m");
    m->tree().setValueOn(openvdb::Coord(30, 1, 2));
    auto l = openvdb::Int64Grid::create(0);
    l->setName("l");
    l->tree().setValue(openvdb::Coord(7, 7, 7), 3);
    auto d = openvdb::DoubleGrid::create(0.0);
    d->setName("d");
    d->tree().setValue(openvdb::Coord(1, 2, 3), 2.0);
    d->setSaveFloatAsHalf(true);
    auto fog = openvdb::FloatGrid::create(0.f);
    fog->setName("fog");
    fog->tree().addTile(1, openvdb::Coord(0, 0, 128), 0.5f, true);
    for (uint32_t c : compressions) {
        SCOPED_TRACE("compression " + std::to_string(c));
        openvdb::io::File f(path("types.vdb"));
        f.setCompression(c);
        f.write({b, m, l, d, fog});
        f.close();
        EXPECT_EQ(io::readTargetLevels(path("types.vdb") + ":b", spec).markedCells, 8 * 8 * 8 + 1);
        EXPECT_EQ(io::readTargetLevels(path("types.vdb") + ":m", spec).markedCells, 1);
        EXPECT_EQ(io::readTargetLevels(path("types.vdb") + ":l", spec).maxLevel, 3);
        EXPECT_EQ(io::readTargetLevels(path("types.vdb") + ":d", spec).maxLevel, 2);
        EXPECT_EQ(io::readFeatureGrid("fog", path("types.vdb"))->activeVoxelCount(), 8u * 8 * 8);
        EXPECT_EQ(io::readFeatureGrid("b", path("types.vdb"))->activeVoxelCount(), 8u * 8 * 8 + 1);
    }
}

// Bytes of a small file changed in turn (every byte of the header and descriptor, then
// a stride over the grid): each read either succeeds or is an InputError (the CLI's
// exit 2); nothing else escapes and nothing crashes.
TEST_F(VdbRead, ChangedBytesAreReadOrRefusedNeverAnythingElse) {
    auto ls = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(3.f, openvdb::Vec3f(10.3f, 10.1f, 10.f), 0.5f, 2.f);
    ls->setName("ball");
    openvdb::io::File(path("small.vdb")).write({ls});
    const std::string bytes = readFile(path("small.vdb"));
    int read = 0, refused = 0;
    std::vector<std::pair<size_t, uint8_t>> changes;
    for (size_t at = 0; at < 140; ++at) changes.push_back({at, uint8_t(0xFF)});
    for (size_t at = 140; at < bytes.size(); at += bytes.size() / 150)
        for (uint8_t x : {uint8_t(0xFF), uint8_t(0x01), uint8_t(0x80)}) changes.push_back({at, x});
    for (const auto& [at, x] : changes) {
        std::string b = bytes;
        b[at] = char(b[at] ^ x);
        writeFile(path("changed.vdb"), b);
        try {
            io::readLevelSet(path("changed.vdb"), "");
            ++read;
        } catch (const InputError&) {
            ++refused;
        } catch (const std::exception& e) {
            ADD_FAILURE() << "byte " << at << " ^ " << int(x) << ": " << e.what();
        }
    }
    EXPECT_GT(refused, read);  // most bytes of a file are structure
    EXPECT_GT(read, 0);        // some are values
}

TEST_F(VdbRead, NonVdbFilesFailTheCheck) {
    writeFile(path("text.vdb"), "not a vdb at all, just some text that is long enough to parse");
    EXPECT_FALSE(io::vdbGridsEndWithinFile(path("text.vdb")));
    EXPECT_FALSE(io::vdbGridsEndWithinFile(path("missing.vdb")));
    EXPECT_THROW(io::readLevelSet(path("text.vdb"), ""), InputError);
}

}  // namespace

// A double level set reads as the same level set in float, inside included: its
// inactive values and tiles (negative inside the band) keep their sign.
TEST(VdbReadDouble, KeepsTheInsideOfADoubleLevelSet) {
    openvdb::initialize();
    const hexrefine::testing::TempDir dir("vdbdouble");
    auto d = openvdb::tools::createLevelSetSphere<openvdb::DoubleGrid>(1.0, openvdb::Vec3d(0), 0.02);
    d->setName("ball");
    openvdb::io::File(dir / "d.vdb").write({d});
    const auto got = io::readLevelSet(dir / "d.vdb", "ball");
    ASSERT_TRUE(got);
    EXPECT_EQ(got->activeVoxelCount(), d->activeVoxelCount());
    EXPECT_EQ(got->background(), float(d->background()));
    auto acc = got->getConstAccessor();
    auto want = d->getConstAccessor();
    int64_t inside = 0;
    for (int k = -60; k <= 60; k += 3)
        for (int j = -60; j <= 60; j += 3)
            for (int i = -60; i <= 60; i += 3) {
                const openvdb::Coord c(i, j, k);
                ASSERT_EQ(acc.getValue(c), float(want.getValue(c))) << c;
                ASSERT_EQ(acc.isValueOn(c), want.isValueOn(c)) << c;
                inside += acc.getValue(c) < 0;
            }
    EXPECT_GT(inside, 1000);  // the deep interior (inactive) is there, not only the band
}
