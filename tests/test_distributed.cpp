// The distributed refinement simulated in one process (issue 9): P ranks as threads
// (dist/thread_comm.h) each refine their box of a random grid with random targets, and
// the mesh joined on rank 0 must equal the serial refiner's entry for entry: nodes,
// hexes, levels, template origins, scaled Jacobians, and the summed statistics. Random
// decompositions (balanced and PX x PY x PZ, empty boxes included), random thread counts,
// many seeds; the mpirun tests (tests/test_mpi.cpp) then check whole runs byte for byte.
#include <gtest/gtest.h>
#include <openvdb/tree/LeafManager.h>

#include <algorithm>
#include <atomic>
#include <map>
#include <random>
#include <set>

#include "core/cell_quality.h"
#include "core/fe_model.h"
#include "core/slice.h"
#include "core/hex_topology.h"
#include "core/refiner.h"
#include "core/regions.h"
#include "core/targets.h"
#include "core/validate.h"
#include "dist/cut_faces.h"
#include "dist/decomposition.h"
#include "dist/fe_piece.h"
#include "dist/validate_parts.h"
#include "dist/join.h"
#include "dist/thread_comm.h"
#include "io/fe_writers.h"
#include "io/vtu.h"
#include "tests/test_files.h"
#include "tests/test_scale.h"

using namespace hexrefine;
using hexrefine::testing::scaled;

namespace {

struct Case {
    GridSpec grid;
    RefinementTargets targets;
    std::vector<CellBox> boxes;
    int threads = 1;
    // The refinement's first id (Partition::idOffset): past 2^32 on a third of the cases,
    // so that every id of the distributed stages takes its 64-bit path on a small mesh.
    int64_t idOffset = 0;
    int64_t ghost = kGhostCells;  // Partition::ghostCells
    int64_t regionsBeyondGhost = -1;  // Partition::regionsBeyondGhost
    std::string what;
};

// Random targets on a grid of 9 to 40 cells per axis: boxes, thin sheets and scattered
// cells asking 1 to 3 levels, so that cuts go through transition zones, 3-templates and
// thin regions at every level.
Case randomCase(uint64_t seed) {
    std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + 17);
    auto uni = [&](int64_t lo, int64_t hi) { return std::uniform_int_distribution<int64_t>(lo, hi)(rng); };
    Case c;
    for (auto& d : c.grid.dims) d = uni(9, seed % 5 == 0 ? 40 : 24);
    const int levels = int(uni(1, 3));
    auto t = std::make_shared<Int32Tree>(0);
    const int shapes = int(uni(1, 5));
    for (int s = 0; s < shapes; ++s) {
        std::array<int64_t, 3> lo, hi;
        const int kind = int(uni(0, 2));  // box, sheet one cell thick, single cell
        const int thin = int(uni(0, 2));
        for (size_t a = 0; a < 3; ++a) {
            lo[a] = uni(0, c.grid.dims[a] - 1);
            const int64_t len = kind == 2 || (kind == 1 && int(a) == thin) ? 1 : uni(1, 8);
            hi[a] = std::min(c.grid.dims[a], lo[a] + len);
        }
        const int L = int(uni(1, levels));
        for (int64_t z = lo[2]; z < hi[2]; ++z)
            for (int64_t y = lo[1]; y < hi[1]; ++y)
                for (int64_t x = lo[0]; x < hi[0]; ++x) {
                    const Coord q{int(x), int(y), int(z)};
                    t->setValueOn(q, std::max(L, t->getValue(q)));
                }
    }
    c.targets = targetsFromBaseLevels(*t);
    const int P = int(uni(2, 8));
    if (uni(0, 1)) {
        c.boxes = dist::balancedDecomposition(c.grid.dims, dist::blockWeights(c.targets), P);
        c.what = "balanced P=" + std::to_string(P);
    } else {
        std::array<int, 3> parts{1, 1, 1};
        int left = P;
        for (int k = 0; k < 3 && left > 1; ++k) {  // a random factorisation of P (the rest on z)
            const int f = k == 2 ? left : int(uni(1, left));
            if (left % f == 0) {
                parts[size_t(k)] = f;
                left /= f;
            }
        }
        parts[2] *= left;
        c.boxes = dist::regularDecomposition(c.grid.dims, parts);
        c.what = "decomp " + std::to_string(parts[0]) + "," + std::to_string(parts[1]) + "," + std::to_string(parts[2]);
    }
    c.threads = int(uni(1, 2));
    if (seed % 3 == 1) {
        c.idOffset = (int64_t(5) << 31) + int64_t(seed % 1000) * 7;
        c.what += " ids from " + std::to_string(c.idOffset);
    }
    c.what += " threads " + std::to_string(c.threads) + " dims " + std::to_string(c.grid.dims[0]) + "x" +
              std::to_string(c.grid.dims[1]) + "x" + std::to_string(c.grid.dims[2]) + " levels " +
              std::to_string(levels);
    return c;
}

RefineOutput distributed(const Case& c, int64_t* bytesSent = nullptr) {
    RefineOutput root;
    std::vector<int64_t> sent(c.boxes.size(), 0);
    dist::runRanks(int(c.boxes.size()), [&](Comm& comm) {
        Partition part;
        part.boxes = c.boxes;
        part.rank = comm.rank();
        part.comm = &comm;
        part.dims = c.grid.dims;
        part.idOffset = c.idOffset;
        part.ghostCells = c.ghost;
        part.regionsBeyondGhost = c.regionsBeyondGhost;
        RefineOptions ro;
        ro.threads = c.threads;
        RefineOutput out = refine(c.grid, c.targets, ro, nullptr, &part);
        dist::joinOnRoot(part, out);
        sent[size_t(comm.rank())] = comm.bytesSent;
        if (comm.rank() == 0) root = std::move(out);
    });
    if (bytesSent) *bytesSent = 0;
    for (int64_t s : sent)
        if (bytesSent) *bytesSent += s;
    return root;
}

// This rank's part of a case, refined with the case's threads.
RefineOutput refinePart(const Case& c, const Partition& part) {
    RefineOptions ro;
    ro.threads = c.threads;
    return refine(c.grid, c.targets, ro, nullptr, &part);
}

