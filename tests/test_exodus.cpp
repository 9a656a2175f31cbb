// The Exodus file read back through the Exodus library, array by array, against the
// model it was written from: coordinates, connectivity per block, the element
// variables, node and side sets. Written in chunks of a few items, so that every
// partial write meets its neighbours, and in the default chunks: same arrays.
#include <exodusII.h>
#include <gtest/gtest.h>

#include <random>

#include "core/fe_model.h"
#include "core/hex_topology.h"
#include "core/partition.h"
#include "core/refiner.h"
#include "dist/fe_piece.h"
#include "io/fe_writers.h"
#include "tests/random_targets.h"
#include "tests/test_files.h"
#include "tests/test_scale.h"

using namespace hexrefine;

namespace {

void expectFileHolds(const std::string& path, const FeModel& m) {
    int cpuWs = 8, ioWs = 0;
    float version = 0;
    const int exo = ex_open(path.c_str(), EX_READ, &cpuWs, &ioWs, &version);
    ASSERT_GE(exo, 0) << path;
    ex_init_params p{};
    ASSERT_GE(ex_get_init_ext(exo, &p), 0);
    ASSERT_EQ(uint64_t(p.num_nodes), m.mesh.nodes.size());
    ASSERT_EQ(uint64_t(p.num_elem), m.mesh.hexCount());
    ASSERT_EQ(size_t(p.num_elem_blk), m.blocks.size());

    const size_t nn = m.mesh.nodes.size();
    std::vector<double> x(nn), y(nn), z(nn);
    ASSERT_GE(ex_get_coord(exo, x.data(), y.data(), z.data()), 0);
    const double sc = m.mesh.grid.cellSize / double(int64_t(1) << m.mesh.unitShift);
    for (size_t n = 0; n < nn; ++n) {
        const Key& k = m.mesh.nodes[n];
        ASSERT_EQ(x[n], m.mesh.grid.origin[0] + double(k.x) * sc) << "node " << n;
        ASSERT_EQ(y[n], m.mesh.grid.origin[1] + double(k.y) * sc) << "node " << n;
        ASSERT_EQ(z[n], m.mesh.grid.origin[2] + double(k.z) * sc) << "node " << n;
    }
    for (const ElementBlock& b : m.blocks) {
        std::vector<int> conn(size_t(b.count) * 8);
        ASSERT_GE(ex_get_elem_conn(exo, b.id, conn.data()), 0);
        for (uint64_t h = 0; h < b.count; ++h)
            for (int v = 0; v < 8; ++v)
                ASSERT_EQ(conn[size_t(h * 8 + uint64_t(v))], int(m.mesh.hexes[size_t(b.begin + h)][size_t(v)]) + 1)
                    << b.name << " hex " << h;
        std::vector<double> vals(size_t(b.count));
        for (int var = 1; var <= 3; ++var) {
            ASSERT_GE(ex_get_var(exo, 1, EX_ELEM_BLOCK, var, b.id, int64_t(b.count), vals.data()), 0);
            for (uint64_t h = 0; h < b.count; ++h) {
                const size_t e = size_t(b.begin + h);
                const double want = var == 1 ? double(m.mesh.level[e])
                                             : var == 2 ? double(int(m.mesh.origin[e])) : double(m.scaledJacobian[e]);
                ASSERT_EQ(vals[size_t(h)], want) << b.name << " variable " << var << " hex " << h;
            }
        }
    }
    for (const NodeSet& s : m.nodeSets) {
        int64_t count = 0, df = 0;
        ASSERT_GE(ex_get_set_param(exo, EX_NODE_SET, s.id, &count, &df), 0);
        ASSERT_EQ(uint64_t(count), s.nodes.size()) << s.name;
        if (!count) continue;
        std::vector<int> nodes(static_cast<size_t>(count));
        ASSERT_GE(ex_get_set(exo, EX_NODE_SET, s.id, nodes.data(), nullptr), 0);
        for (size_t i = 0; i < nodes.size(); ++i) ASSERT_EQ(nodes[i], int(s.nodes[i]) + 1) << s.name << " " << i;
    }
    for (const SideSet& s : m.sideSets) {
        int64_t count = 0, df = 0;
        ASSERT_GE(ex_get_set_param(exo, EX_SIDE_SET, s.id, &count, &df), 0);
        ASSERT_EQ(uint64_t(count), s.sides.size()) << s.name;
        if (!count) continue;
        std::vector<int> elems(static_cast<size_t>(count)), sides(static_cast<size_t>(count));
        ASSERT_GE(ex_get_set(exo, EX_SIDE_SET, s.id, elems.data(), sides.data()), 0);
        for (size_t i = 0; i < elems.size(); ++i) {
            ASSERT_EQ(elems[i], int(s.sides[i].first) + 1) << s.name << " " << i;
            ASSERT_EQ(sides[i], io::exodusSide(s.sides[i].second)) << s.name << " " << i;
        }
    }
    ex_close(exo);
}

}  // namespace

