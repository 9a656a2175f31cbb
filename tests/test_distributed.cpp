// The distributed refinement simulated in one process (issue 9): P ranks as threads
// (dist/thread_comm.h) each refine their box of a random grid with random targets, and
// the mesh joined on rank 0 must equal the serial refiner's entry for entry: nodes,
// hexes, levels, template origins, scaled Jacobians, and the summed statistics. Random
// decompositions (balanced and PX x PY x PZ, empty boxes included), random thread counts,
// many seeds; the mpirun tests (tests/test_mpi.cpp) then check whole runs byte for byte.
#include <gtest/gtest.h>
#include <openvdb/tree/LeafManager.h>

#include <algorithm>
#include <random>

#include "core/refiner.h"
#include "dist/decomposition.h"
#include "dist/join.h"
#include "dist/thread_comm.h"
#include "tests/test_scale.h"

using namespace hexrefine;
using hexrefine::testing::scaled;

namespace {

struct Case {
    GridSpec grid;
    RefinementTargets targets;
    std::vector<CellBox> boxes;
    int threads = 1;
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
                                    std::vector<uint32_t> values{0, 1};
                                    if (comm.rank() == 0) slots.setValue(Coord(7, 0, 0), 0);
                                    else {
                                        slots.setValue(Coord(7, 0, 0), 0);
                                        slots.setValue(Coord(7, 1, 0), 1);
                                    }
                                    exchangeCellValues(part, 0, slots, values, 1);
                                }),
                 InternalError);
}