void expectSame(const RefineOutput& serial, const RefineOutput& d, const std::string& what) {
    SCOPED_TRACE(what);
    ASSERT_EQ(d.mesh.nodes.size(), serial.mesh.nodes.size());
    ASSERT_EQ(d.mesh.hexCount(), serial.mesh.hexCount());
    EXPECT_EQ(d.mesh.unitShift, serial.mesh.unitShift);
    for (size_t n = 0; n < serial.mesh.nodes.size(); ++n)
        ASSERT_EQ(d.mesh.nodes[n], serial.mesh.nodes[n]) << "node " << n;
    for (size_t h = 0; h < serial.mesh.hexCount(); ++h) {
        ASSERT_EQ(d.mesh.hexes[h], serial.mesh.hexes[h]) << "hex " << h;
        ASSERT_EQ(d.mesh.level[h], serial.mesh.level[h]) << "hex " << h;
        ASSERT_EQ(d.mesh.origin[h], serial.mesh.origin[h]) << "hex " << h;
        ASSERT_EQ(d.scaledJacobian[h], serial.scaledJacobian[h]) << "hex " << h;
    }
    ASSERT_EQ(d.report.levels.size(), serial.report.levels.size());
    for (size_t L = 0; L < serial.report.levels.size(); ++L) {
        const LevelStats &a = serial.report.levels[L], &b = d.report.levels[L];
        EXPECT_EQ(b.regionCells, a.regionCells) << "level " << L;
        EXPECT_EQ(b.finalCells, a.finalCells) << "level " << L;
        EXPECT_EQ(b.markedNodes, a.markedNodes) << "level " << L;
        EXPECT_EQ(b.templatedCells, a.templatedCells) << "level " << L;
        EXPECT_EQ(b.threeTemplates, a.threeTemplates) << "level " << L;
        EXPECT_EQ(b.fixupMarks, a.fixupMarks) << "level " << L;
        EXPECT_EQ(b.fixupRounds, a.fixupRounds) << "level " << L;
        EXPECT_EQ(b.gatheredMarks, a.gatheredMarks) << "level " << L;
    }
}

}  // namespace

TEST(Distributed, RandomTargetsAndDecompositionsGiveTheSerialMesh) {
    int exchanged = 0;
    for (uint64_t seed = 0; seed < uint64_t(scaled(200, 10)); ++seed) {
        const Case c = randomCase(seed);
        RefineOptions ro;
        ro.threads = 1;
        const RefineOutput serial = refine(c.grid, c.targets, ro);
        int64_t sent = 0;
        const RefineOutput d = distributed(c, &sent);
        expectSame(serial, d, "seed " + std::to_string(seed) + ": " + c.what);
        if (::testing::Test::HasFatalFailure()) return;
        exchanged += sent > 0;
    }
    EXPECT_GT(exchanged, 0) << "no case sent anything between ranks: the test cannot see an exchange";
}

namespace {

// Deep levels beside a cut: a few cells asking 4 or 5 levels, a few base cells either side
// of a cut through the grid (x = 8 or 16), so that the padding of every level's region
// reaches across it as far as it ever does (core/partition.h). The random cases stop at
// 3 levels.
Case deepCase(uint64_t seed) {
    std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + 29);
    auto uni = [&](int64_t lo, int64_t hi) { return std::uniform_int_distribution<int64_t>(lo, hi)(rng); };
    Case c;
    c.grid.dims = {uni(0, 1) ? 16 : 24, uni(4, 8), uni(4, 8)};
    const int levels = int(uni(4, 5));
    const int64_t cut = c.grid.dims[0] == 16 || uni(0, 1) ? 8 : 16;
    auto t = std::make_shared<Int32Tree>(0);
    const int cells = int(uni(1, 3));
    for (int k = 0; k < cells; ++k) {
        const int64_t x = std::clamp<int64_t>(cut + uni(-7, 6), 0, c.grid.dims[0] - 1);
        const Coord q{int(x), int(uni(0, c.grid.dims[1] - 1)), int(uni(0, c.grid.dims[2] - 1))};
        t->setValueOn(q, std::max(k == 0 ? levels : int(uni(1, levels)), t->getValue(q)));
    }
    c.targets = targetsFromBaseLevels(*t);
    c.boxes = dist::regularDecomposition(c.grid.dims, {int(c.grid.dims[0] / 8), 1, 1});
    c.threads = int(uni(1, 2));
    c.what = "seed " + std::to_string(seed) + ": dims " + std::to_string(c.grid.dims[0]) + "x" +
             std::to_string(c.grid.dims[1]) + "x" + std::to_string(c.grid.dims[2]) + " levels " +
             std::to_string(levels) + " cut at x = " + std::to_string(cut);
    return c;
}

// The joined mesh is the serial one, entry for entry (no assertion: for measuring).
bool sameMesh(const RefineOutput& serial, const RefineOutput& d) {
    return d.mesh.unitShift == serial.mesh.unitShift && d.mesh.nodes == serial.mesh.nodes &&
           d.mesh.hexes == serial.mesh.hexes && d.mesh.level == serial.mesh.level &&
           d.mesh.origin == serial.mesh.origin && d.scaledJacobian == serial.scaledJacobian;
}

}  // namespace

TEST(Distributed, DeepLevelsBesideACutGiveTheSerialMesh) {
    for (uint64_t seed = 0; seed < uint64_t(scaled(64, 8)); ++seed) {
        const Case c = deepCase(seed);
        RefineOptions ro;
        ro.threads = 1;
        const RefineOutput serial = refine(c.grid, c.targets, ro);
        ASSERT_EQ(serial.report.levels.size(), c.targets.split.size() + 1) << c.what;
        ASSERT_GE(serial.report.levels.size(), 5u) << c.what;
        expectSame(serial, distributed(c), c.what);
        if (::testing::Test::HasFatalFailure()) return;
    }
}