TEST(Exodus, ReadsBackEveryArrayOfRandomModels) {
    hexrefine::testing::TempDir dir("exodus");
    for (int s = 0; s < hexrefine::testing::scaled(12, 3); ++s) {
        const hexrefine::testing::Targets t = hexrefine::testing::randomTargets(uint64_t(s) + 4400, 1 + s % 3);
        const RefineOutput out = refine(t.grid, *targetsFromDense(t.grid, t.level), {});
        std::mt19937_64 rng{uint64_t(s)};
        std::vector<uint8_t> inside(out.mesh.hexCount());
        for (auto& v : inside) v = uint8_t(rng() % 3 != 0);
        const FeModel m = buildFeModel(out.mesh, out.scaledJacobian, inside, s % 2 ? Keep::Inside : Keep::All,
                                       BlockMode::Level);
        for (uint64_t chunk : {uint64_t(7), uint64_t(1) << 18}) {
            SCOPED_TRACE("seed " + std::to_string(s) + ", chunks of " + std::to_string(chunk));
            io::FeWriteInfo info;
            info.writeChunk = chunk;
            const std::string path = dir.path() + "/m.exo";
            io::writeExodus(path, m, info);
            expectFileHolds(path, m);
            if (::testing::Test::HasFatalFailure()) return;
        }
    }
}

// A rank's file of a per-rank set whose whole model is past 2^32 nodes and elements (a
// synthetic id offset: no such mesh is built): the id maps and the whole model's sizes
// go through the 64-bit path and read back exactly, and the file's own arrays are as
// before.
TEST(Exodus, PerRankFileCarriesIdsPast32Bits) {
    hexrefine::testing::TempDir dir("exodus");
    const hexrefine::testing::Targets t = hexrefine::testing::randomTargets(4471, 2);
    const RefineOutput out = refine(t.grid, *targetsFromDense(t.grid, t.level), {});
    const Partition whole = Partition::whole(t.grid.dims);
    for (const int64_t offset : {int64_t(0), int64_t(5) << 32}) {
        SCOPED_TRACE("offset " + std::to_string(offset));
        dist::FePiece p = dist::buildFePiece(whole, dist::pieceOf(out), {}, {}, Keep::All, BlockMode::Level);
        for (int64_t& g : p.share.nodeIds) g += offset;
        for (int64_t& g : p.share.hexIds) g += offset;
        p.share.globalNodes += offset;
        p.share.globalHexes += offset;
        const std::string path = dir.path() + "/m.exo.1.0";
        io::writeExodus(path, p.model, io::FeWriteInfo{}, &p.share);
        expectFileHolds(path, p.model);
        if (::testing::Test::HasFatalFailure()) return;
        int cpuWs = 8, ioWs = 0;
        float version = 0;
        const int exo = ex_open(path.c_str(), EX_READ, &cpuWs, &ioWs, &version);
        ASSERT_GE(exo, 0);
        ASSERT_GE(ex_set_int64_status(exo, EX_ALL_INT64_API), 0);
        int64_t nodesG = 0, elemsG = 0, blocksG = 0, nsG = 0, ssG = 0;
        ASSERT_GE(ex_get_init_global(exo, &nodesG, &elemsG, &blocksG, &nsG, &ssG), 0);
        EXPECT_EQ(nodesG, p.share.globalNodes);
        EXPECT_EQ(elemsG, p.share.globalHexes);
        std::vector<int64_t> nodeMap(p.model.mesh.nodes.size()), elemMap(p.model.mesh.hexCount());
        ASSERT_GE(ex_get_id_map(exo, EX_NODE_MAP, nodeMap.data()), 0);
        ASSERT_GE(ex_get_id_map(exo, EX_ELEM_MAP, elemMap.data()), 0);
        for (size_t n = 0; n < nodeMap.size(); ++n) ASSERT_EQ(nodeMap[n], p.share.nodeIds[n] + 1) << "node " << n;
        for (size_t h = 0; h < elemMap.size(); ++h) ASSERT_EQ(elemMap[h], p.share.hexIds[h] + 1) << "hex " << h;
        if (offset) {
            EXPECT_GT(nodeMap.back(), int64_t(1) << 32);
        }
        ex_close(exo);
    }
}