// The ghost's depth (core/partition.h): with the regions exact over the whole ghost
// (their targets reach regionsExactDepth beyond it), synthesis and assembly need
// 3 + 1 = 4 base cells. On each case, the smallest ghost (0 to kGhostCells) that gives
// the serial mesh: none may need more, and some must need one (so a ghost too thin is
// seen). At that smallest ghost, regions whose targets reach one base cell less beyond
// it must break some cases: the regions' depth is needed too, all of it.
TEST(Distributed, AGhostThinnerThanItsStagesNeedBreaksTheMesh) {
    std::vector<int> needed(size_t(kGhostCells + 2), 0);  // cases by smallest working ghost; last: none
    int64_t deepest = 0;
    int regionsShort = 0, measured = 0;
    std::string example;
    auto serialMesh = [](const Case& c, const RefineOutput& serial) {
        try {
            return sameMesh(serial, distributed(c));
        } catch (const std::exception&) {  // a ghost cell nobody numbered, say
            return false;
        }
    };
    auto measure = [&](Case c) {
        RefineOptions ro;
        ro.threads = 1;
        const RefineOutput serial = refine(c.grid, c.targets, ro);
        int64_t g = 0;
        for (; g <= kGhostCells; ++g) {
            c.ghost = g;
            if (serialMesh(c, serial)) break;
        }
        ++needed[size_t(g)];
        if (g > deepest) deepest = g, example = c.what;
        const int64_t depth = regionsExactDepth(c.targets.levels(), ro.paddingFineLayers);
        if (g > kGhostCells || depth == 0) return;
        c.regionsBeyondGhost = depth - 1;
        ++measured;
        regionsShort += !serialMesh(c, serial);
    };
    for (uint64_t seed = 0; seed < uint64_t(scaled(32, 6)); ++seed) measure(deepCase(seed));
    for (uint64_t seed = 0; seed < uint64_t(scaled(48, 8)); ++seed) measure(randomCase(seed));
    for (size_t g = 0; g + 1 < needed.size(); ++g)
        std::printf("smallest ghost giving the serial mesh: %zu base cells for %d cases\n", g, needed[g]);
    std::printf("the deepest, %lld base cells: %s\n", (long long)deepest, example.c_str());
    std::printf("with that ghost and the regions' targets one cell short: %d of %d cases differ\n", regionsShort,
                measured);
    EXPECT_EQ(needed.back(), 0) << "a case differs from the serial mesh even with the full ghost";
    EXPECT_GE(deepest, 1) << "every case gave the serial mesh with no ghost: the tests cannot tell a thin ghost";
    EXPECT_GT(regionsShort, 0) << "no case needed all of regionsExactDepth: the tests cannot tell it is too thin";
}

// The .vdb's quality grid from the parts (core/cell_quality.h, dist/join.h): each rank's
// low cells over its box, merged on rank 0, are the whole mesh's, including cells whose
// hexes come from two ranks (a transition hex's centroid across a cut).
TEST(Distributed, LowQualityCellsFromThePartsAreTheWholeMeshs) {
    std::atomic<int> across{0};
    int low = 0;
    // Hexes across a cut are rare in the random cases: the first few, and seed 372 (the
    // first with one; the mpirun test's bunny has them too).
    std::vector<uint64_t> seeds;
    for (uint64_t s = 0; s < uint64_t(scaled(30, 6)); ++s) seeds.push_back(s);
    seeds.push_back(372);
    for (uint64_t seed : seeds) {
        const Case c = randomCase(seed + 500);
        const RefineOutput serial = refine(c.grid, c.targets, RefineOptions{});
        const auto want = lowQualityCells(serial.mesh, serial.scaledJacobian, c.grid.dims, CellBox{{0, 0, 0}, c.grid.dims});
        low += !want.empty();
        std::vector<std::pair<int64_t, float>> got;
        dist::runRanks(int(c.boxes.size()), [&](Comm& comm) {
            Partition part{c.boxes, comm.rank(), &comm, c.grid.dims, c.idOffset};
            const RefineOutput out = refinePart(c, part);
            const dist::MeshPiece piece = dist::pieceOf(out);
            auto mine = lowQualityCells(piece.mesh, piece.scaledJacobian, c.grid.dims, part.owned());
            for (const auto& [cell, v] : mine) {
                const std::array<int64_t, 3> at{cell % c.grid.dims[0], cell / c.grid.dims[0] % c.grid.dims[1],
                                                cell / c.grid.dims[0] / c.grid.dims[1]};
                across += !part.owned().contains(at);
            }
            auto merged = dist::joinLowQualityCellsOnRoot(part, std::move(mine));
            if (comm.rank() == 0) got = std::move(merged);
        });
        EXPECT_TRUE(got == want) << "seed " << seed << ": " << c.what << ": " << got.size() << " cells against " << want.size();
    }
    EXPECT_GT(low, 0) << "no case had a transition: nothing was compared";
    EXPECT_GT(across, 0) << "no hex reached across a cut (has randomCase changed?): the merge by minimum was never needed";
}

// More ranks than blocks: the ranks left over own nothing and still take part.
TEST(Distributed, RanksWithEmptyBoxesTakePart) {
    Case c;
    c.grid.dims = {12, 9, 10};  // 2 x 2 x 2 blocks
    auto t = std::make_shared<Int32Tree>(0);
    for (int x = 5; x < 9; ++x) t->setValueOn(Coord(x, 4, 5), 2);
    c.targets = targetsFromBaseLevels(*t);
    c.boxes = dist::balancedDecomposition(c.grid.dims, dist::blockWeights(c.targets), 11);
    ASSERT_EQ(std::count_if(c.boxes.begin(), c.boxes.end(), [](const CellBox& b) { return b.empty(); }), 3);
    RefineOptions ro;
    expectSame(refine(c.grid, c.targets, ro), distributed(c), "11 ranks on 8 blocks");
}

// The numbering's merge relies on this order being OpenVDB's own.
TEST(Distributed, LeafOrderIsTheLeafManagersOrder) {
    std::mt19937 rng(3);
    for (int trial = 0; trial < 20; ++trial) {
        MaskTree t(false);
        const int spread = trial < 10 ? 300 : 9000;  // within one root child, and across several
        for (int i = 0; i < 400; ++i) {
            std::uniform_int_distribution<int> u(0, spread);
            t.setValueOn(Coord(u(rng), u(rng), u(rng)));
        }
        openvdb::tree::LeafManager<const MaskTree> lm(t);
        std::vector<Coord> order;
        for (size_t i = 0; i < lm.leafCount(); ++i) order.push_back(lm.leaf(i).origin());
        std::vector<Coord> sorted = order;
        std::sort(sorted.begin(), sorted.end(), leafOrderLess);
        ASSERT_EQ(order, sorted) << "trial " << trial;
    }
}

// A rank that numbers its ghost wrongly must be caught, not write a wrong mesh: the
// neighbours' count check of exchangeCellValues (a cell set that differs across the cut).
TEST(Distributed, DisagreeingNeighboursAreAnInternalError) {
    EXPECT_THROW(dist::runRanks(2,
                                [&](Comm& comm) {
                                    Partition part;
                                    part.dims = {16, 8, 8};
                                    part.boxes = {CellBox{{0, 0, 0}, {8, 8, 8}}, CellBox{{8, 0, 0}, {16, 8, 8}}};
                                    part.rank = comm.rank();
                                    part.comm = &comm;
                                    Int32Tree slots(-1);
                                    // Rank 1 sees one ghost cell more than rank 0 owns.
                                    std::vector<int64_t> values{0, 1};
                                    if (comm.rank() == 0) slots.setValue(Coord(7, 0, 0), 0);
                                    else {
                                        slots.setValue(Coord(7, 0, 0), 0);
                                        slots.setValue(Coord(7, 1, 0), 1);
                                    }
                                    exchangeCellValues(part, 0, slots, values, 1);
                                }),
                 InternalError);
}

// A face on the cut that three hexes of one rank share (rank 0 lists a hex on the cut
// three times) is an internal error naming the rank, not a face matched across the cut.
// Before it, the same pieces match their faces across the cut, every one of them.
TEST(Distributed, ACutFaceOfThreeHexesIsAnInternalError) {
    GridSpec grid;
    grid.dims = {16, 8, 8};
    auto t = std::make_shared<Int32Tree>(0);
    for (int z = 2; z < 6; ++z)
        for (int y = 2; y < 6; ++y)
            for (int x = 5; x < 11; ++x) t->setValueOn(Coord(x, y, z), 2);  // across the cut at x = 8
    const RefinementTargets targets = targetsFromBaseLevels(*t);
    const std::vector<CellBox> boxes = {CellBox{{0, 0, 0}, {8, 8, 8}}, CellBox{{8, 0, 0}, {16, 8, 8}}};
    for (const bool broken : {false, true}) {
        std::string message;
        std::atomic<int64_t> matched{0}, unmatched{0};
        try {
            dist::runRanks(2, [&](Comm& comm) {
                Partition part{boxes, comm.rank(), &comm, grid.dims, 0};
                const RefineOutput out = refine(grid, targets, RefineOptions{}, nullptr, &part);
                dist::MeshPiece piece = dist::pieceOf(out);
                if (broken && comm.rank() == 0) {
                    // The hex whose corner 6 lies furthest along x: on the cut.
                    size_t h = 0;
                    for (size_t i = 0; i < piece.mesh.hexCount(); ++i)
                        if (piece.mesh.nodes[piece.mesh.hexes[i][6]].x > piece.mesh.nodes[piece.mesh.hexes[h][6]].x) h = i;
                    for (int copy = 0; copy < 2; ++copy) {
                        piece.mesh.hexes.push_back(piece.mesh.hexes[h]);
                        piece.mesh.level.push_back(piece.mesh.level[h]);
                        piece.mesh.origin.push_back(piece.mesh.origin[h]);
                        piece.scaledJacobian.push_back(piece.scaledJacobian[h]);
                        piece.hexIds.push_back(piece.hexIds.back() + 1);
                    }
                }
                const BigVector<uint8_t> sharing = dist::nodeSharing(part, piece, out.foreignIds);
                for (const dist::CutFace& c : dist::matchCutFaces(part, piece, sharing, [](size_t) { return true; }))
                    ++(c.across >= 0 ? matched : unmatched);
            });
        } catch (const InternalError& e) {
            message = e.what();
        }
        if (!broken) {
            EXPECT_EQ(message, "");
            EXPECT_GT(matched.load(), 0);
            EXPECT_EQ(unmatched.load(), 0);
        } else {
            EXPECT_NE(message.find("a face of rank 0 is shared by more than two hexes"), std::string::npos) << message;
        }
    }
}

// --- the FE model's per-rank pieces (dist/fe_piece.h) --------------------------------------