// A joined file streamed from pieces (io/fe_writers.h: writeExodusJoined) past 2^31 ids
// stores 64-bit integers and writes them through the 64-bit API: taken here with a small
// model by lowering the threshold. The arrays read back exactly, through either API; the
// same model below the threshold gives writeExodus' bytes.
TEST(Exodus, JoinedFileTakesThe64BitPathPastItsThreshold) {
    hexrefine::testing::TempDir dir("exodus");
    const hexrefine::testing::Targets t = hexrefine::testing::randomTargets(4473, 2);
    const RefineOutput out = refine(t.grid, *targetsFromDense(t.grid, t.level), {});
    const Partition whole = Partition::whole(t.grid.dims);
    const dist::FePiece p = dist::buildFePiece(whole, dist::pieceOf(out), {}, {}, Keep::All, BlockMode::Level);
    io::FeWriteInfo info;
    info.writeChunk = 11;
    io::writeExodusJoined(dir / "narrow.exo", p, info, nullptr);
    io::writeExodus(dir / "serial.exo", p.model, info);
    EXPECT_TRUE(hexrefine::testing::readFile(dir / "narrow.exo") == hexrefine::testing::readFile(dir / "serial.exo"));
    info.wideFrom = 0;
    const std::string path = dir / "wide.exo";
    io::writeExodusJoined(path, p, info, nullptr);
    expectFileHolds(path, p.model);
    if (::testing::Test::HasFatalFailure()) return;
    int cpuWs = 8, ioWs = 0;
    float version = 0;
    const int exo = ex_open(path.c_str(), EX_READ, &cpuWs, &ioWs, &version);
    ASSERT_GE(exo, 0);
    EXPECT_NE(ex_int64_status(exo) & EX_ALL_INT64_DB, 0) << "the file stores 32-bit integers";
    ASSERT_GE(ex_set_int64_status(exo, EX_ALL_INT64_API), 0);
    for (const ElementBlock& b : p.model.blocks) {
        std::vector<int64_t> conn(size_t(b.count) * 8);
        ASSERT_GE(ex_get_elem_conn(exo, b.id, conn.data()), 0);
        for (uint64_t h = 0; h < b.count; ++h)
            for (int v = 0; v < 8; ++v)
                ASSERT_EQ(conn[size_t(h * 8 + uint64_t(v))], int64_t(p.model.mesh.hexes[size_t(b.begin + h)][size_t(v)]) + 1);
    }
    for (const SideSet& s : p.model.sideSets) {
        if (s.sides.empty()) continue;
        std::vector<int64_t> elems(s.sides.size()), sides(s.sides.size());
        ASSERT_GE(ex_get_set(exo, EX_SIDE_SET, s.id, elems.data(), sides.data()), 0);
        for (size_t i = 0; i < elems.size(); ++i) {
            ASSERT_EQ(elems[i], int64_t(s.sides[i].first) + 1) << s.name;
            ASSERT_EQ(sides[i], io::exodusSide(s.sides[i].second)) << s.name;
        }
    }
    ex_close(exo);
}