namespace {

// A sphere decided at each hex's centroid from its exact keys: the same for a hex
// whichever rank holds it.
std::vector<uint8_t> insideSphere(const HexMesh& mesh, const std::array<int64_t, 3>& centre8, int64_t r8) {
    std::vector<uint8_t> in(mesh.hexCount());
    for (size_t h = 0; h < mesh.hexCount(); ++h) {
        int64_t d2 = 0;
        for (int a = 0; a < 3; ++a) {
            int64_t s = 0;
            for (uint32_t n : mesh.hexes[h]) s += mesh.nodes[n][a];
            d2 += (s - centre8[size_t(a)]) * (s - centre8[size_t(a)]);
        }
        in[h] = d2 < r8 * r8;
    }
    return in;
}

using Quad = std::array<int64_t, 4>;
Quad faceQuad(const FeModel& m, const BigVector<int64_t>& nodeIds, uint32_t h, int f) {
    Quad q;
    for (int v = 0; v < 4; ++v) q[size_t(v)] = nodeIds[m.mesh.hexes[h][size_t(kFace[f][v])]];
    std::sort(q.begin(), q.end());
    return q;
}

int blockAt(const FeModel& m, uint64_t h) {
    for (const ElementBlock& b : m.blocks)
        if (h >= b.begin && h < b.begin + b.count) return b.id;
    return -1;
}

// The pieces put back together by their ids must be the serial model, and what they say
// they share must be what they share.
void expectPiecesMakeTheModel(const FeModel& M, const std::vector<dist::FePiece>& pieces, const std::string& what) {
    SCOPED_TRACE(what);
    const int P = int(pieces.size());
    std::vector<int> seen(M.mesh.hexCount(), 0);
    std::vector<std::set<std::pair<int64_t, uint8_t>>> sides(M.sideSets.size());
    std::vector<std::set<int64_t>> nodeSets(M.nodeSets.size());
    std::vector<std::set<int64_t>> nodesOf(static_cast<size_t>(P));
    for (const dist::FePiece& p : pieces) {
        const FeModel& m = p.model;
        const dist::FeShare& s = p.share;
        ASSERT_EQ(s.globalHexes, int64_t(M.mesh.hexCount()));
        ASSERT_EQ(s.globalNodes, int64_t(M.mesh.nodes.size()));
        ASSERT_EQ(m.blocks.size(), M.blocks.size());
        for (size_t b = 0; b < M.blocks.size(); ++b) {
            EXPECT_EQ(m.blocks[b].id, M.blocks[b].id);
            EXPECT_EQ(m.blocks[b].name, M.blocks[b].name);
            EXPECT_EQ(s.blockCounts[b], int64_t(M.blocks[b].count));
        }
        ASSERT_EQ(s.nodeIds.size(), m.mesh.nodes.size());
        for (size_t n = 0; n < m.mesh.nodes.size(); ++n) {
            ASSERT_GE(s.nodeIds[n], 0);
            ASSERT_LT(s.nodeIds[n], int64_t(M.mesh.nodes.size()));
            ASSERT_EQ(m.mesh.nodes[n], M.mesh.nodes[size_t(s.nodeIds[n])]) << "node " << s.nodeIds[n];
            if (n > 0) {
                ASSERT_LT(s.nodeIds[n - 1], s.nodeIds[n]) << "nodes out of the whole model's order";
            }
            nodesOf[size_t(s.rank)].insert(s.nodeIds[n]);
        }
        for (size_t h = 0; h < m.mesh.hexCount(); ++h) {
            const int64_t g = s.hexIds[h];
            ASSERT_GE(g, 0);
            ASSERT_LT(g, int64_t(M.mesh.hexCount()));
            ++seen[size_t(g)];
            for (int v = 0; v < 8; ++v)
                ASSERT_EQ(s.nodeIds[m.mesh.hexes[h][size_t(v)]], int64_t(M.mesh.hexes[size_t(g)][size_t(v)])) << "hex " << g;
            ASSERT_EQ(m.mesh.level[h], M.mesh.level[size_t(g)]);
            ASSERT_EQ(m.mesh.origin[h], M.mesh.origin[size_t(g)]);
            ASSERT_EQ(m.scaledJacobian[h], M.scaledJacobian[size_t(g)]);
            ASSERT_EQ(blockAt(m, h), blockAt(M, uint64_t(g))) << "hex " << g;
        }
        ASSERT_EQ(m.sideSets.size(), M.sideSets.size());
        for (size_t k = 0; k < M.sideSets.size(); ++k) {
            EXPECT_EQ(m.sideSets[k].name, M.sideSets[k].name);
            EXPECT_EQ(s.sideSetCounts[k], int64_t(M.sideSets[k].sides.size()));
            for (const auto& [h, f] : m.sideSets[k].sides) sides[k].insert({s.hexIds[h], f});
        }
        ASSERT_EQ(m.nodeSets.size(), M.nodeSets.size());
        for (size_t k = 0; k < M.nodeSets.size(); ++k) {
            EXPECT_EQ(s.nodeSetCounts[k], int64_t(M.nodeSets[k].nodes.size()));
            for (uint32_t n : m.nodeSets[k].nodes) nodeSets[k].insert(s.nodeIds[n]);
        }
    }
    for (size_t g = 0; g < seen.size(); ++g) ASSERT_EQ(seen[g], 1) << "hex " << g << " in " << seen[g] << " pieces";
    for (size_t k = 0; k < M.sideSets.size(); ++k) {
        std::set<std::pair<int64_t, uint8_t>> want;
        for (const auto& [h, f] : M.sideSets[k].sides) want.insert({int64_t(h), f});
        std::vector<std::pair<int64_t, uint8_t>> extra, missing;
        std::set_difference(sides[k].begin(), sides[k].end(), want.begin(), want.end(), std::back_inserter(extra));
        std::set_difference(want.begin(), want.end(), sides[k].begin(), sides[k].end(), std::back_inserter(missing));
        EXPECT_TRUE(extra.empty() && missing.empty())
            << "side set " << M.sideSets[k].name << ": " << extra.size() << " extra sides (first: hex "
            << (extra.empty() ? -1 : extra[0].first) << "), " << missing.size() << " missing (first: hex "
            << (missing.empty() ? -1 : missing[0].first) << " face " << (missing.empty() ? -1 : int(missing[0].second)) << ")";
    }
    for (size_t k = 0; k < M.nodeSets.size(); ++k) {
        const std::set<int64_t> want(M.nodeSets[k].nodes.begin(), M.nodeSets[k].nodes.end());
        EXPECT_EQ(nodeSets[k], want) << "node set " << M.nodeSets[k].name;
    }
    // Communication maps: a node in both pieces is in both maps, each naming the other;
    // a face in r's map to s is in s's map to r.
    for (const dist::FePiece& p : pieces) {
        const int r = p.share.rank;
        std::map<int, std::set<int64_t>> listed;
        for (const auto& nm : p.share.nodeMaps)
            for (uint32_t n : nm.nodes) listed[nm.rank].insert(p.share.nodeIds[n]);
        for (int s = 0; s < P; ++s) {
            if (s == r) continue;
            std::set<int64_t> both;
            std::set_intersection(nodesOf[size_t(r)].begin(), nodesOf[size_t(r)].end(), nodesOf[size_t(s)].begin(),
                                  nodesOf[size_t(s)].end(), std::inserter(both, both.end()));
            EXPECT_EQ(listed[s], both) << "node map of rank " << r << " to " << s;
        }
        for (size_t n = 0; n < p.model.mesh.nodes.size(); ++n) {
            bool shared = false;
            for (const auto& nm : p.share.nodeMaps)
                shared = shared || std::binary_search(nm.nodes.begin(), nm.nodes.end(), uint32_t(n));
            ASSERT_EQ(bool(p.share.borderNode[n]), shared);
        }
        for (const auto& fm : p.share.faceMaps) {
            std::set<Quad> mine, theirs;
            for (const auto& [h, f] : fm.faces) mine.insert(faceQuad(p.model, p.share.nodeIds, h, f));
            for (const auto& fm2 : pieces[size_t(fm.rank)].share.faceMaps)
                if (fm2.rank == r)
                    for (const auto& [h, f] : fm2.faces)
                        theirs.insert(faceQuad(pieces[size_t(fm.rank)].model, pieces[size_t(fm.rank)].share.nodeIds, h, f));
            EXPECT_EQ(mine, theirs) << "face maps of ranks " << r << " and " << fm.rank;
            EXPECT_FALSE(mine.empty());
        }
    }
}

}  // namespace

// Random grids, targets, decompositions, --keep and --blocks: each rank's FE piece, put
// back together by its ids, is the serial FE model, sets and blocks included; the
// one-rank piece is the serial model itself.
TEST(Distributed, FePiecesMakeTheSerialFeModel) {
    int shared = 0, nonManifold = 0;
    std::atomic<int> wide{0};  // pieces whose refinement ids passed 2^32
    for (uint64_t seed = 0; seed < uint64_t(scaled(120, 8)); ++seed) {
        const Case c = randomCase(seed + 1000);
        std::mt19937_64 rng(seed);
        const Keep keep = Keep(int(rng() % 3));
        const BlockMode mode = rng() % 2 ? BlockMode::Level : BlockMode::Region;
        int unitShift = 0;
        RefineOptions ro;
        const RefineOutput serial = refine(c.grid, c.targets, ro);
        unitShift = serial.mesh.unitShift;
        std::array<int64_t, 3> centre8;
        for (size_t a = 0; a < 3; ++a) centre8[a] = int64_t(rng() % uint64_t(c.grid.dims[a])) * (8 << unitShift);
        const int64_t r8 = int64_t(2 + rng() % 10) * (8 << unitShift);
        const std::vector<uint8_t> inside = insideSphere(serial.mesh, centre8, r8);
        const std::string what = "seed " + std::to_string(seed) + ": " + c.what + " keep " + keepName(keep) +
                                 (mode == BlockMode::Level ? " blocks level" : " blocks region");
        FeModel M;
        try {
            M = buildFeModel(serial.mesh, serial.scaledJacobian, inside, keep, mode);
        } catch (const InputError&) {  // keeps nothing: so must every rank say
            EXPECT_THROW(dist::runRanks(int(c.boxes.size()),
                                        [&](Comm& comm) {
                                            Partition part{c.boxes, comm.rank(), &comm, c.grid.dims, c.idOffset};
                                            const RefineOutput out = refine(c.grid, c.targets, ro, nullptr, &part);
                                            const dist::MeshPiece piece = dist::pieceOf(out);
                                            dist::buildFePiece(part, piece, out.foreignIds,
                                                               insideSphere(piece.mesh, centre8, r8), keep, mode);
                                        }),
                         InputError)
                << what;
            continue;
        }
        {
            const Partition whole = Partition::whole(c.grid.dims);
            const dist::MeshPiece piece = dist::pieceOf(serial);
            std::vector<dist::FePiece> one(1);
            one[0] = dist::buildFePiece(whole, piece, {}, inside, keep, mode);
            expectPiecesMakeTheModel(M, one, what + " (one rank)");
            if (::testing::Test::HasFatalFailure()) return;
        }
        std::vector<dist::FePiece> pieces(c.boxes.size());
        dist::NonManifoldAll edges;
        dist::runRanks(int(c.boxes.size()), [&](Comm& comm) {
            Partition part{c.boxes, comm.rank(), &comm, c.grid.dims, c.idOffset};
            const RefineOutput out = refinePart(c, part);
            const dist::MeshPiece piece = dist::pieceOf(out);
            if (!piece.nodeIds.empty()) {
                EXPECT_GE(piece.nodeIds.front(), c.idOffset) << what;
                wide += piece.nodeIds.back() > int64_t(UINT32_MAX);
            }
            {  // the piece that takes the part's arrays over is the same
                RefineOutput copy = out;
                const dist::MeshPiece moved = dist::pieceOf(std::move(copy));
                EXPECT_TRUE(moved.nodeIds == piece.nodeIds && moved.hexIds == piece.hexIds &&
                            moved.mesh.nodes == piece.mesh.nodes && moved.mesh.hexes == piece.mesh.hexes &&
                            moved.mesh.level == piece.mesh.level && moved.mesh.origin == piece.mesh.origin &&
                            moved.scaledJacobian == piece.scaledJacobian && copy.mesh.hexes.empty())
                    << what << " rank " << comm.rank();
            }
            const std::vector<uint8_t> in = insideSphere(piece.mesh, centre8, r8);
            pieces[size_t(comm.rank())] = dist::buildFePiece(part, piece, out.foreignIds, in, keep, mode);
            {  // the FE piece that takes the piece's mesh over is the same; made without the
               // communication maps (a joined file's), it lacks only the element maps
                dist::MeshPiece copy = piece;
                const dist::FePiece moved =
                    dist::buildFePiece(part, std::move(copy), out.foreignIds, in, keep, mode, false);
                const dist::FePiece& p = pieces[size_t(comm.rank())];
                bool sameSets = moved.model.sideSets.size() == p.model.sideSets.size() &&
                                moved.model.nodeSets.size() == p.model.nodeSets.size();
                for (size_t k = 0; sameSets && k < p.model.sideSets.size(); ++k)
                    sameSets = moved.model.sideSets[k].sides == p.model.sideSets[k].sides;
                for (size_t k = 0; sameSets && k < p.model.nodeSets.size(); ++k)
                    sameSets = moved.model.nodeSets[k].nodes == p.model.nodeSets[k].nodes;
                EXPECT_TRUE(sameSets && moved.share.faceMaps.empty() && moved.share.sideSetCounts == p.share.sideSetCounts &&
                            moved.share.nodeMaps.size() == p.share.nodeMaps.size())
                    << what << " rank " << comm.rank() << ": the FE piece without maps";
                EXPECT_TRUE(moved.model.mesh.nodes == p.model.mesh.nodes && moved.model.mesh.hexes == p.model.mesh.hexes &&
                            moved.model.mesh.level == p.model.mesh.level &&
                            moved.model.mesh.origin == p.model.mesh.origin &&
                            moved.model.scaledJacobian == p.model.scaledJacobian &&
                            moved.share.nodeIds == p.share.nodeIds && moved.share.hexIds == p.share.hexIds &&
                            moved.share.owned.ids == p.share.owned.ids && moved.share.owned.at == p.share.owned.at &&
                            moved.share.owned.extraKeys == p.share.owned.extraKeys &&
                            moved.share.owned.setBits == p.share.owned.setBits &&
                            moved.share.nodeOwner == p.share.nodeOwner && copy.mesh.hexes.empty())
                    << what << " rank " << comm.rank();
            }
            const dist::NonManifoldAll e = dist::nonManifoldEdges(part, pieces[size_t(comm.rank())]);
            if (comm.rank() == 0) edges = e;
        });
        expectPiecesMakeTheModel(M, pieces, what);
        if (::testing::Test::HasFatalFailure()) return;
        // The figures a run reports without joining: the same to the last bit.
        const NonManifoldEdges nm = nonManifoldEdges(M);
        EXPECT_EQ(edges.count, int64_t(nm.count)) << what;
        if (nm.count) {
            EXPECT_EQ(edges.where[0], int64_t(nm.where[0])) << what;
            EXPECT_EQ(edges.where[1], int64_t(nm.where[1])) << what;
            EXPECT_EQ(edges.at[0], M.mesh.position(nm.where[0])) << what;
            EXPECT_EQ(edges.at[1], M.mesh.position(nm.where[1])) << what;
            ++nonManifold;
        }
        QualitySums q;
        for (const dist::FePiece& p : pieces) q.add(qualitySums(p.model.scaledJacobian));
        const QualityStats a = q.stats(), b = qualityStats(M.scaledJacobian);
        EXPECT_EQ(a.meanSJ, b.meanSJ) << what;
        EXPECT_EQ(a.minSJ, b.minSJ) << what;
        EXPECT_EQ(a.maxSJ, b.maxSJ) << what;
        EXPECT_EQ(a.histogram, b.histogram) << what;
        for (const dist::FePiece& p : pieces) shared += !p.share.nodeMaps.empty();
    }
    EXPECT_GT(shared, 0) << "no piece shared a node: the maps were never exercised";
    EXPECT_GT(wide, 0) << "no case numbered past 2^32: the 64-bit ids were never exercised";
    EXPECT_GT(nonManifold, 0) << "no case had a non-manifold edge: their count was never checked";
}

// A joined Exodus file streamed from the ranks' FE pieces (io/fe_writers.h:
// writeExodusJoined), and a joined .inp, .msh and .vtu (writeAbaqusJoined,
// writeGmshJoined, io/vtu.h: writeVtuJoined), are the serial model's files byte for
// byte: random cases, --keep and --blocks, partial writes of 127 items (so that windows
// meet their neighbours and a set comes over many windows) and of the default size.
// Rank 0's window stays bounded by the chunk, not the mesh. A slice image (core/slice.h)
// drawn by the ranks and merged (dist/join.h: joinSliceOnRoot) is the whole model's,
// pixel for pixel.
TEST(Distributed, JoinedFilesStreamedFromThePiecesAreTheSerialFiles) {
    hexrefine::testing::TempDir dir("joined");
    int written = 0, withSets = 0, slicedHexes = 0;
    for (uint64_t seed = 0; seed < uint64_t(scaled(24, 4)); ++seed) {
        const Case c = randomCase(seed + 3000);
        std::mt19937_64 rng(seed + 77);
        const Keep keep = Keep(int(rng() % 3));
        const BlockMode mode = rng() % 2 ? BlockMode::Level : BlockMode::Region;
        const RefineOutput serial = refine(c.grid, c.targets, RefineOptions{});
        const int u = serial.mesh.unitShift;
        std::array<int64_t, 3> centre8;
        for (size_t a = 0; a < 3; ++a) centre8[a] = int64_t(rng() % uint64_t(c.grid.dims[a])) * (8 << u);
        const int64_t r8 = int64_t(3 + rng() % 10) * (8 << u);
        const std::string what = "seed " + std::to_string(seed) + ": " + c.what + " keep " + keepName(keep);
        FeModel M;
        try {
            M = buildFeModel(serial.mesh, serial.scaledJacobian, insideSphere(serial.mesh, centre8, r8), keep, mode);
        } catch (const InputError&) {
            continue;  // keeps nothing: FePiecesMakeTheSerialFeModel checks the ranks refuse it too
        }
        const uint64_t chunks[] = {127, uint64_t(1) << 18};
        std::vector<std::string> want;
        for (uint64_t chunk : chunks) {
            io::FeWriteInfo info;
            info.title = "joined test";
            info.info = {"seed " + std::to_string(seed)};
            info.writeChunk = chunk;
            io::writeExodus(dir / "serial.exo", M, info);
            want.push_back(hexrefine::testing::readFile(dir / "serial.exo"));
        }
        {
            io::FeWriteInfo info;
            info.writeChunk = 127;
            io::writeAbaqus(dir / "serial.inp", M, info);
            want.push_back(hexrefine::testing::readFile(dir / "serial.inp"));
        }
        const std::vector<io::SplitCell> records = splitRecords(c.targets);
        io::writeVtu(dir / "serial.vtu", M.mesh, M.scaledJacobian, records, {}, keep == Keep::All);
        want.push_back(hexrefine::testing::readFile(dir / "serial.vtu"));
        io::writeGmsh(dir / "serial.msh", M, io::FeWriteInfo{});
        want.push_back(hexrefine::testing::readFile(dir / "serial.msh"));
        // A slice on a random axis through a random plane, in pixels of a random size.
        SliceSpec spec;
        spec.axis = int(rng() % 3);
        spec.value = c.grid.origin[size_t(spec.axis)] +
                     (0.5 + double(rng() % uint64_t(c.grid.dims[size_t(spec.axis)]))) * c.grid.cellSize * 0.97;
        spec.maxPixels = 64 + int(rng() % 400);
        const SliceImage wantSlice = sliceMesh(M.mesh, M.scaledJacobian, spec);
        SliceImage gotSlice;
        std::vector<int64_t> peak(5, 0);
        dist::runRanks(int(c.boxes.size()), [&](Comm& comm) {
            Partition part{c.boxes, comm.rank(), &comm, c.grid.dims, c.idOffset};
            const RefineOutput out = refinePart(c, part);
            const dist::MeshPiece piece = dist::pieceOf(out);
            const dist::FePiece fe =
                dist::buildFePiece(part, piece, out.foreignIds, insideSphere(piece.mesh, centre8, r8), keep, mode);
            for (size_t k = 0; k < 2; ++k) {
                io::FeWriteInfo info;
                info.title = "joined test";
                info.info = {"seed " + std::to_string(seed)};
                info.writeChunk = chunks[k];
                const int64_t p = io::writeExodusJoined(comm.rank() == 0 ? dir / ("joined" + std::to_string(k) + ".exo") : "",
                                                        fe, info, &comm);
                if (comm.rank() == 0) peak[k] = p;
            }
            const int64_t p =
                io::writeVtuJoined(comm.rank() == 0 ? dir / "joined.vtu" : "", fe, records, keep == Keep::All, &comm, 127);
            if (comm.rank() == 0) peak[3] = p;
            io::FeWriteInfo info;
            info.writeChunk = 127;
            if (seed % 2) info.wideFrom = 0;  // ids travel in 64 bits: the same files
            const int64_t a = io::writeAbaqusJoined(comm.rank() == 0 ? dir / "joined.inp" : "", fe, info, &comm);
            const int64_t g = io::writeGmshJoined(comm.rank() == 0 ? dir / "joined.msh" : "", fe, info, &comm);
            if (comm.rank() == 0) peak[2] = a, peak[4] = g;
            const int finest = int(comm.max(int64_t(finestLevel(fe.model.mesh))));
            SliceImage img = sliceFrame(c.grid, fe.model.mesh.unitShift, spec, finest);
            drawSlice(img, fe.model.mesh, fe.model.scaledJacobian, &fe.share.hexIds);
            dist::joinSliceOnRoot(part, img);
            if (comm.rank() == 0) gotSlice = std::move(img);
        });
        EXPECT_EQ(gotSlice.width, wantSlice.width) << what;
        EXPECT_EQ(gotSlice.height, wantSlice.height) << what;
        EXPECT_TRUE(gotSlice.hex == wantSlice.hex && gotSlice.border == wantSlice.border &&
                    gotSlice.level == wantSlice.level && gotSlice.tmpl == wantSlice.tmpl &&
                    gotSlice.quality == wantSlice.quality)
            << what << ": the slice differs";
        slicedHexes += std::count_if(wantSlice.hex.begin(), wantSlice.hex.end(), [](int64_t h) { return h >= 0; }) > 0;
        EXPECT_TRUE(hexrefine::testing::readFile(dir / "joined.inp") == want[2]) << what << ": the .inp differs";
        EXPECT_TRUE(hexrefine::testing::readFile(dir / "joined.vtu") == want[3]) << what << ": the .vtu differs";
        EXPECT_TRUE(hexrefine::testing::readFile(dir / "joined.msh") == want[4]) << what << ": the .msh differs";
        for (size_t k = 0; k < 2; ++k) {
            const std::string got = hexrefine::testing::readFile(dir / ("joined" + std::to_string(k) + ".exo"));
            EXPECT_TRUE(got == want[k]) << what << ", chunks of " << chunks[k] << ": " << got.size() << " bytes against "
                                        << want[k].size();
        }
        // Chunks of 127: tens of KB whatever the mesh.
        EXPECT_LE(peak[0], 65536) << what;
        EXPECT_LE(peak[2], 65536) << what;
        EXPECT_LE(peak[3], 65536) << what;
        EXPECT_LE(peak[4], 65536) << what;
        ++written;
        for (const SideSet& s : M.sideSets) withSets += s.name == "surface" && !s.sides.empty();
    }
    EXPECT_GT(written, scaled(24, 4) / 2);
    EXPECT_GT(withSets, 0) << "no case had a kept surface: the sparse sets were never streamed";
    EXPECT_GT(slicedHexes, written / 2) << "few slices cut any hex";
}

// --- --validate over the parts (dist/validate_parts.h) -------------------------------------

namespace {

// Every rank validates its part; rank 0's report, the whole mesh's serial one. With
// `breakHex`, each run first swaps two corners of the first hex of rank 1 that uses
// another rank's node (so that the damage reaches across the cut), and the serial mesh
// gets the same swap.
void expectValidationOfParts(const Case& c, bool breakHex, const std::string& what, bool* broke = nullptr) {
    SCOPED_TRACE(what);
    RefineOptions ro;
    RefineOutput serial = refine(c.grid, c.targets, ro);
    const auto coverage = coverageFromSplitCells(serial.mesh.unitShift, splitRecords(c.targets));
    int64_t brokenHex = -1;  // global id
    ValidationReport d;
    dist::runRanks(int(c.boxes.size()), [&](Comm& comm) {
        Partition part{c.boxes, comm.rank(), &comm, c.grid.dims, c.idOffset};
        RefineOutput out = refine(c.grid, c.targets, ro, nullptr, &part);
        if (breakHex && comm.rank() == 1) {
            const dist::MeshPiece piece = dist::pieceOf(out);
            // The part's hexes index its own nodes, then the foreign ones.
            auto foreign = [&](uint32_t n) { return n >= out.mesh.nodes.size(); };
            for (size_t h = 0; h < out.mesh.hexCount() && brokenHex < 0; ++h)
                if (std::any_of(out.mesh.hexes[h].begin(), out.mesh.hexes[h].end(), foreign)) {
                    std::swap(out.mesh.hexes[h][0], out.mesh.hexes[h][6]);
                    brokenHex = piece.hexIds[h] - c.idOffset;
                }
        }
        ValidateOptions vo;
        vo.coverage = coverage;
        vo.sj = &out.scaledJacobian;
        const ValidationReport r = dist::validateParts(part, out, vo);
        if (comm.rank() == 0) d = r;
    });
    if (broke) *broke = brokenHex >= 0;
    if (brokenHex >= 0) std::swap(serial.mesh.hexes[size_t(brokenHex)][0], serial.mesh.hexes[size_t(brokenHex)][6]);
    ValidateOptions vo;
    vo.coverage = coverage;
    vo.sj = &serial.scaledJacobian;
    const ValidationReport s = validate(serial.mesh, vo);
    EXPECT_EQ(d.hexes, s.hexes);
    EXPECT_EQ(d.nodes, s.nodes);
    EXPECT_EQ(d.duplicateNodes, s.duplicateNodes);
    EXPECT_EQ(d.unusedNodes, s.unusedNodes);
    EXPECT_EQ(d.boundaryFaces, s.boundaryFaces);
    EXPECT_EQ(d.unmatchedInteriorFaces, s.unmatchedInteriorFaces);
    EXPECT_EQ(d.overSharedFaces, s.overSharedFaces);
    EXPECT_EQ(d.misorientedFaces, s.misorientedFaces);
    EXPECT_EQ(d.invertedHexes, s.invertedHexes);
    EXPECT_EQ(d.coverageViolations, s.coverageViolations);
    EXPECT_EQ(d.levelMismatches, s.levelMismatches);
    EXPECT_TRUE(d.volume12 == s.volume12);
    EXPECT_EQ(d.volume, s.volume);
    EXPECT_EQ(d.volumeEqual, s.volumeEqual);
    EXPECT_EQ(d.quality.meanSJ, s.quality.meanSJ);
    EXPECT_EQ(d.quality.minSJ, s.quality.minSJ);
    EXPECT_EQ(d.quality.histogram, s.quality.histogram);
    if (!breakHex) {
        EXPECT_EQ(d.hangingFaces, s.hangingFaces);
        EXPECT_TRUE(d.ok()) << formatValidation(d);
        EXPECT_EQ(d.problems, s.problems);
    } else if (brokenHex >= 0) {
        EXPECT_FALSE(d.ok());
        EXPECT_GT(d.unmatchedInteriorFaces, 0);
    }
}

}  // namespace

TEST(Distributed, ValidatingThePartsGivesTheSerialFigures) {
    for (uint64_t seed = 0; seed < uint64_t(scaled(60, 5)); ++seed) {
        const Case c = randomCase(seed + 2000);
        expectValidationOfParts(c, false, "seed " + std::to_string(seed) + ": " + c.what);
        if (::testing::Test::HasFailure()) return;
    }
}

// A mesh broken on purpose across a cut: the parts' validation finds what the serial
// validation of the same broken mesh finds.
TEST(Distributed, ValidatingThePartsFindsAMeshBrokenAcrossACut) {
    int broken = 0;
    for (uint64_t seed = 0; broken < scaled(30, 5) && seed < 400; ++seed) {
        const Case c = randomCase(seed + 3000);
        bool broke = false;
        expectValidationOfParts(c, true, "seed " + std::to_string(seed) + ": " + c.what, &broke);
        if (::testing::Test::HasFailure()) return;
        broken += broke;
    }
    EXPECT_GT(broken, 0) << "no case had a hex to break";
}
